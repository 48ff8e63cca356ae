// Measurements of thesis 5.4 (measure.hpp): stripe profiles (5.1, 5.2), stress (5.3-5.6),
// wall forces (5.7-5.10) and the statistics of the contact network. Every total is a local
// sum over native particles / owned rows followed by one MPI_Allreduce.
#include "nscd/measure/measure.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace nscd {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void allreduce_sum(std::vector<double> &v, MPI_Comm comm)
{
  if (!v.empty()) MPI_Allreduce(MPI_IN_PLACE, v.data(), (int)v.size(), MPI_DOUBLE, MPI_SUM, comm);
}

// F (x) n scaled by s: the stress contribution s F (x) n of one body of a contact.
Tensor2 outer(double fx, double fy, double nx, double ny, double s)
{
  return {s * fx * nx, s * fx * ny, s * fy * nx, s * fy * ny};
}

// The force of a row: (rn n + rt t) / dt with t = (-ny, nx).
void row_force(const ContactRow &k, double inv_dt, double &fx, double &fy)
{
  fx = (k.rn * k.nx - k.rt * k.ny) * inv_dt;
  fy = (k.rn * k.ny + k.rt * k.nx) * inv_dt;
}

double inv_dt_of(const Scene &s) { return s.dt > 0 ? 1.0 / s.dt : 0.0; }

StripeProfile make_grid(const Scene &s, double ylo, double yhi, double dy)
{
  StripeProfile p;
  p.ylo = ylo; p.yhi = yhi; p.dy = dy;
  p.width = sample_region(s).width();
  if (!(dy > 0) || !(yhi > ylo)) return p;
  const int n = std::max(1, (int)std::ceil((yhi - ylo) / dy - 1e-9));
  p.y.resize(n); p.h.resize(n);
  for (int k = 0; k < n; ++k) {
    const double a = ylo + k * dy, b = std::min(a + dy, yhi);
    p.y[k] = 0.5 * (a + b);
    p.h[k] = b - a;
  }
  return p;
}

// Calls f(k, S_ik, M_ik) for every stripe k that a disk (centre height yc, radius r)
// overlaps, M the first moment of the overlap about the centre, int (y - yc) dS.
template <class F>
void for_each_overlap(const StripeProfile &p, double yc, double r, F &&f)
{
  const int n = p.size();
  if (n == 0 || yc + r <= p.ylo || yc - r >= p.yhi) return;
  const int k0 = std::max(0, (int)std::floor((yc - r - p.ylo) / p.dy));
  const int k1 = std::min(n - 1, (int)std::floor((yc + r - p.ylo) / p.dy));
  for (int k = k0; k <= k1; ++k) {
    const double a = p.ylo + k * p.dy - yc, b = std::min(p.ylo + (k + 1) * p.dy, p.yhi) - yc;
    const double S = disk_stripe_area(r, a, b);
    if (S > 0) f(k, S, disk_stripe_moment(r, a, b));
  }
}

// The reference velocity of delta v (5.4) for a disk: the stripe references averaged over
// the stripes it overlaps, or the nearest stripe's when it overlaps none.
void stripe_reference(const StripeProfile &p, double yc, double r, double &ux, double &uy)
{
  double S = 0, sx = 0, sy = 0;
  for_each_overlap(p, yc, r, [&](int k, double Sk, double) {
    S += Sk; sx += Sk * p.ux[k]; sy += Sk * p.uy[k];
  });
  if (S > 0) { ux = sx / S; uy = sy / S; return; }
  ux = uy = 0;
  if (p.size() > 0) { const int k = p.stripe(yc); ux = p.ux[k]; uy = p.uy[k]; }
}

