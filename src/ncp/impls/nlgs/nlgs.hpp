// Private data of the nlgs family (nlgs, jacobi, mixed, colored), shared by its two
// realisations (particle.cpp, assembled.cpp in this folder).
#pragma once
#include "../../solver_impl.hpp"

#include <vector>

namespace nscd {

enum class Variant { NLGS, Jacobi, Mixed, Colored };

struct NlgsData {
  Variant var = Variant::NLGS;
  // the last assembled solve (report)
  NcpFixedPointStats last;
  PetscInt boundary_contacts = 0;
  bool assembled_solved = false;
};

// The coarse slab correction (coarse.cpp, -cd_coarse_slab): slabs of height h from the
// lowest mobile centre y0, S of them; the horizontal walls below and above (-1: none).
struct CoarseSlabs {
  double h = 0, y0 = 0;
  PetscInt S = 0;
  std::vector<double> M, Q;  // per slab: mass, sum (l n_y^2)^2 of its closed contacts
  std::vector<double> V;     // per interface: the separation speed its overlaps ask for
  double overlap_share = 1;  // share of V the correction aims at
  int bottom = -1, top = -1; // the horizontal walls' indices (-1: none)
  double WB = 0, WT = 0;     // sum n_y^2 of their closed rows
  double rtol = 0;           // no more corrections once max |G| <= rtol of the wall impulse
  bool done = false;
};
// Collective: the slabs and the walls' sides from the bodies' heights and the wall rows.
PetscErrorCode NcpCoarseSlabSetup(NcpProblem &P, double h, double rtol, CoarseSlabs *cs);
// Collective: one correction of the owned rows, then the walls' sum and the ghost update.
PetscErrorCode NcpCoarseSlabCorrect(NcpProblem &P, double damping, CoarseSlabs &cs);

// Fills the assembled ops of nlgs (gauss_seidel) or jacobi.
PetscErrorCode NcpNlgsAssembledOps(NcpSolver S);

} // namespace nscd
