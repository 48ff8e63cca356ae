// Decomposition tests: the ORB tree of thesis Fig. 9.5 and the load-balancing example of
// 9.4.3, tiling and owner search for every Np up to 33, strips, and the contact-graph
// partitioners (METIS, PETSc MatPartitioning) on a chain and a square packing.
#include "nscd/decompose/partition.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numeric>
#include <set>

using namespace nscd;

namespace {
CellGrid grid(PetscInt ncx, PetscInt ncy, double ax = 1, double ay = 1, double x0 = 0, double y0 = 0)
{
  CellGrid g;
  g.ncx = ncx;
  g.ncy = ncy;
  g.ax = ax;
  g.ay = ay;
  g.x0 = x0;
  g.y0 = y0;
  return g;
}

// Every cell owned by exactly one non-empty rectangle, and owner() agrees with rects().
::testing::AssertionResult tiles(const CellGrid &g, const std::vector<CellRect> &r,
                                 const std::function<int(PetscInt, PetscInt)> &owner_cell,
                                 const std::function<int(double, double)> &owner)
{
  std::vector<int> cover(g.n_cells(), 0);
  for (size_t k = 0; k < r.size(); ++k) {
    if (r[k].empty()) return ::testing::AssertionFailure() << "rank " << k << " has an empty rectangle";
    if (r[k].i0 < 0 || r[k].i1 > g.ncx || r[k].j0 < 0 || r[k].j1 > g.ncy)
      return ::testing::AssertionFailure() << "rank " << k << " leaves the grid";
    for (PetscInt j = r[k].j0; j < r[k].j1; ++j)
      for (PetscInt i = r[k].i0; i < r[k].i1; ++i) ++cover[j * g.ncx + i];
  }
  for (PetscInt j = 0; j < g.ncy; ++j)
    for (PetscInt i = 0; i < g.ncx; ++i) {
      if (cover[j * g.ncx + i] != 1)
        return ::testing::AssertionFailure() << "cell (" << i << "," << j << ") covered " << cover[j * g.ncx + i] << " times";
      const int o = owner_cell(i, j);
      if (o < 0 || o >= (int)r.size() || !r[o].contains(i, j))
        return ::testing::AssertionFailure() << "owner_cell(" << i << "," << j << ") = " << o;
      // A point inside the cell, and one on its lower-left corner (cuts are half-open).
      const double x = g.line_x(i) + 0.37 * g.ax, y = g.line_y(j) + 0.81 * g.ay;
      if (owner(x, y) != o) return ::testing::AssertionFailure() << "owner(x, y) disagrees in cell " << i << "," << j;
      if (owner(g.line_x(i) + 1e-9 * g.ax, g.line_y(j) + 1e-9 * g.ay) != o)
        return ::testing::AssertionFailure() << "owner at the corner of cell " << i << "," << j;
    }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult orb_tiles(const OrbTree &t)
{
  return tiles(
    t.grid(), t.rects(), [&](PetscInt i, PetscInt j) { return t.owner_cell(i, j); },
    [&](double x, double y) { return t.owner(x, y); });
}

// The subtree of node n has this many leaves (and the node's bookkeeping agrees).
int leaves_under(const OrbTree &t, int n)
{
  const OrbNode &nd = t.nodes()[n];
  return nd.leaf() ? 1 : leaves_under(t, nd.left) + leaves_under(t, nd.right);
}

// A square packing of nx x ny unit disks: horizontal and vertical contacts, plus contacts
// with a bottom wall (id -1) and a top wall (id -2).
struct Packing {
  std::vector<PetscInt> gid, ci, cj;
  std::vector<double> x, y, cx, cy;
  CellGrid g;
};
Packing square_packing(int nx, int ny)
{
  Packing p;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      p.gid.push_back(1000 + j * nx + i); // ids need not be dense
      p.x.push_back(0.5 + i);
      p.y.push_back(0.5 + j);
    }
  auto id = [&](int i, int j) { return (PetscInt)(1000 + j * nx + i); };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      if (i + 1 < nx) {
        p.ci.push_back(id(i, j)), p.cj.push_back(id(i + 1, j));
        p.cx.push_back(1.0 + i), p.cy.push_back(0.5 + j);
      }
      if (j + 1 < ny) {
        p.ci.push_back(id(i, j)), p.cj.push_back(id(i, j + 1));
        p.cx.push_back(0.5 + i), p.cy.push_back(1.0 + j);
      }
    }
  for (int i = 0; i < nx; ++i) {
    p.ci.push_back(id(i, 0)), p.cj.push_back(-1), p.cx.push_back(0.5 + i), p.cy.push_back(0.0);
    p.ci.push_back(id(i, ny - 1)), p.cj.push_back(-2), p.cx.push_back(0.5 + i), p.cy.push_back(ny);
  }
  p.g = grid(nx / 2, ny / 2, 2.0, 2.0);
  return p;
}
} // namespace