// Reference velocities of the native particles: from ref, or the sample's mean velocity.
void reference_velocities(const Scene &s, MPI_Comm comm, const StripeProfile *ref,
                          std::vector<double> &ux, std::vector<double> &uy)
{
  const Particles &P = s.p;
  const PetscInt nn = P.n_native;
  ux.assign(nn, 0); uy.assign(nn, 0);
  if (ref) {
    for (PetscInt i = 0; i < nn; ++i) stripe_reference(*ref, P.y[i], P.r[i], ux[i], uy[i]);
    return;
  }
  std::vector<double> sum(3, 0.0);
  for (PetscInt i = 0; i < nn; ++i) {
    if (!std::isfinite(P.m[i])) continue;
    sum[0] += P.m[i]; sum[1] += P.m[i] * P.vx[i]; sum[2] += P.m[i] * P.vy[i];
  }
  allreduce_sum(sum, comm);
  const double mx = sum[0] > 0 ? sum[1] / sum[0] : 0, my = sum[0] > 0 ? sum[2] / sum[0] : 0;
  std::fill(ux.begin(), ux.end(), mx);
  std::fill(uy.begin(), uy.end(), my);
}

// A_i sigma_f,i and A_i sigma_r,i of a particle (Eqs. 5.4, 5.5 times the area).
void kinetic_rotational(const Particles &P, PetscInt i, double ux, double uy, Tensor2 &f,
                        Tensor2 &r)
{
  f = Tensor2(); r = Tensor2();
  if (std::isfinite(P.m[i])) {
    const double dx = P.vx[i] - ux, dy = P.vy[i] - uy;
    f = {P.m[i] * dx * dx, P.m[i] * dx * dy, P.m[i] * dy * dx, P.m[i] * dy * dy};
  }
  if (std::isfinite(P.I[i])) {
    const double e = 0.5 * P.I[i] * P.w[i] * P.w[i];
    r.xx = r.yy = e;
  }
}

void allreduce_tensors(std::vector<Tensor2> &t, MPI_Comm comm)
{
  static_assert(sizeof(Tensor2) == 4 * sizeof(double), "Tensor2 must be 4 packed doubles");
  if (!t.empty())
    MPI_Allreduce(MPI_IN_PLACE, (double *)t.data(), 4 * (int)t.size(), MPI_DOUBLE, MPI_SUM, comm);
}

bool active(const ContactRow &k, double rn_min) { return k.rn > rn_min; }

} // namespace

double mu_eff(const StressParts &s)
{
  const double den = s.c.yy + s.f.yy + s.r.yy;
  return den != 0 ? -(s.c.xy + s.f.xy) / den : kNaN;
}

// Area below h: int_{-r}^{h} 2 sqrt(r^2 - y^2) dy; first moment: -(2/3) (r^2 - h^2)^{3/2}.
double disk_area_below(double r, double h)
{
  if (!(r > 0) || h <= -r) return 0;
  if (h >= r) return M_PI * r * r;
  return h * std::sqrt(r * r - h * h) + r * r * (std::asin(h / r) + 0.5 * M_PI);
}

double disk_moment_below(double r, double h)
{
  if (!(r > 0) || h <= -r || h >= r) return 0;
  const double q = r * r - h * h;
  return -2.0 / 3.0 * q * std::sqrt(q);
}

// Clamped first, so that a stripe missing the disk gives exactly 0 (no rounding residue).
double disk_stripe_area(double r, double a, double b)
{
  a = std::max(a, -r); b = std::min(b, r);
  return b > a ? std::max(0.0, disk_area_below(r, b) - disk_area_below(r, a)) : 0.0;
}

double disk_stripe_moment(double r, double a, double b)
{
  a = std::max(a, -r); b = std::min(b, r);
  return b > a ? disk_moment_below(r, b) - disk_moment_below(r, a) : 0.0;
}

