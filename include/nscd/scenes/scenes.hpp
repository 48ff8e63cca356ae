// Part scenes: the scene registry (-cd_scene), the thesis's test systems built in its
// units (5.3: d = 1 for the largest disk, rho = 1, P = 0.25, diameters uniform in
// [0.8 d, d]).
//   chain    n equal disks between two plates, force F on the top plate (Fig. 9.9a)
//   lattice  square lattice of equal disks, forces F push the outer disks inwards (Fig. 9.9c)
//   packing  dense static polydisperse packing under confining pressure P (9.5.1)
//   shear    planar shear cell: walls at -V and +V under pressure P, periodic x (5.1-5.2)
//   gas      dilute gas compressed by the top wall to a dense packing (Fig. 9.1)
//   piston   packing without top wall, under gravity, pushed up by the bottom wall (9.5.1)
#pragma once
#include "nscd/scene/scene.hpp"
#include "nscd/sim/sim.hpp"

#include <petscsys.h>

#include <cstdint>
#include <string>

namespace nscd {

struct SceneParams {
  std::string name = "packing";
  PetscInt n = 511;
  double dt = 0.02;
  double mu = 0.5;          // mu_P
  double mu_wall = 0.5;     // mu_W
  double mu_roll = 0.0;     // mu_r
  double pressure = 0.25;   // P
  double velocity = 0.5;    // V (shear)
  double force = 1.0;       // F (chain, lattice)
  double aspect = 1.0;      // Lx / Ly of packings
  double dmin = 0.8;        // smallest diameter / largest
  double wall_mass = 0;     // 0: one layer of particles
  double gravity = 1.0;     // piston
  // Mass ratios (stress tests): a share heavy_fraction of the disks, chosen by a hash of
  // (seed, id), has its density times mass_ratio (m and I scaled; 1 = off).
  double mass_ratio = 1.0;
  double heavy_fraction = 0.5;
  std::uint64_t seed = 1;
  PetscInt prep_steps = 5000;  // cap on the compression of packings
  double prep_tol = 1e-6;      // kinetic energy per particle ending the compression
  PetscInt prep_sweeps = 200;  // sweep cap during preparation
  double prep_solver_tol = 1e-3; // natural-map tolerance during preparation
  double prep_mu = 0.0;          // friction during preparation (thesis 5.2: frictionless)
  PetscBool prep_monitor = PETSC_FALSE;
  // Preparation of the shear cell: "thesis" (5.2: horizontal filling at fixed Ly against
  // a vertical wall under a gravity along -x, then a piston at sigma_xx = P; Lx from it)
  // or "vertical" (the packing's compression by the top wall).
  std::string shear_prep = "thesis";
  double prep_gravity = 0.1;  // the filling's gravity along -x (thesis preparation)
  // Set by SceneParamsFromCommandLine when -cd_mu_wall / -cd_wall_mass were given
  // explicitly (SceneApplyWallOptions applies them to walls read by -cd_load).
  bool mu_wall_set = false;
  bool wall_mass_set = false;
  bool velocity_set = false;  // -cd_velocity given: sets the horizontal walls' speeds on -cd_load
  // Preparation of the packing scene (packing.hpp): "compress" (the compression by the top
  // wall above), "grow" (affine compression with overlap projection, then a CD relaxation
  // on the distributed engine) or "auto" (grow from kGrowAutoDisks disks on).
  std::string packing_prep = "auto";
  std::string preset;             // -cd_preset (packing.hpp), "" when none
  double lx = 0;                  // width of packings (0: from -cd_aspect)
  double grow_overlap = 1e-3;     // mean overlap while compressing (grow)
  double grow_final_overlap = 1e-10; // mean overlap the geometry ends at (grow)
  double grow_rate = 2e-3;        // largest relative compression per pass (grow)
  double grow_momentum = 0.99;    // heavy-ball share of the last displacement (grow)
  PetscInt grow_passes = 200000;  // cap on geometry passes (grow)
  double packing_tol = 5e-5;      // natural-map tolerance of the relaxation (grow)
  PetscInt packing_sweeps = 5000; // sweep cap per relaxation step (grow)
  PetscInt packing_steps = 400;   // cap on relaxation steps (grow)
  double packing_wall_tol = 1e-2; // |F_bottom / (P Lx) - 1| that ends the relaxation (grow)
  double packing_load = 1;        // load factor of the relaxation's settling stage (grow)
  double packing_coarse = 2;      // coarse slab height of the relaxation's solves (grow; 0: off)
  double packing_coarse_overlap = 0; // their -cd_coarse_overlap (grow)
  double packing_dt_factor = 1;   // time step of the relaxation's stages but the last / dt (grow)
  PetscInt grow_first_passes = 8000; // passes at the first overlap target from phi 0.8 on (grow)
  double grow_settle = 0;         // settling test of the first overlap target (grow)
  double grow_skin = 0.3;         // neighbour-list skin of the geometry (grow)
  PetscBool grow_split = PETSC_TRUE;         // the geometry's passes split over the ranks by bands of rows (grow)
  PetscBool grow_open = PETSC_FALSE;          // scale the radii to open the geometry's overlaps (grow)
  std::string grow_cache;         // file of the geometry's result (grow; read if present)
  std::string packing_save;       // write the prepared packing to this .h5 (grow)
  PetscBool prep_quiet = PETSC_FALSE; // -cd_quiet: no progress lines
  double progress_interval = 3.0; // seconds between progress lines (grow)
};

typedef PetscErrorCode (*SceneBuilder)(const SceneParams &, Scene *);
extern PetscFunctionList SceneList;
PetscErrorCode SceneRegisterAll();
PetscErrorCode SceneRegister(const char *name, SceneBuilder fn);
PetscErrorCode SceneParamsFromCommandLine(SceneParams *sp);
PetscErrorCode SceneParamsView(const SceneParams &sp);
// Builds the scene on rank 0's data (every rank builds the same scene; the decomposition
// then keeps each rank's share) and validates it.
PetscErrorCode SceneBuild(const SceneParams &sp, Scene *s);
// Rejects impossible scenes: non-positive sizes, negative mu, walls that overlap or
// cross each other, particles outside their walls.
PetscErrorCode SceneValidate(const Scene &s);
// Scales m and I of the heavy disks (sp.mass_ratio, sp.heavy_fraction); SceneBuild calls
// it after building, nscd-sim again after -cd_load. Returns the number of heavy disks.
PetscInt SceneApplyMassRatio(const SceneParams &sp, Scene *s);
// For a scene restarted from a file (-cd_load), whose walls come with their own mu and
// mass: an explicit -cd_mu_wall (sp.mu_wall_set) sets the mu of every wall, an explicit
// -cd_wall_mass (sp.wall_mass_set, must be > 0) the mass of the free walls (those with a
// finite mass), an explicit -cd_velocity (sp.velocity_set) the tangential speeds of the
// horizontal walls: -V for a bottom wall (side +1), +V for a top wall (side -1). Without
// any of them nothing changes. *what (may be null) gets a one-line
// description of what was overridden, empty when nothing was.
PetscErrorCode SceneApplyWallOptions(const SceneParams &sp, Scene *s, std::string *what);

// The thesis's "overall" case of 9.5.1 (Fig. 9.7, open circles) made from a packing
// (built, or read by -cd_load): the top wall is removed, gravity sp.gravity acts along -y,
// and the bottom wall becomes free (mass -cd_wall_mass, or the particles' mass / sqrt(n))
// and is pushed upwards with twice the particles' weight (force 2 M g), as the piston
// scene. Collective (the mass is summed over the ranks, whichever holds the particles).
PetscErrorCode ScenePistonFromPacking(const SceneParams &sp, Scene *s);

// The compression used by packing, shear and piston: random loose placement between a
// fixed bottom wall and a top wall under pressure P, periodic x, frictionless, stepped
// until at rest (kinetic energy per particle below prep_tol, top wall still, for 10
// steps) or sp.prep_steps steps (0: no compression). When it stops at that cap before it
// came to rest it prints a one-line warning (stdout, rank 0) and sets s->prep_capped;
// s->prep_steps (and *steps_used) is the number of steps taken.
PetscErrorCode BuildCompressedPacking(const SceneParams &sp, Scene *s, PetscInt *steps_used);

// The thesis's preparation of the shear cell (5.2): Ly = sqrt(area / aspect) fixed between
// fixed horizontal walls, the disks placed loosely and settled frictionless (sp.prep_mu)
// against a fixed left wall under the gravity sp.prep_gravity along -x (until at rest or
// 100 prep_tol per disk, or sp.prep_steps), then gravity off and a piston on the free surface pushing with
// sigma_xx = P (force P Ly) until at rest (same criterion and cap); Lx = the piston's
// position. The vertical walls are then removed and the box made periodic in x; the
// result has the layout of BuildCompressedPacking (walls[0] bottom, fixed; walls[1] top
// under P Lx with its mass), at rest at time 0. prep_steps counts both phases.
PetscErrorCode BuildHorizontalFilling(const SceneParams &sp, Scene *s, PetscInt *steps_used);

} // namespace nscd

namespace nscd {
// Copies a scene periodic in x `copies` times side by side (ids renumbered, wall forces
// scaled): large packings for benchmarks without compressing them.
PetscErrorCode SceneTileX(const Scene &base, PetscInt copies, Scene *out);
} // namespace nscd
