// Struct-of-arrays particle storage (scene.hpp).
#include "nscd/scene.hpp"

#include <algorithm>

namespace nscd {

#define NSCD_PARTICLE_FIELDS(X) X(x) X(y) X(theta) X(vx) X(vy) X(w) X(r) X(m) X(I) X(inv_m) X(inv_I) X(fx) X(fy)

void Particles::clear()
{
  n_native = 0;
  gid.clear();
#define X(f) f.clear();
  NSCD_PARTICLE_FIELDS(X)
#undef X
}

void Particles::reserve(PetscInt n)
{
  gid.reserve(n);
#define X(f) f.reserve(n);
  NSCD_PARTICLE_FIELDS(X)
#undef X
}

void Particles::resize(PetscInt n)
{
  gid.resize(n);
#define X(f) f.resize(n);
  NSCD_PARTICLE_FIELDS(X)
#undef X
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
#define X(f) f[dst] = from.f[src];
  NSCD_PARTICLE_FIELDS(X)
#undef X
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
