// Cell-method contact detection (detect.hpp).
#include "nscd/detect/detect.hpp"
#include "nscd/base/options.hpp"
#include "nscd/base/radix.hpp"

#include <algorithm>
#include <cmath>

namespace nscd {

namespace {
const char *const kReuseNames[] = {"off", "on", "auto"};
}

const char *to_string(DetectReuse r) { return kReuseNames[(int)r]; }

PetscErrorCode DetectOptionsFromCommandLine(DetectOptions *o)
{
  PetscBool set;
  PetscInt mode = (PetscInt)o->reuse;
  PetscFunctionBeginUser;
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Contact detection options", "detect_contacts");
  PetscCall(PetscOptionsEList("-cd_detect_reuse", "Reuse the pair candidates of a Verlet list between steps (the same contacts, bit for bit, as a full search): off, on, or auto (on; a rank whose list was rebuilt at each of -cd_detect_reuse_backoff steps in a row searches without it for as many steps again, times 8)", "detect_contacts", kReuseNames, 3, kReuseNames[mode], &mode, &set));
  PetscCall(NscdOptionsReal("-cd_detect_skin", "Skin of the candidate list (> 0: fixed; 0: -cd_detect_skin_steps steps of 2 v_max dt, at least -cd_contact_margin)", "detect_contacts", o->skin, &o->skin, &set));
  PetscCall(NscdOptionsReal("-cd_detect_skin_steps", "Skin from the velocities: this many steps of 2 v_max dt", "detect_contacts", o->skin_steps, &o->skin_steps, &set));
  PetscCall(NscdOptionsReal("-cd_detect_skin_max", "Largest skin, in units of r_max", "detect_contacts", o->skin_max, &o->skin_max, &set));
  PetscCall(NscdOptionsInt("-cd_detect_reuse_backoff", "-cd_detect_reuse auto: rebuilds in a row after which a rank searches without the list (for 8 times as many steps)", "detect_contacts", o->reuse_backoff_builds, &o->reuse_backoff_builds, &set));
  PetscOptionsEnd();
  o->reuse = (DetectReuse)mode;
  o->reuse_backoff_steps = 8 * o->reuse_backoff_builds;
  PetscCheck(o->skin >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_detect_skin %g must be >= 0", o->skin);
  PetscCheck(o->skin_steps >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_detect_skin_steps %g must be >= 0", o->skin_steps);
  PetscCheck(o->skin_max > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_detect_skin_max %g must be > 0", o->skin_max);
  PetscCheck(o->reuse_backoff_builds >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_detect_reuse_backoff must be >= 1");
  PetscFunctionReturn(0);
}

double max_speed(const Scene &s)
{
  double v = 0;
  const Particles &p = s.p;
  for (PetscInt k = 0; k < p.size(); ++k) {
    const double ax = p.vx[k] + s.dt * s.gx, ay = p.vy[k] + s.dt * s.gy, rot = std::abs(p.w[k]) * p.r[k];
    // std::hypot is slow (most of this loop): a particle gets the exact value only when an
    // upper bound of its speed may reach the running maximum, so the result is the same.
    // sqrt(ax^2 + ay^2) is within a few ulp of hypot; |ax| + |ay| bounds it when the
    // squares could underflow; inf and nan take the exact branch.
    const double h2 = ax * ax + ay * ay;
    const double ub = (h2 > 1e-290 ? std::sqrt(h2) : std::abs(ax) + std::abs(ay)) + rot;
    if (!(ub * (1 + 1e-12) <= v)) v = std::max(v, std::hypot(ax, ay) + rot);
  }
  for (const Wall &wl : s.walls) {
    double vn = wl.v_normal + (wl.free() ? s.dt * wl.force / wl.mass : 0.0);
    v = std::max(v, std::hypot(vn, wl.v_tangent));
  }
  return v;
}

namespace {

// Passes a pair contact to sink(row, gap, key) if the gap is below range. i gets the smaller
// global id so the key and the normal's orientation do not depend on the rank or the
// storage order.
template <class Sink>
inline void try_pair(const Scene &s, PetscInt a, PetscInt b, double range, Sink &sink)
{
  const Particles &p = s.p;
  if (p.gid[a] > p.gid[b]) std::swap(a, b);
  const double dx = s.box.dx(p.x[b], p.x[a]), dy = p.y[b] - p.y[a];
  const double rs = p.r[a] + p.r[b];
  const double lim = rs + range;
  const double d2 = dx * dx + dy * dy;
  if (d2 >= lim * lim) return;
  const double d = std::sqrt(d2);
  if (d == 0) return;  // coincident centers: no normal; never produced by a valid scene
  ContactRow row{};
  row.i = (std::int32_t)a;
  row.j = (std::int32_t)b;
  row.nx = dx / d;
  row.ny = dy / d;
  sink(row, d - rs, contact_key(p.gid[a], p.gid[b]));
}

inline void push_row(ContactList &L, const ContactRow &row, double gap, std::uint64_t key)
{
  L.row.push_back(row);
  L.gap.push_back(gap);
  L.key.push_back(key);
}

// Every pair into one list.
struct AllSink {
  ContactList &L;
  void operator()(const ContactRow &row, double gap, std::uint64_t key) { push_row(L, row, gap, key); }
};

// Owned pairs into L, foreign ones into own.foreign (PairOwnership).
struct OwnSink {
  ContactList &L;
  PairOwnership &o;
  void operator()(const ContactRow &row, double gap, std::uint64_t key)
  {
    const PetscInt nn = o.n_native;
    const bool ni = row.i < nn, nj = row.j < nn;
    int owner = o.rank;
    if (o.sent && ((ni && !o.sent[row.i]) || (nj && !o.sent[row.j]))) {
    } else if (o.native_pairs_owned && ni && nj) {
    } else owner = o.owner(o.ctx, row, gap, key);
    if (owner == o.rank) {
      if (o.sent && (!ni || !nj || o.sent[row.i] || o.sent[row.j])) o.boundary_rows.push_back(L.size());
      push_row(L, row, gap, key);
    } else if (ni || nj) {
      push_row(o.foreign, row, gap, key);
      o.foreign_owner.push_back(owner);
    }
  }
};

// Wall contacts of the particles [0, n), in (particle, wall) order. Two passes: wall by
// wall over the particles (no branch on the wall's axis in the loop, so it vectorises),
// marking bit w % 8 of byte hit[k nb + w / 8] when particle k is within range of wall w
// (nb bytes per particle: one for up to 8 walls); then the marked particles in index
// order, each with its walls in order, the rows computed with the same operations as one
// loop over (k, w) would (bitwise the same rows; a NaN gap is marked, as that loop's
// !(gap >= range) test passes it).
void detect_walls(const Scene &s, double range, ContactList &L, PetscInt n, DetectWorkspace *ws = nullptr)
{
  const Particles &p = s.p;
  const size_t nw = s.walls.size();
  if (nw == 0 || n <= 0) return;
  const size_t nb = (nw + 7) / 8;
  std::vector<unsigned char> local;
  std::vector<unsigned char> &hit = ws ? ws->wall_hit : local;
  hit.assign((size_t)n * nb, 0);
  unsigned char *h = hit.data();
  const double *r = p.r.data();
  for (size_t wi = 0; wi < nw; ++wi) {
    const Wall &wl = s.walls[wi];
    const double *c = wl.axis == 1 ? p.y.data() : p.x.data();
    const double *al = wl.axis == 1 ? p.x.data() : p.y.data();
    const double side = wl.side, pos = wl.pos, lo = wl.lo, hi = wl.hi;
    const unsigned char bit = (unsigned char)(1u << (wi % 8));
    unsigned char *hb = h + wi / 8;
    for (PetscInt k = 0; k < n; ++k) {
      const double gap = side * (c[k] - pos) - r[k];
      const bool near = !(al[k] < lo || al[k] > hi) && !(gap >= range);
      hb[(size_t)k * nb] |= near ? bit : (unsigned char)0;
    }
  }
  for (PetscInt k = 0; k < n; ++k)
    for (size_t b = 0; b < nb; ++b) {
      const unsigned char m = h[(size_t)k * nb + b];
      for (size_t wi = 8 * b; m && wi < std::min(nw, 8 * b + 8); ++wi) {
        if (!(m & (1u << (wi % 8)))) continue;
        const Wall &wl = s.walls[wi];
        const double c = wl.axis == 1 ? p.y[k] : p.x[k];
        ContactRow row{};
        row.i = (std::int32_t)k;
        row.j = (std::int32_t)wi;
        // Normal from the particle into the wall.
        row.nx = wl.axis == 0 ? -wl.side : 0.0;
        row.ny = wl.axis == 1 ? -wl.side : 0.0;
        L.row.push_back(row);
        L.gap.push_back(wl.side * (c - wl.pos) - p.r[k]);
        L.key.push_back(wall_contact_key(p.gid[k], (int)wi));
      }
    }
}

// The cells of the box (with the particles outside it), and the window [i0, i0 + ncx) x
// [j0, j0 + ncy) of them that holds the particles given: the lists, their memory and the
// counting sort's pass over the cells are O(particles given), so O(local) on a rank of a
// distributed run (the whole box's cells were 13 MB and a pass over 8e5 cells per rank and
// step at 10^6 disks, whatever the rank count). The window keeps the box's cell lines and
// their row-major order, so the cell of every particle and the order of the contacts are
// those of the whole grid. Periodic x: the window spans the period (the stencil wraps).
struct Grid {
  double x0, y0, ax, ay;
  PetscInt nx_all, ny_all;  // cells of the whole grid
  PetscInt i0 = 0, j0 = 0;  // the window's first cell
  PetscInt ncx, ncy;        // the window
  bool periodic;
  PetscInt cx(double x) const { return std::clamp((PetscInt)std::floor((x - x0) / ax), (PetscInt)0, nx_all - 1) - i0; }
  PetscInt cy(double y) const { return std::clamp((PetscInt)std::floor((y - y0) / ay), (PetscInt)0, ny_all - 1) - j0; }
};

constexpr double kHuge = 1e300;

Grid make_grid(const Scene &s, double cell)
{
  const Particles &p = s.p;
  Grid g;
  double ylo = s.box.ylo, yhi = s.box.yhi, xlo = s.box.xlo, xhi = s.box.xhi;
  // The particles' own extent (the window below) and the box's with them (the grid).
  double pxlo = kHuge, pxhi = -kHuge, pylo = kHuge, pyhi = -kHuge;
  for (PetscInt k = 0; k < p.size(); ++k) {
    pylo = std::min(pylo, p.y[k]); pyhi = std::max(pyhi, p.y[k]);
    if (!s.box.periodic_x) { pxlo = std::min(pxlo, p.x[k]); pxhi = std::max(pxhi, p.x[k]); }
  }
  ylo = std::min(ylo, pylo); yhi = std::max(yhi, pyhi);
  if (!s.box.periodic_x) { xlo = std::min(xlo, pxlo); xhi = std::max(xhi, pxhi); }
  g.periodic = s.box.periodic_x;
  g.x0 = xlo; g.y0 = ylo;
  const double Lx = std::max(xhi - xlo, cell), Ly = std::max(yhi - ylo, cell);
  g.ncx = std::max((PetscInt)1, (PetscInt)std::floor(Lx / cell));
  g.ncy = std::max((PetscInt)1, (PetscInt)std::floor(Ly / cell));
  // With periodic x the stencil must not see the same column twice.
  if (g.periodic && g.ncx < 3) g.ncx = 1;
  g.ax = Lx / g.ncx;
  g.ay = Ly / g.ncy;
  if (!g.periodic) g.ax *= 1.0 + 1e-12;
  g.ay *= 1.0 + 1e-12;
  g.nx_all = g.ncx;
  g.ny_all = g.ncy;
  if (p.size() > 0) {
    // The window: cx and cy are monotone in x and y (floor, clamp and the correctly
    // rounded subtraction and division are), so the cells of the extreme coordinates bound
    // every particle's cell: no second pass over the particles.
    PetscInt ilo = 0, ihi = g.nx_all - 1;
    if (!g.periodic) { ilo = g.cx(pxlo); ihi = g.cx(pxhi); }
    const PetscInt jlo = g.cy(pylo), jhi = g.cy(pyhi);
    if (!g.periodic) {
      g.i0 = ilo;
      g.ncx = ihi - ilo + 1;
    }
    g.j0 = jlo;
    g.ncy = jhi - jlo + 1;
  }
  return g;
}

// Counting sort of the particles [0, n) by cell (stable): cellof[k] is the cell of k,
// start[c] .. start[c + 1] the range of cell c in idx, idx the particles in cell order.
// O(n + cells); the vectors are resized here (callers keep them to reuse their memory).
void bin_by_cell(const Scene &s, const Grid &g, PetscInt n, std::vector<PetscInt> &cellof,
                 std::vector<PetscInt> &start, std::vector<PetscInt> &idx, std::vector<PetscInt> &fill)
{
  const Particles &p = s.p;
  const PetscInt ncell = g.ncx * g.ncy;
  start.assign(ncell + 1, 0);
  cellof.resize(n);
  idx.resize(n);
  for (PetscInt k = 0; k < n; ++k) {
    cellof[k] = g.cy(p.y[k]) * g.ncx + g.cx(s.box.periodic_x ? s.box.wrap_x(p.x[k]) : p.x[k]);
    start[cellof[k] + 1]++;
  }
  for (PetscInt c = 0; c < ncell; ++c) start[c + 1] += start[c];
  fill.assign(start.begin(), start.end() - 1);
  for (PetscInt k = 0; k < n; ++k) idx[fill[cellof[k]]++] = k;
}

} // namespace

namespace {

// The cell search of the pairs among all particles of s with a gap below range: the
// shared loop of the full detection and of the candidate list's build.
template <class Sink>
PetscErrorCode scan_pairs(const Scene &s, double range, double min_cell, DetectStats *st, Sink &sink, DetectWorkspace *ws_in)
{
  PetscFunctionBeginUser;
  const Particles &p = s.p;
  const PetscInt n = p.size();
  const double rmax = p.max_radius();
  const double cell = std::max(2 * rmax + range, min_cell);
  PetscCheck(!s.box.periodic_x || s.box.Lx() >= 2 * cell || n <= 1, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE,
             "Periodic box length %g is shorter than two interaction ranges (%g)", s.box.Lx(), 2 * cell);
  PetscInt tested = 0;
  if (n > 0) {
    Grid g = make_grid(s, cell);
    // Cell lists in the owner's buffers, kept between calls (DetectWorkspace).
    DetectWorkspace local;
    DetectWorkspace &ws = ws_in ? *ws_in : local;
    std::vector<PetscInt> &start = ws.start, &idx = ws.idx;
    bin_by_cell(s, g, n, ws.cellof, start, idx, ws.fill);
    // Half stencil: self, east, north-west, north, north-east.
    const int sx[4] = {1, -1, 0, 1}, sy[4] = {0, 1, 1, 1};
    for (PetscInt cy = 0; cy < g.ncy; ++cy) {
      for (PetscInt cx = 0; cx < g.ncx; ++cx) {
        const PetscInt cc = cy * g.ncx + cx;
        for (PetscInt a = start[cc]; a < start[cc + 1]; ++a)
          for (PetscInt b = a + 1; b < start[cc + 1]; ++b) {
            try_pair(s, idx[a], idx[b], range, sink);
            ++tested;
          }
        if (g.ncx == 1 && g.periodic) {
          // Single periodic column: only the row above.
          if (cy + 1 < g.ncy) {
            const PetscInt nc = (cy + 1) * g.ncx;
            for (PetscInt a = start[cc]; a < start[cc + 1]; ++a)
              for (PetscInt b = start[nc]; b < start[nc + 1]; ++b) { try_pair(s, idx[a], idx[b], range, sink); ++tested; }
          }
          continue;
        }
        for (int k = 0; k < 4; ++k) {
          PetscInt nx = cx + sx[k];
          const PetscInt ny = cy + sy[k];
          if (ny >= g.ncy) continue;
          if (nx < 0 || nx >= g.ncx) {
            if (!g.periodic) continue;
            nx = (nx + g.ncx) % g.ncx;
          }
          const PetscInt nc = ny * g.ncx + nx;
          for (PetscInt a = start[cc]; a < start[cc + 1]; ++a)
            for (PetscInt b = start[nc]; b < start[nc + 1]; ++b) {
              try_pair(s, idx[a], idx[b], range, sink);
              ++tested;
            }
        }
      }
    }
    if (st) { st->cell = cell; st->ncx = g.ncx; st->ncy = g.ncy; }
  }
  if (st) { st->range = range; st->pairs_tested = tested; }
  PetscFunctionReturn(0);
}

// Room for 3 contacts per particle, with headroom: a capacity of exactly 3 n would be
// reallocated (and its pages faulted in again) whenever n grows by one.
void reserve_rows(ContactList &L, PetscInt n)
{
  const size_t need = 3 * (size_t)n;
  if (L.row.capacity() < need) {
    L.row.reserve(need + need / 4);
    L.key.reserve(need + need / 4);
    L.gap.reserve(need + need / 4);
  }
}

// The candidates of a build: the pairs (gid order) with a gap below range + skin.
struct CandidateSink {
  CandidateList &cl;
  void operator()(const ContactRow &row, double, std::uint64_t)
  {
    cl.a.push_back(row.i);
    cl.b.push_back(row.j);
  }
};

int bits_for(std::uint64_t v)
{
  int b = 0;
  while (b < 64 && (v >> b) != 0) ++b;
  return b;
}

// The pairs of the list whose gap is below range, passed to sink in the order of the full
// search (scan_pairs with this range): the cell of the visiting body in the grid of this
// step, then the stencil slot (self, east, north-west, north, north-east), then the index
// of each body (the cell lists are in index order, bin_by_cell). A pair whose cells are not
// neighbours is not passed, as the full search does not test it. false: the sort key does
// not fit in 64 bits (then nothing was passed).
template <class Sink>
bool emit_candidates(const Scene &s, CandidateList &cl, double range, double min_cell, double rmax, DetectStats *st, Sink &sink)
{
  const Particles &p = s.p;
  const PetscInt n = p.size();
  const double cell = std::max(2 * rmax + range, min_cell);
  if (st) { st->range = range; st->pairs_tested = (PetscInt)cl.a.size(); }
  if (n == 0) return true;
  const Grid g = make_grid(s, cell);
  const std::uint64_t slots = (std::uint64_t)g.ncx * (std::uint64_t)g.ncy * 5;
  const int nb = bits_for((std::uint64_t)n);
  if (bits_for(slots) + 2 * nb > 64) return false;
  std::vector<PetscInt> &cellx = cl.cellx, &celly = cl.celly;
  cellx.resize(n);
  celly.resize(n);
  for (PetscInt k = 0; k < n; ++k) {
    cellx[k] = g.cx(s.box.periodic_x ? s.box.wrap_x(p.x[k]) : p.x[k]);
    celly[k] = g.cy(p.y[k]);
  }
  // The slot (1..4: east, north-west, north, north-east) by which the cell (xa, ya) visits
  // the cell (xb, yb) in scan_pairs, 0 when it does not.
  const PetscInt ncx = g.ncx;
  const bool column = g.ncx == 1 && g.periodic;  // a single periodic column: only north
  auto visits = [&](PetscInt xa, PetscInt ya, PetscInt xb, PetscInt yb) -> int {
    if (column) return yb == ya + 1 ? 3 : 0;
    PetscInt dx = xb - xa;
    if (g.periodic) {
      if (dx == ncx - 1) dx = -1;
      else if (dx == 1 - ncx) dx = 1;
    }
    if (yb == ya) return dx == 1 ? 1 : 0;
    if (yb == ya + 1 && dx >= -1 && dx <= 1) return (int)dx + 3;
    return 0;
  };
  std::vector<CandidateList::Rec> &rec = cl.rec;
  rec.clear();
  const PetscInt nc = (PetscInt)cl.a.size();
  for (PetscInt q = 0; q < nc; ++q) {
    const PetscInt a = cl.a[q], b = cl.b[q];
    // try_pair's test, the same operations (a has the smaller gid).
    const double dx = s.box.dx(p.x[b], p.x[a]), dy = p.y[b] - p.y[a];
    const double lim = p.r[a] + p.r[b] + range;
    if (dx * dx + dy * dy >= lim * lim) continue;
    const PetscInt xa = cellx[a], ya = celly[a], xb = cellx[b], yb = celly[b];
    std::uint64_t cc, slot, first, second;
    if (xa == xb && ya == yb) {
      cc = (std::uint64_t)(ya * ncx + xa); slot = 0; first = std::min(a, b); second = std::max(a, b);
    } else if (int k = visits(xa, ya, xb, yb)) {
      cc = (std::uint64_t)(ya * ncx + xa); slot = k; first = a; second = b;
    } else if (int k2 = visits(xb, yb, xa, ya)) {
      cc = (std::uint64_t)(yb * ncx + xb); slot = k2; first = b; second = a;
    } else continue;
    rec.push_back({((cc * 5 + slot) << (2 * nb)) | (first << nb) | second, q});
  }
  radix_sort_by_key(rec, cl.rec_tmp);
  for (const CandidateList::Rec &e : rec) try_pair(s, cl.a[e.src], cl.b[e.src], range, sink);
  if (st) { st->cell = cell; st->ncx = g.ncx; st->ncy = g.ncy; }
  return true;
}

// The pairs of the particles fresh[] (new in the list, their baseline now) with every
// local particle, gap below R: one cell search around each (cells of 2 r_max + R, so the
// 3 x 3 block around its cell holds every partner). A pair of two new particles is added
// once (from the one with the smaller index).
void insert_candidates(const Scene &s, CandidateList &cl, const std::vector<PetscInt> &fresh, double R, double rmax, DetectWorkspace &ws)
{
  const Particles &p = s.p;
  const PetscInt n = p.size();
  const Grid g = make_grid(s, 2 * rmax + R);
  bin_by_cell(s, g, n, ws.cellof, ws.start, ws.idx, ws.fill);
  std::vector<char> &is_new = cl.is_new;
  is_new.assign(n, 0);
  for (PetscInt q : fresh) is_new[q] = 1;
  PetscInt cells[9];
  for (PetscInt q : fresh) {
    const PetscInt cq = ws.cellof[q], xq = cq % g.ncx, yq = cq / g.ncx;
    int nc = 0;
    for (PetscInt dy = -1; dy <= 1; ++dy)
      for (PetscInt dx = -1; dx <= 1; ++dx) {
        PetscInt x = xq + dx;
        const PetscInt y = yq + dy;
        if (y < 0 || y >= g.ncy) continue;
        if (x < 0 || x >= g.ncx) {
          if (!g.periodic) continue;
          x = (x + g.ncx) % g.ncx;
        }
        const PetscInt c = y * g.ncx + x;
        if (std::find(cells, cells + nc, c) == cells + nc) cells[nc++] = c;  // a narrow period wraps onto one cell
      }
    for (int t = 0; t < nc; ++t)
      for (PetscInt e = ws.start[cells[t]]; e < ws.start[cells[t] + 1]; ++e) {
        PetscInt a = q, b = ws.idx[e];
        if (b == q || (is_new[b] && b < q)) continue;
        if (p.gid[a] > p.gid[b]) std::swap(a, b);
        const double ddx = s.box.dx(p.x[b], p.x[a]), ddy = p.y[b] - p.y[a];
        const double lim = p.r[a] + p.r[b] + R;
        if (ddx * ddx + ddy * ddy >= lim * lim) continue;
        cl.a.push_back((std::int32_t)a);
        cl.b.push_back((std::int32_t)b);
      }
  }
}

// Is the list still valid for a search with this range (CandidateList)? Follows permuted
// or departed particles by gid (remap) and takes in new ones (a migrant, a new ghost):
// false when too many are new or a particle may have moved too far (rebuild).
//   A particle k entering the list at step t1 gets its baseline x_k(t1); a pair (k, j) with
// gap_t1 < range_b + skin + D(t1) enters with it, D(t1) = max_j D_j at t1 (j's baseline may
// be older). Later, gap_t >= gap_t1 - |x_k(t) - x_k(t1)| - |x_j(t) - x_j(t1)| >= gap_t1 -
// D_k(t) - D_j(t) - D_j(t1), so a pair with gap_t < range is in the list while range + 2 D(t)
// <= range_b + skin, the same test as for the pairs of the build.
bool candidates_usable(const Scene &s, CandidateList &cl, double range, double rmax, DetectWorkspace *ws)
{
  const Particles &p = s.p;
  const PetscInt n = p.size();
  if (!cl.valid) return false;
  const bool same = (size_t)n == cl.gid.size() && std::equal(cl.gid.begin(), cl.gid.end(), p.gid.begin());
  if (!same && !cl.remappable) { cl.rebuild_new++; return false; }
  std::vector<PetscInt> &fresh = cl.fresh_idx;
  fresh.clear();
  if (!same) {
    // Remap: the build index of every particle here, by gid (-1: new).
    std::vector<std::int32_t> &slot = cl.slot;
    std::vector<std::int32_t> &from = cl.from;
    from.resize(n);
    for (PetscInt k = 0; k < n; ++k) {
      const PetscInt gk = p.gid[k];
      if (gk < 0) { cl.rebuild_new++; return false; }
      const std::int32_t old = (size_t)gk < slot.size() ? slot[gk] : -1;
      from[k] = old;
      if (old < 0) fresh.push_back(k);
    }
    // Many new particles: a rebuild costs about as much as their searches.
    if ((PetscInt)fresh.size() > n / 8 + 8) { cl.rebuild_new++; return false; }
    std::vector<std::int32_t> &newidx = cl.newidx;
    newidx.assign(cl.gid.size(), -1);
    for (PetscInt k = 0; k < n; ++k)
      if (from[k] >= 0) {
        if (newidx[from[k]] >= 0) { cl.rebuild_new++; return false; }  // a gid held twice
        newidx[from[k]] = (std::int32_t)k;
      }
    size_t m = 0;
    for (size_t q = 0; q < cl.a.size(); ++q) {
      const std::int32_t a = newidx[cl.a[q]], b = newidx[cl.b[q]];
      if (a < 0 || b < 0) continue;
      cl.a[m] = a; cl.b[m] = b; ++m;
    }
    cl.a.resize(m);
    cl.b.resize(m);
    std::vector<double> &nx = cl.tmp_x, &ny = cl.tmp_y, &nr = cl.tmp_r;
    nx.resize(n); ny.resize(n); nr.resize(n);
    for (PetscInt k = 0; k < n; ++k) {
      const bool old = from[k] >= 0;
      nx[k] = old ? cl.x[from[k]] : p.x[k];
      ny[k] = old ? cl.y[from[k]] : p.y[k];
      nr[k] = old ? cl.r[from[k]] : p.r[k];
    }
    cl.x.swap(nx); cl.y.swap(ny); cl.r.swap(nr);
    for (PetscInt gk : cl.gid) slot[gk] = -1;
    cl.gid.assign(p.gid.begin(), p.gid.begin() + n);
    PetscInt gmax = -1;
    for (PetscInt k : fresh) gmax = std::max(gmax, cl.gid[k]);
    if ((PetscInt)slot.size() < gmax + 1) slot.resize(gmax + 1, -1);
    for (PetscInt k = 0; k < n; ++k) {
      if (slot[cl.gid[k]] >= 0) { cl.valid = false; cl.rebuild_new++; return false; }  // a new gid held twice
      slot[cl.gid[k]] = (std::int32_t)k;
    }
    cl.remaps++;
  }
  // D = max_k |x_k - x_k,b| + max(0, r_k - r_k,b). With no radius grown since the build
  // (the usual case) it is sqrt(max_k d_k^2), the same number (sqrt is monotone and
  // correctly rounded), without a sqrt per particle and with a branch-free loop; else the
  // sum per particle.
  double D = 0, d2max = 0, grow = 0;
  {
    const double *x = p.x.data(), *y = p.y.data(), *r = p.r.data(), *bx = cl.x.data(), *by = cl.y.data(), *br = cl.r.data();
    for (PetscInt k = 0; k < n; ++k) {
      const double dx = s.box.dx(x[k], bx[k]), dy = y[k] - by[k];
      d2max = std::max(d2max, dx * dx + dy * dy);
      grow = std::max(grow, r[k] - br[k]);
    }
  }
  if (!(grow > 0)) D = std::sqrt(d2max);
  else
    for (PetscInt k = 0; k < n; ++k) {
      const double dx = s.box.dx(p.x[k], cl.x[k]), dy = p.y[k] - cl.y[k];
      const double d = std::sqrt(dx * dx + dy * dy) + std::max(0.0, p.r[k] - cl.r[k]);
      D = std::max(D, d);
    }
  cl.max_disp = D;
  // The list holds the pairs with gap_b < range_b + skin (up to rounding: the margin).
  const double margin = 1e-9 * std::max(1.0, rmax);
  if (!(range + 2 * D + margin <= cl.range + cl.skin)) { cl.rebuild_moved++; return false; }
  if (!fresh.empty()) {
    DetectWorkspace local;
    insert_candidates(s, cl, fresh, cl.range + cl.skin + D + margin, rmax, ws ? *ws : local);
    cl.inserted += (PetscInt)fresh.size();
  }
  return true;
}

// A new list: the pairs within range + skin, and the particles as they are now.
PetscErrorCode build_candidates(const Scene &s, CandidateList &cl, double range, double skin, double min_cell, DetectWorkspace *ws)
{
  PetscFunctionBeginUser;
  const Particles &p = s.p;
  const PetscInt n = p.size();
  cl.a.clear();
  cl.b.clear();
  CandidateSink sink{cl};
  PetscCall(scan_pairs(s, range + skin, min_cell, nullptr, sink, ws));
  std::vector<std::int32_t> &slot = cl.slot;
  for (PetscInt gk : cl.gid) if (gk >= 0 && (size_t)gk < slot.size()) slot[gk] = -1;
  cl.gid.assign(p.gid.begin(), p.gid.begin() + n);
  PetscInt gmax = -1;
  for (PetscInt gk : cl.gid) gmax = std::max(gmax, gk);
  if ((PetscInt)slot.size() < gmax + 1) slot.resize(gmax + 1, -1);
  cl.remappable = true;
  for (PetscInt k = 0; k < n; ++k) {
    if (cl.gid[k] < 0 || slot[cl.gid[k]] >= 0) cl.remappable = false;  // a gid held twice: no remap
    else slot[cl.gid[k]] = (std::int32_t)k;
  }
  cl.x.assign(p.x.begin(), p.x.begin() + n);
  cl.y.assign(p.y.begin(), p.y.begin() + n);
  cl.r.assign(p.r.begin(), p.r.begin() + n);
  cl.range = range;
  cl.skin = skin;
  cl.valid = true;
  cl.builds++;
  PetscFunctionReturn(0);
}

// The pair rows of one detection into sink: the full cell search, or the candidate list
// (reused or rebuilt first). The sink sees the same rows in the same order either way.
template <class Sink>
PetscErrorCode detect_pairs(const Scene &s, Contacts &c, const DetectOptions &o, double range, DetectStats *st, Sink &sink,
                            DetectWorkspace *ws, CandidateList *cl)
{
  PetscFunctionBeginUser;
  const Particles &p = s.p;
  c.clear();
  reserve_rows(c.pp, p.size());
  bool use = cl && o.reuse != DetectReuse::Off;
  if (use && o.reuse == DetectReuse::Auto && cl->paused > 0) {
    cl->paused--;
    use = false;
  }
  if (use) {
    // The skin: by option, or skin_steps steps of the fastest body (2 v_max dt = range -
    // margin), at least the margin, at most skin_max r_max; in a periodic box the search
    // with the skin must still see two cells across the period.
    const double rmax = p.max_radius();
    double skin = o.skin > 0 ? o.skin : std::max(o.skin_steps * (range - o.margin), o.margin);
    skin = std::min(skin, o.skin_max * rmax);
    if (s.box.periodic_x) skin = std::min(skin, 0.5 * s.box.Lx() * (1 - 1e-9) - std::max(2 * rmax + range, o.min_cell));
    const bool reuse = candidates_usable(s, *cl, range, rmax, ws);
    if (!reuse && !(skin > 0)) use = false;
    if (use && !reuse) {
      PetscCall(build_candidates(s, *cl, range, skin, o.min_cell, ws));
      if (o.reuse == DetectReuse::Auto && ++cl->consecutive_builds >= o.reuse_backoff_builds) {
        cl->paused = o.reuse_backoff_steps;
        cl->consecutive_builds = 0;
      }
    } else if (use) {
      cl->reuses++;
      cl->consecutive_builds = 0;
    }
    if (use && emit_candidates(s, *cl, range, o.min_cell, rmax, st, sink)) {
      if (st) { st->candidates = (PetscInt)cl->a.size(); st->reused = reuse; st->built = !reuse; }
      PetscFunctionReturn(0);
    }
    if (use) {  // the sort key does not fit: the full search
      c.clear();
      cl->invalidate();
    }
  }
  if (cl) {
    cl->invalidate();
    cl->fresh++;
  }
  PetscCall(scan_pairs(s, range, o.min_cell, st, sink, ws));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode detect_contacts(const Scene &s, Contacts &c, const DetectOptions &o, double range,
                               DetectStats *st, DetectWorkspace *ws, CandidateList *cl)
{
  PetscFunctionBeginUser;
  AllSink sink{c.pp};
  PetscCall(detect_pairs(s, c, o, range, st, sink, ws, cl));
  detect_walls(s, range, c.pw, s.p.size(), ws);
  c.pp.n_owned = c.pp.size();
  c.pw.n_owned = c.pw.size();
  PetscFunctionReturn(0);
}

PetscErrorCode detect_contacts_owned(const Scene &s, Contacts &c, const DetectOptions &o, double range,
                                     DetectStats *st, PairOwnership &own, DetectWorkspace *ws, CandidateList *cl)
{
  PetscFunctionBeginUser;
  PetscCheck(own.owner, PETSC_COMM_SELF, PETSC_ERR_ARG_NULL, "detect_contacts_owned without an owner function");
  own.foreign_owner.clear();
  own.boundary_rows.clear();
  own.foreign.clear();
  OwnSink sink{c.pp, own};
  PetscCall(detect_pairs(s, c, o, range, st, sink, ws, cl));
  ContactList &pp = c.pp, &f = own.foreign;
  pp.n_owned = pp.size();
  pp.row.insert(pp.row.end(), f.row.begin(), f.row.end());
  pp.key.insert(pp.key.end(), f.key.begin(), f.key.end());
  pp.gap.insert(pp.gap.end(), f.gap.begin(), f.gap.end());
  // A ghost's wall contacts belong to its owner.
  detect_walls(s, range, c.pw, own.n_native, ws);
  c.pw.n_owned = c.pw.size();
  PetscFunctionReturn(0);
}


void detect_brute_force(const Scene &s, Contacts &c, double range)
{
  c.clear();
  const PetscInt n = s.p.size();
  AllSink sink{c.pp};
  for (PetscInt a = 0; a < n; ++a)
    for (PetscInt b = a + 1; b < n; ++b) try_pair(s, a, b, range, sink);
  detect_walls(s, range, c.pw, n);
  c.pp.n_owned = c.pp.size();
  c.pw.n_owned = c.pw.size();
}

void sort_particles_by_cell(Scene &s, double cell)
{
  Particles &p = s.p;
  const PetscInt n = p.n_native;
  if (n < 2) return;
  Grid g = make_grid(s, cell);
  // The detection's counting sort by cell (bin_by_cell): the stable permutation into cell
  // order. The natives only: ghosts, if any, stay behind them.
  std::vector<PetscInt> cellof, start, perm, fill;
  bin_by_cell(s, g, n, cellof, start, perm, fill);
  bool identity = true;
  for (PetscInt k = 0; k < n && identity; ++k) identity = perm[k] == k;
  if (identity) return;
  static_assert(sizeof(Particles) == 8 + 14 * sizeof(std::vector<double>), "a new particle field must be permuted here too");
  // One gather per field (the particles beyond n_native, if any, stay where they are).
  std::vector<double> tmp(n);
  for (std::vector<double> *f : {&p.x, &p.y, &p.theta, &p.vx, &p.vy, &p.w, &p.r, &p.m, &p.I, &p.inv_m, &p.inv_I, &p.fx, &p.fy}) {
    std::vector<double> &v = *f;
    for (PetscInt k = 0; k < n; ++k) tmp[k] = v[perm[k]];
    std::copy(tmp.begin(), tmp.end(), v.begin());
  }
  std::vector<PetscInt> gtmp(n);
  for (PetscInt k = 0; k < n; ++k) gtmp[k] = p.gid[perm[k]];
  std::copy(gtmp.begin(), gtmp.end(), p.gid.begin());
}

const MemoryField kMemoryFields[kMemoryFieldCount] = {
  {"rn", &ImpulseMemory::rn, [](const ContactList &L, PetscInt k) { return L.row[k].rn; },
   [](ContactList &L, PetscInt k, double v) { L.row[k].rn = v; }},
  {"rt", &ImpulseMemory::rt, [](const ContactList &L, PetscInt k) { return L.row[k].rt; },
   [](ContactList &L, PetscInt k, double v) { L.row[k].rt = v; }},
  // the rolling torque impulse: pair rows with rolling friction on (L.tr allocated)
  {"tr", &ImpulseMemory::tr, [](const ContactList &L, PetscInt k) { return L.tr.empty() ? 0.0 : L.tr[k]; },
   [](ContactList &L, PetscInt k, double v) {
     if (!L.tr.empty()) L.tr[k] = v;
   }},
};

void ImpulseMemory::resize(size_t n)
{
  key.resize(n);
  for (const MemoryField &f : kMemoryFields) (this->*f.mem).resize(n);
}

bool ImpulseMemory::store_from_recall(const Contacts &c, bool owned_only)
{
  const size_t nrows = c.pp.row.size() + c.pw.row.size();
  if (!sorted_ || scratch_.size() != nrows) return false;
  resize(nrows);
  size_t n = 0;
  for (const Rec &e : scratch_) {
    const bool pp = e.src >= 0;
    const ContactList &L = pp ? c.pp : c.pw;
    const PetscInt k = pp ? e.src : -e.src - 1;
    if (k >= L.size() || L.key[k] != e.key) return false;  // the rows changed since the recall
    if (owned_only && k >= L.n_owned) continue;
    const ContactRow &r = L.row[k];
    if (r.rn == 0 && r.rt == 0) continue;
    key[n] = e.key;
    for (const MemoryField &f : kMemoryFields) (this->*f.mem)[n] = f.get(L, k);
    ++n;
  }
  resize(n);
  return true;
}

void ImpulseMemory::store(const Contacts &c, bool owned_only)
{
  // The rows are usually those of the last recall, which left them sorted by key: no sort.
  const bool done = store_from_recall(c, owned_only);
  sorted_ = false;
  if (done) return;
  // Rows with an impulse, sorted by key (radix: the sort was the largest cost of the step
  // outside the solve at 10^6 contacts, see docs/performance.md).
  std::vector<Rec> &tmp = scratch_;
  tmp.clear();
  for (const ContactList *L : {&c.pp, &c.pw}) {
    const PetscInt n = owned_only ? L->n_owned : L->size();
    const bool pp = L == &c.pp;
    for (PetscInt k = 0; k < n; ++k)
      if (L->row[k].rn != 0 || L->row[k].rt != 0) tmp.push_back(Rec{L->key[k], pp ? k : -(k + 1)});
  }
  radix_sort_by_key(tmp, scratch2_);
  const size_t n = tmp.size();
  resize(n);
  for (size_t e = 0; e < n; ++e) {
    const bool pp = tmp[e].src >= 0;
    const ContactList &L = pp ? c.pp : c.pw;
    const PetscInt k = pp ? tmp[e].src : -tmp[e].src - 1;
    key[e] = tmp[e].key;
    for (const MemoryField &f : kMemoryFields) (this->*f.mem)[e] = f.get(L, k);
  }
}

void ImpulseMemory::recall(Contacts &c) const
{
  // The rows sorted by key (radix), merged with the sorted memory: two streaming passes
  // instead of a binary search per row.
  std::vector<Rec> &tmp = scratch_;
  tmp.clear();
  for (ContactList *L : {&c.pp, &c.pw}) {
    const bool pp = L == &c.pp;
    if (pp && !tr.empty()) L->tr.assign(L->size(), 0.0);
    for (PetscInt k = 0; k < L->size(); ++k) tmp.push_back(Rec{L->key[k], pp ? k : -(k + 1)});
  }
  radix_sort_by_key(tmp, scratch2_);
  sorted_ = true;  // scratch_ = the rows sorted by key, for the store of this step
  const size_t nm = key.size();
  size_t m = 0;
  for (const Rec &e : tmp) {
    while (m < nm && key[m] < e.key) ++m;
    const bool pp = e.src >= 0;
    ContactList &L = pp ? c.pp : c.pw;
    const PetscInt k = pp ? e.src : -e.src - 1;
    const bool found = m < nm && key[m] == e.key;
    for (const MemoryField &f : kMemoryFields) f.set(L, k, found ? (this->*f.mem)[m] : 0.0);
  }
}

} // namespace nscd
