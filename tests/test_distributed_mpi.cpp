// The distributed step (distribute.hpp), run on 1-4 ranks:
//  * chain between plates (thesis Fig. 9.9a): every contact carries exactly F dt after a
//    tight natural-map solve, for orb, strips and metis, on owned and foreign rows; the
//    sweeps to tolerance against the one-rank solve are printed (block-Jacobi across ranks);
//  * packings stepped with moving particles (shear: periodic x, moving walls): no particle
//    lost or duplicated (count and sorted id set), the global contact count equals the
//    one-rank detection of the gathered configuration every step, and the trajectory
//    follows the one-rank run (contact count per step, positions).
// All assertions are collective (nscd_test.hpp).
#include "nscd/decompose/distribute.hpp"
#include "nscd/ncp/kernels.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

using namespace nscd;

using nscd_test::world_size;

namespace {

struct ChainRun {
  PetscInt sweeps = 0;
  SolveStatus status = SolveStatus::MaxSweeps;
  double max_dev = 0;   // max over all local rows of |rn/dt - F| / F
  PetscInt rows = 0;    // local rows checked
  PetscInt contacts = 0; // global owned contacts
  PetscInt foreign = 0;  // global foreign rows
};

PetscErrorCode RunChain(const char *type, PetscInt n, double F, bool distributed, ChainRun *out)
{
  PetscFunctionBeginUser;
  SceneParams sp;
  sp.name = "chain";
  sp.n = n;
  sp.force = F;
  Simulation sim;
  sim.comm = distributed ? PETSC_COMM_WORLD : PETSC_COMM_SELF;
  PetscCall(SceneBuild(sp, &sim.scene));
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = 1e-13;
  sim.solver.max_sweeps = 1000000;
  sim.solver.check_interval = 1;
  PetscCall(sim.setup());
  std::unique_ptr<Distributed> dist;
  if (distributed) {
    DecomposeOptions o;
    o.type = type;
    PetscCall(DistributedSetup(sim, o, &dist));
  }
  PetscCall(sim.solve_only());
  out->sweeps = sim.last.solve.sweeps;
  out->status = sim.last.solve.status;
  const double dt = sim.scene.dt;
  out->max_dev = 0;
  out->rows = 0;
  for (const ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
    for (const ContactRow &r : L->row) {
      out->max_dev = std::max(out->max_dev, std::abs(r.rn / dt - F) / F);
      out->rows += 1;
    }
  PetscInt l[2] = {sim.contacts.n_owned(), sim.contacts.pp.size() - sim.contacts.pp.n_owned}, g[2];
  PetscCallMPI(MPI_Allreduce(l, g, 2, MPIU_INT, MPI_SUM, sim.comm));
  out->contacts = g[0];
  out->foreign = g[1];
  PetscFunctionReturn(0);
}

} // namespace

TEST(Distributed, ChainCarriesFEverywhere)
{
  const int np = world_size();
  const double F = 2.5;
  // Sanitizer build: chains of 12 and 16 (sweeps grow as n^2; check_interval 1).
  const std::vector<PetscInt> sizes = nscd_test::kSanitize ? std::vector<PetscInt>{12, 16} : std::vector<PetscInt>{16, 24, 32};
  for (PetscInt n : sizes) {
    ChainRun ref;
    ASSERT_EQ(RunChain("", n, F, false, &ref), 0);
    for (const char *type : {"orb", "strips", "metis"}) {
      ChainRun run;
      ASSERT_EQ(RunChain(type, n, F, true, &run), 0);
      PetscPrintf(PETSC_COMM_WORLD,
                  "chain n %2d %-6s ranks %d: sweeps %6d (1 rank %6d, ratio %.2f), contacts %d, foreign rows %d, max |rn/dt - F|/F %.2e\n",
                  (int)n, type, np, (int)run.sweeps, (int)ref.sweeps, (double)run.sweeps / ref.sweeps, (int)run.contacts,
                  (int)run.foreign, run.max_dev);
      NSCD_EXPECT_ALL(run.status == SolveStatus::Converged);
      NSCD_EXPECT_ALL(run.max_dev <= 1e-8);
      NSCD_EXPECT_ALL(run.contacts == n + 1);
      NSCD_EXPECT_ALL(ref.max_dev <= 1e-8);
      // Each rank boundary of a chain cut into np pieces is one shared contact seen by
      // both sides: at least np - 1 foreign rows (ORB/strips cut the chain across y).
      NSCD_EXPECT_ALL(run.foreign >= np - 1);
      // Block-Jacobi across ranks never beats the one-rank Gauss-Seidel on a chain here.
      if (np > 1) NSCD_EXPECT_ALL(run.sweeps >= ref.sweeps * 0.9);
    }
  }
}

namespace {

struct Gathered {
  Scene s;  // the whole configuration (natives of all ranks), sorted by id
};

struct GRec {
  std::int64_t gid;
  double v[13];
};

PetscErrorCode GatherScene(const Simulation &sim, Scene *out)
{
  PetscFunctionBeginUser;
  const Particles &p = sim.scene.p;
  std::vector<GRec> mine(p.n_native);
  for (PetscInt k = 0; k < p.n_native; ++k) {
    GRec &r = mine[k];
    r.gid = p.gid[k];
    const double f[13] = {p.x[k], p.y[k], p.theta[k], p.vx[k], p.vy[k], p.w[k], p.r[k], p.m[k], p.I[k], p.inv_m[k], p.inv_I[k], p.fx[k], p.fy[k]};
    std::copy(f, f + 13, r.v);
  }
  int size;
  PetscCallMPI(MPI_Comm_size(sim.comm, &size));
  int nb = (int)(mine.size() * sizeof(GRec));
  std::vector<int> rc(size), rd(size + 1, 0);
  PetscCallMPI(MPI_Allgather(&nb, 1, MPI_INT, rc.data(), 1, MPI_INT, sim.comm));
  for (int r = 0; r < size; ++r) rd[r + 1] = rd[r] + rc[r];
  std::vector<GRec> all(rd[size] / sizeof(GRec));
  PetscCallMPI(MPI_Allgatherv(mine.data(), nb, MPI_BYTE, all.data(), rc.data(), rd.data(), MPI_BYTE, sim.comm));
  std::sort(all.begin(), all.end(), [](const GRec &a, const GRec &b) { return a.gid < b.gid; });
  *out = sim.scene;
  Particles &q = out->p;
  q.clear();
  q.resize((PetscInt)all.size());
  for (size_t k = 0; k < all.size(); ++k) {
    q.gid[k] = (PetscInt)all[k].gid;
    double *f[13] = {&q.x[k], &q.y[k], &q.theta[k], &q.vx[k], &q.vy[k], &q.w[k], &q.r[k], &q.m[k], &q.I[k], &q.inv_m[k], &q.inv_I[k], &q.fx[k], &q.fy[k]};
    for (int c = 0; c < 13; ++c) *f[c] = all[k].v[c];
  }
  q.n_native = q.size();
  PetscFunctionReturn(0);
}

struct StepCheck {
  bool ids_ok = true, count_ok = true, contacts_ok = true, ref_contacts_ok = true;
  double max_dx = 0;
  PetscInt migrated = 0, repartitions = 0, rebalances = 0;
  double p_max = 0, bytes = 0;
};

void Configure(Simulation &sim, double tol)
{
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = tol;
  sim.solver.max_sweeps = 20000;
}

// The scene after one one-rank step and its impulses: a warm start for the runs below
// (the first solve from scratch is the expensive one).
PetscErrorCode WarmScene(const SceneParams &sp, double tol, Scene *s, ImpulseMemory *mem)
{
  PetscFunctionBeginUser;
  Simulation sim;
  sim.comm = PETSC_COMM_SELF;
  PetscCall(SceneBuild(sp, &sim.scene));
  Configure(sim, tol);
  PetscCall(sim.setup());
  PetscCall(sim.step());
  *s = sim.scene;
  *mem = sim.memory;
  PetscFunctionReturn(0);
}

PetscErrorCode RunPacking(const DecomposeOptions &dopt, PetscInt steps, const Scene &base, const ImpulseMemory &mem, double tol, StepCheck *chk,
                          bool shares = false)
{
  PetscFunctionBeginUser;
  auto configure = [tol](Simulation &sim) { Configure(sim, tol); };
  Simulation sim, ref;
  sim.scene = base;
  ref.scene = base;
  if (shares) {
    // Each rank starts with an arbitrary share (every size-th particle), as after a restart.
    int rank, size;
    MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
    MPI_Comm_size(PETSC_COMM_WORLD, &size);
    Particles &p = sim.scene.p;
    PetscInt keep = 0;
    for (PetscInt k = 0; k < p.size(); ++k)
      if (k % size == rank) p.copy(keep++, p, k);
    p.resize(keep);
    p.n_native = keep;
  }
  sim.memory = mem;
  ref.memory = mem;
  sim.comm = PETSC_COMM_WORLD;
  ref.comm = PETSC_COMM_SELF;
  configure(sim);
  configure(ref);
  PetscCall(sim.setup());
  PetscCall(ref.setup());
  std::unique_ptr<Distributed> dist;
  PetscCall(DistributedSetup(sim, dopt, &dist));
  std::vector<PetscInt> want(base.p.gid.begin(), base.p.gid.begin() + base.p.n_native);
  std::sort(want.begin(), want.end());
  for (PetscInt k = 0; k < steps; ++k) {
    // The one-rank detection of the gathered configuration (same range as the step's).
    Scene g;
    PetscCall(GatherScene(sim, &g));
    std::vector<PetscInt> ids(g.p.gid);
    if (ids != want) chk->ids_ok = false;
    if (g.p.size() != base.n_global) chk->count_ok = false;
    const double range = 2 * max_speed(g) * g.dt + sim.detect_opts.margin;
    Contacts gc;
    PetscCall(detect_contacts(g, gc, sim.detect_opts, range, nullptr));
    PetscCall(sim.step());
    PetscCall(ref.step());
    const DecomposeStats &st = dist->stats();
    if (sim.last.contacts != gc.size() || st.owned != gc.size()) chk->contacts_ok = false;
    if (sim.last.contacts != ref.last.contacts) chk->ref_contacts_ok = false;
    chk->migrated += st.migrated;
    chk->p_max = std::max(chk->p_max, st.boundary_fraction);
    chk->bytes = std::max(chk->bytes, st.bytes_per_sweep);
    PetscInt nn = sim.scene.p.n_native, nsum = 0;
    PetscCallMPI(MPI_Allreduce(&nn, &nsum, 1, MPIU_INT, MPI_SUM, sim.comm));
    if (nsum != base.n_global) chk->count_ok = false;
    if (k == 0 || k == steps - 1 || getenv("NSCD_VERBOSE"))
      PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                            "  %-6s step %2d: contacts %d (1 rank %d), sweeps %d %s (1 rank %d), p %.3f, imbalance %.2f, ghosts %d, migrated %d, %.0f B/sweep\n",
                            dopt.type.c_str(), (int)sim.scene.step, (int)sim.last.contacts, (int)ref.last.contacts,
                            (int)sim.last.solve.sweeps, to_string(sim.last.solve.status), (int)ref.last.solve.sweeps, st.boundary_fraction, st.contact_imbalance,
                            (int)st.ghosts, (int)st.migrated, st.bytes_per_sweep));
  }
  chk->repartitions = dist->stats().n_repartition;
  chk->rebalances = dist->stats().n_rebalance;
  // Final positions against the one-rank run.
  Scene g;
  PetscCall(GatherScene(sim, &g));
  std::vector<PetscInt> order(ref.scene.p.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](PetscInt a, PetscInt b) { return ref.scene.p.gid[a] < ref.scene.p.gid[b]; });
  for (PetscInt k = 0; k < g.p.size() && k < (PetscInt)order.size(); ++k) {
    const PetscInt q = order[k];
    chk->max_dx = std::max({chk->max_dx, std::abs(g.box.dx(g.p.x[k], ref.scene.p.x[q])), std::abs(g.p.y[k] - ref.scene.p.y[q])});
  }
  PetscFunctionReturn(0);
}

} // namespace

