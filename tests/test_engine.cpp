// Engine physics on one rank: the single-contact solve case by case against hand-derived
// values, cell detection against brute force, the chain's exact forces, the lattice's
// exact forces, momentum conservation of a free cluster, every scene running.
#include "nscd/detect/detect.hpp"
#include "nscd/ncp/local2d.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>

using namespace nscd;

// ---- single contact (thesis 4.2.3, Fig. 4.3) ----------------------------------------
// W = diag(2, 5) (two unit-mass disks: Wnn = 1 + 1, Wtt = Wnn + r^2/I ...), hand values.
TEST(LocalSolve, OpenWhenGapStaysOpen)
{
  double rn = 7, rt = 3;
  EXPECT_EQ(solve_local_2d(2, 0, 5, 0.1, 4.0, 0.5, rn, rt), ContactState::Open);
  EXPECT_EQ(rn, 0);
  EXPECT_EQ(rt, 0);
}

TEST(LocalSolve, StickGivesZeroRelativeVelocity)
{
  // qn = -2, qt = 1: stick R = -W^-1 q = (1, -0.2); |Rt| = 0.2 <= 0.5 * 1.
  double rn, rt;
  EXPECT_EQ(solve_local_2d(2, 0, 5, -2, 1, 0.5, rn, rt), ContactState::Stick);
  EXPECT_DOUBLE_EQ(rn, 1.0);
  EXPECT_DOUBLE_EQ(rt, -0.2);
}

TEST(LocalSolve, SlidePlusAndMinus)
{
  // qt = 10: stick would need Rt = -2 > mu Rn = 0.5: slides with u_t > 0, Rt = -mu Rn.
  double rn, rt;
  EXPECT_EQ(solve_local_2d(2, 0, 5, -2, 10, 0.5, rn, rt), ContactState::SlidePlus);
  EXPECT_DOUBLE_EQ(rn, 1.0);
  EXPECT_DOUBLE_EQ(rt, -0.5);
  EXPECT_GT(5 * rt + 10, 0);  // u_t = Wtt Rt + qt = 7.5 > 0
  EXPECT_EQ(solve_local_2d(2, 0, 5, -2, -10, 0.5, rn, rt), ContactState::SlideMinus);
  EXPECT_DOUBLE_EQ(rn, 1.0);
  EXPECT_DOUBLE_EQ(rt, 0.5);
}

TEST(LocalSolve, CoupledWSlide)
{
  // W = [[2, 1], [1, 3]], q = (-1, 4), mu = 0.2. Stick: R = -W^-1 q = (1.4, -1.8): outside.
  // Slide+: Rn (2 - 0.2) = 1 -> Rn = 5/9, Rt = -1/9; u_t = 5/9 - 3/9 + 4 > 0.
  double rn, rt;
  EXPECT_EQ(solve_local_2d(2, 1, 3, -1, 4, 0.2, rn, rt), ContactState::SlidePlus);
  EXPECT_NEAR(rn, 5.0 / 9.0, 1e-15);
  EXPECT_NEAR(rt, -1.0 / 9.0, 1e-15);
  EXPECT_NEAR(natural_residual2_2d(0.2, rn, rt, 2 * rn + rt - 1, rn + 3 * rt + 4), 0.0, 1e-28);
}

TEST(LocalSolve, DiagonalKernelMatchesGeneral)
{
  std::mt19937_64 g(3);
  std::uniform_real_distribution<double> U(-3, 3), P(0.1, 4), M(0, 2);
  for (int k = 0; k < 2000; ++k) {
    const double Wnn = P(g), Wtt = P(g), qn = U(g), qt = U(g), mu = M(g);
    double rn1, rt1;
    ContactState s1 = solve_local_2d(Wnn, 0, Wtt, qn, qt, mu, rn1, rt1);
    // Kernel form: start from some R0, current u = W R0 + q.
    double rn = std::abs(U(g)), rt = U(g);
    const double un = Wnn * rn + qn, ut = Wtt * rt + qt;
    ContactState s2 = solve_local_2d_diag(1 / Wnn, 1 / Wtt, un, ut, mu, rn, rt);
    EXPECT_EQ((int)s1, (int)s2);
    EXPECT_NEAR(rn, rn1, 1e-12);
    EXPECT_NEAR(rt, rt1, 1e-12);
    EXPECT_LT(natural_residual2_2d(mu, rn, rt, Wnn * rn + qn, Wtt * rt + qt), 1e-20);
  }
}

