// The NCP solver object (include/nscd/ncp/solver.hpp):
//  * the one convergence test on synthetic error sequences: NaN/Inf, growth over the
//    minimum (after the warm-up), tolerance (and min_sweeps), the sweep cap;
//  * a monitor sees every check of a chain solve, the last one below the tolerance, and the
//    reason is converged_tol; a sweep cap gives diverged_max_sweeps;
//  * a type registered from outside the library (the worked example of docs/architecture.md:
//    "richardson", damped fixed-point sweeps x <- x + w (g(x) - x) over the nlgs sweep map)
//    is selectable by name, solves the chain to the analytic load on either path it
//    supports, and is refused on the path it does not;
//  * anderson around nlgs on the particle path reaches the analytic chain load.
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include "../src/ncp/solver_impl.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

using namespace nscd;

TEST(ConvergenceTest, Reasons)
{
  SolverOptions o;
  o.tol = 1e-6;
  o.max_sweeps = 100;
  o.divergence_factor = 1e3;
  {
    NcpConvergenceTest t(o, 0, 0);
    EXPECT_EQ(t.check(1, 1e-2, 0), NcpReason::Iterating);
    EXPECT_EQ(t.check(2, std::nan(""), 0), NcpReason::DivergedNanOrInf);
  }
  {
    NcpConvergenceTest t(o, 0, 0);
    EXPECT_EQ(t.check(1, 1e-3, 0), NcpReason::Iterating);
    EXPECT_EQ(t.check(2, 0.9, 0), NcpReason::Iterating);   // 900 x the minimum: not yet
    EXPECT_EQ(t.check(3, 1.1, 0), NcpReason::DivergedGrowth);
  }
  {
    NcpConvergenceTest t(o, 10, 0);  // growth counts after the warm-up only
    EXPECT_EQ(t.check(1, 1e-3, 0), NcpReason::Iterating);
    EXPECT_EQ(t.check(5, 10.0, 0), NcpReason::Iterating);
    EXPECT_EQ(t.check(11, 10.0, 0), NcpReason::DivergedGrowth);
  }
  {
    NcpConvergenceTest t(o, 0, 5);
    EXPECT_EQ(t.check(1, 1e-7, 0), NcpReason::Iterating);  // below tol before min_sweeps
    EXPECT_EQ(t.check(5, 1e-7, 2e-6), NcpReason::Iterating);  // Signorini counts too
    EXPECT_EQ(t.check(6, 1e-7, 1e-7), NcpReason::ConvergedTol);
  }
  {
    NcpConvergenceTest t(o, 0, 0);
    EXPECT_EQ(t.check(100, 1e-3, 0, false), NcpReason::Iterating);
    EXPECT_EQ(t.check(100, 1e-3, 0, true), NcpReason::DivergedMaxSweeps);
  }
  EXPECT_EQ(NcpReasonStatus(NcpReason::ConvergedCriterionI), SolveStatus::Converged);
  EXPECT_EQ(NcpReasonStatus(NcpReason::DivergedMaxSweeps), SolveStatus::MaxSweeps);
  EXPECT_EQ(NcpReasonStatus(NcpReason::DivergedGrowth), SolveStatus::Diverged);
}

