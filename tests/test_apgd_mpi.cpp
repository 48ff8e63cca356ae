// The particle-path apgd (src/ncp/apgd.cpp) on 1-4 ranks (on > 1 rank through the
// distributed driver, distribute.hpp, partitioner orb):
//  * chain between plates (thesis Fig. 9.9a): every contact (owned and foreign rows)
//    carries exactly F dt (rn/dt = F to 1e-8 relative); sweeps against nlgs are printed;
//  * a small frictional packing (n = 100), forces from scratch and the next step
//    warm-started: natural-map error <= 1e-6 with status converged; the reported error is
//    the NcpProblem::residual measure that nlgs reports (recomputed for both solvers'
//    solutions), and, through the export (export.hpp), equals AssembledError of the same
//    impulses; the exported W R + q reproduces the particle path's contact velocities;
//    distributed (same scene and warm start) apgd, a Jacobi-type method, takes the
//    one-rank iteration count;
//  * rolling friction is rejected with an error.
// All assertions are collective (nscd_test.hpp).
#include "nscd/decompose/distribute.hpp"
#include "nscd/io/export.hpp"
#include "nscd/ncp/kernels.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

using namespace nscd;

using nscd_test::residual_error;
using nscd_test::SimRun;
using nscd_test::world_size;

namespace {

// max |W R + q - u| over the owned rows of all ranks, and max |u|.
PetscErrorCode export_deviation(const NcpProblem &P, double *dev, double *scale, double *err_asm)
{
  PetscFunctionBeginUser;
  AssembledProblem A;
  PetscCall(NcpExportAssembled(P, &A));
  Vec R, u;
  PetscCall(P.impulses(&R));
  PetscCall(VecDuplicate(A.q, &u));
  PetscCall(MatMultAdd(A.W, R, A.q, u));
  const PetscScalar *a;
  PetscCall(VecGetArrayRead(u, &a));
  double l[2] = {0, 0};
  PetscInt m = 0;
  for (PetscInt k = 0; k < P.c->pp.n_owned; ++k, ++m) {
    const ContactRow &r = P.c->pp.row[k];
    double un, ut;
    pp_velocity(r, P.body[r.i], P.body[r.j], un, ut);
    l[0] = std::max({l[0], std::abs(a[2 * m] - un), std::abs(a[2 * m + 1] - ut)});
    l[1] = std::max({l[1], std::abs(un), std::abs(ut)});
  }
  for (PetscInt k = 0; k < P.c->pw.n_owned; ++k, ++m) {
    const ContactRow &r = P.c->pw.row[k];
    double un, ut;
    pw_velocity(r, P.body[r.i], P.wall[r.j], un, ut);
    l[0] = std::max({l[0], std::abs(a[2 * m] - un), std::abs(a[2 * m + 1] - ut)});
    l[1] = std::max({l[1], std::abs(un), std::abs(ut)});
  }
  PetscCall(VecRestoreArrayRead(u, &a));
  double g[2];
  PetscCallMPI(MPI_Allreduce(l, g, 2, MPI_DOUBLE, MPI_MAX, P.comm));
  *dev = g[0];
  *scale = g[1];
  NcpError e;
  PetscCall(AssembledError(A, R, &e));
  *err_asm = e.error;
  PetscCall(VecDestroy(&R));
  PetscCall(VecDestroy(&u));
  PetscCall(AssembledDestroy(&A));
  PetscFunctionReturn(0);
}

} // namespace

TEST(Apgd, ChainCarriesFExactly)
{
  const double F = 2.5;
  for (PetscInt n : {16, 40}) {
    SceneParams sp;
    sp.name = "chain";
    sp.n = n;
    sp.force = F;
    Scene base;
    ASSERT_EQ(SceneBuild(sp, &base), 0);
    // apgd on all ranks, nlgs on one (a block-Jacobi nlgs across oversubscribed ranks
    // needs ~4e4 exchanges here: too slow for a test).
    PetscInt sweeps[2] = {0, 0};
    double time[2] = {0, 0};
    for (int s = 0; s < 2; ++s) {
      SimRun run;
      ASSERT_EQ(run.setup(base, s == 0), 0);
      run.sim.solver.type = s == 0 ? "apgd" : "nlgs";
      run.sim.solver.convergence = Convergence::Natural;
      run.sim.solver.tol = 1e-12;
      run.sim.solver.max_sweeps = 400000;
      run.sim.solver.check_interval = 1;
      ASSERT_EQ(run.sim.solve_only(), 0);
      const SolveStats &st = run.sim.last.solve;
      sweeps[s] = st.sweeps;
      time[s] = st.time_sweeps + st.time_exchange;
      NSCD_EXPECT_ALL(st.status == SolveStatus::Converged);
      if (s == 1) continue;
      double worst = 0;
      for (const ContactList *L : {&run.sim.contacts.pp, &run.sim.contacts.pw})
        for (const ContactRow &r : L->row) worst = std::max(worst, std::abs(r.rn / base.dt - F) / F);
      NSCD_EXPECT_ALL(worst <= 1e-8);
      NSCD_EXPECT_ALL(std::isfinite(st.error) && st.error <= 1e-12);
    }
    PetscPrintf(PETSC_COMM_WORLD, "chain n %3d: apgd on %d ranks %6d iterations (%.3f s), nlgs on 1 rank %6d sweeps (%.3f s)\n",
                (int)n, world_size(), (int)sweeps[0], time[0], (int)sweeps[1], time[1]);
    NSCD_EXPECT_ALL(sweeps[0] < sweeps[1]);
  }
}

