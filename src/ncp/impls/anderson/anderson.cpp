// The type anderson: Anderson mixing wrapped around a sweep type (the inner solver,
// -cd_npc_solver_type nlgs | jacobi | mixed | colored, options prefix -cd_npc_), on both
// realisations through the inner type's sweep map (NcpSweepMap), as PETSc's SNESANDERSON
// wraps an inner SNES. x_k+1 = g(x_k) - dG gamma with g = one sweep of the inner type and
// gamma the least-squares fit of f_k = g(x_k) - x_k by the last m differences dF of f
// (-cd_anderson_m, default 20).
//
// Guards (NcpFixedPointSolve, the loop the assembled nlgs and jacobi run with m = 0): an
// accelerated step whose error exceeds 10 times the minimum (the sweep map is only
// piecewise linear: an extrapolation across a change of the contact states can overshoot)
// is replaced by the plain sweep it was made from and the history is dropped (going back
// to the best iterate instead makes the deterministic iteration repeat the same
// overshoot); the history is also dropped after a relaxation halving.
// The acceleration can also hurt: on a dense frictional 2D packing (tests/test_export.cpp,
// 191 contacts) it stagnates near 1e-3 where the plain sweeps reach 1e-8 in 45 000
// sweeps, whatever m, damping or period of the extrapolation. So whenever the best error
// of the accelerated iterate fails to halve within max(100, 25 m) of its sweeps (the
// stagnation window, -cd_anderson_window), a plain
// iterate is started from its best iterate and both are swept side by side (a race, two
// sweeps per iteration) until one's best error is 10 times below the other's: the loser
// is dropped (a lost plain iterate only ends the race: the next stagnant window starts
// another one; a lost accelerated iterate leaves the plain one for the rest of the
// solve). A race still undecided after as many sweeps of each (-cd_anderson_race; both iterates
// stalled alike: the race doubled the cost of every sweep, and an accelerated sweep costs
// several plain ones in 2D) keeps the plain iterate, unless the accelerated one is ahead,
// which then starts its next race only after a window twice as long. The first to reach
// the tolerance ends the solve. A 10-fold lead, not the
// progress over one window, decides: plain sweeps from a fresh start gain quickly
// before their slow rate shows (boxes stack, jacobi, 3 ranks: x 0.73 in 500 plain
// sweeps against x 0.82 in the stagnant accelerated window, and hundreds of times
// slower than the accelerated iterate afterwards).
// -cd_anderson_plain_start N (session 9; default 0): the first N sweeps are the plain inner
// type's, with its spaced checks, so a solve those finish is exactly the plain one; then the
// accelerated iterate starts from the plain one (no race before its first window). Over the
// 50 solves of runs/acceleration (every file, 1 and 2 ranks, to 1e-8) N = 500 puts the worst
// time against plain nlgs at 1.34x (default: 2.40x, the chaotic packing100 solve), the
// median at 1.05x (1.07x), but keeps less of the gain where Anderson wins (periobox 0.61x
// plain against 0.19x), and with a short window it lets a plain iterate win the first race
// on the hyperstatic boxes stack and stall (window 50: from N = 200 on; anderson(jacobi) on
// 4 ranks: N = 500), so it is not the default.
// Why these lengths (session 8, runs/acceleration, docs/results.md): shorter ones cut the
// fixed cost of a stalled 2D solve (two windows and a race, ~1500 accelerated sweeps, each
// several plain ones, before the plain iterate goes on alone: 1.1-1.7x plain nlgs's time
// on exported 100-disk packings), but a window of 100 lets a plain iterate's quick start
// win an undecided race and then stall (anderson(jacobi), boxes stack, 2 ranks: 1.4e-4
// after 10^4 sweeps, whatever the race length 100-500).
#include "nscd/base/options.hpp"

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "../../solver_impl.hpp"

