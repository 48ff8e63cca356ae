#!/usr/bin/python3
"""Work-precision study (issue 4): natural-map error ||F||/||q|| reached against solve time
and against sweeps, one point per tolerance, for every solver variant, on dense packings
of 10^3, 10^4 and 10^5 disks (particle path, nscd-sim, one step's NCP with the forces
from scratch, mu = mu_wall = 0.5), on frictionless copies of the 10^3 and 10^4 packings
(with the vi reference) and on the FCLIB files (assembled path, nscd-solve: nlgs and
jacobi with their default Anderson acceleration and plain, apgd).

Every timed point is the MINIMUM solve time over --reps repetitions (default 3; this
machine is shared); sweeps and error are deterministic and are checked to agree between
repetitions. 4-rank runs (oversubscribed on 2 cores) are run once and report sweeps only.

Per series (problem, variant, ranks) the tolerances 1e-2, 3e-3, ..., 1e-6 (FCLIB: 1e-2, 1e-3, ..., 1e-8)
are run in turn with one sweep cap per problem (10^3: 50 000, 10^4: 10 000, 10^5: 1000,
FCLIB: 10 000; --quick: 10^3 10 000, 10^4 2000); the series stops at the first tolerance
not reached (status max_sweeps or diverged): that last point is the best error within
the cap. A tolerance already met by the previous point's error is that same run (it stops
at the same check) and is not rerun. Error checks every 10 sweeps (-cd_check_interval 10, the default; ~2% of the
sweep time).

Packings (cached in --work): 10^3 and 10^4 disks by the packing scene's compression, then
10 steps at tol 1e-5 (cap 20 000 sweeps) to remove the compression's overlaps (10^4: about
20 min on a loaded 2-core machine, once); 10^5 = the relaxed 10^4 packing tiled 10 times
in x (periodic in x, so the copies join without seams; as nscd-bench tiles), aspect ~10.
Every point then loads the snapshot (-cd_load ... -cd_steps 1 -cd_from_scratch).

Usage: run.py [--build DIR] [--work DIR] [--quick] [--reps 3] [--only p1000,p10000_mu0,fclib,...]
              [--variants "nlgs,newton,..."]
newton (issue 14): FCLIB files and the packings of 10^3 and 10^4 disks on 1 and 2 ranks;
its caps count Newton iterations (FCLIB 500, 10^3 300, 10^4 100).
Writes work_precision.csv (merged: rows of the (problem, variant) series run are replaced); plot.py draws
the figures and the tables of docs/results.md."""
import argparse, csv, json, os, shutil, subprocess, sys, tempfile, time

here = os.path.dirname(os.path.abspath(__file__))
ap = argparse.ArgumentParser()
ap.add_argument("--build", default=os.path.join(here, "../../build"))
ap.add_argument("--work", default=os.path.join(tempfile.gettempdir(), "nscd_wp"))
ap.add_argument("--reps", type=int, default=3)
ap.add_argument("--quick", action="store_true", help="1 repetition, caps / 5, no 10^5, no 4 ranks (4 min here)")
ap.add_argument("--only", default="", help="comma-separated problem keys: p1000 p1000_mu0 p10000 p10000_mu0 p100000 fclib")
ap.add_argument("--csv", default=os.path.join(here, "work_precision.csv"))
ap.add_argument("--variants", default="", help="comma-separated variant names to run (default all); the CSV keeps the other variants' rows")
args = ap.parse_args()
if args.quick:
    args.reps = 1
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
sim, solve = os.path.join(args.build, "nscd-sim"), os.path.join(args.build, "nscd-solve")
os.makedirs(args.work, exist_ok=True)
TOLS = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6]
FCLIB_TOLS = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]  # decades: a process start costs more than most FCLIB solves
FIELDS = ["problem", "disks", "contacts", "variant", "ranks", "budget_kind", "budget", "sweeps", "seconds",
          "seconds_reps", "error", "status", "timed", "load1"]
T0 = time.time()


def log(*a):
    print("[%6.0f s]" % (time.time() - T0), *a, flush=True)


