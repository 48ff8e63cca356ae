// Private to the type newton (assembled.cpp, particle.cpp): its data and the figures of its
// last solve (the report).
#pragma once
#include "../../solver_impl.hpp"

namespace nscd {

struct NewtonStats {
  PetscInt iterations = 0;      // outer iterations (Newton steps and fallbacks; the "sweeps")
  PetscInt newton_its = 0;      // accepted Newton steps
  PetscInt ksp_its = 0;         // linear iterations, all steps
  PetscInt ls_backtracks = 0;   // step halvings of the line search
  PetscInt fallbacks = 0;       // line searches that failed: nlgs sweeps instead
  PetscInt fallback_sweeps = 0; // nlgs sweeps run by the fallbacks
  PetscInt ksp_failures = 0;    // KSP solves that did not converge
  PetscInt lu = 0;              // 1: the direct LU took over after a KSP failure
};

struct NewtonData {
  NewtonStats last;
  bool solved = false;
};

PetscErrorCode NcpNewtonSolveParticle(NcpSolver, NcpProblem &, SolveStats *);

} // namespace nscd
