// The NCP of one time step in its particle (matrix-free) realisation, and its solvers.
//
// Assembly (Box2D's "prepare"): the scene's bodies are copied into a compact solver
// array (BodyRow, one cache line each) holding the free velocity v0 = v + dt F/m
// (thesis 4.1, walls: anisotropic mass of 5.1), the contact rows get their Delassus
// diagonal W = H M^-1 H^T (diagonal for disks on disks and on axis-aligned walls) and
// the gap term g/dt; the previous step's impulses warm-start the velocities.
//
// Solvers: the types of the NCP solver object (solver.hpp, -cd_solver_type); the sweep
// types share the single-contact solve of local2d.hpp. The hybrid of 9.4.1 ("nlgs") is Gauss-Seidel over this rank's contacts and
// block-Jacobi across ranks: after each sweep an Exchanger refreshes foreign contacts
// and ghost bodies, and the convergence test is one global reduction.
#pragma once
#include "nscd/scene/contacts.hpp"
#include "nscd/scene/scene.hpp"

#include <petscsys.h>
#include <petscvec.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace nscd {

// One body as the sweep sees it (64 bytes).
struct alignas(64) BodyRow {
  double vx, vy, w;  // current velocity
  double r;          // branch length to the contact point (disk radius)
  double inv_m;      // 1/m (0: immobile)
  double inv_Ir;     // r / I: angular velocity change per unit tangential impulse
  double inv_I;      // 1/I (rolling friction)
  double y;          // centre's height (the coarse slab correction of the nlgs family)
};
static_assert(sizeof(BodyRow) == 64, "BodyRow must fill one cache line");

struct WallRow {
  double vn, vt;   // velocity along the wall's axis (free) and along the wall (prescribed)
  double inv_m;    // 1/M along the axis (0: fixed)
  int axis;        // 1: horizontal wall, 0: vertical wall
};

enum class Convergence : int { Natural = 0, Local = 1, Global = 2 };
enum class SweepOrder : int { Random = 0, Fixed = 1, Blocked = 2 };
enum class SolveStatus : int { Converged = 0, MaxSweeps = 1, Diverged = 2 };
// When, within a sweep of the mixed update, the parallel contacts are solved (their new
// values are always applied at the end of the sweep): start: from the sweep's start
// values, before the sequential ones (a domain interface: both sides see each other's
// old values); inline: at their place in the random order, from the newest values;
// end: after the sequential ones, from their new values (only parallel-parallel pairs
// see old values).
enum class MixedPhase : int { Start = 0, Inline = 1, End = 2 };
// The frictional single-contact kernel of the sweeps (-cd_nlgs_kernel). branch: open /
// stick / slide decided by branches, cheapest when the states of consecutive rows are
// predictable (small problems whose sweep order repeats); clip: the same values from
// max/min without data-dependent branches, cheapest when they are not (dense packings of
// 10^4 disks and more); auto: clip from 4096 owned rows (all ranks) on, else branch
// (measured in docs/performance.md). The two solve every single-contact problem to the
// same value, but inlined into a sweep the compiler may fuse multiply-adds differently,
// so iterates can differ in the last bits (like a change of compiler flags).
enum class SweepKernel : int { Auto = 0, Branch = 1, Clip = 2 };
// Islands of the contact graph (-cd_islands, impls/nlgs/islands.cpp): the connected
// components of the bodies linked by candidate rows (walls and immobile bodies do not
// link), each swept until it meets its share of the tolerance and then skipped. auto: on
// when the largest island holds less than half of the rows (a dilute scene); on: always
// (nlgs, natural-map test); off: never (the plain sweep, bitwise as before). Default auto.
// The scenes' preparations (the packing's compression, the shear cell's settling) set off:
// their prepared states stay those that tests and studies are pinned to (docs/performance.md,
// "Islands").
enum class IslandsMode : int { Auto = 0, On = 1, Off = 2 };
const char *to_string(SolveStatus s);
// Why a solve stopped (KSPConvergedReason's convention: > 0 converged, < 0 not).
enum class NcpReason : int {
  Iterating = 0,
  ConvergedTol = 1,         // natural-map error and Signorini residual <= tol
  ConvergedCriterionI = 2,  // thesis criterion I (local), -cd_convergence local
  ConvergedCriterionII = 3, // thesis criterion II (global), -cd_convergence global
  ConvergedEmpty = 4,       // nothing to solve (no contact rows)
  DivergedMaxSweeps = -1,   // -cd_max_sweeps reached
  DivergedNanOrInf = -2,    // the error is NaN or Inf
  DivergedGrowth = -3,      // the error grew by -cd_divergence_factor over its minimum
  DivergedBreakdown = -4    // the type's own failure (a SNES failure, a failed power iteration)
};

