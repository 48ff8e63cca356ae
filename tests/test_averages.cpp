// Tests of the time averages of a shear run (measure.hpp, src/measure/averages.cpp) and of
// the thesis's inertial number: every sample enters the averages while Ly fluctuates
// across an integer (stripes anchored at the bottom wall), Eq. 5.7 is the ratio of the
// time averages, I of a prescribed linear velocity field is gamma_dot sqrt(m / P) exactly
// with m the largest disk's mass, the bulk margin h and its clipping, block-averaged errors
// of a correlated series against the exact value, and the steady-state detector on
// synthetic series (stationary, an exponential transient, a ramp).
#include "nscd/measure/measure.hpp"
#include "nscd_test.hpp"

#include <cmath>
#include <random>

using namespace nscd;

namespace {

const MPI_Comm self = MPI_COMM_SELF;

Wall horizontal_wall(double pos, int side)
{
  Wall w;
  w.axis = 1; w.pos = pos; w.side = side;
  return w;
}

// Rows of disks (one row per unit stripe, centred in it) between walls at y0 and y0 + Ly,
// vx of row j from f(height above the bottom wall); radii alternate 0.5 and 0.45 by row.
template <class F>
Scene rows_scene(double y0, double Ly, F f, double Lx = 6)
{
  Scene s;
  s.dt = 0.1;
  s.box = Box{0, Lx, y0, y0 + Ly, true};
  PetscInt id = 0;
  for (int j = 0; j + 1 <= Ly; ++j)
    for (int i = 0; i < (int)Lx; ++i) {
      const double yc = j + 0.5, r = j % 2 ? 0.45 : 0.5;
      s.p.add_disk(id++, i + 0.5, y0 + yc, r, 1.0, f(yc), 0.0, 0.3 * (j % 3));
    }
  s.p.n_native = s.p.size();
  s.walls = {horizontal_wall(y0, +1), horizontal_wall(y0 + Ly, -1)};
  return s;
}

WallForces horizontal_forces(double ft_bottom, double fn_bottom, double ft_top, double fn_top)
{
  WallForces wf;
  wf.axis = {1, 1, 0};
  wf.ft = {ft_bottom, ft_top, 100.0};  // the vertical wall is not part of Eq. 5.7
  wf.fn = {fn_bottom, fn_top, 100.0};
  return wf;
}

} // namespace

TEST(InertialNumber, LinearVelocityFieldGivesGammaDotSqrtMOverP)
{
  const double gamma = 0.037, P = 0.25;
  // Ly = 30: the bulk 10 < y < 20 (h = 10), the boundary layers below 10 and above 20.
  const Scene s = rows_scene(-3.0, 30.0, [&](double y) { return gamma * (y - 15) + 0.2; });
  const double m = largest_disk_mass(s, self);
  EXPECT_NEAR(m, M_PI / 4, 1e-14);  // d = 1, rho = 1 (5.3): pi / 4, not the mean mass
  const Region g = sample_region(s);
  const StripeProfile p = velocity_profile(s, self, g.ylo, g.yhi, 1.0);
  const ShearLayers L = shear_layers(p, 10.0, m, P);
  EXPECT_EQ(L.h, 10.0);
  EXPECT_NEAR(L.gamma_bulk, gamma, 1e-13);
  EXPECT_NEAR(L.I_bulk, gamma * std::sqrt(M_PI / 4 / P), 1e-13);
  EXPECT_NEAR(L.I_boundary, gamma * std::sqrt(M_PI / 4 / P), 1e-13);
}

