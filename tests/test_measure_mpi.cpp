// Partition independence of the measurements (measure.hpp), run on 1-4 ranks: every rank
// builds the same random sheared-packing-like configuration, keeps the particles of its x
// slab as natives (plus ghosts) and the contacts whose contact point lies in its slab as
// owned rows (plus the foreign rows touching its natives), as the engine's decomposition
// does. Every measurement on PETSC_COMM_WORLD must then equal the one-rank result of the
// whole configuration. A second test splits the configuration into virtual ranks on
// MPI_COMM_SELF and checks that the additive totals add up.
#include "nscd/measure/measure.hpp"
#include "nscd_test.hpp"

#include <cmath>
#include <random>
#include <sstream>

using namespace nscd;

namespace {

const double kLx = 12, kLy = 10;

struct Config {
  Scene s;
  Contacts c;
};

// Random disks in a periodic box between walls y = 0 and y = kLy, contacts between all pairs
// closer than r_i + r_j + 0.2 (minimum image), random impulses, some inactive.
Config make_config()
{
  Config g;
  Scene &s = g.s;
  s.dt = 0.05;
  s.box = Box{0, kLx, -1, kLy + 1, true};
  Wall bottom, top;
  bottom.axis = top.axis = 1;
  bottom.pos = 0; bottom.side = +1;
  top.pos = kLy; top.side = -1;
  s.walls = {bottom, top};
  std::mt19937 gen(2024);
  std::uniform_real_distribution<double> U(0, 1);
  const int N = 90;
  for (int i = 0; i < N; ++i) {
    const double r = 0.4 + 0.1 * U(gen);
    double y = r + (kLy - 2 * r) * U(gen);
    if (i % 10 == 0) y = r;
    if (i % 10 == 5) y = kLy - r;
    s.p.add_disk(i, kLx * U(gen), y, r, 1.0, y / kLy - 0.5 + 0.2 * (U(gen) - 0.5),
                 0.1 * (U(gen) - 0.5), U(gen) - 0.5);
  }
  s.p.n_native = N;
  s.n_global = N;
  auto impulse = [&](double &rn, double &rt) {
    rn = U(gen) < 0.3 ? 0.0 : U(gen);
    rt = (2 * U(gen) - 1) * 0.5 * rn;
  };
  for (int i = 0; i < N; ++i) {
    for (int j = i + 1; j < N; ++j) {
      const double dx = s.box.dx(s.p.x[j], s.p.x[i]), dy = s.p.y[j] - s.p.y[i];
      const double d = std::hypot(dx, dy);
      if (d >= s.p.r[i] + s.p.r[j] + 0.2) continue;
      ContactRow k{};
      k.i = i; k.j = j; k.nx = dx / d; k.ny = dy / d;
      impulse(k.rn, k.rt);
      g.c.pp.row.push_back(k);
    }
    for (int w = 0; w < 2; ++w) {
      const double gap = w == 0 ? s.p.y[i] - s.p.r[i] : kLy - s.p.y[i] - s.p.r[i];
      if (gap >= 0.2) continue;
      ContactRow k{};
      k.i = i; k.j = w; k.nx = 0; k.ny = w == 0 ? -1 : 1;
      impulse(k.rn, k.rt);
      g.c.pw.row.push_back(k);
    }
  }
  g.c.pp.n_owned = g.c.pp.size();
  g.c.pw.n_owned = g.c.pw.size();
  return g;
}

int slab(double x, int size) { return std::min(size - 1, std::max(0, (int)(x / kLx * size))); }

// The view of `rank` of `size`: natives first, then ghosts; owned rows first, then foreign.
Config make_view(const Config &full, int rank, int size)
{
  const Particles &P = full.s.p;
  const PetscInt N = P.size();
  std::vector<int> local(N, -1), order;
  for (PetscInt i = 0; i < N; ++i)
    if (slab(P.x[i], size) == rank) { local[i] = (int)order.size(); order.push_back(i); }
  const PetscInt n_native = (PetscInt)order.size();
  auto owner = [&](const ContactRow &k) {
    return slab(full.s.box.wrap_x(P.x[k.i] + P.r[k.i] * k.nx), size);
  };
  auto touch = [&](int b) {
    if (local[b] < 0) { local[b] = (int)order.size(); order.push_back(b); }
  };
  Config v;
  v.s = full.s;
  auto select = [&](const ContactList &from, ContactList &to, bool wall) {
    for (int pass = 0; pass < 2; ++pass) {
      for (const ContactRow &k : from.row) {
        const bool mine = owner(k) == rank;
        const bool native = local[k.i] >= 0 && local[k.i] < n_native;
        const bool native_j = !wall && local[k.j] >= 0 && local[k.j] < n_native;
        if (pass == 0 ? !mine : (mine || !(native || native_j))) continue;
        touch(k.i);
        if (!wall) touch(k.j);
        ContactRow m = k;
        m.i = local[k.i];
        if (!wall) m.j = local[k.j];
        to.row.push_back(m);
      }
      if (pass == 0) to.n_owned = to.size();
    }
  };
  select(full.c.pp, v.c.pp, false);
  select(full.c.pw, v.c.pw, true);
  v.s.p.resize((PetscInt)order.size());
  for (std::size_t a = 0; a < order.size(); ++a) v.s.p.copy((PetscInt)a, P, order[a]);
  v.s.p.n_native = n_native;
  return v;
}

// Collects mismatches so that every rank finishes its collective calls before asserting.
struct Checker {
  std::ostringstream log;
  int bad = 0;
  void near(double a, double b, const std::string &what)
  {
    if (std::abs(a - b) <= 1e-11 * (1 + std::abs(b))) return;
    if (bad++ < 10) log << what << ": " << a << " vs " << b << "\n";
  }
  void tensor(const Tensor2 &a, const Tensor2 &b, const std::string &what)
  {
    near(a.xx, b.xx, what + ".xx"); near(a.xy, b.xy, what + ".xy");
    near(a.yx, b.yx, what + ".yx"); near(a.yy, b.yy, what + ".yy");
  }
  void parts(const StressParts &a, const StressParts &b, const std::string &what)
  {
    tensor(a.c, b.c, what + ".c"); tensor(a.f, b.f, what + ".f"); tensor(a.r, b.r, what + ".r");
  }
  void histogram(const Histogram &a, const Histogram &b, const std::string &what)
  {
    near(a.total, b.total, what + ".total"); near(a.overflow, b.overflow, what + ".overflow");
    near(a.mean, b.mean, what + ".mean");
    for (int k = 0; k < b.size(); ++k) near(a.count[k], b.count[k], what + ".count");
  }
};

} // namespace

