// Solvers of the particle NCP behind the registry -cd_solver_type (ncp.hpp).
//
// nlgs   the thesis's hybrid (4.2.4, 9.4.1): projected nonlinear Gauss-Seidel over this
//        rank's contacts in random (seeded, reshuffled every sweep), fixed (storage =
//        spatial cell order) or blocked (spatial blocks in random order) order, with an
//        optional relaxation omega; across ranks block-Jacobi through the Exchanger.
// jacobi every contact updated from the previous sweep's values (relaxation omega).
// mixed  a random fraction p of the contacts updated from the previous sweep's values,
//        the rest sequentially (the experiment of thesis 9.3.2, Fig. 9.2).
// apgd   accelerated projected gradient (src/ncp/apgd.cpp; natural-map test only).
// vi     PETSc SNESVI on the frictionless normal LCP through the assembled export
//        (src/ncp/vi.cpp; a reference: friction is rejected; Newton iterations as sweeps).
// The sweep solvers share the single-contact solve, the convergence tests (natural-map
// error, thesis criteria I and II) and the divergence detection of the driver loop below.
#include "nscd/base/options.hpp"
#include "nscd/ncp/kernels.hpp"

#include <petsctime.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace nscd {

PetscFunctionList NcpList = nullptr;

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
  const double d = t - t0;
  b.w += b.inv_I * d;
  a.w -= a.inv_I * d;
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
  const double dv = pw_apply(k, a, wl, rn - k.rn, rt - k.rt);
  wl.vn += dv;
  P.wall_dv[k.j] += dv;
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

enum class Variant { NLGS, Jacobi, Mixed, Colored };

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
    const double dv = pw_apply(k, body[k.i], P.wall[k.j], rn - k.rn, rt - k.rt);
    P.wall[k.j].vn += dv;
    P.wall_dv[k.j] += dv;
    if (Track) acc.add(k.rn, k.rt, rn, rt);
    k.rn = rn; k.rt = rt;
  }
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
  PetscCallMPI(MPI_Allreduce(P.wall_dv.data(), g.data(), (int)g.size(), MPI_DOUBLE, MPI_SUM, P.comm));
  for (size_t k = 0; k < g.size(); ++k) P.wall[k].vn += g[k] - P.wall_dv[k];
  std::fill(P.wall_dv.begin(), P.wall_dv.end(), 0.0);
  PetscFunctionReturn(0);
}

PetscErrorCode final_error(NcpProblem &P, SolveStats *st)
{
  PetscFunctionBeginUser;
  double F2, R2, u2, S2;
  PetscCall(P.residual(&F2, &R2, &u2, &S2));
  const double qn = std::sqrt(P.q_norm2);
  const double F = std::sqrt(F2);
  st->error = qn > 0 ? F / qn : F;
  st->error_signorini = qn > 0 ? std::sqrt(S2) / qn : std::sqrt(S2);
  const double den = std::max({qn, std::sqrt(R2), std::sqrt(u2)});
  st->error_siconos = den > 0 ? F / den : F;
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
  std::vector<std::vector<int>> adj(size);
  for (int r = 0; r < size; ++r)
    for (int k = off[r]; k < off[r + 1]; ++k)
      if (all[k] != r) { adj[r].push_back(all[k]); adj[all[k]].push_back(r); }
  std::vector<int> col(size, -1);
  int nc = 1;
  for (int r = 0; r < size; ++r) {
    std::vector<char> used(size + 1, 0);
    for (int q : adj[r]) if (col[q] >= 0) used[col[q]] = 1;
    int c = 0;
    while (used[c]) ++c;
    col[r] = c;
    nc = std::max(nc, c + 1);
  }
  *color = col[rank];
  *ncolors = nc;
  PetscFunctionReturn(0);
}

// SweepKernel auto: the clip kernel from this many owned rows (all ranks) on. Below, the
// sweep order of a problem this small repeats or nearly repeats from sweep to sweep and
// the branch predictor learns the open / stick / slide pattern (the 511-disk shear cell,
// ~1000 rows: branch 8.3, clip 10.7 ns per update); from ~10^4 rows on, clip is faster
// (10-20% per step at 10^4-10^6 disks, docs/performance.md).
constexpr double kAutoClipRows = 4096;

