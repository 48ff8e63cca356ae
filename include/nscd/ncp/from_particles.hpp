// The NCP of one time step of the particle path as an assembled problem (assembled.hpp),
// so that a step can be solved by the assembled solvers and exported (io/export.hpp).
//
// The problem is the one the particle path solves, written as u = W R + q:
//   W = H M^-1 H^T    (MATMPIAIJ, block size 2, components [N, T] per contact): contacts
//                      are coupled when they share a mobile body (or a free wall); built as
//                      H * (M^-1 H^T) with H's columns the body dofs (vx, vy, w of each
//                      particle by global id, the free axis of each wall), so the couplings
//                      through ghosts and contacts of other ranks come out of MatMatMult;
//   q = H v0 + g/dt e_N  the contact velocity at R = 0 with the gap term (v0 recomputed from
//                      the bodies by removing every row's impulse, ghost update included);
//   mu                 per contact (0 for a frictionless scene).
// Rows are the owned contacts in the order of NcpProblem::layout (particle-particle rows,
// then wall rows), so NcpProblem::impulses() is a Vec on W's row layout and
// u = W R + q reproduces the particle path's (u_n + g/dt, u_t) of every owned contact.
// For a frictionless scene the tangential rows are exported as they are (mu = 0 forces
// R_T = 0), so ||q|| includes q_T while NcpProblem::q_norm2 does not.
// Works on any number of ranks; on more than one the contact keys must carry the global
// particle ids (detection and the distributed driver keep them) and the problem must have
// its Exchanger.
#pragma once
#include "nscd/ncp/assembled.hpp"
#include "nscd/ncp/ncp.hpp"

#include <petscsys.h>

namespace nscd {

// Builds W, q, mu (collective on P.comm); A is overwritten (destroy it with
// AssembledDestroy). original = identity (the layout order).
PetscErrorCode NcpExportAssembled(const NcpProblem &P, AssembledProblem *A);

} // namespace nscd
