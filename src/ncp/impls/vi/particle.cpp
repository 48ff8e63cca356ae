// "vi" for the particle (matrix-free) NCP: PETSc's SNESVI as a FRICTIONLESS reference (the
// particle realisation of the type vi; its assembled one: assembled.cpp in this folder).
//
// No solver code of its own: the step's problem is exported to the assembled form
// (NcpExportAssembled, src/io/export.cpp: W = H M^-1 H^T as a MATMPIAIJ on
// NcpProblem::layout, q = H v0 + g/dt e_N) and solved by the assembled path's "vi"
// (the same type's assembled solve, through a solver object of type vi): SNESVINEWTONRSLS on the
// normal LCP 0 <= R_n _|_ W_nn R_n + q_n >= 0 (R_t = 0), LU on the reduced (inactive-set)
// system in every Newton step (MUMPS on more than one rank). Its SNES options take the
// prefix -cd_vi_ (e.g. -cd_vi_snes_monitor, -cd_vi_snes_linesearch_type).
// The warm start (the rows' current R_n, projected on R_n >= 0) is the initial guess.
//
// Afterwards the impulses are written into the owned contact rows (R_t = 0) with their
// velocity changes applied to the bodies and walls (v = v0 + M^-1 H^T R, as the sweeps do),
// and on more than one rank one wall reduction and one Exchanger update refresh the
// foreign rows and the ghost bodies, so NcpFinalError, residual() and store_velocities()
// see the same state as after any other variant.
//
// Stopping: the assembled vi tests ||min(R_n, W_nn R_n + q_n)|| / ||q|| after every Newton
// step, with ||q|| over both components of the exported q; for a frictionless problem the
// particle path's natural-map error is ||min(R_n, u_n)|| / ||q_n|| (NcpProblem::q_norm2
// holds only the normal part), so the tolerance handed over is -cd_tol ||q_n|| / ||q||:
// converged in the assembled sense means natural-map error <= -cd_tol here (up to the
// rounding between W R + q and the bodies' incremental velocities; the final error is
// recomputed by NcpFinalError, and a "converged" whose recomputed error exceeds -cd_tol is
// reported as max_sweeps). -cd_max_sweeps caps the Newton steps; -cd_check_interval,
// -cd_min_sweeps, -cd_omega and -cd_convergence do not apply.
//
// SolveStats: sweeps = Newton (SNES) iterations (each one LU solve, KSP preonly);
// time_sweeps = the SNES solve (wall time, max over ranks, factorizations included);
// time_exchange = export, write-back and the ghost update; contact_updates = contacts
// times Newton iterations. status: converged / max_sweeps / diverged (the assembled vi's
// verdict: a NaN/Inf or growing residual, or a SNES failure such as a failed line search).
//
// Friction (mu_P > 0 or any wall with mu > 0) or rolling friction is rejected with
// PETSC_ERR_SUP.
#include "nscd/ncp/from_particles.hpp"
#include "nscd/ncp/kernels.hpp"
#include "../../solver_impl.hpp"

#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace nscd {

PetscErrorCode NcpViSolveParticle(NcpSolver S, NcpProblem &P, SolveStats *st)
{
  const SolverOptions &o = S->opt;
  PetscFunctionBeginUser;
  *st = SolveStats();
  if (P.friction || P.rolling) {
    double mw = 0;
    for (PetscInt k = 0; k < P.c->pw.size() && k < (PetscInt)P.c->pw.mu.size(); ++k) mw = std::max(mw, P.c->pw.mu[k]);
    PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &mw, 1, MPI_DOUBLE, MPI_MAX, P.comm));
    SETERRQ(P.comm, PETSC_ERR_SUP,
            "-cd_solver_type vi is a frictionless reference: set -cd_mu 0 -cd_mu_wall 0 -cd_mu_roll 0 "
            "(this problem has mu_P = %g, largest wall mu in contact %g, mu_r = %g)",
            P.mu_p, mw, P.mu_r);
  }
  double n_glob = 0;
  PetscCall(NcpCountRows(P, st, &n_glob));
  if (n_glob == 0) PetscFunctionReturn(0);

  const double t_start = MPI_Wtime();
  AssembledProblem A;
  PetscCall(NcpExportAssembled(P, &A));
  Vec r, u;
  PetscCall(P.impulses(&r));  // warm start (R_t = 0 for a frictionless problem)
  PetscCall(VecDuplicate(A.q, &u));
  PetscReal nq_full;
  PetscCall(VecNorm(A.q, NORM_2, &nq_full));
  const double qn = std::sqrt(P.q_norm2);

  SolverOptions s = o;
  s.type = "vi";
  // The assembled vi divides by ||q|| (both components; 1 if zero), the particle error by
  // ||q_n|| (or nothing if zero): the same absolute residual bound.
  s.tol = o.tol * (qn > 0 ? qn : 1.0) / (nq_full > 0 ? nq_full : 1.0);
  AssembledSolveResult res;
  const double t_solve = MPI_Wtime();
  {
    NcpSolver V;
    PetscCall(NcpSolverCreate(P.comm, &V));
    PetscCall(NcpSolverSetOptions(V, s));
    V->monitors = S->monitors;
    PetscCall(NcpSolverSolveAssembled(V, A, r, u, &res));
    PetscCall(NcpSolverDestroy(&V));
  }
  st->time_exchange += t_solve - t_start;
  st->time_sweeps = res.time;

  // Write back: owned rows get R_n (R_t = 0), bodies and walls the velocity changes.
  const double t_back = MPI_Wtime();
  PetscCall(NcpWriteBackExported(P, r, false, false));
  PetscCall(VecDestroy(&r));
  PetscCall(VecDestroy(&u));
  PetscCall(AssembledDestroy(&A));
  st->time_exchange += MPI_Wtime() - t_back;

  st->sweeps = res.sweeps;
  st->contact_updates = n_glob * (double)res.sweeps;
  NcpReason reason = res.reason;
  PetscCall(NcpFinalError(P, st));
  if (!std::isfinite(st->error)) reason = NcpReason::DivergedNanOrInf;
  else if (reason == NcpReason::ConvergedTol && st->error > o.tol) {
    PetscCall(PetscInfo(nullptr, "vi: SNESVI converged (LCP residual %g) but the natural-map error is %g > tol %g\n",
                        res.error_lcp, st->error, o.tol));
    reason = NcpReason::DivergedMaxSweeps;
  }
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

} // namespace nscd
