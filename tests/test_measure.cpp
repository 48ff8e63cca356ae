// Tests of the measurements of thesis 5.4 (measure.hpp) on one rank (MPI_COMM_SELF):
// disk-stripe geometry against quadrature, hand-built contact networks with stress tensors,
// wall forces, f(phi), P(N) and Z worked out by hand, the velocity profile of a rotating
// disk, and the identity "stripe sums = global stress" on a random configuration.
// The partition-independence tests are in test_measure_mpi.cpp.
#include "nscd/measure/measure.hpp"
#include "nscd_test.hpp"

#include <cmath>
#include <random>

using namespace nscd;

namespace {

const MPI_Comm self = MPI_COMM_SELF;

// Midpoint rule in y of int_a^b g(y) 2 sqrt(r^2 - y^2) dy (independent of the closed forms).
template <class G>
double chord_quadrature(double r, double a, double b, G g, int n = 200000)
{
  a = std::max(a, -r); b = std::min(b, r);
  if (b <= a) return 0;
  const double h = (b - a) / n;
  double s = 0;
  for (int k = 0; k < n; ++k) {
    const double y = a + (k + 0.5) * h;
    s += g(y) * 2 * std::sqrt(std::max(0.0, r * r - y * y));
  }
  return s * h;
}

ContactRow row(int i, int j, double nx, double ny, double rn, double rt)
{
  ContactRow k{};
  k.i = i; k.j = j; k.nx = nx; k.ny = ny; k.rn = rn; k.rt = rt;
  return k;
}

void add_rows(ContactList &l, std::vector<ContactRow> rows)
{
  l.row.assign(rows.begin(), rows.end());
  l.n_owned = l.size();
}

Wall horizontal_wall(double pos, int side)
{
  Wall w;
  w.axis = 1; w.pos = pos; w.side = side;
  return w;
}

void expect_tensor(const Tensor2 &t, double xx, double xy, double yx, double yy, double tol,
                   const char *what)
{
  EXPECT_NEAR(t.xx, xx, tol) << what;
  EXPECT_NEAR(t.xy, xy, tol) << what;
  EXPECT_NEAR(t.yx, yx, tol) << what;
  EXPECT_NEAR(t.yy, yy, tol) << what;
}

void expect_tensor(const Tensor2 &t, const Tensor2 &e, double tol, const char *what)
{
  expect_tensor(t, e.xx, e.xy, e.yx, e.yy, tol, what);
}

} // namespace

TEST(MeasureGeometry, DiskStripeAreaAndMomentMatchQuadrature)
{
  const double r = 0.7;
  const double cuts[][2] = {{-1, 1},    {-0.7, 0.7}, {-0.2, 0.3}, {0.5, 0.69}, {-0.69, -0.6},
                            {0.6, 2.0}, {-3, -0.5},  {0.8, 1.0},  {-1, -0.75}, {0.1, 0.1}};
  for (const auto &c : cuts) {
    const double a = c[0], b = c[1];
    const double S = chord_quadrature(r, a, b, [](double) { return 1.0; });
    const double M = chord_quadrature(r, a, b, [](double y) { return y; });
    EXPECT_NEAR(disk_stripe_area(r, a, b), S, 1e-8) << a << " " << b;
    EXPECT_NEAR(disk_stripe_moment(r, a, b), M, 1e-8) << a << " " << b;
  }
  EXPECT_NEAR(disk_stripe_area(r, -5, 5), M_PI * r * r, 1e-14);
  EXPECT_NEAR(disk_stripe_moment(r, -5, 5), 0, 1e-14);
  EXPECT_NEAR(disk_area_below(r, 0), 0.5 * M_PI * r * r, 1e-14);
  // The upper half-disk: area pi r^2 / 2, centroid 4 r / (3 pi).
  EXPECT_NEAR(disk_stripe_moment(r, 0, r) / disk_stripe_area(r, 0, r), 4 * r / (3 * M_PI), 1e-14);
  EXPECT_EQ(disk_stripe_area(r, 0.8, 0.9), 0.0);
  EXPECT_EQ(disk_stripe_area(r, 0.3, 0.2), 0.0);
}

