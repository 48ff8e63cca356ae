// Private to the assembled realisation (src/ncp/assembled*.cpp and the types' assembled
// solves): the single-contact kernels of dimension d, and the solvers' local operator
// LocalOp, the owned rows of W split into the dense diagonal blocks and the
// off-diagonal-block entries, whose columns index a work array [owned | ghosts].
#pragma once
#include "nscd/ncp/assembled.hpp"

#include <petscvec.h>

#include <algorithm>
#include <vector>

#include "nscd/ncp/local2d.hpp"
#include "nscd/ncp/local3d.hpp"

namespace nscd {

// Log events of the assembled problem (registered by NcpInitializePackage).
extern PetscLogEvent ASM_Distribute, ASM_Partition;

// Contiguous split of n items over size ranks: rank k gets [start(k), start(k+1)).
inline PetscInt split_start(PetscInt n, PetscMPIInt size, PetscMPIInt k)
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


// min(r_n, u_n)^2 of one contact (Signorini's complementarity, NcpError::signorini).
inline double signorini2(const double *r, const double *u)
{
  const double m = std::min(r[0], u[0]);
  return m * m;
}

// Local sums {F^2, q^2, r^2, u^2, min(r_n, u_n)^2} -> NcpError. Collective.
PetscErrorCode finish_error(MPI_Comm comm, const double loc[5], NcpError *e);

struct LocalOp {
  MPI_Comm comm = MPI_COMM_NULL;
  PetscInt d = 0, nb = 0, nown = 0, nghost = 0;
  std::vector<double> diag;   // nb blocks of d*d, row-major
  std::vector<PetscInt> ptr;  // nown + 1
  std::vector<PetscInt> idx;  // into [0, nown + nghost)
  std::vector<double> val;
  std::vector<double> q, mu;
  VecScatter sc = nullptr;    // owned (layout of q) -> ghost columns
  // The same off-diagonal entries as block rows (block CSR): contact c's blocks are
  // [bptr[c], bptr[c + 1]), block k a dense d x d (row-major, zeros where W has none) at
  // bval[k d^2] acting on x[boff[k] .. boff[k] + d), in the order of the scalar rows'
  // columns (so a row's sum is the scalar CSR's, bit for bit). blocked is false when a
  // ghost block lacks a component among the ghost columns (then only the scalar CSR).
  bool blocked = false;
  std::vector<PetscInt> bptr, boff;
  std::vector<double> bval;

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
    build_blocks(gcols);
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

  // The block CSR from the scalar one (see bptr); gcols: the ghost columns' global indices.
  void build_blocks(const std::vector<PetscInt> &gcols)
  {
    blocked = false;
    bptr.assign(nb + 1, 0);
    boff.clear();
    bval.clear();
    // The first column of the block holding x[col] and the column's component.
    auto base_of = [&](PetscInt col, PetscInt *base, PetscInt *comp) {
      if (col < nown) {
        *comp = col % d;
        *base = col - *comp;
        return true;
      }
      const PetscInt gi = col - nown, gc = gcols[gi];
      *comp = gc % d;
      *base = col - *comp;
      if (gi - *comp < 0 || gi - *comp + d > nghost) return false;
      for (PetscInt k = 0; k < d; ++k)
        if (gcols[gi - *comp + k] != gc - *comp + k) return false;
      return true;
    };
    std::vector<PetscInt> where;  // block base -> position among this contact's blocks
    for (PetscInt c = 0; c < nb; ++c) {
      const PetscInt first = (PetscInt)boff.size();
      for (PetscInt a = 0; a < d; ++a) {
        const PetscInt lr = c * d + a;
        for (PetscInt k = ptr[lr]; k < ptr[lr + 1]; ++k) {
          PetscInt base, comp;
          if (!base_of(idx[k], &base, &comp)) return;
          PetscInt pos = -1;
          for (PetscInt m = first; m < (PetscInt)boff.size(); ++m)
            if (boff[m] == base) { pos = m; break; }
          if (pos < 0) {
            pos = (PetscInt)boff.size();
            boff.push_back(base);
            bval.resize(bval.size() + d * d, 0.0);
          }
          bval[pos * d * d + a * d + comp] += val[k];
        }
      }
      bptr[c + 1] = (PetscInt)boff.size();
    }
    // The blocks are in the order in which the contact's rows meet their columns (sorted
    // by MatGetRow), so when every row of a contact has the same blocks (W assembled by
    // dense blocks) each row's sum is the scalar CSR's, bit for bit.
    blocked = true;
  }

  // Off-diagonal-block part of row lr applied to x ([owned | ghost]).
  double offdiag(PetscInt lr, const double *x) const
  {
    double s = 0;
    for (PetscInt k = ptr[lr]; k < ptr[lr + 1]; ++k) s += val[k] * x[idx[k]];
    return s;
  }
  // u = W x (+ q when with_q), owned rows; x must have current ghosts.
  // The same over the block CSR, d fixed at compile time.
  template <int D>
  void apply_blocked(const double *x, double *u, bool with_q) const
  {
    for (PetscInt c = 0; c < nb; ++c) {
      double o[D] = {};
      for (PetscInt k = bptr[c]; k < bptr[c + 1]; ++k) {
        const double *B = &bval[k * D * D], *xj = x + boff[k];
        for (int a = 0; a < D; ++a)
          for (int b = 0; b < D; ++b) o[a] += B[a * D + b] * xj[b];
      }
      const double *Wc = &diag[c * D * D];
      for (int a = 0; a < D; ++a) {
        const PetscInt lr = c * D + a;
        double s = with_q ? q[lr] : 0.0;
        for (int b = 0; b < D; ++b) s += Wc[a * D + b] * x[c * D + b];
        u[lr] = s + o[a];
      }
    }
  }
  void apply(const double *x, double *u, bool with_q = true) const
  {
    if (blocked && d == 2) return apply_blocked<2>(x, u, with_q);
    if (blocked && d == 3) return apply_blocked<3>(x, u, with_q);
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


PetscErrorCode copy_in(Vec v, std::vector<double> &a, PetscInt n);
PetscErrorCode copy_out(const double *a, Vec v, PetscInt n);
// Inverse of a d x d block (d <= 3) by Gauss-Jordan with partial pivoting; false if singular.
bool invert_block(PetscInt d, const double *A, double *Ai);
// lambda_max of W (Di null) or of D^-1 W (Di: the inverted diagonal blocks) by power
// iteration from a deterministic start; v is a work buffer of op.
PetscErrorCode power_lambda_max(const LocalOp &op, LocalOp::Buf &v, PetscInt its, const double *Di, double *lambda);
// Default Jacobi relaxation: omega = min(1, 1.5 / lambda_max(D^-1 W)), D the block diagonal
// of W, lambda_max by power iteration. Linear block Jacobi converges for omega < 2 /
// lambda_max; the margin covers the power iteration's underestimate and the cone. (A
// fixed 0.5 diverges on the boxes stack, lambda_max = 5.2, and 1.5/lambda converged on
// every test problem where Jacobi converges at all.)
PetscErrorCode jacobi_default_omega(const LocalOp &op, PetscInt its, double *omega);

} // namespace nscd