# ---- packings -------------------------------------------------------------------------
def build_packing(n, prep_steps):
    base = os.path.join(args.work, "p%d" % n)
    if not os.path.exists(base + ".h5"):
        log("building the %d-disk packing (compression + 10 relaxation steps)" % n)
        subprocess.run([sim, "-cd_scene", "packing", "-cd_n", str(n), "-cd_prep_steps", str(prep_steps), "-cd_steps", "10",
                        "-cd_tol", "1e-5", "-cd_max_sweeps", "20000", "-cd_output", base, "-cd_quiet"]
                       # the preparation of the published rows (auto grows from 1000 disks on since session 9)
                       + (["-cd_packing_prep", "compress"] if n < 4096 else []),
                       capture_output=True, env=env, check=True)
    return base + ".h5"


def tile_snapshot(src, dst, copies):
    """The last snapshot of src tiled `copies` times in x (as SceneTileX in nscd-bench):
    particles shifted by multiples of Lx with new ids, free walls' mass and force scaled;
    no contacts (the points solve from scratch)."""
    import h5py, numpy as np
    with h5py.File(src, "r") as f, h5py.File(dst + ".tmp", "w") as o:
        for k, v in f.attrs.items():
            o.attrs[k] = v
        g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]
        h = o.create_group("snapshots").create_group("000000")
        for k, v in g.attrs.items():
            h.attrs[k] = v
        assert int(g.attrs["periodic_x"]) == 1, "only a scene periodic in x can be tiled"
        box = np.array(g.attrs["box"], dtype=float)
        Lx = box[1] - box[0]
        p = g["particles"]
        n = p["id"].shape[0]
        q = h.create_group("particles")
        for k in p:
            a = p[k][()]
            if k == "id":
                a = np.concatenate([a + c * n for c in range(copies)])
            elif k == "vertex":
                a = np.arange(n * copies, dtype=a.dtype)
            elif k == "x":
                a = np.concatenate([a + np.array([c * Lx, 0.0, 0.0]) for c in range(copies)])
            else:
                a = np.concatenate([a] * copies)
            q.create_dataset(k, data=a)
        w = h.create_group("walls")
        for k in g["walls"]:
            a = g["walls"][k][()]
            if k in ("force", "contact_force"):
                a = a * copies
            elif k == "mass":
                a = np.where(np.isfinite(a), a * copies, a)
            w.create_dataset(k, data=a)
        box[1] = box[0] + copies * Lx
        h.attrs["box"] = box
        h.attrs["n_particles"] = n * copies
        h.attrs["n_contacts"] = 0
    os.replace(dst + ".tmp", dst)


def frictionless_copy(src, dst):
    """src with the walls' friction set to 0 in every snapshot: with -cd_load the walls
    (their mu included) come from the file, -cd_mu_wall does not reach them."""
    import h5py
    if os.path.exists(dst):
        return dst
    shutil.copyfile(src, dst + ".tmp")
    with h5py.File(dst + ".tmp", "r+") as f:
        for k in f["snapshots"]:
            f["snapshots"][k]["walls"]["mu"][...] = 0.0
    os.replace(dst + ".tmp", dst)
    return dst


# ---- one point ------------------------------------------------------------------------
def mpi(np_):
    return [] if np_ == 1 else ["mpiexec", "-n", str(np_), "--oversubscribe"]


def sim_point(h5, n, opts, np_, tol, cap):
    with tempfile.NamedTemporaryFile(suffix=".json", dir=args.work) as f:
        cmd = mpi(np_) + [sim, "-cd_scene", "packing", "-cd_n", str(n), "-cd_load", h5, "-cd_steps", "1", "-cd_from_scratch",
                          "-cd_tol", "%g" % tol, "-cd_max_sweeps", str(cap), "-cd_check_interval", "10",
                          "-cd_quiet", "-cd_summary", f.name] + opts
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=3600)
        except subprocess.TimeoutExpired:
            return None, "timeout"
        try:  # a diverged solve writes its summary and then exits non-zero (since 9f800de)
            d = json.load(open(f.name))
        except Exception:
            return None, "failed: " + (r.stdout + r.stderr)[-300:]
        if r.returncode and d.get("status_last") != "diverged":
            return None, "failed: " + (r.stdout + r.stderr)[-300:]
    return dict(sweeps=d["sweeps_last"], error=d["error_last"], seconds=d["time_solve"], status=d["status_last"],
                contacts=d["contacts"]), ""


