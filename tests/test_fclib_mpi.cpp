// FCLIB reader/writer, the assembled problem (METIS partition, permutation) and its
// solvers on the four FCLIB test problems (tests/data/fclib/README.md), at 1-4 ranks.
//
// Every solution is judged by a residual recomputed here, independently of the library:
// dense W from the file (original order), u = W r + q, and the natural map with this
// file's own cone projection (spectral formula of the second-order cone).
//
// nlgs and jacobi on fc3d-fclib-boxes-stack-48 (hyperstatic: 4 contacts per box face, W
// has 72 zero eigenvalues of 144): the exact local solve is not the limit (its residual is
// round-off on every update). The plain sweeps converge linearly, but slowly: the
// 12-box column has two rocking modes (W eigenvalues 0.018 and 0.024 against diagonal
// blocks 100-935; lambda_min of D^-1 W on its range 4.3e-5), so nlgs needs ~1.5e5 sweeps
// and jacobi ~8.3e5 for 1e-6. With the default Anderson acceleration (-cd_anderson 20) both
// reach 1e-6 in about 800-2800 sweeps on 1-4 ranks; the plain sweeps (anderson 0) are
// kept below as known failures, so a change of either shows up.
//
// Known failures (asserted as such, so a change of behaviour shows up):
//  * plain (anderson 0) nlgs and jacobi on the boxes stack: error 3.5e-4 and 1.1e-3
//    after 3000 sweeps (2.7e-4 and 3.8e-4 after 10000);
//  * vi is a frictionless reference (2D files with mu = 0 only); on the 3D files W_nn
//    is singular (rank-deficient stacks) and the LU of the reduced system fails.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <string>
#include <unistd.h>
#include <vector>

#include "nscd/ncp/assembled.hpp"
#include "nscd/io/fclib.hpp"
#include "nscd_test.hpp"

