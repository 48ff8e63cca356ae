// The 3D single-contact problem (local3d.hpp): cone projection, natural-map residual,
// and the local solve on problems with a known answer and on random ones.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "nscd/ncp/local3d.hpp"

namespace {

using nscd::ContactState3D;
using nscd::natural_residual2_3d;
using nscd::project_cone_3d;
using nscd::solve_local_3d;

bool in_cone(double mu, const double r[3], double tol = 1e-12)
{
  return std::hypot(r[1], r[2]) <= mu * r[0] + tol * (1 + std::abs(r[0]));
}

double residual(const double W[9], const double q[3], double mu, const double r[3])
{
  double u[3];
  for (int a = 0; a < 3; ++a) u[a] = W[3 * a] * r[0] + W[3 * a + 1] * r[1] + W[3 * a + 2] * r[2] + q[a];
  return std::sqrt(natural_residual2_3d(mu, r, u));
}

TEST(Cone3D, InsideStaysIdempotentPolarToZero)
{
  std::mt19937 gen(7);
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(0.05, 2.0);
  for (int k = 0; k < 2000; ++k) {
    const double mu = U(gen);
    double x[3] = {N(gen), N(gen), N(gen)};
    double p[3] = {x[0], x[1], x[2]};
    project_cone_3d(mu, p);
    // the image is in the cone
    EXPECT_TRUE(in_cone(mu, p)) << k;
    // idempotent
    double pp[3] = {p[0], p[1], p[2]};
    project_cone_3d(mu, pp);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(pp[a], p[a], 1e-14 * (1 + std::abs(p[a])));
    // x - P(x) is in the polar cone: orthogonal to P(x) and -(x - P(x)) in the dual cone
    const double d[3] = {x[0] - p[0], x[1] - p[1], x[2] - p[2]};
    EXPECT_NEAR(d[0] * p[0] + d[1] * p[1] + d[2] * p[2], 0.0, 1e-12);
    EXPECT_LE(mu * std::hypot(d[1], d[2]), -d[0] + 1e-12);
    // a point of the polar cone {mu ||t|| <= -n} maps to 0
    const double s = U(gen);
    double y[3] = {-(mu * std::hypot(x[1], x[2]) + s), x[1], x[2]};
    project_cone_3d(mu, y);
    EXPECT_EQ(y[0], 0.0);
    EXPECT_EQ(y[1], 0.0);
    EXPECT_EQ(y[2], 0.0);
    // a point inside stays
    double z[3] = {std::hypot(x[1], x[2]) / mu + s, x[1], x[2]};
    const double z0[3] = {z[0], z[1], z[2]};
    project_cone_3d(mu, z);
    for (int a = 0; a < 3; ++a) EXPECT_EQ(z[a], z0[a]);
  }
}

TEST(Cone3D, KnownProjection)
{
  // (n, t) = (0, 2, 0), mu = 1: n' = (1*2 + 0)/2 = 1, t' = (1, 0).
  double r[3] = {0, 2, 0};
  project_cone_3d(1.0, r);
  EXPECT_DOUBLE_EQ(r[0], 1.0);
  EXPECT_DOUBLE_EQ(r[1], 1.0);
  EXPECT_DOUBLE_EQ(r[2], 0.0);
}

TEST(Local3D, NaturalResidualZeroAtSolutions)
{
  // open: r = 0, u_n > 0
  const double r0[3] = {0, 0, 0}, u0[3] = {1, 0.3, -0.2};
  EXPECT_EQ(natural_residual2_3d(0.5, r0, u0), 0.0);
  // stick: u = 0, r inside
  const double r1[3] = {1, 0.1, 0.2}, u1[3] = {0, 0, 0};
  EXPECT_EQ(natural_residual2_3d(0.5, r1, u1), 0.0);
  // slide: r on the boundary opposite to u_T, u_n = 0
  const double r2[3] = {2, -0.6, -0.8}, u2[3] = {0, 3, 4};  // mu = 0.5: ||r_T|| = 1 = mu r_n
  EXPECT_NEAR(natural_residual2_3d(0.5, r2, u2), 0.0, 1e-28);
  // not a solution: sliding the wrong way
  const double r3[3] = {2, 0.6, 0.8};
  EXPECT_GT(natural_residual2_3d(0.5, r3, u2), 1e-2);
}

TEST(Local3D, KnownStickAndSlide)
{
  const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  {
    // stick: r = -q, inside the cone (||q_T|| = 0.1 <= 0.5 * 1)
    const double q[3] = {-1, 0.06, -0.08};
    double r[3] = {0, 0, 0};
    EXPECT_EQ(solve_local_3d(I, q, 0.5, r), ContactState3D::Stick);
    EXPECT_NEAR(r[0], 1.0, 1e-15);
    EXPECT_NEAR(r[1], -0.06, 1e-15);
    EXPECT_NEAR(r[2], 0.08, 1e-15);
  }
  {
    // slide: W = I, q = (-1, 3, 4), mu = 0.5 -> r_n = 1, r_T = -0.5 (0.6, 0.8),
    // u_T = q_T + r_T = (2.7, 3.6) (parallel to q_T).
    const double q[3] = {-1, 3, 4};
    double r[3] = {0, 0, 0};
    EXPECT_EQ(solve_local_3d(I, q, 0.5, r), ContactState3D::Slide);
    EXPECT_NEAR(r[0], 1.0, 1e-13);
    EXPECT_NEAR(r[1], -0.3, 1e-13);
    EXPECT_NEAR(r[2], -0.4, 1e-13);
    EXPECT_LT(residual(I, q, 0.5, r), 1e-13);
  }
  {
    // open
    const double q[3] = {0.5, 3, 4};
    double r[3] = {1, 1, 1};
    EXPECT_EQ(solve_local_3d(I, q, 0.5, r), ContactState3D::Open);
    EXPECT_EQ(r[0], 0.0);
  }
  {
    // slide with coupling: W = [[2, 0.5, 0], [0.5, 1, 0], [0, 0, 1]], q = (-2, -5, 0),
    // mu = 0.3. Sliding along -T1 (u_T1 < 0): r = rho (1, +mu, 0),
    // u_n = 2 rho + 0.5 mu rho - 2 = 0 -> rho = 2 / 2.15;
    // u_T1 = 0.5 rho + mu rho - 5 < 0, u_T2 = 0.
    const double W[9] = {2, 0.5, 0, 0.5, 1, 0, 0, 0, 1};
    const double q[3] = {-2, -5, 0};
    double r[3] = {0, 0, 0};
    EXPECT_EQ(solve_local_3d(W, q, 0.3, r), ContactState3D::Slide);
    const double rho = 2.0 / 2.15;
    EXPECT_NEAR(r[0], rho, 1e-12);
    EXPECT_NEAR(r[1], 0.3 * rho, 1e-12);
    EXPECT_NEAR(r[2], 0.0, 1e-12);
  }
  {
    // frictionless
    const double q[3] = {-2, 1, 1};
    double r[3];
    solve_local_3d(I, q, 0.0, r);
    EXPECT_EQ(r[0], 2.0);
    EXPECT_EQ(r[1], 0.0);
  }
}

TEST(Local3D, RandomProblemsSolvedToRoundoff)
{
  std::mt19937 gen(11);
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(0.05, 1.5), S(-8, 2);
  int slides = 0, sticks = 0, iterated = 0;
  for (int k = 0; k < 3000; ++k) {
    // SPD W = A A^T + eps I, scaled over many orders of magnitude (FCLIB files range from
    // 1e-5 to 1e3)
    double A[9], W[9];
    for (double &a : A) a = N(gen);
    const double scale = std::pow(10.0, S(gen));
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int l = 0; l < 3; ++l) s += A[3 * i + l] * A[3 * j + l];
        W[3 * i + j] = scale * (s + (i == j ? 0.1 : 0.0));
      }
    const double q[3] = {-std::abs(N(gen)), 3 * N(gen), 3 * N(gen)};
    const double mu = U(gen);
    double r[3] = {0, 0, 0};
    const ContactState3D st = solve_local_3d(W, q, mu, r);
    slides += st == ContactState3D::Slide;
    sticks += st == ContactState3D::Stick;
    iterated += st == ContactState3D::Iterated;
    EXPECT_TRUE(in_cone(mu, r, 1e-10)) << k;
    const double rn = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    EXPECT_LT(residual(W, q, mu, r), 1e-10 * std::max(rn, qn)) << k << " state " << nscd::to_string(st);
  }
  EXPECT_GT(slides, 100);
  EXPECT_GT(sticks, 100);
  EXPECT_LT(iterated, 30);  // the enumeration should be exact nearly always
}

