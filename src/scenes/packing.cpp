// The "grow" preparation of dense packings and the Fig. 9.7 presets (packing.hpp).
#include "nscd/scenes/packing.hpp"

#include "nscd/base/options.hpp"
#include "nscd/decompose/distribute.hpp"
#include "nscd/io/io.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <initializer_list>
#include <memory>
#include <random>
#include <vector>

namespace nscd {

namespace {

constexpr double kPhiStart = 0.3;   // solid fraction of the random sequential addition
constexpr double kPhiJamGuess = 0.84; // for the time-left estimate only
static double kSkin = 0.1;          // neighbour-list skin (diameters; -cd_grow_skin)
static double kPrintEvery = 3.0; // seconds between progress lines (-cd_progress_interval)

struct Preset {
  const char *name;
  PetscInt n;
  double lx;
  const char *what;
  PetscInt relax_steps;  // -cd_packing_steps of the preset (0: the default)
};
// fig97_medium (304 high) needed 1838 relaxation steps with the protocol before the coarse correction (seed 1), 2 with it (docs/performance.md); its cap stays 2000.
const Preset kPresets[] = {
  {"fig97_small", 500, 20.0, "thesis 9.5.1 small system: 500 disks, Lx = 20 (Ly ~ 20)", 0},
  {"fig97_medium", 8000, 20.0, "thesis 9.5.1 medium system: 8000 disks, Lx = 20 (Ly ~ 320; -cd_packing_steps 2000)", 2000},
  {"fig97_large", 1000000, 100.0, "thesis 9.5.1 large system: 10^6 disks, Lx = 100 (Ly ~ 7800; the thesis says 10000)", 0},
};

// A progress line every kPrintEvery seconds (rank 0), unless quiet.
class Progress {
public:
  explicit Progress(bool quiet) : quiet_(quiet), t0_(MPI_Wtime()), last_(t0_) {}
  double elapsed() const { return MPI_Wtime() - t0_; }
  // True when a line is due (the same answer on every rank: rank 0's clock decides).
  bool due(MPI_Comm comm, bool force = false)
  {
    if (quiet_) return false;
    int d = force || MPI_Wtime() - last_ >= kPrintEvery;
    MPI_Bcast(&d, 1, MPI_INT, 0, comm);
    if (d) last_ = MPI_Wtime();
    return d;
  }
  // The same on this rank's clock alone (phases every rank computes identically: only
  // rank 0 prints, and a collective per pass would tie the ranks' passes together).
  bool due_local()
  {
    if (quiet_) return false;
    const bool d = MPI_Wtime() - last_ >= kPrintEvery;
    if (d) last_ = MPI_Wtime();
    return d;
  }
  bool quiet() const { return quiet_; }

private:
  bool quiet_;
  double t0_, last_;
};

std::string fmt_time(double s)
{
  char b[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 120) std::snprintf(b, sizeof b, "%.0f s", s);
  else std::snprintf(b, sizeof b, "%.1f min", s / 60);
  return b;
}

// ---------------------------------------------------------------------------------------
// Phase 1: geometry.

struct Geometry {
  double Lx = 0, H = 0;
  std::vector<double> x, y, r;
  std::vector<double> id;  // the disks' ids when not 0..n-1 in order (carried by the renumbering)
  PetscInt size() const { return (PetscInt)x.size(); }
  double area() const
  {
    double a = 0;
    for (double q : r) a += M_PI * q * q;
    return a;
  }
};

inline double min_image(double dx, double L)
{
  if (dx > 0.5 * L) dx -= L;
  else if (dx < -0.5 * L) dx += L;
  return dx;
}

// Random sequential addition at solid fraction kPhiStart (cells of one largest diameter).
PetscErrorCode random_placement(const SceneParams &sp, double Lx, Geometry *g)
{
  PetscFunctionBeginUser;
  std::mt19937_64 rng(sp.seed);
  std::uniform_real_distribution<double> U(0, 1);
  const PetscInt n = sp.n;
  g->Lx = Lx;
  g->r.resize(n);
  for (PetscInt k = 0; k < n; ++k) g->r[k] = 0.5 * (sp.dmin + (1 - sp.dmin) * U(rng));
  g->H = std::max(2.0, g->area() / (Lx * kPhiStart));
  const double cs = 1.0;
  const PetscInt nx = std::max<PetscInt>(1, (PetscInt)std::floor(Lx / cs)), ny = std::max<PetscInt>(1, (PetscInt)std::floor(g->H / cs));
  const double csx = Lx / nx, csy = g->H / ny;
  std::vector<PetscInt> head((size_t)nx * ny, -1), next(n, -1);
  g->x.assign(n, 0);
  g->y.assign(n, 0);
  for (PetscInt k = 0; k < n; ++k) {
    const double rk = g->r[k];
    bool placed = false;
    for (int attempt = 0; attempt < 100000 && !placed; ++attempt) {
      const double px = Lx * U(rng), py = rk + (g->H - 2 * rk) * U(rng);
      const PetscInt ix = std::min(nx - 1, (PetscInt)(px / csx)), iy = std::min(ny - 1, (PetscInt)(py / csy));
      bool ok = true;
      for (PetscInt dy = -1; dy <= 1 && ok; ++dy) {
        const PetscInt jy = iy + dy;
        if (jy < 0 || jy >= ny) continue;
        for (PetscInt dx = -1; dx <= 1 && ok; ++dx) {
          const PetscInt jx = ((ix + dx) % nx + nx) % nx;
          for (PetscInt q = head[jy * nx + jx]; q >= 0; q = next[q]) {
            const double ddx = min_image(g->x[q] - px, Lx), ddy = g->y[q] - py, s = g->r[q] + rk;
            if (ddx * ddx + ddy * ddy < s * s) { ok = false; break; }
          }
        }
      }
      if (ok) {
        g->x[k] = px;
        g->y[k] = py;
        const PetscInt c = iy * nx + ix;
        next[k] = head[c];
        head[c] = k;
        placed = true;
      }
    }
    PetscCheck(placed, PETSC_COMM_SELF, PETSC_ERR_PLIB, "random placement of disk %" PetscInt_FMT " failed", k);
  }
  PetscFunctionReturn(0);
}

// The ranks' shares of the geometry between two list builds (-cd_grow_split): every rank
// holds every disk, but projects only the pairs whose first disk lies in its band of cell
// rows and moves only its own disks, [lo, hi) in the list's numbering (a band of whole
// rows: the numbering is cell order, rows bottom to top). Pairs reach at most one row up,
// so a band's pairs touch the next rank's first row only: [hi, hi + ghost), the ghosts.
// After a pass the ghosts' displacements are added by their owner (block Jacobi on that
// row) and the owner's first row, [lo, lo + band), is copied back down.
struct Split {
  MPI_Comm comm = MPI_COMM_NULL;
  int size = 1, rank = 0;
  bool on = false;                 // false: every rank computes every disk (identical)
  PetscInt lo = 0, hi = 0, band = 0, ghost = 0;
  std::vector<int> cnt, off;       // every rank's [lo, hi), for the gathers
};

// Verlet list of the pairs closer than r_i + r_j + skin, the disks renumbered in cell order
// (rows of cells along x, bottom to top) for locality.
struct PairList {
  std::vector<int> a, b;
  std::vector<double> x0, y0;  // positions at the build, y in the frame of H0
  double H0 = 0;