Region sample_region(const Scene &s)
{
  Region g{s.box.xlo, s.box.xhi, s.box.ylo, s.box.yhi};
  double lo[2] = {-kInf, -kInf}, hi[2] = {kInf, kInf};
  for (const Wall &wl : s.walls) {
    const int a = wl.axis == 0 ? 0 : 1;
    if (wl.side > 0) lo[a] = std::max(lo[a], wl.pos);
    else hi[a] = std::min(hi[a], wl.pos);
  }
  if (std::isfinite(lo[0]) && std::isfinite(hi[0])) { g.xlo = lo[0]; g.xhi = hi[0]; }
  if (std::isfinite(lo[1]) && std::isfinite(hi[1])) { g.ylo = lo[1]; g.yhi = hi[1]; }
  return g;
}

int StripeProfile::stripe(double yy) const
{
  const int k = (int)std::floor((yy - ylo) / dy);
  return std::min(std::max(k, 0), size() - 1);
}

StripeProfile velocity_profile(const Scene &s, MPI_Comm comm, double ylo, double yhi, double dy)
{
  StripeProfile p = make_grid(s, ylo, yhi, dy);
  const int n = p.size();
  // Per stripe: sum S, sum int v_x dS (rigid field), sum S v_x, sum S v_y.
  std::vector<double> acc(4 * n, 0.0);
  const Particles &P = s.p;
  for (PetscInt i = 0; i < P.n_native; ++i)
    for_each_overlap(p, P.y[i], P.r[i], [&](int k, double S, double M) {
      acc[4 * k] += S;
      acc[4 * k + 1] += P.vx[i] * S - P.w[i] * M;
      acc[4 * k + 2] += P.vx[i] * S;
      acc[4 * k + 3] += P.vy[i] * S;
    });
  allreduce_sum(acc, comm);
  p.area.resize(n); p.nu.resize(n); p.vx.resize(n); p.ux.resize(n); p.uy.resize(n);
  for (int k = 0; k < n; ++k) {
    const double S = acc[4 * k], inv = S > 0 ? 1.0 / S : 0.0;
    p.area[k] = S;
    p.nu[k] = S / (p.width * p.h[k]);
    p.vx[k] = acc[4 * k + 1] * inv;
    p.ux[k] = acc[4 * k + 2] * inv;
    p.uy[k] = acc[4 * k + 3] * inv;
  }
  return p;
}

StripeProfile stripe_profile(const Scene &s, const Contacts &c, MPI_Comm comm, double ylo,
                             double yhi, double dy)
{
  StripeProfile p = velocity_profile(s, comm, ylo, yhi, dy);
  const int n = p.size();
  p.sc.assign(n, Tensor2()); p.sf.assign(n, Tensor2()); p.sr.assign(n, Tensor2());
  const Particles &P = s.p;
  // Kinetic and rotational: sum_i S_ik sigma_i = sum_i (S_ik / A_i) (A_i sigma_i).
  for (PetscInt i = 0; i < P.n_native; ++i) {
    double ux, uy;
    stripe_reference(p, P.y[i], P.r[i], ux, uy);
    Tensor2 f, r;
    kinetic_rotational(P, i, ux, uy, f, r);
    const double inv_A = 1.0 / (M_PI * P.r[i] * P.r[i]);
    for_each_overlap(p, P.y[i], P.r[i], [&](int k, double S, double) {
      p.sf[k] += (S * inv_A) * f;
      p.sr[k] += (S * inv_A) * r;
    });
  }
  // Contact part, owned rows: body b gets r_b F (x) n, spread by S_bk / A_b.
  const double inv_dt = inv_dt_of(s);
  auto spread = [&](PetscInt b, double fx, double fy, double nx, double ny) {
    const Tensor2 t = outer(fx, fy, nx, ny, 1.0 / (M_PI * P.r[b]));  // r_b F(x)n / A_b
    for_each_overlap(p, P.y[b], P.r[b], [&](int k, double S, double) { p.sc[k] += S * t; });
  };
  for (PetscInt a = 0; a < c.pp.n_owned; ++a) {
    const ContactRow &k = c.pp.row[a];
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    spread(k.i, fx, fy, k.nx, k.ny);
    spread(k.j, fx, fy, k.nx, k.ny);
  }
  for (PetscInt a = 0; a < c.pw.n_owned; ++a) {
    const ContactRow &k = c.pw.row[a];
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    spread(k.i, fx, fy, k.nx, k.ny);
  }
  allreduce_tensors(p.sc, comm);
  allreduce_tensors(p.sf, comm);
  allreduce_tensors(p.sr, comm);
  for (int k = 0; k < n; ++k) {
    const double inv = p.area[k] > 0 ? 1.0 / p.area[k] : 0.0;
    p.sc[k] = inv * p.sc[k]; p.sf[k] = inv * p.sf[k]; p.sr[k] = inv * p.sr[k];
  }
  return p;
}

