#!/usr/bin/python3
"""Iteration growth with the number of ranks (thesis 9.5.3, Fig. 9.9).

For the chain (Fig. 9.9a), the square lattice pushed inwards (Fig. 9.9c) and a dense
packing (orb vs metis), one solve from zero impulses to a fixed natural-map tolerance on
Np = 1 ... 32 ranks (oversubscribed: sweep counts do not depend on the machine), with
the thesis's random sequential order. Writes iteration_growth.csv (one row per run:
case, n, np, partition, boundary_fraction p, sweeps, ratio to Np = 1, model) and is
plotted by plot.py. The model is D = D_p p + D_s (1 - p) with D_s / D_p = 1.53, i.e.
N_I(Np) / N_I(1) = 1 / (1 - p (1 - 1/1.53)).

The committed figures were measured with -cd_boundary_omega 0.9 (then the default; the
default is now 0.5, which converges where 0.9 stalls on dense packings at 8 ranks, at
+6-8% sweeps on the chain and lattice), so the recipe sets 0.9 explicitly.

Usage: run.py [--quick] [--build DIR]"""
import argparse, csv, json, os, subprocess, sys, tempfile

ap = argparse.ArgumentParser()
ap.add_argument("--build", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../build"))
ap.add_argument("--quick", action="store_true", help="small sizes only (a few minutes)")
ap.add_argument("--cases", default="chain,lattice,packing", help="comma-separated subset")
ap.add_argument("--append", action="store_true", help="append to iteration_growth.csv")
args = ap.parse_args()
sim = os.path.join(args.build, "nscd-sim")
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
here = os.path.dirname(os.path.abspath(__file__))
RATIO = 1.53

def run(np_, opts):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        cmd = ["mpiexec", "-n", str(np_), "--oversubscribe", sim, "-cd_steps", "1", "-cd_quiet",
               "-cd_nlgs_order", "random", "-cd_convergence", "natural", "-cd_max_sweeps", "2000000",
               "-cd_check_interval", "10", "-cd_boundary_omega", "0.9", "-cd_summary", f.name] + opts
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if r.returncode != 0:
            print("FAILED:", " ".join(cmd), r.stdout[-500:], r.stderr[-500:], file=sys.stderr)
            return None
        return json.load(open(f.name))

cases = []
chain_n = [64] if args.quick else [64, 128]
for n in chain_n:
    cases.append(("chain", n, "orb", ["-cd_scene", "chain", "-cd_n", str(n), "-cd_tol", "1e-4"]))
lat = [256] if args.quick else [256, 1024]
for n in lat:
    cases.append(("lattice", n, "orb", ["-cd_scene", "lattice", "-cd_n", str(n), "-cd_mu", "0", "-cd_tol", "1e-6"]))
if not args.quick and "packing" in args.cases:
    # One packing, built and relaxed once on one rank, then loaded by every run.
    base = os.path.join(tempfile.gettempdir(), "nscd_ig_packing")
    subprocess.run([sim, "-cd_scene", "packing", "-cd_n", "1000", "-cd_steps", "10", "-cd_tol", "1e-5", "-cd_max_sweeps", "20000",
                    "-cd_output", base, "-cd_quiet"], capture_output=True, env=env, check=True)
    for part in ("orb", "metis"):
        cases.append(("packing", 1000, part, ["-cd_scene", "packing", "-cd_n", "1000", "-cd_load", base + ".h5", "-cd_from_scratch", "-cd_tol", "1e-3"]))
nps = [1, 2, 3, 4, 6, 8, 12, 16] if args.quick else [1, 2, 3, 4, 6, 8, 12, 16, 24, 32]

cases = [c for c in cases if c[0] in args.cases.split(",")]
out = open(os.path.join(here, "iteration_growth.csv"), "a" if args.append else "w", newline="")
w = csv.writer(out)
if not args.append:
    w.writerow(["case", "n", "np", "partition", "boundary_fraction", "sweeps", "ratio", "model", "status", "error"])
for name, n, part, opts in cases:
    base = None
    for np_ in nps:
        if name == "chain" and np_ > n // 4:
            continue
        if name == "packing" and np_ > 16:
            continue
        d = run(np_, opts + ["-cd_partition_type", part])
        if d is None:
            continue
        p = d["partition"]["boundary_fraction"] if np_ > 1 else 0.0
        sweeps = d["sweeps_last"]
        if base is None:
            base = sweeps
        # The thesis: for the chain one diameter per boundary is handled in
        # parallel, p = (Np - 1) / n here (no periodic cut); elsewhere the measured p.
        pm = (np_ - 1) / n if name == "chain" else p
        model = 1.0 / (1.0 - pm * (1.0 - 1.0 / RATIO))
        row = [name, n, np_, part, "%.5f" % p, sweeps, "%.4f" % (sweeps / base), "%.4f" % model, d["status_last"], "%.3e" % d["error_last"]]
        w.writerow(row)
        out.flush()
        print(",".join(map(str, row)), flush=True)
out.close()
