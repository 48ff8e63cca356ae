// Private part of the NCP solver object (include/nscd/ncp/solver.hpp): the object, the ops
// table a type fills in its create routine, the one convergence test, and the fixed-point
// map through which a wrapping type (anderson) drives a sweep type on either realisation.
#pragma once
#include "nscd/ncp/solver.hpp"

#include <limits>
#include <string>
#include <vector>

namespace nscd {

class NcpSweepMap;

struct NcpSolverOps {
  // The type's own options (inside the solver's options block).
  PetscErrorCode (*setfromoptions)(NcpSolver, PetscOptionItems *) = nullptr;
  // After the block (a wrapper sets up its inner solver from its own options block).
  PetscErrorCode (*setfromoptions_after)(NcpSolver) = nullptr;
  // The solve on each realisation (null: the type does not support it).
  PetscErrorCode (*solve_particle)(NcpSolver, NcpProblem &, SolveStats *) = nullptr;
  PetscErrorCode (*solve_assembled)(NcpSolver, const AssembledProblem &, Vec r, Vec u, AssembledSolveResult *) = nullptr;
  // Sweep types: one sweep as a fixed-point map x -> g(x), for the wrapping types.
  PetscErrorCode (*map_particle)(NcpSolver, NcpProblem &, NcpSweepMap **) = nullptr;
  PetscErrorCode (*map_assembled)(NcpSolver, const AssembledProblem &, Vec r, NcpSweepMap **) = nullptr;
  PetscErrorCode (*view)(NcpSolver, PetscViewer) = nullptr;
  PetscErrorCode (*report)(NcpSolver, std::vector<NcpReportField> *) = nullptr;
  PetscErrorCode (*destroy)(NcpSolver) = nullptr;
};

struct _p_NcpSolver {
  MPI_Comm comm = MPI_COMM_NULL;
  std::string type;
  std::string prefix = "cd_";
  NcpSolverOps ops;
  void *data = nullptr;      // the type's private data
  SolverOptions opt;         // common options and the sweep settings (opt.type == type)
  NcpSolver npc = nullptr;   // the inner solver of a wrapping type
  NcpReason reason = NcpReason::Iterating;
  struct Monitor {
    NcpMonitorFn fn;
    void *ctx;
  };
  std::vector<Monitor> monitors;
  bool default_monitor = false;  // -cd_monitor
  bool inner = false;            // the inner solver of a wrapper: no stopping options of its own
};

// The inner solver of a wrapping type: prefix <S's prefix>npc_, no stopping options of its
// own, S's settings with the type S->opt.npc_type (not a wrapper).
PetscErrorCode NcpSolverCreateInner(NcpSolver S);

// Calls every monitor of S (collective values: every rank calls with the same info).
PetscErrorCode NcpSolverMonitor(NcpSolver S, const NcpMonitorInfo &info);
// The default monitor of -cd_monitor: one line per check, "  <type> sweep N error E".
PetscErrorCode NcpMonitorDefault(NcpSolver S, const NcpMonitorInfo &info, void *);
// A monitor line for an event of the solve (info.note), through the monitors.
PetscErrorCode NcpSolverMonitorNote(NcpSolver S, PetscInt sweep, const char *note);

// The one stopping rule of every type (natural-map measure, DESIGN.md section 1): the
// value v = max(error, signorini) (NaN if either is), checked
//   v NaN/Inf                               -> DivergedNanOrInf
//   v > factor * (its minimum so far), once sweep > warmup  -> DivergedGrowth
//   v <= tol and sweep >= min_sweeps        -> ConvergedTol
//   sweep >= max_sweeps                     -> DivergedMaxSweeps
struct NcpConvergenceTest {
  double tol = 1e-4, factor = 1e6;
  PetscInt max_sweeps = 1000, min_sweeps = 0, warmup = 0;
  double v_min = std::numeric_limits<double>::infinity();
  NcpConvergenceTest() = default;
  NcpConvergenceTest(const SolverOptions &o, PetscInt warmup_sweeps, PetscInt min_sweeps_)
    : tol(o.tol), factor(o.divergence_factor), max_sweeps(o.max_sweeps), min_sweeps(min_sweeps_), warmup(warmup_sweeps)
  {
  }
  static double value(double error, double signorini);
  // The reason after a check at `sweep` (Iterating: go on). max_check: apply the
  // max_sweeps rule here (the assembled loops; the particle loops end by their bound).
  NcpReason check(PetscInt sweep, double error, double signorini, bool max_check = true);
};

// One sweep of a sweep type as a map x -> g(x) on the owned unknowns (n of them: contacts x
// components, in the realisation's row order), for the wrapping types. The map holds the
// current iterate and everything that follows from it (the bodies' velocities on the
// particle path, u = W x + q on the assembled one, the ghosts).
class NcpSweepMap {
public:
  virtual ~NcpSweepMap() = default;
  MPI_Comm comm = MPI_COMM_NULL;
  PetscInt n = 0;
  double updates = 0;   // contact updates of one sweep, all ranks
  // Relaxation of the sweep: omega for every row, omega_b for the rows coupled to another
  // rank. adapt: which one the automatic relaxation halves on growth (-1: none, 0: omega,
  // 1: omega_b).
  double omega = 1, omega_b = 1;
  int adapt = -1;
  PetscInt boundary_rows = -1;  // rows coupled to another rank, all ranks (-1: not counted)
  virtual void get(double *x) = 0;
  // A new iterate: dependent state and ghosts refreshed (collective).
  virtual PetscErrorCode set(const double *x) = 0;
  // x <- g(x); exchange = false leaves the ghosts stale (the caller sets a new iterate next).
  virtual PetscErrorCode sweep(bool exchange) = 0;
  // Error of the current iterate (collective).
  virtual PetscErrorCode error(NcpError *e) = 0;
  // Projection of x (n values) on the cones, row by row.
  virtual void project(double *x) const = 0;
  // u = W x + q of the current iterate (n values; the assembled realisation only).
  virtual PetscErrorCode get_u(double *u)
  {
    (void)u;
    SETERRQ(comm, PETSC_ERR_SUP, "this sweep map has no assembled velocity");
  }
};

// Anderson mixing over a sweep map (src/ncp/impls/anderson): with m = 0 the plain fixed-
// point iteration with the automatic relaxation, which is also the assembled nlgs and
// jacobi. The iterate returned is left in the map.
struct NcpFixedPointStats {
  PetscInt sweeps = 0;
  NcpReason reason = NcpReason::Iterating;
  double error = 0;  // stopping value of the returned iterate
  double omega = 0, omega_b = 0;
  PetscInt restarts = 0, races = 0, off_sweep = -1;
  PetscInt boundary_rows = -1;
  double time_sweeps = 0;
};
PetscErrorCode NcpFixedPointSolve(NcpSolver S, NcpSweepMap &map, PetscInt m, NcpFixedPointStats *st);

// Shared helpers of the particle types (src/ncp/impls/nlgs/particle.cpp).
// Sets st->error, st->error_siconos and st->error_signorini from the residual (collective).
PetscErrorCode NcpFinalError(NcpProblem &prob, SolveStats *st);
// Writes the impulses r (2 per owned row: pp rows, then pw rows) of an exported step's
// solve back to the particle problem: owned rows, bodies and walls get the changes, the
// ghosts their owners' values. R_t is taken from r where *_tangential, else set to 0
// (vi: frictionless). Collective.
PetscErrorCode NcpWriteBackExported(NcpProblem &prob, Vec r, bool pp_tangential, bool pw_tangential);
// *n_glob = contacts owned over all ranks; when 0, st->status is set to Converged (nothing
// to solve). Collective.
PetscErrorCode NcpCountRows(NcpProblem &prob, SolveStats *st, double *n_glob);
// Sums the walls' velocity changes of this iteration (P.wall_dv) over the ranks and
// clears wall_dv (walls are shared by all ranks). Collective.
PetscErrorCode NcpSyncWalls(NcpProblem &prob);
// Sets the reason and the status of a particle solve.
void NcpSetReason(SolveStats *st, NcpReason r);

// The types' create routines (registered by NcpInitializePackage).
PetscErrorCode NcpCreate_NLGS(NcpSolver);
PetscErrorCode NcpCreate_Jacobi(NcpSolver);
PetscErrorCode NcpCreate_Mixed(NcpSolver);
PetscErrorCode NcpCreate_Colored(NcpSolver);
PetscErrorCode NcpCreate_APGD(NcpSolver);
PetscErrorCode NcpCreate_VI(NcpSolver);
PetscErrorCode NcpCreate_Anderson(NcpSolver);
PetscErrorCode NcpCreate_Newton(NcpSolver);

// The assembled realisations of the types apgd (impls/apgd/assembled.cpp) and the nlgs
// family (impls/nlgs/assembled.cpp, fills solve_assembled, map_assembled, report).
PetscErrorCode NcpApgdSolveAssembled(NcpSolver, const AssembledProblem &, Vec r, Vec u, AssembledSolveResult *);

// Log events of the solver package.
extern PetscLogEvent NCP_Solve, NCP_Sweep;

} // namespace nscd