  // extra: per-disk arrays renumbered with the disks (the heavy-ball displacements).
  void build(Geometry &g, std::initializer_list<std::vector<double> *> extra = {}, Split *split = nullptr)
  {
    const PetscInt n = g.size();
    const double cs = 1.0 + kSkin;  // >= 2 r_max + skin
    const PetscInt nx = std::max<PetscInt>(3, (PetscInt)std::floor(g.Lx / cs)), ny = std::max<PetscInt>(1, (PetscInt)std::floor(g.H / cs));
    const double csx = g.Lx / nx, csy = g.H / ny;
    std::vector<PetscInt> cell(n), start((size_t)nx * ny + 1, 0), order(n);
    for (PetscInt k = 0; k < n; ++k) {
      double x = g.x[k];
      x -= g.Lx * std::floor(x / g.Lx);
      if (x >= g.Lx) x = 0;
      g.x[k] = x;
      const PetscInt ix = std::min(nx - 1, (PetscInt)(x / csx));
      const PetscInt iy = std::min(ny - 1, std::max<PetscInt>(0, (PetscInt)(g.y[k] / csy)));
      cell[k] = iy * nx + ix;
      start[cell[k] + 1]++;
    }
    for (size_t c = 0; c + 1 < start.size(); ++c) start[c + 1] += start[c];
    {
      std::vector<PetscInt> fill(start.begin(), start.end() - 1);
      for (PetscInt k = 0; k < n; ++k) order[fill[cell[k]]++] = k;
    }
    // Renumber: disk q of the new order is disk order[q] of the old.
    std::vector<double> t(n);
    std::vector<std::vector<double> *> perm = {&g.x, &g.y, &g.r, &g.id};
    perm.insert(perm.end(), extra.begin(), extra.end());
    for (std::vector<double> *v : perm) {
      if ((PetscInt)v->size() != n) continue;
      for (PetscInt q = 0; q < n; ++q) t[q] = (*v)[order[q]];
      v->swap(t);
    }
    PetscInt row_lo = 0, row_hi = ny;
    if (split) {
      // Bands of whole rows with about n / size disks each (at least one row each; fewer
      // rows than ranks: no split, every rank computes everything).
      Split &sp = *split;
      sp.on = sp.size > 1 && ny >= sp.size;
      sp.lo = 0;
      sp.hi = n;
      sp.band = sp.ghost = 0;
      if (sp.on) {
        std::vector<PetscInt> cut(sp.size + 1, 0);
        cut[sp.size] = ny;
        for (int p = 1; p < sp.size; ++p) {
          PetscInt R = cut[p - 1] + 1;
          while (R < ny - (sp.size - p) && start[(size_t)R * nx] < (PetscInt)((double)n * p / sp.size)) ++R;
          cut[p] = R;
        }
        auto rs = [&](PetscInt row) { return start[(size_t)row * nx]; };
        sp.cnt.resize(sp.size);
        sp.off.resize(sp.size);
        for (int p = 0; p < sp.size; ++p) {
          sp.off[p] = (int)rs(cut[p]);
          sp.cnt[p] = (int)(rs(cut[p + 1]) - rs(cut[p]));
        }
        row_lo = cut[sp.rank];
        row_hi = cut[sp.rank + 1];
        sp.lo = rs(row_lo);
        sp.hi = rs(row_hi);
        sp.band = rs(row_lo + 1) - sp.lo;
        sp.ghost = sp.rank + 1 < sp.size ? rs(row_hi + 1) - sp.hi : 0;
      }
    }
    a.clear();
    b.clear();
    a.reserve((size_t)(3.5 * n * (row_hi - row_lo) / std::max<PetscInt>(1, ny)) + 16);
    b.reserve(a.capacity());
    const PetscInt nb_dx[4] = {1, -1, 0, 1}, nb_dy[4] = {0, 1, 1, 1};
    for (PetscInt iy = row_lo; iy < row_hi; ++iy)
      for (PetscInt ix = 0; ix < nx; ++ix) {
        const PetscInt c = iy * nx + ix;
        for (PetscInt p = start[c]; p < start[c + 1]; ++p) {
          const double xp = g.x[p], yp = g.y[p], rp = g.r[p];
          for (PetscInt q = p + 1; q < start[c + 1]; ++q) {
            const double dx = min_image(g.x[q] - xp, g.Lx), dy = g.y[q] - yp, s = rp + g.r[q] + kSkin;
            if (dx * dx + dy * dy < s * s) { a.push_back((int)p); b.push_back((int)q); }
          }
          for (int m = 0; m < 4; ++m) {
            const PetscInt jy = iy + nb_dy[m];
            if (jy >= ny) continue;
            const PetscInt jx = ((ix + nb_dx[m]) % nx + nx) % nx;
            const PetscInt d = jy * nx + jx;
            for (PetscInt q = start[d]; q < start[d + 1]; ++q) {
              const double dx = min_image(g.x[q] - xp, g.Lx), dy = g.y[q] - yp, s = rp + g.r[q] + kSkin;
              if (dx * dx + dy * dy < s * s) { a.push_back((int)p); b.push_back((int)q); }
            }
          }
        }
      }
    x0 = g.x;
    y0 = g.y;
    H0 = g.H;
  }

