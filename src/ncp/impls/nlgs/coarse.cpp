// The coarse slab correction of the nlgs family on the particle path (-cd_coarse_slab H).
//
// Gauss-Seidel carries a load through a tall column one contact per sweep: the slowest
// mode of a dense packing between two horizontal walls is its slabs moving as rigid
// blocks against each other, which the sweeps damp in O(layers^2) sweeps (issue 12,
// docs/performance.md: from zero impulses a solve of fig97_medium "converges" to the
// natural-map tolerance with the bottom wall carrying a fraction of the load). This
// correction solves that mode directly every -cd_coarse_interval sweeps, a two-level
// method whose aggregates are slabs:
//
//   nodes    the bottom wall, the slabs s = 0 .. S-1 of height H (by the centres' height
//            from the lowest mobile centre y0), the top wall; interface s lies at
//            y0 + s H, below slab s (0: the bottom wall's contacts, S: the top wall's);
//   unknowns the change G_s of the y-impulse transmitted across every interface;
//   equation the nodes' mean velocities (slab momentum over mass; a wall's own velocity
//            along y, 0 for a fixed wall) brought to rest relative to each other:
//            (1/M_{s-1} + 1/M_s) G_s - G_{s+1} / M_s - G_{s-1} / M_{s-1} = -(U_s - U_{s-1}),
//            the column's edge Laplacian, tridiagonal, solved on every rank alike.
//
// G is then spread smoothly, as a stress change: each closed particle contact (gap <=
// 1e-4 of the radius) gets the normal impulse dR_n = dF(y_c) H l n_y^2 / Q_s, with dF
// interpolated linearly between the interfaces around its midpoint y_c, l its branch
// length and Q_s the slab's sum of (l n_y^2)^2 (the least-norm normal impulses that change
// sigma_yy of the slab by dF / Lx); a wall's closed contacts share G_0 or G_S by n_y^2.
// Each changed row is projected back on its cone (R_n >= 0, |R_t| <= mu R_n). The sweeps
// then resolve the rest. The stopping test is unchanged (the correction only chooses the
// iterate the sweeps continue from), so the answer meets the same criterion; a solve stops
// correcting once a correction changes no interface by more than -cd_coarse_rtol of the
// largest wall impulse (the sweeps keep the mode from there: it is the one they change
// slowest). The thesis's solver is the default (-cd_coarse_slab 0).
// Collective: one ordered sum of S doubles per correction, then the walls' sum and the
// ghost update; the setup sums 2 S + 4 more.
#include "nscd/ncp/kernels.hpp"
#include "../../solver_impl.hpp"
#include "../particle_rows.hpp"
#include "nlgs.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace nscd {

namespace {

inline PetscInt slab_of(const CoarseSlabs &cs, double y)
{
  const double s = std::floor((y - cs.y0) / cs.h);
  return (PetscInt)std::min<double>(std::max(s, 0.0), (double)(cs.S - 1));
}
// A contact that takes part: touching or overlapping.
inline bool closed_row(const ContactList &L, PetscInt c, double r) { return L.gap[c] <= 1e-4 * r; }

} // namespace

