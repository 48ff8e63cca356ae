#!/usr/bin/python3
"""nscd-solve against Siconos numerics' NSGS (issue 14: "a sweep as cheap as the best peer's").

  runs/peer/run.py [--build DIR] [--reps 3]

The peer: Debian's libsiconos-numerics 4.4 (run.py installs libsiconos-numerics-dev if
missing and compiles siconos_nsgs.c; Debian's build has no FCLIB reader, so export.py
writes each problem in a plain binary form). Problems: the FCLIB files of tests/data and
2D problems exported from the scenes with `nscd-sim -cd_export` (the first step's NCP of
a 1000- and a 10 000-disk packing, one step of the 1023-disk shear cell), cached in
/tmp/nscd_peer. Per problem, one rank, the fastest of --reps solves:
  * cost per iteration: both codes a fixed number of iterations (nscd: plain nlgs,
    -cd_tol 1e-30, its error checks spaced as by default; Siconos: tol 0 in 2D, 1e-300 in 3D, its
    error after every iteration as by default (2D NSGS: light, in full at the end; 3D: full), and in 3D also its light evaluation,
    siconos_nsgs.c "light"), ns per contact per iteration;
  * to tolerance 1e-8 (at most 10^5 iterations; problems of 2000 contacts and more: 5000,
    one run): Siconos NSGS (its own error), nscd plain nlgs and nscd's default
    (anderson): iterations, error, time.
Writes points.csv and table.md here."""
import argparse, csv, json, os, shutil, subprocess, sys

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.abspath(os.path.join(here, "..", ".."))
ap = argparse.ArgumentParser()
ap.add_argument("--build", default=os.path.join(root, "build"))
ap.add_argument("--reps", type=int, default=3)
ap.add_argument("--work", default="/tmp/nscd_peer")
a = ap.parse_args()
os.makedirs(a.work, exist_ok=True)
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
if not os.path.exists("/usr/include/siconos/numerics/NonSmoothDrivers.h"):
    subprocess.run("apt-get update -qq && apt-get install -y -qq libsiconos-numerics-dev libsuitesparse-dev", shell=True, check=True)
peer = os.path.join(a.work, "siconos_nsgs")
subprocess.run(["gcc", "-O2", "-march=native", "-I/usr/include/siconos", "-I/usr/include/siconos/numerics", "-I/usr/include/suitesparse",
                "-o", peer, os.path.join(here, "siconos_nsgs.c"), "-lsiconos_numerics", "-lm"], check=True)
sim, solve = os.path.join(a.build, "nscd-sim"), os.path.join(a.build, "nscd-solve")

probs = []
data = os.path.join(root, "tests", "data", "fclib")
for fn in sorted(os.listdir(data)):
    if fn.endswith(".hdf5"):
        probs.append((fn[:-5], os.path.join(data, fn)))
for name, args in [("packing1000", ["-cd_scene", "packing", "-cd_n", "1000", "-cd_packing_prep", "compress"]),
                   ("packing10000", ["-cd_scene", "packing", "-cd_n", "10000"]),
                   ("shear1023", ["-cd_scene", "shear", "-cd_n", "1023", "-cd_aspect", "0.5"])]:
    out = os.path.join(a.work, name + ".hdf5")
    if not os.path.exists(out):
        subprocess.run([sim] + args + ["-cd_steps", "1", "-cd_export", out, "-cd_quiet"], check=True, env=env,
                       stdout=subprocess.DEVNULL)
    probs.append((name, out))


def last_json(txt):
    return json.loads(txt[txt.index("{"):txt.rindex("}") + 1])


def nscd(path, args, reps=None):
    best = None
    for _ in range(reps or a.reps):
        r = subprocess.run([solve, "-cd_file", path] + args, capture_output=True, text=True, env=env)
        d = last_json(r.stdout)
        if best is None or d["time"] < best["time"]:
            best = d
    return best


