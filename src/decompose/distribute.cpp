// The distributed step (distribute.hpp): ghosts, contact ownership, PetscSF ghost
// updates, migration and load balancing (thesis 9.4.1-9.4.3).
#include "nscd/base/options.hpp"
#include "nscd/decompose/distribute.hpp"
#include "nscd/detect/detect.hpp"
#include "nscd/ncp/kernels.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <sstream>
#include <type_traits>

namespace nscd {

namespace {

// Sub-events of CDDecompose (-log_view): where the decomposition stage spends its time.
struct DecomposeEvents {
  PetscLogEvent migrate, ghosts, detect, classify, csf, warm;
};
PetscErrorCode decompose_events(DecomposeEvents **ev)
{
  static DecomposeEvents e;
  static bool done = false;
  PetscFunctionBeginUser;
  if (!done) {
    PetscClassId cid;
    PetscCall(PetscClassIdRegister("nscd-decompose", &cid));
    PetscCall(PetscLogEventRegister("CDDMigrate", cid, &e.migrate));
    PetscCall(PetscLogEventRegister("CDDGhosts", cid, &e.ghosts));
    PetscCall(PetscLogEventRegister("CDDDetect", cid, &e.detect));
    PetscCall(PetscLogEventRegister("CDDClassify", cid, &e.classify));
    PetscCall(PetscLogEventRegister("CDDContactSF", cid, &e.csf));
    PetscCall(PetscLogEventRegister("CDDWarmStart", cid, &e.warm));
    done = true;
  }
  *ev = &e;
  PetscFunctionReturn(0);
}

// Everything a particle carries when it is sent (ghost or migration): every field of the
// particle table (scene.hpp), whose fields all have kSyncGhost and kSyncMigrate.
struct PRec {
  std::int64_t gid;
  std::int64_t root;  // ghosts: the sender's compact root index in the particle SF
  double v[kParticleFieldCount];
};

void pack(const Particles &p, PetscInt k, PRec &r)
{
  r.gid = p.gid[k];
  for (int f = 0; f < kParticleFieldCount; ++f) r.v[f] = (p.*kParticleFields[f].member)[k];
}
void unpack(const PRec &r, Particles &p, PetscInt k)
{
  p.gid[k] = (PetscInt)r.gid;
  for (int f = 0; f < kParticleFieldCount; ++f) (p.*kParticleFields[f].member)[k] = r.v[f];
}

struct MemRec {
  std::uint64_t key;
  double rn, rt, tr;
};

// One record of the cell directory (graph partitions).
struct DirRec {
  std::int64_t cell;
  std::int32_t rank;
  std::int32_t flag;  // 1: the rank has natives in the cell
};

struct PartRec {
  std::int64_t gid, owner;
  double x, y;
};

// Sparse all-to-all of trivially copyable records: send[r] goes to rank r; recv gets the
// records of all ranks in rank order, count[r] of them from rank r.
template <class T>
PetscErrorCode alltoallv(MPI_Comm comm, const std::vector<std::vector<T>> &send, std::vector<T> *recv,
                         std::vector<int> *count)
{
  static_assert(std::is_trivially_copyable<T>::value, "records must be trivially copyable");
  PetscFunctionBeginUser;
  const int size = (int)send.size();
  std::vector<int> sc(size), rc(size), sd(size + 1, 0), rd(size + 1, 0);
  for (int r = 0; r < size; ++r) sc[r] = (int)(send[r].size() * sizeof(T));
  PetscCallMPI(MPI_Alltoall(sc.data(), 1, MPI_INT, rc.data(), 1, MPI_INT, comm));
  for (int r = 0; r < size; ++r) {
    sd[r + 1] = sd[r] + sc[r];
    rd[r + 1] = rd[r] + rc[r];
  }
  std::vector<char> sbuf(std::max(sd[size], 1)), rbuf(std::max(rd[size], 1));
  for (int r = 0; r < size; ++r)
    if (sc[r]) std::memcpy(sbuf.data() + sd[r], send[r].data(), sc[r]);
  PetscCallMPI(MPI_Alltoallv(sbuf.data(), sc.data(), sd.data(), MPI_BYTE, rbuf.data(), rc.data(), rd.data(),
                             MPI_BYTE, comm));
  recv->resize(rd[size] / sizeof(T));
  if (rd[size]) std::memcpy((void *)recv->data(), rbuf.data(), rd[size]);
  if (count) {
    count->resize(size);
    for (int r = 0; r < size; ++r) (*count)[r] = rc[r] / (int)sizeof(T);
  }
  PetscFunctionReturn(0);
}

template <class T>
PetscErrorCode allgatherv(MPI_Comm comm, const std::vector<T> &mine, std::vector<T> *all, std::vector<int> *displ)
{
  PetscFunctionBeginUser;
  int size;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  int n = (int)(mine.size() * sizeof(T));
  std::vector<int> rc(size), rd(size + 1, 0);
  PetscCallMPI(MPI_Allgather(&n, 1, MPI_INT, rc.data(), 1, MPI_INT, comm));
  for (int r = 0; r < size; ++r) rd[r + 1] = rd[r] + rc[r];
  std::vector<char> rbuf(std::max(rd[size], 1));
  PetscCallMPI(MPI_Allgatherv(mine.empty() ? nullptr : (const void *)mine.data(), n, MPI_BYTE, rbuf.data(),
                              rc.data(), rd.data(), MPI_BYTE, comm));
  all->resize(rd[size] / sizeof(T));
  if (rd[size]) std::memcpy((void *)all->data(), rbuf.data(), rd[size]);
  if (displ) {
    displ->resize(size + 1);
    for (int r = 0; r <= size; ++r) (*displ)[r] = rd[r] / (int)sizeof(T);
  }
  PetscFunctionReturn(0);
}

} // namespace

struct Distributed::Impl {
  Distributed &D;
  explicit Impl(Distributed &d) : D(d) {}

  MPI_Comm comm = MPI_COMM_NULL;
  int rank = 0, size = 1;
  bool geometric = true;
  OrbPartitioner *orb = nullptr;
  StripsPartitioner *strips = nullptr;
  StageEvents *ev = nullptr;
  DecomposeEvents *dev = nullptr;
  double rmax = 0;      // largest radius (global, constant)
  double width = 0;     // boundary width of the current step
  bool have_grid = false;

  std::vector<int> ghost_owner;  // per ghost (index - n_native)
  std::vector<char> sent;        // per native: sent as a ghost to some rank this step
  PairOwnership own;                      // detection with ownership (its buffers are reused)
  std::vector<char> has_foreign_buf;
  // Particle SF: roots = natives sent as ghosts (compact), leaves = ghosts.
  PetscSF psf = nullptr;
  std::vector<PetscInt> proot;
  std::vector<double> pbuf_root, pbuf_leaf;
  // Contact SF: roots = owned pp rows referenced by some rank (compact), leaves = foreign rows.
  PetscSF csf = nullptr;
  std::vector<PetscInt> croot;
  std::vector<int> foreign_owner;
  std::vector<double> cbuf_root, cbuf_leaf;
  int cu = 2;  // doubles per contact in the SF (3 with rolling friction)
  MPI_Datatype unit2 = MPI_DATATYPE_NULL, unit3 = MPI_DATATYPE_NULL;

  // Graph partitions: cut contacts that belong to the owner of the second body.
  std::vector<std::uint64_t> exceptions;
  std::vector<int> pending_dest;  // new owners of the natives after a repartition
  double p0 = -1;                 // boundary fraction right after the last partition
  PetscInt last_partition_step = 0;
  PartitionQuality quality;       // of the last graph partition
  double t_compute = 0;           // this rank's detection compute time of the step
  PetscInt pending_migrated = 0;

