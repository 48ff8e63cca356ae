// "apgd" for the particle (matrix-free) NCP: accelerated projected gradient with adaptive
// restart (Mazhar, Heyn, Negrut, Tasora, ACM TOG 34(3) 2015, Alg. APGD): the particle
// realisation of the type apgd (its assembled one: assembled.cpp in this folder).
//
// The problem is the one the NLGS sweeps solve, u = W R + q with W = H M^-1 H^T and the
// gap term in q_n. The "gradient" at impulses y is the de Saxce map
//   g(y) = u(y) + mu |u_t(y)| e_n,
// as in the assembled apgd (src/ncp/assembled.cpp), so fixed points x = P_K(x - t g(x))
// are solutions of the Coulomb problem, not of its convex relaxation. Step t = 1/L with
// L = 1.05 lambda_max(W) from -cd_apgd_power_its (default 20) power iterations, W applied
// matrix-free through the body rows (pp_apply / pw_apply on a zero-velocity copy of the
// bodies, same ghost update as the sweeps).
//
// Invariant: the rows hold the iterate x_k and the bodies hold v0 + M^-1 H^T x_k (changes
// applied incrementally; on > 1 rank per iteration one Exchanger ghost update and one
// reduction carrying the walls' velocity changes and the restart test's dot product, plus
// the error's reduction every check). u is affine in R, so the contact velocity at the
// extrapolated point y_k = x_k + beta_k (x_k - x_{k-1}) is u(x_k) + beta_k (u(x_k) -
// u(x_{k-1})): one pass over the bodies per iteration, no second velocity state. The power
// iteration's start vector comes from the contact keys, so L and the iterates do not depend
// on the decomposition (same iteration count on any number of ranks, up to rounding).
// SolveStats: sweeps = iterations, time_sweeps = the local work of the iterations,
// time_exchange = ghost updates, reductions and the power iteration.
//
// Stopping: the natural-map error ||F|| / ||q|| (the measure of NcpProblem::residual) every
// -cd_check_interval iterations, whatever -cd_convergence says (criteria I/II measure the
// change between GS sweeps, meaningless under momentum), by the package's convergence test
// (growth counts after 10 checks, as for the sweeps). Unless converged, the best checked iterate is returned. Rolling friction is not
// supported (error).
#include "nscd/base/options.hpp"
#include "nscd/ncp/kernels.hpp"
#include "../particle_rows.hpp"

#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace nscd {