// Two unit disks side by side on a bottom wall, the left one also touching a left wall.
//   disk 0 at (1,1), disk 1 at (3,1); pp (0,1): n = (1,0), rn = 0.2, rt = 0.1;
//   bottom wall: n = (0,-1), t = (1,0), rn = 0.5, rt = 0.3; left wall: n = (-1,0), t = (0,-1),
//   rn = 0.4, rt = 0.1; dt = 0.1.
// Forces (rn n + rt t)/dt: pp (2,1), bottom (3,-5), left (-4,-1); r F(x)n per contact:
//   pp: xx 2, yx 1 (to both disks); bottom: xy -3, yy 5; left: xx 4, yx 1.
class HandBuilt : public ::testing::Test {
protected:
  Scene s;
  Contacts c;
  void SetUp() override
  {
    s.dt = 0.1;
    s.box = Box{0, 4, 0, 3, false};
    s.p.add_disk(0, 1, 1, 1, 1.0, 0.3, 0.0, 2.0);
    s.p.add_disk(1, 3, 1, 1, 1.0, 0.1, 0.2, 0.0);
    s.p.n_native = 2;
    Wall left;
    left.axis = 0; left.pos = 0; left.side = +1;
    s.walls = {horizontal_wall(0, +1), horizontal_wall(3, -1), left};
    add_rows(c.pp, {row(0, 1, 1, 0, 0.2, 0.1)});
    add_rows(c.pw, {row(0, 0, 0, -1, 0.5, 0.3), row(0, 2, -1, 0, 0.4, 0.1)});
  }
};

TEST_F(HandBuilt, SampleRegionIsBetweenTheWalls)
{
  s.box.yhi = 5;  // the top wall, not the box, bounds the sample in y
  const Region g = sample_region(s);
  EXPECT_EQ(g.ylo, 0); EXPECT_EQ(g.yhi, 3);
  EXPECT_EQ(g.xlo, 0); EXPECT_EQ(g.xhi, 4);  // one vertical wall only: box extent
  EXPECT_NEAR(solid_fraction(s, self), 2 * M_PI / 12, 1e-14);
}

TEST_F(HandBuilt, ParticleStressTensors)
{
  const ParticleStress ps = particle_stress(s, c, self);  // delta v about the mean (0.2, 0.1)
  ASSERT_EQ(ps.c.size(), 2u);
  const double ip = 1 / M_PI;
  expect_tensor(ps.c[0], 6 * ip, -3 * ip, 2 * ip, 5 * ip, 1e-14, "contact 0");
  expect_tensor(ps.c[1], 2 * ip, 0, 1 * ip, 0, 1e-14, "contact 1");
  // m = pi, A = pi: sigma_f = dv (x) dv, dv0 = (0.1,-0.1), dv1 = (-0.1, 0.1).
  expect_tensor(ps.f[0], 0.01, -0.01, -0.01, 0.01, 1e-14, "kinetic 0");
  expect_tensor(ps.f[1], 0.01, -0.01, -0.01, 0.01, 1e-14, "kinetic 1");
  // (1/A) I w^2 / 2 with I = pi/2, w = 2: 1.
  expect_tensor(ps.r[0], 1, 0, 0, 1, 1e-14, "rotation 0");
  expect_tensor(ps.r[1], 0, 0, 0, 0, 1e-14, "rotation 1");
  EXPECT_NEAR(ps.ref_vx[1], 0.2, 1e-15);
  EXPECT_NEAR(ps.ref_vy[1], 0.1, 1e-15);
}

TEST_F(HandBuilt, GlobalStressAndMuEff)
{
  const StressParts g = global_stress(s, c, self);  // area 4 x 3
  expect_tensor(g.c, 8.0 / 12, -3.0 / 12, 3.0 / 12, 5.0 / 12, 1e-14, "contact");
  const double k = 2 * M_PI * 0.01 / 12;
  expect_tensor(g.f, k, -k, -k, k, 1e-14, "kinetic");
  expect_tensor(g.r, M_PI / 12, 0, 0, M_PI / 12, 1e-14, "rotation");
  EXPECT_NEAR(mu_eff(g), (3 + 0.02 * M_PI) / (5 + 1.02 * M_PI), 1e-14);
  const StressParts g2 = global_stress(s, c, self, nullptr, 6.0);  // explicit area
  EXPECT_NEAR(g2.c.yy, 5.0 / 6, 1e-14);
}

