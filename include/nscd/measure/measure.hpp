// Part measure: the measurements of thesis 5.4 on a (distributed) scene and the impulses
// of one step:
//   velocity profile in horizontal stripes (Eq. 5.1) from exact disk-stripe areas and first
//   moments, per-particle stress (5.3 contact, 5.4 kinetic, 5.5 rotational), stripe stress
//   profiles (5.2), the global stress of the sample, mu_eff from the stress (5.6) and from
//   the wall forces (5.7), wall-particle averages (5.8-5.10), solid fraction, inertial
//   number, coordination number, contact-force orientations f(phi) and P(N/<N>).
//
// Conventions.
// * Force of a contact row: F = (rn n + rt t) / scene.dt, the force on body j (on the wall
//   for the wall list); body i feels -F. Branch vectors: +r_i n (i side), -r_j n (j side).
// * Stress is compression-positive: sigma_i = (1/A_i) sum_c F_c (x) r_c, F_c the force that
//   particle i exerts on its partner at contact c (minus the force on i), r_c its branch
//   vector, (a (x) b)_kl = a_k b_l, so xy = F_x r_y. A static packing under the wall
//   pressure P has sigma_yy = P; shear with the top wall moving to +x gives sigma_xy < 0
//   and mu_eff (5.6) > 0, as in the thesis. Per contact, r_i F (x) n goes to body i and
//   r_j F (x) n to body j. Rolling torques (ContactList::tr) are couple stresses: left out.
// * Parallel: every function taking a comm is collective. Totals use native particles
//   [0, n_native) and owned rows [0, n_owned) only (a contact adds to the stripes of both
//   its bodies, ghosts included), so they do not depend on the partition. Per-particle
//   results (particle_stress, the z_i of coordination) sum all local rows, owned and
//   foreign, that touch a native particle: like the sweep, they need every contact of a
//   native particle present locally.
// * Cost: O(N + contacts) per call (a disk overlaps O(1) stripes when dy ~ d).
#pragma once
#include "nscd/scene/contacts.hpp"
#include "nscd/scene/scene.hpp"

#include <cmath>
#include <string>
#include <utility>
#include <vector>

namespace nscd {

struct Tensor2 {
  double xx = 0, xy = 0, yx = 0, yy = 0;
  Tensor2 &operator+=(const Tensor2 &o)
  {
    xx += o.xx; xy += o.xy; yx += o.yx; yy += o.yy;
    return *this;
  }
  double pressure() const { return 0.5 * (xx + yy); }
};
inline Tensor2 operator+(Tensor2 a, const Tensor2 &b) { return a += b; }
inline Tensor2 operator*(double s, const Tensor2 &a) { return {s * a.xx, s * a.xy, s * a.yx, s * a.yy}; }

struct StressParts {
  Tensor2 c;  // contact, Eq. 5.3
  Tensor2 f;  // kinetic (velocity fluctuations), Eq. 5.4
  Tensor2 r;  // rotational, Eq. 5.5 (isotropic)
  Tensor2 total() const { return c + f + r; }
};

// Eq. 5.6: -(c_xy + f_xy) / (c_yy + f_yy + r_yy); NaN if the denominator is 0. The thesis
// takes xy = yx; we use xy = sum F_x r_y, the shear force carried across horizontal planes,
// which equals the wall traction of 5.7 under force balance alone (yx also needs torque
// balance, which holds only on average).
double mu_eff(const StressParts &s);

// Exact geometry of a disk of radius r centred at the origin (used for Eqs. 5.1, 5.2).
double disk_area_below(double r, double h);    // area of the disk with y < h
double disk_moment_below(double r, double h);  // int y dS over that part
double disk_stripe_area(double r, double a, double b);    // area with a <= y < b
double disk_stripe_moment(double r, double a, double b);  // int y dS over that part

// The sample: in y between the facing horizontal walls (the highest bottom wall, side +1,
// and the lowest top wall, side -1) if both exist, in x between facing vertical walls
// likewise; otherwise the box extent.
struct Region {
  double xlo = 0, xhi = 1, ylo = 0, yhi = 1;
  double width() const { return xhi - xlo; }
  double height() const { return yhi - ylo; }
  double area() const { return width() * height(); }
};
Region sample_region(const Scene &s);

// Horizontal stripes k = [ylo + k dy, min(ylo + (k+1) dy, yhi)) of the sample's width.
// A disk contributes to a stripe in proportion to its area S_ik inside it; parts of disks
// outside [ylo, yhi) are not counted.
struct StripeProfile {
  double ylo = 0, yhi = 0, dy = 1, width = 1;
  std::vector<double> y, h;   // centre and height of each stripe
  std::vector<double> area;   // sum_i S_ik
  std::vector<double> nu;     // solid fraction: area / (width h)
  // Eq. 5.1 with the rigid-body field of a disk turning counter-clockwise at w:
  // v_x(y) = v_ix - w_i (y - y_i). The thesis writes + w_i r_iy, i.e. r_iy measured from
  // the area element to the centre; the value is the same.
  std::vector<double> vx;
  std::vector<double> ux, uy;       // area-weighted centre-of-mass velocity: reference of 5.4
  std::vector<Tensor2> sc, sf, sr;  // Eq. 5.2: sum_i S_ik sigma_i / sum_i S_ik (0 if empty)