TEST(LocalSolve, BranchlessKernelEqualsTheStatefulOne)
{
  // The sweep's branch-free kernel must give exactly (==) the values of the stateful one,
  // on every branch: open (sn <= 0, also exactly 0), stick, both slides, mu = 0, and the
  // boundary |st| = mu sn.
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> U(-3, 3), P(0.1, 4), M(0, 2);
  int seen[4] = {0, 0, 0, 0};
  for (int k = 0; k < 20000; ++k) {
    const double iWnn = P(g), iWtt = P(g), mu = k % 7 == 0 ? 0.0 : M(g);
    double un = U(g), ut = U(g);
    const double rn0 = std::abs(U(g)), rt0 = U(g);
    if (k % 11 == 0) un = rn0 / iWnn;                    // sn exactly 0
    if (k % 13 == 0) ut = (rt0 - mu * (rn0 - iWnn * un)) / iWtt;  // st near the cone edge
    double rn1 = rn0, rt1 = rt0, rn2 = rn0, rt2 = rt0;
    const ContactState s = solve_local_2d_diag(iWnn, iWtt, un, ut, mu, rn1, rt1);
    solve_local_2d_diag_clip(iWnn, iWtt, un, ut, mu, rn2, rt2);
    seen[(int)s]++;
    ASSERT_EQ(rn1, rn2) << "row " << k;
    ASSERT_EQ(rt1, rt2) << "row " << k;
  }
  for (int c = 0; c < 4; ++c) EXPECT_GT(seen[c], 500) << to_string((ContactState)c);
}

TEST(LocalSolve, ConeProjection)
{
  double n = 1, t = 0.3;
  project_cone_2d(0.5, n, t);  // inside: unchanged
  EXPECT_EQ(n, 1);
  EXPECT_EQ(t, 0.3);
  n = -1; t = 0.2;
  project_cone_2d(0.5, n, t);  // in the polar cone: to 0
  EXPECT_EQ(n, 0);
  EXPECT_EQ(t, 0);
  n = -0.7; t = 0;
  project_cone_2d(0.0, n, t);  // frictionless: the cone is the half-line n >= 0
  EXPECT_EQ(n, 0);
  EXPECT_NEAR(natural_residual2_2d(0.0, 0.0, 0.0, 0.3, 0.0), 0.0, 1e-30);  // open contact: no error
  n = 1; t = 2;
  project_cone_2d(0.5, n, t);  // onto the boundary t = mu n, orthogonally
  EXPECT_NEAR(t, 0.5 * n, 1e-15);
  EXPECT_NEAR((1 - n) * 1 + (2 - t) * 0.5, 0.0, 1e-15);  // residual orthogonal to the edge (1, mu)
}

// ---- detection ------------------------------------------------------------------------
static Scene random_scene(std::uint64_t seed, PetscInt n, bool periodic)
{
  Scene s;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> U(0, 1);
  s.box = Box{0, 20, 0, 20, periodic};
  for (PetscInt k = 0; k < n; ++k)
    s.p.add_disk(1000 + 7 * k, 20 * U(g), 0.5 + 19 * U(g), 0.4 + 0.1 * U(g), 1.0);
  s.p.n_native = n;
  Wall b; b.axis = 1; b.side = +1; b.pos = 0;
  Wall t; t.axis = 1; t.side = -1; t.pos = 20;
  s.walls = {b, t};
  if (!periodic) {
    Wall l; l.axis = 0; l.side = +1; l.pos = 0;
    s.walls.push_back(l);
  }
  return s;
}

static std::map<std::uint64_t, double> by_key(const Contacts &c)
{
  std::map<std::uint64_t, double> m;
  for (PetscInt k = 0; k < c.pp.size(); ++k) m[c.pp.key[k]] = c.pp.gap[k];
  for (PetscInt k = 0; k < c.pw.size(); ++k) m[c.pw.key[k]] = c.pw.gap[k];
  return m;
}

TEST(Detect, CellsEqualBruteForce)
{
  for (bool periodic : {true, false})
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      Scene s = random_scene(seed, 300, periodic);
      Contacts a, b;
      DetectOptions o;
      DetectStats st;
      const double range = 0.15;
      ASSERT_EQ(detect_contacts(s, a, o, range, &st), 0);
      detect_brute_force(s, b, range);
      auto ma = by_key(a), mb = by_key(b);
      EXPECT_EQ(ma.size(), mb.size());
      EXPECT_GT(ma.size(), 50u);
      for (auto &e : mb) {
        auto it = ma.find(e.first);
        ASSERT_TRUE(it != ma.end());
        EXPECT_NEAR(it->second, e.second, 1e-12);
      }
      EXPECT_LT(st.pairs_tested, 300 * 299 / 2 / 4);  // O(N), not all pairs
    }
}