TEST(MeasureMPI, SameResultsOnAnyNumberOfRanks)
{
  PetscMPIInt rank, size;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  MPI_Comm_size(PETSC_COMM_WORLD, &size);
  const Config full = make_config();
  const Config view = make_view(full, rank, size);
  const MPI_Comm world = PETSC_COMM_WORLD, self = MPI_COMM_SELF;
  ASSERT_GT(full.c.pp.size(), 80);
  ASSERT_GT(full.c.pw.size(), 10);

  const StripeProfile p1 = stripe_profile(full.s, full.c, self, 0, kLy, 1.0);
  const StripeProfile pn = stripe_profile(view.s, view.c, world, 0, kLy, 1.0);
  Checker ck;
  ASSERT_EQ(pn.size(), p1.size());
  for (int k = 0; k < p1.size(); ++k) {
    ck.near(pn.area[k], p1.area[k], "area"); ck.near(pn.nu[k], p1.nu[k], "nu");
    ck.near(pn.vx[k], p1.vx[k], "vx"); ck.near(pn.ux[k], p1.ux[k], "ux");
    ck.near(pn.uy[k], p1.uy[k], "uy");
    ck.parts(pn.stress(k), p1.stress(k), "stripe");
  }
  ck.parts(global_stress(view.s, view.c, world, &pn), global_stress(full.s, full.c, self, &p1),
           "global");
  ck.parts(global_stress(view.s, view.c, world), global_stress(full.s, full.c, self),
           "global(mean)");
  ck.parts(bulk_stress(pn, 2, 8), bulk_stress(p1, 2, 8), "bulk");
  ck.near(mu_eff(bulk_stress(pn, 2, 8)), mu_eff(bulk_stress(p1, 2, 8)), "mu_eff");

  const ParticleStress s1 = particle_stress(full.s, full.c, self, &p1);
  const ParticleStress sn = particle_stress(view.s, view.c, world, &pn);
  for (PetscInt i = 0; i < view.s.p.n_native; ++i) {
    const PetscInt g = view.s.p.gid[i];
    ck.parts({sn.c[i], sn.f[i], sn.r[i]}, {s1.c[g], s1.f[g], s1.r[g]}, "particle");
  }

  const WallForces w1 = wall_forces(full.s, full.c, self), wn = wall_forces(view.s, view.c, world);
  for (int k = 0; k < 2; ++k) {
    ck.near(wn.fx[k], w1.fx[k], "wall fx"); ck.near(wn.fy[k], w1.fy[k], "wall fy");
    ck.near(wn.fn[k], w1.fn[k], "wall fn"); ck.near(wn.ft[k], w1.ft[k], "wall ft");
    ck.near(wn.touching[k], w1.touching[k], "wall touching");
    ck.near(wn.vt[k], w1.vt[k], "wall vt"); ck.near(wn.w[k], w1.w[k], "wall w");
    ck.near(wn.vs[k], w1.vs[k], "wall vs");
  }
  for (bool walls : {false, true}) {
    const Coordination z1 = coordination(full.s, full.c, self, 0, walls);
    const Coordination zn = coordination(view.s, view.c, world, 0, walls);
    ck.near(zn.z, z1.z, "z"); ck.near(zn.z_nr, z1.z_nr, "z_nr");
    ck.near(zn.rattlers, z1.rattlers, "rattlers"); ck.near(zn.contacts, z1.contacts, "contacts");
    ck.near(zn.particles, z1.particles, "particles");
  }
  ck.histogram(force_orientation(view.s, view.c, world), force_orientation(full.s, full.c, self),
               "f(phi)");
  ck.histogram(normal_force_distribution(view.s, view.c, world, 20, 4.0),
               normal_force_distribution(full.s, full.c, self, 20, 4.0), "P(N)");
  ck.near(solid_fraction(view.s, world), solid_fraction(full.s, self), "solid fraction");
  ck.near(shear_rate(pn, 2, 8), shear_rate(p1, 2, 8), "shear rate");
  EXPECT_TRUE(ck.bad == 0) << "rank " << rank << " of " << size << ":\n" << ck.log.str();
  NSCD_EXPECT_ALL(ck.bad == 0);
  // Not a comparison of zeros.
  EXPECT_GT(std::abs(global_stress(full.s, full.c, self, &p1).c.xy), 1e-3);
  EXPECT_GT(w1.touching[0], 3);
}

