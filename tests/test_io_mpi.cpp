// io on 1-4 ranks: a snapshot written from a scene split over the ranks (natives in any
// order, ghosts, foreign contact rows, a rank that owns nothing) is identical in content
// to the one written by a single rank, and a restart reads it back on every rank.
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "nscd/io/io.hpp"
#include "nscd_test.hpp"

using namespace nscd;
namespace fs = std::filesystem;

namespace {

// The whole scene, identical on every rank: disks on a jittered lattice in a box periodic
// in x with a bottom and a top wall; contacts where the gap is below 0.25.
struct Whole {
  Scene s;
  Contacts c;  // all rows owned (n_owned = size)
};

Whole make_whole()
{
  Whole w;
  Scene &s = w.s;
  s.name = "mpi-io";
  s.box = Box{0, 10, 0, 6.2, true};
  s.dt = 1e-3;
  s.time = 1.5;
  s.step = 1500;
  s.gy = -1;
  unsigned long long seed = 12345;
  auto rnd = [&]() {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(seed >> 11) / 9007199254740992.0;
  };
  const int nx = 10, ny = 6, n = nx * ny;
  for (int k = 0; k < n; ++k) {
    const int i = k % nx, j = k / nx;
    const double r = 0.4 + 0.1 * rnd();
    const double x = s.box.wrap_x(0.5 + i + 0.2 * (rnd() - 0.5) + (j % 2) * 0.5);
    const double y = 0.5 + j * 0.95 + 0.05 * (rnd() - 0.5);
    const PetscInt id = 100 + (k * 37) % n;  // ids not in lattice order
    const PetscInt a = s.p.add_disk(id, x, y, r, 1.0, rnd() - 0.5, rnd() - 0.5, rnd() - 0.5);
    s.p.theta[a] = 6 * rnd();
  }
  s.p.n_native = n;
  s.n_global = n;
  Wall bottom, top;
  bottom.pos = 0; bottom.name = "bottom";
  top.side = -1; top.pos = 6.2; top.mass = 10; top.force = -2.5; top.v_tangent = 1; top.name = "top";
  s.walls = {bottom, top};

  const Particles &p = s.p;
  for (PetscInt i = 0; i < n; ++i) {
    for (PetscInt j = i + 1; j < n; ++j) {
      const double dx = s.box.dx(p.x[j], p.x[i]), dy = p.y[j] - p.y[i], d = std::hypot(dx, dy);
      const double gap = d - p.r[i] - p.r[j];
      if (gap > 0.25) continue;
      ContactRow r{};
      r.i = (std::int32_t)i; r.j = (std::int32_t)j; r.nx = dx / d; r.ny = dy / d; r.bias = gap / s.dt;
      r.rn = rnd(); r.rt = 0.5 * (rnd() - 0.5) * r.rn;
      w.c.pp.row.push_back(r);
      w.c.pp.key.push_back(contact_key(p.gid[i], p.gid[j]));
      w.c.pp.gap.push_back(gap);
    }
    for (int k = 0; k < 2; ++k) {
      const double gap = k == 0 ? p.y[i] - p.r[i] : 6.2 - p.y[i] - p.r[i];
      if (gap > 0.25) continue;
      ContactRow r{};
      r.i = (std::int32_t)i; r.j = k; r.nx = 0; r.ny = k == 0 ? -1 : 1; r.bias = gap / s.dt;
      r.rn = rnd(); r.rt = 0.3 * (rnd() - 0.5) * r.rn;
      w.c.pw.row.push_back(r);
      w.c.pw.key.push_back(wall_contact_key(p.gid[i], k));
      w.c.pw.gap.push_back(gap);
    }
  }
  w.c.pp.n_owned = w.c.pp.size();
  w.c.pw.n_owned = w.c.pw.size();
  return w;
}

// This rank's part: natives (reversed order) then every other particle as a ghost; owned
// contact rows then the foreign ones (with impulses that must not reach the file).
void split(const Whole &w, int rank, int size, Scene *s, Contacts *c)
{
  *s = w.s;
  const Particles &all = w.s.p;
  const PetscInt n = all.size();
  const int owners = size > 2 ? size - 1 : size;  // at 3-4 ranks the last rank owns no particle
  std::vector<PetscInt> native, ghost, local(n);
  for (PetscInt k = n - 1; k >= 0; --k) (all.gid[k] % owners == rank ? native : ghost).push_back(k);
  s->p.clear();
  s->p.resize(n);
  PetscInt at = 0;
  for (PetscInt k : native) { s->p.copy(at, all, k); local[k] = at++; }
  for (PetscInt k : ghost) { s->p.copy(at, all, k); local[k] = at++; }
  s->p.n_native = (PetscInt)native.size();
  c->clear();
  auto part = [&](const ContactList &from, ContactList &to, bool wall) {
    for (int pass = 0; pass < 2; ++pass) {  // owned rows first, then the foreign ones
      for (PetscInt a = 0; a < from.size(); ++a) {
        const bool mine = (a * 7) % size == rank;
        if (mine != (pass == 0)) continue;
        ContactRow r = from.row[a];
        r.i = (std::int32_t)local[r.i];
        if (!wall) r.j = (std::int32_t)local[r.j];
        if (!mine) r.rn = r.rt = 999;
        to.row.push_back(r);
        to.key.push_back(from.key[a]);
        to.gap.push_back(from.gap[a]);
      }
      if (pass == 0) to.n_owned = to.size();
    }
  };
  part(w.c.pp, c->pp, false);
  part(w.c.pw, c->pw, true);
}

// ---- byte-for-byte comparison of two HDF5 files ----
std::vector<std::string> children(hid_t g)
{
  std::vector<std::string> names;
  H5G_info_t gi;
  if (H5Gget_info(g, &gi) < 0) return names;
  for (hsize_t k = 0; k < gi.nlinks; ++k) {
    char buf[256] = {0};
    H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, buf, sizeof buf, H5P_DEFAULT);
    names.push_back(buf);
  }
  return names;
}
herr_t attr_name(hid_t, const char *name, const H5A_info_t *, void *data)
{
  static_cast<std::vector<std::string> *>(data)->push_back(name);
  return 0;
}
std::vector<char> attr_bytes(hid_t obj, const std::string &name, hid_t *type_out)
{
  hid_t a = H5Aopen(obj, name.c_str(), H5P_DEFAULT);
  hid_t t = H5Aget_type(a), sp = H5Aget_space(a);
  std::vector<char> b((size_t)H5Sget_simple_extent_npoints(sp) * H5Tget_size(t));
  H5Aread(a, t, b.data());
  *type_out = t;
  H5Sclose(sp);
  H5Aclose(a);
  return b;
}
void compare(hid_t fa, hid_t fb, const std::string &path, std::vector<std::string> &diff, int &n_datasets)
{
  hid_t a = H5Oopen(fa, path.c_str(), H5P_DEFAULT), b = H5Oopen(fb, path.c_str(), H5P_DEFAULT);
  if (a < 0 || b < 0) {
    diff.push_back(path + ": missing");
    if (a >= 0) H5Oclose(a);
    if (b >= 0) H5Oclose(b);
    return;
  }
  std::vector<std::string> na, nb;
  hsize_t ia = 0, ib = 0;
  H5Aiterate2(a, H5_INDEX_NAME, H5_ITER_INC, &ia, attr_name, &na);
  H5Aiterate2(b, H5_INDEX_NAME, H5_ITER_INC, &ib, attr_name, &nb);
  if (na != nb) diff.push_back(path + ": attribute names differ");
  else
    for (const std::string &n : na) {
      hid_t ta, tb;
      const std::vector<char> va = attr_bytes(a, n, &ta), vb = attr_bytes(b, n, &tb);
      if (H5Tequal(ta, tb) <= 0 || va != vb) diff.push_back(path + "@" + n + ": differs");
      H5Tclose(ta);
      H5Tclose(tb);
    }
  const H5I_type_t kind = H5Iget_type(a);
  if (kind != H5Iget_type(b)) diff.push_back(path + ": kind differs");
  else if (kind == H5I_GROUP) {
    const std::vector<std::string> ca = children(a), cb = children(b);
    if (ca != cb) diff.push_back(path + ": members differ");
    else
      for (const std::string &c : ca) compare(fa, fb, (path == "/" ? "" : path) + "/" + c, diff, n_datasets);
  } else if (kind == H5I_DATASET) {
    ++n_datasets;
    hid_t ta = H5Dget_type(a), tb = H5Dget_type(b), sa = H5Dget_space(a), sb = H5Dget_space(b);
    hsize_t da[4] = {0}, db[4] = {0};
    const int ra = H5Sget_simple_extent_dims(sa, da, nullptr), rb = H5Sget_simple_extent_dims(sb, db, nullptr);
    if (H5Tequal(ta, tb) <= 0 || ra != rb || std::memcmp(da, db, sizeof da) != 0) {
      diff.push_back(path + ": type or shape differs");
    } else {
      const size_t bytes = (size_t)H5Sget_simple_extent_npoints(sa) * H5Tget_size(ta);
      std::vector<char> va(bytes), vb(bytes);
      if (bytes) {
        H5Dread(a, ta, H5S_ALL, H5S_ALL, H5P_DEFAULT, va.data());
        H5Dread(b, tb, H5S_ALL, H5S_ALL, H5P_DEFAULT, vb.data());
      }
      if (va != vb) diff.push_back(path + ": values differ");
    }
    H5Tclose(ta); H5Tclose(tb); H5Sclose(sa); H5Sclose(sb);
  }
  H5Oclose(a);
  H5Oclose(b);
}

