// Physical invariance under parallelisation (thesis 9.5.4, Figs. 9.10-9.11), run on 1-4
// ranks: a static dense packing, relaxed once on every rank alone (PETSC_COMM_SELF, so the
// geometry is the same everywhere), then its contact forces solved from scratch
//  * on one rank with the solver seeds 1, 2, 3 (blocked sweep order, 64-contact blocks) and
//    with the fixed sweep order: the one-rank noise of the contact-force orientation
//    distribution f(phi) (18 bins on [0, pi));
//  * on all ranks of PETSC_COMM_WORLD with orb and metis.
// Asserted (collectively): the L1 distance of the normalised f(phi) of the N-rank run to
// the one-rank runs with seeds 1 and 2 is <= max(2 x the one-rank noise, 0.02), the noise
// being the largest pairwise distance among the one-rank solves (seeds 1, 2, 3 and the
// fixed sweep order); sigma_yy(y)/P per sample area in every bulk stripe of height 2 d
// lies within 3% of 1 (no jump at the rank interfaces); and both criteria reject deliberately perturbed data, so they can fail.
#include "nscd/decompose/distribute.hpp"
#include "nscd/measure/measure.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <vector>

using namespace nscd;

using nscd_test::world_size;

namespace {

const double kPressure = 0.25;
// Natural-map tolerance of the from-scratch solves. 1e-6 is out of reach from scratch here
// (the error stagnates at ~1.2e-5 after 50000 sweeps on one rank); the relaxation, warm
// started, does reach 1e-6.
const double kTol = 2e-5;

void Configure(Simulation &sim, std::uint64_t seed)
{
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = kTol;
  sim.solver.max_sweeps = 100000;
  sim.solver.check_interval = 10;
  // Blocked order with small blocks: with the default 1024 contacts per block a packing
  // this small is one block and the seed would change nothing; the random order of single
  // contacts converges too slowly from scratch (error 1.3e-5 after 50000 sweeps).
  sim.solver.order = SweepOrder::Blocked;
  sim.solver.block_size = 64;
  sim.solver.seed = seed;
}

// The packing of test_scenes.cpp (Packing.CarriesConfiningPressure), relaxed by 25 tight
// steps on this rank alone; built once per process.
const Scene &Relaxed()
{
  static Scene s;
  static bool done = false;
  if (!done) {
    SceneParams sp;
    sp.name = "packing";
    sp.n = 300;
    sp.mu = 0.5;
    sp.dt = 0.02;
    sp.pressure = kPressure;
    Simulation sim;
    sim.comm = PETSC_COMM_SELF;
    if (SceneBuild(sp, &sim.scene)) throw std::runtime_error("SceneBuild");
    Configure(sim, 1);
    sim.solver.tol = 1e-6;
    sim.solver.order = SweepOrder::Blocked;
    sim.solver.max_sweeps = 20000;
    sim.solver.check_interval = 20;
    if (sim.run(25)) throw std::runtime_error("relaxation");
    s = sim.scene;
    done = true;
  }
  return s;
}

struct Result {
  std::vector<double> f;    // normalised f(phi), sums to 1
  std::vector<double> y;    // bulk stripe centres
  std::vector<double> syy;  // sigma_yy(y) / P per sample area in the bulk stripes
  PetscInt sweeps = 0, contacts = 0;
  SolveStatus status = SolveStatus::MaxSweeps;
  double error = 0;
  double p = 0;             // boundary fraction (distributed runs)
};

// Forces from scratch for the relaxed packing on comm (distributed with `type` when given).
PetscErrorCode Solve(MPI_Comm comm, const char *type, std::uint64_t seed, Result *out, SweepOrder order = SweepOrder::Blocked)
{
  PetscFunctionBeginUser;
  Simulation sim;
  sim.comm = comm;
  sim.scene = Relaxed();
  Configure(sim, seed);
  sim.solver.order = order;
  PetscCall(sim.setup());
  std::unique_ptr<Distributed> dist;
  if (type) {
    DecomposeOptions o;
    o.type = type;
    PetscCall(DistributedSetup(sim, o, &dist));
  }
  sim.clear_impulses();
  PetscCall(sim.solve_only());
  out->sweeps = sim.last.solve.sweeps;
  out->status = sim.last.solve.status;
  out->error = sim.last.solve.error;
  {
    PetscInt l = sim.contacts.n_owned();
    PetscCallMPI(MPI_Allreduce(&l, &out->contacts, 1, MPIU_INT, MPI_SUM, comm));
  }
  if (dist) out->p = dist->stats().boundary_fraction;
  const Histogram h = force_orientation(sim.scene, sim.contacts, comm, 18);
  out->f = h.count;
  const double tot = std::accumulate(out->f.begin(), out->f.end(), 0.0);
  for (double &v : out->f) v /= tot;
  const Region reg = sample_region(sim.scene);
  double rmax = sim.scene.p.max_radius();
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &rmax, 1, MPI_DOUBLE, MPI_MAX, comm));
  const StripeProfile prof = stripe_profile(sim.scene, sim.contacts, comm, reg.ylo, reg.yhi, 4 * rmax);
  out->y.clear();
  out->syy.clear();
  for (int k = 0; k < prof.size(); ++k) {
    if (prof.y[k] < reg.ylo + 2.5 || prof.y[k] > reg.yhi - 2.5) continue;  // bulk: 2.5 d from the walls
    const double syy = prof.area[k] * (prof.sc[k].yy + prof.sf[k].yy + prof.sr[k].yy) / (prof.width * prof.h[k]);
    out->y.push_back(prof.y[k]);
    out->syy.push_back(syy / kPressure);
  }
  PetscFunctionReturn(0);
}