// ---- non-isotropic blocks (full 3x3 W with normal-tangent coupling) ----

// The slide conditions of a returned r, checked directly (not through the natural map):
// r on the cone's surface, u_n = 0, u_T opposite to r_T.
void expect_slide_solution(const double W[9], const double q[3], double mu, const double r[3], double tol)
{
  double u[3];
  for (int a = 0; a < 3; ++a) u[a] = W[3 * a] * r[0] + W[3 * a + 1] * r[1] + W[3 * a + 2] * r[2] + q[a];
  const double rn = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  const double un = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) + std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
  EXPECT_GT(r[0], 0.0);
  EXPECT_NEAR(std::hypot(r[1], r[2]), mu * r[0], tol * rn);          // on the surface
  EXPECT_NEAR(u[0], 0.0, tol * un);                                   // u_n = 0
  const double ut = std::hypot(u[1], u[2]), rt = std::hypot(r[1], r[2]);
  EXPECT_GT(ut, 0.0);
  EXPECT_NEAR((u[1] * r[1] + u[2] * r[2]) / (ut * rt), -1.0, tol);    // u_T = -lambda r_T / |r_T|
}

// Diagonal blocks of tests/data/fclib/fc3d-fclib-boxes-stack-48.hdf5 (contacts 2, 6, 13)
// and fc3d-lmgc90-periobox-60.hdf5 (contacts 0, 7), printed with %.17g: not diagonal,
// not isotropic, two of them with a normal-tangent coupling of a third of the diagonal.
const double kFileBlocks[5][9] = {
  {339.29790915127364, -116.12947194210636, 116.11130046723599, -116.12947194210635, 332.32611048586421,
   119.64895311064329, 116.11130046723601, 119.64895311064329, 332.36355779446319},
  {678.59581830699813, 1.1585398763773895, -1.1583585899054754, 1.1585398763773895, 695.53628697860381,
   239.29790622346718, -1.1583585899054896, 239.29790622346718, 695.61118159886814},
  {439.15817281691244, 1.2919380341785828e-08, 1.1947693920942015, 1.2919380341785828e-08, 695.35846971897831,
   -6.1026558595486636e-10, 1.1947693920942015, -6.1026558595486636e-10, 456.20029690206593},
  {1.0231321373347495e-05, 3.2981695103321087e-06, -3.4119441254701564e-06, 3.2981695103321091e-06,
   6.6980998669076437e-06, 3.3916834653671754e-06, -3.4119441254701556e-06, 3.3916834653671749e-06,
   1.0030463551606538e-05},
  {5.9892687726720726e-06, -1.4749653805534279e-06, -3.1195422902635783e-06, -1.4749653805534277e-06,
   7.4398665896406215e-06, -1.5388242493728795e-06, -3.1195422902635783e-06, -1.5388242493728795e-06,
   5.8679249194136761e-06},
};