// The shared driver: sweeps, exchange, convergence test, divergence detection.
PetscErrorCode run(NcpProblem &P, const SolverOptions &o, Variant var, SolveStats *st)
{
  PetscFunctionBeginUser;
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  *st = SolveStats();
  SweepState S;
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
  if (var != Variant::NLGS) {
    S.parallel.assign(npp + npw, var == Variant::Jacobi ? 1 : 0);
  }
  Rng pick(o.seed + 7919);
  auto draw_parallel = [&]() {
    for (auto &f : S.parallel) f = (double)(pick.next() >> 11) * 0x1.0p-53 < o.parallel_fraction;
  };
  if (var == Variant::Mixed) draw_parallel();
  const bool track = o.convergence != Convergence::Natural;
  // SweepKernel: one kernel for every sweep of this solve (clip or branch).
  double n_owned_glob = 0;
  PetscCall(NcpCountRows(P, st, &n_owned_glob));
  const bool clip = P.friction && (o.kernel == SweepKernel::Clip || (o.kernel == SweepKernel::Auto && n_owned_glob >= kAutoClipRows));
  const SweepFn sweep = pick_sweep(P.friction, P.rolling, track, clip);
  SweepAcc acc;
  acc.alpha = o.alpha;
  int my_color = 0, ncolors = 1;
  if (var == Variant::Colored) PetscCall(rank_colors(P, &my_color, &ncolors));
  double ravg_prev = -1, ravg_first = -1, err_min = PETSC_MAX_REAL;
  if (n_owned_glob == 0) PetscFunctionReturn(0);
  PetscInt it = 0;
  for (it = 1; it <= o.max_sweeps; ++it) {
    acc.sum_abs = acc.n = acc.fail1 = acc.fail2 = 0;
    acc.alpha_abs = ravg_prev > 0 ? o.alpha * ravg_prev * ravg_prev : 0.0;
    double t0 = MPI_Wtime(), t1 = t0;
    if (var == Variant::Colored) {
      for (int c = 0; c < ncolors; ++c) {
        const double ta = MPI_Wtime();
        if (c == my_color) sweep(P, o, Variant::NLGS, S, acc);
        st->time_sweeps += MPI_Wtime() - ta;
        if (size > 1) {
          PetscCall(sync_walls(P));
          if (P.exchanger) PetscCall(P.exchanger->exchange(P));
        }
      }
      t1 = MPI_Wtime();
    } else {
      if (var == Variant::Mixed && o.mixed_redraw && it > 1) draw_parallel();
      sweep(P, o, var, S, acc);
      t1 = MPI_Wtime();
      st->time_sweeps += t1 - t0;
      if (size > 1) {
        PetscCall(sync_walls(P));
        if (P.exchanger) PetscCall(P.exchanger->exchange(P, o.boundary_omega));
      }
    }
    st->contact_updates += n_owned_glob;
    bool converged = false, diverged = false;
    if (track) {
      double l[4] = {acc.sum_abs, acc.n, acc.fail1, acc.fail2}, g[4];
      PetscCallMPI(MPI_Allreduce(l, g, 4, MPI_DOUBLE, MPI_SUM, P.comm));
      const double ravg = g[1] > 0 ? g[0] / g[1] : 0.0;
      if (!std::isfinite(ravg)) diverged = true;
      if (ravg_first < 0) ravg_first = ravg;
      else if (ravg > o.divergence_factor * std::max(ravg_first, 1e-300)) diverged = true;
      st->crit_local = g[1] > 0 ? g[2] / g[1] : 0.0;
      const double s = ravg + ravg_prev;
      st->crit_global = (ravg_prev >= 0 && s > 0) ? (ravg - ravg_prev) * (ravg - ravg_prev) / (s * s) : 1.0;
      if (ravg_prev >= 0) {
        if (o.convergence == Convergence::Global) converged = st->crit_global < o.alpha;
        else converged = st->crit_local <= 0.1 && g[3] == 0;
        if (ravg == 0 && ravg_prev == 0) converged = true;
      }
      ravg_prev = ravg;
    }
    if (!track && (it % o.check_interval == 0 || it == o.max_sweeps)) {
      PetscCall(final_error(P, st));
      if (!std::isfinite(st->error)) diverged = true;
      err_min = std::min(err_min, st->error);
      if (st->error > o.divergence_factor * std::max(err_min, 1e-300) && it > 10 * o.check_interval) diverged = true;
      converged = st->error <= o.tol && st->error_signorini <= o.tol;
    }
    st->time_exchange += MPI_Wtime() - t1;
    if (o.monitor) {
      if (track)
        PetscCall(PetscPrintf(P.comm, "  sweep %4" PetscInt_FMT " crit_I %.3e crit_II %.3e\n", it, st->crit_local, st->crit_global));
      else if (it % o.check_interval == 0)
        PetscCall(PetscPrintf(P.comm, "  sweep %4" PetscInt_FMT " error %.6e\n", it, st->error));
    }
    if (diverged) {
      st->status = SolveStatus::Diverged;
      break;
    }
    if (converged && it >= o.min_sweeps) {
      st->status = SolveStatus::Converged;
      break;
    }
  }
  st->sweeps = std::min(it, o.max_sweeps);
  st->sweeps_clip = clip ? st->sweeps : 0;
  PetscCall(final_error(P, st));
  if (!std::isfinite(st->error)) st->status = SolveStatus::Diverged;
  PetscFunctionReturn(0);
}

