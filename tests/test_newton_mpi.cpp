// The type newton (src/ncp/impls/newton) on 1-4 ranks:
//  * the four FCLIB files of tests/data (2D and 3D) to ||F||/||q|| <= 1e-10, status converged,
//    the reported error recomputed (AssembledError) and the Signorini residual below tol;
//  * agreement with nlgs (anderson around it, the nscd-solve default) on the 2D files solved
//    to 1e-10 by both: the impulses agree to 1e-6 of max |r| (W is definite there, the
//    solution unique), and with vi on the same files made frictionless;
//  * the particle path: the frictionless lattice (thesis Fig. 9.9c) pushed from its sides,
//    every contact carries F to 1e-8; a frictionless 300-disk packing with a velocity field
//    gives nlgs's (one rank) impulses to 1e-6 of max R; on a frictional 100-disk packing newton
//    does NOT reach 1e-10 (a known failure, asserted: an honest max_sweeps status);
//  * honest failure: an infeasible problem (pairs of contacts whose normal velocities sum to
//    -2 whatever the impulses) is never reported converged and its error stays > 0.1, with
//    and without the nlgs fallback; a max_sweeps of 1 on the boxes stack gives max_sweeps.
// (The chain, with and without friction, runs through every registered type in
// test_variants_mpi.cpp.) All assertions are collective (nscd_test.hpp).
#include "nscd/decompose/distribute.hpp"
#include "nscd/io/fclib.hpp"
#include "nscd/ncp/assembled.hpp"
#include "nscd/ncp/solver.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

using namespace nscd;
using nscd_test::residual_error;
using nscd_test::SimRun;
using nscd_test::world_size;

namespace {

const char *kFiles[] = {"fc2d-siconos-problem00031", "fc2d-siconos-problem00071", "fc3d-fclib-boxes-stack-48",
                        "fc3d-lmgc90-periobox-60"};

struct Loaded {
  FclibLocal p;
  AssembledProblem P;
};

void load(const std::string &name, Loaded *L, bool frictionless = false)
{
  ASSERT_EQ(fclib_read_local(nscd_test::shared_data("fclib/" + name + ".hdf5"), L->p), "");
  if (frictionless) std::fill(L->p.mu.begin(), L->p.mu.end(), 0.0);
  PetscCallAbort(PETSC_COMM_WORLD, AssembledFromFclib(PETSC_COMM_WORLD, &L->p, PETSC_TRUE, &L->P));
}

// Solves P from r = 0; the solution gathered in the original order on rank 0.
AssembledSolveResult solve(const AssembledProblem &P, const SolverOptions &s, std::vector<double> *rg,
                           std::vector<NcpReportField> *report = nullptr)
{
  Vec r, u;
  PetscCallAbort(PETSC_COMM_WORLD, AssembledCreateVecs(P, &r, &u));
  AssembledSolveResult res;
  NcpSolver S;
  PetscCallAbort(PETSC_COMM_WORLD, NcpSolverCreate(P.comm, &S));
  PetscCallAbort(PETSC_COMM_WORLD, NcpSolverSetOptions(S, s));
  PetscCallAbort(PETSC_COMM_WORLD, NcpSolverSolveAssembled(S, P, r, u, &res));
  if (report) PetscCallAbort(PETSC_COMM_WORLD, NcpSolverGetReport(S, report));
  PetscCallAbort(PETSC_COMM_WORLD, NcpSolverDestroy(&S));
  if (rg) PetscCallAbort(PETSC_COMM_WORLD, AssembledGatherOriginal(P, r, rg));
  PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&r));
  PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&u));
  return res;
}

SolverOptions newton(double tol, PetscInt max_sweeps = 200)
{
  SolverOptions s = nscd_test::nscd_solve_settings(tol, max_sweeps);
  s.type = "newton";
  return s;
}

double field(const std::vector<NcpReportField> &f, const char *name)
{
  for (const auto &x : f)
    if (x.name == name) return x.value;
  return -1;
}

// max |a - b| / max |b| over rank 0's vectors, broadcast.
double rel_diff(const std::vector<double> &a, const std::vector<double> &b)
{
  double d = 0, m = 0;
  if (a.size() == b.size())
    for (size_t i = 0; i < a.size(); ++i) {
      d = std::max(d, std::abs(a[i] - b[i]));
      m = std::max(m, std::abs(b[i]));
    }
  else d = 1e300;
  double out = m > 0 ? d / m : d;
  MPI_Bcast(&out, 1, MPI_DOUBLE, 0, PETSC_COMM_WORLD);
  return out;
}

} // namespace