// Manufactured solutions on the file blocks: pick r* and u* satisfying the Coulomb law
// (stick: r* inside the cone, u* = 0; slide: r* = rho (1, mu cos phi, mu sin phi),
// u* = (0, -lambda cos phi, -lambda sin phi)), set q = u* - W r*, and ask for r*. With
// mu <= 0.5 on these blocks (condition <= 4.5) the local problem has one solution, so the
// returned r must be r* itself.
TEST(Local3D, ManufacturedSolutionsOnFileBlocks)
{
  std::mt19937 gen(5);
  std::uniform_real_distribution<double> U(0, 1), Phi(0, 6.283185307179586);
  int slides = 0, sticks = 0;
  for (int b = 0; b < 5; ++b) {
    const double *W = kFileBlocks[b];
    const double wscale = std::abs(W[0]);
    for (int k = 0; k < 400; ++k) {
      const double mu = 0.1 + 0.4 * U(gen);
      const double rho = 0.1 + U(gen), phi = Phi(gen);
      double rs[3], us[3];
      const bool slide = k % 2 == 0;
      if (slide) {
        rs[0] = rho; rs[1] = rho * mu * std::cos(phi); rs[2] = rho * mu * std::sin(phi);
        const double lambda = wscale * (0.01 + U(gen));
        us[0] = 0; us[1] = -lambda * std::cos(phi); us[2] = -lambda * std::sin(phi);
      } else {
        const double f = 0.95 * U(gen);  // strictly inside
        rs[0] = rho; rs[1] = f * rho * mu * std::cos(phi); rs[2] = f * rho * mu * std::sin(phi);
        us[0] = us[1] = us[2] = 0;
      }
      double q[3];
      for (int a = 0; a < 3; ++a) q[a] = us[a] - (W[3 * a] * rs[0] + W[3 * a + 1] * rs[1] + W[3 * a + 2] * rs[2]);
      double r[3] = {0, 0, 0};
      const ContactState3D st = solve_local_3d(W, q, mu, r);
      EXPECT_EQ(st, slide ? ContactState3D::Slide : ContactState3D::Stick) << b << " " << k;
      slides += st == ContactState3D::Slide;
      sticks += st == ContactState3D::Stick;
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(r[a], rs[a], 1e-11 * rho) << b << " " << k << " component " << a;
      const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
      EXPECT_LT(residual(W, q, mu, r), 1e-13 * std::max(rho, qn)) << b << " " << k;
      if (slide) expect_slide_solution(W, q, mu, r, 1e-11);
    }
  }
  EXPECT_EQ(slides, 1000);
  EXPECT_EQ(sticks, 1000);
}

