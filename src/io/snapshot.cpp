// HDF5 snapshots with an XDMF index, and restart from them (io.hpp).
//
// Everything is gathered to rank 0 (MPI_Gatherv) and written with the serial HDF5 C API
// from there: simple, robust, independent of the rank count (sorted by id / key), and
// fast enough up to ~1e6 disks. Rank 0's HDF5 errors are broadcast so that every rank
// returns the same error code from a collective call.
#include "nscd/base/version.hpp"
#include "nscd/io/io.hpp"

#include <hdf5.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdarg>
#include <cmath>
#include <map>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

namespace nscd {

void hdf5_errors_quiet() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

std::string hdf5_error_text()
{
  // The innermost error (walked upward: the first one is the most specific), e.g. the
  // system call that failed with its errno text.
  struct Walk {
    static herr_t cb(unsigned n, const H5E_error2_t *e, void *data)
    {
      std::string &out = *(std::string *)data;
      if (n == 0 && e && e->desc) out = e->desc;
      return 0;
    }
  };
  std::string text;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, Walk::cb, &text);
  // A failed write or read names the file, the descriptor, buffers and offsets: keep the
  // system's message ("error message = 'No space left on device'") when there is one.
  const std::string tag = "error message = '";
  const size_t a = text.find(tag);
  if (a != std::string::npos) {
    const size_t b = text.find('\'', a + tag.size());
    const std::string sys = text.substr(a + tag.size(), b == std::string::npos ? std::string::npos : b - a - tag.size());
    const size_t c = text.find(',');
    text = (c != std::string::npos ? text.substr(0, c) : std::string("system error")) + ": " + sys;
  }
  return text;
}

// Rank 0: the restart state of every rank, in rank order (write_group's "restart" group).
struct RestartGathered {
  std::string partition;
  std::vector<std::int64_t> order, rank_count;       // natives in memory order, per rank
  std::vector<std::uint64_t> mem_key;                 // warm-start memory, per rank
  std::vector<double> mem_r;                          // rn, rt, tr per entry
  std::vector<std::int64_t> mem_count;
  std::vector<unsigned char> blob;                    // decomposition state, per rank
  std::vector<std::int64_t> blob_count;
};

namespace {

constexpr const char *kFormat = "nscd-snapshot-1";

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

// "HDF5: cannot <what> (<HDF5's innermost error>)".
std::string h5_fail(const std::string &what)
{
  const std::string why = hdf5_error_text();
  return "HDF5: cannot " + what + (why.empty() ? "" : " (" + why + ")");
}

// ---- HDF5 helpers (rank 0 only; they throw std::runtime_error) -----------------------

// Owns one HDF5 identifier of any kind.
struct Hid {
  hid_t id = -1;
  Hid() = default;
  explicit Hid(hid_t i, const std::string &what = "") : id(i)
  {
    if (id < 0) throw std::runtime_error(h5_fail(what));
  }
  Hid(const Hid &) = delete;
  Hid &operator=(const Hid &) = delete;
  Hid(Hid &&o) noexcept : id(o.id) { o.id = -1; }
  Hid &operator=(Hid &&o) noexcept
  {
    if (this != &o) {
      reset();
      id = o.id;
      o.id = -1;
    }
    return *this;
  }
  ~Hid() { reset(); }
  void reset()
  {
    if (id < 0) return;
    switch (H5Iget_type(id)) {
    case H5I_FILE: H5Fclose(id); break;
    case H5I_GROUP: H5Gclose(id); break;
    case H5I_DATASET: H5Dclose(id); break;
    case H5I_DATASPACE: H5Sclose(id); break;
    case H5I_DATATYPE: H5Tclose(id); break;
    case H5I_ATTR: H5Aclose(id); break;
    case H5I_GENPROP_LST: H5Pclose(id); break;
    default: break;
    }
    id = -1;
  }
  operator hid_t() const { return id; }
};

void check(herr_t e, const std::string &what)
{
  if (e < 0) throw std::runtime_error(h5_fail(what));
}

Hid make_group(hid_t parent, const std::string &name)
{
  return Hid(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             "create group " + name);
}

// A dataset of shape (n) (cols = 0) or (n, cols) written from contiguous data.
// Writes of dataset contents put off until the file has room for them (append_group): the
// datasets are created with their space allocated at once, the data waits here.
struct PendingWrites {
  struct W {
    Hid ds, type;
    std::string name;
    std::vector<char> bytes;
  };
  std::vector<W> w;
};
PendingWrites *g_pending = nullptr;  // rank 0, set while append_group builds a snapshot

// A dataset of shape (n) (cols = 0) or (n, cols) written from contiguous data.
void write_ds(hid_t g, const char *name, hid_t type, const void *data, hsize_t n, hsize_t cols = 0)
{
  hsize_t dims[2] = {n, cols};
  Hid space(H5Screate_simple(cols ? 2 : 1, dims, nullptr), "create dataspace");
  Hid dcpl(H5Pcreate(H5P_DATASET_CREATE), "create a dataset property list");
  if (g_pending) {
    check(H5Pset_alloc_time(dcpl, H5D_ALLOC_TIME_EARLY), "set the allocation time");
    check(H5Pset_fill_time(dcpl, H5D_FILL_TIME_NEVER), "set the fill time");
  }
  Hid ds(H5Dcreate2(g, name, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT),
         std::string("create dataset ") + name);
  if (!(n > 0 && data)) return;
  if (g_pending) {
    PendingWrites::W w;
    w.type = Hid(H5Tcopy(type), "copy a datatype");
    const size_t bytes = (size_t)n * (size_t)(cols ? cols : 1) * H5Tget_size(type);
    w.bytes.assign((const char *)data, (const char *)data + bytes);
    w.name = name;
    w.ds = std::move(ds);
    g_pending->w.push_back(std::move(w));
    return;
  }
  check(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), std::string("write ") + name);
}
void write_ds(hid_t g, const char *name, const std::vector<double> &v, hsize_t cols = 0)
{
  write_ds(g, name, H5T_NATIVE_DOUBLE, v.data(), cols ? v.size() / cols : v.size(), cols);
}

