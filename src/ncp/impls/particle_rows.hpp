// The owned contact rows of the particle realisation as one sequence of unknowns (the
// types that work on the impulses as a vector: apgd, the anderson wrapper's sweep map).
#pragma once
#include "nscd/ncp/kernels.hpp"

#include <algorithm>
#include <vector>

#include "../solver_impl.hpp"

namespace nscd {

// Projection on K_mu. project_cone_2d (local2d.hpp) leaves (n < 0, t = 0) unprojected when
// mu = 0 (its "inside" test |t| <= mu n reads 0 <= 0); frictionless rows need n >= 0, t = 0.
inline void project_cone_particle(double mu, double &n, double &t)
{
  if (mu > 0) project_cone_2d(mu, n, t);
  else {
    n = std::max(n, 0.0);
    t = 0;
  }
}

// The owned rows of both lists as one sequence m = 0 .. npp + npw - 1 (layout order).
struct ParticleRows {
  NcpProblem &P;
  ContactList &pp, &pw;
  PetscInt npp, npw;
  explicit ParticleRows(NcpProblem &p) : P(p), pp(p.c->pp), pw(p.c->pw), npp(p.c->pp.n_owned), npw(p.c->pw.n_owned) {}
  PetscInt n() const { return npp + npw; }
  ContactRow &row(PetscInt m) { return m < npp ? pp.row[m] : pw.row[m - npp]; }
  const ContactRow &row(PetscInt m) const { return m < npp ? pp.row[m] : pw.row[m - npp]; }
  double mu(PetscInt m) const
  {
    if (!P.friction) return 0.0;
    return m < npp ? P.mu_p : pw.mu[m - npp];
  }
  // Contact velocity (u_n + g/dt, u_t) of row m from the bodies; u_t = 0 without friction.
  void velocity(PetscInt m, double &un, double &ut)
  {
    if (m < npp) {
      const ContactRow &k = pp.row[m];
      pp_velocity(k, P.body[k.i], P.body[k.j], un, ut);
    } else {
      const ContactRow &k = pw.row[m - npp];
      pw_velocity(k, P.body[k.i], P.wall[k.j], un, ut);
    }
    if (!P.friction) ut = 0;
  }
  // Sets row m to (rn, rt) and applies the change to the bodies (and the wall).
  void set(PetscInt m, double rn, double rt)
  {
    if (m < npp) {
      ContactRow &k = pp.row[m];
      const double dn = rn - k.rn, dt = rt - k.rt;
      if (dn != 0 || dt != 0) pp_apply(k, P.body[k.i], P.body[k.j], dn, dt);
      k.rn = rn; k.rt = rt;
    } else {
      ContactRow &k = pw.row[m - npp];
      const double dn = rn - k.rn, dt = rt - k.rt;
      if (dn != 0 || dt != 0) pw_apply_acc(P, k, P.body[k.i], dn, dt);
      k.rn = rn; k.rt = rt;
    }
  }
  // After the owned rows changed: walls summed over ranks, foreign rows and ghosts refreshed.
  // With dot (> 1 rank): the sum over ranks of *dot travels in the walls' reduction.
  PetscErrorCode update_ghosts(double *dot = nullptr)
  {
    PetscMPIInt size;
    PetscFunctionBeginUser;
    PetscCallMPI(MPI_Comm_size(P.comm, &size));
    if (size > 1) {
      if (dot) {
        const size_t nw = P.wall.size();
        std::vector<double> l(nw + 1), g(nw + 1);
        std::copy(P.wall_dv.begin(), P.wall_dv.end(), l.begin());
        l[nw] = *dot;
        PetscCallMPI(MPI_Allreduce(l.data(), g.data(), (int)(nw + 1), MPI_DOUBLE, MPI_SUM, P.comm));
        for (size_t k = 0; k < nw; ++k) P.wall[k].vn += g[k] - P.wall_dv[k];
        std::fill(P.wall_dv.begin(), P.wall_dv.end(), 0.0);
        *dot = g[nw];
      } else PetscCall(NcpSyncWalls(P));
      if (P.exchanger) PetscCall(P.exchanger->exchange(P));
    }
    PetscFunctionReturn(0);
  }
};

} // namespace nscd
