// The particle problem of a step as an assembled problem u = W R + q (from_particles.hpp).
#include "nscd/ncp/from_particles.hpp"

#include "nscd/ncp/kernels.hpp"
#include "solver_impl.hpp"

#include <petscmat.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <vector>

namespace nscd {

namespace {

// Column of body dof d (0: vx, 1: vy, 2: w) of the body with global number b.
inline PetscInt body_col(PetscInt b, int d) { return 3 * b + d; }

// The contact velocity at R = 0 (with the gap term) of every owned row, layout order:
// v0 = v - M^-1 H^T R on a copy of the bodies (every local row removed, then the ghost
// update of the distributed driver removes the rows other ranks own).
PetscErrorCode free_velocity(const NcpProblem &P, PetscMPIInt size, std::vector<double> *q)
{
  PetscFunctionBeginUser;
  Contacts C = *P.c;
  NcpProblem Z;
  P.work_copy(&Z, &C);
  // Owned rows here; foreign rows come back with the exchange (their owners' values, 0).
  for (PetscInt k = 0; k < C.pp.n_owned; ++k) {
    ContactRow &r = C.pp.row[k];
    if (r.rn != 0 || r.rt != 0) pp_apply(r, Z.body[r.i], Z.body[r.j], -r.rn, -r.rt);
    r.rn = r.rt = 0;
  }
  for (PetscInt k = 0; k < C.pw.n_owned; ++k) {
    ContactRow &r = C.pw.row[k];
    if (r.rn != 0 || r.rt != 0) pw_apply_acc(Z, r, Z.body[r.i], -r.rn, -r.rt);
    r.rn = r.rt = 0;
  }
  if (size > 1) {
    PetscCall(NcpSyncWalls(Z));
    PetscCall(Z.exchanger->exchange(Z));
  } else {
    // One rank: the foreign rows (none expected) are removed directly.
    for (PetscInt k = C.pp.n_owned; k < C.pp.size(); ++k) {
      ContactRow &r = C.pp.row[k];
      if (r.rn != 0 || r.rt != 0) pp_apply(r, Z.body[r.i], Z.body[r.j], -r.rn, -r.rt);
      r.rn = r.rt = 0;
    }
  }
  q->resize(2 * (size_t)C.n_owned());
  size_t m = 0;
  for (PetscInt k = 0; k < C.pp.n_owned; ++k, ++m) {
    const ContactRow &r = C.pp.row[k];
    pp_velocity(r, Z.body[r.i], Z.body[r.j], (*q)[2 * m], (*q)[2 * m + 1]);
  }
  for (PetscInt k = 0; k < C.pw.n_owned; ++k, ++m) {
    const ContactRow &r = C.pw.row[k];
    pw_velocity(r, Z.body[r.i], Z.wall[r.j], (*q)[2 * m], (*q)[2 * m + 1]);
  }
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode NcpExportAssembled(const NcpProblem &P, AssembledProblem *A)
{
  MPI_Comm comm = P.comm;
  PetscMPIInt size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  PetscCheck(P.c && P.layout, comm, PETSC_ERR_ARG_WRONGSTATE, "NcpExportAssembled: the problem is not assembled");
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  const PetscInt npp = pp.n_owned, npw = pw.n_owned, n = npp + npw;
  PetscInt rstart, rend, N;
  PetscCall(PetscLayoutGetRange(P.layout, &rstart, &rend));
  PetscCall(PetscLayoutGetSize(P.layout, &N));
  PetscCheck(rend - rstart == 2 * n, PETSC_COMM_SELF, PETSC_ERR_PLIB, "NcpExportAssembled: layout does not match the owned contacts");
  if (size > 1) {
    const bool keys = (PetscInt)pp.key.size() >= npp && (PetscInt)pw.key.size() >= npw;
    int ok = keys && P.exchanger ? 1 : 0, all = 0;
    PetscCallMPI(MPI_Allreduce(&ok, &all, 1, MPI_INT, MPI_MIN, comm));
    PetscCheck(all, comm, PETSC_ERR_ARG_WRONGSTATE,
               "NcpExportAssembled on %d ranks needs the contact keys (global particle ids) and the problem's Exchanger", (int)size);
  }
  // Global body numbers: local indices on one rank, global ids (from the keys) otherwise.
  auto bid_i = [&](const ContactList &L, PetscInt k) -> PetscInt {
    return size == 1 ? (PetscInt)L.row[k].i : (PetscInt)(std::uint32_t)(L.key[k] >> 32);
  };
  auto bid_j = [&](const ContactList &L, PetscInt k) -> PetscInt {
    return size == 1 ? (PetscInt)L.row[k].j : (PetscInt)(std::uint32_t)(L.key[k] & 0xffffffffu);
  };
  PetscInt nb = 0;
  if (size == 1) nb = (PetscInt)P.body.size();
  else {
    PetscInt mx = -1;
    for (PetscInt k = 0; k < npp; ++k) mx = std::max({mx, bid_i(pp, k), bid_j(pp, k)});
    for (PetscInt k = 0; k < npw; ++k) mx = std::max(mx, bid_i(pw, k));
    PetscCallMPI(MPI_Allreduce(&mx, &nb, 1, MPIU_INT, MPI_MAX, comm));
    nb += 1;
  }
  const PetscInt nw = (PetscInt)P.wall.size(), ncol = 3 * nb + nw;

  // H: rows = owned contacts (N, T), columns = mobile body dofs; M^-1 on H's columns.
  Mat H, Ht, WH;
  Vec minv;
  PetscCall(MatCreateAIJ(comm, 2 * n, PETSC_DECIDE, PETSC_DETERMINE, ncol, 6, nullptr, 6, nullptr, &H));
  PetscCall(MatSetOption(H, MAT_NEW_NONZERO_ALLOCATION_ERR, PETSC_FALSE));
  PetscCall(MatCreateVecs(H, &minv, nullptr));
  PetscCall(VecSet(minv, 0.0));
  {
    PetscInt cols[6];
    PetscScalar vn[6], vt[6];
    std::vector<PetscInt> mcol;
    std::vector<PetscScalar> mval;
    auto add_body = [&](const BodyRow &b, PetscInt id, double sgn, double nx, double ny, int &c) {
      if (b.inv_m > 0) {
        cols[c] = body_col(id, 0); vn[c] = sgn * nx; vt[c] = -sgn * ny; ++c;
        cols[c] = body_col(id, 1); vn[c] = sgn * ny; vt[c] = sgn * nx; ++c;
        mcol.push_back(body_col(id, 0)); mval.push_back(b.inv_m);
        mcol.push_back(body_col(id, 1)); mval.push_back(b.inv_m);
      }
      if (b.inv_I > 0 && b.r > 0) {
        cols[c] = body_col(id, 2); vn[c] = 0; vt[c] = -b.r; ++c;
        mcol.push_back(body_col(id, 2)); mval.push_back(b.inv_I);
      }
    };
    PetscInt row = rstart;
    for (PetscInt k = 0; k < npp; ++k, row += 2) {
      const ContactRow &r = pp.row[k];
      int c = 0;
      // u = H v: (v_j - v_i).n, (v_j - v_i).t - w_i r_i - w_j r_j (kernels.hpp).
      add_body(P.body[r.i], bid_i(pp, k), -1.0, r.nx, r.ny, c);
      add_body(P.body[r.j], bid_j(pp, k), +1.0, r.nx, r.ny, c);
      PetscCall(MatSetValues(H, 1, &row, c, cols, vn, INSERT_VALUES));
      const PetscInt rt = row + 1;
      PetscCall(MatSetValues(H, 1, &rt, c, cols, vt, INSERT_VALUES));
    }
    for (PetscInt k = 0; k < npw; ++k, row += 2) {
      const ContactRow &r = pw.row[k];
      const WallRow &wl = P.wall[r.j];
      int c = 0;
      add_body(P.body[r.i], bid_i(pw, k), -1.0, r.nx, r.ny, c);
      if (wl.inv_m > 0) {
        // The wall's free velocity along its axis (its tangential one is prescribed).
        const PetscInt wc = 3 * nb + r.j;
        cols[c] = wc;
        vn[c] = wl.axis == 1 ? r.ny : r.nx;
        vt[c] = wl.axis == 1 ? r.nx : -r.ny;
        ++c;
        mcol.push_back(wc); mval.push_back(wl.inv_m);
      }
      PetscCall(MatSetValues(H, 1, &row, c, cols, vn, INSERT_VALUES));
      const PetscInt rt = row + 1;
      PetscCall(MatSetValues(H, 1, &rt, c, cols, vt, INSERT_VALUES));
    }
    if (!mcol.empty()) PetscCall(VecSetValues(minv, (PetscInt)mcol.size(), mcol.data(), mval.data(), INSERT_VALUES));
  }
  PetscCall(MatAssemblyBegin(H, MAT_FINAL_ASSEMBLY));
  PetscCall(MatAssemblyEnd(H, MAT_FINAL_ASSEMBLY));
  PetscCall(VecAssemblyBegin(minv));
  PetscCall(VecAssemblyEnd(minv));
  PetscCall(MatTranspose(H, MAT_INITIAL_MATRIX, &Ht));
  PetscCall(MatDiagonalScale(Ht, minv, nullptr));
  PetscCall(MatMatMult(H, Ht, MAT_INITIAL_MATRIX, PETSC_DEFAULT, &WH));
  PetscCall(MatDestroy(&Ht));
  PetscCall(MatDestroy(&H));
  PetscCall(VecDestroy(&minv));

  // W with block size 2 on the contact layout (the loader's form: MPIAIJ from local CSR).
  std::vector<PetscInt> ia(2 * n + 1, 0), ja;
  std::vector<PetscScalar> va;
  std::vector<PetscInt> ghosts;
  for (PetscInt row = rstart; row < rend; ++row) {
    PetscInt nc;
    const PetscInt *cols;
    const PetscScalar *vals;
    PetscCall(MatGetRow(WH, row, &nc, &cols, &vals));
    for (PetscInt k = 0; k < nc; ++k) {
      ja.push_back(cols[k]);
      va.push_back(vals[k]);
      if (cols[k] < rstart || cols[k] >= rend) ghosts.push_back(cols[k] / 2);
    }
    ia[row - rstart + 1] = (PetscInt)ja.size();
    PetscCall(MatRestoreRow(WH, row, &nc, &cols, &vals));
  }
  PetscCall(MatDestroy(&WH));
  std::sort(ghosts.begin(), ghosts.end());

  *A = AssembledProblem();
  A->comm = comm;
  A->dim = 2;
  A->n_contacts = N / 2;
  A->cstart = rstart / 2;
  A->cend = rend / 2;
  A->n_ghost = (PetscInt)(std::unique(ghosts.begin(), ghosts.end()) - ghosts.begin());
  A->original.resize(n);
  std::iota(A->original.begin(), A->original.end(), A->cstart);
  PetscCall(MatCreate(comm, &A->W));
  PetscCall(MatSetSizes(A->W, 2 * n, 2 * n, N, N));
  PetscCall(MatSetBlockSize(A->W, 2));
  PetscCall(MatSetType(A->W, MATMPIAIJ));
  PetscCall(MatMPIAIJSetPreallocationCSR(A->W, ia.data(), ja.empty() ? nullptr : ja.data(), va.empty() ? nullptr : va.data()));

  std::vector<double> q;
  PetscCall(free_velocity(P, size, &q));
  PetscCall(MatCreateVecs(A->W, nullptr, &A->q));
  PetscCall(VecSetBlockSize(A->q, 2));
  {
    PetscScalar *a;
    PetscCall(VecGetArray(A->q, &a));
    std::copy(q.begin(), q.end(), a);
    PetscCall(VecRestoreArray(A->q, &a));
  }
  PetscCall(VecCreateMPI(comm, n, N / 2, &A->mu));
  {
    PetscScalar *a;
    PetscCall(VecGetArray(A->mu, &a));
    for (PetscInt k = 0; k < npp; ++k) a[k] = P.friction ? P.mu_p : 0.0;
    for (PetscInt k = 0; k < npw; ++k) a[npp + k] = P.friction ? pw.mu[k] : 0.0;
    PetscCall(VecRestoreArray(A->mu, &a));
  }
  PetscFunctionReturn(0);
}

} // namespace nscd
