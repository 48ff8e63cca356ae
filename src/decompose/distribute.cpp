// The distributed step (distribute.hpp, thesis 9.4.1-9.4.3): setup, the per-step driver
// (migration, ghosts, detection with ownership, contact SF, warm start, statistics) and the
// options. The parts it calls live beside it (distributed_impl.hpp).
#include "nscd/base/options.hpp"
#include "distributed_impl.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace nscd {

using namespace decompose_impl;

namespace {

PetscErrorCode decompose_events(DecomposeEvents **ev)
{
  static DecomposeEvents e;
  static bool done = false;
  PetscFunctionBeginUser;
  if (!done) {
    PetscClassId cid;
    PetscCall(PetscClassIdRegister("nscd-decompose", &cid));
    PetscCall(PetscLogEventRegister("CDDMigrate", cid, &e.migrate));
    PetscCall(PetscLogEventRegister("CDDGhosts", cid, &e.ghosts));
    PetscCall(PetscLogEventRegister("CDDDetect", cid, &e.detect));
    PetscCall(PetscLogEventRegister("CDDClassify", cid, &e.classify));
    PetscCall(PetscLogEventRegister("CDDContactSF", cid, &e.csf));
    PetscCall(PetscLogEventRegister("CDDWarmStart", cid, &e.warm));
    done = true;
  }
  *ev = &e;
  PetscFunctionReturn(0);
}

} // namespace

Distributed::Impl::~Impl()
{
  PetscBool fin = PETSC_FALSE;
  PetscFinalized(&fin);
  if (fin) return;
  if (psf) PetscSFDestroy(&psf);
  if (csf) PetscSFDestroy(&csf);
  if (unit2 != MPI_DATATYPE_NULL) MPI_Type_free(&unit2);
  if (unit3 != MPI_DATATYPE_NULL) MPI_Type_free(&unit3);
}

Distributed::Distributed() : impl_(new Impl(*this)) {}
Distributed::~Distributed() = default;

PetscErrorCode Distributed::setup(Simulation &sim, const DecomposeOptions &o, const std::vector<unsigned char> *state)
{
  PetscFunctionBeginUser;
  Impl &I = *impl_;
  opt_ = o;
  I.comm = sim.comm;
  PetscCallMPI(MPI_Comm_rank(I.comm, &I.rank));
  PetscCallMPI(MPI_Comm_size(I.comm, &I.size));
  PetscCall(RegisterEvents(&I.ev));
  PetscCall(decompose_events(&I.dev));
  PetscCall(partitioner_create(o.type, &part_));
  I.geometric = part_->geometric();
  I.orb = dynamic_cast<OrbPartitioner *>(part_.get());
  I.strips = dynamic_cast<StripsPartitioner *>(part_.get());
  PetscCheck(!I.geometric || I.orb || I.strips, I.comm, PETSC_ERR_SUP, "Geometric partitioner %s has no domain rectangles", o.type.c_str());
  if (I.orb) I.orb->relax = o.lb_relax;
  if (I.strips) I.strips->by_count = o.strips_by_count;
  if (I.unit2 == MPI_DATATYPE_NULL) {
    PetscCallMPI(MPI_Type_contiguous(2, MPI_DOUBLE, &I.unit2));
    PetscCallMPI(MPI_Type_commit(&I.unit2));
    PetscCallMPI(MPI_Type_contiguous(3, MPI_DOUBLE, &I.unit3));
    PetscCallMPI(MPI_Type_commit(&I.unit3));
  }
  stats_ = DecomposeStats();
  Scene &s = sim.scene;
  Particles &p = s.p;
  // Whole scene on every rank, or each rank's share?
  PetscInt nn = p.n_native, lo_hi[2] = {nn, -nn}, g[2], sum = 0;
  PetscCallMPI(MPI_Allreduce(lo_hi, g, 2, MPIU_INT, MPI_MIN, I.comm));
  PetscCallMPI(MPI_Allreduce(&nn, &sum, 1, MPIU_INT, MPI_SUM, I.comm));
  const bool replicated = g[0] == s.n_global && -g[1] == s.n_global;
  PetscCheck(replicated || sum == s.n_global, I.comm, PETSC_ERR_ARG_WRONG,
             "Distributed setup: the ranks hold %" PetscInt_FMT " natives in all, the scene has %" PetscInt_FMT, sum, s.n_global);
  p.resize(p.n_native);
  sim.contacts.clear();
  double rl = p.max_radius(), vl = max_speed(s), rv[2] = {rl, vl}, rg[2];
  PetscCallMPI(MPI_Allreduce(rv, rg, 2, MPI_DOUBLE, MPI_MAX, I.comm));
  I.rmax = rg[0];
  const double range = 2 * rg[1] * s.dt + sim.detect_opts.margin;
  I.width = std::max(o.width_factor * I.rmax, 2 * I.rmax + range);
  if (state) {
    PetscCall(I.restore_state(*state, o, p.n_native, replicated));
    sim.decomposer = this;
    sim.problem.exchanger = this;
    PetscFunctionReturn(0);
  }
  bool changed = false;
  PetscCall(I.update_grid(s, true, &changed));
  // Initial owners: the geometric partition (graph types start from the equal-area ORB).
  std::vector<int> dest(p.n_native);
  if (I.geometric) {
    PetscCall(I.geometric_partition(s));
    for (PetscInt k = 0; k < p.n_native; ++k) dest[k] = part_->owner(p.x[k], p.y[k]);
  } else {
    const OrbTree t(grid_, I.size);
    for (PetscInt k = 0; k < p.n_native; ++k) dest[k] = t.owner(p.x[k], p.y[k]);
  }
  if (replicated) {
    PetscInt keep = 0;
    for (PetscInt k = 0; k < p.n_native; ++k)
      if (dest[k] == I.rank) {
        if (keep != k) p.copy(keep, p, k);
        ++keep;
      }
    p.resize(keep);
    p.n_native = keep;
  } else {
    PetscInt moved;
    PetscCall(I.migrate(sim, dest, &moved));
  }
  if (!I.geometric) {
    // One detection with the ORB owners, then the graph partition of its contacts.
    std::vector<std::pair<PetscInt, int>> gd;
    PetscCall(I.dests_directory(s, gd));
    PetscCall(I.make_ghosts(s, gd));
    PetscCall(I.detect_owned(sim, range, nullptr));
    PetscCall(I.repartition(sim));
    stats_.n_repartition = 0;
    p.resize(p.n_native);
    I.ghost_owner.clear();
    sim.contacts.clear();
    PetscInt moved;
    PetscCall(I.migrate(sim, I.pending_dest, &moved));
    I.pending_dest.clear();
  }
  sim.decomposer = this;
  sim.problem.exchanger = this;
  PetscFunctionReturn(0);
}