TEST(InertialNumber, BulkAndBoundaryLayersSeparately)
{
  // Slope g1 in the bulk 10 < y < 20, g2 in the boundary layers (continuous profile).
  const double g1 = 0.02, g2 = 0.11, P = 0.25;
  auto v = [&](double y) {
    if (y < 10) return -5 * g1 + g2 * (y - 10);
    if (y > 20) return 5 * g1 + g2 * (y - 20);
    return g1 * (y - 15);
  };
  const Scene s = rows_scene(1.0, 30.0, v);
  const Region g = sample_region(s);
  const StripeProfile p = velocity_profile(s, self, g.ylo, g.yhi, 1.0);
  const ShearLayers L = shear_layers(p, 10.0, M_PI / 4, P);
  EXPECT_NEAR(L.I_bulk, g1 * std::sqrt(M_PI / 4 / P), 1e-13);
  EXPECT_NEAR(L.gamma_bottom, g2, 1e-13);
  EXPECT_NEAR(L.gamma_top, g2, 1e-13);
  EXPECT_NEAR(L.I_boundary, g2 * std::sqrt(M_PI / 4 / P), 1e-13);
  EXPECT_NEAR(L.nu_bulk, M_PI * (0.25 + 0.45 * 0.45) / 2, 1e-12);  // rows of r = 0.5 and 0.45
  // A thin cell (a 511-disk cell has Ly ~ 20): h = 10 is clipped to Ly / 3.
  EXPECT_NEAR(bulk_margin(10, 20), 20.0 / 3, 1e-15);
  EXPECT_EQ(bulk_margin(10, 40), 10.0);
  const Scene t = rows_scene(0.0, 20.0, [&](double y) { return g1 * y; });
  const StripeProfile q = velocity_profile(t, self, 0, 20, 1.0);
  EXPECT_NEAR(shear_layers(q, 10.0, M_PI / 4, P).h, 20.0 / 3, 1e-15);
  EXPECT_TRUE(std::isfinite(shear_layers(q, 10.0, M_PI / 4, P).I_bulk));
}

TEST(ShearAverages, EverySampleCountsWhileLyFluctuates)
{
  // Ly alternates 19.6 / 20.4 (20 and 21 stripes) and the bottom wall moves: stripe k is
  // always [k, k + 1) above the bottom wall. Row 0 moves at a_s in sample s.
  ShearAverages avg(3);  // chunks of 3 samples, 10 samples: the last chunk is partial
  std::vector<double> a;
  double sum_a = 0, sum_nu = 0;
  const int N = 10;
  for (int k = 0; k < N; ++k) {
    const double Ly = k % 2 ? 20.4 : 19.6, y0 = 0.1 * k, as = 0.1 * k * k;
    Scene s = rows_scene(y0, Ly, [&](double y) { return y < 1 ? as : 0.0; });
    const Region g = sample_region(s);
    const StripeProfile p = velocity_profile(s, self, g.ylo, g.yhi, 1.0);
    ASSERT_EQ(p.size(), k % 2 ? 21 : 20);
    const double nu = solid_fraction(s, self);
    avg.add(0.5 * k, {{"solid_fraction", nu}, {"x", (double)k}}, p, horizontal_forces(1, 2, 1, 2), Histogram());
    sum_a += as; sum_nu += nu;
  }
  EXPECT_EQ(avg.samples(), N);
  const Estimate x = avg.scalar("x");
  EXPECT_EQ(x.samples, N);
  EXPECT_NEAR(x.mean, (N - 1) / 2.0, 1e-14);
  EXPECT_NEAR(avg.scalar("solid_fraction").mean, sum_nu / N, 1e-14);
  EXPECT_EQ(avg.scalar("x", 4).samples, N - 4);
  const ShearAverages::Profiles pr = avg.profiles();
  EXPECT_EQ(pr.samples, N);
  ASSERT_EQ(pr.vx.size(), 21u);
  EXPECT_EQ(pr.stripe_samples[0], N);
  EXPECT_EQ(pr.stripe_samples[19], N);
  EXPECT_EQ(pr.stripe_samples[20], N / 2);  // only the tall samples have the 21st stripe
  EXPECT_NEAR(pr.vx[0].mean, sum_a / N, 1e-13);
  EXPECT_NEAR(pr.vx[5].mean, 0.0, 1e-15);
  EXPECT_NEAR(pr.y[0], 0.5, 1e-13);
  // The 21st stripe: [20, 20.4) of the tall samples; no disk reaches it (rows end at 20).
  EXPECT_NEAR(pr.y[20], 20.2, 1e-12);
  EXPECT_NEAR(pr.nu[20].mean, 0.0, 1e-15);
  // Stripe 19: a row (r = 0.45) in the tall samples (h = 1), empty in the short ones
  // (h = 0.6, rows end at 19): nu = sum S / sum Lx h over all samples.
  const double S19 = 6 * M_PI * 0.45 * 0.45;
  EXPECT_NEAR(pr.nu[19].mean, 5 * S19 / (5 * 6 * 1.0 + 5 * 6 * 0.6), 1e-12);
  // Profiles from a start inside a chunk begin at the next whole chunk.
  EXPECT_EQ(avg.profiles(4).samples, N - 6);
}