TEST_F(HandBuilt, WallForcesAndTheirTimeAverage)
{
  const WallForces wf = wall_forces(s, c, self);
  ASSERT_EQ(wf.fx.size(), 3u);
  EXPECT_NEAR(wf.fx[0], 3, 1e-14); EXPECT_NEAR(wf.fy[0], -5, 1e-14);
  EXPECT_NEAR(wf.fn[0], 5, 1e-14); EXPECT_NEAR(wf.ft[0], 3, 1e-14);
  EXPECT_EQ(wf.touching[0], 1);
  EXPECT_NEAR(wf.vt[0], 0.3, 1e-15);
  EXPECT_NEAR(wf.w[0], 2, 1e-15);
  EXPECT_NEAR(wf.vs[0], 0.3 + 1 * 2, 1e-15);  // bottom: v_x + r w (5.10)
  EXPECT_EQ(wf.touching[1], 0); EXPECT_EQ(wf.fn[1], 0);
  EXPECT_NEAR(wf.fn[2], 4, 1e-14); EXPECT_NEAR(wf.ft[2], 1, 1e-14);  // vertical: n along x
  EXPECT_NEAR(wf.vt[2], 0.0, 1e-15);
  EXPECT_NEAR(wf.vs[2], 0.0 - 2 * 1, 1e-15);  // left wall: v_y + w r n_x, n_x = -1
  EXPECT_EQ(wall_forces(s, c, self, 0.6).touching[0], 0);  // rn = 0.5 is below rn_min

  WallFrictionAverage avg;
  EXPECT_TRUE(std::isnan(avg.mu_eff()));
  avg.add(wf);              // bottom 3/5, top 0/0 (the vertical wall is not counted)
  c.pw.row[0].rt = -0.1;    // |F_T| = 1, |F_N| = 5
  avg.add(wall_forces(s, c, self), 3.0);
  EXPECT_NEAR(avg.samples, 2 + 2 * 3.0, 1e-15);
  EXPECT_NEAR(avg.mu_eff(), (3 + 3 * 1.0) / (5 + 3 * 5.0), 1e-14);
  EXPECT_NEAR(avg.fn(), (5 + 3 * 5.0) / 8, 1e-14);
}

// A column of two unit disks between walls y = 0 and y = 4 in a periodic box of width 2, in
// force equilibrium under the top-wall load P Lx with a shear traction T: sigma_yy = P and
// -sigma_xy / sigma_yy = T / (P Lx), the wall ratio of Eq. 5.7.
TEST(MeasureStress, StaticColumnGivesWallPressureAndWallFriction)
{
  Scene s;
  s.dt = 0.01;
  s.box = Box{0, 2, -1, 6, true};
  s.walls = {horizontal_wall(0, +1), horizontal_wall(4, -1)};
  s.p.add_disk(0, 0.5, 1, 1, 1.0);
  s.p.add_disk(1, 0.5, 3, 1, 1.0);
  s.p.n_native = 2;
  const double P = 0.25, Lx = 2, T = 0.1;
  const double rn = P * Lx * s.dt, rt = T * s.dt;
  Contacts c;
  // Bottom wall: t = (1,0), the wall pushes the particle by -rt t (to -x).
  // Top wall: t = (-1,0), the particle is dragged to +x. pp: the top disk feels rt t = -x.
  add_rows(c.pw, {row(0, 0, 0, -1, rn, rt), row(1, 1, 0, 1, rn, rt)});
  add_rows(c.pp, {row(0, 1, 0, 1, rn, rt)});
  const StressParts g = global_stress(s, c, self);
  EXPECT_NEAR(g.c.yy, P, 1e-13);
  EXPECT_NEAR(g.c.xx, 0, 1e-13);
  EXPECT_LT(g.c.xy, 0);
  EXPECT_NEAR(mu_eff(g), T / (P * Lx), 1e-12);
  const WallForces wf = wall_forces(s, c, self);
  EXPECT_NEAR(wf.fn[1] / Lx, P, 1e-13);
  EXPECT_NEAR(wf.ft[1] / wf.fn[1], mu_eff(g), 1e-12);
  // The bulk of the stripe profile carries the same stress.
  const StripeProfile sp = stripe_profile(s, c, self, 0, 4, 1);
  EXPECT_NEAR(bulk_stress(sp, -10, 10).c.yy, P, 1e-13);
  EXPECT_NEAR(mu_eff(bulk_stress(sp, -10, 10)), T / (P * Lx), 1e-12);
}

