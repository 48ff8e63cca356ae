// Export of a step's NCP (export.hpp), one rank: after a step of a small frictional packing
// (free top wall, fixed bottom wall, periodic x)
//  * u = W R + q of the exported problem reproduces the particle path's contact velocities
//    (pp_velocity / pw_velocity) for the solved R to 1e-12, ||q||^2 equals the assembly's
//    q_norm2, W is symmetric with the particle path's Delassus diagonal;
//  * the natural-map error of R measured by AssembledError equals NcpProblem::residual's;
//  * the exported problem, in memory and read back from the FCLIB file (with /solution/r =
//    the impulses), is solved by the assembled nlgs to 1e-8 as nscd-solve does.
#include "nscd/io/export.hpp"
#include "nscd/io/fclib.hpp"
#include "nscd/ncp/kernels.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"
#include "nscd_test.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

using namespace nscd;

namespace {

std::string tmp_path(const std::string &tag)
{
  const char *b = std::getenv("NSCD_BINARY_DIR");
  return std::string(b ? b : "/tmp") + "/test_export_" + tag + "_" + std::to_string(getpid()) + ".hdf5";
}

// The particle path's (u_n + g/dt, u_t) of the owned rows, layout order.
std::vector<double> particle_u(const NcpProblem &P)
{
  std::vector<double> u;
  for (PetscInt k = 0; k < P.c->pp.n_owned; ++k) {
    const ContactRow &r = P.c->pp.row[k];
    double un, ut;
    pp_velocity(r, P.body[r.i], P.body[r.j], un, ut);
    u.push_back(un);
    u.push_back(ut);
  }
  for (PetscInt k = 0; k < P.c->pw.n_owned; ++k) {
    const ContactRow &r = P.c->pw.row[k];
    double un, ut;
    pw_velocity(r, P.body[r.i], P.wall[r.j], un, ut);
    u.push_back(un);
    u.push_back(ut);
  }
  return u;
}

std::vector<double> to_std(Vec v)
{
  PetscInt n;
  const PetscScalar *a;
  VecGetLocalSize(v, &n);
  VecGetArrayRead(v, &a);
  std::vector<double> o(a, a + n);
  VecRestoreArrayRead(v, &a);
  return o;
}

} // namespace

