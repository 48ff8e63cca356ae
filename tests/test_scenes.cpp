// Scenes and whole-step physics on one rank: the static packing carries the confining
// pressure (sigma_yy(y)/P = 1 in the bulk, thesis 9.5.4 / Fig. 9.11) with small
// penetration; every registered scene runs a few steps with finite, bounded results.
#include "nscd/measure/measure.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"
#include "nscd_test.hpp"

#include <cmath>

using namespace nscd;

TEST(Packing, CarriesConfiningPressure)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 240;
  sp.mu = 0.5;
  sp.dt = 0.02;
  Simulation sim;
  ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
  // Relax the compression's overlaps with tight solves (nscd_test.hpp), then sigma_yy(y)/P
  // in stripes of two diameters, 2.5 d away from the walls.
  nscd_test::BulkStress b;
  ASSERT_EQ(nscd_test::relax_and_bulk_stress(sim, sp.pressure, &b), 0);
  EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged);
  EXPECT_LT(sim.last.max_penetration, 1e-3);
  EXPECT_LE(sim.last.max_coulomb, 1e-12);
  EXPECT_GE(b.stripes, 4);
  EXPECT_LT(b.worst, 0.02) << "worst stripe deviation of sigma_yy/P";
  EXPECT_NEAR(b.bulk.total().yy / sp.pressure, 1.0, 0.01);
  // At rest: the solved velocities are tiny.
  EXPECT_LT(sim.kinetic_energy() / sp.n, 1e-8);
}

// The compression (-cd_prep_steps) says when it stopped at its cap before the packing came
// to rest: Scene::prep_capped (nscd-sim's summary "prep_capped", and a warning line).
TEST(Packing, PreparationReportsTheCap)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 60;
  sp.prep_steps = 2;
  Scene s;
  ASSERT_EQ(SceneBuild(sp, &s), 0);
  EXPECT_TRUE(s.prep_capped);
  EXPECT_EQ(s.prep_steps, 2);
  sp.prep_steps = 20000;  // 60 disks come to rest in ~1700 steps
  ASSERT_EQ(SceneBuild(sp, &s), 0);
  EXPECT_FALSE(s.prep_capped);
  EXPECT_GT(s.prep_steps, 50);
  EXPECT_LT(s.prep_steps, 20000);
  sp.name = "chain";  // no compression
  ASSERT_EQ(SceneBuild(sp, &s), 0);
  EXPECT_FALSE(s.prep_capped);
  EXPECT_EQ(s.prep_steps, 0);
}

class EveryScene : public ::testing::TestWithParam<const char *> {};

TEST_P(EveryScene, RunsAFewSteps)
{
  SceneParams sp;
  sp.name = GetParam();
  sp.n = 120;
  sp.prep_steps = 300;
  Simulation sim;
  ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
  sim.solver.max_sweeps = 300;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-4;
  const PetscInt n0 = sim.scene.p.size();
  ASSERT_EQ(sim.run(5), 0);
  EXPECT_EQ(sim.scene.p.size(), n0);
  EXPECT_EQ(sim.steps_done, 5);
  EXPECT_NE(sim.last.solve.status, SolveStatus::Diverged);
  EXPECT_TRUE(std::isfinite(sim.kinetic_energy()));
  EXPECT_LT(sim.last.max_penetration, 0.05);
  for (PetscInt k = 0; k < sim.scene.p.size(); ++k) ASSERT_TRUE(std::isfinite(sim.scene.p.x[k] + sim.scene.p.y[k]));
}

INSTANTIATE_TEST_SUITE_P(Registry, EveryScene, ::testing::Values("chain", "lattice", "packing", "shear", "gas", "piston"));

TEST(Scenes, BadParametersAreRejected)
{
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  Scene s;
  SceneParams sp;
  sp.name = "nosuchscene";
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp = SceneParams(); sp.name = "chain"; sp.n = -3;
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp = SceneParams(); sp.name = "chain"; sp.mu = -0.1;
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp = SceneParams(); sp.name = "chain"; sp.dt = 0;
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp = SceneParams(); sp.name = "packing"; sp.n = 3;  // narrower than 4 diameters
  EXPECT_NE(SceneBuild(sp, &s), 0);
  // Overlapping walls.
  Scene w;
  w.p.add_disk(0, 0, 0.5, 0.5, 1);
  Wall b; b.axis = 1; b.side = +1; b.pos = 0; b.name = "bottom";
  Wall t; t.axis = 1; t.side = -1; t.pos = 0.6; t.name = "top";
  w.walls = {b, t};
  EXPECT_NE(SceneValidate(w), 0);
  PetscPopErrorHandler();
}
