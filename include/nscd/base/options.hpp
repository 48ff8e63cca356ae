// Part base: option readers that check what PETSc 3.18 leaves unchecked, and the report of
// unused options (PETSc's -options_left, for the -cd_ options only). Thesis: none (every
// parameter of the method is a -cd_ option read through these).
//
// PETSc 3.18 reads an integer option with strtol and casts the long to the 32-bit PetscInt,
// so -cd_n 4294967312 reads as 16; it reads "inf" and "nan" as reals. NscdOptionsInt and
// NscdOptionsReal are PetscOptionsInt and PetscOptionsReal (same arguments, inside a
// PetscOptionsBegin/End block) that reject integers outside PetscInt and reals that are
// not finite, with the option's name in the message.
#pragma once
#include <petscsys.h>

namespace nscd {

PetscErrorCode OptionsIntChecked(PetscOptionItems *items, const char opt[], const char text[], const char man[],
                                 PetscInt current, PetscInt *value, PetscBool *set);
PetscErrorCode OptionsRealChecked(PetscOptionItems *items, const char opt[], const char text[], const char man[],
                                  PetscReal current, PetscReal *value, PetscBool *set);
// The range check of OptionsIntChecked for an option read with PetscOptionsGetInt or
// PetscOptionsGetIntArray (every comma-separated entry is checked).
PetscErrorCode OptionsCheckIntText(MPI_Comm comm, const char opt[]);

// Lists the -cd_ options that were given but never read (a misspelling, or an option of
// another scene or solver type): a warning line each on rank 0 (each option once per
// process), or an error with -cd_options_strict. Nothing with -help. *n_unused (may be
// null) gets their number. The apps call it once their options are read, and RunApp
// again after the body for options read late.
PetscErrorCode OptionsReportUnused(MPI_Comm comm, const char app[], PetscInt *n_unused);

} // namespace nscd

#define NscdOptionsInt(opt, text, man, cur, val, set) nscd::OptionsIntChecked(PetscOptionsObject, opt, text, man, cur, val, set)
#define NscdOptionsReal(opt, text, man, cur, val, set) nscd::OptionsRealChecked(PetscOptionsObject, opt, text, man, cur, val, set)
