// The NCP solver object (solver.hpp): lifecycle, registry, the common options, the one
// convergence test, monitors, and the package initialisation (class id, log events, the
// type registry and its finalizer).
#include "nscd/base/options.hpp"

#include <petsctime.h>

#include <algorithm>
#include <cmath>

#include "solver_impl.hpp"

namespace nscd {

PetscLogEvent NCP_Solve = 0, NCP_Sweep = 0, ASM_Distribute = 0, ASM_Partition = 0;

namespace {

PetscFunctionList type_list = nullptr;
std::vector<std::string> type_names;  // the registered names, in registration order
PetscBool package_initialized = PETSC_FALSE;
PetscClassId ncp_classid = 0;

PetscErrorCode finalize_package()
{
  PetscFunctionBeginUser;
  PetscCall(PetscFunctionListDestroy(&type_list));
  type_names.clear();
  package_initialized = PETSC_FALSE;
  PetscFunctionReturn(0);
}

const char *const convergence_names[] = {"natural", "local", "global"};

PetscErrorCode add_type(const char name[], NcpSolverCreateFn fn)
{
  PetscFunctionBeginUser;
  PetscCall(PetscFunctionListAdd(&type_list, name, fn));
  if (std::find(type_names.begin(), type_names.end(), name) == type_names.end()) type_names.push_back(name);
  PetscFunctionReturn(0);
}

} // namespace

const char *NcpReasonName(NcpReason r)
{
  switch (r) {
  case NcpReason::Iterating: return "iterating";
  case NcpReason::ConvergedTol: return "converged_tol";
  case NcpReason::ConvergedCriterionI: return "converged_criterion_I";
  case NcpReason::ConvergedCriterionII: return "converged_criterion_II";
  case NcpReason::ConvergedEmpty: return "converged_empty";
  case NcpReason::DivergedMaxSweeps: return "diverged_max_sweeps";
  case NcpReason::DivergedNanOrInf: return "diverged_nan_or_inf";
  case NcpReason::DivergedGrowth: return "diverged_growth";
  case NcpReason::DivergedBreakdown: return "diverged_breakdown";
  }
  return "unknown";
}

SolveStatus NcpReasonStatus(NcpReason r)
{
  if ((int)r > 0) return SolveStatus::Converged;
  if (r == NcpReason::DivergedMaxSweeps || r == NcpReason::Iterating) return SolveStatus::MaxSweeps;
  return SolveStatus::Diverged;
}

void NcpSetReason(SolveStats *st, NcpReason r)
{
  st->reason = r;
  st->status = NcpReasonStatus(r);
}

double NcpConvergenceTest::value(double error, double signorini)
{
  if (std::isnan(error) || std::isnan(signorini)) return std::numeric_limits<double>::quiet_NaN();
  return error > signorini ? error : signorini;
}

NcpReason NcpConvergenceTest::check(PetscInt sweep, double error, double signorini, bool max_check)
{
  const double v = value(error, signorini);
  NcpReason r = NcpReason::Iterating;
  if (!std::isfinite(v)) r = NcpReason::DivergedNanOrInf;
  else if (sweep > warmup && v > factor * std::max(v_min, 1e-300)) r = NcpReason::DivergedGrowth;
  else if (v <= tol && sweep >= min_sweeps) r = NcpReason::ConvergedTol;
  else if (max_check && sweep >= max_sweeps) r = NcpReason::DivergedMaxSweeps;
  if (std::isfinite(v)) v_min = std::min(v_min, v);
  return r;
}

PetscErrorCode NcpInitializePackage()
{
  PetscFunctionBeginUser;
  if (package_initialized) PetscFunctionReturn(0);
  package_initialized = PETSC_TRUE;
  if (!ncp_classid) {
    PetscCall(PetscClassIdRegister("NSCD contact solver", &ncp_classid));
    PetscCall(PetscLogEventRegister("NcpSolve", ncp_classid, &NCP_Solve));
    PetscCall(PetscLogEventRegister("NcpSweep", ncp_classid, &NCP_Sweep));
    PetscCall(PetscLogEventRegister("AsmDistribute", ncp_classid, &ASM_Distribute));
    PetscCall(PetscLogEventRegister("AsmPartition", ncp_classid, &ASM_Partition));
  }
  PetscCall(add_type("nlgs", NcpCreate_NLGS));
  PetscCall(add_type("jacobi", NcpCreate_Jacobi));
  PetscCall(add_type("mixed", NcpCreate_Mixed));
  PetscCall(add_type("colored", NcpCreate_Colored));
  PetscCall(add_type("apgd", NcpCreate_APGD));
  PetscCall(add_type("vi", NcpCreate_VI));
  PetscCall(add_type("anderson", NcpCreate_Anderson));
  PetscCall(add_type("newton", NcpCreate_Newton));
  PetscCall(PetscRegisterFinalize(finalize_package));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverRegister(const char name[], NcpSolverCreateFn fn)
{
  PetscFunctionBeginUser;
  PetscCall(NcpInitializePackage());
  PetscCall(add_type(name, fn));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverTypeNames(std::vector<std::string> *names)
{
  PetscFunctionBeginUser;
  PetscCall(NcpInitializePackage());
  *names = type_names;
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverTypeSupports(const char type[], PetscBool *particle, PetscBool *assembled)
{
  NcpSolver S;
  PetscFunctionBeginUser;
  PetscCall(NcpSolverCreate(PETSC_COMM_SELF, &S));
  PetscCall(NcpSolverSetType(S, type));
  *particle = S->ops.solve_particle ? PETSC_TRUE : PETSC_FALSE;
  *assembled = S->ops.solve_assembled ? PETSC_TRUE : PETSC_FALSE;
  PetscCall(NcpSolverDestroy(&S));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverCreate(MPI_Comm comm, NcpSolver *S)
{
  PetscFunctionBeginUser;
  PetscCall(NcpInitializePackage());
  *S = new _p_NcpSolver;
  (*S)->comm = comm;
  PetscFunctionReturn(0);
}

namespace {
PetscErrorCode destroy_type(NcpSolver S)
{
  PetscFunctionBeginUser;
  if (S->ops.destroy) PetscCall(S->ops.destroy(S));
  S->data = nullptr;
  S->ops = NcpSolverOps();
  if (S->npc) PetscCall(NcpSolverDestroy(&S->npc));
  S->type.clear();
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode NcpSolverSetType(NcpSolver S, const char type[])
{
  NcpSolverCreateFn fn = nullptr;
  PetscFunctionBeginUser;
  if (S->type == type) PetscFunctionReturn(0);
  PetscCall(PetscFunctionListFind(type_list, type, &fn));
  PetscCheck(fn, S->comm, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown solver type -%ssolver_type %s (see -help for the list)", S->prefix.c_str(), type);
  PetscCall(destroy_type(S));
  S->type = type;
  S->opt.type = type;
  PetscCall(fn(S));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverGetType(NcpSolver S, const char **type)
{
  PetscFunctionBeginUser;
  *type = S->type.c_str();
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverSetOptionsPrefix(NcpSolver S, const char prefix[])
{
  PetscFunctionBeginUser;
  S->prefix = prefix ? prefix : "";
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverSetTolerances(NcpSolver S, double tol, PetscInt max_sweeps)
{
  PetscFunctionBeginUser;
  if (tol != (double)PETSC_DEFAULT) S->opt.tol = tol;
  if (max_sweeps != PETSC_DEFAULT) S->opt.max_sweeps = max_sweeps;
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverSetOptions(NcpSolver S, const SolverOptions &o)
{
  PetscFunctionBeginUser;
  PetscCall(NcpSolverSetType(S, o.type.c_str()));
  S->opt = o;
  S->default_monitor = o.monitor;
  if (S->npc) PetscCall(NcpSolverDestroy(&S->npc));  // rebuilt from the new settings at the next solve
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverGetOptions(NcpSolver S, const SolverOptions **o)
{
  PetscFunctionBeginUser;
  *o = &S->opt;
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverSetFromOptions(NcpSolver S)
{
  char type[64];
  PetscBool set;
  PetscFunctionBeginUser;
  PetscCall(NcpInitializePackage());
  SolverOptions &o = S->opt;
  PetscCall(PetscStrncpy(type, S->type.empty() ? o.type.c_str() : S->type.c_str(), sizeof type));
  PetscInt conv = (PetscInt)o.convergence;
  PetscOptionsBegin(S->comm, S->prefix.c_str(), S->prefix == "cd_" ? "Contact solver options" : "Inner contact solver options", "NcpSolver");
  PetscCall(PetscOptionsFList("-solver_type", "NCP solver", "NcpSolverSetType", type_list, type, type, sizeof type, &set));
  PetscCall(NcpSolverSetType(S, type));
  if (!S->inner) {
    PetscCall(NscdOptionsReal("-tol", "Tolerance on the natural-map error ||F||/||q|| (and the Signorini residual)", "NcpSolverSetTolerances", o.tol, &o.tol, &set));
    PetscCall(NscdOptionsInt("-max_sweeps", "Sweep (iteration) cap per solve", "NcpSolverSetTolerances", o.max_sweeps, &o.max_sweeps, &set));
    PetscCall(NscdOptionsReal("-divergence_factor", "Error growth over its minimum that counts as divergence", "NcpSolverSetFromOptions", o.divergence_factor, &o.divergence_factor, &set));
    PetscCall(PetscOptionsBool("-monitor", "Print the convergence of every solve", "NcpSolverMonitorSet", o.monitor, &o.monitor, &set));
    PetscCall(PetscOptionsEList("-convergence", "Particle path: stopping test: natural-map error <= tol, thesis criterion I (local) or II (global) < alpha", "NcpSolverSetFromOptions", convergence_names, 3, convergence_names[conv], &conv, &set));
    PetscCall(NscdOptionsReal("-alpha", "Particle path: threshold of the thesis criteria I and II", "NcpSolverSetFromOptions", o.alpha, &o.alpha, &set));
    PetscCall(NscdOptionsInt("-min_sweeps", "Particle path: minimum sweeps per solve", "NcpSolverSetFromOptions", o.min_sweeps, &o.min_sweeps, &set));
    PetscCall(NscdOptionsInt("-check_interval", "Sweeps between natural-map error checks (particle path; the assembled plain nlgs/jacobi: at most this many, fewer as the error nears the tolerance)", "NcpSolverSetFromOptions", o.check_interval, &o.check_interval, &set));
  }
  o.convergence = (Convergence)conv;
  if (S->ops.setfromoptions) PetscCall(S->ops.setfromoptions(S, PetscOptionsObject));
  PetscOptionsEnd();
  S->default_monitor = o.monitor;
  o.type = S->type;
  // ||F(0)||/||q|| <= 1 for the natural map: a tolerance of 1 or more accepts r = 0.
  PetscCheck(o.tol > 0 && o.tol < 1, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%stol %g must lie in (0, 1): the error ||F||/||q|| of r = 0 is at most 1", S->prefix.c_str(), o.tol);
  PetscCheck(o.max_sweeps >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%smax_sweeps %" PetscInt_FMT " must be >= 0", S->prefix.c_str(), o.max_sweeps);
  PetscCheck(o.divergence_factor > 1, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sdivergence_factor must be > 1", S->prefix.c_str());
  PetscCheck(o.alpha > 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%salpha %g must be positive", S->prefix.c_str(), o.alpha);
  PetscCheck(o.check_interval >= 1, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%scheck_interval must be >= 1", S->prefix.c_str());
  if (S->ops.setfromoptions_after) PetscCall(S->ops.setfromoptions_after(S));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverCreateInner(NcpSolver S)
{
  PetscFunctionBeginUser;
  if (S->npc) PetscCall(NcpSolverDestroy(&S->npc));
  PetscCall(NcpSolverCreate(S->comm, &S->npc));
  PetscCall(NcpSolverSetOptionsPrefix(S->npc, (S->prefix + "npc_").c_str()));
  S->npc->inner = true;
  SolverOptions inner = S->opt;
  inner.type = S->opt.npc_type;
  PetscCall(NcpSolverSetOptions(S->npc, inner));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverMonitorSet(NcpSolver S, NcpMonitorFn fn, void *ctx)
{
  PetscFunctionBeginUser;
  S->monitors.push_back({fn, ctx});
  PetscFunctionReturn(0);
}

PetscErrorCode NcpMonitorDefault(NcpSolver S, const NcpMonitorInfo &info, void *)
{
  PetscFunctionBeginUser;
  if (info.note) PetscCall(PetscPrintf(S->comm, "  %s\n", info.note));
  else if (info.crit_local >= 0)
    PetscCall(PetscPrintf(S->comm, "  %s sweep %4" PetscInt_FMT " crit_I %.3e crit_II %.3e\n", S->type.c_str(), info.sweep, info.crit_local, info.crit_global));
  else PetscCall(PetscPrintf(S->comm, "  %s sweep %4" PetscInt_FMT " error %.6e\n", S->type.c_str(), info.sweep, info.error));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverMonitor(NcpSolver S, const NcpMonitorInfo &info)
{
  PetscFunctionBeginUser;
  if (S->default_monitor) PetscCall(NcpMonitorDefault(S, info, nullptr));
  for (const auto &m : S->monitors) PetscCall(m.fn(S, info, m.ctx));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverMonitorNote(NcpSolver S, PetscInt sweep, const char *note)
{
  PetscFunctionBeginUser;
  if (!S->default_monitor && S->monitors.empty()) PetscFunctionReturn(0);
  NcpMonitorInfo info;
  info.sweep = sweep;
  info.note = note;
  PetscCall(NcpSolverMonitor(S, info));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverSolveParticle(NcpSolver S, NcpProblem &P, SolveStats *st)
{
  PetscFunctionBeginUser;
  PetscCheck(!S->type.empty(), S->comm, PETSC_ERR_ORDER, "NcpSolverSetType() before the solve");
  PetscCheck(S->ops.solve_particle, S->comm, PETSC_ERR_SUP, "-cd_solver_type %s has no particle solve", S->type.c_str());
  PetscCall(S->ops.solve_particle(S, P, st));
  S->reason = st->reason;
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverSolveAssembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res)
{
  PetscFunctionBeginUser;
  PetscCheck(!S->type.empty(), S->comm, PETSC_ERR_ORDER, "NcpSolverSetType() before the solve");
  PetscCheck(S->ops.solve_assembled, S->comm, PETSC_ERR_SUP, "-cd_solver_type %s has no solve for assembled problems (nscd-solve)", S->type.c_str());
  *res = AssembledSolveResult();
  res->solver = S->type;
  PetscCallMPI(MPI_Barrier(P.comm));
  PetscCall(PetscLogEventBegin(NCP_Solve, 0, 0, 0, 0));
  const double t0 = MPI_Wtime();
  PetscCall(S->ops.solve_assembled(S, P, r, u, res));
  double dt = MPI_Wtime() - t0;
  PetscCall(PetscLogEventEnd(NCP_Solve, 0, 0, 0, 0));
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &dt, 1, MPI_DOUBLE, MPI_MAX, P.comm));
  res->time = dt;
  // The reported error is always recomputed from W, q, mu (MatMult), not the solver's own;
  // a result that violates Signorini is never "converged", whatever its natural-map error.
  PetscCall(AssembledError(P, r, &res->err));
  if ((int)res->reason > 0 && !(res->err.signorini <= S->opt.tol)) res->reason = NcpReason::DivergedMaxSweeps;
  if (res->reason == NcpReason::Iterating) res->reason = NcpReason::DivergedMaxSweeps;
  res->status = to_string(NcpReasonStatus(res->reason));
  S->reason = res->reason;
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverGetConvergedReason(NcpSolver S, NcpReason *reason)
{
  PetscFunctionBeginUser;
  *reason = S->reason;
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverView(NcpSolver S, PetscViewer v)
{
  const SolverOptions &o = S->opt;
  PetscFunctionBeginUser;
  PetscCall(PetscViewerASCIIPrintf(v, "  solver %s: tol %g max_sweeps %" PetscInt_FMT " divergence_factor %g convergence %s", S->type.c_str(), o.tol, o.max_sweeps,
                                   o.divergence_factor, convergence_names[(int)o.convergence]));
  if (o.convergence != Convergence::Natural) PetscCall(PetscViewerASCIIPrintf(v, " alpha %g", o.alpha));
  PetscCall(PetscViewerASCIIPrintf(v, "\n"));
  if (S->ops.view) PetscCall(S->ops.view(S, v));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverGetReport(NcpSolver S, std::vector<NcpReportField> *fields)
{
  PetscFunctionBeginUser;
  fields->clear();
  if (S->ops.report) PetscCall(S->ops.report(S, fields));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolverDestroy(NcpSolver *S)
{
  PetscFunctionBeginUser;
  if (!*S) PetscFunctionReturn(0);
  PetscCall(destroy_type(*S));
  delete *S;
  *S = nullptr;
  PetscFunctionReturn(0);
}

SolverOptions SolverOptionsAssembledDefaults()
{
  SolverOptions o;
  o.type = "anderson";
  o.npc_type = "nlgs";
  o.tol = 1e-8;
  o.max_sweeps = 10000;
  o.omega = 0;           // the type's default (jacobi: from lambda_max)
  o.boundary_omega = 0;  // automatic, halved on growth
  return o;
}

PetscErrorCode NcpSolve(NcpProblem &P, const SolverOptions &o, SolveStats *st)
{
  NcpSolver S;
  PetscFunctionBeginUser;
  PetscCall(NcpSolverCreate(P.comm, &S));
  PetscCall(NcpSolverSetOptions(S, o));
  const PetscErrorCode ierr = NcpSolverSolveParticle(S, P, st);
  PetscCall(NcpSolverDestroy(&S));
  PetscCall(ierr);
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolveAssembled(const AssembledProblem &P, const SolverOptions &o, Vec r, Vec u, AssembledSolveResult *res)
{
  NcpSolver S;
  PetscFunctionBeginUser;
  PetscCall(NcpSolverCreate(P.comm, &S));
  PetscCall(NcpSolverSetOptions(S, o));
  const PetscErrorCode ierr = NcpSolverSolveAssembled(S, P, r, u, res);
  PetscCall(NcpSolverDestroy(&S));
  PetscCall(ierr);
  PetscFunctionReturn(0);
}

PetscErrorCode SolverOptionsFromCommandLine(SolverOptions *o)
{
  NcpSolver S;
  PetscFunctionBeginUser;
  PetscCall(NcpSolverCreate(PETSC_COMM_WORLD, &S));
  PetscCall(NcpSolverSetOptions(S, *o));
  PetscCall(NcpSolverSetFromOptions(S));
  *o = S->opt;
  PetscCall(NcpSolverDestroy(&S));
  PetscFunctionReturn(0);
}

PetscErrorCode SolverOptionsView(const SolverOptions &o)
{
  NcpSolver S;
  PetscFunctionBeginUser;
  PetscCall(NcpSolverCreate(PETSC_COMM_WORLD, &S));
  PetscCall(NcpSolverSetOptions(S, o));
  PetscCall(NcpSolverView(S, PETSC_VIEWER_STDOUT_WORLD));
  PetscCall(NcpSolverDestroy(&S));
  PetscFunctionReturn(0);
}

} // namespace nscd
