// Part scene: the model of thesis 4.2 and 5.1-5.3: rigid disks, axis-aligned walls with
// the anisotropic mass of 5.1, a box that is periodic in x, a body force, and the
// materials (mu_P, mu_W, mu_r). Storage is struct-of-arrays (STYLE.md: waLBerla).
//
// Ownership (DESIGN.md section 4): particles [0, n_native) are owned by this rank,
// particles [n_native, size()) are foreign copies (ghosts) of particles owned elsewhere.
// Global ids are stable for the life of a particle.
#pragma once
#include <petscsys.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace nscd {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Hot data (touched in every contact update): vx, vy, w, inv_m, inv_I, r.
// Cold data: everything else.
struct Particles {
  PetscInt n_native = 0;
  std::vector<PetscInt> gid;
  std::vector<double> x, y, theta;   // center, orientation
  std::vector<double> vx, vy, w;     // velocity, angular velocity
  std::vector<double> r, m, I;       // radius, mass, moment of inertia
  std::vector<double> inv_m, inv_I;  // 0 for an immobile body
  std::vector<double> fx, fy;        // external force on the particle (e.g. Fig. 9.9c)

  PetscInt size() const { return (PetscInt)x.size(); }
  void clear();
  void reserve(PetscInt n);
  // Appends a disk of density rho (2D: m = rho pi r^2, I = m r^2 / 2). Returns its index.
  PetscInt add_disk(PetscInt id, double x, double y, double r, double rho, double vx = 0,
                    double vy = 0, double w = 0);
  void resize(PetscInt n);
  // Copies particle src into slot dst (used by compaction and migration).
  void copy(PetscInt dst, const Particles &from, PetscInt src);
  double max_radius() const;
  double min_radius() const;
};

// Every per-particle field besides gid, declared once with where it travels. The storage
// (clear, reserve, resize, copy), the ghost and migration records (decompose/distributed_impl.hpp)
// and the tile copy (scenes/builders.cpp) are generated from this table, so a field added
// here travels everywhere. sync says when a rank needs another rank's value:
enum ParticleSync : unsigned {
  kSyncGhost = 1u,     // sent when a ghost is created (detection and sweeps read it)
  kSyncSweep = 2u,     // refreshed on the ghosts after every sweep (Exchanger)
  kSyncMigrate = 4u,   // moved to the new owner with the particle
  kSyncSnapshot = 8u,  // written to and read from the snapshots (io/snapshot_write.cpp, snapshot_read.cpp)
  kSyncDerived = 16u,  // older snapshots may lack it: derived from the other fields on reading
};
struct ParticleField {
  const char *name;
  std::vector<double> Particles::*member;
  unsigned sync;
  const char *dataset;  // snapshot dataset under particles/
  int component;        // -1: a scalar dataset; 0, 1: that component of a 3-vector dataset
};
constexpr int kParticleFieldCount = 13;
extern const ParticleField kParticleFields[kParticleFieldCount];

// An axis-aligned wall. axis = 1: horizontal wall y = pos (normal along y);
// axis = 0: vertical wall x = pos (normal along x). side = +1 when the particles are on
// the positive side (a bottom or left wall), -1 otherwise. The tangential velocity is
// prescribed (Mxx = inf of 5.1); the normal velocity is free with mass `mass` under the
// prescribed external normal force `force` (signed, along +axis), or fixed when mass is
// infinite.
struct Wall {
  int axis = 1;
  int side = +1;
  double pos = 0;
  double v_normal = 0;   // velocity along the axis (the free one)
  double v_tangent = 0;  // prescribed velocity along the wall
  double mass = kInf;    // Myy (or Mxx for a vertical wall)
  double force = 0;      // external force along +axis (e.g. -P Lx on a top wall)
  double mu = 0.5;       // mu_W
  double lo = -kInf, hi = kInf;  // extent along the wall (for walls shorter than the box)
  std::string name;
  bool free() const { return std::isfinite(mass); }
  double inv_mass() const { return std::isfinite(mass) ? 1.0 / mass : 0.0; }
};

struct Box {
  double xlo = 0, xhi = 1, ylo = 0, yhi = 1;  // bounding box of the domain (cells)
  bool periodic_x = false;
  double Lx() const { return xhi - xlo; }
  double Ly() const { return yhi - ylo; }
  // Minimum-image difference along x.
  double dx(double a, double b) const
  {
    double d = a - b;
    if (periodic_x) {
      const double L = Lx();
      if (d > 0.5 * L) d -= L;
      else if (d < -0.5 * L) d += L;
    }
    return d;
  }
  double wrap_x(double x) const
  {
    if (!periodic_x || !(x >= xlo - Lx() && x < xhi + Lx())) {
      // Far outside (or NaN): one floor division instead of a loop that would not end
      // for |x| >> L (a diverged step) or x = +-Inf (NaN comes back as NaN).
      if (!periodic_x || !std::isfinite(x)) return periodic_x && !std::isfinite(x) ? NAN : x;
      const double L = Lx();
      x -= L * std::floor((x - xlo) / L);
      return x >= xhi ? xlo : x;
    }
    const double L = Lx();
    if (x >= xhi) x -= L;
    if (x < xlo) x += L;
    return x;
  }
};

struct Material {
  double mu_p = 0.5;   // particle-particle Coulomb coefficient
  double mu_w = 0.5;   // particle-wall Coulomb coefficient (each wall may override)
  double mu_r = 0.0;   // rolling friction (a length, 4.2.5); 0 = off
  double rho = 1.0;    // density (thesis units: rho = 1)
};

struct Scene {
  std::string name;
  Particles p;
  std::vector<Wall> walls;
  Box box;
  Material mat;
  double gx = 0, gy = 0;  // body force per unit mass
  double dt = 1e-3;
  double time = 0;
  PetscInt step = 0;
  PetscInt n_global = 0;   // total particle count over all ranks
  double pressure = 0.25;  // the confining pressure of the scene (for measurements)
  bool has_particle_forces = false;  // any nonzero Particles::fx, fy
  // The compression that prepared the scene (BuildCompressedPacking; 0 and false for the
  // scenes without one and for restarts): steps taken, and whether it stopped at the
  // -cd_prep_steps cap before the packing came to rest.
  PetscInt prep_steps = 0;
  bool prep_capped = false;

  bool has_walls() const { return !walls.empty(); }
  bool has_friction() const;
  bool has_rolling() const { return mat.mu_r > 0; }
};

} // namespace nscd
