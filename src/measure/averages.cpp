// Time series of the measurements (measure.hpp): autocorrelation time, block-averaged
// errors, the ratio of time averages (Eq. 5.7), the steady-state detector and the time
// averages of a shear run on a stripe grid anchored at the bottom wall.
#include "nscd/measure/measure.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace nscd {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::vector<double> finite_only(const std::vector<double> &x, std::size_t a = 0,
                                std::size_t b = std::numeric_limits<std::size_t>::max())
{
  std::vector<double> y;
  b = std::min(b, x.size());
  y.reserve(b > a ? b - a : 0);
  for (std::size_t i = a; i < b; ++i)
    if (std::isfinite(x[i])) y.push_back(x[i]);
  return y;
}

double mean_of(const std::vector<double> &x, std::size_t a, std::size_t b)
{
  double s = 0;
  std::size_t n = 0;
  for (std::size_t i = a; i < b && i < x.size(); ++i)
    if (std::isfinite(x[i])) { s += x[i]; ++n; }
  return n > 0 ? s / n : kNaN;
}

// Sokal's windowed estimate on one level; returns false when no window up to wmax
// satisfies W >= 5 tau(W).
bool sokal_tau(const std::vector<double> &x, std::size_t wmax, double *tau)
{
  const std::size_t n = x.size();
  double m = 0;
  for (double v : x) m += v;
  m /= n;
  double c0 = 0;
  for (double v : x) c0 += (v - m) * (v - m);
  c0 /= n;
  if (!(c0 > 0)) { *tau = 0.5; return true; }
  double t = 0.5;
  const std::size_t wlim = std::min(wmax, n / 2);
  for (std::size_t w = 1; w <= wlim; ++w) {
    double c = 0;
    for (std::size_t i = 0; i + w < n; ++i) c += (x[i] - m) * (x[i + w] - m);
    t += c / (n * c0);
    if ((double)w >= 5 * t) { *tau = std::max(t, 0.5); return true; }
  }
  *tau = std::max(t, 0.5);
  return false;
}

double variance(const std::vector<double> &x)
{
  if (x.size() < 2) return 0;
  double m = 0;
  for (double v : x) m += v;
  m /= x.size();
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return s / x.size();
}

} // namespace

double autocorrelation_time(const std::vector<double> &x0)
{
  std::vector<double> x = finite_only(x0);
  if (x.size() < 4) return kNaN;
  // Long correlations: coarse-grain by pairs until the window fits; the error of the mean
  // is kept, var(x) 2 tau / n = var(x') 2 tau' / (n / 2), so tau = 2 tau' var(x') / var(x).
  double scale = 1;
  for (;;) {
    double t;
    if (sokal_tau(x, 1000, &t) || x.size() < 64) return scale * t;
    const double v = variance(x);
    std::vector<double> y(x.size() / 2);
    for (std::size_t i = 0; i < y.size(); ++i) y[i] = 0.5 * (x[2 * i] + x[2 * i + 1]);
    const double vy = variance(y);
    if (!(v > 0) || !(vy > 0)) return scale * t;
    scale *= 2 * vy / v;
    x.swap(y);
  }
}

long block_length(double tau, long n)
{
  if (n < 8) return 1;
  long b = std::isfinite(tau) ? (long)std::ceil(6 * tau) : 1;
  b = std::max(b, 1L);
  if (n / b < 8) b = std::max(1L, n / 8);
  return b;
}

Estimate block_average(const std::vector<double> &x0, long block)
{
  Estimate e;
  const std::vector<double> x = finite_only(x0);
  const long n = (long)x.size();
  e.samples = n;
  if (n == 0) return e;
  double s = 0;
  for (double v : x) s += v;
  e.mean = s / n;
  e.tau = autocorrelation_time(x);
  e.block = block > 0 ? block : block_length(e.tau, n);
  e.blocks = n / e.block;
  e.few_blocks = std::isfinite(e.tau) && e.block < 6 * e.tau;
  if (e.blocks < 2) { e.error = kNaN; return e; }
  std::vector<double> bm(e.blocks, 0.0);
  for (long b = 0; b < e.blocks; ++b) {
    for (long i = 0; i < e.block; ++i) bm[b] += x[b * e.block + i];
    bm[b] /= e.block;
  }
  double m = 0;
  for (double v : bm) m += v;
  m /= e.blocks;
  double q = 0;
  for (double v : bm) q += (v - m) * (v - m);
  e.error = std::sqrt(q / (e.blocks - 1) / e.blocks);
  return e;
}

Estimate ratio_block_average(const std::vector<double> &num, const std::vector<double> &den, long block)
{
  std::vector<double> a, b;
  for (std::size_t i = 0; i < std::min(num.size(), den.size()); ++i)
    if (std::isfinite(num[i]) && std::isfinite(den[i])) { a.push_back(num[i]); b.push_back(den[i]); }
  Estimate e;
  e.samples = (long)a.size();
  double sa = 0, sb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) { sa += a[i]; sb += b[i]; }
  if (a.empty() || sb == 0) return e;
  const double R = sa / sb, mb = sb / b.size();
  std::vector<double> z(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) z[i] = (a[i] - R * b[i]) / mb;
  e = block_average(z, block);
  e.mean = R;
  return e;
}