// Two slide roots inside one cell of the 96-angle grid (G(phi) keeps its sign at the
// cell's ends): the grid alone misses both, and the projected fixed point stalled at a
// relative residual of 2e-5 and 1.4e-6 here. The companion-matrix roots (step 3b) solve
// them to round-off. (Cases 41849 of seed 11 and 57501 of seed 12 of the random test.)
TEST(Local3D, TwoSlideRootsInOneGridCell)
{
  struct Hard {
    double W[9], q[3], mu;
  };
  const Hard cases[] = {
    {{35.26435881597186, 28.727797526049716, -4.8144467440125718, 28.727797526049716, 44.181974843838844,
      -10.007317943718931, -4.8144467440125718, -10.007317943718931, 34.136697370493977},
     {-0.19100212457587079, 4.0626778000457655, 2.3622749093635349},
     1.4257919778848194},
    {{0.020121290846149543, 0.0068629766865255896, 0.04448572610344817, 0.0068629766865255896,
      0.015379583953628177, 0.016639002137377418, 0.04448572610344817, 0.016639002137377418,
      0.11489465052937176},
     {-0.062372217399521507, 3.7518917995706813, 0.46700129791395695},
     1.433365006840519},
  };
  for (const Hard &h : cases) {
    // the two roots really share a cell: no sign change of G on the grid near them, but
    // the exact root finder finds roots there
    double phis[4];
    const int nr = nscd::detail3d::slide_roots_exact(h.W, h.q, h.mu, phis);
    EXPECT_GE(nr, 2);
    double r[3] = {0, 0, 0};
    const ContactState3D st = solve_local_3d(h.W, h.q, h.mu, r);
    EXPECT_EQ(st, ContactState3D::Slide);
    const double rn = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    const double qn = std::sqrt(h.q[0] * h.q[0] + h.q[1] * h.q[1] + h.q[2] * h.q[2]);
    EXPECT_LT(residual(h.W, h.q, h.mu, r), 1e-13 * std::max(rn, qn));
    expect_slide_solution(h.W, h.q, h.mu, r, 1e-11);
  }
}

