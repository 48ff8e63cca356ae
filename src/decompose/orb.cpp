// Hierarchical orthogonal recursive bisection for any number of ranks (thesis 9.4.2,
// Fig. 9.5) and its adaptive load balancing (9.4.3, Eq. 9.5-9.7).
//
// The tree is built level by level: every node of level l-1 branches until
// 2^l < Np <= 2^(l+1), then only the first Np - 2^l leaves of level l branch, left to
// right. Leaves numbered left to right are the ranks. Each internal node bisects its
// rectangle of cells across its longer side (so the cut, the domain boundary, is as
// short as possible) at the cell line nearest to its share of the area; the share is
// (leaves left)/(leaves) at first and nu_j/(nu_j + nu_k) after load balancing.
// Boundaries stay on the global cell grid because the cell size is the boundary width.
#include "nscd/decompose/partition.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <sstream>

namespace nscd {

namespace {
PetscInt clamp_cell(double t, PetscInt n)
{
  if (!(t > 0)) return 0; // also catches NaN
  const double f = std::floor(t);
  if (f >= (double)(n - 1)) return n - 1;
  return (PetscInt)f;
}
PetscInt ceil_div(PetscInt a, PetscInt b) { return b > 0 ? (a + b - 1) / b : 0; }
} // namespace

PetscInt CellGrid::cell_x(double x) const { return clamp_cell((x - x0) / ax, ncx); }
PetscInt CellGrid::cell_y(double y) const { return clamp_cell((y - y0) / ay, ncy); }

CellGrid CellGrid::covering(double xlo, double xhi, double ylo, double yhi, double min_cell)
{
  CellGrid g;
  g.x0 = xlo;
  g.y0 = ylo;
  const double Lx = xhi - xlo, Ly = yhi - ylo;
  g.ncx = std::max<PetscInt>(1, (PetscInt)std::floor(Lx / min_cell));
  g.ncy = std::max<PetscInt>(1, (PetscInt)std::floor(Ly / min_cell));
  g.ax = Lx / (double)g.ncx;
  g.ay = Ly / (double)g.ncy;
  return g;
}

double load_imbalance(const std::vector<double> &T)
{
  if (T.empty()) return 0;
  double s = 0, s2 = 0;
  for (double t : T) {
    s += t;
    s2 += t * t;
  }
  const double n = (double)T.size(), mean = s / n;
  if (!(mean > 0)) return 0;
  const double var = std::max(0.0, s2 / n - mean * mean);
  return std::sqrt(var) / mean;
}

OrbTree::OrbTree(const CellGrid &grid, int np) : grid_(grid), np_(std::max(np, 1))
{
  nodes_.assign(1, OrbNode{});
  auto branch = [this](int n) {
    OrbNode c;
    c.parent = n;
    c.level = nodes_[n].level + 1;
    const int l = (int)nodes_.size();
    nodes_.push_back(c);
    nodes_.push_back(c);
    nodes_[n].left = l;
    nodes_[n].right = l + 1;
  };
  if (np_ >= 2) {
    int l = 0; // 2^l < Np <= 2^(l+1)
    while ((1 << (l + 1)) < np_) ++l;
    std::vector<int> level = {0};
    for (int k = 1; k <= l; ++k) {
      std::vector<int> next;
      for (int n : level) {
        branch(n);
        next.push_back(nodes_[n].left);
        next.push_back(nodes_[n].right);
      }
      level.swap(next);
    }
    for (int m = 0; m < np_ - (1 << l); ++m) branch(level[m]);
  }
  // Leaves left to right are the ranks.
  leaf_.assign(np_, -1);
  int rank = 0;
  std::function<void(int)> number = [&](int n) {
    OrbNode &nd = nodes_[n];
    if (nd.leaf()) {
      nd.first = rank;
      nd.count = 1;
      leaf_[rank++] = n;
      return;
    }
    number(nd.left);
    number(nd.right);
    nodes_[n].first = nodes_[nodes_[n].left].first;
    nodes_[n].count = nodes_[nodes_[n].left].count + nodes_[nodes_[n].right].count;
    nodes_[n].share = (double)nodes_[nodes_[n].left].count / (double)nodes_[n].count;
  };
  number(0);
  recut();
}

int OrbTree::depth() const
{
  int d = 0;
  for (const OrbNode &n : nodes_) d = std::max(d, n.level);
  return d;
}

void OrbTree::recut()
{
  if (nodes_.empty()) return;
  nodes_[0].rect = CellRect{0, grid_.ncx, 0, grid_.ncy};
  // Parents precede their children in nodes_, so one forward pass is top-down.
  for (OrbNode &nd : nodes_) {
    if (nd.leaf()) continue;
    const CellRect R = nd.rect;
    const PetscInt w = std::max<PetscInt>(R.nx(), 0), h = std::max<PetscInt>(R.ny(), 0);
    const int nl = nodes_[nd.left].count, nr = nodes_[nd.right].count;
    // A vertical cut is h*ay long, a horizontal one w*ax: cut across the longer side,
    // unless that side is a single cell.
    bool vertical = (double)w * grid_.ax >= (double)h * grid_.ay;
    if (vertical && w < 2 && h >= 2) vertical = false;
    if (!vertical && h < 2 && w >= 2) vertical = true;
    const PetscInt L = vertical ? w : h, M = vertical ? h : w;
    PetscInt k = (PetscInt)std::llround(nd.share * (double)L);
    if (L >= 2) {
      // At least one cell on each side, and if possible as many cells as leaves.
      const PetscInt lo = std::max<PetscInt>(1, ceil_div(nl, M));
      const PetscInt hi = std::min<PetscInt>(L - 1, L - ceil_div(nr, M));
      if (lo <= hi) k = std::min(std::max(k, lo), hi);
      else k = std::min<PetscInt>(std::max<PetscInt>(k, 1), L - 1);
    } else {
      k = nd.share >= 0.5 ? L : 0; // a single cell cannot be split: one side stays empty
    }
    nd.axis = vertical ? 0 : 1;
    CellRect a = R, b = R;
    if (vertical) {
      nd.cut = R.i0 + k;
      a.i1 = b.i0 = nd.cut;
    } else {
      nd.cut = R.j0 + k;
      a.j1 = b.j0 = nd.cut;
    }
    nodes_[nd.left].rect = a;
    nodes_[nd.right].rect = b;
  }
}

int OrbTree::owner_cell(PetscInt i, PetscInt j) const
{
  int n = 0;
  while (!nodes_[n].leaf()) {
    const OrbNode &nd = nodes_[n];
    const PetscInt c = nd.axis == 0 ? i : j;
    n = c < nd.cut ? nd.left : nd.right;
  }
  return nodes_[n].first;
}

int OrbTree::owner(double x, double y) const
{
  return owner_cell(grid_.cell_x(x), grid_.cell_y(y));
}

std::vector<CellRect> OrbTree::rects() const
{
  std::vector<CellRect> r(np_);
  for (int k = 0; k < np_; ++k) r[k] = rect(k);
  return r;
}

std::vector<double> OrbTree::volumes() const
{
  std::vector<double> v(np_);
  for (int k = 0; k < np_; ++k) v[k] = rect(k).empty() ? 0.0 : rect(k).area(grid_);
  return v;
}

std::vector<double> OrbTree::shares() const
{
  std::vector<double> s(nodes_.size(), 0.0);
  for (size_t n = 0; n < nodes_.size(); ++n)
    if (!nodes_[n].leaf()) s[n] = nodes_[n].share;
  return s;
}

void OrbTree::set_shares(const std::vector<double> &share)
{
  for (size_t n = 0; n < nodes_.size() && n < share.size(); ++n)
    if (!nodes_[n].leaf()) nodes_[n].share = std::min(1.0, std::max(0.0, share[n]));
  recut();
}

void OrbTree::set_grid(const CellGrid &grid)
{
  grid_ = grid;
  recut();
}

void OrbTree::balance(const std::vector<double> &T, const std::vector<double> &Vin, double relax)
{
  if ((int)T.size() != np_ || nodes_.empty()) return;
  const std::vector<double> V = (int)Vin.size() == np_ ? Vin : volumes();
  double tmax = 0;
  for (double t : T) tmax = std::max(tmax, t);
  if (!(tmax > 0)) return;
  const double w = (relax > 0 && relax < 1) ? relax : 1.0;
  // Eq. 9.6: calculating capacity, summed bottom-up (children follow parents in nodes_).
  std::vector<double> nu(nodes_.size(), 0.0);
  for (size_t n = nodes_.size(); n-- > 0;) {
    const OrbNode &nd = nodes_[n];
    if (nd.leaf()) {
      const double t = std::max(T[nd.first], 1e-12 * tmax);
      nu[n] = std::max(0.0, V[nd.first]) / t;
    } else {
      nu[n] = nu[nd.left] + nu[nd.right];
    }
  }
  // Eq. 9.7 at every internal node, then recut all walls top-down.
  for (size_t n = 0; n < nodes_.size(); ++n) {
    OrbNode &nd = nodes_[n];
    if (nd.leaf()) continue;
    const double s = nu[nd.left] + nu[nd.right];
    const double target = s > 0 ? nu[nd.left] / s : (double)nodes_[nd.left].count / (double)nd.count;
    nd.share = (1 - w) * nd.share + w * target;
  }
  recut();
}

bool OrbTree::balance_if_needed(const std::vector<double> &T, const std::vector<double> &V,
                                double threshold, double *sigma, double relax)
{
  const double s = load_imbalance(T);
  if (sigma) *sigma = s;
  if (s < threshold) return false;
  balance(T, V, relax);
  return true;
}

std::vector<OrbCut> OrbTree::cut_positions() const
{
  std::vector<OrbCut> cuts;
  for (size_t n = 0; n < nodes_.size(); ++n) {
    const OrbNode &nd = nodes_[n];
    if (nd.leaf()) continue;
    OrbCut c;
    c.node = (int)n;
    c.level = nd.level;
    c.axis = nd.axis;
    c.line = nd.cut;
    c.share = nd.share;
    c.n_left = nodes_[nd.left].count;
    c.n_right = nodes_[nd.right].count;
    if (nd.axis == 0) {
      c.coord = grid_.line_x(nd.cut);
      c.lo = nd.rect.ylo(grid_);
      c.hi = nd.rect.yhi(grid_);
    } else {
      c.coord = grid_.line_y(nd.cut);
      c.lo = nd.rect.xlo(grid_);
      c.hi = nd.rect.xhi(grid_);
    }
    const PetscInt all = nd.rect.n_cells();
    c.realised = all > 0 ? (double)nodes_[nd.left].rect.n_cells() / (double)all : 0.0;
    cuts.push_back(c);
  }
  return cuts;
}

std::string OrbTree::describe() const
{
  std::ostringstream os;
  os << "ORB tree: " << np_ << " ranks, depth " << depth() << ", grid " << grid_.ncx << " x "
     << grid_.ncy << " cells of " << grid_.ax << " x " << grid_.ay << " at (" << grid_.x0
     << ", " << grid_.y0 << ")\n";
  std::function<void(int)> show = [&](int n) {
    const OrbNode &nd = nodes_[n];
    os << std::string(2 * (nd.level + 1), ' ');
    const CellRect &r = nd.rect;
    if (nd.leaf()) {
      os << "rank " << nd.first << ": cells [" << r.i0 << "," << r.i1 << ") x [" << r.j0 << ","
         << r.j1 << ")\n";
      return;
    }
    const int nl = nodes_[nd.left].count, nr = nodes_[nd.right].count;
    os << "ranks " << nd.first << "-" << nd.first + nd.count - 1 << ": "
       << (nd.axis == 0 ? "x = " : "y = ")
       << (nd.axis == 0 ? grid_.line_x(nd.cut) : grid_.line_y(nd.cut)) << " (line " << nd.cut
       << "), share " << nd.share << " (" << nl << ":" << nr << " leaves)\n";
    show(nd.left);
    show(nd.right);
  };
  if (!nodes_.empty()) show(0);
  return os.str();
}

// ------------------------------------------------------------------------------------

namespace {
bool same_grid(const CellGrid &a, const CellGrid &b)
{
  return a.x0 == b.x0 && a.y0 == b.y0 && a.ax == b.ax && a.ay == b.ay && a.ncx == b.ncx &&
         a.ncy == b.ncy;
}
} // namespace

PetscErrorCode OrbPartitioner::partition(const PartitionProblem &pb, PartitionResult *res)
{
  PetscFunctionBeginUser;
  PetscCheck(pb.nparts >= 1, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE, "nparts %d < 1", pb.nparts);
  if (tree_.np() != pb.nparts) tree_ = OrbTree(pb.grid, pb.nparts);
  else if (!same_grid(tree_.grid(), pb.grid)) tree_.set_grid(pb.grid); // keep the balanced shares
  PetscCall(partition_geometric(*this, pb, graph_options, res));
  PetscFunctionReturn(0);
}

PetscErrorCode OrbPartitioner::rebalance(const std::vector<double> &T, const std::vector<double> &V,
                                         double threshold, bool *moved)
{
  PetscFunctionBeginUser;
  PetscCheck(tree_.np() > 0, PETSC_COMM_SELF, PETSC_ERR_ARG_WRONGSTATE,
             "orb: rebalance before the first partition");
  PetscCheck((int)T.size() == tree_.np(), PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ,
             "orb: %d times for %d ranks", (int)T.size(), tree_.np());
  *moved = tree_.balance_if_needed(T, V, threshold, &last_sigma, relax);
  PetscFunctionReturn(0);
}

PetscErrorCode PartitionerCreate_Orb(std::unique_ptr<Partitioner> *p)
{
  PetscFunctionBeginUser;
  p->reset(new OrbPartitioner);
  PetscFunctionReturn(0);
}

} // namespace nscd