namespace nscd {

namespace {

// Anderson acceleration (type II, Walker & Ni 2011) of a fixed-point map g over the last m
// steps: with f_k = g(x_k) - x_k, dF = [f_j+1 - f_j], dG = [g_j+1 - g_j] (j = k-m ... k-1),
// gamma = argmin ||f_k - dF gamma|| and x_k+1 = g(x_k) - dG gamma. On a linear iteration
// this is GMRES on its fixed-point equation. The columns are the owned parts of the
// vectors; the Gram matrix dF^T dF is kept up to date by one new column per step, so one
// step costs 2 m local dot products and one reduction of 2 m numbers. The least-squares
// problem is solved from the normal equations scaled to a unit diagonal, with a 1e-10
// regularisation (columns are often nearly parallel); every rank solves the same small
// system.
struct Anderson {
  MPI_Comm comm = MPI_COMM_NULL;
  PetscInt m = 0, n = 0;
  std::vector<std::vector<double>> dF, dG;  // ring of m columns
  std::vector<double> gram;                 // m x m over the ring slots
  std::vector<double> f_prev, g_prev, f_cur;
  std::vector<const double *> cols;         // dF's columns (fixed after setup)
  std::vector<double> loc, glob;            // the step's 2 m sums, local and reduced
  PetscInt count = 0;                       // columns stored (<= m)
  PetscInt next = 0;                        // slot of the next column
  bool have_prev = false;

  void setup(MPI_Comm c, PetscInt mm, PetscInt nn)
  {
    comm = c; m = mm; n = nn;
    dF.assign(m, std::vector<double>(n));
    dG.assign(m, std::vector<double>(n));
    gram.assign(m * m, 0.0);
    f_prev.assign(n, 0.0); g_prev.assign(n, 0.0); f_cur.assign(n, 0.0);
    cols.resize(m);
    for (PetscInt j = 0; j < m; ++j) cols[j] = dF[j].data();
    loc.assign(2 * m, 0.0); glob.assign(2 * m, 0.0);
    reset();
  }
  void reset() { count = 0; next = 0; have_prev = false; }