namespace {

// ---- the worked example of docs/architecture.md: a type in one place ----
struct RichardsonData {
  double damping = 0.7;
};

PetscErrorCode richardson_solve(NcpSolver S, NcpSweepMap &map, PetscInt *sweeps, NcpReason *reason)
{
  const double w = static_cast<RichardsonData *>(S->data)->damping;
  std::vector<double> x(map.n), g(map.n);
  NcpConvergenceTest test(S->opt, 0, 0);
  PetscFunctionBeginUser;
  for (PetscInt k = 0;; ++k) {
    NcpError e;
    PetscCall(map.error(&e));
    NcpMonitorInfo info;
    info.sweep = k;
    info.error = e.stop_value();
    PetscCall(NcpSolverMonitor(S, info));
    *reason = test.check(k, e.error, e.signorini);
    *sweeps = k;
    if (*reason != NcpReason::Iterating) break;
    map.get(x.data());
    PetscCall(map.sweep(false));
    map.get(g.data());
    for (PetscInt i = 0; i < map.n; ++i) x[i] += w * (g[i] - x[i]);
    map.project(x.data());
    PetscCall(map.set(x.data()));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode richardson_solve_particle(NcpSolver S, NcpProblem &P, SolveStats *st)
{
  NcpSolver inner;
  NcpSweepMap *m = nullptr;
  PetscFunctionBeginUser;
  *st = SolveStats();
  PetscCall(NcpSolverCreate(S->comm, &inner));
  PetscCall(NcpSolverSetType(inner, "nlgs"));
  PetscCall(inner->ops.map_particle(inner, P, &m));
  std::unique_ptr<NcpSweepMap> own(m);
  NcpReason reason;
  PetscCall(richardson_solve(S, *m, &st->sweeps, &reason));
  PetscCall(NcpSolverDestroy(&inner));
  PetscCall(NcpFinalError(P, st));
  NcpSetReason(st, reason);
  PetscFunctionReturn(0);
}

PetscErrorCode richardson_setfromoptions(NcpSolver S, PetscOptionItems *PetscOptionsObject)
{
  auto *d = static_cast<RichardsonData *>(S->data);
  PetscFunctionBeginUser;
  PetscOptionsHeadBegin(PetscOptionsObject, "richardson options");
  PetscCall(PetscOptionsReal("-richardson_damping", "richardson: damping w of x <- x + w (g(x) - x)", "", d->damping, &d->damping, nullptr));
  PetscOptionsHeadEnd();
  PetscFunctionReturn(0);
}

PetscErrorCode richardson_destroy(NcpSolver S)
{
  PetscFunctionBeginUser;
  delete static_cast<RichardsonData *>(S->data);
  PetscFunctionReturn(0);
}

PetscErrorCode NcpCreate_Richardson(NcpSolver S)
{
  PetscFunctionBeginUser;
  S->data = new RichardsonData;
  S->ops.setfromoptions = richardson_setfromoptions;
  S->ops.solve_particle = richardson_solve_particle;
  S->ops.destroy = richardson_destroy;
  PetscFunctionReturn(0);
}
// ---- end of the example ----

struct Counter {
  int calls = 0;
  double last = -1;
};
PetscErrorCode count(NcpSolver, const NcpMonitorInfo &info, void *ctx)
{
  auto *c = static_cast<Counter *>(ctx);
  c->calls += 1;
  c->last = info.error;
  return 0;
}

// A 12-disk chain under gravity and a load (test_variants_mpi.cpp): the largest relative
// error of the contact loads against the analytic ones.
struct Chain {
  Scene base;
  double F = 2.5, g = 1.0, m = M_PI * 0.25;
  PetscInt n = 12;
  Chain()
  {
    SceneParams sp;
    sp.name = "chain";
    sp.n = n;
    sp.force = F;
    SceneBuild(sp, &base);
    base.gy = -g;
  }
  double load_error(Simulation &sim) const
  {
    double worst = 0;
    for (PetscInt k = 0; k < sim.contacts.pp.size(); ++k) {
      const ContactRow &r = sim.contacts.pp.row[k];
      const PetscInt top = std::max(sim.scene.p.gid[r.i], sim.scene.p.gid[r.j]);
      const double load = F + m * g * (double)(n - top);
      worst = std::max(worst, std::abs(r.rn / sim.scene.dt - load) / load);
    }
    return worst;
  }
};

} // namespace

TEST(SolverObject, MonitorAndReason)
{
  Chain c;
  Simulation sim;
  sim.comm = PETSC_COMM_SELF;
  sim.scene = c.base;
  sim.solver.max_sweeps = 1;  // solve_only assembles the step's problem (and sweeps once)
  ASSERT_EQ(sim.setup(), 0);
  ASSERT_EQ(sim.solve_only(), 0);
  NcpSolver S;
  ASSERT_EQ(NcpSolverCreate(PETSC_COMM_SELF, &S), 0);
  SolverOptions o;
  o.tol = 1e-10;
  o.max_sweeps = 100000;
  o.check_interval = 1;
  ASSERT_EQ(NcpSolverSetOptions(S, o), 0);
  Counter cnt;
  ASSERT_EQ(NcpSolverMonitorSet(S, count, &cnt), 0);
  SolveStats st;
  ASSERT_EQ(NcpSolverSolveParticle(S, sim.problem, &st), 0);
  NcpReason r;
  ASSERT_EQ(NcpSolverGetConvergedReason(S, &r), 0);
  EXPECT_EQ(r, NcpReason::ConvergedTol) << NcpReasonName(r);
  EXPECT_EQ(cnt.calls, st.sweeps);  // one check per sweep (check_interval 1)
  EXPECT_LE(cnt.last, 1e-10);
  EXPECT_LE(c.load_error(sim), 1e-8);
  // a sweep cap
  o.max_sweeps = 3;
  o.tol = 1e-14;
  ASSERT_EQ(NcpSolverSetOptions(S, o), 0);
  ASSERT_EQ(NcpSolverSolveParticle(S, sim.problem, &st), 0);
  EXPECT_EQ(st.reason, NcpReason::DivergedMaxSweeps);
  EXPECT_EQ(st.status, SolveStatus::MaxSweeps);
  EXPECT_EQ(st.sweeps, 3);
  ASSERT_EQ(NcpSolverDestroy(&S), 0);
}

TEST(SolverObject, RegisteredTypeAndAnderson)
{
  ASSERT_EQ(NcpSolverRegister("richardson", NcpCreate_Richardson), 0);
  std::vector<std::string> names;
  ASSERT_EQ(NcpSolverTypeNames(&names), 0);  // the registry, not a list in the code
  EXPECT_EQ(std::count(names.begin(), names.end(), "richardson"), 1);
  PetscBool particle, assembled;
  ASSERT_EQ(NcpSolverTypeSupports("richardson", &particle, &assembled), 0);
  EXPECT_TRUE(particle);
  EXPECT_FALSE(assembled);
  Chain c;
  for (const char *type : {"richardson", "anderson"}) {
    Simulation sim;
    sim.comm = PETSC_COMM_SELF;
    sim.scene = c.base;
    sim.solver.type = type;
    sim.solver.tol = 1e-12;
    sim.solver.max_sweeps = 200000;
    ASSERT_EQ(sim.setup(), 0);
    ASSERT_EQ(sim.solve_only(), 0);
    PetscPrintf(PETSC_COMM_SELF, "chain: %s %s in %d sweeps, error %.2e, load error %.2e\n", type, to_string(sim.last.solve.status),
                (int)sim.last.solve.sweeps, sim.last.solve.error, c.load_error(sim));
    EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged) << type;
    EXPECT_LE(c.load_error(sim), 1e-8) << type;
  }
  // the path a type does not support is refused with a message, not run
  AssembledProblem A;
  NcpSolver S;
  ASSERT_EQ(NcpSolverCreate(PETSC_COMM_SELF, &S), 0);
  ASSERT_EQ(NcpSolverSetType(S, "richardson"), 0);
  AssembledSolveResult res;
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode ierr = NcpSolverSolveAssembled(S, A, nullptr, nullptr, &res);
  PetscPopErrorHandler();
  EXPECT_EQ(ierr, PETSC_ERR_SUP);
  ASSERT_EQ(NcpSolverDestroy(&S), 0);
}