// slide_roots_exact against a fine scan of G(phi): every sign change of G on a 20000-point
// grid lies within one grid step of a returned root.
TEST(Local3D, ExactSlideRootsMatchAFineScan)
{
  std::mt19937 gen(3);
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(0.05, 1.5);
  const double two_pi = 6.283185307179586;
  int checked = 0;
  for (int k = 0; k < 300; ++k) {
    double A[9], W[9];
    for (double &a : A) a = N(gen);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int l = 0; l < 3; ++l) s += A[3 * i + l] * A[3 * j + l];
        W[3 * i + j] = s + (i == j ? 0.1 : 0.0);
      }
    const double q[3] = {-std::abs(N(gen)), 3 * N(gen), 3 * N(gen)};
    const double mu = U(gen);
    double phis[4];
    const int nr = nscd::detail3d::slide_roots_exact(W, q, mu, phis);
    constexpr int nf = 20000;
    double g0 = nscd::detail3d::slide_eval(W, q, mu, 0.0).G;
    for (int i = 1; i <= nf; ++i) {
      const double t = two_pi * i / nf;
      const double g1 = nscd::detail3d::slide_eval(W, q, mu, t).G;
      if ((g0 < 0) != (g1 < 0)) {
        double dmin = 10;
        for (int j = 0; j < nr; ++j) {
          double dd = std::fmod(std::abs(phis[j] - (t - 0.5 * two_pi / nf)), two_pi);
          dmin = std::min(dmin, std::min(dd, two_pi - dd));
        }
        EXPECT_LT(dmin, two_pi / nf) << k << " sign change at " << t;
        ++checked;
      }
      g0 = g1;
    }
  }
  EXPECT_GT(checked, 300);
}

// Ill-conditioned non-isotropic blocks (W = A A^T + eps I, eps down to 1e-4 of A A^T's
// scale, condition up to ~1e4) and mu up to 1.5: the natural-map residual of every
// returned r is round-off relative to max(||r||, ||q||).
TEST(Local3D, IllConditionedBlocksSolvedToRoundoff)
{
  std::mt19937 gen(12);
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(0.05, 1.5), S(-8, 2), E(-3, 0);
  int iterated = 0;
  double worst = 0;
  for (int k = 0; k < 60000; ++k) {
    double A[9], W[9];
    for (double &a : A) a = N(gen);
    const double scale = std::pow(10.0, S(gen));
    const double eps = 0.1 * std::pow(10.0, E(gen));
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int l = 0; l < 3; ++l) s += A[3 * i + l] * A[3 * j + l];
        W[3 * i + j] = scale * (s + (i == j ? eps : 0.0));
      }
    const double q[3] = {-std::abs(N(gen)), 3 * N(gen), 3 * N(gen)};
    const double mu = U(gen);
    double r[3] = {0, 0, 0};
    const ContactState3D st = solve_local_3d(W, q, mu, r);
    iterated += st == ContactState3D::Iterated;
    EXPECT_TRUE(in_cone(mu, r, 1e-10)) << k;
    const double rn = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    const double rel = residual(W, q, mu, r) / std::max(rn, qn);
    worst = std::max(worst, rel);
    EXPECT_LT(rel, 1e-12) << k << " state " << nscd::to_string(st);
  }
  std::printf("  ill-conditioned blocks: worst relative residual %.2e, fallback used %d times of 60000\n", worst,
              iterated);
  EXPECT_LT(iterated, 20);
}

} // namespace
