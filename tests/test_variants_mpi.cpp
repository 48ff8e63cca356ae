// Every registered solver type with a particle solve (the registry, NcpSolverTypeNames) on
// 1-4 ranks (on > 1 rank through the distributed driver, partitioner orb):
//  * a vertical chain of n disks between a fixed bottom wall and a free top plate pushed
//    down by F, under gravity g: every contact (owned and foreign rows, all ranks) carries
//    the analytic load R_n / dt = F + (weight of the disks above it), relative error
//    <= 1e-8; every body (native and ghost) ends at rest; the solver says converged with
//    natural-map error <= tol (the NcpProblem::residual measure). Frictionless for every
//    variant; with mu = 0.5 also for the sweep variants and apgd (vi rejects friction);
//  * vi on a frictionless 300-disk packing with a velocity field, distributed, gives the
//    impulses (per contact key) and the body velocities (per global id) of nlgs solved on
//    one rank to 1e-10,
//    with natural-map error <= its tol and a converged status;
//  * vi rejects particle friction, wall friction and rolling friction with PETSC_ERR_SUP.
// All assertions are collective (nscd_test.hpp).
#include "nscd/decompose/distribute.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

using namespace nscd;

using nscd_test::residual_error;
using nscd_test::SimRun;
using nscd_test::world_size;

namespace {

// The registered types that solve particle problems (anderson: around nlgs).
std::vector<std::string> registered_variants()
{
  std::vector<std::string> all, out;
  NcpSolverTypeNames(&all);
  for (const std::string &t : all) {
    PetscBool particle = PETSC_FALSE, assembled = PETSC_FALSE;
    NcpSolverTypeSupports(t.c_str(), &particle, &assembled);
    if (particle) out.push_back(t);
  }
  return out;
}

} // namespace

TEST(Variants, RegistryHasEveryType)
{
  const std::vector<std::string> v = registered_variants();
  for (const char *t : {"nlgs", "jacobi", "mixed", "colored", "apgd", "vi", "anderson"})
    NSCD_EXPECT_ALL(std::find(v.begin(), v.end(), t) != v.end());
  PetscBool particle = PETSC_FALSE, assembled = PETSC_FALSE;
  ASSERT_EQ(NcpSolverTypeSupports("anderson", &particle, &assembled), 0);
  NSCD_EXPECT_ALL(particle && assembled);
}

