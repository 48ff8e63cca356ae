// Graph partitioning of the contact graph (DESIGN.md section 3, "metis", "ptscotch",
// "hierarch") and the partitioner registry.
//
// Why contacts are the vertices: in the hybrid Gauss-Seidel/Jacobi iteration of thesis
// 9.4.1 two contacts are coupled exactly when they share a body; when such a pair lies on
// two ranks, its update is parallel (Jacobi) instead of sequential. So the edge cut of this
// graph and the boundary-contact fraction p are the quantities that decide how the
// iteration count grows with Np (9.5.3), and vertex weights are the work per contact.
// A body with k contacts couples them all (a k-clique); walls are global bodies and do
// not couple their contacts, and very high-degree bodies are linked as a ring to keep the
// graph O(contacts).
#include "nscd/decompose/partition.hpp"

#include <metis.h>
#include <petscmat.h>

#include <algorithm>
#include <cstdio>
#include <numeric>
#include <sstream>

namespace nscd {

PetscInt ContactGraph::body_index(std::int64_t gid) const
{
  if (gid < 0) return -1;
  const auto it = std::lower_bound(body.begin(), body.end(), gid);
  return (it != body.end() && *it == gid) ? (PetscInt)(it - body.begin()) : -1;
}

template <class Id>
PetscErrorCode contact_graph_build(PetscInt n, const Id *bi, const Id *bj, const PetscInt *vwgt,
                                   const ContactGraphOptions &opt, ContactGraph *g)
{
  PetscFunctionBeginUser;
  PetscCheck(n >= 0 && n < ((PetscInt)1 << 30), PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE,
             "contact graph: bad number of contacts %" PetscInt_FMT, n);
  *g = ContactGraph{};
  g->n = n;
  g->vwgt.assign(n, 1);
  if (vwgt)
    for (PetscInt c = 0; c < n; ++c) g->vwgt[c] = std::max<PetscInt>(vwgt[c], 0);

  // Distinct real bodies.
  auto ends = [&](PetscInt c, std::int64_t &a, std::int64_t &b) {
    a = (std::int64_t)bi[c];
    b = (std::int64_t)bj[c];
    if (b == a) b = -1; // a degenerate self-contact touches its body once
  };
  g->body.reserve(2 * (size_t)n);
  for (PetscInt c = 0; c < n; ++c) {
    std::int64_t a, b;
    ends(c, a, b);
    if (a >= 0) g->body.push_back(a);
    if (b >= 0) g->body.push_back(b);
  }
  std::sort(g->body.begin(), g->body.end());
  g->body.erase(std::unique(g->body.begin(), g->body.end()), g->body.end());
  const PetscInt nb = (PetscInt)g->body.size();

  // Body -> contacts incidence (contacts ascending within each body).
  g->bxadj.assign(nb + 1, 0);
  std::vector<PetscInt> ia(n, -1), ib(n, -1);
  for (PetscInt c = 0; c < n; ++c) {
    std::int64_t a, b;
    ends(c, a, b);
    if (a >= 0) ++g->bxadj[(ia[c] = g->body_index(a)) + 1];
    if (b >= 0) ++g->bxadj[(ib[c] = g->body_index(b)) + 1];
  }
  for (PetscInt k = 0; k < nb; ++k) g->bxadj[k + 1] += g->bxadj[k];
  g->bcontact.resize(g->bxadj[nb]);
  {
    std::vector<PetscInt> fill(g->bxadj.begin(), g->bxadj.end() - 1);
    for (PetscInt c = 0; c < n; ++c) {
      if (ia[c] >= 0) g->bcontact[fill[ia[c]]++] = c;
      if (ib[c] >= 0) g->bcontact[fill[ib[c]]++] = c;
    }
  }

  // Directed edges u -> v as one 64-bit key; a pair that shares two bodies appears twice.
  std::vector<std::uint64_t> e;
  auto add = [&e](PetscInt u, PetscInt v) {
    e.push_back(((std::uint64_t)u << 32) | (std::uint64_t)v);
    e.push_back(((std::uint64_t)v << 32) | (std::uint64_t)u);
  };
  const PetscInt cap = std::max<PetscInt>(opt.max_clique, 1);
  for (PetscInt k = 0; k < nb; ++k) {
    const PetscInt *L = g->bcontact.data() + g->bxadj[k];
    const PetscInt deg = g->bxadj[k + 1] - g->bxadj[k];
    if (deg <= cap) {
      for (PetscInt a = 0; a < deg; ++a)
        for (PetscInt b = a + 1; b < deg; ++b) add(L[a], L[b]);
    } else {
      ++g->n_capped;
      for (PetscInt a = 0; a + 1 < deg; ++a) add(L[a], L[a + 1]);
      if (deg > 2) add(L[deg - 1], L[0]);
    }
  }
  std::sort(e.begin(), e.end());
  g->xadj.assign(n + 1, 0);
  for (size_t s = 0; s < e.size();) {
    size_t t = s;
    while (t < e.size() && e[t] == e[s]) ++t;
    const PetscInt u = (PetscInt)(e[s] >> 32), v = (PetscInt)(e[s] & 0xffffffffu);
    g->adjncy.push_back(v);
    g->adjwgt.push_back((PetscInt)(t - s));
    ++g->xadj[u + 1];
    s = t;
  }
  for (PetscInt c = 0; c < n; ++c) g->xadj[c + 1] += g->xadj[c];
  PetscFunctionReturn(0);
}

template PetscErrorCode contact_graph_build<std::int32_t>(PetscInt, const std::int32_t *,
                                                          const std::int32_t *, const PetscInt *,
                                                          const ContactGraphOptions &, ContactGraph *);
template PetscErrorCode contact_graph_build<std::int64_t>(PetscInt, const std::int64_t *,
                                                          const std::int64_t *, const PetscInt *,
                                                          const ContactGraphOptions &, ContactGraph *);

namespace {
// Trivial cases shared by all graph partitioners. Returns true if it filled part.
bool trivial_partition(const ContactGraph &g, int nparts, std::vector<int> *part)
{
  if (nparts <= 1 || g.n == 0) {
    part->assign(g.n, 0);
    return true;
  }
  if (g.n <= nparts) { // one contact per part, the rest empty
    part->resize(g.n);
    std::iota(part->begin(), part->end(), 0);
    return true;
  }
  if (g.adjncy.empty()) { // no coupling at all: contiguous blocks of equal weight
    double total = 0, acc = 0;
    for (PetscInt w : g.vwgt) total += (double)w;
    part->resize(g.n);
    for (PetscInt c = 0; c < g.n; ++c) {
      const double mid = acc + 0.5 * (double)g.vwgt[c];
      int p = total > 0 ? (int)(mid * nparts / total) : (int)((c * (PetscInt)nparts) / g.n);
      (*part)[c] = std::min(std::max(p, 0), nparts - 1);
      acc += (double)g.vwgt[c];
    }
    return true;
  }
  return false;
}
} // namespace

PetscErrorCode partition_graph_metis(const ContactGraph &g, int nparts,
                                     const GraphPartitionOptions &opt, std::vector<int> *part)
{
  PetscFunctionBeginUser;
  PetscCheck(nparts >= 1, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE, "metis: nparts %d < 1", nparts);
  if (trivial_partition(g, nparts, part)) PetscFunctionReturn(0);
  idx_t nv = (idx_t)g.n, ncon = 1, np = (idx_t)nparts, objval = 0;
  std::vector<idx_t> xadj(g.xadj.begin(), g.xadj.end()), adjncy(g.adjncy.begin(), g.adjncy.end());
  std::vector<idx_t> adjwgt(g.adjwgt.begin(), g.adjwgt.end()), vwgt(g.vwgt.begin(), g.vwgt.end());
  std::vector<idx_t> p(g.n, 0);
  idx_t options[METIS_NOPTIONS];
  METIS_SetDefaultOptions(options);
  options[METIS_OPTION_NUMBERING] = 0;
  options[METIS_OPTION_CONTIG] = opt.contig ? 1 : 0;
  options[METIS_OPTION_SEED] = (idx_t)opt.seed;
  options[METIS_OPTION_UFACTOR] = (idx_t)opt.ufactor;
  const int st = METIS_PartGraphKway(&nv, &ncon, xadj.data(), adjncy.data(), vwgt.data(), nullptr,
                                     adjwgt.data(), &np, nullptr, nullptr, options, &objval, p.data());
  PetscCheck(st == METIS_OK, PETSC_COMM_SELF, PETSC_ERR_LIB, "METIS_PartGraphKway failed (%d)", st);
  part->assign(p.begin(), p.end());
  PetscFunctionReturn(0);
}

namespace {
// Owns the PETSc objects of one MatPartitioning call, so an error path frees them too.
struct MatPartGuard {
  Mat adj = nullptr;
  MatPartitioning mp = nullptr;
  IS is = nullptr, isg = nullptr;
  ~MatPartGuard()
  {
    ISDestroy(&isg);
    ISDestroy(&is);
    MatPartitioningDestroy(&mp);
    MatDestroy(&adj);
  }
};

PetscErrorCode set_default_option(const char *prefix, const char *name, const char *value)
{
  PetscBool set = PETSC_FALSE;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsHasName(nullptr, prefix, name, &set));
  if (!set) {
    const std::string full = std::string("-") + prefix + (name + 1);
    PetscCall(PetscOptionsSetValue(nullptr, full.c_str(), value));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode matpartitioning_apply(MPI_Comm comm, const ContactGraph &g, int nparts,
                                     const std::string &type, std::vector<int> *part)
{
  PetscMPIInt size, rank;
  MatPartGuard o;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  // Every rank holds the whole graph and contributes its block of rows.
  const PetscInt n = g.n, base = n / size, rem = n % size;
  const PetscInt r0 = rank * base + std::min<PetscInt>(rank, rem);
  const PetscInt m = base + (rank < rem ? 1 : 0);
  const PetscInt nnz = g.xadj[r0 + m] - g.xadj[r0];
  PetscInt *ia, *ja, *val, *vw;
  PetscCall(PetscMalloc1(m + 1, &ia));
  PetscCall(PetscMalloc1(std::max<PetscInt>(nnz, 1), &ja));
  PetscCall(PetscMalloc1(std::max<PetscInt>(nnz, 1), &val));
  for (PetscInt r = 0; r <= m; ++r) ia[r] = g.xadj[r0 + r] - g.xadj[r0];
  for (PetscInt k = 0; k < nnz; ++k) {
    ja[k] = g.adjncy[g.xadj[r0] + k];
    val[k] = g.adjwgt[g.xadj[r0] + k];
  }
  PetscCall(MatCreateMPIAdj(comm, m, n, ia, ja, val, &o.adj)); // takes ia, ja, val
  PetscCall(MatPartitioningCreate(comm, &o.mp));
  const std::string prefix = "nscd_" + type + "_";
  PetscCall(PetscObjectSetOptionsPrefix((PetscObject)o.mp, prefix.c_str()));
  PetscCall(MatPartitioningSetAdjacency(o.mp, o.adj));
  PetscCall(MatPartitioningSetType(o.mp, type.c_str()));
  PetscCall(MatPartitioningSetNParts(o.mp, nparts));
  PetscCall(PetscMalloc1(std::max<PetscInt>(m, 1), &vw));
  for (PetscInt r = 0; r < m; ++r) vw[r] = std::max<PetscInt>(g.vwgt[r0 + r], 1);
  PetscCall(MatPartitioningSetVertexWeights(o.mp, vw)); // takes vw
  PetscCall(MatPartitioningSetUseEdgeWeights(o.mp, PETSC_TRUE));
  if (type == MATPARTITIONINGHIERARCH) {
    // Both levels default to ParMETIS, which this PETSc lacks; coarse parts must not
    // outnumber the ranks and must divide nparts.
    PetscCall(set_default_option(prefix.c_str(), "-mat_partitioning_hierarchical_coarseparttype", "ptscotch"));
    PetscCall(set_default_option(prefix.c_str(), "-mat_partitioning_hierarchical_fineparttype", "ptscotch"));
    PetscInt nc = 1;
    for (PetscInt d = std::min<PetscInt>(size, nparts); d >= 1; --d)
      if (nparts % d == 0) {
        nc = d;
        break;
      }
    PetscCall(MatPartitioningHierarchicalSetNcoarseparts(o.mp, nc));
    PetscCall(MatPartitioningHierarchicalSetNfineparts(o.mp, nparts / nc));
  }
  PetscCall(MatPartitioningSetFromOptions(o.mp));
  PetscCall(MatPartitioningApply(o.mp, &o.is));
  PetscCall(ISAllGather(o.is, &o.isg));
  PetscInt len;
  const PetscInt *idx;
  PetscCall(ISGetLocalSize(o.isg, &len));
  PetscCheck(len == n, PETSC_COMM_SELF, PETSC_ERR_PLIB, "MatPartitioning returned %" PetscInt_FMT
             " parts for %" PetscInt_FMT " contacts", len, n);
  PetscCall(ISGetIndices(o.isg, &idx));
  part->assign(idx, idx + len);
  PetscCall(ISRestoreIndices(o.isg, &idx));
  for (int p : *part)
    PetscCheck(p >= 0 && p < nparts, PETSC_COMM_SELF, PETSC_ERR_PLIB, "MatPartitioning %s gave part %d of %d",
               type.c_str(), p, nparts);
  PetscFunctionReturn(0);
}

// Records the first error message instead of printing a traceback.
PetscErrorCode record_error(MPI_Comm, int line, const char *func, const char *file, PetscErrorCode n,
                            PetscErrorType p, const char *mess, void *ctx)
{
  std::string *s = (std::string *)ctx;
  if (s->empty()) {
    std::ostringstream os;
    os << (mess && *mess ? mess : "error") << " (" << (func ? func : "?") << " in " << (file ? file : "?")
       << ":" << line << ", code " << (int)n << ")";
    *s = os.str();
  }
  return n;
}
} // namespace

PetscErrorCode partition_graph_petsc(MPI_Comm comm, const ContactGraph &g, int nparts,
                                     const std::string &type, std::vector<int> *part,
                                     std::string *failure)
{
  PetscFunctionBeginUser;
  PetscCheck(nparts >= 1, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE, "%s: nparts %d < 1", type.c_str(), nparts);
  if (failure) failure->clear();
  if (trivial_partition(g, nparts, part)) PetscFunctionReturn(0);
  if (!failure) {
    PetscCall(matpartitioning_apply(comm, g, nparts, type, part));
    PetscFunctionReturn(0);
  }
  std::string msg;
  PetscCall(PetscPushErrorHandler(record_error, &msg));
  const PetscErrorCode ierr = matpartitioning_apply(comm, g, nparts, type, part);
  PetscCall(PetscPopErrorHandler());
  if (ierr) {
    *failure = "MatPartitioning " + type + ": " + (msg.empty() ? std::string("failed") : msg);
    part->clear();
  }
  PetscFunctionReturn(0);
}

template <class Id>
PetscErrorCode assign_particles(const ContactGraph &g, const std::vector<int> &contact_part,
                                PetscInt n, const Id *ids, const int *fallback,
                                std::vector<int> *particle_part)
{
  PetscFunctionBeginUser;
  PetscCheck((PetscInt)contact_part.size() == g.n, PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ,
             "assign_particles: %d parts for %" PetscInt_FMT " contacts", (int)contact_part.size(), g.n);
  particle_part->assign(n, 0);
  std::vector<int> parts;
  for (PetscInt k = 0; k < n; ++k) {
    const PetscInt b = g.body_index((std::int64_t)ids[k]);
    if (b < 0) {
      (*particle_part)[k] = fallback ? fallback[k] : 0;
      continue;
    }
    parts.assign(g.bxadj[b + 1] - g.bxadj[b], 0);
    for (PetscInt e = g.bxadj[b]; e < g.bxadj[b + 1]; ++e) parts[e - g.bxadj[b]] = contact_part[g.bcontact[e]];
    std::sort(parts.begin(), parts.end());
    int best = parts[0];
    size_t best_run = 0;
    for (size_t s = 0; s < parts.size();) {
      size_t t = s;
      while (t < parts.size() && parts[t] == parts[s]) ++t;
      if (t - s > best_run) { // strictly more: ties stay with the smaller part
        best_run = t - s;
        best = parts[s];
      }
      s = t;
    }
    (*particle_part)[k] = best;
  }
  PetscFunctionReturn(0);
}

template PetscErrorCode assign_particles<std::int32_t>(const ContactGraph &, const std::vector<int> &,
                                                       PetscInt, const std::int32_t *, const int *,
                                                       std::vector<int> *);
template PetscErrorCode assign_particles<std::int64_t>(const ContactGraph &, const std::vector<int> &,
                                                       PetscInt, const std::int64_t *, const int *,
                                                       std::vector<int> *);

PetscErrorCode partition_quality(const ContactGraph &g, const std::vector<int> &contact_part,
                                 int nparts, PartitionQuality *q)
{
  PetscFunctionBeginUser;
  PetscCheck((PetscInt)contact_part.size() == g.n, PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ,
             "partition_quality: %d parts for %" PetscInt_FMT " contacts", (int)contact_part.size(), g.n);
  *q = PartitionQuality{};
  q->nparts = std::max(nparts, 1);
  q->n_contacts = g.n;
  q->part_weight.assign(q->nparts, 0.0);
  for (PetscInt c = 0; c < g.n; ++c) {
    const int p = contact_part[c];
    PetscCheck(p >= 0 && p < q->nparts, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE,
               "contact %" PetscInt_FMT " in part %d of %d", c, p, q->nparts);
    q->part_weight[p] += (double)g.vwgt[c];
  }
  for (PetscInt u = 0; u < g.n; ++u)
    for (PetscInt e = g.xadj[u]; e < g.xadj[u + 1]; ++e)
      if (u < g.adjncy[e] && contact_part[u] != contact_part[g.adjncy[e]]) q->edge_cut += g.adjwgt[e];
  // Exact p from the bodies (independent of the ring cap): a body whose contacts lie in
  // more than one part makes all of them boundary contacts.
  std::vector<char> boundary(g.n, 0);
  const PetscInt nb = (PetscInt)g.body.size();
  for (PetscInt b = 0; b < nb; ++b) {
    bool mixed = false;
    for (PetscInt e = g.bxadj[b] + 1; e < g.bxadj[b + 1] && !mixed; ++e)
      mixed = contact_part[g.bcontact[e]] != contact_part[g.bcontact[g.bxadj[b]]];
    if (mixed)
      for (PetscInt e = g.bxadj[b]; e < g.bxadj[b + 1]; ++e) boundary[g.bcontact[e]] = 1;
  }
  for (char f : boundary) q->n_boundary += f;
  q->boundary_fraction = g.n > 0 ? (double)q->n_boundary / (double)g.n : 0.0;
  double total = 0, mx = 0;
  for (double w : q->part_weight) {
    total += w;
    mx = std::max(mx, w);
    if (w == 0) ++q->empty_parts;
  }
  q->imbalance = total > 0 ? mx / (total / q->nparts) : 1.0;
  PetscFunctionReturn(0);
}

void partition_quality_particles(const std::vector<int> &particle_part, const int *previous,
                                 int nparts, PartitionQuality *q)
{
  nparts = std::max(nparts, 1);
  std::vector<double> cnt(nparts, 0.0);
  for (int p : particle_part)
    if (p >= 0 && p < nparts) cnt[p] += 1;
  const double mx = *std::max_element(cnt.begin(), cnt.end());
  q->particle_imbalance = particle_part.empty() ? 1.0 : mx / ((double)particle_part.size() / nparts);
  if (previous) {
    q->migrated = 0;
    for (size_t k = 0; k < particle_part.size(); ++k) q->migrated += particle_part[k] != previous[k];
  }
}

std::string PartitionQuality::str() const
{
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "%d parts: p = %.4f (%ld of %ld contacts), edge cut %ld, imbalance %.3f "
                "(particles %.3f), empty parts %ld, migrated %ld",
                nparts, boundary_fraction, (long)n_boundary, (long)n_contacts, (long)edge_cut,
                imbalance, particle_imbalance, (long)empty_parts, (long)migrated);
  return buf;
}

// ------------------------------------------------------------------------------------
// Partitioners.

PetscErrorCode partition_geometric(const Partitioner &p, const PartitionProblem &pb,
                                   const ContactGraphOptions &opt, PartitionResult *res)
{
  PetscFunctionBeginUser;
  PetscCheck(pb.n_particles == 0 || (pb.x && pb.y), PETSC_COMM_SELF, PETSC_ERR_ARG_NULL,
             "%s: particle positions are required", p.type());
  PetscCheck(pb.n_contacts == 0 || (pb.ci && pb.cj), PETSC_COMM_SELF, PETSC_ERR_ARG_NULL,
             "%s: contact bodies are required", p.type());
  res->particle_part.resize(pb.n_particles);
  for (PetscInt k = 0; k < pb.n_particles; ++k) res->particle_part[k] = p.owner(pb.x[k], pb.y[k]);
  res->contact_part.resize(pb.n_contacts);
  if (pb.cx && pb.cy) {
    for (PetscInt c = 0; c < pb.n_contacts; ++c) res->contact_part[c] = p.owner(pb.cx[c], pb.cy[c]);
  } else {
    // The part of the first body that is a listed particle.
    std::vector<std::pair<PetscInt, PetscInt>> byid;
    if (pb.gid) {
      byid.reserve(pb.n_particles);
      for (PetscInt k = 0; k < pb.n_particles; ++k) byid.emplace_back(pb.gid[k], k);
      std::sort(byid.begin(), byid.end());
    }
    auto find = [&](PetscInt id) -> int {
      if (id < 0) return -1;
      if (!pb.gid) return id < pb.n_particles ? res->particle_part[id] : -1;
      const auto it = std::lower_bound(byid.begin(), byid.end(), std::make_pair(id, (PetscInt)-1));
      return (it != byid.end() && it->first == id) ? res->particle_part[it->second] : -1;
    };
    for (PetscInt c = 0; c < pb.n_contacts; ++c) {
      int q = find(pb.ci[c]);
      if (q < 0) q = find(pb.cj[c]);
      res->contact_part[c] = std::max(q, 0);
    }
  }
  ContactGraph g;
  PetscCall(contact_graph_build(pb.n_contacts, pb.ci, pb.cj, pb.cweight, opt, &g));
  PetscCall(partition_quality(g, res->contact_part, pb.nparts, &res->quality));
  partition_quality_particles(res->particle_part, pb.previous, pb.nparts, &res->quality);
  PetscFunctionReturn(0);
}

namespace {
class GraphPartitioner : public Partitioner {
public:
  explicit GraphPartitioner(const char *type) : type_(type) {}
  const char *type() const override { return type_.c_str(); }
  PetscErrorCode partition(const PartitionProblem &pb, PartitionResult *res) override
  {
    PetscFunctionBeginUser;
    PetscCheck(pb.nparts >= 1, PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE, "nparts %d < 1", pb.nparts);
    PetscCheck(pb.n_contacts == 0 || (pb.ci && pb.cj), PETSC_COMM_SELF, PETSC_ERR_ARG_NULL,
               "%s: contact bodies are required", type());
    PetscCheck(pb.n_particles == 0 || pb.gid, PETSC_COMM_SELF, PETSC_ERR_ARG_NULL,
               "%s: particle ids are required", type());
    ContactGraph g;
    PetscCall(contact_graph_build(pb.n_contacts, pb.ci, pb.cj, pb.cweight, graph_options, &g));
    if (type_ == "metis") PetscCall(partition_graph_metis(g, pb.nparts, metis_options, &res->contact_part));
    else PetscCall(partition_graph_petsc(pb.comm, g, pb.nparts, type_, &res->contact_part));
    // Particles without contacts: keep their previous part, else the geometric owner.
    std::vector<int> fallback(pb.n_particles, 0);
    if (pb.previous) std::copy(pb.previous, pb.previous + pb.n_particles, fallback.begin());
    else if (pb.x && pb.y) {
      const OrbTree orb(pb.grid, pb.nparts);
      for (PetscInt k = 0; k < pb.n_particles; ++k) fallback[k] = orb.owner(pb.x[k], pb.y[k]);
    }
    PetscCall(assign_particles(g, res->contact_part, pb.n_particles, pb.gid, fallback.data(),
                               &res->particle_part));
    PetscCall(partition_quality(g, res->contact_part, pb.nparts, &res->quality));
    partition_quality_particles(res->particle_part, pb.previous, pb.nparts, &res->quality);
    PetscFunctionReturn(0);
  }

private:
  std::string type_;
};

struct Entry {
  std::string name, help;
  PartitionerCreateFn create;
};
std::vector<Entry> &registry()
{
  static std::vector<Entry> r = {
    {"orb", "hierarchical orthogonal recursive bisection on the cell grid, load balanced (thesis 9.4.2-9.4.3)",
     PartitionerCreate_Orb},
    {"metis", "METIS k-way on the contact graph; particles follow most of their contacts", PartitionerCreate_Metis},
    {"ptscotch", "PT-Scotch on the contact graph through PETSc MatPartitioning", PartitionerCreate_PTScotch},
    {"hierarch", "PETSc hierarchical MatPartitioning (ptscotch on both levels) of the contact graph",
     PartitionerCreate_Hierarch},
    {"strips", "slabs along the longest axis on the cell grid (equal area or equal count)", PartitionerCreate_Strips},
  };
  return r;
}
} // namespace

PetscErrorCode PartitionerCreate_Metis(std::unique_ptr<Partitioner> *p)
{
  PetscFunctionBeginUser;
  p->reset(new GraphPartitioner("metis"));
  PetscFunctionReturn(0);
}
PetscErrorCode PartitionerCreate_PTScotch(std::unique_ptr<Partitioner> *p)
{
  PetscFunctionBeginUser;
  p->reset(new GraphPartitioner(MATPARTITIONINGPTSCOTCH));
  PetscFunctionReturn(0);
}
PetscErrorCode PartitionerCreate_Hierarch(std::unique_ptr<Partitioner> *p)
{
  PetscFunctionBeginUser;
  p->reset(new GraphPartitioner(MATPARTITIONINGHIERARCH));
  PetscFunctionReturn(0);
}

PetscErrorCode partitioner_register(const std::string &name, PartitionerCreateFn create,
                                    const std::string &help)
{
  PetscFunctionBeginUser;
  PetscCheck(create, PETSC_COMM_SELF, PETSC_ERR_ARG_NULL, "partitioner %s: no constructor", name.c_str());
  for (Entry &e : registry())
    if (e.name == name) {
      e.create = create;
      e.help = help;
      PetscFunctionReturn(0);
    }
  registry().push_back({name, help, create});
  PetscFunctionReturn(0);
}

PetscErrorCode partitioner_create(const std::string &name, std::unique_ptr<Partitioner> *p)
{
  PetscFunctionBeginUser;
  for (const Entry &e : registry())
    if (e.name == name) {
      PetscCall(e.create(p));
      PetscFunctionReturn(0);
    }
  std::string known;
  for (const Entry &e : registry()) known += " " + e.name;
  SETERRQ(PETSC_COMM_SELF, PETSC_ERR_ARG_UNKNOWN_TYPE, "unknown partitioner %s (known:%s)", name.c_str(),
          known.c_str());
}

std::vector<std::string> partitioner_types()
{
  std::vector<std::string> v;
  for (const Entry &e : registry()) v.push_back(e.name);
  return v;
}

std::string partitioner_help()
{
  std::string s;
  for (const Entry &e : registry()) s += "  " + e.name + ": " + e.help + "\n";
  return s;
}

PetscErrorCode partitioner_function_list(PetscFunctionList *list)
{
  PetscFunctionBeginUser;
  for (const Entry &e : registry()) PetscCall(PetscFunctionListAdd(list, e.name.c_str(), e.create));
  PetscFunctionReturn(0);
}

} // namespace nscd