TEST(Detect, PeriodicImageContact)
{
  Scene s;
  s.box = Box{0, 10, 0, 10, true};
  s.p.add_disk(0, 0.3, 5, 0.5, 1);
  s.p.add_disk(1, 9.8, 5, 0.5, 1);  // touches 0 through the periodic boundary (gap -0.5)
  s.p.n_native = 2;
  Contacts c;
  ASSERT_EQ(detect_contacts(s, c, DetectOptions(), 0.01, nullptr), 0);
  ASSERT_EQ(c.pp.size(), 1);
  EXPECT_NEAR(c.pp.gap[0], 0.5 - 1.0, 1e-12);
  EXPECT_NEAR(c.pp.row[0].nx, -1.0, 1e-12);  // from 0 (x=0.3) to 1 (image at -0.2)
}

// ---- whole solves -----------------------------------------------------------------------
static void solve_tight(Simulation &sim, double tol, PetscInt max_sweeps)
{
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = tol;
  sim.solver.max_sweeps = max_sweeps;
  sim.solver.check_interval = 10;
}

TEST(Chain, ForcesEqualF)
{
  for (PetscInt n : {1, 8, 24}) {
    SceneParams sp;
    sp.name = "chain";
    sp.n = n;
    sp.force = 2.0;
    sp.dt = 0.01;
    Simulation sim;
    ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
    solve_tight(sim, 1e-13, 400000);
    sim.solver.order = SweepOrder::Random;
    ASSERT_EQ(sim.step(), 0);
    EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged) << "n=" << n;
    ASSERT_EQ(sim.contacts.pp.size(), n - 1);
    ASSERT_EQ(sim.contacts.pw.size(), 2);
    double worst = 0;
    for (const ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
      for (const ContactRow &r : L->row) worst = std::max(worst, std::abs(r.rn / sp.dt - sp.force) / sp.force);
    EXPECT_LT(worst, 1e-8) << "n=" << n;
    EXPECT_LT(sim.last.max_penetration, 1e-10);
    // The contacts are the rows of a PETSc layout with block size 2.
    PetscInt N, bs;
    PetscLayoutGetSize(sim.problem.layout, &N);
    PetscLayoutGetBlockSize(sim.problem.layout, &bs);
    EXPECT_EQ(N, 2 * (n + 1));
    EXPECT_EQ(bs, 2);
    Vec R;
    ASSERT_EQ(sim.problem.impulses(&R), 0);
    PetscReal sum;
    VecSum(R, &sum);
    EXPECT_NEAR(sum / sp.dt, (n + 1) * sp.force, 1e-7 * (n + 1) * sp.force);
    VecDestroy(&R);
  }
}

TEST(Lattice, RowForcesEqualF)
{
  SceneParams sp;
  sp.name = "lattice";
  sp.n = 36;
  sp.force = 1.5;
  sp.mu = 0.0;  // with friction the static lattice's force network is not unique
  Simulation sim;
  ASSERT_EQ(SceneBuild(sp, &sim.scene), 0);
  solve_tight(sim, 1e-12, 200000);
  ASSERT_EQ(sim.step(), 0);
  EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged);
  EXPECT_EQ(sim.contacts.pp.size(), 2 * 6 * 5);
  for (const ContactRow &r : sim.contacts.pp.row) {
    EXPECT_NEAR(r.rn / sp.dt, sp.force, 1e-7 * sp.force);
    EXPECT_NEAR(r.rt, 0.0, 1e-10);
  }
}

