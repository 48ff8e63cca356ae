// The single-contact problem of thesis 4.2.3 / Fig. 4.3 in the local form of
// DESIGN.md section 1: given the 2x2 Delassus block W and the local free velocity q
// (everything but this contact's own impulse, with the gap term g/dt folded into q_n),
// find R = (Rn, Rt) with u = W R + q such that
//   Signorini: Rn >= 0, u_n >= 0, Rn u_n = 0
//   Coulomb:   |Rt| <= mu Rn; Rt = -mu Rn sign(u_t) when u_t != 0.
// In 2D the Coulomb cone is polyhedral and the answer is exact: open, stick, slide+
// (u_t > 0, Rt = -mu Rn) or slide- (u_t < 0, Rt = +mu Rn), each one 2x2 linear solve,
// tried in the order of Fig. 4.3.
//
// Also here: the projection on the cone K_mu and the natural-map residual
// F = R - P_K(R - u_hat), u_hat = u + mu |u_t| e_n (Acary-Bremond-Huber; FCLIB).
#pragma once
#include <algorithm>
#include <cmath>

// The sweep's kernels must be inlined into it (a call per contact update costs ~15%; GCC's
// unit-growth limits stop inlining once the sweep has many instantiations).
#if defined(__GNUC__)
#define NSCD_HOT_INLINE inline __attribute__((always_inline))
#else
#define NSCD_HOT_INLINE inline
#endif

namespace nscd {

enum class ContactState : int { Open = 0, Stick = 1, SlidePlus = 2, SlideMinus = 3 };

inline const char *to_string(ContactState s)
{
  switch (s) {
  case ContactState::Open: return "open";
  case ContactState::Stick: return "stick";
  case ContactState::SlidePlus: return "slide+";
  case ContactState::SlideMinus: return "slide-";
  }
  return "?";
}

// General symmetric W = [[Wnn, Wnt], [Wnt, Wtt]] (assembled problems, FCLIB).
// Returns the state; r receives the impulse.
inline ContactState solve_local_2d(double Wnn, double Wnt, double Wtt, double qn, double qt,
                                   double mu, double &rn, double &rt)
{
  // 1. Open: no impulse keeps the gap open.
  if (qn >= 0) {
    rn = 0; rt = 0;
    return ContactState::Open;
  }
  // 2. Stick: u = 0.
  const double det = Wnn * Wtt - Wnt * Wnt;
  if (det > 0) {
    const double sn = (-Wtt * qn + Wnt * qt) / det;
    const double st = (Wnt * qn - Wnn * qt) / det;
    if (sn >= 0 && std::abs(st) <= mu * sn) {
      rn = sn; rt = st;
      return ContactState::Stick;
    }
  }
  // 3. Slide: Rt = -s mu Rn, u_n = 0  =>  Rn (Wnn - s mu Wnt) = -qn; check s u_t > 0.
  for (int s : {+1, -1}) {
    const double a = Wnn - s * mu * Wnt;
    if (a <= 0) continue;
    const double n = -qn / a;
    if (n < 0) continue;
    const double t = -s * mu * n;
    const double ut = Wnt * n + Wtt * t + qt;
    if (s * ut >= 0) {
      rn = n; rt = t;
      return s > 0 ? ContactState::SlidePlus : ContactState::SlideMinus;
    }
  }
  // Unreachable for W symmetric positive definite; keep a safe, admissible answer.
  rn = std::max(0.0, -qn / Wnn); rt = 0;
  return ContactState::Stick;
}

// Diagonal W (disks on disks and on axis-aligned walls: Wnt = 0), written in terms of
// the current impulse R and the current contact velocity u (which includes R):
// the stick candidate is R - W^-1 (u + bias e_n); then clip. This is the hot kernel.
NSCD_HOT_INLINE ContactState solve_local_2d_diag(double iWnn, double iWtt, double un, double ut,
                                        double mu, double &rn, double &rt)
{
  const double sn = std::fma(-iWnn, un, rn);
  if (sn <= 0) {
    rn = 0; rt = 0;
    return ContactState::Open;
  }
  const double st = std::fma(-iWtt, ut, rt);
  const double lim = mu * sn;
  rn = sn;
  if (std::abs(st) <= lim) {
    rt = st;
    return ContactState::Stick;
  }
  // u_t > 0 at the stick candidate's sign: st < 0 means the contact slides with u_t > 0.
  rt = st > 0 ? lim : -lim;
  return st > 0 ? ContactState::SlideMinus : ContactState::SlidePlus;
}

// The same update without the state, written without data-dependent branches (the
// sweep's kernel: in a dense packing the open / stick / slide pattern of consecutive rows
// is close to random, and a mispredicted branch costs as much as the arithmetic of the
// whole update). Equal values to solve_local_2d_diag for every input (test_engine checks
// it), except that an open contact may get a signed zero and a NaN impulse stays NaN.
NSCD_HOT_INLINE void solve_local_2d_diag_clip(double iWnn, double iWtt, double un, double ut,
                                     double mu, double &rn, double &rt)
{
  double sn = std::fma(-iWnn, un, rn);
  sn = sn <= 0 ? 0.0 : sn;
  const double st = std::fma(-iWtt, ut, rt);
  const double lim = mu * sn;
  rn = sn;
  rt = std::min(std::max(st, -lim), lim);
}

// Projection on K_mu = {(n, t): |t| <= mu n} (2D: t scalar).
NSCD_HOT_INLINE void project_cone_2d(double mu, double &n, double &t)
{
  const double at = std::abs(t);
  if (n >= 0 && at <= mu * n) return;
  if (mu * at <= -n) { n = 0; t = 0; return; }
  const double np = (mu * at + n) / (mu * mu + 1);
  t = (t > 0 ? 1 : -1) * mu * np;
  n = np;
}

// Squared natural-map residual of one 2D contact: |R - P_K(R - u_hat)|^2.
inline double natural_residual2_2d(double mu, double rn, double rt, double un, double ut)
{
  double n = rn - (un + mu * std::abs(ut)), t = rt - ut;
  project_cone_2d(mu, n, t);
  const double fn = rn - n, ft = rt - t;
  return fn * fn + ft * ft;
}

} // namespace nscd