TEST(Distributed, ShearMigrationConservesAndMatchesOneRank)
{
  SceneParams sp;
  sp.name = "shear";
  sp.n = 200;
  sp.dt = 0.02;
  sp.aspect = 2.0;  // wider than high: strips cut along x, across the periodic wrap
  sp.velocity = 2.0;  // walls fast enough that disks cross the cuts within the few steps
  Scene base;
  ImpulseMemory mem;
  ASSERT_EQ(WarmScene(sp, 1e-8, &base, &mem), 0);
  for (const char *type : {"orb", "strips", "metis"}) {
    DecomposeOptions o;
    o.type = type;
    o.lb_threshold = 0;          // orb: rebalance after every step on the measured times (moves the cuts)
    o.repartition_interval = 5;  // metis: repartition every 5 steps
    o.repartition_imbalance = 1.0;
    StepCheck chk;
    ASSERT_EQ(RunPacking(o, nscd_test::sized<PetscInt>(20, 12), base, mem, 1e-8, &chk), 0);
    PetscPrintf(PETSC_COMM_WORLD, "shear %-6s ranks %d: migrated %d, rebalances %d, repartitions %d, p max %.3f, max |x - x_1rank| %.2e\n",
                type, world_size(), (int)chk.migrated, (int)chk.rebalances, (int)chk.repartitions, chk.p_max, chk.max_dx);
    NSCD_EXPECT_ALL(chk.ids_ok);
    NSCD_EXPECT_ALL(chk.count_ok);
    NSCD_EXPECT_ALL(chk.contacts_ok);
    NSCD_EXPECT_ALL(chk.ref_contacts_ok);
    NSCD_EXPECT_ALL(chk.max_dx < 1e-5);
    if (world_size() > 1) NSCD_EXPECT_ALL(chk.migrated > 0);
  }
}

