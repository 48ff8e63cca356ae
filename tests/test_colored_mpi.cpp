// The colored solver (multicolour block Gauss-Seidel across ranks, src/ncp/solve.cpp):
// no contact is updated from a neighbour rank's stale values, so the sweep count to a
// tolerance does not grow with the rank count, unlike the hybrid nlgs of thesis 9.4.1.
// Chain (Fig. 9.9a) and frictionless lattice (Fig. 9.9c): exact forces and sweep counts
// within 2% of the one-rank count, on every rank count (ctest runs 1-4).
#include "nscd/decompose/distribute.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <cmath>
#include <memory>

using namespace nscd;

namespace {
struct Result {
  PetscInt sweeps = 0;
  SolveStatus status = SolveStatus::MaxSweeps;
  double max_dev = 0;
};

PetscErrorCode Solve(const char *scene, PetscInt n, const char *solver, const char *partition, bool distributed, Result *out)
{
  PetscFunctionBeginUser;
  SceneParams sp;
  sp.name = scene;
  sp.n = n;
  sp.mu = 0;
  sp.force = 2.0;
  Simulation sim;
  sim.comm = distributed ? PETSC_COMM_WORLD : PETSC_COMM_SELF;
  PetscCall(SceneBuild(sp, &sim.scene));
  sim.solver.type = solver;
  sim.solver.order = SweepOrder::Fixed;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-11;
  sim.solver.max_sweeps = 1000000;
  sim.solver.check_interval = 1;
  PetscCall(sim.setup());
  std::unique_ptr<Distributed> dist;
  if (distributed) {
    sim.solver.boundary_omega = 1.0;  // the thesis scheme: no relaxation of cross-rank contacts
    DecomposeOptions o;
    o.type = partition;
    PetscCall(DistributedSetup(sim, o, &dist));
  }
  PetscCall(sim.solve_only());
  out->sweeps = sim.last.solve.sweeps;
  out->status = sim.last.solve.status;
  out->max_dev = 0;
  for (const ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
    for (PetscInt k = 0; k < L->n_owned; ++k) out->max_dev = std::max(out->max_dev, std::abs(L->row[k].rn / sim.scene.dt - sp.force) / sp.force);
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &out->max_dev, 1, MPI_DOUBLE, MPI_MAX, sim.comm));
  PetscFunctionReturn(0);
}
} // namespace

class Colored : public ::testing::TestWithParam<std::tuple<const char *, PetscInt, const char *>> {};

TEST_P(Colored, SweepCountDoesNotGrowWithRanks)
{
  const char *scene = std::get<0>(GetParam()), *partition = std::get<2>(GetParam());
  const PetscInt n = std::get<1>(GetParam());
  Result one, many;
  ASSERT_EQ(Solve(scene, n, "colored", partition, false, &one), 0);
  ASSERT_EQ(Solve(scene, n, "colored", partition, true, &many), 0);
  EXPECT_EQ(one.status, SolveStatus::Converged);
  EXPECT_EQ(many.status, SolveStatus::Converged);
  EXPECT_LT(many.max_dev, 1e-7);  // every contact carries F
  EXPECT_LE(std::abs((double)many.sweeps - one.sweeps), 0.02 * one.sweeps) << "1 rank " << one.sweeps << ", N ranks " << many.sweeps;
}

INSTANTIATE_TEST_SUITE_P(Scenes, Colored,
                         ::testing::Values(std::make_tuple("chain", (PetscInt)32, "orb"), std::make_tuple("chain", (PetscInt)32, "strips"),
                                           std::make_tuple("lattice", (PetscInt)100, "orb")));

TEST(Colored, HybridNlgsGrowsWhereColoredDoesNot)
{
  // The control: on > 2 ranks the hybrid nlgs needs more sweeps than on one (thesis 9.5.3).
  const int size = nscd_test::world_size();
  Result one, many;
  ASSERT_EQ(Solve("chain", 32, "nlgs", "orb", false, &one), 0);
  ASSERT_EQ(Solve("chain", 32, "nlgs", "orb", true, &many), 0);
  if (size >= 2) EXPECT_GT(many.sweeps, one.sweeps);
}