  ~Impl()
  {
    PetscBool fin = PETSC_FALSE;
    PetscFinalized(&fin);
    if (fin) return;
    if (psf) PetscSFDestroy(&psf);
    if (csf) PetscSFDestroy(&csf);
    if (unit2 != MPI_DATATYPE_NULL) MPI_Type_free(&unit2);
    if (unit3 != MPI_DATATYPE_NULL) MPI_Type_free(&unit3);
  }

  // ----------------------------------------------------------------------------------
  // Grid: the global cell grid of the partitioners (cells at least the boundary width).

  PetscErrorCode update_grid(const Scene &s, bool force, bool *changed)
  {
    PetscFunctionBeginUser;
    const Particles &p = s.p;
    double l[4] = {-kInf, -kInf, -kInf, -kInf}, g[4];
    for (PetscInt k = 0; k < p.n_native; ++k) {
      l[0] = std::max(l[0], -p.x[k]);
      l[1] = std::max(l[1], p.x[k]);
      l[2] = std::max(l[2], -p.y[k]);
      l[3] = std::max(l[3], p.y[k]);
    }
    PetscCallMPI(MPI_Allreduce(l, g, 4, MPI_DOUBLE, MPI_MAX, comm));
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
      if (ok) PetscFunctionReturn(0);
    }
    // Cells a little larger than needed so that a slowly growing range does not regrid.
    D.grid_ = CellGrid::covering(xlo, xhi, ylo, yhi, width * (force ? 1.0 : 1.05));
    if (s.box.periodic_x) {
      D.grid_.x0 = s.box.xlo;
      D.grid_.ax = s.box.Lx() / (double)D.grid_.ncx;
    }
    have_grid = true;
    *changed = true;
    PetscFunctionReturn(0);
  }

  // Geometric partitioners: (re)build the partition on the grid (natives only).
  PetscErrorCode geometric_partition(const Scene &s)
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

  // ----------------------------------------------------------------------------------
  // Ghost destinations.

  // Geometric: natives within the boundary width of another rank's domain (the domains
  // of edge ranks extend to infinity beyond the grid, points there belong to edge cells).
  void dests_geometric(const Scene &s, std::vector<std::pair<PetscInt, int>> &out) const
  {
    const Particles &p = s.p;
    const CellGrid &G = D.grid_;
    const bool per = s.box.periodic_x;
    const double L = s.box.Lx();
    struct R { double x0, x1, y0, y1; bool empty; };
    std::vector<R> rect(size);
    for (int r = 0; r < size; ++r) {
      const CellRect c = orb ? orb->tree().rect(r) : strips->strips().rect(r);
      R &q = rect[r];
      q.empty = c.empty();
      q.x0 = (c.i0 == 0 && !per) ? -kInf : G.line_x(c.i0);
      q.x1 = (c.i1 == G.ncx && !per) ? kInf : G.line_x(c.i1);
      q.y0 = c.j0 == 0 ? -kInf : G.line_y(c.j0);
      q.y1 = c.j1 == G.ncy ? kInf : G.line_y(c.j1);
    }
    const double w = width * (1 + 1e-9) + 1e-12;
    auto dist2 = [&](double x, double y, const R &q) {
      double dx = std::max({q.x0 - x, 0.0, x - q.x1});
      if (per) {
        dx = std::min(dx, std::max({q.x0 - (x + L), 0.0, (x + L) - q.x1}));
        dx = std::min(dx, std::max({q.x0 - (x - L), 0.0, (x - L) - q.x1}));
      }
      const double dy = std::max({q.y0 - y, 0.0, y - q.y1});
      return dx * dx + dy * dy;
    };
    const R &me = rect[rank];
    for (PetscInt k = 0; k < p.n_native; ++k) {
      const double x = p.x[k], y = p.y[k];
      // Deep inside the own domain: nobody needs it.
      if (!me.empty && x - me.x0 >= w && me.x1 - x >= w && y - me.y0 >= w && me.y1 - y >= w) continue;
      for (int r = 0; r < size; ++r) {
        if (r == rank || rect[r].empty) continue;
        if (dist2(x, y, rect[r]) < w * w) out.emplace_back(k, r);
      }
    }
  }

