// Stability stress tests on one rank (issue 4, item 5; docs/stability.md): a deliberately
// unstable iteration is reported as diverged, not converged; high friction keeps the
// Coulomb cone; a tiny time step stays finite. One small dense packing is compressed once
// and copied into every test.
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"
#include "nscd_test.hpp"

#include <cmath>

using namespace nscd;

namespace {

// A small dense packing (150 disks, compressed frictionless under P = 0.25, mu = 0.5),
// built once and relaxed by a few tight steps that remove the compression's overlaps
// (as runs/stability/run.py does before its from-scratch solves).
const Scene &small_packing()
{
  static Scene s;
  static bool built = false;
  if (!built) {
    built = true;
    SceneParams sp;
    sp.name = "packing";
    sp.n = 150;
    sp.mu = 0.5;
    sp.dt = 0.02;
    sp.prep_steps = 1500;
    Simulation sim;
    if (SceneBuild(sp, &sim.scene) != 0) { ADD_FAILURE() << "SceneBuild(packing) failed"; return s; }
    sim.solver.convergence = Convergence::Natural;
    sim.solver.tol = 1e-6;
    sim.solver.max_sweeps = 4000;
    sim.solver.check_interval = 20;
    if (sim.setup() != 0 || sim.run(8) != 0) ADD_FAILURE() << "relaxation failed";
    s = sim.scene;
  }
  return s;
}

void set_friction(Scene &s, double mu)
{
  s.mat.mu_p = mu;
  s.mat.mu_w = mu;
  for (Wall &w : s.walls) w.mu = mu;
}

bool all_finite(const Simulation &sim)
{
  const Particles &p = sim.scene.p;
  for (PetscInt k = 0; k < p.size(); ++k)
    if (!std::isfinite(p.x[k] + p.y[k] + p.vx[k] + p.vy[k] + p.w[k])) return false;
  for (const Wall &w : sim.scene.walls)
    if (!std::isfinite(w.pos) || !std::isfinite(w.v_normal)) return false;
  return std::isfinite(sim.kinetic_energy()) && std::isfinite(sim.last.max_penetration);
}

// Forces from scratch (no warm start, nothing moves) with the given solver.
SolveStats solve_from_scratch(const char *type, double parallel_fraction, double omega = 1.0, PetscInt max_sweeps = 20000,
                              MixedPhase phase = MixedPhase::Start, bool redraw = false)
{
  Simulation sim;
  sim.scene = small_packing();
  sim.solver.type = type;
  sim.solver.mixed_phase = phase;
  sim.solver.mixed_redraw = redraw ? PETSC_TRUE : PETSC_FALSE;
  sim.solver.parallel_fraction = parallel_fraction;
  sim.solver.omega = omega;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-4;
  sim.solver.max_sweeps = max_sweeps;
  EXPECT_EQ(sim.setup(), 0);
  sim.clear_impulses();
  EXPECT_EQ(sim.solve_only(), 0);
  return sim.last.solve;
}

} // namespace

TEST(Stability, SequentialControlConverges)
{
  const SolveStats st = solve_from_scratch("nlgs", 0.0);
  EXPECT_EQ(st.status, SolveStatus::Converged);
  EXPECT_LE(st.error, 1e-4);
}

// Jacobi (every contact updated from the previous sweep's values) overshoots in a dense
// packing: the error grows geometrically, and the driver must say so.
TEST(Stability, JacobiOnDensePackingIsReportedDiverged)
{
  const SolveStats st = solve_from_scratch("jacobi", 0.0);
  EXPECT_EQ(st.status, SolveStatus::Diverged) << "sweeps " << st.sweeps << " error " << st.error;
  EXPECT_NE(st.status, SolveStatus::Converged);
  EXPECT_LT(st.sweeps, 20000);  // stopped early, not at the cap
}

TEST(Stability, FullyParallelMixedIsReportedDiverged)
{
  const SolveStats st = solve_from_scratch("mixed", 1.0);
  EXPECT_EQ(st.status, SolveStatus::Diverged) << "sweeps " << st.sweeps << " error " << st.error;
}