TEST(ShearAverages, WallFrictionIsTheRatioOfTimeAverages)
{
  ShearAverages avg;
  const StripeProfile empty;
  // Eq. 5.7: <|F_T|>_{W,t} / <|F_N|>_{W,t}, not the mean of the per-sample ratios.
  const double ft[4] = {1, 3, 2, 5}, fn[4] = {4, 5, 10, 6};
  double st = 0, sn = 0, mr = 0;
  for (int k = 0; k < 4; ++k) {
    avg.add(k, {}, empty, horizontal_forces(ft[k], fn[k], 0.5 * ft[k], 2 * fn[k]), Histogram());
    st += 1.5 * ft[k]; sn += 3 * fn[k]; mr += 1.5 * ft[k] / (3 * fn[k]) / 4;
  }
  const Estimate mw = avg.mu_wall();
  EXPECT_NEAR(mw.mean, st / sn, 1e-15);
  EXPECT_GT(std::abs(mw.mean - mr), 1e-3);
  EXPECT_NEAR(avg.mu_wall(2).mean, (1.5 * 7) / (3 * 16.0), 1e-15);
}

TEST(TimeSeries, BlockErrorOfACorrelatedSeries)
{
  // AR(1), x_t = phi x_{t-1} + e_t: tau = (1 + phi) / (2 (1 - phi)), var = 1 / (1 - phi^2);
  // the standard error of the mean is sqrt(var 2 tau / n), sqrt(19) times the naive one.
  const double phi = 0.9;
  const long n = 400000;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> N(0, 1);
  std::vector<double> x(n);
  double v = 0;
  for (long i = 0; i < n; ++i) x[i] = v = phi * v + N(rng);
  const double tau = (1 + phi) / (2 * (1 - phi)), var = 1 / (1 - phi * phi);
  const double exact = std::sqrt(var * 2 * tau / n);
  EXPECT_NEAR(autocorrelation_time(x), tau, 0.1 * tau);
  const Estimate e = block_average(x);
  EXPECT_EQ(e.samples, n);
  EXPECT_GE(e.block, (long)(6 * tau));
  EXPECT_FALSE(e.few_blocks);
  EXPECT_NEAR(e.error, exact, 0.15 * exact);
  EXPECT_NEAR(e.mean, 0.0, 4 * exact);
  // Uncorrelated: the naive error.
  std::vector<double> w(n);
  for (double &q : w) q = N(rng);
  EXPECT_NEAR(autocorrelation_time(w), 0.5, 0.05);
  EXPECT_NEAR(block_average(w).error, 1 / std::sqrt((double)n), 0.1 / std::sqrt((double)n));
  // NaN samples are left out.
  w[3] = NAN;
  EXPECT_EQ(block_average(w).samples, n - 1);
  // Ratio of the averages: (1 + a) / (2 + b) for small noises a, b, error by the delta method.
  std::vector<double> num(n), den(n);
  for (long i = 0; i < n; ++i) { num[i] = 1 + 0.1 * x[i]; den[i] = 2; }
  const Estimate r = ratio_block_average(num, den);
  EXPECT_NEAR(r.mean, (1 + 0.1 * e.mean) / 2, 1e-12);
  EXPECT_NEAR(r.error, 0.05 * e.error, 0.02 * e.error);
}

TEST(TimeSeries, SteadyStateDetector)
{
  std::mt19937_64 rng(11);
  std::normal_distribution<double> N(0, 1);
  const long n = 20000;
  auto ar1 = [&](double phi, double sd) {
    std::vector<double> x(n);
    double v = 0;
    for (long i = 0; i < n; ++i) x[i] = v = phi * v + sd * std::sqrt(1 - phi * phi) * N(rng);
    return x;
  };
  // Stationary: steady from the start.
  {
    const SteadyState st = detect_steady_state({ar1(0.9, 0.01), ar1(0.5, 0.02)});
    EXPECT_TRUE(st.reached);
    EXPECT_EQ(st.start, 0);
    EXPECT_EQ(st.window, n / 10);
  }
  // An exponential transient of time 1500 samples and amplitude 20 sigma on one series:
  // the start is after the transient has decayed below the noise of a window, not at 0.
  {
    std::vector<double> mu = ar1(0.9, 0.01), nu = ar1(0.9, 0.002);
    for (long i = 0; i < n; ++i) mu[i] += 0.2 * std::exp(-i / 1500.0);
    const SteadyState st = detect_steady_state({nu, mu});
    EXPECT_TRUE(st.reached);
    EXPECT_GE(st.start, 4000);   // 0.2 exp(-4000/1500) = 0.014: > the window's error
    EXPECT_LE(st.start, 12000);
    EXPECT_EQ(st.start % st.window, 0);
  }
  // A drift that never stops: no steady state; the fallback is the last half.
  {
    std::vector<double> mu = ar1(0.9, 0.01);
    for (long i = 0; i < n; ++i) mu[i] += 0.05 * i / n;
    const SteadyState st = detect_steady_state({ar1(0.9, 0.002), mu});
    EXPECT_FALSE(st.reached);
    EXPECT_EQ(st.start, n / 2);
  }
  // Too short to tell.
  EXPECT_FALSE(detect_steady_state({std::vector<double>(20, 1.0)}).reached);
}