// Eq. 5.1 for one disk rotating counter-clockwise: v_x(y) = v_x - w (y - y_c).
TEST(MeasureProfile, RotatingDiskVelocityProfile)
{
  Scene s;
  s.box = Box{-2, 2, -5, 5, true};
  const double yc = 0.3, r = 1, v = 0.5, w = 2;
  s.p.add_disk(0, 0, yc, r, 1.0, v, 0.1, w);
  s.p.n_native = 1;
  const StripeProfile p = velocity_profile(s, self, yc - r, yc + r, 0.5);
  ASSERT_EQ(p.size(), 4);
  for (int k = 0; k < 4; ++k) {
    const double a = yc - r + 0.5 * k - yc, b = a + 0.5;
    const double S = chord_quadrature(r, a, b, [](double) { return 1.0; });
    const double V = chord_quadrature(r, a, b, [&](double y) { return v - w * y; });
    EXPECT_NEAR(p.area[k], S, 1e-8);
    EXPECT_NEAR(p.vx[k], V / S, 1e-7) << k;
    EXPECT_NEAR(p.ux[k], v, 1e-15);
    EXPECT_NEAR(p.uy[k], 0.1, 1e-15);
    EXPECT_NEAR(p.nu[k], S / (4 * 0.5), 1e-8);
  }
  EXPECT_LT(p.vx[3], v);  // the top moves backwards
  EXPECT_GT(p.vx[0], v);
  EXPECT_NEAR(p.vx[0] - v, v - p.vx[3], 1e-12);  // symmetric stripes about the centre
  // An empty stripe and one partly above the grid.
  const StripeProfile q = velocity_profile(s, self, 1.0, 3.0, 1.0);
  EXPECT_NEAR(q.area[0], disk_stripe_area(r, 0.7, 1.7), 1e-14);
  EXPECT_EQ(q.area[1], 0);
  EXPECT_EQ(q.vx[1], 0);
}

TEST(MeasureProfile, ShearRateAndInertialNumber)
{
  StripeProfile p;
  for (int k = 0; k < 8; ++k) {
    p.y.push_back(k + 0.5);
    p.area.push_back(k == 4 ? 0 : 1);
    // Noise orthogonal to the line over stripes 2, 3, 5, 6: it leaves the slope unchanged.
    const double noise = (k == 2 || k == 6) ? 0.01 : ((k == 3 || k == 5) ? -0.01 : 0);
    p.vx.push_back(2 * p.y.back() + 1 + noise);
  }
  p.vx[0] = 50;   // outside the bulk window
  p.vx[4] = -50;  // empty stripe
  EXPECT_NEAR(shear_rate(p, 2, 7), 2.0, 1e-12);  // stripes 2, 3, 5, 6
  EXPECT_GT(std::abs(shear_rate(p, 0, 7) - 2.0), 0.1);  // the outlier is inside this window
  EXPECT_TRUE(std::isnan(shear_rate(p, 3, 5)));  // stripe 3 and the empty stripe 4
  // I = |gamma_dot| sqrt(m / P) (thesis Eq. 3.3), m the largest disk's mass.
  EXPECT_NEAR(inertial_number(-2.0, M_PI / 4, 0.25), 2.0 * std::sqrt(M_PI), 1e-14);
  EXPECT_NEAR(inertial_number(0.1, 4.0, 0.25), 0.1 * 4.0, 1e-15);
}

