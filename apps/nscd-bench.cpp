static const char help[] =
  "nscd-bench: ns per contact update of the NLGS sweep on dense packings (one rank).\n"
  "\n"
  "Sample runs:\n"
  "  nscd-bench                                   (10^3 ... 10^6 disks, all orders)\n"
  "  nscd-bench -cd_bench_sizes 1000,100000 -cd_bench_sweeps 50 -cd_bench_orders fixed\n";

// Description: builds one dense polydisperse packing by compression (-cd_n disks, the
// packing scene), tiles it periodically in x to each requested size, detects its
// contacts, and times -cd_bench_sweeps sweeps of the solver (no convergence checks
// inside the timed loop). Prints one CSV line per size and order:
//   disks, contacts, order, sweeps, seconds, ns_per_contact_update, error_after
// The timed region is exactly the sweep loop (SolveStats::time_sweeps).
#include "nscd/app.hpp"
#include "nscd/scenes.hpp"
#include "nscd/sim.hpp"

#include <cmath>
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
  PetscCall(SceneParamsFromCommandLine(&sp));
  PetscInt sizes[16] = {1000, 10000, 100000, 1000000}, nsizes = 16, sweeps = 20;
  char orders_s[256] = "fixed,blocked,random", csv[PETSC_MAX_PATH_LEN] = "";
  PetscBool set;
  PetscCall(PetscOptionsGetIntArray(nullptr, nullptr, "-cd_bench_sizes", sizes, &nsizes, &set));
  if (!set) nsizes = 4;
  PetscCall(PetscOptionsGetInt(nullptr, nullptr, "-cd_bench_sweeps", &sweeps, nullptr));
  PetscCall(PetscOptionsGetString(nullptr, nullptr, "-cd_bench_orders", orders_s, sizeof(orders_s), nullptr));
  PetscCall(PetscOptionsGetString(nullptr, nullptr, "-cd_bench_csv", csv, sizeof(csv), nullptr));
  PetscCheck(sweeps >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_bench_sweeps must be >= 1");
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(PETSC_COMM_WORLD, &size));
  PetscCheck(size == 1, PETSC_COMM_WORLD, PETSC_ERR_SUP, "nscd-bench measures one core: run it on one rank");
  SolverOptions so;
  PetscCall(SolverOptionsFromCommandLine(&so));

  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "# nscd-bench git %s: base packing of %" PetscInt_FMT " disks (mu %g), %" PetscInt_FMT " sweeps per size\n", NSCD_GIT_REV, sp.n, sp.mu, sweeps));
  double tb = MPI_Wtime();
  Scene base;
  PetscCall(SceneBuild(sp, &base));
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
  FILE *fp = nullptr;
  if (csv[0]) PetscCall(PetscFOpen(PETSC_COMM_WORLD, csv, "w", &fp));
  const char *head = "disks,contacts,order,sweeps,seconds,ns_per_contact_update,error_after\n";
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s", head));
  if (fp) PetscCall(PetscFPrintf(PETSC_COMM_WORLD, fp, "%s", head));
  for (PetscInt k = 0; k < nsizes; ++k) {
    const PetscInt copies = std::max<PetscInt>(1, (PetscInt)std::lround((double)sizes[k] / base.p.size()));
    for (const std::string &ord : orders) {
      Simulation sim;
      PetscCall(SceneTileX(base, copies, &sim.scene));
      sim.solver = so;
      sim.solver.type = so.type;
      if (ord == "fixed") sim.solver.order = SweepOrder::Fixed;
      else if (ord == "random") sim.solver.order = SweepOrder::Random;
      else if (ord == "blocked") sim.solver.order = SweepOrder::Blocked;
      else SETERRQ(PETSC_COMM_WORLD, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown order %s in -cd_bench_orders", ord.c_str());
      sim.solver.convergence = Convergence::Natural;
      sim.solver.tol = 1e-300;
      sim.solver.max_sweeps = sweeps;
      sim.solver.check_interval = sweeps + 1;  // no checks inside the timed loop
      PetscCall(sim.setup());
      PetscCall(sim.solve_only());
      const SolveStats &st = sim.last.solve;
      const double ns = 1e9 * st.time_sweeps / st.contact_updates;
      char line[256];
      PetscCall(PetscSNPrintf(line, sizeof(line), "%" PetscInt_FMT ",%" PetscInt_FMT ",%s,%" PetscInt_FMT ",%.4f,%.2f,%.3e\n", sim.scene.p.size(),
                              sim.contacts.size(), ord.c_str(), st.sweeps, st.time_sweeps, ns, st.error));
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s", line));
      if (fp) PetscCall(PetscFPrintf(PETSC_COMM_WORLD, fp, "%s", line));
    }
  }
  if (fp) PetscCall(PetscFClose(PETSC_COMM_WORLD, fp));
  PetscFunctionReturn(0);
}

int main(int argc, char **argv) { return RunApp(argc, argv, help, "nscd-bench", Run); }