  // Largest squared displacement of disks [lo, hi) since the build (y in the frame of H0).
  double max_disp2(const Geometry &g, PetscInt lo = 0, PetscInt hi = -1) const
  {
    const double f = H0 / g.H;
    double m2 = 0;
    if (hi < 0) hi = g.size();
    for (PetscInt k = lo; k < hi; ++k) {
      const double dx = min_image(g.x[k] - x0[k], g.Lx), dy = g.y[k] * f - y0[k];
      m2 = std::max(m2, dx * dx + dy * dy);
    }
    return m2;
  }
  // True when some pair may have come within reach without being listed.
  bool stale_from(const Geometry &g, double m2) const { return 2 * std::sqrt(m2) + std::abs(1 - g.H / H0) * (1.0 + kSkin) > kSkin; }
  bool stale(const Geometry &g) const { return stale_from(g, max_disp2(g)); }
};

struct PassResult {
  double max_overlap = 0, sum_overlap = 0;
  PetscInt overlapping = 0;
};

// One Gauss-Seidel projection: every overlapping pair pushed apart by its overlap (half
// each), then the walls (disks [lo, hi); hi < 0: every disk).
PassResult project(Geometry &g, const PairList &pl, std::vector<double> &slab_sum, std::vector<double> &slab_cnt, PetscInt lo = 0, PetscInt hi = -1)
{
  if (hi < 0) hi = g.size();
  PassResult res;
  const PetscInt ns = (PetscInt)slab_sum.size();
  const double inv_h = ns / g.H;
  std::fill(slab_sum.begin(), slab_sum.end(), 0.0);
  std::fill(slab_cnt.begin(), slab_cnt.end(), 0.0);
  double *x = g.x.data(), *y = g.y.data();
  const double *r = g.r.data();
  const double L = g.Lx;
  const size_t np = pl.a.size();
  for (size_t p = 0; p < np; ++p) {
    const int i = pl.a[p], j = pl.b[p];
    const double dx = min_image(x[j] - x[i], L), dy = y[j] - y[i], s = r[i] + r[j];
    const double d2 = dx * dx + dy * dy;
    if (d2 >= s * s) continue;
    const double d = std::sqrt(d2);
    const double o = s - d;
    if (d < 1e-12) { y[j] += o; continue; }
    const double f = 0.5 * o / d;
    x[i] -= f * dx;
    y[i] -= f * dy;
    x[j] += f * dx;
    y[j] += f * dy;
    res.max_overlap = std::max(res.max_overlap, o);
    res.sum_overlap += o;
    res.overlapping++;
    const PetscInt sl = std::min(ns - 1, std::max<PetscInt>(0, (PetscInt)(0.5 * (y[i] + y[j]) * inv_h)));
    slab_sum[sl] += o;
    slab_cnt[sl] += 1;
  }
  for (PetscInt k = lo; k < hi; ++k) {
    const double ylo = r[k], yhi = g.H - r[k];
    if (y[k] < ylo) { res.max_overlap = std::max(res.max_overlap, ylo - y[k]); y[k] = ylo; }
    else if (y[k] > yhi) { res.max_overlap = std::max(res.max_overlap, y[k] - yhi); y[k] = yhi; }
  }
  return res;
}

// Compression (e < 0) or expansion (e > 0) along y, slab by slab: the box [0, H] is cut
// into ns equal slabs and slab s is strained by exp(e[s]); the map of y is continuous and
// piecewise linear, applied to the disks' bottom points (y - r) so that the disks on the
// bottom wall stay on it. A uniform e is an affine compression; per-slab strains let every
// slab jam at the same overlap (a single affine factor leaves slack where the Gauss-Seidel
// projection jams first: the bottom of the box).
void strain_y(Geometry &g, const std::vector<double> &e, PetscInt lo = 0, PetscInt hi = -1)
{
  if (hi < 0) hi = g.size();
  const PetscInt ns = (PetscInt)e.size();
  const double h = g.H / ns;
  std::vector<double> base(ns + 1, 0.0), f(ns);
  for (PetscInt k = 0; k < ns; ++k) {
    f[k] = std::exp(e[k]);
    base[k + 1] = base[k] + h * f[k];
  }
  for (PetscInt k = lo; k < hi; ++k) {
    const double u = g.y[k] - g.r[k];
    const PetscInt sl = std::min(ns - 1, std::max<PetscInt>(0, (PetscInt)(u / h)));
    g.y[k] = g.r[k] + base[sl] + (u - sl * h) * f[sl];
  }
  g.H = base[ns];
}

// -cd_grow_split: the ranks' bands exchanged after a pass (see Split). Deltas of the
// ghosts go up to their owner, then the owner's first row (positions and heavy-ball
// displacements) comes back down. pack: the arrays exchanged.
PetscErrorCode split_exchange_deltas(const Split &sp, Geometry &g, const std::vector<double> &gx0, const std::vector<double> &gy0, std::vector<double> &buf_s,
                                     std::vector<double> &buf_r)
{
  PetscFunctionBeginUser;
  const int up = sp.rank + 1 < sp.size ? sp.rank + 1 : MPI_PROC_NULL, down = sp.rank > 0 ? sp.rank - 1 : MPI_PROC_NULL;
  buf_s.resize(2 * (size_t)sp.ghost);
  for (PetscInt q = 0; q < sp.ghost; ++q) {
    buf_s[2 * q] = g.x[sp.hi + q] - gx0[q];
    buf_s[2 * q + 1] = g.y[sp.hi + q] - gy0[q];
  }
  const PetscInt nr = down == MPI_PROC_NULL ? 0 : sp.band;
  buf_r.resize(2 * (size_t)nr);
  PetscCallMPI(MPI_Sendrecv(buf_s.data(), (int)buf_s.size(), MPI_DOUBLE, up, 71, buf_r.data(), (int)buf_r.size(), MPI_DOUBLE, down, 71, sp.comm, MPI_STATUS_IGNORE));
  for (PetscInt q = 0; q < nr; ++q) {
    g.x[sp.lo + q] += buf_r[2 * q];
    g.y[sp.lo + q] += buf_r[2 * q + 1];
  }
  PetscFunctionReturn(0);
}

PetscErrorCode split_exchange_band(const Split &sp, Geometry &g, std::vector<double> &vx, std::vector<double> &vy, std::vector<double> &buf_s, std::vector<double> &buf_r)
{
  PetscFunctionBeginUser;
  const int up = sp.rank + 1 < sp.size ? sp.rank + 1 : MPI_PROC_NULL, down = sp.rank > 0 ? sp.rank - 1 : MPI_PROC_NULL;
  const int w = vx.empty() ? 2 : 4;
  const PetscInt ns = down == MPI_PROC_NULL ? 0 : sp.band;
  buf_s.resize((size_t)w * ns);
  for (PetscInt q = 0; q < ns; ++q) {
    buf_s[w * q] = g.x[sp.lo + q];
    buf_s[w * q + 1] = g.y[sp.lo + q];
    if (w == 4) {
      buf_s[w * q + 2] = vx[sp.lo + q];
      buf_s[w * q + 3] = vy[sp.lo + q];
    }
  }
  buf_r.resize((size_t)w * sp.ghost);
  PetscCallMPI(MPI_Sendrecv(buf_s.data(), (int)buf_s.size(), MPI_DOUBLE, down, 72, buf_r.data(), (int)buf_r.size(), MPI_DOUBLE, up, 72, sp.comm, MPI_STATUS_IGNORE));
  for (PetscInt q = 0; q < sp.ghost; ++q) {
    g.x[sp.hi + q] = buf_r[w * q];
    g.y[sp.hi + q] = buf_r[w * q + 1];
    if (w == 4) {
      vx[sp.hi + q] = buf_r[w * q + 2];
      vy[sp.hi + q] = buf_r[w * q + 3];
    }
  }
  PetscFunctionReturn(0);
}

// Every rank's own disks gathered into every rank's copy (before a list build).
PetscErrorCode split_gather(const Split &sp, std::initializer_list<std::vector<double> *> arrays)
{
  PetscFunctionBeginUser;
  for (std::vector<double> *v : arrays) {
    if (v->empty()) continue;
    PetscCallMPI(MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_DATATYPE_NULL, v->data(), sp.cnt.data(), sp.off.data(), MPI_DOUBLE, sp.comm));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode grow_geometry(const SceneParams &sp, Geometry &g, Progress &prog, GrowStats *st)
{
  PetscFunctionBeginUser;
  const double t0 = MPI_Wtime();
  const double A = g.area();
  const double H_jam_guess = A / (g.Lx * kPhiJamGuess);
  Split split;
  split.comm = PETSC_COMM_WORLD;
  PetscCallMPI(MPI_Comm_size(split.comm, &split.size));
  PetscCallMPI(MPI_Comm_rank(split.comm, &split.rank));
  if (!sp.grow_split) split.size = 1;  // every rank computes the whole geometry
  Split *spl = split.size > 1 ? &split : nullptr;
  PairList pl;
  // One controller: the box height follows the mean overlap m of the overlapping pairs
  // towards a target tau, ln H += clamp(k (m - tau), +-rate); tau starts at
  // -cd_grow_overlap (the fast, soft compression through the jamming point) and is
  // divided by 10 each time H has settled (the first target: after -cd_grow_first_passes
  // passes from phi 0.8 on unless -cd_grow_settle,
  // where the packing creeps towards the density of the dynamic compression, 1000 at the
  // others), down to -cd_grow_final_overlap (the packing just jammed:
  // every contact of the network closed by a small overlap, which the CD relaxation's
  // first step removes).
  const double eps1 = sp.grow_overlap, eps2 = sp.grow_final_overlap;
  double tau = eps1;
  PetscInt pass = 0, rebuilds = 1, window_start = 0, level_passes = 0;
  bool level_started = false;
  double lnH_window = std::log(g.H), rate = 0;
  PassResult res;
  bool done = false;
  const PetscInt ns = std::max<PetscInt>(1, (PetscInt)std::floor(H_jam_guess / 5.0));  // slabs of ~5 d when jammed
  std::vector<double> ssum(ns), scnt(ns), strain(ns), red(2 * ns + 2), gx0, gy0, bs, br;
  const double beta = sp.grow_momentum;
  std::vector<double> vx(beta > 0 ? g.size() : 0, 0.0), vy(vx.size(), 0.0), xo, yo;
  pl.build(g, {&vx, &vy}, spl);
  for (pass = 0; pass < sp.grow_passes && !done; ++pass) {
    const bool on = split.on;
    // Own disks [lo, hi) and, split, the ghosts [hi, hi + ghost) (moved here, owned above).
    const PetscInt lo = on ? split.lo : 0, hi = on ? split.hi : g.size(), hg = on ? split.hi + split.ghost : g.size();
    // Heavy-ball step: each disk keeps -cd_grow_momentum of its last pass's displacement
    // (the projection then acts like inelastic collisions), which lets the packing
    // rearrange towards the density of the dynamic compression.
    const PetscInt nd = g.size();
    if (beta > 0) {
      xo.resize(nd);
      yo.resize(nd);
      double *x = g.x.data(), *y = g.y.data(), *px = xo.data(), *py = yo.data();
      const double *ux = vx.data(), *uy = vy.data();
      for (PetscInt q = lo; q < hg; ++q) {
        px[q] = x[q];
        py[q] = y[q];
        x[q] += beta * ux[q];
        y[q] += beta * uy[q];
      }
    }
    if (on) {
      gx0.assign(g.x.begin() + hi, g.x.begin() + hg);
      gy0.assign(g.y.begin() + hi, g.y.begin() + hg);
    }
    res = project(g, pl, ssum, scnt, lo, hi);
    if (on) {
      PetscCall(split_exchange_deltas(split, g, gx0, gy0, bs, br));
      std::copy(ssum.begin(), ssum.end(), red.begin());
      std::copy(scnt.begin(), scnt.end(), red.begin() + ns);
      red[2 * ns] = res.sum_overlap;
      red[2 * ns + 1] = (double)res.overlapping;
      PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, red.data(), (int)red.size(), MPI_DOUBLE, MPI_SUM, split.comm));
      PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &res.max_overlap, 1, MPI_DOUBLE, MPI_MAX, split.comm));
      std::copy(red.begin(), red.begin() + ns, ssum.begin());
      std::copy(red.begin() + ns, red.begin() + 2 * ns, scnt.begin());
      res.sum_overlap = red[2 * ns];
      res.overlapping = (PetscInt)red[2 * ns + 1];
    }
    if (beta > 0) {
      const double *x = g.x.data(), *y = g.y.data(), *px = xo.data(), *py = yo.data();
      double *ux = vx.data(), *uy = vy.data();
      for (PetscInt q = lo; q < hi; ++q) {
        ux[q] = x[q] - px[q];
        uy[q] = y[q] - py[q];
      }
    }
    const double m = res.overlapping ? res.sum_overlap / res.overlapping : 0.0;
    const double H_before = g.H;
    for (PetscInt k = 0; k < ns; ++k) {
      const double ms = scnt[k] > 0 ? ssum[k] / scnt[k] : 0.0;
      // Far from jamming (few or small overlaps) at the full rate, then proportional.
      strain[k] = ms < 0.25 * tau ? -sp.grow_rate : std::max(-sp.grow_rate, std::min(sp.grow_rate, 0.05 * (ms - tau)));
    }
    strain_y(g, strain, lo, hi);
    if (on) PetscCall(split_exchange_band(split, g, vx, vy, bs, br));
    rate = std::log(g.H / H_before);
    // The pass cap of a level counts from solid fraction 0.8 on (no random packing of these
    // disks jams below it; before, the overlaps are those of collisions).
    if (A / (g.Lx * g.H) >= 0.8) level_started = true;
    if (pass - window_start >= 100) {
      // Settled: H moved by less than the target overlap over 100 passes (or 1000 passes
      // at the final target).
      if (level_started) level_passes += pass - window_start;
      if (std::abs(std::log(g.H) - lnH_window) < (tau >= eps1 ? sp.grow_settle : 0.05) * tau || level_passes >= (tau >= eps1 ? sp.grow_first_passes : 1000)) {
        if (tau <= eps2) done = true;
        tau = std::max(eps2, 0.1 * tau);
        level_passes = 0;
      }
      window_start = pass;
      lnH_window = std::log(g.H);
    }
    double m2 = pl.max_disp2(g, lo, hi);
    if (on) PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &m2, 1, MPI_DOUBLE, MPI_MAX, split.comm));
    if (pl.stale_from(g, m2)) {
      if (on) PetscCall(split_gather(split, {&g.x, &g.y, &vx, &vy}));
      pl.build(g, {&vx, &vy}, spl);
      ++rebuilds;
    }
    if (prog.due_local()) {
      const double el = prog.elapsed(), phi = A / (g.Lx * g.H);
      const double pps = (pass + 1) / std::max(1e-9, MPI_Wtime() - t0);
      std::string left = "?";
      if (rate < 0 && g.H > H_jam_guess) left = fmt_time(std::log(g.H / H_jam_guess) / -rate / pps);
      else {
        // At most the rest of this target's pass cap, then 1000 passes per remaining target.
        const double cap_now = tau >= eps1 ? (double)sp.grow_first_passes : 1000.0;
        const double rest = std::max(0.0, cap_now - (double)(level_passes + pass - window_start)) + 1000 * std::round(std::log10(std::max(1.0, tau / eps2)));
        left = "<= " + fmt_time(rest / pps) + " (annealing)";
      }
      PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                            "  packing geometry: pass %" PetscInt_FMT " phi %.4f (jamming ~%.2f) mean overlap %.2e (target %.1e) max %.2e (%.0f passes/s, %s, left %s)\n",
                            pass, phi, kPhiJamGuess, m, tau, res.max_overlap, pps, fmt_time(el).c_str(), left.c_str()));
    }
  }
  (void)H_jam_guess;
  // Canonical order: cell order of the final positions (the disks' ids), the same on
  // every rank.
  if (split.on) PetscCall(split_gather(split, {&g.x, &g.y}));
  pl.build(g);
  st->passes = pass;
  st->phi_geometry = A / (g.Lx * g.H);
  st->t_geometry = MPI_Wtime() - t0;
  if (!prog.quiet())
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  packing geometry: done, %" PetscInt_FMT " passes (%" PetscInt_FMT " list builds%s), phi %.4f, max overlap %.2e, %s\n", pass,
                          rebuilds, spl ? ", split over the ranks" : "", st->phi_geometry, res.max_overlap, fmt_time(st->t_geometry).c_str()));
  PetscCheck(done, PETSC_COMM_WORLD, PETSC_ERR_NOT_CONVERGED,
             "packing geometry: %" PetscInt_FMT " passes (-cd_grow_passes) without settling at the mean overlap -cd_grow_final_overlap %g (largest now %g)", sp.grow_passes,
             eps2, res.max_overlap);
  PetscFunctionReturn(0);
}