struct SolverOptions {
  std::string type = "nlgs";
  SweepOrder order = SweepOrder::Blocked;  // random order of spatial blocks: see docs/performance.md
  // Natural-map error by default: the thesis's criterion II can report convergence of a
  // diverging iteration (docs/stability.md), so it is an option, not the default.
  Convergence convergence = Convergence::Natural;
  double omega = 1.0;          // relaxation
  double tol = 1e-4;           // natural-map error tolerance (convergence natural)
  double alpha = 1e-6;         // thesis criteria I and II
  PetscInt max_sweeps = 1000;
  PetscInt min_sweeps = 1;
  PetscInt check_interval = 10; // sweeps between natural-map error evaluations
  PetscInt block_size = 1024;  // contacts per block (order blocked)
  // -cd_boundary_omega: relaxation of the cross-rank rows (owned rows that other ranks
  // hold as foreign rows; they are updated in parallel with those ranks' rows) after every
  // sweep, R <- R_old + omega (R_new - R_old). 1 = thesis. Same fixed point; < 1 damps the
  // block-Jacobi overshoot that makes dense packings diverge or stall (docs/architecture.md,
  // Parallel design; docs/results.md). An option of the sweep types nlgs, jacobi and mixed,
  // applied by them to Exchanger::boundary_rows() before every exchange; 0 (assembled
  // problems only): automatic, from omega and halved on growth.
  double boundary_omega = 0.5;
  double parallel_fraction = 0.0;  // mixed update: share of contacts updated from old values
  MixedPhase mixed_phase = MixedPhase::Start;
  PetscBool mixed_redraw = PETSC_FALSE;  // mixed: a new parallel set every sweep
  SweepKernel kernel = SweepKernel::Auto;
  IslandsMode islands = IslandsMode::Auto;
  // Settled rows (-cd_settled, impls/nlgs/particle.cpp, docs/architecture.md "Settled
  // rows"): nlgs's plain loop skips a row while the velocity changes of its bodies since
  // its last update stay below settled_rtol tol ||q|| / sqrt(rows) (or, for an open row,
  // below its opening velocity), after settled_sweeps updates of its own that changed
  // nothing measurable, for at most settled_period sweeps. The stopping test is unchanged
  // (every row).
  PetscBool settled = PETSC_FALSE;
  PetscInt settled_sweeps = 1;
  PetscInt settled_period = 32;
  double settled_rtol = 0.1;
  std::uint64_t seed = 1;
  // -cd_coarse_slab H (> 0): the nlgs family's coarse correction along y: slabs of height H
  // moved as rigid bodies between two horizontal walls every coarse_interval sweeps
  // (impls/nlgs/coarse.cpp). 0: off (the thesis's solver).
  double coarse_slab = 0;
  PetscInt coarse_interval = 10;
  double coarse_damping = 1.0;
  double coarse_rtol = 1e-3;
  double coarse_overlap = 0;  // share of the overlaps' separation speed aimed at
  double divergence_factor = 1e6;  // error above factor * its minimum -> diverged
  PetscInt apgd_power_its = 20;    // apgd: power iterations for lambda_max(W)
  PetscInt apgd_s_every = 0;       // apgd: de Saxce term frozen for this many iterations (0: never frozen)
  PetscBool monitor = PETSC_FALSE;
  // anderson (the wrapping type): the inner sweep type, the window m of the mixing.
  std::string npc_type = "nlgs";
  PetscInt anderson_m = 20;
  PetscInt anderson_window = 0;  // sweeps in which the best error must halve (0: max(100, 25 m))
  PetscInt anderson_race = 0;    // sweeps of each iterate that end an undecided race (0: the window)
  PetscInt anderson_plain_start = 0;  // plain sweeps of the inner type before the acceleration starts (0: none)
  // newton: Armijo halvings before the fallback, nlgs sweeps of a fallback (0: none), the
  // KSP's relative tolerance min(forcing, error) (0: the KSP's own -cd_newton_ksp_rtol).
  PetscInt newton_ls_max = 20;
  PetscInt newton_fallback_sweeps = 20;
  double newton_forcing = 0.1;
  PetscBool newton_lu_on_failure = PETSC_TRUE;  // a failed KSP solve: LU (MUMPS) from then on
  double newton_rho = 0;  // rho of F = r - P_K(r - rho u_hat): > 0 this value, 0: 1 / W_nn per contact
  std::string newton_formulation = "ac";  // ac (Alart-Curnier) or natural (the natural map, de Saxce)
};