TEST(Euler, FreeClusterConservesMomentum)
{
  // A cluster of colliding disks, no walls, no gravity: total linear and angular momentum
  // are conserved by the inelastic frictional collisions (every impulse acts in pairs).
  Scene s;
  s.box = Box{-10, 10, -10, 10, false};
  std::mt19937_64 g(11);
  std::uniform_real_distribution<double> U(-1, 1);
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < 6; ++b)
      s.p.add_disk(a * 6 + b, 1.02 * b + 0.01 * U(g), 1.02 * a, 0.4 + 0.1 * std::abs(U(g)), 1.0, U(g), U(g), U(g));
  s.p.n_native = s.p.size();
  s.dt = 0.01;
  s.mat.mu_p = 0.5;
  auto momentum = [](const Scene &sc, double out[3]) {
    out[0] = out[1] = out[2] = 0;
    for (PetscInt k = 0; k < sc.p.size(); ++k) {
      out[0] += sc.p.m[k] * sc.p.vx[k];
      out[1] += sc.p.m[k] * sc.p.vy[k];
      out[2] += sc.p.I[k] * sc.p.w[k] + sc.p.m[k] * (sc.p.x[k] * sc.p.vy[k] - sc.p.y[k] * sc.p.vx[k]);
    }
  };
  Simulation sim;
  sim.scene = s;
  sim.solver.max_sweeps = 50;
  sim.sort_interval = 0;
  double p0[3], p1[3];
  momentum(sim.scene, p0);
  double ke0 = sim.kinetic_energy();
  ASSERT_EQ(sim.run(20), 0);
  momentum(sim.scene, p1);
  EXPECT_GT(sim.last.contacts, 10);
  for (int k = 0; k < 2; ++k) EXPECT_NEAR(p1[k], p0[k], 1e-12);
  // Angular momentum about the origin at the positions x(t+dt) = x + dt v(t+dt) is
  // conserved exactly by the semi-implicit Euler step only for central impulses at the
  // contact points; the impulses act at r_i n, so L changes by O(dt^2) per step.
  EXPECT_NEAR(p1[2], p0[2], 1e-6 * (1 + std::abs(p0[2])));
  EXPECT_LT(sim.kinetic_energy(), ke0);  // inelastic: energy is dissipated
}

TEST(Rolling, TorqueBoundedByMuRollTimesNormal)
{
  // A spinning disk resting on an immobile disk under gravity, frictionless sliding
  // (mu = 0) so that only rolling friction (4.2.5) acts on the spin: the rolling torque
  // saturates at mu_r Rn, Rn = m g dt (static), so the spin drops by mu_r m g dt / I per
  // step until it stops; without rolling friction the spin is untouched.
  for (double mur : {0.0, 0.01}) {
    Scene s;
    s.box = Box{-5, 5, -5, 5, false};
    const PetscInt a = s.p.add_disk(0, 0, 0, 0.5, 1.0);
    s.p.inv_m[a] = 0; s.p.inv_I[a] = 0;  // immobile support
    const PetscInt b = s.p.add_disk(1, 0, 1.0, 0.5, 1.0, 0, 0, 2.0);
    s.p.n_native = 2;
    s.gy = -1.0;
    s.dt = 0.01;
    s.mat.mu_p = 0;
    s.mat.mu_r = mur;
    Simulation sim;
    sim.scene = s;
    sim.sort_interval = 0;
    sim.solver.convergence = Convergence::Natural;
    sim.solver.tol = 1e-14;
    sim.solver.max_sweeps = 100;
    const double m = s.p.m[b], I = s.p.I[b];
    ASSERT_EQ(sim.step(), 0);
    const double rn = sim.contacts.pp.row[0].rn;
    EXPECT_NEAR(rn, m * 1.0 * s.dt, 1e-12);
    const double w1 = sim.scene.p.w[1];
    EXPECT_NEAR(w1, 2.0 - mur * rn / I, 1e-12) << "mu_r " << mur;
    if (mur > 0) EXPECT_NEAR(std::abs(sim.contacts.pp.tr[0]), mur * rn, 1e-14);
  }
}

// The periodic wrap once looped `while (x >= xhi) x -= L`: a diverged step (|x| ~ 1e300 or
// Inf) hung the run. Far values now take one floor division; NaN and Inf give NaN.
TEST(Box, WrapFarAndNonFiniteValues)
{
  const Box b{0.0, 10.0, 0.0, 5.0, true};
  EXPECT_DOUBLE_EQ(b.wrap_x(3.0), 3.0);
  EXPECT_DOUBLE_EQ(b.wrap_x(13.0), 3.0);
  EXPECT_DOUBLE_EQ(b.wrap_x(-7.0), 3.0);
  EXPECT_NEAR(b.wrap_x(1e6 + 3.0), 3.0, 1e-9);
  EXPECT_NEAR(b.wrap_x(-1e6 + 3.0), 3.0, 1e-9);
  const double far = b.wrap_x(1e300);
  EXPECT_TRUE(far >= 0.0 && far < 10.0) << far;
  EXPECT_TRUE(std::isnan(b.wrap_x(INFINITY)));
  EXPECT_TRUE(std::isnan(b.wrap_x(NAN)));
  const Box open{0.0, 10.0, 0.0, 5.0, false};
  EXPECT_DOUBLE_EQ(open.wrap_x(1e300), 1e300);
}
