static const char help[] =
  "nscd-sim: contact dynamics of rigid frictional disks (thesis ch. 4, 5, 9).\n"
  "\n"
  "Sample runs:\n"
  "  nscd-sim -cd_scene chain -cd_n 64 -cd_steps 1 -cd_convergence natural -cd_tol 1e-10\n"
  "  nscd-sim -cd_scene shear -cd_n 511 -cd_steps 4000 -cd_output out/shear -cd_summary out/s.json\n"
  "  mpiexec -n 2 nscd-sim -cd_scene packing -cd_n 2000 -cd_from_scratch -log_view\n"
  "\n"
  "Every parameter is a PETSc option under -cd_ (-help lists them with defaults).\n";

// Description: builds a scene from the registry, steps it (detect, assemble, solve,
// integrate; each a PetscLogEvent) and hands every step to the recorders that the options
// set up, as PETSc's TSMonitorSetFromOptions does: the FCLIB export (-cd_export), the
// measurements of thesis 5.4 (-cd_measure_every), the HDF5/XDMF snapshots (-cd_output),
// the per-step CSV (-cd_csv, its columns from one table) and the progress lines (unless
// -cd_quiet); at the end the JSON summary with the time averages over the steady state (5.5).
//   1. Initialize PETSc/MPI and read the options; print the options in effect.
//   2. Build (or restart) the scene and distribute it.
//   3. Set up the recorders; step, handing every step to them.
//   4. Write the summary; exit non-zero on a diverged solve when asked to.
#include "nscd/base/options.hpp"
#include "nscd/base/version.hpp"
#include "nscd/io/io.hpp"
#include "nscd/measure/measure.hpp"
#include "nscd/app/app.hpp"
#include "nscd/app/virtual_run.hpp"
#include "nscd/decompose/distribute.hpp"
#include "nscd/io/export.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/sim/sim.hpp"

#include <petscsys.h>

#include <algorithm>
#include <memory>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

using namespace nscd;

