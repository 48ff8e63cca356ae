#!/usr/bin/python3
"""The shear rheology of thesis chapter 5 (issue 15): mu_eff(I) and nu(I) over Table 5.1's
sets 1, 2 and 4, run in restartable chunks.

  rheo.py prep SET                     prepare the set once (thesis 5.2), walls at rest
  rheo.py run [--plan FILE] [-j 2] [--deadline HH:MM] [--stop HH:MM]
                                       run the plan's points in chunks, resuming each
                                       from its last complete chunk
  rheo.py gather                       series, detector, averages, CSV, plots, fits
  rheo.py status                       time done per point

Layout: work/setS/prep.h5 (the prepared packing), work/setS/V<V>/cNNN.{h5,json,log,csv.gz}
(one chunk each: the HDF5 holds the first and last snapshot, the last is the next chunk's
start, continued bit for bit), data/setS_V<V>.csv (the measured series as 1-time-unit
means, committed), data/setS_V<V>_chunks.json (per-chunk averages: Z, profiles, cost).
work/ is not committed (restart files); data/, points.csv and the plots are.
Every simulation runs with nice -n 19 on one rank.
"""
import argparse
import datetime as dt
import glob
import gzip
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
SIM = os.path.join(ROOT, "build", "nscd-sim")
WORK = os.path.join(HERE, "work")
DATA = os.path.join(HERE, "data")

# Table 5.1. h: the bulk margin (thesis h = 10; set 1 has Ly = 20, so h = 6.5 < Ly / 3
# fixed for every chunk instead of the clip to the momentary Ly0 / 3).
SETS = {
    1: dict(n=511, aspect=1.0, h=6.5, chunk_t=250.0),
    2: dict(n=1023, aspect=0.5, h=10.0, chunk_t=100.0),
    4: dict(n=3199, aspect=1.0, h=10.0, chunk_t=40.0),
}
DT = 0.02
MEASURE_EVERY = 10          # samples every 0.2 time units
BLOCK_T = 1.0               # the committed series: means over 1 time unit
SOLVER = ["-cd_tol", "1e-3", "-cd_max_sweeps", "500"]
COLS = ["time", "mu_eff_stress", "mu_eff_wall", "solid_fraction", "wall_top_y", "inertial_number",
        "inertial_number_boundary", "wall_ft", "wall_fn", "sweeps"]


def vname(v):
    # v: a float (walls ramped from rest) or "0.5lin" (the default start of nscd-sim: a
    # fresh preparation and the linear velocity profile at once, 5.2)
    return "V%g" % v if isinstance(v, float) else "V" + v


def vval(v):
    return v if isinstance(v, float) else float(v.replace("lin", ""))


def point_dir(s, v):
    return os.path.join(WORK, "set%d" % s, vname(v))


def ramp_time(v):
    # Walls ramped from rest to V (the particles start at rest): 10 time units, longer at
    # high V, where an abrupt start blows the cell up (issue 15, item 3).
    return min(100.0, max(10.0, 20.0 * v))


def git_rev():
    try:
        return subprocess.check_output(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True).strip()
    except Exception:
        return "unknown"


def nice_cmd(args):
    return ["nice", "-n", "19", SIM] + args


# ---------------------------------------------------------------- preparation
def prep(s):
    d = os.path.join(WORK, "set%d" % s)
    os.makedirs(d, exist_ok=True)
    if os.path.exists(os.path.join(d, "prep.json")):
        return
    args = prep_args(s)
    with open(os.path.join(d, "prep.log"), "w") as log:
        subprocess.run(nice_cmd(args), cwd=d, stdout=log, stderr=subprocess.STDOUT, check=True, env=mpi_env())
    os.rename(os.path.join(d, "prep.json.tmp"), os.path.join(d, "prep.json"))


