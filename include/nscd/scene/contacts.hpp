// Part scene: the contact set of one time step, the rows of the distributed NCP (the
// contacts of thesis 4.2.2-4.2.4, owned and foreign as in 9.4.1).
//
// Two lists: particle-particle contacts and particle-wall contacts (a scene without walls
// has an empty wall list, so the sweep runs no wall code). In each list the rows
// [0, n_owned) are this rank's rows of the distributed PetscLayout (block size 2: Rn, Rt),
// the rest are foreign contacts owned by another rank whose values arrive by ghost
// update after every sweep (thesis 9.4.1).
//
// Hot data (ContactRow, 64 bytes, one cache line) is what a contact update reads and
// writes; cold data (keys, gaps) is used by detection, warm start and measurement.
#pragma once
#include "nscd/base/hugepage.hpp"

#include <petscsys.h>

#include <cstdint>
#include <vector>

namespace nscd {

// Persistent key of a contact: the global ids of its two bodies (a wall k is -(k+1)).
// The previous step's impulse of the same key warm-starts the next step.
inline std::uint64_t contact_key(PetscInt gid_i, PetscInt gid_j)
{
  const std::uint32_t a = (std::uint32_t)gid_i, b = (std::uint32_t)gid_j;
  return ((std::uint64_t)a << 32) | (std::uint64_t)b;
}
inline std::uint64_t wall_contact_key(PetscInt gid_i, int wall)
{
  return contact_key(gid_i, -(wall + 1));
}

// One contact update reads and writes exactly this (plus the two bodies).
// n points from body i to body j; R is the impulse on j (-R on i); t = (-ny, nx).
struct alignas(64) ContactRow {
  std::int32_t i, j;  // local body indices (j: wall index in the wall list)
  double nx, ny;
  double bias;        // gap / dt: the Signorini target is u_n + bias >= 0
  double iWnn, iWtt;  // inverse diagonal Delassus block
  double rn, rt;      // impulse (normal, tangential)
};
static_assert(sizeof(ContactRow) == 64, "ContactRow must fill one cache line");

struct ContactList {
  PetscInt n_owned = 0;
  HugeVector<ContactRow> row;  // huge pages: hugepage.hpp
  std::vector<std::uint64_t> key;
  std::vector<double> gap;
  std::vector<double> tr, iWrr;  // rolling torque impulse and its inverse W (rolling on)
  std::vector<double> mu;        // per-contact friction (wall list only; pp uses mu_p)

  PetscInt size() const { return (PetscInt)row.size(); }
  void clear()
  {
    n_owned = 0;
    row.clear(); key.clear(); gap.clear(); tr.clear(); iWrr.clear(); mu.clear();
  }
};

struct Contacts {
  ContactList pp;  // particle-particle
  ContactList pw;  // particle-wall
  PetscInt n_owned() const { return pp.n_owned + pw.n_owned; }
  PetscInt size() const { return pp.size() + pw.size(); }
  void clear() { pp.clear(); pw.clear(); }
};

} // namespace nscd