PetscErrorCode Distributed::detect(Simulation &sim, double range, double cell, DetectStats *ds)
{
  PetscFunctionBeginUser;
  Impl &I = *impl_;
  PetscCheck(I.comm != MPI_COMM_NULL, sim.comm, PETSC_ERR_ARG_WRONGSTATE, "Distributed::detect before setup");
  const double t0 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(I.ev->decompose, 0, 0, 0, 0));
  Scene &s = sim.scene;
  Particles &p = s.p;
  DecomposeStats &st = stats_;
  st.step = s.step;
  st.rebalanced = st.repartitioned = PETSC_FALSE;
  // Walls are replicated: keep them bit-identical on all ranks.
  if (I.size > 1 && !s.walls.empty()) {
    std::vector<double> wv(2 * s.walls.size());
    for (size_t k = 0; k < s.walls.size(); ++k) { wv[2 * k] = s.walls[k].pos; wv[2 * k + 1] = s.walls[k].v_normal; }
    PetscCallMPI(MPI_Bcast(wv.data(), (int)wv.size(), MPI_DOUBLE, 0, I.comm));
    for (size_t k = 0; k < s.walls.size(); ++k) { s.walls[k].pos = wv[2 * k]; s.walls[k].v_normal = wv[2 * k + 1]; }
  }
  // Drop the ghosts of the last step.
  p.resize(p.n_native);
  I.ghost_owner.clear();
  I.width = std::max(opt_.width_factor * I.rmax, 2 * I.rmax + range);
  bool regrid = false;
  PetscCall(I.update_grid(s, false, &regrid));
  if (regrid && I.geometric) PetscCall(I.geometric_partition(s));
  // Migration: new geometric owners, or the pending graph partition.
  PetscCall(PetscLogEventBegin(I.dev->migrate, 0, 0, 0, 0));
  std::vector<int> dest(p.n_native, I.rank);
  if (I.geometric)
    for (PetscInt k = 0; k < p.n_native; ++k) dest[k] = part_->owner(p.x[k], p.y[k]);
  else if ((PetscInt)I.pending_dest.size() == p.n_native) dest = I.pending_dest;
  I.pending_dest.clear();
  PetscCall(I.migrate(sim, dest, &st.migrated));
  if (sim.sort_interval > 0 && s.step % sim.sort_interval == 0) sort_particles_by_cell(s, cell);
  PetscCall(PetscLogEventEnd(I.dev->migrate, 0, 0, 0, 0));
  // Ghosts.
  PetscCall(PetscLogEventBegin(I.dev->ghosts, 0, 0, 0, 0));
  std::vector<std::pair<PetscInt, int>> gd;
  if (I.geometric) I.dests_geometric(s, gd);
  else PetscCall(I.dests_directory(s, gd));
  PetscCall(I.make_ghosts(s, gd));
  PetscCall(PetscLogEventEnd(I.dev->ghosts, 0, 0, 0, 0));
  // Detection among natives and ghosts, ownership, order.
  const double tc0 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(I.dev->detect, 0, 0, 0, 0));
  PetscCall(I.detect_owned(sim, range, ds));
  PetscCall(PetscLogEventEnd(I.dev->detect, 0, 0, 0, 0));
  PetscCall(PetscLogEventBegin(I.dev->classify, 0, 0, 0, 0));
  PetscInt nb = 0;
  PetscCall(I.count_boundary(sim, &nb));
  PetscCall(PetscLogEventEnd(I.dev->classify, 0, 0, 0, 0));
  I.t_compute = MPI_Wtime() - tc0;
  I.cu = s.has_rolling() ? 3 : 2;
  PetscCall(PetscLogEventBegin(I.dev->csf, 0, 0, 0, 0));
  PetscCall(I.build_contact_sf(sim));
  PetscCall(PetscLogEventEnd(I.dev->csf, 0, 0, 0, 0));
  // Warm start: own memory for the owned rows, the owners' values for the foreign rows.
  PetscCall(PetscLogEventBegin(I.dev->warm, 0, 0, 0, 0));
  ContactList &pp = sim.contacts.pp;
  if (sim.detect_opts.warm_start) sim.memory.recall(sim.contacts);
  else
    for (ContactList *L : {&sim.contacts.pp, &sim.contacts.pw})
      for (ContactRow &r : L->row) r.rn = r.rt = 0;
  if (s.has_rolling()) pp.tr.resize(pp.size(), 0.0);
  PetscCall(I.bcast_contacts(pp, nullptr, false));
  PetscCall(PetscLogEventEnd(I.dev->warm, 0, 0, 0, 0));
  // Statistics.
  {
    const PetscInt own = sim.contacts.n_owned(), nf = pp.size() - pp.n_owned;
    const PetscInt ng = (PetscInt)I.ghost_owner.size();
    PetscInt l[5] = {own, nf, nb, ng, p.n_native}, gs[5];
    PetscCallMPI(MPI_Allreduce(l, gs, 5, MPIU_INT, MPI_SUM, I.comm));
    PetscInt mx[3] = {own, p.n_native, -p.n_native}, gm[3];
    PetscCallMPI(MPI_Allreduce(mx, gm, 3, MPIU_INT, MPI_MAX, I.comm));
    st.owned = gs[0];
    st.foreign = gs[1];
    st.boundary = gs[2];
    st.ghosts = gs[3];
    st.natives_max = gm[1];
    st.natives_min = -gm[2];
    st.boundary_fraction = st.owned > 0 ? (double)st.boundary / (double)st.owned : 0.0;
    st.contact_imbalance = st.owned > 0 ? (double)gm[0] / ((double)st.owned / I.size) : 1.0;
    st.bytes_per_sweep = (double)st.foreign * 8.0 * I.cu + (double)st.ghosts * 24.0;
    st.range = range;
    st.width = I.width;
    if (!I.geometric && I.p0 < 0) I.p0 = st.boundary_fraction;
  }
  PetscCall(PetscLogEventEnd(I.ev->decompose, 0, 0, 0, 0));
  st.time = MPI_Wtime() - t0;
  PetscFunctionReturn(0);
}