TEST(Variants, ChainCarriesTheLoadExactly)
{
  const PetscInt n = 12;
  const double F = 2.5, g = 1.0, tol = 1e-12;
  const double m = M_PI * 0.25;  // rho = 1, r = 0.5
  for (double mu : {0.0, 0.5}) {
    SceneParams sp;
    sp.name = "chain";
    sp.n = n;
    sp.force = F;
    sp.mu = sp.mu_wall = mu;
    Scene base;
    ASSERT_EQ(SceneBuild(sp, &base), 0);
    base.gy = -g;
    for (PetscInt k = 0; k < base.p.size(); ++k) ASSERT_NEAR(base.p.m[k], m, 1e-14);
    for (const std::string &type : registered_variants()) {
      if (type == "vi" && mu > 0) continue;  // frictionless reference (rejection tested below)
      SimRun run;
      ASSERT_EQ(run.setup(base, true), 0);
      SolverOptions &o = run.sim.solver;
      o.type = type;
      o.convergence = Convergence::Natural;
      o.tol = tol;
      o.max_sweeps = 200000;
      if (type == "mixed") o.parallel_fraction = 0.3;
      // jacobi at its default omega = 1: the chain's W is positive definite and its graph
      // bipartite, so the spectrum of D^-1 W lies inside (0, 2) (symmetric about 1) and
      // the undamped iteration converges (omega 0.9 would only slow it: 3920 vs 3580
      // sweeps without gravity).
      o.omega = 1.0;
      ASSERT_EQ(run.sim.solve_only(), 0);
      const SolveStats &st = run.sim.last.solve;
      const Scene &s = run.sim.scene;
      const NcpProblem &P = run.sim.problem;
      double worst = 0, vmax = 0;
      PetscInt rows = 0;
      // Particle-particle rows: the contact below disk max(a, b) carries F and the disks
      // from max(a, b) up; wall rows: bottom carries F + n m g, the plate F.
      for (PetscInt k = 0; k < run.sim.contacts.pp.size(); ++k) {
        const ContactRow &r = run.sim.contacts.pp.row[k];
        const PetscInt top = std::max(s.p.gid[r.i], s.p.gid[r.j]);
        const double load = F + m * g * (double)(n - top);
        worst = std::max(worst, std::abs(r.rn / s.dt - load) / load);
        ++rows;
      }
      for (PetscInt k = 0; k < run.sim.contacts.pw.size(); ++k) {
        const ContactRow &r = run.sim.contacts.pw.row[k];
        const double load = s.walls[r.j].name == "bottom" ? F + m * g * (double)n : F;
        worst = std::max(worst, std::abs(r.rn / s.dt - load) / load);
        worst = std::max(worst, std::abs(r.rt) / (s.dt * load));
        ++rows;
      }
      for (const BodyRow &b : P.body) vmax = std::max({vmax, std::abs(b.vx), std::abs(b.vy), std::abs(b.w)});
      for (const WallRow &w : P.wall) vmax = std::max(vmax, std::abs(w.vn));
      double gw = 0, gv = 0;
      MPI_Allreduce(&worst, &gw, 1, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
      MPI_Allreduce(&vmax, &gv, 1, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
      PetscPrintf(PETSC_COMM_WORLD,
                  "chain n %d mu %.1f on %d ranks: %-7s %s in %6d sweeps (%.3f s), error %.2e, max rel. load error %.2e, max |v| %.1e\n",
                  (int)n, mu, world_size(), type.c_str(), to_string(st.status), (int)st.sweeps,
                  st.time_sweeps + st.time_exchange, st.error, gw, gv);
      NSCD_EXPECT_ALL(rows > 0);
      NSCD_EXPECT_ALL(st.status == SolveStatus::Converged);
      NSCD_EXPECT_ALL(std::isfinite(st.error) && st.error <= tol);
      NSCD_EXPECT_ALL(std::abs(st.error - residual_error(P)) <= 1e-3 * tol);
      NSCD_EXPECT_ALL(worst <= 1e-8);
      // At rest: v = 0 up to the impulse error (|dv| ~ |dR| / m, R ~ dt (F + n m g)).
      NSCD_EXPECT_ALL(vmax <= 1e-8 * s.dt * (F + n * m * g) / m);
    }
  }
}

TEST(Variants, ViMatchesNlgsOnAFrictionlessPacking)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 300;
  sp.mu = sp.mu_wall = 0;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  // A velocity field on the packing at rest (deterministic in the global id), so that the
  // impulses from scratch mix closing and opening contacts; then forces from scratch.
  for (PetscInt k = 0; k < base.p.size(); ++k) {
    const double id = (double)base.p.gid[k];
    base.p.vx[k] = 0.1 * std::sin(1.3 * id);
    base.p.vy[k] = 0.1 * std::cos(1.7 * id);
  }
  const double tol_ref = 1e-10, tol_vi = 1e-10;
  SimRun ref;
  ASSERT_EQ(ref.setup(base, false), 0);
  ref.sim.solver.type = "nlgs";
  ref.sim.solver.tol = tol_ref;
  ref.sim.solver.max_sweeps = 2000000;
  ref.sim.clear_impulses();
  ASSERT_EQ(ref.sim.solve_only(), 0);
  const SolveStats rst = ref.sim.last.solve;
  NSCD_EXPECT_ALL(rst.status == SolveStatus::Converged && rst.error <= tol_ref);
  std::map<std::uint64_t, double> rn_ref[2];
  double rmax = 0, vref = 0;
  for (int l = 0; l < 2; ++l) {
    const ContactList &L = l == 0 ? ref.sim.contacts.pp : ref.sim.contacts.pw;
    for (PetscInt k = 0; k < L.size(); ++k) {
      rn_ref[l][L.key[k]] = L.row[k].rn;
      rmax = std::max(rmax, L.row[k].rn);
    }
  }
  std::map<PetscInt, BodyRow> v_ref;
  for (PetscInt k = 0; k < ref.sim.problem.n_native; ++k) {
    v_ref[ref.sim.scene.p.gid[k]] = ref.sim.problem.body[k];
    const BodyRow &b = ref.sim.problem.body[k];
    vref = std::max({vref, std::abs(b.vx), std::abs(b.vy)});
  }

  SimRun run;
  ASSERT_EQ(run.setup(base, true), 0);
  run.sim.solver.type = "vi";
  run.sim.solver.tol = tol_vi;
  run.sim.clear_impulses();
  ASSERT_EQ(run.sim.solve_only(), 0);
  const SolveStats &st = run.sim.last.solve;
  const NcpProblem &P = run.sim.problem;
  double l[4] = {0, 0, 0, 0}, g4[4];  // max |dR|, max |dv|, missing keys, max |w|
  PetscInt mine = run.sim.contacts.n_owned(), all = 0;
  MPI_Allreduce(&mine, &all, 1, MPIU_INT, MPI_SUM, PETSC_COMM_WORLD);
  for (int li = 0; li < 2; ++li) {
    const ContactList &L = li == 0 ? run.sim.contacts.pp : run.sim.contacts.pw;
    for (PetscInt k = 0; k < L.size(); ++k) {  // owned and foreign rows
      auto it = rn_ref[li].find(L.key[k]);
      if (it == rn_ref[li].end()) { l[2] += 1; continue; }
      l[0] = std::max(l[0], std::abs(L.row[k].rn - it->second));
      l[0] = std::max(l[0], std::abs(L.row[k].rt));
    }
  }
  for (PetscInt k = 0; k < (PetscInt)P.body.size(); ++k) {  // native and ghost bodies
    auto it = v_ref.find(run.sim.scene.p.gid[k]);
    if (it == v_ref.end()) { l[2] += 1; continue; }
    const BodyRow &a = P.body[k], &b = it->second;
    l[1] = std::max({l[1], std::abs(a.vx - b.vx), std::abs(a.vy - b.vy)});
    l[3] = std::max(l[3], std::abs(a.w));
  }
  MPI_Allreduce(l, g4, 4, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
  PetscPrintf(PETSC_COMM_WORLD,
              "packing 300, mu 0, from scratch: nlgs (1 rank) %d sweeps %.3f s error %.2e; vi (%d ranks) %s in %d Newton its %.3f s error %.2e; "
              "%d contacts, max |dR| / max R %.2e, max |dv| / max |v| %.2e\n",
              (int)rst.sweeps, rst.time_sweeps + rst.time_exchange, rst.error, world_size(), to_string(st.status),
              (int)st.sweeps, st.time_sweeps + st.time_exchange, st.error, (int)all, g4[0] / rmax, g4[1] / vref);
  NSCD_EXPECT_ALL(all == ref.sim.contacts.n_owned());
  NSCD_EXPECT_ALL(g4[2] == 0);
  NSCD_EXPECT_ALL(st.status == SolveStatus::Converged);
  NSCD_EXPECT_ALL(std::isfinite(st.error) && st.error <= tol_vi);
  NSCD_EXPECT_ALL(std::abs(st.error - residual_error(P)) <= 1e-3 * tol_vi);
  NSCD_EXPECT_ALL(st.sweeps >= 1 && st.sweeps <= 100);
  NSCD_EXPECT_ALL(rmax > 0 && g4[0] <= 1e-6 * rmax);
  NSCD_EXPECT_ALL(vref > 0 && g4[1] <= 1e-6 * vref);
  NSCD_EXPECT_ALL(g4[3] == 0);  // frictionless: no spin from contacts (w starts at 0)
}

TEST(Variants, ViRejectsFriction)
{
  struct Case { double mu, mu_wall, mu_roll; };
  for (Case c : {Case{0.5, 0.0, 0.0}, Case{0.0, 0.3, 0.0}, Case{0.0, 0.0, 0.01}}) {
    SceneParams sp;
    sp.name = "chain";
    sp.n = 4;
    sp.mu = c.mu;
    sp.mu_wall = c.mu_wall;
    sp.mu_roll = c.mu_roll;
    Scene base;
    ASSERT_EQ(SceneBuild(sp, &base), 0);
    SimRun run;
    ASSERT_EQ(run.setup(base, true), 0);
    run.sim.solver.type = "vi";
    PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
    const PetscErrorCode ierr = run.sim.solve_only();
    PetscPopErrorHandler();
    NSCD_EXPECT_ALL(ierr == PETSC_ERR_SUP);
  }
  // The same chain without friction is accepted.
  SceneParams sp;
  sp.name = "chain";
  sp.n = 4;
  sp.mu = sp.mu_wall = 0;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  SimRun run;
  ASSERT_EQ(run.setup(base, true), 0);
  run.sim.solver.type = "vi";
  ASSERT_EQ(run.sim.solve_only(), 0);
  NSCD_EXPECT_ALL(run.sim.last.solve.status == SolveStatus::Converged);
}
