// Private to src/io: what the parts of the snapshot code (io.hpp) share. One file each:
//   snapshot_hdf5.cpp     HDF5 helpers (identifiers, datasets, attributes, errors), the
//                         per-particle record and its datasets
//   snapshot_write.cpp    SnapshotWriter: the groups of one snapshot, the crash-safe append,
//                         the XDMF index
//   snapshot_read.cpp     read_snapshot with the validation of a loaded snapshot, warm start
//   snapshot_restart.cpp  the "restart" group: gathered, written, read back and scattered
// Everything is gathered to rank 0 (MPI_Gatherv) and written with the serial HDF5 C API
// from there: simple, robust, independent of the rank count (sorted by id / key), and
// fast enough up to ~1e6 disks. Rank 0's HDF5 errors are broadcast so that every rank
// returns the same error code from a collective call.
#pragma once
#include "nscd/io/io.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace nscd {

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

namespace snapshot_impl {

constexpr const char *kFormat = "nscd-snapshot-1";

// "HDF5: cannot <what> (<HDF5's innermost error>)".
std::string h5_fail(const std::string &what);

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

void check(herr_t e, const std::string &what);
Hid make_group(hid_t parent, const std::string &name);

// Writes of dataset contents put off until the file has room for them (append_group), in
// two passes over the same writer code: the first (fill false) creates the groups,
// attributes and datasets with their space allocated at once and no data; the second
// (fill true) opens them and writes the data, one dataset at a time (no copy of the whole
// snapshot is held: at 10^6 disks that copy was ~0.5 GB on rank 0).
struct PendingWrites {
  bool fill = false;
};
extern PendingWrites *g_pending;  // rank 0, set while append_group builds a snapshot

// A dataset of shape (n) (cols = 0) or (n, cols) written from contiguous data.
void write_ds(hid_t g, const char *name, hid_t type, const void *data, hsize_t n, hsize_t cols = 0);
void write_ds(hid_t g, const char *name, const std::vector<double> &v, hsize_t cols = 0);

// The same dataset written in blocks of rows through one small buffer, for the large
// per-particle and per-contact datasets (no array of the whole dataset is ever built):
// fill(k0, k1, buf) writes rows k0 .. k1 - 1 (width = cols, or 1) into buf, zeroed before
// each call. In the first pass of a pending write only the dataset is created: fill is
// not called then.
Hid create_ds(hid_t g, const char *name, hid_t type, hsize_t n, hsize_t cols, bool *write_now);
void write_rows(hid_t ds, hid_t type, hsize_t k0, hsize_t k1, hsize_t cols, const void *buf);
template <class T, class Fill>
void write_ds_blocks(hid_t g, const char *name, hid_t type, hsize_t n, hsize_t cols, Fill &&fill)
{
  bool now = false;
  Hid ds = create_ds(g, name, type, n, cols, &now);
  if (!now || n == 0) return;
  const hsize_t w = cols ? cols : 1, block = std::min<hsize_t>(n, (hsize_t)1 << 15);
  std::vector<T> buf((size_t)(block * w));
  for (hsize_t k0 = 0; k0 < n; k0 += block) {
    const hsize_t k1 = std::min(n, k0 + block);
    std::fill(buf.begin(), buf.end(), T());
    fill((size_t)k0, (size_t)k1, buf.data());
    write_rows(ds, type, k0, k1, cols, buf.data());
  }
}
void write_attr(hid_t obj, const char *name, hid_t type, const void *data, hsize_t n);
void write_attr(hid_t obj, const char *name, double v);
void write_attr_i(hid_t obj, const char *name, std::int64_t v);
void write_attr(hid_t obj, const char *name, const std::string &s);

bool has_attr(hid_t obj, const char *name);
bool has_link(hid_t g, const char *name);
std::vector<double> read_attr_d(hid_t obj, const char *name);
double read_attr1(hid_t obj, const char *name, double dflt);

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
std::vector<double> read_dsd(hid_t g, const char *name, hsize_t n, hsize_t cols = 0);
hsize_t ds_rows(hid_t g, const char *name);

// Names of the snapshot groups, ascending (zero-padded, so name order = write order).
std::vector<std::string> snapshot_names(hid_t file);
Hid open_file(const std::string &path, unsigned flags);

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
// The same, consuming `local` (left empty): on one rank it is moved, not copied, and on
// more it is freed at once, so rank 0 never holds a local and a gathered copy of more
// than one array (at 10^6 disks on one rank the copies were ~0.4 GB).
template <class T>
PetscErrorCode gatherv_consume(std::vector<T> &local, MPI_Datatype type, MPI_Comm comm, int rank, std::vector<T> *all)
{
  PetscMPIInt size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  if (size == 1) {
    all->swap(local);
  } else {
    PetscCall(gatherv(local, type, comm, rank, all));
  }
  std::vector<T>().swap(local);
  PetscFunctionReturn(0);
}

// Broadcasts rank 0's error text; every rank returns an error when it is not empty.
PetscErrorCode bcast_error(const std::string &err, MPI_Comm comm, int rank, PetscErrorCode code = PETSC_ERR_FILE_UNEXPECTED);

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
std::vector<std::pair<std::string, int>> particle_datasets();

template <class Less>
std::vector<size_t> sorted_order(size_t n, Less less)
{
  std::vector<size_t> o(n);
  std::iota(o.begin(), o.end(), 0);
  std::stable_sort(o.begin(), o.end(), less);
  return o;
}

// "<where>: <why>", the error of a damaged snapshot.
inline std::runtime_error bad_snapshot(const std::string &where, const std::string &why)
{
  return std::runtime_error(where + ": " + why);
}

// ---- The restart group (snapshot_restart.cpp) -----------------------------------------

// Collective: every rank's restart state gathered to rank 0 (pall: the gathered particle
// records, rank 0 only).
PetscErrorCode gather_restart(const RestartState &rs, PetscInt n_native, const std::vector<double> &pall, MPI_Comm comm,
                              int rank, RestartGathered *rg);
// Rank 0: writes the group "restart" into snapshot group g.
void write_restart_group(hid_t g, const RestartGathered &rg);

// Rank 0: the exact restart read from a snapshot, every rank's share in rank order.
struct RestartRead {
  std::vector<double> rec, mem;       // particle records (memory order), impulses (rn, rt, tr)
  std::vector<std::uint64_t> key;     // warm-start memory keys
  std::vector<unsigned char> blob;    // decomposition states
  std::vector<int> count[3];          // per rank: record values, memory entries, state bytes
};
// Rank 0: reads and checks the restart group of snapshot g (where: the snapshot's name in
// messages) for `size` ranks and `partition`; p holds the snapshot's n particles sorted by
// id. True when the restart can be exact; else *why_not says why. Throws on damaged data.
bool read_restart_group(hid_t g, int size, const std::string &partition, const Particles &p, size_t n,
                        const std::string &where, RestartRead *x, std::string *why_not);
// Collective: scatters rank 0's RestartRead, each rank's natives into p and its memory and
// decomposition state into rs.
PetscErrorCode scatter_restart(const RestartRead &x, MPI_Comm comm, int rank, int size, RestartState *rs, Particles &p);

} // namespace snapshot_impl
} // namespace nscd