  int size() const { return (int)y.size(); }
  int stripe(double yy) const;  // the stripe holding yy, clamped to [0, size)
  StressParts stress(int k) const { return {sc[k], sf[k], sr[k]}; }
};

// Fills y, h, area, nu, vx, ux, uy (leaves the stress vectors empty).
StripeProfile velocity_profile(const Scene &s, MPI_Comm comm, double ylo, double yhi, double dy);
// Everything: velocities first, then the stresses with delta v = v_i - u(i), where u(i) is
// the stripe reference velocity averaged over the stripes the disk overlaps (weights S_ik).
StripeProfile stripe_profile(const Scene &s, const Contacts &c, MPI_Comm comm, double ylo,
                             double yhi, double dy);
// Continuum stress of the stripes whose centres lie in [ya, yb]:
// sum_k area_k sigma_k / sum_k width h_k (Eq. 5.2 is an average over particle area; this is
// per sample area, so it equals P in a static packing). For mu_eff in the bulk.
StressParts bulk_stress(const StripeProfile &p, double ya, double yb);

// Per-particle stress of the native particles [0, n_native), Eqs. 5.3-5.5. delta v is
// relative to the stripe reference of `ref` (as in stripe_profile), or to the mass-weighted
// mean velocity of the sample when ref is null.
struct ParticleStress {
  std::vector<Tensor2> c, f, r;
  std::vector<double> ref_vx, ref_vy;  // the reference velocity of delta v
};
ParticleStress particle_stress(const Scene &s, const Contacts &c, MPI_Comm comm,
                               const StripeProfile *ref = nullptr);

// sum_i A_i sigma_i / area (default: sample_region(s).area()); delta v as particle_stress.
StressParts global_stress(const Scene &s, const Contacts &c, MPI_Comm comm,
                          const StripeProfile *ref = nullptr, double area = 0);

// Eqs. 5.7-5.10, per wall: the total force of the particles on the wall and the means over
// the particles touching it (wall rows with rn > rn_min). "Tangential" is along the wall (x
// for a horizontal wall); vs is the particle's surface velocity at the contact point,
// v_t - w r n_y for a horizontal wall (v_x + r w at the bottom, v_x - r w at the top).
struct WallForces {
  std::vector<int> axis;
  std::vector<double> fx, fy;      // total force on the wall
  std::vector<double> fn, ft;      // |normal| (along the axis) and |tangential| components
  std::vector<PetscInt> touching;  // particles in contact (rn > rn_min)
  std::vector<double> vt, w, vs;   // Eqs. 5.8, 5.9, 5.10 (0 if no particle touches)
};
WallForces wall_forces(const Scene &s, const Contacts &c, MPI_Comm comm, double rn_min = 0);

// Time and wall average of Eq. 5.7 over the horizontal walls (top and bottom).
struct WallFrictionAverage {
  double sum_ft = 0, sum_fn = 0, samples = 0;
  void add(const WallForces &wf, double weight = 1);
  double ft() const { return samples > 0 ? sum_ft / samples : 0; }  // <|F_T|>_{W,t}
  double fn() const { return samples > 0 ? sum_fn / samples : 0; }  // <|F_N|>_{W,t}
  double mu_eff() const;                                            // NaN before any add
  void reset() { *this = WallFrictionAverage(); }
};

// sum_i pi r_i^2 / area (default: sample_region(s).area()).
double solid_fraction(const Scene &s, MPI_Comm comm, double area = 0);

// Least-squares slope d vx / dy over the non-empty stripes with centres in [ya, yb]
// (NaN with fewer than two).
double shear_rate(const StripeProfile &p, double ya, double yb);
// The thesis's inertial number (its Eq. 3.3): I = |gamma_dot| sqrt(m / P), m the mass of
// the largest disk (pi/4 in the units of 5.3: d = 1, rho = 1).
double inertial_number(double gamma_dot, double m_largest, double P);
// The mass of the largest disk of the scene (the largest radius; the heaviest of those
// when several share it), over all ranks.
double largest_disk_mass(const Scene &s, MPI_Comm comm);

// The shear cell's layers, heights measured from the bottom wall (ylo) of a sample of
// height Ly: the bulk h < y - ylo < Ly - h and the two boundary layers within h of a wall
// (thesis: h = 10). bulk_margin() clips h to Ly / 3 so that a thin cell keeps a bulk
// (a 511-disk cell has Ly ~ 20).
double bulk_margin(double h, double Ly);
struct ShearLayers {
  double h = 0;                        // the margin used (clipped)
  double gamma_bulk = NAN;             // shear rate in the bulk (shear_rate)
  double gamma_bottom = NAN, gamma_top = NAN;  // in the boundary layers
  double I_bulk = NAN;                 // inertial_number of gamma_bulk
  double I_boundary = NAN;             // of the mean |gamma| of the two boundary layers
  StressParts bulk;                    // bulk_stress over the bulk
  double mu_bulk = NAN;                // mu_eff(bulk), Eq. 5.6
  double nu_bulk = NAN;                // solid fraction of the bulk stripes
};
// p: a stripe profile from the bottom wall (p.ylo) to the top wall (p.yhi).
ShearLayers shear_layers(const StripeProfile &p, double h, double m_largest, double P);

// Z = sum_i z_i / N, z_i = active contacts (rn > rn_min) of particle i, wall contacts
// counted when `walls`. Rattlers: z_i < z_min; z_nr = sum of their z_i over the others
// divided by their number (one pass: contacts with rattlers still count for the partner).
struct Coordination {
  double z = 0, z_nr = 0;
  PetscInt particles = 0, rattlers = 0;
  PetscInt contacts = 0;  // active owned contacts counted (pp, plus pw when walls)
};
Coordination coordination(const Scene &s, const Contacts &c, MPI_Comm comm, double rn_min = 0,
                          bool walls = false, int z_min = 2);

struct Histogram {
  double lo = 0, hi = 1;
  std::vector<double> count;  // per bin, global
  double total = 0;           // all samples, including the overflow
  double overflow = 0;        // samples >= hi
  double mean = 0;            // normal_force_distribution: <N>
  int size() const { return (int)count.size(); }
  double width() const { return (hi - lo) / size(); }
  double center(int k) const { return lo + (k + 0.5) * width(); }
  std::vector<double> pdf() const;  // count / (total width)
};

// f(phi): phi = atan2(F_y, F_x) of the contact force folded into [0, pi), counts of the
// active (rn > rn_min) owned pp contacts (and wall contacts when `walls`).
Histogram force_orientation(const Scene &s, const Contacts &c, MPI_Comm comm, int nbins = 18,
                            double rn_min = 0, bool walls = false);
// P(N/<N>) of the normal forces N = rn/dt of the same contacts, bins on [0, xmax).
Histogram normal_force_distribution(const Scene &s, const Contacts &c, MPI_Comm comm, int nbins,
                                    double xmax, double rn_min = 0, bool walls = false);

// ---- Time series of the measurements (steady state, block-averaged errors) ----

// A time average and its standard error. The error comes from blocks of `block`
// consecutive samples, longer than the correlation time: block = ceil(6 tau) with tau the
// integrated autocorrelation time, reduced to n / 8 when that leaves fewer than 8 blocks
// (few_blocks then says the blocks are shorter than 6 tau and the error is a lower
// estimate). NaN samples are left out.
struct Estimate {
  double mean = NAN, error = NAN;
  long samples = 0;   // finite samples used
  double tau = NAN;   // integrated autocorrelation time, in samples (0.5: uncorrelated)
  long block = 0, blocks = 0;
  bool few_blocks = false;
};
// tau = 1/2 + sum_{t=1}^{W} rho(t), the window W the first with W >= 5 tau(W) (Sokal);
// NaN for fewer than 4 samples, 0.5 for a constant series.
double autocorrelation_time(const std::vector<double> &x);
// The block length the estimates use for n samples of correlation time tau.
long block_length(double tau, long n);
// Mean of x and its block error; block 0: block_length(autocorrelation_time(x), n).
Estimate block_average(const std::vector<double> &x, long block = 0);
// The ratio of time averages sum num / sum den (e.g. Eq. 5.7) with its block error by
// the delta method: the block error of (num_i - R den_i) / mean(den). Samples where
// either is NaN are left out.
Estimate ratio_block_average(const std::vector<double> &num, const std::vector<double> &den,
                             long block = 0);

// Steady state of a run from its series (e.g. nu and mu_eff): the series are cut into
// `windows` windows of w samples; the steady part starts at the first window start s
// at which, for every series, (a) the mean of the window [s, s + w) agrees with the mean
// of the rest [s + w, n), (b) the two halves of [s, n) agree and (c) the least-squares
// drift over [s, n) (slope times length) is zero, each within z standard errors (errors
// from sigma^2 2 tau, sigma and tau of the detrended last half): no drift across
// successive windows within the error. At least two windows remain. (d) The steady part
// [s, n) must also span min_taus autocorrelation times (the largest tau of the series),
// else the run is too short to tell (too_short, not reached).
struct SteadyState {
  bool reached = false;
  bool too_short = false;  // not reached because the run is too short for its correlations
  long start = 0;          // first steady sample (reached), else n / 2
  long window = 0;         // w
  double tau = 0;          // largest autocorrelation time of the series (samples)
};
SteadyState detect_steady_state(const std::vector<std::vector<double>> &series, int windows = 10,
                                double z = 3.0, double min_taus = 100.0);

// Time averages of a shear run, every sample counted. Scalars are kept per sample
// (named series, NaN = missing); the wall forces as sums over the horizontal walls for
// Eq. 5.7 (the ratio of the time averages, not the mean of the ratios); the stripe
// profiles on a fixed grid anchored at the bottom wall (stripe k = [k dy, (k+1) dy) above
// it, whatever the momentary Ly: a stripe cut by the top wall counts with its height) as
// sums over chunks of `chunk` samples, so that a long run stays small.
//   velocity (5.1): sum S v_x / sum S;  nu: sum S / sum Lx h;
//   stress (5.2 per sample area): sum S sigma / sum Lx h; f(phi): counts per sample.
class ShearAverages {
public:
  explicit ShearAverages(int chunk = 10) : chunk_(chunk > 0 ? chunk : 1) {}
  // One sample: scalars (the same names in the same order every time), the profile from
  // the bottom wall (p.ylo), the wall forces and f(phi) (may be empty).
  void add(double time, const std::vector<std::pair<std::string, double>> &scalars,
           const StripeProfile &p, const WallForces &wf, const Histogram &fphi);
  long samples() const { return (long)time_.size(); }
  int chunk() const { return chunk_; }
  const std::vector<double> &time() const { return time_; }
  const std::vector<std::string> &names() const { return names_; }
  const std::vector<double> &series(const std::string &name) const;  // throws if unknown
  const std::vector<double> &wall_ft() const { return ft_; }
  const std::vector<double> &wall_fn() const { return fn_; }
  // Estimates over the samples [start, n) (blocks of `block` samples; 0: from tau).
  Estimate scalar(const std::string &name, long start = 0, long block = 0) const;
  Estimate mu_wall(long start = 0, long block = 0) const;  // Eq. 5.7
  Estimate wall_ft_avg(long start = 0, long block = 0) const;
  Estimate wall_fn_avg(long start = 0, long block = 0) const;
  // Profiles over the chunks from the first at or after `start` (block in samples,
  // rounded to whole chunks).
  struct Profiles {
    long samples = 0;                         // samples in the chunks used
    std::vector<double> y;                    // centre height above the bottom wall
    std::vector<long> stripe_samples;         // samples that had the stripe
    std::vector<Estimate> vx, nu, syy, sxy;
    std::vector<Estimate> fphi;
  };
  Profiles profiles(long start = 0, long block = 0) const;

private:
  struct Chunk {
    long n = 0;
    std::vector<double> S, Svx, box, Syy, Sxy, boxy;
    std::vector<long> count;
    std::vector<double> fphi;
  };
  int chunk_;
  std::vector<double> time_, ft_, fn_;
  std::vector<std::string> names_;
  std::vector<std::vector<double>> values_;
  std::vector<Chunk> chunks_;
};

} // namespace nscd