// ------------------------------------------------------------------------------------
// ORB

TEST(Orb, ThesisTreeForNp14)
{
  const OrbTree t(grid(40, 40), 14);
  const auto &N = t.nodes();
  ASSERT_EQ(t.np(), 14);
  // 2^3 < 14 <= 2^4: levels 0-3 complete (8 nodes at level 3), then the first 6 of them
  // branch, so ranks 0-11 are at level 4 and ranks 12, 13 at level 3.
  EXPECT_EQ(t.depth(), 4);
  int nleaf = 0;
  for (const OrbNode &n : N) nleaf += n.leaf();
  EXPECT_EQ(nleaf, 14);
  for (int r = 0; r < 14; ++r) {
    EXPECT_EQ(N[t.leaf_node(r)].first, r);
    EXPECT_EQ(N[t.leaf_node(r)].level, r < 12 ? 4 : 3) << "rank " << r;
  }
  const OrbNode &root = N[0];
  ASSERT_FALSE(root.leaf());
  EXPECT_EQ(N[root.left].count, 8);
  EXPECT_EQ(N[root.right].count, 6);
  EXPECT_DOUBLE_EQ(root.share, 8.0 / 14.0);
  EXPECT_EQ(leaves_under(t, root.left), 8);
  EXPECT_EQ(leaves_under(t, root.right), 6);
  const OrbNode &R = N[root.right];
  EXPECT_EQ(N[R.left].count, 4);
  EXPECT_EQ(N[R.right].count, 2);
  EXPECT_DOUBLE_EQ(R.share, 4.0 / 6.0);
  EXPECT_EQ(N[R.right].first, 12);
  // Every node of the left half is balanced (power of two).
  const OrbNode &L = N[root.left];
  EXPECT_EQ(N[L.left].count, 4);
  EXPECT_EQ(N[L.right].count, 4);
  EXPECT_DOUBLE_EQ(L.share, 0.5);
  // The square root is cut vertically at the nearest line to 8/14 of 40 = 22.86.
  EXPECT_EQ(root.axis, 0);
  EXPECT_EQ(root.cut, 23);
  EXPECT_TRUE(orb_tiles(t));
  const std::string d = t.describe();
  EXPECT_NE(d.find("14 ranks"), std::string::npos) << d;
}

TEST(Orb, EveryNpTilesTheGrid)
{
  const CellGrid grids[] = {grid(40, 30), grid(7, 50, 1.3, 0.4, -2.0, 5.0), grid(64, 64, 0.5, 0.5)};
  for (const CellGrid &g : grids)
    for (int np = 1; np <= 33; ++np) {
      const OrbTree t(g, np);
      SCOPED_TRACE("np = " + std::to_string(np) + ", grid " + std::to_string(g.ncx) + "x" + std::to_string(g.ncy));
      ASSERT_EQ(t.np(), np);
      int nleaf = 0;
      for (const OrbNode &n : t.nodes()) {
        nleaf += n.leaf();
        if (!n.leaf()) EXPECT_EQ(n.count, t.nodes()[n.left].count + t.nodes()[n.right].count);
      }
      EXPECT_EQ(nleaf, np);
      // Leaf levels: l with 2^l < np <= 2^(l+1); 2 (np - 2^l) leaves one level deeper.
      int l = 0;
      while ((1 << (l + 1)) < np) ++l;
      int deep = 0;
      for (int r = 0; r < np; ++r) {
        const int lev = t.nodes()[t.leaf_node(r)].level;
        if (np == 1) EXPECT_EQ(lev, 0);
        else {
          EXPECT_TRUE(lev == l || lev == l + 1) << "rank " << r << " level " << lev;
          deep += lev == l + 1;
        }
      }
      if (np > 1) EXPECT_EQ(deep, 2 * (np - (1 << l)));
      EXPECT_TRUE(orb_tiles(t));
      // Cuts lie on grid lines strictly inside their rectangle, across the longer side,
      // at the line nearest to the share (unless clamped to leave cells on both sides).
      for (const OrbCut &c : t.cut_positions()) {
        const OrbNode &n = t.nodes()[c.node];
        const PetscInt lo = c.axis == 0 ? n.rect.i0 : n.rect.j0, hi = c.axis == 0 ? n.rect.i1 : n.rect.j1;
        EXPECT_GT(c.line, lo);
        EXPECT_LT(c.line, hi);
        EXPECT_DOUBLE_EQ(c.coord, c.axis == 0 ? g.line_x(c.line) : g.line_y(c.line));
        const double w = n.rect.nx() * g.ax, h = n.rect.ny() * g.ay;
        if (n.rect.nx() >= 2 && n.rect.ny() >= 2) EXPECT_EQ(c.axis, w >= h ? 0 : 1) << "node " << c.node;
        const double L = (double)(hi - lo), k = (double)(c.line - lo);
        const double other = (double)(c.axis == 0 ? n.rect.ny() : n.rect.nx());
        const bool clamped = k * other < c.n_left || (L - k) * other < c.n_right || k == 1 || k == L - 1;
        if (!clamped) EXPECT_LE(std::fabs(k - c.share * L), 0.5 + 1e-12) << "node " << c.node;
      }
      // Initial areas are equal up to the grid restriction.
      if (g.ncx == 64) {
        const auto V = t.volumes();
        const double mean = g.width() * g.height() / np;
        for (double v : V) EXPECT_NEAR(v / mean, 1.0, 0.35);
      }
    }
}

