// The nlgs family on the particle (matrix-free) realisation: the types nlgs, jacobi, mixed
// and colored are schedules of one sweep over the contact rows (solver.hpp).
//
// nlgs   the thesis's hybrid (4.2.4, 9.4.1): projected nonlinear Gauss-Seidel over this
//        rank's contacts in random (seeded, reshuffled every sweep), fixed (storage =
//        spatial cell order) or blocked (spatial blocks in random order) order, with an
//        optional relaxation omega; across ranks block-Jacobi through the Exchanger.
// jacobi every contact updated from the previous sweep's values (relaxation omega).
// mixed  a random fraction p of the contacts updated from the previous sweep's values,
//        the rest sequentially (the experiment of thesis 9.3.2, Fig. 9.2).
// colored the ranks coloured so that coupled ranks never sweep together (a Gauss-Seidel
//        order of the domains).
// Each update is the exact single-contact solve of local2d.hpp. The solve stops by the
// package's convergence test (natural-map error every -cd_check_interval sweeps) or by
// the thesis's criteria I and II (-cd_convergence local|global, after every sweep).
// ParticleMap exposes one sweep as a fixed-point map to the wrapping type anderson.
#include "nscd/base/options.hpp"
#include "nscd/ncp/kernels.hpp"
#include "../../solver_impl.hpp"
#include "../particle_rows.hpp"
#include "nlgs.hpp"

#include <petsctime.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>

