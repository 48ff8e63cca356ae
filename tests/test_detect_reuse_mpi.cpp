// The reused candidate list of the detection (detect.hpp, CandidateList; issue 13, part 3),
// on 1-4 ranks:
//  * a gas, a packing and a shear cell stepped twice from the same state, once with the
//    list (-cd_detect_reuse on) and once with the full cell search at every step: after
//    every step the contact rows of every rank (keys, gaps, bodies, normals, and the
//    warm-started then solved impulses) and every particle are bit for bit the same, and
//    the list was reused at most steps (the contact order is kept, so the trajectories are
//    bitwise equal, not only to round-off);
//  * one rank, against the O(N^2) brute force: a body moved by more than half the skin
//    toward another forces a rebuild and the new pair is found; moves within half the skin
//    keep the list and still find every pair; a re-sort of the particles (remap by id) and
//    particles that were not there at the build (taken in, or a rebuild when many) keep the
//    contacts exact.
// All assertions are collective (nscd_test.hpp).
#include "nscd/decompose/distribute.hpp"
#include "nscd/scenes/scenes.hpp"
#include "nscd_test.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

using namespace nscd;

using nscd_test::world_size;

namespace {

bool same_double(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

// Every row of two contact lists bit for bit (owned and foreign rows, their order included).
bool same_list(const ContactList &a, const ContactList &b, bool impulses)
{
  if (a.size() != b.size() || a.n_owned != b.n_owned) return false;
  for (PetscInt k = 0; k < a.size(); ++k) {
    const ContactRow &x = a.row[k], &y = b.row[k];
    if (a.key[k] != b.key[k] || !same_double(a.gap[k], b.gap[k]) || x.i != y.i || x.j != y.j || !same_double(x.nx, y.nx) ||
        !same_double(x.ny, y.ny))
      return false;
    if (impulses && (!same_double(x.rn, y.rn) || !same_double(x.rt, y.rt))) return false;
  }
  return true;
}

bool same_particles(const Particles &a, const Particles &b)
{
  if (a.size() != b.size() || a.n_native != b.n_native) return false;
  for (PetscInt k = 0; k < a.size(); ++k)
    if (a.gid[k] != b.gid[k] || !same_double(a.x[k], b.x[k]) || !same_double(a.y[k], b.y[k]) || !same_double(a.vx[k], b.vx[k]) ||
        !same_double(a.vy[k], b.vy[k]) || !same_double(a.w[k], b.w[k]) || !same_double(a.theta[k], b.theta[k]))
      return false;
  return true;
}

struct Pair {
  Simulation sim;
  std::unique_ptr<Distributed> dist;
};

PetscErrorCode SetUp(const Scene &base, DetectReuse reuse, Pair *p)
{
  PetscFunctionBeginUser;
  p->sim.comm = PETSC_COMM_WORLD;
  p->sim.scene = base;
  p->sim.detect_opts.reuse = reuse;
  PetscCall(p->sim.setup());
  if (world_size() > 1) {
    DecomposeOptions o;
    o.type = "orb";
    o.lb_by_contacts = PETSC_TRUE;  // deterministic balancing: both runs move the same cuts
    o.lb_threshold = 0.02;
    PetscCall(DistributedSetup(p->sim, o, &p->dist));
  }
  PetscFunctionReturn(0);
}

struct ReuseCheck {
  bool contacts_ok = true, particles_ok = true;
  PetscInt reuses = 0, builds = 0, remaps = 0, steps = 0;
  PetscInt max_contacts = 0;
};

// Steps the scene with and without the list; compares after every step.
PetscErrorCode RunBoth(const Scene &base, PetscInt steps, ReuseCheck *chk)
{
  PetscFunctionBeginUser;
  Pair on, off;
  PetscCall(SetUp(base, DetectReuse::On, &on));
  PetscCall(SetUp(base, DetectReuse::Off, &off));
  for (PetscInt k = 0; k < steps; ++k) {
    PetscCall(on.sim.step());
    PetscCall(off.sim.step());
    chk->contacts_ok = chk->contacts_ok && same_list(on.sim.contacts.pp, off.sim.contacts.pp, true) &&
                       same_list(on.sim.contacts.pw, off.sim.contacts.pw, true);
    chk->particles_ok = chk->particles_ok && same_particles(on.sim.scene.p, off.sim.scene.p);
    chk->max_contacts = std::max(chk->max_contacts, on.sim.last.contacts);
  }
  PetscInt l[3] = {on.sim.candidates.reuses, on.sim.candidates.builds, on.sim.candidates.remaps}, g[3];
  PetscCallMPI(MPI_Allreduce(l, g, 3, MPIU_INT, MPI_SUM, PETSC_COMM_WORLD));
  chk->reuses = g[0];
  chk->builds = g[1];
  chk->remaps = g[2];
  chk->steps = steps * world_size();
  PetscFunctionReturn(0);
}

void ExpectSame(const char *name, const ReuseCheck &c)
{
  PetscPrintf(PETSC_COMM_WORLD, "%-8s ranks %d: %d rank-steps, list builds %d, reuses %d, remaps %d, contacts up to %d\n", name, world_size(),
              (int)c.steps, (int)c.builds, (int)c.reuses, (int)c.remaps, (int)c.max_contacts);
  NSCD_EXPECT_ALL(c.contacts_ok);
  NSCD_EXPECT_ALL(c.particles_ok);
  NSCD_EXPECT_ALL(c.max_contacts > 0);
  NSCD_EXPECT_ALL(c.reuses > c.steps / 2);  // the list is used, not rebuilt at every step
}

} // namespace

TEST(DetectReuse, GasSameContactsAndTrajectory)
{
  SceneParams sp;
  sp.name = "gas";
  sp.n = nscd_test::sized<PetscInt>(3000, 600);
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  ReuseCheck c;
  ASSERT_EQ(RunBoth(base, nscd_test::sized<PetscInt>(60, 20), &c), 0);
  ExpectSame("gas", c);
  NSCD_EXPECT_ALL(c.builds > world_size());  // the fast disks make it rebuild
}

TEST(DetectReuse, PackingSameContactsAndTrajectory)
{
  SceneParams sp;
  sp.name = "packing";
  sp.n = nscd_test::sized<PetscInt>(400, 150);
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  ReuseCheck c;
  ASSERT_EQ(RunBoth(base, nscd_test::sized<PetscInt>(30, 10), &c), 0);
  ExpectSame("packing", c);
}

TEST(DetectReuse, ShearSameContactsAndTrajectory)
{
  SceneParams sp;
  sp.name = "shear";
  sp.n = nscd_test::sized<PetscInt>(300, 120);
  sp.velocity = 2.0;  // fast walls: disks cross the cuts (migration) and the list is rebuilt
  Scene base;
  ASSERT_EQ(SceneBuild(sp, &base), 0);
  ReuseCheck c;
  ASSERT_EQ(RunBoth(base, nscd_test::sized<PetscInt>(60, 20), &c), 0);
  ExpectSame("shear", c);
}

namespace {

// A loose box of disks (radius 0.5), not periodic, no walls.
Scene LooseDisks(PetscInt n, std::uint64_t seed)
{
  Scene s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  const PetscInt m = (PetscInt)std::ceil(std::sqrt((double)n));
  s.box = Box{0.0, 1.3 * m, 0.0, 1.3 * m, false};
  for (PetscInt k = 0; k < n; ++k) s.p.add_disk(k, 1.3 * (k % m) + 0.65 + 0.1 * (U(rng) - 0.5), 1.3 * (k / m) + 0.65 + 0.1 * (U(rng) - 0.5), 0.5, 1.0);
  s.n_global = n;
  s.dt = 0.01;
  return s;
}

// The full search's rows, as a sorted list of (key, gap) for a comparison with brute force.
std::vector<std::pair<std::uint64_t, double>> KeyGaps(const Contacts &c)
{
  std::vector<std::pair<std::uint64_t, double>> v;
  for (const ContactList *L : {&c.pp, &c.pw})
    for (PetscInt k = 0; k < L->size(); ++k) v.push_back({L->key[k], L->gap[k]});
  std::sort(v.begin(), v.end());
  return v;
}

} // namespace

TEST(DetectReuse, MovesBeyondHalfTheSkinRebuild)
{
  if (world_size() > 1) GTEST_SKIP() << "one-rank kernel test";
  DetectOptions o;
  o.reuse = DetectReuse::On;
  o.skin = 0.1;
  const double range = 0.01;
  // Two disks at a gap just beyond range + skin: not in the list.
  Scene s;
  s.box = Box{-5, 5, -5, 5, false};
  s.p.add_disk(0, 0.0, 0.0, 0.5, 1.0);
  s.p.add_disk(1, 1.0 + range + o.skin + 1e-3, 0.0, 0.5, 1.0);
  s.p.add_disk(2, -3.0, 3.0, 0.5, 1.0);
  s.n_global = 3;
  CandidateList cl;
  Contacts c, ref;
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  EXPECT_EQ(c.pp.size(), 0);
  EXPECT_EQ(cl.builds, 1);
  EXPECT_EQ((PetscInt)cl.a.size(), 0);
  // Moved by 0.49 skin each toward the other: the gap shrinks by 0.98 skin, still beyond
  // range: the list is kept and (rightly) holds no pair.
  s.p.x[0] += 0.049;
  s.p.x[1] -= 0.049;
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  EXPECT_EQ(cl.builds, 1);
  EXPECT_EQ(cl.reuses, 1);
  EXPECT_EQ(c.pp.size(), 0);
  // One body moved by 0.6 skin more: now within range, and more than half the skin from
  // its build position. A stale list would miss the pair; the half-skin rule rebuilds.
  s.p.x[1] -= 0.06;
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  detect_brute_force(s, ref, range);
  ASSERT_EQ(ref.pp.size(), 1);
  EXPECT_EQ(cl.builds, 2);
  EXPECT_EQ(cl.rebuild_moved, 1);
  ASSERT_EQ(c.pp.size(), 1);
  EXPECT_EQ(c.pp.key[0], ref.pp.key[0]);
  EXPECT_EQ(c.pp.gap[0], ref.pp.gap[0]);
  // A growing radius counts as a displacement too.
  const PetscInt b0 = cl.builds;
  s.p.r[2] += 0.06;
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  EXPECT_EQ(cl.builds, b0 + 1);
  // A larger range than the build's eats into the skin.
  const PetscInt b1 = cl.builds;
  ASSERT_EQ(detect_contacts(s, c, o, range + 0.5 * o.skin, nullptr, nullptr, &cl), 0);
  EXPECT_EQ(cl.builds, b1);  // range + 2 D = 0.06 <= 0.11: kept
  ASSERT_EQ(detect_contacts(s, c, o, range + 1.01 * o.skin, nullptr, nullptr, &cl), 0);
  EXPECT_EQ(cl.builds, b1 + 1);
}

TEST(DetectReuse, RandomMovesMatchBruteForce)
{
  if (world_size() > 1) GTEST_SKIP() << "one-rank kernel test";
  Scene s = LooseDisks(400, 7);
  DetectOptions o;
  o.reuse = DetectReuse::On;
  o.skin = 0.05;
  const double range = 0.02;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> N(0, 1);
  CandidateList cl;
  Contacts c, ref, full;
  bool ok = true, order_ok = true;
  PetscInt contacts = 0;
  for (int step = 0; step < 200; ++step) {
    for (PetscInt k = 0; k < s.p.size(); ++k) {
      s.p.x[k] += 0.004 * N(rng);
      s.p.y[k] += 0.004 * N(rng);
    }
    if (step % 17 == 5) {  // a permutation (as a re-sort by cell): the list is remapped by id
      const Particles tmp = s.p;
      for (PetscInt k = 0; k < tmp.size(); ++k) s.p.copy(k, tmp, tmp.size() - 1 - k);
    }
    ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
    detect_brute_force(s, ref, range);
    ok = ok && KeyGaps(c) == KeyGaps(ref);
    DetectOptions off = o;
    off.reuse = DetectReuse::Off;
    ASSERT_EQ(detect_contacts(s, full, off, range, nullptr), 0);
    order_ok = order_ok && same_list(c.pp, full.pp, false);
    contacts += c.pp.size();
  }
  EXPECT_TRUE(ok);
  EXPECT_TRUE(order_ok);  // and in the full search's order
  EXPECT_GT(contacts, 0);
  EXPECT_GT(cl.builds, 2);
  EXPECT_GT(cl.reuses, 100);
  EXPECT_GT(cl.remaps, 0);
  // A particle that was not there at the build (a new ghost): taken into the list with its
  // pairs, no rebuild; it moves on with the others and its pairs stay exact.
  const PetscInt b = cl.builds;
  s.p.add_disk(100000, s.p.x[0] + 1.0 + 0.5 * range, s.p.y[0], 0.5, 1.0);
  s.p.add_disk(100001, s.p.x[0], s.p.y[0] + 1.0 + 0.5 * range, 0.5, 1.0);
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  detect_brute_force(s, ref, range);
  EXPECT_EQ(cl.inserted, 2);
  EXPECT_TRUE(KeyGaps(c) == KeyGaps(ref));
  bool after_ok = true;
  for (int step = 0; step < 20; ++step) {
    for (PetscInt k = 0; k < s.p.size(); ++k) {
      s.p.x[k] += 0.004 * N(rng);
      s.p.y[k] += 0.004 * N(rng);
    }
    ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
    detect_brute_force(s, ref, range);
    after_ok = after_ok && KeyGaps(c) == KeyGaps(ref);
  }
  EXPECT_TRUE(after_ok);
  // Many new particles at once (more than n / 8): a rebuild.
  const PetscInt nb = cl.builds, n0 = s.p.size();
  for (PetscInt k = 0; k < n0 / 4; ++k) s.p.add_disk(200000 + k, s.p.x[k] + 0.3, s.p.y[k] + 0.3, 0.3, 1.0);
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  detect_brute_force(s, ref, range);
  EXPECT_EQ(cl.builds, nb + 1);
  EXPECT_GE(cl.rebuild_new, 1);
  EXPECT_TRUE(KeyGaps(c) == KeyGaps(ref));
  s.p.resize(n0);
  s.p.n_native = n0;
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  // A particle removed (it left the rank): the list is remapped, not rebuilt.
  s.p.copy(0, s.p, s.p.size() - 1);
  s.p.resize(s.p.size() - 1);
  s.p.n_native = s.p.size();
  const PetscInt b2 = cl.builds;
  ASSERT_EQ(detect_contacts(s, c, o, range, nullptr, nullptr, &cl), 0);
  detect_brute_force(s, ref, range);
  EXPECT_EQ(cl.builds, b2);
  EXPECT_TRUE(KeyGaps(c) == KeyGaps(ref));
  EXPECT_GE(b2, b);
}