TEST(Orb, SmallGridsWithTwiceAsManyCellsAsRanksHaveNoEmptyDomain)
{
  for (PetscInt nx = 1; nx <= 12; ++nx)
    for (PetscInt ny = 1; ny <= 12; ++ny)
      for (int np = 1; 2 * np <= nx * ny; ++np) {
        const OrbTree t(grid(nx, ny), np);
        ASSERT_TRUE(orb_tiles(t)) << nx << "x" << ny << " np=" << np;
      }
}

TEST(Orb, CutsAcrossTheLongerSide)
{
  const OrbTree wide(grid(100, 10), 2), tall(grid(10, 100), 2), tallcells(grid(20, 10, 1.0, 3.0), 2);
  EXPECT_EQ(wide.nodes()[0].axis, 0);
  EXPECT_EQ(wide.nodes()[0].cut, 50);
  EXPECT_EQ(tall.nodes()[0].axis, 1);
  EXPECT_EQ(tall.nodes()[0].cut, 50);
  EXPECT_EQ(tallcells.nodes()[0].axis, 1); // 20 x 30 in length: cut y
  // A 1-cell-wide column still splits (along its only direction).
  const OrbTree column(grid(1, 9), 3);
  EXPECT_TRUE(orb_tiles(column));
  // Points outside the grid belong to the edge cells.
  EXPECT_EQ(wide.owner(-5, 3), 0);
  EXPECT_EQ(wide.owner(500, 3), 1);
}

TEST(Orb, LoadBalanceExampleOfThesis)
{
  OrbTree t(grid(130, 130), 14);
  // Ranks 12 and 13 (top right of Fig. 9.5(b)) are half as fast: twice the time.
  std::vector<double> T(14, 1.0), V(14, 1.0);
  T[12] = T[13] = 2.0;
  const double sigma = load_imbalance(T);
  EXPECT_NEAR(sigma, std::sqrt(24.0) / 16.0, 1e-14); // Eq. 9.5 by hand
  double s = -1;
  EXPECT_FALSE(t.balance_if_needed(T, V, 0.5, &s)); // below threshold: untouched
  EXPECT_DOUBLE_EQ(s, sigma);
  EXPECT_DOUBLE_EQ(t.nodes()[0].share, 8.0 / 14.0);
  const std::vector<CellRect> before = t.rects();
  EXPECT_TRUE(t.balance_if_needed(T, V, 0.1));
  const auto &N = t.nodes();
  const OrbNode &root = N[0], &R = N[root.right];
  EXPECT_DOUBLE_EQ(root.share, 8.0 / 13.0); // nu_1 = 8, nu_2 = 4 + 2 * 1/2 = 5
  EXPECT_DOUBLE_EQ(R.share, 4.0 / 5.0);     // "moves up from the position 4/6 to 4/5"
  const auto sh = t.shares();
  EXPECT_DOUBLE_EQ(sh[0], 8.0 / 13.0);
  EXPECT_DOUBLE_EQ(sh[root.right], 4.0 / 5.0);
  for (size_t n = 0; n < N.size(); ++n) // everything else stays at its equal split
    if (!N[n].leaf() && (int)n != 0 && (int)n != root.right) EXPECT_DOUBLE_EQ(sh[n], 0.5) << n;
  EXPECT_TRUE(orb_tiles(t));
  // The realised areas follow: the slow ranks lost area, the left half gained.
  const auto Vb = t.volumes();
  const double total = 130.0 * 130.0;
  double left = 0;
  for (int r = 0; r < 8; ++r) left += Vb[r];
  EXPECT_NEAR(left / total, 8.0 / 13.0, 1.0 / 130.0);
  EXPECT_LT(t.rect(12).n_cells() + t.rect(13).n_cells(), before[12].n_cells() + before[13].n_cells());
  EXPECT_NEAR((double)(t.rect(12).n_cells() + t.rect(13).n_cells()) / total, 1.0 / 13.0, 0.01);
  // Equal times bring the shares back to the leaf counts, and so the initial tree.
  std::vector<double> T1(14, 1.0);
  t.balance(T1, V);
  EXPECT_DOUBLE_EQ(t.nodes()[0].share, 8.0 / 14.0);
  EXPECT_TRUE(t.rects() == before);
}

