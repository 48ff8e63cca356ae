// Private data of the nlgs family (nlgs, jacobi, mixed, colored), shared by its two
// realisations (particle.cpp, assembled.cpp in this folder).
#pragma once
#include "../../solver_impl.hpp"

namespace nscd {

enum class Variant { NLGS, Jacobi, Mixed, Colored };

struct NlgsData {
  Variant var = Variant::NLGS;
  // the last assembled solve (report)
  NcpFixedPointStats last;
  PetscInt boundary_contacts = 0;
  bool assembled_solved = false;
};

// Fills the assembled ops of nlgs (gauss_seidel) or jacobi.
PetscErrorCode NcpNlgsAssembledOps(NcpSolver S);

} // namespace nscd