namespace {

const char *kFiles[] = {"fc2d-siconos-problem00031", "fc2d-siconos-problem00071", "fc3d-fclib-boxes-stack-48",
                        "fc3d-lmgc90-periobox-60"};

std::string path_of(const std::string &name) { return nscd_test::shared_data("fclib/" + name + ".hdf5"); }

int rank_of(MPI_Comm comm = PETSC_COMM_WORLD)
{
  int r;
  MPI_Comm_rank(comm, &r);
  return r;
}

std::string tmp_path(const std::string &tag)
{
  const char *b = std::getenv("NSCD_BINARY_DIR");
  return std::string(b ? b : "/tmp") + "/test_fclib_" + tag + "_" + std::to_string(getpid()) + ".hdf5";
}

// ---- independent residual ----
// Projection on the second-order cone {||t|| <= mu n} by the spectral decomposition of the
// scaled cone {||t'|| <= n'} with t' = t, n' = mu n (written independently of local*.hpp).
void soc_project(int d, double mu, const double *x, double *p)
{
  if (mu == 0) {  // the half line {t = 0, n >= 0}
    p[0] = std::max(0.0, x[0]);
    for (int a = 1; a < d; ++a) p[a] = 0;
    return;
  }
  double tn = 0;
  for (int a = 1; a < d; ++a) tn += x[a] * x[a];
  tn = std::sqrt(tn);
  // circular cone of half-angle atan(mu): inside, polar, or the nearest point of the
  // boundary ray in the (n, ||t||) half-plane
  const double n = x[0];
  if (tn <= mu * n) {
    for (int a = 0; a < d; ++a) p[a] = x[a];
    return;
  }
  if (mu * tn <= -n) {
    for (int a = 0; a < d; ++a) p[a] = 0;
    return;
  }
  // project onto the ray (cos, sin) of the cone's surface in the (n, ||t||) plane
  const double c = 1 / std::sqrt(1 + mu * mu), s = mu * c;
  const double len = n * c + tn * s;
  p[0] = len * c;
  for (int a = 1; a < d; ++a) p[a] = x[a] / tn * len * s;
}

struct Dense {
  int m = 0;
  std::vector<double> A;  // row-major
};

Dense dense_of(const nscd::FclibLocal &p)
{
  Dense D;
  D.m = p.W.m;
  D.A.assign((size_t)D.m * D.m, 0.0);
  const nscd::FclibMatrix &W = p.W;
  if (W.nz == -2) {
    for (int r = 0; r < W.m; ++r)
      for (int k = W.p[r]; k < W.p[r + 1]; ++k) D.A[(size_t)r * D.m + W.i[k]] += W.x[k];
  } else if (W.nz == -1) {
    for (int c = 0; c < W.n; ++c)
      for (int k = W.p[c]; k < W.p[c + 1]; ++k) D.A[(size_t)W.i[k] * D.m + c] += W.x[k];
  } else {
    for (int k = 0; k < W.nz; ++k) D.A[(size_t)W.i[k] * D.m + W.p[k]] += W.x[k];
  }
  return D;
}

// ||F|| / ||q|| with F_c = r_c - P_K(r_c - (u_c + mu ||u_cT|| e_N)), u = W r + q.
double independent_error(const nscd::FclibLocal &p, const std::vector<double> &r, bool frictionless = false)
{
  const Dense D = dense_of(p);
  const int d = p.spacedim, m = D.m;
  double F2 = 0, q2 = 0;
  for (int c = 0; c < m / d; ++c) {
    const double mu = frictionless ? 0.0 : p.mu[c];
    double u[3], x[3], pr[3];
    for (int a = 0; a < d; ++a) {
      const int row = c * d + a;
      double s = p.q[row];
      for (int j = 0; j < m; ++j) s += D.A[(size_t)row * m + j] * r[j];
      u[a] = s;
      q2 += p.q[row] * p.q[row];
    }
    double ut = 0;
    for (int a = 1; a < d; ++a) ut += u[a] * u[a];
    ut = std::sqrt(ut);
    for (int a = 0; a < d; ++a) x[a] = r[c * d + a] - u[a] - (a == 0 ? mu * ut : 0.0);
    soc_project(d, mu, x, pr);
    for (int a = 0; a < d; ++a) F2 += (r[c * d + a] - pr[a]) * (r[c * d + a] - pr[a]);
  }
  return std::sqrt(F2) / std::sqrt(q2);
}

// ---- reader against h5dump ----

TEST(FclibRead, MatchesH5dump)
{
  nscd::FclibLocal p;
  const std::string msg = nscd::fclib_read_local(path_of("fc2d-siconos-problem00031"), p);
  ASSERT_TRUE(nscd_test::all_ranks(msg.empty())) << msg;
  // values as printed by h5dump -d ... tests/data/fclib/fc2d-siconos-problem00031.hdf5
  EXPECT_EQ(p.spacedim, 2);
  EXPECT_EQ(p.W.m, 22);
  EXPECT_EQ(p.W.n, 22);
  EXPECT_EQ(p.W.nz, -2);
  EXPECT_EQ(p.W.nzmax, 60);
  ASSERT_EQ(p.W.p.size(), 23u);
  ASSERT_EQ(p.W.i.size(), 60u);
  ASSERT_EQ(p.W.x.size(), 60u);
  const int p0[] = {0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 28, 32, 36, 40, 44, 48, 50, 52, 56, 60};
  for (int k = 0; k < 23; ++k) EXPECT_EQ(p.W.p[k], p0[k]) << k;
  const int i0[] = {0, 1, 0, 1, 2, 3, 2, 3, 4, 5, 4, 5, 6, 7, 6, 7, 8, 9, 8, 9, 10, 11, 10, 11, 12, 13, 20, 21};
  for (int k = 0; k < 28; ++k) EXPECT_EQ(p.W.i[k], i0[k]) << k;
  EXPECT_NEAR(p.W.x[0], 0.443592, 1e-6);
  EXPECT_NEAR(p.W.x[1], -1.0842e-18, 1e-22);
  EXPECT_NEAR(p.W.x[3], 1.33078, 1e-5);
  EXPECT_NEAR(p.W.x[26], -0.19214, 1e-5);
  EXPECT_NEAR(p.W.x[59], 1.32101, 1e-5);
  ASSERT_EQ(p.q.size(), 22u);
  EXPECT_NEAR(p.q[10], 0.0495952, 1e-7);
  EXPECT_NEAR(p.q[11], -0.000488562, 1e-9);
  EXPECT_NEAR(p.q[21], 2.24165e-07, 1e-12);
  ASSERT_EQ(p.mu.size(), 11u);
  for (double v : p.mu) EXPECT_EQ(v, 0.9);
  EXPECT_NE(p.description.find("FrictionContactProblem00031"), std::string::npos) << p.description;
  EXPECT_EQ(p.contacts(), 11);
  // sizes of the other files (h5dump -H)
  struct { const char *f; int d, m, nnz; } sizes[] = {{"fc2d-siconos-problem00071", 2, 178, 1140},
                                                      {"fc3d-fclib-boxes-stack-48", 3, 144, 4896},
                                                      {"fc3d-lmgc90-periobox-60", 3, 180, 9576}};
  for (auto &s : sizes) {
    nscd::FclibLocal o;
    EXPECT_EQ(nscd::fclib_read_local(path_of(s.f), o), "");
    EXPECT_EQ(o.spacedim, s.d) << s.f;
    EXPECT_EQ(o.W.m, s.m) << s.f;
    EXPECT_EQ(o.W.nzmax, s.nnz) << s.f;
    EXPECT_EQ(nscd::fclib_to_csr(o.W).nnz(), s.nnz) << s.f;
    EXPECT_EQ((int)o.mu.size(), s.m / s.d) << s.f;
  }
}

TEST(FclibRead, BadFilesGiveMessages)
{
  nscd::FclibLocal p;
  std::string m = nscd::fclib_read_local("/nonexistent/x.hdf5", p);
  EXPECT_NE(m.find("cannot open"), std::string::npos) << m;
  // a text file
  m = nscd::fclib_read_local(nscd_test::shared_data("fclib/README.md"), p);
  EXPECT_NE(m.find("not an HDF5 file"), std::string::npos) << m;
  // an HDF5 file without /fclib_local, and an inconsistent one (written by rank 0)
  bool ok = true;
  if (rank_of() == 0) {
    nscd::FclibLocal good;
    EXPECT_EQ(nscd::fclib_read_local(path_of("fc2d-siconos-problem00031"), good), "");
    good.mu.pop_back();
    const std::string t = tmp_path("bad");
    EXPECT_NE(nscd::fclib_write_local(t, good, nullptr), "");  // refused
    good.mu.push_back(0.9);
    good.W.i[5] = 99;  // column out of range
    EXPECT_NE(nscd::fclib_write_local(t, good, nullptr), "");
    ok = nscd::fclib_check(good).find("out of range") != std::string::npos;
    std::remove(t.c_str());
  }
  EXPECT_TRUE(nscd_test::all_ranks(ok));
}

// ---- round trip in all three layouts ----

TEST(FclibWrite, RoundTripAllLayouts)
{
  bool ok = true;
  if (rank_of() == 0) {
    for (const char *f : {"fc2d-siconos-problem00031", "fc3d-fclib-boxes-stack-48"}) {
      nscd::FclibLocal p;
      ASSERT_EQ(nscd::fclib_read_local(path_of(f), p), "");
      const nscd::CsrMatrix csr = nscd::fclib_to_csr(p.W);
      for (int layout : {-2, -1, 0}) {
        nscd::FclibLocal w = p;
        if (layout != -2) w.W = nscd::fclib_from_csr(csr, layout);
        nscd::FclibSolution sol;
        sol.r.assign(p.q.size(), 0.0);
        sol.u = p.q;
        for (size_t k = 0; k < sol.r.size(); ++k) sol.r[k] = 0.5 * k;
        const std::string t = tmp_path("rt" + std::to_string(layout + 2));
        ASSERT_EQ(nscd::fclib_write_local(t, w, &sol), "");
        nscd::FclibLocal back;
        nscd::FclibSolution sback;
        ASSERT_EQ(nscd::fclib_read_local(t, back, &sback), "");
        std::remove(t.c_str());
        EXPECT_EQ(back.spacedim, w.spacedim);
        EXPECT_EQ(back.W.m, w.W.m);
        EXPECT_EQ(back.W.n, w.W.n);
        EXPECT_EQ(back.W.nz, w.W.nz);
        EXPECT_EQ(back.W.nzmax, w.W.nzmax);
        EXPECT_EQ(back.W.p, w.W.p);
        EXPECT_EQ(back.W.i, w.W.i);
        EXPECT_EQ(back.W.x, w.W.x);
        EXPECT_EQ(back.q, w.q);
        EXPECT_EQ(back.mu, w.mu);
        EXPECT_EQ(back.title, w.title);
        EXPECT_EQ(back.description, w.description);
        EXPECT_EQ(sback.r, sol.r);
        EXPECT_EQ(sback.u, sol.u);
        // the same matrix whatever the layout
        const nscd::CsrMatrix c2 = nscd::fclib_to_csr(back.W);
        EXPECT_EQ(c2.rowptr, csr.rowptr) << f << " layout " << layout;
        EXPECT_EQ(c2.col, csr.col);
        EXPECT_EQ(c2.val, csr.val);
        ok = ok && !::testing::Test::HasFailure();
      }
    }
  }
  EXPECT_TRUE(nscd_test::all_ranks(ok));
}

// ---- assembled problem ----

struct Loaded {
  nscd::FclibLocal p;  // every rank reads the file (small) for the independent checks
  nscd::AssembledProblem P;
};

void load(const std::string &name, Loaded *L, bool frictionless = false)
{
  ASSERT_EQ(nscd::fclib_read_local(path_of(name), L->p), "");
  if (frictionless) std::fill(L->p.mu.begin(), L->p.mu.end(), 0.0);
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledFromFclib(PETSC_COMM_WORLD, &L->p, PETSC_TRUE, &L->P));
}