// Removes the geometry's overlaps geometrically: every radius is multiplied by 1 - e, e
// the largest overlap of a pair over its radius sum (and of a disk at a wall over its
// radius), so that every contact of the network is open by a gap in [0, e d] (the CD
// relaxation then only has to find forces: an overlap is a Signorini velocity target
// -g/dt that a tall column can only meet by moving as a whole). Returns e.
double open_overlaps(Geometry &g)
{
  PairList pl;
  pl.build(g);
  double e = 0;
  for (size_t p = 0; p < pl.a.size(); ++p) {
    const int i = pl.a[p], j = pl.b[p];
    const double dx = min_image(g.x[j] - g.x[i], g.Lx), dy = g.y[j] - g.y[i], s = g.r[i] + g.r[j];
    const double d = std::sqrt(dx * dx + dy * dy);
    if (d < s) e = std::max(e, (s - d) / s);
  }
  for (PetscInt k = 0; k < g.size(); ++k) {
    e = std::max(e, (g.r[k] - g.y[k]) / g.r[k]);
    e = std::max(e, (g.y[k] + g.r[k] - g.H) / g.r[k]);
  }
  e *= 1.0 + 1e-6;
  for (double &r : g.r) r *= 1 - e;
  return e;
}

// -cd_grow_cache FILE: the geometry's result (Lx, H, then x, y, r of every disk, binary,
// preceded by n and the seed) is read from FILE when it exists and was made for the same
// disks count, seed and Lx; else computed and written there (rank 0). For repeating the
// relaxation without the geometry.
PetscErrorCode read_geometry_cache(const SceneParams &sp, double Lx, Geometry *g, bool *ok)
{
  PetscFunctionBeginUser;
  *ok = false;
  FILE *f = std::fopen(sp.grow_cache.c_str(), "rb");
  if (!f) PetscFunctionReturn(0);
  long long hdr[2] = {0, 0};
  double dims[2] = {0, 0};
  bool good = std::fread(hdr, sizeof hdr, 1, f) == 1 && std::fread(dims, sizeof dims, 1, f) == 1 && hdr[0] == (long long)sp.n &&
              hdr[1] == (long long)sp.seed && dims[0] == Lx;
  if (good) {
    g->Lx = dims[0];
    g->H = dims[1];
    for (std::vector<double> *v : {&g->x, &g->y, &g->r}) {
      v->resize(sp.n);
      good = good && std::fread(v->data(), sizeof(double), sp.n, f) == (size_t)sp.n;
    }
  }
  std::fclose(f);
  PetscCheck(good, PETSC_COMM_SELF, PETSC_ERR_FILE_UNEXPECTED, "-cd_grow_cache %s was not written for %" PetscInt_FMT " disks, seed %d, Lx %g", sp.grow_cache.c_str(), sp.n, (int)sp.seed, Lx);
  *ok = true;
  PetscFunctionReturn(0);
}

