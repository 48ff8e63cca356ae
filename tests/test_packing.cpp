// The "grow" preparation of packings (scenes/packing.hpp, issue 12 part 1): the prepared
// packing, as written by -cd_packing_save, is a CD equilibrium under the confining
// pressure. Checked independently of the builder's own report: the file is read back, its
// contacts detected again, its impulses put on them, and then
//   * the natural-map error of the stored impulses (no sweep) is <= 1e-4,
//   * the largest overlap is <= 1e-3 d,
//   * both walls carry P Lx within 2% (the load path reaches the bottom),
//   * one CD step warm-started from them converges at once and moves nothing.
// Small (the fig97_small preset: 500 disks, Lx = 20; ~3 s); the full sizes are measured in
// docs/performance.md. Also: bad preset names and parameters are errors.
#include "nscd/io/io.hpp"
#include "nscd/scenes/packing.hpp"
#include "nscd/sim/sim.hpp"
#include "nscd_test.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <string>

using namespace nscd;

namespace {

std::string tmp_base(const std::string &tag)
{
  const char *b = std::getenv("NSCD_BINARY_DIR");
  return std::string(b ? b : "/tmp") + "/test_packing_" + tag + "_" + std::to_string(getpid());
}

// Normal force on each wall (sum of rn / dt over its contacts).
std::vector<double> wall_normal(const Scene &s, const Contacts &c)
{
  std::vector<double> f(s.walls.size(), 0.0);
  for (PetscInt k = 0; k < c.pw.size(); ++k) f[c.pw.row[k].j] += c.pw.row[k].rn / s.dt;
  return f;
}

} // namespace

TEST(PackingGrow, PresetIsACdEquilibrium)
{
  SceneParams sp;
  ASSERT_EQ(PackingPresetApply("fig97_small", &sp), 0);
  EXPECT_EQ(sp.name, "packing");
  EXPECT_EQ(sp.n, 500);
  EXPECT_EQ(sp.lx, 20.0);
  EXPECT_STREQ(PackingPrepResolved(sp), "grow");
  sp.prep_quiet = PETSC_TRUE;
  const std::string base = tmp_base("small");
  sp.packing_save = base;
  Scene s;
  ASSERT_EQ(SceneBuild(sp, &s), 0);
  ASSERT_EQ(s.p.size(), 500);
  EXPECT_FALSE(s.prep_capped);
  EXPECT_DOUBLE_EQ(s.box.Lx(), 20.0);
  ASSERT_EQ(s.walls.size(), 2u);
  const double Lx = s.box.Lx(), Ly = s.walls[1].pos - s.walls[0].pos;
  double area = 0;
  for (PetscInt k = 0; k < s.p.size(); ++k) {
    area += M_PI * s.p.r[k] * s.p.r[k];
    EXPECT_EQ(s.p.vx[k], 0.0);
  }
  const double phi = area / (Lx * Ly);
  EXPECT_GT(phi, 0.82) << "solid fraction";
  EXPECT_LT(phi, 0.86) << "solid fraction";

  // The written packing, read back on its own.
  Scene f;
  f.mat = s.mat;
  f.pressure = s.pressure;
  WarmStart warm;
  ASSERT_EQ(read_snapshot(base + ".h5", -1, f, PETSC_COMM_SELF, &warm), 0);
  ASSERT_EQ(f.p.size(), s.p.size());
  for (PetscInt k = 0; k < f.p.size(); ++k) {
    EXPECT_EQ(f.p.gid[k], s.p.gid[k]);
    EXPECT_EQ(f.p.x[k], s.p.x[k]);
    EXPECT_EQ(f.p.y[k], s.p.y[k]);
  }
  EXPECT_EQ(f.walls[1].pos, s.walls[1].pos);
  Contacts c;
  DetectOptions dopt;
  ASSERT_EQ(detect_contacts(f, c, dopt, dopt.margin, nullptr), 0);
  PetscInt found = 0;
  ASSERT_EQ(apply_warm_start(warm, c, &found), 0);
  // Every stored contact that carries a force is found again (a few open ones, detected
  // with the step's larger range, may not be).
  double rn_stored = 0, rn_found = 0;
  for (PetscInt k = 0; k < warm.size(); ++k) rn_stored += warm.rn[k];
  for (const ContactList *L : {&c.pp, &c.pw})
    for (PetscInt k = 0; k < L->size(); ++k) rn_found += L->row[k].rn;
  EXPECT_GE(found, warm.size() - 10);
  EXPECT_NEAR(rn_found, rn_stored, 1e-12 * rn_stored) << "impulses of the contacts found again";
  double overlap = 0;
  for (const ContactList *L : {&c.pp, &c.pw})
    for (double g : L->gap) overlap = std::max(overlap, -g);
  EXPECT_LE(overlap, 1e-3) << "largest overlap (d = 1)";
  const std::vector<double> fw = wall_normal(f, c);
  const double PLx = sp.pressure * Lx;
  EXPECT_NEAR(fw[0] / PLx, 1.0, 0.02) << "bottom wall";
  EXPECT_NEAR(fw[1] / PLx, 1.0, 0.02) << "top wall";
  {
    NcpProblem P;
    ASSERT_EQ(P.assemble(f, c, PETSC_COMM_SELF), 0);
    EXPECT_LE(nscd_test::residual_error(P), 1e-4) << "natural-map error of the stored impulses";
  }

  // One step from it, warm-started: converged at once, nothing moves.
  Simulation sim;
  sim.comm = PETSC_COMM_SELF;
  sim.scene = f;
  sim.memory.store(c);
  sim.solver.tol = 1e-4;
  sim.solver.max_sweeps = 1000;
  ASSERT_EQ(sim.setup(), 0);
  const double top0 = sim.scene.walls[1].pos;
  ASSERT_EQ(sim.step(), 0);
  EXPECT_EQ(sim.last.solve.status, SolveStatus::Converged);
  EXPECT_LE(sim.last.solve.sweeps, 100);
  EXPECT_LE(sim.last.solve.error, 1e-4);
  EXPECT_LE(sim.last.max_penetration, 1e-3);
  EXPECT_LT(sim.kinetic_energy() / sim.scene.p.size(), 1e-10);
  EXPECT_LT(std::abs(sim.scene.walls[1].pos - top0), 1e-6);
  std::remove((base + ".h5").c_str());
  std::remove((base + ".xdmf").c_str());
}