// Random disks fully inside [0, 8] with random (non-equilibrium) impulses: the stripe profile
// integrates to the global stress and to the per-particle stresses, part by part.
TEST(MeasureStress, StripeSumsEqualGlobalStress)
{
  Scene s;
  s.dt = 0.02;
  s.box = Box{0, 10, -2, 12, true};
  s.walls = {horizontal_wall(0, +1), horizontal_wall(8, -1)};
  std::mt19937 gen(7);
  std::uniform_real_distribution<double> U(0, 1);
  const int N = 60;
  for (int i = 0; i < N; ++i) {
    const double r = 0.4 + 0.1 * U(gen);
    s.p.add_disk(i, 10 * U(gen), r + (8 - 2 * r) * U(gen), r, 1.0, U(gen) - 0.5, U(gen) - 0.5,
                 2 * U(gen) - 1);
  }
  s.p.n_native = N;
  Contacts c;
  std::vector<ContactRow> pp, pw;
  for (int a = 0; a < 150; ++a) {
    const int i = (int)(N * U(gen)) % N, j = (i + 1 + (int)((N - 1) * U(gen))) % N;
    const double phi = 2 * M_PI * U(gen);
    pp.push_back(row(i, j, std::cos(phi), std::sin(phi), U(gen), U(gen) - 0.5));
  }
  for (int i = 0; i < N; i += 7) pw.push_back(row(i, i % 2, 0, i % 2 ? 1 : -1, U(gen), U(gen) - 0.5));
  add_rows(c.pp, pp);
  add_rows(c.pw, pw);

  const Region g = sample_region(s);
  double Atot = 0;
  for (int i = 0; i < N; ++i) Atot += M_PI * s.p.r[i] * s.p.r[i];
  for (double dy : {1.0, 0.7}) {  // 0.7: the last stripe is cut at yhi
    const StripeProfile p = stripe_profile(s, c, self, 0, 8, dy);
    const StressParts G = global_stress(s, c, self, &p);
    const ParticleStress ps = particle_stress(s, c, self, &p);
    StressParts sum, psum;
    double area = 0, mom = 0, vref = 0, nuw = 0;
    for (int k = 0; k < p.size(); ++k) {
      sum.c += p.area[k] * p.sc[k]; sum.f += p.area[k] * p.sf[k]; sum.r += p.area[k] * p.sr[k];
      area += p.area[k]; mom += p.area[k] * p.vx[k]; nuw += p.nu[k] * p.width * p.h[k];
    }
    for (int i = 0; i < N; ++i) {
      const double A = M_PI * s.p.r[i] * s.p.r[i];
      psum.c += A * ps.c[i]; psum.f += A * ps.f[i]; psum.r += A * ps.r[i];
      vref += A * s.p.vx[i];
    }
    EXPECT_NEAR(area, Atot, 1e-11);
    EXPECT_NEAR(nuw, Atot, 1e-11);
    EXPECT_NEAR(mom, vref, 1e-11);  // full disks: the rotation terms cancel
    EXPECT_NEAR(solid_fraction(s, self), Atot / g.area(), 1e-14);
    const StressParts B = bulk_stress(p, -1, 9);
    for (const Tensor2 *t : {&G.c, &G.f, &G.r}) ASSERT_TRUE(std::isfinite(t->xx + t->xy));
    expect_tensor((1 / g.area()) * sum.c, G.c, 1e-12, "stripes contact");
    expect_tensor((1 / g.area()) * sum.f, G.f, 1e-12, "stripes kinetic");
    expect_tensor((1 / g.area()) * sum.r, G.r, 1e-12, "stripes rotation");
    expect_tensor((1 / g.area()) * psum.c, G.c, 1e-12, "particles contact");
    expect_tensor((1 / g.area()) * psum.f, G.f, 1e-12, "particles kinetic");
    expect_tensor(B.c, G.c, 1e-12, "bulk contact");
    expect_tensor(B.f, G.f, 1e-12, "bulk kinetic");
    EXPECT_GT(std::abs(G.c.xy), 1e-3);  // the comparison is not between zeros
    EXPECT_GT(G.f.xx, 1e-4);
  }
}