PetscErrorCode write_geometry_cache(const SceneParams &sp, const Geometry &g)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(PETSC_COMM_WORLD, &rank));
  if (rank == 0) {
    FILE *f = std::fopen(sp.grow_cache.c_str(), "wb");
    PetscCheck(f, PETSC_COMM_SELF, PETSC_ERR_FILE_OPEN, "cannot write -cd_grow_cache %s", sp.grow_cache.c_str());
    const long long hdr[2] = {(long long)sp.n, (long long)sp.seed};
    const double dims[2] = {g.Lx, g.H};
    std::fwrite(hdr, sizeof hdr, 1, f);
    std::fwrite(dims, sizeof dims, 1, f);
    for (const std::vector<double> *v : {&g.x, &g.y, &g.r}) std::fwrite(v->data(), sizeof(double), v->size(), f);
    std::fclose(f);
  }
  PetscCallMPI(MPI_Barrier(PETSC_COMM_WORLD));
  PetscFunctionReturn(0);
}

// The scene of the geometry: disks in its order (ids 0..n-1), bottom wall fixed at 0, top
// wall at H under the pressure (mass: one layer of disks unless -cd_wall_mass).
void geometry_scene(const SceneParams &sp, const Geometry &g, Scene *s)
{
  s->p.clear();
  s->p.reserve(g.size());
  for (PetscInt k = 0; k < g.size(); ++k) s->p.add_disk(g.id.empty() ? k : (PetscInt)g.id[k], g.x[k], g.y[k], g.r[k], s->mat.rho);
  s->walls.clear();
  Wall bot;
  bot.name = "bottom"; bot.axis = 1; bot.side = +1; bot.pos = 0; bot.mu = sp.mu_wall;
  Wall top;
  top.name = "top"; top.axis = 1; top.side = -1; top.pos = g.H; top.mu = sp.mu_wall;
  top.mass = sp.wall_mass > 0 ? sp.wall_mass : 0.6388 * s->mat.rho * g.Lx / 0.9;
  top.force = -sp.pressure * g.Lx;
  s->walls.push_back(bot);
  s->walls.push_back(top);
  s->box = Box{0.0, g.Lx, 0.0, g.H, true};
  s->pressure = sp.pressure;
  s->dt = sp.dt;
  s->n_global = g.size();
  s->p.n_native = s->p.size();
}

// ---------------------------------------------------------------------------------------
// Phase 2: CD relaxation on the distributed engine.

// Sum over the ranks of the normal impulses on each wall, / dt.
PetscErrorCode wall_normal_forces(const Simulation &sim, std::vector<double> *f)
{
  PetscFunctionBeginUser;
  std::vector<double> loc(sim.scene.walls.size(), 0.0);
  const ContactList &pw = sim.contacts.pw;
  for (PetscInt k = 0; k < pw.n_owned; ++k) loc[pw.row[k].j] += pw.row[k].rn / sim.scene.dt;
  f->assign(loc.size(), 0.0);
  PetscCallMPI(MPI_Allreduce(loc.data(), f->data(), (int)loc.size(), MPI_DOUBLE, MPI_SUM, sim.comm));
  PetscFunctionReturn(0);
}

void zero_velocities(Simulation &sim)
{
  Particles &p = sim.scene.p;
  std::fill(p.vx.begin(), p.vx.end(), 0.0);
  std::fill(p.vy.begin(), p.vy.end(), 0.0);
  std::fill(p.w.begin(), p.w.end(), 0.0);
  for (Wall &w : sim.scene.walls) w.v_normal = 0;
}

// Every rank's natives gathered into the whole scene, in id order, on every rank.
PetscErrorCode gather_scene(const Simulation &sim, Scene *out)
{
  PetscFunctionBeginUser;
  const Particles &p = sim.scene.p;
  const int nloc = (int)p.n_native;
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(sim.comm, &size));
  std::vector<int> cnt(size), off(size + 1, 0);
  PetscCallMPI(MPI_Allgather(&nloc, 1, MPI_INT, cnt.data(), 1, MPI_INT, sim.comm));
  for (int r = 0; r < size; ++r) off[r + 1] = off[r] + cnt[r];
  const PetscInt n = off[size];
  std::vector<PetscInt> gid(n);
  PetscCallMPI(MPI_Allgatherv(p.gid.data(), nloc, MPIU_INT, gid.data(), cnt.data(), off.data(), MPIU_INT, sim.comm));
  Scene &s = *out;
  s.p.clear();
  s.p.resize(n);
  for (PetscInt k = 0; k < n; ++k) {
    PetscCheck(gid[k] >= 0 && gid[k] < n, sim.comm, PETSC_ERR_PLIB, "gathered id %" PetscInt_FMT " out of range", gid[k]);
    s.p.gid[gid[k]] = gid[k];
  }
  std::vector<double> buf(n);
  for (int f = 0; f < kParticleFieldCount; ++f) {
    const std::vector<double> &src = p.*(kParticleFields[f].member);
    PetscCallMPI(MPI_Allgatherv(src.data(), nloc, MPI_DOUBLE, buf.data(), cnt.data(), off.data(), MPI_DOUBLE, sim.comm));
    std::vector<double> &dst = s.p.*(kParticleFields[f].member);
    for (PetscInt k = 0; k < n; ++k) dst[gid[k]] = buf[k];
  }
  s.p.n_native = n;
  s.n_global = n;
  PetscFunctionReturn(0);
}

// Every rank's warm-start memory merged (sorted by key; a key held by several ranks, a
// row shared across a boundary, is kept once).
PetscErrorCode gather_memory(const ImpulseMemory &m, MPI_Comm comm, ImpulseMemory *out)
{
  PetscFunctionBeginUser;
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  const int nloc = (int)m.key.size();
  std::vector<int> cnt(size), off(size + 1, 0);
  PetscCallMPI(MPI_Allgather(&nloc, 1, MPI_INT, cnt.data(), 1, MPI_INT, comm));
  for (int r = 0; r < size; ++r) off[r + 1] = off[r] + cnt[r];
  const int n = off[size];
  std::vector<std::uint64_t> key(n);
  std::vector<double> rn(n), rt(n);
  PetscCallMPI(MPI_Allgatherv(m.key.data(), nloc, MPI_UINT64_T, key.data(), cnt.data(), off.data(), MPI_UINT64_T, comm));
  PetscCallMPI(MPI_Allgatherv(m.rn.data(), nloc, MPI_DOUBLE, rn.data(), cnt.data(), off.data(), MPI_DOUBLE, comm));
  PetscCallMPI(MPI_Allgatherv(m.rt.data(), nloc, MPI_DOUBLE, rt.data(), cnt.data(), off.data(), MPI_DOUBLE, comm));
  std::vector<int> idx(n);
  for (int q = 0; q < n; ++q) idx[q] = q;
  std::sort(idx.begin(), idx.end(), [&](int a, int b) { return key[a] < key[b]; });
  *out = ImpulseMemory();
  for (int q : idx) {
    if (!out->key.empty() && out->key.back() == key[q]) continue;
    out->key.push_back(key[q]);
    out->rn.push_back(rn[q]);
    out->rt.push_back(rt[q]);
    out->tr.push_back(0.0);
  }
  PetscFunctionReturn(0);
}

// Gauss-Seidel projection passes (no compression, no momentum) on the whole packing with
// the top wall resting on the highest disk, until the largest overlap is below tol or
// `cap` passes: removes the overlaps that the relaxation's longer steps left, moving each
// overlapping pair just into contact (the network stays closed). Returns the passes.
PetscInt project_free_top(Geometry &g, double tol, PetscInt cap, double *max_overlap)
{
  PairList pl;
  pl.build(g);
  std::vector<double> ss(1), sc(1);
  PassResult res;
  PetscInt pass = 0;
  for (pass = 0; pass < cap; ++pass) {
    res = project(g, pl, ss, sc);
    double top = 0;
    for (PetscInt k = 0; k < g.size(); ++k) top = std::max(top, g.y[k] + g.r[k]);
    g.H = top;
    if (res.max_overlap < tol) break;
    if (pl.stale(g)) pl.build(g);
  }
  *max_overlap = res.max_overlap;
  return pass + 1;
}