namespace {
// Least-squares slope of x[s, n) against the sample index (NaNs left out).
double trend_slope(const std::vector<double> &x, std::size_t s, std::size_t n)
{
  double st = 0, sy = 0, stt = 0, sty = 0, m = 0;
  for (std::size_t i = s; i < n; ++i)
    if (std::isfinite(x[i])) { const double t = (double)i; st += t; sy += x[i]; stt += t * t; sty += t * x[i]; m += 1; }
  const double den = m * stt - st * st;
  return den > 0 ? (m * sty - st * sy) / den : 0;
}
} // namespace

SteadyState detect_steady_state(const std::vector<std::vector<double>> &series, int windows, double z, double min_taus)
{
  SteadyState st;
  if (series.empty()) return st;
  std::size_t n = series[0].size();
  for (const auto &x : series) n = std::min(n, x.size());
  windows = std::max(windows, 3);
  const std::size_t w = n / windows;
  st.window = (long)w;
  st.start = (long)(n / 2);
  if (w < 4) { st.too_short = true; return st; }
  // The noise of each series, sigma^2 2 tau (n times the variance of a mean of n), from
  // its last half with the linear trend removed (a drift must not count as noise).
  std::vector<double> lrv(series.size());
  for (std::size_t q = 0; q < series.size(); ++q) {
    std::vector<double> t, y;
    for (std::size_t i = n / 2; i < n; ++i)
      if (std::isfinite(series[q][i])) { t.push_back((double)i); y.push_back(series[q][i]); }
    if (y.size() < 8) { st.too_short = true; return st; }
    double st_ = 0, sy = 0, stt = 0, sty = 0;
    const double m = (double)y.size();
    for (std::size_t i = 0; i < y.size(); ++i) { st_ += t[i]; sy += y[i]; stt += t[i] * t[i]; sty += t[i] * y[i]; }
    const double den = m * stt - st_ * st_;
    const double slope = den > 0 ? (m * sty - st_ * sy) / den : 0, icpt = (sy - slope * st_) / m;
    for (std::size_t i = 0; i < y.size(); ++i) y[i] -= slope * t[i] + icpt;
    double tau = autocorrelation_time(y);
    tau = std::isfinite(tau) ? std::max(tau, 0.5) : 0.5;
    lrv[q] = variance(y) * 2 * tau;
    st.tau = std::max(st.tau, tau);
  }
  auto err2 = [&](std::size_t q, std::size_t len) { return len > 0 ? lrv[q] / len : INFINITY; };
  for (int j = 0; j + 2 <= windows; ++j) {
    const std::size_t s = j * w, L = n - s, h = L / 2;
    bool ok = true;
    for (std::size_t q = 0; q < series.size() && ok; ++q) {
      const auto &x = series[q];
      const double a = mean_of(x, s, s + w), b = mean_of(x, s + w, n);
      const double c = mean_of(x, s, s + h), d = mean_of(x, s + h, n);
      ok = std::abs(a - b) <= z * std::sqrt(err2(q, w) + err2(q, L - w)) &&
           std::abs(c - d) <= z * std::sqrt(err2(q, h) + err2(q, L - h));
      // (c) no linear trend over [s, n): the fitted drift slope L against its error
      // sqrt(12 sigma^2 2 tau / L) (a slow drift moves the halves' means by only a quarter
      // of its total, the trend sees all of it).
      if (ok) ok = std::abs(trend_slope(x, s, n)) * L <= z * std::sqrt(12 * lrv[q] / L);
    }
    if (ok) {
      // (d) The steady part must span min_taus autocorrelation times: a run not much longer
      // than its own correlations cannot show a drift slower than itself (issue 15: a
      // 40-time-unit run was declared steady at t ~ 16).
      if ((double)L < min_taus * st.tau) { st.too_short = true; return st; }
      st.reached = true;
      st.start = (long)s;
      return st;
    }
  }
  return st;
}

