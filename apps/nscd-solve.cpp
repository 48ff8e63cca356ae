static const char help[] =
  "nscd-solve: solves one FCLIB local frictional-contact problem (HDF5) on any number of ranks\n"
  "and prints one JSON object (file, contacts, dim, solver, ranks, sweeps, status, error,\n"
  "error_siconos, time).\n"
  "\n"
  "  nscd-solve FILE.hdf5 [-cd_solver_type nlgs|jacobi|apgd|vi] [-cd_tol 1e-8]\n"
  "             [-cd_max_sweeps 10000] [-cd_omega W] [-cd_save OUT.hdf5] [-cd_json OUT.json]\n"
  "\n"
  "  error = ||F|| / ||q||, error_siconos = ||F|| / max(||q||, ||r||, ||u||), with the natural\n"
  "  map F = r - P_K(r - (u + mu ||u_T|| e_N)); vi solves the frictionless LCP only.\n"
  "\n"
  "Sample runs:\n"
  "  nscd-solve tests/data/fclib/fc2d-siconos-problem00071.hdf5 -cd_solver_type nlgs\n"
  "  mpiexec -n 3 nscd-solve tests/data/fclib/fc3d-lmgc90-periobox-60.hdf5 -cd_solver_type apgd \\\n"
  "      -cd_tol 1e-6 -cd_save out.hdf5 -cd_json out.json\n"
  "  nscd-solve tests/data/fclib/fc2d-siconos-problem00031.hdf5 -cd_solver_type vi -cd_vi_snes_monitor\n"
  "  nscd-solve -help\n\n";

#include <petscsys.h>

#include <cstdio>
#include <string>
#include <vector>

#include "nscd/assembled.hpp"
#include "nscd/fclib.hpp"

