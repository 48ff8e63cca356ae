// Part io: export of the NCP of one time step as an FCLIB local problem (fclib.hpp): the
// assembled form of from_particles.hpp written to HDF5, so that a scene's step can be
// solved and compared by nscd-solve and by other FCLIB codes. Thesis: the contact problem
// of one time step (4.2.3-4.2.4) written as u = W R + q.
#pragma once
#include "nscd/ncp/from_particles.hpp"

#include <petscsys.h>

namespace nscd {

// Writes the exported problem to path (FCLIB HDF5, W in CSR, written by rank 0 with
// fclib_write_local) with /solution/r = the current impulses and /solution/u = W r + q.
// title / description (optional) go to /fclib_local/info. Collective.
PetscErrorCode NcpExportFclib(const NcpProblem &P, const char *path, const char *title = nullptr,
                              const char *description = nullptr);

} // namespace nscd