// Virtual ranks on MPI_COMM_SELF: the additive totals of the parts add up to the whole.
TEST(MeasureMPI, VirtualSplitTotalsAddUp)
{
  const Config full = make_config();
  const MPI_Comm self = MPI_COMM_SELF;
  const StripeProfile ref = stripe_profile(full.s, full.c, self, 0, kLy, 1.0);
  const double area = sample_region(full.s).area();
  const StressParts G = global_stress(full.s, full.c, self, &ref, area);
  const WallForces W = wall_forces(full.s, full.c, self);
  const Histogram F = force_orientation(full.s, full.c, self);
  const Coordination Z = coordination(full.s, full.c, self, 0, true);
  const int K = 3;
  StressParts g;
  double fx[2] = {0, 0}, fy[2] = {0, 0}, touching = 0, fcount = 0, zsum = 0, nsum = 0;
  std::vector<double> a(ref.size(), 0.0);
  for (int part = 0; part < K; ++part) {
    const Config v = make_view(full, part, K);
    const StressParts gp = global_stress(v.s, v.c, self, &ref, area);
    g.c += gp.c; g.f += gp.f; g.r += gp.r;
    const WallForces wp = wall_forces(v.s, v.c, self);
    for (int k = 0; k < 2; ++k) { fx[k] += wp.fx[k]; fy[k] += wp.fy[k]; touching += wp.touching[k]; }
    fcount += force_orientation(v.s, v.c, self).total;
    const Coordination zp = coordination(v.s, v.c, self, 0, true);
    zsum += zp.z * zp.particles; nsum += zp.particles;
    const StripeProfile vp = velocity_profile(v.s, self, 0, kLy, 1.0);
    for (int k = 0; k < ref.size(); ++k) a[k] += vp.area[k];
  }
  auto expect_tensor = [](const Tensor2 &x, const Tensor2 &y) {
    EXPECT_NEAR(x.xx, y.xx, 1e-12); EXPECT_NEAR(x.xy, y.xy, 1e-12);
    EXPECT_NEAR(x.yx, y.yx, 1e-12); EXPECT_NEAR(x.yy, y.yy, 1e-12);
  };
  expect_tensor(g.c, G.c); expect_tensor(g.f, G.f); expect_tensor(g.r, G.r);
  for (int k = 0; k < 2; ++k) { EXPECT_NEAR(fx[k], W.fx[k], 1e-12); EXPECT_NEAR(fy[k], W.fy[k], 1e-12); }
  EXPECT_EQ(touching, W.touching[0] + W.touching[1]);
  EXPECT_EQ(fcount, F.total);
  EXPECT_EQ(nsum, Z.particles);
  EXPECT_NEAR(zsum, Z.z * Z.particles, 1e-9);
  for (int k = 0; k < ref.size(); ++k) EXPECT_NEAR(a[k], ref.area[k], 1e-12);
}