std::string slurp(const std::string &path)
{
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

PetscErrorCode write_series(const std::string &base, const Scene &s0, const Contacts &c0, MPI_Comm comm)
{
  SnapshotWriter w;
  PetscFunctionBeginUser;
  PetscCall(w.open(base, comm));
  PetscCall(w.write(s0, c0, comm));
  Scene s1 = s0;
  s1.time += 0.25;
  s1.step += 250;
  for (double &x : s1.p.vx) x *= -1;
  PetscCall(w.write(s1, c0, comm));
  PetscCall(w.close());
  PetscFunctionReturn(0);
}

} // namespace

TEST(IoMpi, SplitSceneWritesTheSameFile)
{
  PetscMPIInt rank, size;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  MPI_Comm_size(PETSC_COMM_WORLD, &size);
  const char *bin = std::getenv("NSCD_BINARY_DIR");
  const fs::path dir = fs::path(bin ? bin : fs::temp_directory_path().string()) / "test_io_out" /
                       ("mpi_np" + std::to_string(size));
  if (rank == 0) {
    fs::remove_all(dir);
    fs::create_directories(dir / "ref");
    fs::create_directories(dir / "par");
  }
  MPI_Barrier(PETSC_COMM_WORLD);
  const Whole w = make_whole();
  ASSERT_GT(w.c.pp.size(), 50);
  ASSERT_GT(w.c.pw.size(), 5);

  // the reference: rank 0 alone
  int ok = 1;
  if (rank == 0) ok = write_series((dir / "ref" / "snap").string(), w.s, w.c, PETSC_COMM_SELF) == 0;
  ASSERT_TRUE(nscd_test::all_ranks(ok == 1));

  // the split scene over all ranks
  Scene s;
  Contacts c;
  split(w, rank, size, &s, &c);
  PetscInt n_native = s.p.n_native, total = 0;
  MPI_Allreduce(&n_native, &total, 1, MPIU_INT, MPI_SUM, PETSC_COMM_WORLD);
  ASSERT_EQ(total, w.s.p.size());
  const PetscErrorCode e = write_series((dir / "par" / "snap").string(), s, c, PETSC_COMM_WORLD);
  ASSERT_TRUE(nscd_test::all_ranks(e == 0));

  std::vector<std::string> diff;
  int n_datasets = 0;
  if (rank == 0) {
    hid_t fa = H5Fopen((dir / "ref" / "snap.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    hid_t fb = H5Fopen((dir / "par" / "snap.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    if (fa < 0 || fb < 0) diff.push_back("cannot open the files");
    else compare(fa, fb, "/", diff, n_datasets);
    if (fa >= 0) H5Fclose(fa);
    if (fb >= 0) H5Fclose(fb);
    if (slurp((dir / "ref" / "snap.xdmf").string()) != slurp((dir / "par" / "snap.xdmf").string()))
      diff.push_back("the XDMF files differ");
  }
  std::string all;
  for (const std::string &d : diff) all += d + "\n";
  EXPECT_TRUE(nscd_test::all_ranks(diff.empty())) << all;
  if (rank == 0) EXPECT_EQ(n_datasets, 2 * (12 + 11 + 12)) << "datasets compared";  // particles (with external_force), contacts, walls

  // the check can fail: one changed impulse is found
  if (rank == 0) {
    Contacts c2 = w.c;
    c2.pp.row[3].rn += 1e-12;
    EXPECT_EQ(write_series((dir / "ref" / "other").string(), w.s, c2, PETSC_COMM_SELF), 0);
    hid_t fa = H5Fopen((dir / "ref" / "other.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    hid_t fb = H5Fopen((dir / "par" / "snap.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    std::vector<std::string> d2;
    int nd = 0;
    compare(fa, fb, "/", d2, nd);
    H5Fclose(fa);
    H5Fclose(fb);
    // rn and fn (and force, and a wall's contact force if it is a wall row) in both snapshots
    EXPECT_GE(d2.size(), 4u);
  }

  // restart on every rank: rank 0 holds all particles; walls, time and impulses everywhere
  Scene r;
  WarmStart warm;
  SnapshotInfo info;
  ASSERT_TRUE(nscd_test::all_ranks(
      read_snapshot((dir / "par" / "snap.h5").string(), 0, r, PETSC_COMM_WORLD, &warm, &info) == 0));
  bool good = r.walls.size() == 2 && r.walls[1].name == "top" && r.walls[1].mass == 10 &&
              r.walls[1].force == -2.5 && r.time == 1.5 && r.step == 1500 && r.n_global == w.s.p.size() &&
              info.count == 2 && warm.size() == w.c.pp.size() + w.c.pw.size();
  good = good && (rank == 0 ? r.p.n_native == w.s.p.size() && r.p.size() == w.s.p.size()
                            : r.p.n_native == 0 && r.p.size() == 0);
  for (PetscInt a = 0; good && a < w.c.pp.size(); ++a) {
    double rn = -1, rt = -1;
    good = warm.find(w.c.pp.key[a], &rn, &rt) && rn == w.c.pp.row[a].rn && rt == w.c.pp.row[a].rt;
  }
  if (rank == 0)
    for (PetscInt k = 1; good && k < r.p.size(); ++k) good = r.p.gid[k - 1] < r.p.gid[k];
  NSCD_EXPECT_ALL(good);
}