// auto grows from kGrowAutoDisks = 1000 disks on (session 9; 4096 before), where the
// compression no longer comes to rest within its 5000-step cap (1000 disks: capped at 5000
// steps, 6.5 s; grow 0.9 s, docs/performance.md): the default 1000-disk packing is grown,
// at rest (not capped) and as dense as the preset's.
TEST(PackingGrow, AutoGrowsFrom1000Disks)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = 999;
  EXPECT_STREQ(PackingPrepResolved(sp), "compress");
  sp.n = 1000;
  EXPECT_STREQ(PackingPrepResolved(sp), "grow");
  sp.packing_prep = "compress";
  EXPECT_STREQ(PackingPrepResolved(sp), "compress");
  sp.packing_prep = "auto";
  sp.prep_quiet = PETSC_TRUE;
  Scene s;
  ASSERT_EQ(SceneBuild(sp, &s), 0);
  ASSERT_EQ(s.p.size(), 1000);
  EXPECT_FALSE(s.prep_capped);
  ASSERT_EQ(s.walls.size(), 2u);
  double area = 0;
  for (PetscInt k = 0; k < s.p.size(); ++k) area += M_PI * s.p.r[k] * s.p.r[k];
  const double phi = area / (s.box.Lx() * (s.walls[1].pos - s.walls[0].pos));
  EXPECT_GT(phi, 0.82) << "solid fraction";
  EXPECT_LT(phi, 0.86) << "solid fraction";
}

TEST(PackingGrow, BadParametersAreRejected)
{
  SceneParams sp;
  EXPECT_NE(PackingPresetApply("fig97_huge", &sp), 0);
  EXPECT_TRUE(sp.preset.empty());
  Scene s;
  sp.n = 200;
  sp.prep_quiet = PETSC_TRUE;
  sp.packing_prep = "nosuch";
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp.packing_prep = "grow";
  sp.grow_momentum = 1.5;
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp.grow_momentum = 0.5;
  sp.lx = 3;  // narrower than 4 diameters
  EXPECT_NE(SceneBuild(sp, &s), 0);
  sp.lx = 0;
  sp.packing_load = 0.5;
  EXPECT_NE(SceneBuild(sp, &s), 0);
}