PetscErrorCode Distributed::assembled(Simulation &sim)
{
  PetscFunctionBeginUser;
  PetscCall(impl_->bcast_ghosts(sim.problem));
  PetscFunctionReturn(0);
}

void Distributed::neighbor_ranks(std::vector<int> *ranks) const
{
  ranks->assign(impl_->ghost_owner.begin(), impl_->ghost_owner.end());
  ranks->insert(ranks->end(), impl_->foreign_owner.begin(), impl_->foreign_owner.end());
  std::sort(ranks->begin(), ranks->end());
  ranks->erase(std::unique(ranks->begin(), ranks->end()), ranks->end());
}


std::string Distributed::describe() const
{
  std::ostringstream os;
  os << "decomposition " << opt_.type << " on " << impl_->size << " ranks, boundary width " << impl_->width
     << ", grid " << grid_.ncx << " x " << grid_.ncy << "\n";
  if (part_) {
    if (impl_->geometric) os << part_->describe();
    else os << "  last graph partition: " << impl_->quality.str() << "\n";
  }
  return os.str();
}

bool Distributed::reproducible() const
{
  const Impl &I = *impl_;
  const bool timed = I.orb && I.size > 1 && opt_.lb_threshold >= 0 && opt_.lb_interval > 0 && !opt_.lb_by_contacts;
  return !timed;
}

