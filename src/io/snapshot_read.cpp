// Reading a snapshot back (io.hpp, read_snapshot): rank 0 reads and checks every dataset
// (ids, finite values, walls against the scene, restart data) before anything is used,
// then broadcasts; also the warm start from a snapshot's contact impulses.
#include "snapshot_hdf5.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace nscd {

using namespace snapshot_impl;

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
  RestartRead xr;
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
      auto bad = [&](const std::string &why) { return bad_snapshot(where, why); };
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
        if (read_restart_group(g, size, rs->partition, p, n, where, &xr, &why_not)) hdr[15] = 1;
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
  // Every rank gets its natives in their order, its memory and its decomposition state.
  if (rs && rs->exact) PetscCall(scatter_restart(xr, comm, rank, size, rs, p));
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