namespace {

struct RunOptions {
  PetscInt steps = 100;
  char output[PETSC_MAX_PATH_LEN] = "";
  PetscInt output_every = 0;  // 0: first and last step only
  char summary[PETSC_MAX_PATH_LEN] = "";
  char csv[PETSC_MAX_PATH_LEN] = "";
  char load[PETSC_MAX_PATH_LEN] = "";
  PetscInt measure_every = 10;
  PetscBool measure_every_set = PETSC_FALSE;
  char measure[16] = "auto";     // -cd_measure auto|all|none
  double stripe_dy = 1.0;
  double steady_fraction = 0.5;  // -cd_steady fraction: averages use the last (1 - f) of the steps
  char steady[16] = "auto";      // auto: detect the steady state; fraction: -cd_steady_fraction
  PetscInt steady_windows = 10;  // windows of the steady-state detector
  double bulk_margin = 10;       // the bulk h < y < Ly - h (thesis: h = 10)
  PetscInt average_chunk = 10;   // samples per stored chunk of the profile averages
  double velocity_ramp = 0;      // time over which the wall speeds go linearly to their targets
  PetscBool from_scratch = PETSC_FALSE;
  PetscBool error_if_not_converged = PETSC_FALSE;
  PetscBool quiet = PETSC_FALSE;
  char export_file[PETSC_MAX_PATH_LEN] = "";
  PetscInt export_step = -1;  // -1: the last step
  PetscInt virtual_ranks = 0;  // > 0: the next step's force calculation on that many virtual ranks
};

PetscErrorCode ReadRunOptions(RunOptions *o, Simulation *sim)
{
  PetscBool set;
  PetscFunctionBeginUser;
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Run options", "nscd-sim");
  PetscCall(NscdOptionsInt("-cd_steps", "Time steps to run", "", o->steps, &o->steps, &set));
  PetscCall(PetscOptionsString("-cd_output", "Base path of the HDF5 (.h5) and XDMF (.xdmf) snapshots", "", o->output, o->output, sizeof(o->output), &set));
  PetscCall(NscdOptionsInt("-cd_output_every", "Steps between snapshots (0: first and last)", "", o->output_every, &o->output_every, &set));
  PetscCall(PetscOptionsString("-cd_summary", "JSON summary file", "", o->summary, o->summary, sizeof(o->summary), &set));
  PetscCall(PetscOptionsString("-cd_csv", "Per-step CSV (default: <output>.csv when -cd_output is set)", "", o->csv, o->csv, sizeof(o->csv), &set));
  PetscCall(PetscOptionsString("-cd_load", "Restart from the last snapshot of this HDF5 file (scene options still set the material; walls from the file unless -cd_mu_wall/-cd_wall_mass/-cd_velocity are given)", "", o->load, o->load, sizeof(o->load), &set));
  PetscCall(NscdOptionsInt("-cd_measure_every", "Steps between measurements (stress, mu_eff, profiles)", "", o->measure_every, &o->measure_every, &o->measure_every_set));
  PetscCall(PetscOptionsString("-cd_measure", "The measurements of thesis 5.4 (stripe profiles, mu_eff, nu, I, wall forces, Z, f(phi); the CSV's measurement columns and the summary's time averages): all, none, or auto (all when the scene is sheared, i.e. a wall moves along itself, or -cd_measure_every is given; none otherwise)", "", o->measure, o->measure, sizeof(o->measure), &set));
  PetscCall(NscdOptionsReal("-cd_stripe_dy", "Height of the measurement stripes", "", o->stripe_dy, &o->stripe_dy, &set));
  PetscBool steady_set = PETSC_FALSE;
  PetscCall(PetscOptionsString("-cd_steady", "Start of the time averages: auto (the measured steady state: no drift or trend of nu, mu_eff and I_bulk over successive windows within their error, and a steady part of at least 100 of their autocorrelation times) or fraction (after -cd_steady_fraction of the steps; the default when only -cd_steady_fraction is given)", "", o->steady, o->steady, sizeof(o->steady), &steady_set));
  PetscCall(NscdOptionsReal("-cd_steady_fraction", "With -cd_steady fraction: fraction of the run before time averages start", "", o->steady_fraction, &o->steady_fraction, &set));
  if (set && !steady_set) PetscCall(PetscStrncpy(o->steady, "fraction", sizeof(o->steady)));  // today's recipes keep their rule
  PetscCall(NscdOptionsInt("-cd_steady_windows", "Windows of the steady-state detector (-cd_steady auto)", "", o->steady_windows, &o->steady_windows, &set));
  PetscCall(NscdOptionsReal("-cd_bulk_margin", "Bulk h < y < Ly - h of mu_eff (5.6) and of I = gamma_dot sqrt(m/P) (m: the largest disk's mass; thesis h = 10, clipped to Ly/3); the boundary layers within h of the walls give I_boundary", "", o->bulk_margin, &o->bulk_margin, &set));
  PetscCall(NscdOptionsReal("-cd_velocity_ramp", "Time T over which the wall speeds rise linearly to -cd_velocity (from the file's speeds with -cd_load, else from rest; 0: at once)", "", o->velocity_ramp, &o->velocity_ramp, &set));
  PetscCall(NscdOptionsInt("-cd_average_chunk", "Samples summed per stored chunk of the profile averages (memory; error blocks are whole chunks)", "", o->average_chunk, &o->average_chunk, &set));
  PetscCall(PetscOptionsBool("-cd_from_scratch", "Forget the impulses before every solve (forces from scratch)", "", o->from_scratch, &o->from_scratch, &set));
  PetscCall(PetscOptionsBool("-cd_error_if_not_converged", "Exit non-zero when a solve diverges or hits the sweep cap", "", o->error_if_not_converged, &o->error_if_not_converged, &set));
  PetscCall(PetscOptionsBool("-cd_quiet", "Print only the summary", "", o->quiet, &o->quiet, &set));
  PetscCall(PetscOptionsString("-cd_export", "Write the NCP of one step (W, q, mu and the solution) as an FCLIB HDF5 file", "", o->export_file, o->export_file, sizeof(o->export_file), &set));
  PetscCall(NscdOptionsInt("-cd_export_step", "Step whose NCP -cd_export writes (-1: the last)", "", o->export_step, &o->export_step, &set));
  PetscCall(NscdOptionsInt("-cd_virtual_ranks", "Instead of the run: the next step's force calculation on N exact virtual ranks in this one process (same partition, sweeps and impulses as mpiexec -n N bit for bit; nlgs or colored, orb|strips|metis), with per-domain rows and traffic in the JSON summary", "", o->virtual_ranks, &o->virtual_ranks, &set));
  PetscCall(NscdOptionsInt("-cd_sort_interval", "Steps between spatial re-sorts of the particles (0: never)", "", sim->sort_interval, &sim->sort_interval, &set));
  PetscCall(NscdOptionsReal("-cd_contact_margin", "Gap below which a pair is a contact, added to 2 v_max dt", "", sim->detect_opts.margin, &sim->detect_opts.margin, &set));
  PetscBool strict = PETSC_FALSE;
  PetscCall(PetscOptionsBool("-cd_options_strict", "Unused -cd_ options are an error (default: a warning each)", "", strict, &strict, &set));
  PetscOptionsEnd();
  PetscCheck(sim->detect_opts.margin >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_contact_margin must be >= 0");
  PetscCall(DetectOptionsFromCommandLine(&sim->detect_opts));
  PetscCheck(o->virtual_ranks >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_virtual_ranks %" PetscInt_FMT " must be >= 0", o->virtual_ranks);
  PetscCheck(o->steps >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_steps %" PetscInt_FMT " must be >= 0", o->steps);
  PetscCheck(o->output_every >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_output_every must be >= 0");
  PetscCheck(o->measure_every >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_measure_every must be >= 1");
  PetscCheck(!std::strcmp(o->measure, "auto") || !std::strcmp(o->measure, "all") || !std::strcmp(o->measure, "none"), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_measure %s: auto, all or none", o->measure);
  PetscCheck(o->stripe_dy > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_stripe_dy must be positive");
  PetscCheck(o->steady_fraction >= 0 && o->steady_fraction < 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_steady_fraction must lie in [0, 1)");
  PetscCheck(!std::strcmp(o->steady, "auto") || !std::strcmp(o->steady, "fraction"), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_steady %s: auto or fraction", o->steady);
  PetscCheck(o->steady_windows >= 3, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_steady_windows must be >= 3");
  PetscCheck(o->bulk_margin >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_bulk_margin must be >= 0");
  PetscCheck(o->velocity_ramp >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_velocity_ramp must be >= 0");
  PetscCheck(o->average_chunk >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_average_chunk must be >= 1");
  if (!o->csv[0] && o->output[0]) PetscCall(PetscSNPrintf(o->csv, sizeof(o->csv), "%s.csv", o->output));
  PetscFunctionReturn(0);
}

// One estimate as JSON members: key (the mean), key_error, and its statistics in *stats.
void add_estimate(JsonWriter &m, JsonWriter &stats, const std::string &key, const Estimate &e)
{
  m.add(key, e.mean).add(key + "_error", e.error);
  JsonWriter d;
  d.add("samples", (long long)e.samples).add("tau", e.tau).add("block", (long long)e.block)
    .add("blocks", (long long)e.blocks).add("few_blocks", e.few_blocks);
  stats.add(key, d);
}

void add_profile(JsonWriter &m, const std::string &key, const std::vector<Estimate> &v)
{
  std::vector<double> mean, err;
  for (const Estimate &e : v) { mean.push_back(e.mean); err.push_back(e.error); }
  m.add(key, mean).add(key + "_error", err);
}

// -cd_velocity_ramp: the wall speeds go linearly from v_from (at t0) to v_to (at t0 + T).
struct WallRamp {
  std::vector<double> v_from, v_to;
  double t0 = 0, T = 0;
  void apply(Scene &s, double t) const
  {
    const double f = std::min(1.0, std::max(0.0, (t - t0) / T));
    for (size_t w = 0; w < v_to.size(); ++w) s.walls[w].v_tangent = v_from[w] + f * (v_to[w] - v_from[w]);
  }
};

// What one step measured (MeasureRecorder); NaN when the step was not measured.
struct StepMeasures {
  double mu_s = NAN, mu_w = NAN, nu = NAN, I_bulk = NAN, I_bound = NAN, wall_ft = NAN, wall_fn = NAN;
};

// The state of a run that the recorders read (and a few of them write).
struct RunState {
  Simulation &sim;
  const RunOptions &ro;
  int size = 1;                     // ranks
  Distributed *dist = nullptr;      // several ranks only
  StageEvents *ev = nullptr;
  PetscInt k = 0;                   // the step of this run just done (0-based)
  StepMeasures m;                   // this step's measurements
  double t_output = 0, t_measure = 0; // seconds in the snapshots and the measurements so far
  bool measuring = true;            // -cd_measure: the measurements are taken (decided at set-up)
  // Set up with the scene: the compression that prepared it, the inertial number's mass
  // (thesis Eq. 3.3: the largest disk) and the bulk margin h (clipped to Ly / 3 in a thin
  // cell), decided once from the start.
  bool prep_capped = false;
  PetscInt prep_steps_done = 0;
  double m_largest = 0, bulk_h = 0, t_run_start = 0;
  // The end of the run.
  PetscInt not_converged = 0, diverged_at = -1;
  double time_total = 0;

  RunState(Simulation &s, const RunOptions &o) : sim(s), ro(o) {}
  bool last_step() const { return k + 1 == ro.steps; }
  const DecomposeStats &decomposition() const
  {
    static const DecomposeStats none;
    return dist ? dist->stats() : none;
  }
};

// A recorder of the run (PETSc's TSMonitor): solved() after every solve, a diverged one
// included; step() after every step the run keeps; finish() once after the last step.
class Recorder {
public:
  virtual ~Recorder() = default;
  virtual PetscErrorCode solved(RunState &) { return 0; }
  virtual PetscErrorCode step(RunState &) { return 0; }
  virtual PetscErrorCode finish(RunState &) { return 0; }
};

// -cd_export: the NCP of one step as an FCLIB file.
class ExportRecorder : public Recorder {
public:
  PetscErrorCode solved(RunState &run) override
  {
    PetscFunctionBeginUser;
    const RunOptions &ro = run.ro;
    Simulation &sim = run.sim;
    if (ro.export_step == sim.scene.step || (ro.export_step < 0 && run.last_step())) {
      char title[128];
      PetscCall(PetscSNPrintf(title, sizeof(title), "nscd %s step %" PetscInt_FMT, sim.scene.name.c_str(), sim.scene.step));
      PetscCall(NcpExportFclib(sim.problem, ro.export_file, title));
      if (!ro.quiet) PetscCall(PetscPrintf(PETSC_COMM_WORLD, "exported the NCP of step %" PetscInt_FMT " to %s\n", sim.scene.step, ro.export_file));
    }
    PetscFunctionReturn(0);
  }
};

// -cd_measure_every: the measurements of thesis 5.4 (stripe profiles, mu_eff, solid
// fraction, inertial numbers, wall forces) into RunState::m, and from the start of the
// averages on (-cd_steady) into the time averages of the summary.
class MeasureRecorder : public Recorder {
public:
  explicit MeasureRecorder(const RunOptions &ro)
      : avg_((int)ro.average_chunk), steady_auto_(!std::strcmp(ro.steady, "auto")),
        // -cd_steady fraction: samples from this step on; auto: every sample, the start found at the end.
        steady_start_(steady_auto_ ? 0 : (PetscInt)std::floor(ro.steady_fraction * ro.steps))
  {
  }
  const ShearAverages &averages() const { return avg_; }
  bool steady_auto() const { return steady_auto_; }

  PetscErrorCode step(RunState &run) override
  {
    PetscFunctionBeginUser;
    const RunOptions &ro = run.ro;
    Simulation &sim = run.sim;
    StepMeasures &m = run.m;
    const bool measure = run.measuring && ((run.k + 1) % ro.measure_every == 0 || run.last_step());
    if (!measure) PetscFunctionReturn(0);
    const double t0 = MPI_Wtime();
    PetscCall(PetscLogEventBegin(run.ev->measure, 0, 0, 0, 0));
    const Region reg = sample_region(sim.scene);
    if (reg.height() > ro.stripe_dy) {
      // Stripes anchored at the bottom wall; the bulk and the boundary layers by -cd_bulk_margin.
      StripeProfile prof = stripe_profile(sim.scene, sim.contacts, PETSC_COMM_WORLD, reg.ylo, reg.yhi, ro.stripe_dy);
      const ShearLayers lay = shear_layers(prof, run.bulk_h, run.m_largest, sim.scene.pressure);
      m.mu_s = lay.mu_bulk;
      m.I_bulk = lay.I_bulk;
      m.I_bound = lay.I_boundary;
      WallForces wf = wall_forces(sim.scene, sim.contacts, PETSC_COMM_WORLD);
      m.wall_ft = m.wall_fn = 0;
      for (size_t w = 0; w < wf.ft.size(); ++w) if (wf.axis[w] == 1) { m.wall_ft += wf.ft[w]; m.wall_fn += wf.fn[w]; }
      m.mu_w = m.wall_fn > 0 ? m.wall_ft / m.wall_fn : NAN;  // this sample's ratio (CSV only)
      m.nu = solid_fraction(sim.scene, PETSC_COMM_WORLD);
      if (run.k >= steady_start_) {
        Coordination z = coordination(sim.scene, sim.contacts, PETSC_COMM_WORLD);
        Histogram fp = force_orientation(sim.scene, sim.contacts, PETSC_COMM_WORLD, 18);
        avg_.add(sim.scene.time, {{"mu_eff_stress", m.mu_s}, {"solid_fraction", m.nu}, {"solid_fraction_bulk", lay.nu_bulk},
                                  {"coordination", z.z}, {"inertial_number", m.I_bulk}, {"inertial_number_boundary", m.I_bound}},
                 prof, wf, fp);
      }
    }
    PetscCall(PetscLogEventEnd(run.ev->measure, 0, 0, 0, 0));
    run.t_measure += MPI_Wtime() - t0;
    PetscFunctionReturn(0);
  }

private:
  ShearAverages avg_;
  bool steady_auto_;
  PetscInt steady_start_;
};

// -cd_output: HDF5/XDMF snapshots of the first and the last step and every
// -cd_output_every steps, each with the restart state of every rank (io.hpp, RestartState).
class SnapshotRecorder : public Recorder {
public:
  PetscErrorCode open(const RunOptions &ro, const std::string &partition)
  {
    PetscFunctionBeginUser;
    restart_.partition = partition;
    PetscCall(snap_.open(ro.output, PETSC_COMM_WORLD));
    PetscFunctionReturn(0);
  }
  PetscErrorCode step(RunState &run) override
  {
    PetscFunctionBeginUser;
    const RunOptions &ro = run.ro;
    if (run.k == 0 || run.last_step() || (ro.output_every > 0 && (run.k + 1) % ro.output_every == 0)) PetscCall(write(run));
    PetscFunctionReturn(0);
  }
  // A run of no steps writes the forces of the initial configuration.
  PetscErrorCode finish(RunState &run) override
  {
    PetscFunctionBeginUser;
    if (run.ro.steps == 0) {
      PetscCall(run.sim.solve_only());
      PetscCall(write(run));
    }
    PetscCall(snap_.close());
    PetscFunctionReturn(0);
  }

private:
  PetscErrorCode write(RunState &run)
  {
    PetscFunctionBeginUser;
    const double t0 = MPI_Wtime();
    PetscCall(PetscLogEventBegin(run.ev->output, 0, 0, 0, 0));
    restart_.memory = &run.sim.memory;
    restart_.decomposition.clear();
    if (run.dist) PetscCall(run.dist->save_state(&restart_.decomposition));
    PetscCall(snap_.write(run.sim.scene, run.sim.contacts, PETSC_COMM_WORLD, &restart_));
    PetscCall(PetscLogEventEnd(run.ev->output, 0, 0, 0, 0));
    run.t_output += MPI_Wtime() - t0;
    PetscFunctionReturn(0);
  }
  SnapshotWriter snap_;
  RestartState restart_;
};

// The top wall (the last horizontal wall with the particles below it), or null.
const Wall *top_wall(const Scene &s)
{
  const Wall *top = nullptr;
  for (const Wall &wl : s.walls) if (wl.axis == 1 && wl.side == -1) top = &wl;
  return top;
}

// The columns of the per-step CSV, in their order: name and value after a step. The
// header and every row come from this one table.
struct CsvColumn {
  const char *name;
  double (*value)(const RunState &);
};
const CsvColumn kCsvColumns[] = {
    {"step", [](const RunState &r) { return (double)r.sim.last.step; }},
    {"time", [](const RunState &r) { return r.sim.last.time; }},
    {"contacts", [](const RunState &r) { return (double)r.sim.last.contacts; }},
    {"active", [](const RunState &r) { return (double)r.sim.last.active; }},
    {"sweeps", [](const RunState &r) { return (double)r.sim.last.solve.sweeps; }},
    {"status", [](const RunState &r) { return (double)r.sim.last.solve.status; }},
    {"error", [](const RunState &r) { return r.sim.last.solve.error; }},
    {"error_siconos", [](const RunState &r) { return r.sim.last.solve.error_siconos; }},
    {"crit_local", [](const RunState &r) { return r.sim.last.solve.crit_local; }},
    {"crit_global", [](const RunState &r) { return r.sim.last.solve.crit_global; }},
    {"max_penetration", [](const RunState &r) { return r.sim.last.max_penetration; }},
    {"max_coulomb", [](const RunState &r) { return r.sim.last.max_coulomb; }},
    {"kinetic_energy", [](const RunState &r) { return r.sim.kinetic_energy(); }},  // collective
    {"t_detect", [](const RunState &r) { return r.sim.last.t_detect; }},
    {"t_assemble", [](const RunState &r) { return r.sim.last.t_assemble; }},
    {"t_solve", [](const RunState &r) { return r.sim.last.t_solve; }},
    {"t_integrate", [](const RunState &r) { return r.sim.last.t_integrate; }},
    {"t_output", [](const RunState &r) { return r.t_output; }},
    {"mu_eff_stress", [](const RunState &r) { return r.m.mu_s; }},
    {"mu_eff_wall", [](const RunState &r) { return r.m.mu_w; }},
    {"solid_fraction", [](const RunState &r) { return r.m.nu; }},
    {"wall_top_y", [](const RunState &r) { const Wall *w = top_wall(r.sim.scene); return w ? w->pos : NAN; }},
    {"boundary_fraction", [](const RunState &r) { return r.decomposition().boundary_fraction; }},
    {"contact_imbalance", [](const RunState &r) { return r.decomposition().contact_imbalance; }},
    {"time_imbalance", [](const RunState &r) { return r.decomposition().time_imbalance; }},
    {"sigma_T", [](const RunState &r) { return r.decomposition().sigma_T; }},
    {"migrated", [](const RunState &r) { return (double)r.decomposition().migrated; }},
    {"bytes_per_sweep", [](const RunState &r) { return r.decomposition().bytes_per_sweep; }},
    {"ghosts", [](const RunState &r) { return (double)r.decomposition().ghosts; }},
    {"inertial_number", [](const RunState &r) { return r.m.I_bulk; }},
    {"inertial_number_boundary", [](const RunState &r) { return r.m.I_bound; }},
    {"wall_ft", [](const RunState &r) { return r.m.wall_ft; }},
    {"wall_fn", [](const RunState &r) { return r.m.wall_fn; }},
    {"wall_top_vt", [](const RunState &r) { const Wall *w = top_wall(r.sim.scene); return w ? w->v_tangent : NAN; }},
};

// -cd_csv (default <output>.csv): one row of kCsvColumns per step.
class CsvRecorder : public Recorder {
public:
  PetscErrorCode open(const char *path)
  {
    PetscFunctionBeginUser;
    std::vector<std::string> names;
    for (const CsvColumn &c : kCsvColumns) names.push_back(c.name);
    PetscCall(log_.open(path, names, PETSC_COMM_WORLD));
    PetscFunctionReturn(0);
  }
  PetscErrorCode step(RunState &run) override
  {
    PetscFunctionBeginUser;
    std::vector<double> row;
    for (const CsvColumn &c : kCsvColumns) row.push_back(c.value(run));
    PetscCall(log_.row(row));
    PetscFunctionReturn(0);
  }
  PetscErrorCode finish(RunState &) override
  {
    PetscFunctionBeginUser;
    PetscCall(log_.close());
    PetscFunctionReturn(0);
  }

private:
  StepLog log_;
};

// A progress line every tenth of the run and at its last step (unless -cd_quiet).
class ProgressRecorder : public Recorder {
public:
  PetscErrorCode step(RunState &run) override
  {
    PetscFunctionBeginUser;
    const Simulation &sim = run.sim;
    if (run.k % std::max<PetscInt>(1, run.ro.steps / 10) == 0 || run.last_step())
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "step %6" PetscInt_FMT " t %9.3f contacts %7" PetscInt_FMT " sweeps %5" PetscInt_FMT " %-10s error %.2e pen %.2e mu_eff %.3f/%.3f\n",
                            sim.scene.step, sim.scene.time, sim.last.contacts, sim.last.solve.sweeps, to_string(sim.last.solve.status),
                            sim.last.solve.error, sim.last.max_penetration, run.m.mu_s, run.m.mu_w));
    PetscFunctionReturn(0);
  }
};

// The recorders the options ask for, in the order they see a step: export, measurements
// (always: the summary and the other recorders read them), snapshots, CSV, progress.
PetscErrorCode RecordersSetFromOptions(const RunOptions &ro, const std::string &partition,
                                       std::vector<std::unique_ptr<Recorder>> *list, const MeasureRecorder **measure)
{
  PetscFunctionBeginUser;
  if (ro.export_file[0]) list->emplace_back(new ExportRecorder);
  MeasureRecorder *m = new MeasureRecorder(ro);
  list->emplace_back(m);
  *measure = m;
  if (ro.output[0]) {
    SnapshotRecorder *s = new SnapshotRecorder;
    list->emplace_back(s);
    PetscCall(s->open(ro, partition));
  }
  if (ro.csv[0]) {
    CsvRecorder *c = new CsvRecorder;
    list->emplace_back(c);
    PetscCall(c->open(ro.csv));
  }
  if (!ro.quiet) list->emplace_back(new ProgressRecorder);
  PetscFunctionReturn(0);
}

// Builds the scene (or restarts it from -cd_load), sets up the velocity ramp and the
// simulation, and distributes it over the ranks (thesis 9.4.1).
PetscErrorCode SetUpScene(SceneParams &sp, const DecomposeOptions &dopt, RunState &run, WallRamp *ramp,
                          std::unique_ptr<Distributed> *dist)
{
  PetscFunctionBeginUser;
  const RunOptions &ro = run.ro;
  Simulation &sim = run.sim;
  double t_build = MPI_Wtime();
  if (ro.load[0]) sp.prep_steps = 0;  // the geometry comes from the file: skip the compression
  {
    // -cd_scene piston -cd_load PACKING.h5: the file holds a packing (two walls); it is read
    // into a packing scene and made a piston below (ScenePistonFromPacking).
    SceneParams bp = sp;
    if (ro.load[0] && sp.name == "piston") bp.name = "packing";
    PetscCall(SceneBuild(bp, &sim.scene));
  }
  // The compression stopped at -cd_prep_steps before the packing came to rest (SceneBuild
  // printed a warning): reported in the summary.
  run.prep_capped = sim.scene.prep_capped;
  run.prep_steps_done = sim.scene.prep_steps;
  // A restart from a snapshot written on as many ranks with the same partition type
  // continues bit for bit: each rank gets its particles in their order, its warm-start
  // memory and the decomposition's state (RestartState).
  RestartState restart;
  restart.partition = run.size > 1 ? dopt.type : "none";
  // Wall speeds at the start of the run, the start of a -cd_velocity_ramp: the file's on a
  // restart, rest on a fresh build (the particles then start at rest too).
  std::vector<double> v_from(sim.scene.walls.size(), 0.0);
  if (ro.load[0]) {
    WarmStart warm;
    Scene loaded = sim.scene;
    PetscCall(read_snapshot(ro.load, -1, loaded, PETSC_COMM_WORLD, &warm, nullptr, &restart));
    loaded.mat = sim.scene.mat;
    loaded.name = sim.scene.name;
    loaded.dt = sp.dt;
    sim.scene = loaded;
    sim.scene.p.n_native = sim.scene.p.size();
    SceneApplyMassRatio(sp, &sim.scene);  // -cd_mass_ratio scales the masses read from the file
    // -cd_scene piston -cd_load PACKING.h5: the thesis's "overall" case of 9.5.1 made from a
    // prepared packing (top wall removed, gravity on, the bottom wall pushed upwards).
    if (sp.name == "piston") {
      const size_t nw = sim.scene.walls.size();
      PetscCall(ScenePistonFromPacking(sp, &sim.scene));
      v_from.assign(sim.scene.walls.size(), 0.0);
      if (!ro.quiet)
        PetscCall(PetscPrintf(PETSC_COMM_WORLD, "restart from %s as a piston: %d of %d walls kept (top wall removed), gravity %g, bottom wall free (mass %g) pushed up with %g\n", ro.load,
                              (int)sim.scene.walls.size(), (int)nw, sp.gravity, sim.scene.walls[0].mass, sim.scene.walls[0].force));
    }
    // The walls come from the file with their mu and mass; explicit -cd_mu_wall /
    // -cd_wall_mass replace them (docs/stability.md, limitation 2).
    for (size_t w = 0; w < sim.scene.walls.size(); ++w) v_from[w] = sim.scene.walls[w].v_tangent;
    v_from.resize(sim.scene.walls.size(), 0.0);
    std::string overridden;
    PetscCall(SceneApplyWallOptions(sp, &sim.scene, &overridden));
    if (!overridden.empty() && !ro.quiet)
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "restart from %s: walls overridden: %s\n", ro.load, overridden.c_str()));
    PetscCall(SceneValidate(sim.scene));
    if (restart.exact) {
      sim.memory = restart.memory_in;  // every rank's own warm-start memory
    } else {
      if (!ro.quiet)
        PetscCall(PetscPrintf(PETSC_COMM_WORLD, "restart from %s: not bit for bit (%s); particles in id order, warm start from the snapshot's contacts\n",
                              ro.load, restart.why_not.c_str()));
      // Warm start from the file's impulses.
      Contacts c;
      DetectOptions dopt;
      PetscCall(detect_contacts(sim.scene, c, dopt, 2 * max_speed(sim.scene) * sim.scene.dt + dopt.margin, nullptr));
      PetscCall(apply_warm_start(warm, c));
      sim.memory.store(c);
    }
  }
  // -cd_velocity_ramp: the target speeds now, the walls start at v_from.
  ramp->v_from = v_from;
  ramp->v_to.resize(sim.scene.walls.size());
  for (size_t w = 0; w < ramp->v_to.size(); ++w) ramp->v_to[w] = sim.scene.walls[w].v_tangent;
  ramp->t0 = sim.scene.time;
  ramp->T = ro.velocity_ramp;
  if (ro.velocity_ramp > 0) {
    if (!ro.load[0])
      for (PetscInt q = 0; q < sim.scene.p.size(); ++q) sim.scene.p.vx[q] = sim.scene.p.vy[q] = sim.scene.p.w[q] = 0;
    ramp->apply(sim.scene, sim.scene.time);
  }
  t_build = MPI_Wtime() - t_build;
  PetscCall(sim.setup());
  // Distribution (thesis 9.4.1): every rank built the same scene; keep this rank's share.
  if (run.size > 1) {
    PetscCall(DistributedSetup(sim, dopt, dist, restart.exact ? &restart.decomposition : nullptr));
    if (!ro.quiet) PetscCall(PetscPrintf(PETSC_COMM_WORLD, "decomposition: %s\n", (*dist)->describe().c_str()));
  }
  run.dist = dist->get();
  // The inertial number's mass (thesis Eq. 3.3: the largest disk) and the bulk margin h,
  // clipped to Ly / 3 in a thin cell (decided once, from the height at the start).
  // -cd_measure auto: the measurements are the point of a sheared run (a wall moving along
  // itself, or a velocity ramp) or of an explicit -cd_measure_every; other scenes skip them.
  {
    bool sheared = ro.velocity_ramp > 0;
    for (const Wall &wl : sim.scene.walls) sheared = sheared || wl.v_tangent != 0;
    run.measuring = !std::strcmp(ro.measure, "all") || (!std::strcmp(ro.measure, "auto") && (sheared || ro.measure_every_set));
  }
  run.m_largest = largest_disk_mass(sim.scene, PETSC_COMM_WORLD);
  const double Ly0 = sample_region(sim.scene).height();
  run.bulk_h = bulk_margin(ro.bulk_margin, Ly0);
  if (run.bulk_h < ro.bulk_margin && !ro.quiet)
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "note: -cd_bulk_margin %g clipped to %g = Ly/3 (Ly = %g): the bulk is %g < y < %g above the bottom wall\n",
                          ro.bulk_margin, run.bulk_h, Ly0, run.bulk_h, Ly0 - run.bulk_h));
  PetscCall(RegisterEvents(&run.ev));
  if (!ro.quiet)
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "scene %s: %" PetscInt_FMT " disks, %d walls, box [%g, %g] x [%g, %g]%s, built in %.2f s\n",
                          sim.scene.name.c_str(), sim.scene.n_global, (int)sim.scene.walls.size(), sim.scene.box.xlo, sim.scene.box.xhi,
                          sim.scene.box.ylo, sim.scene.box.yhi, sim.scene.box.periodic_x ? " periodic in x" : "", t_build));
  PetscFunctionReturn(0);
}

// The JSON summary of the run (printed, and written to -cd_summary): totals, the
// decomposition, and the time averages of thesis 5.4 over the steady state (5.5).
PetscErrorCode Summary(const RunState &run, const DecomposeOptions &dopt, const MeasureRecorder &meas)
{
  PetscFunctionBeginUser;
  const Simulation &sim = run.sim;
  const RunOptions &ro = run.ro;
  const ShearAverages &avg = meas.averages();
  const double ns = sim.contact_updates > 0 ? 1e9 * sim.time_sweeps / sim.contact_updates : 0;
  // The solve's parts over the ranks (the time_* members are rank 0's): the sweeps' local
  // work (its max / min is the sweep imbalance) and the exchange (ghost updates, reductions).
  double tl[2] = {sim.time_sweeps, sim.time_exchange}, tmax[2], tmin[2];
  PetscCallMPI(MPI_Allreduce(tl, tmax, 2, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD));
  PetscCallMPI(MPI_Allreduce(tl, tmin, 2, MPI_DOUBLE, MPI_MIN, PETSC_COMM_WORLD));
  JsonWriter js;
  js.add("scene", sim.scene.name).add("particles", (long long)sim.scene.n_global).add("contacts", (long long)sim.last.contacts)
    .add("active_contacts", (long long)sim.last.active).add("ranks", (long long)run.size).add("steps", (long long)sim.steps_done)
    .add("dt", sim.scene.dt).add("time", sim.scene.time).add("solver", sim.solver.type)
    .add("sweeps_total", (long long)sim.sweeps_total).add("sweeps_last", (long long)sim.last.solve.sweeps)
    .add("kernel", sim.solver.kernel == SweepKernel::Auto ? "auto" : sim.solver.kernel == SweepKernel::Clip ? "clip" : "branch")
    .add("sweeps_clip_total", (long long)sim.sweeps_clip_total)
    .add("coarse_corrections_total", (long long)sim.coarse_corrections_total)
    .add("status_last", to_string(sim.last.solve.status)).add("not_converged_steps", (long long)run.not_converged)
    .add("diverged_steps", (long long)sim.n_diverged).add("stopped_at_step", (long long)run.diverged_at).add("error_last", sim.last.solve.error)
    .add("error_siconos_last", sim.last.solve.error_siconos).add("error_signorini_last", sim.last.solve.error_signorini).add("max_penetration", sim.last.max_penetration)
    .add("max_coulomb_violation", sim.last.max_coulomb).add("time_detect", sim.time_detect).add("time_assemble", sim.time_assemble)
    .add("time_solve", sim.time_solve).add("time_integrate", sim.time_integrate).add("time_output", run.t_output)
    .add("time_measure", run.t_measure).add("measurements_taken", run.measuring).add("time_total", run.time_total).add("time_sweeps", sim.time_sweeps)
    .add("time_exchange", sim.time_exchange).add("time_sweeps_max", tmax[0]).add("time_sweeps_min", tmin[0])
    .add("time_exchange_max", tmax[1]).add("time_exchange_min", tmin[1])
    .add("contact_updates", sim.contact_updates).add("ns_per_contact_update", ns).add("git_rev", git_revision())
    .add("prep_steps_done", (long long)run.prep_steps_done).add("prep_capped", run.prep_capped)
    // Same options and rank count give bitwise the same run unless orb balances on measured
    // times (docs/build-and-run.md, "Failure behaviour and reproducibility").
    .add("reproducible", !run.dist || run.dist->reproducible());
  {
    // The candidate list (-cd_detect_reuse): counts summed over the ranks (each rank decides
    // for its own list), the skin of rank 0.
    const CandidateList &cl = sim.candidates;
    double l[7] = {(double)cl.builds, (double)cl.reuses, (double)cl.remaps, (double)cl.fresh, (double)cl.rebuild_moved,
                   (double)cl.rebuild_new, (double)cl.a.size()}, g[7];
    PetscCallMPI(MPI_Allreduce(l, g, 7, MPI_DOUBLE, MPI_SUM, PETSC_COMM_WORLD));
    const double rank_steps = (double)sim.steps_done * run.size;
    JsonWriter d;
    d.add("mode", to_string(sim.detect_opts.reuse)).add("skin_option", sim.detect_opts.skin).add("skin_steps", sim.detect_opts.skin_steps)
      .add("skin_last", cl.valid ? cl.skin : 0.0).add("list_builds", (long long)g[0]).add("reuse_steps", (long long)g[1])
      .add("reuse_fraction", rank_steps > 0 ? g[1] / rank_steps : 0.0).add("remaps", (long long)g[2])
      .add("full_searches", (long long)g[3]).add("rebuilds_moved", (long long)g[4]).add("rebuilds_new_particles", (long long)g[5])
      .add("candidates_last", (long long)g[6]).add("max_displacement_last", cl.max_disp)
      .add("time_detect_per_step", sim.steps_done > 0 ? sim.time_detect / sim.steps_done : 0.0);
    js.add("detect_reuse", d);
  }
  {
    // Islands (-cd_islands): the last solve's islands (global), and the sweeps saved over the run.
    const SolveStats &ls = sim.last.solve;
    const char *modes[] = {"auto", "on", "off"};
    JsonWriter d;
    d.add("mode", modes[(int)sim.solver.islands]).add("on_last", ls.islands_on).add("solves_on", (long long)sim.islands_solves)
      .add("solves_reusing", (long long)sim.islands_reused).add("time_islands", sim.time_islands)
      .add("islands_last", ls.islands).add("size_1", ls.islands_1).add("size_2_10", ls.islands_2_10)
      .add("size_11_100", ls.islands_11_100).add("size_gt100", ls.islands_gt100).add("largest", ls.islands_largest)
      .add("spanning_ranks", ls.islands_spanning).add("rows_last", ls.row_updates_full > 0 && ls.sweeps > 0 ? ls.row_updates_full / ls.sweeps : 0.0)
      .add("row_updates", sim.contact_updates).add("row_updates_full", sim.row_updates_full)
      .add("saved_fraction", sim.row_updates_full > 0 ? 1.0 - sim.contact_updates / sim.row_updates_full : 0.0);
    js.add("islands", d);
  }
  {
    // Settled rows (-cd_settled): solves that skipped settled rows and the row updates skipped.
    JsonWriter d;
    d.add("on", (bool)sim.solver.settled).add("sweeps", (long long)sim.solver.settled_sweeps).add("period", (long long)sim.solver.settled_period)
      .add("rtol", sim.solver.settled_rtol).add("solves_on", (long long)sim.settled_solves).add("row_updates_skipped", sim.settled_skipped)
      .add("skipped_fraction", sim.row_updates_full > 0 ? sim.settled_skipped / sim.row_updates_full : 0.0);
    js.add("settled", d);
  }
  if (run.dist) {
    const DecomposeStats &ds = run.dist->stats();
    JsonWriter d;
    d.add("partition_type", dopt.type).add("boundary_fraction", ds.boundary_fraction).add("contact_imbalance", ds.contact_imbalance)
      .add("time_imbalance", ds.time_imbalance).add("sigma_T", ds.sigma_T).add("migrated_last", (long long)ds.migrated)
      .add("bytes_per_sweep", ds.bytes_per_sweep).add("ghosts", (long long)ds.ghosts)
      .add("owned", (long long)ds.owned).add("foreign", (long long)ds.foreign).add("boundary", (long long)ds.boundary)
      .add("natives_min", (long long)ds.natives_min).add("natives_max", (long long)ds.natives_max).add("rebalances", (long long)ds.n_rebalance)
      .add("repartitions", (long long)ds.n_repartition).add("describe", run.dist->describe());
    js.add("partition", d);
  } else {
    JsonWriter d;
    d.add("partition_type", "none").add("boundary_fraction", 0.0).add("contact_imbalance", 1.0).add("bytes_per_sweep", 0.0);
    js.add("partition", d);
  }
  if (avg.samples() > 0) {
    // The steady part: detected (no drift of nu, mu_eff and I_bulk over successive windows within
    // their error) or, with -cd_steady fraction, every sample kept.
    SteadyState ss;
    ss.reached = true;
    if (meas.steady_auto())
      ss = detect_steady_state({avg.series("solid_fraction"), avg.series("mu_eff_stress"), avg.series("inertial_number")},
                               (int)ro.steady_windows);
    const long start = ss.start;
    const double t_ss = avg.time()[std::min<long>(start, avg.samples() - 1)];
    JsonWriter m, stats, st;
    st.add("mode", ro.steady).add("reached", ss.reached).add("t_ss", ss.reached ? t_ss : NAN).add("t_start", run.t_run_start)
      .add("averages_from_time", t_ss).add("start_sample", (long long)start).add("window_samples", (long long)ss.window)
      .add("samples_measured", (long long)avg.samples()).add("too_short", ss.too_short).add("tau_samples", ss.tau);
    if (!ss.reached)
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "nscd-sim: WARNING: no steady state detected (%s): averages over the last half of the samples, from t = %g; run longer\n",
                            ss.too_short ? "the steady part would span fewer than 100 autocorrelation times of nu, mu_eff or I_bulk" : "nu, mu_eff or I_bulk still drift over the windows", t_ss));
    else if (meas.steady_auto() && !ro.quiet)
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "steady state from t_ss = %g (sample %ld of %ld; windows of %ld samples)\n", t_ss, start, avg.samples(), ss.window));
    const long n_used = avg.samples() - start;
    m.add("samples", (long long)n_used).add("steady_state", st).add("bulk_margin", run.bulk_h).add("bulk_margin_requested", ro.bulk_margin)
      .add("largest_disk_mass", run.m_largest);
    long block = 1;
    for (const std::string &name : avg.names()) {
      const Estimate e = avg.scalar(name, start);
      add_estimate(m, stats, name, e);
      if (name == "mu_eff_stress" || name == "solid_fraction") block = std::max(block, e.block);
    }
    const Estimate mw = avg.mu_wall(start);
    add_estimate(m, stats, "mu_eff_wall", mw);  // Eq. 5.7: <|F_T|>_{W,t} / <|F_N|>_{W,t}
    add_estimate(m, stats, "wall_ft_sum", avg.wall_ft_avg(start));
    add_estimate(m, stats, "wall_fn_sum", avg.wall_fn_avg(start));
    const ShearAverages::Profiles pr = avg.profiles(start, block);
    std::vector<long long> ssamp(pr.stripe_samples.begin(), pr.stripe_samples.end());
    m.add("profile_samples", (long long)pr.samples).add("profile_block", (long long)block).add("stripe_dy", ro.stripe_dy)
      .add("stripe_y", pr.y).add("stripe_samples", ssamp);
    add_profile(m, "velocity_profile", pr.vx);
    add_profile(m, "sigma_yy_profile", pr.syy);
    add_profile(m, "sigma_xy_profile", pr.sxy);
    add_profile(m, "solid_fraction_profile", pr.nu);
    add_profile(m, "f_phi", pr.fphi);
    m.add("statistics", stats);
    js.add("measurements", m);
    if (!ro.quiet) {
      const Estimate ms = avg.scalar("mu_eff_stress", start), nu = avg.scalar("solid_fraction", start), z = avg.scalar("coordination", start),
                     ib = avg.scalar("inertial_number", start), iw = avg.scalar("inertial_number_boundary", start);
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "averages over %ld of %ld samples (t >= %g): mu_eff (5.6, bulk stress) %.4f +- %.4f  mu_eff (5.7, walls) %.4f +- %.4f  nu %.4f +- %.4f  Z %.3f +- %.3f  I_bulk %.4g +- %.2g  I_boundary %.4g +- %.2g\n",
                            n_used, avg.samples(), t_ss, ms.mean, ms.error, mw.mean, mw.error, nu.mean, nu.error, z.mean, z.error, ib.mean, ib.error, iw.mean, iw.error));
    }
  }
  if (ro.summary[0]) PetscCall(js.write(ro.summary, PETSC_COMM_WORLD));

  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s\n", js.str(0).c_str()));
  PetscFunctionReturn(0);
}

