// Part detect: contact detection by the cell method (thesis 9.4.2): O(N), cell size at
// least the interaction range 2 r_max + range (9.3), periodic images in x, and the walls.
// A pair (or a particle and a wall) is a contact when its gap is below `range`
// (2 v_max dt plus a small margin: the pair may close within the step). Contacts come
// out in cell order (spatial locality for the sweep) with their persistent keys; the
// previous step's impulses are carried over by key (warm start).
#pragma once
#include "nscd/scene/contacts.hpp"
#include "nscd/scene/scene.hpp"

#include <cstdint>
#include <vector>

namespace nscd {

// Reuse of the pair candidates between steps (a Verlet list, CandidateList below).
enum class DetectReuse { Off, On, Auto };
const char *to_string(DetectReuse r);

struct DetectOptions {
  double margin = 1e-3;      // added to 2 v_max dt
  double min_cell = 0;       // lower bound of the cell size (parallel: boundary width l)
  bool warm_start = true;
  // -cd_detect_reuse: off (every step a full cell search), on (the candidate list of
  // CandidateList, rebuilt only when a body may have closed a gap the list does not hold),
  // auto (on, but a rank whose list was rebuilt at every one of the last
  // reuse_backoff_builds steps searches without a skin for reuse_backoff_steps steps).
  DetectReuse reuse = DetectReuse::Auto;
  double skin = 0;           // -cd_detect_skin: > 0 fixed; 0: from the velocities (skin_steps)
  double skin_steps = 10;    // -cd_detect_skin_steps: skin = this many steps of 2 v_max dt
  double skin_max = 1;       // -cd_detect_skin_max: the skin is at most this times r_max
  PetscInt reuse_backoff_builds = 4, reuse_backoff_steps = 32;
};

// The -cd_detect_* options into o (inside no options block: opens its own).
PetscErrorCode DetectOptionsFromCommandLine(DetectOptions *o);

struct DetectStats {
  double range = 0;       // gap threshold used
  double cell = 0;        // cell size
  PetscInt ncx = 0, ncy = 0;
  PetscInt pairs_tested = 0;
  PetscInt candidates = 0;  // pairs in the candidate list (reuse on)
  bool reused = false;      // this step's pairs came from a list built at an earlier step
  bool built = false;       // the list was (re)built at this step
};

// Impulses of the last step, sorted by key, for the warm start.
struct ImpulseMemory {
  std::vector<std::uint64_t> key;
  std::vector<double> rn, rt, tr;
  void resize(size_t n);
  void store(const Contacts &c, bool owned_only = false);
  // Fills rn, rt (and tr) of every row whose key is known; others start at 0.
  void recall(Contacts &c) const;