double L1(const std::vector<double> &a, const std::vector<double> &b)
{
  double d = 0;
  for (size_t k = 0; k < a.size(); ++k) d += std::abs(a[k] - b[k]);
  return d;
}

// The invariance criteria.
double FphiThreshold(double seed_noise) { return std::max(2 * seed_noise, 0.02); }
bool SameFphi(const std::vector<double> &f, const Result &s1, const Result &s2, double noise)
{
  return L1(f, s1.f) <= FphiThreshold(noise) && L1(f, s2.f) <= FphiThreshold(noise);
}
double WorstStripe(const std::vector<double> &syy)
{
  double w = 0;
  for (double v : syy) w = std::max(w, std::abs(v - 1));
  return w;
}

std::string Hist(const std::vector<double> &f)
{
  std::string s;
  char b[16];
  for (double v : f) {
    std::snprintf(b, sizeof b, " %.4f", v);
    s += b;
  }
  return s;
}

} // namespace

TEST(Invariance, ForceOrientationAndStressProfileIndependentOfRanks)
{
  const int np = world_size();
  // The relaxed geometry is bit-identical on every rank.
  {
    const Scene &s = Relaxed();
    double sum[2] = {0, 0};
    for (PetscInt k = 0; k < s.p.size(); ++k) {
      sum[0] += s.p.x[k] * (k + 1);
      sum[1] += s.p.y[k] * (k + 1);
    }
    double lo[2], hi[2];
    MPI_Allreduce(sum, lo, 2, MPI_DOUBLE, MPI_MIN, PETSC_COMM_WORLD);
    MPI_Allreduce(sum, hi, 2, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
    NSCD_EXPECT_ALL(lo[0] == hi[0] && lo[1] == hi[1]);
  }
  // One-rank noise of the solver path: the largest pairwise L1 distance among the solves
  // with the seeds 1, 2, 3 (order of the 64-contact blocks) and with the fixed (storage)
  // order. Seeds alone underestimate it: they change the order of blocks, not of the
  // contacts within them, while the partition changes the path more (block-Jacobi across
  // ranks), and the solution set of a hyperstatic packing is large.
  Result s1, s2, s3, sf;
  ASSERT_EQ(Solve(PETSC_COMM_SELF, nullptr, 1, &s1), 0);
  ASSERT_EQ(Solve(PETSC_COMM_SELF, nullptr, 2, &s2), 0);
  ASSERT_EQ(Solve(PETSC_COMM_SELF, nullptr, 3, &s3), 0);
  ASSERT_EQ(Solve(PETSC_COMM_SELF, nullptr, 1, &sf, SweepOrder::Fixed), 0);
  NSCD_EXPECT_ALL(s1.status == SolveStatus::Converged && s2.status == SolveStatus::Converged && s3.status == SolveStatus::Converged &&
                  sf.status == SolveStatus::Converged);
  const double seed_noise = std::max({L1(s1.f, s2.f), L1(s1.f, s3.f), L1(s2.f, s3.f)});
  const double noise = std::max({seed_noise, L1(sf.f, s1.f), L1(sf.f, s2.f), L1(sf.f, s3.f)});
  PetscPrintf(PETSC_COMM_WORLD, "1 rank seed 1: %d contacts, %d sweeps (error %.2e); seeds 2, 3, fixed order: %d, %d, %d sweeps; L1 seeds 1-2 %.4f, 1-3 %.4f, 2-3 %.4f, fixed-seed 1 %.4f: seed noise %.4f, path noise %.4f, threshold %.4f\n",
              (int)s1.contacts, (int)s1.sweeps, s1.error, (int)s2.sweeps, (int)s3.sweeps, (int)sf.sweeps, L1(s1.f, s2.f), L1(s1.f, s3.f), L1(s2.f, s3.f),
              L1(sf.f, s1.f), seed_noise, noise, FphiThreshold(noise));
  PetscPrintf(PETSC_COMM_WORLD, "  f(phi) seed 1:%s\n", Hist(s1.f).c_str());
  // The seeds give different solutions (otherwise the noise estimate is empty), and all
  // carry P in the bulk.
  NSCD_EXPECT_ALL(noise > 0);
  NSCD_EXPECT_ALL(s1.syy.size() >= 4);
  NSCD_EXPECT_ALL(WorstStripe(s1.syy) < 0.03);
  NSCD_EXPECT_ALL(WorstStripe(s2.syy) < 0.03);
  NSCD_EXPECT_ALL(WorstStripe(s3.syy) < 0.03);
  NSCD_EXPECT_ALL(WorstStripe(sf.syy) < 0.03);
  double seed_dprof = 0;
  for (size_t k = 0; k < s1.syy.size(); ++k) seed_dprof = std::max(seed_dprof, std::abs(s1.syy[k] - s2.syy[k]));

  // The criteria can fail: f(phi) turned by one bin (10 degrees) and f(phi) with half of
  // the weight moved from the vertical to the horizontal bins; a stripe 5% off P.
  {
    std::vector<double> turned(s1.f.size()), flat = s1.f;
    for (size_t k = 0; k < s1.f.size(); ++k) turned[(k + 1) % s1.f.size()] = s1.f[k];
    const size_t nb = flat.size();
    double moved = 0;
    for (size_t k = nb / 3; k < 2 * nb / 3; ++k) { moved += 0.5 * flat[k]; flat[k] *= 0.5; }
    for (size_t k = 0; k < nb; ++k)
      if (k < nb / 3 || k >= 2 * nb / 3) flat[k] += moved / (nb - nb / 3);
    PetscPrintf(PETSC_COMM_WORLD, "perturbed f(phi): turned by one bin L1 %.4f, 50%% vertical -> horizontal L1 %.4f (threshold %.4f)\n",
                L1(turned, s1.f), L1(flat, s1.f), FphiThreshold(noise));
    NSCD_EXPECT_ALL(!SameFphi(turned, s1, s2, noise));
    NSCD_EXPECT_ALL(!SameFphi(flat, s1, s2, noise));
    std::vector<double> jump = s1.syy;
    jump[jump.size() / 2] *= 1.05;
    NSCD_EXPECT_ALL(WorstStripe(jump) >= 0.03);
  }

  for (const char *type : {"orb", "metis"}) {
    Result r;
    ASSERT_EQ(Solve(PETSC_COMM_WORLD, type, 1, &r), 0);
    const double d1 = L1(r.f, s1.f), d2 = L1(r.f, s2.f);
    double dprof = 0;
    for (size_t k = 0; k < std::min(r.syy.size(), s1.syy.size()); ++k) dprof = std::max(dprof, std::abs(r.syy[k] - s1.syy[k]));
    PetscPrintf(PETSC_COMM_WORLD,
                "%-5s %d ranks: p %.3f, %d sweeps (%s, error %.2e); L1 f(phi) to seed 1 %.4f, to seed 2 %.4f (threshold %.4f); "
                "worst bulk |sigma_yy/P - 1| %.4f; max |sigma_yy/P - 1 rank| %.4f (seeds %.4f)\n",
                type, np, r.p, (int)r.sweeps, to_string(r.status), r.error, d1, d2, FphiThreshold(noise), WorstStripe(r.syy), dprof, seed_dprof);
    PetscPrintf(PETSC_COMM_WORLD, "  f(phi):%s\n", Hist(r.f).c_str());
    NSCD_EXPECT_ALL(r.status == SolveStatus::Converged);
    NSCD_EXPECT_ALL(r.contacts == s1.contacts);
    NSCD_EXPECT_ALL(SameFphi(r.f, s1, s2, noise));
    NSCD_EXPECT_ALL(r.syy.size() == s1.syy.size());
    NSCD_EXPECT_ALL(WorstStripe(r.syy) < 0.03);
  }
}