struct SolveStats {
  PetscInt sweeps = 0;
  SolveStatus status = SolveStatus::MaxSweeps;
  double error = 0;           // ||F|| / ||q|| (natural map)
  double error_siconos = 0;   // ||F|| / max(||q||, ||R||, ||u||)
  // ||min(r_n, u_n)|| / ||q||: Signorini alone, which a large mu cannot hide (the natural
  // map of the de Saxce form charges a penetration u_n < 0 only ~|u_n| / mu). The
  // natural-map test converges only when both error and error_signorini are <= tol.
  double error_signorini = 0;
  double crit_local = 0;      // last value of criterion I (fraction of failing contacts)
  double crit_global = 0;     // last value of criterion II
  double time_sweeps = 0;     // seconds spent in sweeps (the ns/update figure)
  double time_exchange = 0;   // seconds in ghost updates and reductions
  double contact_updates = 0; // sum over sweeps of owned contacts updated (all ranks)
  PetscInt sweeps_clip = 0;   // sweeps run with the clip kernel on this rank (SweepKernel)
  PetscInt coarse_corrections = 0; // coarse slab corrections applied (-cd_coarse_slab)
  // Islands (-cd_islands, global figures; all 0 when they were not computed): whether the
  // solve skipped converged islands, their number (islands with at least one row) and
  // sizes in rows (1, 2-10, 11-100, > 100, the largest), and the row updates a plain sweep
  // of every row would have made (sweeps x rows; contact_updates: the ones made).
  bool islands_on = false;
  double islands = 0, islands_1 = 0, islands_2_10 = 0, islands_11_100 = 0, islands_gt100 = 0, islands_largest = 0;
  double islands_spanning = 0;  // islands with rows on more than one rank
  double row_updates_full = 0;
  double time_islands = 0;      // seconds finding the islands (or checking the cached ones)
  bool islands_reused = false;  // the last solve's islands taken again (the same rows)
  // Settled rows (-cd_settled): whether the solve skipped settled rows, and the row
  // updates it skipped (row_updates_full - contact_updates of that solve, all ranks).
  bool settled_on = false;
  double settled_skipped = 0;
  NcpReason reason = NcpReason::Iterating;  // why the solve stopped (status: its summary)
};

class NcpProblem;

// The MPI exchange of the hybrid sweep (thesis 9.4.1). One rank: none. It moves data
// only: the solver applies its own relaxation to the rows the exchanger names.
class Exchanger {
public:
  virtual ~Exchanger() = default;
  // After a sweep: refresh foreign contacts' impulses, apply their velocity
  // contributions, refresh ghost bodies and walls.
  virtual PetscErrorCode exchange(NcpProblem &prob) = 0;
  // The owned particle-particle rows that other ranks hold as foreign rows (they are
  // updated in parallel with those ranks' rows), and their values at the last exchange:
  // row rows[k] of the pp list had (R_n, R_t[, torque]) = old[stride k ...]. Empty when
  // there are none (one rank).
  struct BoundaryRows {
    const PetscInt *rows = nullptr;
    const double *old = nullptr;
    size_t n = 0;
    int stride = 2;
  };
  virtual BoundaryRows boundary_rows() const { return BoundaryRows(); }
  // The ranks whose contacts are coupled to this rank's (they share a body): used by
  // the colored solver. Default: unknown (empty).
  virtual void neighbor_ranks(std::vector<int> *ranks) const { ranks->clear(); }
};