TEST(Export, PackingStepReproducesParticlePath)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 100;
  sp.dt = 0.02;
  Simulation sim;
  sim.comm = PETSC_COMM_WORLD;
  ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-6;
  sim.solver.max_sweeps = 400000;
  ASSERT_EQ(sim.setup(), 0);
  ASSERT_EQ(sim.step(), 0);
  PetscPrintf(PETSC_COMM_WORLD, "step: particle nlgs %s in %d sweeps, error %.3e\n", to_string(sim.last.solve.status),
              (int)sim.last.solve.sweeps, sim.last.solve.error);
  ASSERT_EQ(sim.last.solve.status, SolveStatus::Converged);
  const NcpProblem &P = sim.problem;
  ASSERT_TRUE(P.friction);
  ASSERT_GT(P.c->pw.n_owned, 0);
  bool free_wall = false;
  for (const WallRow &w : P.wall) free_wall = free_wall || w.inv_m > 0;
  ASSERT_TRUE(free_wall);

  AssembledProblem A;
  ASSERT_EQ(NcpExportAssembled(P, &A), 0);
  EXPECT_EQ(A.dim, 2);
  EXPECT_EQ(A.n_contacts, P.c->n_owned());
  PetscInt bs;
  MatGetBlockSize(A.W, &bs);
  EXPECT_EQ(bs, 2);
  PetscBool sym = PETSC_FALSE;
  MatIsSymmetric(A.W, 1e-14, &sym);
  EXPECT_TRUE(sym);

  // u = W R + q against the particle path.
  Vec R, u;
  ASSERT_EQ(P.impulses(&R), 0);
  VecDuplicate(A.q, &u);
  ASSERT_EQ(MatMultAdd(A.W, R, A.q, u), 0);
  const std::vector<double> ua = to_std(u), up = particle_u(P), qa = to_std(A.q);
  ASSERT_EQ(ua.size(), up.size());
  double scale = 0, dev = 0, q2 = 0;
  for (size_t k = 0; k < ua.size(); ++k) {
    scale = std::max(scale, std::abs(up[k]));
    dev = std::max(dev, std::abs(ua[k] - up[k]));
    q2 += qa[k] * qa[k];
  }
  PetscPrintf(PETSC_COMM_WORLD, "export: %d contacts, nnz(W) %.0f, max |W R + q - u| %.2e (max |u| %.2e)\n",
              (int)A.n_contacts, [&] { MatInfo mi; MatGetInfo(A.W, MAT_GLOBAL_SUM, &mi); return mi.nz_used; }(), dev, scale);
  EXPECT_LE(dev, 1e-12 * std::max(1.0, scale));
  EXPECT_NEAR(q2, P.q_norm2, 1e-12 * P.q_norm2);
  // The Delassus diagonal of the particle path.
  {
    PetscInt rstart;
    MatGetOwnershipRange(A.W, &rstart, nullptr);
    double ddev = 0;
    for (PetscInt m = 0; m < P.c->n_owned(); ++m) {
      const ContactRow &r = m < P.c->pp.n_owned ? P.c->pp.row[m] : P.c->pw.row[m - P.c->pp.n_owned];
      const PetscInt i0 = rstart + 2 * m, i1 = i0 + 1;
      PetscScalar wnn, wtt;
      MatGetValues(A.W, 1, &i0, 1, &i0, &wnn);
      MatGetValues(A.W, 1, &i1, 1, &i1, &wtt);
      ddev = std::max({ddev, std::abs(wnn * r.iWnn - 1), std::abs(wtt * r.iWtt - 1)});
    }
    EXPECT_LE(ddev, 1e-13);
  }

  // The same error measure.
  double F2, R2, u2;
  ASSERT_EQ(P.residual(&F2, &R2, &u2), 0);
  const double e_pp = std::sqrt(F2 / P.q_norm2);
  const double e_pp_sic = std::sqrt(F2) / std::max({std::sqrt(P.q_norm2), std::sqrt(R2), std::sqrt(u2)});
  NcpError e;
  ASSERT_EQ(AssembledError(A, R, &e), 0);
  PetscPrintf(PETSC_COMM_WORLD, "export: error particle path %.10e, assembled %.10e (siconos %.6e / %.6e)\n", e_pp,
              e.error, e_pp_sic, e.error_siconos);
  EXPECT_NEAR(e.error, e_pp, 1e-10);
  EXPECT_NEAR(e.error, sim.last.solve.error, 1e-10);
  EXPECT_NEAR(e.error_siconos, e_pp_sic, 1e-10);

  // nscd-solve style: the assembled nlgs from zero to 1e-8 (a static frictional packing:
  // ~1e5 sweeps).
  {
    const SolverOptions s = nscd_test::nscd_solve_settings(1e-8, 400000);
    Vec r0, u0;
    ASSERT_EQ(AssembledCreateVecs(A, &r0, &u0), 0);
    AssembledSolveResult res;
    ASSERT_EQ(NcpSolveAssembled(A, s, r0, u0, &res), 0);
    PetscPrintf(PETSC_COMM_WORLD, "export: assembled anderson(nlgs) %s in %d sweeps, error %.3e\n", res.status.c_str(),
                (int)res.sweeps, res.err.error);
    EXPECT_EQ(res.status, "converged");
    EXPECT_LE(res.err.error, 1e-8);
    VecDestroy(&r0);
    VecDestroy(&u0);
  }

  // FCLIB file: read back, same problem and solution, solved to 1e-8 from /solution/r
  // (nscd-solve -cd_guess).
  const std::string path = tmp_path("packing");
  ASSERT_EQ(NcpExportFclib(P, path.c_str(), "packing n 100 step 1"), 0);
  FclibLocal f;
  FclibSolution sol;
  ASSERT_EQ(fclib_read_local(path, f, &sol), "");
  std::remove(path.c_str());
  EXPECT_EQ(f.spacedim, 2);
  EXPECT_EQ(f.contacts(), A.n_contacts);
  EXPECT_EQ(f.title, "packing n 100 step 1");
  ASSERT_EQ(sol.r.size(), 2 * (size_t)A.n_contacts);
  ASSERT_EQ(sol.u.size(), 2 * (size_t)A.n_contacts);
  const std::vector<double> Ra = to_std(R);
  double rdev = 0, udev = 0;
  for (size_t k = 0; k < Ra.size(); ++k) {
    rdev = std::max(rdev, std::abs(sol.r[k] - Ra[k]));
    udev = std::max(udev, std::abs(sol.u[k] - up[k]));
  }
  EXPECT_EQ(rdev, 0.0);
  EXPECT_LE(udev, 1e-12 * std::max(1.0, scale));
  AssembledProblem B;
  ASSERT_EQ(AssembledFromFclib(PETSC_COMM_WORLD, &f, PETSC_FALSE, &B), 0);
  {
    Vec rb, ub;
    ASSERT_EQ(AssembledCreateVecs(B, &rb, &ub), 0);
    ASSERT_EQ(AssembledScatterOriginal(B, sol.r, rb), 0);
    NcpError eb;
    ASSERT_EQ(AssembledError(B, rb, &eb), 0);
    EXPECT_NEAR(eb.error, e_pp, 1e-10);
    const SolverOptions s = nscd_test::nscd_solve_settings(1e-8, 400000);
    AssembledSolveResult res;
    ASSERT_EQ(NcpSolveAssembled(B, s, rb, ub, &res), 0);
    PetscPrintf(PETSC_COMM_WORLD, "export: FCLIB file, assembled anderson(nlgs) %s in %d sweeps, error %.3e\n", res.status.c_str(),
                (int)res.sweeps, res.err.error);
    EXPECT_EQ(res.status, "converged");
    EXPECT_LE(res.err.error, 1e-8);
    VecDestroy(&rb);
    VecDestroy(&ub);
  }
  ASSERT_EQ(AssembledDestroy(&B), 0);
  VecDestroy(&R);
  VecDestroy(&u);
  ASSERT_EQ(AssembledDestroy(&A), 0);
}

TEST(Export, BadPathIsAnError)
{
  SceneParams sp;
  sp.name = "chain";
  sp.n = 4;
  Simulation sim;
  ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
  ASSERT_EQ(sim.step(), 0);
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode ierr = NcpExportFclib(sim.problem, "/nonexistent/dir/x.hdf5");
  PetscPopErrorHandler();
  EXPECT_NE(ierr, 0);
}