  // x: in x_k, out x_k+1; g: g(x_k). *accelerated is false (and x = g) when no
  // extrapolation could be made (first step after a reset, or a degenerate history).
  PetscErrorCode step(const double *g, double *x, bool *accelerated)
  {
    PetscFunctionBeginUser;
    *accelerated = false;
    std::vector<double> &f = f_cur;
    for (PetscInt i = 0; i < n; ++i) f[i] = g[i] - x[i];
    if (have_prev) {
      const PetscInt sl = next;
      for (PetscInt i = 0; i < n; ++i) {
        dF[sl][i] = f[i] - f_prev[i];
        dG[sl][i] = g[i] - g_prev[i];
      }
      next = (next + 1) % m;
      count = std::min(count + 1, m);
      // new Gram row (slot sl against the stored slots) and dF^T f, one reduction. One pass
      // over the unknowns with the 2 count sums side by side: independent chains (each
      // summed in the order of i, with fused multiply-adds), where one column at a time
      // waited on the latency of each addition (session 10: an accelerated sweep 1.5-2.2x
      // cheaper on the 2D packings; the sums round differently from before, in which the
      // compiler had rounded every product separately, so the iterates differ from the
      // earlier builds' in the last bits)
      std::fill(loc.begin(), loc.end(), 0.0);
      {
        const double *ds = dF[sl].data();  // slots in use: 0 .. count-1
        double *a = loc.data(), *b = loc.data() + m;
        for (PetscInt i = 0; i < n; ++i) {
          const double di = ds[i], fi = f[i];
          for (PetscInt j = 0; j < count; ++j) {
            const double dj = cols[j][i];
            a[j] += di * dj;
            b[j] += dj * fi;
          }
        }
      }
      PetscCallMPI(MPI_Allreduce(loc.data(), glob.data(), (int)(2 * m), MPI_DOUBLE, MPI_SUM, comm));
      for (PetscInt j = 0; j < count; ++j) gram[sl * m + j] = gram[j * m + sl] = glob[j];
      const PetscInt k = count;
      std::vector<double> A(k * k), d(k), rhs(k), gam(k);
      bool ok = true;
      for (PetscInt i = 0; i < k; ++i) {
        d[i] = std::sqrt(gram[i * m + i]);
        if (!(d[i] > 0) || !std::isfinite(d[i])) ok = false;
      }
      if (ok) {
        for (PetscInt i = 0; i < k; ++i) {
          for (PetscInt j = 0; j < k; ++j) A[i * k + j] = gram[i * m + j] / (d[i] * d[j]);
          A[i * k + i] += 1e-10;
          rhs[i] = glob[m + i] / d[i];
        }
        // Cholesky of the small SPD system
        for (PetscInt j = 0; j < k && ok; ++j) {
          double s = A[j * k + j];
          for (PetscInt l = 0; l < j; ++l) s -= A[j * k + l] * A[j * k + l];
          if (!(s > 0)) { ok = false; break; }
          A[j * k + j] = std::sqrt(s);
          for (PetscInt i = j + 1; i < k; ++i) {
            double t = A[i * k + j];
            for (PetscInt l = 0; l < j; ++l) t -= A[i * k + l] * A[j * k + l];
            A[i * k + j] = t / A[j * k + j];
          }
        }
        if (ok) {
          for (PetscInt i = 0; i < k; ++i) {  // L y = rhs
            double t = rhs[i];
            for (PetscInt l = 0; l < i; ++l) t -= A[i * k + l] * gam[l];
            gam[i] = t / A[i * k + i];
          }
          for (PetscInt i = k - 1; i >= 0; --i) {  // L^T z = y
            double t = gam[i];
            for (PetscInt l = i + 1; l < k; ++l) t -= A[l * k + i] * gam[l];
            gam[i] = t / A[i * k + i];
          }
          for (PetscInt i = 0; i < k; ++i) {
            gam[i] /= d[i];
            if (!std::isfinite(gam[i])) ok = false;
          }
        }
      }
      std::copy(f.begin(), f.end(), f_prev.begin());
      std::copy(g, g + n, g_prev.begin());
      if (ok) {
        // x = g - dG gamma, column by column (per unknown the same operations in the same
        // order as a sum over j; vector code without a chain)
        std::copy(g, g + n, x);
        for (PetscInt j = 0; j < k; ++j) {
          const double gj = gam[j], *c = dG[j].data();
          for (PetscInt i = 0; i < n; ++i) x[i] -= gj * c[i];
        }
        *accelerated = true;
        PetscFunctionReturn(0);
      }
      reset();  // degenerate history: start again from this step
    }
    std::copy(f.begin(), f.end(), f_prev.begin());
    std::copy(g, g + n, g_prev.begin());
    have_prev = true;
    std::copy(g, g + n, x);
    PetscFunctionReturn(0);
  }
};


// One iterate of the driver: the map holds one of them at a time (loaded); the other
// keeps its values here.
struct Iterate {
  std::vector<double> x, best, xk, g;
  double err = std::numeric_limits<double>::infinity();
  double best_err = std::numeric_limits<double>::infinity();
  double omega = 1, omega_b = 1;
  int halvings = 0;
  bool alive = false, accelerate = false, last_accelerated = false;
  Anderson aa;
  PetscInt overshoots = 0;
};

} // namespace

namespace {
// The stagnation window and the race length (-cd_anderson_window, -cd_anderson_race).
PetscInt stagnation_window(const SolverOptions &s, PetscInt m) { return s.anderson_window > 0 ? s.anderson_window : std::max<PetscInt>(100, 25 * m); }
PetscInt race_length(const SolverOptions &s, PetscInt m) { return s.anderson_race > 0 ? s.anderson_race : stagnation_window(s, m); }
} // namespace

PetscErrorCode NcpFixedPointSolve(NcpSolver S, NcpSweepMap &map, PetscInt m_aa, NcpFixedPointStats *st)
{
  PetscFunctionBeginUser;
  const SolverOptions &s = S->opt;
  const PetscInt n = map.n;
  const PetscInt aa_window = stagnation_window(s, m_aa), race_len = race_length(s, m_aa);
  Iterate A, B;  // A: the solve's iterate (accelerated when m > 0); B: the plain racer
  for (Iterate *I : {&A, &B}) {
    I->x.assign(n, 0.0);
    I->best.assign(n, 0.0);
    I->omega = map.omega; I->omega_b = map.omega_b;
  }
  A.alive = true;
  A.accelerate = m_aa > 0;
  // -cd_anderson_plain_start: the first sweeps plain (with the plain loop's spaced checks);
  // a solve the plain sweeps finish within them costs exactly plain nlgs's.
  const PetscInt plain_start = A.accelerate ? s.anderson_plain_start : 0;
  bool delayed = plain_start > 0;
  if (delayed) A.accelerate = false;
  if (m_aa > 0) {
    A.aa.setup(map.comm, m_aa, n);
    A.xk.assign(n, 0.0);
    A.g.assign(n, 0.0);
  }
  Iterate *loaded = &A;  // the map holds A's start
  // Makes I the map's iterate (the other one's values saved).
  auto load = [&](Iterate &I) -> PetscErrorCode {
    PetscFunctionBeginUser;
    if (loaded != &I) {
      map.get(loaded->x.data());
      PetscCall(map.set(I.x.data()));
      loaded = &I;
    }
    map.omega = I.omega;
    map.omega_b = I.omega_b;
    PetscFunctionReturn(0);
  };
  char note[256];
  // Error of I's current x after the guards: overshoot of an accelerated step, automatic
  // relaxation. Collective; every rank takes the same decisions (reduced errors).
  auto evaluate = [&](Iterate &I, const char *who, PetscInt sweep) -> PetscErrorCode {
    PetscFunctionBeginUser;
    PetscCall(load(I));
    for (;;) {
      NcpError e;
      PetscCall(map.error(&e));
      I.err = e.stop_value();
      if (I.last_accelerated && !(I.err <= 10 * I.best_err)) {
        PetscCall(map.set(I.aa.g_prev.data()));
        I.aa.reset();
        I.last_accelerated = false;
        ++I.overshoots;
        PetscCall(PetscSNPrintf(note, sizeof note, "anderson: error %.3e > 10 x best: plain sweep instead, history dropped", I.err));
        PetscCall(NcpSolverMonitorNote(S, sweep, note));
        continue;
      }
      if (map.adapt >= 0 && I.halvings < 8 && std::isfinite(I.best_err) && !(I.err <= 1e2 * I.best_err)) {
        PetscCall(map.set(I.best.data()));
        if (map.adapt == 1) I.omega_b *= 0.5;
        else I.omega *= 0.5;
        map.omega = I.omega;
        map.omega_b = I.omega_b;
        ++I.halvings;
        if (I.accelerate) I.aa.reset();
        I.last_accelerated = false;
        PetscCall(PetscInfo(nullptr, "%s (%s): error %g > 100 x best %g: relaxation halved to %g\n", S->type.c_str(), who, I.err,
                            I.best_err, map.adapt == 1 ? I.omega_b : I.omega));
        PetscCall(PetscSNPrintf(note, sizeof note, "%s relaxation halved to %g", who, map.adapt == 1 ? I.omega_b : I.omega));
        PetscCall(NcpSolverMonitorNote(S, sweep, note));
        continue;
      }
      break;
    }
    if (I.err < I.best_err) {
      I.best_err = I.err;
      map.get(I.best.data());
    }
    PetscFunctionReturn(0);
  };
  // One sweep of I (plus its Anderson step) and the ghost update.
  auto sweep_once = [&](Iterate &I) -> PetscErrorCode {
    PetscFunctionBeginUser;
    PetscCall(load(I));
    const double t0 = MPI_Wtime();
    if (I.accelerate) map.get(I.xk.data());
    PetscCall(map.sweep(!I.accelerate));
    if (I.accelerate) {
      // g(x_k); xk becomes x_k+1, admissible
      map.get(I.g.data());
      bool acc = false;
      PetscCall(I.aa.step(I.g.data(), I.xk.data(), &acc));
      if (acc) map.project(I.xk.data());
      I.last_accelerated = acc;
      PetscCall(map.set(I.xk.data()));
    }
    st->time_sweeps += MPI_Wtime() - t0;
    PetscFunctionReturn(0);
  };

  NcpConvergenceTest test(s, 0, 0);
  PetscInt work = 0;            // sweeps done (both iterates during a race)
  PetscInt a_sweeps = 0;        // sweeps of A
  PetscInt phase_start = 0;     // A's sweep count at the start of its current window
  double phase_best = std::numeric_limits<double>::infinity();
  PetscInt races = 0, aa_off_sweep = -1;
  PetscInt race_start = -1;     // work count when the current race began
  PetscInt undecided = 0;       // races ended without a 10-fold lead
  Iterate *winner = &A;
  NcpReason reason = NcpReason::Iterating;
  // The plain iteration (m = 0: the assembled nlgs and jacobi) evaluates its error, which
  // costs about one sweep (u = W r + q and the natural map), only where it can matter:
  // after a check at error e with the rate rho per sweep seen since the previous check,
  // the next check comes after max(1, min(check_interval, 0.5 log(tol / e) / log rho))
  // sweeps (check_interval when not contracting). Near the tolerance every sweep is
  // checked, so the sweep count is the every-sweep count unless the error falls faster
  // than the rate seen (then at most check_interval - 1 sweeps more); -cd_check_interval 1
  // checks every sweep.
  // The same for the plain iterate left alone after a race (anderson's tail on a problem
  // it does not help).
  PetscInt next_check = 0, prev_check = -1;
  double prev_err = 0;
  Iterate *spaced_for = nullptr;
  for (;;) {
    if (delayed && work >= plain_start) {  // the acceleration starts from the plain iterate
      delayed = false;
      A.accelerate = true;
      phase_start = a_sweeps;
      phase_best = A.best_err;
    }
    Iterate *solo = s.check_interval <= 1 ? nullptr : (A.alive && !A.accelerate) ? &A : (!A.alive && B.alive) ? &B : nullptr;
    if (solo != spaced_for) {  // a new plain iterate alone: its first check now
      spaced_for = solo;
      prev_check = -1;
      next_check = work;
    }
    if (solo && work < next_check && work < s.max_sweeps) {
      PetscCall(sweep_once(*solo));
      if (solo == &A) ++a_sweeps;
      ++work;
      continue;
    }
    if (A.alive) PetscCall(evaluate(A, "accelerated", work));
    if (B.alive) PetscCall(evaluate(B, "plain", work));
    if (solo) {
      PetscInt k = 1;
      if (prev_check >= 0 && work > prev_check && prev_err > 0 && solo->err > s.tol && std::isfinite(solo->err)) {
        const double rho = std::pow(solo->err / prev_err, 1.0 / (double)(work - prev_check));
        const double need = rho < 1 ? std::log(s.tol / solo->err) / std::log(rho) : INFINITY;
        k = (PetscInt)std::max(1.0, std::min((double)s.check_interval, std::floor(0.5 * need)));
      }
      prev_check = work; prev_err = solo->err;
      next_check = work + k;
    }
    if (A.alive && a_sweeps == 0) phase_best = A.best_err;
    // the race: a 10-fold lead of the best errors decides
    if (A.alive && B.alive) {
      if (!(B.best_err * 10 > A.best_err)) {
        A.alive = false;
        aa_off_sweep = work;
        PetscCall(PetscSNPrintf(note, sizeof note, "anderson: plain iterate 10 x ahead (%.3e against %.3e): plain sweeps from now on", B.best_err, A.best_err));
        PetscCall(NcpSolverMonitorNote(S, work, note));
      } else if (!(A.best_err * 10 > B.best_err)) {
        B.alive = false;
        phase_start = a_sweeps; phase_best = A.best_err;
        PetscCall(PetscSNPrintf(note, sizeof note, "anderson: accelerated iterate 10 x ahead (%.3e against %.3e): race ended", A.best_err, B.best_err));
        PetscCall(NcpSolverMonitorNote(S, work, note));
      } else if (work - race_start >= 2 * race_len) {
        // Undecided after aa_window sweeps of each: both iterates make the same slow
        // progress (a stalled solve), and running both doubles the cost of every sweep.
        // The plain iterate, cheaper per sweep, is kept unless the accelerated one is
        // ahead; an accelerated iterate kept this way starts the next race only after a
        // window twice as long (each undecided race doubles it).
        ++undecided;
        if (B.best_err <= A.best_err) {
          A.alive = false;
          aa_off_sweep = work;
          PetscCall(PetscSNPrintf(note, sizeof note, "anderson: race undecided after %" PetscInt_FMT " sweeps (plain %.3e, accelerated %.3e): plain sweeps from now on", work - race_start, B.best_err, A.best_err));
        } else {
          B.alive = false;
          phase_start = a_sweeps; phase_best = A.best_err;
          PetscCall(PetscSNPrintf(note, sizeof note, "anderson: race undecided after %" PetscInt_FMT " sweeps (plain %.3e, accelerated %.3e): accelerated iterate kept", work - race_start, B.best_err, A.best_err));
        }
        PetscCall(NcpSolverMonitorNote(S, work, note));
      }
    }
    // a stagnant accelerated window starts a race
    if (A.alive && A.accelerate && !B.alive && a_sweeps - phase_start >= (aa_window << std::min<PetscInt>(undecided, 20))) {
      if (!(A.best_err <= 0.5 * phase_best) && A.err > s.tol) {
        B.x = A.best;
        B.alive = true;
        race_start = work;
        B.best_err = std::numeric_limits<double>::infinity();
        B.omega = A.omega; B.omega_b = A.omega_b; B.halvings = A.halvings;
        ++races;
        PetscCall(PetscSNPrintf(note, sizeof note, "anderson: best error x %.3g in %" PetscInt_FMT " sweeps: plain iterate started from the best one", A.best_err / phase_best, aa_window));
        PetscCall(NcpSolverMonitorNote(S, work, note));
        PetscCall(evaluate(B, "plain", work));
      }
      phase_start = a_sweeps; phase_best = A.best_err;
    }
    // the reported iterate: the alive one with the smaller current error
    winner = !A.alive ? &B : (!B.alive ? &A : (B.err < A.err ? &B : &A));
    NcpMonitorInfo info;
    info.sweep = work;
    info.error = winner->err;
    PetscCall(NcpSolverMonitor(S, info));
    reason = test.check(work, winner->err, 0.0);
    st->sweeps = work;
    if (reason != NcpReason::Iterating) break;
    if (A.alive) { PetscCall(sweep_once(A)); ++a_sweeps; ++work; }
    if (B.alive) { PetscCall(sweep_once(B)); ++work; }
  }
  PetscCall(load(*winner));
  if ((int)reason <= 0) {
    // not converged: the best iterate seen (the last one may be an extrapolation)
    Iterate *bi = !A.alive ? &B : (!B.alive ? &A : (B.best_err < A.best_err ? &B : &A));
    PetscCall(load(*bi));
    if (std::isfinite(bi->best_err)) PetscCall(map.set(bi->best.data()));
    winner = bi;
  }
  st->reason = reason;
  st->error = winner->err;
  st->omega = winner->omega;
  st->omega_b = winner->omega_b;
  st->restarts = A.overshoots;
  st->races = races;
  st->off_sweep = aa_off_sweep;
  st->boundary_rows = map.boundary_rows;
  PetscFunctionReturn(0);
}

namespace {

struct AndersonData {
  NcpFixedPointStats last;
  bool solved = false;
};

PetscErrorCode setfromoptions(NcpSolver S, PetscOptionItems *PetscOptionsObject)
{
  PetscBool set;
  PetscFunctionBeginUser;
  PetscOptionsHeadBegin(PetscOptionsObject, "anderson options (the inner solver: -cd_npc_solver_type and -cd_npc_ options)");
  PetscCall(NscdOptionsInt("-anderson_m", "anderson: the window m of the mixing (last m sweeps)", "NcpSolverSetFromOptions", S->opt.anderson_m, &S->opt.anderson_m, &set));
  PetscCall(NscdOptionsInt("-anderson_window", "anderson: sweeps in which the best error must halve, else a race with a plain iterate (0: max(100, 25 m))", "NcpSolverSetFromOptions", S->opt.anderson_window, &S->opt.anderson_window, &set));
  PetscCall(NscdOptionsInt("-anderson_plain_start", "anderson: plain sweeps of the inner type before the acceleration starts (a solve they finish is exactly the plain one; docs/results.md; 0: accelerated from the first sweep)", "NcpSolverSetFromOptions", S->opt.anderson_plain_start, &S->opt.anderson_plain_start, &set));
  PetscCall(NscdOptionsInt("-anderson_race", "anderson: sweeps of each iterate after which a race without a 10-fold lead is ended (0: the window)", "NcpSolverSetFromOptions", S->opt.anderson_race, &S->opt.anderson_race, &set));
  PetscOptionsHeadEnd();
  PetscCheck(S->opt.anderson_m >= 1 && S->opt.anderson_m <= 100, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sanderson_m must be in [1, 100]", S->prefix.c_str());
  PetscCheck(S->opt.anderson_plain_start >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sanderson_plain_start must be >= 0", S->prefix.c_str());
  PetscCheck(S->opt.anderson_window >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sanderson_window must be >= 0 (0: max(100, 25 m))", S->prefix.c_str());
  PetscCheck(S->opt.anderson_race >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sanderson_race must be >= 0 (0: the window)", S->prefix.c_str());
  PetscFunctionReturn(0);
}

// The inner solver, created at the first use (after SetFromOptions or SetOptions).
PetscErrorCode get_npc(NcpSolver S, NcpSolver *npc)
{
  PetscFunctionBeginUser;
  if (!S->npc) {
    PetscCheck(S->opt.npc_type != "anderson", S->comm, PETSC_ERR_ARG_WRONG, "anderson cannot wrap anderson (-cd_npc_solver_type)");
    PetscCall(NcpSolverCreateInner(S));
  }
  *npc = S->npc;
  PetscFunctionReturn(0);
}

// After anderson's options: the inner solver reads its own (prefix -cd_npc_), and the flat
// settings (what SolverOptionsFromCommandLine hands on) take its sweep settings.
PetscErrorCode setfromoptions_after(NcpSolver S)
{
  SolverOptions &o = S->opt;
  PetscFunctionBeginUser;
  PetscCall(NcpSolverCreateInner(S));
  PetscCall(NcpSolverSetFromOptions(S->npc));
  PetscCheck(S->npc->type != "anderson", S->comm, PETSC_ERR_ARG_WRONG, "anderson cannot wrap anderson (-%snpc_solver_type)", S->prefix.c_str());
  SolverOptions flat = S->npc->opt;
  flat.type = S->type;
  flat.npc_type = S->npc->type;
  flat.tol = o.tol;
  flat.max_sweeps = o.max_sweeps;
  flat.divergence_factor = o.divergence_factor;
  flat.monitor = o.monitor;
  flat.anderson_m = o.anderson_m;
  flat.anderson_window = o.anderson_window;
  flat.anderson_race = o.anderson_race;
  flat.anderson_plain_start = o.anderson_plain_start;
  o = flat;
  PetscFunctionReturn(0);
}

PetscErrorCode solve_with(NcpSolver S, NcpSweepMap *m, NcpFixedPointStats *fp)
{
  PetscFunctionBeginUser;
  const PetscErrorCode ierr = NcpFixedPointSolve(S, *m, S->opt.anderson_m, fp);
  AndersonData *d = static_cast<AndersonData *>(S->data);
  d->last = *fp;
  d->solved = true;
  PetscCall(ierr);
  PetscFunctionReturn(0);
}

PetscErrorCode solve_assembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res)
{
  NcpSolver npc;
  NcpSweepMap *m = nullptr;
  PetscFunctionBeginUser;
  PetscCall(get_npc(S, &npc));
  PetscCheck(npc->ops.map_assembled, S->comm, PETSC_ERR_SUP, "anderson: the inner type %s has no sweep on assembled problems (nlgs, jacobi)", npc->type.c_str());
  PetscCall(npc->ops.map_assembled(npc, P, r, &m));
  std::unique_ptr<NcpSweepMap> own(m);
  NcpFixedPointStats fp;
  PetscCall(solve_with(S, m, &fp));
  // r and u = W r + q of the returned iterate
  {
    PetscScalar *a;
    PetscCall(VecGetArray(r, &a));
    m->get(a);
    PetscCall(VecRestoreArray(r, &a));
    PetscCall(VecGetArray(u, &a));
    const PetscErrorCode ierr = m->get_u(a);
    PetscCall(VecRestoreArray(u, &a));
    PetscCall(ierr);
  }
  res->sweeps = fp.sweeps;
  res->time_sweeps = fp.time_sweeps;
  res->reason = fp.reason;
  PetscFunctionReturn(0);
}

PetscErrorCode solve_particle(NcpSolver S, NcpProblem &P, SolveStats *st)
{
  NcpSolver npc;
  NcpSweepMap *m = nullptr;
  PetscFunctionBeginUser;
  *st = SolveStats();
  double n_glob = 0;
  PetscCall(NcpCountRows(P, st, &n_glob));
  if (n_glob == 0) PetscFunctionReturn(0);
  PetscCall(get_npc(S, &npc));
  PetscCheck(npc->ops.map_particle, S->comm, PETSC_ERR_SUP, "anderson: the inner type %s has no sweep map on the particle path", npc->type.c_str());
  const double t0 = MPI_Wtime();
  PetscCall(npc->ops.map_particle(npc, P, &m));
  std::unique_ptr<NcpSweepMap> own(m);
  NcpFixedPointStats fp;
  PetscCall(solve_with(S, m, &fp));
  st->sweeps = fp.sweeps;
  st->time_sweeps = fp.time_sweeps;
  st->time_exchange = MPI_Wtime() - t0 - fp.time_sweeps;
  st->contact_updates = n_glob * (double)fp.sweeps;
  PetscCall(NcpFinalError(P, st));
  NcpReason reason = fp.reason;
  if (!std::isfinite(st->error)) reason = NcpReason::DivergedNanOrInf;
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

PetscErrorCode view(NcpSolver S, PetscViewer v)
{
  NcpSolver npc;
  PetscFunctionBeginUser;
  PetscCall(get_npc(S, &npc));
  PetscCall(PetscViewerASCIIPrintf(v, "  anderson: m %" PetscInt_FMT ", %" PetscInt_FMT " plain sweeps first, stagnation window %" PetscInt_FMT " sweeps, race %" PetscInt_FMT " sweeps of each; inner solver:\n", S->opt.anderson_m,
                                   S->opt.anderson_plain_start, stagnation_window(S->opt, S->opt.anderson_m), race_length(S->opt, S->opt.anderson_m)));
  PetscCall(PetscViewerASCIIPushTab(v));
  PetscCall(NcpSolverView(npc, v));
  PetscCall(PetscViewerASCIIPopTab(v));
  PetscFunctionReturn(0);
}

PetscErrorCode report(NcpSolver S, std::vector<NcpReportField> *f)
{
  const AndersonData *d = static_cast<AndersonData *>(S->data);
  PetscFunctionBeginUser;
  if (!d->solved) PetscFunctionReturn(0);
  f->push_back({"omega", d->last.omega, false});
  f->push_back({"anderson", (double)S->opt.anderson_m, true});
  f->push_back({"anderson_restarts", (double)d->last.restarts, true});
  f->push_back({"anderson_races", (double)d->last.races, true});
  f->push_back({"anderson_off_sweep", (double)d->last.off_sweep, true});
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(S->comm, &size));
  if (size > 1 && d->last.boundary_rows >= 0) {
    f->push_back({"boundary_contacts", (double)d->last.boundary_rows, true});
    f->push_back({"boundary_omega", d->last.omega_b, false});
  }
  PetscFunctionReturn(0);
}

PetscErrorCode destroy(NcpSolver S)
{
  PetscFunctionBeginUser;
  delete static_cast<AndersonData *>(S->data);
  S->data = nullptr;
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode NcpCreate_Anderson(NcpSolver S)
{
  PetscFunctionBeginUser;
  S->data = new AndersonData;
  S->ops.setfromoptions = setfromoptions;
  S->ops.setfromoptions_after = setfromoptions_after;
  S->ops.solve_assembled = solve_assembled;
  S->ops.solve_particle = solve_particle;
  S->ops.view = view;
  S->ops.report = report;
  S->ops.destroy = destroy;
  PetscFunctionReturn(0);
}

} // namespace nscd
