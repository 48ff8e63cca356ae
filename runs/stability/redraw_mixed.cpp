// Study harness (not part of the library): the mixed update of thesis 9.3.2 with the
// parallel set drawn anew every sweep, for comparison with the solver "mixed", which draws
// its parallel set once per solve. Built and run by runs/stability/run.py against a build
// directory's libnscd.a; only public API is used:
//
//   redraw_mixed -cd_scene packing -cd_n 500 -cd_prep_steps 1 -f base.h5
//                -cd_parallel_fraction p -cd_tol 1e-4 -cd_max_sweeps 20000
//
// It builds the scene as nscd-sim does (the options set the material), replaces it by the
// last snapshot of -f (positions, velocities, walls; impulses not loaded: forces from
// scratch), assembles once, then calls NcpSolve("mixed") for one sweep at a time with a
// new seed, hence a new random parallel set, each sweep. The natural-map error is checked
// after every sweep; the divergence test is the solver's (error above
// -cd_divergence_factor times its minimum, after 50 sweeps). Prints one JSON line.
#include "nscd/io.hpp"
#include "nscd/scenes.hpp"
#include "nscd/sim.hpp"

#include <petsctime.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

using namespace nscd;

int main(int argc, char **argv)
{
  PetscCall(PetscInitialize(&argc, &argv, nullptr, nullptr));
  SceneParams sp;
  PetscCall(SceneParamsFromCommandLine(&sp));
  Simulation sim;
  PetscCall(SceneBuild(sp, &sim.scene));
  char file[PETSC_MAX_PATH_LEN] = "";
  PetscBool set = PETSC_FALSE;
  PetscCall(PetscOptionsGetString(nullptr, nullptr, "-f", file, sizeof(file), &set));
  PetscCheck(set, PETSC_COMM_WORLD, PETSC_ERR_USER, "redraw_mixed: -f FILE.h5 is required");
  Scene loaded = sim.scene;
  PetscCall(read_snapshot(file, -1, loaded, PETSC_COMM_WORLD, nullptr));
  loaded.mat = sim.scene.mat;
  loaded.dt = sp.dt;
  sim.scene = loaded;
  sim.scene.p.n_native = sim.scene.p.size();
  PetscCall(SolverOptionsFromCommandLine(&sim.solver));
  const PetscInt max_sweeps = sim.solver.max_sweeps;
  SolverOptions o = sim.solver;
  o.type = "mixed";
  o.convergence = Convergence::Natural;
  o.max_sweeps = 1;
  o.check_interval = 1;
  sim.solver.max_sweeps = 0;  // detection and assembly only
  PetscCall(sim.setup());
  PetscCall(sim.solve_only());
  const double t0 = MPI_Wtime();
  SolveStats st;
  double err_min = PETSC_MAX_REAL;
  const char *status = "max_sweeps";
  PetscInt k;
  for (k = 1; k <= max_sweeps; ++k) {
    o.seed = sim.solver.seed + 1000 + (std::uint64_t)k;
    PetscCall(NcpSolve(sim.problem, o, &st));
    err_min = std::min(err_min, st.error);
    if (!std::isfinite(st.error) || (k > 50 && st.error > sim.solver.divergence_factor * err_min)) { status = "diverged"; break; }
    if (st.error <= sim.solver.tol) { status = "converged"; break; }
  }
  const double t = MPI_Wtime() - t0;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "{\"sweeps\": %d, \"status\": \"%s\", \"error\": %.6g, \"contacts\": %d, \"time_solve\": %.4f}\n",
                        (int)std::min(k, max_sweeps), status, st.error, (int)sim.contacts.n_owned(), t));
  PetscCall(PetscFinalize());
  return 0;
}
