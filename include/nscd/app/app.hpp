// Part app: the common frame of the apps (apps/*.cpp): PETSc initialisation, and errors
// reported as one line "<app>: error: <message>" with a non-zero exit instead of a PETSc
// trace. Thesis: none (infrastructure around the method).
#pragma once
#include <petscsys.h>

namespace nscd {
int RunApp(int argc, char **argv, const char *help, const char *app, PetscErrorCode (*body)());
} // namespace nscd