namespace {
// sigma_T after each of `steps` balancing steps, for a step time of 50 (overhead) plus
// one per particle, with particles at (px, py).
std::vector<double> balance_history(OrbTree &t, const std::vector<double> &px,
                                    const std::vector<double> &py, int steps, double relax)
{
  auto times = [&]() {
    std::vector<double> T(t.np(), 50.0);
    for (size_t k = 0; k < px.size(); ++k) T[t.owner(px[k], py[k])] += 1.0;
    return T;
  };
  std::vector<double> s = {load_imbalance(times())};
  for (int it = 0; it < steps; ++it) {
    t.balance_if_needed(times(), {}, 0.05, nullptr, relax);
    s.push_back(load_imbalance(times()));
  }
  return s;
}
std::string str(const std::vector<double> &v)
{
  std::string o;
  char b[32];
  for (double x : v) std::snprintf(b, sizeof b, " %.3f", x), o += b;
  return o;
}
} // namespace

TEST(Orb, BalanceUsesOwnVolumesAndEqualisesWork)
{
  const CellGrid g = grid(100, 20);
  // A density that grows linearly along x (Fig. 9.6(a)-like): one thesis step of
  // Eq. 9.6-9.7 (relax = 1) already removes most of the imbalance.
  std::vector<double> px, py;
  for (int k = 0; k < 4000; ++k) {
    px.push_back(100.0 * std::sqrt(((k * 37) % 4000 + 0.5) / 4000.0));
    py.push_back(20.0 * (((k * 61) % 4000) + 0.5) / 4000.0);
  }
  OrbTree t(g, 7);
  const auto lin = balance_history(t, px, py, 6, 1.0);
  PetscPrintf(PETSC_COMM_WORLD, "  linear density, sigma_T per step:%s\n", str(lin).c_str());
  EXPECT_GT(lin[0], 0.3);
  EXPECT_LT(lin[1], 0.5 * lin[0]);
  EXPECT_LT(lin.back(), 0.1);
  EXPECT_TRUE(orb_tiles(t));
  // All particles in the left fifth: Eq. 9.6 assumes uniform density inside a domain and
  // overshoots; relax = 0.5 damps it.
  px.clear();
  py.clear();
  for (int k = 0; k < 2000; ++k) {
    px.push_back(20.0 * ((k * 37) % 1000 + 0.5) / 1000.0);
    py.push_back(20.0 * ((k * 61) % 1000 + 0.5) / 1000.0);
  }
  OrbTree t1(g, 5), th(g, 5);
  const auto full = balance_history(t1, px, py, 12, 1.0);
  const auto half = balance_history(th, px, py, 12, 0.5);
  PetscPrintf(PETSC_COMM_WORLD, "  step density, relax 1:  %s\n  step density, relax 0.5:%s\n", str(full).c_str(), str(half).c_str());
  EXPECT_GT(half[0], 1.0);
  EXPECT_LT(half.back(), 0.3) << th.describe();
  EXPECT_TRUE(orb_tiles(th));
}

// ------------------------------------------------------------------------------------
// Strips