TEST(Newton, FclibFilesTo1e10)
{
  const double tol = 1e-10;
  for (const char *f : kFiles) {
    Loaded L;
    load(f, &L);
    std::vector<NcpReportField> rep;
    const AssembledSolveResult res = solve(L.P, newton(tol), nullptr, &rep);
    PetscPrintf(PETSC_COMM_WORLD,
                "  [%d ranks] %-26s newton %-10s its %3d (newton %g, ksp %g, backtracks %g, fallbacks %g / %g sweeps) error %.3e "
                "signorini %.3e time %.3fs\n",
                world_size(), f, res.status.c_str(), (int)res.sweeps, field(rep, "newton_its"), field(rep, "ksp_its"),
                field(rep, "ls_backtracks"), field(rep, "fallbacks"), field(rep, "fallback_sweeps"), res.err.error, res.err.signorini,
                res.time);
    EXPECT_EQ(res.status, "converged") << f;
    EXPECT_LE(res.err.error, tol) << f;
    EXPECT_LE(res.err.signorini, tol) << f;
    EXPECT_GE(field(rep, "newton_its"), 1) << f;
    PetscCallAbort(PETSC_COMM_WORLD, AssembledDestroy(&L.P));
  }
}

TEST(Newton, AgreesWithNlgsAndVi)
{
  const double tol = 1e-10;
  for (const char *f : {"fc2d-siconos-problem00031", "fc2d-siconos-problem00071"}) {
    for (bool frictionless : {false, true}) {
      Loaded L;
      load(f, &L, frictionless);
      std::vector<double> rn, rg, rv;
      const AssembledSolveResult a = solve(L.P, newton(tol), &rn);
      SolverOptions s = nscd_test::nscd_solve_settings(tol, 100000);  // anderson around nlgs
      const AssembledSolveResult b = solve(L.P, s, &rg);
      const double dg = rel_diff(rn, rg);
      double dv = -1;
      if (frictionless) {
        SolverOptions v = nscd_test::nscd_solve_settings(tol, 200);
        v.type = "vi";
        const AssembledSolveResult c = solve(L.P, v, &rv);
        EXPECT_EQ(c.status, "converged") << f;
        dv = rel_diff(rn, rv);
        EXPECT_LE(dv, 1e-6) << f << " newton against vi";
      }
      PetscPrintf(PETSC_COMM_WORLD, "  [%d ranks] %-26s%s newton %s %d its error %.2e; nlgs %s %d sweeps error %.2e; max |dr| / max |r|: nlgs %.2e vi %.2e\n",
                  world_size(), f, frictionless ? " mu=0" : "", a.status.c_str(), (int)a.sweeps, a.err.error, b.status.c_str(),
                  (int)b.sweeps, b.err.error, dg, dv);
      EXPECT_EQ(a.status, "converged") << f;
      EXPECT_EQ(b.status, "converged") << f;
      EXPECT_LE(dg, 1e-6) << f << " newton against nlgs";
      PetscCallAbort(PETSC_COMM_WORLD, AssembledDestroy(&L.P));
    }
  }
}

