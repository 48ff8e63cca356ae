// The assembled local problem and its solvers (assembled.hpp).
#include "nscd/base/options.hpp"
#include "nscd/ncp/assembled.hpp"

#include <metis.h>
#include <petscsnes.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>

#include "nscd/ncp/local2d.hpp"
#include "nscd/ncp/local3d.hpp"

namespace nscd {

namespace {

PetscClassId asm_classid = 0;
PetscLogEvent ev_distribute = 0, ev_partition = 0, ev_solve = 0, ev_sweep = 0;

PetscErrorCode register_events()
{
  PetscFunctionBeginUser;
  if (asm_classid) PetscFunctionReturn(0);
  PetscCall(PetscClassIdRegister("NSCD assembled NCP", &asm_classid));
  PetscCall(PetscLogEventRegister("AsmDistribute", asm_classid, &ev_distribute));
  PetscCall(PetscLogEventRegister("AsmPartition", asm_classid, &ev_partition));
  PetscCall(PetscLogEventRegister("AsmSolve", asm_classid, &ev_solve));
  PetscCall(PetscLogEventRegister("AsmSweep", asm_classid, &ev_sweep));
  PetscFunctionReturn(0);
}

// Contiguous split of n items over size ranks: rank k gets [start(k), start(k+1)).
PetscInt split_start(PetscInt n, PetscMPIInt size, PetscMPIInt k)
{
  const PetscInt base = n / size, rem = n % size;
  return k * base + std::min<PetscInt>(k, rem);
}

// Squared natural-map residual of one contact of dimension d.
inline double residual2(PetscInt d, double mu, const double *r, const double *u)
{
  return d == 2 ? natural_residual2_2d(mu, r[0], r[1], u[0], u[1]) : natural_residual2_3d(mu, r, u);
}

// Exact single-contact solve: r (in: warm start, out) from the block Wc (d x d, row-major)
// and the local free velocity qc (everything but this contact's own impulse).
inline void local_solve(PetscInt d, const double *Wc, const double *qc, double mu, double *r)
{
  if (d == 2) {
    solve_local_2d(Wc[0], 0.5 * (Wc[1] + Wc[2]), Wc[3], qc[0], qc[1], mu, r[0], r[1]);
  } else {
    solve_local_3d(Wc, qc, mu, r);
  }
}

inline void project(PetscInt d, double mu, double *r)
{
  if (d == 2) project_cone_2d(mu, r[0], r[1]);
  else project_cone_3d(mu, r);
}

} // namespace

// ---------------------------------------------------------------------------------------
// Construction, partition, gather
// ---------------------------------------------------------------------------------------

PetscErrorCode assembled_from_csr(MPI_Comm comm, PetscInt dim, const CsrMatrix *W, const double *qin, const double *muin,
                                  PetscBool partition, AssembledProblem *P)
{
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  PetscCall(register_events());
  PetscCall(PetscLogEventBegin(ev_distribute, 0, 0, 0, 0));
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  int hdr[3] = {0, 0, 0};  // ok, dim, contacts
  static const CsrMatrix none;
  const CsrMatrix &A = W ? *W : none;
  if (rank == 0 && W && dim > 0 && W->m % dim == 0) {
    hdr[0] = 1; hdr[1] = (int)dim; hdr[2] = W->m / (int)dim;
  }
  PetscCallMPI(MPI_Bcast(hdr, 3, MPI_INT, 0, comm));
  PetscCheck(hdr[0] == 1, comm, PETSC_ERR_ARG_WRONG, "assembled_from_csr: no consistent problem on rank 0");
  const PetscInt d = hdr[1], nc = hdr[2];
  // Naive distribution: contiguous blocks of contacts.
  const PetscInt cs = split_start(nc, size, rank), ce = split_start(nc, size, rank + 1);
  const PetscInt nloc = (ce - cs) * d;
  std::vector<int> nnz_counts(size), row_counts(size), row_displs(size), nnz_displs(size), c_counts(size), c_displs(size);
  if (rank == 0) {
    for (PetscMPIInt k = 0; k < size; ++k) {
      const PetscInt a = split_start(nc, size, k), b = split_start(nc, size, k + 1);
      row_counts[k] = (int)((b - a) * d); row_displs[k] = (int)(a * d);
      nnz_displs[k] = A.rowptr[a * d]; nnz_counts[k] = A.rowptr[b * d] - A.rowptr[a * d];
      c_counts[k] = (int)(b - a); c_displs[k] = (int)a;
    }
  }
  int my_nnz = 0;
  PetscCallMPI(MPI_Scatter(nnz_counts.data(), 1, MPI_INT, &my_nnz, 1, MPI_INT, 0, comm));
  // Row lengths (not pointers) so that each rank rebuilds its own pointers.
  std::vector<int> rowlen_all, rowlen(nloc);
  if (rank == 0) {
    rowlen_all.resize(A.m);
    for (int r = 0; r < A.m; ++r) rowlen_all[r] = A.rowptr[r + 1] - A.rowptr[r];
  }
  PetscCallMPI(MPI_Scatterv(rowlen_all.data(), row_counts.data(), row_displs.data(), MPI_INT, rowlen.data(),
                            (int)nloc, MPI_INT, 0, comm));
  std::vector<int> col(my_nnz);
  std::vector<double> val(my_nnz), q(nloc), mu(ce - cs);
  PetscCallMPI(MPI_Scatterv(A.col.data(), nnz_counts.data(), nnz_displs.data(), MPI_INT, col.data(), my_nnz,
                            MPI_INT, 0, comm));
  PetscCallMPI(MPI_Scatterv(A.val.data(), nnz_counts.data(), nnz_displs.data(), MPI_DOUBLE, val.data(), my_nnz,
                            MPI_DOUBLE, 0, comm));
  PetscCallMPI(MPI_Scatterv(rank == 0 ? qin : nullptr, row_counts.data(), row_displs.data(), MPI_DOUBLE,
                            q.data(), (int)nloc, MPI_DOUBLE, 0, comm));
  PetscCallMPI(MPI_Scatterv(rank == 0 ? muin : nullptr, c_counts.data(), c_displs.data(), MPI_DOUBLE,
                            mu.data(), (int)(ce - cs), MPI_DOUBLE, 0, comm));
  std::vector<PetscInt> ia(nloc + 1, 0), ja(col.begin(), col.end());
  for (PetscInt r = 0; r < nloc; ++r) ia[r + 1] = ia[r] + rowlen[r];

  *P = AssembledProblem();
  P->comm = comm;
  P->dim = d;
  P->n_contacts = nc;
  P->cstart = cs; P->cend = ce;
  PetscCall(MatCreate(comm, &P->W));
  PetscCall(MatSetSizes(P->W, nloc, nloc, PETSC_DETERMINE, PETSC_DETERMINE));
  PetscCall(MatSetBlockSize(P->W, d));
  PetscCall(MatSetType(P->W, MATMPIAIJ));
  PetscCall(MatMPIAIJSetPreallocationCSR(P->W, ia.data(), ja.data(), val.data()));
  PetscCall(MatCreateVecs(P->W, nullptr, &P->q));
  {
    PetscScalar *a;
    PetscCall(VecGetArray(P->q, &a));
    std::copy(q.begin(), q.end(), a);
    PetscCall(VecRestoreArray(P->q, &a));
  }
  PetscCall(VecCreateMPI(comm, ce - cs, nc, &P->mu));
  {
    PetscScalar *a;
    PetscCall(VecGetArray(P->mu, &a));
    std::copy(mu.begin(), mu.end(), a);
    PetscCall(VecRestoreArray(P->mu, &a));
  }
  P->original.resize(ce - cs);
  std::iota(P->original.begin(), P->original.end(), cs);
  PetscCall(PetscLogEventEnd(ev_distribute, 0, 0, 0, 0));
  if (partition && size > 1) PetscCall(assembled_partition_metis(P));
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_partition_metis(AssembledProblem *P)
{
  PetscMPIInt rank, size;
  MPI_Comm comm = P->comm;
  PetscFunctionBeginUser;
  PetscCall(register_events());
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  if (size == 1) {
    P->edge_cut = 0; P->n_ghost = 0;
    PetscFunctionReturn(0);
  }
  PetscCall(PetscLogEventBegin(ev_partition, 0, 0, 0, 0));
  const PetscInt d = P->dim, nb = P->n_owned(), nc = P->n_contacts;
  // 1. Block graph of the owned block rows (global block ids), without self loops.
  std::vector<int> deg(nb), adj;
  {
    PetscInt rstart;
    PetscCall(MatGetOwnershipRange(P->W, &rstart, nullptr));
    std::vector<int> nb_list;
    for (PetscInt c = 0; c < nb; ++c) {
      nb_list.clear();
      for (PetscInt a = 0; a < d; ++a) {
        PetscInt ncols;
        const PetscInt *cols;
        PetscCall(MatGetRow(P->W, rstart + c * d + a, &ncols, &cols, nullptr));
        for (PetscInt k = 0; k < ncols; ++k)
          if (cols[k] / d != P->cstart + c) nb_list.push_back((int)(cols[k] / d));
        PetscCall(MatRestoreRow(P->W, rstart + c * d + a, &ncols, &cols, nullptr));
      }
      std::sort(nb_list.begin(), nb_list.end());
      nb_list.erase(std::unique(nb_list.begin(), nb_list.end()), nb_list.end());
      deg[c] = (int)nb_list.size();
      adj.insert(adj.end(), nb_list.begin(), nb_list.end());
    }
  }
  // 2. Gather on rank 0.
  std::vector<int> counts(size), displs(size), all_deg, all_adj, acounts(size), adispls(size);
  const int my_nb = (int)nb, my_nadj = (int)adj.size();
  PetscCallMPI(MPI_Gather(&my_nb, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm));
  PetscCallMPI(MPI_Gather(&my_nadj, 1, MPI_INT, acounts.data(), 1, MPI_INT, 0, comm));
  if (rank == 0) {
    for (int k = 1; k < size; ++k) {
      displs[k] = displs[k - 1] + counts[k - 1];
      adispls[k] = adispls[k - 1] + acounts[k - 1];
    }
    all_deg.resize(nc);
    all_adj.resize(adispls[size - 1] + acounts[size - 1]);
  }
  PetscCallMPI(MPI_Gatherv(deg.data(), my_nb, MPI_INT, all_deg.data(), counts.data(), displs.data(), MPI_INT, 0, comm));
  PetscCallMPI(MPI_Gatherv(adj.data(), my_nadj, MPI_INT, all_adj.data(), acounts.data(), adispls.data(), MPI_INT, 0,
                           comm));
  // 3. METIS on rank 0 (symmetrised graph); new order = contacts sorted by part.
  std::vector<int> order;       // rank 0: current block ids in the new order
  std::vector<int> part_count(size, 0);
  int edge_cut = 0;
  if (rank == 0) {
    std::vector<std::vector<idx_t>> nbr(nc);
    for (PetscInt c = 0, k = 0; c < nc; ++c)
      for (int j = 0; j < all_deg[c]; ++j, ++k) {
        const int o = all_adj[k];
        nbr[c].push_back(o);
        nbr[o].push_back((idx_t)c);
      }
    std::vector<idx_t> xadj(nc + 1, 0), adjncy;
    for (PetscInt c = 0; c < nc; ++c) {
      std::sort(nbr[c].begin(), nbr[c].end());
      nbr[c].erase(std::unique(nbr[c].begin(), nbr[c].end()), nbr[c].end());
      adjncy.insert(adjncy.end(), nbr[c].begin(), nbr[c].end());
      xadj[c + 1] = (idx_t)adjncy.size();
    }
    std::vector<idx_t> part(nc, 0);
    bool done = false;
    if (nc > size) {
      idx_t nv = (idx_t)nc, ncon = 1, np = size, objval = 0;
      idx_t options[METIS_NOPTIONS];
      METIS_SetDefaultOptions(options);
      options[METIS_OPTION_NUMBERING] = 0;
      options[METIS_OPTION_SEED] = 1;
      if (adjncy.empty()) adjncy.push_back(0);  // METIS wants a valid pointer
      const int st = METIS_PartGraphKway(&nv, &ncon, xadj.data(), adjncy.data(), nullptr, nullptr, nullptr, &np,
                                         nullptr, nullptr, options, &objval, part.data());
      if (st == METIS_OK) {
        done = true;
        edge_cut = (int)objval;
      } else {
        PetscCall(PetscInfo(nullptr, "METIS_PartGraphKway failed (%d); contiguous blocks\n", st));
      }
    }
    if (!done) {  // too few contacts or METIS failure: contiguous blocks
      for (PetscMPIInt k = 0; k < size; ++k)
        for (PetscInt c = split_start(nc, size, k); c < split_start(nc, size, k + 1); ++c) part[c] = k;
      edge_cut = 0;
      for (PetscInt c = 0; c < nc; ++c)
        for (idx_t k = xadj[c]; k < xadj[c + 1]; ++k)
          if (part[c] != part[adjncy[k]]) ++edge_cut;
      edge_cut /= 2;
    }
    for (PetscInt c = 0; c < nc; ++c) part_count[part[c]]++;
    order.resize(nc);
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return part[a] < part[b]; });
    displs[0] = 0;
    for (int k = 1; k < size; ++k) displs[k] = displs[k - 1] + part_count[k - 1];
  }
  PetscCallMPI(MPI_Bcast(&edge_cut, 1, MPI_INT, 0, comm));
  int my_new = 0;
  PetscCallMPI(MPI_Scatter(part_count.data(), 1, MPI_INT, &my_new, 1, MPI_INT, 0, comm));
  std::vector<int> mine(my_new);
  PetscCallMPI(MPI_Scatterv(order.data(), part_count.data(), displs.data(), MPI_INT, mine.data(), my_new, MPI_INT, 0,
                            comm));
  // 4. Permute: W' = W(mine, mine), q' = q(mine), mu' = mu(mine), original' = original(mine).
  std::vector<PetscInt> blocks(mine.begin(), mine.end());
  IS isb, isc;
  PetscCall(ISCreateBlock(comm, d, my_new, blocks.data(), PETSC_COPY_VALUES, &isb));
  PetscCall(ISCreateGeneral(comm, my_new, blocks.data(), PETSC_COPY_VALUES, &isc));
  Mat Wn;
  PetscCall(MatCreateSubMatrix(P->W, isb, isb, MAT_INITIAL_MATRIX, &Wn));
  Vec qn, mun, orig_old, orig_new;
  PetscCall(MatCreateVecs(Wn, nullptr, &qn));
  PetscCall(VecSetBlockSize(qn, d));
  PetscCall(VecCreateMPI(comm, my_new, nc, &mun));
  PetscCall(VecDuplicate(P->mu, &orig_old));
  PetscCall(VecDuplicate(mun, &orig_new));
  {
    PetscScalar *a;
    PetscCall(VecGetArray(orig_old, &a));
    for (PetscInt c = 0; c < nb; ++c) a[c] = (PetscScalar)P->original[c];
    PetscCall(VecRestoreArray(orig_old, &a));
  }
  VecScatter sq, sm;
  PetscCall(VecScatterCreate(P->q, isb, qn, nullptr, &sq));
  PetscCall(VecScatterBegin(sq, P->q, qn, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterEnd(sq, P->q, qn, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterCreate(P->mu, isc, mun, nullptr, &sm));
  PetscCall(VecScatterBegin(sm, P->mu, mun, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterEnd(sm, P->mu, mun, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterBegin(sm, orig_old, orig_new, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterEnd(sm, orig_old, orig_new, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterDestroy(&sq));
  PetscCall(VecScatterDestroy(&sm));
  PetscCall(ISDestroy(&isb));
  PetscCall(ISDestroy(&isc));
  PetscCall(MatDestroy(&P->W));
  PetscCall(VecDestroy(&P->q));
  PetscCall(VecDestroy(&P->mu));
  P->W = Wn; P->q = qn; P->mu = mun;
  {
    PetscInt lo, hi;
    PetscCall(VecGetOwnershipRange(mun, &lo, &hi));
    P->cstart = lo; P->cend = hi;
    const PetscScalar *a;
    PetscCall(VecGetArrayRead(orig_new, &a));
    P->original.resize(hi - lo);
    for (PetscInt c = 0; c < hi - lo; ++c) P->original[c] = (PetscInt)std::llround(PetscRealPart(a[c]));
    PetscCall(VecRestoreArrayRead(orig_new, &a));
  }
  PetscCall(VecDestroy(&orig_old));
  PetscCall(VecDestroy(&orig_new));
  P->edge_cut = edge_cut;
  // Foreign contacts coupled to the owned ones.
  {
    PetscInt rstart, rend;
    PetscCall(MatGetOwnershipRange(P->W, &rstart, &rend));
    std::vector<PetscInt> g;
    for (PetscInt row = rstart; row < rend; ++row) {
      PetscInt ncols;
      const PetscInt *cols;
      PetscCall(MatGetRow(P->W, row, &ncols, &cols, nullptr));
      for (PetscInt k = 0; k < ncols; ++k)
        if (cols[k] < rstart || cols[k] >= rend) g.push_back(cols[k] / d);
      PetscCall(MatRestoreRow(P->W, row, &ncols, &cols, nullptr));
    }
    std::sort(g.begin(), g.end());
    P->n_ghost = (PetscInt)(std::unique(g.begin(), g.end()) - g.begin());
  }
  PetscCall(PetscLogEventEnd(ev_partition, 0, 0, 0, 0));
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_destroy(AssembledProblem *P)
{
  PetscFunctionBeginUser;
  PetscCall(MatDestroy(&P->W));
  PetscCall(VecDestroy(&P->q));
  PetscCall(VecDestroy(&P->mu));
  P->original.clear();
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_create_vecs(const AssembledProblem &P, Vec *r, Vec *u)
{
  PetscFunctionBeginUser;
  if (r) {
    PetscCall(VecDuplicate(P.q, r));
    PetscCall(VecSet(*r, 0));
  }
  if (u) {
    PetscCall(VecDuplicate(P.q, u));
    PetscCall(VecSet(*u, 0));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_gather_original(const AssembledProblem &P, Vec x, std::vector<double> *out)
{
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(P.comm, &rank));
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  PetscInt nl;
  PetscCall(VecGetLocalSize(x, &nl));
  const PetscInt nb = P.n_owned();
  PetscCheck(nb > 0 ? nl % nb == 0 : true, P.comm, PETSC_ERR_ARG_SIZ, "Vec does not match the contacts");
  // Block size of x: local size / owned contacts (all ranks agree; empty ranks ask the others).
  PetscInt bs_loc = nb > 0 ? nl / nb : 0, bs = 0;
  PetscCallMPI(MPI_Allreduce(&bs_loc, &bs, 1, MPIU_INT, MPI_MAX, P.comm));
  std::vector<int> counts(size), displs(size);
  const int my = (int)nb;
  PetscCallMPI(MPI_Gather(&my, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, P.comm));
  std::vector<int> orig_all, orig(P.original.begin(), P.original.end());
  std::vector<double> vals_all;
  if (rank == 0) {
    for (int k = 1; k < size; ++k) displs[k] = displs[k - 1] + counts[k - 1];
    orig_all.resize(P.n_contacts);
    vals_all.resize(P.n_contacts * bs);
  }
  PetscCallMPI(MPI_Gatherv(orig.data(), my, MPI_INT, orig_all.data(), counts.data(), displs.data(), MPI_INT, 0, P.comm));
  std::vector<int> vcounts(size), vdispls(size);
  for (int k = 0; k < size; ++k) { vcounts[k] = counts[k] * (int)bs; vdispls[k] = displs[k] * (int)bs; }
  const PetscScalar *a;
  PetscCall(VecGetArrayRead(x, &a));
  std::vector<double> mine(a, a + nl);
  PetscCall(VecRestoreArrayRead(x, &a));
  PetscCallMPI(MPI_Gatherv(mine.data(), (int)nl, MPI_DOUBLE, vals_all.data(), vcounts.data(), vdispls.data(),
                           MPI_DOUBLE, 0, P.comm));
  out->clear();
  if (rank == 0) {
    out->assign(P.n_contacts * bs, 0.0);
    for (PetscInt k = 0; k < P.n_contacts; ++k)
      for (PetscInt a2 = 0; a2 < bs; ++a2) (*out)[orig_all[k] * bs + a2] = vals_all[k * bs + a2];
  }
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_scatter_original(const AssembledProblem &P, const std::vector<double> &in, Vec x)
{
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(P.comm, &rank));
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  PetscInt nl;
  PetscCall(VecGetLocalSize(x, &nl));
  const PetscInt nb = P.n_owned();
  PetscInt bs_loc = nb > 0 ? nl / nb : 0, bs = 0;
  PetscCallMPI(MPI_Allreduce(&bs_loc, &bs, 1, MPIU_INT, MPI_MAX, P.comm));
  int ok = rank != 0 || (PetscInt)in.size() == P.n_contacts * bs;
  PetscCallMPI(MPI_Bcast(&ok, 1, MPI_INT, 0, P.comm));
  PetscCheck(ok, P.comm, PETSC_ERR_ARG_SIZ, "assembled_scatter_original: input has the wrong size");
  std::vector<int> counts(size), displs(size), orig_all, orig(P.original.begin(), P.original.end());
  const int my = (int)nb;
  PetscCallMPI(MPI_Gather(&my, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, P.comm));
  if (rank == 0) {
    for (int k = 1; k < size; ++k) displs[k] = displs[k - 1] + counts[k - 1];
    orig_all.resize(P.n_contacts);
  }
  PetscCallMPI(MPI_Gatherv(orig.data(), my, MPI_INT, orig_all.data(), counts.data(), displs.data(), MPI_INT, 0, P.comm));
  std::vector<double> send;
  std::vector<int> vcounts(size), vdispls(size);
  if (rank == 0) {
    send.resize(P.n_contacts * bs);
    for (PetscInt k = 0; k < P.n_contacts; ++k)
      for (PetscInt a = 0; a < bs; ++a) send[k * bs + a] = in[orig_all[k] * bs + a];
    for (int k = 0; k < size; ++k) { vcounts[k] = counts[k] * (int)bs; vdispls[k] = displs[k] * (int)bs; }
  }
  PetscScalar *a;
  PetscCall(VecGetArray(x, &a));
  PetscCallMPI(MPI_Scatterv(send.data(), vcounts.data(), vdispls.data(), MPI_DOUBLE, a, (int)nl, MPI_DOUBLE, 0, P.comm));
  PetscCall(VecRestoreArray(x, &a));
  PetscFunctionReturn(0);
}

// ---------------------------------------------------------------------------------------
// Error measure (independent of the solvers' local operator: MatMult)
// ---------------------------------------------------------------------------------------

PetscErrorCode assembled_compute_u(const AssembledProblem &P, Vec r, Vec u)
{
  PetscFunctionBeginUser;
  PetscCall(MatMultAdd(P.W, r, P.q, u));
  PetscFunctionReturn(0);
}

namespace {
// min(r_n, u_n)^2 of one contact (Signorini's complementarity, NcpError::signorini).
inline double signorini2(const double *r, const double *u)
{
  const double m = std::min(r[0], u[0]);
  return m * m;
}

// Local sums {F^2, q^2, r^2, u^2, min(r_n, u_n)^2} -> NcpError.
PetscErrorCode finish_error(MPI_Comm comm, const double loc[5], NcpError *e)
{
  double g[5];
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Allreduce(loc, g, 5, MPI_DOUBLE, MPI_SUM, comm));
  e->norm_F = std::sqrt(g[0]); e->norm_q = std::sqrt(g[1]);
  e->norm_r = std::sqrt(g[2]); e->norm_u = std::sqrt(g[3]);
  const double dq = e->norm_q > 0 ? e->norm_q : 1.0;
  const double ds = std::max({e->norm_q, e->norm_r, e->norm_u});
  e->error = e->norm_F / dq;
  e->error_siconos = e->norm_F / (ds > 0 ? ds : 1.0);
  e->signorini = std::sqrt(g[4]) / dq;
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode assembled_error(const AssembledProblem &P, Vec r, NcpError *e)
{
  Vec u;
  PetscFunctionBeginUser;
  PetscCall(VecDuplicate(P.q, &u));
  PetscCall(assembled_compute_u(P, r, u));
  const PetscScalar *ra, *ua, *qa, *ma;
  PetscCall(VecGetArrayRead(r, &ra));
  PetscCall(VecGetArrayRead(u, &ua));
  PetscCall(VecGetArrayRead(P.q, &qa));
  PetscCall(VecGetArrayRead(P.mu, &ma));
  const PetscInt d = P.dim, nb = P.n_owned();
  double loc[5] = {0, 0, 0, 0, 0};
  for (PetscInt c = 0; c < nb; ++c) {
    loc[0] += residual2(d, ma[c], ra + c * d, ua + c * d);
    loc[4] += signorini2(ra + c * d, ua + c * d);
    for (PetscInt a = 0; a < d; ++a) {
      loc[1] += qa[c * d + a] * qa[c * d + a];
      loc[2] += ra[c * d + a] * ra[c * d + a];
      loc[3] += ua[c * d + a] * ua[c * d + a];
    }
  }
  PetscCall(VecRestoreArrayRead(r, &ra));
  PetscCall(VecRestoreArrayRead(u, &ua));
  PetscCall(VecRestoreArrayRead(P.q, &qa));
  PetscCall(VecRestoreArrayRead(P.mu, &ma));
  PetscCall(VecDestroy(&u));
  PetscCall(finish_error(P.comm, loc, e));
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_error_lcp(const AssembledProblem &P, Vec r, double *e)
{
  Vec u;
  PetscFunctionBeginUser;
  PetscCall(VecDuplicate(P.q, &u));
  PetscCall(assembled_compute_u(P, r, u));
  const PetscScalar *ra, *ua, *qa;
  PetscCall(VecGetArrayRead(r, &ra));
  PetscCall(VecGetArrayRead(u, &ua));
  PetscCall(VecGetArrayRead(P.q, &qa));
  const PetscInt d = P.dim, nb = P.n_owned();
  double loc[2] = {0, 0}, g[2];
  for (PetscInt c = 0; c < nb; ++c) {
    const double f = std::min(ra[c * d], ua[c * d]);
    loc[0] += f * f;
    for (PetscInt a = 1; a < d; ++a) loc[0] += ra[c * d + a] * ra[c * d + a];
    for (PetscInt a = 0; a < d; ++a) loc[1] += qa[c * d + a] * qa[c * d + a];
  }
  PetscCall(VecRestoreArrayRead(r, &ra));
  PetscCall(VecRestoreArrayRead(u, &ua));
  PetscCall(VecRestoreArrayRead(P.q, &qa));
  PetscCall(VecDestroy(&u));
  PetscCallMPI(MPI_Allreduce(loc, g, 2, MPI_DOUBLE, MPI_SUM, P.comm));
  *e = std::sqrt(g[0]) / (g[1] > 0 ? std::sqrt(g[1]) : 1.0);
  PetscFunctionReturn(0);
}

// ---------------------------------------------------------------------------------------
// The solvers' local operator: owned rows of W split into the dense diagonal blocks and
// the off-diagonal-block entries, whose columns index a work array [owned | ghosts].
// ---------------------------------------------------------------------------------------

namespace {

struct LocalOp {
  MPI_Comm comm = MPI_COMM_NULL;
  PetscInt d = 0, nb = 0, nown = 0, nghost = 0;
  std::vector<double> diag;   // nb blocks of d*d, row-major
  std::vector<PetscInt> ptr;  // nown + 1
  std::vector<PetscInt> idx;  // into [0, nown + nghost)
  std::vector<double> val;
  std::vector<double> q, mu;
  VecScatter sc = nullptr;    // owned (layout of q) -> ghost columns

  // A work array and the PETSc Vecs that alias it (for the ghost scatter).
  struct Buf {
    std::vector<double> a;
    Vec own = nullptr, ghost = nullptr;
  };

  PetscErrorCode setup(const AssembledProblem &P)
  {
    PetscFunctionBeginUser;
    comm = P.comm; d = P.dim; nb = P.n_owned(); nown = nb * d;
    PetscInt rstart, rend;
    PetscCall(MatGetOwnershipRange(P.W, &rstart, &rend));
    PetscCheck(rend - rstart == nown, comm, PETSC_ERR_ARG_SIZ, "W rows do not match the contacts");
    // Ghost columns.
    std::vector<PetscInt> gcols;
    for (PetscInt row = rstart; row < rend; ++row) {
      PetscInt ncols;
      const PetscInt *cols;
      PetscCall(MatGetRow(P.W, row, &ncols, &cols, nullptr));
      for (PetscInt k = 0; k < ncols; ++k)
        if (cols[k] < rstart || cols[k] >= rend) gcols.push_back(cols[k]);
      PetscCall(MatRestoreRow(P.W, row, &ncols, &cols, nullptr));
    }
    std::sort(gcols.begin(), gcols.end());
    gcols.erase(std::unique(gcols.begin(), gcols.end()), gcols.end());
    nghost = (PetscInt)gcols.size();
    diag.assign(nb * d * d, 0.0);
    ptr.assign(nown + 1, 0);
    idx.clear(); val.clear();
    for (PetscInt row = rstart; row < rend; ++row) {
      const PetscInt lr = row - rstart, c = lr / d, a = lr % d;
      PetscInt ncols;
      const PetscInt *cols;
      const PetscScalar *vals;
      PetscCall(MatGetRow(P.W, row, &ncols, &cols, &vals));
      for (PetscInt k = 0; k < ncols; ++k) {
        const PetscInt gc = cols[k];
        if (gc >= rstart && gc < rend) {
          const PetscInt lc = gc - rstart;
          if (lc / d == c) { diag[c * d * d + a * d + lc % d] += PetscRealPart(vals[k]); continue; }
          idx.push_back(lc);
        } else {
          idx.push_back(nown + (PetscInt)(std::lower_bound(gcols.begin(), gcols.end(), gc) - gcols.begin()));
        }
        val.push_back(PetscRealPart(vals[k]));
      }
      ptr[lr + 1] = (PetscInt)idx.size();
      PetscCall(MatRestoreRow(P.W, row, &ncols, &cols, &vals));
    }
    {
      const PetscScalar *a;
      PetscCall(VecGetArrayRead(P.q, &a));
      q.assign(a, a + nown);
      PetscCall(VecRestoreArrayRead(P.q, &a));
      PetscCall(VecGetArrayRead(P.mu, &a));
      mu.assign(a, a + nb);
      PetscCall(VecRestoreArrayRead(P.mu, &a));
    }
    IS is;
    Vec g;
    PetscCall(ISCreateGeneral(PETSC_COMM_SELF, nghost, gcols.data(), PETSC_COPY_VALUES, &is));
    PetscCall(VecCreateSeq(PETSC_COMM_SELF, nghost, &g));
    PetscCall(VecScatterCreate(P.q, is, g, nullptr, &sc));
    PetscCall(VecDestroy(&g));
    PetscCall(ISDestroy(&is));
    PetscFunctionReturn(0);
  }

  PetscErrorCode make(Buf &b) const
  {
    PetscFunctionBeginUser;
    b.a.assign(nown + nghost, 0.0);
    PetscCall(VecCreateMPIWithArray(comm, 1, nown, PETSC_DETERMINE, b.a.data(), &b.own));
    PetscCall(VecCreateSeqWithArray(PETSC_COMM_SELF, 1, nghost, b.a.data() + nown, &b.ghost));
    PetscFunctionReturn(0);
  }
  static PetscErrorCode free(Buf &b)
  {
    PetscFunctionBeginUser;
    PetscCall(VecDestroy(&b.own));
    PetscCall(VecDestroy(&b.ghost));
    PetscFunctionReturn(0);
  }
  // Ghost update: the ghost slots of b receive the owners' current values.
  PetscErrorCode exchange(Buf &b) const
  {
    PetscFunctionBeginUser;
    PetscCall(VecScatterBegin(sc, b.own, b.ghost, INSERT_VALUES, SCATTER_FORWARD));
    PetscCall(VecScatterEnd(sc, b.own, b.ghost, INSERT_VALUES, SCATTER_FORWARD));
    PetscFunctionReturn(0);
  }
  PetscErrorCode destroy()
  {
    PetscFunctionBeginUser;
    PetscCall(VecScatterDestroy(&sc));
    PetscFunctionReturn(0);
  }

  // Off-diagonal-block part of row lr applied to x ([owned | ghost]).
  double offdiag(PetscInt lr, const double *x) const
  {
    double s = 0;
    for (PetscInt k = ptr[lr]; k < ptr[lr + 1]; ++k) s += val[k] * x[idx[k]];
    return s;
  }
  // u = W x (+ q when with_q), owned rows; x must have current ghosts.
  void apply(const double *x, double *u, bool with_q = true) const
  {
    for (PetscInt c = 0; c < nb; ++c) {
      const double *Wc = &diag[c * d * d];
      for (PetscInt a = 0; a < d; ++a) {
        const PetscInt lr = c * d + a;
        double s = with_q ? q[lr] : 0.0;
        for (PetscInt b = 0; b < d; ++b) s += Wc[a * d + b] * x[c * d + b];
        u[lr] = s + offdiag(lr, x);
      }
    }
  }
  // Local sums for the error of (r, u).
  void error_sums(const double *r, const double *u, double loc[5]) const
  {
    loc[0] = loc[1] = loc[2] = loc[3] = loc[4] = 0;
    for (PetscInt c = 0; c < nb; ++c) {
      loc[0] += residual2(d, mu[c], r + c * d, u + c * d);
      loc[4] += signorini2(r + c * d, u + c * d);
    }
    for (PetscInt k = 0; k < nown; ++k) {
      loc[1] += q[k] * q[k]; loc[2] += r[k] * r[k]; loc[3] += u[k] * u[k];
    }
  }
  PetscErrorCode error(const double *r, const double *u, NcpError *e) const
  {
    double loc[5];
    PetscFunctionBeginUser;
    error_sums(r, u, loc);
    PetscCall(finish_error(comm, loc, e));
    PetscFunctionReturn(0);
  }
};

// Shared stopping logic: converged / diverged / max_sweeps.
struct Stopper {
  const AssembledSolveSettings &s;
  MPI_Comm comm;
  const char *name;
  double min_err = std::numeric_limits<double>::infinity();
  Stopper(const AssembledSolveSettings &st, MPI_Comm c, const char *n) : s(st), comm(c), name(n) {}
  // Returns true when the iteration should stop; status set accordingly.
  PetscErrorCode check(PetscInt sweep, double err, bool *stop, std::string *status)
  {
    PetscFunctionBeginUser;
    if (s.monitor) PetscCall(PetscPrintf(comm, "  %s sweep %" PetscInt_FMT " error %.6e\n", name, sweep, err));
    *stop = false;
    if (!std::isfinite(err) || err > s.divergence_factor * min_err) {
      *stop = true; *status = "diverged";
    } else if (err <= s.tol) {
      *stop = true; *status = "converged";
    } else if (sweep >= s.max_sweeps) {
      *stop = true; *status = "max_sweeps";
    }
    min_err = std::min(min_err, err);
    PetscFunctionReturn(0);
  }
};

PetscErrorCode copy_in(Vec v, std::vector<double> &a, PetscInt n)
{
  const PetscScalar *x;
  PetscFunctionBeginUser;
  PetscCall(VecGetArrayRead(v, &x));
  std::copy(x, x + n, a.begin());
  PetscCall(VecRestoreArrayRead(v, &x));
  PetscFunctionReturn(0);
}
PetscErrorCode copy_out(const double *a, Vec v, PetscInt n)
{
  PetscScalar *x;
  PetscFunctionBeginUser;
  PetscCall(VecGetArray(v, &x));
  std::copy(a, a + n, x);
  PetscCall(VecRestoreArray(v, &x));
  PetscFunctionReturn(0);
}

// Inverse of a d x d block (d <= 3) by Gauss-Jordan with partial pivoting; false if singular.
bool invert_block(PetscInt d, const double *A, double *Ai)
{
  double M[3][6];
  for (PetscInt i = 0; i < d; ++i)
    for (PetscInt j = 0; j < 2 * d; ++j) M[i][j] = j < d ? A[i * d + j] : (j - d == i ? 1.0 : 0.0);
  for (PetscInt k = 0; k < d; ++k) {
    PetscInt p = k;
    for (PetscInt i = k + 1; i < d; ++i)
      if (std::abs(M[i][k]) > std::abs(M[p][k])) p = i;
    if (!(std::abs(M[p][k]) > 0)) return false;
    if (p != k)
      for (PetscInt j = 0; j < 2 * d; ++j) std::swap(M[p][j], M[k][j]);
    const double piv = M[k][k];
    for (PetscInt j = 0; j < 2 * d; ++j) M[k][j] /= piv;
    for (PetscInt i = 0; i < d; ++i)
      if (i != k) {
        const double f = M[i][k];
        for (PetscInt j = 0; j < 2 * d; ++j) M[i][j] -= f * M[k][j];
      }
  }
  for (PetscInt i = 0; i < d; ++i)
    for (PetscInt j = 0; j < d; ++j) Ai[i * d + j] = M[i][d + j];
  return true;
}

// Default Jacobi relaxation: omega = min(1, 1.5 / lambda_max(D^-1 W)), D the block diagonal
// of W, lambda_max by power iteration. Linear block Jacobi converges for omega < 2 /
// lambda_max; the margin covers the power iteration's underestimate and the cone. (A
// fixed 0.5 diverges on the boxes stack, lambda_max = 5.2, and 1.5/lambda converged on
// every test problem where Jacobi converges at all.)
// lambda_max of W (Di null) or of D^-1 W (Di: the inverted diagonal blocks) by power
// iteration from a deterministic start; v is a work buffer of op.
PetscErrorCode power_lambda_max(const LocalOp &op, LocalOp::Buf &v, PetscInt its, const double *Di, double *lambda)
{
  PetscFunctionBeginUser;
  const PetscInt d = op.d, nb = op.nb, n = op.nown;
  std::vector<double> w(n);
  for (PetscInt k = 0; k < n; ++k) v.a[k] = 1.0 + 0.1 * ((k % 7) - 3);
  *lambda = 0;
  for (PetscInt it = 0; it < std::max<PetscInt>(1, its); ++it) {
    double loc = 0, nrm;
    for (PetscInt k = 0; k < n; ++k) loc += v.a[k] * v.a[k];
    PetscCallMPI(MPI_Allreduce(&loc, &nrm, 1, MPI_DOUBLE, MPI_SUM, op.comm));
    nrm = std::sqrt(nrm);
    if (!(nrm > 0)) break;
    for (PetscInt k = 0; k < n; ++k) v.a[k] /= nrm;
    PetscCall(op.exchange(v));
    op.apply(v.a.data(), w.data(), false);
    loc = 0;
    for (PetscInt c = 0; c < nb; ++c)
      for (PetscInt a = 0; a < d; ++a) {
        double x = w[c * d + a];
        if (Di) {
          x = 0;
          for (PetscInt b = 0; b < d; ++b) x += Di[c * d * d + a * d + b] * w[c * d + b];
        }
        v.a[c * d + a] = x;
        loc += x * x;
      }
    PetscCallMPI(MPI_Allreduce(&loc, &nrm, 1, MPI_DOUBLE, MPI_SUM, op.comm));
    *lambda = std::sqrt(nrm);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode jacobi_default_omega(const LocalOp &op, PetscInt its, double *omega)
{
  PetscFunctionBeginUser;
  const PetscInt d = op.d, nb = op.nb;
  std::vector<double> Di(nb * d * d, 0.0);
  for (PetscInt c = 0; c < nb; ++c)
    if (!invert_block(d, &op.diag[c * d * d], &Di[c * d * d]))
      for (PetscInt a = 0; a < d; ++a) Di[c * d * d + a * d + a] = 0;
  LocalOp::Buf v;
  PetscCall(op.make(v));
  double lambda = 0;
  PetscCall(power_lambda_max(op, v, its, Di.data(), &lambda));
  PetscCall(LocalOp::free(v));
  *omega = lambda > 0 && std::isfinite(lambda) ? std::min(1.0, 1.5 / lambda) : 0.5;
  PetscFunctionReturn(0);
}

// Anderson acceleration (type II, Walker & Ni 2011) of a fixed-point map g over the last m
// steps: with f_k = g(x_k) - x_k, dF = [f_j+1 - f_j], dG = [g_j+1 - g_j] (j = k-m ... k-1),
// gamma = argmin ||f_k - dF gamma|| and x_k+1 = g(x_k) - dG gamma. On a linear iteration
// this is GMRES on its fixed-point equation. The columns are the owned parts of the
// vectors; the Gram matrix dF^T dF is kept up to date by one new column per step, so one
// step costs 2 m local dot products and one reduction of 2 m numbers. The least-squares
// problem is solved from the normal equations scaled to a unit diagonal, with a 1e-10
// regularisation (columns are often nearly parallel); every rank solves the same small
// system. Sweep solvers only (nlgs, jacobi).
struct Anderson {
  MPI_Comm comm = MPI_COMM_NULL;
  PetscInt m = 0, n = 0;
  std::vector<std::vector<double>> dF, dG;  // ring of m columns
  std::vector<double> gram;                 // m x m over the ring slots
  std::vector<double> f_prev, g_prev;
  PetscInt count = 0;                       // columns stored (<= m)
  PetscInt next = 0;                        // slot of the next column
  bool have_prev = false;

  void setup(MPI_Comm c, PetscInt mm, PetscInt nn)
  {
    comm = c; m = mm; n = nn;
    dF.assign(m, std::vector<double>(n));
    dG.assign(m, std::vector<double>(n));
    gram.assign(m * m, 0.0);
    f_prev.assign(n, 0.0); g_prev.assign(n, 0.0);
    reset();
  }
  void reset() { count = 0; next = 0; have_prev = false; }

  // x: in x_k, out x_k+1; g: g(x_k). *accelerated is false (and x = g) when no
  // extrapolation could be made (first step after a reset, or a degenerate history).
  PetscErrorCode step(const double *g, double *x, bool *accelerated)
  {
    PetscFunctionBeginUser;
    *accelerated = false;
    std::vector<double> f(n);
    for (PetscInt i = 0; i < n; ++i) f[i] = g[i] - x[i];
    if (have_prev) {
      const PetscInt sl = next;
      for (PetscInt i = 0; i < n; ++i) {
        dF[sl][i] = f[i] - f_prev[i];
        dG[sl][i] = g[i] - g_prev[i];
      }
      next = (next + 1) % m;
      count = std::min(count + 1, m);
      // new Gram row (slot sl against the stored slots) and dF^T f, one reduction
      std::vector<double> loc(2 * m, 0.0), glob(2 * m, 0.0);
      for (PetscInt j = 0; j < count; ++j) {  // slots in use: 0 .. count-1
        double a = 0, b = 0;
        for (PetscInt i = 0; i < n; ++i) {
          a += dF[sl][i] * dF[j][i];
          b += dF[j][i] * f[i];
        }
        loc[j] = a; loc[m + j] = b;
      }
      PetscCallMPI(MPI_Allreduce(loc.data(), glob.data(), (int)(2 * m), MPI_DOUBLE, MPI_SUM, comm));
      for (PetscInt j = 0; j < count; ++j) gram[sl * m + j] = gram[j * m + sl] = glob[j];
      const PetscInt k = count;
      std::vector<double> A(k * k), d(k), rhs(k), gam(k);
      bool ok = true;
      for (PetscInt i = 0; i < k; ++i) {
        d[i] = std::sqrt(gram[i * m + i]);
        if (!(d[i] > 0) || !std::isfinite(d[i])) ok = false;
      }
      if (ok) {
        for (PetscInt i = 0; i < k; ++i) {
          for (PetscInt j = 0; j < k; ++j) A[i * k + j] = gram[i * m + j] / (d[i] * d[j]);
          A[i * k + i] += 1e-10;
          rhs[i] = glob[m + i] / d[i];
        }
        // Cholesky of the small SPD system
        for (PetscInt j = 0; j < k && ok; ++j) {
          double s = A[j * k + j];
          for (PetscInt l = 0; l < j; ++l) s -= A[j * k + l] * A[j * k + l];
          if (!(s > 0)) { ok = false; break; }
          A[j * k + j] = std::sqrt(s);
          for (PetscInt i = j + 1; i < k; ++i) {
            double t = A[i * k + j];
            for (PetscInt l = 0; l < j; ++l) t -= A[i * k + l] * A[j * k + l];
            A[i * k + j] = t / A[j * k + j];
          }
        }
        if (ok) {
          for (PetscInt i = 0; i < k; ++i) {  // L y = rhs
            double t = rhs[i];
            for (PetscInt l = 0; l < i; ++l) t -= A[i * k + l] * gam[l];
            gam[i] = t / A[i * k + i];
          }
          for (PetscInt i = k - 1; i >= 0; --i) {  // L^T z = y
            double t = gam[i];
            for (PetscInt l = i + 1; l < k; ++l) t -= A[l * k + i] * gam[l];
            gam[i] = t / A[i * k + i];
          }
          for (PetscInt i = 0; i < k; ++i) {
            gam[i] /= d[i];
            if (!std::isfinite(gam[i])) ok = false;
          }
        }
      }
      std::copy(f.begin(), f.end(), f_prev.begin());
      std::copy(g, g + n, g_prev.begin());
      if (ok) {
        for (PetscInt i = 0; i < n; ++i) {
          double v = g[i];
          for (PetscInt j = 0; j < k; ++j) v -= gam[j] * dG[j][i];
          x[i] = v;
        }
        *accelerated = true;
        PetscFunctionReturn(0);
      }
      reset();  // degenerate history: start again from this step
    }
    std::copy(f.begin(), f.end(), f_prev.begin());
    std::copy(g, g + n, g_prev.begin());
    have_prev = true;
    std::copy(g, g + n, x);
    PetscFunctionReturn(0);
  }
};

// One iterate of a sweep solver: impulses with ghosts, u = W x + q, the best iterate so far,
// its relaxation and (when accelerated) its Anderson history.
struct SweepIterate {
  LocalOp::Buf x;
  std::vector<double> uu, best, xk;
  double err = std::numeric_limits<double>::infinity();
  double best_err = std::numeric_limits<double>::infinity();
  double omega = 1, omega_b = 1;
  int halvings = 0;
  bool alive = false, accelerate = false, last_accelerated = false;
  Anderson aa;
  PetscInt overshoots = 0;
};

// nlgs (gauss_seidel = true) and jacobi.
PetscErrorCode solve_splitting(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r, Vec u,
                               AssembledSolveResult *res, bool gauss_seidel)
{
  LocalOp op;
  PetscFunctionBeginUser;
  PetscCall(op.setup(P));
  const PetscInt d = op.d, nb = op.nb, n = op.nown;
  double omega = s.omega > 0 ? s.omega : 1.0;
  if (!gauss_seidel && s.omega <= 0) PetscCall(jacobi_default_omega(op, s.power_its, &omega));
  // nlgs: contacts coupled to another rank's contacts are updated in parallel with them
  // (block Jacobi across ranks, thesis 9.4.1); they are relaxed with omega_b.
  // Automatic relaxation (jacobi's omega, nlgs's omega_b, when not given): whenever the
  // error exceeds 100 times its minimum, the iterate goes back to the best one and the
  // relaxation is halved (at most 8 times). A dense packing split over several ranks has
  // a large parallel fraction and is unstable at omega_b = 1 (thesis Fig. 9.2: p_c ~ 0.65);
  // the periobox problem needs omega_b = 0.5 at 3 and 4 ranks.
  std::vector<char> boundary(nb, 0);
  double omega_b = omega;
  bool adapt = false;
  if (gauss_seidel) {
    PetscInt nbnd = 0, gbnd = 0;
    for (PetscInt c = 0; c < nb; ++c)
      for (PetscInt lr = c * d; lr < (c + 1) * d; ++lr)
        for (PetscInt k = op.ptr[lr]; k < op.ptr[lr + 1]; ++k)
          if (op.idx[k] >= op.nown) boundary[c] = 1;
    for (PetscInt c = 0; c < nb; ++c) nbnd += boundary[c];
    PetscCallMPI(MPI_Allreduce(&nbnd, &gbnd, 1, MPIU_INT, MPI_SUM, P.comm));
    if (s.boundary_omega > 0) omega_b = s.boundary_omega;
    else adapt = gbnd > 0;
    res->boundary_contacts = gbnd;
  } else {
    adapt = s.omega <= 0;
  }
  const char *name = gauss_seidel ? "nlgs" : "jacobi";
  // Anderson acceleration of the sweep (s.anderson = m > 0). An accelerated step whose
  // error exceeds 10 times the minimum (the sweep map is only piecewise linear: an
  // extrapolation across a change of the contact states can overshoot) is replaced by the
  // plain sweep it was made from and the history is dropped (going back to the best
  // iterate instead makes the deterministic iteration repeat the same overshoot); the
  // history is also dropped after a relaxation halving.
  // The acceleration can also hurt: on a dense frictional 2D packing (tests/test_export.cpp,
  // 191 contacts) it stagnates near 1e-3 where the plain sweeps reach 1e-8 in 45 000
  // sweeps, whatever m, damping or period of the extrapolation. So whenever the best error
  // of the accelerated iterate fails to halve within max(100, 25 m) of its sweeps, a plain
  // iterate is started from its best iterate and both are swept side by side (a race, two
  // sweeps per iteration) until one's best error is 10 times below the other's: the loser
  // is dropped (a lost plain iterate only ends the race: the next stagnant window starts
  // another one; a lost accelerated iterate leaves the plain one for the rest of the
  // solve). The first to reach the tolerance ends the solve. A 10-fold lead, not the
  // progress over one window, decides: plain sweeps from a fresh start gain quickly
  // before their slow rate shows (boxes stack, jacobi, 3 ranks: x 0.73 in 500 plain
  // sweeps against x 0.82 in the stagnant accelerated window, and hundreds of times
  // slower than the accelerated iterate afterwards).
  const PetscInt m_aa = std::max<PetscInt>(0, s.anderson);
  const PetscInt aa_window = std::max<PetscInt>(100, 25 * m_aa);
  SweepIterate A, B;  // A: the solve's iterate (accelerated when m > 0); B: the plain racer
  for (SweepIterate *I : {&A, &B}) {
    PetscCall(op.make(I->x));
    I->uu.assign(n, 0.0);
    I->best.assign(n, 0.0);
    I->omega = omega; I->omega_b = omega_b;
  }
  A.alive = true;
  A.accelerate = m_aa > 0;
  if (A.accelerate) {
    A.aa.setup(P.comm, m_aa, n);
    A.xk.assign(n, 0.0);
  }
  PetscCall(copy_in(r, A.x.a, n));
  for (PetscInt c = 0; c < nb; ++c) project(d, op.mu[c], &A.x.a[c * d]);  // admissible start
  PetscCall(op.exchange(A.x));

  // Error of I's current x (u = W x + q) after the guards: overshoot of an accelerated step,
  // automatic relaxation. Collective; every rank takes the same decisions (reduced errors).
  auto evaluate = [&](SweepIterate &I, const char *who) -> PetscErrorCode {
    PetscFunctionBeginUser;
    for (;;) {
      op.apply(I.x.a.data(), I.uu.data());
      NcpError e;
      PetscCall(op.error(I.x.a.data(), I.uu.data(), &e));
      I.err = e.stop_value();
      if (I.last_accelerated && !(I.err <= 10 * I.best_err)) {
        std::copy(I.aa.g_prev.begin(), I.aa.g_prev.end(), I.x.a.begin());
        PetscCall(op.exchange(I.x));
        I.aa.reset();
        I.last_accelerated = false;
        ++I.overshoots;
        if (s.monitor)
          PetscCall(PetscPrintf(P.comm, "  anderson: error %.3e > 10 x best: plain sweep instead, history dropped\n",
                                I.err));
        continue;
      }
      if (adapt && I.halvings < 8 && std::isfinite(I.best_err) && !(I.err <= 1e2 * I.best_err)) {
        std::copy(I.best.begin(), I.best.end(), I.x.a.begin());
        PetscCall(op.exchange(I.x));
        if (gauss_seidel) I.omega_b *= 0.5;
        else I.omega *= 0.5;
        ++I.halvings;
        if (I.accelerate) I.aa.reset();
        I.last_accelerated = false;
        PetscCall(PetscInfo(nullptr, "%s (%s): error %g > 100 x best %g: relaxation halved to %g\n", name, who, I.err,
                            I.best_err, gauss_seidel ? I.omega_b : I.omega));
        if (s.monitor)
          PetscCall(PetscPrintf(P.comm, "  %s relaxation halved to %g\n", who, gauss_seidel ? I.omega_b : I.omega));
        continue;
      }
      break;
    }
    if (I.err < I.best_err) {
      I.best_err = I.err;
      std::copy(I.x.a.begin(), I.x.a.begin() + n, I.best.begin());
    }
    PetscFunctionReturn(0);
  };
  // One sweep of I (plus its Anderson step) and the ghost update.
  double qc[3], rc[3];
  auto sweep_once = [&](SweepIterate &I) -> PetscErrorCode {
    PetscFunctionBeginUser;
    PetscCall(PetscLogEventBegin(ev_sweep, 0, 0, 0, 0));
    if (I.accelerate) std::copy(I.x.a.begin(), I.x.a.begin() + n, I.xk.begin());
    double *x = I.x.a.data();
    for (PetscInt c = 0; c < nb; ++c) {
      const double *Wc = &op.diag[c * d * d];
      double *xc = &x[c * d];
      for (PetscInt a = 0; a < d; ++a) {
        if (gauss_seidel) {
          qc[a] = op.q[c * d + a] + op.offdiag(c * d + a, x);
        } else {  // u from the previous sweep minus this contact's own part
          double own = 0;
          for (PetscInt b = 0; b < d; ++b) own += Wc[a * d + b] * xc[b];
          qc[a] = I.uu[c * d + a] - own;
        }
        rc[a] = xc[a];
      }
      local_solve(d, Wc, qc, op.mu[c], rc);
      const double w = boundary[c] ? I.omega_b : I.omega;
      for (PetscInt a = 0; a < d; ++a) xc[a] = w * rc[a] + (1 - w) * xc[a];
    }
    if (I.accelerate) {
      // x holds g(x_k); xk becomes x_k+1, admissible
      bool acc = false;
      PetscCall(I.aa.step(x, I.xk.data(), &acc));
      if (acc)
        for (PetscInt c = 0; c < nb; ++c) project(d, op.mu[c], &I.xk[c * d]);
      I.last_accelerated = acc;
      std::copy(I.xk.begin(), I.xk.end(), I.x.a.begin());
    }
    PetscCall(op.exchange(I.x));
    PetscCall(PetscLogEventEnd(ev_sweep, 0, 0, 0, 0));
    PetscFunctionReturn(0);
  };

  Stopper stop(s, P.comm, name);
  PetscInt work = 0;            // sweeps done (both iterates during a race)
  PetscInt a_sweeps = 0;        // sweeps of A
  PetscInt phase_start = 0;     // A's sweep count at the start of its current window
  double phase_best = std::numeric_limits<double>::infinity();
  PetscInt races = 0, aa_off_sweep = -1;
  SweepIterate *winner = &A;
  for (;;) {
    if (A.alive) PetscCall(evaluate(A, "accelerated"));
    if (B.alive) PetscCall(evaluate(B, "plain"));
    if (A.alive && a_sweeps == 0) phase_best = A.best_err;
    // the race: a 10-fold lead of the best errors decides
    if (A.alive && B.alive) {
      if (!(B.best_err * 10 > A.best_err)) {
        A.alive = false;
        aa_off_sweep = work;
        if (s.monitor)
          PetscCall(PetscPrintf(P.comm, "  anderson: plain iterate 10 x ahead (%.3e against %.3e) at sweep %" PetscInt_FMT ": plain sweeps from now on\n",
                                B.best_err, A.best_err, work));
      } else if (!(A.best_err * 10 > B.best_err)) {
        B.alive = false;
        phase_start = a_sweeps; phase_best = A.best_err;
        if (s.monitor)
          PetscCall(PetscPrintf(P.comm, "  anderson: accelerated iterate 10 x ahead (%.3e against %.3e) at sweep %" PetscInt_FMT ": race ended\n",
                                A.best_err, B.best_err, work));
      }
    }
    // a stagnant accelerated window starts a race
    if (A.alive && A.accelerate && !B.alive && a_sweeps - phase_start >= aa_window) {
      if (!(A.best_err <= 0.5 * phase_best) && A.err > s.tol) {
        std::copy(A.best.begin(), A.best.end(), B.x.a.begin());
        PetscCall(op.exchange(B.x));
        B.alive = true;
        B.best_err = std::numeric_limits<double>::infinity();
        B.omega = A.omega; B.omega_b = A.omega_b; B.halvings = A.halvings;
        ++races;
        if (s.monitor)
          PetscCall(PetscPrintf(P.comm, "  anderson: best error x %.3g in %" PetscInt_FMT " sweeps: plain iterate started from the best one at sweep %" PetscInt_FMT "\n",
                                A.best_err / phase_best, aa_window, work));
        PetscCall(evaluate(B, "plain"));
      }
      phase_start = a_sweeps; phase_best = A.best_err;
    }
    // the reported iterate: the alive one with the smaller current error
    winner = !A.alive ? &B : (!B.alive ? &A : (B.err < A.err ? &B : &A));
    bool done = false;
    PetscCall(stop.check(work, winner->err, &done, &res->status));
    res->sweeps = work;
    if (done) break;
    if (A.alive) { PetscCall(sweep_once(A)); ++a_sweeps; ++work; }
    if (B.alive) { PetscCall(sweep_once(B)); ++work; }
  }
  if (res->status != "converged") {
    // not converged: the best iterate seen (the last one may be an extrapolation)
    SweepIterate *bi = !A.alive ? &B : (!B.alive ? &A : (B.best_err < A.best_err ? &B : &A));
    if (std::isfinite(bi->best_err)) {
      std::copy(bi->best.begin(), bi->best.end(), bi->x.a.begin());
      PetscCall(op.exchange(bi->x));
      op.apply(bi->x.a.data(), bi->uu.data());
    }
    winner = bi;
  }
  res->omega = winner->omega;
  res->boundary_omega = winner->omega_b;
  res->anderson = m_aa;
  res->anderson_restarts = A.overshoots;
  res->anderson_races = races;
  res->anderson_off_sweep = aa_off_sweep;
  PetscCall(copy_out(winner->x.a.data(), r, n));
  PetscCall(copy_out(winner->uu.data(), u, n));
  PetscCall(LocalOp::free(A.x));
  PetscCall(LocalOp::free(B.x));
  PetscCall(op.destroy());
  PetscFunctionReturn(0);
}

PetscErrorCode solve_nlgs(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r, Vec u,
                          AssembledSolveResult *res)
{
  PetscFunctionBeginUser;
  PetscCall(solve_splitting(P, s, r, u, res, true));
  PetscFunctionReturn(0);
}

PetscErrorCode solve_jacobi(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r, Vec u,
                            AssembledSolveResult *res)
{
  PetscFunctionBeginUser;
  PetscCall(solve_splitting(P, s, r, u, res, false));
  PetscFunctionReturn(0);
}

// Accelerated projected gradient (Mazhar, Tasora, Negrut 2015, APGD with adaptive restart).
PetscErrorCode solve_apgd(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r, Vec u,
                          AssembledSolveResult *res)
{
  LocalOp op;
  LocalOp::Buf x, y, v;
  PetscFunctionBeginUser;
  PetscCall(op.setup(P));
  PetscCall(op.make(x));
  PetscCall(op.make(y));
  PetscCall(op.make(v));
  const PetscInt d = op.d, nb = op.nb, n = op.nown;
  // L ~ lambda_max(W) by power iteration from a deterministic start.
  double L = 0;
  PetscCall(power_lambda_max(op, v, s.power_its, nullptr, &L));
  PetscCheck(L > 0 && std::isfinite(L), P.comm, PETSC_ERR_NOT_CONVERGED, "apgd: power iteration gave L = %g", L);
  L *= 1.05;
  const double t = 1.0 / L;
  PetscCall(copy_in(r, x.a, n));
  for (PetscInt c = 0; c < nb; ++c) project(d, op.mu[c], &x.a[c * d]);
  std::copy(x.a.begin(), x.a.begin() + n, y.a.begin());
  PetscCall(op.exchange(x));
  PetscCall(op.exchange(y));
  std::vector<double> ux(n), g(n), xnew(n), best_r(n), best_u(n);
  // -cd_apgd_s_every K > 0: s = mu |u_t| frozen for K iterations (a convex cone QP between
  // refreshes), then recomputed at x and the momentum restarted: a fixed point on s.
  std::vector<double> sfrozen(s.s_every > 0 ? (size_t)nb : 0);
  double theta = 1, best_err = std::numeric_limits<double>::infinity();
  Stopper stop(s, P.comm, "apgd");
  for (PetscInt k = 0;; ++k) {
    op.apply(x.a.data(), ux.data());
    NcpError e;
    PetscCall(op.error(x.a.data(), ux.data(), &e));
    if (e.stop_value() < best_err) {
      best_err = e.stop_value();
      std::copy(x.a.begin(), x.a.begin() + n, best_r.begin());
      std::copy(ux.begin(), ux.end(), best_u.begin());
    }
    bool done = false;
    PetscCall(stop.check(k, e.stop_value(), &done, &res->status));
    res->sweeps = k;
    if (done) break;
    PetscCall(PetscLogEventBegin(ev_sweep, 0, 0, 0, 0));
    if (!sfrozen.empty() && k % s.s_every == 0) {
      for (PetscInt c = 0; c < nb; ++c) {
        double nt = 0;
        for (PetscInt a = 1; a < d; ++a) nt += ux[c * d + a] * ux[c * d + a];
        sfrozen[c] = op.mu[c] * std::sqrt(nt);
      }
      std::copy(x.a.begin(), x.a.begin() + n, y.a.begin());  // restart: the map changed
      theta = 1;
      PetscCall(op.exchange(y));
    }
    // Gradient of the de Saxce map at y, projected step.
    op.apply(y.a.data(), g.data());
    for (PetscInt c = 0; c < nb; ++c) {
      double *gc = &g[c * d];
      double nt = 0;
      for (PetscInt a = 1; a < d; ++a) nt += gc[a] * gc[a];
      gc[0] += sfrozen.empty() ? op.mu[c] * std::sqrt(nt) : sfrozen[c];
      for (PetscInt a = 0; a < d; ++a) xnew[c * d + a] = y.a[c * d + a] - t * gc[a];
      project(d, op.mu[c], &xnew[c * d]);
    }
    const double theta_new = 0.5 * (-theta * theta + theta * std::sqrt(theta * theta + 4));
    const double beta = theta * (1 - theta) / (theta * theta + theta_new);
    double loc = 0, dot;
    for (PetscInt i = 0; i < n; ++i) loc += g[i] * (xnew[i] - x.a[i]);
    PetscCallMPI(MPI_Allreduce(&loc, &dot, 1, MPI_DOUBLE, MPI_SUM, P.comm));
    if (dot > 0) {  // adaptive restart
      std::copy(xnew.begin(), xnew.end(), y.a.begin());
      theta = 1;
    } else {
      for (PetscInt i = 0; i < n; ++i) y.a[i] = xnew[i] + beta * (xnew[i] - x.a[i]);
      theta = theta_new;
    }
    std::copy(xnew.begin(), xnew.end(), x.a.begin());
    PetscCall(op.exchange(x));
    PetscCall(op.exchange(y));
    PetscCall(PetscLogEventEnd(ev_sweep, 0, 0, 0, 0));
  }
  if (res->status != "converged") {
    // Return the best iterate (Mazhar et al.).
    PetscCall(copy_out(best_r.data(), r, n));
    PetscCall(copy_out(best_u.data(), u, n));
  } else {
    PetscCall(copy_out(x.a.data(), r, n));
    PetscCall(copy_out(ux.data(), u, n));
  }
  PetscCall(LocalOp::free(x));
  PetscCall(LocalOp::free(y));
  PetscCall(LocalOp::free(v));
  PetscCall(op.destroy());
  PetscFunctionReturn(0);
}

// ---- vi: SNESVI on the frictionless normal LCP ----
struct ViCtx {
  Mat Wnn = nullptr;
  Vec qn = nullptr;
  double norm_q = 1;
  const AssembledSolveSettings *s = nullptr;
  Stopper *stop = nullptr;
  std::string *status = nullptr;
  PetscInt sweeps = 0;
};

PetscErrorCode vi_function(SNES, Vec x, Vec f, void *ctx)
{
  ViCtx *c = (ViCtx *)ctx;
  PetscFunctionBeginUser;
  PetscCall(MatMultAdd(c->Wnn, x, c->qn, f));
  PetscFunctionReturn(0);
}

// A fresh copy of W_nn each call: the reduced-space solver may scale the Jacobian in place.
PetscErrorCode vi_jacobian(SNES, Vec, Mat J, Mat, void *ctx)
{
  ViCtx *c = (ViCtx *)ctx;
  PetscFunctionBeginUser;
  PetscCall(MatCopy(c->Wnn, J, SAME_NONZERO_PATTERN));
  PetscFunctionReturn(0);
}

// ||min(x, W_nn x + q_n)|| / ||q||, checked after every Newton step.
PetscErrorCode vi_converged(SNES snes, PetscInt it, PetscReal, PetscReal, PetscReal, SNESConvergedReason *reason,
                            void *ctx)
{
  ViCtx *c = (ViCtx *)ctx;
  Vec x, f;
  PetscFunctionBeginUser;
  PetscCall(SNESGetSolution(snes, &x));
  PetscCall(VecDuplicate(x, &f));
  PetscCall(MatMultAdd(c->Wnn, x, c->qn, f));
  const PetscScalar *xa, *fa;
  PetscInt n;
  PetscCall(VecGetLocalSize(x, &n));
  PetscCall(VecGetArrayRead(x, &xa));
  PetscCall(VecGetArrayRead(f, &fa));
  double loc = 0, glob;
  for (PetscInt i = 0; i < n; ++i) {
    const double m = std::min(PetscRealPart(xa[i]), PetscRealPart(fa[i]));
    loc += m * m;
  }
  PetscCall(VecRestoreArrayRead(x, &xa));
  PetscCall(VecRestoreArrayRead(f, &fa));
  PetscCall(VecDestroy(&f));
  MPI_Comm comm;
  PetscCall(PetscObjectGetComm((PetscObject)snes, &comm));
  PetscCallMPI(MPI_Allreduce(&loc, &glob, 1, MPI_DOUBLE, MPI_SUM, comm));
  const double err = std::sqrt(glob) / c->norm_q;
  bool done = false;
  PetscCall(c->stop->check(it, err, &done, c->status));
  c->sweeps = it;
  *reason = SNES_CONVERGED_ITERATING;
  if (done) {
    if (*c->status == "converged") *reason = SNES_CONVERGED_FNORM_ABS;
    else if (*c->status == "diverged") *reason = SNES_DIVERGED_FNORM_NAN;
    else *reason = SNES_DIVERGED_MAX_IT;
  }
  PetscFunctionReturn(0);
}

PetscErrorCode solve_vi(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r, Vec u,
                        AssembledSolveResult *res)
{
  PetscFunctionBeginUser;
  const PetscInt d = P.dim, nb = P.n_owned();
  PetscInt rstart;
  PetscCall(MatGetOwnershipRange(P.W, &rstart, nullptr));
  IS isn;
  PetscCall(ISCreateStride(P.comm, nb, rstart, d, &isn));
  ViCtx c;
  PetscCall(MatCreateSubMatrix(P.W, isn, isn, MAT_INITIAL_MATRIX, &c.Wnn));
  Vec x, xl, xu, f;
  PetscCall(MatCreateVecs(c.Wnn, &x, &c.qn));
  PetscCall(VecDuplicate(x, &f));
  PetscCall(VecDuplicate(x, &xl));
  PetscCall(VecDuplicate(x, &xu));
  PetscCall(VecSet(xl, 0.0));
  PetscCall(VecSet(xu, PETSC_INFINITY));
  {
    const PetscScalar *qa, *ra;
    PetscScalar *qn, *xa;
    PetscCall(VecGetArrayRead(P.q, &qa));
    PetscCall(VecGetArrayRead(r, &ra));
    PetscCall(VecGetArray(c.qn, &qn));
    PetscCall(VecGetArray(x, &xa));
    for (PetscInt k = 0; k < nb; ++k) {
      qn[k] = qa[k * d];
      xa[k] = std::max(0.0, PetscRealPart(ra[k * d]));
    }
    PetscCall(VecRestoreArrayRead(P.q, &qa));
    PetscCall(VecRestoreArrayRead(r, &ra));
    PetscCall(VecRestoreArray(c.qn, &qn));
    PetscCall(VecRestoreArray(x, &xa));
  }
  PetscReal nq;
  PetscCall(VecNorm(P.q, NORM_2, &nq));
  c.norm_q = nq > 0 ? nq : 1.0;
  Stopper stop(s, P.comm, "vi");
  c.s = &s; c.stop = &stop; c.status = &res->status;
  Mat J;
  PetscCall(MatDuplicate(c.Wnn, MAT_COPY_VALUES, &J));
  SNES snes;
  PetscCall(SNESCreate(P.comm, &snes));
  PetscCall(SNESSetOptionsPrefix(snes, "cd_vi_"));
  PetscCall(SNESSetType(snes, SNESVINEWTONRSLS));
  PetscCall(SNESSetFunction(snes, f, vi_function, &c));
  PetscCall(SNESSetJacobian(snes, J, J, vi_jacobian, &c));
  PetscCall(SNESVISetVariableBounds(snes, xl, xu));
  PetscCall(SNESSetTolerances(snes, 0, 0, 0, s.max_sweeps, 100 * s.max_sweeps + 1000));
  {
    KSP ksp;
    PC pc;
    PetscMPIInt size;
    PetscCallMPI(MPI_Comm_size(P.comm, &size));
    PetscCall(SNESGetKSP(snes, &ksp));
    PetscCall(KSPSetType(ksp, KSPPREONLY));
    PetscCall(KSPGetPC(ksp, &pc));
    PetscCall(PCSetType(pc, PCLU));
    if (size > 1) PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERMUMPS));
  }
  PetscCall(SNESSetFromOptions(snes));
  PetscCall(SNESSetConvergenceTest(snes, vi_converged, &c, nullptr));
  res->status = "max_sweeps";
  PetscCall(SNESSolve(snes, nullptr, x));
  SNESConvergedReason reason;
  PetscCall(SNESGetConvergedReason(snes, &reason));
  if (reason < 0 && res->status == "converged") res->status = "diverged";
  if (reason < 0 && reason != SNES_DIVERGED_MAX_IT && res->status != "diverged") {
    // e.g. a failed line search: keep the iterate but say it did not converge
    PetscCall(PetscInfo(snes, "vi: SNES stopped with reason %s\n", SNESConvergedReasons[reason]));
    if (res->status != "converged") res->status = "diverged";
  }
  res->sweeps = c.sweeps;
  {
    const PetscScalar *xa;
    PetscScalar *ra;
    PetscCall(VecGetArrayRead(x, &xa));
    PetscCall(VecGetArray(r, &ra));
    for (PetscInt k = 0; k < nb; ++k) {
      ra[k * d] = xa[k];
      for (PetscInt a = 1; a < d; ++a) ra[k * d + a] = 0;
    }
    PetscCall(VecRestoreArrayRead(x, &xa));
    PetscCall(VecRestoreArray(r, &ra));
  }
  PetscCall(assembled_compute_u(P, r, u));
  PetscCall(assembled_error_lcp(P, r, &res->error_lcp));
  res->frictionless = true;
  PetscCall(SNESDestroy(&snes));
  PetscCall(MatDestroy(&J));
  PetscCall(MatDestroy(&c.Wnn));
  PetscCall(VecDestroy(&c.qn));
  PetscCall(VecDestroy(&x));
  PetscCall(VecDestroy(&xl));
  PetscCall(VecDestroy(&xu));
  PetscCall(VecDestroy(&f));
  PetscCall(ISDestroy(&isn));
  PetscFunctionReturn(0);
}

PetscFunctionList solver_list = nullptr;
PetscBool solvers_registered = PETSC_FALSE;

PetscErrorCode solver_list_finalize()
{
  PetscFunctionBeginUser;
  PetscCall(PetscFunctionListDestroy(&solver_list));
  solvers_registered = PETSC_FALSE;
  PetscFunctionReturn(0);
}

} // namespace

// ---------------------------------------------------------------------------------------
// Registry, options, driver
// ---------------------------------------------------------------------------------------

PetscErrorCode assembled_solver_register(const char name[], AssembledSolverFn fn)
{
  PetscFunctionBeginUser;
  PetscCall(PetscFunctionListAdd(&solver_list, name, fn));
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_solver_register_all()
{
  PetscFunctionBeginUser;
  if (solvers_registered) PetscFunctionReturn(0);
  solvers_registered = PETSC_TRUE;
  PetscCall(register_events());
  PetscCall(assembled_solver_register("nlgs", solve_nlgs));
  PetscCall(assembled_solver_register("jacobi", solve_jacobi));
  PetscCall(assembled_solver_register("apgd", solve_apgd));
  PetscCall(assembled_solver_register("vi", solve_vi));
  PetscCall(PetscRegisterFinalize(solver_list_finalize));
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_solver_exists(const char name[], PetscBool *found)
{
  PetscFunctionBeginUser;
  PetscCall(assembled_solver_register_all());
  AssembledSolverFn fn = nullptr;
  PetscCall(PetscFunctionListFind(solver_list, name, &fn));
  *found = fn ? PETSC_TRUE : PETSC_FALSE;
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_settings_from_options(MPI_Comm comm, AssembledSolveSettings *s)
{
  char type[256];
  PetscFunctionBeginUser;
  PetscCall(assembled_solver_register_all());
  PetscCall(PetscStrncpy(type, s->type.c_str(), sizeof(type)));
  PetscReal tol = s->tol, omega = s->omega, bomega = s->boundary_omega, divf = s->divergence_factor;
  PetscOptionsBegin(comm, "cd_", "Assembled contact problem solver (nscd)", "NCP");
  PetscCall(PetscOptionsFList("-solver_type", "Solver: nlgs, jacobi, apgd, vi (frictionless reference)",
                              "assembled_solve", solver_list, type, type, sizeof(type), nullptr));
  PetscCall(NscdOptionsReal("-tol", "Stop when ||F||/||q|| <= tol (natural map)", "assembled_solve", tol, &tol,
                             nullptr));
  PetscCall(NscdOptionsInt("-max_sweeps", "Maximum number of sweeps (iterations)", "assembled_solve",
                            s->max_sweeps, &s->max_sweeps, nullptr));
  PetscCall(NscdOptionsReal("-omega", "Relaxation (<= 0: solver default, nlgs 1, jacobi min(1, 1.5/lambda_max(D^-1 W)) halved on growth)", "assembled_solve",
                             omega, &omega, nullptr));
  PetscCall(NscdOptionsReal("-nlgs_boundary_omega",
                             "nlgs: relaxation of the contacts coupled to another rank (<= 0: automatic, from omega, halved on growth)",
                             "assembled_solve", bomega, &bomega, nullptr));
  PetscCall(NscdOptionsInt("-apgd_power_its", "Power iterations for L = lambda_max(W) (apgd)", "assembled_solve",
                            s->power_its, &s->power_its, nullptr));
  PetscCall(NscdOptionsInt("-apgd_s_every", "apgd: freeze the de Saxce term mu|u_t| for this many iterations, then refresh it and restart (0: refresh every iteration)",
                            "assembled_solve", s->s_every, &s->s_every, nullptr));
  PetscCall(NscdOptionsInt("-anderson", "nlgs, jacobi: Anderson acceleration over the last m sweeps (0: plain sweeps)",
                            "assembled_solve", s->anderson, &s->anderson, nullptr));
  PetscCall(NscdOptionsReal("-divergence_factor", "Error growth over its minimum that counts as divergence",
                             "assembled_solve", divf, &divf, nullptr));
  PetscCall(PetscOptionsBool("-monitor", "Print the error after every sweep", "assembled_solve", s->monitor,
                             &s->monitor, nullptr));
  PetscOptionsEnd();
  s->type = type;
  s->tol = tol;
  s->omega = omega;
  s->boundary_omega = bomega;
  s->divergence_factor = divf;
  {
    PetscBool found;
    PetscCall(assembled_solver_exists(type, &found));
    PetscCheck(found, comm, PETSC_ERR_ARG_UNKNOWN_TYPE,
               "Unknown solver type -cd_solver_type %s (nlgs, jacobi, apgd, vi; see -help)", type);
  }
  // ||F(0)||/||q|| <= 1 for the natural map: a tolerance of 1 or more accepts r = 0.
  PetscCheck(tol > 0 && tol < 1, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_tol %g must lie in (0, 1): the error ||F||/||q|| of r = 0 is at most 1", (double)tol);
  PetscCheck(s->max_sweeps >= 0, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_max_sweeps must be >= 0");
  PetscCheck(omega < 2 && bomega < 2, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_omega and -cd_nlgs_boundary_omega must be < 2");
  PetscCheck(divf > 1, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_divergence_factor must be > 1");
  PetscCheck(s->power_its >= 1, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_apgd_power_its must be >= 1");
  PetscCheck(s->s_every >= 0, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_apgd_s_every must be >= 0");
  PetscCheck(s->anderson >= 0 && s->anderson <= 100, comm, PETSC_ERR_ARG_OUTOFRANGE, "-cd_anderson must be in [0, 100]");
  PetscFunctionReturn(0);
}

PetscErrorCode assembled_solve(const AssembledProblem &P, const AssembledSolveSettings &s, Vec r, Vec u,
                               AssembledSolveResult *res)
{
  PetscFunctionBeginUser;
  PetscCall(assembled_solver_register_all());
  AssembledSolverFn fn = nullptr;
  PetscCall(PetscFunctionListFind(solver_list, s.type.c_str(), &fn));
  PetscCheck(fn, P.comm, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown solver type %s (-cd_solver_type)", s.type.c_str());
  *res = AssembledSolveResult();
  res->solver = s.type;
  PetscCallMPI(MPI_Barrier(P.comm));
  PetscCall(PetscLogEventBegin(ev_solve, 0, 0, 0, 0));
  const double t0 = MPI_Wtime();
  PetscCall((*fn)(P, s, r, u, res));
  double dt = MPI_Wtime() - t0;
  PetscCall(PetscLogEventEnd(ev_solve, 0, 0, 0, 0));
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &dt, 1, MPI_DOUBLE, MPI_MAX, P.comm));
  res->time = dt;
  // The reported error is always recomputed from W, q, mu (MatMult), not the solver's own;
  // a result that violates Signorini is never "converged", whatever its natural-map error.
  PetscCall(assembled_error(P, r, &res->err));
  if (res->status == "converged" && !(res->err.signorini <= s.tol)) res->status = "max_sweeps";
  PetscFunctionReturn(0);
}

} // namespace nscd