// A diverged step must not move anything: the scene keeps its state from before the step
// (no garbage velocities integrated), the warm start is forgotten, run() stops there.
// Thesis 9.3.2 (Fig. 9.2a): p_c ~ 0.65. Where it lies depends on the schedule of the
// parallel set (docs/stability.md): a set drawn once per solve and solved from the sweep's
// start values (the domain-interface analogue) fails already at small p; a set redrawn
// every sweep and solved inline in the random order, or after the sequential contacts,
// converges at p = 0.5 and still fails at p = 1.
TEST(Stability, MixedCriticalFractionDependsOnTheSchedule)
{
  const SolveStats fixed_start = solve_from_scratch("mixed", 0.5);
  EXPECT_EQ(fixed_start.status, SolveStatus::Diverged) << "sweeps " << fixed_start.sweeps;
  for (MixedPhase ph : {MixedPhase::Inline, MixedPhase::End}) {
    const SolveStats ok = solve_from_scratch("mixed", 0.5, 1.0, 20000, ph, true);
    EXPECT_EQ(ok.status, SolveStatus::Converged) << "phase " << (int)ph << " sweeps " << ok.sweeps << " error " << ok.error;
    EXPECT_LE(ok.error, 1e-4);
    const SolveStats bad = solve_from_scratch("mixed", 1.0, 1.0, 20000, ph, true);
    EXPECT_EQ(bad.status, SolveStatus::Diverged) << "phase " << (int)ph << " sweeps " << bad.sweeps;
  }
}

// apgd with the de Saxce term frozen for 50 iterations at a time (-cd_apgd_s_every): the
// outer fixed point on s must end at a solution of the Coulomb problem (the final error is
// the Coulomb natural map's), not of the frozen-s one, and keep the cone.
TEST(Stability, ApgdWithFrozenDeSaxceTermSolvesTheCoulombProblem)
{
  Simulation sim;
  sim.scene = small_packing();
  sim.solver.type = "apgd";
  sim.solver.apgd_s_every = 50;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-5;
  sim.solver.max_sweeps = 50000;
  ASSERT_EQ(sim.setup(), 0);
  sim.clear_impulses();
  ASSERT_EQ(sim.solve_only(), 0);
  EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged) << "iterations " << sim.last.solve.sweeps;
  EXPECT_LE(sim.last.solve.error, 1e-5);
  EXPECT_LE(sim.last.max_coulomb, 1e-12);
}

TEST(Stability, DivergedStepLeavesTheSceneAsItWas)
{
  Simulation sim;
  sim.scene = small_packing();
  sim.solver.type = "jacobi";
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-4;
  sim.solver.max_sweeps = 20000;
  ASSERT_EQ(sim.setup(), 0);
  sim.clear_impulses();
  const Particles before = sim.scene.p;
  const PetscInt step0 = sim.scene.step;
  const double t0 = sim.scene.time;
  ASSERT_EQ(sim.run(5), 0);
  EXPECT_EQ(sim.last.solve.status, SolveStatus::Diverged);
  EXPECT_EQ(sim.steps_done, 1);  // run() stopped at the first diverged step
  EXPECT_EQ(sim.n_diverged, 1);
  EXPECT_EQ(sim.scene.step, step0);
  EXPECT_EQ(sim.scene.time, t0);
  for (PetscInt k = 0; k < before.size(); ++k) {
    ASSERT_EQ(sim.scene.p.x[k], before.x[k]);
    ASSERT_EQ(sim.scene.p.y[k], before.y[k]);
    ASSERT_EQ(sim.scene.p.vx[k], before.vx[k]);
    ASSERT_EQ(sim.scene.p.vy[k], before.vy[k]);
  }
  EXPECT_TRUE(sim.memory.key.empty());
  // The same solve with hold_on_divergence = false integrates (the old behaviour).
  Simulation raw;
  raw.scene = small_packing();
  raw.solver = sim.solver;
  raw.hold_on_divergence = false;
  ASSERT_EQ(raw.setup(), 0);
  raw.clear_impulses();
  ASSERT_EQ(raw.step(), 0);
  EXPECT_EQ(raw.last.solve.status, SolveStatus::Diverged);
  EXPECT_EQ(raw.scene.step, step0 + 1);
}

// Under-relaxation (omega = 0.5) stabilises the same fully parallel update.
TEST(Stability, UnderRelaxedParallelConverges)
{
  const SolveStats st = solve_from_scratch("mixed", 1.0, 0.5, 200000);
  EXPECT_EQ(st.status, SolveStatus::Converged) << "sweeps " << st.sweeps << " error " << st.error;
}