  struct Rec { std::uint64_t key; PetscInt src; };  // (key, row) while sorting

private:
  mutable std::vector<Rec> scratch_, scratch2_;  // kept between steps (no page faults per step)
  // scratch_ holds the rows of the last recall sorted by key: the store of the same rows
  // needs no sort (it checks the keys and falls back to sorting if the rows changed).
  mutable bool sorted_ = false;
  bool store_from_recall(const Contacts &c, bool owned_only);
};

// The per-contact values that travel with the warm-start memory, declared once (as
// kParticleFields for the particles): the store and the recall of the memory and the
// restart group's memory record (io/snapshot_restart.cpp, kMemoryFieldCount values per
// contact, in this order) are generated from it. get reads row k of a list (0 when the
// list does not carry the value), set writes it (nothing when it does not).
struct MemoryField {
  const char *name;
  std::vector<double> ImpulseMemory::*mem;
  double (*get)(const ContactList &L, PetscInt k);
  void (*set)(ContactList &L, PetscInt k, double v);
};
constexpr int kMemoryFieldCount = 3;
extern const MemoryField kMemoryFields[kMemoryFieldCount];

// The cell lists of one detection, kept by their owner between steps (fresh pages every
// step cost page faults). A Simulation owns one; a null workspace means a temporary one.
struct DetectWorkspace {
  std::vector<PetscInt> start, idx, cellof, fill;
  std::vector<unsigned char> wall_hit;  // detect_walls: bit w of particle k when k is near wall w
};

// The pair candidates of a Verlet list (issue 13, part 3; Verlet 1967, the "skin" of MD
// codes): every pair among the local particles (natives and ghosts) whose gap was below
// range_b + skin when the list was built. The detection of a later step tests only these
// pairs, as long as no pair outside the list can have come within the step's range:
//   gap_now >= gap_b - D_i - D_j, D_k = |x_k - x_k,b| + max(0, r_k - r_k,b),
// so the list holds every pair with gap_now < range when range + 2 max_k D_k <= range_b + skin
// (the half-skin rule; with a constant range: no body moved more than skin / 2). Local
// particles that left, or a re-sort that permuted them, are followed by their global ids;
// a local particle that was not there at the build (a migrant, a new ghost) is taken in
// with its pairs (a cell search around it, wide enough for the displacements so far), and
// more than n/8 of them force a rebuild.
// The decision is per rank: the list is the rank's own and its contacts are exactly those
// the full search would find here, so no reduction is needed.
// The contacts come out in the full search's order (cell of the first body in the grid of
// the current step, stencil slot, index in the cell): rows, gaps and keys are bit for bit
// those of detect_contacts / detect_contacts_owned, and so is every later iterate.
struct CandidateList {
  std::vector<std::int32_t> a, b;  // the pairs (local indices; a has the smaller gid)
  std::vector<PetscInt> gid;       // the local particles at the build (remapped since)
  std::vector<double> x, y, r;     // their positions and radii at the build
  double range = 0, skin = 0;      // the range and the skin of the build
  bool valid = false;
  bool remappable = false;         // every gid held once (else a changed set rebuilds)
  // Figures (this rank): builds, steps that reused the list, remaps (particles permuted or
  // gone), and why the builds happened.
  PetscInt builds = 0, reuses = 0, remaps = 0, fresh = 0;  // fresh: full searches without a list
  PetscInt rebuild_moved = 0, rebuild_new = 0;
  PetscInt inserted = 0;           // particles taken into a kept list (new since its build)
  double max_disp = 0;             // max_k D_k at the last test
  PetscInt consecutive_builds = 0, paused = 0;  // Auto's back-off
  void invalidate() { valid = false; }
  // scratch kept between steps
  std::vector<std::int32_t> slot;  // gid -> build index, -1 when not held
  std::vector<std::int32_t> newidx, from;
  std::vector<PetscInt> fresh_idx;
  std::vector<char> is_new;
  std::vector<double> tmp_x, tmp_y, tmp_r;
  struct Rec { std::uint64_t key; PetscInt src; };
  std::vector<Rec> rec, rec_tmp;
  std::vector<PetscInt> cellx, celly;
};

// Largest speed |v| + |w| r of the given particles, and of the walls.
double max_speed(const Scene &s);

// Detects all contacts among the particles of s (native and ghost).
// On return every contact is marked owned (n_owned = size); the decomposition may
// reorder and mark ownership afterwards.
// With a candidate list and o.reuse != Off: the same rows from the list (CandidateList).
PetscErrorCode detect_contacts(const Scene &s, Contacts &c, const DetectOptions &o, double range,
                               DetectStats *st, DetectWorkspace *ws = nullptr, CandidateList *cl = nullptr);

// Detection with the ownership of every row decided as it is found (the distributed step,
// decompose/ownership.cpp): on return the pair rows [0, n_owned) are this rank's in detection order
// and the rest, in detection order too, are foreign rows (a body native here, the row owned
// by own.foreign_owner[k - n_owned]); rows of two ghosts not owned here are dropped, and so
// are the wall rows of ghosts. The same rows in the same order as detect_contacts followed by
// a partition of the rows, without a second pass that copies every row.
struct PairOwnership {
  PetscInt n_native = 0;
  int rank = 0;
  // A row with a native that was sent as a ghost to nobody (sent[k] == 0) is owned here
  // (geometric partitions); nullptr: no such rule.
  const char *sent = nullptr;
  bool native_pairs_owned = false;  // a row of two natives is owned here (graph partitions)
  // The owner rank of every other row.
  int (*owner)(void *ctx, const ContactRow &row, double gap, std::uint64_t key) = nullptr;
  void *ctx = nullptr;
  // Out: the owner of each foreign row; with sent: the owned rows that have a ghost or a
  // sent native (every other owned row touches neither a ghost nor a foreign row's body).
  std::vector<int> foreign_owner;
  std::vector<PetscInt> boundary_rows;
  ContactList foreign;  // scratch (kept between steps)
};
PetscErrorCode detect_contacts_owned(const Scene &s, Contacts &c, const DetectOptions &o, double range,
                                     DetectStats *st, PairOwnership &own, DetectWorkspace *ws = nullptr,
                                     CandidateList *cl = nullptr);

// Brute-force O(N^2) reference (tests).
void detect_brute_force(const Scene &s, Contacts &c, double range);

// Reorders the native particles by cell (spatial locality). Ghosts stay behind them.
void sort_particles_by_cell(Scene &s, double cell);

} // namespace nscd