def solve_point(fn, solver, tol, cap, extra=()):
    try:
        r = subprocess.run([solve, fn, "-cd_solver_type", solver, "-cd_tol", "%g" % tol, "-cd_max_sweeps", str(cap)] + list(extra),
                           capture_output=True, text=True, env=env, timeout=600)
        d = json.loads(r.stdout.strip().splitlines()[-1])
    except Exception as e:
        return None, "failed: %s" % e
    status = {"converged": "converged", "max_sweeps": "max_sweeps"}.get(d["status"], d["status"])
    return dict(sweeps=d["sweeps"], error=d["error"], seconds=d["time"], status=status, contacts=d["contacts"]), ""


def series(problem, disks, variant, np_, point, tols, cap, reps, rows):
    """Tolerances in turn until the first one not reached; reps runs per point, min time."""
    prev = None
    for tol in tols:
        if prev is not None and float(prev["error"]) <= tol:
            # The run to this tolerance stops at the same check as the previous one (the
            # iteration is deterministic): the same point, not rerun.
            rows.append(dict(prev, budget="%g" % tol))
            continue
        res = []
        load1 = os.getloadavg()[0]  # the machine is shared: the 1-minute load average at the start of the point
        for k in range(reps):
            d, err = point(tol, cap)
            if d is None:
                log("FAILED", problem, variant, np_, tol, err)
                rows.append(dict(problem=problem, disks=disks, contacts="", variant=variant, ranks=np_, budget_kind="tol",
                                 budget="%g" % tol, sweeps="", seconds="", seconds_reps="", error="", status=err.split(":")[0],
                                 timed="no"))
                return
            res.append(d)
        if len({(d["sweeps"], "%.6e" % d["error"]) for d in res}) > 1:
            log("WARNING: repetitions differ", problem, variant, np_, tol, [(d["sweeps"], d["error"]) for d in res])
        d = res[0]
        secs = [x["seconds"] for x in res]
        rows.append(dict(problem=problem, disks=disks, contacts=d["contacts"], variant=variant, ranks=np_, budget_kind="tol",
                         budget="%g" % tol, sweeps=d["sweeps"], seconds="%.6g" % min(secs),
                         seconds_reps=";".join("%.4g" % s for s in secs), error="%.4e" % d["error"], status=d["status"],
                         timed="yes" if np_ <= 2 else "no", load1="%.1f" % load1))
        prev = rows[-1]
        log(problem, variant, "np%d" % np_, "tol %g" % tol, d["sweeps"], "sweeps", "%.3e" % d["error"], "%.4g s" % min(secs),
            d["status"])
        if d["status"] != "converged":
            return


# ---- the study ------------------------------------------------------------------------
NLGS = ["-cd_solver_type", "nlgs"]
PART_VARIANTS = [  # name, options, ranks
    ("nlgs blocked", NLGS + ["-cd_nlgs_order", "blocked"], (1, 2, 4)),
    ("nlgs fixed", NLGS + ["-cd_nlgs_order", "fixed"], (1,)),
    ("nlgs random", NLGS + ["-cd_nlgs_order", "random"], (1,)),
    ("jacobi omega 0.5", ["-cd_solver_type", "jacobi", "-cd_omega", "0.5"], (1,)),
    ("mixed p 0.01", ["-cd_solver_type", "mixed", "-cd_parallel_fraction", "0.01"], (1,)),
    ("colored", ["-cd_solver_type", "colored"], (2, 4)),
    ("apgd", ["-cd_solver_type", "apgd"], (1, 2, 4)),
]
FRICTIONLESS_VARIANTS = [("nlgs blocked", NLGS + ["-cd_nlgs_order", "blocked"]), ("apgd", ["-cd_solver_type", "apgd"]),
                         ("vi", ["-cd_solver_type", "vi"])]
# FCLIB (nscd-solve): nlgs and jacobi accelerated by the wrapping type anderson (nscd-solve's
# default), and their plain sweeps for reference.
FCLIB_VARIANTS = [("nlgs", "anderson", []), ("jacobi", "anderson", ["-cd_npc_solver_type", "jacobi"]), ("apgd", "apgd", []),
                  ("nlgs plain", "nlgs", []), ("jacobi plain", "jacobi", []), ("newton", "newton", [])]
