// Fast dense packings (issue 12, part 1): the `packing` scene's preparation "grow" and
// the thesis's benchmark geometries of 9.5.1 as named presets.
//
// Preparation "grow" (BuildGrownPacking), two phases:
//  1. Geometry (O(n) per pass, split over the ranks: below): random sequential addition
//     of the n disks (diameters uniform in [dmin, 1]) at solid fraction 0.3 between a
//     bottom wall y = 0 and a top wall, periodic in x. Then passes of: a heavy-ball step
//     (each disk keeps -cd_grow_momentum of its last displacement), one Gauss-Seidel
//     projection over the overlapping pairs (each pushed apart by its overlap, the walls
//     push the disks back in), and a compression along y slab by slab (slabs of ~5 d):
//     each slab's strain follows its own mean overlap towards a target tau (full rate
//     -cd_grow_rate while it is far below), so every slab jams at the same overlap and
//     no compaction front has to cross the sample (one affine factor for the whole box
//     leaves the bottom unjammed). tau starts at -cd_grow_overlap and stays there for
//     -cd_grow_first_passes passes (8000) from solid fraction 0.8 on, where the heavy-ball
//     packing creeps denser (-cd_grow_settle > 0 ends it earlier once the box height has
//     settled); then it is divided by 10 each time the height has settled (or after 1000
//     passes), down to -cd_grow_final_overlap: the packing ends
//     just jammed, every contact of its network closed by a tiny overlap. Frictionless,
//     like the thesis's preparation (5.2). Verlet list with a skin of -cd_grow_skin
//     (0.3 d: rebuilt every ~100 passes once dense), the disks renumbered in cell order at
//     each build together with their heavy-ball displacements. -cd_grow_split (default
//     on): between two builds each rank owns a band of whole cell rows (a contiguous
//     index range of ~n / size disks), projects the pairs starting in it and moves its
//     own disks; the next rank's first row (reached by the band's top pairs) gets the
//     displacements added by its owner and is copied back after every pass (block Jacobi
//     on that row), one reduction per pass sums the slab statistics, and every disk is
//     gathered at each build. -cd_grow_split 0: every rank computes the same passes
//     without communication, so the geometry does not depend on the number of ranks
//     (progress lines on rank 0's own clock either way); -cd_grow_cache FILE stores the result (or reads it back) to repeat phase 2 alone.
//  2. CD relaxation on the distributed engine (PETSC_COMM_WORLD, ORB without time-based
//     load balancing), mu_P and mu_W of the scene, the top wall free under P Lx:
//     quasi-static steps (velocities set to zero after each) warm-started from the
//     previous one, each solved to -cd_packing_tol by nlgs with the coarse slab correction
//     (-cd_packing_coarse 2: slabs of 2 d brought to rest relative to each other every 10
//     sweeps, impls/nlgs/coarse.cpp), which carries the load through the whole column in
//     the first solve; plain Gauss-Seidel would need O(layers^2) sweeps for it. The
//     geometry's overlaps (-cd_grow_final_overlap 1e-10) are too small to lift the column.
//     Ends when the solve has converged, the overlaps are below 1e-3 d and both walls
//     carry P Lx within -cd_packing_wall_tol for 2 steps (2 steps at 10^4-10^5 disks); at
//     most -cd_packing_steps steps. The whole scene is then gathered on every rank, at
//     rest, at time 0; -cd_packing_save writes it first (with the impulses).
//     The previous protocol (before the coarse correction): -cd_packing_coarse 0
//     -cd_packing_load 30 -cd_packing_sweeps 500 -cd_grow_final_overlap 1e-6 (a settle stage
//     under 30 P Lx with loose solves, then the load brought down to P Lx by factors of ~3
//     with the impulses scaled with it; 1838 steps on fig97_medium, and no convergence at
//     10^5 disks). Experimental (off by default): -cd_grow_open scales the radii so that
//     the geometry's overlaps open; -cd_packing_dt_factor F (with -cd_packing_load 1) runs
//     the relaxation with steps F dt until both walls carry the load, removes the overlaps
//     those steps leave by projection passes, and goes on at dt on a freshly distributed
//     scene.
// The geometry does not depend on the rank count; the relaxation does (the block-Jacobi
// coupling across ranks), so the relaxed positions differ between rank counts by about
// the solver's tolerance.
//
// Presets (-cd_preset): the dense static packings of thesis 9.5.1 / Fig. 9.7, periodic in
// x with walls at the bottom and the top (Fig. 5.1): fig97_small 500 disks Lx = 20,
// fig97_medium 8000 disks Lx = 20, fig97_large 10^6 disks Lx = 100. Ly follows from the
// packing (the thesis gives 20, 320 and 10000; with diameters in [0.8, 1] and solid
// fraction ~0.82, 10^6 disks over Lx = 100 stand ~7800 high, see docs/performance.md).
#pragma once
#include "nscd/scenes/scenes.hpp"

namespace nscd {

// The preparation in effect for sp ("compress" or "grow"; "auto": grow from
// kGrowAutoDisks disks on). From ~1000 disks the compression does not come to rest within
// its default cap of 5000 steps (-cd_prep_steps), while grow reaches its equilibrium under
// P 3.6-7 times faster (docs/performance.md, "Preparing dense packings": compress or grow).
// Below it, compress stays: the prepared packings the tests are pinned to are smaller.
constexpr PetscInt kGrowAutoDisks = 1000;
const char *PackingPrepResolved(const SceneParams &sp);

// Reads -cd_preset and applies it to sp (scene, disks, Lx, preparation); called by
// SceneParamsFromCommandLine before the scene options, so explicit options override it.
PetscErrorCode PackingPresetFromCommandLine(SceneParams *sp);
// Reads the -cd_packing_* and -cd_grow_* options (after the scene options).
PetscErrorCode PackingOptionsFromCommandLine(SceneParams *sp);
// Applies a named preset to sp; an unknown name is an error listing the known ones.
PetscErrorCode PackingPresetApply(const std::string &name, SceneParams *sp);

// What the preparation measured (also printed unless quiet).
struct GrowStats {
  PetscInt passes = 0;          // geometry passes
  double phi_geometry = 0;      // solid fraction after phase 1
  double t_geometry = 0;        // seconds
  PetscInt relax_steps = 0;     // CD steps of phase 2
  PetscInt relax_sweeps = 0;    // their sweeps
  double t_relax = 0;           // seconds
  double error = 0;             // natural-map error of the last step
  double max_overlap = 0;       // after the last step
  double wall_ratio_bottom = 0; // force on the bottom wall / (P Lx)
  double wall_ratio_top = 0;    // contact force on the top wall / (P Lx)
  bool converged = false;       // the stopping criterion was met (else: the step cap)
};

// The "grow" preparation (collective on PETSC_COMM_WORLD). Leaves the whole scene on every
// rank at rest (velocities 0, time 0); stats may be null. With sp.prep_steps == 0 (restarts)
// only the random placement is done.
PetscErrorCode BuildGrownPacking(const SceneParams &sp, Scene *s, GrowStats *stats);

} // namespace nscd