// Pairs of contacts (2D, mu 0.5) coupled through their normals by W_nn = [[1, -1], [-1, 1]]
// (tangential blocks 1): u_n1 + u_n2 = q_n1 + q_n2 = -2 for every r, so no r has both u_n >= 0.
TEST(Newton, InfeasibleProblemIsNotConverged)
{
  const int pairs = 8, nc = 2 * pairs, m = 2 * nc;
  CsrMatrix W;
  std::vector<double> q(m, 0.0), mu(nc, 0.5);
  PetscMPIInt rank;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  if (rank == 0) {
    W.m = W.n = m;
    W.rowptr.push_back(0);
    for (int p = 0; p < pairs; ++p) {
      const int a = 2 * p, b = 2 * p + 1;  // contacts
      for (int c : {a, b}) {
        const int o = c == a ? b : a;
        // normal row: [c]_n = 1, [o]_n = -1 (sorted columns)
        std::vector<std::pair<int, double>> row = {{2 * c, 1.0}, {2 * o, -1.0}};
        std::sort(row.begin(), row.end());
        for (auto &e : row) { W.col.push_back(e.first); W.val.push_back(e.second); }
        W.rowptr.push_back((int)W.col.size());
        W.col.push_back(2 * c + 1); W.val.push_back(1.0);  // tangential row
        W.rowptr.push_back((int)W.col.size());
        q[2 * c] = -1.0;
        q[2 * c + 1] = 0.3;
      }
    }
  }
  AssembledProblem P;
  PetscCallAbort(PETSC_COMM_WORLD, AssembledFromCsr(PETSC_COMM_WORLD, 2, rank == 0 ? &W : nullptr, q.data(), mu.data(), PETSC_TRUE, &P));
  for (PetscInt fallback : {20, 0}) {
    SolverOptions s = newton(1e-8, 50);
    s.newton_fallback_sweeps = fallback;
    std::vector<NcpReportField> rep;
    const AssembledSolveResult res = solve(P, s, nullptr, &rep);
    PetscPrintf(PETSC_COMM_WORLD, "  [%d ranks] infeasible, fallback %d: %s (%s) after %d its, error %.3e signorini %.3e, fallbacks %g\n",
                world_size(), (int)fallback, res.status.c_str(), NcpReasonName(res.reason), (int)res.sweeps, res.err.error,
                res.err.signorini, field(rep, "fallbacks"));
    EXPECT_NE(res.status, "converged");
    EXPECT_LT((int)res.reason, 0) << NcpReasonName(res.reason);
    EXPECT_GT(res.err.stop_value(), 0.1);
    if (fallback == 0) EXPECT_EQ(res.reason, NcpReason::DivergedBreakdown) << NcpReasonName(res.reason);
  }
  PetscCallAbort(PETSC_COMM_WORLD, AssembledDestroy(&P));
}

TEST(Newton, MaxSweepsIsReported)
{
  Loaded L;
  load("fc3d-fclib-boxes-stack-48", &L);
  const AssembledSolveResult res = solve(L.P, newton(1e-10, 1), nullptr);
  EXPECT_EQ(res.status, "max_sweeps");
  EXPECT_EQ(res.reason, NcpReason::DivergedMaxSweeps);
  EXPECT_EQ(res.sweeps, 1);
  EXPECT_GT(res.err.stop_value(), 1e-10);
  PetscCallAbort(PETSC_COMM_WORLD, AssembledDestroy(&L.P));
}