# newton (issue 14 part 3): the caps count Newton iterations, not sweeps (each a linear
# solve: GMRES + block Jacobi ILU, MUMPS LU after a KSP failure); not on 10^5 disks.
PART_VARIANTS.append(("newton", ["-cd_solver_type", "newton"], (1, 2)))
NEWTON_CAP = {"fclib": 500, 1000: 300, 10000: 100}
want = set(filter(None, args.variants.split(",")))
q = 5 if args.quick else 1
CAPS = {1000: 50000 // q, 10000: 10000 // q, 100000: 1000}  # sweep caps
only = set(filter(None, args.only.split(",")))
if not only:
    only = {"fclib", "p1000", "p1000_mu0", "p10000", "p10000_mu0"} | (set() if args.quick else {"p100000"})

rows_new, done = [], set()


def flush():
    old = []
    if os.path.exists(args.csv):
        old = [r for r in csv.DictReader(open(args.csv)) if (r["problem"], r["variant"]) not in done]
    with open(args.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r in old + rows_new:
            w.writerow({k: r.get(k, "") for k in FIELDS})


if "fclib" in only:
    data = os.path.join(here, "../../tests/data/fclib")
    for fn in sorted(os.listdir(data)):
        if not fn.endswith(".hdf5"):
            continue
        prob = fn.replace(".hdf5", "")
        for name, solver, extra in FCLIB_VARIANTS:
            if want and name not in want:
                continue
            done.add((prob, name))
            series(prob, "", name, 1, lambda tol, cap, fn=fn, s=solver, e=extra: solve_point(os.path.join(data, fn), s, tol, cap, e),
                   FCLIB_TOLS, NEWTON_CAP["fclib"] if name == "newton" else 10000, args.reps, rows_new)
        flush()

h5 = {}
for n in (1000, 10000, 100000):
    keys = {"p%d" % n, "p%d_mu0" % n}
    if not keys & only:
        continue
    if n == 100000:
        src = build_packing(10000, 40000)
        h5[n] = os.path.join(args.work, "p100000_tiled.h5")
        if not os.path.exists(h5[n]):
            tile_snapshot(src, h5[n], 10)
    else:
        h5[n] = build_packing(n, 5000 if n == 1000 else 40000)
    if "p%d" % n in only:
        prob = "packing %d" % n
        for name, opts, ranks in PART_VARIANTS:
            if (want and name not in want) or (name == "newton" and n not in NEWTON_CAP):
                continue
            done.add((prob, name))
            for np_ in ranks:
                if np_ > 1 and n == 1000:
                    continue  # ranks > 1 at 10^4 and 10^5 only
                if np_ == 4 and args.quick:
                    continue
                cap = NEWTON_CAP[n] if name == "newton" else CAPS[n]
                series(prob, n, name, np_, lambda tol, cap, o=opts, np_=np_: sim_point(h5[n], n, o, np_, tol, cap), TOLS, cap,
                       args.reps if np_ <= 2 else 1, rows_new)
                flush()
        if n == 1000 and (not want or "colored" in want):  # colored on one rank is the nlgs blocked sweep: one check
            done.add((prob, "colored"))
            series(prob, n, "colored", 1, lambda tol, cap: sim_point(h5[n], n, ["-cd_solver_type", "colored"], 1, tol, cap),
                   TOLS, CAPS[n], args.reps, rows_new)
            flush()
    if "p%d_mu0" % n in only and n < 100000:
        prob = "packing %d mu 0" % n
        done.add(prob)
        f0 = frictionless_copy(h5[n], h5[n].replace(".h5", "_mu0.h5"))
        for name, opts in FRICTIONLESS_VARIANTS:
            series(prob, n, name, 1,
                   lambda tol, cap, o=opts: sim_point(f0, n, o + ["-cd_mu", "0", "-cd_mu_wall", "0"], 1, tol, cap),
                   TOLS, CAPS[n], args.reps, rows_new)
            flush()
flush()
log("wrote", args.csv)