StressParts bulk_stress(const StripeProfile &p, double ya, double yb)
{
  StressParts s;
  double A = 0;
  for (int k = 0; k < p.size() && k < (int)p.sc.size(); ++k) {
    if (p.y[k] < ya || p.y[k] > yb) continue;
    s.c += p.area[k] * p.sc[k]; s.f += p.area[k] * p.sf[k]; s.r += p.area[k] * p.sr[k];
    A += p.width * p.h[k];
  }
  if (A > 0) { s.c = (1.0 / A) * s.c; s.f = (1.0 / A) * s.f; s.r = (1.0 / A) * s.r; }
  return s;
}

ParticleStress particle_stress(const Scene &s, const Contacts &c, MPI_Comm comm,
                               const StripeProfile *ref)
{
  const Particles &P = s.p;
  const PetscInt nn = P.n_native;
  ParticleStress out;
  reference_velocities(s, comm, ref, out.ref_vx, out.ref_vy);
  out.c.assign(nn, Tensor2()); out.f.resize(nn); out.r.resize(nn);
  const double inv_dt = inv_dt_of(s);
  // All local rows (owned and foreign) that touch a native particle.
  for (const ContactRow &k : c.pp.row) {
    if (k.i >= nn && k.j >= nn) continue;
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    if (k.i < nn) out.c[k.i] += outer(fx, fy, k.nx, k.ny, P.r[k.i]);
    if (k.j < nn) out.c[k.j] += outer(fx, fy, k.nx, k.ny, P.r[k.j]);
  }
  for (const ContactRow &k : c.pw.row) {
    if (k.i >= nn) continue;
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    out.c[k.i] += outer(fx, fy, k.nx, k.ny, P.r[k.i]);
  }
  for (PetscInt i = 0; i < nn; ++i) {
    const double inv_A = 1.0 / (M_PI * P.r[i] * P.r[i]);
    kinetic_rotational(P, i, out.ref_vx[i], out.ref_vy[i], out.f[i], out.r[i]);
    out.c[i] = inv_A * out.c[i]; out.f[i] = inv_A * out.f[i]; out.r[i] = inv_A * out.r[i];
  }
  return out;
}

StressParts global_stress(const Scene &s, const Contacts &c, MPI_Comm comm,
                          const StripeProfile *ref, double area)
{
  const Particles &P = s.p;
  std::vector<double> ux, uy;
  reference_velocities(s, comm, ref, ux, uy);
  std::vector<Tensor2> t(3);  // sum A_i sigma_i: contact, kinetic, rotational
  for (PetscInt i = 0; i < P.n_native; ++i) {
    Tensor2 f, r;
    kinetic_rotational(P, i, ux[i], uy[i], f, r);
    t[1] += f; t[2] += r;
  }
  const double inv_dt = inv_dt_of(s);
  for (PetscInt a = 0; a < c.pp.n_owned; ++a) {
    const ContactRow &k = c.pp.row[a];
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    t[0] += outer(fx, fy, k.nx, k.ny, P.r[k.i] + P.r[k.j]);
  }
  for (PetscInt a = 0; a < c.pw.n_owned; ++a) {
    const ContactRow &k = c.pw.row[a];
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    t[0] += outer(fx, fy, k.nx, k.ny, P.r[k.i]);
  }
  allreduce_tensors(t, comm);
  if (!(area > 0)) area = sample_region(s).area();
  const double inv = 1.0 / area;
  return {inv * t[0], inv * t[1], inv * t[2]};
}