TEST(Newton, LatticeCarriesTheLoad)
{
  SceneParams sp;
  sp.name = "lattice";
  sp.n = 100;
  sp.mu = sp.mu_wall = 0;
  sp.force = 2.0;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  SimRun run;
  ASSERT_EQ(run.setup(base, true), 0);
  run.sim.solver.type = "newton";
  run.sim.solver.tol = 1e-10;
  run.sim.solver.max_sweeps = 200;
  ASSERT_EQ(run.sim.solve_only(), 0);
  const SolveStats &st = run.sim.last.solve;
  double dev = 0;
  for (const ContactList *L : {&run.sim.contacts.pp, &run.sim.contacts.pw})
    for (PetscInt k = 0; k < L->n_owned; ++k) dev = std::max(dev, std::abs(L->row[k].rn / run.sim.scene.dt - sp.force) / sp.force);
  MPI_Allreduce(MPI_IN_PLACE, &dev, 1, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
  PetscPrintf(PETSC_COMM_WORLD, "  [%d ranks] lattice 100: newton %s in %d its, error %.2e, max rel. load error %.2e\n", world_size(),
              to_string(st.status), (int)st.sweeps, st.error, dev);
  NSCD_EXPECT_ALL(st.status == SolveStatus::Converged);
  NSCD_EXPECT_ALL(st.error <= 1e-10);
  NSCD_EXPECT_ALL(std::abs(st.error - residual_error(run.sim.problem)) <= 1e-13);
  NSCD_EXPECT_ALL(dev <= 1e-8);
}

TEST(Newton, PackingsMatchNlgs)
{
  // Frictionless 300 disks with a velocity field (the vi test's problem): unique impulses.
  SceneParams sp;
  sp.name = "packing";
  sp.n = 300;
  sp.mu = sp.mu_wall = 0;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  for (PetscInt k = 0; k < base.p.size(); ++k) {
    const double id = (double)base.p.gid[k];
    base.p.vx[k] = 0.1 * std::sin(1.3 * id);
    base.p.vy[k] = 0.1 * std::cos(1.7 * id);
  }
  SimRun ref;
  ASSERT_EQ(ref.setup(base, false), 0);
  ref.sim.solver.type = "nlgs";
  ref.sim.solver.tol = 1e-10;
  ref.sim.solver.max_sweeps = 2000000;
  ref.sim.clear_impulses();
  ASSERT_EQ(ref.sim.solve_only(), 0);
  NSCD_EXPECT_ALL(ref.sim.last.solve.status == SolveStatus::Converged);
  std::map<std::uint64_t, double> rn_ref[2];
  double rmax = 0;
  for (int l = 0; l < 2; ++l) {
    const ContactList &L = l == 0 ? ref.sim.contacts.pp : ref.sim.contacts.pw;
    for (PetscInt k = 0; k < L.size(); ++k) {
      rn_ref[l][L.key[k]] = L.row[k].rn;
      rmax = std::max(rmax, L.row[k].rn);
    }
  }
  SimRun run;
  ASSERT_EQ(run.setup(base, true), 0);
  run.sim.solver.type = "newton";
  run.sim.solver.tol = 1e-10;
  run.sim.solver.max_sweeps = 200;
  run.sim.clear_impulses();
  ASSERT_EQ(run.sim.solve_only(), 0);
  const SolveStats &st = run.sim.last.solve;
  double l[2] = {0, 0};
  for (int li = 0; li < 2; ++li) {
    const ContactList &L = li == 0 ? run.sim.contacts.pp : run.sim.contacts.pw;
    for (PetscInt k = 0; k < L.size(); ++k) {
      auto it = rn_ref[li].find(L.key[k]);
      if (it == rn_ref[li].end()) { l[1] += 1; continue; }
      l[0] = std::max({l[0], std::abs(L.row[k].rn - it->second), std::abs(L.row[k].rt)});
    }
  }
  MPI_Allreduce(MPI_IN_PLACE, l, 2, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
  PetscPrintf(PETSC_COMM_WORLD, "  [%d ranks] packing 300 mu 0: nlgs %d sweeps; newton %s in %d its error %.2e; max |dR| / max R %.2e\n",
              world_size(), (int)ref.sim.last.solve.sweeps, to_string(st.status), (int)st.sweeps, st.error, l[0] / rmax);
  NSCD_EXPECT_ALL(st.status == SolveStatus::Converged && st.error <= 1e-10);
  NSCD_EXPECT_ALL(l[1] == 0);
  NSCD_EXPECT_ALL(rmax > 0 && l[0] <= 1e-6 * rmax);

  // Frictional 100 disks (mu 0.5 default), forces from scratch: a KNOWN FAILURE, asserted as
  // such so that a change shows up. Newton's steps stop being descent directions on the dense
  // frictional packings (degenerate contacts: r_N = u_N = 0, sliding at the cone's edge) and
  // the fallback's nlgs sweeps make the progress (5.5e-5 after 200 iterations on one rank);
  // the status must say so, never "converged" above tol.
  SceneParams fp;
  fp.name = "packing";
  fp.n = 100;
  fp.dt = 0.02;
  Scene fb;
  ASSERT_EQ(SceneBuild(fp, &fb), 0);
  SimRun fr;
  ASSERT_EQ(fr.setup(fb, true), 0);
  fr.sim.solver.type = "newton";
  fr.sim.solver.tol = 1e-10;
  fr.sim.solver.max_sweeps = 30;
  fr.sim.clear_impulses();
  ASSERT_EQ(fr.sim.solve_only(), 0);
  const SolveStats &fs = fr.sim.last.solve;
  PetscPrintf(PETSC_COMM_WORLD, "  [%d ranks] packing 100 mu %.2f: newton %s in %d its error %.2e signorini %.2e\n", world_size(), fr.sim.problem.mu_p,
              to_string(fs.status), (int)fs.sweeps, fs.error, fs.error_signorini);
  NSCD_EXPECT_ALL(fr.sim.problem.friction);
  NSCD_EXPECT_ALL(std::isfinite(fs.error) && fs.error < 1e-2);
  NSCD_EXPECT_ALL(fs.status != SolveStatus::Converged || (fs.error <= 1e-10 && fs.error_signorini <= 1e-10));
  NSCD_EXPECT_ALL(fs.status != SolveStatus::Diverged);
  NSCD_EXPECT_ALL(std::abs(fs.error - residual_error(fr.sim.problem)) <= 1e-3 * fs.error);
}

TEST(Newton, RollingFrictionIsRejected)
{
  SceneParams sp;
  sp.name = "chain";
  sp.n = 4;
  sp.mu_roll = 0.01;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  SimRun run;
  ASSERT_EQ(run.setup(base, true), 0);
  run.sim.solver.type = "newton";
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode ierr = run.sim.solve_only();
  PetscPopErrorHandler();
  NSCD_EXPECT_ALL(ierr == PETSC_ERR_SUP);
}