// A hand-set network: directions of F = rn n + rt t folded into [0, pi), 18 bins of 10 deg.
TEST(MeasureNetwork, ForceOrientationHistogram)
{
  Scene s;
  for (int i = 0; i < 4; ++i) s.p.add_disk(i, i, 0, 0.5, 1.0);
  s.p.n_native = 4;
  s.walls = {horizontal_wall(-1, +1)};
  const double d = M_PI / 180;
  auto at = [&](int i, int j, double deg, double rn) {
    return row(i, j, std::cos(deg * d), std::sin(deg * d), rn, 0);
  };
  Contacts c;
  add_rows(c.pp, {at(0, 1, 15, 1), at(1, 2, 105, 2), at(2, 3, -75, 1), at(0, 2, 195, 3),
                  row(1, 3, 1, 0, 1, 1),  // n along x, F = (1, 1): 45 deg
                  at(0, 3, 45, 0)});      // inactive
  add_rows(c.pw, {at(0, 0, -90, 1)});     // 90 deg when walls are counted
  const Histogram h = force_orientation(s, c, self);
  ASSERT_EQ(h.size(), 18);
  EXPECT_NEAR(h.hi, M_PI, 1e-15);
  EXPECT_EQ(h.total, 5);
  for (int k = 0; k < 18; ++k) {
    const double want = (k == 1 || k == 10) ? 2 : (k == 4 ? 1 : 0);
    EXPECT_EQ(h.count[k], want) << "bin " << k;
  }
  const std::vector<double> pdf = h.pdf();
  EXPECT_NEAR(pdf[1], 2 / (5 * (M_PI / 18)), 1e-12);
  const Histogram hw = force_orientation(s, c, self, 18, 0, true);
  EXPECT_EQ(hw.total, 6);
  EXPECT_EQ(hw.count[9], 1);
  EXPECT_EQ(force_orientation(s, c, self, 18, 1.5).total, 2);  // rn > 1.5 only
}

TEST(MeasureNetwork, NormalForceDistribution)
{
  Scene s;
  s.dt = 0.5;
  for (int i = 0; i < 3; ++i) s.p.add_disk(i, i, 0, 0.5, 1.0);
  s.p.n_native = 3;
  Contacts c;
  // N = rn/dt = 1, 2, 4, 7, 16: <N> = 6, N/<N> = 1/6, 1/3, 2/3, 7/6, 8/3 (beyond 2.5).
  add_rows(c.pp, {row(0, 1, 1, 0, 0.5, 0), row(0, 1, 1, 0, 1.0, 0), row(1, 2, 1, 0, 2.0, 0),
                  row(1, 2, 1, 0, 3.5, 0), row(0, 2, 1, 0, 8.0, 0), row(0, 2, 1, 0, 0.0, 0)});
  const Histogram h = normal_force_distribution(s, c, self, 5, 2.5);
  EXPECT_NEAR(h.mean, 6, 1e-14);
  EXPECT_EQ(h.total, 5);
  EXPECT_EQ(h.overflow, 1);
  const double want[5] = {2, 1, 1, 0, 0};
  for (int k = 0; k < 5; ++k) EXPECT_EQ(h.count[k], want[k]) << "bin " << k;
  double integral = 0;
  for (double v : h.pdf()) integral += v * h.width();
  EXPECT_NEAR(integral, 4.0 / 5.0, 1e-14);
}

TEST(MeasureNetwork, CoordinationNumberAndRattlers)
{
  Scene s;
  for (int i = 0; i < 4; ++i) s.p.add_disk(i, i, 0, 0.5, 1.0);
  s.p.n_native = 4;
  s.walls = {horizontal_wall(-1, +1)};
  Contacts c;
  add_rows(c.pp, {row(0, 1, 1, 0, 1, 0), row(1, 2, 1, 0, 1, 0), row(0, 2, 1, 0, 0.3, 0),
                  row(2, 3, 1, 0, 0, 0)});  // the last is inactive: 3 is a rattler
  add_rows(c.pw, {row(3, 0, 0, -1, 1, 0)});
  const Coordination z = coordination(s, c, self);
  EXPECT_EQ(z.particles, 4);
  EXPECT_EQ(z.contacts, 3);
  EXPECT_EQ(z.rattlers, 1);
  EXPECT_NEAR(z.z, 6.0 / 4, 1e-15);
  EXPECT_NEAR(z.z_nr, 6.0 / 3, 1e-15);
  const Coordination zw = coordination(s, c, self, 0, true);  // the wall contact counts once
  EXPECT_NEAR(zw.z, 7.0 / 4, 1e-15);
  EXPECT_EQ(zw.rattlers, 1);
  EXPECT_EQ(zw.contacts, 4);
  const Coordination zt = coordination(s, c, self, 0.5);  // (0,2) drops out
  EXPECT_NEAR(zt.z, 4.0 / 4, 1e-15);
  EXPECT_EQ(zt.rattlers, 3);  // z = 1, 2, 1, 0
  EXPECT_NEAR(zt.z_nr, 2.0, 1e-15);
}
