// The NCP solver object: one object for every solver variant on both realisations of the
// contact problem (the particle rows of ncp.hpp, the assembled W of assembled.hpp), in the
// shape of PETSc's KSP/SNES (STYLE.md):
//
//   NcpSolver S;
//   NcpSolverCreate(comm, &S);
//   NcpSolverSetType(S, "nlgs");               // or from -cd_solver_type
//   NcpSolverSetTolerances(S, 1e-8, 10000);     // the app's defaults, before SetFromOptions
//   NcpSolverSetFromOptions(S);                 // common options, then the type's own
//   NcpSolverSolveParticle(S, problem, &stats); // or NcpSolverSolveAssembled(S, P, r, u, &res)
//   NcpSolverGetConvergedReason(S, &reason);
//   NcpSolverView(S, PETSC_VIEWER_STDOUT_WORLD);
//   NcpSolverDestroy(&S);
//
// Types (src/ncp/impls/<type>/, registered by NcpInitializePackage):
//   nlgs      the thesis's hybrid (4.2.4, 9.4.1): projected nonlinear Gauss-Seidel inside a
//             rank, block-Jacobi across ranks; its schedules jacobi, mixed (thesis 9.3.2)
//             and colored are registered as types of their own that share its sweep.
//   apgd      accelerated projected gradient (Mazhar et al. 2015) on the de Saxce map.
//   vi        PETSc SNESVI on the frictionless LCP (a reference).
//   anderson  Anderson mixing wrapped around a sweep type (-cd_npc_solver_type nlgs or
//             jacobi) on both realisations, with the race that protects the plain sweeps.
//   newton    semismooth Newton (Alart-Curnier or natural map; generalised Jacobian, KSP
//             options -cd_newton_), Armijo line search, nlgs sweeps as its fallback;
//             2D and 3D assembled, 2D particle path (exported, as vi).
// Each type fills an ops table (src/ncp/solver_impl.hpp) and keeps its private data.
// Every type stops by the one convergence test (NcpConvergenceTest, natural-map error and
// Signorini residual <= -cd_tol, DESIGN.md section 1; or the thesis's criteria I and II of
// 4.2.4 for the particle sweeps) and reports the reason below; -cd_monitor prints it.
#pragma once
#include "nscd/ncp/assembled.hpp"
#include "nscd/ncp/ncp.hpp"

#include <petscviewer.h>

#include <string>
#include <vector>

namespace nscd {

const char *NcpReasonName(NcpReason r);
// converged / max_sweeps / diverged, the summary's word for a reason.
SolveStatus NcpReasonStatus(NcpReason r);

typedef struct _p_NcpSolver *NcpSolver;

// What a monitor sees after a check (every -cd_check_interval sweeps on the particle
// path; on the assembled path every sweep with acceleration, else spaced by at most
// -cd_check_interval sweeps, NcpFixedPointSolve).
struct NcpMonitorInfo {
  PetscInt sweep = 0;
  double error = 0;          // the stopping value max(||F||, ||min(r_n, u_n)||) / ||q||
  double crit_local = -1;    // thesis criteria (when they are the test), else < 0
  double crit_global = -1;
  const char *note = nullptr;  // an event of the solve (a restart, a halving, a race)
};
typedef PetscErrorCode (*NcpMonitorFn)(NcpSolver, const NcpMonitorInfo &, void *ctx);

PetscErrorCode NcpInitializePackage();
PetscErrorCode NcpSolverCreate(MPI_Comm comm, NcpSolver *S);
PetscErrorCode NcpSolverSetType(NcpSolver S, const char type[]);
PetscErrorCode NcpSolverGetType(NcpSolver S, const char **type);
// Options prefix (default "cd_"; the inner solver of a wrapper: "cd_npc_").
PetscErrorCode NcpSolverSetOptionsPrefix(NcpSolver S, const char prefix[]);
// The app's defaults of -cd_tol and -cd_max_sweeps (PETSC_DEFAULT keeps the current one).
PetscErrorCode NcpSolverSetTolerances(NcpSolver S, double tol, PetscInt max_sweeps);
// Replaces every setting at once (programs that fill a SolverOptions, as the tests do);
// the type is o.type, a wrapper's inner type o.npc_type.
PetscErrorCode NcpSolverSetOptions(NcpSolver S, const SolverOptions &o);
PetscErrorCode NcpSolverGetOptions(NcpSolver S, const SolverOptions **o);
PetscErrorCode NcpSolverSetFromOptions(NcpSolver S);
PetscErrorCode NcpSolverMonitorSet(NcpSolver S, NcpMonitorFn fn, void *ctx);
PetscErrorCode NcpSolverSolveParticle(NcpSolver S, NcpProblem &P, SolveStats *st);
// r: initial guess in, solution out; u out (W r + q). res->err is recomputed from W, q, mu.
PetscErrorCode NcpSolverSolveAssembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res);
PetscErrorCode NcpSolverGetConvergedReason(NcpSolver S, NcpReason *reason);
// The settings (-cd_solver_view prints this after SetFromOptions).
PetscErrorCode NcpSolverView(NcpSolver S, PetscViewer viewer);
// The type's figures of its last solve as (name, value) pairs for the apps' summaries
// (anderson: window, restarts, races; nlgs on the assembled path: relaxation, boundary rows).
struct NcpReportField {
  std::string name;
  double value = 0;
  bool integer = false;
};
PetscErrorCode NcpSolverGetReport(NcpSolver S, std::vector<NcpReportField> *fields);
PetscErrorCode NcpSolverDestroy(NcpSolver *S);

// The registry: a type name and its create routine. Which realisations a type supports:
// NcpSolverTypeSupports (the variant tests loop over the registry with it).
typedef PetscErrorCode (*NcpSolverCreateFn)(NcpSolver);
PetscErrorCode NcpSolverRegister(const char name[], NcpSolverCreateFn fn);
PetscErrorCode NcpSolverTypeNames(std::vector<std::string> *names);
PetscErrorCode NcpSolverTypeSupports(const char type[], PetscBool *particle, PetscBool *assembled);

// The defaults of the assembled app nscd-solve: anderson around nlgs, tol 1e-8, 10000
// sweeps, automatic relaxation (omega 0, boundary_omega 0). (nscd-sim and nscd-bench use
// SolverOptions' own defaults: nlgs, tol 1e-4, 1000 sweeps, boundary_omega 0.5.)
SolverOptions SolverOptionsAssembledDefaults();

// One-call conveniences (create, set, solve, destroy) for code that holds a SolverOptions.
PetscErrorCode NcpSolve(NcpProblem &P, const SolverOptions &o, SolveStats *st);
PetscErrorCode NcpSolveAssembled(const AssembledProblem &P, const SolverOptions &o, Vec r, Vec u, AssembledSolveResult *res);
// Reads the solver options of the command line into *o (a solver is created, set from
// the options and its settings copied out): what nscd-sim and nscd-bench use.
PetscErrorCode SolverOptionsFromCommandLine(SolverOptions *o);
PetscErrorCode SolverOptionsView(const SolverOptions &o);

} // namespace nscd
