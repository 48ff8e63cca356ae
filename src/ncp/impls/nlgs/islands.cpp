// Islands of the contact graph for the nlgs sweep (-cd_islands; nlgs.hpp, IslandSet).
//
// The bodies linked by the candidate particle-particle rows (owned and foreign) form the
// contact graph; walls and immobile bodies (inv_m = 0 and inv_I = 0) do not link, so a
// row between a disk and a wall or a fixed disk belongs to the disk's island. The
// components are found by a union-find over the local bodies (path halving, union by the
// smaller index: O(rows + bodies)); a component's label is the smallest global body id in
// it (from the contact keys). Across ranks the components are merged by a gathered
// union-find over boundary labels:
//   1. every rank sends (global id, label) of each ghost body in a component (allgather);
//   2. every rank that holds one of those ids as a native body in a component answers
//      with the edge (that label, its own label) (allgather);
//   3. every rank runs the same union-find over the edges' labels (the root: the smaller
//      label), so the merged label is again the smallest global body id of the island,
//      on every rank and for any rank count. The roots of step 3 are the spanning islands,
//      listed in label order on every rank (their sizes summed by one reduction).
// Everything is ordered by values, never by arrival, so the islands are deterministic.
#include "nscd/ncp/kernels.hpp"
#include "nlgs.hpp"

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <unordered_map>

