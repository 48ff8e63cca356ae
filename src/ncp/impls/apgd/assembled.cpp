// The type apgd on the assembled realisation: accelerated projected gradient (Mazhar,
// Tasora, Negrut 2015, APGD with adaptive restart) with the best iterate returned; step 1/L
// with L from -cd_apgd_power_its power iterations on W (times 1.05). The gradient is the
// de Saxce map W y + q + mu ||u_T(y)|| e_N, so fixed points are solutions of the Coulomb
// problem (not of its convex relaxation).
#include <cmath>
#include <limits>

#include "../../assembled_op.hpp"
#include "../../solver_impl.hpp"

namespace nscd {

// Accelerated projected gradient (Mazhar, Tasora, Negrut 2015, APGD with adaptive restart).
PetscErrorCode NcpApgdSolveAssembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res)
{
  const SolverOptions &s = S->opt;
  LocalOp op;
  LocalOp::Buf x, y, v;
  PetscFunctionBeginUser;
  PetscCall(op.setup(P));
  PetscCall(op.make(x));
  PetscCall(op.make(y));
  PetscCall(op.make(v));
  const PetscInt d = op.d, nb = op.nb, n = op.nown;
  // L ~ lambda_max(W) by power iteration from a deterministic start.
  double L = 0;
  PetscCall(power_lambda_max(op, v, s.apgd_power_its, nullptr, &L));
  PetscCheck(L > 0 && std::isfinite(L), P.comm, PETSC_ERR_NOT_CONVERGED, "apgd: power iteration gave L = %g", L);
  L *= 1.05;
  const double t = 1.0 / L;
  PetscCall(copy_in(r, x.a, n));
  for (PetscInt c = 0; c < nb; ++c) project(d, op.mu[c], &x.a[c * d]);
  std::copy(x.a.begin(), x.a.begin() + n, y.a.begin());
  PetscCall(op.exchange(x));
  PetscCall(op.exchange(y));
  std::vector<double> ux(n), g(n), xnew(n), best_r(n), best_u(n);
  // -cd_apgd_s_every K > 0: s = mu |u_t| frozen for K iterations (a convex cone QP between
  // refreshes), then recomputed at x and the momentum restarted: a fixed point on s.
  std::vector<double> sfrozen(s.apgd_s_every > 0 ? (size_t)nb : 0);
  double theta = 1, best_err = std::numeric_limits<double>::infinity();
  NcpConvergenceTest test(s, 0, 0);
  for (PetscInt k = 0;; ++k) {
    op.apply(x.a.data(), ux.data());
    NcpError e;
    PetscCall(op.error(x.a.data(), ux.data(), &e));
    if (e.stop_value() < best_err) {
      best_err = e.stop_value();
      std::copy(x.a.begin(), x.a.begin() + n, best_r.begin());
      std::copy(ux.begin(), ux.end(), best_u.begin());
    }
    NcpMonitorInfo info;
    info.sweep = k;
    info.error = e.stop_value();
    PetscCall(NcpSolverMonitor(S, info));
    res->reason = test.check(k, e.error, e.signorini);
    res->sweeps = k;
    if (res->reason != NcpReason::Iterating) break;
    PetscCall(PetscLogEventBegin(NCP_Sweep, 0, 0, 0, 0));
    if (!sfrozen.empty() && k % s.apgd_s_every == 0) {
      for (PetscInt c = 0; c < nb; ++c) {
        double nt = 0;
        for (PetscInt a = 1; a < d; ++a) nt += ux[c * d + a] * ux[c * d + a];
        sfrozen[c] = op.mu[c] * std::sqrt(nt);
      }
      std::copy(x.a.begin(), x.a.begin() + n, y.a.begin());  // restart: the map changed
      theta = 1;
      PetscCall(op.exchange(y));
    }
    // Gradient of the de Saxce map at y, projected step.
    op.apply(y.a.data(), g.data());
    for (PetscInt c = 0; c < nb; ++c) {
      double *gc = &g[c * d];
      double nt = 0;
      for (PetscInt a = 1; a < d; ++a) nt += gc[a] * gc[a];
      gc[0] += sfrozen.empty() ? op.mu[c] * std::sqrt(nt) : sfrozen[c];
      for (PetscInt a = 0; a < d; ++a) xnew[c * d + a] = y.a[c * d + a] - t * gc[a];
      project(d, op.mu[c], &xnew[c * d]);
    }
    const double theta_new = 0.5 * (-theta * theta + theta * std::sqrt(theta * theta + 4));
    const double beta = theta * (1 - theta) / (theta * theta + theta_new);
    double loc = 0, dot;
    for (PetscInt i = 0; i < n; ++i) loc += g[i] * (xnew[i] - x.a[i]);
    PetscCallMPI(MPI_Allreduce(&loc, &dot, 1, MPI_DOUBLE, MPI_SUM, P.comm));
    if (dot > 0) {  // adaptive restart
      std::copy(xnew.begin(), xnew.end(), y.a.begin());
      theta = 1;
    } else {
      for (PetscInt i = 0; i < n; ++i) y.a[i] = xnew[i] + beta * (xnew[i] - x.a[i]);
      theta = theta_new;
    }
    std::copy(xnew.begin(), xnew.end(), x.a.begin());
    PetscCall(op.exchange(x));
    PetscCall(op.exchange(y));
    PetscCall(PetscLogEventEnd(NCP_Sweep, 0, 0, 0, 0));
  }
  if ((int)res->reason <= 0) {
    // Return the best iterate (Mazhar et al.).
    PetscCall(copy_out(best_r.data(), r, n));
    PetscCall(copy_out(best_u.data(), u, n));
  } else {
    PetscCall(copy_out(x.a.data(), r, n));
    PetscCall(copy_out(ux.data(), u, n));
  }
  PetscCall(LocalOp::free(x));
  PetscCall(LocalOp::free(y));
  PetscCall(LocalOp::free(v));
  PetscCall(op.destroy());
  PetscFunctionReturn(0);
}

} // namespace nscd