TEST(Distributed, PackingStepsKeepIdsAndContacts)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 200;
  sp.dt = 0.02;
  Scene base;
  ImpulseMemory mem;
  ASSERT_EQ(WarmScene(sp, 1e-4, &base, &mem), 0);
  for (const char *type : {"orb", "strips", "metis"}) {
    DecomposeOptions o;
    o.type = type;
    o.lb_by_contacts = PETSC_TRUE;  // orb: deterministic balancing of the contact counts
    o.lb_threshold = 0.02;
    StepCheck chk;
    ASSERT_EQ(RunPacking(o, nscd_test::sized<PetscInt>(20, 10), base, mem, 1e-4, &chk), 0);
    PetscPrintf(PETSC_COMM_WORLD, "packing %-6s ranks %d: migrated %d, rebalances %d, repartitions %d, p max %.3f, max |x - x_1rank| %.2e\n",
                type, world_size(), (int)chk.migrated, (int)chk.rebalances, (int)chk.repartitions, chk.p_max, chk.max_dx);
    NSCD_EXPECT_ALL(chk.ids_ok);
    NSCD_EXPECT_ALL(chk.count_ok);
    NSCD_EXPECT_ALL(chk.contacts_ok);
  }
}

namespace {

struct RowRec {
  std::uint64_t key;
  std::int32_t rank, index, wall;  // wall: 1 for a particle-wall row
  std::int32_t cross, pad;         // 1: a body of the row is owned by another rank
  double rn, rt;
};

// Block-Jacobi across ranks, Gauss-Seidel within (thesis 9.4.1), emulated on one rank:
// every sweep each rank's owned rows, in that rank's order, are solved on a private copy
// of the start-of-sweep velocities; then all impulse changes are summed.
PetscErrorCode EmulateSweeps(const Scene &g, double range, const std::vector<RowRec> &rows, int nranks, PetscInt K,
                             double omega_b, std::vector<double> *R)
{
  PetscFunctionBeginUser;
  Contacts gc;
  DetectOptions dop;
  PetscCall(detect_contacts(g, gc, dop, range, nullptr));
  NcpProblem E;
  PetscCall(E.assemble(g, gc, PETSC_COMM_SELF));
  // rows[q] -> serial row (pp index, or pw index + npp)
  const PetscInt npp = gc.pp.size();
  std::vector<std::pair<std::uint64_t, PetscInt>> pk, wk;
  for (PetscInt k = 0; k < npp; ++k) pk.push_back({gc.pp.key[k], k});
  for (PetscInt k = 0; k < gc.pw.size(); ++k) wk.push_back({gc.pw.key[k], k});
  std::sort(pk.begin(), pk.end());
  std::sort(wk.begin(), wk.end());
  std::vector<PetscInt> serial(rows.size(), -1);
  for (size_t q = 0; q < rows.size(); ++q) {
    const auto &v = rows[q].wall ? wk : pk;
    auto it = std::lower_bound(v.begin(), v.end(), std::make_pair(rows[q].key, (PetscInt)-1));
    PetscCheck(it != v.end() && it->first == rows[q].key, PETSC_COMM_SELF, PETSC_ERR_PLIB, "emulation: key not detected serially");
    serial[q] = it->second + (rows[q].wall ? npp : 0);
  }
  // Per rank: pp rows then pw rows, each in the rank's storage order.
  std::vector<size_t> ord(rows.size());
  std::iota(ord.begin(), ord.end(), 0);
  std::sort(ord.begin(), ord.end(), [&](size_t a, size_t b) {
    if (rows[a].rank != rows[b].rank) return rows[a].rank < rows[b].rank;
    if (rows[a].wall != rows[b].wall) return rows[a].wall < rows[b].wall;
    return rows[a].index < rows[b].index;
  });
  const double mu = g.mat.mu_p;
  for (PetscInt s = 0; s < K; ++s) {
    const HugeVector<BodyRow> b0 = E.body;
    const std::vector<WallRow> w0 = E.wall;
    std::vector<double> dR(2 * (npp + gc.pw.size()), 0.0);
    std::vector<double> dW(E.wall.size(), 0.0);
    size_t a = 0;
    for (int r = 0; r < nranks; ++r) {
      HugeVector<BodyRow> b = b0;
      std::vector<WallRow> w = w0;
      for (; a < ord.size() && rows[ord[a]].rank == r; ++a) {
        const PetscInt c = serial[ord[a]];
        if (c < npp) {
          const ContactRow &k = gc.pp.row[c];
          const double rn0 = k.rn + dR[2 * c], rt0 = k.rt + dR[2 * c + 1];
          ContactRow kk = k;
          kk.rn = rn0; kk.rt = rt0;
          double un, ut, rn = rn0, rt = rt0;
          pp_velocity(kk, b[k.i], b[k.j], un, ut);
          solve_local_2d_diag(k.iWnn, k.iWtt, un, ut, mu, rn, rt);
          pp_apply(kk, b[k.i], b[k.j], rn - rn0, rt - rt0);
          dR[2 * c] += rn - rn0; dR[2 * c + 1] += rt - rt0;
        } else {
          const PetscInt m = c - npp;
          const ContactRow &k = gc.pw.row[m];
          const double rn0 = k.rn + dR[2 * c], rt0 = k.rt + dR[2 * c + 1];
          ContactRow kk = k;
          double un, ut, rn = rn0, rt = rt0;
          pw_velocity(kk, b[k.i], w[k.j], un, ut);
          solve_local_2d_diag(k.iWnn, k.iWtt, un, ut, gc.pw.mu[m], rn, rt);
          const double dv = pw_apply(kk, b[k.i], w[k.j], rn - rn0, rt - rt0);
          w[k.j].vn += dv;
          dW[k.j] += dv;
          dR[2 * c] += rn - rn0; dR[2 * c + 1] += rt - rt0;
        }
      }
    }
    // Cross-rank rows are relaxed by their owners after the sweep.
    for (size_t q = 0; q < rows.size(); ++q)
      if (rows[q].cross) {
        dR[2 * serial[q]] *= omega_b;
        dR[2 * serial[q] + 1] *= omega_b;
      }
    // Apply the sum of all changes to the shared state.
    for (PetscInt c = 0; c < npp; ++c) {
      ContactRow &k = gc.pp.row[c];
      pp_apply(k, E.body[k.i], E.body[k.j], dR[2 * c], dR[2 * c + 1]);
      k.rn += dR[2 * c]; k.rt += dR[2 * c + 1];
    }
    for (PetscInt m = 0; m < gc.pw.size(); ++m) {
      ContactRow &k = gc.pw.row[m];
      const PetscInt c = npp + m;
      pw_apply(k, E.body[k.i], E.wall[k.j], dR[2 * c], dR[2 * c + 1]);
      k.rn += dR[2 * c]; k.rt += dR[2 * c + 1];
    }
    for (size_t j = 0; j < E.wall.size(); ++j) E.wall[j].vn += dW[j];
  }
  R->resize(2 * rows.size());
  for (size_t q = 0; q < rows.size(); ++q) {
    const PetscInt c = serial[q];
    const ContactRow &k = c < npp ? gc.pp.row[c] : gc.pw.row[c - npp];
    (*R)[2 * q] = k.rn;
    (*R)[2 * q + 1] = k.rt;
  }
  PetscFunctionReturn(0);
}

} // namespace

