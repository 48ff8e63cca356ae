// Helpers shared by the tests: collective assertions (every rank must agree before a
// test fails, so no rank leaves a collective call early), the source-tree paths, the
// world size, a simulation on one rank or distributed (SimRun), the natural-map error
// of a problem's current impulses, and the relaxation and bulk stress of a static packing.
#pragma once
#include "nscd/decompose/distribute.hpp"
#include "nscd/measure/measure.hpp"
#include "nscd/ncp/solver.hpp"
#include "nscd/sim/sim.hpp"

#include <gtest/gtest.h>
#include <petscsys.h>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>

namespace nscd_test {
// The sanitizer build (./test.sh --sanitize, -DNSCD_SANITIZE=ON) runs 10-60x slower, and
// on 3-4 oversubscribed ranks every ghost exchange waits for a scheduler slice: the
// slowest tests use sized(normal, sanitized), a smaller problem with the same assertions.
#ifdef NSCD_SANITIZE
inline constexpr bool kSanitize = true;
#else
inline constexpr bool kSanitize = false;
#endif
template <class T> constexpr T sized(T normal, T sanitized) { return kSanitize ? sanitized : normal; }

// nscd-solve's solver settings with another tolerance and sweep cap.
inline nscd::SolverOptions nscd_solve_settings(double tol, PetscInt max_sweeps)
{
  nscd::SolverOptions o = nscd::SolverOptionsAssembledDefaults();
  o.tol = tol;
  o.max_sweeps = max_sweeps;
  return o;
}

inline int world_size()
{
  int s;
  MPI_Comm_size(PETSC_COMM_WORLD, &s);
  return s;
}

// A simulation on PETSC_COMM_WORLD (distributed with orb when there are several ranks) or
// on PETSC_COMM_SELF (the one-rank reference, computed on every rank).
struct SimRun {
  nscd::Simulation sim;
  std::unique_ptr<nscd::Distributed> dist;
  PetscErrorCode setup(const nscd::Scene &base, bool world)
  {
    PetscFunctionBeginUser;
    sim.comm = world ? PETSC_COMM_WORLD : PETSC_COMM_SELF;
    sim.scene = base;
    PetscCall(sim.setup());
    int size;
    PetscCallMPI(MPI_Comm_size(sim.comm, &size));
    if (size > 1) {
      nscd::DecomposeOptions o;
      o.type = "orb";
      PetscCall(nscd::DistributedSetup(sim, o, &dist));
    }
    PetscFunctionReturn(0);
  }
};

// Natural-map error of the current impulses, as NcpProblem::residual measures it.
inline double residual_error(const nscd::NcpProblem &P)
{
  double F2, R2, u2;
  P.residual(&F2, &R2, &u2);
  return std::sqrt(F2 / P.q_norm2);
}

inline bool all_ranks(bool ok, MPI_Comm comm = PETSC_COMM_WORLD)
{
  int l = ok ? 1 : 0, g = 0;
  MPI_Allreduce(&l, &g, 1, MPI_INT, MPI_MIN, comm);
  return g == 1;
}
// A freshly compressed packing (SceneBuild) keeps overlaps of ~1e-4 d, whose Signorini
// correction (u_n = -g/dt) would add impulses of the order of the static ones: relax it
// with tight solves (natural map 1e-6, at most 20000 sweeps, checked every 20) for
// `steps` steps, until the overlaps are gone and the packing is at rest. The solver
// settings stay on sim.
inline PetscErrorCode relax_packing(nscd::Simulation &sim, PetscInt steps = 25)
{
  PetscFunctionBeginUser;
  sim.solver.convergence = nscd::Convergence::Natural;
  sim.solver.tol = 1e-6;
  sim.solver.max_sweeps = 20000;
  sim.solver.check_interval = 20;
  PetscCall(sim.run(steps));
  PetscFunctionReturn(0);
}

// sigma_yy of a static packing under the confining pressure P (thesis 9.5.4, Fig. 9.11):
// stripes of two diameters (with one, the area-weighting of per-particle stress, Eq. 5.2,
// alone fluctuates by ~2% stripe to stripe in a sample only 15 d wide); the bulk is the
// sample region without `margin` diameters next to the walls.
struct BulkStress {
  nscd::Region reg;
  nscd::StripeProfile prof;
  nscd::StressParts bulk;  // nscd::bulk_stress over the bulk
  int stripes = 0;         // stripes whose centre lies in the bulk
  double worst = 0;        // max over them of |sigma_yy(y) / P - 1|
};
inline BulkStress packing_bulk_stress(const nscd::Simulation &sim, double P, double margin = 2.5)
{
  BulkStress b;
  b.reg = nscd::sample_region(sim.scene);
  const double dy = 4 * sim.scene.p.max_radius();
  b.prof = nscd::stripe_profile(sim.scene, sim.contacts, PETSC_COMM_WORLD, b.reg.ylo, b.reg.yhi, dy);
  const nscd::StripeProfile &prof = b.prof;
  for (int k = 0; k < prof.size(); ++k) {
    if (prof.y[k] < b.reg.ylo + margin || prof.y[k] > b.reg.yhi - margin) continue;
    // Stripe stress per sample area: sigma_yy(y) = sum_i S_ik sigma_i,yy / (Lx dy).
    const double syy = prof.area[k] * (prof.sc[k].yy + prof.sf[k].yy + prof.sr[k].yy) / (prof.width * prof.h[k]);
    b.worst = std::max(b.worst, std::abs(syy / P - 1));
    ++b.stripes;
  }
  b.bulk = nscd::bulk_stress(prof, b.reg.ylo + margin, b.reg.yhi - margin);
  return b;
}

// relax_packing, then packing_bulk_stress.
inline PetscErrorCode relax_and_bulk_stress(nscd::Simulation &sim, double P, BulkStress *out, PetscInt steps = 25)
{
  PetscFunctionBeginUser;
  PetscCall(relax_packing(sim, steps));
  *out = packing_bulk_stress(sim, P);
  PetscFunctionReturn(0);
}

inline std::string source_dir()
{
  const char *s = std::getenv("NSCD_SOURCE_DIR");
  return s ? s : ".";
}
inline std::string shared_data(const std::string &f) { return source_dir() + "/tests/data/" + f; }
} // namespace nscd_test
#define NSCD_EXPECT_ALL(cond) EXPECT_TRUE(nscd_test::all_ranks(cond)) << #cond