def mpi_env():
    e = dict(os.environ)
    e["OMPI_ALLOW_RUN_AS_ROOT"] = "1"
    e["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    return e


def prep_geometry(s):
    import h5py
    with h5py.File(os.path.join(WORK, "set%d" % s, "prep.h5"), "r") as f:
        g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]
        r = g["particles/radius"][:]
        box = g.attrs["box"]
    return dict(area=float(np.pi * np.sum(r * r)), lx=float(box[1] - box[0]), rmax=float(r.max()))


# ---------------------------------------------------------------- chunks
def chunks_done(s, v):
    d = point_dir(s, v)
    out = []
    for j in sorted(glob.glob(os.path.join(d, "c[0-9][0-9][0-9].json"))):
        out.append(j)
    return out


def time_done(s, v):
    done = chunks_done(s, v)
    if not done:
        return 0.0
    with open(done[-1]) as f:
        return float(json.load(f)["time"])


def chunk_args(s, v, k):
    c = SETS[s]
    d = point_dir(s, v)
    steps = int(round(c["chunk_t"] / DT))
    steps -= steps % MEASURE_EVERY
    lin = not isinstance(v, float)
    load = os.path.join(WORK, "set%d" % s, "prep.h5") if k == 0 else os.path.join(d, "c%03d.h5" % (k - 1))
    args = ["-cd_scene", "shear", "-cd_n", str(c["n"]), "-cd_aspect", str(c["aspect"])]
    if not (lin and k == 0):
        args += ["-cd_load", load]
    args += ["-cd_velocity", repr(vval(v)), "-cd_steps", str(steps), "-cd_bulk_margin", str(c["h"]),
            "-cd_measure_every", str(MEASURE_EVERY), "-cd_output", "c%03d" % k, "-cd_output_every", "0",
            "-cd_csv", "c%03d.csv" % k, "-cd_summary", "c%03d.json.tmp" % k,
            "-cd_steady", "fraction", "-cd_steady_fraction", "0", "-cd_quiet"] + SOLVER
    if k == 0 and not lin:
        args += ["-cd_velocity_ramp", repr(ramp_time(v))]
    return args


def clean_incomplete(s, v):
    d = point_dir(s, v)
    k = len(chunks_done(s, v))
    for f in glob.glob(os.path.join(d, "c%03d.*" % k)):
        os.remove(f)


def finish_chunk(s, v, k, cpu, wall):
    d = point_dir(s, v)
    base = os.path.join(d, "c%03d" % k)
    a = np.genfromtxt(base + ".csv", delimiter=",", names=True)
    m = np.isfinite(a["mu_eff_stress"]) | np.isfinite(a["solid_fraction"])
    rows = np.column_stack([a[c][m] if c != "sweeps" else a[c][m] for c in COLS])
    # sweeps: the mean over the steps since the previous sample
    sw = np.add.reduceat(a["sweeps"], np.r_[0, np.nonzero(m)[0][:-1] + 1]) / np.diff(np.r_[-1, np.nonzero(m)[0]])
    rows[:, COLS.index("sweeps")] = sw
    np.savetxt(base + "_samples.csv.gz", rows, delimiter=",", header=",".join(COLS), comments="", fmt="%.10g")
    with open(base + ".csv", "rb") as fi, gzip.open(base + ".csv.gz", "wb") as fo:
        shutil.copyfileobj(fi, fo)
    os.remove(base + ".csv")
    with open(base + ".json.tmp") as f:
        js = json.load(f)
    js["cpu_seconds"] = cpu
    js["wall_seconds"] = wall
    js["t_begin"] = float(a["time"][0] - DT)
    with open(base + ".json.tmp", "w") as f:
        json.dump(js, f)
    os.rename(base + ".json.tmp", base + ".json")


def prep_args(s):
    c = SETS[s]
    return ["-cd_scene", "shear", "-cd_n", str(c["n"]), "-cd_aspect", str(c["aspect"]), "-cd_velocity", "0",
            "-cd_steps", "0", "-cd_output", "prep", "-cd_summary", "prep.json.tmp"] + SOLVER


