// Ownership (thesis 9.4.1-9.4.2): the global cell grid of the partitioners, the geometric
// partition on it, and the owner of every contact row, decided while the detection finds
// it (orb/strips: the middle of the gap; graph types: the first body's owner unless the
// partition says otherwise). Also the count of boundary contacts, p of 9.4.1.
#include "distributed_impl.hpp"

#include <algorithm>
#include <cmath>

namespace nscd {

using namespace decompose_impl;

// The global cell grid of the partitioners: cells at least the boundary width, covering the
// natives (the box in a periodic direction); rebuilt only when the particles leave it or
// shrink far inside it.
void Distributed::Impl::grid_extent(const Scene &s, double l[4]) const
{
  const Particles &p = s.p;
  l[0] = l[1] = l[2] = l[3] = -kInf;
  for (PetscInt k = 0; k < p.n_native; ++k) {
    l[0] = std::max(l[0], -p.x[k]);
    l[1] = std::max(l[1], p.x[k]);
    l[2] = std::max(l[2], -p.y[k]);
    l[3] = std::max(l[3], p.y[k]);
  }
}

void Distributed::Impl::grid_apply(const Scene &s, const double g[4], bool force, bool *changed)
{
  double xlo = -g[0] - rmax, xhi = g[1] + rmax, ylo = -g[2] - rmax, yhi = g[3] + rmax;
  if (!(xhi > xlo)) { xlo = s.box.xlo; xhi = s.box.xhi; }
  if (!(yhi > ylo)) { ylo = s.box.ylo; yhi = s.box.yhi; }
  if (s.box.periodic_x) { xlo = s.box.xlo; xhi = s.box.xhi; }
  *changed = false;
  const CellGrid &G = D.grid_;
  if (!force && have_grid) {
    const double gx1 = G.x0 + G.width(), gy1 = G.y0 + G.height();
    bool ok = G.ax >= width && G.ay >= width;
    // Particles far outside the grid, or the grid far larger than the particles' extent.
    if (!s.box.periodic_x) ok = ok && xlo > G.x0 - 2 * G.ax && xhi < gx1 + 2 * G.ax && xlo < G.x0 + 2 * G.ax && xhi > gx1 - 2 * G.ax;
    ok = ok && ylo > G.y0 - 2 * G.ay && yhi < gy1 + 2 * G.ay && ylo < G.y0 + 2 * G.ay && yhi > gy1 - 2 * G.ay;
    if (ok) return;
  }
  // Cells a little larger than needed so that a slowly growing range does not regrid.
  D.grid_ = CellGrid::covering(xlo, xhi, ylo, yhi, width * (force ? 1.0 : 1.05));
  if (s.box.periodic_x) {
    D.grid_.x0 = s.box.xlo;
    D.grid_.ax = s.box.Lx() / (double)D.grid_.ncx;
  }
  have_grid = true;
  *changed = true;
}

PetscErrorCode Distributed::Impl::update_grid(const Scene &s, bool force, bool *changed)
{
  PetscFunctionBeginUser;
  double l[4], g[4];
  grid_extent(s, l);
  PetscCallMPI(MPI_Allreduce(l, g, 4, MPI_DOUBLE, MPI_MAX, comm));
  grid_apply(s, g, force, changed);
  PetscFunctionReturn(0);
}

// Geometric partitioners: (re)build the partition on the grid (natives only).
PetscErrorCode Distributed::Impl::geometric_partition(const Scene &s)
{
  PetscFunctionBeginUser;
  const Particles &p = s.p;
  PartitionProblem pb;
  pb.nparts = size;
  pb.grid = D.grid_;
  pb.n_particles = p.n_native;
  pb.gid = p.gid.data();
  pb.x = p.x.data();
  pb.y = p.y.data();
  pb.comm = comm;
  PartitionResult res;
  PetscCall(D.part_->partition(pb, &res));
  PetscFunctionReturn(0);
}

// The owner of a pair row that the detection cannot give to this rank at once.
int Distributed::Impl::row_owner(const Scene &s, const ContactRow &row, double gap, std::uint64_t key) const
{
  const Particles &p = s.p;
  const int oi = particle_owner(p, row.i), oj = particle_owner(p, row.j);
  if (geometric) {
    // The middle of the gap.
    const double h = p.r[row.i] + 0.5 * gap;
    const double px = s.box.wrap_x(p.x[row.i] + row.nx * h), py = p.y[row.i] + row.ny * h;
    int o = D.part_->owner(px, py);
    // A contact whose position lies with a third rank (near a domain corner) would be
    // updated in parallel with both its bodies: give it to the first body's owner.
    if (!D.opt_.strict_position && o != oi && o != oj) o = oi;
    return o;
  }
  if (oi != oj && std::binary_search(exceptions.begin(), exceptions.end(), key)) return oj;
  return oi;
}

int Distributed::Impl::owner_cb(void *ctx, const ContactRow &row, double gap, std::uint64_t key)
{
  const OwnerCtx *c = (const OwnerCtx *)ctx;
  return c->I->row_owner(*c->s, row, gap, key);
}

// Detection among natives and ghosts with the ownership of every row (owned rows first,
// then the foreign rows: rows of this rank's natives owned by another rank).
// Geometric: a native sent to nobody is farther than l from every other domain, so the
// middle of any of its gaps (within r_max + range / 2 < l) lies in this domain: its rows
// are owned without a lookup. Graph: a row goes with its first body, except the
// partitioner's exceptions.
PetscErrorCode Distributed::Impl::detect_owned(Simulation &sim, double range, DetectStats *ds)
{
  PetscFunctionBeginUser;
  Scene &s = sim.scene;
  const PetscInt nn = s.p.n_native;
  OwnerCtx ctx{this, &s};
  own.n_native = nn;
  own.rank = rank;
  own.sent = geometric && (PetscInt)sent.size() == nn ? sent.data() : nullptr;
  own.native_pairs_owned = !geometric;
  own.owner = owner_cb;
  own.ctx = &ctx;
  PetscCall(detect_contacts_owned(s, sim.contacts, sim.detect_opts, range, ds, own, &sim.detect_ws, &sim.candidates));
  own.ctx = nullptr;
  foreign_owner.swap(own.foreign_owner);
  PetscFunctionReturn(0);
}

// The number of boundary contacts: owned ones touching a ghost, or a native that has a
// foreign row.
PetscErrorCode Distributed::Impl::count_boundary(Simulation &sim, PetscInt *n_boundary)
{
  PetscFunctionBeginUser;
  const PetscInt nn = sim.scene.p.n_native;
  const ContactList &pp = sim.contacts.pp, &pw = sim.contacts.pw;
  std::vector<char> &has_foreign = has_foreign_buf;
  has_foreign.assign(nn, 0);
  for (PetscInt k = pp.n_owned; k < pp.size(); ++k) {
    if (pp.row[k].i < nn) has_foreign[pp.row[k].i] = 1;
    if (pp.row[k].j < nn) has_foreign[pp.row[k].j] = 1;
  }
  auto boundary = [&](PetscInt k) {
    const PetscInt i = pp.row[k].i, j = pp.row[k].j;
    return i >= nn || j >= nn || has_foreign[i] || has_foreign[j];
  };
  PetscInt nb = 0;
  // With the geometric rule only a sent native can have a foreign row: the candidates
  // are the owned rows with a ghost or a sent native (O(boundary)).
  if (own.sent)
    for (PetscInt k : own.boundary_rows) nb += boundary(k);
  else
    for (PetscInt k = 0; k < pp.n_owned; ++k) nb += boundary(k);
  for (PetscInt k = 0; k < pw.size(); ++k) nb += has_foreign[pw.row[k].i];
  *n_boundary = nb;
  PetscFunctionReturn(0);
}

} // namespace nscd