namespace nscd {

namespace {

// Per-sweep accumulators of the thesis criteria (owned contacts only).
struct SweepAcc {
  double sum_abs = 0;   // sum |R|, for R_avg
  double n = 0;         // contacts counted
  double fail1 = 0;     // |dR|^2 >= alpha |R + R_old|^2
  double fail2 = 0;     // ... and |dR|^2 >= alpha R_avg_prev^2
  double alpha = 0, alpha_abs = 0;
  inline void add(double rn0, double rt0, double rn, double rt)
  {
    const double dn = rn - rn0, dt = rt - rt0;
    const double d2 = dn * dn + dt * dt;
    const double sn = rn + rn0, st = rt + rt0;
    sum_abs += std::sqrt(rn * rn + rt * rt);
    n += 1;
    if (d2 > alpha * (sn * sn + st * st)) {
      fail1 += 1;
      if (d2 > alpha_abs) fail2 += 1;
    }
  }
};

// Fast seeded generator for the per-sweep shuffles (splitmix64).
struct Rng {
  std::uint64_t s;
  explicit Rng(std::uint64_t seed) : s(seed * 0x9E3779B97F4A7C15ull + 12345) {}
  inline std::uint64_t next()
  {
    std::uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  template <class T> void shuffle(std::vector<T> &v)
  {
    for (size_t k = v.size(); k > 1; --k) {
      const size_t j = (size_t)(((unsigned __int128)next() * k) >> 64);
      std::swap(v[k - 1], v[j]);
    }
  }
};

// Relaxation: R <- R_old + omega (R_new - R_old), kept in the cone.
NSCD_HOT_INLINE void relax(double omega, double mu, double rn0, double rt0, double &rn, double &rt)
{
  rn = rn0 + omega * (rn - rn0);
  rt = rt0 + omega * (rt - rt0);
  if (omega > 1) project_cone_2d(mu, rn, rt);
}

// The local solve of one particle-particle row, without applying it. Reads k and the
// two bodies; returns the new impulse (rn, rt) (and the rolling torque when on).
// Kernel K: 0 frictionless, 1 frictional with branches (fastest when the open / stick /
// slide pattern is predictable), 2 frictional without data-dependent branches (fastest
// when it is not); 1 and 2 solve each single-contact problem to the same value (see
// SweepKernel in ncp.hpp).
template <int K>
NSCD_HOT_INLINE void local_diag(double iWnn, double iWtt, double un, double ut, double mu, double &rn, double &rt)
{
  if (K == 2) solve_local_2d_diag_clip(iWnn, iWtt, un, ut, mu, rn, rt);
  else solve_local_2d_diag(iWnn, iWtt, un, ut, mu, rn, rt);
}

template <int K>
NSCD_HOT_INLINE void pp_local(const ContactRow &k, const BodyRow &a, const BodyRow &b, double mu,
                     double omega, double &rn, double &rt)
{
  rn = k.rn; rt = k.rt;
  if (K != 0) {
    double un, ut;
    pp_velocity(k, a, b, un, ut);
    local_diag<K>(k.iWnn, k.iWtt, un, ut, mu, rn, rt);
  } else {
    double un;
    pp_velocity_n(k, a, b, un);
    rn = std::max(0.0, std::fma(-k.iWnn, un, rn));
  }
  if (omega != 1.0) relax(omega, mu, k.rn, k.rt, rn, rt);
}

template <bool Friction>
NSCD_HOT_INLINE void pp_apply_t(const ContactRow &k, BodyRow &a, BodyRow &b, double dn, double dt)
{
  if (Friction) pp_apply(k, a, b, dn, dt);
  else {
    const double px = dn * k.nx, py = dn * k.ny;
    b.vx = std::fma(b.inv_m, px, b.vx); b.vy = std::fma(b.inv_m, py, b.vy);
    a.vx = std::fma(-a.inv_m, px, a.vx); a.vy = std::fma(-a.inv_m, py, a.vy);
  }
}

// Rolling friction of one row (4.2.5): torque impulse |Tr| <= mu_r Rn against the
// relative angular velocity w_j - w_i; solved after (Rn, Rt) within the same update.
NSCD_HOT_INLINE void roll_update(ContactList &L, PetscInt c, BodyRow &a, BodyRow &b, double mu_r)
{
  const double wr = b.w - a.w;
  const double lim = mu_r * L.row[c].rn;
  const double t0 = L.tr[c];
  const double t = std::clamp(t0 - L.iWrr[c] * wr, -lim, lim);
  roll_apply(a, b, t - t0);
  L.tr[c] = t;
}

// Gauss-Seidel update of particle-particle row c (the hot loop of the benchmark).
template <int K, bool Rolling, bool Track>
NSCD_HOT_INLINE void pp_gs(ContactList &L, PetscInt c, BodyRow *body, double mu, double mu_r, double omega,
                  SweepAcc &acc)
{
  ContactRow &k = L.row[c];
  BodyRow &a = body[k.i], &b = body[k.j];
  double rn, rt;
  pp_local<K>(k, a, b, mu, omega, rn, rt);
  pp_apply_t<K != 0>(k, a, b, rn - k.rn, rt - k.rt);
  if (Track) acc.add(k.rn, k.rt, rn, rt);
  k.rn = rn; k.rt = rt;
  if (Rolling) roll_update(L, c, a, b, mu_r);
}

template <int K>
NSCD_HOT_INLINE void pw_local(const ContactRow &k, const BodyRow &a, const WallRow &wl, double mu,
                     double omega, double &rn, double &rt)
{
  double un, ut;
  pw_velocity(k, a, wl, un, ut);
  rn = k.rn; rt = k.rt;
  if (K != 0) local_diag<K>(k.iWnn, k.iWtt, un, ut, mu, rn, rt);
  else rn = std::max(0.0, std::fma(-k.iWnn, un, rn));
  if (omega != 1.0) relax(omega, mu, k.rn, k.rt, rn, rt);
}

template <int K, bool Track>
NSCD_HOT_INLINE void pw_gs(NcpProblem &P, PetscInt c, double omega, SweepAcc &acc)
{
  ContactList &L = P.c->pw;
  ContactRow &k = L.row[c];
  BodyRow &a = P.body[k.i];
  WallRow &wl = P.wall[k.j];
  double rn, rt;
  pw_local<K>(k, a, wl, K != 0 ? L.mu[c] : 0.0, omega, rn, rt);
  pw_apply_acc(P, k, a, rn - k.rn, rt - k.rt);
  if (Track) acc.add(k.rn, k.rt, rn, rt);
  k.rn = rn; k.rt = rt;
}

// Solver state kept across sweeps of one solve.
struct SweepState {
  std::vector<PetscInt> order_pp, order_pw, blocks;
  std::vector<char> parallel;  // mixed: 1 = updated from old values
  std::vector<double> pending; // mixed/jacobi: new impulses of parallel rows (rn, rt)
  Rng rng{1};
};


template <int K, bool Rolling, bool Track>
void sweep_impl(NcpProblem &P, const SolverOptions &o, Variant var, SweepState &S, SweepAcc &acc)
{
  ContactList &pp = P.c->pp, &pw = P.c->pw;
  BodyRow *body = P.body.data();
  const double mu = P.mu_p, mu_r = P.mu_r, om = o.omega;
  const PetscInt npp = pp.n_owned, npw = pw.n_owned;

  if (var == Variant::NLGS) {
    switch (o.order) {
    case SweepOrder::Fixed:
      for (PetscInt c = 0; c < npp; ++c) pp_gs<K, Rolling, Track>(pp, c, body, mu, mu_r, om, acc);
      break;
    case SweepOrder::Random:
      S.rng.shuffle(S.order_pp);
      for (PetscInt c : S.order_pp) pp_gs<K, Rolling, Track>(pp, c, body, mu, mu_r, om, acc);
      break;
    case SweepOrder::Blocked: {
      S.rng.shuffle(S.blocks);
      const PetscInt B = o.block_size;
      for (PetscInt blk : S.blocks) {
        const PetscInt e = std::min(npp, (blk + 1) * B);
        for (PetscInt c = blk * B; c < e; ++c) pp_gs<K, Rolling, Track>(pp, c, body, mu, mu_r, om, acc);
      }
      break;
    }
    }
    if (npw) {
      if (o.order == SweepOrder::Random) S.rng.shuffle(S.order_pw);
      for (PetscInt c : S.order_pw) pw_gs<K, Track>(P, c, om, acc);
    }
    return;
  }
  // Jacobi / mixed: the parallel rows' new values are applied after the sequential ones,
  // which therefore see old values for them. When they are solved: -cd_mixed_phase.
  const PetscInt ntot = npp + npw;
  S.pending.resize(2 * (size_t)ntot);
  auto solve_parallel_pp = [&](PetscInt c) {
    const ContactRow &k = pp.row[c];
    pp_local<K>(k, body[k.i], body[k.j], mu, om, S.pending[2 * c], S.pending[2 * c + 1]);
  };
  auto solve_parallel_pw = [&](PetscInt c) {
    const ContactRow &k = pw.row[c];
    pw_local<K>(k, body[k.i], P.wall[k.j], K != 0 ? pw.mu[c] : 0.0, om,
                       S.pending[2 * (npp + c)], S.pending[2 * (npp + c) + 1]);
  };
  auto solve_all_parallel = [&]() {
    for (PetscInt c = 0; c < npp; ++c)
      if (S.parallel[c]) solve_parallel_pp(c);
    for (PetscInt c = 0; c < npw; ++c)
      if (S.parallel[npp + c]) solve_parallel_pw(c);
  };
  const MixedPhase phase = var == Variant::Mixed ? o.mixed_phase : MixedPhase::Start;
  if (phase == MixedPhase::Start) solve_all_parallel();
  if (var == Variant::Mixed) {
    S.rng.shuffle(S.order_pp);
    const bool in = phase == MixedPhase::Inline;
    for (PetscInt c : S.order_pp) {
      if (!S.parallel[c]) pp_gs<K, Rolling, Track>(pp, c, body, mu, mu_r, om, acc);
      else if (in) solve_parallel_pp(c);
    }
    for (PetscInt c : S.order_pw) {
      if (!S.parallel[npp + c]) pw_gs<K, Track>(P, c, om, acc);
      else if (in) solve_parallel_pw(c);
    }
  }
  if (phase == MixedPhase::End) solve_all_parallel();
  for (PetscInt c = 0; c < npp; ++c) {
    if (!S.parallel[c]) continue;
    ContactRow &k = pp.row[c];
    const double rn = S.pending[2 * c], rt = S.pending[2 * c + 1];
    pp_apply_t<K != 0>(k, body[k.i], body[k.j], rn - k.rn, rt - k.rt);
    if (Track) acc.add(k.rn, k.rt, rn, rt);
    k.rn = rn; k.rt = rt;
    if (Rolling) roll_update(pp, c, body[k.i], body[k.j], mu_r);
  }
  for (PetscInt c = 0; c < npw; ++c) {
    if (!S.parallel[npp + c]) continue;
    ContactRow &k = pw.row[c];
    const double rn = S.pending[2 * (npp + c)], rt = S.pending[2 * (npp + c) + 1];
    pw_apply_acc(P, k, body[k.i], rn - k.rn, rt - k.rt);
    if (Track) acc.add(k.rn, k.rt, rn, rt);
    k.rn = rn; k.rt = rt;
  }
}

// Settled rows (-cd_settled; docs/architecture.md "Settled rows"): a residual-driven
// ("lazy") Gauss-Seidel inside nlgs's plain loop. An update solves its row's local problem
// exactly (omega 1), so the row's residual afterwards is zero and can only grow when its
// bodies' velocities change. Every body carries the sum D of |dvx| + |dvy| + r |dw| of all
// changes applied to it in this solve (by its rows, by the ghost update, by the boundary
// relaxation), and every row the sum D_i + D_j at its last update. The difference bounds
// how far the row's normal and tangential contact velocities have moved since, hence (P_K
// being nonexpansive) its natural-map residual. A row is skipped while that bound stays
// below its slack: thr = settled_rtol tol ||q|| / sqrt(rows) (changes nothing measurable:
// the skipped rows together hold at most ~settled_rtol^2 of the test's budget), or for an
// open row (Rn = 0 after the update) max(thr, u_n), since it stays open and its answer
// stays exactly (0, 0) while u_n > 0. A row must also have had settled_sweeps updates in a
// row without a measurable change of its own, and comes back after settled_period sweeps
// at the latest. Rows on a wall free along its axis are never skipped (the wall couples
// them all). The stopping test is the plain loop's, over every row.
struct SettledState {
  struct Row {
    double limit;         // skip while D_i + D_j < limit (D_i + D_j after the last update + slack)
    std::int32_t until;   // skip only in sweeps before this one (0: not settled)
    std::int32_t quiet;   // updates in a row without a measurable change of its own
  };
  std::vector<Row> row;             // per owned row (pp, then pw)
  std::vector<std::int32_t> ij;     // per owned row: its bodies (a wall row: i twice)
  std::vector<double> D;            // per local body (native and ghost): sum of its velocity changes
  std::vector<PetscInt> list_pp, list_pw;  // this sweep's rows, in the sweep's order
  std::vector<PetscInt> xb;         // bodies the post-sweep (ghost update, relaxation) may change
  std::vector<double> xv;           // their (vx, vy, r w) before it
  double thr = 0, thr2 = 0;
  int K = 1, period = 32, it = 0, woken = -(1 << 30);
  double made = 0;                  // row updates made in this solve (this rank)
  PetscInt npp = 0;
  // Whether row m is updated in this sweep (gate: max(it, woken + period)); branch-free.
  NSCD_HOT_INLINE bool visit(PetscInt m, int gate) const
  {
    const Row &r = row[m];
    return !((r.until > gate) & (D[ij[2 * m]] + D[ij[2 * m + 1]] < r.limit));
  }
  NSCD_HOT_INLINE void note(PetscInt m, PetscInt bi, PetscInt bj, bool changed, double sl)
  {
    Row &r = row[m];
    r.limit = D[bi] + D[bj] + sl;
    r.quiet = changed ? 0 : r.quiet + 1;
    r.until = r.quiet >= K ? it + period : 0;
  }
  // Every row updated in the next sweep (after the coarse correction, or a check that did
  // not lower the error).
  void wake_all() { woken = it; }
};

// D's increment of a body from an impulse change (dn, dt) along (n, t): a bound of
// |dvx| + |dvy| + r |dw|, since |px| + |py| <= sqrt(2) (|dn| + |dt|) for a unit n.
NSCD_HOT_INLINE double dv_measure(const BodyRow &b, double e, double adt)
{
  return std::fma(b.inv_m, e, b.r * b.inv_Ir * adt);
}

// pp_gs's update (pp_local's operations, so the same values) and the settled bookkeeping.
template <int K>
NSCD_HOT_INLINE void pp_settled(ContactList &L, PetscInt c, BodyRow *body, double mu, double omega, SettledState &T)
{
  ContactRow &k = L.row[c];
  BodyRow &a = body[k.i], &b = body[k.j];
  double rn = k.rn, rt = k.rt, un, ut = 0;
  if (K != 0) {
    pp_velocity(k, a, b, un, ut);
    local_diag<K>(k.iWnn, k.iWtt, un, ut, mu, rn, rt);
  } else {
    pp_velocity_n(k, a, b, un);
    rn = std::max(0.0, std::fma(-k.iWnn, un, rn));
  }
  if (omega != 1.0) relax(omega, mu, k.rn, k.rt, rn, rt);
  const double dn = rn - k.rn, dt = rt - k.rt;
  pp_apply_t<K != 0>(k, a, b, dn, dt);
  k.rn = rn; k.rt = rt;
  const double adn = std::abs(dn), adt = std::abs(dt), e = M_SQRT2 * (adn + adt);
  T.D[k.i] += dv_measure(a, e, adt);
  T.D[k.j] += dv_measure(b, e, adt);
  // open: the answer stays (0, 0) while u_n > 0; u_n after the update (W diagonal for disks)
  const double un1 = std::fma(a.inv_m + b.inv_m, dn, un);
  const double sl = rn == 0 ? std::max(T.thr, un1) : T.thr;
  T.note(c, k.i, k.j, adn > T.thr * k.iWnn || adt > T.thr * k.iWtt, sl);
}

template <int K>
NSCD_HOT_INLINE void pw_settled(NcpProblem &P, PetscInt c, double omega, SettledState &T)
{
  ContactList &L = P.c->pw;
  ContactRow &k = L.row[c];
  BodyRow &a = P.body[k.i];
  const WallRow &wl = P.wall[k.j];
  double rn, rt;
  pw_local<K>(k, a, wl, K != 0 ? L.mu[c] : 0.0, omega, rn, rt);
  const double dn = rn - k.rn, dt = rt - k.rt;
  pw_apply_acc(P, k, a, dn, dt);
  k.rn = rn; k.rt = rt;
  const double adn = std::abs(dn), adt = std::abs(dt);
  T.D[k.i] += dv_measure(a, M_SQRT2 * (adn + adt), adt);
  double un, ut;
  pw_velocity(k, a, wl, un, ut);
  const double sl = rn == 0 ? std::max(T.thr, un) : T.thr;
  const bool changed = wl.inv_m > 0 || adn > T.thr * k.iWnn || adt > T.thr * k.iWtt;
  // (the gate counts D_i twice for a wall row: the slack too; a mobile wall's rows never settle)
  T.note(T.npp + c, k.i, k.i, changed, 2 * sl);
}

// One nlgs sweep (sweep_impl's orders, the same shuffles) over the rows not settled: the
// rows to update are listed first (branch-free), then updated in that order.
template <int K>
void sweep_settled_impl(NcpProblem &P, const SolverOptions &o, SweepState &S, SettledState &T)
{
  ContactList &pp = P.c->pp;
  BodyRow *body = P.body.data();
  const double mu = P.mu_p, om = o.omega;
  const PetscInt npp = pp.n_owned, npw = P.c->pw.n_owned;
  const int gate = std::max(T.it, T.woken + T.period);
  PetscInt *list = T.list_pp.data(), n = 0;
  auto consider = [&](PetscInt c) {
    list[n] = c;
    n += T.visit(c, gate);
  };
  switch (o.order) {
  case SweepOrder::Fixed:
    for (PetscInt c = 0; c < npp; ++c) consider(c);
    break;
  case SweepOrder::Random:
    S.rng.shuffle(S.order_pp);
    for (PetscInt c : S.order_pp) consider(c);
    break;
  case SweepOrder::Blocked: {
    S.rng.shuffle(S.blocks);
    const PetscInt B = o.block_size;
    for (PetscInt blk : S.blocks) {
      const PetscInt e = std::min(npp, (blk + 1) * B);
      for (PetscInt c = blk * B; c < e; ++c) consider(c);
    }
    break;
  }
  }
  for (PetscInt q = 0; q < n; ++q) pp_settled<K>(pp, list[q], body, mu, om, T);
  T.made += (double)n;
  if (npw) {
    if (o.order == SweepOrder::Random) S.rng.shuffle(S.order_pw);
    PetscInt nw = 0;
    PetscInt *lw = T.list_pw.data();
    for (PetscInt c : S.order_pw) {
      lw[nw] = c;
      nw += T.visit(npp + c, gate);
    }
    for (PetscInt q = 0; q < nw; ++q) pw_settled<K>(P, lw[q], om, T);
    T.made += (double)nw;
  }
}

typedef void (*SettledSweepFn)(NcpProblem &, const SolverOptions &, SweepState &, SettledState &);

SettledSweepFn pick_settled_sweep(bool friction, bool clip)
{
  if (!friction) return sweep_settled_impl<0>;
  return clip ? sweep_settled_impl<2> : sweep_settled_impl<1>;
}

typedef void (*SweepFn)(NcpProblem &, const SolverOptions &, Variant, SweepState &, SweepAcc &);

template <int K>
SweepFn pick_sweep_k(bool rolling, bool track)
{
  if (rolling) return track ? sweep_impl<K, true, true> : sweep_impl<K, true, false>;
  return track ? sweep_impl<K, false, true> : sweep_impl<K, false, false>;
}

// clip: the frictional kernel without data-dependent branches (ignored without friction).
SweepFn pick_sweep(bool friction, bool rolling, bool track, bool clip)
{
  if (!friction) return pick_sweep_k<0>(rolling, track);
  return clip ? pick_sweep_k<2>(rolling, track) : pick_sweep_k<1>(rolling, track);
}

// Sums the walls' velocity changes of this sweep over all ranks (walls are shared).
PetscErrorCode sync_walls(NcpProblem &P)
{
  PetscFunctionBeginUser;
  if (P.wall.empty()) PetscFunctionReturn(0);
  std::vector<double> g(P.wall.size());
  PetscCall(NcpSumOrdered(P.comm, P.wall_dv.data(), g.data(), (int)g.size()));
  for (size_t k = 0; k < g.size(); ++k) P.wall[k].vn += g[k] - P.wall_dv[k];
  std::fill(P.wall_dv.begin(), P.wall_dv.end(), 0.0);
  PetscFunctionReturn(0);
}

// The errors of st from the global sums ||F||^2, ||R||^2, ||u||^2, Signorini^2 and ||q||^2.
void set_errors(double F2, double R2, double u2, double S2, double q2, SolveStats *st)
{
  const double qn = std::sqrt(q2);
  const double F = std::sqrt(F2);
  st->error = qn > 0 ? F / qn : F;
  st->error_signorini = qn > 0 ? std::sqrt(S2) / qn : std::sqrt(S2);
  const double den = std::max({qn, std::sqrt(R2), std::sqrt(u2)});
  st->error_siconos = den > 0 ? F / den : F;
}

PetscErrorCode final_error(NcpProblem &P, SolveStats *st)
{
  PetscFunctionBeginUser;
  double F2, R2, u2, S2;
  PetscCall(P.residual(&F2, &R2, &u2, &S2));
  set_errors(F2, R2, u2, S2, P.q_norm2, st);
  PetscFunctionReturn(0);
}

// Colored (multicolour block Gauss-Seidel across ranks): the ranks are coloured so that
// no two ranks with coupled contacts share a colour (greedy, in rank order, on the
// symmetrised neighbour graph gathered on every rank); a sweep runs one phase per colour,
// in which only the ranks of that colour sweep their contacts, each phase followed by
// the ghost update. No contact is then updated from a neighbour's stale values: the
// iteration is a Gauss-Seidel sweep in a block order, so its sweep count does not grow
// with the rank count (walls shared by several ranks are the exception: their
// velocity is summed per phase). Without neighbour information every rank is its own
// colour (sequential across ranks).
// The greedy colouring of the ranks, in rank order, on the symmetrised graph of their
// neighbour lists nb[r]: col[r], and the number of colours.
int greedy_colors(const std::vector<std::vector<int>> &nb, std::vector<int> *col)
{
  const int size = (int)nb.size();
  std::vector<std::vector<int>> adj(size);
  for (int r = 0; r < size; ++r)
    for (int q : nb[r])
      if (q != r) { adj[r].push_back(q); adj[q].push_back(r); }
  col->assign(size, -1);
  int nc = 1;
  for (int r = 0; r < size; ++r) {
    std::vector<char> used(size + 1, 0);
    for (int q : adj[r]) if ((*col)[q] >= 0) used[(*col)[q]] = 1;
    int c = 0;
    while (used[c]) ++c;
    (*col)[r] = c;
    nc = std::max(nc, c + 1);
  }
  return nc;
}

PetscErrorCode rank_colors(NcpProblem &P, int *color, int *ncolors)
{
  PetscMPIInt size, rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  PetscCallMPI(MPI_Comm_rank(P.comm, &rank));
  *color = 0;
  *ncolors = 1;
  if (size == 1) PetscFunctionReturn(0);
  std::vector<int> nb;
  if (P.exchanger) P.exchanger->neighbor_ranks(&nb);
  int known = P.exchanger ? 1 : 0, allknown = 0;
  PetscCallMPI(MPI_Allreduce(&known, &allknown, 1, MPI_INT, MPI_MIN, P.comm));
  if (!allknown) {
    *color = rank;
    *ncolors = size;
    PetscFunctionReturn(0);
  }
  int n = (int)nb.size();
  std::vector<int> cnt(size), off(size + 1, 0);
  PetscCallMPI(MPI_Allgather(&n, 1, MPI_INT, cnt.data(), 1, MPI_INT, P.comm));
  for (int r = 0; r < size; ++r) off[r + 1] = off[r] + cnt[r];
  std::vector<int> all(off[size]);
  PetscCallMPI(MPI_Allgatherv(nb.data(), n, MPI_INT, all.data(), cnt.data(), off.data(), MPI_INT, P.comm));
  std::vector<std::vector<int>> per(size);
  for (int r = 0; r < size; ++r) per[r].assign(all.begin() + off[r], all.begin() + off[r + 1]);
  std::vector<int> col;
  *ncolors = greedy_colors(per, &col);
  *color = col[rank];
  PetscFunctionReturn(0);
}

// SweepKernel auto: the clip kernel from this many owned rows (all ranks) on. Below, the
// sweep order of a problem this small repeats or nearly repeats from sweep to sweep and
// the branch predictor learns the open / stick / slide pattern (the 511-disk shear cell,
// ~1000 rows: branch 8.3, clip 10.7 ns per update); from ~10^4 rows on, clip is faster
// (10-20% per step at 10^4-10^6 disks, docs/performance.md).
constexpr double kAutoClipRows = 4096;

Variant variant_of(NcpSolver S) { return static_cast<NlgsData *>(S->data)->var; }

// One solve's sweep machinery: state, kernel, colours; one sweep with its exchange.
struct Sweeper {
  NcpProblem &P;
  SolverOptions o;  // omega 0 (the type's default) is 1 on this path
  Variant var;
  PetscMPIInt size = 1;
  SweepState S;
  SweepAcc acc;
  SweepFn fn = nullptr;
  bool track = false, clip = false;
  int my_color = 0, ncolors = 1;
  Rng pick;
  Sweeper(NcpProblem &p, const SolverOptions &opt, Variant v) : P(p), o(opt), var(v), pick(opt.seed + 7919)
  {
    if (o.omega <= 0) o.omega = 1.0;
  }