TEST(Assembled, PartitionIsAPermutation)
{
  for (const char *f : kFiles) {
    Loaded L;
    load(f, &L);
    nscd::AssembledProblem &P = L.P;
    EXPECT_EQ(P.n_contacts, L.p.contacts());
    EXPECT_EQ(P.dim, L.p.spacedim);
    PetscInt bs;
    PetscCallAbort(PETSC_COMM_WORLD, MatGetBlockSize(P.W, &bs));
    PetscInt total = P.n_owned(), gtotal;
    MPI_Allreduce(&total, &gtotal, 1, MPIU_INT, MPI_SUM, PETSC_COMM_WORLD);
    EXPECT_EQ(gtotal, P.n_contacts);
    // q and mu gathered back in the original order are the file's
    std::vector<double> q, mu;
    PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledGatherOriginal(P, P.q, &q));
    PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledGatherOriginal(P, P.mu, &mu));
    bool ok = true;
    if (rank_of() == 0) ok = q == L.p.q && mu == L.p.mu;
    EXPECT_TRUE(nscd_test::all_ranks(ok)) << f;
    // and scattering the file's q into the partitioned layout gives P.q
    {
      Vec x;
      PetscCallAbort(PETSC_COMM_WORLD, VecDuplicate(P.q, &x));
      PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledScatterOriginal(P, L.p.q, x));
      PetscBool eq;
      PetscCallAbort(PETSC_COMM_WORLD, VecEqual(x, P.q, &eq));
      EXPECT_TRUE(eq) << f;
      PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&x));
    }
    // original is a permutation of the contacts
    {
      std::vector<int> hit(P.n_contacts, 0), all(P.n_contacts, 0);
      for (PetscInt c = 0; c < P.n_owned(); ++c) hit[P.original[c]]++;
      MPI_Allreduce(hit.data(), all.data(), (int)P.n_contacts, MPI_INT, MPI_SUM, PETSC_COMM_WORLD);
      EXPECT_TRUE(std::all_of(all.begin(), all.end(), [](int h) { return h == 1; })) << f;
    }
    // W' = P W P^T: check every owned row against the dense original
    const Dense D = dense_of(L.p);
    PetscInt rstart, rend;
    PetscCallAbort(PETSC_COMM_WORLD, MatGetOwnershipRange(P.W, &rstart, &rend));
    // original index of every global (new) contact
    std::vector<int> orig_new(P.n_contacts, 0), mine(P.n_contacts, 0);
    for (PetscInt c = 0; c < P.n_owned(); ++c) mine[P.cstart + c] = (int)P.original[c];
    MPI_Allreduce(mine.data(), orig_new.data(), (int)P.n_contacts, MPI_INT, MPI_SUM, PETSC_COMM_WORLD);
    // every entry of W' equals W at the original (row, column), and no entry is lost
    const nscd::CsrMatrix csr = nscd::fclib_to_csr(L.p.W);
    double maxdiff = 0;
    int lost = 0;
    const int d = (int)P.dim;
    for (PetscInt row = rstart; row < rend; ++row) {
      PetscInt nc;
      const PetscInt *cols;
      const PetscScalar *vals;
      PetscCallAbort(PETSC_COMM_WORLD, MatGetRow(P.W, row, &nc, &cols, &vals));
      const int orow = orig_new[row / d] * d + (int)(row % d);
      for (PetscInt k = 0; k < nc; ++k) {
        const int ocol = orig_new[cols[k] / d] * d + (int)(cols[k] % d);
        maxdiff = std::max(maxdiff, std::abs(vals[k] - D.A[(size_t)orow * D.m + ocol]));
      }
      lost += std::abs((int)nc - (csr.rowptr[orow + 1] - csr.rowptr[orow]));
      PetscCallAbort(PETSC_COMM_WORLD, MatRestoreRow(P.W, row, &nc, &cols, &vals));
    }
    if (!(maxdiff == 0 && lost == 0))
      std::fprintf(stderr, "rank %d %s: W entries differ by %g, %d entries lost\n", rank_of(), f, maxdiff, lost);
    EXPECT_TRUE(nscd_test::all_ranks(maxdiff == 0 && lost == 0)) << f;
    EXPECT_TRUE(nscd_test::all_ranks(bs == P.dim)) << "block size " << bs;
    PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledDestroy(&P));
  }
}

