static const char help[] =
  "nscd-bench: ns per contact update of the NLGS sweep on dense packings, and the time of\n"
  "the force calculation and of whole steps on 1..Np ranks (speedup, efficiency).\n"
  "\n"
  "Sample runs:\n"
  "  nscd-bench                                   (10^3 ... 10^6 disks, all orders)\n"
  "  nscd-bench -cd_bench_sizes 1000,100000 -cd_bench_sweeps 50 -cd_bench_orders fixed\n"
  "  mpiexec -n 2 nscd-bench -cd_bench_sizes 10000,100000,1000000 -cd_bench_orders blocked -cd_bench_steps 3\n"
  "  nscd-bench -cd_bench_base /tmp/base2000     (reuse the compressed base packing: /tmp/base2000.h5)\n";

// Description: builds one dense polydisperse packing by compression (-cd_n disks, the
// packing scene; every rank builds the same one), tiles it periodically in x to each
// requested size, distributes it (on > 1 ranks: -cd_partition_type, default orb) and
// runs -cd_bench_steps time steps of exactly -cd_bench_sweeps sweeps each (no
// convergence checks inside the timed loop). Prints one CSV line per size and order:
//   disks, contacts, ranks, order, sweeps, seconds, ns_per_contact_update, error_after,
//   t_force, t_step, boundary_fraction, seconds_min
// seconds: sweep loop of a step (max over ranks); ns per update = that / (sweeps x
// contacts) x ranks is the per-core cost; t_force: the whole solve of a step (sweeps,
// ghost updates, reductions; max over ranks); t_step: the whole step, wall clock (detect,
// decompose, assemble, solve, integrate, warm-start store, load-balance test). Each is the
// mean over steps 2..n (step 1 starts cold) of the per-step maximum over ranks;
// seconds_min: the same mean of the per-step minimum of the sweep loop over ranks (the
// sweep imbalance between ranks is seconds / seconds_min). Speedup S = T_1 / T_Np and efficiency S / Np follow from
// two runs (runs/bench/efficiency.py).
#include "nscd/base/options.hpp"
#include "nscd/base/version.hpp"
#include "nscd/app/app.hpp"
#include "nscd/decompose/distribute.hpp"
#include "nscd/detect/detect.hpp"
#include "nscd/io/io.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"

#include <cmath>
#include <memory>
#include <string>
#include <vector>

using namespace nscd;

