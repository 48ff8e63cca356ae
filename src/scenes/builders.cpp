// Scene builders and the scene registry (scenes.hpp).
#include "nscd/base/options.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd/scenes/packing.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sys/resource.h>
#include <unistd.h>
#include <random>

namespace nscd {

PetscFunctionList SceneList = nullptr;

namespace {

constexpr double kMeanDiskArea = 0.6388;  // pi E[r^2], r uniform in [0.4, 0.5]

Wall make_wall(const char *name, int axis, int side, double pos, double mu)
{
  Wall w;
  w.name = name; w.axis = axis; w.side = side; w.pos = pos; w.mu = mu;
  return w;
}

// Random loose placement of sp.n polydisperse disks (diameters uniform in
// [dmin, 1]) on a jittered grid of columns over [0, Lx), periodic in x, in rows of
// height >= 1.05 filling a height ~height, between a fixed bottom wall at y = 0 and a
// top wall under the pressure P (mass: one layer of disks unless -cd_wall_mass);
// with `moving` every disk gets a random unit velocity (the gas of Fig. 9.1).
void place_loose(const SceneParams &sp, double Lx, double height, bool moving, Scene *s)
{
  std::mt19937_64 rng(sp.seed);
  std::uniform_real_distribution<double> U(0, 1);
  const PetscInt ncol = std::max((PetscInt)1, (PetscInt)std::floor(Lx / 1.1));
  const double sx = Lx / ncol;
  const PetscInt nrow = (sp.n + ncol - 1) / ncol;
  const double sy = std::max(1.1, (height - 1.0) / std::max<PetscInt>(nrow, 1));
  s->box = Box{0.0, Lx, 0.0, nrow * sy + 1.0, true};
  for (PetscInt k = 0; k < sp.n; ++k) {
    const double r = 0.5 * (sp.dmin + (1 - sp.dmin) * U(rng));
    const double jx = 0.5 * (sx - 2 * r) * (2 * U(rng) - 1), jy = 0.5 * (sy - 2 * r) * (2 * U(rng) - 1);
    const double th = moving ? 2 * M_PI * U(rng) : 0.0;  // (packings draw 3 numbers per disk)
    const double v = moving ? 1.0 : 0.0;
    s->p.add_disk(k, (k % ncol + 0.5) * sx + jx, 0.5 + (k / ncol + 0.5) * sy + jy, r, s->mat.rho, v * std::cos(th), v * std::sin(th));
  }
  s->walls.push_back(make_wall("bottom", 1, +1, 0.0, sp.mu_wall));
  Wall top = make_wall("top", 1, -1, 1.0 + nrow * sy, sp.mu_wall);
  top.mass = sp.wall_mass > 0 ? sp.wall_mass : kMeanDiskArea * s->mat.rho * Lx / 0.9;
  top.force = -sp.pressure * Lx;
  s->walls.push_back(top);
}

PetscErrorCode BuildChain(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  const double r = 0.5;
  s->box = Box{-1.0, 1.0, 0.0, (double)sp.n, false};
  for (PetscInt k = 0; k < sp.n; ++k) s->p.add_disk(k, 0.0, r + 2 * r * k, r, s->mat.rho);
  s->walls.push_back(make_wall("bottom", 1, +1, 0.0, sp.mu_wall));
  Wall top = make_wall("top", 1, -1, 2 * r * sp.n, sp.mu_wall);
  top.mass = sp.wall_mass > 0 ? sp.wall_mass : 1.0;
  top.force = -sp.force;
  s->walls.push_back(top);
  s->pressure = sp.force / (2 * r);
  PetscFunctionReturn(0);
}

PetscErrorCode BuildLattice(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  const PetscInt m = std::max((PetscInt)1, (PetscInt)std::lround(std::sqrt((double)sp.n)));
  const double r = 0.5;
  s->box = Box{0.0, 2 * r * m, 0.0, 2 * r * m, false};
  for (PetscInt a = 0; a < m; ++a)
    for (PetscInt b = 0; b < m; ++b) {
      const PetscInt k = s->p.add_disk(a * m + b, r + 2 * r * b, r + 2 * r * a, r, s->mat.rho);
      if (b == 0) s->p.fx[k] += sp.force;
      if (b == m - 1) s->p.fx[k] -= sp.force;
      if (a == 0) s->p.fy[k] += sp.force;
      if (a == m - 1) s->p.fy[k] -= sp.force;
    }
  s->has_particle_forces = true;
  s->pressure = sp.force / (2 * r);
  PetscFunctionReturn(0);
}

PetscErrorCode BuildPacking(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  const std::string prep = PackingPrepResolved(sp);
  PetscCheck(prep == "compress" || prep == "grow", PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_packing_prep %s: compress, grow or auto", sp.packing_prep.c_str());
  if (prep == "grow") PetscCall(BuildGrownPacking(sp, s, nullptr));
  else PetscCall(BuildCompressedPacking(sp, s, nullptr));
  for (Wall &w : s->walls) w.mu = sp.mu_wall;
  s->mat.mu_p = sp.mu;
  PetscFunctionReturn(0);
}

PetscErrorCode BuildShear(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  PetscCheck(sp.shear_prep == "thesis" || sp.shear_prep == "vertical", PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
             "-cd_shear_prep %s: thesis or vertical", sp.shear_prep.c_str());
  if (sp.shear_prep == "thesis") PetscCall(BuildHorizontalFilling(sp, s, nullptr));
  else PetscCall(BuildCompressedPacking(sp, s, nullptr));
  s->mat.mu_p = sp.mu;
  // Both walls under the pressure, free in y, moving at -V (bottom) and +V (top); the
  // granular layer starts with the linear profile from -V to +V (5.2).
  Wall &bot = s->walls[0], &top = s->walls[1];
  bot.mu = top.mu = sp.mu_wall;
  bot.mass = top.mass;
  bot.force = -top.force;
  bot.v_tangent = -sp.velocity;
  top.v_tangent = +sp.velocity;
  const double y0 = bot.pos, h = top.pos - bot.pos;
  for (PetscInt k = 0; k < s->p.size(); ++k) {
    s->p.vx[k] = -sp.velocity + 2 * sp.velocity * (s->p.y[k] - y0) / h;
    s->p.vy[k] = 0;
    s->p.w[k] = 0;
  }
  PetscFunctionReturn(0);
}

PetscErrorCode BuildGas(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  const double area = kMeanDiskArea * sp.n / 0.82;
  const double Lx = std::sqrt(area * sp.aspect), Ly = 5 * area / Lx;  // solid fraction ~0.16
  place_loose(sp, Lx, Ly, true, s);
  s->mat.mu_p = sp.mu;
  PetscFunctionReturn(0);
}

// Clusters of known components (the test of -cd_islands): -cd_n disks of diameter 1 in
// horizontal lines of touching disks whose lengths cycle through 1, 2, 3, 5, 8, 13, 21
// (the last one cut to what is left of n), one line per slot of a grid of slots 25 wide
// and 4 high (so lines are 4 apart), no walls, no gravity; every disk moves towards its
// line's centre at 0.1 times its distance from it, so every contact of a line closes.
// A line of s disks is one island of s - 1 rows; a lone disk has no row.
PetscErrorCode BuildClusters(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  const PetscInt cyc[7] = {1, 2, 3, 5, 8, 13, 21};
  std::vector<PetscInt> len;
  for (PetscInt left = sp.n, k = 0; left > 0; ++k) {
    const PetscInt l = std::min(left, cyc[k % 7]);
    len.push_back(l);
    left -= l;
  }
  const PetscInt nl = (PetscInt)len.size();
  const PetscInt ncol = std::max((PetscInt)1, (PetscInt)std::ceil(std::sqrt((double)nl)));
  const PetscInt nrow = (nl + ncol - 1) / ncol;
  s->box = Box{0.0, 25.0 * ncol, 0.0, 4.0 * nrow, false};
  PetscInt id = 0;
  for (PetscInt c = 0; c < nl; ++c) {
    const double x0 = 25.0 * (c % ncol) + 2.0, y = 4.0 * (c / ncol) + 2.0, xc = x0 + 0.5 * (len[c] - 1);
    for (PetscInt k = 0; k < len[c]; ++k, ++id) {
      const double x = x0 + k;
      s->p.add_disk(id, x, y, 0.5, s->mat.rho, -0.1 * (x - xc), 0.0);
    }
  }
  s->mat.mu_p = sp.mu;
  s->pressure = 0;
  PetscFunctionReturn(0);
}

PetscErrorCode BuildPiston(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  PetscCall(BuildCompressedPacking(sp, s, nullptr));
  s->mat.mu_p = sp.mu;
  PetscCall(ScenePistonFromPacking(sp, s));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode ScenePistonFromPacking(const SceneParams &sp, Scene *s)
{
  PetscFunctionBeginUser;
  Wall *bot = nullptr;
  int top = -1;
  for (size_t w = 0; w < s->walls.size(); ++w) {
    if (s->walls[w].axis != 1) continue;
    if (s->walls[w].side == -1) top = (int)w;
    else if (!bot) bot = &s->walls[w];
  }
  PetscCheck(bot, PETSC_COMM_WORLD, PETSC_ERR_ARG_WRONG, "piston: the packing has no bottom wall");
  // The particles' total mass and number, whether every rank holds the whole scene (a
  // build), rank 0 alone (a -cd_load) or each rank its share (an exact restart).
  double loc[2] = {0, (double)s->p.n_native}, glob[2];
  for (PetscInt k = 0; k < s->p.n_native; ++k) loc[0] += s->p.m[k];
  PetscCallMPI(MPI_Allreduce(loc, glob, 2, MPI_DOUBLE, MPI_SUM, PETSC_COMM_WORLD));
  PetscCheck(glob[1] > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_WRONG, "piston: the packing has no particles");
  const double n = (double)s->n_global, mass = glob[0] * n / glob[1];
  bot->mu = sp.mu_wall;
  bot->mass = sp.wall_mass > 0 ? sp.wall_mass : mass / std::sqrt(n);
  bot->force = 2.0 * mass * sp.gravity;  // twice the weight: the bottom pushes up
  if (top >= 0) s->walls.erase(s->walls.begin() + top);  // no top wall (bot stays valid: top > bot)
  s->gy = -sp.gravity;
  PetscFunctionReturn(0);
}

PetscErrorCode BuildCompressedPacking(const SceneParams &sp, Scene *s, PetscInt *steps_used)
{
  PetscFunctionBeginUser;
  const double area = kMeanDiskArea * sp.n / 0.82;
  const double Lx = sp.lx > 0 ? sp.lx : std::sqrt(area * sp.aspect);
  PetscCheck(Lx >= 4.0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
             "A packing of %" PetscInt_FMT " disks with aspect %g is narrower than 4 diameters: use more disks or a larger -cd_aspect", sp.n, sp.aspect);
  place_loose(sp, Lx, 0.0, false, s);
  s->pressure = sp.pressure;
  s->dt = sp.dt;
  s->n_global = sp.n;
  s->p.n_native = s->p.size();
  // Compress frictionless (denser, 5.2) until at rest.
  Simulation sim;
  sim.comm = PETSC_COMM_SELF;  // every rank compresses the whole scene by itself (same result as one rank)
  sim.scene = *s;
  sim.scene.mat.mu_p = sp.prep_mu;
  for (Wall &w : sim.scene.walls) w.mu = sp.prep_mu;
  sim.solver.max_sweeps = sp.prep_sweeps;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = sp.prep_solver_tol;
  sim.solver.check_interval = 5;
  sim.solver.seed = sp.seed;
  sim.solver.islands = IslandsMode::Off;  // the prepared states of before the islands' default auto
  PetscCall(sim.setup());
  PetscInt k = 0, calm = 0;
  double ke = 0;
  for (k = 0; k < sp.prep_steps; ++k) {
    PetscCall(sim.step());
    ke = sim.kinetic_energy() / sp.n;
    if (sp.prep_monitor && k % 100 == 0)
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  prep step %5" PetscInt_FMT " ke/n %.3e wall y %.4f v %.3e sweeps %" PetscInt_FMT "\n", k, ke,
                            sim.scene.walls[1].pos, sim.scene.walls[1].v_normal, sim.last.solve.sweeps));
    calm = (ke < sp.prep_tol && std::abs(sim.scene.walls[1].v_normal) < 1e-3) ? calm + 1 : 0;
    if (calm >= 10 && k > 50) break;
  }
  // k == prep_steps: the loop ran out without meeting its stopping criterion (a break
  // leaves k < prep_steps). prep_steps 0 (restarts, cached benchmark bases) is no cap.
  const bool capped = sp.prep_steps > 0 && k >= sp.prep_steps;
  if (capped)
    PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                          "warning: packing preparation stopped at the -cd_prep_steps cap %" PetscInt_FMT
                          " before the packing came to rest (kinetic energy per disk %.3e, -cd_prep_tol %g; top wall speed %.3e, 1e-3 needed); raise -cd_prep_steps\n",
                          sp.prep_steps, ke, sp.prep_tol, std::abs(sim.scene.walls[1].v_normal)));
  // Keep the geometry, start the scene at rest and at time 0.
  *s = sim.scene;
  for (PetscInt q = 0; q < s->p.size(); ++q) s->p.vx[q] = s->p.vy[q] = s->p.w[q] = 0;
  s->walls[1].v_normal = 0;
  s->box.yhi = s->walls[1].pos;
  s->time = 0;
  s->step = 0;
  s->prep_steps = k;
  s->prep_capped = capped;
  if (steps_used) *steps_used = k;
  PetscFunctionReturn(0);
}

