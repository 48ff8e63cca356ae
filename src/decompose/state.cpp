// The decomposition state of an exact restart (io.hpp, RestartState): the grid, the ORB
// cuts or strips and the graph partition bookkeeping as plain bytes, so that a run
// restarted on as many ranks continues bit for bit.
#include "distributed_impl.hpp"

#include <algorithm>
#include <cstring>
#include <type_traits>

namespace nscd {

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

// A saved state: this rank's natives stay as they are (in their order); the grid, the
// partitioner and the graph bookkeeping are those of the saved run.
PetscErrorCode Distributed::Impl::restore_state(const std::vector<unsigned char> &state, const DecomposeOptions &o,
                                                PetscInt n_native, bool replicated)
{
  PetscFunctionBeginUser;
  StateIn in{state};
  const std::int64_t version = in.get<std::int64_t>();
  const std::vector<char> type = in.get_vec<char>();
  const std::int64_t np = in.get<std::int64_t>(), have = in.get<std::int64_t>();
  CellGrid G;
  G.x0 = in.get<double>(); G.y0 = in.get<double>(); G.ax = in.get<double>(); G.ay = in.get<double>();
  G.ncx = (PetscInt)in.get<std::int64_t>(); G.ncy = (PetscInt)in.get<std::int64_t>();
  const std::vector<double> shares = in.get_vec<double>();
  const std::int64_t axis = in.get<std::int64_t>();
  const std::vector<std::int64_t> lines = in.get_vec<std::int64_t>();
  const double saved_p0 = in.get<double>();
  const std::int64_t last = in.get<std::int64_t>();
  std::vector<std::uint64_t> exc = in.get_vec<std::uint64_t>();
  std::vector<int> pend = in.get_vec<int>();
  const std::int64_t nreb = in.get<std::int64_t>(), nrep = in.get<std::int64_t>();
  const bool good = in.ok && in.at == state.size() && version == kStateVersion && np == size &&
                    std::string(type.begin(), type.end()) == o.type && G.ncx >= 1 && G.ncy >= 1 &&
                    (!orb || shares.size() == OrbTree(G, size).nodes().size()) &&
                    (!strips || (PetscInt)lines.size() == size + 1) &&
                    (pend.empty() || (PetscInt)pend.size() == n_native);
  int lgood = good ? 1 : 0, ggood = 0;
  PetscCallMPI(MPI_Allreduce(&lgood, &ggood, 1, MPI_INT, MPI_MIN, comm));
  PetscCheck(ggood, comm, PETSC_ERR_ARG_WRONG,
             "Distributed setup: the saved decomposition state does not match -cd_partition_type %s on %d ranks (or is damaged)",
             o.type.c_str(), size);
  PetscCheck(!replicated || size == 1, comm, PETSC_ERR_ARG_WRONG, "Distributed setup: a saved state needs each rank's share");
  D.grid_ = G;
  have_grid = have != 0;
  if (orb) orb->restore(D.grid_, size, shares);
  if (strips) {
    std::vector<PetscInt> l(lines.begin(), lines.end());
    strips->restore(Strips::from_lines(D.grid_, (int)axis, l));
  }
  p0 = saved_p0;
  last_partition_step = (PetscInt)last;
  exceptions.swap(exc);
  pending_dest.swap(pend);
  D.stats_.n_rebalance = (PetscInt)nreb;
  D.stats_.n_repartition = (PetscInt)nrep;
  PetscFunctionReturn(0);
}

} // namespace nscd
