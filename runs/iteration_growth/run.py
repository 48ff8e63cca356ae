#!/usr/bin/python3
"""Iteration growth with the number of ranks (thesis 9.5.3, Fig. 9.9).

For the chain (Fig. 9.9a), the square lattice pushed inwards (Fig. 9.9c) and a dense
packing (orb vs metis), one solve from zero impulses to a fixed natural-map tolerance on
Np = 1 ... 32 ranks (oversubscribed: sweep counts do not depend on the machine), with
the thesis's random sequential order. Writes iteration_growth.csv (one row per run:
case, n, np, partition, boundary_fraction p, sweeps, ratio to Np = 1, model) and is
plotted by plot.py. The model is D = D_p p + D_s (1 - p) with D_s / D_p = 1.53, i.e.
N_I(Np) / N_I(1) = 1 / (1 - p (1 - 1/1.53)).

Boundary relaxation -cd_boundary_omega: the chain and lattice rows were measured with 0.9
(the default then; --omega-b-chain-lattice, default 0.9, keeps that recipe); the packing
rows use the current default 0.5 (--omega-b-packing; 0.9 stalls on the packing at 8
ranks, docs/stability.md). The packing is run for orb and metis, with the solver seeds
of --packing-seeds (the sweep count of the random order varies with the seed; ratio =
sweeps / mean sweeps of the seeds at Np = 1), on Np = 1 ... 32.

--replace rewrites only the rows of the cases (and boundary omegas) run and keeps the
others of the CSV; the packing rows of the committed CSV were made by
  run.py --build DIR --cases packing --replace                     (omega_b 0.5, Np 1-32)
  run.py --build DIR --cases packing --replace --omega-b-packing 0.9 --packing-nps 1,2,3,4,6,8 --max-sweeps 3000

Usage: run.py [--quick] [--build DIR] [--cases chain,lattice,packing] [--append | --replace]"""
import argparse, csv, json, os, subprocess, sys, tempfile

