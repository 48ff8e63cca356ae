// The assembled solvers' local operator (assembled_op.hpp): work-array copies, block
// inverses, power iterations.
#include "assembled_op.hpp"

#include <cmath>

namespace nscd {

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

} // namespace nscd
