// Strips: the simplest geometric decomposition, np slabs along the longest axis bounded by
// cell lines. A baseline for ORB (thesis 9.4.2): its boundaries are longer (a slab has
// two full-length walls), so its boundary-contact fraction p is larger for large Np.
#include "nscd/decompose/partition.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace nscd {

namespace {
int longest_axis(const CellGrid &g) { return g.width() >= g.height() ? 0 : 1; }
} // namespace

Strips Strips::equal_area(const CellGrid &grid, int np)
{
  Strips s;
  s.grid_ = grid;
  s.axis_ = longest_axis(grid);
  np = std::max(np, 1);
  const PetscInt L = s.axis_ == 0 ? grid.ncx : grid.ncy;
  s.lines_.resize(np + 1);
  for (int k = 0; k <= np; ++k)
    s.lines_[k] = (PetscInt)std::llround((double)k * (double)L / (double)np);
  return s;
}

Strips Strips::from_lines(const CellGrid &grid, int axis, const std::vector<PetscInt> &lines)
{
  Strips s;
  s.grid_ = grid;
  s.axis_ = axis;
  s.lines_ = lines;
  return s;
}

Strips Strips::equal_count(const CellGrid &grid, int np, PetscInt n, const double *x,
                           const double *y)
{
  Strips s = equal_area(grid, np);
  np = std::max(np, 1);
  if (n <= 0 || np == 1) return s;
  const PetscInt L = s.axis_ == 0 ? grid.ncx : grid.ncy;
  std::vector<PetscInt> cum(L + 1, 0); // cum[m]: particles in cells [0, m) along the axis
  for (PetscInt p = 0; p < n; ++p) {
    const PetscInt c = s.axis_ == 0 ? grid.cell_x(x[p]) : grid.cell_y(y[p]);
    ++cum[c + 1];
  }
  for (PetscInt m = 0; m < L; ++m) cum[m + 1] += cum[m];
  for (int k = 1; k < np; ++k) {
    // Nearest cell line to k n / np, leaving at least one cell per remaining strip.
    const double target = (double)k * (double)n / (double)np;
    const PetscInt lo = std::min<PetscInt>(s.lines_[k - 1] + 1, L);
    const PetscInt hi = std::max<PetscInt>(lo, L - (np - k));
    PetscInt best = lo;
    double dbest = std::fabs((double)cum[lo] - target);
    for (PetscInt m = lo + 1; m <= std::min(hi, L); ++m) {
      const double d = std::fabs((double)cum[m] - target);
      if (d < dbest) {
        dbest = d;
        best = m;
      }
      if ((double)cum[m] > target) break; // cum is non-decreasing: d only grows from here
    }
    s.lines_[k] = best;
  }
  s.lines_[np] = L;
  return s;
}

int Strips::owner_cell(PetscInt i, PetscInt j) const
{
  const PetscInt c = axis_ == 0 ? i : j;
  // The last line <= c; empty strips (equal lines) are skipped by upper_bound.
  const auto it = std::upper_bound(lines_.begin(), lines_.end(), c);
  const int k = (int)(it - lines_.begin()) - 1;
  return std::min(std::max(k, 0), np() - 1);
}

int Strips::owner(double x, double y) const { return owner_cell(grid_.cell_x(x), grid_.cell_y(y)); }

CellRect Strips::rect(int rank) const
{
  CellRect r{0, grid_.ncx, 0, grid_.ncy};
  if (axis_ == 0) {
    r.i0 = lines_[rank];
    r.i1 = lines_[rank + 1];
  } else {
    r.j0 = lines_[rank];
    r.j1 = lines_[rank + 1];
  }
  return r;
}

std::vector<CellRect> Strips::rects() const
{
  std::vector<CellRect> r(np());
  for (int k = 0; k < np(); ++k) r[k] = rect(k);
  return r;
}

std::string Strips::describe() const
{
  std::ostringstream os;
  os << "strips: " << np() << " slabs along " << (axis_ == 0 ? "x" : "y") << ", cell lines";
  for (PetscInt l : lines_) os << " " << l;
  os << "\n";
  return os.str();
}

PetscErrorCode StripsPartitioner::partition(const PartitionProblem &pb, PartitionResult *res)
{
  PetscFunctionBeginUser;
  PetscCheck(pb.nparts >= 1, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE, "nparts %d < 1", pb.nparts);
  if (by_count && pb.x && pb.y)
    strips_ = Strips::equal_count(pb.grid, pb.nparts, pb.n_particles, pb.x, pb.y);
  else strips_ = Strips::equal_area(pb.grid, pb.nparts);
  PetscCall(partition_geometric(*this, pb, graph_options, res));
  PetscFunctionReturn(0);
}

PetscErrorCode PartitionerCreate_Strips(std::unique_ptr<Partitioner> *p)
{
  PetscFunctionBeginUser;
  p->reset(new StripsPartitioner);
  PetscFunctionReturn(0);
}

} // namespace nscd