// The distributed sweeps are exactly the block-Jacobi / Gauss-Seidel hybrid: after K
// sweeps in fixed order every owned impulse equals the one-rank emulation.
TEST(Distributed, SweepsEqualBlockJacobiEmulation)
{
  SceneParams sp;
  sp.name = "shear";
  sp.n = 200;
  sp.dt = 0.02;
  sp.aspect = 2.0;
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  int rank;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  for (const char *type : {"orb", "strips", "metis"}) {
    for (PetscInt K : {1, 7})
    for (double omega_b : {1.0, 0.8}) {
      Simulation sim;
      sim.scene = base;
      sim.solver.order = SweepOrder::Fixed;
      sim.solver.convergence = Convergence::Natural;
      sim.solver.tol = 1e-300;
      sim.solver.max_sweeps = K;
      sim.solver.check_interval = 1000;
      ASSERT_EQ(sim.setup(), 0);
      std::unique_ptr<Distributed> dist;
      sim.solver.boundary_omega = omega_b;
      DecomposeOptions o;
      o.type = type;
      ASSERT_EQ(DistributedSetup(sim, o, &dist), 0);
      ASSERT_EQ(sim.solve_only(), 0);
      std::vector<RowRec> mine, all;
      const PetscInt nn = sim.scene.p.n_native;
      for (int w = 0; w < 2; ++w) {
        const ContactList &L = w ? sim.contacts.pw : sim.contacts.pp;
        for (PetscInt k = 0; k < L.n_owned; ++k) {
          const int cross = !w && (L.row[k].i >= nn || L.row[k].j >= nn);
          mine.push_back(RowRec{L.key[k], rank, (std::int32_t)k, w, cross, 0, L.row[k].rn, L.row[k].rt});
        }
      }
      {
        int size = world_size(), nb = (int)(mine.size() * sizeof(RowRec));
        std::vector<int> rc(size), rd(size + 1, 0);
        MPI_Allgather(&nb, 1, MPI_INT, rc.data(), 1, MPI_INT, PETSC_COMM_WORLD);
        for (int r = 0; r < size; ++r) rd[r + 1] = rd[r] + rc[r];
        all.resize(rd[size] / sizeof(RowRec));
        MPI_Allgatherv(mine.data(), nb, MPI_BYTE, all.data(), rc.data(), rd.data(), MPI_BYTE, PETSC_COMM_WORLD);
      }
      // The configuration the step detected on (solve_only does not move anything).
      Scene g;
      ASSERT_EQ(GatherScene(sim, &g), 0);
      std::vector<double> R;
      ASSERT_EQ(EmulateSweeps(g, dist->stats().range, all, world_size(), K, omega_b, &R), 0);
      double dev = 0, rmax = 0;
      for (size_t q = 0; q < all.size(); ++q) {
        dev = std::max({dev, std::abs(all[q].rn - R[2 * q]), std::abs(all[q].rt - R[2 * q + 1])});
        rmax = std::max(rmax, std::abs(R[2 * q]));
      }
      PetscPrintf(PETSC_COMM_WORLD, "emulation %-6s ranks %d, %d sweeps, boundary omega %.1f: %d rows, max |R - R_emulated| %.2e (max R %.2e)\n", type,
                  world_size(), (int)K, omega_b, (int)all.size(), dev, rmax);
      NSCD_EXPECT_ALL((PetscInt)all.size() == dist->stats().owned);
      NSCD_EXPECT_ALL(dev <= 1e-10 * rmax);
    }
  }
}