  PetscErrorCode setup(double n_owned_glob)
  {
    PetscFunctionBeginUser;
    PetscCheck(o.boundary_omega > 0 || var == Variant::Colored, P.comm, PETSC_ERR_ARG_OUTOFRANGE,
               "-cd_boundary_omega 0 (automatic) exists on assembled problems only: give a value in (0, 1]");
    PetscCallMPI(MPI_Comm_size(P.comm, &size));
    S.rng = Rng(o.seed);
    const PetscInt npp = P.c->pp.n_owned, npw = P.c->pw.n_owned;
    S.order_pp.resize(npp);
    std::iota(S.order_pp.begin(), S.order_pp.end(), 0);
    S.order_pw.resize(npw);
    std::iota(S.order_pw.begin(), S.order_pw.end(), 0);
    if (o.order == SweepOrder::Blocked) {
      S.blocks.resize((npp + o.block_size - 1) / o.block_size);
      std::iota(S.blocks.begin(), S.blocks.end(), 0);
    }
    if (var != Variant::NLGS) S.parallel.assign(npp + npw, var == Variant::Jacobi ? 1 : 0);
    if (var == Variant::Mixed) draw_parallel();
    track = o.convergence != Convergence::Natural;
    // SweepKernel: one kernel for every sweep of this solve (clip or branch).
    clip = P.friction && (o.kernel == SweepKernel::Clip || (o.kernel == SweepKernel::Auto && n_owned_glob >= kAutoClipRows));
    fn = pick_sweep(P.friction, P.rolling, track, clip);
    acc.alpha = o.alpha;
    if (var == Variant::Colored) PetscCall(rank_colors(P, &my_color, &ncolors));
    PetscFunctionReturn(0);
  }
  // The post-sweep of a non-colored sweep (sweep() and the islands' sweep): the walls'
  // sum, the boundary relaxation and the ghost update.
  PetscErrorCode exchange_after()
  {
    PetscFunctionBeginUser;
    if (size > 1) {
      PetscCall(sync_walls(P));
      if (P.exchanger) {
        if (o.boundary_omega != 1.0) relax_boundary_rows(P.c->pp, P.body.data(), P.exchanger->boundary_rows(), o.boundary_omega);
        PetscCall(P.exchanger->exchange(P));
      }
    }
    PetscFunctionReturn(0);
  }
  void draw_parallel()
  {
    for (auto &f : S.parallel) f = (double)(pick.next() >> 11) * 0x1.0p-53 < o.parallel_fraction;
  }
  // Sweep number `it` (1-based) and the ghost update; *t_sweep: the time of the local work.
  PetscErrorCode sweep(PetscInt it, double *t_sweep)
  {
    PetscFunctionBeginUser;
    const double t0 = MPI_Wtime();
    if (var == Variant::Colored) {
      for (int c = 0; c < ncolors; ++c) {
        const double ta = MPI_Wtime();
        if (c == my_color) fn(P, o, Variant::NLGS, S, acc);
        *t_sweep += MPI_Wtime() - ta;
        if (size > 1) {
          PetscCall(sync_walls(P));
          if (P.exchanger) PetscCall(P.exchanger->exchange(P));
        }
      }
    } else {
      if (var == Variant::Mixed && o.mixed_redraw && it > 1) draw_parallel();
      fn(P, o, var, S, acc);
      *t_sweep += MPI_Wtime() - t0;
      PetscCall(exchange_after());
    }
    PetscFunctionReturn(0);
  }
};

// The thesis's criteria I/II after a sweep from the global sums g = {sum |R|, rows,
// failing rows of I, failing rows of II} (4.2.4); ravg_prev / ravg_first carry R_avg.
NcpReason criteria_check(const SolverOptions &o, const double g[4], PetscInt it, double *ravg_prev, double *ravg_first,
                         SolveStats *st, NcpMonitorInfo *info)
{
  NcpReason r = NcpReason::Iterating;
  const double ravg = g[1] > 0 ? g[0] / g[1] : 0.0;
  if (!std::isfinite(ravg)) r = NcpReason::DivergedNanOrInf;
  if (*ravg_first < 0) *ravg_first = ravg;
  else if (r == NcpReason::Iterating && ravg > o.divergence_factor * std::max(*ravg_first, 1e-300)) r = NcpReason::DivergedGrowth;
  st->crit_local = g[1] > 0 ? g[2] / g[1] : 0.0;
  const double s = ravg + *ravg_prev;
  st->crit_global = (*ravg_prev >= 0 && s > 0) ? (ravg - *ravg_prev) * (ravg - *ravg_prev) / (s * s) : 1.0;
  if (r == NcpReason::Iterating && *ravg_prev >= 0 && it >= o.min_sweeps) {
    bool conv;
    if (o.convergence == Convergence::Global) conv = st->crit_global < o.alpha;
    else conv = st->crit_local <= 0.1 && g[3] == 0;
    if (ravg == 0 && *ravg_prev == 0) conv = true;
    if (conv) r = o.convergence == Convergence::Global ? NcpReason::ConvergedCriterionII : NcpReason::ConvergedCriterionI;
  }
  *ravg_prev = ravg;
  info->crit_local = st->crit_local;
  info->crit_global = st->crit_global;
  return r;
}

// The islands' sweep (-cd_islands): the rows of the active chunks (an island's rows, in
// pieces of at most block_size), each update as in sweep_impl; per island the sums of
// |dR|^2 and |R|^2 of the sweep into d2, r2.
struct IslandChunk {
  PetscInt a, b, e;  // island, rows[b .. e)
};

// groups: ranges of chunks swept in the order given (the unit of the blocked order).
template <int K, bool Rolling>
void sweep_islands_impl(NcpProblem &P, const SolverOptions &o, const IslandSet &I, const std::vector<IslandChunk> &ch,
                        const std::vector<std::pair<PetscInt, PetscInt>> &groups, double *d2, double *r2)
{
  ContactList &pp = P.c->pp, &pw = P.c->pw;
  BodyRow *body = P.body.data();
  const double mu = P.mu_p, mu_r = P.mu_r, om = o.omega;
  const PetscInt npp = I.npp;
  const PetscInt *rows = I.rows.data();
  for (const auto &g : groups) for (PetscInt ci = g.first; ci < g.second; ++ci) {
    const IslandChunk &c = ch[ci];
    double sd = 0, sr = 0;
    for (PetscInt q = c.b; q < c.e; ++q) {
      const PetscInt m = rows[q];
      double rn, rt, rn0, rt0;
      if (m < npp) {
        ContactRow &k = pp.row[m];
        BodyRow &a = body[k.i], &b = body[k.j];
        pp_local<K>(k, a, b, mu, om, rn, rt);
        rn0 = k.rn; rt0 = k.rt;
        pp_apply_t<K != 0>(k, a, b, rn - rn0, rt - rt0);
        k.rn = rn; k.rt = rt;
        if (Rolling) roll_update(pp, m, a, b, mu_r);
      } else {
        const PetscInt cw = m - npp;
        ContactRow &k = pw.row[cw];
        BodyRow &a = body[k.i];
        pw_local<K>(k, a, P.wall[k.j], K != 0 ? pw.mu[cw] : 0.0, om, rn, rt);
        rn0 = k.rn; rt0 = k.rt;
        pw_apply_acc(P, k, a, rn - rn0, rt - rt0);
        k.rn = rn; k.rt = rt;
      }
      const double dn = rn - rn0, dt = rt - rt0;
      sd += dn * dn + dt * dt;
      sr += rn * rn + rt * rt;
    }
    d2[c.a] += sd;
    r2[c.a] += sr;
  }
}

typedef void (*IslandSweepFn)(NcpProblem &, const SolverOptions &, const IslandSet &, const std::vector<IslandChunk> &,
                              const std::vector<std::pair<PetscInt, PetscInt>> &, double *, double *);

IslandSweepFn pick_island_sweep(bool friction, bool rolling, bool clip)
{
  if (!friction) return rolling ? sweep_islands_impl<0, true> : sweep_islands_impl<0, false>;
  if (clip) return rolling ? sweep_islands_impl<2, true> : sweep_islands_impl<2, false>;
  return rolling ? sweep_islands_impl<1, true> : sweep_islands_impl<1, false>;
}

// Share of the tolerance an island must meet to be skipped: its natural-map residual
// F2_a <= kIslandShare tol^2 ||q||^2 n_a / N (and the same for Signorini's), so that
// the skipped islands together stay below kIslandShare of the global test's budget.
constexpr double kIslandShare = 0.5;
// auto: islands on when the largest island holds less than this share of the rows.
constexpr double kIslandAutoLargest = 0.5;
// -cd_islands auto builds the islands only for a solve still short of the tolerance after
// this many plain sweeps: finding the islands and checking them per island cost about 10
// sweeps of the same rows (the gas of 10^5 disks: 0.8 ms to build 23 580 rows, 0.3 ms of
// per-island checks, against 0.1 ms per plain sweep), so a solve that converges in fewer
// sweeps than this cannot gain from them (its updates drop, its time rises). The decision
// depends on the solve alone (no history), so a restart continues bit for bit.
constexpr PetscInt kIslandAutoSweeps = 20;
// After a solve whose largest island held more than kIslandAutoLargest of the rows (a dense
// scene: one big island), auto does not look for islands in the next this many solves (a
// dense scene whose rows change every step, the shear cell, paid ~2% of its step for
// finding the same one island again). A scene that turns dilute within them goes over
// islands up to this many solves later, and a restart inside such a window looks at once:
// only then do a continued and a restarted run part (dense scenes are not affected).
constexpr PetscInt kIslandAutoDenseSkip = 16;

void islands_stats(const IslandSet &I, bool on, SolveStats *st)
{
  st->islands_on = on;
  st->islands = I.count; st->islands_1 = I.c1; st->islands_2_10 = I.c2_10; st->islands_11_100 = I.c11_100;
  st->islands_gt100 = I.cgt100; st->islands_largest = I.largest; st->islands_spanning = I.spanning;
}

// The nlgs solve over islands (-cd_islands): every sweep visits the active islands only.
// A lone row between free bodies (exact1) is solved exactly by its first update and then
// skipped; any other island of this rank alone is skipped once a sweep changed its
// impulses by less than tol relative to their size and its own residual meets its share
// of the tolerance (checked then, with a back-off when it does not). At every check of
// the global test (every -cd_check_interval sweeps, and as soon as no island is active on
// any rank) the natural-map residual of every row is computed per island: the global
// error decides the stop as in the plain loop, and every island, skipped or not, is set
// active again unless it meets its share; an island that spans ranks is only skipped
// there (all ranks see its summed residual, so they agree). Islands touching a wall free
// along its axis are never skipped (the wall couples them all).
//   it0: plain sweeps already made by this solve (-cd_islands auto): the islands' sweeps
// continue its count and its budget (max_sweeps), and its row updates are added.
PetscErrorCode solve_islands(NcpSolver Sv, NcpProblem &P, Sweeper &W, const IslandSet &I, double n_glob, SolveStats *st, PetscInt it0)
{
  PetscFunctionBeginUser;
  const SolverOptions &o = W.o;
  NcpConvergenceTest test(o, 10 * o.check_interval, o.min_sweeps);
  const PetscInt na = I.size();
  std::vector<char> active(na, 1);
  std::vector<double> d2(na, 0.0), r2(na, 0.0), F2, S2;
  // The residual sums of each island's rows (c4) while fresh: taken since its last sweep.
  std::vector<double> c4(4 * (size_t)na, 0.0);
  std::vector<char> fresh(na, 0);
  std::vector<PetscInt> next_try(na, 0), backoff(na, 1), act;
  // The sweep's units: chunks (an island's rows, at most B of them), grouped into runs of
  // consecutive chunks of about B rows (order blocked: the groups in random order; random:
  // every chunk its own group, in random order; fixed: one group).
  std::vector<IslandChunk> chunks;
  std::vector<std::pair<PetscInt, PetscInt>> groups;
  const PetscInt B = o.order == SweepOrder::Fixed ? PETSC_MAX_INT : o.block_size;
  auto rebuild = [&]() {
    chunks.clear();
    act.clear();
    groups.clear();
    PetscInt g0 = 0, in_group = 0;
    for (PetscInt a = 0; a < na; ++a) {
      if (!active[a]) continue;
      act.push_back(a);
      for (PetscInt b = I.start[a]; b < I.start[a + 1]; b += B) {
        const PetscInt e = std::min(I.start[a + 1], b + B);
        chunks.push_back({a, b, e});
        in_group += e - b;
        if (o.order == SweepOrder::Random || (o.order == SweepOrder::Blocked && in_group >= B)) {
          groups.push_back({g0, (PetscInt)chunks.size()});
          g0 = (PetscInt)chunks.size();
          in_group = 0;
        }
      }
    }
    if (g0 < (PetscInt)chunks.size()) groups.push_back({g0, (PetscInt)chunks.size()});
  };
  rebuild();
  const double budget = kIslandShare * o.tol * o.tol * P.q_norm2 / std::max(n_glob, 1.0);  // per row
  const IslandSweepFn fn = pick_island_sweep(P.friction, P.rolling, W.clip);
  const double tol2 = o.tol * o.tol;
  double swept = 0;
  NcpReason reason = NcpReason::DivergedMaxSweeps;
  PetscInt it = 0;
  for (it = it0 + 1; it <= o.max_sweeps; ++it) {
    if (o.order != SweepOrder::Fixed) W.S.rng.shuffle(groups);
    for (PetscInt a : act) d2[a] = r2[a] = 0;
    const double t0 = MPI_Wtime();
    fn(P, o, I, chunks, groups, d2.data(), r2.data());
    st->time_sweeps += MPI_Wtime() - t0;
    for (const IslandChunk &c : chunks) swept += (double)(c.e - c.b);
    for (PetscInt a : act) fresh[a] = 0;
    PetscCall(W.exchange_after());
    const double t1 = MPI_Wtime();
    // This rank's islands between checks.
    bool changed = false;
    for (PetscInt a : act) {
      if (I.span[a] >= 0 || I.pinned[a]) continue;
      if (I.exact1[a]) {
        NcpIslandResidualLocal(P, I, a, &c4[4 * (size_t)a]);
        fresh[a] = 1;
        active[a] = 0;
        changed = true;
      } else if (it >= next_try[a] && d2[a] <= tol2 * r2[a]) {
        double *l = &c4[4 * (size_t)a];
        NcpIslandResidualLocal(P, I, a, l);
        fresh[a] = 1;
        if (l[0] <= budget * I.n_glob[a] && l[3] <= budget * I.n_glob[a]) {
          active[a] = 0;
          changed = true;
        } else {
          backoff[a] *= 2;
          next_try[a] = it + backoff[a];
        }
      }
    }
    if (changed) rebuild();
    int any = act.empty() ? 0 : 1, gany = any;
    if (W.size > 1) PetscCallMPI(MPI_Allreduce(&any, &gany, 1, MPI_INT, MPI_MAX, P.comm));
    NcpReason r = NcpReason::Iterating;
    if (it % o.check_interval == 0 || it == o.max_sweeps || !gany) {
      double g[4];
      PetscCall(NcpIslandsResidual(P, I, c4, fresh, &F2, &S2, g));
      set_errors(g[0], g[1], g[2], g[3], P.q_norm2, st);
      r = test.check(it, st->error, st->error_signorini, false);
      NcpMonitorInfo info;
      info.sweep = it;
      info.error = NcpConvergenceTest::value(st->error, st->error_signorini);
      if (r == NcpReason::Iterating) {
        for (PetscInt a = 0; a < na; ++a) {
          const bool ok = !I.pinned[a] && F2[a] <= budget * I.n_glob[a] && S2[a] <= budget * I.n_glob[a];
          active[a] = !ok;
          next_try[a] = 0;
          backoff[a] = 1;
        }
        rebuild();
        any = act.empty() ? 0 : 1;
        gany = any;
        if (W.size > 1) PetscCallMPI(MPI_Allreduce(&any, &gany, 1, MPI_INT, MPI_MAX, P.comm));
        if (!gany) {  // every island within its share but the sum above tol (rounding): sweep all
          std::fill(active.begin(), active.end(), 1);
          rebuild();
        }
      }
      st->time_exchange += MPI_Wtime() - t1;
      PetscCall(NcpSolverMonitor(Sv, info));
    } else st->time_exchange += MPI_Wtime() - t1;
    if (r != NcpReason::Iterating) {
      reason = r;
      break;
    }
  }
  st->sweeps = std::min(it, o.max_sweeps);
  st->sweeps_clip = W.clip ? st->sweeps : 0;
  // The final error: the last check's, computed over every row (skipped or not) at the
  // returned iterate (the loop ends after a check, or at max_sweeps, which is one).
  double gs = swept;
  if (W.size > 1) PetscCallMPI(MPI_Allreduce(&swept, &gs, 1, MPI_DOUBLE, MPI_SUM, P.comm));
  st->contact_updates += gs;
  st->row_updates_full = n_glob * (double)st->sweeps;
  if (!std::isfinite(st->error)) reason = NcpReason::DivergedNanOrInf;
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

// Settled rows: the state of one solve. The bodies the post-sweep may change (ranks > 1):
// the ghost bodies (their owners' rows), the bodies of foreign rows (their impulses applied
// by the ghost update) and of the boundary rows (the relaxation).
void settled_setup(NcpProblem &P, const SolverOptions &o, double n_glob, PetscMPIInt size, SettledState *T)
{
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  const PetscInt npp = pp.n_owned, npw = pw.n_owned, npp_all = pp.size(), nb = (PetscInt)P.body.size();
  T->npp = npp;
  T->K = (int)o.settled_sweeps;
  T->period = (int)o.settled_period;
  T->thr2 = o.settled_rtol * o.settled_rtol * o.tol * o.tol * P.q_norm2 / std::max(n_glob, 1.0);
  T->thr = std::sqrt(T->thr2);
  T->D.assign(nb, 0.0);
  T->row.assign(npp + npw, SettledState::Row{0.0, 0, 0});
  T->ij.resize(2 * (size_t)(npp + npw));
  for (PetscInt m = 0; m < npp; ++m) { T->ij[2 * m] = pp.row[m].i; T->ij[2 * m + 1] = pp.row[m].j; }
  for (PetscInt c = 0; c < npw; ++c) T->ij[2 * (npp + c)] = T->ij[2 * (npp + c) + 1] = pw.row[c].i;
  T->list_pp.resize(npp);
  T->list_pw.resize(npw);
  T->xb.clear();
  if (size > 1) {
    std::vector<char> mark(nb, 0);
    auto add = [&](PetscInt b) {
      if (!mark[b]) { mark[b] = 1; T->xb.push_back(b); }
    };
    for (PetscInt b = P.n_native; b < nb; ++b) add(b);
    for (PetscInt m = npp; m < npp_all; ++m) { add(pp.row[m].i); add(pp.row[m].j); }
    if (P.exchanger) {
      const Exchanger::BoundaryRows br = P.exchanger->boundary_rows();
      for (size_t q = 0; q < br.n; ++q) { add(pp.row[br.rows[q]].i); add(pp.row[br.rows[q]].j); }
    }
  }
  T->xv.resize(3 * T->xb.size());
}

// One sweep over the rows not settled and its post-sweep; the post-sweep's velocity
// changes of the bodies it may touch go into their D (which wakes the owned rows on them).
PetscErrorCode settled_sweep(Sweeper &W, SettledState &T, SettledSweepFn fn, double *t_sweep)
{
  PetscFunctionBeginUser;
  NcpProblem &P = W.P;
  T.it += 1;
  const double t0 = MPI_Wtime();
  fn(P, W.o, W.S, T);
  *t_sweep += MPI_Wtime() - t0;
  for (size_t q = 0; q < T.xb.size(); ++q) {
    const BodyRow &b = P.body[T.xb[q]];
    T.xv[3 * q] = b.vx; T.xv[3 * q + 1] = b.vy; T.xv[3 * q + 2] = b.r * b.w;
  }
  PetscCall(W.exchange_after());
  for (size_t q = 0; q < T.xb.size(); ++q) {
    const BodyRow &b = P.body[T.xb[q]];
    T.D[T.xb[q]] += std::abs(b.vx - T.xv[3 * q]) + std::abs(b.vy - T.xv[3 * q + 1]) + std::abs(b.r * b.w - T.xv[3 * q + 2]);
  }
  PetscFunctionReturn(0);
}

// The nlgs family's solve: sweeps, exchange, the convergence test (natural-map error every
// -cd_check_interval sweeps, or the thesis's criteria I/II after every sweep).
PetscErrorCode solve_particle(NcpSolver Sv, NcpProblem &P, SolveStats *st)
{
  PetscFunctionBeginUser;
  *st = SolveStats();
  Sweeper W(P, Sv->opt, variant_of(Sv));
  double n_owned_glob = 0;
  PetscCall(NcpCountRows(P, st, &n_owned_glob));
  PetscCall(W.setup(n_owned_glob));
  const SolverOptions &o = W.o;
  NcpConvergenceTest test(o, 10 * o.check_interval, o.min_sweeps);
  const bool track = W.track;
  SweepAcc &acc = W.acc;
  double ravg_prev = -1, ravg_first = -1;
  if (n_owned_glob == 0) {
    NcpSetReason(st, NcpReason::ConvergedEmpty);
    PetscFunctionReturn(0);
  }
  const bool use_coarse = o.coarse_slab > 0 && W.var == Variant::NLGS;
  // Islands (-cd_islands): nlgs with the natural-map test and no coarse correction. on:
  // from the first sweep; auto: after kIslandAutoSweeps plain sweeps short of the
  // tolerance, when the largest island holds less than kIslandAutoLargest of the rows.
  const bool islands_ok = W.var == Variant::NLGS && o.islands != IslandsMode::Off;
  if (islands_ok)
    PetscCheck(o.islands != IslandsMode::On || (!track && !use_coarse), P.comm, PETSC_ERR_SUP,
               "-cd_islands on: islands run with the natural-map test (-cd_convergence natural) and without -cd_coarse_slab");
  // P's islands state, kept between solves (made on first use).
  auto islands_state = [&]() -> IslandsState & {
    if (!P.islands_state) P.islands_state = std::make_shared<IslandsState>();
    return *static_cast<IslandsState *>(P.islands_state.get());
  };
  // Builds the islands of P's rows (or takes them again), records them in st; *on: solve over them.
  auto islands_build = [&](bool *on, IslandSet **Iout) -> PetscErrorCode {
    PetscFunctionBeginUser;
    IslandsState &is = islands_state();
    bool reuse = false;
    const double ti = MPI_Wtime();
    PetscCall(NcpIslandsCacheCheck(P, o.omega, &is.cache, &reuse));
    IslandSet &I = is.set;
    if (!reuse) PetscCall(NcpIslandsBuild(P, o.omega, is.cache, &I));
    st->time_islands = MPI_Wtime() - ti;
    st->islands_reused = reuse;
    *on = o.islands == IslandsMode::On || I.largest < kIslandAutoLargest * n_owned_glob;
    islands_stats(I, *on, st);
    *Iout = &I;
    PetscFunctionReturn(0);
  };
  bool islands_defer = false;
  if (islands_ok && !track && !use_coarse) {
    if (o.islands == IslandsMode::On) {
      bool on = false;
      IslandSet *I = nullptr;
      PetscCall(islands_build(&on, &I));
      PetscCall(solve_islands(Sv, P, W, *I, n_owned_glob, st, 0));
      PetscFunctionReturn(0);
    }
    islands_defer = !o.settled;  // with -cd_settled, auto leaves the skipping to the settled rows
  }
  CoarseSlabs coarse;
  if (use_coarse) {
    coarse.overlap_share = o.coarse_overlap;
    PetscCall(NcpCoarseSlabSetup(P, o.coarse_slab, o.coarse_rtol, &coarse));
  }
  // Settled rows (-cd_settled): nlgs with the natural-map test, no rolling friction.
  const bool use_settled = o.settled && W.var == Variant::NLGS && !track && !P.rolling;
  SettledState settled;
  SettledSweepFn settled_fn = nullptr;
  double err_prev = PETSC_MAX_REAL;
  if (use_settled) {
    settled_setup(P, o, n_owned_glob, W.size, &settled);
    // The clip kernel always: the rows updated change from sweep to sweep, so the branch
    // predictor cannot learn the open / stick / slide pattern that makes the branch kernel
    // faster on small problems (kAutoClipRows); an explicit -cd_nlgs_kernel branch holds.
    W.clip = P.friction && o.kernel != SweepKernel::Branch;
    settled_fn = pick_settled_sweep(P.friction, W.clip);
  }
  NcpReason reason = NcpReason::DivergedMaxSweeps;
  PetscInt it = 0;
  bool error_current = false;  // st's natural-map error is that of the current iterate
  for (it = 1; it <= o.max_sweeps; ++it) {
    acc.sum_abs = acc.n = acc.fail1 = acc.fail2 = 0;
    acc.alpha_abs = ravg_prev > 0 ? o.alpha * ravg_prev * ravg_prev : 0.0;
    if (use_coarse && !coarse.done && (it - 1) % o.coarse_interval == 0) {
      const double tc = MPI_Wtime();
      PetscCall(NcpCoarseSlabCorrect(P, o.coarse_damping, coarse));
      st->time_exchange += MPI_Wtime() - tc;
      ++st->coarse_corrections;
      if (use_settled) settled.wake_all();  // every body moved
    }
    if (use_settled) PetscCall(settled_sweep(W, settled, settled_fn, &st->time_sweeps));
    else PetscCall(W.sweep(it, &st->time_sweeps));
    const double t1 = MPI_Wtime();
    st->contact_updates += n_owned_glob;
    error_current = false;
    NcpReason r = NcpReason::Iterating;
    NcpMonitorInfo info;
    info.sweep = it;
    bool checked = false;
    if (track) {
      double l[4] = {acc.sum_abs, acc.n, acc.fail1, acc.fail2}, g[4];
      PetscCallMPI(MPI_Allreduce(l, g, 4, MPI_DOUBLE, MPI_SUM, P.comm));
      r = criteria_check(o, g, it, &ravg_prev, &ravg_first, st, &info);
      checked = true;
    }
    if (!track && (it % o.check_interval == 0 || it == o.max_sweeps)) {
      PetscCall(final_error(P, st));
      error_current = true;
      r = test.check(it, st->error, st->error_signorini, false);
      info.error = NcpConvergenceTest::value(st->error, st->error_signorini);
      checked = true;
      // Settled rows: a check that did not lower the error wakes every row (the skipping
      // never stalls the iteration; the same rule on every rank: the error is global).
      if (use_settled && r == NcpReason::Iterating) {
        if (info.error >= err_prev) settled.wake_all();
        err_prev = info.error;
      }
    }
    st->time_exchange += MPI_Wtime() - t1;
    if (checked) PetscCall(NcpSolverMonitor(Sv, info));
    if (r != NcpReason::Iterating) {
      reason = r;
      break;
    }
    if (islands_defer && it == kIslandAutoSweeps && it < o.max_sweeps) {
      islands_defer = false;
      IslandsState &is = islands_state();
      bool on = false;
      IslandSet *I = nullptr;
      if (is.auto_skip > 0) is.auto_skip--;  // one big island lately: do not look (the same on every rank)
      else {
        PetscCall(islands_build(&on, &I));
        if (!on) is.auto_skip = kIslandAutoDenseSkip;
      }
      if (on) {
        PetscCall(solve_islands(Sv, P, W, *I, n_owned_glob, st, it));
        PetscFunctionReturn(0);
      }
    }
  }
  st->sweeps = std::min(it, o.max_sweeps);
  st->sweeps_clip = W.clip ? st->sweeps : 0;
  st->row_updates_full = st->contact_updates;
  if (use_settled) {
    double made = settled.made;
    if (W.size > 1) PetscCallMPI(MPI_Allreduce(&settled.made, &made, 1, MPI_DOUBLE, MPI_SUM, P.comm));
    st->contact_updates = made;
    st->settled_on = true;
    st->settled_skipped = st->row_updates_full - made;
  }
  // The final error over every row, unless the loop ended on a natural-map check of this
  // iterate (a stop or max_sweeps, which is always checked): then it is that check's.
  if (!error_current) PetscCall(final_error(P, st));
  if (!std::isfinite(st->error)) reason = NcpReason::DivergedNanOrInf;
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

} // namespace

// The nlgs solve of the virtual ranks (ncp.hpp): solve_particle's loop over N domains. Each
// domain's Sweeper sweeps alone (its problem is on PETSC_COMM_SELF, so Sweeper::sweep does
// no exchange); the post-sweep of N ranks follows for all of them: the walls' velocity
// changes summed in rank order (NcpSumOrdered's order), the boundary relaxation of every
// domain, then D.exchange(). The reductions are sums over the domains in domain order.
// __attribute__((flatten)): the kernels inlined as in Sweeper::sweep and exchange().
__attribute__((flatten)) PetscErrorCode NcpSolveDomains(const SolverOptions &opt, NcpDomainSet &D, SolveStats *st,
                                                         std::vector<double> *time_dom, double *reductions)
{
  PetscFunctionBeginUser;
  *st = SolveStats();
  PetscCheck(opt.type == "nlgs" || opt.type == "colored", PETSC_COMM_SELF, PETSC_ERR_SUP,
             "Virtual ranks run the solver types nlgs and colored (got %s)", opt.type.c_str());
  PetscCheck(opt.coarse_slab == 0, PETSC_COMM_SELF, PETSC_ERR_SUP, "Virtual ranks do not run the coarse slab correction (-cd_coarse_slab): give 0");
  const bool colored = opt.type == "colored";
  const int n = D.size();
  double n_owned_glob = 0;
  for (int d = 0; d < n; ++d) n_owned_glob += (double)D.problem(d).n_owned();
  std::vector<std::unique_ptr<Sweeper>> W(n);
  for (int d = 0; d < n; ++d) {
    W[d].reset(new Sweeper(D.problem(d), opt, colored ? Variant::Colored : Variant::NLGS));
    PetscCall(W[d]->setup(n_owned_glob));
  }
  // colored: the ranks' colours from their neighbour lists (rank_colors' greedy colouring).
  std::vector<int> color(n, 0);
  int ncolors = 1;
  if (colored && n > 1) {
    std::vector<std::vector<int>> nb(n);
    for (int d = 0; d < n; ++d) D.neighbor_ranks(d, &nb[d]);
    ncolors = greedy_colors(nb, &color);
  }
  if (time_dom) time_dom->assign(n, 0.0);
  const SolverOptions &o = W[0]->o;
  NcpConvergenceTest test(o, 10 * o.check_interval, o.min_sweeps);
  const bool track = W[0]->track;
  const size_t nw = D.problem(0).wall.size();
  double ravg_prev = -1, ravg_first = -1;
  if (reductions) *reductions = (n > 1 && nw ? (double)ncolors : 0.0) + (track ? 1.0 : 1.0 / (double)o.check_interval);
  if (n_owned_glob == 0) {
    NcpSetReason(st, NcpReason::ConvergedEmpty);
    PetscFunctionReturn(0);
  }
  auto error = [&]() -> PetscErrorCode {
    double F2 = 0, R2 = 0, u2 = 0, S2 = 0;
    PetscFunctionBeginUser;
    for (int d = 0; d < n; ++d) {
      double f, r, u, s;
      PetscCall(D.problem(d).residual(&f, &r, &u, &s));
      F2 += f; R2 += r; u2 += u; S2 += s;
    }
    set_errors(F2, R2, u2, S2, D.problem(0).q_norm2, st);  // q_norm2: the global sum on every domain
    PetscFunctionReturn(0);
  };
  NcpReason reason = NcpReason::DivergedMaxSweeps;
  PetscInt it = 0;
  std::vector<double> g(nw);
  // The walls' velocity changes of the domains, summed in rank order (sync_walls).
  auto sync_walls_all = [&]() {
    if (!nw) return;
    for (size_t k = 0; k < nw; ++k) {
      double sum = D.problem(0).wall_dv[k];
      for (int d = 1; d < n; ++d) sum += D.problem(d).wall_dv[k];
      g[k] = sum;
    }
    for (int d = 0; d < n; ++d) {
      NcpProblem &P = D.problem(d);
      for (size_t k = 0; k < nw; ++k) P.wall[k].vn += g[k] - P.wall_dv[k];
      std::fill(P.wall_dv.begin(), P.wall_dv.end(), 0.0);
    }
  };
  double t1 = 0;
  for (it = 1; it <= o.max_sweeps; ++it) {
    for (int d = 0; d < n; ++d) {
      SweepAcc &acc = W[d]->acc;
      acc.sum_abs = acc.n = acc.fail1 = acc.fail2 = 0;
      acc.alpha_abs = ravg_prev > 0 ? o.alpha * ravg_prev * ravg_prev : 0.0;
    }
    if (colored) {
      // Sweeper::sweep of Variant::Colored on every rank: one phase per colour.
      for (int c = 0; c < ncolors; ++c) {
        for (int d = 0; d < n; ++d) {
          if (color[d] != c) continue;
          Sweeper &S = *W[d];
          const double ta = MPI_Wtime();
          S.fn(S.P, S.o, Variant::NLGS, S.S, S.acc);
          const double t = MPI_Wtime() - ta;
          st->time_sweeps += t;
          if (time_dom) (*time_dom)[d] += t;
        }
        if (n > 1) {
          sync_walls_all();
          PetscCall(D.exchange());
        }
      }
      t1 = MPI_Wtime();
    } else {
      for (int d = 0; d < n; ++d) {
        double t = 0;
        PetscCall(W[d]->sweep(it, &t));
        st->time_sweeps += t;
        if (time_dom) (*time_dom)[d] += t;
      }
      t1 = MPI_Wtime();
      if (n > 1) {
        sync_walls_all();
        if (o.boundary_omega != 1.0)
          for (int d = 0; d < n; ++d) {
            NcpProblem &P = D.problem(d);
            relax_boundary_rows(P.c->pp, P.body.data(), D.boundary_rows(d), o.boundary_omega);
          }
        PetscCall(D.exchange());
      }
    }
    st->contact_updates += n_owned_glob;
    NcpReason r = NcpReason::Iterating;
    NcpMonitorInfo info;
    info.sweep = it;
    if (track) {
      double gs[4] = {0, 0, 0, 0};
      for (int d = 0; d < n; ++d) {
        const SweepAcc &acc = W[d]->acc;
        gs[0] += acc.sum_abs; gs[1] += acc.n; gs[2] += acc.fail1; gs[3] += acc.fail2;
      }
      r = criteria_check(o, gs, it, &ravg_prev, &ravg_first, st, &info);
    }
    if (!track && (it % o.check_interval == 0 || it == o.max_sweeps)) {
      PetscCall(error());
      r = test.check(it, st->error, st->error_signorini, false);
    }
    st->time_exchange += MPI_Wtime() - t1;
    if (r != NcpReason::Iterating) {
      reason = r;
      break;
    }
  }
  st->sweeps = std::min(it, o.max_sweeps);
  st->sweeps_clip = W[0]->clip ? st->sweeps : 0;
  PetscCall(error());
  if (!std::isfinite(st->error)) reason = NcpReason::DivergedNanOrInf;
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

namespace {

// The nlgs family's sweep as a fixed-point map on the owned rows' impulses (rn, rt), for
// the wrapping types: the bodies always hold v0 + M^-1 H^T R of the current iterate.
class ParticleMap : public NcpSweepMap {
public:
  ParticleMap(NcpProblem &p, const SolverOptions &o, Variant v) : P(p), rows(p), W(p, o, v) {}
  NcpProblem &P;
  ParticleRows rows;
  Sweeper W;
  PetscInt it = 0;

  PetscErrorCode setup()
  {
    PetscFunctionBeginUser;
    SolveStats st;
    double n_glob = 0;
    PetscCall(NcpCountRows(P, &st, &n_glob));
    PetscCheck(!P.rolling, P.comm, PETSC_ERR_SUP, "anderson on the particle path does not support rolling friction (mu_r = %g > 0)", P.mu_r);
    PetscCheck(W.o.convergence == Convergence::Natural, P.comm, PETSC_ERR_SUP, "anderson stops by the natural-map error only (-cd_convergence natural)");
    PetscCall(W.setup(n_glob));
    comm = P.comm;
    n = 2 * rows.n();
    updates = n_glob;
    omega = W.o.omega;
    omega_b = W.o.boundary_omega;
    PetscFunctionReturn(0);
  }
  void get(double *x) override
  {
    for (PetscInt m = 0; m < rows.n(); ++m) {
      const ContactRow &k = rows.row(m);
      x[2 * m] = k.rn;
      x[2 * m + 1] = k.rt;
    }
  }
  PetscErrorCode set(const double *x) override
  {
    PetscFunctionBeginUser;
    for (PetscInt m = 0; m < rows.n(); ++m) rows.set(m, x[2 * m], x[2 * m + 1]);
    PetscCall(rows.update_ghosts());
    PetscFunctionReturn(0);
  }
  PetscErrorCode sweep(bool) override
  {
    double t = 0;
    PetscFunctionBeginUser;
    // (always with the exchange: the boundary relaxation is part of the sweep's map)
    PetscCall(W.sweep(++it, &t));
    PetscFunctionReturn(0);
  }
  PetscErrorCode error(NcpError *e) override
  {
    SolveStats st;
    PetscFunctionBeginUser;
    PetscCall(final_error(P, &st));
    e->error = st.error;
    e->error_siconos = st.error_siconos;
    e->signorini = st.error_signorini;
    PetscFunctionReturn(0);
  }
  void project(double *x) const override
  {
    for (PetscInt m = 0; m < rows.n(); ++m) project_cone_particle(rows.mu(m), x[2 * m], x[2 * m + 1]);
  }
};

PetscErrorCode map_particle(NcpSolver Sv, NcpProblem &P, NcpSweepMap **map)
{
  PetscFunctionBeginUser;
  auto *m = new ParticleMap(P, Sv->opt, variant_of(Sv));
  PetscErrorCode ierr = m->setup();
  if (ierr) delete m;
  PetscCall(ierr);
  *map = m;
  PetscFunctionReturn(0);
}

PetscErrorCode setfromoptions(NcpSolver Sv, PetscOptionItems *PetscOptionsObject)
{
  SolverOptions &o = Sv->opt;
  const char *orders[] = {"random", "fixed", "blocked"};
  const char *phases[] = {"start", "inline", "end"};
  const char *kernels[] = {"auto", "branch", "clip"};
  PetscBool set;
  PetscFunctionBeginUser;
  // The enum options are read as PetscInt by PetscOptionsEList (what PetscOptionsEnum does
  // inside, the same -help text and messages): a PetscEnum holding 2 is not a valid value of
  // that one-enumerator C++ type (UBSan, defect 13).
  PetscInt ord = (PetscInt)o.order, phase = (PetscInt)o.mixed_phase, kern = (PetscInt)o.kernel, seed = (PetscInt)o.seed;
  const Variant var = variant_of(Sv);
  PetscOptionsHeadBegin(PetscOptionsObject, "Sweep (nlgs, jacobi, mixed, colored) options");
  PetscCall(NscdOptionsReal("-omega", "Relaxation factor (0: the type's default; assembled jacobi: min(1, 1.5/lambda_max(D^-1 W)), halved on growth; else 1)", "NcpSolverSetFromOptions", o.omega, &o.omega, &set));
  if (var != Variant::Colored)
    PetscCall(NscdOptionsReal("-boundary_omega", "Relaxation of the cross-rank contacts after every sweep (1: thesis; 0: automatic, assembled problems only: from omega, halved on growth)", "NcpSolverSetFromOptions", o.boundary_omega, &o.boundary_omega, &set));
  PetscCall(PetscOptionsEList("-nlgs_order", "Particle path: contact order in a sweep", "NcpSolverSetFromOptions", orders, 3, orders[ord], &ord, &set));
  PetscCall(PetscOptionsEList("-nlgs_kernel", "Particle path: frictional contact kernel of the sweeps: with branches, branch-free (the same single-contact values), or auto: clip from 4096 contacts on", "NcpSolverSetFromOptions", kernels, 3, kernels[kern], &kern, &set));
  PetscCall(NscdOptionsInt("-block_size", "Particle path: contacts per block (order blocked)", "NcpSolverSetFromOptions", o.block_size, &o.block_size, &set));
  PetscCall(NscdOptionsInt("-solver_seed", "Particle path: seed of the random sweep order", "NcpSolverSetFromOptions", seed, &seed, &set));
  PetscInt isl = (PetscInt)o.islands;
  if (var == Variant::NLGS) {
    const char *islands[] = {"auto", "on", "off"};
    PetscCall(PetscOptionsEList("-islands", "Particle path, nlgs: sweep the connected components of the contact graph (bodies linked by candidate rows; walls do not link) separately and skip the ones that met their share of the tolerance; a lone row between free bodies is solved in one update. auto (the default): a solve still short of the tolerance after 20 plain sweeps goes on over the islands when the largest holds < 50% of the rows (solves of fewer sweeps cannot gain: finding and checking the islands costs ~10 sweeps; the scenes' preparations set off; not with -settled); on: from the first sweep; off (the plain sweep)", "NcpSolverSetFromOptions", islands, 3, islands[isl], &isl, &set));
    PetscCall(PetscOptionsBool("-settled", "Particle path, nlgs (natural-map test, no rolling friction; not inside -islands' sweep): skip settled rows: a row is not updated while the velocity changes of its two bodies since its last update (by any row, also across ranks) stay below -settled_rtol tol ||q|| / sqrt(rows), or for an open row below its opening velocity; the stopping test still covers every row", "NcpSolverSetFromOptions", o.settled, &o.settled, &set));
    PetscCall(NscdOptionsInt("-settled_sweeps", "Particle path, nlgs: updates in a row that changed its contact velocity by less than the threshold before a row may be skipped (-settled)", "NcpSolverSetFromOptions", o.settled_sweeps, &o.settled_sweeps, &set));
    PetscCall(NscdOptionsInt("-settled_period", "Particle path, nlgs: a skipped row is updated again after at most this many sweeps (-settled)", "NcpSolverSetFromOptions", o.settled_period, &o.settled_period, &set));
    PetscCall(NscdOptionsReal("-settled_rtol", "Particle path, nlgs: the threshold of -settled as a share of tol ||q|| / sqrt(rows) (the skipped rows hold at most about its square of the stopping test's budget)", "NcpSolverSetFromOptions", o.settled_rtol, &o.settled_rtol, &set));
    PetscCall(NscdOptionsReal("-coarse_slab", "Particle path, nlgs: coarse correction along y every -coarse_interval sweeps, slabs of this height moved as rigid bodies between the horizontal walls (0: off, the thesis's solver)", "NcpSolverSetFromOptions", o.coarse_slab, &o.coarse_slab, &set));
    PetscCall(NscdOptionsInt("-coarse_interval", "Particle path, nlgs: sweeps between coarse slab corrections", "NcpSolverSetFromOptions", o.coarse_interval, &o.coarse_interval, &set));
    PetscCall(NscdOptionsReal("-coarse_rtol", "Particle path, nlgs: the coarse slab corrections of a solve stop once one changes no interface by more than this share of the larger wall's total normal impulse", "NcpSolverSetFromOptions", o.coarse_rtol, &o.coarse_rtol, &set));
    PetscCall(NscdOptionsReal("-coarse_overlap", "Particle path, nlgs: share of the separation speed the overlaps ask for that the coarse slab correction aims at (0: the slabs brought to rest relative to each other)", "NcpSolverSetFromOptions", o.coarse_overlap, &o.coarse_overlap, &set));
    PetscCall(NscdOptionsReal("-coarse_damping", "Particle path, nlgs: share of the coarse slab correction applied, in (0, 1]", "NcpSolverSetFromOptions", o.coarse_damping, &o.coarse_damping, &set));
  }
  if (var == Variant::Mixed) {
    PetscCall(NscdOptionsReal("-parallel_fraction", "mixed: share of contacts updated from old values", "NcpSolverSetFromOptions", o.parallel_fraction, &o.parallel_fraction, &set));
    PetscCall(PetscOptionsEList("-mixed_phase", "mixed: when the parallel contacts are solved: from the sweep's start values, inline in the order, or after the sequential ones", "NcpSolverSetFromOptions", phases, 3, phases[phase], &phase, &set));
    PetscCall(PetscOptionsBool("-mixed_redraw", "mixed: draw the parallel set anew every sweep (default: once per solve)", "NcpSolverSetFromOptions", o.mixed_redraw, &o.mixed_redraw, &set));
  }
  PetscOptionsHeadEnd();
  o.order = (SweepOrder)ord;
  o.mixed_phase = (MixedPhase)phase;
  o.kernel = (SweepKernel)kern;
  o.islands = (IslandsMode)isl;
  o.seed = (std::uint64_t)seed;
  PetscCheck(o.omega >= 0 && o.omega < 2, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%somega %g must lie in [0, 2) (0: the type's default)", Sv->prefix.c_str(), o.omega);
  PetscCheck(o.boundary_omega >= 0 && o.boundary_omega <= 1, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sboundary_omega %g must lie in [0, 1] (0: automatic)", Sv->prefix.c_str(), o.boundary_omega);
  PetscCheck(o.coarse_slab >= 0, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%scoarse_slab %g must be >= 0 (0: off)", Sv->prefix.c_str(), o.coarse_slab);
  PetscCheck(o.coarse_slab == 0 || Sv->prefix.find("npc_") == std::string::npos, Sv->comm, PETSC_ERR_SUP,
             "-%scoarse_slab: the coarse slab correction runs in nlgs' own solve, not as the inner sweep of anderson (use -cd_solver_type nlgs -cd_coarse_slab H)", Sv->prefix.c_str());
  PetscCheck(o.coarse_interval >= 1, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%scoarse_interval must be >= 1", Sv->prefix.c_str());
  PetscCheck(o.coarse_damping > 0 && o.coarse_damping <= 1, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%scoarse_damping %g must lie in (0, 1]", Sv->prefix.c_str(), o.coarse_damping);
  PetscCheck(o.settled_sweeps >= 0 && o.settled_sweeps <= 255, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%ssettled_sweeps must lie in [0, 255]", Sv->prefix.c_str());
  PetscCheck(o.settled_period >= 1, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%ssettled_period must be >= 1", Sv->prefix.c_str());
  PetscCheck(o.settled_rtol >= 0, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%ssettled_rtol %g must be >= 0", Sv->prefix.c_str(), o.settled_rtol);
  PetscCheck(o.block_size >= 1, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sblock_size must be >= 1", Sv->prefix.c_str());
  PetscCheck(o.parallel_fraction >= 0 && o.parallel_fraction <= 1, Sv->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sparallel_fraction %g must lie in [0, 1]", Sv->prefix.c_str(), o.parallel_fraction);
  PetscFunctionReturn(0);
}

PetscErrorCode view(NcpSolver Sv, PetscViewer v)
{
  const SolverOptions &o = Sv->opt;
  const char *orders[] = {"random", "fixed", "blocked"};
  const char *kernels[] = {"auto", "branch", "clip"};
  PetscFunctionBeginUser;
  PetscCall(PetscViewerASCIIPrintf(v, "  sweep: omega %g boundary_omega %g order %s kernel %s block_size %" PetscInt_FMT " seed %llu\n", o.omega, o.boundary_omega,
                                   orders[(int)o.order], kernels[(int)o.kernel], o.block_size, (unsigned long long)o.seed));
  if (variant_of(Sv) == Variant::Mixed)
    PetscCall(PetscViewerASCIIPrintf(v, "  mixed: parallel_fraction %g phase %s redraw %s\n", o.parallel_fraction,
                                     o.mixed_phase == MixedPhase::Start ? "start" : o.mixed_phase == MixedPhase::Inline ? "inline" : "end", o.mixed_redraw ? "every sweep" : "once"));
  PetscFunctionReturn(0);
}

PetscErrorCode destroy(NcpSolver Sv)
{
  PetscFunctionBeginUser;
  delete static_cast<NlgsData *>(Sv->data);
  Sv->data = nullptr;
  PetscFunctionReturn(0);
}

PetscErrorCode create(NcpSolver Sv, Variant var)
{
  PetscFunctionBeginUser;
  auto *d = new NlgsData;
  d->var = var;
  Sv->data = d;
  Sv->ops.setfromoptions = setfromoptions;
  Sv->ops.solve_particle = solve_particle;
  Sv->ops.map_particle = map_particle;
  Sv->ops.view = view;
  Sv->ops.destroy = destroy;
  // nlgs and jacobi exist on the assembled path too (src/ncp/impls/nlgs/assembled.cpp)
  if (var == Variant::NLGS || var == Variant::Jacobi) PetscCall(NcpNlgsAssembledOps(Sv));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode NcpFinalError(NcpProblem &P, SolveStats *st) { return final_error(P, st); }

PetscErrorCode NcpWriteBackExported(NcpProblem &P, Vec r, bool pp_tangential, bool pw_tangential)
{
  PetscMPIInt size;
  const PetscScalar *ra;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  PetscCall(VecGetArrayRead(r, &ra));
  const PetscInt npp = P.c->pp.n_owned, npw = P.c->pw.n_owned;
  PetscInt m = 0;
  for (PetscInt k = 0; k < npp; ++k, ++m) {
    ContactRow &row = P.c->pp.row[k];
    const double rn = PetscRealPart(ra[2 * m]), rt = pp_tangential ? PetscRealPart(ra[2 * m + 1]) : 0.0;
    const double dn = rn - row.rn, dt = rt - row.rt;
    if (dn != 0 || dt != 0) pp_apply(row, P.body[row.i], P.body[row.j], dn, dt);
    row.rn = rn;
    row.rt = rt;
  }
  for (PetscInt k = 0; k < npw; ++k, ++m) {
    ContactRow &row = P.c->pw.row[k];
    const double rn = PetscRealPart(ra[2 * m]), rt = pw_tangential ? PetscRealPart(ra[2 * m + 1]) : 0.0;
    const double dn = rn - row.rn, dt = rt - row.rt;
    if (dn != 0 || dt != 0) pw_apply_acc(P, row, P.body[row.i], dn, dt);
    row.rn = rn;
    row.rt = rt;
  }
  PetscCall(VecRestoreArrayRead(r, &ra));
  if (size > 1) {
    // Walls summed over ranks; foreign rows take their owners' R (their velocity changes
    // applied here) and ghost bodies their owners' velocities.
    PetscCall(NcpSyncWalls(P));
    if (P.exchanger) PetscCall(P.exchanger->exchange(P));
  } else std::fill(P.wall_dv.begin(), P.wall_dv.end(), 0.0);
  PetscFunctionReturn(0);
}

PetscErrorCode NcpCountRows(NcpProblem &P, SolveStats *st, double *n_glob)
{
  PetscFunctionBeginUser;
  const double l = (double)(P.c->pp.n_owned + P.c->pw.n_owned);
  PetscCallMPI(MPI_Allreduce(&l, n_glob, 1, MPI_DOUBLE, MPI_SUM, P.comm));
  if (*n_glob == 0) NcpSetReason(st, NcpReason::ConvergedEmpty);
  PetscFunctionReturn(0);
}
PetscErrorCode NcpSyncWalls(NcpProblem &P) { return sync_walls(P); }

PetscErrorCode NcpCreate_NLGS(NcpSolver S) { return create(S, Variant::NLGS); }
PetscErrorCode NcpCreate_Jacobi(NcpSolver S) { return create(S, Variant::Jacobi); }
PetscErrorCode NcpCreate_Mixed(NcpSolver S) { return create(S, Variant::Mixed); }
PetscErrorCode NcpCreate_Colored(NcpSolver S) { return create(S, Variant::Colored); }

} // namespace nscd
