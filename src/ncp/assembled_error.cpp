// The error measure of an assembled problem (DESIGN.md section 1), independent of the
// solvers' local operator: u = W r + q by MatMult.
#include "nscd/ncp/assembled.hpp"

#include <cmath>

#include "assembled_op.hpp"

namespace nscd {

PetscErrorCode AssembledComputeU(const AssembledProblem &P, Vec r, Vec u)
{
  PetscFunctionBeginUser;
  PetscCall(MatMultAdd(P.W, r, P.q, u));
  PetscFunctionReturn(0);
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

PetscErrorCode AssembledError(const AssembledProblem &P, Vec r, NcpError *e)
{
  Vec u;
  PetscFunctionBeginUser;
  PetscCall(VecDuplicate(P.q, &u));
  PetscCall(AssembledComputeU(P, r, u));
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

PetscErrorCode AssembledErrorLCP(const AssembledProblem &P, Vec r, double *e)
{
  Vec u;
  PetscFunctionBeginUser;
  PetscCall(VecDuplicate(P.q, &u));
  PetscCall(AssembledComputeU(P, r, u));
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

} // namespace nscd