// N domains of one process that sweep as N ranks would (the virtual ranks of
// decompose/virtual.hpp): each domain's problem lives on PETSC_COMM_SELF, and the set
// does the ghost update of all of them after every sweep.
class NcpDomainSet {
public:
  virtual ~NcpDomainSet() = default;
  virtual int size() const = 0;
  virtual NcpProblem &problem(int d) = 0;
  // Domain d's rows relaxed after every sweep (Exchanger::boundary_rows of rank d).
  virtual Exchanger::BoundaryRows boundary_rows(int d) const = 0;
  // The ghost update of every domain after a sweep: (a) the owners' impulses into the
  // foreign rows of all domains, then (b) the owners' velocities into the ghosts.
  virtual PetscErrorCode exchange() = 0;
  // Domain d's coupled domains (Exchanger::neighbor_ranks of rank d; the type colored).
  virtual void neighbor_ranks(int d, std::vector<int> *ranks) const = 0;
};

class NcpProblem {
public:
  MPI_Comm comm = PETSC_COMM_WORLD;
  HugeVector<BodyRow> body;        // [0, n_native) owned, then ghosts (huge pages)
  PetscInt n_native = 0;
  std::vector<WallRow> wall;
  Contacts *c = nullptr;
  double mu_p = 0, mu_r = 0;
  bool friction = false, rolling = false;
  double q_norm2 = 0;             // global ||q||^2 (q = contact velocity at R = 0)
  Exchanger *exchanger = nullptr;
  // Wall velocity change accumulated this sweep (walls are shared by all ranks).
  std::vector<double> wall_dv;
  // A domain of the virtual ranks (decompose/virtual.hpp): assemble() leaves the warm
  // start's wall velocity change of this domain in wall_dv instead of summing it.
  bool local_walls = false;
  // The owned contact rows as rows of a distributed PETSc layout with block size 2
  // (Rn, Rt): particle-particle rows first, then wall rows. Rebuilt by assemble().
  PetscLayout layout = nullptr;
  // The islands of the last nlgs solve and the rows they came from (-cd_islands,
  // impls/nlgs/islands.cpp): kept with the problem so that a solve over the same rows (a
  // reused candidate list) takes them again.
  std::shared_ptr<void> islands_state;

  NcpProblem() = default;
  NcpProblem(const NcpProblem &) = delete;
  NcpProblem &operator=(const NcpProblem &) = delete;
  ~NcpProblem();

  // Builds the problem from the scene and the detected contacts (warm start included).
  PetscErrorCode assemble(const Scene &s, Contacts &c, MPI_Comm comm);
  // Writes the solved velocities back to the scene (native particles and walls).
  void store_velocities(Scene &s) const;
  // Global natural-map error: returns ||F||^2, ||R||^2, ||u||^2 over owned contacts.
  // S2 (optional): sum of min(r_n, u_n)^2, Signorini's complementarity alone.
  PetscErrorCode residual(double *F2, double *R2, double *u2, double *S2 = nullptr) const;
  PetscInt n_owned() const { return c->n_owned(); }
  // A work copy for operator applications (free velocities, power iterations): the
  // bodies, walls, flags and exchanger of this problem over the contact copy *c.
  void work_copy(NcpProblem *Z, Contacts *c) const;
  // The owned impulses as a distributed Vec on `layout` (block size 2), a copy.
  PetscErrorCode impulses(Vec *R) const;
};

// The nlgs solve of N domains as N ranks run it (Sweeper of impls/nlgs, one sweep per
// domain, then the walls' sum, the boundary relaxation and D.exchange(), the stopping test
// over all domains). The types nlgs and colored (one phase per colour of the ranks); st holds the global figures, and
// time_sweeps_domain (optional, D.size() entries) each domain's sweep time.
// reductions: global reductions a real run makes per sweep (walls, stopping test).
PetscErrorCode NcpSolveDomains(const SolverOptions &o, NcpDomainSet &D, SolveStats *st,
                               std::vector<double> *time_sweeps_domain = nullptr, double *reductions = nullptr);

// The sum over the ranks of n values per rank, added in rank order ((x_0 + x_1) + x_2 ...):
// the same bits with any MPI's reduction algorithm and in the virtual ranks, which add their
// domains in the same order (the walls' velocity, shared by the ranks). Collective.
PetscErrorCode NcpSumOrdered(MPI_Comm comm, const double *in, double *out, int n);

} // namespace nscd
