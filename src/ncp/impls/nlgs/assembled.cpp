// The nlgs family on the assembled realisation: nlgs (Gauss-Seidel inside a rank in the
// fixed order of the owned contacts, newest local values, the previous sweep's ghost
// values: block-Jacobi across ranks, one ghost update of r per sweep) and jacobi (every
// contact from the previous sweep's values, r <- omega r_loc + (1 - omega) r). Each update
// is the exact single-contact solve (solve_local_2d / solve_local_3d).
//
// Relaxation: -cd_omega (0: nlgs 1, jacobi min(1, 1.5 / lambda_max(D^-1 W)) with D the
// block diagonal of W: linear block Jacobi needs omega < 2 / lambda_max, and a fixed 0.5
// diverges on the boxes stack, lambda_max = 5.2). nlgs's contacts coupled to another
// rank's are updated in parallel with them (thesis 9.4.1) and relaxed with
// -cd_boundary_omega (0: automatic). Automatic relaxation (jacobi's omega, nlgs's omega_b,
// when 0): whenever the error exceeds 100 times its minimum the iterate goes back to the
// best one and the relaxation is halved (at most 8 times); a dense packing split over
// several ranks has a large parallel fraction and is unstable at omega_b = 1 (thesis Fig.
// 9.2: p_c ~ 0.65). The loop is the package's fixed-point driver with no acceleration
// (NcpFixedPointSolve, m = 0); the sweep is the map AssembledMap, which the wrapping type
// anderson drives too.
#include <cmath>
#include <limits>

#include "../../assembled_op.hpp"
#include "nlgs.hpp"

namespace nscd {

namespace {

class AssembledMap : public NcpSweepMap {
public:
  LocalOp op;
  LocalOp::Buf x;
  std::vector<double> uu;
  std::vector<char> boundary;
  bool gauss_seidel = true, u_valid = false;
  PetscInt n_boundary = 0;  // all ranks

  PetscErrorCode setup(const AssembledProblem &P, const SolverOptions &s, bool gs, Vec r)
  {
    PetscFunctionBeginUser;
    gauss_seidel = gs;
    PetscCall(op.setup(P));
    comm = P.comm;
    n = op.nown;
    updates = (double)P.n_contacts;
    const PetscInt d = op.d, nb = op.nb;
    omega = s.omega > 0 ? s.omega : 1.0;
    if (!gs && s.omega <= 0) PetscCall(jacobi_default_omega(op, s.apgd_power_its, &omega));
    boundary.assign(nb, 0);
    omega_b = omega;
    adapt = -1;
    if (gs) {
      PetscInt nbnd = 0, gbnd = 0;
      for (PetscInt c = 0; c < nb; ++c)
        for (PetscInt lr = c * d; lr < (c + 1) * d; ++lr)
          for (PetscInt k = op.ptr[lr]; k < op.ptr[lr + 1]; ++k)
            if (op.idx[k] >= op.nown) boundary[c] = 1;
      for (PetscInt c = 0; c < nb; ++c) nbnd += boundary[c];
      PetscCallMPI(MPI_Allreduce(&nbnd, &gbnd, 1, MPIU_INT, MPI_SUM, P.comm));
      if (s.boundary_omega > 0) omega_b = s.boundary_omega;
      else if (gbnd > 0) adapt = 1;
      n_boundary = gbnd;
      boundary_rows = gbnd;
    } else if (s.omega <= 0) adapt = 0;
    PetscCall(op.make(x));
    uu.assign(n, 0.0);
    PetscCall(copy_in(r, x.a, n));
    for (PetscInt c = 0; c < nb; ++c) nscd::project(d, op.mu[c], &x.a[c * d]);  // admissible start
    PetscCall(op.exchange(x));
    PetscFunctionReturn(0);
  }
  ~AssembledMap() override
  {
    LocalOp::free(x);
    op.destroy();
  }
  void get(double *y) override { std::copy(x.a.begin(), x.a.begin() + n, y); }
  PetscErrorCode set(const double *y) override
  {
    PetscFunctionBeginUser;
    std::copy(y, y + n, x.a.begin());
    PetscCall(op.exchange(x));
    u_valid = false;
    PetscFunctionReturn(0);
  }
  PetscErrorCode error(NcpError *e) override
  {
    PetscFunctionBeginUser;
    op.apply(x.a.data(), uu.data());
    u_valid = true;
    PetscCall(op.error(x.a.data(), uu.data(), e));
    PetscFunctionReturn(0);
  }
  void project(double *y) const override
  {
    for (PetscInt c = 0; c < op.nb; ++c) nscd::project(op.d, op.mu[c], &y[c * op.d]);
  }
  // One Gauss-Seidel sweep over the block CSR, d fixed at compile time (the inner loops
  // unrolled, the local solve inlined): each contact's local free velocity from its
  // blocks, then the exact single-contact solve and the relaxation.
  template <int D>
  void sweep_blocked()
  {
    double *xa = x.a.data();
    const PetscInt *bptr = op.bptr.data(), *boff = op.boff.data();
    const double *bval = op.bval.data(), *q = op.q.data(), *mu = op.mu.data(), *diag = op.diag.data();
    const char *bnd = boundary.data();
    for (PetscInt c = 0; c < op.nb; ++c) {
      double s[D] = {};
      for (PetscInt k = bptr[c]; k < bptr[c + 1]; ++k) {
        const double *B = bval + k * D * D, *xj = xa + boff[k];
        for (int a = 0; a < D; ++a)
          for (int b = 0; b < D; ++b) s[a] += B[a * D + b] * xj[b];
      }
      double qc[D], rc[D];
      double *xc = xa + c * D;
      for (int a = 0; a < D; ++a) {
        qc[a] = q[c * D + a] + s[a];
        rc[a] = xc[a];
      }
      local_solve(D, diag + c * D * D, qc, mu[c], rc);
      const double w = bnd[c] ? omega_b : omega;
      if (w == 1.0)
        for (int a = 0; a < D; ++a) xc[a] = rc[a];
      else
        for (int a = 0; a < D; ++a) xc[a] = w * rc[a] + (1 - w) * xc[a];
    }
  }