TEST(Strips, EqualAreaAndEqualCount)
{
  const CellGrid g = grid(30, 10);
  const Strips s = Strips::equal_area(g, 7);
  EXPECT_EQ(s.axis(), 0);
  ASSERT_EQ(s.np(), 7);
  for (int k = 0; k < 7; ++k) {
    const PetscInt w = s.lines()[k + 1] - s.lines()[k];
    EXPECT_TRUE(w == 4 || w == 5) << w;
  }
  EXPECT_TRUE(tiles(
    g, s.rects(), [&](PetscInt i, PetscInt j) { return s.owner_cell(i, j); },
    [&](double x, double y) { return s.owner(x, y); }));
  const Strips tall = Strips::equal_area(grid(10, 30, 1.0, 2.0), 4);
  EXPECT_EQ(tall.axis(), 1);
  // 3/4 of the particles in the left third: strips there must be narrower.
  std::vector<double> x, y;
  for (int k = 0; k < 3000; ++k) {
    x.push_back(k < 2250 ? 10.0 * k / 2250.0 : 10.0 + 20.0 * (k - 2250) / 750.0);
    y.push_back(5.0);
  }
  const Strips c = Strips::equal_count(g, 4, (PetscInt)x.size(), x.data(), y.data());
  EXPECT_TRUE(tiles(
    g, c.rects(), [&](PetscInt i, PetscInt j) { return c.owner_cell(i, j); },
    [&](double xx, double yy) { return c.owner(xx, yy); }));
  // Each boundary is the cell line nearest to k n / np: 225 particles per dense column,
  // so the count left of line k is within half a column of 750 k.
  std::vector<int> cnt(4, 0);
  for (size_t k = 0; k < x.size(); ++k) ++cnt[c.owner(x[k], y[k])];
  int left = 0;
  for (int k = 0; k < 3; ++k) {
    left += cnt[k];
    EXPECT_LE(std::abs(left - 750 * (k + 1)), 113) << c.describe();
  }
  EXPECT_EQ(c.lines(), (std::vector<PetscInt>{0, 3, 7, 10, 30})) << c.describe();
  // Strips through the registry interface follow the count when asked to.
  StripsPartitioner sp;
  sp.by_count = true;
  PartitionProblem pb;
  pb.nparts = 4;
  pb.grid = g;
  pb.n_particles = (PetscInt)x.size();
  pb.x = x.data();
  pb.y = y.data();
  PartitionResult res;
  ASSERT_EQ(sp.partition(pb, &res), 0);
  EXPECT_EQ(sp.strips().lines(), c.lines());
  EXPECT_NEAR(res.quality.particle_imbalance, 1.2, 1e-12); // 900 / 750
}

// ------------------------------------------------------------------------------------
// Contact graph

TEST(Graph, CliquesWallsAndCap)
{
  // Triangle of bodies 0-1-2: three contacts, pairwise sharing a body: K3.
  {
    const std::vector<PetscInt> a = {0, 1, 2}, b = {1, 2, 0};
    ContactGraph g;
    ASSERT_EQ(contact_graph_build(3, a.data(), b.data(), nullptr, ContactGraphOptions{}, &g), 0);
    EXPECT_EQ(g.n_edges(), 3);
    EXPECT_EQ(g.body.size(), 3u);
  }
  // Ten bodies on one wall (id -1) share nothing through it.
  {
    std::vector<PetscInt> a, b;
    for (int k = 0; k < 10; ++k) a.push_back(k), b.push_back(-1);
    ContactGraph g;
    ASSERT_EQ(contact_graph_build(10, a.data(), b.data(), nullptr, ContactGraphOptions{}, &g), 0);
    EXPECT_EQ(g.n_edges(), 0);
    EXPECT_EQ(g.body_index(-1), -1);
  }
  // A star: body 0 with 20 contacts is a 20-clique, or a 20-ring beyond the cap.
  {
    std::vector<std::int64_t> a, b;
    for (int k = 1; k <= 20; ++k) a.push_back(0), b.push_back(k);
    ContactGraph g;
    ContactGraphOptions o;
    o.max_clique = 32;
    ASSERT_EQ(contact_graph_build(20, a.data(), b.data(), nullptr, o, &g), 0);
    EXPECT_EQ(g.n_edges(), 190);
    EXPECT_EQ(g.n_capped, 0);
    o.max_clique = 16;
    ASSERT_EQ(contact_graph_build(20, a.data(), b.data(), nullptr, o, &g), 0);
    EXPECT_EQ(g.n_edges(), 20);
    EXPECT_EQ(g.n_capped, 1);
    // p is exact despite the ring: two parts of the star make all its contacts boundary.
    std::vector<int> part(20, 0);
    part[7] = 1;
    PartitionQuality q;
    ASSERT_EQ(partition_quality(g, part, 2, &q), 0);
    EXPECT_EQ(q.n_boundary, 20);
    EXPECT_EQ(q.edge_cut, 2);
  }
  // A double contact (same pair twice) shares two bodies: one edge of weight 2.
  {
    const std::vector<PetscInt> a = {4, 4}, b = {9, 9};
    ContactGraph g;
    ASSERT_EQ(contact_graph_build(2, a.data(), b.data(), nullptr, ContactGraphOptions{}, &g), 0);
    ASSERT_EQ(g.n_edges(), 1);
    EXPECT_EQ(g.adjwgt[0], 2);
  }
}

