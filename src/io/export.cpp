// Export of a step's NCP as an FCLIB file (export.hpp).
#include "nscd/io/export.hpp"
#include "nscd/io/fclib.hpp"

#include <petscmat.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

namespace nscd {

PetscErrorCode NcpExportFclib(const NcpProblem &P, const char *path, const char *title, const char *description)
{
  MPI_Comm comm = P.comm;
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  PetscCheck(path && path[0], comm, PETSC_ERR_ARG_NULL, "NcpExportFclib: no file name");
  AssembledProblem A;
  PetscCall(NcpExportAssembled(P, &A));
  Vec R, u;
  PetscCall(P.impulses(&R));
  PetscCall(VecDuplicate(A.q, &u));
  PetscCall(MatMultAdd(A.W, R, A.q, u));
  FclibLocal f;
  FclibSolution sol;
  PetscCall(AssembledGatherOriginal(A, A.q, &f.q));
  PetscCall(AssembledGatherOriginal(A, A.mu, &f.mu));
  PetscCall(AssembledGatherOriginal(A, R, &sol.r));
  PetscCall(AssembledGatherOriginal(A, u, &sol.u));
  PetscCall(VecDestroy(&R));
  PetscCall(VecDestroy(&u));
  // W's rows (layout order = original order) to rank 0.
  PetscInt rstart, rend;
  PetscCall(MatGetOwnershipRange(A.W, &rstart, &rend));
  std::vector<int> len(rend - rstart), col;
  std::vector<double> val;
  for (PetscInt row = rstart; row < rend; ++row) {
    PetscInt nc;
    const PetscInt *cols;
    const PetscScalar *vals;
    PetscCall(MatGetRow(A.W, row, &nc, &cols, &vals));
    len[row - rstart] = (int)nc;
    for (PetscInt k = 0; k < nc; ++k) {
      col.push_back((int)cols[k]);
      val.push_back(PetscRealPart(vals[k]));
    }
    PetscCall(MatRestoreRow(A.W, row, &nc, &cols, &vals));
  }
  const int m = (int)(2 * A.n_contacts);
  std::vector<int> rc(size), rd(size, 0), nzc(size), nzd(size, 0);
  const int my_rows = (int)len.size(), my_nz = (int)col.size();
  PetscCallMPI(MPI_Gather(&my_rows, 1, MPI_INT, rc.data(), 1, MPI_INT, 0, comm));
  PetscCallMPI(MPI_Gather(&my_nz, 1, MPI_INT, nzc.data(), 1, MPI_INT, 0, comm));
  CsrMatrix M;
  std::vector<int> all_len;
  if (rank == 0) {
    for (int k = 1; k < size; ++k) {
      rd[k] = rd[k - 1] + rc[k - 1];
      nzd[k] = nzd[k - 1] + nzc[k - 1];
    }
    all_len.resize(m);
    M.m = M.n = m;
    M.col.resize(nzd[size - 1] + nzc[size - 1]);
    M.val.resize(M.col.size());
  }
  PetscCallMPI(MPI_Gatherv(len.data(), my_rows, MPI_INT, all_len.data(), rc.data(), rd.data(), MPI_INT, 0, comm));
  PetscCallMPI(MPI_Gatherv(col.data(), my_nz, MPI_INT, M.col.data(), nzc.data(), nzd.data(), MPI_INT, 0, comm));
  PetscCallMPI(MPI_Gatherv(val.data(), my_nz, MPI_DOUBLE, M.val.data(), nzc.data(), nzd.data(), MPI_DOUBLE, 0, comm));
  std::string msg;
  if (rank == 0) {
    M.rowptr.assign(m + 1, 0);
    for (int r = 0; r < m; ++r) M.rowptr[r + 1] = M.rowptr[r] + all_len[r];
    f.spacedim = 2;
    f.W = fclib_from_csr(M, -2);
    char buf[256];
    std::snprintf(buf, sizeof buf, "nscd particle NCP: %d contacts, %s", (int)A.n_contacts,
                  P.friction ? "Coulomb friction" : "frictionless (mu = 0)");
    f.title = title && title[0] ? title : "nscd step NCP";
    f.description = description && description[0] ? std::string(description) : std::string(buf);
    f.math_info = "u = W r + q, W = H M^-1 H^T (2D disks and axis-aligned walls), q = H v0 + (gap/dt) e_N, "
                  "components [N, T] per contact; /solution/r = the solver's impulses, /solution/u = W r + q";
    msg = fclib_write_local(path, f, &sol);
  }
  int n_msg = (int)msg.size();
  PetscCallMPI(MPI_Bcast(&n_msg, 1, MPI_INT, 0, comm));
  msg.resize(n_msg);
  if (n_msg > 0) PetscCallMPI(MPI_Bcast(&msg[0], n_msg, MPI_CHAR, 0, comm));
  PetscCall(AssembledDestroy(&A));
  PetscCheck(msg.empty(), comm, PETSC_ERR_FILE_WRITE, "NcpExportFclib: %s", msg.c_str());
  PetscFunctionReturn(0);
}

} // namespace nscd
