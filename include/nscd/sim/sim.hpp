// Part sim: one time step of contact dynamics as named, timed stages (DESIGN.md section 2;
// thesis Fig. 4.4 and, in parallel, Fig. 9.4):
//   detect -> assemble -> solve -> integrate (-> measure / output, in the app)
// Each stage is a PetscLogEvent, so -log_view shows the thesis's Fig. 9.1 breakdown.
#pragma once
#include "nscd/scene/contacts.hpp"
#include "nscd/detect/detect.hpp"
#include "nscd/ncp/solver.hpp"
#include "nscd/scene/scene.hpp"

#include <petscsys.h>

namespace nscd {

struct StageEvents {
  PetscLogEvent detect, assemble, solve, integrate, output, measure, decompose, store;
  PetscLogEvent diagnostics, stepped;  // penetration/Coulomb check; decomposer's load-balance test
};
PetscErrorCode RegisterEvents(StageEvents **ev);

// What one step did (the per-step CSV row).
struct StepRecord {
  PetscInt step = 0;
  double time = 0;
  PetscInt contacts = 0;       // global
  PetscInt active = 0;         // contacts with rn > 0 (global)
  SolveStats solve;
  double max_penetration = 0;  // largest overlap after the step (global)
  double max_coulomb = 0;      // largest |Rt| - mu Rn (global, should be <= 0)
  double t_detect = 0, t_assemble = 0, t_solve = 0, t_integrate = 0;
};

class Simulation;

// The distributed decomposition stage (thesis 9.4.1; include/nscd/decompose/distribute.hpp). With
// none (the default) the step is the single-rank one.
class Decomposer {
public:
  virtual ~Decomposer() = default;
  // Replaces sort + detection + warm-start recall of detect_and_assemble: migrates the
  // particles, appends ghosts, detects, assigns contact ownership, recalls impulses.
  virtual PetscErrorCode detect(Simulation &sim, double range, double cell, DetectStats *ds) = 0;
  // After assembly (ghost velocities include the owners' warm start).
  virtual PetscErrorCode assembled(Simulation &sim) = 0;
  // End of Simulation::step (after integrate and diagnostics): load balancing decisions.
  virtual PetscErrorCode stepped(Simulation &sim) = 0;
};

class Simulation {
public:
  MPI_Comm comm = PETSC_COMM_WORLD;
  Scene scene;
  Contacts contacts;
  ImpulseMemory memory;
  NcpProblem problem;
  SolverOptions solver;
  DetectOptions detect_opts;
  DetectWorkspace detect_ws;  // the detection's cell lists, kept between steps
  CandidateList candidates;   // the pair candidates reused between steps (detect_opts.reuse)
  StepRecord last;
  PetscInt sort_interval = 20;   // steps between spatial re-sorts of the particles
  // A diverged solve (growing error, NaN or Inf) leaves garbage velocities: by default
  // step() then does not integrate them (positions, velocities, time and step number stay
  // those before the step) and forgets the impulses; run() stops there. false: integrate
  // anyway (the pre-2026-12-14 behaviour; a NaN then spreads through the scene).
  bool hold_on_divergence = true;
  Decomposer *decomposer = nullptr;  // distributed runs (not owned)
  // false: step() skips its diagnostics (last.max_penetration, max_coulomb: NaN; contacts,
  // active: -1); an app sets it per step when nothing reads them.
  bool diagnose = true;
  // Totals over the run.
  double time_detect = 0, time_assemble = 0, time_solve = 0, time_integrate = 0;
  double time_sweeps = 0, contact_updates = 0;
  double time_exchange = 0;  // this rank's solve time in ghost updates and reductions (SolveStats)
  PetscInt sweeps_total = 0, steps_done = 0;
  PetscInt sweeps_clip_total = 0;  // of sweeps_total, those with the clip kernel (rank 0's choice)
  PetscInt coarse_corrections_total = 0;  // coarse slab corrections (-cd_coarse_slab)
  // Islands (-cd_islands): solves that skipped converged islands, and the row updates a
  // sweep of every row would have made (contact_updates: the ones made).
  PetscInt islands_solves = 0;
  double row_updates_full = 0;
  double time_islands = 0;        // finding the islands
  PetscInt islands_reused = 0;    // solves that took the last solve's islands (same rows)
  PetscInt settled_solves = 0;    // solves that skipped settled rows (-cd_settled)
  double settled_skipped = 0;     // row updates they skipped
  PetscInt n_diverged = 0;

  PetscErrorCode setup();
  PetscErrorCode step();
  // nsteps steps, or fewer: stops after a diverged solve (hold_on_divergence).
  PetscErrorCode run(PetscInt nsteps);
  // Detection + assembly + solve without moving anything (forces of the current
  // configuration, e.g. "from scratch" after clear_impulses()).
  PetscErrorCode solve_only();
  void clear_impulses() { memory = ImpulseMemory(); }
  double kinetic_energy() const;  // global

private:
  StageEvents *ev_ = nullptr;
  PetscErrorCode detect_and_assemble();
  PetscErrorCode integrate();
  PetscErrorCode diagnostics();
};

} // namespace nscd
