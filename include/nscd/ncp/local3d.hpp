// The single-contact problem in 3D (circular Coulomb cone), the 3D counterpart of
// local2d.hpp. Components are ordered [N, T1, T2] (FCLIB). Given the 3x3 Delassus block W
// (row-major) and the local free velocity q (everything but this contact's own impulse),
// find r with u = W r + q such that
//   r in K_mu = {(n, t): ||t|| <= mu n},  u_hat = u + mu ||u_T|| e_N in K_mu*,  r . u_hat = 0.
//
// solve_local_3d enumerates the cases in the order of local2d.hpp (Fig. 4.3 of the thesis):
//   1. open:  q_n >= 0 -> r = 0;
//   2. stick: r = -W^-1 q when it lies in K_mu (u = 0);
//   3. slide: r = rho (1, mu cos phi, mu sin phi) on the cone's surface with u_n = 0 and
//      u_T = -lambda (cos phi, sin phi), lambda >= 0. Eliminating rho (u_n = 0) leaves
//      one equation in the angle phi, G(phi) = e(phi) x D(phi) u_T(phi) = 0, a
//      trigonometric polynomial of degree 2 without poles (D is the denominator of rho):
//      its roots are bracketed on a grid of 96 angles (G from its 5 Fourier
//      coefficients, themselves from 8 samples, and tabulated cosines) and refined to
//      round-off by Newton's method kept inside the bracket (the cosines inside a cell
//      by the angle sum from the table: no transcendentals in the search);
//   3b. when no candidate so far solves the problem to round-off: the grid misses two
//      roots inside one cell (strongly coupled, non-isotropic blocks with mu > 1: about 2
//      in 10^5 random SPD blocks) and tangencies (double roots). Then all roots of G are
//      taken from its 5 Fourier coefficients: with z = e^{i phi}, z^2 G(phi) is a
//      polynomial of degree <= 4 whose roots on the unit circle are the roots of G; they
//      are the eigenvalues of its companion matrix (Eigen), polished by Newton's method
//      on G(phi) (slide_roots_exact);
//   4. fallback, when still no candidate has a residual below 1e-14 relative to
//      max(||q||, ||r||) (on 3 10^5 random SPD blocks of condition up to 10^4 with 3b: 2 to
//      7 in 10^5, all with a best candidate already at 1e-14 to 6e-14; on the FCLIB files
//      never on the boxes stack, 0.5% of the updates on the periobox, ending at <= 3e-16):
//      from the best candidate, the projected fixed point
//      r <- P_K(r - rho_s (W r + q + mu ||u_T|| e_N)) with rho_s = 1 / (a Gershgorin
//      bound of lambda_max(W)), iterated until the residual stops decreasing
//      to 1e-14 relative to max(||q||, ||r||) (at most 5000 iterations).
// Of all candidates the one with the smallest natural-map residual is returned.
#pragma once
#include <algorithm>
#include <cmath>
#include <complex>

#include <Eigen/Eigenvalues>

