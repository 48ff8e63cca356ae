static const char help[] =
  "nscd-solve: solves one FCLIB local frictional-contact problem (HDF5) on any number of ranks\n"
  "and prints one JSON object (file, contacts, dim, solver, ranks, sweeps, status, error,\n"
  "error_siconos, time).\n"
  "\n"
  "  nscd-solve FILE.hdf5 [-cd_solver_type anderson|nlgs|jacobi|apgd|vi|newton] [-cd_tol 1e-8]\n"
  "             [-cd_max_sweeps 10000] [-cd_omega W] [-cd_save OUT.hdf5] [-cd_json OUT.json]\n"
  "             [-cd_guess] [-cd_metis 0] [-cd_monitor] [-cd_solver_view]\n"
  "\n"
  "  Defaults of this app: -cd_solver_type anderson -cd_npc_solver_type nlgs (Anderson\n"
  "  mixing over plain nlgs sweeps; -cd_solver_type nlgs: the plain sweeps), -cd_tol 1e-8,\n"
  "  -cd_max_sweeps 10000, -cd_omega 0 and -cd_boundary_omega 0 (automatic relaxation).\n"
  "\n"
  "  error = ||F|| / ||q||, error_siconos = ||F|| / max(||q||, ||r||, ||u||), with the natural\n"
  "  map F = r - P_K(r - (u + mu ||u_T|| e_N)); vi solves the frictionless LCP only; newton\n"
  "  is Newton's method on that map (linear solves: KSP options -cd_newton_ksp_type,\n"
  "  -cd_newton_pc_type, ...; see docs/build-and-run.md).\n"
  "\n"
  "Sample runs:\n"
  "  nscd-solve tests/data/fclib/fc2d-siconos-problem00071.hdf5 -cd_solver_type nlgs\n"
  "  mpiexec -n 3 nscd-solve tests/data/fclib/fc3d-lmgc90-periobox-60.hdf5 -cd_solver_type apgd \\\n"
  "      -cd_tol 1e-6 -cd_save out.hdf5 -cd_json out.json\n"
  "  nscd-solve tests/data/fclib/fc2d-siconos-problem00031.hdf5 -cd_solver_type vi -cd_vi_snes_monitor\n"
  "  nscd-solve tests/data/fclib/fc3d-fclib-boxes-stack-48.hdf5 -cd_solver_type newton -cd_tol 1e-10 -cd_monitor\n"
  "  nscd-solve out.hdf5 -cd_guess      # restart from a saved solution: converged at sweep 0\n"
  "  nscd-solve -help\n\n";

#include <petscsys.h>

#include <cstdio>
#include <string>
#include <vector>

#include "nscd/base/options.hpp"
#include "nscd/app/app.hpp"
#include "nscd/ncp/solver.hpp"
#include "nscd/io/fclib.hpp"
#include "nscd/io/io.hpp"