PetscErrorCode relax(const SceneParams &sp, Scene *s, Progress &prog, GrowStats *st)
{
  PetscFunctionBeginUser;
  const double t0 = MPI_Wtime();
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(PETSC_COMM_WORLD, &size));
  auto sim = std::make_unique<Simulation>();
  sim->comm = PETSC_COMM_WORLD;
  sim->scene = std::move(*s);
  sim->scene.mat.mu_p = sp.mu;
  for (Wall &w : sim->scene.walls) w.mu = sp.mu_wall;
  sim->solver.type = "nlgs";
  sim->solver.convergence = Convergence::Natural;
  sim->solver.tol = sp.packing_tol;
  sim->solver.max_sweeps = sp.packing_sweeps;
  sim->solver.check_interval = 10;
  sim->solver.seed = sp.seed;
  sim->solver.coarse_slab = sp.packing_coarse;
  sim->solver.coarse_overlap = sp.packing_coarse_overlap;
  sim->solver.islands = IslandsMode::Off;  // the prepared states of before the islands' default auto
  PetscCall(sim->setup());
  std::unique_ptr<Distributed> dist;
  if (size > 1) {
    DecomposeOptions dopt;
    dopt.type = "orb";
    dopt.lb_threshold = -1;  // no time-based balancing: the relaxation is reproducible
    PetscCall(DistributedSetup(*sim, dopt, &dist));
  }
  const double PLx = sp.pressure * sim->scene.box.Lx();
  const double n = (double)sim->scene.n_global;
  // Stages. settle: the top wall pushes with -cd_packing_load times P Lx and the solves
  // stop at 20 -cd_packing_tol, so the network closes (and the geometry's overlaps open)
  // in few steps: a quasi-static step moves a disk by ~dt^2 F / M, and a rigid packing's
  // equilibrium scales with its load. Then the load comes down by factors of ~3 to P Lx,
  // with solves to -cd_packing_tol, the impulses scaled with it: the overlaps a solve
  // leaves scale with the load too, and under a load much smaller than the one they were
  // made under their Signorini correction (u_n = -g/dt) would lift the packing off the
  // bottom wall. Each stage ends when its solves converge with both walls carrying the
  // load within 2 -cd_packing_wall_tol (the last: -cd_packing_wall_tol) for 2 steps.
  PetscInt k = 0, good = 0, stage_steps = 0;
  std::vector<double> fw;
  double ratio_b = 0, ratio_t = 0, ke = 0;
  std::vector<double> loads;
  {
    const int nl = (int)std::ceil(std::log(sp.packing_load) / std::log(3.0));
    for (int j = 0; j <= nl; ++j) loads.push_back(nl > 0 ? std::pow(sp.packing_load, 1.0 - (double)j / nl) : 1.0);
    if (sp.packing_load > 1) loads.insert(loads.begin(), loads.front());  // the loose settle stage
  }
  // Time step of each stage: -cd_packing_dt_factor times the scene's in all but the last
  // (a quasi-static step moves a disk by dt^2 F / M and an overlap g asks for -g/dt).
  // Without a load ramp, the time step comes down to -cd_dt by factors of ~3 instead.
  const double dt0 = sim->scene.dt;
  std::vector<double> dts(loads.size(), dt0 * sp.packing_dt_factor);
  if (sp.packing_dt_factor > 1 && loads.size() == 1) {
    loads.assign(2, 1.0);
    dts.assign(2, dt0 * sp.packing_dt_factor);
  }
  dts.back() = dt0;
  sim->scene.dt = dts[0];
  size_t stage = 0;
  const double force0 = sim->scene.walls[1].force;
  sim->scene.walls[1].force = force0 * loads[0];
  sim->solver.tol = loads.size() > 1 && sp.packing_load > 1 ? 20 * sp.packing_tol : sp.packing_tol;
  const PetscInt stage_cap = std::max<PetscInt>(2, sp.packing_steps / (PetscInt)loads.size());
  bool done = false;
  for (k = 0; k < sp.packing_steps && !done; ++k) {
    PetscCall(sim->step());
    ++stage_steps;
    ke = sim->kinetic_energy() / n;
    zero_velocities(*sim);
    PetscCall(wall_normal_forces(*sim, &fw));
    const double lf = loads[stage];
    const bool last = stage + 1 == loads.size();
    ratio_b = fw[0] / (PLx * lf);
    ratio_t = fw[1] / (PLx * lf);
    st->relax_sweeps += sim->last.solve.sweeps;
    const double wtol = last ? sp.packing_wall_tol : 2 * sp.packing_wall_tol;
    const bool ok = sim->last.solve.status == SolveStatus::Converged && sim->last.max_penetration <= 1e-3 &&
                    std::abs(ratio_b - 1) <= wtol && std::abs(ratio_t - 1) <= wtol;
    good = ok ? good + 1 : 0;
    done = last && good >= 2;
    if (prog.due(PETSC_COMM_WORLD, done)) {
      const double el = MPI_Wtime() - t0;
      PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                            "  packing relaxation: stage %d/%d (load %.3g P) step %" PetscInt_FMT " (cap %" PetscInt_FMT ") sweeps %" PetscInt_FMT " %s error %.2e (tol %.0e) overlap %.2e ke/n %.1e wall force / load: bottom %.4f top %.4f (%.2f steps/s, %s)\n",
                            (int)stage + 1, (int)loads.size(), lf, k + 1, sp.packing_steps, sim->last.solve.sweeps, to_string(sim->last.solve.status), sim->last.solve.error,
                            sim->solver.tol, sim->last.max_penetration, ke, ratio_b, ratio_t, (k + 1) / std::max(el, 1e-9), fmt_time(el).c_str()));
    }
    if (!last && (good >= 2 || stage_steps >= stage_cap)) {
      const double f = loads[stage + 1] / loads[stage] * dts[stage + 1] / dts[stage];
      sim->scene.dt = dts[stage + 1];
      ++stage;
      stage_steps = 0;
      good = 0;
      sim->scene.walls[1].force = force0 * loads[stage];
      sim->solver.tol = sp.packing_tol;
      for (double &v : sim->memory.rn) v *= f;
      for (double &v : sim->memory.rt) v *= f;
      for (double &v : sim->memory.tr) v *= f;
      if (dts[stage] < dts[stage - 1]) {
        // Shorter step: the overlaps the longer steps left (~ their residual velocity times
        // their dt) would ask for -g/dt, the whole column expanding at once. They are
        // removed geometrically instead (projection passes on the whole packing, the top
        // wall on the highest disk), and the relaxation goes on from the scaled impulses of
        // the longer steps on a freshly distributed scene.
        Scene whole;
        PetscCall(gather_scene(*sim, &whole));
        ImpulseMemory mem;
        PetscCall(gather_memory(sim->memory, sim->comm, &mem));
        Geometry g;
        g.Lx = sim->scene.box.Lx();
        g.H = sim->scene.walls[1].pos;
        g.x = whole.p.x;
        g.y = whole.p.y;
        g.r = whole.p.r;
        g.id.resize(g.x.size());
        for (size_t q = 0; q < g.id.size(); ++q) g.id[q] = (double)whole.p.gid[q];
        double mo = 0;
        const PetscInt np = project_free_top(g, 1e-10, 20000, &mo);
        if (!prog.quiet())
          PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  packing relaxation: overlaps of the longer steps removed (%" PetscInt_FMT " projection passes, largest now %.1e, top wall at %.6f)\n", np, mo, g.H));
        Scene next;
        next.mat = sim->scene.mat;
        geometry_scene(sp, g, &next);
        next.name = sim->scene.name;
        next.mat = sim->scene.mat;
        next.walls[0] = sim->scene.walls[0];
        Wall tw = sim->scene.walls[1];
        tw.pos = g.H;
        tw.v_normal = 0;
        next.walls[1] = tw;
        next.dt = dts[stage];
        dist.reset();
        auto sim2 = std::make_unique<Simulation>();
        sim2->comm = sim->comm;
        sim2->solver = sim->solver;
        sim2->scene = std::move(next);
        sim2->memory = std::move(mem);
        sim.reset();
        sim = std::move(sim2);
        PetscCall(sim->setup());
        if (size > 1) {
          DecomposeOptions dopt;
          dopt.type = "orb";
          dopt.lb_threshold = -1;
          PetscCall(DistributedSetup(*sim, dopt, &dist));
        }
      }
    }
  }
  const bool capped = !done;
  k = std::max<PetscInt>(0, k - 1);
  st->relax_steps = std::min(k + 1, sp.packing_steps);
  st->converged = !capped;
  st->error = sim->last.solve.error;
  st->max_overlap = sim->last.max_penetration;
  st->wall_ratio_bottom = ratio_b;
  st->wall_ratio_top = ratio_t;
  if (!st->converged)
    PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                          "warning: packing relaxation stopped at the -cd_packing_steps cap %" PetscInt_FMT " before the packing was an equilibrium (error %.2e, tol %.0e; overlap %.2e; bottom wall %.4f P Lx); raise -cd_packing_steps\n",
                          sp.packing_steps, st->error, sp.packing_tol, st->max_overlap, ratio_b));
  if (sim->scene.dt != dt0) {  // capped before the last stage: impulses at the scene's dt
    const double f = dt0 / sim->scene.dt;
    for (ContactList *L : {&sim->contacts.pp, &sim->contacts.pw})
      for (ContactRow &row : L->row) { row.rn *= f; row.rt *= f; }
    sim->scene.dt = dt0;
  }
  sim->scene.time = 0;
  sim->scene.step = 0;
  if (!sp.packing_save.empty()) {
    SnapshotWriter w;
    PetscCall(w.open(sp.packing_save, PETSC_COMM_WORLD));
    PetscCall(w.write(sim->scene, sim->contacts, PETSC_COMM_WORLD));
    PetscCall(w.close());
    if (!prog.quiet()) PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  packing written to %s.h5 (reuse with -cd_load %s.h5)\n", sp.packing_save.c_str(), sp.packing_save.c_str()));
  }
  Scene out;
  PetscCall(gather_scene(*sim, &out));
  out.name = sim->scene.name;
  out.walls = sim->scene.walls;
  out.box = sim->scene.box;
  out.box.yhi = out.walls[1].pos;
  out.mat = sim->scene.mat;
  out.dt = sim->scene.dt;
  out.pressure = sim->scene.pressure;
  dist.reset();
  sim.reset();
  *s = std::move(out);
  st->t_relax = MPI_Wtime() - t0;
  PetscFunctionReturn(0);
}

} // namespace