PetscErrorCode Run()
{
  PetscFunctionBeginUser;
  PetscMPIInt size;
  PetscCallMPI(MPI_Comm_size(PETSC_COMM_WORLD, &size));
  // 1. Options.
  SceneParams sp;
  RunOptions ro;
  Simulation sim;
  PetscCall(SceneParamsFromCommandLine(&sp));
  PetscCall(SolverOptionsFromCommandLine(&sim.solver));
  PetscCall(ReadRunOptions(&ro, &sim));
  DecomposeOptions dopt;
  PetscCall(DecomposeOptionsFromCommandLine(&dopt));
  // Output paths are checked before anything is built: a missing or unwritable folder
  // fails now, not after the run.
  const std::string out_base = ro.output;
  PetscCall(CheckOutputPaths({{"-cd_output", out_base.empty() ? "" : out_base + ".h5"}, {"-cd_output", out_base.empty() ? "" : out_base + ".xdmf"},
                              {"-cd_csv", ro.csv}, {"-cd_summary", ro.summary}, {"-cd_export", ro.export_file}},
                             PETSC_COMM_WORLD));
  if (!ro.quiet) {
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "nscd-sim (git %s) on %d rank(s); options in effect:\n", git_revision(), size));
    PetscCall(SceneParamsView(sp));
    PetscCall(SolverOptionsView(sim.solver));
    if (size > 1) PetscCall(DecomposeOptionsView(dopt));
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  steps %" PetscInt_FMT " output '%s' every %" PetscInt_FMT " summary '%s' csv '%s' measure_every %" PetscInt_FMT " from_scratch %d\n",
                          ro.steps, ro.output, ro.output_every, ro.summary, ro.csv, ro.measure_every, (int)ro.from_scratch));
  }
  // Every option is read by now: report the -cd_ options nothing read (misspellings)
  // before the scene is built.
  PetscCall(OptionsReportUnused(PETSC_COMM_WORLD, "nscd-sim", nullptr));
  // 2. Scene.
  RunState run(sim, ro);
  run.size = size;
  WallRamp ramp;
  std::unique_ptr<Distributed> dist;
  PetscCall(SetUpScene(sp, dopt, run, &ramp, &dist));
  if (ro.virtual_ranks > 0) {
    VirtualRunOptions vo;
    vo.n = (int)ro.virtual_ranks;
    vo.from_scratch = ro.from_scratch;
    vo.quiet = ro.quiet;
    vo.summary = ro.summary;
    PetscCall(VirtualRanksRun(sim, dopt, vo));
    PetscFunctionReturn(0);
  }

  // 3. Step; every step goes to the recorders.
  std::vector<std::unique_ptr<Recorder>> recorders;
  const MeasureRecorder *measure = nullptr;
  PetscCall(RecordersSetFromOptions(ro, size > 1 ? dopt.type : "none", &recorders, &measure));
  run.t_run_start = sim.scene.time;
  const double t_run = MPI_Wtime();
  for (PetscInt k = 0; k < ro.steps; ++k) {
    run.k = k;
    run.m = StepMeasures();
    if (ro.from_scratch) sim.clear_impulses();
    if (ro.velocity_ramp > 0) ramp.apply(sim.scene, sim.scene.time + sim.scene.dt);  // the speed at the end of the step
    // The step's diagnostics (penetration, Coulomb violation, global contact counts: two
    // reductions and a pass over the contacts) only for a step whose values are written:
    // a CSV row, a progress line, the summary's last step.
    sim.diagnose = ro.csv[0] || k + 1 == ro.steps || (!ro.quiet && k % std::max<PetscInt>(1, ro.steps / 10) == 0);
    PetscCall(sim.step());
    if (sim.last.solve.status != SolveStatus::Converged) ++run.not_converged;
    for (const auto &r : recorders) PetscCall(r->solved(run));
    if (sim.last.solve.status == SolveStatus::Diverged) {
      // The scene was left at the start of the step (Simulation::hold_on_divergence): stop
      // here, write the summary, exit non-zero.
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "nscd-sim: WARNING: the solve of step %" PetscInt_FMT " diverged (error %g after %" PetscInt_FMT " sweeps): the run stops there\n",
                            sim.scene.step + 1, sim.last.solve.error, sim.last.solve.sweeps));
      run.diverged_at = sim.scene.step + 1;
      break;
    }
    for (const auto &r : recorders) PetscCall(r->step(run));
  }
  run.time_total = MPI_Wtime() - t_run;
  for (const auto &r : recorders) PetscCall(r->finish(run));

  // 4. Summary.
  PetscCall(Summary(run, dopt, *measure));
  PetscCheck(run.diverged_at < 0, PETSC_COMM_WORLD, PETSC_ERR_NOT_CONVERGED,
             "the solve of step %" PetscInt_FMT " diverged (error %g after %" PetscInt_FMT " sweeps); the run stopped there, %" PetscInt_FMT " steps done",
             run.diverged_at, sim.last.solve.error, sim.last.solve.sweeps, sim.steps_done - 1);
  if (ro.error_if_not_converged)
    PetscCheck(run.not_converged == 0, PETSC_COMM_WORLD, PETSC_ERR_NOT_CONVERGED, "%" PetscInt_FMT " of %" PetscInt_FMT " solves did not converge (%" PetscInt_FMT " diverged)",
               run.not_converged, sim.steps_done, sim.n_diverged);
  PetscFunctionReturn(0);
}

} // namespace

int main(int argc, char **argv) { return RunApp(argc, argv, help, "nscd-sim", Run); }