namespace nscd {

enum class ContactState3D : int { Open = 0, Stick = 1, Slide = 2, Iterated = 3 };

inline const char *to_string(ContactState3D s)
{
  switch (s) {
  case ContactState3D::Open: return "open";
  case ContactState3D::Stick: return "stick";
  case ContactState3D::Slide: return "slide";
  case ContactState3D::Iterated: return "iterated";
  }
  return "?";
}

// Projection on K_mu = {(n, t): ||t|| <= mu n}, t = (t1, t2):
// unchanged inside, 0 on the polar cone (mu ||t|| <= -n), else
// n' = (mu ||t|| + n) / (mu^2 + 1), t' = mu n' t / ||t||.
inline void project_cone_3d(double mu, double &n, double &t1, double &t2)
{
  const double nt = std::sqrt(t1 * t1 + t2 * t2);
  if (nt <= mu * n) return;
  if (mu * nt <= -n) { n = 0; t1 = 0; t2 = 0; return; }
  const double np = (mu * nt + n) / (mu * mu + 1);
  const double s = mu * np / nt;  // nt > 0 here (else the first test holds, or n < 0 = polar)
  n = np; t1 *= s; t2 *= s;
}
inline void project_cone_3d(double mu, double r[3]) { project_cone_3d(mu, r[0], r[1], r[2]); }

// Squared natural-map residual of one 3D contact: ||r - P_K(r - u_hat)||^2,
// u_hat = u + mu ||u_T|| e_N.
inline double natural_residual2_3d(double mu, const double r[3], const double u[3])
{
  const double nut = std::sqrt(u[1] * u[1] + u[2] * u[2]);
  double p[3] = {r[0] - (u[0] + mu * nut), r[1] - u[1], r[2] - u[2]};
  project_cone_3d(mu, p);
  const double f0 = r[0] - p[0], f1 = r[1] - p[1], f2 = r[2] - p[2];
  return f0 * f0 + f1 * f1 + f2 * f2;
}

namespace detail3d {
inline void matvec3(const double W[9], const double r[3], const double q[3], double u[3])
{
  for (int a = 0; a < 3; ++a) u[a] = W[3 * a] * r[0] + W[3 * a + 1] * r[1] + W[3 * a + 2] * r[2] + q[a];
}
inline double residual2(const double W[9], const double q[3], double mu, const double r[3])
{
  double u[3];
  matvec3(W, r, q, u);
  return natural_residual2_3d(mu, r, u);
}
// Slide candidate at angle phi: r = rho (1, mu c, mu s), rho = -q_n / D.
struct SlideEval {
  double D, G, H;  // denominator of rho, e x (D u_T), e . (D u_T)
};
inline SlideEval slide_eval_cs(const double W[9], const double q[3], double mu, double c, double s)
{
  SlideEval e;
  e.D = W[0] + mu * (W[1] * c + W[2] * s);
  // D u_T = -q_n (W_Tn + mu W_TT e) + D q_T
  const double v1 = -q[0] * (W[3] + mu * (W[4] * c + W[5] * s)) + e.D * q[1];
  const double v2 = -q[0] * (W[6] + mu * (W[7] * c + W[8] * s)) + e.D * q[2];
  e.G = c * v2 - s * v1;
  e.H = c * v1 + s * v2;
  return e;
}
inline SlideEval slide_eval(const double W[9], const double q[3], double mu, double phi)
{
  return slide_eval_cs(W, q, mu, std::cos(phi), std::sin(phi));
}
// The slide candidate at cos(phi) = c, sin(phi) = s with D its denominator (slide_eval).
inline void slide_r_cs(const double q[3], double mu, double D, double c, double s, double r[3])
{
  const double rho = -q[0] / D;
  r[0] = rho; r[1] = rho * mu * c; r[2] = rho * mu * s;
}
inline void slide_r(const double W[9], const double q[3], double mu, double phi, double r[3])
{
  const double c = std::cos(phi), s = std::sin(phi);
  slide_r_cs(q, mu, W[0] + mu * (W[1] * c + W[2] * s), c, s, r);
}

// The 5 Fourier coefficients of G (a0, a1, b1, a2, b2: G = a0 + a1 cos + b1 sin + a2 cos 2
// + b2 sin 2) from its 8 samples at the angles 2 pi j / 8 (exact for a trigonometric
// polynomial of degree 2; the samples' cosines and sines are tabulated, no transcendentals).
// The same for H (slide_eval's e . (D u_T), also of degree 2) in fh.
inline void slide_coeffs(const double W[9], const double q[3], double mu, double f[5], double fh[5])
{
  constexpr double h = 0.70710678118654752440;
  static const double C[8] = {1, h, 0, -h, -1, -h, 0, h}, S[8] = {0, h, 1, h, 0, -h, -1, -h};
  static const double C2[8] = {1, 0, -1, 0, 1, 0, -1, 0}, S2[8] = {0, 1, 0, -1, 0, 1, 0, -1};
  for (int k = 0; k < 5; ++k) f[k] = fh[k] = 0;
  for (int j = 0; j < 8; ++j) {
    const SlideEval e = slide_eval_cs(W, q, mu, C[j], S[j]);
    const double g = e.G, hh = e.H;
    f[0] += g; f[1] += g * C[j]; f[2] += g * S[j]; f[3] += g * C2[j]; f[4] += g * S2[j];
    fh[0] += hh; fh[1] += hh * C[j]; fh[2] += hh * S[j]; fh[3] += hh * C2[j]; fh[4] += hh * S2[j];
  }
  f[0] *= 0.125;
  fh[0] *= 0.125;
  for (int k = 1; k < 5; ++k) { f[k] *= 0.25; fh[k] *= 0.25; }
}
// The bracketing grid of the slide search: cos and sin of k h and 2 k h, h = 2 pi / 96,
// k = 0 .. 96 (computed once).
constexpr int kSlideGrid = 96;
constexpr double kSlideCell = 6.283185307179586 / kSlideGrid;  // h
struct SlideGrid {
  double c[kSlideGrid + 1], s[kSlideGrid + 1], c2[kSlideGrid + 1], s2[kSlideGrid + 1];
  // f's Fourier form (slide_coeffs) at grid angle k
  double eval(const double f[5], int k) const { return f[0] + f[1] * c[k] + f[2] * s[k] + f[3] * c2[k] + f[4] * s2[k]; }
  SlideGrid()
  {
    const double h = kSlideCell;
    for (int k = 0; k <= kSlideGrid; ++k) {
      c[k] = std::cos(k * h); s[k] = std::sin(k * h);
      c2[k] = std::cos(2 * k * h); s2[k] = std::sin(2 * k * h);
    }
  }
};
inline const SlideGrid &slide_grid()
{
  static const SlideGrid g;
  return g;
}
// cos and sin of a0 + d for 0 <= d <= 2 pi / 96 from those of a0 (c0, s0): the angle sum
// with Taylor polynomials of cos d and sin d (terms to d^10 and d^11: below 1e-18 there).
inline void rotate_small(double c0, double s0, double d, double &c, double &s)
{
  const double d2 = d * d;
  const double cd = 1 + d2 * (-1.0 / 2 + d2 * (1.0 / 24 + d2 * (-1.0 / 720 + d2 * (1.0 / 40320 + d2 * (-1.0 / 3628800)))));
  const double sd = d * (1 + d2 * (-1.0 / 6 + d2 * (1.0 / 120 + d2 * (-1.0 / 5040 + d2 * (1.0 / 362880 + d2 * (-1.0 / 39916800))))));
  c = c0 * cd - s0 * sd;
  s = s0 * cd + c0 * sd;
}
// The root of G in grid cell k - 1 .. k (G there of opposite signs or zero; g0 at its
// start) to round-off: Newton's method on the Fourier form in the offset d from the
// cell's start, kept inside the bracket (a bisection step whenever Newton would leave it
// or does not halve the step), the bracket shrunk by the sign of G. Returns the angle,
// its cosine and sine in c, s (no transcendentals: rotate_small from the grid's table).
inline double slide_root_in(const double f[5], const SlideGrid &grid, int k, double g0, double &c, double &s)
{
  const double h = kSlideCell;
  const double c0 = grid.c[k - 1], s0 = grid.s[k - 1];
  auto G = [&](double d, double &dg) {
    rotate_small(c0, s0, d, c, s);
    const double c2 = c * c - s * s, s2 = 2 * s * c;
    dg = -f[1] * s + f[2] * c - 2 * f[3] * s2 + 2 * f[4] * c2;
    return f[0] + f[1] * c + f[2] * s + f[3] * c2 + f[4] * s2;
  };
  double a = 0, b = h, ga = g0;
  double t = 0.5 * h, dx_old = h, dx = h;
  for (int it = 0; it < 100; ++it) {
    double dg;
    const double g = G(t, dg);
    if (g == 0) break;
    if ((g < 0) == (ga < 0)) { a = t; ga = g; } else b = t;
    double tn = t - (dg != 0 ? g / dg : 0.5 * (b - a));
    if (!(tn > a && tn < b) || std::abs(2 * (tn - t)) > std::abs(dx_old)) {
      dx_old = dx;
      dx = 0.5 * (b - a);
      tn = a + dx;
    } else {
      dx_old = dx;
      dx = tn - t;
    }
    const bool done = std::abs(tn - t) <= 1e-17 || b - a <= 1e-16;
    t = tn;
    if (done) break;
  }
  rotate_small(c0, s0, t, c, s);
  return (k - 1) * h + t;
}

// The slide equation G(phi) = a0 + a1 cos(phi) + b1 sin(phi) + a2 cos(2 phi) + b2 sin(2 phi)
// (slide_eval) from 8 samples (exact for a trigonometric polynomial of degree 2), and its
// real roots: with z = e^{i phi}, z^2 G = P(z) is a polynomial of degree <= 4 whose roots on
// the unit circle are the roots of G. They are the eigenvalues of P's companion matrix;
// every root near the unit circle is polished by Newton's method on G(phi). Returns the
// number of angles written to phi (at most 4).
inline int slide_roots_exact(const double W[9], const double q[3], double mu, double phi[4])
{
  constexpr int ns = 8;
  const double two_pi = 6.283185307179586;
  double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
  for (int j = 0; j < ns; ++j) {
    const double t = two_pi * j / ns;
    const double g = slide_eval(W, q, mu, t).G;
    a[0] += g / ns;
    for (int k = 1; k <= 2; ++k) {
      a[k] += 2 * g * std::cos(k * t) / ns;
      b[k] += 2 * g * std::sin(k * t) / ns;
    }
  }
  using C = std::complex<double>;
  // P(z) = sum_k p[k] z^k, p = (c_-2, c_-1, c_0, c_1, c_2), c_k = (a_k - i b_k) / 2
  C p[5] = {C(a[2], b[2]) * 0.5, C(a[1], b[1]) * 0.5, C(a[0], 0), C(a[1], -b[1]) * 0.5, C(a[2], -b[2]) * 0.5};
  double pmax = 0;
  for (const C &c : p) pmax = std::max(pmax, std::abs(c));
  if (!(pmax > 0) || !std::isfinite(pmax)) return 0;
  int lo = 0, hi = 4;  // trim (near) zero coefficients: roots at 0 or at infinity
  while (hi > lo && std::abs(p[hi]) <= 1e-14 * pmax) --hi;
  while (lo < hi && std::abs(p[lo]) <= 1e-14 * pmax) ++lo;
  const int m = hi - lo;
  if (m < 1) return 0;
  Eigen::Matrix<C, Eigen::Dynamic, Eigen::Dynamic> comp = Eigen::Matrix<C, Eigen::Dynamic, Eigen::Dynamic>::Zero(m, m);
  for (int i = 1; i < m; ++i) comp(i, i - 1) = 1;
  for (int i = 0; i < m; ++i) comp(i, m - 1) = -p[lo + i] / p[hi];
  Eigen::ComplexEigenSolver<Eigen::Matrix<C, Eigen::Dynamic, Eigen::Dynamic>> es(comp, false);
  if (es.info() != Eigen::Success) return 0;
  int n = 0;
  for (int i = 0; i < m && n < 4; ++i) {
    const C z = es.eigenvalues()(i);
    if (!(std::abs(std::abs(z) - 1) < 0.1)) continue;
    double t = std::arg(z);
    for (int it = 0; it < 30; ++it) {  // Newton on G(phi)
      const double g = a[0] + a[1] * std::cos(t) + b[1] * std::sin(t) + a[2] * std::cos(2 * t) + b[2] * std::sin(2 * t);
      const double dg = -a[1] * std::sin(t) + b[1] * std::cos(t) - 2 * a[2] * std::sin(2 * t) + 2 * b[2] * std::cos(2 * t);
      if (!(std::abs(dg) > 0)) break;
      const double step = std::max(-0.1, std::min(0.1, g / dg));
      t -= step;
      if (std::abs(step) < 1e-16) break;
    }
    phi[n++] = t;
  }
  return n;
}
} // namespace detail3d

// Solves the single-contact problem exactly (up to round-off) for a 3x3 block W with a
// positive diagonal (symmetric positive definite in practice). r is in/out: on input a
// warm start used only by the fallback iteration. Returns the case that produced r.
inline ContactState3D solve_local_3d(const double W[9], const double q[3], double mu, double r[3])
{
  using namespace detail3d;
  // 1. Open.
  if (q[0] >= 0) {
    r[0] = r[1] = r[2] = 0;
    return ContactState3D::Open;
  }
  // Frictionless: the normal component alone (W_nn > 0).
  if (mu <= 0) {
    r[0] = W[0] > 0 ? std::max(0.0, -q[0] / W[0]) : 0; r[1] = r[2] = 0;
    return ContactState3D::Stick;
  }
  const double qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
  double best[3] = {r[0], r[1], r[2]};
  double best_res = residual2(W, q, mu, best);
  // Accept a candidate when its residual is round-off relative to the scale of the
  // problem (the residual has the units of r: compare with ||q|| and ||r||).
  auto accept = [&](double res, const double c[3]) {
    const double rr = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    return res <= 1e-28 * std::max(qq, rr);
  };
  ContactState3D best_state = ContactState3D::Iterated;
  auto consider = [&](const double c[3], ContactState3D st) {
    const double res = residual2(W, q, mu, c);
    if (std::isfinite(res) && (res < best_res || !std::isfinite(best_res))) {
      best_res = res; best_state = st;
      best[0] = c[0]; best[1] = c[1]; best[2] = c[2];
    }
  };
  // 2. Stick: W r = -q by Cramer's rule.
  {
    const double c00 = W[4] * W[8] - W[5] * W[7], c01 = W[5] * W[6] - W[3] * W[8],
                 c02 = W[3] * W[7] - W[4] * W[6];
    const double det = W[0] * c00 + W[1] * c01 + W[2] * c02;
    const double wn = std::abs(W[0]) + std::abs(W[4]) + std::abs(W[8]);
    if (std::abs(det) > 1e-14 * wn * wn * wn) {
      const double c10 = W[2] * W[7] - W[1] * W[8], c11 = W[0] * W[8] - W[2] * W[6],
                   c12 = W[1] * W[6] - W[0] * W[7];
      const double c20 = W[1] * W[5] - W[2] * W[4], c21 = W[2] * W[3] - W[0] * W[5],
                   c22 = W[0] * W[4] - W[1] * W[3];
      // inverse = adj / det, adj = transpose of the cofactors
      const double s[3] = {-(c00 * q[0] + c10 * q[1] + c20 * q[2]) / det,
                           -(c01 * q[0] + c11 * q[1] + c21 * q[2]) / det,
                           -(c02 * q[0] + c12 * q[1] + c22 * q[2]) / det};
      if (s[0] >= 0 && std::sqrt(s[1] * s[1] + s[2] * s[2]) <= mu * s[0]) {
        r[0] = s[0]; r[1] = s[1]; r[2] = s[2];
        return ContactState3D::Stick;
      }
      consider(s, ContactState3D::Stick);
    }
  }
  // 3. Slide: bracket the roots of G(phi) on a grid (G from its Fourier coefficients and
  // tabulated cosines), refine each by a bracketed Newton iteration, keep admissible ones.
  {
    const SlideGrid &grid = slide_grid();
    double f[5], fh[5];
    slide_coeffs(W, q, mu, f, fh);
    // A root is admissible only where H <= thrH (below). H varies by at most h LH over a
    // cell, so a cell where H exceeds thrH + h LH at both ends (a multiple of round-off
    // added for the Fourier form) holds no admissible root and is not refined: the same
    // candidates as refining every cell.
    const double LH = std::abs(fh[1]) + std::abs(fh[2]) + 2 * (std::abs(fh[3]) + std::abs(fh[4]));
    const double Dmax = std::abs(W[0]) + mu * (std::abs(W[1]) + std::abs(W[2]));
    const double thrH = 1e-12 * (Dmax * std::sqrt(qq) + 1e-300);
    const double skipH = thrH + kSlideCell * LH + 1e-12 * (std::abs(fh[0]) + LH);
    // G on the grid in one vectorisable pass, then the scan for sign changes.
    double gk[kSlideGrid + 1];
    for (int k = 0; k <= kSlideGrid; ++k) gk[k] = grid.eval(f, k);
    double g0 = gk[0];
    for (int k = 1; k <= kSlideGrid; ++k) {
      const double g1 = gk[k];
      if (((g0 <= 0 && g1 >= 0) || (g0 >= 0 && g1 <= 0)) && std::min(grid.eval(fh, k - 1), grid.eval(fh, k)) <= skipH) {
        double cs, sn;
        slide_root_in(f, grid, k, g0, cs, sn);
        const SlideEval em = slide_eval_cs(W, q, mu, cs, sn);
        if (em.D > 0 && em.H <= 1e-12 * (std::abs(em.D) * std::sqrt(qq) + 1e-300)) {
          double c[3];
          slide_r_cs(q, mu, em.D, cs, sn, c);
          consider(c, ContactState3D::Slide);
        }
      }
      g0 = g1;
    }
  }
  // 3b. The grid misses two roots in one cell and tangencies: the roots of G from its
  // companion matrix.
  if (!accept(best_res, best)) {
    double phis[4];
    const int nr = slide_roots_exact(W, q, mu, phis);
    for (int k = 0; k < nr; ++k) {
      const SlideEval em = slide_eval(W, q, mu, phis[k]);
      if (em.D > 0) {
        double c[3];
        slide_r(W, q, mu, phis[k], c);
        consider(c, ContactState3D::Slide);
      }
    }
  }
  if (accept(best_res, best)) {
    r[0] = best[0]; r[1] = best[1]; r[2] = best[2];
    return best_state;
  }
  // 4. Fallback: projected fixed point on the de Saxce map, from the best candidate.
  {
    double lmax = 0;
    for (int a = 0; a < 3; ++a)
      lmax = std::max(lmax, std::abs(W[3 * a]) + std::abs(W[3 * a + 1]) + std::abs(W[3 * a + 2]));
    const double rho = lmax > 0 ? 1.0 / ((1 + mu) * lmax) : 1.0;
    double x[3] = {best[0], best[1], best[2]};
    if (!std::isfinite(best_res)) x[0] = x[1] = x[2] = 0;
    for (int it = 0; it < 5000; ++it) {
      double u[3];
      matvec3(W, x, q, u);
      const double nut = std::sqrt(u[1] * u[1] + u[2] * u[2]);
      x[0] -= rho * (u[0] + mu * nut); x[1] -= rho * u[1]; x[2] -= rho * u[2];
      project_cone_3d(mu, x);
      if ((it & 15) == 15) {
        const double res = residual2(W, q, mu, x);
        consider(x, ContactState3D::Iterated);
        if (accept(res, x)) break;
      }
    }
    consider(x, ContactState3D::Iterated);
  }
  r[0] = best[0]; r[1] = best[1]; r[2] = best[2];
  return best_state;
}

} // namespace nscd