namespace {

// Steps sim until at rest (kinetic energy per disk below tol and the free wall `iw`, if
// any, slower than 1e-3, for 10 steps after at least `min_steps`) or `cap` steps; returns
// the steps taken, *capped when the cap ended it.
PetscErrorCode settle(Simulation &sim, const SceneParams &sp, double tol, int iw, PetscInt min_steps, const char *phase, PetscInt *steps, bool *capped)
{
  PetscFunctionBeginUser;
  PetscInt k = 0, calm = 0;
  double ke = 0;
  const PetscInt n = std::max<PetscInt>(1, sim.scene.p.size());
  for (k = 0; k < sp.prep_steps; ++k) {
    PetscCall(sim.step());
    ke = sim.kinetic_energy() / n;
    const double vw = iw >= 0 ? std::abs(sim.scene.walls[iw].v_normal) : 0.0;
    if (sp.prep_monitor && k % 100 == 0)
      PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  prep %s step %5" PetscInt_FMT " ke/n %.3e wall %.4f v %.3e sweeps %" PetscInt_FMT "\n", phase, k, ke,
                            iw >= 0 ? sim.scene.walls[iw].pos : NAN, vw, sim.last.solve.sweeps));
    calm = (ke < tol && vw < 1e-3) ? calm + 1 : 0;
    if (calm >= 10 && k > min_steps) break;
  }
  *capped = sp.prep_steps > 0 && k >= sp.prep_steps;
  if (*capped)
    PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                          "warning: packing preparation (%s) stopped at the -cd_prep_steps cap %" PetscInt_FMT
                          " before the packing came to rest (kinetic energy per disk %.3e, needed %g); raise -cd_prep_steps\n",
                          phase, sp.prep_steps, ke, tol));
  *steps = k;
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode BuildHorizontalFilling(const SceneParams &sp, Scene *s, PetscInt *steps_used)
{
  PetscFunctionBeginUser;
  const double area = kMeanDiskArea * sp.n / 0.82;
  const double Ly = std::sqrt(area / sp.aspect), Lx_est = area / Ly;
  PetscCheck(Lx_est >= 4.0 && Ly >= 2.2, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
             "A shear cell of %" PetscInt_FMT " disks with aspect %g is narrower than 4 diameters or lower than 2.2: use more disks or another -cd_aspect", sp.n, sp.aspect);
  // Loose placement: rows across the fixed height Ly, columns along x from the left wall.
  std::mt19937_64 rng(sp.seed);
  std::uniform_real_distribution<double> U(0, 1);
  const PetscInt nrow = std::max((PetscInt)1, (PetscInt)std::floor(Ly / 1.1));
  const double sy = Ly / nrow, sx = 1.1;
  const PetscInt ncol = (sp.n + nrow - 1) / nrow;
  const double L0 = ncol * sx + 1.0;
  s->box = Box{0.0, L0, 0.0, Ly, false};
  for (PetscInt k = 0; k < sp.n; ++k) {
    const double r = 0.5 * (sp.dmin + (1 - sp.dmin) * U(rng));
    const double jx = 0.5 * (sx - 2 * r) * (2 * U(rng) - 1), jy = 0.5 * (sy - 2 * r) * (2 * U(rng) - 1);
    (void)U(rng);  // (the same 3 numbers per disk as place_loose)
    s->p.add_disk(k, 0.05 + (k / nrow + 0.5) * sx + jx, (k % nrow + 0.5) * sy + jy, r, s->mat.rho);
  }
  s->walls.push_back(make_wall("bottom", 1, +1, 0.0, sp.prep_mu));
  s->walls.push_back(make_wall("top", 1, -1, Ly, sp.prep_mu));
  s->walls.push_back(make_wall("left", 0, +1, 0.0, sp.prep_mu));
  s->walls.push_back(make_wall("piston", 0, -1, L0, sp.prep_mu));  // fixed, far, while the disks settle
  s->pressure = sp.pressure;
  s->dt = sp.dt;
  s->n_global = sp.n;
  s->p.n_native = s->p.size();
  Simulation sim;
  sim.comm = PETSC_COMM_SELF;  // every rank prepares the whole scene by itself
  sim.scene = *s;
  sim.scene.mat.mu_p = sp.prep_mu;
  sim.scene.gx = -sp.prep_gravity;
  sim.solver.max_sweeps = sp.prep_sweeps;
  sim.solver.convergence = Convergence::Natural;
  sim.solver.tol = sp.prep_solver_tol;
  sim.solver.check_interval = 5;
  sim.solver.seed = sp.seed;
  sim.solver.islands = IslandsMode::Off;  // the prepared states of before the islands' default auto
  PetscCall(sim.setup());
  // 1. Settle against the left wall under the gravity along -x.
  PetscInt k1 = 0, k2 = 0;
  bool cap1 = false, cap2 = false;
  // Settled: kinetic energy per disk below 100 -cd_prep_tol (under gravity the disks keep
  // creeping at the solver's tolerance); the piston then brings the packing to rest.
  if (sp.prep_steps > 0) PetscCall(settle(sim, sp, 100 * sp.prep_tol, -1, 50, "filling", &k1, &cap1));
  // 2. Gravity off; the piston on the free surface, pushing with sigma_xx = P.
  sim.scene.gx = 0;
  Wall &piston = sim.scene.walls[3];
  double xmax = 0;
  for (PetscInt q = 0; q < sim.scene.p.size(); ++q) xmax = std::max(xmax, sim.scene.p.x[q] + sim.scene.p.r[q]);
  piston.pos = xmax + 1e-3;
  piston.mass = sp.wall_mass > 0 ? sp.wall_mass : kMeanDiskArea * s->mat.rho * Ly / 0.9;
  piston.force = -sp.pressure * Ly;
  piston.v_normal = 0;
  sim.scene.box.xhi = piston.pos + 1.0;
  if (sp.prep_steps > 0) PetscCall(settle(sim, sp, sp.prep_tol, 3, 20, "piston", &k2, &cap2));
  // 3. Lx from the piston; vertical walls off; periodic in x; the top wall under P Lx.
  *s = sim.scene;
  const double Lx = s->walls[3].pos - s->walls[2].pos;
  s->walls.resize(2);
  s->box = Box{0.0, Lx, 0.0, Ly, true};
  for (PetscInt q = 0; q < s->p.size(); ++q) {
    s->p.x[q] = s->box.wrap_x(s->p.x[q]);
    s->p.vx[q] = s->p.vy[q] = s->p.w[q] = 0;
  }
  s->gx = s->gy = 0;
  Wall &top = s->walls[1];
  top.mass = sp.wall_mass > 0 ? sp.wall_mass : kMeanDiskArea * s->mat.rho * Lx / 0.9;
  top.force = -sp.pressure * Lx;
  top.v_normal = 0;
  s->time = 0;
  s->step = 0;
  s->prep_steps = k1 + k2;
  s->prep_capped = cap1 || cap2;
  if (steps_used) *steps_used = k1 + k2;
  PetscFunctionReturn(0);
}

