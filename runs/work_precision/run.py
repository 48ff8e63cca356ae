#!/usr/bin/python3
"""Work-precision: natural-map error reached against solve time, one point per sweep
budget, for the particle-path solvers on a dense packing (forces from scratch) and for
the assembled solvers on the shared FCLIB files. Writes work_precision.csv; plot.py
draws work_precision.png. One rank (this machine's timings: compare runs made together).
Usage: run.py [--build DIR] [--n 1000]"""
import argparse, csv, json, os, subprocess, tempfile

ap = argparse.ArgumentParser()
here = os.path.dirname(os.path.abspath(__file__))
ap.add_argument("--build", default=os.path.join(here, "../../build"))
ap.add_argument("--n", type=int, default=1000)
args = ap.parse_args()
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
sim, solve = os.path.join(args.build, "nscd-sim"), os.path.join(args.build, "nscd-solve")
budgets = [10, 30, 100, 300, 1000, 3000, 10000]
rows = []
base = os.path.join(tempfile.gettempdir(), "nscd_wp_packing_%d" % args.n)
subprocess.run([sim, "-cd_scene", "packing", "-cd_n", str(args.n), "-cd_steps", "10", "-cd_tol", "1e-5", "-cd_max_sweeps", "20000",
                "-cd_output", base, "-cd_quiet"], capture_output=True, env=env, check=True)
variants = [("nlgs fixed", ["-cd_solver_type", "nlgs", "-cd_nlgs_order", "fixed"]),
            ("nlgs blocked", ["-cd_solver_type", "nlgs", "-cd_nlgs_order", "blocked", "-cd_block_size", "64"]),
            ("nlgs random", ["-cd_solver_type", "nlgs", "-cd_nlgs_order", "random"]),
            ("jacobi omega 0.5", ["-cd_solver_type", "jacobi", "-cd_omega", "0.5"]),
            ("apgd", ["-cd_solver_type", "apgd"])]
for name, opts in variants:
    for b in budgets:
        with tempfile.NamedTemporaryFile(suffix=".json") as f:
            r = subprocess.run([sim, "-cd_scene", "packing", "-cd_n", str(args.n), "-cd_load", base + ".h5", "-cd_steps", "1",
                                "-cd_from_scratch", "-cd_tol", "1e-14", "-cd_max_sweeps", str(b), "-cd_check_interval", str(b),
                                "-cd_quiet", "-cd_summary", f.name] + opts, capture_output=True, text=True, env=env)
            if r.returncode:
                print("failed", name, b, r.stdout[-300:]); continue
            d = json.load(open(f.name))
        rows.append(["packing %d" % args.n, name, b, d["sweeps_last"], d["error_last"], d["time_solve"], d["status_last"]])
        print(rows[-1], flush=True)
data = os.path.join(here, "../../tests/data/fclib")
for fn in sorted(os.listdir(data)):
    if not fn.endswith(".hdf5"):
        continue
    for name in ("nlgs", "jacobi", "apgd"):
        for b in budgets:
            r = subprocess.run([solve, os.path.join(data, fn), "-cd_solver_type", name, "-cd_tol", "1e-14", "-cd_max_sweeps", str(b)],
                               capture_output=True, text=True, env=env)
            try:
                d = json.loads(r.stdout.strip().splitlines()[-1])
            except Exception:
                print("failed", fn, name, b); continue
            rows.append([fn.replace(".hdf5", ""), name, b, d["sweeps"], d["error"], d["time"], d["status"]])
            print(rows[-1], flush=True)
with open(os.path.join(here, "work_precision.csv"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["problem", "solver", "budget", "sweeps", "error", "time", "status"])
    w.writerows(rows)
