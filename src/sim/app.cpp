// App frame (app.hpp).
#include "nscd/app.hpp"

namespace nscd {

int RunApp(int argc, char **argv, const char *help, const char *app, PetscErrorCode (*body)())
{
  PetscErrorCode ierr = PetscInitialize(&argc, &argv, nullptr, help);
  if (ierr) return (int)ierr;
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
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