// ---- solvers ----

struct Case {
  const char *file;
  const char *solver;
  double tol;
  bool expect_converged;  // false: known failure (see the header), error must stay below stall
  double stall = 0;
  int anderson = -1;      // nlgs, jacobi: Anderson window (-1: the library's default)
  int max_sweeps = 10000;
};

const Case kCases[] = {
  {"fc2d-siconos-problem00031", "nlgs", 1e-8, true},
  {"fc2d-siconos-problem00031", "jacobi", 1e-8, true},
  {"fc2d-siconos-problem00031", "apgd", 1e-8, true},
  {"fc2d-siconos-problem00071", "nlgs", 1e-8, true},
  {"fc2d-siconos-problem00071", "jacobi", 1e-8, true},
  {"fc2d-siconos-problem00071", "apgd", 1e-8, true},
  {"fc3d-fclib-boxes-stack-48", "nlgs", 1e-6, true},
  {"fc3d-fclib-boxes-stack-48", "jacobi", 1e-6, true},
  {"fc3d-fclib-boxes-stack-48", "apgd", 1e-6, true},
  {"fc3d-lmgc90-periobox-60", "nlgs", 1e-6, true},
  {"fc3d-lmgc90-periobox-60", "jacobi", 1e-6, true},
  {"fc3d-lmgc90-periobox-60", "apgd", 1e-6, true},
  // plain sweeps: the slow linear rate on the boxes stack (see the header); 3000 sweeps
  // (error 3.5e-4 and 1.1e-3) keep the test short on 4 oversubscribed ranks
  {"fc3d-fclib-boxes-stack-48", "nlgs", 1e-6, false, 1e-3, 0, 3000},
  {"fc3d-fclib-boxes-stack-48", "jacobi", 1e-6, false, 2e-3, 0, 3000},
  // plain nlgs where it does converge: the 2D files and the periobox
  {"fc2d-siconos-problem00071", "nlgs", 1e-8, true, 0, 0},
  {"fc3d-lmgc90-periobox-60", "nlgs", 1e-6, true, 0, 0},
};