class PrepJob:
    def __init__(self, s):
        self.s = s
        d = os.path.join(WORK, "set%d" % s)
        os.makedirs(d, exist_ok=True)
        self.log = open(os.path.join(d, "prep.log"), "w")
        self.p = subprocess.Popen(nice_cmd(prep_args(s)), cwd=d, stdout=self.log, stderr=subprocess.STDOUT, env=mpi_env())
        self.pid = self.p.pid


class Job:
    def __init__(self, s, v, k):
        self.s, self.v, self.k = s, v, k
        d = point_dir(s, v)
        self.log = open(os.path.join(d, "c%03d.log" % k), "w")
        self.t0 = time.time()
        self.p = subprocess.Popen(nice_cmd(chunk_args(s, v, k)), cwd=d, stdout=self.log, stderr=subprocess.STDOUT,
                                  env=mpi_env())
        self.pid = self.p.pid
        RUNNING.add(self.p)


def cpu_of(pid_usage_before):
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - pid_usage_before


def load_plan(path):
    # Lines "SET V T_TARGET" in stages separated by blank lines or "stage" lines.
    stages, cur = [], []
    with open(path) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if not line or line.startswith("stage"):
                if cur:
                    stages.append(cur)
                    cur = []
                continue
            s, v, t = line.split()
            cur.append((int(s), v if v.endswith("lin") else float(v), float(t)))
    if cur:
        stages.append(cur)
    return stages


def hhmm_today(x):
    h, m = map(int, x.split(":"))
    now = dt.datetime.now(dt.timezone.utc)
    return now.replace(hour=h, minute=m, second=0, microsecond=0).timestamp()


def run(args):
    try:
        run_(args)
    except BaseException:
        # never leave a chunk running without its driver (it would be finished by nobody)
        for p in list(RUNNING):
            try:
                p.terminate()
            except Exception:
                pass
        raise


RUNNING = set()