def sic(binf, tol, maxit, reps=None, light=False):
    r = subprocess.run([peer, binf, "%g" % tol, str(maxit), str(reps or a.reps)] + (["light"] if light else []),
                       capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


rows = []
for name, path in probs:
    binf = os.path.join(a.work, name + ".bin")
    subprocess.run(["/usr/bin/python3", os.path.join(here, "export.py"), path, binf], check=True)
    d0 = nscd(path, ["-cd_solver_type", "nlgs", "-cd_tol", "1e-30", "-cd_max_sweeps", "1"])
    nc = d0["contacts"]
    K = 3000 if nc < 2000 else (300 if nc < 50000 else 50)
    fx_n = nscd(path, ["-cd_solver_type", "nlgs", "-cd_tol", "1e-30", "-cd_max_sweeps", str(K)])
    # fc3d_nsgs stops at once with tol 0; fc2d_nsgs asserts on a tiny positive one (its
    # full final check lowers the tolerance below the light error it reached)
    fx_s = sic(binf, 0.0 if d0["dim"] == 2 else 1e-300, K)
    fx_l = sic(binf, 1e-300, K, light=True) if d0["dim"] == 3 else None
    cap, reps = (100000, a.reps) if nc < 2000 else (5000, 1)   # the large problems: one run, 5000 iterations
    tn = nscd(path, ["-cd_solver_type", "nlgs", "-cd_tol", "1e-8", "-cd_max_sweeps", str(cap)], reps)
    ta = nscd(path, ["-cd_tol", "1e-8", "-cd_max_sweeps", str(cap)], reps)
    ts = sic(binf, 1e-8, cap, reps)
    row = dict(problem=name, dim=d0["dim"], contacts=nc, fixed_iterations=K,
               nscd_ns=1e9 * fx_n["time"] / (fx_n["sweeps"] * nc), nscd_ns_sweeps=fx_n.get("ns_per_contact_update"),
               siconos_ns=fx_s["ns_per_contact_iteration"], siconos_iterations_fixed=fx_s["iterations"],
               siconos_light_ns=fx_l["ns_per_contact_iteration"] if fx_l else float("nan"),
               nscd_plain_sweeps=tn["sweeps"], nscd_plain_error=tn["error"], nscd_plain_error_siconos=tn.get("error_siconos"),
               nscd_plain_time=tn["time"], nscd_default_solver=ta["solver"], nscd_default_sweeps=ta["sweeps"],
               nscd_default_error=ta["error"], nscd_default_time=ta["time"],
               siconos_iterations=ts["iterations"], siconos_error=ts["error_siconos"], siconos_time=ts["time"],
               git=fx_n.get("git_rev", ""))
    row["cost_ratio"] = row["nscd_ns"] / row["siconos_ns"]
    rows.append(row)
    print(json.dumps(row), flush=True)
with open(os.path.join(here, "points.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)
lines = ["| problem | dim | contacts | ns per contact per iteration: nscd / Siconos (3D: / light) | ratio | to 1e-8: nscd plain nlgs (sweeps, error, ms) | nscd default (anderson) | Siconos NSGS (iterations, its error, ms) |",
         "| --- | --- | --- | --- | --- | --- | --- | --- |"]
for r in rows:
    lines.append("| %s | %d | %d | %.1f / %.1f%s | **%.2fx** | %d, %.2g, %.3g | %d, %.2g, %.3g | %d, %.2g, %.3g |" % (
        r["problem"], r["dim"], r["contacts"], r["nscd_ns"], r["siconos_ns"],
        "" if r["dim"] == 2 else " / %.1f" % r["siconos_light_ns"], r["cost_ratio"],
        r["nscd_plain_sweeps"], r["nscd_plain_error"], 1e3 * r["nscd_plain_time"],
        r["nscd_default_sweeps"], r["nscd_default_error"], 1e3 * r["nscd_default_time"],
        r["siconos_iterations"], r["siconos_error"], 1e3 * r["siconos_time"]))
open(os.path.join(here, "table.md"), "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
