// The snapshot writer (io.hpp, SnapshotWriter): one HDF5 group per snapshot of the owned
// particles, contacts and walls, gathered to rank 0 and sorted by id / key; appended so that
// a full disk never damages the snapshots already written; and the XDMF index ParaView reads.
#include "nscd/base/version.hpp"
#include "snapshot_hdf5.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

namespace nscd {

using namespace snapshot_impl;

namespace {

// printf onto the end of a string.
__attribute__((format(printf, 2, 3))) void appendf(std::string &out, const char *fmt, ...)
{
  char buf[1024];
  va_list ap;
  va_start(ap, fmt);
  const int n = std::vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  if (n < 0) return;
  if ((size_t)n < sizeof buf) {
    out += buf;
    return;
  }
  std::vector<char> big((size_t)n + 1);
  va_start(ap, fmt);
  std::vsnprintf(big.data(), big.size(), fmt, ap);
  va_end(ap);
  out += big.data();
}

std::string basename_of(const std::string &path)
{
  const size_t s = path.find_last_of('/');
  return s == std::string::npos ? path : path.substr(s + 1);
}

// Per-contact record (the key travels separately as uint64).
enum CF { C_WALL, C_AX, C_AY, C_BX, C_BY, C_NX, C_NY, C_RN, C_RT, C_GAP, C_TR, C_N };

void pack_contacts(const Scene &s, const ContactList &l, bool wall, std::vector<double> &rec,
                   std::vector<std::uint64_t> &keys)
{
  const Particles &p = s.p;
  for (PetscInt a = 0; a < l.n_owned; ++a) {
    const ContactRow &row = l.row[a];
    const PetscInt i = row.i;
    double bx, by;
    std::uint64_t key;
    if (wall) {
      const Wall &wl = s.walls[row.j];
      if (wl.axis == 1) { bx = p.x[i]; by = wl.pos; }
      else { bx = wl.pos; by = p.y[i]; }
      key = (PetscInt)l.key.size() > a ? l.key[a] : wall_contact_key(p.gid[i], row.j);
    } else {
      const PetscInt j = row.j;
      bx = p.x[i] + s.box.dx(p.x[j], p.x[i]);
      by = p.y[j];
      key = (PetscInt)l.key.size() > a ? l.key[a] : contact_key(p.gid[i], p.gid[j]);
    }
    const double gap = (PetscInt)l.gap.size() > a ? l.gap[a] : row.bias * s.dt;
    const double tr = (PetscInt)l.tr.size() > a ? l.tr[a] : 0.0;
    const double r[C_N] = {wall ? (double)row.j : -1.0, p.x[i], p.y[i], bx, by, row.nx, row.ny,
                           row.rn, row.rt, gap, tr};
    rec.insert(rec.end(), r, r + C_N);
    keys.push_back(key);
  }
}

// Rank 0: writes one snapshot group from the gathered records.
void write_group(hid_t file, const std::string &gname, const Scene &s, const std::vector<double> &prec,
                 const std::vector<double> &crec, const std::vector<std::uint64_t> &ckey, const RestartGathered *rg)
{
  const size_t n = prec.size() / P_N, m = ckey.size(), nw = s.walls.size();
  Hid g = make_group(file, gname);
  write_attr(g, "time", s.time);
  write_attr_i(g, "step", s.step);
  write_attr(g, "dt", s.dt);
  write_attr_i(g, "n_particles", (std::int64_t)n);
  write_attr_i(g, "n_contacts", (std::int64_t)m);
  write_attr_i(g, "n_walls", (std::int64_t)nw);
  const double box[4] = {s.box.xlo, s.box.xhi, s.box.ylo, s.box.yhi};
  write_attr(g, "box", H5T_NATIVE_DOUBLE, box, 4);
  write_attr_i(g, "periodic_x", s.box.periodic_x ? 1 : 0);
  const double grav[2] = {s.gx, s.gy};
  write_attr(g, "gravity", H5T_NATIVE_DOUBLE, grav, 2);
  write_attr(g, "scene", s.name);

  // particles, by global id; every dataset written in blocks of rows (write_ds_blocks)
  {
    const std::vector<size_t> o =
        sorted_order(n, [&](size_t a, size_t b) { return prec[a * P_N + P_ID] < prec[b * P_N + P_ID]; });
    Hid pg = make_group(g, "particles");
    write_ds_blocks<std::int64_t>(pg, "id", H5T_NATIVE_INT64, n, 0, [&](size_t k0, size_t k1, std::int64_t *v) {
      for (size_t k = k0; k < k1; ++k) v[k - k0] = (std::int64_t)prec[o[k] * P_N + P_ID];
    });
    // One dataset per entry of the particle table (scene.hpp); vectors have a zero z.
    for (const auto &ds : particle_datasets()) {
      const int cols = ds.second;
      write_ds_blocks<double>(pg, ds.first.c_str(), H5T_NATIVE_DOUBLE, n, cols == 1 ? 0 : cols,
                              [&](size_t k0, size_t k1, double *a) {
                                for (int f = 0; f < kParticleFieldCount; ++f) {
                                  const ParticleField &pf = kParticleFields[f];
                                  if (!(pf.sync & kSyncSnapshot) || ds.first != pf.dataset) continue;
                                  const int c = pf.component >= 0 ? pf.component : 0;
                                  for (size_t k = k0; k < k1; ++k) a[cols * (k - k0) + c] = prec[o[k] * P_N + 1 + f];
                                }
                              });
    }
    // the Polyvertex connectivity (XDMF needs it for cells)
    write_ds_blocks<std::int32_t>(pg, "vertex", H5T_NATIVE_INT32, n, 0, [](size_t k0, size_t k1, std::int32_t *v) {
      for (size_t k = k0; k < k1; ++k) v[k - k0] = (std::int32_t)k;
    });
  }

  // contacts, by key: every dataset written in blocks of rows (a snapshot of 10^6 disks
  // has ~10^6 contacts: all the datasets at once were ~360 MB on rank 0)
  std::vector<double> wall_force(2 * nw, 0.0);
  {
    const std::vector<size_t> o = sorted_order(m, [&](size_t a, size_t b) { return ckey[a] < ckey[b]; });
    const double inv_dt = s.dt > 0 ? 1.0 / s.dt : 0.0;
    Hid cg = make_group(g, "contacts");
    write_ds_blocks<std::uint64_t>(cg, "key", H5T_NATIVE_UINT64, m, 0, [&](size_t k0, size_t k1, std::uint64_t *v) {
      for (size_t k = k0; k < k1; ++k) v[k - k0] = ckey[o[k]];
    });
    write_ds_blocks<std::int32_t>(cg, "wall", H5T_NATIVE_INT32, m, 0, [&](size_t k0, size_t k1, std::int32_t *v) {
      for (size_t k = k0; k < k1; ++k) v[k - k0] = (std::int32_t)crec[o[k] * C_N + C_WALL];
    });
    write_ds_blocks<std::int32_t>(cg, "connectivity", H5T_NATIVE_INT32, m, 2, [](size_t k0, size_t k1, std::int32_t *v) {
      for (size_t k = 2 * k0; k < 2 * k1; ++k) v[k - 2 * k0] = (std::int32_t)k;
    });
    // A dataset of `per` values from each sorted record: rows of `cols` columns (0: one
    // value per contact; "points" has two rows of 3 per contact, the segment's ends).
    auto put = [&](const char *name, int per, hsize_t cols, auto &&fill) {
      const hsize_t rows = cols ? (hsize_t)m * per / cols : (hsize_t)m, rows_per = cols ? per / cols : 1;
      write_ds_blocks<double>(cg, name, H5T_NATIVE_DOUBLE, rows, cols, [&](size_t r0, size_t r1, double *v) {
        for (size_t k = r0 / rows_per; k < r1 / rows_per; ++k) fill(&crec[o[k] * C_N], v + (size_t)per * (k - r0 / rows_per));
      });
    };
    // two 3-vectors per contact (the segment's ends): 2 m x 3
    put("points", 6, 3, [](const double *q, double *v) { v[0] = q[C_AX]; v[1] = q[C_AY]; v[3] = q[C_BX]; v[4] = q[C_BY]; });
    put("normal", 3, 3, [](const double *q, double *v) { v[0] = q[C_NX]; v[1] = q[C_NY]; });
    put("rn", 1, 0, [](const double *q, double *v) { v[0] = q[C_RN]; });
    put("rt", 1, 0, [](const double *q, double *v) { v[0] = q[C_RT]; });
    put("fn", 1, 0, [&](const double *q, double *v) { v[0] = q[C_RN] * inv_dt; });
    put("force", 3, 3, [&](const double *q, double *v) {
      const double nx = q[C_NX], ny = q[C_NY], rn = q[C_RN], rt = q[C_RT];
      v[0] = (rn * nx - rt * ny) * inv_dt;
      v[1] = (rn * ny + rt * nx) * inv_dt;
      const int w = (int)q[C_WALL];
      if (w >= 0 && (size_t)w < nw) {
        wall_force[2 * w] += v[0];
        wall_force[2 * w + 1] += v[1];
      }
    });
    put("gap", 1, 0, [](const double *q, double *v) { v[0] = q[C_GAP]; });
    put("tr", 1, 0, [](const double *q, double *v) { v[0] = q[C_TR]; });
  }

  // walls
  {
    std::vector<double> pos(nw), vn(nw), vt(nw), mass(nw), force(nw), mu(nw), lo(nw), hi(nw);
    std::vector<std::int32_t> axis(nw), side(nw);
    size_t len = 1;
    for (const Wall &wl : s.walls) len = std::max(len, wl.name.size() + 1);
    std::vector<char> names(nw * len, '\0');
    for (size_t k = 0; k < nw; ++k) {
      const Wall &wl = s.walls[k];
      pos[k] = wl.pos; vn[k] = wl.v_normal; vt[k] = wl.v_tangent; mass[k] = wl.mass;
      force[k] = wl.force; mu[k] = wl.mu; lo[k] = wl.lo; hi[k] = wl.hi;
      axis[k] = wl.axis; side[k] = wl.side;
      std::memcpy(&names[k * len], wl.name.data(), wl.name.size());
    }
    Hid wg = make_group(g, "walls");
    write_ds(wg, "pos", pos);
    write_ds(wg, "axis", H5T_NATIVE_INT32, axis.data(), nw);
    write_ds(wg, "side", H5T_NATIVE_INT32, side.data(), nw);
    write_ds(wg, "v_normal", vn);
    write_ds(wg, "v_tangent", vt);
    write_ds(wg, "mass", mass);
    write_ds(wg, "force", force);
    write_ds(wg, "mu", mu);
    write_ds(wg, "lo", lo);
    write_ds(wg, "hi", hi);
    write_ds(wg, "contact_force", wall_force, 2);
    Hid st(H5Tcopy(H5T_C_S1), "copy string type");
    check(H5Tset_size(st, len), "set string size");
    write_ds(wg, "name", st, names.data(), nw);
  }

  // What an exact restart on the same rank count needs (read_snapshot, RestartState).
  if (rg) write_restart_group(g, *rg);
}

} // namespace

// ---- SnapshotWriter -----------------------------------------------------------------

SnapshotWriter::~SnapshotWriter() = default;

// The HDF5 file is open only inside open() and write(): between snapshots it is closed,
// so nothing is lost in a crash and other processes (plot_snapshot.py, ParaView) can read
// it while the simulation runs (HDF5 locks a file that is open for writing).
PetscErrorCode SnapshotWriter::open(const std::string &path_base, MPI_Comm comm, bool append)
{
  PetscFunctionBeginUser;
  PetscCheck(!open_, comm, PETSC_ERR_ORDER, "SnapshotWriter is already open (%s)", h5_path_.c_str());
  comm_ = comm;
  PetscCallMPI(MPI_Comm_rank(comm, &rank_));
  h5_path_ = path_base + ".h5";
  xdmf_path_ = path_base + ".xdmf";
  steps_.clear();
  std::string err;
  if (rank_ == 0) {
    try {
      hid_t f = -1;
      if (append) {
        H5E_BEGIN_TRY { f = H5Fopen(h5_path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT); }
        H5E_END_TRY;
      }
      if (f >= 0) {
        Hid file(f);
        for (const std::string &name : snapshot_names(file)) {
          Hid g(H5Gopen2(file, ("snapshots/" + name).c_str(), H5P_DEFAULT), "open snapshot " + name);
          Entry e;
          e.group = "/snapshots/" + name;
          e.time = read_attr1(g, "time", 0);
          e.step = (PetscInt)read_attr1(g, "step", 0);
          e.n_particles = (PetscInt)read_attr1(g, "n_particles", 0);
          e.n_contacts = (PetscInt)read_attr1(g, "n_contacts", 0);
          steps_.push_back(e);
        }
      } else {
        Hid file(H5Fcreate(h5_path_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                 "create " + h5_path_);
        write_attr(file, "format", std::string(kFormat));
        write_attr(file, "git_rev", std::string(git_revision()));
        Hid g = make_group(file, "snapshots");
        g.reset();
        const hid_t id = file.id;
        file.id = -1;
        check(H5Fclose(id), "flush and close " + h5_path_);
      }
    } catch (const std::exception &e) {
      err = e.what();
    }
  }
  PetscCall(bcast_error(err, comm, rank_, PETSC_ERR_FILE_WRITE));
  open_ = true;
  // every rank knows how many snapshots there are
  PetscInt count = (PetscInt)steps_.size();
  PetscCallMPI(MPI_Bcast(&count, 1, MPIU_INT, 0, comm));
  if (rank_ != 0) steps_.assign(count, Entry());
  err.clear();
  if (rank_ == 0) err = write_xdmf();
  PetscCall(bcast_error(err, comm, rank_, PETSC_ERR_FILE_WRITE));
  PetscFunctionReturn(0);
}

PetscErrorCode SnapshotWriter::write(const Scene &s, const Contacts &c, MPI_Comm comm, const RestartState *rs)
{
  PetscFunctionBeginUser;
  PetscCheck(open_, comm, PETSC_ERR_ORDER, "SnapshotWriter::write before open");
  const Particles &p = s.p;
  std::vector<double> prec((size_t)p.n_native * P_N);
  for (PetscInt i = 0; i < p.n_native; ++i) {
    pack_particle(p, i, &prec[(size_t)i * P_N]);
  }
  for (PetscInt a = 0; a < c.pw.n_owned; ++a)
    PetscCheck(c.pw.row[a].j >= 0 && c.pw.row[a].j < (PetscInt)s.walls.size(), PETSC_COMM_SELF,
               PETSC_ERR_ARG_OUTOFRANGE, "wall contact %d names wall %d of %d", (int)a, (int)c.pw.row[a].j,
               (int)s.walls.size());
  PetscCheck((PetscInt)c.pp.row.size() >= c.pp.n_owned && (PetscInt)c.pw.row.size() >= c.pw.n_owned,
             PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ, "contact list with fewer rows than n_owned");
  std::vector<double> crec;
  std::vector<std::uint64_t> ckey;
  crec.reserve((size_t)(c.pp.n_owned + c.pw.n_owned) * C_N);
  pack_contacts(s, c.pp, false, crec, ckey);
  pack_contacts(s, c.pw, true, crec, ckey);

  std::vector<double> pall, call;
  std::vector<std::uint64_t> kall;
  // Each local record array is freed (on one rank moved) as soon as it is gathered.
  PetscCall(gatherv_consume(prec, MPI_DOUBLE, comm, rank_, &pall));
  PetscCall(gatherv_consume(crec, MPI_DOUBLE, comm, rank_, &call));
  PetscCall(gatherv_consume(ckey, MPI_UINT64_T, comm, rank_, &kall));
  // The restart state of every rank (snapshot_restart.cpp).
  RestartGathered rg;
  if (rs) PetscCall(gather_restart(*rs, p.n_native, pall, comm, rank_, &rg));

  Entry e;
  char name[32];
  std::snprintf(name, sizeof name, "%06d", (int)steps_.size());
  e.group = std::string("/snapshots/") + name;
  e.time = s.time;
  e.step = s.step;
  e.n_particles = (PetscInt)(pall.size() / P_N);
  e.n_contacts = (PetscInt)kall.size();
  std::string err;
  if (rank_ == 0) err = append_group(e.group, s, pall, call, kall, rs ? &rg : nullptr);
  PetscCall(bcast_error(err, comm, rank_, PETSC_ERR_FILE_WRITE));
  PetscInt counts[2] = {e.n_particles, e.n_contacts};
  PetscCallMPI(MPI_Bcast(counts, 2, MPIU_INT, 0, comm));
  e.n_particles = counts[0];
  e.n_contacts = counts[1];
  steps_.push_back(e);
  if (rank_ == 0) err = write_xdmf();
  PetscCall(bcast_error(err, comm, rank_, PETSC_ERR_FILE_WRITE));
  PetscFunctionReturn(0);
}

// Rank 0: appends one snapshot group to the file, or leaves the file with the snapshots it
// had. A full disk must not damage the snapshots already written (HDF5 rewrites metadata
// of the file in place at the flush; a flush that fails half-way leaves a file nobody can
// read). So the new group is first built with the space of its datasets allocated but no
// data written, the file is then extended on disk to its new end (posix_fallocate: the
// file system reserves the blocks or says ENOSPC), and only then are the data written and
// the file flushed and closed, into space the file system has already given. When the
// space is not there, the new group is unlinked and the file closed as it was. The file
// is closed exactly once (a failed close is reported, never retried).
std::string SnapshotWriter::append_group(const std::string &gname, const Scene &s, const std::vector<double> &pall,
                                         const std::vector<double> &call, const std::vector<std::uint64_t> &kall,
                                         const RestartGathered *rg) const
{
  const std::string which = "snapshot " + std::to_string(steps_.size()) + " (step " + std::to_string((long long)s.step) + ")";
  hid_t fid = -1;
  std::string err;
  PendingWrites pend;
  try {
    Hid file = open_file(h5_path_, H5F_ACC_RDWR);
    try {
      pend.fill = false;
      g_pending = &pend;
      write_group(file, gname, s, pall, call, kall, rg);
      g_pending = nullptr;
      haddr_t eoa = 0;
      check(H5Fget_eoa(file, &eoa), "get the end of " + h5_path_);
      // Room for the metadata the flush may still allocate.
      const off_t want = (off_t)eoa + (off_t)kFlushSlack;
      const int fd = ::open(h5_path_.c_str(), O_WRONLY);
      if (fd < 0) throw std::runtime_error("cannot open " + h5_path_ + ": " + std::strerror(errno));
      const int r = ::posix_fallocate(fd, 0, want);
      ::close(fd);
      if (r != 0)
        throw std::runtime_error("cannot extend " + h5_path_ + " to " + std::to_string((long long)want) +
                                 " bytes for " + which + ": " + std::strerror(r));
      pend.fill = true;
      g_pending = &pend;
      write_group(file, gname, s, pall, call, kall, rg);
      g_pending = nullptr;
    } catch (const std::exception &ex) {
      g_pending = nullptr;
      err = ex.what();
      H5Ldelete(file, gname.c_str(), H5P_DEFAULT);  // the half-built group goes
    }
    fid = file.id;
    file.id = -1;
  } catch (const std::exception &ex) {
    g_pending = nullptr;
    return ex.what();
  }
  if (H5Fclose(fid) < 0) {
    const std::string why = hdf5_error_text();
    if (err.empty()) err = "HDF5: cannot flush and close " + h5_path_ + (why.empty() ? "" : " (" + why + ")");
    else err += "; closing the file failed too (" + why + ")";
  }
  if (!err.empty())
    err += "; " + which + " was not written, the file keeps the " + std::to_string(steps_.size()) + " before it";
  return err;
}

PetscErrorCode SnapshotWriter::close()
{
  PetscFunctionBeginUser;
  open_ = false;
  PetscFunctionReturn(0);
}

// The XDMF index of every snapshot so far, written to a temporary file and renamed so a
// reader never sees a half-written file.
std::string SnapshotWriter::write_xdmf() const
{
  const std::string h5 = basename_of(h5_path_);
  std::string out;
  appendf(out, "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
                  "<Xdmf Version=\"3.0\">\n <Domain>\n"
                  "  <Grid Name=\"nscd\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
  auto item = [&](const char *indent, const std::string &dims, const char *type, int prec,
                  const std::string &path) {
    appendf(out, "%s<DataItem Dimensions=\"%s\" NumberType=\"%s\" Precision=\"%d\" Format=\"HDF\">%s:%s</DataItem>\n",
                 indent, dims.c_str(), type, prec, h5.c_str(), path.c_str());
  };
  const char *I6 = "      ";
  struct Attr { const char *name, *atype, *ds, *ntype; int prec; bool vec; };
  // One Uniform grid of a snapshot: `cells` cells of `nodes` nodes each (connectivity in
  // dataset conn), their XYZ points (`points` rows of dataset xyz), the attributes
  // centred at `center`; every dataset under `group`.
  auto grid = [&](const char *name, const char *topology, const std::string &cells, int nodes, const char *conn,
                  const std::string &points, const char *xyz, const char *center, const std::string &group,
                  const std::vector<Attr> &att) {
    appendf(out, "    <Grid Name=\"%s\" GridType=\"Uniform\">\n"
                    "     <Topology TopologyType=\"%s\" NumberOfElements=\"%s\" NodesPerElement=\"%d\">\n",
                 name, topology, cells.c_str(), nodes);
    item(I6, nodes == 1 ? cells : cells + " " + std::to_string(nodes), "Int", 4, group + conn);
    appendf(out, "     </Topology>\n     <Geometry GeometryType=\"XYZ\">\n");
    item(I6, points + " 3", "Float", 8, group + xyz);
    appendf(out, "     </Geometry>\n");
    for (const Attr &a : att) {
      appendf(out, "     <Attribute Name=\"%s\" AttributeType=\"%s\" Center=\"%s\">\n", a.name, a.atype, center);
      item(I6, a.vec ? cells + " 3" : cells, a.ntype, a.prec, group + a.ds);
      appendf(out, "     </Attribute>\n");
    }
    appendf(out, "    </Grid>\n");
  };
  for (const Entry &e : steps_) {
    const std::string n = std::to_string(e.n_particles), m = std::to_string(e.n_contacts),
                      m2 = std::to_string(2 * e.n_contacts);
    appendf(out, "   <Grid Name=\"step%lld\" GridType=\"Collection\" CollectionType=\"Spatial\">\n"
                    "    <Time Value=\"%.17g\"/>\n", (long long)e.step, e.time);
    if (e.n_particles > 0)
      grid("particles", "Polyvertex", n, 1, "vertex", n, "x", "Node", e.group + "/particles/",
           {{"radius", "Scalar", "radius", "Float", 8, false},
            {"velocity", "Vector", "v", "Float", 8, true},
            {"omega", "Scalar", "omega", "Float", 8, false},
            {"theta", "Scalar", "theta", "Float", 8, false},
            {"id", "Scalar", "id", "Int", 8, false}});
    if (e.n_contacts > 0)
      grid("contacts", "Polyline", m, 2, "connectivity", m2, "points", "Cell", e.group + "/contacts/",
           {{"fn", "Scalar", "fn", "Float", 8, false},
            {"force", "Vector", "force", "Float", 8, true},
            {"gap", "Scalar", "gap", "Float", 8, false},
            {"wall", "Scalar", "wall", "Int", 4, false}});
    appendf(out, "   </Grid>\n");
  }
  appendf(out, "  </Grid>\n </Domain>\n</Xdmf>\n");
  const std::string e = write_text_file(xdmf_path_, out);
  return e.empty() ? e : "XDMF index: " + e;
}

} // namespace nscd
