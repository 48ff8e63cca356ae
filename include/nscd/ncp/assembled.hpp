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
// Its solvers are the types of the NCP solver object (solver.hpp) on this realisation:
// nlgs and jacobi (impls/nlgs/assembled.cpp), apgd, vi, and anderson around nlgs or jacobi.
#pragma once
#include "nscd/ncp/ncp.hpp"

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
// of contacts in their order. Collective. (io/fclib.hpp: AssembledFromFclib.)
PetscErrorCode AssembledFromCsr(MPI_Comm comm, PetscInt dim, const CsrMatrix *W, const double *q, const double *mu,
                                  PetscBool partition, AssembledProblem *P);
// Repartitions P with METIS k-way on its block graph (gathered on rank 0) and permutes
// W, q, mu and original. One rank: identity.
PetscErrorCode AssembledPartitionMetis(AssembledProblem *P);
PetscErrorCode AssembledDestroy(AssembledProblem *P);

// Vecs laid out like q (block size dim).
PetscErrorCode AssembledCreateVecs(const AssembledProblem &P, Vec *r, Vec *u);
// The values of x (laid out like q, or like mu with bs = 1) in the original contact order,
// on rank 0 (out is left empty on the other ranks). Collective.
PetscErrorCode AssembledGatherOriginal(const AssembledProblem &P, Vec x, std::vector<double> *out);

// The inverse: x (laid out like q, or like mu) receives the values of in (original contact
// order, significant on rank 0 only, bs values per contact). Collective.
PetscErrorCode AssembledScatterOriginal(const AssembledProblem &P, const std::vector<double> &in, Vec x);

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
PetscErrorCode AssembledComputeU(const AssembledProblem &P, Vec r, Vec u);
// Natural-map error of r (u recomputed from W r + q). Collective.
PetscErrorCode AssembledError(const AssembledProblem &P, Vec r, NcpError *e);
// ||min(r_n, u_n)|| / ||q|| with u = W r + q: the frictionless LCP residual (also counts
// a nonzero r_T). Collective.
PetscErrorCode AssembledErrorLCP(const AssembledProblem &P, Vec r, double *e);

struct AssembledSolveResult {
  std::string solver;
  std::string status;      // converged, diverged, max_sweeps (the summary of reason)
  NcpReason reason = NcpReason::Iterating;
  PetscInt sweeps = 0;
  NcpError err;            // of the returned r, with the problem's mu
  double error_lcp = -1;   // vi only: the frictionless LCP residual it was judged on
  bool frictionless = false;
  double time = 0;         // seconds of the solve (wall, max over ranks)
  double time_sweeps = 0;  // this rank's seconds in the sweeps (nlgs, jacobi, anderson; 0 for the others)
};

} // namespace nscd