TEST(Graph, AssignParticlesMajorityTiesAndFallback)
{
  // Body 5 has contacts in parts 2, 1, 2, 1 (tie -> 1); body 6 in 3, 3, 0 (-> 3);
  // body 7 has none (-> fallback 4); walls are ignored.
  const std::vector<PetscInt> a = {5, 5, 5, 5, 6, 6, 6}, b = {10, 11, 12, 13, -1, 14, 15};
  const std::vector<int> part = {2, 1, 2, 1, 3, 3, 0};
  ContactGraph g;
  ASSERT_EQ(contact_graph_build(7, a.data(), b.data(), nullptr, ContactGraphOptions{}, &g), 0);
  const std::vector<PetscInt> ids = {5, 6, 7, 15};
  const std::vector<int> fb = {9, 9, 4, 9};
  std::vector<int> pp;
  ASSERT_EQ(assign_particles(g, part, 4, ids.data(), fb.data(), &pp), 0);
  EXPECT_EQ(pp, (std::vector<int>{1, 3, 4, 0}));
}

namespace {
// Chain of n bodies 0..n-1, contacts (k, k+1) and the two end walls.
void chain(int n, std::vector<PetscInt> *a, std::vector<PetscInt> *b)
{
  a->clear();
  b->clear();
  a->push_back(0), b->push_back(-1);
  for (int k = 0; k + 1 < n; ++k) a->push_back(k), b->push_back(k + 1);
  a->push_back(n - 1), b->push_back(-2);
}
} // namespace

TEST(Graph, MetisChain)
{
  std::vector<PetscInt> a, b;
  chain(400, &a, &b);
  ContactGraph g;
  ASSERT_EQ(contact_graph_build((PetscInt)a.size(), a.data(), b.data(), nullptr, ContactGraphOptions{}, &g), 0);
  std::vector<int> part;
  ASSERT_EQ(partition_graph_metis(g, 1, GraphPartitionOptions{}, &part), 0);
  EXPECT_EQ(part, std::vector<int>(g.n, 0));
  for (int np : {2, 4, 7}) {
    ASSERT_EQ(partition_graph_metis(g, np, GraphPartitionOptions{}, &part), 0);
    PartitionQuality q;
    ASSERT_EQ(partition_quality(g, part, np, &q), 0);
    PetscPrintf(PETSC_COMM_WORLD, "  metis chain np=%d: %s\n", np, q.str().c_str());
    EXPECT_LE(q.imbalance, 1.05);
    EXPECT_EQ(q.empty_parts, 0);
    EXPECT_LE(q.edge_cut, 2 * (np - 1)); // optimum np - 1
    EXPECT_LE(q.boundary_fraction, 4.0 * 2 * (np - 1) / g.n);
    std::vector<PetscInt> ids(400);
    std::iota(ids.begin(), ids.end(), 0);
    std::vector<int> pp;
    ASSERT_EQ(assign_particles(g, part, 400, ids.data(), (const int *)nullptr, &pp), 0);
    for (int k = 0; k < 400; ++k) {
      EXPECT_TRUE(pp[k] >= 0 && pp[k] < np);
      // Assigned to a part of one of its contacts (contact k-1 -> k is index k, k -> k+1 is k+1).
      EXPECT_TRUE(pp[k] == part[k] || pp[k] == part[k + 1]) << k;
    }
  }
  // The seed changes nothing about validity.
  GraphPartitionOptions o;
  o.seed = 17;
  ASSERT_EQ(partition_graph_metis(g, 3, o, &part), 0);
  PartitionQuality q;
  ASSERT_EQ(partition_quality(g, part, 3, &q), 0);
  EXPECT_LE(q.edge_cut, 4);
}

