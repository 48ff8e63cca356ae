// "newton" for the particle (matrix-free) NCP, with friction: the particle realisation of the
// type newton (its assembled one: assembled.cpp in this folder), built like vi's.
//
// No solver code of its own: the step's problem is exported to the assembled form
// (NcpExportAssembled: W = H M^-1 H^T as a MATMPIAIJ on NcpProblem::layout, q = H v0 +
// g/dt e_N, mu per contact) and solved by the assembled newton through a solver object of
// that type with the same settings. The warm start (the rows' current R) is the initial guess.
// Afterwards R (both components) is written into the owned rows with its velocity changes
// applied to the bodies and walls (v = v0 + M^-1 H^T R, as the sweeps do), and on more than
// one rank one wall reduction and one Exchanger update refresh the foreign rows and the ghost
// bodies, so NcpFinalError, residual() and store_velocities() see the state of any variant.
//
// Stopping: the assembled error divides by ||q|| of the exported q, the particle path's by
// sqrt(NcpProblem::q_norm2) (without q_T when frictionless), so the tolerance handed over is
// -cd_tol sqrt(q_norm2) / ||q||: the same absolute bound. The final error is recomputed by
// NcpFinalError from the bodies' velocities; a "converged" whose recomputed error exceeds
// -cd_tol is reported as max_sweeps.
//
// SolveStats: sweeps = outer Newton iterations; time_sweeps = the assembled solve; time_exchange
// = export, write-back and the ghost update; contact_updates = contacts times iterations.
// Rolling friction is rejected with PETSC_ERR_SUP (the export has no rolling row).
#include "nscd/ncp/from_particles.hpp"
#include "nscd/ncp/kernels.hpp"
#include "newton.hpp"

#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace nscd {

PetscErrorCode NcpNewtonSolveParticle(NcpSolver S, NcpProblem &P, SolveStats *st)
{
  const SolverOptions &o = S->opt;
  PetscFunctionBeginUser;
  *st = SolveStats();
  PetscCheck(!P.rolling, P.comm, PETSC_ERR_SUP, "-cd_solver_type newton has no rolling friction: set -cd_mu_roll 0 (mu_r = %g)", P.mu_r);
  double n_glob = 0;
  PetscCall(NcpCountRows(P, st, &n_glob));
  if (n_glob == 0) PetscFunctionReturn(0);

  const double t_start = MPI_Wtime();
  AssembledProblem A;
  PetscCall(NcpExportAssembled(P, &A));
  Vec r, u;
  PetscCall(P.impulses(&r));
  PetscCall(VecDuplicate(A.q, &u));
  PetscReal nq_full;
  PetscCall(VecNorm(A.q, NORM_2, &nq_full));
  const double qn = std::sqrt(P.q_norm2);

  SolverOptions s = o;
  s.type = "newton";
  s.tol = o.tol * (qn > 0 ? qn : 1.0) / (nq_full > 0 ? nq_full : 1.0);
  s.tol = std::min(s.tol, 0.5);
  AssembledSolveResult res;
  const double t_solve = MPI_Wtime();
  {
    NcpSolver V;
    PetscCall(NcpSolverCreate(P.comm, &V));
    PetscCall(NcpSolverSetOptionsPrefix(V, S->prefix.c_str()));
    PetscCall(NcpSolverSetOptions(V, s));
    V->monitors = S->monitors;
    V->default_monitor = S->default_monitor;
    const PetscErrorCode ierr = NcpSolverSolveAssembled(V, A, r, u, &res);
    if (!ierr) *static_cast<NewtonData *>(S->data) = *static_cast<NewtonData *>(V->data);
    PetscCall(NcpSolverDestroy(&V));
    PetscCall(ierr);
  }
  st->time_exchange += t_solve - t_start;
  st->time_sweeps = res.time;

  // Write back: owned rows get R, bodies and walls the velocity changes.
  const double t_back = MPI_Wtime();
  PetscCall(NcpWriteBackExported(P, r, P.friction, true));
  PetscCall(VecDestroy(&r));
  PetscCall(VecDestroy(&u));
  PetscCall(AssembledDestroy(&A));
  st->time_exchange += MPI_Wtime() - t_back;

  st->sweeps = res.sweeps;
  st->contact_updates = n_glob * (double)res.sweeps;
  NcpReason reason = res.reason;
  PetscCall(NcpFinalError(P, st));
  if (!std::isfinite(st->error)) reason = NcpReason::DivergedNanOrInf;
  else if ((int)reason > 0 && !(st->error <= o.tol && st->error_signorini <= o.tol)) {
    PetscCall(PetscInfo(nullptr, "newton: converged on the exported problem (error %g) but the particle error is %g (Signorini %g) > tol %g\n",
                        res.err.error, st->error, st->error_signorini, o.tol));
    reason = NcpReason::DivergedMaxSweeps;
  }
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

} // namespace nscd