PetscErrorCode SolveNLGS(NcpProblem &P, const SolverOptions &o, SolveStats *st) { return run(P, o, Variant::NLGS, st); }
PetscErrorCode SolveJacobi(NcpProblem &P, const SolverOptions &o, SolveStats *st) { return run(P, o, Variant::Jacobi, st); }
PetscErrorCode SolveMixed(NcpProblem &P, const SolverOptions &o, SolveStats *st) { return run(P, o, Variant::Mixed, st); }
PetscErrorCode SolveColored(NcpProblem &P, const SolverOptions &o, SolveStats *st) { return run(P, o, Variant::Colored, st); }

} // namespace

PetscErrorCode NcpFinalError(NcpProblem &P, SolveStats *st) { return final_error(P, st); }

PetscErrorCode NcpCountRows(NcpProblem &P, SolveStats *st, double *n_glob)
{
  PetscFunctionBeginUser;
  const double l = (double)(P.c->pp.n_owned + P.c->pw.n_owned);
  PetscCallMPI(MPI_Allreduce(&l, n_glob, 1, MPI_DOUBLE, MPI_SUM, P.comm));
  if (*n_glob == 0) st->status = SolveStatus::Converged;
  PetscFunctionReturn(0);
}
PetscErrorCode NcpSyncWalls(NcpProblem &P) { return sync_walls(P); }