// Setup from per-rank shares (restart) and rolling friction (three doubles per foreign row).
TEST(Distributed, SharesAndRollingFrictionFollowOneRank)
{
  SceneParams sp;
  sp.name = "shear";
  sp.n = 200;
  sp.dt = 0.02;
  sp.aspect = 2.0;
  sp.mu_roll = 0.05;
  Scene base;
  ImpulseMemory mem;
  ASSERT_EQ(WarmScene(sp, 1e-8, &base, &mem), 0);
  ASSERT_TRUE(base.has_rolling());
  for (const char *type : {"orb", "metis"}) {
    DecomposeOptions o;
    o.type = type;
    StepCheck chk;
    ASSERT_EQ(RunPacking(o, nscd_test::sized<PetscInt>(10, 5), base, mem, 1e-8, &chk, true), 0);
    PetscPrintf(PETSC_COMM_WORLD, "shares+rolling %-6s ranks %d: migrated %d, p max %.3f, %.0f B/sweep, max |x - x_1rank| %.2e\n", type, world_size(),
                (int)chk.migrated, chk.p_max, chk.bytes, chk.max_dx);
    NSCD_EXPECT_ALL(chk.ids_ok);
    NSCD_EXPECT_ALL(chk.count_ok);
    NSCD_EXPECT_ALL(chk.contacts_ok);
    NSCD_EXPECT_ALL(chk.ref_contacts_ok);
    NSCD_EXPECT_ALL(chk.max_dx < 1e-5);
  }
}