namespace {

std::string json_escape(const std::string &s)
{
  std::string o;
  for (char c : s) {
    if (c == '"' || c == '\\') { o += '\\'; o += c; }
    else if ((unsigned char)c < 0x20) { char b[8]; std::snprintf(b, sizeof b, "\\u%04x", c); o += b; }
    else o += c;
  }
  return o;
}

std::string num(double v)
{
  if (!std::isfinite(v)) return "null";
  char b[64];
  std::snprintf(b, sizeof b, "%.6e", v);
  return b;
}

// Broadcasts a string from rank 0.
PetscErrorCode bcast_string(MPI_Comm comm, std::string *s)
{
  PetscFunctionBeginUser;
  int n = (int)s->size();
  PetscCallMPI(MPI_Bcast(&n, 1, MPI_INT, 0, comm));
  s->resize(n);
  if (n > 0) PetscCallMPI(MPI_Bcast(&(*s)[0], n, MPI_CHAR, 0, comm));
  PetscFunctionReturn(0);
}

// Returns the process exit code in *code (0: solved; 1: bad input).
PetscErrorCode run(int argc, char **argv, int *code)
{
  MPI_Comm comm = PETSC_COMM_WORLD;
  PetscMPIInt rank, size;
  PetscFunctionBeginUser;
  *code = 0;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  char file[PETSC_MAX_PATH_LEN] = "", save[PETSC_MAX_PATH_LEN] = "", json[PETSC_MAX_PATH_LEN] = "";
  if (argc > 1 && argv[1][0] != '-') PetscCall(PetscStrncpy(file, argv[1], sizeof file));
  PetscBool metis = PETSC_TRUE, help_given = PETSC_FALSE;
  PetscCall(PetscOptionsHasHelp(nullptr, &help_given));
  PetscOptionsBegin(comm, "cd_", "nscd-solve: FCLIB problem solver", "nscd");
  PetscCall(PetscOptionsString("-file", "FCLIB HDF5 file (or the first argument)", "", file, file, sizeof file, nullptr));
  PetscCall(PetscOptionsString("-save", "Write the problem and /solution/{r,u} to this HDF5 file", "", save, save,
                               sizeof save, nullptr));
  PetscCall(PetscOptionsString("-json", "Also write the JSON summary to this file", "", json, json, sizeof json,
                               nullptr));
  PetscCall(PetscOptionsBool("-metis", "Partition the contacts with METIS (else contiguous blocks)", "", metis,
                             &metis, nullptr));
  PetscOptionsEnd();
  nscd::AssembledSolveSettings s;
  PetscCall(nscd::assembled_settings_from_options(comm, &s));
  if (!file[0]) {
    if (help_given) PetscFunctionReturn(0);
    PetscCall(PetscPrintf(comm, "nscd-solve: no input file (nscd-solve FILE.hdf5 [options], -help for the options)\n"));
    *code = 1;
    PetscFunctionReturn(0);
  }
  PetscBool known;
  PetscCall(nscd::assembled_solver_exists(s.type.c_str(), &known));
  if (!known) {
    PetscCall(PetscFPrintf(comm, PETSC_STDERR,
                           "nscd-solve: unknown solver '%s' (-cd_solver_type): use nlgs, jacobi, apgd or vi\n",
                           s.type.c_str()));
    *code = 1;
    PetscFunctionReturn(0);
  }
  // Read on rank 0.
  nscd::FclibLocal prob;
  std::string msg;
  if (rank == 0) msg = nscd::fclib_read_local(file, prob);
  PetscCall(bcast_string(comm, &msg));
  if (!msg.empty()) {
    PetscCall(PetscFPrintf(comm, PETSC_STDERR, "nscd-solve: %s\n", msg.c_str()));
    *code = 1;
    PetscFunctionReturn(0);
  }
  nscd::AssembledProblem P;
  PetscCall(nscd::assembled_from_fclib(comm, rank == 0 ? &prob : nullptr, metis, &P));
  Vec r, u;
  PetscCall(nscd::assembled_create_vecs(P, &r, &u));
  nscd::AssembledSolveResult res;
  PetscCall(nscd::assembled_solve(P, s, r, u, &res));

  std::string out = "{";
  out += "\"file\": \"" + json_escape(file) + "\"";
  out += ", \"contacts\": " + std::to_string(P.n_contacts);
  out += ", \"dim\": " + std::to_string(P.dim);
  out += ", \"solver\": \"" + json_escape(res.solver) + "\"";
  out += ", \"ranks\": " + std::to_string(size);
  out += ", \"sweeps\": " + std::to_string(res.sweeps);
  out += ", \"status\": \"" + res.status + "\"";
  out += ", \"error\": " + num(res.err.error);
  out += ", \"error_siconos\": " + num(res.err.error_siconos);
  out += ", \"time\": " + num(res.time);
  out += ", \"tol\": " + num(s.tol);
  out += ", \"edge_cut\": " + std::to_string(P.edge_cut);
  if (res.frictionless) {
    out += ", \"frictionless\": true, \"error_lcp\": " + num(res.error_lcp);
    out += ", \"note\": \"vi solves the frictionless LCP (r_T = 0); error is the frictional natural map\"";
  }
  out += "}";
  PetscCall(PetscPrintf(comm, "%s\n", out.c_str()));
  if (json[0] && rank == 0) {
    FILE *f = std::fopen(json, "w");
    if (f) {
      std::fprintf(f, "%s\n", out.c_str());
      std::fclose(f);
    } else {
      std::fprintf(stderr, "nscd-solve: cannot write %s\n", json);
      *code = 1;
    }
  }
  if (save[0]) {
    nscd::FclibSolution sol;
    PetscCall(nscd::assembled_gather_original(P, r, &sol.r));
    PetscCall(nscd::assembled_gather_original(P, u, &sol.u));
    std::string err;
    if (rank == 0) err = nscd::fclib_write_local(save, prob, &sol);
    PetscCall(bcast_string(comm, &err));
    if (!err.empty()) {
      PetscCall(PetscFPrintf(comm, PETSC_STDERR, "nscd-solve: %s\n", err.c_str()));
      *code = 1;
    }
  }
  PetscCall(VecDestroy(&r));
  PetscCall(VecDestroy(&u));
  PetscCall(nscd::assembled_destroy(&P));
  PetscFunctionReturn(0);
}

} // namespace

int main(int argc, char **argv)
{
  PetscCall(PetscInitialize(&argc, &argv, nullptr, help));
  int code = 0;
  PetscCall(run(argc, argv, &code));
  PetscCall(PetscFinalize());
  return code;
}
