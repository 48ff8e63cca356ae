// The time step (sim.hpp): detection, assembly, solve, semi-implicit Euler (thesis 4.1-4.2).
#include "nscd/sim/sim.hpp"

#include <algorithm>
#include <cmath>

namespace nscd {

PetscErrorCode RegisterEvents(StageEvents **ev)
{
  static StageEvents e;
  static bool done = false;
  PetscFunctionBeginUser;
  if (!done) {
    PetscClassId cid;
    PetscCall(PetscClassIdRegister("nscd", &cid));
    PetscCall(PetscLogEventRegister("CDDetect", cid, &e.detect));
    PetscCall(PetscLogEventRegister("CDDecompose", cid, &e.decompose));
    PetscCall(PetscLogEventRegister("CDAssemble", cid, &e.assemble));
    PetscCall(PetscLogEventRegister("CDSolve", cid, &e.solve));
    PetscCall(PetscLogEventRegister("CDIntegrate", cid, &e.integrate));
    PetscCall(PetscLogEventRegister("CDMeasure", cid, &e.measure));
    PetscCall(PetscLogEventRegister("CDOutput", cid, &e.output));
    PetscCall(PetscLogEventRegister("CDStoreImpulses", cid, &e.store));
    PetscCall(PetscLogEventRegister("CDDiagnostics", cid, &e.diagnostics));
    PetscCall(PetscLogEventRegister("CDLoadBalance", cid, &e.stepped));
    done = true;
  }
  *ev = &e;
  PetscFunctionReturn(0);
}

PetscErrorCode Simulation::setup()
{
  PetscFunctionBeginUser;
  PetscCall(RegisterEvents(&ev_));
  PetscCall(NcpInitializePackage());
  PetscFunctionReturn(0);
}

PetscErrorCode Simulation::detect_and_assemble()
{
  PetscFunctionBeginUser;
  if (!ev_) PetscCall(setup());
  double t0 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(ev_->detect, 0, 0, 0, 0));
  double loc[2] = {max_speed(scene), scene.p.max_radius()}, glob[2];
  PetscCallMPI(MPI_Allreduce(loc, glob, 2, MPI_DOUBLE, MPI_MAX, comm));
  const double vmax = glob[0];
  const double range = 2 * vmax * scene.dt + detect_opts.margin;
  const double cell = std::max(2 * scene.p.max_radius() + range, detect_opts.min_cell);
  // The detection's own check of the periodic length sees only this rank's disks: the
  // same check on global values, on every rank together (a rank stopping alone hangs the others).
  const double cell_global = std::max(2 * glob[1] + range, detect_opts.min_cell);
  if (scene.box.periodic_x && scene.box.Lx() < 2 * cell_global) {
    PetscInt n = scene.p.n_native, ntot = 0;
    PetscCallMPI(MPI_Allreduce(&n, &ntot, 1, MPIU_INT, MPI_SUM, comm));
    PetscCheck(ntot <= 1, comm, PETSC_ERR_ARG_OUTOFRANGE,
               "Periodic box length %g is shorter than two interaction ranges (%g): too few disks across the periodic direction", scene.box.Lx(),
               2 * cell_global);
  }
  DetectStats ds;
  if (decomposer) PetscCall(decomposer->detect(*this, range, cell, &ds));
  else {
    if (sort_interval > 0 && scene.step % sort_interval == 0) sort_particles_by_cell(scene, cell);
    PetscCall(detect_contacts(scene, contacts, detect_opts, range, &ds, &detect_ws, &candidates));
    if (detect_opts.warm_start) memory.recall(contacts);
  }
  PetscCall(PetscLogEventEnd(ev_->detect, 0, 0, 0, 0));
  double t1 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(ev_->assemble, 0, 0, 0, 0));
  PetscCall(problem.assemble(scene, contacts, comm));
  if (decomposer) PetscCall(decomposer->assembled(*this));
  PetscCall(PetscLogEventEnd(ev_->assemble, 0, 0, 0, 0));
  double t2 = MPI_Wtime();
  last.t_detect = t1 - t0;
  last.t_assemble = t2 - t1;
  PetscFunctionReturn(0);
}

PetscErrorCode Simulation::solve_only()
{
  PetscFunctionBeginUser;
  PetscCall(detect_and_assemble());
  double t0 = MPI_Wtime();
  PetscCall(PetscLogEventBegin(ev_->solve, 0, 0, 0, 0));
  SolverOptions o = solver;
  o.seed = solver.seed + 1000003ull * (std::uint64_t)scene.step;
  PetscCall(NcpSolve(problem, o, &last.solve));
  PetscCall(PetscLogEventEnd(ev_->solve, 0, 0, 0, 0));
  last.t_solve = MPI_Wtime() - t0;
  PetscCall(PetscLogEventBegin(ev_->store, 0, 0, 0, 0));
  memory.store(contacts);
  PetscCall(PetscLogEventEnd(ev_->store, 0, 0, 0, 0));
  PetscFunctionReturn(0);
}

PetscErrorCode Simulation::integrate()
{
  PetscFunctionBeginUser;
  problem.store_velocities(scene);
  Particles &p = scene.p;
  const double dt = scene.dt;
  for (PetscInt k = 0; k < p.size(); ++k) {
    if (p.inv_m[k] == 0) { p.vx[k] = p.vy[k] = 0; }
    p.x[k] = scene.box.wrap_x(p.x[k] + dt * p.vx[k]);
    p.y[k] += dt * p.vy[k];
    p.theta[k] += dt * p.w[k];
  }
  for (Wall &wl : scene.walls) wl.pos += dt * wl.v_normal;
  scene.time += dt;
  scene.step += 1;
  PetscFunctionReturn(0);
}