// Issue 15's doubt: the detector declared a 40-time-unit 511-disk run steady at t ~ 16
// (and a 250-time-unit run at V = 0.03 steady at t = 25, while nu was still relaxing).
TEST(TimeSeries, SteadyStateDetectorSlowDrift)
{
  std::mt19937_64 rng(5);
  std::normal_distribution<double> N(0, 1);
  auto ar1 = [&](long n, double phi, double sd) {
    std::vector<double> x(n);
    double v = 0;
    for (long i = 0; i < n; ++i) x[i] = v = phi * v + sd * std::sqrt(1 - phi * phi) * N(rng);
    return x;
  };
  // (d) A short run (200 samples, tau ~ 40 samples) on a slow relaxation (time 2000
  // samples, ten runs long, amplitude one sigma): window means are too noisy to see it,
  // so the run is too short to tell, whatever the noise happens to be.
  for (int rep = 0; rep < 5; ++rep) {
    const long n = 200;
    std::vector<double> nu = ar1(n, 0.95, 0.002), mu = ar1(n, 0.9, 0.02);
    for (long i = 0; i < n; ++i) nu[i] += 0.002 * std::exp(-i / 2000.0);
    const SteadyState st = detect_steady_state({nu, mu});
    EXPECT_FALSE(st.reached);
    EXPECT_TRUE(st.too_short);
    EXPECT_EQ(st.start, n / 2);
    EXPECT_GT(st.tau, 2.0);  // (estimated from 100 samples: low, ~4, against the true ~20)
  }
  // The same process run 100 times longer is steady once the relaxation has decayed.
  {
    const long n = 20000;
    std::vector<double> nu = ar1(n, 0.95, 0.002), mu = ar1(n, 0.9, 0.02);
    for (long i = 0; i < n; ++i) nu[i] += 0.01 * std::exp(-i / 2000.0);
    const SteadyState st = detect_steady_state({nu, mu});
    EXPECT_TRUE(st.reached);
    EXPECT_FALSE(st.too_short);
    EXPECT_GE(st.start, 4000);   // 0.01 exp(-2) = 0.0014, several errors of a window mean
    EXPECT_LE(st.start, 14000);
  }
  // (c) A slow linear drift, sigma (-1)^i + slope i (tau = 1/2, long-run variance sigma^2)
  // with slope n^1.5 = 11.2 sigma: the window test (|a - b| = slope n / 2 against 3 sigma
  // sqrt(1/w + 1/(n - w)) = 10 sigma / sqrt(n)) and the halves (slope n / 2 against
  // 12 sigma / sqrt(n) / 2 ... = 6 sigma / sqrt(n)) let it through, the trend (slope n
  // against 3 sqrt(12 sigma^2 / n) = 10.39 sigma / sqrt(n)) does not. From the second window
  // on the drift left is (0.9)^1.5 11.2 = 9.6 sigma < 10.39 sigma: steady from there.
  {
    const long n = 10000;
    const double sigma = 0.01, slope = 11.2 * sigma / std::pow((double)n, 1.5);
    std::vector<double> x(n), flat(n);
    for (long i = 0; i < n; ++i) { x[i] = sigma * (i % 2 ? -1 : 1) + slope * i; flat[i] = sigma * (i % 2 ? -1 : 1); }
    const SteadyState st = detect_steady_state({x});
    EXPECT_TRUE(st.reached);
    EXPECT_EQ(st.start, n / 10);
    EXPECT_NEAR(st.tau, 0.5, 1e-12);
    const SteadyState f = detect_steady_state({flat});
    EXPECT_TRUE(f.reached);
    EXPECT_EQ(f.start, 0);
  }
  // min_taus is the knob: with 1 (about the issue-15 detector's leniency) the short run passes (a) - (c).
  {
    const long n = 200;
    std::vector<double> nu(n, 0.8), mu(n);
    for (long i = 0; i < n; ++i) mu[i] = 0.2 + 0.01 * (i % 2 ? -1 : 1);
    EXPECT_TRUE(detect_steady_state({nu, mu}, 10, 3.0, 1.0).reached);
  }
}
