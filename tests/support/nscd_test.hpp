// Helpers shared by the tests: collective assertions (every rank must agree before a
// test fails, so no rank leaves a collective call early), the source-tree paths, the
// world size, a simulation on one rank or distributed (SimRun) and the natural-map error
// of a problem's current impulses.
#pragma once
#include "nscd/distribute.hpp"
#include "nscd/ncp.hpp"
#include "nscd/sim.hpp"

#include <gtest/gtest.h>
#include <petscsys.h>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>

namespace nscd_test {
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
inline std::string source_dir()
{
  const char *s = std::getenv("NSCD_SOURCE_DIR");
  return s ? s : ".";
}
inline std::string shared_data(const std::string &f) { return source_dir() + "/tests/data/" + f; }
} // namespace nscd_test
#define NSCD_EXPECT_ALL(cond) EXPECT_TRUE(nscd_test::all_ranks(cond)) << #cond