TEST(Graph, MetisPackingBeatsStripsAndMatchesOrb)
{
  const Packing P = square_packing(40, 40);
  const PetscInt nc = (PetscInt)P.ci.size();
  ContactGraph g;
  ASSERT_EQ(contact_graph_build(nc, P.ci.data(), P.cj.data(), nullptr, ContactGraphOptions{}, &g), 0);
  for (int np : {4, 7, 16}) {
    std::vector<int> part;
    ASSERT_EQ(partition_graph_metis(g, np, GraphPartitionOptions{}, &part), 0);
    PartitionQuality qm, qs, qo;
    ASSERT_EQ(partition_quality(g, part, np, &qm), 0);
    // The same contacts cut by ORB and by strips (contacts by position).
    const OrbTree orb(P.g, np);
    const Strips st = Strips::equal_area(P.g, np);
    std::vector<int> po(nc), ps(nc);
    for (PetscInt c = 0; c < nc; ++c) {
      po[c] = orb.owner(P.cx[c], P.cy[c]);
      ps[c] = st.owner(P.cx[c], P.cy[c]);
    }
    ASSERT_EQ(partition_quality(g, po, np, &qo), 0);
    ASSERT_EQ(partition_quality(g, ps, np, &qs), 0);
    PetscPrintf(PETSC_COMM_WORLD, "  packing np=%2d metis: %s\n                orb:   %s\n                strips:%s\n", np,
                qm.str().c_str(), qo.str().c_str(), qs.str().c_str());
    EXPECT_LE(qm.imbalance, 1.05);
    EXPECT_EQ(qm.empty_parts, 0);
    EXPECT_LT(qm.boundary_fraction, 0.1 * std::sqrt((double)np));
    EXPECT_LT(qm.boundary_fraction, 1.3 * qo.boundary_fraction);
    if (np >= 7) EXPECT_LT(qm.boundary_fraction, qs.boundary_fraction);
    std::vector<int> pp;
    ASSERT_EQ(assign_particles(g, part, (PetscInt)P.gid.size(), P.gid.data(), (const int *)nullptr, &pp), 0);
    std::vector<int> cnt(np, 0);
    for (int p : pp) {
      ASSERT_TRUE(p >= 0 && p < np);
      ++cnt[p];
    }
    for (int k = 0; k < np; ++k) EXPECT_GT(cnt[k], 0.7 * 1600.0 / np);
  }
}

TEST(Graph, PetscMatPartitioning)
{
  const Packing P = square_packing(30, 30);
  const PetscInt nc = (PetscInt)P.ci.size();
  ContactGraph g;
  ASSERT_EQ(contact_graph_build(nc, P.ci.data(), P.cj.data(), nullptr, ContactGraphOptions{}, &g), 0);
  int ran = 0;
  std::string skipped;
  for (const char *type : {"ptscotch", "hierarch"})
    for (MPI_Comm comm : {PETSC_COMM_SELF, PETSC_COMM_WORLD})
      for (int np : {1, 4, 6}) {
        std::vector<int> part;
        std::string why;
        ASSERT_EQ(partition_graph_petsc(comm, g, np, type, &part, &why), 0);
        const bool ok = nscd_test::all_ranks(why.empty());
        const char *cname = comm == PETSC_COMM_SELF ? "self" : "world";
        if (!ok) {
          PetscPrintf(PETSC_COMM_WORLD, "  %s on %s, np=%d: unavailable: %s\n", type, cname, np, why.c_str());
          skipped += std::string(" ") + type + "/" + cname + "/" + std::to_string(np);
          continue;
        }
        ++ran;
        PartitionQuality q;
        ASSERT_EQ(partition_quality(g, part, np, &q), 0);
        PetscPrintf(PETSC_COMM_WORLD, "  %s on %s: %s\n", type, cname, q.str().c_str());
        NSCD_EXPECT_ALL(q.imbalance <= 1.15);
        NSCD_EXPECT_ALL(q.empty_parts == 0);
        NSCD_EXPECT_ALL(q.boundary_fraction < 0.15 * std::sqrt((double)np));
        // Every rank gets the same answer on the world communicator.
        if (comm == PETSC_COMM_WORLD) {
          std::vector<int> root(part);
          MPI_Bcast(root.data(), (int)root.size(), MPI_INT, 0, PETSC_COMM_WORLD);
          NSCD_EXPECT_ALL(root == part);
        }
      }
  // ptscotch on PETSC_COMM_SELF must work in this PETSc; the rest may be skipped.
  EXPECT_GE(ran, 3);
  if (!skipped.empty()) PetscPrintf(PETSC_COMM_WORLD, "  skipped:%s\n", skipped.c_str());
}

// ------------------------------------------------------------------------------------
// Registry: every registered partitioner on the same packing.