void write_attr(hid_t obj, const char *name, hid_t type, const void *data, hsize_t n)
{
  Hid space(n == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr), "create dataspace");
  Hid a(H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT),
        std::string("create attribute ") + name);
  check(H5Awrite(a, type, data), std::string("write attribute ") + name);
}
void write_attr(hid_t obj, const char *name, double v) { write_attr(obj, name, H5T_NATIVE_DOUBLE, &v, 1); }
void write_attr_i(hid_t obj, const char *name, std::int64_t v)
{
  write_attr(obj, name, H5T_NATIVE_INT64, &v, 1);
}
void write_attr(hid_t obj, const char *name, const std::string &s)
{
  Hid t(H5Tcopy(H5T_C_S1), "copy string type");
  check(H5Tset_size(t, std::max<size_t>(1, s.size())), "set string size");
  check(H5Tset_strpad(t, H5T_STR_NULLPAD), "set string padding");
  Hid space(H5Screate(H5S_SCALAR), "create dataspace");
  Hid a(H5Acreate2(obj, name, t, space, H5P_DEFAULT, H5P_DEFAULT),
        std::string("create attribute ") + name);
  std::string buf = s.empty() ? std::string(1, '\0') : s;
  check(H5Awrite(a, t, buf.data()), std::string("write attribute ") + name);
}

bool has_attr(hid_t obj, const char *name) { return H5Aexists(obj, name) > 0; }
bool has_link(hid_t g, const char *name) { return H5Lexists(g, name, H5P_DEFAULT) > 0; }

std::vector<double> read_attr_d(hid_t obj, const char *name)
{
  Hid a(H5Aopen(obj, name, H5P_DEFAULT), std::string("open attribute ") + name);
  Hid space(H5Aget_space(a), "get attribute space");
  hssize_t n = H5Sget_simple_extent_npoints(space);
  std::vector<double> v((size_t)std::max<hssize_t>(n, 0));
  if (n > 0) check(H5Aread(a, H5T_NATIVE_DOUBLE, v.data()), std::string("read attribute ") + name);
  return v;
}
double read_attr1(hid_t obj, const char *name, double dflt)
{
  if (!has_attr(obj, name)) return dflt;
  std::vector<double> v = read_attr_d(obj, name);
  return v.empty() ? dflt : v[0];
}

// Reads a whole dataset as `memtype`; checks the element count is n * (cols ? cols : 1).
template <class T>
std::vector<T> read_ds(hid_t g, const char *name, hid_t memtype, hsize_t n, hsize_t cols = 0)
{
  Hid ds(H5Dopen2(g, name, H5P_DEFAULT), std::string("open dataset ") + name);
  Hid space(H5Dget_space(ds), "get dataspace");
  const hssize_t np = H5Sget_simple_extent_npoints(space);
  const hsize_t want = n * (cols ? cols : 1);
  if (np < 0 || (hsize_t)np != want)
    throw std::runtime_error(std::string("dataset ") + name + " has " + std::to_string(np) +
                             " values, expected " + std::to_string(want));
  std::vector<T> v(want);
  if (want > 0) check(H5Dread(ds, memtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()),
                      std::string("read ") + name);
  return v;
}
std::vector<double> read_dsd(hid_t g, const char *name, hsize_t n, hsize_t cols = 0)
{
  return read_ds<double>(g, name, H5T_NATIVE_DOUBLE, n, cols);
}
hsize_t ds_rows(hid_t g, const char *name)
{
  Hid ds(H5Dopen2(g, name, H5P_DEFAULT), std::string("open dataset ") + name);
  Hid space(H5Dget_space(ds), "get dataspace");
  hsize_t dims[4] = {0, 0, 0, 0};
  const int nd = H5Sget_simple_extent_ndims(space);
  if (nd < 0 || nd > 4) throw std::runtime_error(std::string("bad rank of dataset ") + name);
  if (nd == 0) return 1;
  H5Sget_simple_extent_dims(space, dims, nullptr);
  return dims[0];
}

// Names of the snapshot groups, ascending (zero-padded, so name order = write order).
std::vector<std::string> snapshot_names(hid_t file)
{
  std::vector<std::string> names;
  if (!has_link(file, "snapshots")) return names;
  Hid g(H5Gopen2(file, "snapshots", H5P_DEFAULT), "open /snapshots");
  H5G_info_t gi;
  check(H5Gget_info(g, &gi), "get info of /snapshots");
  for (hsize_t k = 0; k < gi.nlinks; ++k) {
    const ssize_t len = H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, nullptr, 0, H5P_DEFAULT);
    if (len < 0) throw std::runtime_error("HDF5: cannot list /snapshots");
    std::string nm((size_t)len + 1, '\0');
    H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, &nm[0], nm.size(), H5P_DEFAULT);
    nm.resize((size_t)len);
    names.push_back(nm);
  }
  std::sort(names.begin(), names.end());
  return names;
}

Hid open_file(const std::string &path, unsigned flags)
{
  hid_t f = -1;
  H5E_BEGIN_TRY { f = H5Fopen(path.c_str(), flags, H5P_DEFAULT); }
  H5E_END_TRY;
  if (f < 0) {
    const std::string why = hdf5_error_text();
    throw std::runtime_error("cannot open HDF5 file " + path + (why.empty() ? "" : " (" + why + ")"));
  }
  return Hid(f);
}

// ---- MPI helpers --------------------------------------------------------------------

template <class T>
PetscErrorCode gatherv(const std::vector<T> &local, MPI_Datatype type, MPI_Comm comm, int rank,
                       std::vector<T> *all)
{
  PetscMPIInt size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  int n = (int)local.size();
  std::vector<int> counts(rank == 0 ? size : 0), displs(rank == 0 ? size : 0);
  PetscCallMPI(MPI_Gather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm));
  if (rank == 0) {
    long long total = 0;
    for (int r = 0; r < size; ++r) {
      displs[r] = (int)total;
      total += counts[r];
    }
    PetscCheck(total < (long long)1 << 31, comm, PETSC_ERR_SUP, "snapshot too large to gather");
    all->resize((size_t)total);
  }
  PetscCallMPI(MPI_Gatherv(local.data(), n, type, rank == 0 ? all->data() : nullptr,
                           counts.data(), displs.data(), type, 0, comm));
  PetscFunctionReturn(0);
}

