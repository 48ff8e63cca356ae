// The assembled local problem (DESIGN.md section 3, ncp): find r with u = W r + q,
// r in K_mu, u_hat = u + mu ||u_T|| e_N in K_mu*, r . u_hat = 0, per contact, with W a
// distributed PETSc matrix (MATMPIAIJ, block size d = 2 or 3: the block rows are the
// contacts, components [N, T] or [N, T1, T2]), q a Vec (block size d) and mu a Vec (one
// entry per contact).
//
// Contacts are distributed by METIS k-way on W's block graph (two contacts are adjacent
// when their block of W is nonzero): the graph is gathered on rank 0, partitioned there
// (METIS_PartGraphKway, nparts = ranks; 1 rank: identity) and the problem is permuted to
// the partition. `original` keeps, for each owned contact, its index in the original
// (file) order, so solutions are written back in that order.
//
// Solvers behind one PetscFunctionList registry, option -cd_solver_type (the names of the
// particle engine):
//   nlgs    Gauss-Seidel inside a rank (fixed order of the owned contacts, newest local
//           values, previous sweep's ghost values), block-Jacobi across ranks, one ghost
//           update of r per sweep; each update is the exact single-contact solve
//           (solve_local_2d / solve_local_3d). Relaxation -cd_omega (default 1).
//   jacobi  every contact from the previous sweep's values, r <- omega r_loc +
//           (1 - omega) r; default omega = min(1, 1.5 / lambda_max(D^-1 W)) (D: block
//           diagonal of W, power iteration): linear block Jacobi needs omega < 2/lambda_max,
//           and a fixed 0.5 diverges on the boxes stack (lambda_max = 5.2).
//   Both sweep solvers are accelerated by Anderson mixing over the last -cd_anderson m
//   sweeps (default 20; 0: plain sweeps): x_k+1 = g(x_k) - dG gamma with gamma the least-
//   squares fit of f_k = g(x_k) - x_k by the last m differences dF of f (g = one sweep);
//   an accelerated step whose error exceeds 10 times the minimum is replaced by the plain
//   sweep and the history dropped. When the accelerated iterate's best error fails to
//   halve within max(100, 25 m) sweeps, a plain iterate is started from its best one and
//   both are swept (two sweeps per iteration, all counted in `sweeps`) until one is 10
//   times ahead; the loser is dropped (on a dense frictional packing, where the
//   acceleration stagnates, this costs at most 1.3% more sweeps than plain). The plain
//   sweeps converge linearly at a rate set by lambda_min of D^-1 W on its range: on the
//   boxes stack (two rocking modes of the 12-box column, W eigenvalues 0.018 and 0.024
//   against diagonal blocks 100-935, lambda_min(D^-1 W) = 4.3e-5) nlgs needs 1.5e5 sweeps
//   and jacobi 8.3e5 for 1e-6; accelerated, 0.9e3-1.7e3 and 0.8e3-2.8e3 on 1-4 ranks
//   (docs/results.md).
//   apgd    accelerated projected gradient (Mazhar, Tasora, Negrut, ACM TOG 2015) with
//           adaptive (gradient) restart and the best iterate returned; step 1/L with L
//           from -cd_apgd_power_its power iterations on W (times 1.05). The gradient is
//           the de Saxce map W y + q + mu ||u_T(y)|| e_N, so fixed points are solutions
//           of the Coulomb problem (not of its convex relaxation).
//   vi      PETSc SNESVI (vinewtonrsls) on the FRICTIONLESS LCP
//           0 <= r_n  _|_  W_nn r_n + q_n >= 0 (r_T = 0, tangential ignored): a reference
//           only; its status is judged on the LCP residual (error_lcp). SNES options
//           take the prefix -cd_vi_ (e.g. -cd_vi_snes_monitor).
// All stop when ||F|| / ||q|| <= -cd_tol (default 1e-8), checked after every sweep, or
// after -cd_max_sweeps (default 10000) sweeps, and report "diverged" when the error is
// NaN/Inf or grows by more than -cd_divergence_factor (1e6) over its minimum.
#pragma once
#include <petscmat.h>
#include <petscvec.h>

#include <string>
#include <vector>