const char *PackingPrepResolved(const SceneParams &sp)
{
  if (sp.packing_prep == "auto") return sp.n >= kGrowAutoDisks ? "grow" : "compress";
  return sp.packing_prep.c_str();
}

PetscErrorCode PackingPresetApply(const std::string &name, SceneParams *sp)
{
  PetscFunctionBeginUser;
  for (const Preset &p : kPresets)
    if (name == p.name) {
      sp->preset = p.name;
      sp->name = "packing";
      sp->n = p.n;
      sp->lx = p.lx;
      sp->packing_prep = "grow";
      if (p.relax_steps > 0) sp->packing_steps = p.relax_steps;
      PetscFunctionReturn(0);
    }
  std::string known;
  for (const Preset &p : kPresets) known += std::string(known.empty() ? "" : ", ") + p.name;
  SETERRQ(PETSC_COMM_WORLD, PETSC_ERR_ARG_WRONG, "Unknown preset -cd_preset %s (known: %s)", name.c_str(), known.c_str());
}

PetscErrorCode PackingPresetFromCommandLine(SceneParams *sp)
{
  char name[64] = "";
  PetscBool set = PETSC_FALSE;
  PetscFunctionBeginUser;
  std::string help = "Named scene of the thesis (9.5.1, Fig. 9.7), a packing built with -cd_packing_prep grow:";
  for (const Preset &p : kPresets) help += std::string(" ") + p.name + " (" + p.what + ");";
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Scene preset options", "Scene");
  PetscCall(PetscOptionsString("-cd_preset", help.c_str(), "SceneBuild", name, name, sizeof(name), &set));
  PetscOptionsEnd();
  if (set) {
    PetscCheck(name[0], PETSC_COMM_WORLD, PETSC_ERR_ARG_WRONG, "-cd_preset needs a name (fig97_small, fig97_medium, fig97_large)");
    PetscCall(PackingPresetApply(name, sp));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode PackingOptionsFromCommandLine(SceneParams *sp)
{
  PetscBool set;
  char prep[32], save[PETSC_MAX_PATH_LEN];
  PetscFunctionBeginUser;
  PetscCall(PetscStrncpy(prep, sp->packing_prep.c_str(), sizeof(prep)));
  PetscCall(PetscStrncpy(save, sp->packing_save.c_str(), sizeof(save)));
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Packing preparation options", "Scene");
  PetscCall(PetscOptionsString("-cd_packing_prep", "Preparation of the packing scene: compress (the top wall compresses a loose placement until at rest), grow (slab-wise compression with a heavy-ball overlap projection until just jammed, then a quasi-static CD relaxation on the distributed engine to an equilibrium under P; docs/performance.md) or auto (grow from 1000 disks on: compress does not come to rest within its 5000-step cap from there)", "SceneBuild", prep, prep, sizeof(prep), &set));
  PetscCall(NscdOptionsReal("-cd_lx", "Width Lx of packings (0: from -cd_aspect)", "SceneBuild", sp->lx, &sp->lx, &set));
  PetscCall(NscdOptionsReal("-cd_grow_overlap", "grow: largest overlap (diameters) while compressing", "SceneBuild", sp->grow_overlap, &sp->grow_overlap, &set));
  PetscCall(NscdOptionsReal("-cd_grow_final_overlap", "grow: largest overlap the geometry leaves to the CD relaxation", "SceneBuild", sp->grow_final_overlap, &sp->grow_final_overlap, &set));
  PetscCall(NscdOptionsReal("-cd_grow_momentum", "grow: share of its last displacement a disk keeps at the next pass (0: plain projection)", "SceneBuild", sp->grow_momentum, &sp->grow_momentum, &set));
  PetscCall(NscdOptionsReal("-cd_grow_rate", "grow: largest relative compression of the box per pass", "SceneBuild", sp->grow_rate, &sp->grow_rate, &set));
  PetscCall(NscdOptionsInt("-cd_grow_passes", "grow: cap on geometry passes", "SceneBuild", sp->grow_passes, &sp->grow_passes, &set));
  PetscCall(NscdOptionsReal("-cd_packing_tol", "grow: natural-map tolerance of the CD relaxation", "SceneBuild", sp->packing_tol, &sp->packing_tol, &set));
  PetscCall(NscdOptionsInt("-cd_packing_sweeps", "grow: sweep cap per CD relaxation step", "SceneBuild", sp->packing_sweeps, &sp->packing_sweeps, &set));
  PetscCall(NscdOptionsInt("-cd_packing_steps", "grow: cap on CD relaxation steps", "SceneBuild", sp->packing_steps, &sp->packing_steps, &set));
  PetscCall(NscdOptionsReal("-cd_packing_load", "grow: if > 1, the relaxation first settles the packing under this many times the confining pressure with loose solves, then brings the load down to P by factors of ~3, the impulses scaled with it (the protocol before the coarse correction used 30; 1: under P throughout)", "SceneBuild", sp->packing_load, &sp->packing_load, &set));
  PetscCall(NscdOptionsReal("-cd_packing_wall_tol", "grow: the relaxation ends when both walls carry P Lx within this relative tolerance (and the solve converged)", "SceneBuild", sp->packing_wall_tol, &sp->packing_wall_tol, &set));
  PetscCall(NscdOptionsReal("-cd_progress_interval", "Seconds between the progress lines of the packing preparation (grow; none with -cd_quiet)", "SceneBuild", sp->progress_interval, &sp->progress_interval, &set));
  PetscCall(NscdOptionsReal("-cd_packing_coarse", "grow: slab height (diameters) of the coarse slab correction of the relaxation's nlgs solves (-cd_coarse_slab; 0: off, plain Gauss-Seidel, which needs O(layers^2) sweeps to carry the load through a tall sample)", "SceneBuild", sp->packing_coarse, &sp->packing_coarse, &set));
  PetscCall(NscdOptionsReal("-cd_packing_coarse_overlap", "grow: share of the overlaps' separation speed the relaxation's coarse corrections aim at (-cd_coarse_overlap)", "SceneBuild", sp->packing_coarse_overlap, &sp->packing_coarse_overlap, &set));
  PetscCall(NscdOptionsReal("-cd_packing_dt_factor", "grow (experimental, does not reach the criteria on tall samples yet): with -cd_packing_load 1, relax first with steps of this many times -cd_dt until both walls carry the load, remove the overlaps those steps leave by projection passes, then go on at -cd_dt (1: off)", "SceneBuild", sp->packing_dt_factor, &sp->packing_dt_factor, &set));
  PetscCall(NscdOptionsInt("-cd_grow_first_passes", "grow: passes at the first overlap target once the solid fraction exceeds 0.8 (the heavy-ball packing creeps denser there; with -cd_grow_settle > 0 it ends earlier once the box height settles)", "SceneBuild", sp->grow_first_passes, &sp->grow_first_passes, &set));
  PetscCall(NscdOptionsReal("-cd_grow_settle", "grow: if > 0, the first overlap target also ends when ln H moved by less than this times the target over 100 passes (0: it always lasts -cd_grow_first_passes, denser)", "SceneBuild", sp->grow_settle, &sp->grow_settle, &set));
  PetscCall(NscdOptionsReal("-cd_grow_skin", "grow: neighbour-list skin of the geometry (diameters; larger: more pairs per pass, fewer list builds)", "SceneBuild", sp->grow_skin, &sp->grow_skin, &set));
  PetscCall(PetscOptionsBool("-cd_grow_split", "grow: split the geometry's passes over the ranks by bands of cell rows (block Jacobi on the rows between bands, so the packing depends on the number of ranks; 0: every rank computes the whole geometry, the same packing on any number of ranks)", "SceneBuild", sp->grow_split, &sp->grow_split, &set));
  PetscCall(PetscOptionsBool("-cd_grow_open", "grow (experimental): open the geometry's overlaps before the CD relaxation by scaling every radius by 1 - (largest relative overlap)", "SceneBuild", sp->grow_open, &sp->grow_open, &set));
  {
    char cache[PETSC_MAX_PATH_LEN];
    PetscCall(PetscStrncpy(cache, sp->grow_cache.c_str(), sizeof(cache)));
    PetscCall(PetscOptionsString("-cd_grow_cache", "grow: file of the geometry's result: read when it exists (same disks, seed, Lx), else written after the geometry (to repeat the relaxation alone)", "SceneBuild", cache, cache, sizeof(cache), &set));
    sp->grow_cache = cache;
  }
  PetscCall(PetscOptionsString("-cd_packing_save", "grow: write the prepared packing (with its equilibrium impulses) to this base path (.h5/.xdmf); reuse it with -cd_load PATH.h5", "SceneBuild", save, save, sizeof(save), &set));
  PetscOptionsEnd();
  sp->packing_prep = prep;
  sp->packing_save = save;
  // -cd_packing_save is written by the grow preparation only: refuse it elsewhere instead of
  // ignoring it (a compressed packing would otherwise be lost silently).
  PetscCheck(sp->packing_save.empty() || (sp->name == "packing" && std::string(PackingPrepResolved(*sp)) == "grow"),
             PETSC_COMM_WORLD, PETSC_ERR_ARG_INCOMP,
             "-cd_packing_save writes the packing of -cd_packing_prep grow (here: -cd_scene %s, preparation %s); add -cd_packing_prep grow, or save with -cd_output",
             sp->name.c_str(), sp->name == "packing" ? PackingPrepResolved(*sp) : "none");
  // -cd_quiet belongs to the app (nscd-sim's run options); read here without listing it twice.
  PetscBool q = PETSC_FALSE;
  PetscCall(PetscOptionsGetBool(nullptr, nullptr, "-cd_quiet", &q, &set));
  sp->prep_quiet = q;
  PetscFunctionReturn(0);
}

PetscErrorCode BuildGrownPacking(const SceneParams &sp, Scene *s, GrowStats *stats)
{
  PetscFunctionBeginUser;
  GrowStats local;
  GrowStats *st = stats ? stats : &local;
  *st = GrowStats();
  PetscCheck(sp.grow_overlap > 0 && sp.grow_overlap < 0.5, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_grow_overlap %g must lie in (0, 0.5)", sp.grow_overlap);
  PetscCheck(sp.grow_final_overlap > 0 && sp.grow_final_overlap <= sp.grow_overlap, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
             "-cd_grow_final_overlap %g must lie in (0, -cd_grow_overlap]", sp.grow_final_overlap);
  PetscCheck(sp.grow_momentum >= 0 && sp.grow_momentum < 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_grow_momentum %g must lie in [0, 1)", sp.grow_momentum);
  PetscCheck(sp.grow_rate > 0 && sp.grow_rate < 0.1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_grow_rate %g must lie in (0, 0.1)", sp.grow_rate);
  PetscCheck(sp.grow_passes >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_grow_passes %" PetscInt_FMT " must be >= 1", sp.grow_passes);
  PetscCheck(sp.packing_tol > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_tol %g must be positive", sp.packing_tol);
  PetscCheck(sp.packing_sweeps >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_sweeps %" PetscInt_FMT " must be >= 1", sp.packing_sweeps);
  PetscCheck(sp.packing_steps >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_steps %" PetscInt_FMT " must be >= 1", sp.packing_steps);
  PetscCheck(sp.progress_interval >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_progress_interval %g must be >= 0", sp.progress_interval);
  PetscCheck(sp.packing_load >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_load %g must be >= 1", sp.packing_load);
  PetscCheck(sp.packing_coarse >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_coarse %g must be >= 0 (0: off)", sp.packing_coarse);
  PetscCheck(sp.grow_skin > 0 && sp.grow_skin <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_grow_skin %g must lie in (0, 1]", sp.grow_skin);
  PetscCheck(sp.packing_wall_tol > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_wall_tol %g must be positive", sp.packing_wall_tol);
  const double area = 0.6388 * sp.n / 0.82;
  const double Lx = sp.lx > 0 ? sp.lx : std::sqrt(area * sp.aspect);
  PetscCheck(Lx >= 4.0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
             "A packing of %" PetscInt_FMT " disks %s %g is narrower than 4 diameters: use more disks or a larger %s", sp.n, sp.lx > 0 ? "with -cd_lx" : "with aspect",
             sp.lx > 0 ? sp.lx : sp.aspect, sp.lx > 0 ? "-cd_lx" : "-cd_aspect");
  kPrintEvery = sp.progress_interval;
  kSkin = sp.grow_skin;
  Progress prog(sp.prep_quiet);
  Geometry g;
  PetscCall(random_placement(sp, Lx, &g));
  if (sp.prep_steps > 0) {
    if (!prog.quiet())
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "packing (grow): %" PetscInt_FMT " disks, Lx %g; phase 1 geometry%s, phase 2 CD relaxation\n", sp.n, Lx, sp.grow_split ? " (split over the ranks)" : " (every rank)"));
    bool cached = false;
    if (!sp.grow_cache.empty()) PetscCall(read_geometry_cache(sp, Lx, &g, &cached));
    if (cached) {
      if (!prog.quiet()) PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  packing geometry: read from %s (-cd_grow_cache)\n", sp.grow_cache.c_str()));
    } else {
      PetscCall(grow_geometry(sp, g, prog, st));
      if (!sp.grow_cache.empty()) PetscCall(write_geometry_cache(sp, g));
    }
  }
  if (sp.prep_steps > 0 && sp.grow_open) {
    const double e = open_overlaps(g);
    if (!prog.quiet()) PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  packing geometry: overlaps opened, radii scaled by 1 - %.2e\n", e));
  }
  geometry_scene(sp, g, s);
  if (sp.prep_steps > 0) {
    PetscCall(relax(sp, s, prog, st));
    if (!prog.quiet())
      PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                            "packing (grow): done in %s (geometry %s, relaxation %s: %" PetscInt_FMT " steps, %" PetscInt_FMT " sweeps); phi %.4f, Ly %.2f, error %.2e, overlap %.2e, bottom wall %.4f P Lx\n",
                            fmt_time(st->t_geometry + st->t_relax).c_str(), fmt_time(st->t_geometry).c_str(), fmt_time(st->t_relax).c_str(), st->relax_steps,
                            st->relax_sweeps, g.area() / (Lx * s->walls[1].pos), s->walls[1].pos, st->error, st->max_overlap, st->wall_ratio_bottom));
    s->prep_steps = st->relax_steps;
    s->prep_capped = !st->converged;
  }
  s->time = 0;
  s->step = 0;
  PetscFunctionReturn(0);
}

} // namespace nscd