// Penetration after the step and Coulomb violation of the solution (owned contacts).
PetscErrorCode Simulation::diagnostics()
{
  PetscFunctionBeginUser;
  const Particles &p = scene.p;
  double pen = 0, coul = -PETSC_MAX_REAL;
  double act = 0;
  for (PetscInt k = 0; k < contacts.pp.n_owned; ++k) {
    const ContactRow &r = contacts.pp.row[k];
    const double dx = scene.box.dx(p.x[r.j], p.x[r.i]), dy = p.y[r.j] - p.y[r.i];
    pen = std::max(pen, p.r[r.i] + p.r[r.j] - std::sqrt(dx * dx + dy * dy));
    coul = std::max(coul, std::abs(r.rt) - scene.mat.mu_p * r.rn);
    if (r.rn > 0) act += 1;
  }
  for (PetscInt k = 0; k < contacts.pw.n_owned; ++k) {
    const ContactRow &r = contacts.pw.row[k];
    const Wall &wl = scene.walls[r.j];
    const double c = wl.axis == 1 ? p.y[r.i] : p.x[r.i];
    pen = std::max(pen, -(wl.side * (c - wl.pos) - p.r[r.i]));
    coul = std::max(coul, std::abs(r.rt) - wl.mu * r.rn);
    if (r.rn > 0) act += 1;
  }
  if (!scene.has_friction()) coul = 0;
  double l[3] = {pen, coul, 0}, g[3];
  PetscCallMPI(MPI_Allreduce(l, g, 2, MPI_DOUBLE, MPI_MAX, comm));
  double lc[2] = {(double)contacts.n_owned(), act}, gc[2];
  PetscCallMPI(MPI_Allreduce(lc, gc, 2, MPI_DOUBLE, MPI_SUM, comm));
  last.max_penetration = std::max(0.0, g[0]);
  last.max_coulomb = g[1] == -PETSC_MAX_REAL ? 0.0 : g[1];
  last.contacts = (PetscInt)gc[0];
  last.active = (PetscInt)gc[1];
  PetscFunctionReturn(0);
}

PetscErrorCode Simulation::step()
{
  PetscFunctionBeginUser;
  PetscCall(solve_only());
  // The status is global (one reduction of the error), so every rank takes the same branch.
  const bool hold = hold_on_divergence && last.solve.status == SolveStatus::Diverged;
  double t0 = MPI_Wtime();
  if (hold) {
    memory = ImpulseMemory();  // the garbage impulses must not warm-start anything
  } else {
    PetscCall(PetscLogEventBegin(ev_->integrate, 0, 0, 0, 0));
    PetscCall(integrate());
    PetscCall(PetscLogEventEnd(ev_->integrate, 0, 0, 0, 0));
  }
  last.t_integrate = MPI_Wtime() - t0;
  if (diagnose || last.solve.status == SolveStatus::Diverged) {
    PetscCall(PetscLogEventBegin(ev_->diagnostics, 0, 0, 0, 0));
    PetscCall(diagnostics());
    PetscCall(PetscLogEventEnd(ev_->diagnostics, 0, 0, 0, 0));
  } else {
    last.max_penetration = last.max_coulomb = NAN;
    last.contacts = last.active = -1;
  }
  last.step = scene.step;
  last.time = scene.time;
  time_detect += last.t_detect;
  time_assemble += last.t_assemble;
  time_solve += last.t_solve;
  time_integrate += last.t_integrate;
  time_sweeps += last.solve.time_sweeps;
  time_exchange += last.solve.time_exchange;
  contact_updates += last.solve.contact_updates;
  sweeps_total += last.solve.sweeps;
  sweeps_clip_total += last.solve.sweeps_clip;
  coarse_corrections_total += last.solve.coarse_corrections;
  islands_solves += last.solve.islands_on ? 1 : 0;
  islands_reused += last.solve.islands_reused ? 1 : 0;
  time_islands += last.solve.time_islands;
  settled_solves += last.solve.settled_on ? 1 : 0;
  settled_skipped += last.solve.settled_skipped;
  row_updates_full += last.solve.row_updates_full > 0 ? last.solve.row_updates_full : last.solve.contact_updates;
  steps_done += 1;
  if (last.solve.status == SolveStatus::Diverged) n_diverged += 1;
  if (decomposer) {
    PetscCall(PetscLogEventBegin(ev_->stepped, 0, 0, 0, 0));
    PetscCall(decomposer->stepped(*this));
    PetscCall(PetscLogEventEnd(ev_->stepped, 0, 0, 0, 0));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode Simulation::run(PetscInt nsteps)
{
  PetscFunctionBeginUser;
  for (PetscInt k = 0; k < nsteps; ++k) {
    PetscCall(step());
    if (hold_on_divergence && last.solve.status == SolveStatus::Diverged) break;
  }
  PetscFunctionReturn(0);
}

double Simulation::kinetic_energy() const
{
  const Particles &p = scene.p;
  double e = 0;
  for (PetscInt k = 0; k < p.n_native; ++k)
    if (p.inv_m[k] > 0) e += 0.5 * p.m[k] * (p.vx[k] * p.vx[k] + p.vy[k] * p.vy[k]) + 0.5 * p.I[k] * p.w[k] * p.w[k];
  double g = 0;
  MPI_Allreduce(&e, &g, 1, MPI_DOUBLE, MPI_SUM, comm);
  return g;
}

} // namespace nscd