void run_case(const Case &c, bool frictionless)
{
  Loaded L;
  load(c.file, &L, frictionless);
  // nscd-solve's settings: nlgs and jacobi accelerated unless anderson == 0
  nscd::SolverOptions s = nscd_test::nscd_solve_settings(c.tol, c.max_sweeps);
  const bool sweep = std::string(c.solver) == "nlgs" || std::string(c.solver) == "jacobi";
  s.type = sweep && c.anderson != 0 ? "anderson" : c.solver;
  s.npc_type = c.solver;
  if (c.anderson > 0) s.anderson_m = c.anderson;
  Vec r, u;
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledCreateVecs(L.P, &r, &u));
  nscd::AssembledSolveResult res;
  PetscCallAbort(PETSC_COMM_WORLD, nscd::NcpSolveAssembled(L.P, s, r, u, &res));
  std::vector<double> rg, ug;
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledGatherOriginal(L.P, r, &rg));
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledGatherOriginal(L.P, u, &ug));
  double indep = 0, udiff = 0, perturbed = 0;
  if (rank_of() == 0) {
    indep = independent_error(L.p, rg, frictionless);
    // the measure is not blind: a perturbed solution fails it
    std::vector<double> rp = rg;
    double rmax = 0;
    for (double v : rg) rmax = std::max(rmax, std::abs(v));
    rp[0] += 1e-2 * (1 + rmax);
    perturbed = independent_error(L.p, rp, frictionless);
    // the returned u is W r + q
    const Dense D = dense_of(L.p);
    for (int i = 0; i < D.m; ++i) {
      double s2 = L.p.q[i];
      for (int j = 0; j < D.m; ++j) s2 += D.A[(size_t)i * D.m + j] * rg[j];
      udiff = std::max(udiff, std::abs(s2 - ug[i]));
    }
    double scale = 0;
    for (int i = 0; i < D.m; ++i) scale = std::max({scale, std::abs(ug[i]), std::abs(L.p.q[i])});
    udiff /= scale > 0 ? scale : 1.0;
  }
  MPI_Bcast(&indep, 1, MPI_DOUBLE, 0, PETSC_COMM_WORLD);
  MPI_Bcast(&udiff, 1, MPI_DOUBLE, 0, PETSC_COMM_WORLD);
  MPI_Bcast(&perturbed, 1, MPI_DOUBLE, 0, PETSC_COMM_WORLD);
  EXPECT_GT(perturbed, 100 * c.tol) << "independent error blind to a perturbation";
  const int size = nscd_test::world_size();
  PetscCallAbort(PETSC_COMM_WORLD, PetscPrintf(PETSC_COMM_WORLD,
                                               "  [%d ranks] %-26s %-6s%s anderson %2d (races %d) sweeps %6d status %-10s "
                                               "error %.3e (independent %.3e) time %.3fs\n",
                                               size, c.file, c.solver, frictionless ? " mu=0" : "",
                                               s.type == "anderson" ? (int)s.anderson_m : 0, -1, (int)res.sweeps,
                                               res.status.c_str(), res.err.error, indep, res.time));
  // the library's error agrees with the independent one
  EXPECT_NEAR(res.err.error, indep, 1e-9 + 1e-6 * indep) << c.file << " " << c.solver;
  EXPECT_LT(udiff, 1e-10) << "u != W r + q";
  if (c.expect_converged) {
    EXPECT_EQ(res.status, "converged") << c.file << " " << c.solver;
    EXPECT_LE(indep, c.tol * 1.0001) << c.file << " " << c.solver;
  } else {
    EXPECT_NE(res.status, "diverged") << c.file << " " << c.solver;
    EXPECT_LE(indep, c.stall) << c.file << " " << c.solver;
  }
  if (frictionless && std::string(c.solver) == "vi") {
    EXPECT_TRUE(res.frictionless);
    EXPECT_LE(res.error_lcp, c.tol * 1.0001);
  }
  PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&r));
  PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&u));
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledDestroy(&L.P));
}