namespace nscd {

namespace {

struct UnionFind {
  std::vector<PetscInt> p;
  explicit UnionFind(size_t n) : p(n) { std::iota(p.begin(), p.end(), (PetscInt)0); }
  PetscInt find(PetscInt x)
  {
    while (p[x] != x) {
      p[x] = p[p[x]];
      x = p[x];
    }
    return x;
  }
  void unite(PetscInt a, PetscInt b)
  {
    a = find(a); b = find(b);
    if (a == b) return;
    if (a < b) p[b] = a;
    else p[a] = b;
  }
};

inline bool mobile(const BodyRow &b) { return b.inv_m > 0 || b.inv_I > 0; }

// Allgatherv of n PetscInt per rank into all (rank order).
PetscErrorCode gather_ints(MPI_Comm comm, const std::vector<PetscInt> &mine, std::vector<PetscInt> *all)
{
  PetscMPIInt size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  int n = (int)mine.size();
  std::vector<int> cnt(size), off(size + 1, 0);
  PetscCallMPI(MPI_Allgather(&n, 1, MPI_INT, cnt.data(), 1, MPI_INT, comm));
  for (int r = 0; r < size; ++r) off[r + 1] = off[r] + cnt[r];
  all->resize(off[size]);
  PetscCallMPI(MPI_Allgatherv(mine.data(), n, MPIU_INT, all->data(), cnt.data(), off.data(), MPIU_INT, comm));
  PetscFunctionReturn(0);
}

void add_hist(double n, double h[5])
{
  if (n <= 0) return;
  h[0] += 1;
  if (n <= 1) h[1] += 1;
  else if (n <= 10) h[2] += 1;
  else if (n <= 100) h[3] += 1;
  else h[4] += 1;
}

} // namespace

PetscErrorCode NcpIslandsCacheCheck(NcpProblem &P, double omega, IslandCache *c, bool *reuse)
{
  PetscMPIInt size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  const PetscInt npp_all = pp.size(), npw = pw.n_owned, nb = (PetscInt)P.body.size();
  const bool keys = (PetscInt)pp.key.size() == npp_all && (PetscInt)pw.key.size() >= npw;
  std::vector<double> wm(P.wall.size());
  for (size_t w = 0; w < wm.size(); ++w) wm[w] = P.wall[w].inv_m;
  bool same = keys && c->valid && c->npp == pp.n_owned && c->npp_all == npp_all && c->npw == npw && c->nb == nb && c->n_native == P.n_native &&
              c->omega == omega && c->rolling == P.rolling && c->wall_inv_m == wm;
  for (PetscInt k = 0; same && k < npp_all; ++k)
    same = c->key[k] == pp.key[k] && c->ij[2 * k] == pp.row[k].i && c->ij[2 * k + 1] == pp.row[k].j;
  for (PetscInt k = 0; same && k < npw; ++k)
    same = c->key[npp_all + k] == pw.key[k] && c->ij[2 * npp_all + k] == pw.row[k].i;
  int l = same ? 1 : 0, g = l;
  if (size > 1) PetscCallMPI(MPI_Allreduce(&l, &g, 1, MPI_INT, MPI_MIN, P.comm));
  *reuse = g == 1;
  if (!*reuse) {
    c->valid = keys;
    c->npp = pp.n_owned; c->npp_all = npp_all; c->npw = npw; c->nb = nb; c->n_native = P.n_native;
    c->omega = omega; c->rolling = P.rolling; c->wall_inv_m = wm;
    c->key.resize(keys ? npp_all + npw : 0);
    c->ij.resize(keys ? 2 * npp_all + npw : 0);
    if (keys) {
      for (PetscInt k = 0; k < npp_all; ++k) {
        c->key[k] = pp.key[k];
        c->ij[2 * k] = pp.row[k].i;
        c->ij[2 * k + 1] = pp.row[k].j;
      }
      for (PetscInt k = 0; k < npw; ++k) {
        c->key[npp_all + k] = pw.key[k];
        c->ij[2 * npp_all + k] = pw.row[k].i;
      }
    }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode NcpIslandsBuild(NcpProblem &P, double omega, const IslandCache &cache, IslandSet *I)
{
  PetscMPIInt size, rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  PetscCallMPI(MPI_Comm_rank(P.comm, &rank));
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  const PetscInt npp = pp.n_owned, npw = pw.n_owned, npp_all = pp.size();
  const PetscInt nb = (PetscInt)P.body.size();
  *I = IslandSet();
  I->npp = npp;
  I->npw = npw;
  const bool keys = (PetscInt)pp.key.size() == npp_all && (PetscInt)pw.key.size() >= npw;
  PetscCheck(keys || size == 1, P.comm, PETSC_ERR_ARG_WRONGSTATE, "-cd_islands on %d ranks needs the contact keys (global body ids)", (int)size);
  // Per-body work arrays, kept between solves (no O(bodies) allocation per solve) and
  // reset after use on the bodies in rows only: gid (-1: in no row; without keys, one
  // rank: the local index), union-find parent, label of a root, rows of a root, island of
  // a root. tb: the bodies in rows, in order of first appearance.
  static std::vector<PetscInt> gid, par, lab, rows_at, of_root;
  static std::vector<char> mob;  // mobile(body b), set for the touched bodies
  if ((PetscInt)gid.size() < nb) {
    gid.resize(nb, -1); par.resize(nb, -1); lab.resize(nb, -1); rows_at.resize(nb, 0); of_root.resize(nb, -1);
    mob.resize(nb, 0);
  }
  std::vector<PetscInt> tb;
  tb.reserve(2 * (size_t)npp_all + npw);
  auto touch = [&](PetscInt b, PetscInt g) {
    if (gid[b] < 0) {
      gid[b] = g;
      par[b] = b;
      mob[b] = mobile(P.body[b]);
      tb.push_back(b);
    }
  };
  // The rows' bodies as a compact array (i, j per pp row, then i per pw row): the cache's
  // copy when it holds these rows, else a new one.
  std::vector<std::int32_t> own_ij;
  const bool cached = cache.valid && cache.npp_all == npp_all && cache.npw == npw && (PetscInt)cache.ij.size() == 2 * npp_all + npw;
  if (!cached) {
    own_ij.resize(2 * (size_t)npp_all + npw);
    for (PetscInt k = 0; k < npp_all; ++k) { own_ij[2 * k] = pp.row[k].i; own_ij[2 * k + 1] = pp.row[k].j; }
    for (PetscInt k = 0; k < npw; ++k) own_ij[2 * npp_all + k] = pw.row[k].i;
  }
  const std::int32_t *ij = cached ? cache.ij.data() : own_ij.data();
  const std::int32_t *iw = ij + 2 * npp_all;  // pw rows' bodies
  for (PetscInt k = 0; k < npp_all; ++k) {
    const PetscInt bi = ij[2 * k], bj = ij[2 * k + 1];
    touch(bi, keys ? (PetscInt)(std::uint32_t)(pp.key[k] >> 32) : bi);
    touch(bj, keys ? (PetscInt)(std::uint32_t)(pp.key[k] & 0xffffffffu) : bj);
  }
  for (PetscInt k = 0; k < npw; ++k) touch(iw[k], keys ? (PetscInt)(std::uint32_t)(pw.key[k] >> 32) : iw[k]);
  struct Reset {  // the work arrays back to their defaults on the touched bodies
    std::vector<PetscInt> &tb;
    ~Reset()
    {
      for (PetscInt b : tb) { gid[b] = -1; par[b] = -1; lab[b] = -1; rows_at[b] = 0; of_root[b] = -1; mob[b] = 0; }
    }
  } reset{tb};
  auto find = [&](PetscInt x) {
    while (par[x] != x) {
      par[x] = par[par[x]];
      x = par[x];
    }
    return x;
  };
  auto unite = [&](PetscInt a, PetscInt b) {
    a = find(a); b = find(b);
    if (a == b) return;
    if (a < b) par[b] = a;
    else par[a] = b;
  };
  for (PetscInt k = 0; k < npp_all; ++k) {
    const PetscInt bi = ij[2 * k], bj = ij[2 * k + 1];
    if (mob[bi] && mob[bj]) unite(bi, bj);
  }
  // Local label of each root: the smallest global id of its bodies.
  for (PetscInt b : tb) {
    if (!mob[b]) continue;
    const PetscInt r = find(b);
    if (lab[r] < 0 || gid[b] < lab[r]) lab[r] = gid[b];
  }
  // Cross-rank merge: label -> merged label (the spanning islands' roots).
  std::vector<PetscInt> span_roots;                 // sorted
  std::unordered_map<PetscInt, PetscInt> merged;    // label -> merged label (only labels in edges)
  if (size > 1) {
    std::vector<PetscInt> mine, all;
    for (PetscInt b : tb)
      if (b >= P.n_native && mob[b]) {
        mine.push_back(gid[b]);
        mine.push_back(lab[find(b)]);
      }
    PetscCall(gather_ints(P.comm, mine, &all));
    std::unordered_map<PetscInt, PetscInt> native;  // global id -> local native body in a row
    for (PetscInt b : tb)
      if (b < P.n_native && mob[b]) native[gid[b]] = b;
    std::vector<PetscInt> edges, alle;
    for (size_t q = 0; q + 1 < all.size(); q += 2) {
      auto it = native.find(all[q]);
      if (it == native.end()) continue;
      edges.push_back(all[q + 1]);
      edges.push_back(lab[find(it->second)]);
    }
    PetscCall(gather_ints(P.comm, edges, &alle));
    std::vector<PetscInt> labels(alle);
    std::sort(labels.begin(), labels.end());
    labels.erase(std::unique(labels.begin(), labels.end()), labels.end());
    auto idx = [&](PetscInt l) { return (PetscInt)(std::lower_bound(labels.begin(), labels.end(), l) - labels.begin()); };
    UnionFind lf(labels.size());  // union by the smaller index = the smaller label
    for (size_t q = 0; q + 1 < alle.size(); q += 2) lf.unite(idx(alle[q]), idx(alle[q + 1]));
    for (size_t q = 0; q < labels.size(); ++q) {
      const PetscInt root = labels[lf.find((PetscInt)q)];
      merged[labels[q]] = root;
      if ((PetscInt)q == lf.find((PetscInt)q)) span_roots.push_back(root);
    }
    // (labels sorted and roots the smallest of their sets: span_roots is sorted)
  }
  auto global_label = [&](PetscInt l) {
    if (merged.empty()) return l;
    auto it = merged.find(l);
    return it == merged.end() ? l : it->second;
  };
  auto span_of = [&](PetscInt gl) -> PetscInt {
    auto it = std::lower_bound(span_roots.begin(), span_roots.end(), gl);
    return (it != span_roots.end() && *it == gl) ? (PetscInt)(it - span_roots.begin()) : -1;
  };
  I->nspan = (PetscInt)span_roots.size();
  // Rows per root (owned and foreign pp rows, owned pw rows): a lone row is exact only alone.
  for (PetscInt k = 0; k < npp_all; ++k) {
    const PetscInt bi = ij[2 * k], bj = ij[2 * k + 1];
    if (mob[bi]) rows_at[find(bi)] += 1;
    else if (mob[bj]) rows_at[find(bj)] += 1;
  }
  for (PetscInt k = 0; k < npw; ++k)
    if (mob[iw[k]]) rows_at[find(iw[k])] += 1;
  // Islands in the order of their first owned row.
  const PetscInt nrows = npp + npw;
  std::vector<PetscInt> isl(nrows, -1);
  std::vector<PetscInt> root_of;  // island -> root body (-1: a row of no mobile body)
  for (PetscInt m = 0; m < nrows; ++m) {
    const PetscInt bi = m < npp ? ij[2 * m] : iw[m - npp], bj = m < npp ? ij[2 * m + 1] : -1;
    PetscInt root = -1;
    if (mob[bi]) root = find(bi);
    else if (bj >= 0 && mob[bj]) root = find(bj);
    if (root < 0) {
      isl[m] = (PetscInt)root_of.size();
      root_of.push_back(-1);
      I->label.push_back(-1 - m);
      continue;
    }
    if (of_root[root] < 0) {
      of_root[root] = (PetscInt)root_of.size();
      root_of.push_back(root);
      I->label.push_back(global_label(lab[root]));
    }
    isl[m] = of_root[root];
  }
  const PetscInt na = (PetscInt)root_of.size();
  I->start.assign(na + 1, 0);
  for (PetscInt m = 0; m < nrows; ++m) I->start[isl[m] + 1] += 1;
  for (PetscInt a = 0; a < na; ++a) I->start[a + 1] += I->start[a];
  I->rows.resize(nrows);
  {
    std::vector<PetscInt> fill(I->start.begin(), I->start.end() - 1);
    for (PetscInt m = 0; m < nrows; ++m) I->rows[fill[isl[m]]++] = m;
  }
  I->span.assign(na, -1);
  I->n_glob.assign(na, 0);
  I->exact1.assign(na, 0);
  I->pinned.assign(na, 0);
  // Per spanning island: owned rows and pinned, summed over the ranks.
  std::vector<double> sp(2 * (size_t)I->nspan, 0.0);
  for (PetscInt a = 0; a < na; ++a) {
    const PetscInt nr = I->start[a + 1] - I->start[a];
    for (PetscInt q = I->start[a]; q < I->start[a + 1]; ++q) {
      const PetscInt m = I->rows[q];
      if (m >= npp && P.wall[pw.row[m - npp].j].inv_m > 0) I->pinned[a] = 1;
    }
    if (root_of[a] >= 0) I->span[a] = span_of(I->label[a]);
    if (I->span[a] >= 0) {
      sp[2 * I->span[a]] += (double)nr;
      sp[2 * I->span[a] + 1] += (double)I->pinned[a];
    } else I->n_glob[a] = (double)nr;
    I->exact1[a] = I->span[a] < 0 && nr == 1 && root_of[a] >= 0 && rows_at[root_of[a]] == 1 && !I->pinned[a] && omega == 1.0 && !P.rolling;
  }
  double hist[6] = {0, 0, 0, 0, 0, 0};  // count, 1, 2-10, 11-100, > 100, spanning
  double largest = 0;
  if (I->nspan > 0) {
    std::vector<double> g(sp.size());
    PetscCallMPI(MPI_Allreduce(sp.data(), g.data(), (int)sp.size(), MPI_DOUBLE, MPI_SUM, P.comm));
    for (PetscInt a = 0; a < na; ++a)
      if (I->span[a] >= 0) {
        I->n_glob[a] = g[2 * I->span[a]];
        I->pinned[a] = g[2 * I->span[a] + 1] > 0;
      }
    if (rank == 0)
      for (PetscInt s = 0; s < I->nspan; ++s) {
        add_hist(g[2 * s], hist);
        if (g[2 * s] > 0) hist[5] += 1;
        largest = std::max(largest, g[2 * s]);
      }
  }
  for (PetscInt a = 0; a < na; ++a)
    if (I->span[a] < 0) {
      add_hist(I->n_glob[a], hist);
      largest = std::max(largest, I->n_glob[a]);
    }
  double l[8] = {hist[0], hist[1], hist[2], hist[3], hist[4], hist[5], (double)nrows, 0}, g[8];
  PetscCallMPI(MPI_Allreduce(l, g, 7, MPI_DOUBLE, MPI_SUM, P.comm));
  double gl = 0;
  PetscCallMPI(MPI_Allreduce(&largest, &gl, 1, MPI_DOUBLE, MPI_MAX, P.comm));
  I->count = g[0]; I->c1 = g[1]; I->c2_10 = g[2]; I->c11_100 = g[3]; I->cgt100 = g[4]; I->spanning = g[5];
  I->n_rows_glob = (PetscInt)g[6];
  I->largest = gl;
  PetscFunctionReturn(0);
}

namespace {
inline void row_residual(NcpProblem &P, PetscInt m, PetscInt npp, double l[4])
{
  const ContactList &pp = P.c->pp, &pw = P.c->pw;
  double un, ut, mu;
  const ContactRow &row = m < npp ? pp.row[m] : pw.row[m - npp];
  if (m < npp) {
    pp_velocity(row, P.body[row.i], P.body[row.j], un, ut);
    mu = P.friction ? P.mu_p : 0.0;
  } else {
    pw_velocity(row, P.body[row.i], P.wall[row.j], un, ut);
    mu = P.friction ? pw.mu[m - npp] : 0.0;
  }
  if (!P.friction) ut = 0;
  l[0] += natural_residual2_2d(mu, row.rn, row.rt, un, ut);
  l[1] += row.rn * row.rn + row.rt * row.rt;
  l[2] += un * un + ut * ut;
  l[3] += std::min(row.rn, un) * std::min(row.rn, un);
}
} // namespace

void NcpIslandResidualLocal(NcpProblem &P, const IslandSet &I, PetscInt a, double l[4])
{
  l[0] = l[1] = l[2] = l[3] = 0;
  for (PetscInt q = I.start[a]; q < I.start[a + 1]; ++q) row_residual(P, I.rows[q], I.npp, l);
}

PetscErrorCode NcpIslandsResidual(NcpProblem &P, const IslandSet &I, std::vector<double> &c4, std::vector<char> &fresh,
                                  std::vector<double> *F2, std::vector<double> *S2, double g[4])
{
  PetscFunctionBeginUser;
  const PetscInt na = I.size();
  F2->resize(na);
  S2->resize(na);
  double tot[4] = {0, 0, 0, 0};
  for (PetscInt a = 0; a < na; ++a) {
    double *l = &c4[4 * (size_t)a];
    if (!fresh[a]) {
      NcpIslandResidualLocal(P, I, a, l);
      fresh[a] = 1;
    }
    (*F2)[a] = l[0];
    (*S2)[a] = l[3];
    for (int d = 0; d < 4; ++d) tot[d] += l[d];
  }
  std::vector<double> loc(4 + 2 * (size_t)I.nspan, 0.0), glob(loc.size());
  for (int d = 0; d < 4; ++d) loc[d] = tot[d];
  for (PetscInt a = 0; a < na; ++a)
    if (I.span[a] >= 0) {
      loc[4 + 2 * I.span[a]] += (*F2)[a];
      loc[5 + 2 * I.span[a]] += (*S2)[a];
    }
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(P.comm, &size));
  if (size > 1) PetscCallMPI(MPI_Allreduce(loc.data(), glob.data(), (int)loc.size(), MPI_DOUBLE, MPI_SUM, P.comm));
  else glob = loc;
  for (int d = 0; d < 4; ++d) g[d] = glob[d];
  for (PetscInt a = 0; a < na; ++a)
    if (I.span[a] >= 0) {
      (*F2)[a] = glob[4 + 2 * I.span[a]];
      (*S2)[a] = glob[5 + 2 * I.span[a]];
    }
  PetscFunctionReturn(0);
}

} // namespace nscd