PetscErrorCode SceneRegister(const char *name, SceneBuilder fn)
{
  PetscFunctionBeginUser;
  PetscCall(PetscFunctionListAdd(&SceneList, name, fn));
  PetscFunctionReturn(0);
}

PetscErrorCode SceneRegisterAll()
{
  static bool done = false;
  PetscFunctionBeginUser;
  if (done) PetscFunctionReturn(0);
  done = true;
  PetscCall(SceneRegister("chain", BuildChain));
  PetscCall(SceneRegister("lattice", BuildLattice));
  PetscCall(SceneRegister("packing", BuildPacking));
  PetscCall(SceneRegister("shear", BuildShear));
  PetscCall(SceneRegister("gas", BuildGas));
  PetscCall(SceneRegister("piston", BuildPiston));
  PetscCall(SceneRegister("clusters", BuildClusters));
  PetscFunctionReturn(0);
}

PetscErrorCode SceneParamsFromCommandLine(SceneParams *sp)
{
  char name[64];
  PetscBool set;
  PetscInt seed = (PetscInt)sp->seed;
  PetscFunctionBeginUser;
  PetscCall(SceneRegisterAll());
  PetscCall(PackingPresetFromCommandLine(sp));  // a preset sets the defaults read below
  PetscCall(PetscStrncpy(name, sp->name.c_str(), sizeof(name)));
  PetscOptionsBegin(PETSC_COMM_WORLD, nullptr, "Scene options", "Scene");
  PetscCall(PetscOptionsFList("-cd_scene", "Scene", "SceneBuild", SceneList, name, name, sizeof(name), &set));
  PetscCall(NscdOptionsInt("-cd_n", "Number of disks (chain length, lattice ~n, packings)", "SceneBuild", sp->n, &sp->n, &set));
  PetscCall(NscdOptionsReal("-cd_dt", "Time step", "SceneBuild", sp->dt, &sp->dt, &set));
  PetscCall(NscdOptionsReal("-cd_mu", "Particle-particle friction mu_P", "SceneBuild", sp->mu, &sp->mu, &set));
  PetscCall(NscdOptionsReal("-cd_mu_wall", "Particle-wall friction mu_W (given with -cd_load: replaces the file's wall mu)", "SceneBuild", sp->mu_wall, &sp->mu_wall, &set));
  if (set) sp->mu_wall_set = true;
  PetscCall(NscdOptionsReal("-cd_mu_roll", "Rolling friction mu_r (length; 0 = off)", "SceneBuild", sp->mu_roll, &sp->mu_roll, &set));
  PetscCall(NscdOptionsReal("-cd_pressure", "Confining pressure P", "SceneBuild", sp->pressure, &sp->pressure, &set));
  PetscCall(NscdOptionsReal("-cd_velocity", "Wall velocity V (shear: walls at -V and +V; given with -cd_load: replaces the file's wall speeds)", "SceneBuild", sp->velocity, &sp->velocity, &set));
  if (set) sp->velocity_set = true;
  PetscCall(NscdOptionsReal("-cd_force", "Force F (chain plate, lattice outer disks)", "SceneBuild", sp->force, &sp->force, &set));
  PetscCall(NscdOptionsReal("-cd_aspect", "Lx/Ly of packings", "SceneBuild", sp->aspect, &sp->aspect, &set));
  PetscCall(NscdOptionsReal("-cd_dmin", "Smallest diameter over the largest (polydispersity)", "SceneBuild", sp->dmin, &sp->dmin, &set));
  PetscCall(NscdOptionsReal("-cd_wall_mass", "Mass of the free walls (0: one layer of disks; given with -cd_load: replaces the file's)", "SceneBuild", sp->wall_mass, &sp->wall_mass, &set));
  if (set) sp->wall_mass_set = true;
  PetscCall(NscdOptionsReal("-cd_gravity", "Gravity (piston)", "SceneBuild", sp->gravity, &sp->gravity, &set));
  PetscCall(NscdOptionsReal("-cd_mass_ratio", "Density of the heavy disks over the others (stress tests; 1 = all equal)", "SceneBuild", sp->mass_ratio, &sp->mass_ratio, &set));
  PetscCall(NscdOptionsReal("-cd_heavy_fraction", "Share of heavy disks when -cd_mass_ratio != 1 (chosen by a hash of seed and id)", "SceneBuild", sp->heavy_fraction, &sp->heavy_fraction, &set));
  PetscCall(NscdOptionsInt("-cd_seed", "Seed of the scene's random numbers", "SceneBuild", seed, &seed, &set));
  PetscCall(NscdOptionsInt("-cd_prep_steps", "Cap on compression steps when preparing packings", "SceneBuild", sp->prep_steps, &sp->prep_steps, &set));
  PetscCall(NscdOptionsReal("-cd_prep_tol", "Kinetic energy per disk that ends the compression", "SceneBuild", sp->prep_tol, &sp->prep_tol, &set));
  PetscCall(NscdOptionsReal("-cd_prep_solver_tol", "Natural-map tolerance of the solves during preparation", "SceneBuild", sp->prep_solver_tol, &sp->prep_solver_tol, &set));
  PetscCall(NscdOptionsReal("-cd_prep_mu", "Friction during preparation (0: frictionless, denser, slower to settle)", "SceneBuild", sp->prep_mu, &sp->prep_mu, &set));
  PetscCall(NscdOptionsInt("-cd_prep_sweeps", "Sweep cap during preparation", "SceneBuild", sp->prep_sweeps, &sp->prep_sweeps, &set));
  PetscCall(PetscOptionsBool("-cd_prep_monitor", "Print the compression", "SceneBuild", sp->prep_monitor, &sp->prep_monitor, &set));
  char prep[32];
  PetscCall(PetscStrncpy(prep, sp->shear_prep.c_str(), sizeof(prep)));
  PetscCall(PetscOptionsString("-cd_shear_prep", "Preparation of the shear cell: thesis (5.2: horizontal filling at fixed Ly against a vertical wall under a gravity along -x, then a piston at sigma_xx = P fixes Lx) or vertical (compression by the top wall, as packing)", "SceneBuild", prep, prep, sizeof(prep), &set));
  sp->shear_prep = prep;
  PetscCall(NscdOptionsReal("-cd_prep_gravity", "Gravity along -x of the thesis preparation's filling", "SceneBuild", sp->prep_gravity, &sp->prep_gravity, &set));
  PetscOptionsEnd();
  PetscCheck(sp->preset.empty() || !std::strcmp(name, "packing"), PETSC_COMM_WORLD, PETSC_ERR_ARG_INCOMP,
             "-cd_preset %s is a packing: it does not go with -cd_scene %s", sp->preset.c_str(), name);
  sp->name = name;
  sp->seed = (std::uint64_t)seed;
  PetscCall(PackingOptionsFromCommandLine(sp));
  PetscFunctionReturn(0);
}