static PetscErrorCode Run()
{
  PetscFunctionBeginUser;
  SceneParams sp;
  sp.name = "packing";
  sp.n = 2000;
  sp.dt = 0.02;
  sp.packing_prep = "compress";  // the base packing of the published figures (auto would grow it from 1000 disks on)
  PetscCall(SceneParamsFromCommandLine(&sp));
  PetscInt sizes[16] = {1000, 10000, 100000, 1000000}, nsizes = 16, sweeps = 20, nsteps = 1;
  char orders_s[256] = "fixed,blocked,random", csv[PETSC_MAX_PATH_LEN] = "";
  PetscBool set;
  char base_path[PETSC_MAX_PATH_LEN] = "";
  PetscBool track = PETSC_FALSE;
  // The bench's own options, in a block so that -help lists them (docs/options.md).
  PetscCall(OptionsCheckIntText(PETSC_COMM_WORLD, "-cd_bench_sizes"));
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Benchmark options", "nscd-bench");
  PetscCall(PetscOptionsIntArray("-cd_bench_sizes", "Disk counts: the base packing is tiled in x to each", "", sizes, &nsizes, &set));
  if (!set) nsizes = 4;
  PetscCall(NscdOptionsInt("-cd_bench_sweeps", "Sweeps per step (exactly; no convergence checks)", "", sweeps, &sweeps, nullptr));
  PetscCall(PetscOptionsString("-cd_bench_orders", "Sweep orders to time (comma-separated: fixed, blocked, random)", "", orders_s, orders_s, sizeof(orders_s), nullptr));
  PetscCall(PetscOptionsString("-cd_bench_csv", "CSV file of the figures", "", csv, csv, sizeof(csv), nullptr));
  PetscCall(NscdOptionsInt("-cd_bench_steps", "Steps per size (figures: mean over steps 2..n of the per-step maximum over ranks)", "", nsteps, &nsteps, nullptr));
  PetscCall(PetscOptionsString("-cd_bench_base", "Read the base packing from PATH.h5 if it exists, else build it and write it there", "", base_path, base_path, sizeof(base_path), nullptr));
  PetscCall(PetscOptionsBool("-cd_bench_track", "The sweeps track the thesis's criterion I and reduce it every sweep, as a -cd_convergence local solve does (with alpha 0, so that it never stops them): the per-update cost of the Fig. 9.7 benchmark", "", track, &track, nullptr));
  PetscOptionsEnd();
  PetscCheck(nsteps >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_bench_steps must be >= 1");
  PetscCheck(sweeps >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_bench_sweeps must be >= 1");
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(PETSC_COMM_WORLD, &size));
  DecomposeOptions dopt;
  PetscCall(DecomposeOptionsFromCommandLine(&dopt));
  SolverOptions so;
  PetscCall(SolverOptionsFromCommandLine(&so));
  DetectOptions detect;  // -cd_detect_reuse (auto: bitwise the same contacts as a full search)
  PetscCall(DetectOptionsFromCommandLine(&detect));
  {
    PetscBool help = PETSC_FALSE;
    PetscCall(PetscOptionsHasHelp(nullptr, &help));
    if (help) PetscFunctionReturn(0);  // -help lists the options and runs nothing
  }

  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "# nscd-bench git %s: base packing of %" PetscInt_FMT " disks (mu %g), %" PetscInt_FMT " sweeps per size\n", git_revision(), sp.n, sp.mu, sweeps));
  double tb = MPI_Wtime();
  Scene base;
  // -cd_bench_base PATH: the compressed base packing is read from PATH.h5 when that file
  // exists, else built and written there (the compression is most of a short bench's time).
  PetscBool have_base = PETSC_FALSE;
  if (base_path[0]) PetscCall(PetscTestFile((std::string(base_path) + ".h5").c_str(), 'r', &have_base));
  if (have_base) {
    sp.prep_steps = 0;
    PetscCall(SceneBuild(sp, &base));
    Scene loaded = base;
    // Every rank reads the whole base (each tiles its own copy, as when it is built).
    PetscCall(read_snapshot(std::string(base_path) + ".h5", -1, loaded, PETSC_COMM_SELF));
    loaded.mat = base.mat;
    loaded.name = base.name;
    loaded.dt = sp.dt;
    base = loaded;
    base.p.n_native = base.p.size();
    PetscCall(SceneValidate(base));
    // The file is sorted by id; the built base is in cell order (its compression re-sorts).
    sort_particles_by_cell(base, 2 * base.p.max_radius());
  } else {
    PetscCall(SceneBuild(sp, &base));
    if (base_path[0]) {
      SnapshotWriter w;
      Contacts none;
      PetscMPIInt rank;
      PetscCallMPI(MPI_Comm_rank(PETSC_COMM_WORLD, &rank));
      // One writer: rank 0 alone (every rank holds the same base).
      if (rank == 0) {
        PetscCall(w.open(base_path, PETSC_COMM_SELF));
        PetscCall(w.write(base, none, PETSC_COMM_SELF));
        PetscCall(w.close());
      }
      PetscCallMPI(MPI_Barrier(PETSC_COMM_WORLD));
    }
  }
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "# base built in %.1f s\n", MPI_Wtime() - tb));
  std::vector<std::string> orders;
  {
    std::string s = orders_s, tok;
    size_t a = 0;
    while (a <= s.size()) {
      size_t b = s.find(',', a);
      if (b == std::string::npos) b = s.size();
      tok = s.substr(a, b - a);
      if (!tok.empty()) orders.push_back(tok);
      a = b + 1;
    }
  }
  // -log_view: steps 2..n of every size and order in a stage of their own (the figures'
  // steps; step 1 allocates and starts cold).
  PetscLogStage timed_stage;
  PetscCall(PetscLogStageRegister("Timed steps", &timed_stage));
  FILE *fp = nullptr;
  if (csv[0]) PetscCall(PetscFOpen(PETSC_COMM_WORLD, csv, "w", &fp));
  const char *head = "disks,contacts,ranks,order,sweeps,seconds,ns_per_contact_update,error_after,t_force,t_step,boundary_fraction,seconds_min\n";
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s", head));
  if (fp) PetscCall(PetscFPrintf(PETSC_COMM_WORLD, fp, "%s", head));
  for (PetscInt k = 0; k < nsizes; ++k) {
    const PetscInt copies = std::max<PetscInt>(1, (PetscInt)std::lround((double)sizes[k] / base.p.size()));
    for (const std::string &ord : orders) {
      Simulation sim;
      sim.detect_opts = detect;
      PetscCall(SceneTileX(base, copies, &sim.scene));
      sim.solver = so;
      sim.solver.type = so.type;
      if (ord == "fixed") sim.solver.order = SweepOrder::Fixed;
      else if (ord == "random") sim.solver.order = SweepOrder::Random;
      else if (ord == "blocked") sim.solver.order = SweepOrder::Blocked;
      else SETERRQ(PETSC_COMM_WORLD, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown order %s in -cd_bench_orders", ord.c_str());
      sim.solver.convergence = track ? Convergence::Local : Convergence::Natural;
      if (track) sim.solver.alpha = 0;  // every contact fails criterion I: no stop before `sweeps`
      sim.solver.tol = 1e-300;
      sim.solver.max_sweeps = sweeps;
      sim.solver.check_interval = sweeps + 1;  // no checks inside the timed loop
      PetscCall(sim.setup());
      std::unique_ptr<Distributed> dist;
      if (size > 1) PetscCall(DistributedSetup(sim, dopt, &dist));
      // Figures: the mean over steps 2..n (the first step allocates and starts cold).
      double acc[3] = {0, 0, 0}, acc_min = 0;
      PetscInt counted = 0;
      for (PetscInt st = 0; st < nsteps; ++st) {
        if (st == 1) PetscCall(PetscLogStagePush(timed_stage));
        PetscCallMPI(MPI_Barrier(PETSC_COMM_WORLD));
        const double t0 = MPI_Wtime();
        PetscCall(sim.step());
        const double loc[3] = {sim.last.solve.time_sweeps, sim.last.t_solve, MPI_Wtime() - t0};
        double mx[3], mn;
        PetscCallMPI(MPI_Allreduce(loc, mx, 3, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD));
        PetscCallMPI(MPI_Allreduce(loc, &mn, 1, MPI_DOUBLE, MPI_MIN, PETSC_COMM_WORLD));
        if (st == 0 && nsteps > 1) continue;
        for (int q = 0; q < 3; ++q) acc[q] += mx[q];
        acc_min += mn;
        ++counted;
      }
      if (nsteps > 1) PetscCall(PetscLogStagePop());
      const SolveStats &st = sim.last.solve;
      double mx[3];
      for (int q = 0; q < 3; ++q) mx[q] = acc[q] / counted;
      const double ns = 1e9 * mx[0] * size / st.contact_updates;
      const double p = dist ? dist->stats().boundary_fraction : 0.0;
      char line[320];
      PetscCall(PetscSNPrintf(line, sizeof(line), "%" PetscInt_FMT ",%" PetscInt_FMT ",%d,%s,%" PetscInt_FMT ",%.4f,%.2f,%.3e,%.4f,%.4f,%.4f,%.4f\n", sim.scene.n_global,
                              sim.last.contacts, size, ord.c_str(), st.sweeps, mx[0], ns, st.error, mx[1], mx[2], p, acc_min / counted));
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s", line));
      if (fp) PetscCall(PetscFPrintf(PETSC_COMM_WORLD, fp, "%s", line));
    }
  }
  if (fp) PetscCall(PetscFClose(PETSC_COMM_WORLD, fp));
  PetscFunctionReturn(0);
}

int main(int argc, char **argv) { return RunApp(argc, argv, help, "nscd-bench", Run); }