namespace nscd {

struct AssembledProblem {
  MPI_Comm comm = MPI_COMM_NULL;
  PetscInt dim = 0;         // 2 or 3
  PetscInt n_contacts = 0;  // global
  PetscInt cstart = 0, cend = 0;  // owned contacts, in the (partitioned) numbering
  Mat W = nullptr;          // MATMPIAIJ, rows/columns = contacts * dim
  Vec q = nullptr;          // block size dim
  Vec mu = nullptr;         // one entry per contact
  std::vector<PetscInt> original;  // original index of each owned contact
  PetscInt edge_cut = 0;    // METIS edge cut of the contact graph (0 on 1 rank)
  PetscInt n_ghost = 0;     // foreign contacts coupled to this rank's contacts (set by partition)
  PetscInt n_owned() const { return cend - cstart; }
};

// Compressed sparse rows with sorted columns.
struct CsrMatrix {
  int m = 0, n = 0;
  std::vector<int> rowptr, col;
  std::vector<double> val;
  int nnz() const { return rowptr.empty() ? 0 : rowptr.back(); }
};

// Builds the problem from one held on rank 0: W (rows and columns = contacts * dim), q
// (contacts * dim) and mu (contacts); W is null on the other ranks, and on rank 0 when
// there is no consistent problem (then every rank fails). With partition = PETSC_TRUE
// (and more than one rank) the contacts are partitioned by METIS; else contiguous blocks
// of contacts in their order. Collective. (io/fclib.hpp: assembled_from_fclib.)
PetscErrorCode assembled_from_csr(MPI_Comm comm, PetscInt dim, const CsrMatrix *W, const double *q, const double *mu,
                                  PetscBool partition, AssembledProblem *P);
// Repartitions P with METIS k-way on its block graph (gathered on rank 0) and permutes
// W, q, mu and original. One rank: identity.
PetscErrorCode assembled_partition_metis(AssembledProblem *P);
PetscErrorCode assembled_destroy(AssembledProblem *P);

// Vecs laid out like q (block size dim).
PetscErrorCode assembled_create_vecs(const AssembledProblem &P, Vec *r, Vec *u);
// The values of x (laid out like q, or like mu with bs = 1) in the original contact order,
// on rank 0 (out is left empty on the other ranks). Collective.
PetscErrorCode assembled_gather_original(const AssembledProblem &P, Vec x, std::vector<double> *out);

// The inverse: x (laid out like q, or like mu) receives the values of in (original contact
// order, significant on rank 0 only, bs values per contact). Collective.
PetscErrorCode assembled_scatter_original(const AssembledProblem &P, const std::vector<double> &in, Vec x);

// The error measure of DESIGN.md section 1.
struct NcpError {
  double error = 0;          // ||F|| / ||q||
  double error_siconos = 0;  // ||F|| / max(||q||, ||r||, ||u||)
  // ||min(r_n, u_n)|| / ||q||: Signorini's complementarity alone. The natural map of the
  // de Saxce form is blinded by a large mu (an open contact penetrating at u_n costs only
  // ~|u_n| / mu in F), this term is not: a solve converges only when both are <= tol.
  double signorini = 0;
  double norm_F = 0, norm_q = 0, norm_r = 0, norm_u = 0;
  double stop_value() const { return error > signorini ? error : signorini; }
};
// u = W r + q (MatMult). Collective.
PetscErrorCode assembled_compute_u(const AssembledProblem &P, Vec r, Vec u);
// Natural-map error of r (u recomputed from W r + q). Collective.
PetscErrorCode assembled_error(const AssembledProblem &P, Vec r, NcpError *e);
// ||min(r_n, u_n)|| / ||q|| with u = W r + q: the frictionless LCP residual (also counts
// a nonzero r_T). Collective.
PetscErrorCode assembled_error_lcp(const AssembledProblem &P, Vec r, double *e);

struct AssembledSolveSettings {
  std::string type = "nlgs";
  double tol = 1e-8;
  PetscInt max_sweeps = 10000;
  double omega = -1;  // <= 0: the solver's default (nlgs 1, jacobi 1.5 / lambda_max(D^-1 W))
  double boundary_omega = -1;  // nlgs, contacts coupled to another rank (<= 0: automatic)
  PetscInt power_its = 20;
  PetscInt s_every = 0;    // apgd: de Saxce term frozen for this many iterations (0: every iteration)
  PetscInt anderson = 20;  // nlgs, jacobi: Anderson acceleration over the last m sweeps (0: plain sweeps)
  double divergence_factor = 1e6;   // error > factor * its minimum (or NaN/Inf): diverged
  PetscBool monitor = PETSC_FALSE;  // -cd_monitor: error per sweep on stdout
};

struct AssembledSolveResult {
  std::string solver;
  std::string status;  // converged, diverged, max_sweeps
  PetscInt sweeps = 0;
  NcpError err;            // of the returned r, with the problem's mu
  double error_lcp = -1;   // vi only: the frictionless LCP residual it was judged on
  bool frictionless = false;
  double time = 0;         // seconds of the solve (wall, max over ranks)
  double omega = 0;        // relaxation used (nlgs, jacobi)
  double boundary_omega = 0;      // nlgs: relaxation of the contacts coupled to another rank
  PetscInt boundary_contacts = 0; // nlgs: how many contacts are coupled to another rank
  PetscInt anderson = 0;          // nlgs, jacobi: Anderson window used (0: plain sweeps)
  PetscInt anderson_restarts = 0; // accelerated steps rejected (replaced by the plain sweep)
  PetscInt anderson_races = 0;     // plain iterates raced against a stagnant accelerated one
  PetscInt anderson_off_sweep = -1; // sweep at which a plain iterate won a race (-1: never)
};

// Solver: r in (initial guess) / out (solution), u out (W r + q).
using AssembledSolverFn = PetscErrorCode (*)(const AssembledProblem &P, const AssembledSolveSettings &s,
                                             Vec r, Vec u, AssembledSolveResult *res);
PetscErrorCode assembled_solver_register(const char name[], AssembledSolverFn fn);
PetscErrorCode assembled_solver_register_all();
// Whether name is a registered solver (registers the built-in ones first).
PetscErrorCode assembled_solver_exists(const char name[], PetscBool *found);
// Reads -cd_solver_type, -cd_tol, -cd_max_sweeps, -cd_omega, -cd_nlgs_boundary_omega,
// -cd_apgd_power_its, -cd_anderson, -cd_divergence_factor, -cd_monitor (PetscOptionsBegin with prefix
// "cd_", so -help lists them); an unknown solver or a value out of range is an error.
PetscErrorCode assembled_settings_from_options(MPI_Comm comm, AssembledSolveSettings *s);
// Runs the solver s.type (an unknown name is a PETSc error PETSC_ERR_ARG_UNKNOWN_TYPE).
PetscErrorCode assembled_solve(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r,
                               Vec u, AssembledSolveResult *res);

} // namespace nscd