WallForces wall_forces(const Scene &s, const Contacts &c, MPI_Comm comm, double rn_min)
{
  const int nw = (int)s.walls.size();
  const Particles &P = s.p;
  enum { FX, FY, NT, VT, W, VS, NF };
  std::vector<double> acc(NF * nw, 0.0);
  const double inv_dt = inv_dt_of(s);
  for (PetscInt a = 0; a < c.pw.n_owned; ++a) {
    const ContactRow &k = c.pw.row[a];
    if (k.j < 0 || k.j >= nw) continue;
    double *q = &acc[NF * k.j];
    double fx, fy;
    row_force(k, inv_dt, fx, fy);
    q[FX] += fx; q[FY] += fy;
    if (!active(k, rn_min)) continue;
    const PetscInt i = k.i;
    // Velocity of the contact point: v + w x (r n), w x (a, b) = (-w b, w a).
    const double sx = P.vx[i] - P.w[i] * P.r[i] * k.ny, sy = P.vy[i] + P.w[i] * P.r[i] * k.nx;
    const bool horizontal = s.walls[k.j].axis != 0;
    q[NT] += 1;
    q[VT] += horizontal ? P.vx[i] : P.vy[i];
    q[W] += P.w[i];
    q[VS] += horizontal ? sx : sy;
  }
  allreduce_sum(acc, comm);
  WallForces out;
  out.axis.resize(nw); out.fx.resize(nw); out.fy.resize(nw); out.fn.resize(nw);
  out.ft.resize(nw); out.touching.resize(nw); out.vt.resize(nw); out.w.resize(nw);
  out.vs.resize(nw);
  for (int k = 0; k < nw; ++k) {
    const double *q = &acc[NF * k];
    const bool horizontal = s.walls[k].axis != 0;
    out.axis[k] = s.walls[k].axis;
    out.fx[k] = q[FX]; out.fy[k] = q[FY];
    out.fn[k] = std::abs(horizontal ? q[FY] : q[FX]);
    out.ft[k] = std::abs(horizontal ? q[FX] : q[FY]);
    out.touching[k] = (PetscInt)std::llround(q[NT]);
    const double inv = q[NT] > 0 ? 1.0 / q[NT] : 0.0;
    out.vt[k] = q[VT] * inv; out.w[k] = q[W] * inv; out.vs[k] = q[VS] * inv;
  }
  return out;
}

void WallFrictionAverage::add(const WallForces &wf, double weight)
{
  for (std::size_t k = 0; k < wf.axis.size(); ++k) {
    if (wf.axis[k] == 0) continue;
    sum_ft += weight * wf.ft[k];
    sum_fn += weight * wf.fn[k];
    samples += weight;
  }
}

double WallFrictionAverage::mu_eff() const { return sum_fn > 0 ? sum_ft / sum_fn : kNaN; }

double solid_fraction(const Scene &s, MPI_Comm comm, double area)
{
  double a = 0;
  for (PetscInt i = 0; i < s.p.n_native; ++i) a += M_PI * s.p.r[i] * s.p.r[i];
  MPI_Allreduce(MPI_IN_PLACE, &a, 1, MPI_DOUBLE, MPI_SUM, comm);
  if (!(area > 0)) area = sample_region(s).area();
  return a / area;
}