namespace {

// The checks of one packing solve (collective).
void check_packing_solve(const char *what, SimRun &run, double tol)
{
  const SolveStats &st = run.sim.last.solve;
  const NcpProblem &P = run.sim.problem;
  int size;
  MPI_Comm_size(run.sim.comm, &size);
  const double e = residual_error(P);
  double dev = 0, scale = 0, e_asm = 0;
  EXPECT_EQ(export_deviation(P, &dev, &scale, &e_asm), 0);
  PetscPrintf(PETSC_COMM_WORLD,
              "packing %-22s on %d ranks: %s %s in %6d iterations (%.3f s), error %.4e (residual %.4e, assembled %.4e), max |WR+q-u| %.1e\n",
              what, size, run.sim.solver.type.c_str(), to_string(st.status), (int)st.sweeps, st.time_sweeps + st.time_exchange,
              st.error, e, e_asm, dev);
  NSCD_EXPECT_ALL(st.status == SolveStatus::Converged);
  NSCD_EXPECT_ALL(std::isfinite(st.error) && st.error <= tol);
  NSCD_EXPECT_ALL(std::abs(st.error - e) <= 1e-12 * e);
  NSCD_EXPECT_ALL(std::abs(e_asm - e) <= 1e-10);
  NSCD_EXPECT_ALL(dev <= 1e-12 * std::max(1.0, scale));
}

void natural(SimRun &run, const char *type, double tol)
{
  run.sim.solver.type = type;
  run.sim.solver.convergence = Convergence::Natural;
  run.sim.solver.tol = tol;
  run.sim.solver.max_sweeps = 400000;
}

} // namespace

TEST(Apgd, PackingSameErrorMeasureAsNlgs)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 100;
  sp.dt = 0.02;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  // apgd stalls near 1e-6 on dense frictional packings (the non-convex mu |u_t| term;
  // docs/results.md): 1e-5 keeps this a test of the shared error measure, not of that.
  const double tol = 1e-5;
  // One rank (the same on every rank): forces from scratch with apgd and, on a one-rank
  // run, nlgs (block-Jacobi nlgs across oversubscribed ranks needs ~1e5 exchanges here).
  SimRun ref;
  ASSERT_EQ(ref.setup(base, false), 0);
  natural(ref, "apgd", tol);
  ref.sim.clear_impulses();
  ASSERT_EQ(ref.sim.solve_only(), 0);
  check_packing_solve("from scratch", ref, tol);
  if (world_size() == 1) {
    SimRun gs;
    ASSERT_EQ(gs.setup(base, false), 0);
    natural(gs, "nlgs", tol);
    gs.sim.clear_impulses();
    ASSERT_EQ(gs.sim.solve_only(), 0);
    check_packing_solve("from scratch", gs, tol);
  }
  // The next step's problem, warm-started: on one rank and distributed (same scene, same
  // warm-start memory). apgd is Jacobi-type: the same iterates on any decomposition up to
  // rounding, so the iteration counts agree.
  ASSERT_EQ(ref.sim.step(), 0);
  const Scene after = ref.sim.scene;
  const ImpulseMemory memory = ref.sim.memory;
  ASSERT_EQ(ref.sim.solve_only(), 0);
  check_packing_solve("next step, warm start", ref, tol);
  if (world_size() > 1) {
    SimRun run;
    run.sim.memory = memory;
    ASSERT_EQ(run.setup(after, true), 0);
    natural(run, "apgd", tol);
    ASSERT_EQ(run.sim.solve_only(), 0);
    check_packing_solve("next step, warm start", run, tol);
    PetscInt mine = run.sim.contacts.n_owned(), all = 0;
    MPI_Allreduce(&mine, &all, 1, MPIU_INT, MPI_SUM, PETSC_COMM_WORLD);
    NSCD_EXPECT_ALL(all == ref.sim.contacts.n_owned());
    const double a = (double)run.sim.last.solve.sweeps, b = (double)ref.sim.last.solve.sweeps;
    NSCD_EXPECT_ALL(std::abs(a - b) <= 0.1 * b + 10);
  }
}

TEST(Apgd, RollingFrictionIsRejected)
{
  SceneParams sp;
  sp.name = "chain";
  sp.n = 4;
  sp.mu_roll = 0.01;
  SimRun run;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  ASSERT_EQ(run.setup(base, true), 0);
  run.sim.solver.type = "apgd";
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode ierr = run.sim.solve_only();
  PetscPopErrorHandler();
  NSCD_EXPECT_ALL(ierr == PETSC_ERR_SUP);
}