namespace {

// lambda_max(W) by power iteration, W z = H M^-1 H^T z computed on a copy of the problem
// whose bodies and walls are at rest and whose gap terms are zero.
PetscErrorCode estimate_lambda_max(NcpProblem &P, PetscInt its, PetscMPIInt size, double *lambda)
{
  PetscFunctionBeginUser;
  Contacts C = *P.c;
  for (ContactList *L : {&C.pp, &C.pw})
    for (ContactRow &k : L->row) k.bias = 0;
  NcpProblem Z;
  P.work_copy(&Z, &C);
  ParticleRows R(Z);
  const PetscInt n = R.n();
  // Start vector from the contact keys (when present), so that L, and with it every
  // iterate, does not depend on the decomposition.
  const bool keys = (PetscInt)R.pp.key.size() >= R.npp && (PetscInt)R.pw.key.size() >= R.npw;
  std::vector<double> z(2 * (size_t)n);
  for (PetscInt m = 0; m < n; ++m) {
    std::uint64_t h = keys ? (m < R.npp ? R.pp.key[m] : ~R.pw.key[m - R.npp]) : (std::uint64_t)m;
    h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ull;
    h = (h ^ (h >> 27)) * 0x94D049BB133111EBull;
    h ^= h >> 31;
    z[2 * m] = 0.7 + 0.6 * (double)(h >> 11) * 0x1.0p-53;
    z[2 * m + 1] = P.friction ? 0.7 + 0.6 * (double)(h & 0xfffff) / (double)0xfffff : 0.0;
  }
  double L = 0;
  for (PetscInt it = 0; it < std::max<PetscInt>(1, its); ++it) {
    double loc = 0, nrm = 0;
    for (double v : z) loc += v * v;
    PetscCallMPI(MPI_Allreduce(&loc, &nrm, 1, MPI_DOUBLE, MPI_SUM, P.comm));
    nrm = std::sqrt(nrm);
    if (!(nrm > 0) || !std::isfinite(nrm)) break;
    for (BodyRow &b : Z.body) b.vx = b.vy = b.w = 0;
    for (WallRow &w : Z.wall) w.vn = w.vt = 0;
    std::fill(Z.wall_dv.begin(), Z.wall_dv.end(), 0.0);
    for (ContactList *Lc : {&C.pp, &C.pw})
      for (ContactRow &k : Lc->row) k.rn = k.rt = 0;
    for (PetscInt m = 0; m < n; ++m) R.set(m, z[2 * m] / nrm, z[2 * m + 1] / nrm);
    PetscCall(R.update_ghosts());
    loc = 0;
    for (PetscInt m = 0; m < n; ++m) {
      R.velocity(m, z[2 * m], z[2 * m + 1]);
      loc += z[2 * m] * z[2 * m] + z[2 * m + 1] * z[2 * m + 1];
    }
    PetscCallMPI(MPI_Allreduce(&loc, &nrm, 1, MPI_DOUBLE, MPI_SUM, P.comm));
    L = std::sqrt(nrm);
  }
  *lambda = L;
  PetscFunctionReturn(0);
}

PetscErrorCode solve_particle(NcpSolver S, NcpProblem &P, SolveStats *st)
{
  const SolverOptions &o = S->opt;
  PetscFunctionBeginUser;
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  *st = SolveStats();
  PetscCheck(!P.rolling, P.comm, PETSC_ERR_SUP,
             "-cd_solver_type apgd does not support rolling friction (mu_r = %g > 0); use nlgs, jacobi or mixed", P.mu_r);
  ParticleRows R(P);
  const PetscInt n = R.n();
  double n_glob = 0;
  PetscCall(NcpCountRows(P, st, &n_glob));
  if (n_glob == 0) PetscFunctionReturn(0);
  const PetscInt power_its = o.apgd_power_its;
  // -cd_apgd_s_every K > 0: the de Saxce term s = mu |u_t| is frozen for K iterations at a
  // time (then recomputed from the iterate, and the momentum restarted). With s fixed the
  // problem is a convex cone QP, on which APGD converges; the outer loop is a fixed point
  // on s. 0 (default): s from the current velocities in every iteration.
  const PetscInt s_every = o.apgd_s_every;

  double t_start = MPI_Wtime();
  double lambda = 0;
  PetscCall(estimate_lambda_max(P, power_its, size, &lambda));
  PetscCheck(lambda > 0 && std::isfinite(lambda), P.comm, PETSC_ERR_NOT_CONVERGED,
             "apgd: power iteration gave lambda_max(W) = %g", lambda);
  const double t = 1.0 / (1.05 * lambda);
  st->time_exchange += MPI_Wtime() - t_start;

  // The state to restore the best iterate from (bodies may hold NaN after a divergence).
  const HugeVector<BodyRow> body0 = P.body;
  const std::vector<WallRow> wall0 = P.wall;
  std::vector<double> rows0[2];
  for (int l = 0; l < 2; ++l) {
    const ContactList &L = l == 0 ? P.c->pp : P.c->pw;
    rows0[l].resize(2 * (size_t)L.size());
    for (PetscInt k = 0; k < L.size(); ++k) {
      rows0[l][2 * k] = L.row[k].rn;
      rows0[l][2 * k + 1] = L.row[k].rt;
    }
  }

  // Admissible start: the warm start projected on the cones.
  std::vector<double> x0(2 * (size_t)n), ux(2 * (size_t)n), ux0(2 * (size_t)n), best(2 * (size_t)n);
  std::vector<double> s_frozen(s_every > 0 && P.friction ? (size_t)n : 0);
  for (PetscInt m = 0; m < n; ++m) {
    const ContactRow &k = R.row(m);
    double rn = k.rn, rt = P.friction ? k.rt : 0.0;
    project_cone_particle(R.mu(m), rn, rt);
    if (rn != k.rn || rt != k.rt) R.set(m, rn, rt);
    best[2 * m] = rn;
    best[2 * m + 1] = rt;
  }
  PetscCall(R.update_ghosts());

  double best_err = std::numeric_limits<double>::infinity(), err = best_err;
  NcpConvergenceTest test(o, 10 * o.check_interval, o.min_sweeps);
  double theta = 1, beta = 0, dot = 0;
  const double qn = std::sqrt(P.q_norm2);
  PetscInt k = 0;
  for (k = 0;; ++k) {
    // Rows hold x_k, bodies v(x_k).
    const double t0 = MPI_Wtime();
    const bool check = k > 0 && (k % o.check_interval == 0 || k >= o.max_sweeps);
    double l[4] = {0, 0, 0, 0}, g[4] = {0, 0, 0, 0};
    for (PetscInt m = 0; m < n; ++m) {
      double un, ut;
      R.velocity(m, un, ut);
      ux[2 * m] = un;
      ux[2 * m + 1] = ut;
      if (check) {
        const ContactRow &c = R.row(m);
        l[0] += natural_residual2_2d(R.mu(m), c.rn, c.rt, un, ut);
        l[1] += c.rn * c.rn + c.rt * c.rt;
        l[2] += un * un + ut * ut;
        l[3] += std::min(c.rn, un) * std::min(c.rn, un);
      }
    }
    const double t1 = MPI_Wtime();
    st->time_sweeps += t1 - t0;
    if (check) PetscCallMPI(MPI_Allreduce(l, g, 4, MPI_DOUBLE, MPI_SUM, P.comm));
    const bool refresh_s = !s_frozen.empty() && k % s_every == 0;
    if (refresh_s)
      for (PetscInt m = 0; m < n; ++m) s_frozen[m] = R.mu(m) * std::abs(ux[2 * m + 1]);
    if (k > 0) {
      // Nesterov's coefficients; adaptive (gradient) restart when g_{k-1}.(x_k - x_{k-1}) > 0,
      // and a restart whenever s was refreshed (the map changed).
      const double theta_new = 0.5 * (-theta * theta + theta * std::sqrt(theta * theta + 4));
      if (dot > 0 || refresh_s) {
        beta = 0;
        theta = 1;
      } else {
        beta = theta * (1 - theta) / (theta * theta + theta_new);
        theta = theta_new;
      }
    }
    NcpReason reason = NcpReason::Iterating;
    if (check) {
      // The stopping value covers Signorini too (SolveStats::error_signorini).
      const double eF = qn > 0 ? std::sqrt(g[0]) / qn : std::sqrt(g[0]);
      const double eS = qn > 0 ? std::sqrt(g[3]) / qn : std::sqrt(g[3]);
      err = NcpConvergenceTest::value(eF, eS);
      if (std::isfinite(err) && err < best_err) {
        best_err = err;
        for (PetscInt m = 0; m < n; ++m) {
          best[2 * m] = R.row(m).rn;
          best[2 * m + 1] = R.row(m).rt;
        }
      }
      reason = test.check(k, eF, eS);
      NcpMonitorInfo info;
      info.sweep = k;
      info.error = err;
      PetscCall(NcpSolverMonitor(S, info));
    } else if (k >= o.max_sweeps) reason = NcpReason::DivergedMaxSweeps;
    st->time_exchange += MPI_Wtime() - t1;
    if (reason != NcpReason::Iterating) {
      NcpSetReason(st, reason);
      break;
    }
    // Projected step from y_k = x_k + beta (x_k - x_{k-1}) with the de Saxce gradient.
    const double t2 = MPI_Wtime();
    dot = 0;
    for (PetscInt m = 0; m < n; ++m) {
      const ContactRow &c = R.row(m);
      const double xn = c.rn, xt = c.rt;
      double yn = xn, yt = xt, un = ux[2 * m], ut = ux[2 * m + 1];
      if (beta != 0) {
        yn += beta * (xn - x0[2 * m]);
        yt += beta * (xt - x0[2 * m + 1]);
        un += beta * (un - ux0[2 * m]);
        ut += beta * (ut - ux0[2 * m + 1]);
      }
      const double mu = R.mu(m);
      const double gn = un + (s_frozen.empty() ? mu * std::abs(ut) : s_frozen[m]), gt = P.friction ? ut : 0.0;
      double rn = yn - t * gn, rt = yt - t * gt;
      project_cone_particle(mu, rn, rt);
      dot += gn * (rn - xn) + gt * (rt - xt);
      x0[2 * m] = xn;
      x0[2 * m + 1] = xt;
      ux0[2 * m] = ux[2 * m];
      ux0[2 * m + 1] = ux[2 * m + 1];
      R.set(m, rn, rt);
    }
    const double t3 = MPI_Wtime();
    st->time_sweeps += t3 - t2;
    st->contact_updates += n_glob;
    PetscCall(R.update_ghosts(&dot));
    st->time_exchange += MPI_Wtime() - t3;
  }
  st->sweeps = std::min(k, o.max_sweeps);

  // Unless converged: back to the best checked iterate (or the projected warm start),
  // rebuilt from the saved state so that a NaN iterate leaves nothing behind.
  if (st->status != SolveStatus::Converged && (best_err < err || !std::isfinite(err))) {
    P.body = body0;
    P.wall = wall0;
    std::fill(P.wall_dv.begin(), P.wall_dv.end(), 0.0);
    for (int li = 0; li < 2; ++li) {
      ContactList &L = li == 0 ? P.c->pp : P.c->pw;
      for (PetscInt q = 0; q < L.size(); ++q) {
        L.row[q].rn = rows0[li][2 * q];
        L.row[q].rt = rows0[li][2 * q + 1];
      }
    }
    for (PetscInt m = 0; m < n; ++m) R.set(m, best[2 * m], best[2 * m + 1]);
    PetscCall(R.update_ghosts());
  }
  PetscCall(NcpFinalError(P, st));
  if (!std::isfinite(st->error)) NcpSetReason(st, NcpReason::DivergedNanOrInf);
  PetscFunctionReturn(0);
}

PetscErrorCode setfromoptions(NcpSolver S, PetscOptionItems *PetscOptionsObject)
{
  SolverOptions &o = S->opt;
  PetscBool set;
  PetscFunctionBeginUser;
  PetscOptionsHeadBegin(PetscOptionsObject, "apgd options");
  PetscCall(NscdOptionsInt("-apgd_power_its", "apgd: power iterations for lambda_max(W)", "NcpSolverSetFromOptions", o.apgd_power_its, &o.apgd_power_its, &set));
  PetscCall(NscdOptionsInt("-apgd_s_every", "apgd: freeze the de Saxce term mu|u_t| for this many iterations, then refresh it and restart (0: refresh every iteration)", "NcpSolverSetFromOptions", o.apgd_s_every, &o.apgd_s_every, &set));
  PetscOptionsHeadEnd();
  PetscCheck(o.apgd_power_its >= 1, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sapgd_power_its must be >= 1", S->prefix.c_str());
  PetscCheck(o.apgd_s_every >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%sapgd_s_every must be >= 0", S->prefix.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode view(NcpSolver S, PetscViewer v)
{
  PetscFunctionBeginUser;
  PetscCall(PetscViewerASCIIPrintf(v, "  apgd: power_its %" PetscInt_FMT " s_every %" PetscInt_FMT "\n", S->opt.apgd_power_its, S->opt.apgd_s_every));
  PetscFunctionReturn(0);
}

PetscErrorCode report(NcpSolver S, std::vector<NcpReportField> *f)
{
  PetscFunctionBeginUser;
  f->push_back({"apgd_s_every", (double)S->opt.apgd_s_every, true});
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode NcpCreate_APGD(NcpSolver S)
{
  PetscFunctionBeginUser;
  S->ops.setfromoptions = setfromoptions;
  S->ops.solve_particle = solve_particle;
  S->ops.solve_assembled = NcpApgdSolveAssembled;
  S->ops.view = view;
  S->ops.report = report;
  PetscFunctionReturn(0);
}

} // namespace nscd
