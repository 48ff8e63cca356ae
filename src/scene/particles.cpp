// Struct-of-arrays particle storage (scene.hpp).
#include "nscd/scene/scene.hpp"

#include <algorithm>

namespace nscd {

namespace {
constexpr unsigned kAll = kSyncGhost | kSyncMigrate | kSyncSnapshot;
constexpr unsigned kVel = kAll | kSyncSweep;
} // namespace

const ParticleField kParticleFields[kParticleFieldCount] = {
  {"x", &Particles::x, kAll, "x", 0},
  {"y", &Particles::y, kAll, "x", 1},
  {"theta", &Particles::theta, kAll, "theta", -1},
  {"vx", &Particles::vx, kVel, "v", 0},
  {"vy", &Particles::vy, kVel, "v", 1},
  {"w", &Particles::w, kVel, "omega", -1},
  {"r", &Particles::r, kAll, "radius", -1},
  {"m", &Particles::m, kAll, "mass", -1},
  {"I", &Particles::I, kAll | kSyncDerived, "inertia", -1},
  {"inv_m", &Particles::inv_m, kAll | kSyncDerived, "inv_mass", -1},
  {"inv_I", &Particles::inv_I, kAll | kSyncDerived, "inv_inertia", -1},
  {"fx", &Particles::fx, kAll | kSyncDerived, "external_force", 0},
  {"fy", &Particles::fy, kAll | kSyncDerived, "external_force", 1},
};

void Particles::clear()
{
  n_native = 0;
  gid.clear();
  for (const ParticleField &f : kParticleFields) (this->*f.member).clear();
}

void Particles::reserve(PetscInt n)
{
  gid.reserve(n);
  for (const ParticleField &f : kParticleFields) (this->*f.member).reserve(n);
}

void Particles::resize(PetscInt n)
{
  gid.resize(n);
  for (const ParticleField &f : kParticleFields) (this->*f.member).resize(n);
}

PetscInt Particles::add_disk(PetscInt id, double px, double py, double rad, double rho, double pvx,
                             double pvy, double pw)
{
  const double mass = rho * M_PI * rad * rad, inertia = 0.5 * mass * rad * rad;
  gid.push_back(id);
  x.push_back(px); y.push_back(py); theta.push_back(0);
  vx.push_back(pvx); vy.push_back(pvy); w.push_back(pw);
  r.push_back(rad); m.push_back(mass); I.push_back(inertia);
  inv_m.push_back(1.0 / mass); inv_I.push_back(1.0 / inertia);
  fx.push_back(0); fy.push_back(0);
  return size() - 1;
}

void Particles::copy(PetscInt dst, const Particles &from, PetscInt src)
{
  gid[dst] = from.gid[src];
  for (const ParticleField &f : kParticleFields) (this->*f.member)[dst] = (from.*f.member)[src];
}

double Particles::max_radius() const { return r.empty() ? 0 : *std::max_element(r.begin(), r.end()); }
double Particles::min_radius() const { return r.empty() ? 0 : *std::min_element(r.begin(), r.end()); }

bool Scene::has_friction() const
{
  if (mat.mu_p > 0) return true;
  for (const Wall &wl : walls)
    if (wl.mu > 0) return true;
  return false;
}

} // namespace nscd
