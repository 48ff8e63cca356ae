// Mass ratios up to 10^3 (issue 4, stability stress tests): the static answers do not
// depend on the masses, only the NCP's W does, so the solver must still find them.
//  * chain: every contact carries the plate force F, whatever the disks weigh;
//  * packing: the relaxed packing still carries the confining pressure in the bulk and
//    stays at rest when half of its disks are made 10^3 times heavier;
//  * the option itself: the heavy share, the scaling of m and I, bad values rejected.
#include "nscd/measure/measure.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"
#include "nscd_test.hpp"

#include <cmath>

using namespace nscd;

namespace {

void tight(Simulation &sim, double tol, PetscInt max_sweeps)
{
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = tol;
  sim.solver.max_sweeps = max_sweeps;
  sim.solver.check_interval = 10;
}

} // namespace

TEST(MassRatio, HeavyShareAndScaling)
{
  SceneParams sp;
  sp.name = "chain";
  sp.n = 2000;
  Scene uni, mix;
  ASSERT_EQ(SceneBuild(sp, &uni), 0);
  sp.mass_ratio = 1e3;
  sp.heavy_fraction = 0.3;
  ASSERT_EQ(SceneBuild(sp, &mix), 0);
  PetscInt heavy = 0;
  for (PetscInt k = 0; k < mix.p.size(); ++k) {
    const double f = mix.p.m[k] / uni.p.m[k];
    ASSERT_TRUE(std::abs(f - 1) < 1e-12 || std::abs(f - 1e3) < 1e-9) << f;
    if (f > 1) {
      ++heavy;
      EXPECT_NEAR(mix.p.I[k] / uni.p.I[k], 1e3, 1e-9);
      EXPECT_NEAR(mix.p.inv_m[k] * mix.p.m[k], 1.0, 1e-12);
      EXPECT_NEAR(mix.p.inv_I[k] * mix.p.I[k], 1.0, 1e-12);
    }
  }
  // 2000 draws of p = 0.3: 600 +- 20.5 (one sigma).
  EXPECT_NEAR((double)heavy, 600.0, 80.0);
  SceneParams bad;
  bad.name = "chain";
  bad.mass_ratio = -1;
  Scene s;
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  EXPECT_NE(SceneBuild(bad, &s), 0);
  bad.mass_ratio = 10;
  bad.heavy_fraction = 1.5;
  EXPECT_NE(SceneBuild(bad, &s), 0);
  PetscPopErrorHandler();
}

TEST(MassRatio, ChainCarriesFWhateverTheMasses)
{
  for (double ratio : {1e-3, 1e3}) {
    SceneParams sp;
    sp.name = "chain";
    sp.n = 12;
    sp.force = 2.0;
    sp.dt = 0.01;
    sp.mass_ratio = ratio;
    Simulation sim;
    ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
    // A heavy/light chain is ill-conditioned: at ratio 1e3 the chain of 12 needs ~8e4
    // (heavy share) to ~7e5 (light share) sweeps to 1e-10, against ~10^3 when uniform
    // (docs/stability.md); the cap leaves room, the forces must still be exact.
    tight(sim, 1e-10, 3000000);
    ASSERT_EQ(sim.step(), 0);
    EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged) << "ratio " << ratio;
    double worst = 0;
    for (const ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
      for (const ContactRow &r : L->row) worst = std::max(worst, std::abs(r.rn / sp.dt - sp.force) / sp.force);
    // The force error is bounded by cond(W) ~ the mass ratio times the residual (1e-10).
    EXPECT_LT(worst, 1e-6) << "ratio " << ratio << ", " << sim.last.solve.sweeps << " sweeps";
    std::printf("chain of 12, mass ratio %g: %d sweeps, error %.2e, worst |f/F - 1| %.1e\n", ratio,
                (int)sim.last.solve.sweeps, sim.last.solve.error, worst);
  }
}

TEST(MassRatio, PackingWithHeavyHalfStaysAtRestUnderP)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 240;
  sp.dt = 0.02;
  Simulation sim;
  ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
  ASSERT_EQ(nscd_test::relax_packing(sim), 0);  // the compression's overlaps (as Packing.CarriesConfiningPressure)
  // Half of the disks 10^3 times heavier; the wall keeps its mass.
  sp.mass_ratio = 1e3;
  ASSERT_GT(SceneApplyMassRatio(sp, &sim.scene), 60);
  // Default tolerance (1e-4): to 1e-6 this takes ~1.7e5 sweeps against ~10^3 uniform.
  tight(sim, 1e-4, 200000);
  sim.solver.check_interval = 20;
  ASSERT_EQ(sim.run(5), 0);
  EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged);
  EXPECT_LT(sim.last.max_penetration, 1e-3);
  EXPECT_LE(sim.last.max_coulomb, 1e-12);
  const StressParts g = nscd_test::packing_bulk_stress(sim, sp.pressure).bulk;
  EXPECT_NEAR(g.total().yy / sp.pressure, 1.0, 0.02);
  std::printf("packing of 240, half 1e3 heavier: %d sweeps, error %.2e, sigma_yy/P %.4f\n", (int)sim.last.solve.sweeps,
              sim.last.solve.error, g.total().yy / sp.pressure);
}
