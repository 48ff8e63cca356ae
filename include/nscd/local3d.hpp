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
//      its roots are bracketed on a fine grid and refined by bisection to round-off;
//   4. fallback (never needed on the test problems, kept for robustness): the projected
//      fixed point r <- P_K(r - rho_s (W r + q + mu ||u_T|| e_N)) with rho_s = 1 / (a
//      Gershgorin bound of lambda_max(W)), iterated until the residual stops decreasing
//      to 1e-14 relative to max(||q||, ||r||) (at most 5000 iterations).
// Of all candidates the one with the smallest natural-map residual is returned.
#pragma once
#include <algorithm>
#include <cmath>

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
inline SlideEval slide_eval(const double W[9], const double q[3], double mu, double phi)
{
  const double c = std::cos(phi), s = std::sin(phi);
  SlideEval e;
  e.D = W[0] + mu * (W[1] * c + W[2] * s);
  // D u_T = -q_n (W_Tn + mu W_TT e) + D q_T
  const double v1 = -q[0] * (W[3] + mu * (W[4] * c + W[5] * s)) + e.D * q[1];
  const double v2 = -q[0] * (W[6] + mu * (W[7] * c + W[8] * s)) + e.D * q[2];
  e.G = c * v2 - s * v1;
  e.H = c * v1 + s * v2;
  return e;
}
inline void slide_r(const double W[9], const double q[3], double mu, double phi, double r[3])
{
  const double c = std::cos(phi), s = std::sin(phi);
  const double D = W[0] + mu * (W[1] * c + W[2] * s);
  const double rho = -q[0] / D;
  r[0] = rho; r[1] = rho * mu * c; r[2] = rho * mu * s;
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
  // 3. Slide: bracket the roots of G(phi) on a grid, bisect, keep admissible ones.
  {
    constexpr int ngrid = 96;
    const double two_pi = 6.283185307179586;
    const double h = two_pi / ngrid;
    SlideEval e0 = slide_eval(W, q, mu, 0.0);
    double phi0 = 0.0;
    for (int k = 1; k <= ngrid; ++k) {
      const double phi1 = k * h;
      const SlideEval e1 = slide_eval(W, q, mu, phi1);
      if ((e0.G <= 0 && e1.G >= 0) || (e0.G >= 0 && e1.G <= 0)) {
        double a = phi0, b = phi1, ga = e0.G;
        for (int it = 0; it < 100 && b - a > 1e-15; ++it) {
          const double m = 0.5 * (a + b);
          const double gm = slide_eval(W, q, mu, m).G;
          if ((gm <= 0) == (ga <= 0)) { a = m; ga = gm; } else b = m;
        }
        const double phi = 0.5 * (a + b);
        const SlideEval em = slide_eval(W, q, mu, phi);
        if (em.D > 0 && em.H <= 1e-12 * (std::abs(em.D) * std::sqrt(qq) + 1e-300)) {
          double c[3];
          slide_r(W, q, mu, phi, c);
          consider(c, ContactState3D::Slide);
        }
      }
      e0 = e1; phi0 = phi1;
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