// Broadcasts rank 0's error text; every rank returns an error when it is not empty.
PetscErrorCode bcast_error(const std::string &err, MPI_Comm comm, int rank, PetscErrorCode code = PETSC_ERR_FILE_UNEXPECTED)
{
  PetscFunctionBeginUser;
  int len = (int)err.size();
  PetscCallMPI(MPI_Bcast(&len, 1, MPI_INT, 0, comm));
  if (len > 0) {
    SETERRQ(comm, code, "%s", rank == 0 ? err.c_str() : "I/O error on rank 0");
  }
  PetscFunctionReturn(0);
}

std::string basename_of(const std::string &path)
{
  const size_t s = path.find_last_of('/');
  return s == std::string::npos ? path : path.substr(s + 1);
}

// Per-particle record gathered to rank 0: the global id, then every field of the particle
// table (scene.hpp) in its order.
constexpr int P_ID = 0, P_N = 1 + kParticleFieldCount;
inline void pack_particle(const Particles &p, PetscInt i, double *q)
{
  q[P_ID] = (double)p.gid[i];
  for (int f = 0; f < kParticleFieldCount; ++f) q[1 + f] = (p.*kParticleFields[f].member)[i];
}
inline void unpack_particle(const double *q, Particles &p, PetscInt k)
{
  p.gid[k] = (PetscInt)q[P_ID];
  for (int f = 0; f < kParticleFieldCount; ++f) (p.*kParticleFields[f].member)[k] = q[1 + f];
}
// The snapshot datasets of the table, in its order: name, columns (1, or 3 for a vector).
std::vector<std::pair<std::string, int>> particle_datasets()
{
  std::vector<std::pair<std::string, int>> d;
  for (const ParticleField &f : kParticleFields) {
    if (!(f.sync & kSyncSnapshot)) continue;
    auto it = std::find_if(d.begin(), d.end(), [&](const std::pair<std::string, int> &e) { return e.first == f.dataset; });
    if (it == d.end()) d.push_back({f.dataset, f.component >= 0 ? 3 : 1});
  }
  return d;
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

template <class Less>
std::vector<size_t> sorted_order(size_t n, Less less)
{
  std::vector<size_t> o(n);
  std::iota(o.begin(), o.end(), 0);
  std::stable_sort(o.begin(), o.end(), less);
  return o;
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

  // particles, by global id
  {
    const std::vector<size_t> o =
        sorted_order(n, [&](size_t a, size_t b) { return prec[a * P_N + P_ID] < prec[b * P_N + P_ID]; });
    std::vector<std::int64_t> id(n);
    for (size_t k = 0; k < n; ++k) id[k] = (std::int64_t)prec[o[k] * P_N + P_ID];
    Hid pg = make_group(g, "particles");
    write_ds(pg, "id", H5T_NATIVE_INT64, id.data(), n);
    // One dataset per entry of the particle table (scene.hpp); vectors have a zero z.
    for (const auto &ds : particle_datasets()) {
      const int cols = ds.second;
      std::vector<double> a(cols * n, 0.0);
      for (int f = 0; f < kParticleFieldCount; ++f) {
        const ParticleField &pf = kParticleFields[f];
        if (!(pf.sync & kSyncSnapshot) || ds.first != pf.dataset) continue;
        const int c = pf.component >= 0 ? pf.component : 0;
        for (size_t k = 0; k < n; ++k) a[cols * k + c] = prec[o[k] * P_N + 1 + f];
      }
      if (cols == 1) write_ds(pg, ds.first.c_str(), a);
      else write_ds(pg, ds.first.c_str(), a, cols);
    }
    std::vector<std::int32_t> vertex(n);  // the Polyvertex connectivity (XDMF needs it for cells)
    std::iota(vertex.begin(), vertex.end(), 0);
    write_ds(pg, "vertex", H5T_NATIVE_INT32, vertex.data(), n);
  }

  // contacts, by key
  std::vector<double> wall_force(2 * nw, 0.0);
  {
    const std::vector<size_t> o = sorted_order(m, [&](size_t a, size_t b) { return ckey[a] < ckey[b]; });
    const double inv_dt = s.dt > 0 ? 1.0 / s.dt : 0.0;
    std::vector<std::uint64_t> key(m);
    std::vector<std::int32_t> wall(m), conn(2 * m);
    std::vector<double> pts(6 * m), nrm(3 * m), rn(m), rt(m), fn(m), f(3 * m), gap(m), tr(m);
    for (size_t k = 0; k < m; ++k) {
      const double *q = &crec[o[k] * C_N];
      key[k] = ckey[o[k]];
      wall[k] = (std::int32_t)q[C_WALL];
      conn[2 * k] = (std::int32_t)(2 * k);
      conn[2 * k + 1] = (std::int32_t)(2 * k + 1);
      pts[6 * k] = q[C_AX]; pts[6 * k + 1] = q[C_AY]; pts[6 * k + 2] = 0;
      pts[6 * k + 3] = q[C_BX]; pts[6 * k + 4] = q[C_BY]; pts[6 * k + 5] = 0;
      const double nx = q[C_NX], ny = q[C_NY];
      nrm[3 * k] = nx; nrm[3 * k + 1] = ny; nrm[3 * k + 2] = 0;
      rn[k] = q[C_RN]; rt[k] = q[C_RT];
      fn[k] = rn[k] * inv_dt;
      const double fx = (rn[k] * nx - rt[k] * ny) * inv_dt, fy = (rn[k] * ny + rt[k] * nx) * inv_dt;
      f[3 * k] = fx; f[3 * k + 1] = fy; f[3 * k + 2] = 0;
      gap[k] = q[C_GAP]; tr[k] = q[C_TR];
      if (wall[k] >= 0 && (size_t)wall[k] < nw) {
        wall_force[2 * wall[k]] += fx;
        wall_force[2 * wall[k] + 1] += fy;
      }
    }
    Hid cg = make_group(g, "contacts");
    write_ds(cg, "key", H5T_NATIVE_UINT64, key.data(), m);
    write_ds(cg, "wall", H5T_NATIVE_INT32, wall.data(), m);
    write_ds(cg, "points", pts, 3);
    write_ds(cg, "connectivity", H5T_NATIVE_INT32, conn.data(), m, 2);
    write_ds(cg, "normal", nrm, 3);
    write_ds(cg, "rn", rn);
    write_ds(cg, "rt", rt);
    write_ds(cg, "fn", fn);
    write_ds(cg, "force", f, 3);
    write_ds(cg, "gap", gap);
    write_ds(cg, "tr", tr);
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
  if (rg) {
    Hid rg_g = make_group(g, "restart");
    write_attr_i(rg_g, "ranks", (std::int64_t)rg->rank_count.size());
    write_attr(rg_g, "partition", rg->partition);
    write_ds(rg_g, "order", H5T_NATIVE_INT64, rg->order.data(), rg->order.size());
    write_ds(rg_g, "rank_count", H5T_NATIVE_INT64, rg->rank_count.data(), rg->rank_count.size());
    write_ds(rg_g, "memory_key", H5T_NATIVE_UINT64, rg->mem_key.data(), rg->mem_key.size());
    write_ds(rg_g, "memory_impulse", rg->mem_r, 3);
    write_ds(rg_g, "memory_count", H5T_NATIVE_INT64, rg->mem_count.data(), rg->mem_count.size());
    write_ds(rg_g, "decomposition", H5T_NATIVE_UCHAR, rg->blob.data(), rg->blob.size());
    write_ds(rg_g, "decomposition_count", H5T_NATIVE_INT64, rg->blob_count.data(), rg->blob_count.size());
  }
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
  PetscCall(gatherv(prec, MPI_DOUBLE, comm, rank_, &pall));
  PetscCall(gatherv(crec, MPI_DOUBLE, comm, rank_, &call));
  PetscCall(gatherv(ckey, MPI_UINT64_T, comm, rank_, &kall));
  // The restart state: the gathered particles are in rank order and, within a rank, in
  // memory order; with the counts per rank that is the order of every rank's natives.
  RestartGathered rg;
  if (rs) {
    PetscMPIInt size;
    PetscCallMPI(MPI_Comm_size(comm, &size));
    rg.partition = rs->partition;
    const std::int64_t counts[3] = {(std::int64_t)p.n_native, rs->memory ? (std::int64_t)rs->memory->key.size() : 0,
                                    (std::int64_t)rs->decomposition.size()};
    std::vector<std::int64_t> all(rank_ == 0 ? 3 * (size_t)size : 0);
    PetscCallMPI(MPI_Gather(counts, 3, MPI_INT64_T, all.data(), 3, MPI_INT64_T, 0, comm));
    for (PetscMPIInt r = 0; r < size && rank_ == 0; ++r) {
      rg.rank_count.push_back(all[3 * r]);
      rg.mem_count.push_back(all[3 * r + 1]);
      rg.blob_count.push_back(all[3 * r + 2]);
    }
    if (rank_ == 0)
      for (size_t k = 0; k < pall.size() / P_N; ++k) rg.order.push_back((std::int64_t)pall[k * P_N + P_ID]);
    std::vector<std::uint64_t> mk;
    std::vector<double> mr;
    if (rs->memory) {
      const ImpulseMemory &m = *rs->memory;
      mk = m.key;
      mr.resize(3 * m.key.size());
      for (size_t e = 0; e < m.key.size(); ++e) {
        mr[3 * e] = m.rn[e];
        mr[3 * e + 1] = m.rt[e];
        mr[3 * e + 2] = e < m.tr.size() ? m.tr[e] : 0.0;
      }
    }
    PetscCall(gatherv(mk, MPI_UINT64_T, comm, rank_, &rg.mem_key));
    PetscCall(gatherv(mr, MPI_DOUBLE, comm, rank_, &rg.mem_r));
    PetscCall(gatherv(rs->decomposition, MPI_UNSIGNED_CHAR, comm, rank_, &rg.blob));
  }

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
      for (PendingWrites::W &w : pend.w)
        check(H5Dwrite(w.ds, w.type, H5S_ALL, H5S_ALL, H5P_DEFAULT, w.bytes.data()), "write " + w.name);
      pend.w.clear();
    } catch (const std::exception &ex) {
      g_pending = nullptr;
      err = ex.what();
      pend.w.clear();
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
  for (const Entry &e : steps_) {
    const std::string n = std::to_string(e.n_particles), m = std::to_string(e.n_contacts),
                      m2 = std::to_string(2 * e.n_contacts);
    appendf(out, "   <Grid Name=\"step%lld\" GridType=\"Collection\" CollectionType=\"Spatial\">\n"
                    "    <Time Value=\"%.17g\"/>\n", (long long)e.step, e.time);
    if (e.n_particles > 0) {
      const std::string pg = e.group + "/particles/";
      appendf(out, "    <Grid Name=\"particles\" GridType=\"Uniform\">\n"
                      "     <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"%s\" NodesPerElement=\"1\">\n",
                   n.c_str());
      item(I6, n, "Int", 4, pg + "vertex");
      appendf(out, "     </Topology>\n     <Geometry GeometryType=\"XYZ\">\n");
      item(I6, n + " 3", "Float", 8, pg + "x");
      appendf(out, "     </Geometry>\n");
      const struct { const char *name, *atype, *ds, *ntype; int prec; bool vec; } att[] = {
          {"radius", "Scalar", "radius", "Float", 8, false},
          {"velocity", "Vector", "v", "Float", 8, true},
          {"omega", "Scalar", "omega", "Float", 8, false},
          {"theta", "Scalar", "theta", "Float", 8, false},
          {"id", "Scalar", "id", "Int", 8, false}};
      for (const auto &a : att) {
        appendf(out, "     <Attribute Name=\"%s\" AttributeType=\"%s\" Center=\"Node\">\n", a.name, a.atype);
        item(I6, a.vec ? n + " 3" : n, a.ntype, a.prec, pg + a.ds);
        appendf(out, "     </Attribute>\n");
      }
      appendf(out, "    </Grid>\n");
    }
    if (e.n_contacts > 0) {
      const std::string cg = e.group + "/contacts/";
      appendf(out, "    <Grid Name=\"contacts\" GridType=\"Uniform\">\n"
                      "     <Topology TopologyType=\"Polyline\" NumberOfElements=\"%s\" NodesPerElement=\"2\">\n",
                   m.c_str());
      item(I6, m + " 2", "Int", 4, cg + "connectivity");
      appendf(out, "     </Topology>\n     <Geometry GeometryType=\"XYZ\">\n");
      item(I6, m2 + " 3", "Float", 8, cg + "points");
      appendf(out, "     </Geometry>\n");
      const struct { const char *name, *atype, *ds, *ntype; int prec; bool vec; } att[] = {
          {"fn", "Scalar", "fn", "Float", 8, false},
          {"force", "Vector", "force", "Float", 8, true},
          {"gap", "Scalar", "gap", "Float", 8, false},
          {"wall", "Scalar", "wall", "Int", 4, false}};
      for (const auto &a : att) {
        appendf(out, "     <Attribute Name=\"%s\" AttributeType=\"%s\" Center=\"Cell\">\n", a.name, a.atype);
        item(I6, a.vec ? m + " 3" : m, a.ntype, a.prec, cg + a.ds);
        appendf(out, "     </Attribute>\n");
      }
      appendf(out, "    </Grid>\n");
    }
    appendf(out, "   </Grid>\n");
  }
  appendf(out, "  </Grid>\n </Domain>\n</Xdmf>\n");
  const std::string e = write_text_file(xdmf_path_, out);
  return e.empty() ? e : "XDMF index: " + e;
}

// ---- restart ------------------------------------------------------------------------

bool WarmStart::find(std::uint64_t k, double *rn_out, double *rt_out) const
{
  auto it = std::lower_bound(key.begin(), key.end(), k);
  if (it == key.end() || *it != k) return false;
  const size_t a = (size_t)(it - key.begin());
  if (rn_out) *rn_out = rn[a];
  if (rt_out) *rt_out = rt[a];
  return true;
}

PetscErrorCode apply_warm_start(const WarmStart &warm, Contacts &c, PetscInt *found)
{
  PetscFunctionBeginUser;
  PetscInt nf = 0;
  for (ContactList *l : {&c.pp, &c.pw}) {
    PetscCheck((PetscInt)l->key.size() >= l->size(), PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ,
               "contact list has %d rows but %d keys", (int)l->size(), (int)l->key.size());
    for (PetscInt a = 0; a < l->size(); ++a) {
      ContactRow &row = l->row[a];
      if (warm.find(l->key[a], &row.rn, &row.rt)) ++nf;
      else row.rn = row.rt = 0;
    }
  }
  if (found) *found = nf;
  PetscFunctionReturn(0);
}

PetscErrorCode snapshot_count(const std::string &path, MPI_Comm comm, PetscInt *count)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  std::string err;
  PetscInt n = 0;
  if (rank == 0) {
    try {
      Hid file = open_file(path, H5F_ACC_RDONLY);
      n = (PetscInt)snapshot_names(file).size();
    } catch (const std::exception &e) {
      err = e.what();
    }
  }
  PetscCall(bcast_error(err, comm, rank));
  PetscCallMPI(MPI_Bcast(&n, 1, MPIU_INT, 0, comm));
  *count = n;
  PetscFunctionReturn(0);
}

PetscErrorCode read_snapshot(const std::string &path, PetscInt index, Scene &scene, MPI_Comm comm,
                             WarmStart *warm, SnapshotInfo *info, RestartState *rs)
{
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  enum { W_AXIS, W_SIDE, W_POS, W_VN, W_VT, W_MASS, W_F, W_MU, W_LO, W_HI, W_N };
  // header: time, dt, box[4], gx, gy, step, index, count, n, m, nw, periodic, exact
  double hdr[16] = {0};
  // exact restart (rank 0): every rank's natives (records in memory order), memory, state
  std::vector<double> xrec, xmem;
  std::vector<std::uint64_t> xkey;
  std::vector<unsigned char> xblob;
  std::vector<int> xcount[3];
  std::string why_not = "no RestartState asked for";
  std::vector<double> wrec;
  std::string wnames;  // names separated by '\0'
  std::vector<std::uint64_t> wkey;
  std::vector<double> wr;  // rn, rt interleaved
  std::string err;
  Particles &p = scene.p;
  p.clear();
  if (rank == 0) {
    try {
      Hid file = open_file(path, H5F_ACC_RDONLY);
      const std::vector<std::string> names = snapshot_names(file);
      const PetscInt count = (PetscInt)names.size();
      const PetscInt idx = index < 0 ? count + index : index;
      if (idx < 0 || idx >= count)
        throw std::runtime_error("snapshot index " + std::to_string(index) + " out of range: " + path +
                                 " has " + std::to_string(count) + " snapshots");
      Hid g(H5Gopen2(file, ("snapshots/" + names[idx]).c_str(), H5P_DEFAULT), "open snapshot " + names[idx]);
      hdr[0] = read_attr1(g, "time", 0);
      hdr[1] = read_attr1(g, "dt", scene.dt);
      const double box0[4] = {scene.box.xlo, scene.box.xhi, scene.box.ylo, scene.box.yhi};
      std::vector<double> box = has_attr(g, "box") ? read_attr_d(g, "box") : std::vector<double>(box0, box0 + 4);
      if (box.size() != 4) throw std::runtime_error("attribute box must have 4 values");
      std::copy(box.begin(), box.end(), hdr + 2);
      std::vector<double> grav = has_attr(g, "gravity") ? read_attr_d(g, "gravity")
                                                          : std::vector<double>{scene.gx, scene.gy};
      if (grav.size() != 2) throw std::runtime_error("attribute gravity must have 2 values");
      hdr[6] = grav[0]; hdr[7] = grav[1];
      hdr[8] = read_attr1(g, "step", 0);
      hdr[9] = (double)idx;
      hdr[10] = (double)count;
      hdr[14] = read_attr1(g, "periodic_x", scene.box.periodic_x ? 1 : 0);

      // particles
      const std::string where = path + " snapshot " + names[idx];
      auto bad = [&](const std::string &why) { return std::runtime_error(where + ": " + why); };
      if (!has_link(g, "particles")) throw bad("no particles group");
      Hid pg(H5Gopen2(g, "particles", H5P_DEFAULT), "open particles");
      const hsize_t n = ds_rows(pg, "id");
      if (n == 0) throw bad("has no particles");
      if (has_attr(g, "n_particles") && (hsize_t)read_attr1(g, "n_particles", 0) != n)
        throw bad("attribute n_particles " + std::to_string((long long)read_attr1(g, "n_particles", 0)) + " but " +
                  std::to_string((unsigned long long)n) + " ids");
      std::vector<std::int64_t> id = read_ds<std::int64_t>(pg, "id", H5T_NATIVE_INT64, n);
      // Every dataset of the particle table (scene.hpp); those of kSyncDerived fields may be
      // missing (older files) and are derived below.
      std::map<std::string, std::vector<double>> dsv;
      for (const auto &ds : particle_datasets()) {
        if (has_link(pg, ds.first.c_str())) dsv[ds.first] = read_dsd(pg, ds.first.c_str(), n, ds.second == 1 ? 0 : ds.second);
        else {
          bool derived = true;
          for (const ParticleField &f : kParticleFields)
            if (ds.first == f.dataset && !(f.sync & kSyncDerived)) derived = false;
          if (!derived) throw bad("has no particles/" + ds.first + " dataset");
        }
      }
      // field f of the particle at file row s (NaN: absent).
      auto field = [&](int f, size_t s) -> double {
        const ParticleField &pf = kParticleFields[f];
        auto it = dsv.find(pf.dataset);
        if (it == dsv.end()) return NAN;
        return pf.component >= 0 ? it->second[3 * s + pf.component] : it->second[s];
      };
      auto fidx = [](const char *name) {
        for (int f = 0; f < kParticleFieldCount; ++f)
          if (!std::strcmp(kParticleFields[f].name, name)) return f;
        return -1;
      };
      const int fX = fidx("x"), fY = fidx("y"), fVX = fidx("vx"), fVY = fidx("vy"), fW = fidx("w"), fTH = fidx("theta"),
                fR = fidx("r"), fM = fidx("m"), fI = fidx("I"), fIM = fidx("inv_m"), fII = fidx("inv_I");
      const std::vector<size_t> o = sorted_order(n, [&](size_t a, size_t b) { return id[a] < id[b]; });
      // The ids key the contacts (32 bits each, contact_key) and the warm start: each must
      // be a distinct value in [0, 2^31).
      for (size_t k = 0; k < n; ++k) {
        const std::int64_t q = id[o[k]];
        if (q < 0 || q > (std::int64_t)INT32_MAX)
          throw bad("particle id " + std::to_string((long long)q) + " outside [0, 2^31 - 1] (the contact keys hold 32 bits)");
        if (k > 0 && q == id[o[k - 1]]) throw bad("particle id " + std::to_string((long long)q) + " appears more than once");
      }
      for (size_t k = 0; k < n; ++k) {
        bool finite = true;
        for (int f : {fX, fY, fVX, fVY, fW, fTH}) finite = finite && std::isfinite(field(f, k));
        if (!finite) throw bad("particle " + std::to_string((long long)id[k]) + " has a non-finite position or velocity");
        const double rk = field(fR, k), mk = field(fM, k);
        if (!(rk > 0) || !std::isfinite(rk) || !(mk > 0))
          throw bad("particle " + std::to_string((long long)id[k]) + " has radius " + std::to_string(rk) + " and mass " + std::to_string(mk));
      }
      p.resize((PetscInt)n);
      for (size_t k = 0; k < n; ++k) {
        const size_t s = o[k];
        p.gid[k] = (PetscInt)id[s];
        for (int f = 0; f < kParticleFieldCount; ++f) {
          const double v = field(f, s);
          (p.*kParticleFields[f].member)[k] = std::isnan(v) && (kParticleFields[f].sync & kSyncDerived) ? 0.0 : v;
        }
        // Derived when the file lacks them (older snapshots): I, 1/m, 1/I; forces 0.
        const double m = p.m[k], r = p.r[k];
        if (!dsv.count(kParticleFields[fI].dataset)) p.I[k] = 0.5 * m * r * r;
        if (!dsv.count(kParticleFields[fIM].dataset)) p.inv_m[k] = m > 0 && std::isfinite(m) ? 1.0 / m : 0.0;
        if (!dsv.count(kParticleFields[fII].dataset)) p.inv_I[k] = p.I[k] > 0 && std::isfinite(p.I[k]) ? 1.0 / p.I[k] : 0.0;
      }
      p.n_native = (PetscInt)n;
      hdr[11] = (double)n;

      // The scene has walls (the scene options built them): the snapshot must have the same.
      const size_t nw_file = has_link(g, "walls") ? [&]() {
        Hid wg(H5Gopen2(g, "walls", H5P_DEFAULT), "open walls");
        return (size_t)ds_rows(wg, "pos");
      }() : 0;
      if (!scene.walls.empty() && nw_file != scene.walls.size())
        throw bad(nw_file == 0 ? "has no walls, but scene " + scene.name + " has " + std::to_string(scene.walls.size())
                               : "has " + std::to_string(nw_file) + " walls, but scene " + scene.name + " has " +
                                     std::to_string(scene.walls.size()));
      if (has_attr(g, "n_walls") && (size_t)read_attr1(g, "n_walls", 0) != nw_file)
        throw bad("attribute n_walls " + std::to_string((long long)read_attr1(g, "n_walls", 0)) + " but " +
                  std::to_string(nw_file) + " walls");

      // The exact restart state, when asked for and written on as many ranks.
      if (rs) {
        why_not.clear();
        if (!has_link(g, "restart")) why_not = "the snapshot has no restart data";
        else {
          Hid rg(H5Gopen2(g, "restart", H5P_DEFAULT), "open restart");
          const long long ranks = (long long)read_attr1(rg, "ranks", 0);
          std::string part;
          if (has_attr(rg, "partition")) {
            Hid a(H5Aopen(rg, "partition", H5P_DEFAULT), "open attribute partition");
            Hid t(H5Aget_type(a), "get type of partition");
            const size_t len = H5Tget_size(t);
            std::vector<char> buf(len + 1, '\0');
            check(H5Aread(a, t, buf.data()), "read attribute partition");
            part = std::string(buf.data(), strnlen(buf.data(), len));
          }
          if (ranks != size) why_not = "it was written on " + std::to_string(ranks) + " rank(s)";
          else if (part != rs->partition) why_not = "it was written with partition " + part;
          else {
            const hsize_t nr = (hsize_t)size;
            std::vector<std::int64_t> ord = read_ds<std::int64_t>(rg, "order", H5T_NATIVE_INT64, n);
            std::vector<std::int64_t> rc = read_ds<std::int64_t>(rg, "rank_count", H5T_NATIVE_INT64, nr);
            std::vector<std::int64_t> mc = read_ds<std::int64_t>(rg, "memory_count", H5T_NATIVE_INT64, nr);
            std::vector<std::int64_t> bc = read_ds<std::int64_t>(rg, "decomposition_count", H5T_NATIVE_INT64, nr);
            const hsize_t nm = ds_rows(rg, "memory_key");
            xkey = read_ds<std::uint64_t>(rg, "memory_key", H5T_NATIVE_UINT64, nm);
            xmem = read_dsd(rg, "memory_impulse", nm, 3);
            xblob = read_ds<unsigned char>(rg, "decomposition", H5T_NATIVE_UCHAR, ds_rows(rg, "decomposition"));
            long long sn = 0, sm = 0, sb = 0;
            for (int q = 0; q < size; ++q) {
              if (rc[q] < 0 || mc[q] < 0 || bc[q] < 0) throw bad("restart: negative count");
              sn += rc[q]; sm += mc[q]; sb += bc[q];
              xcount[0].push_back((int)rc[q] * P_N);
              xcount[1].push_back((int)mc[q]);
              xcount[2].push_back((int)bc[q]);
            }
            if (sn != (long long)n || sm != (long long)nm || sb != (long long)xblob.size())
              throw bad("restart: the per-rank counts do not add up");
            for (double q : xmem)
              if (!std::isfinite(q)) throw bad("restart: a non-finite warm-start impulse");
            // order: every id once (p is sorted by id)
            std::vector<char> seen(n, 0);
            xrec.resize(n * P_N);
            for (size_t k = 0; k < n; ++k) {
              auto it = std::lower_bound(p.gid.begin(), p.gid.begin() + (PetscInt)n, (PetscInt)ord[k]);
              if (ord[k] < 0 || ord[k] > (std::int64_t)INT32_MAX || it == p.gid.begin() + (PetscInt)n || *it != (PetscInt)ord[k] ||
                  seen[it - p.gid.begin()])
                throw bad("restart: order is not a permutation of the particle ids");
              const PetscInt i = (PetscInt)(it - p.gid.begin());
              seen[i] = 1;
              pack_particle(p, i, &xrec[k * P_N]);
            }
            hdr[15] = 1;
          }
        }
      }

      // walls
      if (has_link(g, "walls")) {
        Hid wg(H5Gopen2(g, "walls", H5P_DEFAULT), "open walls");
        const hsize_t nw = ds_rows(wg, "pos");
        std::vector<std::int32_t> axis = read_ds<std::int32_t>(wg, "axis", H5T_NATIVE_INT32, nw);
        std::vector<std::int32_t> side = has_link(wg, "side")
                                             ? read_ds<std::int32_t>(wg, "side", H5T_NATIVE_INT32, nw)
                                             : std::vector<std::int32_t>(nw, 1);
        auto optw = [&](const char *nm, double d) {
          return has_link(wg, nm) ? read_dsd(wg, nm, nw) : std::vector<double>(nw, d);
        };
        std::vector<double> pos = read_dsd(wg, "pos", nw), vn = optw("v_normal", 0), vt = optw("v_tangent", 0),
                            mass = optw("mass", kInf), f = optw("force", 0), mu = optw("mu", scene.mat.mu_w),
                            lo = optw("lo", -kInf), hi = optw("hi", kInf);
        std::vector<std::string> wn(nw);
        if (has_link(wg, "name") && nw > 0) {
          Hid ds(H5Dopen2(wg, "name", H5P_DEFAULT), "open walls/name");
          Hid ft(H5Dget_type(ds), "get type of walls/name");
          const size_t len = H5Tget_size(ft);
          Hid mt(H5Tcopy(H5T_C_S1), "copy string type");
          check(H5Tset_size(mt, len), "set string size");
          std::vector<char> buf(nw * len + 1, '\0');
          check(H5Dread(ds, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()), "read walls/name");
          for (size_t k = 0; k < nw; ++k) wn[k] = std::string(&buf[k * len], strnlen(&buf[k * len], len));
        }
        for (size_t k = 0; k < nw; ++k) {
          if (!std::isfinite(pos[k]) || !std::isfinite(vn[k]) || !std::isfinite(vt[k]) || !std::isfinite(f[k]) ||
              !(mu[k] >= 0) || !std::isfinite(mu[k]) || (axis[k] != 0 && axis[k] != 1) || (side[k] != 1 && side[k] != -1))
            throw bad("wall " + std::to_string(k) + " has a non-finite or invalid value");
          const double rec[W_N] = {(double)axis[k], (double)side[k], pos[k], vn[k], vt[k],
                                   mass[k], f[k], mu[k], lo[k], hi[k]};
          wrec.insert(wrec.end(), rec, rec + W_N);
          wnames += wn[k];
          wnames.push_back('\0');
        }
        hdr[13] = (double)nw;
      }

      // contact impulses
      if (has_link(g, "contacts")) {
        Hid cg(H5Gopen2(g, "contacts", H5P_DEFAULT), "open contacts");
        const hsize_t m = ds_rows(cg, "key");
        std::vector<std::uint64_t> key = read_ds<std::uint64_t>(cg, "key", H5T_NATIVE_UINT64, m);
        std::vector<double> rn = read_dsd(cg, "rn", m), rt = read_dsd(cg, "rt", m);
        for (size_t k = 0; k < m; ++k)
          if (!std::isfinite(rn[k]) || !std::isfinite(rt[k])) throw bad("a contact impulse is not finite");
        const std::vector<size_t> o = sorted_order(m, [&](size_t a, size_t b) { return key[a] < key[b]; });
        wkey.resize(m);
        wr.resize(2 * m);
        for (size_t k = 0; k < m; ++k) {
          wkey[k] = key[o[k]];
          wr[2 * k] = rn[o[k]];
          wr[2 * k + 1] = rt[o[k]];
        }
        hdr[12] = (double)m;
      }
    } catch (const std::exception &e) {
      err = e.what();
      p.clear();
    }
  }
  PetscCall(bcast_error(err, comm, rank, PETSC_ERR_FILE_READ));
  PetscCallMPI(MPI_Bcast(hdr, 16, MPI_DOUBLE, 0, comm));
  if (rs) {
    PetscCall(BcastString(comm, &why_not));
    rs->exact = hdr[15] != 0;
    rs->why_not = rs->exact ? std::string() : why_not;
    rs->memory_in = ImpulseMemory();
    rs->decomposition.clear();
  }
  if (rs && rs->exact) {
    // Every rank gets its natives in their order, its memory and its decomposition state.
    auto scatter = [&](const void *all, std::vector<int> &count, MPI_Datatype type, int unit, void *mine, int *n_mine) -> PetscErrorCode {
      PetscFunctionBeginUser;
      std::vector<int> c(size), d(size, 0);
      if (rank == 0)
        for (int q = 0; q < size; ++q) {
          c[q] = count[q] * unit;
          if (q) d[q] = d[q - 1] + c[q - 1];
        }
      int mine_n = 0;
      PetscCallMPI(MPI_Scatter(c.data(), 1, MPI_INT, &mine_n, 1, MPI_INT, 0, comm));
      *n_mine = mine_n;
      if (mine) PetscCallMPI(MPI_Scatterv(all, c.data(), d.data(), type, mine, mine_n, type, 0, comm));
      PetscFunctionReturn(0);
    };
    int nrec = 0, nmem = 0, nblob = 0;
    std::vector<int> ones;
    PetscCall(scatter(nullptr, xcount[0], MPI_DOUBLE, 1, nullptr, &nrec));
    PetscCall(scatter(nullptr, xcount[1], MPI_UINT64_T, 1, nullptr, &nmem));
    PetscCall(scatter(nullptr, xcount[2], MPI_UNSIGNED_CHAR, 1, nullptr, &nblob));
    std::vector<double> rec((size_t)nrec), mr(3 * (size_t)nmem);
    ImpulseMemory &mem = rs->memory_in;
    mem.key.resize((size_t)nmem);
    rs->decomposition.resize((size_t)nblob);
    PetscCall(scatter(xrec.data(), xcount[0], MPI_DOUBLE, 1, rec.data(), &nrec));
    PetscCall(scatter(xkey.data(), xcount[1], MPI_UINT64_T, 1, mem.key.data(), &nmem));
    PetscCall(scatter(xmem.data(), xcount[1], MPI_DOUBLE, 3, mr.data(), &nmem));
    PetscCall(scatter(xblob.data(), xcount[2], MPI_UNSIGNED_CHAR, 1, rs->decomposition.data(), &nblob));
    mem.rn.resize(mem.key.size());
    mem.rt.resize(mem.key.size());
    mem.tr.resize(mem.key.size());
    for (size_t e = 0; e < mem.key.size(); ++e) {
      mem.rn[e] = mr[3 * e];
      mem.rt[e] = mr[3 * e + 1];
      mem.tr[e] = mr[3 * e + 2];
    }
    const PetscInt nl = (PetscInt)(rec.size() / P_N);
    p.clear();
    p.resize(nl);
    for (PetscInt k = 0; k < nl; ++k) {
      unpack_particle(&rec[(size_t)k * P_N], p, k);
    }
    p.n_native = nl;
  }
  const PetscInt nw = (PetscInt)hdr[13];
  wrec.resize((size_t)nw * W_N);
  PetscCallMPI(MPI_Bcast(wrec.data(), (int)wrec.size(), MPI_DOUBLE, 0, comm));
  int nlen = (int)wnames.size();
  PetscCallMPI(MPI_Bcast(&nlen, 1, MPI_INT, 0, comm));
  wnames.resize((size_t)nlen);
  PetscCallMPI(MPI_Bcast(&wnames[0], nlen, MPI_CHAR, 0, comm));

  scene.time = hdr[0];
  scene.dt = hdr[1];
  scene.box.xlo = hdr[2]; scene.box.xhi = hdr[3]; scene.box.ylo = hdr[4]; scene.box.yhi = hdr[5];
  scene.box.periodic_x = hdr[14] != 0;
  scene.gx = hdr[6];
  scene.gy = hdr[7];
  scene.step = (PetscInt)hdr[8];
  scene.n_global = (PetscInt)hdr[11];
  scene.walls.assign((size_t)nw, Wall());
  size_t at = 0;
  for (PetscInt k = 0; k < nw; ++k) {
    const double *q = &wrec[(size_t)k * W_N];
    Wall &wl = scene.walls[k];
    wl.axis = (int)q[W_AXIS]; wl.side = (int)q[W_SIDE]; wl.pos = q[W_POS];
    wl.v_normal = q[W_VN]; wl.v_tangent = q[W_VT]; wl.mass = q[W_MASS]; wl.force = q[W_F];
    wl.mu = q[W_MU]; wl.lo = q[W_LO]; wl.hi = q[W_HI];
    const size_t end = wnames.find('\0', at);
    wl.name = wnames.substr(at, end - at);
    at = end + 1;
  }
  if (warm) {
    const PetscInt m = (PetscInt)hdr[12];
    wkey.resize((size_t)m);
    wr.resize(2 * (size_t)m);
    PetscCallMPI(MPI_Bcast(wkey.data(), (int)m, MPI_UINT64_T, 0, comm));
    PetscCallMPI(MPI_Bcast(wr.data(), 2 * (int)m, MPI_DOUBLE, 0, comm));
    warm->key = std::move(wkey);
    warm->rn.resize((size_t)m);
    warm->rt.resize((size_t)m);
    for (PetscInt k = 0; k < m; ++k) {
      warm->rn[k] = wr[2 * k];
      warm->rt[k] = wr[2 * k + 1];
    }
  }
  if (info) {
    info->index = (PetscInt)hdr[9];
    info->count = (PetscInt)hdr[10];
    info->step = scene.step;
    info->time = scene.time;
    info->n_particles = (PetscInt)hdr[11];
    info->n_contacts = (PetscInt)hdr[12];
  }
  PetscFunctionReturn(0);
}

} // namespace nscd