PetscErrorCode Distributed::gather_ids(const Simulation &sim, std::vector<PetscInt> *ids) const
{
  PetscFunctionBeginUser;
  std::vector<PetscInt> mine(sim.scene.p.gid.begin(), sim.scene.p.gid.begin() + sim.scene.p.n_native);
  PetscCall(allgatherv(impl_->comm, mine, ids, nullptr));
  std::sort(ids->begin(), ids->end());
  PetscFunctionReturn(0);
}

PetscErrorCode DistributedSetup(Simulation &sim, const DecomposeOptions &opt, std::unique_ptr<Distributed> *d,
                                const std::vector<unsigned char> *state)
{
  PetscFunctionBeginUser;
  d->reset(new Distributed);
  PetscCall((*d)->setup(sim, opt, state));
  PetscFunctionReturn(0);
}

PetscErrorCode DecomposeOptionsFromCommandLine(DecomposeOptions *o)
{
  PetscFunctionBeginUser;
  PetscFunctionList list = nullptr;
  PetscCall(partitioner_function_list(&list));
  char type[64];
  PetscBool set;
  PetscCall(PetscStrncpy(type, o->type.c_str(), sizeof(type)));
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Domain decomposition options", "Distributed");
  PetscCall(PetscOptionsFList("-cd_partition_type", "Partitioner", "DistributedSetup", list, type, type, sizeof(type), &set));
  PetscCall(NscdOptionsReal("-cd_boundary_width", "Boundary width over r_max (thesis Eq. 9.4: 2.2)", "DistributedSetup", o->width_factor, &o->width_factor, &set));
  PetscCall(NscdOptionsReal("-cd_lb_threshold", "ORB load balancing threshold sigma_T* (Eq. 9.5; < 0: off). On measured times (the default) runs on several ranks are not bitwise reproducible; -cd_lb_by_contacts or < 0 makes them so", "DistributedSetup", o->lb_threshold, &o->lb_threshold, &set));
  PetscCall(NscdOptionsReal("-cd_lb_relax", "Fraction of the way to the balanced cut moved per balance (1: thesis)", "DistributedSetup", o->lb_relax, &o->lb_relax, &set));
  PetscCall(PetscOptionsBool("-cd_lb_by_contacts", "Balance the owned contact count instead of the measured time", "DistributedSetup", o->lb_by_contacts, &o->lb_by_contacts, &set));
  PetscCall(NscdOptionsInt("-cd_lb_interval", "Steps between load-balance tests", "DistributedSetup", o->lb_interval, &o->lb_interval, &set));
  PetscCall(NscdOptionsReal("-cd_repartition_imbalance", "Graph types: repartition when max/mean owned contacts exceeds this", "DistributedSetup", o->repartition_imbalance, &o->repartition_imbalance, &set));
  PetscCall(NscdOptionsReal("-cd_repartition_drift", "Graph types: repartition when p grew by this fraction since the last partition", "DistributedSetup", o->repartition_drift, &o->repartition_drift, &set));
  PetscCall(NscdOptionsInt("-cd_repartition_interval", "Graph types: steps between repartition tests (0: never)", "DistributedSetup", o->repartition_interval, &o->repartition_interval, &set));
  PetscCall(PetscOptionsBool("-cd_strips_by_count", "Strips with equal particle counts instead of equal areas", "DistributedSetup", o->strips_by_count, &o->strips_by_count, &set));
  PetscCall(PetscOptionsBool("-cd_contact_position_strict", "orb/strips: contacts strictly by position, even to a rank owning neither body (thesis 9.4.1)", "DistributedSetup", o->strict_position, &o->strict_position, &set));
  PetscOptionsEnd();
  PetscCall(PetscFunctionListDestroy(&list));
  o->type = type;
  PetscCheck(o->width_factor >= 2.0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_boundary_width %g must be >= 2", o->width_factor);
  PetscCheck(o->lb_relax > 0 && o->lb_relax <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_lb_relax %g must lie in (0, 1]", o->lb_relax);
  PetscCheck(o->lb_interval >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_lb_interval must be >= 1");
  PetscCheck(o->repartition_imbalance >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_repartition_imbalance %g must be >= 1", o->repartition_imbalance);
  PetscCheck(o->repartition_drift >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_repartition_drift %g must be >= 0", o->repartition_drift);
  PetscCheck(o->repartition_interval >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_repartition_interval must be >= 0");
  PetscFunctionReturn(0);
}

PetscErrorCode DecomposeOptionsView(const DecomposeOptions &o)
{
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                        "  partition %s boundary_width %g r_max lb_threshold %g lb_relax %g lb_interval %" PetscInt_FMT
                        " repartition_imbalance %g repartition_drift %g repartition_interval %" PetscInt_FMT "\n",
                        o.type.c_str(), o.width_factor, o.lb_threshold, o.lb_relax, o.lb_interval, o.repartition_imbalance,
                        o.repartition_drift, o.repartition_interval));
  PetscFunctionReturn(0);
}

} // namespace nscd