PetscErrorCode NcpRegister(const char *name, NcpSolveFn fn)
{
  PetscFunctionBeginUser;
  PetscCall(PetscFunctionListAdd(&NcpList, name, fn));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpRegisterAll()
{
  static bool done = false;
  PetscFunctionBeginUser;
  if (done) PetscFunctionReturn(0);
  done = true;
  PetscCall(NcpRegister("nlgs", SolveNLGS));
  PetscCall(NcpRegister("jacobi", SolveJacobi));
  PetscCall(NcpRegister("mixed", SolveMixed));
  PetscCall(NcpRegister("colored", SolveColored));
  PetscCall(NcpRegister("apgd", NcpSolveAPGD));
  PetscCall(NcpRegister("vi", NcpSolveVI));
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSolve(NcpProblem &P, const SolverOptions &o, SolveStats *st)
{
  NcpSolveFn fn = nullptr;
  PetscFunctionBeginUser;
  PetscCall(NcpRegisterAll());
  PetscCall(PetscFunctionListFind(NcpList, o.type.c_str(), &fn));
  PetscCheck(fn, P.comm, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown solver type -cd_solver_type %s", o.type.c_str());
  PetscCall(fn(P, o, st));
  PetscFunctionReturn(0);
}

PetscErrorCode SolverOptionsFromCommandLine(SolverOptions *o)
{
  char type[64];
  PetscBool set;
  const char *orders[] = {"random", "fixed", "blocked", "SweepOrder", "", nullptr};
  const char *convs[] = {"natural", "local", "global", "Convergence", "", nullptr};
  const char *phases[] = {"start", "inline", "end", "MixedPhase", "", nullptr};
  const char *kernels[] = {"auto", "branch", "clip", "SweepKernel", "", nullptr};
  PetscFunctionBeginUser;
  PetscCall(NcpRegisterAll());
  PetscCall(PetscStrncpy(type, o->type.c_str(), sizeof(type)));
  PetscEnum ord = (PetscEnum)o->order, conv = (PetscEnum)o->convergence, phase = (PetscEnum)o->mixed_phase;
  PetscEnum kern = (PetscEnum)o->kernel;
  PetscInt seed = (PetscInt)o->seed;
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Contact solver options", "NCP");
  PetscCall(PetscOptionsFList("-cd_solver_type", "NCP solver", "NcpSolve", NcpList, type, type, sizeof(type), &set));
  PetscCall(PetscOptionsEnum("-cd_nlgs_order", "Contact order in a sweep", "NcpSolve", orders, ord, &ord, &set));
  PetscCall(PetscOptionsEnum("-cd_nlgs_kernel", "Frictional contact kernel of the sweeps: with branches, branch-free (the same single-contact values), or auto: clip from 4096 contacts on", "NcpSolve", kernels, kern, &kern, &set));
  PetscCall(PetscOptionsEnum("-cd_convergence", "Stopping test: natural-map error <= tol, thesis criterion I (local) or II (global) < alpha", "NcpSolve", convs, conv, &conv, &set));
  PetscCall(NscdOptionsReal("-cd_omega", "Relaxation factor", "NcpSolve", o->omega, &o->omega, &set));
  PetscCall(NscdOptionsReal("-cd_tol", "Tolerance on the natural-map error ||F||/||q||", "NcpSolve", o->tol, &o->tol, &set));
  PetscCall(NscdOptionsReal("-cd_alpha", "Threshold of the thesis criteria I and II", "NcpSolve", o->alpha, &o->alpha, &set));
  PetscCall(NscdOptionsInt("-cd_max_sweeps", "Sweep cap per solve", "NcpSolve", o->max_sweeps, &o->max_sweeps, &set));
  PetscCall(NscdOptionsInt("-cd_min_sweeps", "Minimum sweeps per solve", "NcpSolve", o->min_sweeps, &o->min_sweeps, &set));
  PetscCall(NscdOptionsInt("-cd_check_interval", "Sweeps between natural-map error checks", "NcpSolve", o->check_interval, &o->check_interval, &set));
  PetscCall(NscdOptionsInt("-cd_block_size", "Contacts per block (order blocked)", "NcpSolve", o->block_size, &o->block_size, &set));
  PetscCall(NscdOptionsReal("-cd_boundary_omega", "nlgs, jacobi, mixed: relaxation of the cross-rank contacts after every sweep (1: thesis)", "NcpSolve", o->boundary_omega, &o->boundary_omega, &set));
  PetscCall(NscdOptionsReal("-cd_parallel_fraction", "Share of contacts updated from old values (solver mixed)", "NcpSolve", o->parallel_fraction, &o->parallel_fraction, &set));
  PetscCall(PetscOptionsEnum("-cd_mixed_phase", "When the mixed update solves its parallel contacts: from the sweep's start values, inline in the order, or after the sequential ones", "NcpSolve", phases, phase, &phase, &set));
  PetscCall(PetscOptionsBool("-cd_mixed_redraw", "Draw the mixed update's parallel set anew every sweep (default: once per solve)", "NcpSolve", o->mixed_redraw, &o->mixed_redraw, &set));
  PetscCall(NscdOptionsReal("-cd_divergence_factor", "Error growth over its minimum that counts as divergence", "NcpSolve", o->divergence_factor, &o->divergence_factor, &set));
  PetscCall(NscdOptionsInt("-cd_solver_seed", "Seed of the random sweep order", "NcpSolve", seed, &seed, &set));
  PetscCall(NscdOptionsInt("-cd_apgd_power_its", "apgd: power iterations for lambda_max(W)", "NcpSolve", o->apgd_power_its, &o->apgd_power_its, &set));
  PetscCall(NscdOptionsInt("-cd_apgd_s_every", "apgd: freeze the de Saxce term mu|u_t| for this many iterations, then refresh it and restart (0: refresh every iteration)", "NcpSolve", o->apgd_s_every, &o->apgd_s_every, &set));
  PetscCall(PetscOptionsBool("-cd_monitor", "Print the convergence of every solve", "NcpSolve", o->monitor, &o->monitor, &set));
  PetscOptionsEnd();
  o->type = type;
  {
    NcpSolveFn fn = nullptr;
    PetscCall(PetscFunctionListFind(NcpList, type, &fn));
    PetscCheck(fn, PETSC_COMM_WORLD, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown solver type -cd_solver_type %s (see -help for the list)", type);
  }
  o->order = (SweepOrder)ord;
  o->convergence = (Convergence)conv;
  o->mixed_phase = (MixedPhase)phase;
  o->kernel = (SweepKernel)kern;
  o->seed = (std::uint64_t)seed;
  PetscCheck(o->omega > 0 && o->omega < 2, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_omega %g must lie in (0, 2)", o->omega);
  // ||F(0)||/||q|| <= 1 for the natural map: a tolerance of 1 or more accepts r = 0.
  PetscCheck(o->tol > 0 && o->tol < 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_tol %g must lie in (0, 1): the error ||F||/||q|| of r = 0 is at most 1", o->tol);
  PetscCheck(o->alpha > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_alpha %g must be positive", o->alpha);
  PetscCheck(o->max_sweeps >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_max_sweeps %" PetscInt_FMT " must be >= 1", o->max_sweeps);
  PetscCheck(o->check_interval >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_check_interval must be >= 1");
  PetscCheck(o->block_size >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_block_size must be >= 1");
  PetscCheck(o->apgd_power_its >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_apgd_power_its must be >= 1");
  PetscCheck(o->apgd_s_every >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_apgd_s_every must be >= 0");
  PetscCheck(o->boundary_omega > 0 && o->boundary_omega <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_boundary_omega %g must lie in (0, 1]", o->boundary_omega);
  PetscCheck(o->parallel_fraction >= 0 && o->parallel_fraction <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_parallel_fraction %g must lie in [0, 1]", o->parallel_fraction);
  PetscFunctionReturn(0);
}

PetscErrorCode SolverOptionsView(const SolverOptions &o)
{
  const char *orders[] = {"random", "fixed", "blocked"};
  const char *convs[] = {"natural", "local", "global"};
  const char *kernels[] = {"auto", "branch", "clip"};
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                        "  solver %s order %s kernel %s omega %g boundary_omega %g convergence %s tol %g alpha %g max_sweeps %" PetscInt_FMT " seed %llu\n",
                        o.type.c_str(), orders[(int)o.order], kernels[(int)o.kernel], o.omega, o.boundary_omega, convs[(int)o.convergence], o.tol, o.alpha,
                        o.max_sweeps, (unsigned long long)o.seed));
  if (o.type == "mixed")
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  mixed: parallel_fraction %g phase %s redraw %s\n", o.parallel_fraction,
                          o.mixed_phase == MixedPhase::Start ? "start" : o.mixed_phase == MixedPhase::Inline ? "inline" : "end", o.mixed_redraw ? "every sweep" : "once"));
  PetscFunctionReturn(0);
}

} // namespace nscd
