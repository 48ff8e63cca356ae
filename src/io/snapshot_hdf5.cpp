// HDF5 helpers of the snapshot code (snapshot_hdf5.hpp): identifiers, datasets and
// attributes, the error text, the particle record's datasets; and the MPI error broadcast.
#include "snapshot_hdf5.hpp"

#include <algorithm>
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

namespace snapshot_impl {

std::string h5_fail(const std::string &what)
{
  const std::string why = hdf5_error_text();
  return "HDF5: cannot " + what + (why.empty() ? "" : " (" + why + ")");
}

void check(herr_t e, const std::string &what)
{
  if (e < 0) throw std::runtime_error(h5_fail(what));
}

PendingWrites *g_pending = nullptr;

Hid make_group(hid_t parent, const std::string &name)
{
  if (g_pending && g_pending->fill) return Hid(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), "open group " + name);
  return Hid(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             "create group " + name);
}

// The dataset `name` of shape (n) (cols = 0) or (n, cols): created (the first pass of a
// pending write allocates its space at once), or opened in the second pass, which writes
// the data. *write_now: whether the data are to be written now.
Hid create_ds(hid_t g, const char *name, hid_t type, hsize_t n, hsize_t cols, bool *write_now)
{
  if (g_pending && g_pending->fill) {  // the second pass: the dataset exists, allocated
    *write_now = true;
    return Hid(H5Dopen2(g, name, H5P_DEFAULT), std::string("open dataset ") + name);
  }
  *write_now = !g_pending;  // the first pass: the data come in the second
  hsize_t dims[2] = {n, cols};
  Hid space(H5Screate_simple(cols ? 2 : 1, dims, nullptr), "create dataspace");
  Hid dcpl(H5Pcreate(H5P_DATASET_CREATE), "create a dataset property list");
  if (g_pending) {
    check(H5Pset_alloc_time(dcpl, H5D_ALLOC_TIME_EARLY), "set the allocation time");
    check(H5Pset_fill_time(dcpl, H5D_FILL_TIME_NEVER), "set the fill time");
  }
  return Hid(H5Dcreate2(g, name, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), std::string("create dataset ") + name);
}

// Rows k0 .. k1 - 1 of dataset ds (width cols, or 1) from contiguous buf.
void write_rows(hid_t ds, hid_t type, hsize_t k0, hsize_t k1, hsize_t cols, const void *buf)
{
  const int rank = cols ? 2 : 1;
  const hsize_t start[2] = {k0, 0}, count[2] = {k1 - k0, cols};
  Hid file_space(H5Dget_space(ds), "get dataspace");
  check(H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start, nullptr, count, nullptr), "select rows");
  Hid mem_space(H5Screate_simple(rank, count, nullptr), "create dataspace");
  check(H5Dwrite(ds, type, mem_space, file_space, H5P_DEFAULT, buf), "write rows");
}

// A dataset of shape (n) (cols = 0) or (n, cols) written from contiguous data.
void write_ds(hid_t g, const char *name, hid_t type, const void *data, hsize_t n, hsize_t cols)
{
  bool now = false;
  Hid ds = create_ds(g, name, type, n, cols, &now);
  if (!now || !(n > 0 && data)) return;
  check(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), std::string("write ") + name);
}
void write_ds(hid_t g, const char *name, const std::vector<double> &v, hsize_t cols)
{
  write_ds(g, name, H5T_NATIVE_DOUBLE, v.data(), cols ? v.size() / cols : v.size(), cols);
}

void write_attr(hid_t obj, const char *name, hid_t type, const void *data, hsize_t n)
{
  if (g_pending && g_pending->fill) return;  // written in the first pass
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
  if (g_pending && g_pending->fill) return;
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

std::vector<double> read_dsd(hid_t g, const char *name, hsize_t n, hsize_t cols)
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

// Broadcasts rank 0's error text; every rank returns an error when it is not empty.
PetscErrorCode bcast_error(const std::string &err, MPI_Comm comm, int rank, PetscErrorCode code)
{
  PetscFunctionBeginUser;
  int len = (int)err.size();
  PetscCallMPI(MPI_Bcast(&len, 1, MPI_INT, 0, comm));
  if (len > 0) {
    SETERRQ(comm, code, "%s", rank == 0 ? err.c_str() : "I/O error on rank 0");
  }
  PetscFunctionReturn(0);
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

} // namespace snapshot_impl
} // namespace nscd
