// io: HDF5 snapshots + XDMF, restart, CSV and JSON (include/nscd/io.hpp).
// One rank; the rank-count independence of the files is in test_io_mpi.cpp.
#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "nscd/io/io.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

using namespace nscd;
namespace fs = std::filesystem;

namespace {

std::string tmp_dir(const std::string &name)
{
  const char *b = std::getenv("NSCD_BINARY_DIR");
  fs::path d = fs::path(b ? b : fs::temp_directory_path().string()) / "test_io_out" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

std::string slurp(const std::string &path)
{
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// ---- reading HDF5 back with the plain C API ----
struct H5File {
  hid_t id;
  explicit H5File(const std::string &p) { id = H5Fopen(p.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT); }
  ~H5File()
  {
    if (id >= 0) H5Fclose(id);
  }
};
std::vector<hsize_t> dims_of(hid_t f, const std::string &path)
{
  hid_t ds = H5Dopen2(f, path.c_str(), H5P_DEFAULT);
  if (ds < 0) return {};
  hid_t sp = H5Dget_space(ds);
  std::vector<hsize_t> d((size_t)H5Sget_simple_extent_ndims(sp));
  H5Sget_simple_extent_dims(sp, d.data(), nullptr);
  H5Sclose(sp);
  H5Dclose(ds);
  return d;
}
template <class T>
std::vector<T> read(hid_t f, const std::string &path, hid_t memtype)
{
  hid_t ds = H5Dopen2(f, path.c_str(), H5P_DEFAULT);
  if (ds < 0) return {};
  hid_t sp = H5Dget_space(ds);
  std::vector<T> v((size_t)H5Sget_simple_extent_npoints(sp));
  if (!v.empty()) H5Dread(ds, memtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Sclose(sp);
  H5Dclose(ds);
  return v;
}
std::vector<double> rd(hid_t f, const std::string &p) { return read<double>(f, p, H5T_NATIVE_DOUBLE); }
std::vector<double> attr(hid_t f, const std::string &obj, const char *name)
{
  hid_t a = H5Aopen_by_name(f, obj.c_str(), name, H5P_DEFAULT, H5P_DEFAULT);
  if (a < 0) return {};
  hid_t sp = H5Aget_space(a);
  std::vector<double> v((size_t)H5Sget_simple_extent_npoints(sp));
  H5Aread(a, H5T_NATIVE_DOUBLE, v.data());
  H5Sclose(sp);
  H5Aclose(a);
  return v;
}

// ---- the hand-built scene: 3 disks (local order not by id), periodic x, two walls ----
struct TestScene {
  Scene s;
  Contacts c;
  PetscInt i5, i10, i20;  // local indices of the disks with ids 5, 10, 20
};

TestScene make_scene()
{
  TestScene t;
  Scene &s = t.s;
  s.name = "io-test";
  s.box = Box{0, 4, 0, 3, true};
  s.dt = 2e-3;
  s.time = 0.125;
  s.step = 62;
  s.gx = 0.0;
  s.gy = -9.81;
  t.i20 = s.p.add_disk(20, 1.5, 0.52, 0.5, 1.0, 0.1, -0.2, 0.3);
  t.i5 = s.p.add_disk(5, 3.6, 0.6, 0.45, 1.0, -1.0, 0.5, -2.0);
  t.i10 = s.p.add_disk(10, 0.5, 0.5, 0.5, 1.0, 0.25, 0.0, 1.5);
  s.p.theta[t.i5] = 0.7;
  s.p.theta[t.i10] = -0.2;
  s.p.inv_m[t.i10] = 0;  // an immobile disk keeps inv_m = 0 through a restart
  s.p.inv_I[t.i10] = 0;
  s.p.n_native = 3;
  s.n_global = 3;
  Wall bottom;
  bottom.axis = 1; bottom.side = +1; bottom.pos = 0; bottom.mu = 0.3; bottom.name = "bottom";
  Wall top;
  top.axis = 1; top.side = -1; top.pos = 3; top.v_normal = -0.01; top.v_tangent = 0.5;
  top.mass = 12.5; top.force = -1.0; top.mu = 0.4; top.lo = 0.5; top.hi = 3.5; top.name = "top";
  s.walls = {bottom, top};

  const Particles &p = s.p;
  auto pp = [&](PetscInt i, PetscInt j, double rn, double rt) {
    const double dx = s.box.dx(p.x[j], p.x[i]), dy = p.y[j] - p.y[i], d = std::hypot(dx, dy);
    ContactRow r{};
    r.i = (std::int32_t)i; r.j = (std::int32_t)j; r.nx = dx / d; r.ny = dy / d;
    const double gap = d - p.r[i] - p.r[j];
    r.bias = gap / s.dt; r.rn = rn; r.rt = rt;
    t.c.pp.row.push_back(r);
    t.c.pp.key.push_back(contact_key(p.gid[i], p.gid[j]));
    t.c.pp.gap.push_back(gap);
  };
  pp(t.i10, t.i20, 0.3, -0.1);
  pp(t.i5, t.i10, 0.05, 0.01);  // across the periodic boundary
  t.c.pp.n_owned = 2;
  ContactRow w{};
  w.i = (std::int32_t)t.i20; w.j = 0; w.nx = 0; w.ny = -1; w.rn = 0.7; w.rt = 0.2;
  w.bias = 0.02 / s.dt;
  t.c.pw.row.push_back(w);
  t.c.pw.key.push_back(wall_contact_key(20, 0));
  t.c.pw.gap.push_back(0.02);
  t.c.pw.n_owned = 1;
  return t;
}

PetscErrorCode write_one(const std::string &base, const TestScene &t, int n_writes = 1)
{
  SnapshotWriter w;
  PetscFunctionBeginUser;
  PetscCall(w.open(base, PETSC_COMM_SELF));
  for (int k = 0; k < n_writes; ++k) PetscCall(w.write(t.s, t.c, PETSC_COMM_SELF));
  PetscCall(w.close());
  PetscFunctionReturn(0);
}

bool have_h5dump() { return std::system("command -v h5dump >/dev/null 2>&1") == 0; }

} // namespace

TEST(IoSnapshot, EveryValueReadsBack)
{
  const std::string base = tmp_dir("values") + "/snap";
  TestScene t = make_scene();
  ASSERT_EQ(write_one(base, t), 0);
  H5File f(base + ".h5");
  ASSERT_GE(f.id, 0);
  const std::string g = "/snapshots/000000";
  EXPECT_EQ(attr(f.id, g, "time"), std::vector<double>{0.125});
  EXPECT_EQ(attr(f.id, g, "step"), std::vector<double>{62});
  EXPECT_EQ(attr(f.id, g, "dt"), std::vector<double>{2e-3});
  EXPECT_EQ(attr(f.id, g, "n_particles"), std::vector<double>{3});
  EXPECT_EQ(attr(f.id, g, "n_contacts"), std::vector<double>{3});
  EXPECT_EQ(attr(f.id, g, "box"), (std::vector<double>{0, 4, 0, 3}));
  EXPECT_EQ(attr(f.id, g, "gravity"), (std::vector<double>{0, -9.81}));

  // particles sorted by id: 5, 10, 20
  const Particles &p = t.s.p;
  const PetscInt order[3] = {t.i5, t.i10, t.i20};
  EXPECT_EQ(read<std::int64_t>(f.id, g + "/particles/id", H5T_NATIVE_INT64), (std::vector<std::int64_t>{5, 10, 20}));
  EXPECT_EQ(dims_of(f.id, g + "/particles/x"), (std::vector<hsize_t>{3, 3}));
  EXPECT_EQ(dims_of(f.id, g + "/particles/v"), (std::vector<hsize_t>{3, 3}));
  const std::vector<double> x = rd(f.id, g + "/particles/x"), v = rd(f.id, g + "/particles/v"),
                            om = rd(f.id, g + "/particles/omega"), th = rd(f.id, g + "/particles/theta"),
                            rad = rd(f.id, g + "/particles/radius"), m = rd(f.id, g + "/particles/mass"),
                            im = rd(f.id, g + "/particles/inv_mass");
  ASSERT_EQ(x.size(), 9u);
  ASSERT_EQ(im.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const PetscInt i = order[k];
    EXPECT_EQ(x[3 * k], p.x[i]); EXPECT_EQ(x[3 * k + 1], p.y[i]); EXPECT_EQ(x[3 * k + 2], 0.0);
    EXPECT_EQ(v[3 * k], p.vx[i]); EXPECT_EQ(v[3 * k + 1], p.vy[i]); EXPECT_EQ(v[3 * k + 2], 0.0);
    EXPECT_EQ(om[k], p.w[i]);
    EXPECT_EQ(th[k], p.theta[i]);
    EXPECT_EQ(rad[k], p.r[i]);
    EXPECT_EQ(m[k], p.m[i]);
    EXPECT_EQ(im[k], p.inv_m[i]);
  }

  // contacts sorted by key: (5,10), (10,20), (20, wall 0)
  const std::string c = g + "/contacts";
  EXPECT_EQ(read<std::uint64_t>(f.id, c + "/key", H5T_NATIVE_UINT64),
            (std::vector<std::uint64_t>{contact_key(5, 10), contact_key(10, 20), wall_contact_key(20, 0)}));
  EXPECT_EQ(read<std::int32_t>(f.id, c + "/wall", H5T_NATIVE_INT32), (std::vector<std::int32_t>{-1, -1, 0}));
  EXPECT_EQ(read<std::int32_t>(f.id, c + "/connectivity", H5T_NATIVE_INT32),
            (std::vector<std::int32_t>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(dims_of(f.id, c + "/connectivity"), (std::vector<hsize_t>{3, 2}));
  EXPECT_EQ(dims_of(f.id, c + "/points"), (std::vector<hsize_t>{6, 3}));
  const std::vector<double> pts = rd(f.id, c + "/points");
  const double xi5 = 3.6, xi10_img = 3.6 + (0.5 - 3.6 + 4.0);  // minimum image of 10 seen from 5
  const std::vector<double> want_pts = {xi5, 0.6, 0, xi10_img, 0.5, 0,  // (5, 10) across x = 4
                                        0.5, 0.5, 0, 1.5, 0.52, 0,      // (10, 20)
                                        1.5, 0.52, 0, 1.5, 0.0, 0};     // 20 on the bottom wall
  ASSERT_EQ(pts.size(), want_pts.size());
  for (size_t k = 0; k < pts.size(); ++k) EXPECT_DOUBLE_EQ(pts[k], want_pts[k]) << "points[" << k << "]";
  EXPECT_GT(pts[3], 4.0);  // the image, not the wrapped position 0.5

  const ContactRow &a = t.c.pp.row[1], &b = t.c.pp.row[0], &w = t.c.pw.row[0];
  const ContactRow *rows[3] = {&a, &b, &w};
  const double gaps[3] = {t.c.pp.gap[1], t.c.pp.gap[0], t.c.pw.gap[0]};
  const std::vector<double> rn = rd(f.id, c + "/rn"), rt = rd(f.id, c + "/rt"), fn = rd(f.id, c + "/fn"),
                            force = rd(f.id, c + "/force"), gap = rd(f.id, c + "/gap"), nrm = rd(f.id, c + "/normal");
  ASSERT_EQ(force.size(), 9u);
  ASSERT_EQ(nrm.size(), 9u);
  const double dt = t.s.dt;
  for (int k = 0; k < 3; ++k) {
    const ContactRow &r = *rows[k];
    EXPECT_EQ(rn[k], r.rn);
    EXPECT_EQ(rt[k], r.rt);
    EXPECT_DOUBLE_EQ(fn[k], r.rn / dt);
    EXPECT_DOUBLE_EQ(force[3 * k], (r.rn * r.nx - r.rt * r.ny) / dt);
    EXPECT_DOUBLE_EQ(force[3 * k + 1], (r.rn * r.ny + r.rt * r.nx) / dt);
    EXPECT_EQ(force[3 * k + 2], 0.0);
    EXPECT_EQ(nrm[3 * k], r.nx);
    EXPECT_EQ(nrm[3 * k + 1], r.ny);
    EXPECT_EQ(gap[k], gaps[k]);
  }
  EXPECT_LT(gap[0], 0.0);  // (5, 10) overlaps across the boundary: dist 0.9055 < 0.95

  // walls
  const std::string wg = g + "/walls";
  EXPECT_EQ(rd(f.id, wg + "/pos"), (std::vector<double>{0, 3}));
  EXPECT_EQ(read<std::int32_t>(f.id, wg + "/axis", H5T_NATIVE_INT32), (std::vector<std::int32_t>{1, 1}));
  EXPECT_EQ(read<std::int32_t>(f.id, wg + "/side", H5T_NATIVE_INT32), (std::vector<std::int32_t>{1, -1}));
  EXPECT_EQ(rd(f.id, wg + "/v_normal"), (std::vector<double>{0, -0.01}));
  EXPECT_EQ(rd(f.id, wg + "/v_tangent"), (std::vector<double>{0, 0.5}));
  EXPECT_EQ(rd(f.id, wg + "/force"), (std::vector<double>{0, -1.0}));
  EXPECT_EQ(rd(f.id, wg + "/mass"), (std::vector<double>{kInf, 12.5}));
  EXPECT_EQ(rd(f.id, wg + "/lo"), (std::vector<double>{-kInf, 0.5}));
  const std::vector<double> cf = rd(f.id, wg + "/contact_force");
  ASSERT_EQ(cf.size(), 4u);
  EXPECT_DOUBLE_EQ(cf[0], 0.2 / dt);  // (rn n + rt t)/dt with n = (0, -1), t = (-ny, nx) = (1, 0)
  EXPECT_DOUBLE_EQ(cf[1], -0.7 / dt);
  EXPECT_EQ(cf[2], 0.0);
  EXPECT_EQ(cf[3], 0.0);
  hid_t ds = H5Dopen2(f.id, (wg + "/name").c_str(), H5P_DEFAULT);
  ASSERT_GE(ds, 0);
  hid_t ft = H5Dget_type(ds);
  const size_t len = H5Tget_size(ft);
  std::vector<char> buf(2 * len + 1, '\0');
  H5Dread(ds, ft, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data());
  EXPECT_STREQ(&buf[0], "bottom");
  EXPECT_STREQ(&buf[len], "top");
  H5Tclose(ft);
  H5Dclose(ds);
}

TEST(IoSnapshot, H5dumpReadsTheFile)
{
  if (!have_h5dump()) GTEST_SKIP() << "h5dump not installed (apt-get install hdf5-tools)";
  const std::string base = tmp_dir("h5dump") + "/snap";
  TestScene t = make_scene();
  ASSERT_EQ(write_one(base, t), 0);
  const std::string out = base + ".dump";
  EXPECT_EQ(std::system(("h5dump -H " + base + ".h5 > " + out + " 2>&1").c_str()), 0) << slurp(out);
  const std::string text = slurp(out);
  EXPECT_NE(text.find("DATASET \"connectivity\""), std::string::npos);
  EXPECT_NE(text.find("H5T_STD_U64LE"), std::string::npos);  // the keys
  // and a file that is not HDF5 makes h5dump fail, so the check above can fail
  std::ofstream(base + ".bad") << "not hdf5\n";
  EXPECT_NE(std::system(("h5dump -H " + base + ".bad > /dev/null 2>&1").c_str()), 0);
}

namespace {
// Every DataItem of the XDMF: its Dimensions and "file.h5:/path".
struct Item {
  std::vector<hsize_t> dims;
  std::string file, path;
};
std::vector<Item> xdmf_items(const std::string &text)
{
  std::vector<Item> items;
  const std::regex re("<DataItem[^>]*Dimensions=\"([0-9 ]+)\"[^>]*>([^<]*)</DataItem>");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator(); ++it) {
    Item item;
    std::stringstream ds((*it)[1].str());
    hsize_t d;
    while (ds >> d) item.dims.push_back(d);
    const std::string ref = (*it)[2].str();
    const size_t colon = ref.find(':');
    item.file = ref.substr(0, colon);
    item.path = colon == std::string::npos ? "" : ref.substr(colon + 1);
    items.push_back(item);
  }
  return items;
}
size_t count(const std::string &text, const std::string &what)
{
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}
// Checks that every DataItem names an existing dataset with exactly its dimensions.
void expect_items_exist(const std::string &dir, const std::string &text, size_t want_items)
{
  const std::vector<Item> items = xdmf_items(text);
  EXPECT_EQ(items.size(), want_items);
  for (const Item &it : items) {
    H5File f(dir + "/" + it.file);
    ASSERT_GE(f.id, 0) << it.file;
    EXPECT_EQ(dims_of(f.id, it.path), it.dims) << it.path;
  }
}
bool xml_parses(const std::string &path)
{
  const std::string cmd = "/usr/bin/python3 -c \"import sys, xml.etree.ElementTree as E; "
                          "r = E.parse(sys.argv[1]).getroot(); sys.exit(0 if r.tag == 'Xdmf' else 1)\" " +
                          path + " 2>/dev/null";
  return std::system(cmd.c_str()) == 0;
}
} // namespace

TEST(IoSnapshot, XdmfIndexesEveryWrite)
{
  const std::string dir = tmp_dir("xdmf"), base = dir + "/snap";
  TestScene t = make_scene();
  SnapshotWriter w;
  ASSERT_EQ(w.open(base, PETSC_COMM_SELF), 0);
  EXPECT_TRUE(fs::exists(base + ".xdmf"));
  ASSERT_EQ(w.write(t.s, t.c, PETSC_COMM_SELF), 0);
  {
    // after one write, before close: a valid XDMF and a readable HDF5 file already
    const std::string x1 = slurp(base + ".xdmf");
    EXPECT_EQ(count(x1, "<Grid"), 1u + 3u);
    EXPECT_TRUE(xml_parses(base + ".xdmf"));
    expect_items_exist(dir, x1, 7 + 6);  // particles: topology, geometry, 5 attributes; contacts: 2 + 4
  }
  t.s.time += 0.5;
  t.s.step += 250;
  t.c.pp.n_owned = 1;  // one contact fewer
  t.c.pw.n_owned = 0;
  ASSERT_EQ(w.write(t.s, t.c, PETSC_COMM_SELF), 0);
  Contacts none;
  t.s.step += 1;
  ASSERT_EQ(w.write(t.s, none, PETSC_COMM_SELF), 0);  // no contacts: no contact grid
  ASSERT_EQ(w.close(), 0);
  EXPECT_EQ(w.count(), 3);

  const std::string x = slurp(base + ".xdmf");
  // one temporal collection + per snapshot (spatial collection, particles, contacts)
  EXPECT_EQ(count(x, "<Grid"), 1u + 3u + 3u + 2u);
  EXPECT_EQ(count(x, "CollectionType=\"Temporal\""), 1u);
  EXPECT_EQ(count(x, "TopologyType=\"Polyvertex\""), 3u);
  EXPECT_EQ(count(x, "TopologyType=\"Polyline\""), 2u);
  EXPECT_NE(x.find("<Time Value=\"0.625\"/>"), std::string::npos);
  EXPECT_NE(x.find("NumberOfElements=\"1\" NodesPerElement=\"2\""), std::string::npos);
  EXPECT_NE(x.find("snap.h5:/snapshots/000001/contacts/fn"), std::string::npos);
  EXPECT_TRUE(xml_parses(base + ".xdmf"));
  expect_items_exist(dir, x, 3 * 7 + 2 * 6);
  EXPECT_FALSE(fs::exists(base + ".xdmf.tmp"));

  H5File f(base + ".h5");
  EXPECT_EQ(dims_of(f.id, "/snapshots/000001/contacts/points"), (std::vector<hsize_t>{2, 3}));
  EXPECT_EQ(dims_of(f.id, "/snapshots/000002/contacts/key"), (std::vector<hsize_t>{0}));

  // a broken XDMF is detected by the parse check
  std::ofstream(dir + "/broken.xdmf") << "<Xdmf><Domain></Xdmf>\n";
  EXPECT_FALSE(xml_parses(dir + "/broken.xdmf"));
}

TEST(IoSnapshot, ParaViewOpensTheXdmf)
{
  // Optional: only where ParaView's Python is installed (apt-get install python3-paraview).
  if (std::system("/usr/bin/python3 -c 'import paraview.simple' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "python3-paraview not installed";
  const std::string dir = tmp_dir("paraview"), base = dir + "/snap";
  TestScene t = make_scene();
  {
    SnapshotWriter w;
    ASSERT_EQ(w.open(base, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.write(t.s, t.c, PETSC_COMM_SELF), 0);
    t.s.time = 0.25;
    t.c.pw.n_owned = 0;
    ASSERT_EQ(w.write(t.s, t.c, PETSC_COMM_SELF), 0);
    t.s.time = 0.5;
    ASSERT_EQ(w.write(t.s, Contacts(), PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.close(), 0);
  }
  // Both Xdmf3 readers: the leaves at each time are (points, cells, arrays) of the
  // particle grid (one vertex cell per disk) and of the contact grid (2 points per line).
  const std::string script = dir + "/check.py";
  std::ofstream(script) << "import sys\n"
                           "from paraview.simple import Xdmf3ReaderS, Xdmf3ReaderT\n"
                           "from paraview import servermanager as sm\n"
                           "def leaves(d, out):\n"
                           "    if d.IsA('vtkMultiPieceDataSet'):\n"
                           "        [leaves(d.GetPiece(i), out) for i in range(d.GetNumberOfPieces())]\n"
                           "    elif d.IsA('vtkMultiBlockDataSet'):\n"
                           "        [leaves(d.GetBlock(i), out) for i in range(d.GetNumberOfBlocks())]\n"
                           "    else:\n"
                           "        pd, cd = d.GetPointData(), d.GetCellData()\n"
                           "        out.append((d.GetNumberOfPoints(), d.GetNumberOfCells(),\n"
                           "                    sorted(pd.GetArrayName(k) for k in range(pd.GetNumberOfArrays())) +\n"
                           "                    sorted(cd.GetArrayName(k) for k in range(cd.GetNumberOfArrays()))))\n"
                           "    return out\n"
                           "P = ['id', 'omega', 'radius', 'theta', 'velocity']\n"
                           "C = ['fn', 'force', 'gap', 'wall']\n"
                           "want = {0.125: [(3, 3, P), (6, 3, C)], 0.25: [(3, 3, P), (4, 2, C)], 0.5: [(3, 3, P)]}\n"
                           "ok = True\n"
                           "for R in (Xdmf3ReaderS, Xdmf3ReaderT):\n"
                           "    r = R(FileName=[sys.argv[1]])\n"
                           "    ok &= list(r.TimestepValues) == [0.125, 0.25, 0.5]\n"
                           "    for t, w in want.items():\n"
                           "        r.UpdatePipeline(t)\n"
                           "        got = leaves(sm.Fetch(r), [])\n"
                           "        print(R.__name__, t, got)\n"
                           "        ok &= got == w\n"
                           "sys.exit(0 if ok else 1)\n";
  EXPECT_EQ(std::system(("/usr/bin/python3 " + script + " " + base + ".xdmf > " + dir + "/pv.log 2>&1").c_str()), 0)
      << slurp(dir + "/pv.log");
}

TEST(IoRestart, RoundTrip)
{
  const std::string base = tmp_dir("restart") + "/snap";
  TestScene t = make_scene();
  TestScene later = make_scene();
  later.s.time = 0.5;
  later.s.step = 250;
  later.s.p.x[later.i5] = 3.7;
  later.c.pp.row[0].rn = 0.9;
  {
    SnapshotWriter w;
    ASSERT_EQ(w.open(base, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.write(t.s, t.c, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.write(later.s, later.c, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.close(), 0);
  }
  PetscInt n = -1;
  ASSERT_EQ(snapshot_count(base + ".h5", PETSC_COMM_SELF, &n), 0);
  EXPECT_EQ(n, 2);

  Scene s;
  WarmStart warm;
  SnapshotInfo info;
  ASSERT_EQ(read_snapshot(base + ".h5", 0, s, PETSC_COMM_SELF, &warm, &info), 0);
  EXPECT_EQ(info.index, 0);
  EXPECT_EQ(info.count, 2);
  EXPECT_EQ(info.n_particles, 3);
  EXPECT_EQ(info.n_contacts, 3);
  EXPECT_EQ(s.time, 0.125);
  EXPECT_EQ(s.step, 62);
  EXPECT_EQ(s.dt, 2e-3);
  EXPECT_EQ(s.gy, -9.81);
  EXPECT_EQ(s.box.xhi, 4.0);
  EXPECT_EQ(s.box.yhi, 3.0);
  EXPECT_TRUE(s.box.periodic_x);
  EXPECT_EQ(s.n_global, 3);
  ASSERT_EQ(s.p.size(), 3);
  EXPECT_EQ(s.p.n_native, 3);
  const Particles &q = t.s.p;
  const PetscInt order[3] = {t.i5, t.i10, t.i20};
  for (int k = 0; k < 3; ++k) {
    const PetscInt i = order[k];
    EXPECT_EQ(s.p.gid[k], q.gid[i]);
    EXPECT_EQ(s.p.x[k], q.x[i]); EXPECT_EQ(s.p.y[k], q.y[i]);
    EXPECT_EQ(s.p.vx[k], q.vx[i]); EXPECT_EQ(s.p.vy[k], q.vy[i]); EXPECT_EQ(s.p.w[k], q.w[i]);
    EXPECT_EQ(s.p.theta[k], q.theta[i]);
    EXPECT_EQ(s.p.r[k], q.r[i]); EXPECT_EQ(s.p.m[k], q.m[i]); EXPECT_EQ(s.p.I[k], q.I[i]);
    EXPECT_EQ(s.p.inv_m[k], q.inv_m[i]); EXPECT_EQ(s.p.inv_I[k], q.inv_I[i]);
  }
  EXPECT_EQ(s.p.inv_m[1], 0.0);  // id 10 is immobile
  ASSERT_EQ(s.walls.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    const Wall &a = s.walls[k], &b = t.s.walls[k];
    EXPECT_EQ(a.axis, b.axis); EXPECT_EQ(a.side, b.side); EXPECT_EQ(a.pos, b.pos);
    EXPECT_EQ(a.v_normal, b.v_normal); EXPECT_EQ(a.v_tangent, b.v_tangent);
    EXPECT_EQ(a.mass, b.mass); EXPECT_EQ(a.force, b.force); EXPECT_EQ(a.mu, b.mu);
    EXPECT_EQ(a.lo, b.lo); EXPECT_EQ(a.hi, b.hi); EXPECT_EQ(a.name, b.name);
  }
  EXPECT_FALSE(s.walls[0].free());
  EXPECT_TRUE(s.walls[1].free());

  ASSERT_EQ(warm.size(), 3);
  EXPECT_EQ(warm.key, (std::vector<std::uint64_t>{contact_key(5, 10), contact_key(10, 20), wall_contact_key(20, 0)}));
  double rn = 0, rt = 0;
  EXPECT_TRUE(warm.find(contact_key(10, 20), &rn, &rt));
  EXPECT_EQ(rn, 0.3);
  EXPECT_EQ(rt, -0.1);
  EXPECT_TRUE(warm.find(wall_contact_key(20, 0), &rn, &rt));
  EXPECT_EQ(rn, 0.7);
  EXPECT_FALSE(warm.find(contact_key(20, 10), &rn, &rt));

  // the last snapshot (-1) is the later one
  ASSERT_EQ(read_snapshot(base + ".h5", -1, s, PETSC_COMM_SELF, &warm, &info), 0);
  EXPECT_EQ(info.index, 1);
  EXPECT_EQ(s.step, 250);
  EXPECT_EQ(s.time, 0.5);
  EXPECT_EQ(s.p.x[0], 3.7);
  EXPECT_TRUE(warm.find(contact_key(10, 20), &rn, &rt));
  EXPECT_EQ(rn, 0.9);

  // warm start by key onto a fresh contact set (rows in another order, one unknown)
  Contacts c = t.c;
  c.pp.row.push_back(c.pp.row[0]);
  c.pp.key.push_back(contact_key(5, 20));
  c.pp.row.back().rn = 42;
  for (ContactRow &r : c.pp.row) r.rn = r.rt = 42;
  for (ContactRow &r : c.pw.row) r.rn = r.rt = 42;
  PetscInt found = 0;
  ASSERT_EQ(apply_warm_start(warm, c, &found), 0);
  EXPECT_EQ(found, 3);
  EXPECT_EQ(c.pp.row[0].rn, 0.9);
  EXPECT_EQ(c.pp.row[1].rn, 0.05);
  EXPECT_EQ(c.pp.row[2].rn, 0.0);  // unknown key: cold start
  EXPECT_EQ(c.pw.row[0].rt, 0.2);

  // out-of-range index and a missing file are errors, not crashes
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode e1 = read_snapshot(base + ".h5", 2, s, PETSC_COMM_SELF);
  const PetscErrorCode e2 = read_snapshot(base + ".nope.h5", -1, s, PETSC_COMM_SELF);
  PetscPopErrorHandler();
  EXPECT_NE(e1, 0);
  EXPECT_NE(e2, 0);

  // append: a restarted run continues the same file and XDMF
  {
    SnapshotWriter w;
    ASSERT_EQ(w.open(base, PETSC_COMM_SELF, true), 0);
    EXPECT_EQ(w.count(), 2);
    later.s.step = 300;
    ASSERT_EQ(w.write(later.s, later.c, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.close(), 0);
    EXPECT_EQ(w.count(), 3);
  }
  ASSERT_EQ(snapshot_count(base + ".h5", PETSC_COMM_SELF, &n), 0);
  EXPECT_EQ(n, 3);
  ASSERT_EQ(read_snapshot(base + ".h5", -1, s, PETSC_COMM_SELF, nullptr, &info), 0);
  EXPECT_EQ(s.step, 300);
  EXPECT_EQ(info.index, 2);
  const std::string x = slurp(base + ".xdmf");
  EXPECT_EQ(count(x, "TopologyType=\"Polyvertex\""), 3u);
  EXPECT_NE(x.find("/snapshots/000002/particles/x"), std::string::npos);
}

// A restart (-cd_load) takes its walls, mu and mass included, from the file; an explicit
// -cd_mu_wall sets every wall's mu, an explicit -cd_wall_mass the free walls' mass (the
// fixed ones stay fixed); without them the file's values stay (docs/stability.md,
// limitation 2, fixed 2026-12-14).
TEST(IoRestart, ExplicitWallOptionsOverrideTheFile)
{
  const std::string base = tmp_dir("restart_walls") + "/snap";
  TestScene t = make_scene();
  {
    SnapshotWriter w;
    ASSERT_EQ(w.open(base, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.write(t.s, t.c, PETSC_COMM_SELF), 0);
    ASSERT_EQ(w.close(), 0);
  }
  auto reload = [&](const std::vector<std::pair<const char *, const char *>> &opts, Scene *s, std::string *what) {
    for (const auto &o : opts) PetscOptionsSetValue(nullptr, o.first, o.second);
    SceneParams sp;
    PetscErrorCode e = SceneParamsFromCommandLine(&sp);
    for (const auto &o : opts) PetscOptionsClearValue(nullptr, o.first);
    if (e) return e;
    e = read_snapshot(base + ".h5", -1, *s, PETSC_COMM_SELF);
    if (e) return e;
    return SceneApplyWallOptions(sp, s, what);
  };
  // No explicit option: the file's mu (0.3, 0.4) and masses (fixed, 12.5) stay.
  Scene s;
  std::string what = "x";
  ASSERT_EQ(reload({}, &s, &what), 0);
  EXPECT_EQ(what, "");
  ASSERT_EQ(s.walls.size(), 2u);
  EXPECT_EQ(s.walls[0].mu, 0.3);
  EXPECT_EQ(s.walls[1].mu, 0.4);
  EXPECT_FALSE(s.walls[0].free());
  EXPECT_EQ(s.walls[1].mass, 12.5);
  // -cd_mu_wall 0.7: every wall.
  ASSERT_EQ(reload({{"-cd_mu_wall", "0.7"}}, &s, &what), 0);
  for (const Wall &w : s.walls) EXPECT_EQ(w.mu, 0.7) << w.name;
  EXPECT_EQ(s.mat.mu_w, 0.7);
  EXPECT_FALSE(s.walls[0].free());
  EXPECT_EQ(s.walls[1].mass, 12.5);
  EXPECT_NE(what.find("-cd_mu_wall 0.7 on 2 wall(s)"), std::string::npos) << what;
  EXPECT_EQ(what.find("-cd_wall_mass"), std::string::npos) << what;
  // -cd_wall_mass 2: the free wall only; mu stays the file's.
  ASSERT_EQ(reload({{"-cd_wall_mass", "2"}}, &s, &what), 0);
  EXPECT_EQ(s.walls[0].mu, 0.3);
  EXPECT_EQ(s.walls[1].mu, 0.4);
  EXPECT_FALSE(s.walls[0].free());
  EXPECT_EQ(s.walls[1].mass, 2.0);
  EXPECT_NE(what.find("-cd_wall_mass 2 on 1 free wall(s) (was top 12.5)"), std::string::npos) << what;
  // Both, and -cd_wall_mass 0 (one layer of disks: no meaning on a restart) is an error.
  ASSERT_EQ(reload({{"-cd_mu_wall", "0.3"}, {"-cd_wall_mass", "5"}}, &s, &what), 0);
  for (const Wall &w : s.walls) EXPECT_EQ(w.mu, 0.3) << w.name;
  EXPECT_EQ(s.walls[1].mass, 5.0);
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode e = reload({{"-cd_wall_mass", "0"}}, &s, &what);
  PetscPopErrorHandler();
  EXPECT_NE(e, 0);
}

TEST(IoSeries, CsvRoundTrip)
{
  const std::string path = tmp_dir("csv") + "/log.csv";
  const std::vector<std::string> cols = {"step", "time", "iterations", "error"};
  const std::vector<std::vector<double>> rows = {
      {0, 0.1, 17, 1e-300}, {1, 0.2 + 1e-17, 3, -2.5}, {2, 1.0 / 3.0, 123456789, 6.02214076e23}};
  {
    StepLog log;
    ASSERT_EQ(log.open(path, cols, PETSC_COMM_SELF), 0);
    ASSERT_EQ(log.row(rows[0]), 0);
    ASSERT_EQ(log.row(rows[1]), 0);
    // flushed every row: readable while the log is still open
    std::vector<std::vector<double>> part;
    ASSERT_TRUE(read_csv(path, nullptr, &part));
    EXPECT_EQ(part.size(), 2u);
    ASSERT_EQ(log.row(rows[2]), 0);
    PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
    const PetscErrorCode e = log.row({1.0, 2.0});
    PetscPopErrorHandler();
    EXPECT_NE(e, 0);  // wrong number of values
    ASSERT_EQ(log.close(), 0);
  }
  const std::string text = slurp(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "step,time,iterations,error");
  EXPECT_NE(text.find("\n0,0.10000000000000001,17,1e-300\n"), std::string::npos);
  std::vector<std::string> c;
  std::vector<std::vector<double>> r;
  ASSERT_TRUE(read_csv(path, &c, &r));
  EXPECT_EQ(c, cols);
  EXPECT_EQ(r, rows);  // exact: %.17g round-trips every double
  // pandas-style check with the system Python
  const std::string cmd = "/usr/bin/python3 -c \"import csv, sys; r = list(csv.reader(open(sys.argv[1]))); "
                          "sys.exit(0 if r[0] == ['step', 'time', 'iterations', 'error'] and len(r) == 4 and "
                          "float(r[3][1]) == 1/3 else 1)\" " + path;
  EXPECT_EQ(std::system(cmd.c_str()), 0);
}

TEST(IoSeries, JsonRoundTrip)
{
  const std::string dir = tmp_dir("json"), path = dir + "/summary.json";
  JsonWriter inner;
  inner.add("solver", "nlgs").add("omega", 1.0).add("sweeps", 250);
  JsonWriter j;
  j.add("name", std::string("shear \"cell\"\n\ttab\\ \x01"))
      .add("ranks", 4)
      .add("particles", (PetscInt)511)
      .add("big", (long long)1 << 40)
      .add("dt", 0.1)
      .add("tiny", 1e-300)
      .add("nan", std::nan(""))
      .add("inf", kInf)
      .add("ok", true)
      .add("profile", std::vector<double>{0.5, -1.25, 1.0 / 3.0})
      .add("empty", std::vector<double>{})
      .add("stress", std::vector<std::vector<double>>{{1, 2}, {3, 4.5}, {}})
      .add("counts", std::vector<int>{1, 2, 3})
      .add("tags", std::vector<std::string>{"a", "b,c"})
      .add("solver", inner)
      .add_null("none")
      .add("dt", 0.2);  // replaces in place: the order stays
  EXPECT_EQ(j.size(), 16u);
  ASSERT_EQ(j.write(path, PETSC_COMM_SELF), 0);
  EXPECT_EQ(JsonWriter::number(0.1), "0.10000000000000001");
  EXPECT_EQ(JsonWriter::number(-kInf), "null");
  EXPECT_EQ(JsonWriter::quote("a\"b"), "\"a\\\"b\"");
  EXPECT_EQ(JsonWriter().str(), "{}\n");
  EXPECT_EQ(inner.str(0), "{\"solver\":\"nlgs\",\"omega\":1,\"sweeps\":250}");

  const std::string check = dir + "/check.py";
  std::ofstream(check) << "import json, sys\n"
                          "d = json.load(open(sys.argv[1]))\n"
                          "ok = list(d.keys()) == ['name', 'ranks', 'particles', 'big', 'dt', 'tiny', 'nan', 'inf', "
                          "'ok', 'profile', 'empty', 'stress', 'counts', 'tags', 'solver', 'none']\n"
                          "ok &= d['name'] == 'shear \"cell\"\\n\\ttab\\\\ \\x01'\n"
                          "ok &= d['ranks'] == 4 and d['particles'] == 511 and d['big'] == 2**40\n"
                          "ok &= d['dt'] == 0.2 and d['tiny'] == 1e-300 and d['nan'] is None and d['inf'] is None\n"
                          "ok &= d['ok'] is True and d['none'] is None\n"
                          "ok &= d['profile'] == [0.5, -1.25, 1/3] and d['empty'] == []\n"
                          "ok &= d['stress'] == [[1, 2], [3, 4.5], []] and d['counts'] == [1, 2, 3]\n"
                          "ok &= d['tags'] == ['a', 'b,c']\n"
                          "ok &= d['solver'] == {'solver': 'nlgs', 'omega': 1.0, 'sweeps': 250}\n"
                          "sys.exit(0 if ok else 1)\n";
  EXPECT_EQ(std::system(("/usr/bin/python3 " + check + " " + path).c_str()), 0) << slurp(path);
  // the check can fail: a truncated file is not JSON
  const std::string text = slurp(path);
  std::ofstream(dir + "/bad.json") << text.substr(0, text.size() / 2);
  EXPECT_NE(std::system(("/usr/bin/python3 " + check + " " + dir + "/bad.json 2>/dev/null").c_str()), 0);
}

TEST(IoPlot, PlotSnapshotScript)
{
  const std::string dir = tmp_dir("plot"), base = dir + "/snap";
  TestScene t = make_scene();
  ASSERT_EQ(write_one(base, t, 2), 0);
  const std::string script = nscd_test::source_dir() + "/runs/plot_snapshot.py";
  ASSERT_TRUE(fs::exists(script)) << script << " (set NSCD_SOURCE_DIR)";
  const std::string png = dir + "/snap.png", png0 = dir + "/snap0.png";
  const std::string cmd = "/usr/bin/python3 " + script + " " + base + ".h5 -o " + png + " > " + dir + "/plot.log 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << slurp(dir + "/plot.log");
  ASSERT_TRUE(fs::exists(png));
  EXPECT_GT(fs::file_size(png), 1000u);
  std::string head = slurp(png).substr(0, 8);
  EXPECT_EQ(head, std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(std::system(("/usr/bin/python3 " + script + " " + base + ".h5 --index 0 -o " + png0 + " >/dev/null 2>&1").c_str()), 0);
  EXPECT_TRUE(fs::exists(png0));
  // a bad index fails
  EXPECT_NE(std::system(("/usr/bin/python3 " + script + " " + base + ".h5 --index 7 -o " + dir + "/x.png >/dev/null 2>&1").c_str()), 0);
  EXPECT_FALSE(fs::exists(dir + "/x.png"));
}

// Issue 10: every write is checked (a full disk is an error, not a success); a device is
// written in place and a symlink keeps pointing at its target, which gets the text; output
// folders are checked before a run.
TEST(IoFiles, WriteTextFileChecksEveryWriteAndKeepsLinksAndDevices)
{
  namespace fs = std::filesystem;
  const std::string dir = tmp_dir("write_text");
  EXPECT_EQ(write_text_file(dir + "/a.txt", "hello\n"), "");
  EXPECT_EQ(slurp(dir + "/a.txt"), "hello\n");
  const std::string full = write_text_file("/dev/full", "x");
  EXPECT_NE(full.find("No space left on device"), std::string::npos) << full;
  EXPECT_TRUE(fs::is_character_file("/dev/full"));
  EXPECT_EQ(write_text_file("/dev/null", "x"), "");
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
  fs::remove(dir + "/link.txt");
  fs::create_symlink("a.txt", dir + "/link.txt");
  EXPECT_EQ(write_text_file(dir + "/link.txt", "via link\n"), "");
  EXPECT_TRUE(fs::is_symlink(dir + "/link.txt"));
  EXPECT_EQ(slurp(dir + "/a.txt"), "via link\n");
  EXPECT_NE(write_text_file(dir, "x"), "");  // a directory
  EXPECT_NE(write_text_file(dir + "/nosuch/b.txt", "x"), "");
  for (const auto &e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();  // no temporary left

  EXPECT_EQ(check_output_path(dir + "/new.json"), "");
  EXPECT_NE(check_output_path(dir + "/nosuch/new.json").find("does not exist"), std::string::npos);
  EXPECT_NE(check_output_path(dir).find("is a directory"), std::string::npos);

  StepLog log;
  EXPECT_NE(log.open("/dev/full", {"a", "b"}, PETSC_COMM_SELF), 0);
  JsonWriter js;
  js.add("a", 1);
  EXPECT_NE(js.write("/dev/full", PETSC_COMM_SELF), 0);
  EXPECT_EQ(js.str(-1), "{\"a\": 1}");
}
