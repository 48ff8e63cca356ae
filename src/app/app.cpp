// App frame (app.hpp).
#include "nscd/app/app.hpp"
#include "nscd/io/io.hpp"
#include "nscd/base/options.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <new>
#include <string>
#include <thread>

namespace nscd {

namespace {

// Seconds a failed rank waits for the others to fail with it before it aborts the job
// (NSCD_ERROR_WAIT overrides; the ranks of a collective error arrive together).
double error_wait_seconds()
{
  const char *e = std::getenv("NSCD_ERROR_WAIT");
  const double w = e ? std::atof(e) : 0;
  return w > 0 ? w : 10.0;
}

} // namespace

int RunApp(int argc, char **argv, const char *help, const char *app, PetscErrorCode (*body)())
{
  PetscErrorCode ierr = PetscInitialize(&argc, &argv, nullptr, help);
  if (ierr) return (int)ierr;
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  // A failing HDF5 call would print its whole error stack (dozens of HDF5-DIAG lines);
  // the I/O code reports one line with the innermost HDF5 message instead.
  hdf5_errors_quiet();
  std::string what;  // the message of an exception
  // Fault injection for the tests (tests/cli/inputs.sh): NSCD_FAULT_RANK=r makes rank r fail
  // alone at the start, as a local check would, while the others go on into collectives.
  PetscMPIInt rank = 0, size = 1;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  MPI_Comm_size(PETSC_COMM_WORLD, &size);
  const char *fault = std::getenv("NSCD_FAULT_RANK");
  try {
    if (fault && std::atoi(fault) == (int)rank) {
      ierr = PETSC_ERR_LIB;
      what = "injected fault (NSCD_FAULT_RANK)";
    } else ierr = body();
    // Options read late (after the app's own report) are reported here.
    if (!ierr) ierr = OptionsReportUnused(PETSC_COMM_WORLD, app, nullptr);
  } catch (const std::bad_alloc &) {
    ierr = PETSC_ERR_MEM;
    what = "out of memory: an allocation failed (std::bad_alloc); the problem is too large for the memory this process may use";
  } catch (const std::exception &e) {
    ierr = PETSC_ERR_LIB;
    what = std::string("unexpected exception: ") + e.what();
  }
  std::string msg;
  if (ierr) {
    const char *text = nullptr;
    char *specific = nullptr;
    PetscErrorMessage(ierr, &text, &specific);
    if (!what.empty()) msg = what;
    else if (specific && specific[0]) msg = std::string(specific) + " (" + (text ? text : "") + ")";
    else msg = text ? text : "unknown error";
  }
  // Every rank learns whether any failed, and whether rank 0 did. A rank that failed alone
  // (a local check, an allocation) would otherwise leave the others waiting forever in
  // their next collective: when they do not arrive within error_wait_seconds() it aborts
  // the job instead.
  int mine[2] = {ierr ? 1 : 0, (rank == 0 && ierr) ? 1 : 0}, all[2] = {mine[0], mine[1]};
  if (size > 1) {
    MPI_Request req;
    MPI_Iallreduce(mine, all, 2, MPI_INT, MPI_MAX, PETSC_COMM_WORLD, &req);
    if (!ierr) MPI_Wait(&req, MPI_STATUS_IGNORE);
    else {
      const auto t0 = std::chrono::steady_clock::now();
      const double wait = error_wait_seconds();
      int done = 0;
      while (!done) {
        MPI_Test(&req, &done, MPI_STATUS_IGNORE);
        if (done) break;
        if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > wait) {
          std::fprintf(stderr, "%s: error on rank %d: %s\n%s: the other ranks did not stop with rank %d within %g s: aborting the job\n", app,
                       (int)rank, msg.c_str(), app, (int)rank, wait);
          std::fflush(stderr);
          MPI_Abort(MPI_COMM_WORLD, 1);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    }
  }
  // Rank 0 reports its error; when rank 0 did not fail, each failed rank reports its own.
  if (ierr && rank == 0) {
    std::printf("%s: error: %s\n", app, msg.c_str());
    std::fflush(stdout);
  } else if (ierr && !all[1]) {
    std::printf("%s: error on rank %d: %s\n", app, (int)rank, msg.c_str());
    std::fflush(stdout);
  }
  PetscPopErrorHandler();
  PetscFinalize();
  return all[0] ? 1 : 0;
}

} // namespace nscd