void ShearAverages::add(double time, const std::vector<std::pair<std::string, double>> &scalars,
                        const StripeProfile &p, const WallForces &wf, const Histogram &fphi)
{
  if (time_.empty() && names_.empty()) {
    for (const auto &kv : scalars) names_.push_back(kv.first);
    values_.resize(names_.size());
  }
  if (scalars.size() != names_.size()) throw std::invalid_argument("ShearAverages::add: the scalars changed");
  for (std::size_t q = 0; q < scalars.size(); ++q) {
    if (scalars[q].first != names_[q]) throw std::invalid_argument("ShearAverages::add: the scalars changed");
    values_[q].push_back(scalars[q].second);
  }
  time_.push_back(time);
  double ft = 0, fn = 0;
  for (std::size_t w = 0; w < wf.axis.size(); ++w)
    if (wf.axis[w] == 1) { ft += wf.ft[w]; fn += wf.fn[w]; }
  ft_.push_back(ft);
  fn_.push_back(fn);
  const std::size_t c = (time_.size() - 1) / chunk_;
  if (c >= chunks_.size()) chunks_.resize(c + 1);
  Chunk &ch = chunks_[c];
  ch.n += 1;
  const std::size_t ns = (std::size_t)std::max(p.size(), 0);
  if (ch.S.size() < ns) {
    for (auto *v : {&ch.S, &ch.Svx, &ch.box, &ch.Syy, &ch.Sxy, &ch.boxy}) v->resize(ns, 0.0);
    ch.count.resize(ns, 0);
  }
  const bool stress = (int)p.sc.size() == p.size();
  for (std::size_t k = 0; k < ns; ++k) {
    const double S = p.area[k], box = p.width * p.h[k];
    ch.S[k] += S;
    ch.Svx[k] += S * p.vx[k];
    ch.box[k] += box;
    ch.boxy[k] += box * (p.y[k] - p.ylo);
    if (stress) {
      ch.Syy[k] += S * (p.sc[k].yy + p.sf[k].yy + p.sr[k].yy);
      ch.Sxy[k] += S * (p.sc[k].xy + p.sf[k].xy);
    }
    ch.count[k] += 1;
  }
  if (ch.fphi.size() < fphi.count.size()) ch.fphi.resize(fphi.count.size(), 0.0);
  for (std::size_t b = 0; b < fphi.count.size(); ++b) ch.fphi[b] += fphi.count[b];
}

const std::vector<double> &ShearAverages::series(const std::string &name) const
{
  for (std::size_t q = 0; q < names_.size(); ++q)
    if (names_[q] == name) return values_[q];
  throw std::invalid_argument("ShearAverages: no series " + name);
}

namespace {
std::vector<double> tail(const std::vector<double> &x, long start)
{
  start = std::max(0L, std::min(start, (long)x.size()));
  return std::vector<double>(x.begin() + start, x.end());
}
} // namespace

Estimate ShearAverages::scalar(const std::string &name, long start, long block) const
{
  return block_average(tail(series(name), start), block);
}

Estimate ShearAverages::mu_wall(long start, long block) const
{
  return ratio_block_average(tail(ft_, start), tail(fn_, start), block);
}

Estimate ShearAverages::wall_ft_avg(long start, long block) const { return block_average(tail(ft_, start), block); }
Estimate ShearAverages::wall_fn_avg(long start, long block) const { return block_average(tail(fn_, start), block); }

ShearAverages::Profiles ShearAverages::profiles(long start, long block) const
{
  Profiles out;
  const std::size_t c0 = (std::size_t)((std::max(start, 0L) + chunk_ - 1) / chunk_);
  std::size_t ns = 0, nb = 0;
  for (std::size_t c = c0; c < chunks_.size(); ++c) {
    ns = std::max(ns, chunks_[c].S.size());
    nb = std::max(nb, chunks_[c].fphi.size());
    out.samples += chunks_[c].n;
  }
  const long bc = block > 0 ? std::max(1L, (long)std::lround((double)block / chunk_)) : 0;
  const std::size_t nc = chunks_.size() > c0 ? chunks_.size() - c0 : 0;
  std::vector<double> S(nc), Svx(nc), box(nc), Syy(nc), Sxy(nc), f(nc), cnt(nc);
  auto get = [](const std::vector<double> &v, std::size_t k) { return k < v.size() ? v[k] : 0.0; };
  out.y.resize(ns); out.stripe_samples.resize(ns);
  out.vx.resize(ns); out.nu.resize(ns); out.syy.resize(ns); out.sxy.resize(ns);
  for (std::size_t k = 0; k < ns; ++k) {
    double by = 0, bb = 0;
    long count = 0;
    for (std::size_t c = 0; c < nc; ++c) {
      const Chunk &ch = chunks_[c0 + c];
      S[c] = get(ch.S, k); Svx[c] = get(ch.Svx, k); box[c] = get(ch.box, k);
      Syy[c] = get(ch.Syy, k); Sxy[c] = get(ch.Sxy, k);
      by += get(ch.boxy, k); bb += box[c];
      count += k < ch.count.size() ? ch.count[k] : 0;
    }
    out.y[k] = bb > 0 ? by / bb : kNaN;
    out.stripe_samples[k] = count;
    out.vx[k] = ratio_block_average(Svx, S, bc);
    out.nu[k] = ratio_block_average(S, box, bc);
    out.syy[k] = ratio_block_average(Syy, box, bc);
    out.sxy[k] = ratio_block_average(Sxy, box, bc);
  }
  out.fphi.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) {
    for (std::size_t c = 0; c < nc; ++c) {
      f[c] = get(chunks_[c0 + c].fphi, b);
      cnt[c] = (double)chunks_[c0 + c].n;
    }
    out.fphi[b] = ratio_block_average(f, cnt, bc);
  }
  return out;
}

} // namespace nscd