  // Graph: natives within one cell (>= boundary width) of another rank's natives, through
  // a directory of the occupied cells distributed over the ranks (cell % size).
  PetscErrorCode dests_directory(const Scene &s, std::vector<std::pair<PetscInt, int>> &out)
  {
    PetscFunctionBeginUser;
    const Particles &p = s.p;
    const CellGrid &G = D.grid_;
    const bool per = s.box.periodic_x;
    const PetscInt nn = p.n_native;
    std::vector<std::int64_t> cell(nn);
    for (PetscInt k = 0; k < nn; ++k) cell[k] = (std::int64_t)G.cell_y(p.y[k]) * G.ncx + G.cell_x(p.x[k]);
    std::vector<std::int64_t> occ(cell);
    std::sort(occ.begin(), occ.end());
    occ.erase(std::unique(occ.begin(), occ.end()), occ.end());
    // Posts: every cell of the 3x3 neighbourhood of an occupied cell, flagged when occupied.
    std::vector<std::pair<std::int64_t, int>> post;
    for (std::int64_t c : occ) {
      const PetscInt ci = (PetscInt)(c % G.ncx), cj = (PetscInt)(c / G.ncx);
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          PetscInt i = ci + di;
          const PetscInt j = cj + dj;
          if (j < 0 || j >= G.ncy) continue;
          if (i < 0 || i >= G.ncx) {
            if (!per) continue;
            i = (i + G.ncx) % G.ncx;
          }
          post.emplace_back((std::int64_t)j * G.ncx + i, (di == 0 && dj == 0) ? 1 : 0);
        }
    }
    std::sort(post.begin(), post.end());
    std::vector<std::vector<DirRec>> send(size);
    for (size_t a = 0; a < post.size();) {
      size_t b = a;
      int flag = 0;
      while (b < post.size() && post[b].first == post[a].first) flag |= post[b++].second;
      send[post[a].first % size].push_back(DirRec{post[a].first, rank, flag});
      a = b;
    }
    std::vector<DirRec> dir;
    PetscCall(alltoallv(comm, send, &dir, nullptr));
    std::sort(dir.begin(), dir.end(), [](const DirRec &a, const DirRec &b) {
      return a.cell != b.cell ? a.cell < b.cell : a.rank < b.rank;
    });
    // Replies: to every occupant of a cell, the other ranks interested in it.
    std::vector<std::vector<DirRec>> reply(size);
    for (size_t a = 0; a < dir.size();) {
      size_t b = a;
      while (b < dir.size() && dir[b].cell == dir[a].cell) ++b;
      if (b - a > 1)
        for (size_t u = a; u < b; ++u) {
          if (!dir[u].flag) continue;
          for (size_t v = a; v < b; ++v)
            if (v != u) reply[dir[u].rank].push_back(DirRec{dir[a].cell, dir[v].rank, 0});
        }
      a = b;
    }
    std::vector<DirRec> got;
    PetscCall(alltoallv(comm, reply, &got, nullptr));
    std::sort(got.begin(), got.end(), [](const DirRec &a, const DirRec &b) {
      return a.cell != b.cell ? a.cell < b.cell : a.rank < b.rank;
    });
    for (PetscInt k = 0; k < nn; ++k) {
      auto it = std::lower_bound(got.begin(), got.end(), cell[k], [](const DirRec &a, std::int64_t c) { return a.cell < c; });
      for (; it != got.end() && it->cell == cell[k]; ++it) out.emplace_back(k, (int)it->rank);
    }
    PetscFunctionReturn(0);
  }

  // Appends the ghosts and builds the particle SF.
  PetscErrorCode make_ghosts(Scene &s, std::vector<std::pair<PetscInt, int>> &dest)
  {
    PetscFunctionBeginUser;
    Particles &p = s.p;
    const PetscInt nn = p.n_native;
    std::vector<std::vector<PRec>> send(size);
    std::vector<PetscInt> rootidx(nn, -1);
    sent.assign(nn, 0);
    proot.clear();
    for (const auto &d : dest) {
      const PetscInt k = d.first;
      if (rootidx[k] < 0) {
        rootidx[k] = (PetscInt)proot.size();
        proot.push_back(k);
        sent[k] = 1;
      }
      PRec r;
      pack(p, k, r);
      r.root = rootidx[k];
      send[d.second].push_back(r);
    }
    std::vector<PRec> recv;
    std::vector<int> count;
    PetscCall(alltoallv(comm, send, &recv, &count));
    const PetscInt ng = (PetscInt)recv.size();
    p.resize(nn + ng);
    ghost_owner.resize(ng);
    std::vector<PetscSFNode> remote(ng);
    PetscInt g = 0;
    for (int src = 0; src < size; ++src)
      for (int c = 0; c < count[src]; ++c, ++g) {
        unpack(recv[g], p, nn + g);
        ghost_owner[g] = src;
        remote[g].rank = src;
        remote[g].index = (PetscInt)recv[g].root;
      }
    if (psf) PetscCall(PetscSFDestroy(&psf));
    PetscCall(PetscSFCreate(comm, &psf));
    PetscCall(PetscSFSetGraph(psf, (PetscInt)proot.size(), ng, nullptr, PETSC_COPY_VALUES, remote.data(), PETSC_COPY_VALUES));
    PetscCall(PetscSFSetUp(psf));
    pbuf_root.resize(3 * proot.size());
    pbuf_leaf.resize(3 * (size_t)ng);
    PetscFunctionReturn(0);
  }

  // ----------------------------------------------------------------------------------
  // Contacts: ownership, order, SF.

  int particle_owner(const Particles &p, PetscInt k) const { return k < p.n_native ? rank : ghost_owner[k - p.n_native]; }

  // The owner of a pair row that the detection cannot give to this rank at once.
  int row_owner(const Scene &s, const ContactRow &row, double gap, std::uint64_t key) const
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
  struct OwnerCtx {
    const Impl *I;
    const Scene *s;
  };
  static int owner_cb(void *ctx, const ContactRow &row, double gap, std::uint64_t key)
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
  PetscErrorCode detect_owned(Simulation &sim, double range, DetectStats *ds)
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
    PetscCall(detect_contacts_owned(s, sim.contacts, sim.detect_opts, range, ds, own, &sim.detect_ws));
    own.ctx = nullptr;
    foreign_owner.swap(own.foreign_owner);
    PetscFunctionReturn(0);
  }

  // The number of boundary contacts: owned ones touching a ghost, or a native that has a
  // foreign row.
  PetscErrorCode count_boundary(Simulation &sim, PetscInt *n_boundary)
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

  PetscErrorCode build_contact_sf(Simulation &sim)
  {
    PetscFunctionBeginUser;
    ContactList &pp = sim.contacts.pp;
    const PetscInt nown = pp.n_owned, nf = pp.size() - nown;
    std::vector<std::vector<std::uint64_t>> req(size);
    for (PetscInt t = 0; t < nf; ++t) req[foreign_owner[t]].push_back(pp.key[nown + t]);
    std::vector<std::uint64_t> keys;
    std::vector<int> kcount;
    PetscCall(alltoallv(comm, req, &keys, &kcount));
    // A foreign row on rank B has a body native to B, a ghost here: only the owned rows
    // touching a ghost can be asked for (O(boundary), not a sort of every owned row).
    const PetscInt nn = sim.scene.p.n_native;
    std::vector<std::pair<std::uint64_t, PetscInt>> byk;
    auto candidate = [&](PetscInt k) {
      if (pp.row[k].i >= nn || pp.row[k].j >= nn) byk.emplace_back(pp.key[k], k);
    };
    // The detection listed the owned rows with a ghost (among others): no pass over all.
    if (own.sent) for (PetscInt k : own.boundary_rows) candidate(k);
    else for (PetscInt k = 0; k < nown; ++k) candidate(k);
    std::sort(byk.begin(), byk.end());
    std::vector<PetscInt> rootidx(byk.size(), -1);  // by position in byk
    croot.clear();
    std::vector<std::vector<PetscInt>> rep(size);
    PetscInt bad = 0;
    size_t q = 0;
    for (int src = 0; src < size; ++src)
      for (int m = 0; m < kcount[src]; ++m, ++q) {
        auto it = std::lower_bound(byk.begin(), byk.end(), std::make_pair(keys[q], (PetscInt)-1));
        PetscInt idx = -1;
        if (it != byk.end() && it->first == keys[q]) {
          const size_t b = (size_t)(it - byk.begin());
          if (rootidx[b] < 0) {
            rootidx[b] = (PetscInt)croot.size();
            croot.push_back(it->second);
          }
          idx = rootidx[b];
        } else ++bad;
        rep[src].push_back(idx);
      }
    std::vector<PetscInt> ans;
    std::vector<int> acount;
    PetscCall(alltoallv(comm, rep, &ans, &acount));
    std::vector<PetscSFNode> remote(nf);
    std::vector<size_t> off(size + 1, 0);
    for (int r = 0; r < size; ++r) off[r + 1] = off[r] + acount[r];
    std::vector<size_t> next(off.begin(), off.end() - 1);
    for (PetscInt t = 0; t < nf; ++t) {
      const int o = foreign_owner[t];
      const PetscInt idx = ans[next[o]++];
      if (idx < 0) ++bad;
      remote[t].rank = o;
      remote[t].index = std::max(idx, (PetscInt)0);
    }
    PetscInt gbad = 0;
    PetscCallMPI(MPI_Allreduce(&bad, &gbad, 1, MPIU_INT, MPI_SUM, comm));
    PetscCheck(gbad == 0, comm, PETSC_ERR_PLIB,
               "Decomposition: %" PetscInt_FMT " foreign contacts have no owner row (inconsistent ownership or ghosts)", gbad);
    if (csf) PetscCall(PetscSFDestroy(&csf));
    PetscCall(PetscSFCreate(comm, &csf));
    PetscCall(PetscSFSetGraph(csf, (PetscInt)croot.size(), nf, nullptr, PETSC_COPY_VALUES, remote.data(), PETSC_COPY_VALUES));
    PetscCall(PetscSFSetUp(csf));
    cbuf_root.resize((size_t)cu * croot.size());
    cbuf_leaf.resize((size_t)cu * nf);
    PetscFunctionReturn(0);
  }

  // (a): owners' impulses into the foreign rows; with apply, their changes go to the bodies.
  PetscErrorCode bcast_contacts(ContactList &pp, BodyRow *body, bool apply)
  {
    PetscFunctionBeginUser;
    const bool roll = cu == 3;
    const PetscInt nown = pp.n_owned, nf = pp.size() - nown;
    for (size_t m = 0; m < croot.size(); ++m) {
      const PetscInt k = croot[m];
      cbuf_root[cu * m] = pp.row[k].rn;
      cbuf_root[cu * m + 1] = pp.row[k].rt;
      if (roll) cbuf_root[cu * m + 2] = pp.tr[k];
    }
    MPI_Datatype unit = roll ? unit3 : unit2;
    PetscCall(PetscSFBcastBegin(csf, unit, cbuf_root.data(), cbuf_leaf.data(), MPI_REPLACE));
    PetscCall(PetscSFBcastEnd(csf, unit, cbuf_root.data(), cbuf_leaf.data(), MPI_REPLACE));
    for (PetscInt t = 0; t < nf; ++t) {
      ContactRow &row = pp.row[nown + t];
      const double rn = cbuf_leaf[cu * t], rt = cbuf_leaf[cu * t + 1];
      if (apply) {
        const double dn = rn - row.rn, dt = rt - row.rt;
        if (dn != 0 || dt != 0) pp_apply(row, body[row.i], body[row.j], dn, dt);
      }
      row.rn = rn;
      row.rt = rt;
      if (roll) {
        const double tr = cbuf_leaf[cu * t + 2];
        if (apply) {
          const double d = tr - pp.tr[nown + t];
          if (d != 0) {
            body[row.j].w += body[row.j].inv_I * d;
            body[row.i].w -= body[row.i].inv_I * d;
          }
        }
        pp.tr[nown + t] = tr;
      }
    }
    PetscFunctionReturn(0);
  }

  // Relaxation of the cross-rank rows after a sweep: cbuf_root still holds their values
  // at the start of the sweep (the last broadcast).
  void relax_boundary(ContactList &pp, BodyRow *body, double omega)
  {
    const bool roll = cu == 3;
    for (size_t m = 0; m < croot.size(); ++m) {
      ContactRow &row = pp.row[croot[m]];
      const double rn0 = cbuf_root[cu * m], rt0 = cbuf_root[cu * m + 1];
      const double rn = rn0 + omega * (row.rn - rn0), rt = rt0 + omega * (row.rt - rt0);
      pp_apply(row, body[row.i], body[row.j], rn - row.rn, rt - row.rt);
      row.rn = rn;
      row.rt = rt;
      if (roll) {
        const double t0 = cbuf_root[cu * m + 2], t = t0 + omega * (pp.tr[croot[m]] - t0), d = t - pp.tr[croot[m]];
        body[row.j].w += body[row.j].inv_I * d;
        body[row.i].w -= body[row.i].inv_I * d;
        pp.tr[croot[m]] = t;
      }
    }
  }

  // (b): owners' velocities into the ghost bodies.
  PetscErrorCode bcast_ghosts(NcpProblem &P)
  {
    PetscFunctionBeginUser;
    for (size_t m = 0; m < proot.size(); ++m) {
      const BodyRow &b = P.body[proot[m]];
      pbuf_root[3 * m] = b.vx;
      pbuf_root[3 * m + 1] = b.vy;
      pbuf_root[3 * m + 2] = b.w;
    }
    PetscCall(PetscSFBcastBegin(psf, unit3, pbuf_root.data(), pbuf_leaf.data(), MPI_REPLACE));
    PetscCall(PetscSFBcastEnd(psf, unit3, pbuf_root.data(), pbuf_leaf.data(), MPI_REPLACE));
    const size_t ng = ghost_owner.size();
    for (size_t g = 0; g < ng; ++g) {
      BodyRow &b = P.body[P.n_native + g];
      b.vx = pbuf_leaf[3 * g];
      b.vy = pbuf_leaf[3 * g + 1];
      b.w = pbuf_leaf[3 * g + 2];
    }
    PetscFunctionReturn(0);
  }

  // ----------------------------------------------------------------------------------
  // Migration: natives with dest[k] != rank go there with the warm-start memory of their
  // contacts. Ghosts must have been dropped. Returns the global number moved.
  PetscErrorCode migrate(Simulation &sim, const std::vector<int> &dest, PetscInt *moved)
  {
    PetscFunctionBeginUser;
    Particles &p = sim.scene.p;
    const PetscInt nn = p.n_native;
    PetscInt nsend = 0;
    for (PetscInt k = 0; k < nn; ++k) nsend += dest[k] != rank;
    PetscInt gsend = 0;
    PetscCallMPI(MPI_Allreduce(&nsend, &gsend, 1, MPIU_INT, MPI_SUM, comm));
    *moved = gsend;
    if (gsend == 0) PetscFunctionReturn(0);
    std::vector<std::vector<PRec>> send(size);
    std::vector<std::pair<PetscInt, int>> leaving;  // (gid, dest)
    for (PetscInt k = 0; k < nn; ++k) {
      if (dest[k] == rank) continue;
      PRec r;
      pack(p, k, r);
      r.root = -1;
      send[dest[k]].push_back(r);
      leaving.emplace_back(p.gid[k], dest[k]);
    }
    std::sort(leaving.begin(), leaving.end());
    auto dest_of = [&](std::int64_t gid) -> int {
      if (gid < 0) return -1;
      auto it = std::lower_bound(leaving.begin(), leaving.end(), std::make_pair((PetscInt)gid, -1));
      return (it != leaving.end() && it->first == (PetscInt)gid) ? it->second : -1;
    };
    ImpulseMemory &mem = sim.memory;
    std::vector<std::vector<MemRec>> msend(size);
    for (size_t e = 0; e < mem.key.size(); ++e) {
      const std::int32_t a = (std::int32_t)(std::uint32_t)(mem.key[e] >> 32);
      const std::int32_t b = (std::int32_t)(std::uint32_t)(mem.key[e] & 0xffffffffu);
      const int da = dest_of(a), db = dest_of(b);
      const MemRec m{mem.key[e], mem.rn[e], mem.rt[e], e < mem.tr.size() ? mem.tr[e] : 0.0};
      if (da >= 0) msend[da].push_back(m);
      if (db >= 0 && db != da) msend[db].push_back(m);
    }
    std::vector<PRec> recv;
    PetscCall(alltoallv(comm, send, &recv, nullptr));
    std::vector<MemRec> mrecv;
    PetscCall(alltoallv(comm, msend, &mrecv, nullptr));
    PetscInt keep = 0;
    for (PetscInt k = 0; k < nn; ++k)
      if (dest[k] == rank) {
        if (keep != k) p.copy(keep, p, k);
        ++keep;
      }
    p.resize(keep + (PetscInt)recv.size());
    for (size_t q = 0; q < recv.size(); ++q) unpack(recv[q], p, keep + (PetscInt)q);
    p.n_native = p.size();
    if (!mrecv.empty()) {
      // The memory is sorted by key: sort the arrivals only and merge them in (a key
      // already known here keeps its own value, as with a stable sort of both followed by
      // a unique). The impulses are not reordered at all: only the positions change.
      std::stable_sort(mrecv.begin(), mrecv.end(), [](const MemRec &a, const MemRec &b) { return a.key < b.key; });
      const size_t n0 = mem.key.size();
      if (mem.tr.size() < n0) mem.tr.resize(n0, 0.0);
      std::vector<std::uint64_t> key;
      std::vector<double> rn, rt, tr;
      key.reserve(n0 + mrecv.size());
      rn.reserve(n0 + mrecv.size());
      rt.reserve(n0 + mrecv.size());
      tr.reserve(n0 + mrecv.size());
      size_t a = 0, b = 0;
      while (a < n0 || b < mrecv.size()) {
        std::uint64_t k;
        double vn, vt, vr;
        if (b == mrecv.size() || (a < n0 && mem.key[a] <= mrecv[b].key)) {
          k = mem.key[a]; vn = mem.rn[a]; vt = mem.rt[a]; vr = mem.tr[a]; ++a;
        } else {
          k = mrecv[b].key; vn = mrecv[b].rn; vt = mrecv[b].rt; vr = mrecv[b].tr; ++b;
        }
        if (!key.empty() && key.back() == k) continue;  // the first of equal keys stays
        key.push_back(k); rn.push_back(vn); rt.push_back(vt); tr.push_back(vr);
      }
      mem.key.swap(key);
      mem.rn.swap(rn);
      mem.rt.swap(rt);
      mem.tr.swap(tr);
    }
    PetscFunctionReturn(0);
  }

  // The partitioner numbers its parts arbitrarily: renumber them to keep as many
  // particles as possible where they are (greedy matching on the overlap counts).
  void relabel(PartitionResult &res, const std::vector<int> &prev) const
  {
    std::vector<double> C((size_t)size * size, 0.0);
    for (size_t k = 0; k < prev.size(); ++k) {
      const int a = res.particle_part[k], b = prev[k];
      if (a >= 0 && a < size && b >= 0 && b < size) C[(size_t)a * size + b] += 1;
    }
    std::vector<int> map(size, -1), used(size, 0);
    for (int m = 0; m < size; ++m) {
      double best = -1;
      int ba = -1, bb = -1;
      for (int a = 0; a < size; ++a) {
        if (map[a] >= 0) continue;
        for (int b = 0; b < size; ++b)
          if (!used[b] && C[(size_t)a * size + b] > best) { best = C[(size_t)a * size + b]; ba = a; bb = b; }
      }
      map[ba] = bb;
      used[bb] = 1;
    }
    for (int &q : res.particle_part) if (q >= 0 && q < size) q = map[q];
    for (int &q : res.contact_part) if (q >= 0 && q < size) q = map[q];
  }

  // ----------------------------------------------------------------------------------
  // Graph partition of the current contacts (owned rows of every rank, gathered): new
  // owners for the natives (pending_dest) and the exceptions of the ownership rule.
  PetscErrorCode repartition(Simulation &sim)
  {
    PetscFunctionBeginUser;
    const Particles &p = sim.scene.p;
    const Contacts &c = sim.contacts;
    const PetscInt nn = p.n_native;
    std::vector<PartRec> mine(nn), all;
    for (PetscInt k = 0; k < nn; ++k) mine[k] = PartRec{p.gid[k], rank, p.x[k], p.y[k]};
    std::vector<int> displ;
    PetscCall(allgatherv(comm, mine, &all, &displ));
    std::vector<std::int64_t> cl;
    cl.reserve(2 * (size_t)c.n_owned());
    for (PetscInt k = 0; k < c.pp.n_owned; ++k) {
      cl.push_back(p.gid[c.pp.row[k].i]);
      cl.push_back(p.gid[c.pp.row[k].j]);
    }
    for (PetscInt k = 0; k < c.pw.n_owned; ++k) {
      cl.push_back(p.gid[c.pw.row[k].i]);
      cl.push_back(-(c.pw.row[k].j + 1));
    }
    std::vector<std::int64_t> call;
    PetscCall(allgatherv(comm, cl, &call, nullptr));
    const PetscInt N = (PetscInt)all.size(), M = (PetscInt)call.size() / 2;
    std::vector<PetscInt> gid(N), ci(M), cj(M);
    std::vector<double> x(N), y(N);
    std::vector<int> prev(N);
    for (PetscInt k = 0; k < N; ++k) {
      gid[k] = (PetscInt)all[k].gid;
      x[k] = all[k].x;
      y[k] = all[k].y;
      prev[k] = (int)all[k].owner;
    }
    for (PetscInt k = 0; k < M; ++k) {
      ci[k] = (PetscInt)call[2 * k];
      cj[k] = (PetscInt)call[2 * k + 1];
    }
    PartitionProblem pb;
    pb.nparts = size;
    pb.grid = D.grid_;
    pb.n_particles = N;
    pb.gid = gid.data();
    pb.x = x.data();
    pb.y = y.data();
    pb.previous = prev.data();
    pb.n_contacts = M;
    pb.ci = ci.data();
    pb.cj = cj.data();
    pb.comm = comm;
    PartitionResult res;
    PetscCall(D.part_->partition(pb, &res));
    relabel(res, prev);
    quality = res.quality;
    partition_quality_particles(res.particle_part, prev.data(), size, &quality);
    pending_dest.assign(res.particle_part.begin() + displ[rank], res.particle_part.begin() + displ[rank + 1]);
    std::vector<std::pair<PetscInt, int>> partof(N);
    for (PetscInt k = 0; k < N; ++k) partof[k] = {gid[k], res.particle_part[k]};
    std::sort(partof.begin(), partof.end());
    auto part = [&](PetscInt id) {
      auto it = std::lower_bound(partof.begin(), partof.end(), std::make_pair(id, -1));
      return (it != partof.end() && it->first == id) ? it->second : -1;
    };
    exceptions.clear();
    for (PetscInt k = 0; k < M; ++k) {
      if (cj[k] < 0) continue;
      const int pa = part(ci[k]), pbp = part(cj[k]);
      if (pa == pbp || res.contact_part[k] != pbp) continue;
      if (pa == rank || pbp == rank) exceptions.push_back(contact_key(ci[k], cj[k]));
    }
    std::sort(exceptions.begin(), exceptions.end());
    last_partition_step = sim.scene.step;
    p0 = -1;
    D.stats_.n_repartition += 1;
    PetscFunctionReturn(0);
  }
};

