// Private data of the nlgs family (nlgs, jacobi, mixed, colored), shared by its two
// realisations (particle.cpp, assembled.cpp in this folder).
#pragma once
#include "../../solver_impl.hpp"

#include <cstdint>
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

// The islands of the last solve and what they were built from (the rows' keys and body
// indices): a solve whose rows are the same on every rank (a reused candidate list)
// takes them again instead of a new union-find and its two gathers.
struct IslandCache {
  bool valid = false;
  PetscInt npp = 0, npp_all = 0, npw = 0, nb = 0, n_native = 0;
  double omega = 1;
  bool rolling = false;
  std::vector<double> wall_inv_m;
  std::vector<std::uint64_t> key;  // pp (all rows) then pw (owned)
  std::vector<std::int32_t> ij;    // i, j per pp row, i per pw row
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

// The islands of one solve (islands.cpp, -cd_islands): connected components of the
// bodies linked by the particle-particle rows (owned and foreign; walls and immobile
// bodies do not link), merged across ranks. An island's label is the smallest global id
// of its bodies, the same on any number of ranks. Islands are indexed on each rank in
// the order of their first owned row; rows are coded m < npp (pp row m) or npp + k (pw
// row k).
struct IslandSet {
  PetscInt npp = 0, npw = 0;
  PetscInt n_rows_glob = 0;          // owned rows, all ranks
  std::vector<PetscInt> start, rows; // CSR: the owned rows of island a: rows[start[a] .. start[a+1])
  std::vector<PetscInt> label;       // global label (min global body id; -1 - row for a row of no mobile body)
  std::vector<PetscInt> span;        // index in the spanning list, -1: only on this rank
  std::vector<double> n_glob;        // rows of the island over all ranks
  std::vector<char> exact1;          // one row, alone, exact in one update (omega 1, no rolling, no mobile wall)
  std::vector<char> pinned;          // touches a wall free along its axis (any rank): never skipped
  PetscInt nspan = 0;                // spanning islands (the same list on every rank)
  // Global statistics (SolveStats' islands fields).
  double count = 0, c1 = 0, c2_10 = 0, c11_100 = 0, cgt100 = 0, largest = 0, spanning = 0;
  PetscInt size() const { return (PetscInt)label.size(); }
};
// Collective: *reuse = the rows of P are those of the cache's solve on every rank (then
// the cached islands hold); otherwise the cache takes P's rows (for the next solve).
PetscErrorCode NcpIslandsCacheCheck(NcpProblem &P, double omega, IslandCache *c, bool *reuse);
// What NcpProblem::islands_state holds.
struct IslandsState {
  IslandSet set;
  IslandCache cache;
  PetscInt auto_skip = 0;  // -cd_islands auto: solves left that do not look for islands (after one big island)
};
// Collective: the islands of P's current rows (O(rows + bodies) and two gathers of the
// boundary bodies' labels). omega, rolling: whether one update solves a lone row exactly.
PetscErrorCode NcpIslandsBuild(NcpProblem &P, double omega, const IslandCache &cache, IslandSet *I);
// The natural-map residual of every island's owned rows at the current iterate: its sums
// (F2, R2, u2, S2 as NcpProblem::residual) per island in c4[4 a ..] (this rank's part),
// computed for the islands not fresh (an island is fresh while nothing changed since its
// sums were taken: skipped), which become fresh; then the global sums of all rows in g[4]
// and, for every island, the global F2[a], S2[a] (spanning islands summed over the ranks;
// one reduction).
PetscErrorCode NcpIslandsResidual(NcpProblem &P, const IslandSet &I, std::vector<double> &c4, std::vector<char> &fresh,
                                  std::vector<double> *F2, std::vector<double> *S2, double g[4]);
// The sums of island a's owned rows into l[4] (this rank only, no communication).
void NcpIslandResidualLocal(NcpProblem &P, const IslandSet &I, PetscInt a, double l[4]);

// Fills the assembled ops of nlgs (gauss_seidel) or jacobi.
PetscErrorCode NcpNlgsAssembledOps(NcpSolver S);

} // namespace nscd