double shear_rate(const StripeProfile &p, double ya, double yb)
{
  double n = 0, sy = 0, sv = 0, syy = 0, syv = 0;
  for (int k = 0; k < p.size(); ++k) {
    if (p.y[k] < ya || p.y[k] > yb || !(p.area[k] > 0)) continue;
    n += 1; sy += p.y[k]; sv += p.vx[k]; syy += p.y[k] * p.y[k]; syv += p.y[k] * p.vx[k];
  }
  const double den = n * syy - sy * sy;
  return n >= 2 && den > 0 ? (n * syv - sy * sv) / den : kNaN;
}

double inertial_number(double gamma_dot, double m_largest, double P)
{
  return std::abs(gamma_dot) * std::sqrt(m_largest / P);
}

double largest_disk_mass(const Scene &s, MPI_Comm comm)
{
  // (radius, mass) of the largest disk here, then the global maximum in that order.
  struct { double r, m; } q{-1.0, 0.0};
  for (PetscInt i = 0; i < s.p.n_native; ++i) {
    const double r = s.p.r[i], m = s.p.m[i];
    if (r > q.r || (r == q.r && m > q.m)) { q.r = r; q.m = m; }
  }
  double rmax = q.r;
  MPI_Allreduce(MPI_IN_PLACE, &rmax, 1, MPI_DOUBLE, MPI_MAX, comm);
  double m = q.r == rmax ? q.m : 0.0;
  MPI_Allreduce(MPI_IN_PLACE, &m, 1, MPI_DOUBLE, MPI_MAX, comm);
  return m;
}

double bulk_margin(double h, double Ly) { return std::max(0.0, std::min(h, Ly / 3.0)); }

ShearLayers shear_layers(const StripeProfile &p, double h, double m_largest, double P)
{
  ShearLayers L;
  const double Ly = p.yhi - p.ylo;
  L.h = bulk_margin(h, Ly);
  const double ya = p.ylo + L.h, yb = p.yhi - L.h;
  L.gamma_bulk = shear_rate(p, ya, yb);
  L.gamma_bottom = shear_rate(p, p.ylo, ya);
  L.gamma_top = shear_rate(p, yb, p.yhi);
  L.I_bulk = inertial_number(L.gamma_bulk, m_largest, P);
  double g = 0; int n = 0;
  for (double x : {L.gamma_bottom, L.gamma_top})
    if (std::isfinite(x)) { g += std::abs(x); ++n; }
  L.I_boundary = n > 0 ? inertial_number(g / n, m_largest, P) : kNaN;
  if (!p.sc.empty()) {
    L.bulk = bulk_stress(p, ya, yb);
    L.mu_bulk = mu_eff(L.bulk);
  }
  double S = 0, A = 0;
  for (int k = 0; k < p.size(); ++k) {
    if (p.y[k] < ya || p.y[k] > yb) continue;
    S += p.area[k]; A += p.width * p.h[k];
  }
  L.nu_bulk = A > 0 ? S / A : kNaN;
  return L;
}

Coordination coordination(const Scene &s, const Contacts &c, MPI_Comm comm, double rn_min,
                          bool walls, int z_min)
{
  const PetscInt nn = s.p.n_native;
  std::vector<int> z(nn, 0);
  for (const ContactRow &k : c.pp.row) {
    if (!active(k, rn_min)) continue;
    if (k.i < nn) ++z[k.i];
    if (k.j < nn) ++z[k.j];
  }
  if (walls)
    for (const ContactRow &k : c.pw.row)
      if (active(k, rn_min) && k.i < nn) ++z[k.i];
  // particles, sum z, rattlers, sum z over non-rattlers, active owned contacts
  std::int64_t q[5] = {nn, 0, 0, 0, 0};
  for (PetscInt i = 0; i < nn; ++i) {
    q[1] += z[i];
    if (z[i] < z_min) ++q[2];
    else q[3] += z[i];
  }
  for (PetscInt a = 0; a < c.pp.n_owned; ++a) q[4] += active(c.pp.row[a], rn_min);
  if (walls)
    for (PetscInt a = 0; a < c.pw.n_owned; ++a) q[4] += active(c.pw.row[a], rn_min);
  MPI_Allreduce(MPI_IN_PLACE, q, 5, MPI_INT64_T, MPI_SUM, comm);
  Coordination out;
  out.particles = (PetscInt)q[0];
  out.rattlers = (PetscInt)q[2];
  out.contacts = (PetscInt)q[4];
  out.z = q[0] > 0 ? (double)q[1] / (double)q[0] : 0;
  out.z_nr = q[0] > q[2] ? (double)q[3] / (double)(q[0] - q[2]) : 0;
  return out;
}