ap = argparse.ArgumentParser()
ap.add_argument("--build", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../build"))
ap.add_argument("--quick", action="store_true", help="small sizes only (a few minutes)")
ap.add_argument("--cases", default="chain,lattice,packing", help="comma-separated subset")
ap.add_argument("--append", action="store_true", help="append to iteration_growth.csv")
ap.add_argument("--replace", action="store_true", help="replace the rows of the cases run, keep the others")
ap.add_argument("--omega-b-chain-lattice", default="0.9", help="-cd_boundary_omega of chain and lattice")
ap.add_argument("--omega-b-packing", default=None, help="-cd_boundary_omega of the packing (default: the program's, 0.5)")
ap.add_argument("--packing-seeds", default="1,2,3", help="solver seeds of the packing runs")
ap.add_argument("--max-sweeps", default="2000000", help="sweep cap per solve (a run hitting it is recorded as max_sweeps)")
ap.add_argument("--recompute", action="store_true", help="only recompute the ratio column of the CSV")
ap.add_argument("--packing-nps", default="1,2,3,4,6,8,12,16,24,32", help="rank counts of the packing runs")
args = ap.parse_args()
sim = os.path.join(args.build, "nscd-sim")
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
here = os.path.dirname(os.path.abspath(__file__))
RATIO = 1.53

def run(np_, opts, omega_b):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        cmd = ["mpiexec", "-n", str(np_), "--oversubscribe", sim, "-cd_steps", "1", "-cd_quiet",
               "-cd_nlgs_order", "random", "-cd_convergence", "natural", "-cd_max_sweeps", args.max_sweeps,
               "-cd_check_interval", "10", "-cd_summary", f.name] + opts
        if omega_b is not None:
            cmd += ["-cd_boundary_omega", str(omega_b)]
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if r.returncode != 0:
            print("FAILED:", " ".join(cmd), r.stdout[-500:], r.stderr[-500:], file=sys.stderr)
            return None
        return json.load(open(f.name))

def recompute(path):
    """ratio = sweeps / mean sweeps at Np = 1 over the seeds of the same case, n, partition."""
    rows = list(csv.DictReader(open(path)))
    key = lambda r: (r["case"], r["n"], r["partition"], r.get("boundary_omega"))
    base = {}
    for r in rows:
        if int(r["np"]) == 1:
            base.setdefault(key(r), []).append(int(r["sweeps"]))
    with open(path, "w", newline="") as o:
        w = csv.DictWriter(o, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            b = base.get(key(r))
            if b:
                r["ratio"] = "%.4f" % (int(r["sweeps"]) / (sum(b) / len(b)))
            w.writerow(r)

if args.recompute:
    recompute(os.path.join(here, "iteration_growth.csv"))
    sys.exit(0)
cases = []
chain_n = [64] if args.quick else [64, 128]
for n in chain_n:
    cases.append(("chain", n, "orb", 1, ["-cd_scene", "chain", "-cd_n", str(n), "-cd_tol", "1e-4"]))
lat = [256] if args.quick else [256, 1024]
for n in lat:
    cases.append(("lattice", n, "orb", 1, ["-cd_scene", "lattice", "-cd_n", str(n), "-cd_mu", "0", "-cd_tol", "1e-6"]))
if not args.quick and "packing" in args.cases:
    # One packing, built and relaxed once on one rank, then loaded by every run.
    base = os.path.join(tempfile.mkdtemp(prefix="nscd_ig_"), "packing")
    subprocess.run([sim, "-cd_scene", "packing", "-cd_n", "1000", "-cd_packing_prep", "compress", "-cd_steps", "10", "-cd_tol", "1e-5", "-cd_max_sweeps", "20000",
                    "-cd_output", base, "-cd_quiet"], capture_output=True, env=env, check=True)
    for part in ("orb", "metis"):
        for seed in [int(v) for v in args.packing_seeds.split(",")]:
            cases.append(("packing", 1000, part, seed, ["-cd_scene", "packing", "-cd_n", "1000", "-cd_load", base + ".h5", "-cd_from_scratch",
                                                        "-cd_tol", "1e-3", "-cd_solver_seed", str(seed)]))
nps = [1, 2, 3, 4, 6, 8, 12, 16] if args.quick else [1, 2, 3, 4, 6, 8, 12, 16, 24, 32]

cases = [c for c in cases if c[0] in args.cases.split(",")]
header = ["case", "n", "np", "partition", "seed", "boundary_omega", "boundary_fraction", "sweeps", "ratio", "model", "status", "error"]
path = os.path.join(here, "iteration_growth.csv")
kept = []
if args.replace and os.path.exists(path):
    omega_of = lambda case: (args.omega_b_packing or "0.5") if case == "packing" else args.omega_b_chain_lattice
    run_cases = {(c[0], str(float(omega_of(c[0])))) for c in cases}
    for r in csv.DictReader(open(path)):
        if not r.get("seed"):
            r["seed"] = "1"
        if not r.get("boundary_omega"):
            r["boundary_omega"] = "0.9"  # the rows measured before the column existed
        if (r["case"], str(float(r["boundary_omega"]))) not in run_cases:
            kept.append(r)
out = open(path, "a" if args.append else "w", newline="")
w = csv.writer(out)
if not args.append:
    w.writerow(header)
    for r in kept:
        w.writerow([r[k] for k in header])
base1 = {}  # (case, n, partition) -> sweeps at Np = 1 of every seed
groups = []  # (case, n, partition) in order; Np outer, seeds inner, so that Np = 1 of all seeds comes first
for c in cases:
    if c[:3] not in groups:
        groups.append(c[:3])
jobs = []
for g in groups:
    gc = [c for c in cases if c[:3] == g]
    for np_ in ([int(v) for v in args.packing_nps.split(",")] if g[0] == "packing" else nps):
        for c in gc:
            jobs.append((np_,) + c)
for np_, name, n, part, seed, opts in jobs:
    omega_b = args.omega_b_packing if name == "packing" else args.omega_b_chain_lattice
    if name == "chain" and np_ > n // 4:
        continue
    d = run(np_, opts + ["-cd_partition_type", part], omega_b)
    if d is None:
        continue
    p = d["partition"]["boundary_fraction"] if np_ > 1 else 0.0
    sweeps = d["sweeps_last"]
    key = (name, n, part)
    if np_ == 1:
        base1.setdefault(key, []).append(sweeps)
    b = sum(base1[key]) / len(base1[key]) if key in base1 else sweeps
    # The thesis: for the chain one diameter per boundary is handled in
    # parallel, p = (Np - 1) / n here (no periodic cut); elsewhere the measured p.
    pm = (np_ - 1) / n if name == "chain" else p
    model = 1.0 / (1.0 - pm * (1.0 - 1.0 / RATIO))
    row = [name, n, np_, part, seed, omega_b if omega_b is not None else "0.5", "%.5f" % p, sweeps, "%.4f" % (sweeps / b),
           "%.4f" % model, d["status_last"], "%.3e" % d["error_last"]]
    w.writerow(row)
    out.flush()
    print(",".join(map(str, row)), flush=True)
out.close()
if not args.append:
    recompute(path)
