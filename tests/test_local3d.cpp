// The 3D single-contact problem (local3d.hpp): cone projection, natural-map residual,
// and the local solve on problems with a known answer and on random ones.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "nscd/local3d.hpp"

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

} // namespace
