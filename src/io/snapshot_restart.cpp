// The "restart" group of a snapshot (io.hpp, RestartState): what an exact restart on as
// many ranks needs beyond the particles, walls and contacts (every rank's order of its
// natives, warm-start memory and decomposition state). Gathered to rank 0 and written by
// the writer; read back, checked and scattered to the ranks by read_snapshot.
#include "snapshot_hdf5.hpp"

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

namespace nscd {
namespace snapshot_impl {

// The restart state: the gathered particles are in rank order and, within a rank, in
// memory order; with the counts per rank that is the order of every rank's natives.
PetscErrorCode gather_restart(const RestartState &rs, PetscInt n_native, const std::vector<double> &pall, MPI_Comm comm,
                              int rank, RestartGathered *rg)
{
  PetscFunctionBeginUser;
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  rg->partition = rs.partition;
  const std::int64_t counts[3] = {(std::int64_t)n_native, rs.memory ? (std::int64_t)rs.memory->key.size() : 0,
                                  (std::int64_t)rs.decomposition.size()};
  std::vector<std::int64_t> all(rank == 0 ? 3 * (size_t)size : 0);
  PetscCallMPI(MPI_Gather(counts, 3, MPI_INT64_T, all.data(), 3, MPI_INT64_T, 0, comm));
  for (PetscMPIInt r = 0; r < size && rank == 0; ++r) {
    rg->rank_count.push_back(all[3 * r]);
    rg->mem_count.push_back(all[3 * r + 1]);
    rg->blob_count.push_back(all[3 * r + 2]);
  }
  if (rank == 0)
    for (size_t k = 0; k < pall.size() / P_N; ++k) rg->order.push_back((std::int64_t)pall[k * P_N + P_ID]);
  std::vector<std::uint64_t> mk;
  std::vector<double> mr;
  if (rs.memory) {
    const ImpulseMemory &m = *rs.memory;
    mk = m.key;
    constexpr int F = kMemoryFieldCount;
    mr.resize(F * m.key.size());
    for (size_t e = 0; e < m.key.size(); ++e)
      for (int f = 0; f < F; ++f) {
        const std::vector<double> &v = m.*kMemoryFields[f].mem;
        mr[F * e + f] = e < v.size() ? v[e] : 0.0;
      }
  }
  PetscCall(gatherv(mk, MPI_UINT64_T, comm, rank, &rg->mem_key));
  PetscCall(gatherv(mr, MPI_DOUBLE, comm, rank, &rg->mem_r));
  PetscCall(gatherv(rs.decomposition, MPI_UNSIGNED_CHAR, comm, rank, &rg->blob));
  PetscFunctionReturn(0);
}

void write_restart_group(hid_t g, const RestartGathered &rg)
{
  Hid rg_g = make_group(g, "restart");
  write_attr_i(rg_g, "ranks", (std::int64_t)rg.rank_count.size());
  write_attr(rg_g, "partition", rg.partition);
  write_ds(rg_g, "order", H5T_NATIVE_INT64, rg.order.data(), rg.order.size());
  write_ds(rg_g, "rank_count", H5T_NATIVE_INT64, rg.rank_count.data(), rg.rank_count.size());
  write_ds(rg_g, "memory_key", H5T_NATIVE_UINT64, rg.mem_key.data(), rg.mem_key.size());
  write_ds(rg_g, "memory_impulse", rg.mem_r, kMemoryFieldCount);
  write_ds(rg_g, "memory_count", H5T_NATIVE_INT64, rg.mem_count.data(), rg.mem_count.size());
  write_ds(rg_g, "decomposition", H5T_NATIVE_UCHAR, rg.blob.data(), rg.blob.size());
  write_ds(rg_g, "decomposition_count", H5T_NATIVE_INT64, rg.blob_count.data(), rg.blob_count.size());
}

// Rank 0: the restart group of snapshot g, checked against the particles read from it.
bool read_restart_group(hid_t g, int size, const std::string &partition, const Particles &p, size_t n,
                        const std::string &where, RestartRead *x, std::string *why_not)
{
  auto bad = [&](const std::string &why) { return bad_snapshot(where, why); };
  if (!has_link(g, "restart")) {
    *why_not = "the snapshot has no restart data";
    return false;
  }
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
  if (ranks != size) {
    *why_not = "it was written on " + std::to_string(ranks) + " rank(s)";
    return false;
  }
  if (part != partition) {
    *why_not = "it was written with partition " + part;
    return false;
  }
  const hsize_t nr = (hsize_t)size;
  std::vector<std::int64_t> ord = read_ds<std::int64_t>(rg, "order", H5T_NATIVE_INT64, n);
  std::vector<std::int64_t> rc = read_ds<std::int64_t>(rg, "rank_count", H5T_NATIVE_INT64, nr);
  std::vector<std::int64_t> mc = read_ds<std::int64_t>(rg, "memory_count", H5T_NATIVE_INT64, nr);
  std::vector<std::int64_t> bc = read_ds<std::int64_t>(rg, "decomposition_count", H5T_NATIVE_INT64, nr);
  const hsize_t nm = ds_rows(rg, "memory_key");
  x->key = read_ds<std::uint64_t>(rg, "memory_key", H5T_NATIVE_UINT64, nm);
  x->mem = read_dsd(rg, "memory_impulse", nm, kMemoryFieldCount);
  x->blob = read_ds<unsigned char>(rg, "decomposition", H5T_NATIVE_UCHAR, ds_rows(rg, "decomposition"));
  long long sn = 0, sm = 0, sb = 0;
  for (int q = 0; q < size; ++q) {
    if (rc[q] < 0 || mc[q] < 0 || bc[q] < 0) throw bad("restart: negative count");
    sn += rc[q]; sm += mc[q]; sb += bc[q];
    x->count[0].push_back((int)rc[q] * P_N);
    x->count[1].push_back((int)mc[q]);
    x->count[2].push_back((int)bc[q]);
  }
  if (sn != (long long)n || sm != (long long)nm || sb != (long long)x->blob.size())
    throw bad("restart: the per-rank counts do not add up");
  for (double q : x->mem)
    if (!std::isfinite(q)) throw bad("restart: a non-finite warm-start impulse");
  // order: every id once (p is sorted by id)
  std::vector<char> seen(n, 0);
  x->rec.resize(n * P_N);
  for (size_t k = 0; k < n; ++k) {
    auto it = std::lower_bound(p.gid.begin(), p.gid.begin() + (PetscInt)n, (PetscInt)ord[k]);
    if (ord[k] < 0 || ord[k] > (std::int64_t)INT32_MAX || it == p.gid.begin() + (PetscInt)n || *it != (PetscInt)ord[k] ||
        seen[it - p.gid.begin()])
      throw bad("restart: order is not a permutation of the particle ids");
    const PetscInt i = (PetscInt)(it - p.gid.begin());
    seen[i] = 1;
    pack_particle(p, i, &x->rec[k * P_N]);
  }
  return true;
}

PetscErrorCode scatter_restart(const RestartRead &x, MPI_Comm comm, int rank, int size, RestartState *rs, Particles &p)
{
  PetscFunctionBeginUser;
  // Every rank gets its natives in their order, its memory and its decomposition state.
  auto scatter = [&](const void *all, const std::vector<int> &count, MPI_Datatype type, int unit, void *mine, int *n_mine) -> PetscErrorCode {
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
  PetscCall(scatter(nullptr, x.count[0], MPI_DOUBLE, 1, nullptr, &nrec));
  PetscCall(scatter(nullptr, x.count[1], MPI_UINT64_T, 1, nullptr, &nmem));
  PetscCall(scatter(nullptr, x.count[2], MPI_UNSIGNED_CHAR, 1, nullptr, &nblob));
  std::vector<double> rec((size_t)nrec), mr(kMemoryFieldCount * (size_t)nmem);
  ImpulseMemory &mem = rs->memory_in;
  mem.key.resize((size_t)nmem);
  rs->decomposition.resize((size_t)nblob);
  PetscCall(scatter(x.rec.data(), x.count[0], MPI_DOUBLE, 1, rec.data(), &nrec));
  PetscCall(scatter(x.key.data(), x.count[1], MPI_UINT64_T, 1, mem.key.data(), &nmem));
  PetscCall(scatter(x.mem.data(), x.count[1], MPI_DOUBLE, kMemoryFieldCount, mr.data(), &nmem));
  PetscCall(scatter(x.blob.data(), x.count[2], MPI_UNSIGNED_CHAR, 1, rs->decomposition.data(), &nblob));
  mem.resize(mem.key.size());
  for (size_t e = 0; e < mem.key.size(); ++e)
    for (int f = 0; f < kMemoryFieldCount; ++f) (mem.*kMemoryFields[f].mem)[e] = mr[kMemoryFieldCount * e + f];
  const PetscInt nl = (PetscInt)(rec.size() / P_N);
  p.clear();
  p.resize(nl);
  for (PetscInt k = 0; k < nl; ++k) {
    unpack_particle(&rec[(size_t)k * P_N], p, k);
  }
  p.n_native = nl;
  PetscFunctionReturn(0);
}

} // namespace snapshot_impl
} // namespace nscd