// ------------------------------------------------------------------------------------

Distributed::Distributed() : impl_(new Impl(*this)) {}
Distributed::~Distributed() = default;

namespace {
// The saved state as bytes (save_state, setup): plain values in a fixed order.
struct StateOut {
  std::vector<unsigned char> b;
  template <class T> void put(const T &v)
  {
    static_assert(std::is_trivially_copyable<T>::value, "plain values only");
    const unsigned char *q = (const unsigned char *)&v;
    b.insert(b.end(), q, q + sizeof(T));
  }
  template <class T> void put_vec(const std::vector<T> &v)
  {
    put((std::int64_t)v.size());
    for (const T &x : v) put(x);
  }
};
struct StateIn {
  const std::vector<unsigned char> &b;
  size_t at = 0;
  bool ok = true;
  template <class T> T get()
  {
    T v{};
    if (at + sizeof(T) > b.size()) { ok = false; return v; }
    std::memcpy(&v, b.data() + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
  template <class T> std::vector<T> get_vec()
  {
    const std::int64_t n = get<std::int64_t>();
    std::vector<T> v;
    if (n < 0 || (size_t)n * sizeof(T) > b.size() - std::min(at, b.size())) { ok = false; return v; }
    for (std::int64_t k = 0; k < n; ++k) v.push_back(get<T>());
    return v;
  }
};
constexpr std::int64_t kStateVersion = 1;
} // namespace

PetscErrorCode Distributed::save_state(std::vector<unsigned char> *state) const
{
  PetscFunctionBeginUser;
  const Impl &I = *impl_;
  StateOut o;
  o.put(kStateVersion);
  o.put_vec(std::vector<char>(opt_.type.begin(), opt_.type.end()));
  o.put((std::int64_t)I.size);
  o.put((std::int64_t)(I.have_grid ? 1 : 0));
  o.put(grid_.x0); o.put(grid_.y0); o.put(grid_.ax); o.put(grid_.ay);
  o.put((std::int64_t)grid_.ncx); o.put((std::int64_t)grid_.ncy);
  o.put_vec(I.orb ? I.orb->tree().shares() : std::vector<double>());
  o.put((std::int64_t)(I.strips ? I.strips->strips().axis() : 0));
  std::vector<std::int64_t> lines;
  if (I.strips) for (PetscInt l : I.strips->strips().lines()) lines.push_back(l);
  o.put_vec(lines);
  o.put(I.p0);
  o.put((std::int64_t)I.last_partition_step);
  o.put_vec(I.exceptions);
  o.put_vec(I.pending_dest);
  o.put((std::int64_t)stats_.n_rebalance);
  o.put((std::int64_t)stats_.n_repartition);
  state->swap(o.b);
  PetscFunctionReturn(0);
}

PetscErrorCode Distributed::setup(Simulation &sim, const DecomposeOptions &o, const std::vector<unsigned char> *state)
{
  PetscFunctionBeginUser;
  Impl &I = *impl_;
  opt_ = o;
  I.comm = sim.comm;
  PetscCallMPI(MPI_Comm_rank(I.comm, &I.rank));
  PetscCallMPI(MPI_Comm_size(I.comm, &I.size));
  PetscCall(RegisterEvents(&I.ev));
  PetscCall(decompose_events(&I.dev));
  PetscCall(partitioner_create(o.type, &part_));
  I.geometric = part_->geometric();
  I.orb = dynamic_cast<OrbPartitioner *>(part_.get());
  I.strips = dynamic_cast<StripsPartitioner *>(part_.get());
  PetscCheck(!I.geometric || I.orb || I.strips, I.comm, PETSC_ERR_SUP, "Geometric partitioner %s has no domain rectangles", o.type.c_str());
  if (I.orb) I.orb->relax = o.lb_relax;
  if (I.strips) I.strips->by_count = o.strips_by_count;
  if (I.unit2 == MPI_DATATYPE_NULL) {
    PetscCallMPI(MPI_Type_contiguous(2, MPI_DOUBLE, &I.unit2));
    PetscCallMPI(MPI_Type_commit(&I.unit2));
    PetscCallMPI(MPI_Type_contiguous(3, MPI_DOUBLE, &I.unit3));
    PetscCallMPI(MPI_Type_commit(&I.unit3));
  }
  stats_ = DecomposeStats();
  Scene &s = sim.scene;
  Particles &p = s.p;
  // Whole scene on every rank, or each rank's share?
  PetscInt nn = p.n_native, lo_hi[2] = {nn, -nn}, g[2], sum = 0;
  PetscCallMPI(MPI_Allreduce(lo_hi, g, 2, MPIU_INT, MPI_MIN, I.comm));
  PetscCallMPI(MPI_Allreduce(&nn, &sum, 1, MPIU_INT, MPI_SUM, I.comm));
  const bool replicated = g[0] == s.n_global && -g[1] == s.n_global;
  PetscCheck(replicated || sum == s.n_global, I.comm, PETSC_ERR_ARG_WRONG,
             "Distributed setup: the ranks hold %" PetscInt_FMT " natives in all, the scene has %" PetscInt_FMT, sum, s.n_global);
  p.resize(p.n_native);
  sim.contacts.clear();
  double rl = p.max_radius(), vl = max_speed(s), rv[2] = {rl, vl}, rg[2];
  PetscCallMPI(MPI_Allreduce(rv, rg, 2, MPI_DOUBLE, MPI_MAX, I.comm));
  I.rmax = rg[0];
  const double range = 2 * rg[1] * s.dt + sim.detect_opts.margin;
  I.width = std::max(o.width_factor * I.rmax, 2 * I.rmax + range);
  if (state) {
    // A saved state: this rank's natives stay as they are (in their order); the grid, the
    // partitioner and the graph bookkeeping are those of the saved run.
    StateIn in{*state};
    const std::int64_t version = in.get<std::int64_t>();
    const std::vector<char> type = in.get_vec<char>();
    const std::int64_t np = in.get<std::int64_t>(), have = in.get<std::int64_t>();
    CellGrid G;
    G.x0 = in.get<double>(); G.y0 = in.get<double>(); G.ax = in.get<double>(); G.ay = in.get<double>();
    G.ncx = (PetscInt)in.get<std::int64_t>(); G.ncy = (PetscInt)in.get<std::int64_t>();
    const std::vector<double> shares = in.get_vec<double>();
    const std::int64_t axis = in.get<std::int64_t>();
    const std::vector<std::int64_t> lines = in.get_vec<std::int64_t>();
    const double p0 = in.get<double>();
    const std::int64_t last = in.get<std::int64_t>();
    std::vector<std::uint64_t> exc = in.get_vec<std::uint64_t>();
    std::vector<int> pend = in.get_vec<int>();
    const std::int64_t nreb = in.get<std::int64_t>(), nrep = in.get<std::int64_t>();
    const bool good = in.ok && in.at == state->size() && version == kStateVersion && np == I.size &&
                      std::string(type.begin(), type.end()) == o.type && G.ncx >= 1 && G.ncy >= 1 &&
                      (!I.orb || shares.size() == OrbTree(G, I.size).nodes().size()) &&
                      (!I.strips || (PetscInt)lines.size() == I.size + 1) &&
                      (pend.empty() || (PetscInt)pend.size() == p.n_native);
    int lgood = good ? 1 : 0, ggood = 0;
    PetscCallMPI(MPI_Allreduce(&lgood, &ggood, 1, MPI_INT, MPI_MIN, I.comm));
    PetscCheck(ggood, I.comm, PETSC_ERR_ARG_WRONG,
               "Distributed setup: the saved decomposition state does not match -cd_partition_type %s on %d ranks (or is damaged)",
               o.type.c_str(), I.size);
    PetscCheck(!replicated || I.size == 1, I.comm, PETSC_ERR_ARG_WRONG, "Distributed setup: a saved state needs each rank's share");
    grid_ = G;
    I.have_grid = have != 0;
    if (I.orb) I.orb->restore(grid_, I.size, shares);
    if (I.strips) {
      std::vector<PetscInt> l(lines.begin(), lines.end());
      I.strips->restore(Strips::from_lines(grid_, (int)axis, l));
    }
    I.p0 = p0;
    I.last_partition_step = (PetscInt)last;
    I.exceptions.swap(exc);
    I.pending_dest.swap(pend);
    stats_.n_rebalance = (PetscInt)nreb;
    stats_.n_repartition = (PetscInt)nrep;
    sim.decomposer = this;
    sim.problem.exchanger = this;
    PetscFunctionReturn(0);
  }
  bool changed = false;
  PetscCall(I.update_grid(s, true, &changed));
  // Initial owners: the geometric partition (graph types start from the equal-area ORB).
  std::vector<int> dest(p.n_native);
  if (I.geometric) {
    PetscCall(I.geometric_partition(s));
    for (PetscInt k = 0; k < p.n_native; ++k) dest[k] = part_->owner(p.x[k], p.y[k]);
  } else {
    const OrbTree t(grid_, I.size);
    for (PetscInt k = 0; k < p.n_native; ++k) dest[k] = t.owner(p.x[k], p.y[k]);
  }
  if (replicated) {
    PetscInt keep = 0;
    for (PetscInt k = 0; k < p.n_native; ++k)
      if (dest[k] == I.rank) {
        if (keep != k) p.copy(keep, p, k);
        ++keep;
      }
    p.resize(keep);
    p.n_native = keep;
  } else {
    PetscInt moved;
    PetscCall(I.migrate(sim, dest, &moved));
  }
  if (!I.geometric) {
    // One detection with the ORB owners, then the graph partition of its contacts.
    std::vector<std::pair<PetscInt, int>> gd;
    PetscCall(I.dests_directory(s, gd));
    PetscCall(I.make_ghosts(s, gd));
    PetscCall(I.detect_owned(sim, range, nullptr));
    PetscCall(I.repartition(sim));
    stats_.n_repartition = 0;
    p.resize(p.n_native);
    I.ghost_owner.clear();
    sim.contacts.clear();
    PetscInt moved;
    PetscCall(I.migrate(sim, I.pending_dest, &moved));
    I.pending_dest.clear();
  }
  sim.decomposer = this;
  sim.problem.exchanger = this;
  PetscFunctionReturn(0);
}

PetscErrorCode Distributed::detect(Simulation &sim, double range, double cell, DetectStats *ds)
{
  PetscFunctionBeginUser;
  Impl &I = *impl_;
  PetscCheck(I.comm != MPI_COMM_NULL, sim.comm, PETSC_ERR_ARG_WRONGSTATE, "Distributed::detect before setup");
  const double t0 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(I.ev->decompose, 0, 0, 0, 0));
  Scene &s = sim.scene;
  Particles &p = s.p;
  DecomposeStats &st = stats_;
  st.step = s.step;
  st.rebalanced = st.repartitioned = PETSC_FALSE;
  // Walls are replicated: keep them bit-identical on all ranks.
  if (I.size > 1 && !s.walls.empty()) {
    std::vector<double> wv(2 * s.walls.size());
    for (size_t k = 0; k < s.walls.size(); ++k) { wv[2 * k] = s.walls[k].pos; wv[2 * k + 1] = s.walls[k].v_normal; }
    PetscCallMPI(MPI_Bcast(wv.data(), (int)wv.size(), MPI_DOUBLE, 0, I.comm));
    for (size_t k = 0; k < s.walls.size(); ++k) { s.walls[k].pos = wv[2 * k]; s.walls[k].v_normal = wv[2 * k + 1]; }
  }
  // Drop the ghosts of the last step.
  p.resize(p.n_native);
  I.ghost_owner.clear();
  I.width = std::max(opt_.width_factor * I.rmax, 2 * I.rmax + range);
  bool regrid = false;
  PetscCall(I.update_grid(s, false, &regrid));
  if (regrid && I.geometric) PetscCall(I.geometric_partition(s));
  // Migration: new geometric owners, or the pending graph partition.
  PetscCall(PetscLogEventBegin(I.dev->migrate, 0, 0, 0, 0));
  std::vector<int> dest(p.n_native, I.rank);
  if (I.geometric)
    for (PetscInt k = 0; k < p.n_native; ++k) dest[k] = part_->owner(p.x[k], p.y[k]);
  else if ((PetscInt)I.pending_dest.size() == p.n_native) dest = I.pending_dest;
  I.pending_dest.clear();
  PetscCall(I.migrate(sim, dest, &st.migrated));
  if (sim.sort_interval > 0 && s.step % sim.sort_interval == 0) sort_particles_by_cell(s, cell);
  PetscCall(PetscLogEventEnd(I.dev->migrate, 0, 0, 0, 0));
  // Ghosts.
  PetscCall(PetscLogEventBegin(I.dev->ghosts, 0, 0, 0, 0));
  std::vector<std::pair<PetscInt, int>> gd;
  if (I.geometric) I.dests_geometric(s, gd);
  else PetscCall(I.dests_directory(s, gd));
  PetscCall(I.make_ghosts(s, gd));
  PetscCall(PetscLogEventEnd(I.dev->ghosts, 0, 0, 0, 0));
  // Detection among natives and ghosts, ownership, order.
  const double tc0 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(I.dev->detect, 0, 0, 0, 0));
  PetscCall(I.detect_owned(sim, range, ds));
  PetscCall(PetscLogEventEnd(I.dev->detect, 0, 0, 0, 0));
  PetscCall(PetscLogEventBegin(I.dev->classify, 0, 0, 0, 0));
  PetscInt nb = 0;
  PetscCall(I.count_boundary(sim, &nb));
  PetscCall(PetscLogEventEnd(I.dev->classify, 0, 0, 0, 0));
  I.t_compute = MPI_Wtime() - tc0;
  I.cu = s.has_rolling() ? 3 : 2;
  PetscCall(PetscLogEventBegin(I.dev->csf, 0, 0, 0, 0));
  PetscCall(I.build_contact_sf(sim));
  PetscCall(PetscLogEventEnd(I.dev->csf, 0, 0, 0, 0));
  // Warm start: own memory for the owned rows, the owners' values for the foreign rows.
  PetscCall(PetscLogEventBegin(I.dev->warm, 0, 0, 0, 0));
  ContactList &pp = sim.contacts.pp;
  if (sim.detect_opts.warm_start) sim.memory.recall(sim.contacts);
  else
    for (ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
      for (ContactRow &r : L->row) r.rn = r.rt = 0;
  if (s.has_rolling()) pp.tr.resize(pp.size(), 0.0);
  PetscCall(I.bcast_contacts(pp, nullptr, false));
  PetscCall(PetscLogEventEnd(I.dev->warm, 0, 0, 0, 0));
  // Statistics.
  {
    const PetscInt own = sim.contacts.n_owned(), nf = pp.size() - pp.n_owned;
    const PetscInt ng = (PetscInt)I.ghost_owner.size();
    PetscInt l[5] = {own, nf, nb, ng, p.n_native}, gs[5];
    PetscCallMPI(MPI_Allreduce(l, gs, 5, MPIU_INT, MPI_SUM, I.comm));
    PetscInt mx[3] = {own, p.n_native, -p.n_native}, gm[3];
    PetscCallMPI(MPI_Allreduce(mx, gm, 3, MPIU_INT, MPI_MAX, I.comm));
    st.owned = gs[0];
    st.foreign = gs[1];
    st.boundary = gs[2];
    st.ghosts = gs[3];
    st.natives_max = gm[1];
    st.natives_min = -gm[2];
    st.boundary_fraction = st.owned > 0 ? (double)st.boundary / (double)st.owned : 0.0;
    st.contact_imbalance = st.owned > 0 ? (double)gm[0] / ((double)st.owned / I.size) : 1.0;
    st.bytes_per_sweep = (double)st.foreign * 8.0 * I.cu + (double)st.ghosts * 24.0;
    st.range = range;
    st.width = I.width;
    if (!I.geometric && I.p0 < 0) I.p0 = st.boundary_fraction;
  }
  PetscCall(PetscLogEventEnd(I.ev->decompose, 0, 0, 0, 0));
  st.time = MPI_Wtime() - t0;
  PetscFunctionReturn(0);
}

PetscErrorCode Distributed::assembled(Simulation &sim)
{
  PetscFunctionBeginUser;
  PetscCall(impl_->bcast_ghosts(sim.problem));
  PetscFunctionReturn(0);
}

void Distributed::neighbor_ranks(std::vector<int> *ranks) const
{
  ranks->assign(impl_->ghost_owner.begin(), impl_->ghost_owner.end());
  ranks->insert(ranks->end(), impl_->foreign_owner.begin(), impl_->foreign_owner.end());
  std::sort(ranks->begin(), ranks->end());
  ranks->erase(std::unique(ranks->begin(), ranks->end()), ranks->end());
}

PetscErrorCode Distributed::exchange(NcpProblem &P, double boundary_omega)
{
  PetscFunctionBeginUser;
  // The relaxation factor is the sweep solver's (Exchanger::exchange); 1: refresh only.
  if (boundary_omega != 1.0) impl_->relax_boundary(P.c->pp, P.body.data(), boundary_omega);
  PetscCall(impl_->bcast_contacts(P.c->pp, P.body.data(), true));
  PetscCall(impl_->bcast_ghosts(P));
  PetscFunctionReturn(0);
}

PetscErrorCode Distributed::stepped(Simulation &sim)
{
  PetscFunctionBeginUser;
  Impl &I = *impl_;
  DecomposeStats &st = stats_;
  // Measured compute time of this rank's step (detection + sweeps, no waiting).
  const double T = I.t_compute + sim.last.solve.time_sweeps;
  std::vector<double> Ts(I.size);
  PetscCallMPI(MPI_Allgather(&T, 1, MPI_DOUBLE, Ts.data(), 1, MPI_DOUBLE, I.comm));
  double sum = 0, mx = 0;
  for (double t : Ts) { sum += t; mx = std::max(mx, t); }
  st.time_imbalance = sum > 0 ? mx / (sum / I.size) : 1.0;
  st.sigma_T = load_imbalance(Ts);
  const PetscInt step = sim.scene.step;
  if (I.orb && I.size > 1 && opt_.lb_threshold >= 0 && opt_.lb_interval > 0 && step % opt_.lb_interval == 0) {
    bool moved = false;
    std::vector<double> W = Ts;
    if (opt_.lb_by_contacts) {
      const double c = (double)sim.contacts.n_owned();
      PetscCallMPI(MPI_Allgather(&c, 1, MPI_DOUBLE, W.data(), 1, MPI_DOUBLE, I.comm));
    }
    PetscCall(part_->rebalance(W, {}, opt_.lb_threshold, &moved));
    if (moved) {
      st.rebalanced = PETSC_TRUE;
      st.n_rebalance += 1;
    }
  }
  if (!I.geometric && I.size > 1 && opt_.repartition_interval > 0 && step - I.last_partition_step >= opt_.repartition_interval) {
    const bool imb = st.contact_imbalance > opt_.repartition_imbalance;
    const bool drift = I.p0 >= 0 && st.boundary_fraction > (1 + opt_.repartition_drift) * std::max(I.p0, 1e-3);
    if (imb || drift) {
      PetscCall(I.repartition(sim));
      st.repartitioned = PETSC_TRUE;
    }
  }
  PetscFunctionReturn(0);
}

std::string Distributed::describe() const
{
  std::ostringstream os;
  os << "decomposition " << opt_.type << " on " << impl_->size << " ranks, boundary width " << impl_->width
     << ", grid " << grid_.ncx << " x " << grid_.ncy << "\n";
  if (part_) {
    if (impl_->geometric) os << part_->describe();
    else os << "  last graph partition: " << impl_->quality.str() << "\n";
  }
  return os.str();
}

bool Distributed::reproducible() const
{
  const Impl &I = *impl_;
  const bool timed = I.orb && I.size > 1 && opt_.lb_threshold >= 0 && opt_.lb_interval > 0 && !opt_.lb_by_contacts;
  return !timed;
}

PetscErrorCode Distributed::gather_ids(const Simulation &sim, std::vector<PetscInt> *ids) const
{
  PetscFunctionBeginUser;
  std::vector<PetscInt> mine(sim.scene.p.gid.begin(), sim.scene.p.gid.begin() + sim.scene.p.n_native);
  PetscCall(allgatherv(impl_->comm, mine, ids, nullptr));
  std::sort(ids->begin(), ids->end());
  PetscFunctionReturn(0);
}

PetscErrorCode DistributedSetup(Simulation &sim, const DecomposeOptions &opt, std::unique_ptr<Distributed> *d,
                                const std::vector<unsigned char> *state)
{
  PetscFunctionBeginUser;
  d->reset(new Distributed);
  PetscCall((*d)->setup(sim, opt, state));
  PetscFunctionReturn(0);
}

PetscErrorCode DecomposeOptionsFromCommandLine(DecomposeOptions *o)
{
  PetscFunctionBeginUser;
  PetscFunctionList list = nullptr;
  PetscCall(partitioner_function_list(&list));
  char type[64];
  PetscBool set;
  PetscCall(PetscStrncpy(type, o->type.c_str(), sizeof(type)));
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Domain decomposition options", "Distributed");
  PetscCall(PetscOptionsFList("-cd_partition_type", "Partitioner", "DistributedSetup", list, type, type, sizeof(type), &set));
  PetscCall(NscdOptionsReal("-cd_boundary_width", "Boundary width over r_max (thesis Eq. 9.4: 2.2)", "DistributedSetup", o->width_factor, &o->width_factor, &set));
  PetscCall(NscdOptionsReal("-cd_lb_threshold", "ORB load balancing threshold sigma_T* (Eq. 9.5; < 0: off). On measured times (the default) runs on several ranks are not bitwise reproducible; -cd_lb_by_contacts or < 0 makes them so", "DistributedSetup", o->lb_threshold, &o->lb_threshold, &set));
  PetscCall(NscdOptionsReal("-cd_lb_relax", "Fraction of the way to the balanced cut moved per balance (1: thesis)", "DistributedSetup", o->lb_relax, &o->lb_relax, &set));
  PetscCall(PetscOptionsBool("-cd_lb_by_contacts", "Balance the owned contact count instead of the measured time", "DistributedSetup", o->lb_by_contacts, &o->lb_by_contacts, &set));
  PetscCall(NscdOptionsInt("-cd_lb_interval", "Steps between load-balance tests", "DistributedSetup", o->lb_interval, &o->lb_interval, &set));
  PetscCall(NscdOptionsReal("-cd_repartition_imbalance", "Graph types: repartition when max/mean owned contacts exceeds this", "DistributedSetup", o->repartition_imbalance, &o->repartition_imbalance, &set));
  PetscCall(NscdOptionsReal("-cd_repartition_drift", "Graph types: repartition when p grew by this fraction since the last partition", "DistributedSetup", o->repartition_drift, &o->repartition_drift, &set));
  PetscCall(NscdOptionsInt("-cd_repartition_interval", "Graph types: steps between repartition tests (0: never)", "DistributedSetup", o->repartition_interval, &o->repartition_interval, &set));
  PetscCall(PetscOptionsBool("-cd_strips_by_count", "Strips with equal particle counts instead of equal areas", "DistributedSetup", o->strips_by_count, &o->strips_by_count, &set));
  PetscCall(PetscOptionsBool("-cd_contact_position_strict", "orb/strips: contacts strictly by position, even to a rank owning neither body (thesis 9.4.1)", "DistributedSetup", o->strict_position, &o->strict_position, &set));
  PetscOptionsEnd();
  PetscCall(PetscFunctionListDestroy(&list));
  o->type = type;
  PetscCheck(o->width_factor >= 2.0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_boundary_width %g must be >= 2", o->width_factor);
  PetscCheck(o->lb_relax > 0 && o->lb_relax <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_lb_relax %g must lie in (0, 1]", o->lb_relax);
  PetscCheck(o->lb_interval >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_lb_interval must be >= 1");
  PetscCheck(o->repartition_imbalance >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_repartition_imbalance %g must be >= 1", o->repartition_imbalance);
  PetscCheck(o->repartition_drift >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_repartition_drift %g must be >= 0", o->repartition_drift);
  PetscCheck(o->repartition_interval >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_repartition_interval must be >= 0");
  PetscFunctionReturn(0);
}

PetscErrorCode DecomposeOptionsView(const DecomposeOptions &o)
{
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                        "  partition %s boundary_width %g r_max lb_threshold %g lb_relax %g lb_interval %" PetscInt_FMT
                        " repartition_imbalance %g repartition_drift %g repartition_interval %" PetscInt_FMT "\n",
                        o.type.c_str(), o.width_factor, o.lb_threshold, o.lb_relax, o.lb_interval, o.repartition_imbalance,
                        o.repartition_drift, o.repartition_interval));
  PetscFunctionReturn(0);
}

} // namespace nscd
