// App frame (app.hpp).
#include "nscd/app.hpp"
#include "nscd/io.hpp"

namespace nscd {

int RunApp(int argc, char **argv, const char *help, const char *app, PetscErrorCode (*body)())
{
  PetscErrorCode ierr = PetscInitialize(&argc, &argv, nullptr, help);
  if (ierr) return (int)ierr;
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  // A failing HDF5 call would print its whole error stack (dozens of HDF5-DIAG lines);
  // the I/O code reports one line with the innermost HDF5 message instead.
  hdf5_errors_quiet();
  ierr = body();
  if (ierr) {
    const char *text = nullptr;
    char *specific = nullptr;
    PetscErrorMessage(ierr, &text, &specific);
    if (specific && specific[0]) PetscPrintf(PETSC_COMM_WORLD, "%s: error: %s (%s)\n", app, specific, text ? text : "");
    else PetscPrintf(PETSC_COMM_WORLD, "%s: error: %s\n", app, text ? text : "unknown error");
  }
  PetscPopErrorHandler();
  PetscFinalize();
  return ierr ? 1 : 0;
}

} // namespace nscd
