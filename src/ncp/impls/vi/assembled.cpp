// The type vi: PETSc SNESVI (vinewtonrsls) on the FRICTIONLESS LCP
// 0 <= r_n _|_ W_nn r_n + q_n >= 0 (r_T = 0, tangential ignored), a reference only: its
// stopping test is the package's, on the LCP residual ||min(r_n, W_nn r_n + q_n)|| / ||q||
// (error_lcp). SNES options take the prefix -cd_vi_ (e.g. -cd_vi_snes_monitor). The
// particle realisation (particle.cpp) exports the step's problem and solves it here.
#include <petscsnes.h>

#include <algorithm>
#include <cmath>

#include "../../assembled_op.hpp"
#include "../../solver_impl.hpp"

namespace nscd {

PetscErrorCode NcpViSolveParticle(NcpSolver, NcpProblem &, SolveStats *);

namespace {

struct ViCtx {
  Mat Wnn = nullptr;
  Vec qn = nullptr;
  double norm_q = 1;
  NcpSolver S = nullptr;
  NcpConvergenceTest *test = nullptr;
  NcpReason *reason = nullptr;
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
  NcpMonitorInfo info;
  info.sweep = it;
  info.error = err;
  PetscCall(NcpSolverMonitor(c->S, info));
  *c->reason = c->test->check(it, err, 0.0);
  c->sweeps = it;
  *reason = SNES_CONVERGED_ITERATING;
  if ((int)*c->reason > 0) *reason = SNES_CONVERGED_FNORM_ABS;
  else if (*c->reason == NcpReason::DivergedMaxSweeps) *reason = SNES_DIVERGED_MAX_IT;
  else if (*c->reason != NcpReason::Iterating) *reason = SNES_DIVERGED_FNORM_NAN;
  PetscFunctionReturn(0);
}

PetscErrorCode solve_assembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res)
{
  const SolverOptions &s = S->opt;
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
  NcpConvergenceTest test(s, 0, 0);
  NcpReason ncp_reason = NcpReason::DivergedMaxSweeps;
  c.S = S; c.test = &test; c.reason = &ncp_reason;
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
  PetscCall(SNESSolve(snes, nullptr, x));
  SNESConvergedReason reason;
  PetscCall(SNESGetConvergedReason(snes, &reason));
  if (ncp_reason == NcpReason::Iterating) ncp_reason = NcpReason::DivergedMaxSweeps;
  if (reason < 0 && (int)ncp_reason > 0) ncp_reason = NcpReason::DivergedBreakdown;
  if (reason < 0 && reason != SNES_DIVERGED_MAX_IT && (int)ncp_reason >= -1) {
    // e.g. a failed line search: keep the iterate but say it did not converge
    PetscCall(PetscInfo(snes, "vi: SNES stopped with reason %s\n", SNESConvergedReasons[reason]));
    if ((int)ncp_reason <= 0) ncp_reason = NcpReason::DivergedBreakdown;
  }
  res->reason = ncp_reason;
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
  PetscCall(AssembledComputeU(P, r, u));
  PetscCall(AssembledErrorLCP(P, r, &res->error_lcp));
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

} // namespace

PetscErrorCode NcpCreate_VI(NcpSolver S)
{
  PetscFunctionBeginUser;
  S->ops.solve_assembled = solve_assembled;
  S->ops.solve_particle = NcpViSolveParticle;
  PetscFunctionReturn(0);
}

} // namespace nscd