  PetscErrorCode sweep(bool exchange) override
  {
    PetscFunctionBeginUser;
    PetscCall(PetscLogEventBegin(NCP_Sweep, 0, 0, 0, 0));
    if (gauss_seidel && op.blocked && (op.d == 2 || op.d == 3)) {
      if (op.d == 2) sweep_blocked<2>();
      else sweep_blocked<3>();
      u_valid = false;
      if (exchange) PetscCall(op.exchange(x));
      PetscCall(PetscLogEventEnd(NCP_Sweep, 0, 0, 0, 0));
      PetscFunctionReturn(0);
    }
    const PetscInt d = op.d, nb = op.nb;
    if (!gauss_seidel && !u_valid) op.apply(x.a.data(), uu.data());
    double qc[3], rc[3];
    double *xa = x.a.data();
    for (PetscInt c = 0; c < nb; ++c) {
      const double *Wc = &op.diag[c * d * d];
      double *xc = &xa[c * d];
      for (PetscInt a = 0; a < d; ++a) {
        if (gauss_seidel) {
          qc[a] = op.q[c * d + a] + op.offdiag(c * d + a, xa);
        } else {  // u from the previous sweep minus this contact's own part
          double own = 0;
          for (PetscInt b = 0; b < d; ++b) own += Wc[a * d + b] * xc[b];
          qc[a] = uu[c * d + a] - own;
        }
        rc[a] = xc[a];
      }
      local_solve(d, Wc, qc, op.mu[c], rc);
      const double w = boundary[c] ? omega_b : omega;
      for (PetscInt a = 0; a < d; ++a) xc[a] = w * rc[a] + (1 - w) * xc[a];
    }
    u_valid = false;
    if (exchange) PetscCall(op.exchange(x));
    PetscCall(PetscLogEventEnd(NCP_Sweep, 0, 0, 0, 0));
    PetscFunctionReturn(0);
  }
  PetscErrorCode get_u(double *u) override
  {
    PetscFunctionBeginUser;
    op.apply(x.a.data(), uu.data());
    u_valid = true;
    std::copy(uu.begin(), uu.end(), u);
    PetscFunctionReturn(0);
  }
  // r and u = W r + q of the current iterate.
  PetscErrorCode finish(Vec r, Vec u)
  {
    PetscFunctionBeginUser;
    op.apply(x.a.data(), uu.data());
    PetscCall(copy_out(x.a.data(), r, n));
    PetscCall(copy_out(uu.data(), u, n));
    PetscFunctionReturn(0);
  }
};

PetscErrorCode map_assembled(NcpSolver S, const AssembledProblem &P, Vec r, NcpSweepMap **map)
{
  PetscFunctionBeginUser;
  auto *m = new AssembledMap;
  const PetscErrorCode ierr = m->setup(P, S->opt, static_cast<NlgsData *>(S->data)->var == Variant::NLGS, r);
  if (ierr) delete m;
  PetscCall(ierr);
  *map = m;
  PetscFunctionReturn(0);
}

PetscErrorCode solve_assembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res)
{
  NcpSweepMap *m = nullptr;
  NlgsData *d = static_cast<NlgsData *>(S->data);
  PetscFunctionBeginUser;
  PetscCall(map_assembled(S, P, r, &m));
  auto *am = static_cast<AssembledMap *>(m);
  NcpFixedPointStats fp;
  const PetscErrorCode ierr = NcpFixedPointSolve(S, *m, 0, &fp);
  if (!ierr) PetscCall(am->finish(r, u));
  d->last = fp;
  d->boundary_contacts = am->n_boundary;
  d->assembled_solved = true;
  delete m;
  PetscCall(ierr);
  res->sweeps = fp.sweeps;
  res->time_sweeps = fp.time_sweeps;
  res->reason = fp.reason;
  PetscFunctionReturn(0);
}

PetscErrorCode report(NcpSolver S, std::vector<NcpReportField> *f)
{
  const NlgsData *d = static_cast<NlgsData *>(S->data);
  PetscMPIInt size;
  PetscFunctionBeginUser;
  if (!d->assembled_solved) PetscFunctionReturn(0);
  PetscCallMPI(MPI_Comm_size(S->comm, &size));
  f->push_back({"omega", d->last.omega, false});
  if (d->var == Variant::NLGS && size > 1) {
    f->push_back({"boundary_contacts", (double)d->boundary_contacts, true});
    f->push_back({"boundary_omega", d->last.omega_b, false});
  }
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode NcpNlgsAssembledOps(NcpSolver S)
{
  PetscFunctionBeginUser;
  S->ops.solve_assembled = solve_assembled;
  S->ops.map_assembled = map_assembled;
  S->ops.report = report;
  PetscFunctionReturn(0);
}

} // namespace nscd