PetscErrorCode SceneParamsView(const SceneParams &sp)
{
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD,
                        "  scene %s n %" PetscInt_FMT " dt %g mu %g mu_wall %g mu_roll %g pressure %g velocity %g force %g aspect %g dmin %g wall_mass %g mass_ratio %g heavy_fraction %g seed %llu%s%s\n",
                        sp.name.c_str(), sp.n, sp.dt, sp.mu, sp.mu_wall, sp.mu_roll, sp.pressure, sp.velocity, sp.force, sp.aspect,
                        sp.dmin, sp.wall_mass, sp.mass_ratio, sp.heavy_fraction, (unsigned long long)sp.seed,
                        sp.name == "shear" ? " shear_prep " : "", sp.name == "shear" ? sp.shear_prep.c_str() : ""));
  if (sp.name == "packing")
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  packing_prep %s%s%s lx %g\n", PackingPrepResolved(sp), sp.preset.empty() ? "" : " preset ", sp.preset.c_str(), sp.lx));
  PetscFunctionReturn(0);
}

PetscInt SceneApplyMassRatio(const SceneParams &sp, Scene *s)
{
  if (sp.mass_ratio == 1.0 || sp.heavy_fraction <= 0) return 0;
  Particles &p = s->p;
  PetscInt heavy = 0;
  for (PetscInt k = 0; k < p.size(); ++k) {
    // splitmix64 of (seed, id): the choice depends on neither the rank nor the order.
    std::uint64_t z = sp.seed * 0x9e3779b97f4a7c15ull + (std::uint64_t)p.gid[k] + 0x632be59bd9b4e019ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    z ^= z >> 31;
    if ((double)(z >> 11) * 0x1.0p-53 >= sp.heavy_fraction || p.inv_m[k] == 0) continue;
    p.m[k] *= sp.mass_ratio;
    p.I[k] *= sp.mass_ratio;
    p.inv_m[k] /= sp.mass_ratio;
    p.inv_I[k] /= sp.mass_ratio;
    ++heavy;
  }
  return heavy;
}