void PrintTo(const Case &c, std::ostream *os)
{
  *os << c.file << " " << c.solver << " tol " << c.tol << " anderson " << c.anderson;
}

class Solvers : public ::testing::TestWithParam<Case> {};

TEST_P(Solvers, ReachTolerance) { run_case(GetParam(), false); }

INSTANTIATE_TEST_SUITE_P(Fclib, Solvers, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<Case> &i) {
                           std::string n = std::string(i.param.file).substr(0, 9) + "_" +
                                           std::to_string(i.index) + "_" + i.param.solver +
                                           (i.param.anderson == 0 ? "_plain" : "");
                           for (char &ch : n)
                             if (!isalnum((unsigned char)ch)) ch = '_';
                           return n;
                         });

// vi: SNESVI on the frictionless LCP of the 2D files (mu set to 0); the independent error
// with mu = 0 is the LCP residual ||min(r_n, u_n)|| / ||q|| (r_T = 0).
TEST(SolversVI, FrictionlessLCP2D)
{
  for (const char *f : {"fc2d-siconos-problem00031", "fc2d-siconos-problem00071"}) {
    run_case(Case{f, "vi", 1e-8, true}, true);
    // the frictional solvers on the same frictionless problem agree with vi
    run_case(Case{f, "nlgs", 1e-8, true}, true);
  }
}