TEST(Registry, NamesAndEveryPartitioner)
{
  const auto names = partitioner_types();
  const std::vector<std::string> expect = {"orb", "metis", "ptscotch", "hierarch", "strips"};
  EXPECT_EQ(names, expect);
  const std::string help = partitioner_help();
  for (const auto &n : expect) EXPECT_NE(help.find(n + ":"), std::string::npos);
  PetscFunctionList fl = nullptr;
  ASSERT_EQ(partitioner_function_list(&fl), 0);
  void (*f)(void) = nullptr;
  ASSERT_EQ(PetscFunctionListFind(fl, "metis", &f), 0);
  EXPECT_EQ((void *)f, (void *)PartitionerCreate_Metis);
  PetscFunctionListDestroy(&fl);
  {
    std::unique_ptr<Partitioner> p;
    PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
    const PetscErrorCode ierr = partitioner_create("nope", &p);
    PetscPopErrorHandler();
    EXPECT_NE(ierr, 0);
  }

  const Packing P = square_packing(30, 30);
  PartitionProblem pb;
  pb.nparts = 6;
  pb.grid = P.g;
  pb.n_particles = (PetscInt)P.gid.size();
  pb.gid = P.gid.data();
  pb.x = P.x.data();
  pb.y = P.y.data();
  pb.n_contacts = (PetscInt)P.ci.size();
  pb.ci = P.ci.data();
  pb.cj = P.cj.data();
  for (const auto &n : names) {
    std::unique_ptr<Partitioner> p;
    ASSERT_EQ(partitioner_create(n, &p), 0);
    EXPECT_EQ(std::string(p->type()), n);
    PartitionResult res;
    PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
    const PetscErrorCode ierr = p->partition(pb, &res);
    PetscPopErrorHandler();
    if (ierr && n == "hierarch") {
      PetscPrintf(PETSC_COMM_WORLD, "  registry %s: unavailable here (error %d), skipped\n", n.c_str(), (int)ierr);
      continue;
    }
    ASSERT_EQ(ierr, 0) << n;
    PetscPrintf(PETSC_COMM_WORLD, "  registry %-8s %s\n", n.c_str(), res.quality.str().c_str());
    ASSERT_EQ(res.particle_part.size(), P.gid.size());
    ASSERT_EQ(res.contact_part.size(), P.ci.size());
    std::set<int> used(res.particle_part.begin(), res.particle_part.end());
    EXPECT_EQ((int)used.size(), 6) << n;
    EXPECT_TRUE(*used.begin() >= 0 && *used.rbegin() < 6);
    EXPECT_LT(res.quality.boundary_fraction, 0.35) << n;
    EXPECT_LE(res.quality.imbalance, 1.25) << n;
    EXPECT_EQ(p->geometric(), n == "orb" || n == "strips");
    if (p->geometric())
      for (size_t k = 0; k < P.gid.size(); ++k) EXPECT_EQ(res.particle_part[k], p->owner(P.x[k], P.y[k]));
    // Same problem again with the previous parts: nothing migrates.
    PartitionProblem pb2 = pb;
    pb2.previous = res.particle_part.data();
    PartitionResult res2;
    ASSERT_EQ(p->partition(pb2, &res2), 0);
    if (n != "ptscotch" && n != "hierarch") EXPECT_EQ(res2.quality.migrated, 0) << n;
    else EXPECT_GE(res2.quality.migrated, 0);
  }
  // ORB through the interface: rebalance moves the cuts when one rank is slow.
  std::unique_ptr<Partitioner> orb;
  ASSERT_EQ(partitioner_create("orb", &orb), 0);
  PartitionResult res;
  ASSERT_EQ(orb->partition(pb, &res), 0);
  std::vector<double> T(6, 1.0);
  T[5] = 3.0;
  bool moved = false;
  ASSERT_EQ(orb->rebalance(T, {}, 0.1, &moved), 0);
  EXPECT_TRUE(moved);
  PartitionResult res2;
  pb.previous = res.particle_part.data();
  ASSERT_EQ(orb->partition(pb, &res2), 0);
  EXPECT_GT(res2.quality.migrated, 0);
  const auto cnt = [](const std::vector<int> &v, int k) { return std::count(v.begin(), v.end(), k); };
  EXPECT_LT(cnt(res2.particle_part, 5), cnt(res.particle_part, 5));
  ASSERT_EQ(orb->rebalance(std::vector<double>(6, 1.0), {}, 0.1, &moved), 0);
  EXPECT_FALSE(moved);
}