std::vector<double> Histogram::pdf() const
{
  std::vector<double> p(count.size(), 0.0);
  if (total > 0)
    for (std::size_t k = 0; k < count.size(); ++k) p[k] = count[k] / (total * width());
  return p;
}

namespace {

// Calls f(row) for every active owned row of the statistics (pp, and pw when walls).
template <class F>
void for_each_active_owned(const Contacts &c, double rn_min, bool walls, F &&f)
{
  for (PetscInt a = 0; a < c.pp.n_owned; ++a)
    if (active(c.pp.row[a], rn_min)) f(c.pp.row[a]);
  if (walls)
    for (PetscInt a = 0; a < c.pw.n_owned; ++a)
      if (active(c.pw.row[a], rn_min)) f(c.pw.row[a]);
}

Histogram make_histogram(double lo, double hi, int nbins)
{
  Histogram h;
  h.lo = lo; h.hi = hi;
  h.count.assign(std::max(nbins, 1), 0.0);
  return h;
}

// Adds x to h (local); values >= hi go to the overflow, values < lo to bin 0.
void bin(Histogram &h, double x)
{
  h.total += 1;
  if (x >= h.hi) { h.overflow += 1; return; }
  const int k = std::min(std::max((int)std::floor((x - h.lo) / h.width()), 0), h.size() - 1);
  h.count[k] += 1;
}

void allreduce_histogram(Histogram &h, MPI_Comm comm)
{
  h.count.push_back(h.total);
  h.count.push_back(h.overflow);
  allreduce_sum(h.count, comm);
  h.overflow = h.count.back(); h.count.pop_back();
  h.total = h.count.back(); h.count.pop_back();
}

} // namespace

Histogram force_orientation(const Scene &s, const Contacts &c, MPI_Comm comm, int nbins,
                            double rn_min, bool walls)
{
  Histogram h = make_histogram(0, M_PI, nbins);
  for_each_active_owned(c, rn_min, walls, [&](const ContactRow &k) {
    double fx, fy;
    row_force(k, 1.0, fx, fy);  // the direction does not depend on dt
    double phi = std::atan2(fy, fx);
    if (phi < 0) phi += M_PI;
    if (phi >= M_PI) phi -= M_PI;
    bin(h, phi);
  });
  allreduce_histogram(h, comm);
  return h;
}

Histogram normal_force_distribution(const Scene &s, const Contacts &c, MPI_Comm comm, int nbins,
                                    double xmax, double rn_min, bool walls)
{
  const double inv_dt = inv_dt_of(s);
  double q[2] = {0, 0};
  for_each_active_owned(c, rn_min, walls, [&](const ContactRow &k) { q[0] += k.rn * inv_dt; q[1] += 1; });
  MPI_Allreduce(MPI_IN_PLACE, q, 2, MPI_DOUBLE, MPI_SUM, comm);
  Histogram h = make_histogram(0, xmax, nbins);
  h.mean = q[1] > 0 ? q[0] / q[1] : 0;
  if (h.mean > 0) {
    const double inv = 1.0 / h.mean;
    for_each_active_owned(c, rn_min, walls, [&](const ContactRow &k) { bin(h, k.rn * inv_dt * inv); });
  }
  allreduce_histogram(h, comm);
  return h;
}

} // namespace nscd
