// The assembled local problem (assembled.hpp): construction from CSR on rank 0, the
// METIS partition of the contact graph, the gather/scatter in the file's contact order.
#include "nscd/ncp/assembled.hpp"

#include <metis.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "assembled_op.hpp"
#include "nscd/ncp/solver.hpp"

namespace nscd {

PetscErrorCode AssembledFromCsr(MPI_Comm comm, PetscInt dim, const CsrMatrix *W, const double *qin, const double *muin,
                                  PetscBool partition, AssembledProblem *P)
{
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  PetscCall(NcpInitializePackage());
  PetscCall(PetscLogEventBegin(ASM_Distribute, 0, 0, 0, 0));
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  int hdr[3] = {0, 0, 0};  // ok, dim, contacts
  static const CsrMatrix none;
  const CsrMatrix &A = W ? *W : none;
  if (rank == 0 && W && dim > 0 && W->m % dim == 0) {
    hdr[0] = 1; hdr[1] = (int)dim; hdr[2] = W->m / (int)dim;
  }
  PetscCallMPI(MPI_Bcast(hdr, 3, MPI_INT, 0, comm));
  PetscCheck(hdr[0] == 1, comm, PETSC_ERR_ARG_WRONG, "AssembledFromCsr: no consistent problem on rank 0");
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
  PetscCall(PetscLogEventEnd(ASM_Distribute, 0, 0, 0, 0));
  if (partition && size > 1) PetscCall(AssembledPartitionMetis(P));
  PetscFunctionReturn(0);
}

PetscErrorCode AssembledPartitionMetis(AssembledProblem *P)
{
  PetscMPIInt rank, size;
  MPI_Comm comm = P->comm;
  PetscFunctionBeginUser;
  PetscCall(NcpInitializePackage());
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  if (size == 1) {
    P->edge_cut = 0; P->n_ghost = 0;
    PetscFunctionReturn(0);
  }
  PetscCall(PetscLogEventBegin(ASM_Partition, 0, 0, 0, 0));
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
  PetscCall(PetscLogEventEnd(ASM_Partition, 0, 0, 0, 0));
  PetscFunctionReturn(0);
}

PetscErrorCode AssembledDestroy(AssembledProblem *P)
{
  PetscFunctionBeginUser;
  PetscCall(MatDestroy(&P->W));
  PetscCall(VecDestroy(&P->q));
  PetscCall(VecDestroy(&P->mu));
  P->original.clear();
  PetscFunctionReturn(0);
}

PetscErrorCode AssembledCreateVecs(const AssembledProblem &P, Vec *r, Vec *u)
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

PetscErrorCode AssembledGatherOriginal(const AssembledProblem &P, Vec x, std::vector<double> *out)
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

PetscErrorCode AssembledScatterOriginal(const AssembledProblem &P, const std::vector<double> &in, Vec x)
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
  PetscCheck(ok, P.comm, PETSC_ERR_ARG_SIZ, "AssembledScatterOriginal: input has the wrong size");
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

} // namespace nscd