TEST(SolverStatus, DivergenceAndMaxSweepsAreReported)
{
  Loaded L;
  load("fc2d-siconos-problem00071", &L);
  Vec r, u;
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledCreateVecs(L.P, &r, &u));
  nscd::SolverOptions s = nscd_test::nscd_solve_settings(1e-8, 5000);
  nscd::AssembledSolveResult res;
  s.type = "jacobi";  // plain (Anderson mixing, like GMRES, would still converge)
  s.omega = 1.9;      // over-relaxed plain Jacobi on a coupled problem blows up
  PetscCallAbort(PETSC_COMM_WORLD, nscd::NcpSolveAssembled(L.P, s, r, u, &res));
  EXPECT_EQ(res.status, "diverged");
  EXPECT_TRUE(res.reason == nscd::NcpReason::DivergedGrowth || res.reason == nscd::NcpReason::DivergedNanOrInf) << nscd::NcpReasonName(res.reason);
  PetscCallAbort(PETSC_COMM_WORLD, VecSet(r, 0));
  s = nscd_test::nscd_solve_settings(1e-8, 3);
  PetscCallAbort(PETSC_COMM_WORLD, nscd::NcpSolveAssembled(L.P, s, r, u, &res));
  EXPECT_EQ(res.status, "max_sweeps");
  EXPECT_TRUE(res.reason == nscd::NcpReason::DivergedMaxSweeps);
  EXPECT_EQ(res.sweeps, 3);
  std::vector<std::string> names;
  PetscCallAbort(PETSC_COMM_WORLD, nscd::NcpSolverTypeNames(&names));
  EXPECT_TRUE(std::find(names.begin(), names.end(), "nosuch") == names.end());
  PetscBool particle, assembled;
  PetscCallAbort(PETSC_COMM_WORLD, nscd::NcpSolverTypeSupports("apgd", &particle, &assembled));
  EXPECT_TRUE(particle && assembled);
  PetscCallAbort(PETSC_COMM_WORLD, nscd::NcpSolverTypeSupports("mixed", &particle, &assembled));
  EXPECT_TRUE(particle && !assembled);
  PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&r));
  PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&u));
  PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledDestroy(&L.P));
}

} // namespace
