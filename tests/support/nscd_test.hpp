// Helpers shared by the tests: collective assertions (every rank must agree before a
// test fails, so no rank leaves a collective call early) and the source-tree paths.
#pragma once
#include <gtest/gtest.h>
#include <petscsys.h>
#include <cstdlib>
#include <string>

namespace nscd_test {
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