def run_(args):
    stages = load_plan(args.plan)
    mtime = os.path.getmtime(args.plan)
    deadline = hhmm_today(args.deadline) if args.deadline else float("inf")   # no new chunk after
    stop = hhmm_today(args.stop) if args.stop else float("inf")               # kill running chunks
    jobs = []
    busy = set()
    si = 0
    while True:
        now = time.time()
        # reap
        for j in list(jobs):
            if isinstance(j, PrepJob):
                r = j.p.poll()
                if r is not None:
                    jobs.remove(j)
                    busy.discard(("prep", j.s))
                    if r == 0:
                        os.rename(os.path.join(WORK, "set%d" % j.s, "prep.json.tmp"), os.path.join(WORK, "set%d" % j.s, "prep.json"))
                    print("%s set %d: preparation ended (rc %d)" % (dt.datetime.utcnow().strftime("%H:%M:%S"), j.s, r), flush=True)
                    if r != 0:
                        return
                continue
            r = j.p.poll()
            if r is None and now > stop:
                j.p.terminate()
                j.p.wait()
                r = -15
            if r is not None:
                j.log.close()
                jobs.remove(j)
                RUNNING.discard(j.p)
                busy.discard((j.s, j.v))
                wall = time.time() - j.t0
                # CPU time of the child: from /proc not available after exit; use the log's summary
                base = os.path.join(point_dir(j.s, j.v), "c%03d" % j.k)
                if r == 0 and os.path.exists(base + ".json.tmp"):
                    cpu = j.cpu
                    finish_chunk(j.s, j.v, j.k, cpu, wall)
                    print("%s set %d %s chunk %d done: t = %.0f (%.0f s wall, %.0f s cpu)" %
                          (dt.datetime.utcnow().strftime("%H:%M:%S"), j.s, vname(j.v), j.k, time_done(j.s, j.v), wall, cpu),
                          flush=True)
                else:
                    print("set %d %s chunk %d failed or stopped (rc %s): removed" % (j.s, vname(j.v), j.k, r), flush=True)
                    clean_incomplete(j.s, j.v)
                    if r != -15:
                        busy.add(("failed", j.s, j.v))
        for j in jobs:
            if isinstance(j, PrepJob):
                continue
            j.cpu = proc_cpu(j.pid, j.cpu if hasattr(j, "cpu") else 0.0)
        if now > stop and not jobs:
            break
        # launch (the plan is re-read when it changed: extend it while the driver runs)
        if os.path.getmtime(args.plan) != mtime:
            mtime = os.path.getmtime(args.plan)
            stages = load_plan(args.plan)
            si = 0
        # work/STOP: launch nothing more, finish the running chunks, exit (to restart the driver)
        graceful = os.path.exists(os.path.join(WORK, "STOP"))
        while not graceful and len(jobs) < args.j and time.time() < deadline and si < len(stages):
            todo = [(time_done(s, v) / t, s, v) for s, v, t in stages[si]
                    if time_done(s, v) < t - 1e-6 and (s, v) not in busy and ("failed", s, v) not in busy]
            if not todo:
                if not any((s, v) in busy for s, v, _ in stages[si]):
                    si += 1
                    continue
                break
            todo.sort(key=lambda x: (x[0], x[1], vval(x[2])))
            _, s, v = todo[0]
            if not os.path.exists(os.path.join(WORK, "set%d" % s, "prep.json")):
                if ("prep", s) in busy:
                    break
                jobs.append(PrepJob(s))
                busy.add(("prep", s))
                print("%s set %d: preparation started" % (dt.datetime.utcnow().strftime("%H:%M:%S"), s), flush=True)
                continue
            os.makedirs(point_dir(s, v), exist_ok=True)
            clean_incomplete(s, v)
            k = len(chunks_done(s, v))
            j = Job(s, v, k)
            j.cpu = 0.0
            jobs.append(j)
            busy.add((s, v))
            print("%s set %d %s chunk %d started (pid %d)" % (dt.datetime.utcnow().strftime("%H:%M:%S"), s, vname(v), k, j.pid),
                  flush=True)
        if not jobs:
            break
        time.sleep(2)


def proc_cpu(pid, last):
    # utime + stime of a running child (its exec'd nscd-sim, as nice execs), in seconds
    try:
        with open("/proc/%d/stat" % pid) as f:
            x = f.read().rsplit(")", 1)[1].split()
        return (int(x[11]) + int(x[12])) / os.sysconf("SC_CLK_TCK")
    except Exception:
        return last


def status(args):
    for s in sorted(SETS):
        for d in sorted(glob.glob(os.path.join(WORK, "set%d" % s, "V*")), key=lambda p: float(os.path.basename(p)[1:].replace("lin", ""))):
            b = os.path.basename(d)[1:]
            v = b if b.endswith("lin") else float(b)
            cs = chunks_done(s, v)
            cpu = sum(json.load(open(c)).get("cpu_seconds", 0) for c in cs)
            t = time_done(s, v)
            print("set %d %-8s chunks %3d t %7.0f cpu %6.0f s (%.0f t per cpu-minute)" %
                  (s, vname(v), len(cs), t, cpu, t / (cpu / 60) if cpu > 0 else float("nan")))


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prep")
    p.add_argument("set", type=int)
    p = sub.add_parser("run")
    p.add_argument("--plan", default=os.path.join(HERE, "plan.txt"))
    p.add_argument("-j", type=int, default=2)
    p.add_argument("--deadline", default=None)
    p.add_argument("--stop", default=None)
    sub.add_parser("gather")
    sub.add_parser("status")
    a = ap.parse_args()
    if a.cmd == "prep":
        prep(a.set)
    elif a.cmd == "run":
        run(a)
    elif a.cmd == "status":
        status(a)
    elif a.cmd == "gather":
        import gather
        gather.main()


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    main()