TEST(Stability, HighFrictionKeepsCoulombCone)
{
  // mu = 10: the natural-map error weighs the tangential velocity by mu (u_hat = u + mu |u_t|
  // e_n), so from scratch this packing needs ~22 000 sweeps to reach 1e-4 (the first step;
  // the warm-started ones a few hundred to a thousand). Every step must converge.
  Simulation sim;
  sim.scene = small_packing();
  set_friction(sim.scene, 10.0);
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-4;
  sim.solver.max_sweeps = 100000;
  sim.solver.check_interval = 10;
  ASSERT_EQ(sim.setup(), 0);
  sim.clear_impulses();
  for (int step = 0; step < 3; ++step) {
    ASSERT_EQ(sim.run(1), 0);
    EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged)
      << "step " << step << ": " << sim.last.solve.sweeps << " sweeps, error " << sim.last.solve.error;
    EXPECT_LE(sim.last.max_coulomb, 1e-12);
    EXPECT_TRUE(all_finite(sim));
    EXPECT_LT(sim.last.max_penetration, 1e-3);
  }
  EXPECT_EQ(sim.n_diverged, 0);
}

TEST(Stability, TinyTimeStepStaysFinite)
{
  Simulation sim;
  sim.scene = small_packing();
  sim.scene.dt = 1e-5;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-4;
  sim.solver.max_sweeps = 5000;
  ASSERT_EQ(sim.setup(), 0);
  ASSERT_EQ(sim.run(3), 0);
  EXPECT_EQ(sim.steps_done, 3);
  EXPECT_NE(sim.last.solve.status, SolveStatus::Diverged);
  EXPECT_TRUE(std::isfinite(sim.last.solve.error));
  EXPECT_TRUE(all_finite(sim));
  // The compression left overlaps of ~1e-4 d; a step of 1e-5 may not remove them all, but
  // must not make them grow.
  EXPECT_LT(sim.last.max_penetration, 1e-2);
  EXPECT_EQ(sim.n_diverged, 0);
}

namespace {
// 40 sweeps from scratch with the given kernel; the impulses of every row in row order.
std::vector<double> kernel_impulses(const Scene &scene, SweepKernel kernel, PetscInt *sweeps_clip)
{
  Simulation sim;
  sim.scene = scene;
  sim.solver.kernel = kernel;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-300;
  sim.solver.max_sweeps = 40;
  sim.solver.check_interval = 41;
  EXPECT_EQ(sim.setup(), 0);
  sim.clear_impulses();
  EXPECT_EQ(sim.solve_only(), 0);
  *sweeps_clip = sim.last.solve.sweeps_clip;
  std::vector<double> r;
  for (const ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
    for (PetscInt k = 0; k < L->n_owned; ++k) { r.push_back(L->row[k].rn); r.push_back(L->row[k].rt); }
  return r;
}
} // namespace

// The two frictional kernels (-cd_nlgs_kernel branch / clip) solve every single-contact
// problem to the same value; in a sweep they may round differently only where the
// compiler fuses multiply-adds differently, so 40 sweeps agree to rounding. auto picks
// branch for small problems and clip from 4096 rows on.
TEST(Stability, SweepKernelsGiveTheSameIterates)
{
  for (const PetscInt copies : {1, 20}) {
    Scene scene;
    ASSERT_EQ(SceneTileX(small_packing(), copies, &scene), 0);
    PetscInt clip_b = -1, clip_c = -1, clip_a = -1;
    const std::vector<double> b = kernel_impulses(scene, SweepKernel::Branch, &clip_b);
    const std::vector<double> c = kernel_impulses(scene, SweepKernel::Clip, &clip_c);
    kernel_impulses(scene, SweepKernel::Auto, &clip_a);
    ASSERT_EQ(b.size(), c.size());
    ASSERT_GT(b.size(), 0u);
    double dmax = 0, rmax = 0;
    for (size_t k = 0; k < b.size(); ++k) { dmax = std::max(dmax, std::abs(b[k] - c[k])); rmax = std::max(rmax, std::abs(b[k])); }
    EXPECT_LE(dmax, 1e-10 * rmax) << copies << " copies";
    EXPECT_EQ(clip_b, 0);
    EXPECT_EQ(clip_c, 40);
    const bool big = b.size() / 2 >= 4096;
    EXPECT_EQ(big, copies == 20) << b.size() / 2 << " rows";
    EXPECT_EQ(clip_a, big ? 40 : 0) << b.size() / 2 << " rows";
  }
}