PetscErrorCode SceneApplyWallOptions(const SceneParams &sp, Scene *s, std::string *what)
{
  PetscFunctionBeginUser;
  std::string msg;
  char buf[256];  // std::snprintf: plain %g (PetscSNPrintf writes 2 as "2.")
  if (sp.mu_wall_set) {
    PetscCheck(sp.mu_wall >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_mu_wall %g must be >= 0", sp.mu_wall);
    std::string was;
    for (Wall &w : s->walls) {
      std::snprintf(buf, sizeof(buf), "%s%s %g", was.empty() ? "" : ", ", w.name.c_str(), w.mu);
      was += buf;
      w.mu = sp.mu_wall;
    }
    s->mat.mu_w = sp.mu_wall;
    std::snprintf(buf, sizeof(buf), "-cd_mu_wall %g on %d wall(s)", sp.mu_wall, (int)s->walls.size());
    msg += buf;
    if (!was.empty()) msg += " (was " + was + ")";
  }
  if (sp.wall_mass_set) {
    PetscCheck(sp.wall_mass > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
               "-cd_wall_mass %g: on a restart (-cd_load) the mass of the free walls must be given (> 0)", sp.wall_mass);
    std::string was;
    int nfree = 0;
    for (Wall &w : s->walls) {
      if (!w.free()) continue;  // fixed (infinite-mass) walls stay fixed
      std::snprintf(buf, sizeof(buf), "%s%s %g", was.empty() ? "" : ", ", w.name.c_str(), w.mass);
      was += buf;
      w.mass = sp.wall_mass;
      ++nfree;
    }
    std::snprintf(buf, sizeof(buf), "%s-cd_wall_mass %g on %d free wall(s)", msg.empty() ? "" : "; ", sp.wall_mass, nfree);
    msg += buf;
    if (!was.empty()) msg += " (was " + was + ")";
  }
  if (sp.velocity_set) {
    PetscCheck(std::isfinite(sp.velocity), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_velocity %g must be finite", sp.velocity);
    std::string was;
    int nh = 0;
    for (Wall &w : s->walls) {
      if (w.axis != 1) continue;
      std::snprintf(buf, sizeof(buf), "%s%s %g", was.empty() ? "" : ", ", w.name.c_str(), w.v_tangent);
      was += buf;
      w.v_tangent = w.side > 0 ? -sp.velocity : +sp.velocity;
      ++nh;
    }
    std::snprintf(buf, sizeof(buf), "%s-cd_velocity %g on %d horizontal wall(s) (bottom -V, top +V)", msg.empty() ? "" : "; ", sp.velocity, nh);
    msg += buf;
    if (!was.empty()) msg += " (was " + was + ")";
  }
  if (what) *what = msg;
  PetscFunctionReturn(0);
}

namespace {

// Bytes this process may still allocate: the least of the address-space and data limits
// (ulimit -v, -d) minus what it maps already, and the node's available memory and swap
// shared by the ranks on the node. Infinity when nothing can be read.
double allocatable_bytes(MPI_Comm comm)
{
  double avail = INFINITY;
  long page = sysconf(_SC_PAGESIZE);
  double mapped = 0;
  if (std::FILE *f = std::fopen("/proc/self/statm", "r")) {
    unsigned long vm = 0;
    if (std::fscanf(f, "%lu", &vm) == 1) mapped = (double)vm * page;
    std::fclose(f);
  }
  for (int res : {RLIMIT_AS, RLIMIT_DATA}) {
    struct rlimit rl;
    if (getrlimit(res, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY) avail = std::min(avail, (double)rl.rlim_cur - mapped);
  }
  if (std::FILE *f = std::fopen("/proc/meminfo", "r")) {
    char key[64];
    unsigned long kb = 0;
    double mem = -1, swap = 0;
    while (std::fscanf(f, "%63s %lu kB", key, &kb) == 2) {
      if (!std::strcmp(key, "MemAvailable:")) mem = 1024.0 * kb;
      if (!std::strcmp(key, "SwapFree:")) swap = 1024.0 * kb;
    }
    std::fclose(f);
    if (mem >= 0) {
      MPI_Comm node;
      int local = 1;
      if (MPI_Comm_split_type(comm, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node) == MPI_SUCCESS) {
        MPI_Comm_size(node, &local);
        MPI_Comm_free(&node);
      }
      avail = std::min(avail, (mem + swap) / local);
    }
  }
  return avail;
}

// Every rank builds the whole scene before the decomposition keeps its share: refuse a
// scene that cannot fit before building it. kBytesPerDisk is below the peak RSS per disk
// of the leanest scene (chain, 10^6 disks: 560 B), so the check never refuses a scene
// that would fit; an allocation that fails later still ends with a clear message (RunApp).
PetscErrorCode check_memory(const SceneParams &sp)
{
  constexpr double kBytesPerDisk = 512;
  PetscFunctionBeginUser;
  const double need = kBytesPerDisk * (double)sp.n;
  double avail = allocatable_bytes(PETSC_COMM_WORLD);
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &avail, 1, MPI_DOUBLE, MPI_MIN, PETSC_COMM_WORLD));
  const double GiB = 1024.0 * 1024.0 * 1024.0;
  PetscCheck(need <= avail, PETSC_COMM_WORLD, PETSC_ERR_MEM,
             "cannot allocate %.3g GiB for scene %s with %" PetscInt_FMT " disks (at least %.0f bytes per disk on every rank), more than the %.3g GiB this process may allocate (memory limit, available memory per rank)",
             need / GiB, sp.name.c_str(), sp.n, kBytesPerDisk, avail / GiB);
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode SceneBuild(const SceneParams &sp, Scene *s)
{
  SceneBuilder fn = nullptr;
  PetscFunctionBeginUser;
  PetscCall(SceneRegisterAll());
  PetscCall(PetscFunctionListFind(SceneList, sp.name.c_str(), &fn));
  PetscCheck(fn, PETSC_COMM_WORLD, PETSC_ERR_ARG_UNKNOWN_TYPE, "Unknown scene -cd_scene %s (see -help for the list)", sp.name.c_str());
  PetscCheck(sp.n >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_n %" PetscInt_FMT " must be >= 1", sp.n);
  PetscCheck(sp.dt > 0 && std::isfinite(sp.dt), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_dt %g must be positive", sp.dt);
  PetscCheck(sp.mu >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_mu %g must be >= 0", sp.mu);
  PetscCheck(sp.mu_wall >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_mu_wall %g must be >= 0", sp.mu_wall);
  PetscCheck(sp.mu_roll >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_mu_roll %g must be >= 0", sp.mu_roll);
  PetscCheck(sp.pressure > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_pressure %g must be positive", sp.pressure);
  PetscCheck(sp.force >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_force %g must be >= 0", sp.force);
  PetscCheck(sp.aspect > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_aspect %g must be positive", sp.aspect);
  PetscCheck(sp.dmin > 0 && sp.dmin <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_dmin %g must lie in (0, 1]", sp.dmin);
  PetscCheck(sp.wall_mass >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_wall_mass %g must be >= 0", sp.wall_mass);
  PetscCheck(sp.mass_ratio > 0 && std::isfinite(sp.mass_ratio), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_mass_ratio %g must be positive", sp.mass_ratio);
  PetscCheck(sp.heavy_fraction >= 0 && sp.heavy_fraction <= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_heavy_fraction %g must lie in [0, 1]", sp.heavy_fraction);
  PetscCheck(sp.prep_gravity > 0 && std::isfinite(sp.prep_gravity), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "-cd_prep_gravity %g must be positive", sp.prep_gravity);
  PetscCall(check_memory(sp));
  *s = Scene();
  s->name = sp.name;
  s->dt = sp.dt;
  s->mat.mu_p = sp.mu;
  s->mat.mu_w = sp.mu_wall;
  s->mat.mu_r = sp.mu_roll;
  s->pressure = sp.pressure;
  PetscCall(fn(sp, s));
  s->mat.mu_r = sp.mu_roll;
  s->dt = sp.dt;
  s->p.n_native = s->p.size();
  s->n_global = s->p.size();
  SceneApplyMassRatio(sp, s);
  PetscCall(SceneValidate(*s));
  PetscFunctionReturn(0);
}

PetscErrorCode SceneValidate(const Scene &s)
{
  PetscFunctionBeginUser;
  const Particles &p = s.p;
  PetscCheck(s.dt > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Time step %g must be positive", s.dt);
  PetscCheck(s.mat.mu_p >= 0 && s.mat.mu_r >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Friction coefficients must be >= 0");
  for (PetscInt k = 0; k < p.size(); ++k) {
    PetscCheck(p.r[k] > 0 && std::isfinite(p.r[k]), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Particle %" PetscInt_FMT " has radius %g", p.gid[k], p.r[k]);
    PetscCheck(p.m[k] > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Particle %" PetscInt_FMT " has mass %g", p.gid[k], p.m[k]);
    PetscCheck(std::isfinite(p.x[k]) && std::isfinite(p.y[k]), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Particle %" PetscInt_FMT " has a non-finite position", p.gid[k]);
  }
  for (size_t a = 0; a < s.walls.size(); ++a) {
    const Wall &wa = s.walls[a];
    PetscCheck(wa.mu >= 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Wall %s has mu %g < 0", wa.name.c_str(), wa.mu);
    PetscCheck(!(wa.free() && wa.mass <= 0), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Wall %s has mass %g", wa.name.c_str(), wa.mass);
    for (size_t b = 0; b < s.walls.size(); ++b) {
      const Wall &wb = s.walls[b];
      if (a == b || wa.axis != wb.axis || wa.side != +1 || wb.side != -1) continue;
      PetscCheck(wb.pos - wa.pos >= 2 * p.max_radius() * (1 - 1e-12), PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
                 "Walls %s (at %g) and %s (at %g) overlap or leave less than one particle diameter between them",
                 wa.name.c_str(), wa.pos, wb.name.c_str(), wb.pos);
    }
    for (PetscInt k = 0; k < p.size(); ++k) {
      const double c = wa.axis == 1 ? p.y[k] : p.x[k];
      PetscCheck(wa.side * (c - wa.pos) > 0, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE,
                 "Particle %" PetscInt_FMT " lies on the wrong side of wall %s", p.gid[k], wa.name.c_str());
    }
  }
  PetscFunctionReturn(0);
}

} // namespace nscd

namespace nscd {
PetscErrorCode SceneTileX(const Scene &base, PetscInt copies, Scene *out)
{
  PetscFunctionBeginUser;
  PetscCheck(base.box.periodic_x, PETSC_COMM_WORLD, PETSC_ERR_ARG_WRONG, "Only a scene periodic in x can be tiled");
  PetscCheck(copies >= 1, PETSC_COMM_WORLD, PETSC_ERR_ARG_OUTOFRANGE, "Tile count must be >= 1");
  const Particles &p = base.p;
  const double Lx = base.box.Lx();
  *out = base;
  out->p.clear();
  out->p.resize(p.size() * copies);
  for (PetscInt c = 0; c < copies; ++c)
    for (PetscInt k = 0; k < p.size(); ++k) {
      const PetscInt q = c * p.size() + k;
      out->p.copy(q, p, k);  // every field of the particle table (scene.hpp)
      out->p.gid[q] = q;
      out->p.x[q] = p.x[k] + c * Lx;
    }
  out->p.n_native = out->p.size();
  out->n_global = out->p.size();
  out->box.xhi = base.box.xlo + copies * Lx;
  for (Wall &w : out->walls) {
    w.force *= copies;
    if (w.free()) w.mass *= copies;
  }
  PetscFunctionReturn(0);
}
} // namespace nscd