namespace {

int g_argc = 0;
char **g_argv = nullptr;

// The app body (run by nscd::RunApp: bad input is a PETSc error reported as one line
// "nscd-solve: error: ..." with exit code 1).
PetscErrorCode run()
{
  MPI_Comm comm = PETSC_COMM_WORLD;
  PetscMPIInt rank, size;
  const int argc = g_argc;
  char **argv = g_argv;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  char file[PETSC_MAX_PATH_LEN] = "", save[PETSC_MAX_PATH_LEN] = "", json[PETSC_MAX_PATH_LEN] = "";
  if (argc > 1 && argv[1][0] != '-') PetscCall(PetscStrncpy(file, argv[1], sizeof file));
  PetscBool metis = PETSC_TRUE, help_given = PETSC_FALSE, guess = PETSC_FALSE, view = PETSC_FALSE;
  PetscCall(PetscOptionsHasHelp(nullptr, &help_given));
  PetscOptionsBegin(comm, "cd_", "nscd-solve: FCLIB problem solver", "nscd");
  PetscCall(PetscOptionsString("-file", "FCLIB HDF5 file (or the first argument)", "", file, file, sizeof file, nullptr));
  PetscCall(PetscOptionsString("-save", "Write the problem and /solution/{r,u} to this HDF5 file", "", save, save,
                               sizeof save, nullptr));
  PetscCall(PetscOptionsString("-json", "Also write the JSON summary to this file", "", json, json, sizeof json,
                               nullptr));
  PetscCall(PetscOptionsBool("-metis", "Partition the contacts with METIS (else contiguous blocks)", "", metis,
                             &metis, nullptr));
  PetscCall(PetscOptionsBool("-guess", "Start from the file's /solution/r (else r = 0)", "", guess, &guess, nullptr));
  PetscBool strict = PETSC_FALSE;
  PetscCall(PetscOptionsBool("-options_strict", "Unused -cd_ options are an error (default: a warning each)", "", strict, &strict, nullptr));
  PetscCall(PetscOptionsBool("-solver_view", "Print the solver's settings before the solve", "NcpSolverView", view, &view, nullptr));
  PetscOptionsEnd();
  // This app's defaults, then the command line (-cd_solver_type, -cd_tol, ...).
  const nscd::SolverOptions defaults = nscd::SolverOptionsAssembledDefaults();
  nscd::NcpSolver solver;
  PetscCall(nscd::NcpSolverCreate(comm, &solver));
  PetscCall(nscd::NcpSolverSetOptions(solver, defaults));
  PetscCall(nscd::NcpSolverSetFromOptions(solver));
  const nscd::SolverOptions *so;
  PetscCall(nscd::NcpSolverGetOptions(solver, &so));
  PetscCall(nscd::OptionsReportUnused(comm, "nscd-solve", nullptr));
  // Output paths are checked before the problem is read and solved.
  PetscCall(nscd::CheckOutputPaths({{"-cd_json", json}, {"-cd_save", save}}, comm));
  if (view) PetscCall(nscd::NcpSolverView(solver, PETSC_VIEWER_STDOUT_(comm)));
  if (!file[0]) {
    PetscCall(nscd::NcpSolverDestroy(&solver));
    if (help_given) PetscFunctionReturn(0);
    SETERRQ(comm, PETSC_ERR_USER_INPUT, "no input file (nscd-solve FILE.hdf5 [options]; -help lists the options)");
  }
  // Read on rank 0.
  nscd::FclibLocal prob;
  nscd::FclibSolution given;
  std::string msg;
  if (rank == 0) {
    msg = nscd::fclib_read_local(file, prob, &given);
    if (msg.empty() && guess && given.r.size() != prob.q.size())
      msg = std::string(file) + ": -cd_guess given but the file has no /solution/r of the right size";
  }
  PetscCall(nscd::BcastString(comm, &msg));
  PetscCheck(msg.empty(), comm, PETSC_ERR_FILE_READ, "%s", msg.c_str());
  nscd::AssembledProblem P;
  PetscCall(nscd::AssembledFromFclib(comm, rank == 0 ? &prob : nullptr, metis, &P));
  Vec r, u;
  PetscCall(nscd::AssembledCreateVecs(P, &r, &u));
  if (guess) PetscCall(nscd::AssembledScatterOriginal(P, given.r, r));
  nscd::AssembledSolveResult res;
  PetscCall(nscd::NcpSolverSolveAssembled(solver, P, r, u, &res));
  std::vector<nscd::NcpReportField> fields;
  PetscCall(nscd::NcpSolverGetReport(solver, &fields));

  // The sweeps' cost per contact update (the slowest rank's sweep time over the updates of
  // all ranks, as nscd-sim's ns_per_contact_update); 0 for the types without sweeps.
  double tsw = res.time_sweeps;
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &tsw, 1, MPI_DOUBLE, MPI_MAX, comm));
  const double updates = (double)res.sweeps * (double)P.n_contacts;
  nscd::JsonWriter js;
  js.add("file", std::string(file)).add("contacts", (long long)P.n_contacts).add("dim", (long long)P.dim)
    .add("solver", res.solver).add("ranks", (long long)size).add("sweeps", (long long)res.sweeps).add("status", res.status)
    .add("reason", std::string(nscd::NcpReasonName(res.reason)))
    .add("error", res.err.error).add("error_siconos", res.err.error_siconos).add("error_signorini", res.err.signorini).add("time", res.time).add("tol", so->tol)
    .add("edge_cut", (long long)P.edge_cut).add("time_sweeps", tsw).add("ns_per_contact_update", updates > 0 && tsw > 0 ? 1e9 * tsw / updates : 0.0);
  if (res.solver == "anderson") js.add("npc_solver", so->npc_type);
  for (const auto &f : fields) {  // the type's own figures (NcpSolverGetReport)
    if (f.integer) js.add(f.name.c_str(), (long long)f.value);
    else js.add(f.name.c_str(), f.value);
  }
  if (res.frictionless)
    js.add("frictionless", true).add("error_lcp", res.error_lcp)
      .add("note", "vi solves the frictionless LCP (r_T = 0); error is the frictional natural map");
  PetscCall(PetscPrintf(comm, "%s\n", js.str(-1).c_str()));
  if (json[0]) PetscCall(js.write(json, comm, -1));
  if (save[0]) {
    nscd::FclibSolution sol;
    PetscCall(nscd::AssembledGatherOriginal(P, r, &sol.r));
    PetscCall(nscd::AssembledGatherOriginal(P, u, &sol.u));
    std::string err;
    if (rank == 0) err = nscd::fclib_write_local(save, prob, &sol);
    PetscCall(nscd::BcastString(comm, &err));
    PetscCheck(err.empty(), comm, PETSC_ERR_FILE_WRITE, "%s", err.c_str());
  }
  PetscCall(VecDestroy(&r));
  PetscCall(VecDestroy(&u));
  PetscCall(nscd::AssembledDestroy(&P));
  PetscCall(nscd::NcpSolverDestroy(&solver));
  PetscFunctionReturn(0);
}

} // namespace

int main(int argc, char **argv)
{
  g_argc = argc;
  g_argv = argv;
  return nscd::RunApp(argc, argv, help, "nscd-solve", run);
}