PetscErrorCode NcpCoarseSlabSetup(NcpProblem &P, double h, double rtol, CoarseSlabs *cs)
{
  PetscFunctionBeginUser;
  cs->h = h;
  cs->rtol = rtol;
  cs->done = false;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (PetscInt b = 0; b < P.n_native; ++b)
    if (P.body[b].inv_m > 0) {
      lo = std::min(lo, P.body[b].y);
      hi = std::max(hi, P.body[b].y);
    }
  double l2[2] = {lo, -hi}, g2[2];
  PetscCallMPI(MPI_Allreduce(l2, g2, 2, MPI_DOUBLE, MPI_MIN, P.comm));
  cs->y0 = g2[0];
  const double span = -g2[1] - g2[0];
  cs->S = std::isfinite(span) ? (PetscInt)std::floor(span / h) + 1 : 0;
  const PetscInt S = cs->S;
  const size_t nw = P.wall.size();
  // [M_s | Q_s (S each) | per wall: sum n_y (its side), sum n_y^2 of its closed rows]
  const PetscInt n = 2 * S + 2 * (PetscInt)nw;
  std::vector<double> l(n, 0.0), g(n, 0.0);
  for (PetscInt b = 0; b < P.n_native; ++b)
    if (P.body[b].inv_m > 0) l[slab_of(*cs, P.body[b].y)] += 1.0 / P.body[b].inv_m;
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  for (PetscInt c = 0; c < pp.n_owned; ++c) {
    const ContactRow &k = pp.row[c];
    const BodyRow &a = P.body[k.i], &b = P.body[k.j];
    if (!closed_row(pp, c, a.r)) continue;
    const double q = (a.r + b.r) * k.ny * k.ny;
    l[S + slab_of(*cs, 0.5 * (a.y + b.y))] += q * q;
  }
  for (PetscInt c = 0; c < pw.n_owned; ++c) {
    const ContactRow &k = pw.row[c];
    l[2 * S + 2 * k.j] += k.ny;
    if (closed_row(pw, c, P.body[k.i].r)) l[2 * S + 2 * k.j + 1] += k.ny * k.ny;
  }
  // The separation speed the overlaps ask for across each interface (least squares over
  // its closed crossing rows: -sum min(g/dt, 0) |n_y| / sum n_y^2); gaps ask for nothing.
  // Only with -cd_coarse_overlap > 0 (V = 0 otherwise).
  cs->V.assign(S + 1, 0.0);
  if (cs->overlap_share > 0) {
    std::vector<double> lv(2 * (S + 1), 0.0), gv(2 * (S + 1), 0.0);
    for (PetscInt c = 0; c < pp.n_owned; ++c) {
      const ContactRow &k = pp.row[c];
      const BodyRow &a = P.body[k.i], &b = P.body[k.j];
      if (!closed_row(pp, c, a.r)) continue;
      const PetscInt sa = slab_of(*cs, a.y), sb = slab_of(*cs, b.y);
      if (std::abs(sa - sb) != 1) continue;
      const PetscInt s = std::max(sa, sb);
      lv[s] += -std::min(k.bias, 0.0) * std::abs(k.ny);
      lv[S + 1 + s] += k.ny * k.ny;
    }
    for (PetscInt c = 0; c < pw.n_owned; ++c) {
      const ContactRow &k = pw.row[c];
      if (!closed_row(pw, c, P.body[k.i].r)) continue;
      const PetscInt sa = slab_of(*cs, P.body[k.i].y);
      const PetscInt s = k.ny < 0 ? (sa == 0 ? 0 : -1) : (sa == S - 1 ? S : -1);
      if (s < 0) continue;
      lv[s] += -std::min(k.bias, 0.0) * std::abs(k.ny);
      lv[S + 1 + s] += k.ny * k.ny;
    }
    if (S > 0) PetscCall(NcpSumOrdered(P.comm, lv.data(), gv.data(), (int)lv.size()));
    for (PetscInt s = 0; s <= S; ++s) cs->V[s] = gv[S + 1 + s] > 0 ? cs->overlap_share * gv[s] / gv[S + 1 + s] : 0.0;
  }
  if (n) PetscCall(NcpSumOrdered(P.comm, l.data(), g.data(), (int)n));
  cs->M.assign(g.begin(), g.begin() + S);
  cs->Q.assign(g.begin() + S, g.begin() + 2 * S);
  // The horizontal walls below and above the packing: the sign of n_y of their rows (n
  // from the body to the wall).
  cs->bottom = cs->top = -1;
  cs->WB = cs->WT = 0;
  for (size_t k = 0; k < nw; ++k) {
    const double side = g[2 * S + 2 * k];
    if (P.wall[k].axis != 1 || side == 0) continue;
    if (side < 0 && cs->bottom < 0) { cs->bottom = (int)k; cs->WB = g[2 * S + 2 * k + 1]; }
    if (side > 0 && cs->top < 0) { cs->top = (int)k; cs->WT = g[2 * S + 2 * k + 1]; }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode NcpCoarseSlabCorrect(NcpProblem &P, double damping, CoarseSlabs &cs)
{
  PetscFunctionBeginUser;
  const PetscInt S = cs.S;
  if (S <= 0) PetscFunctionReturn(0);
  // The slabs' y-momenta.
  std::vector<double> l(S, 0.0), Pm(S, 0.0);
  for (PetscInt b = 0; b < P.n_native; ++b)
    if (P.body[b].inv_m > 0) l[slab_of(cs, P.body[b].y)] += P.body[b].vy / P.body[b].inv_m;
  PetscCall(NcpSumOrdered(P.comm, l.data(), Pm.data(), (int)S));

  // Nodes -1 (bottom wall), 0 .. S-1 (slabs), S (top wall) at k + 1 in im (inverse mass)
  // and U (velocity along y); interface s joins nodes s-1 and s.
  const WallRow *B = cs.bottom >= 0 ? &P.wall[cs.bottom] : nullptr, *T = cs.top >= 0 ? &P.wall[cs.top] : nullptr;
  std::vector<double> im(S + 2, 0.0), U(S + 2, 0.0);
  im[0] = B ? B->inv_m : 0.0;
  U[0] = B ? B->vn : 0.0;
  im[S + 1] = T ? T->inv_m : 0.0;
  U[S + 1] = T ? T->vn : 0.0;
  for (PetscInt s = 0; s < S; ++s)
    if (cs.M[s] > 0) {
      im[s + 1] = 1.0 / cs.M[s];
      U[s + 1] = Pm[s] / cs.M[s];
    }
  // An interface that cannot carry a change (no closed contact: an empty slab, or a wall
  // without closed rows) keeps G_s = 0.
  const PetscInt m = S + 1;
  std::vector<char> live(m, 1);
  live[0] = cs.WB > 0;
  live[S] = cs.WT > 0;
  for (PetscInt s = 1; s < S; ++s) live[s] = cs.M[s - 1] > 0 && cs.M[s] > 0;
  double dmean = 0;
  PetscInt nlive = 0;
  for (PetscInt s = 0; s < m; ++s)
    if (live[s]) { dmean += im[s] + im[s + 1]; ++nlive; }
  if (!nlive || !(dmean > 0)) PetscFunctionReturn(0);
  dmean /= (double)nlive;
  // Two fixed walls leave uniform precompression free: a tiny diagonal shift pins it.
  std::vector<double> lo(m, 0.0), di(m, 1.0), up(m, 0.0), G(m, 0.0);
  for (PetscInt s = 0; s < m; ++s) {
    if (!live[s]) continue;
    di[s] = im[s] + im[s + 1] + 1e-9 * dmean;
    if (s > 0 && live[s - 1]) lo[s] = -im[s];
    if (s + 1 < m && live[s + 1]) up[s] = -im[s + 1];
    G[s] = cs.V[s] - (U[s + 1] - U[s]);
  }
  for (PetscInt s = 1; s < m; ++s) {  // Thomas' algorithm
    const double w = lo[s] / di[s - 1];
    di[s] -= w * up[s - 1];
    G[s] -= w * G[s - 1];
  }
  G[m - 1] /= di[m - 1];
  for (PetscInt s = m - 2; s >= 0; --s) G[s] = (G[s] - up[s] * G[s + 1]) / di[s];
  double gmax = 0;
  for (PetscInt s = 0; s < m; ++s) G[s] *= damping, gmax = std::max(gmax, std::abs(G[s]));

  // Spread G as a stress change (see the file's head) and project each row on its cone.
  ParticleRows R(P);
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  for (PetscInt c = 0; c < pp.n_owned; ++c) {
    const ContactRow &k = pp.row[c];
    const BodyRow &a = P.body[k.i], &b = P.body[k.j];
    if (!closed_row(pp, c, a.r)) continue;
    const double yc = 0.5 * (a.y + b.y), x = (yc - cs.y0) / cs.h;
    const PetscInt s = slab_of(cs, yc);
    if (!(cs.Q[s] > 0)) continue;
    const double t = std::min(std::max(x - (double)s, 0.0), 1.0);
    const double dF = (1 - t) * G[s] + t * G[s + 1];
    if (dF == 0) continue;
    double rn = k.rn + dF * cs.h * (a.r + b.r) * k.ny * k.ny / cs.Q[s], rt = k.rt;
    project_cone_particle(R.mu(c), rn, rt);
    R.set(c, rn, rt);
  }
  for (PetscInt c = 0; c < pw.n_owned; ++c) {
    const ContactRow &k = pw.row[c];
    const bool bottom = (int)k.j == cs.bottom, top = (int)k.j == cs.top;
    if (!(bottom || top) || !closed_row(pw, c, P.body[k.i].r)) continue;
    const double dF = bottom ? G[0] / cs.WB : G[S] / cs.WT;
    if (dF == 0) continue;
    double rn = k.rn + dF * k.ny * k.ny, rt = k.rt;
    project_cone_particle(R.mu(pp.n_owned + c), rn, rt);
    R.set(pp.n_owned + c, rn, rt);
  }
  // Stopping rule: against the larger of the two walls' total normal impulses.
  double fw[2] = {0, 0}, gw[2];
  for (PetscInt c = 0; c < pw.n_owned; ++c) {
    const ContactRow &k = pw.row[c];
    if ((int)k.j == cs.bottom) fw[0] += k.rn * std::abs(k.ny);
    if ((int)k.j == cs.top) fw[1] += k.rn * std::abs(k.ny);
  }
  PetscCallMPI(MPI_Allreduce(fw, gw, 2, MPI_DOUBLE, MPI_SUM, P.comm));
  if (gmax <= cs.rtol * std::max(gw[0], gw[1])) cs.done = true;
  PetscCall(R.update_ghosts());
  PetscFunctionReturn(0);
}

} // namespace nscd
