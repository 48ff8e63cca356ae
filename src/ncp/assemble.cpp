// Assembly of the particle NCP (ncp.hpp): free velocities (thesis 4.1 with the walls'
// anisotropic mass of 5.1), Delassus diagonal, gap term, q norm, warm start.
#include "nscd/ncp/kernels.hpp"

#include <algorithm>
#include <cmath>

namespace nscd {

const char *to_string(SolveStatus s)
{
  switch (s) {
  case SolveStatus::Converged: return "converged";
  case SolveStatus::MaxSweeps: return "max_sweeps";
  case SolveStatus::Diverged: return "diverged";
  }
  return "?";
}


PetscErrorCode NcpProblem::assemble(const Scene &s, Contacts &cs, MPI_Comm cm)
{
  PetscFunctionBeginUser;
  comm = cm;
  c = &cs;
  mu_p = s.mat.mu_p;
  mu_r = s.mat.mu_r;
  friction = s.has_friction();
  rolling = s.has_rolling();
  const Particles &p = s.p;
  const PetscInt nb = p.size();
  n_native = p.n_native;
  body.resize(nb);
  const double dt = s.dt;
  for (PetscInt k = 0; k < nb; ++k) {
    BodyRow &b = body[k];
    const bool mobile = p.inv_m[k] > 0;
    b.vx = p.vx[k] + (mobile ? dt * s.gx : 0.0);
    b.vy = p.vy[k] + (mobile ? dt * s.gy : 0.0);
    b.w = p.w[k];
    if (mobile && s.has_particle_forces) {
      b.vx += dt * p.fx[k] * p.inv_m[k];
      b.vy += dt * p.fy[k] * p.inv_m[k];
    }
    b.r = p.r[k];
    b.inv_m = p.inv_m[k];
    b.inv_I = p.inv_I[k];
    b.inv_Ir = p.inv_I[k] * p.r[k];
    b.y = p.y[k];
  }
  wall.resize(s.walls.size());
  wall_dv.assign(s.walls.size(), 0.0);
  for (size_t k = 0; k < s.walls.size(); ++k) {
    const Wall &wl = s.walls[k];
    WallRow &w = wall[k];
    w.axis = wl.axis;
    w.inv_m = wl.inv_mass();
    w.vn = wl.v_normal + (wl.free() ? dt * wl.force / wl.mass : 0.0);
    w.vt = wl.v_tangent;
  }

  // Delassus diagonal and gap term; q = contact velocity at R = 0.
  double q2 = 0;
  ContactList &pp = cs.pp;
  for (PetscInt k = 0; k < pp.size(); ++k) {
    ContactRow &row = pp.row[k];
    const BodyRow &a = body[row.i], &b = body[row.j];
    row.bias = pp.gap[k] / dt;
    const double Wnn = a.inv_m + b.inv_m;
    const double Wtt = Wnn + a.inv_Ir * a.r + b.inv_Ir * b.r;
    row.iWnn = Wnn > 0 ? 1.0 / Wnn : 0.0;
    row.iWtt = Wtt > 0 ? 1.0 / Wtt : 0.0;
    if (!friction) row.rt = 0;
    if (k < pp.n_owned) {
      double un, ut;
      pp_velocity(row, a, b, un, ut);
      q2 += un * un + (friction ? ut * ut : 0.0);
    }
  }
  if (rolling) {
    pp.iWrr.resize(pp.size());
    pp.tr.resize(pp.size(), 0.0);
    for (PetscInt k = 0; k < pp.size(); ++k) {
      const double Wrr = body[pp.row[k].i].inv_I + body[pp.row[k].j].inv_I;
      pp.iWrr[k] = Wrr > 0 ? 1.0 / Wrr : 0.0;
    }
  }
  ContactList &pw = cs.pw;
  pw.mu.resize(pw.size());
  for (PetscInt k = 0; k < pw.size(); ++k) {
    ContactRow &row = pw.row[k];
    const BodyRow &a = body[row.i];
    const WallRow &wl = wall[row.j];
    row.bias = pw.gap[k] / dt;
    const double Wnn = a.inv_m + wl.inv_m;
    const double Wtt = a.inv_m + a.inv_Ir * a.r;
    row.iWnn = Wnn > 0 ? 1.0 / Wnn : 0.0;
    row.iWtt = Wtt > 0 ? 1.0 / Wtt : 0.0;
    pw.mu[k] = s.walls[row.j].mu;
    if (!friction) row.rt = 0;
    if (k < pw.n_owned) {
      double un, ut;
      pw_velocity(row, a, wl, un, ut);
      q2 += un * un + (friction ? ut * ut : 0.0);
    }
  }
  PetscCallMPI(MPI_Allreduce(&q2, &q_norm2, 1, MPI_DOUBLE, MPI_SUM, comm));
  PetscCall(PetscLayoutDestroy(&layout));
  PetscCall(PetscLayoutCreate(comm, &layout));
  PetscCall(PetscLayoutSetBlockSize(layout, 2));
  PetscCall(PetscLayoutSetLocalSize(layout, 2 * cs.n_owned()));
  PetscCall(PetscLayoutSetUp(layout));

  // Warm start: v = v0 + M^-1 H^T R for the impulses carried over from the last step.
  // Every rank applies all its rows (owned and foreign) to its bodies, so native and
  // ghost velocities are consistent; wall contributions are summed over ranks.
  for (PetscInt k = 0; k < pp.size(); ++k) {
    const ContactRow &row = pp.row[k];
    if (row.rn != 0 || row.rt != 0) pp_apply(row, body[row.i], body[row.j], row.rn, row.rt);
    if (rolling && pp.tr[k] != 0) roll_apply(body[row.i], body[row.j], pp.tr[k]);
  }
  std::vector<double> wdv(wall.size(), 0.0);
  for (PetscInt k = 0; k < pw.size(); ++k) {
    const ContactRow &row = pw.row[k];
    if (row.rn == 0 && row.rt == 0) continue;
    const double dv = pw_apply(row, body[row.i], wall[row.j], row.rn, row.rt);
    if (k < pw.n_owned) wdv[row.j] += dv;
  }
  if (!wall.empty()) {
    if (local_walls) {
      wall_dv = wdv;  // the caller sums the domains' shares (virtual ranks)
    } else {
      std::vector<double> g(wall.size());
      PetscCall(NcpSumOrdered(comm, wdv.data(), g.data(), (int)wall.size()));
      for (size_t k = 0; k < wall.size(); ++k) wall[k].vn += g[k];
    }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode NcpSumOrdered(MPI_Comm comm, const double *in, double *out, int n)
{
  PetscMPIInt size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  if (size == 1) {
    std::copy(in, in + n, out);
    PetscFunctionReturn(0);
  }
  std::vector<double> all((size_t)n * size);
  PetscCallMPI(MPI_Allgather(in, n, MPI_DOUBLE, all.data(), n, MPI_DOUBLE, comm));
  for (int k = 0; k < n; ++k) {
    double s = all[k];
    for (int r = 1; r < size; ++r) s += all[(size_t)r * n + k];
    out[k] = s;
  }
  PetscFunctionReturn(0);
}

NcpProblem::~NcpProblem() { PetscLayoutDestroy(&layout); }

void NcpProblem::work_copy(NcpProblem *Z, Contacts *cs) const
{
  Z->comm = comm;
  Z->body = body;
  Z->n_native = n_native;
  Z->wall = wall;
  Z->wall_dv.assign(wall.size(), 0.0);
  Z->c = cs;
  Z->mu_p = mu_p;
  Z->mu_r = mu_r;
  Z->friction = friction;
  Z->rolling = rolling;
  Z->exchanger = exchanger;
}

PetscErrorCode NcpProblem::impulses(Vec *R) const
{
  PetscInt n, N;
  PetscScalar *a;
  PetscFunctionBeginUser;
  PetscCall(PetscLayoutGetLocalSize(layout, &n));
  PetscCall(PetscLayoutGetSize(layout, &N));
  PetscCall(VecCreateMPI(comm, n, N, R));
  PetscCall(VecSetBlockSize(*R, 2));
  PetscCall(VecGetArray(*R, &a));
  PetscInt k = 0;
  for (const ContactList *L : {&c->pp, &c->pw})
    for (PetscInt i = 0; i < L->n_owned; ++i) {
      a[k++] = L->row[i].rn;
      a[k++] = L->row[i].rt;
    }
  PetscCall(VecRestoreArray(*R, &a));
  PetscFunctionReturn(0);
}

void NcpProblem::store_velocities(Scene &s) const
{
  Particles &p = s.p;
  for (PetscInt k = 0; k < p.size(); ++k) {
    p.vx[k] = body[k].vx;
    p.vy[k] = body[k].vy;
    p.w[k] = body[k].w;
  }
  for (size_t k = 0; k < wall.size(); ++k)
    if (s.walls[k].free()) s.walls[k].v_normal = wall[k].vn;
}

PetscErrorCode NcpProblem::residual(double *F2, double *R2, double *u2, double *S2) const
{
  PetscFunctionBeginUser;
  double loc[4] = {0, 0, 0, 0};
  const ContactList &pp = c->pp;
  for (PetscInt k = 0; k < pp.n_owned; ++k) {
    const ContactRow &row = pp.row[k];
    double un, ut;
    pp_velocity(row, body[row.i], body[row.j], un, ut);
    const double mu = friction ? mu_p : 0.0;
    if (!friction) ut = 0;
    loc[0] += natural_residual2_2d(mu, row.rn, row.rt, un, ut);
    loc[1] += row.rn * row.rn + row.rt * row.rt;
    loc[2] += un * un + ut * ut;
    loc[3] += std::min(row.rn, un) * std::min(row.rn, un);
  }
  const ContactList &pw = c->pw;
  for (PetscInt k = 0; k < pw.n_owned; ++k) {
    const ContactRow &row = pw.row[k];
    double un, ut;
    pw_velocity(row, body[row.i], wall[row.j], un, ut);
    const double mu = friction ? pw.mu[k] : 0.0;
    if (!friction) ut = 0;
    loc[0] += natural_residual2_2d(mu, row.rn, row.rt, un, ut);
    loc[1] += row.rn * row.rn + row.rt * row.rt;
    loc[2] += un * un + ut * ut;
    loc[3] += std::min(row.rn, un) * std::min(row.rn, un);
  }
  double glob[4];
  PetscCallMPI(MPI_Allreduce(loc, glob, 4, MPI_DOUBLE, MPI_SUM, comm));
  *F2 = glob[0]; *R2 = glob[1]; *u2 = glob[2];
  if (S2) *S2 = glob[3];
  PetscFunctionReturn(0);
}

} // namespace nscd
