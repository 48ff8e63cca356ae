#!/usr/bin/python3
"""The shear rheology of thesis chapter 5 (issue 15): mu_eff(I) and nu(I) over Table 5.1's
sets 1, 2 and 4, run in restartable chunks.

  rheo.py prep SET [seed=N]            prepare the set once (thesis 5.2), walls at rest
  rheo.py run [--plan FILE] [-j 2] [--deadline HH:MM] [--stop HH:MM]
                                       run the plan's points in chunks, resuming each
                                       from its last complete chunk
  rheo.py gather                       series, detector, averages, CSV, plots, fits
  rheo.py status                       time done per point

Plan lines: "SET V T_TARGET [KEY=VALUE ...]". Without KEY=VALUE a point of the study; with
them a variant of it for the sensitivity study (issue 15), in its own work directory and
data file (work/setS/V<V>_<TAG>/, data/setS_V<V>_<TAG>.csv, TAG the settings joined by "_",
e.g. V1_dt0.01, V1_tol1e-4, V1_seed2, V1_wallmass4x):
  dt=0.01        time step (the sampling interval stays 0.2 time units: -cd_measure_every
                 0.2 / dt steps; chunks of the same time length)
  tol=1e-4       the solver's -cd_tol in every chunk (the preparation keeps 1e-3)
  seed=2         -cd_seed: its own preparation, work/setS/seed2/prep.h5 (seed 1 = the study's)
  wallmass=4x    -cd_wall_mass: 4 times the preparation's wall mass (both walls are free in
                 y, each of one layer of disks, 0.6388 rho Lx / 0.9); a plain number is the
                 mass itself
  muwall=1       -cd_mu_wall: the particle-wall friction mu_W (thesis 5.1: 0.5). Not a
                 sensitivity setting but the study's extension to bulk I > 0.25: a steady
                 shear stress ratio is the same at every height, so with mu_W = 0.5 the bulk's
                 mu_eff cannot exceed 0.5 and its I stays below I(mu = 0.5) ~ 0.25

Layout: work/setS/prep.h5 (the prepared packing), work/setS/V<V>/cNNN.{h5,json,log,csv.gz}
(one chunk each: the HDF5 holds the first and last snapshot, the last is the next chunk's
start, continued bit for bit), data/setS_V<V>.csv (the measured series as 1-time-unit
means, committed), data/setS_V<V>_chunks.json (per-chunk averages: Z, profiles, cost).
work/ is not committed; restart/ is (`rheo.py save`, run by run.sh at its end): per point
the last chunk (json, samples, HDF5 as .h5.xz), per set the preparation, so that a fresh
checkout continues every point where the last session left it (`rheo.py restore`, run by
`run`, `status`, `gather` and `prep` first: it copies a point's last chunk into work/ when
restart/ is ahead of work/). The chunks before it are in data/ (gather.py merges them). data/, points.csv and the plots are
committed too.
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
# NSCD_SIM: another binary (a copy of build/nscd-sim, so that the tree can be rebuilt while
# the study runs; the git revision is then that of the copy's build)
SIM = os.environ.get("NSCD_SIM") or os.path.join(ROOT, "build", "nscd-sim")
WORK = os.path.join(HERE, "work")
RESTART = os.path.join(HERE, "restart")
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


VARIANT_KEYS = ("wallmass", "muwall", "seed", "tol", "dt")     # longest first (tag parsing)


def parse_variant(tokens):
    """KEY=VALUE tokens of a plan line -> the canonical tag ("" for the study's point)."""
    var = {}
    for tok in tokens:
        k, sep, val = tok.partition("=")
        if not sep or k not in VARIANT_KEYS or not val:
            raise ValueError("plan: %r is not KEY=VALUE with KEY in %s" % (tok, ", ".join(VARIANT_KEYS)))
        if k == "wallmass":
            float(val[:-1] if val.endswith("x") else val)
        elif k == "seed":
            int(val)
        elif k == "muwall":
            if not 0 <= float(val):
                raise ValueError("plan: muwall=%s is negative" % val)
        else:
            float(val)
        var[k] = val
    return "_".join(k + var[k] for k in sorted(var))


def variant_of(tag):
    """The tag's settings: {"dt": "0.01", ...} (values as written in the plan)."""
    var = {}
    for item in (tag.split("_") if tag else []):
        for k in VARIANT_KEYS:
            if item.startswith(k):
                var[k] = item[len(k):]
                break
        else:
            raise ValueError("variant tag %r: unknown item %r" % (tag, item))
    return var


def variant_dt(tag):
    return float(variant_of(tag).get("dt", DT))


def measure_every(tag):
    # the same sampling interval in time (0.2) whatever the time step
    me = MEASURE_EVERY * DT / variant_dt(tag)
    assert abs(me - round(me)) < 1e-9, "dt %g: 0.2 / dt is not a whole number of steps" % variant_dt(tag)
    return int(round(me))


def prep_dir(s, tag=""):
    # the study's preparation (seed 1) or the seed variant's own
    seed = variant_of(tag).get("seed")
    d = os.path.join(WORK, "set%d" % s)
    return d if seed in (None, "1") else os.path.join(d, "seed%s" % seed)


def prep_key(s, tag=""):
    return ("prep", prep_dir(s, tag))


def wall_mass(s, tag):
    """-cd_wall_mass of a wallmass variant (None otherwise): Nx = N times the walls' mass
    in the preparation's file."""
    w = variant_of(tag).get("wallmass")
    if w is None:
        return None
    if not w.endswith("x"):
        return float(w)
    import h5py
    with h5py.File(os.path.join(prep_dir(s, tag), "prep.h5"), "r") as f:
        g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]
        # the shear cell's two walls are both free in y (5.2), with the same mass
        m = [float(x) for x in g["walls/mass"][:] if np.isfinite(x) and x > 0]
    assert m and max(m) == min(m), "expected free walls of one mass in the preparation, masses %s" % m
    return float(w[:-1]) * m[0]


def pname(v, tag=""):
    return vname(v) + ("_" + tag if tag else "")


def vname(v):
    # v: a float (walls ramped from rest) or "0.5lin" (the default start of nscd-sim: a
    # fresh preparation and the linear velocity profile at once, 5.2)
    return "V%g" % v if isinstance(v, float) else "V" + v


def vval(v):
    return v if isinstance(v, float) else float(v.replace("lin", ""))


def point_dir(s, v, tag=""):
    return os.path.join(WORK, "set%d" % s, pname(v, tag))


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
def prep(s, tag=""):
    d = prep_dir(s, tag)
    os.makedirs(d, exist_ok=True)
    if os.path.exists(os.path.join(d, "prep.json")):
        return
    args = prep_args(s, tag)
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
def chunks_done(s, v, tag=""):
    d = point_dir(s, v, tag)
    out = []
    for j in sorted(glob.glob(os.path.join(d, "c[0-9][0-9][0-9].json"))):
        out.append(j)
    return out


def next_chunk(s, v, tag=""):
    """The next chunk's index: 1 + the last complete chunk's (a point restored from restart/
    holds only its last chunk; the earlier ones are in data/)."""
    done = chunks_done(s, v, tag)
    return int(os.path.basename(done[-1])[1:4]) + 1 if done else 0


def time_done(s, v, tag=""):
    done = chunks_done(s, v, tag)
    if not done:
        return 0.0
    with open(done[-1]) as f:
        return float(json.load(f)["time"])


def chunk_args(s, v, k, tag=""):
    c = SETS[s]
    d = point_dir(s, v, tag)
    var = variant_of(tag)
    dt_ = variant_dt(tag)
    me = measure_every(tag)
    steps = int(round(c["chunk_t"] / dt_))
    steps -= steps % me
    lin = not isinstance(v, float)
    assert not (lin and tag), "variants of the linear start are not supported"
    load = os.path.join(prep_dir(s, tag), "prep.h5") if k == 0 else os.path.join(d, "c%03d.h5" % (k - 1))
    args = ["-cd_scene", "shear", "-cd_n", str(c["n"]), "-cd_aspect", str(c["aspect"])]
    if not (lin and k == 0):
        args += ["-cd_load", load]
    args += ["-cd_velocity", repr(vval(v)), "-cd_steps", str(steps), "-cd_bulk_margin", str(c["h"]),
            "-cd_measure_every", str(me), "-cd_output", "c%03d" % k, "-cd_output_every", "0",
            "-cd_csv", "c%03d.csv" % k, "-cd_summary", "c%03d.json.tmp" % k,
            "-cd_steady", "fraction", "-cd_steady_fraction", "0", "-cd_quiet"] + solver(tag)
    # the variant's settings, in every chunk (a restart takes dt and the solver from the
    # options, the walls from the file unless -cd_wall_mass is given: given again, same value)
    if "dt" in var:
        args += ["-cd_dt", var["dt"]]
    if "seed" in var:
        args += ["-cd_seed", var["seed"]]
    if "wallmass" in var:
        args += ["-cd_wall_mass", repr(wall_mass(s, tag))]
    if "muwall" in var:
        args += ["-cd_mu_wall", var["muwall"]]
    if k == 0 and not lin:
        args += ["-cd_velocity_ramp", repr(ramp_time(v))]
    return args


def clean_incomplete(s, v, tag=""):
    d = point_dir(s, v, tag)
    k = next_chunk(s, v, tag)
    for f in glob.glob(os.path.join(d, "c%03d.*" % k)):
        os.remove(f)


def finish_chunk(s, v, k, cpu, wall, tag=""):
    d = point_dir(s, v, tag)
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
    js["t_begin"] = float(a["time"][0] - variant_dt(tag))
    if tag:
        js["variant"] = tag
        js["variant_args"] = chunk_args(s, v, k, tag)
    with open(base + ".json.tmp", "w") as f:
        json.dump(js, f)
    os.rename(base + ".json.tmp", base + ".json")


def solver(tag=""):
    tol = variant_of(tag).get("tol")
    return SOLVER if tol is None else ["-cd_tol", tol] + SOLVER[2:]


def prep_args(s, tag=""):
    # the preparation depends on the seed only (dt, tol and the wall mass change the shear)
    c = SETS[s]
    seed = variant_of(tag).get("seed")
    return ["-cd_scene", "shear", "-cd_n", str(c["n"]), "-cd_aspect", str(c["aspect"]), "-cd_velocity", "0",
            "-cd_steps", "0", "-cd_output", "prep", "-cd_summary", "prep.json.tmp"] + SOLVER + \
        ([] if seed in (None, "1") else ["-cd_seed", seed])


class PrepJob:
    def __init__(self, s, tag=""):
        self.s, self.tag = s, tag
        self.d = d = prep_dir(s, tag)
        os.makedirs(d, exist_ok=True)
        self.log = open(os.path.join(d, "prep.log"), "w")
        self.p = subprocess.Popen(nice_cmd(prep_args(s, tag)), cwd=d, stdout=self.log, stderr=subprocess.STDOUT, env=mpi_env())
        self.pid = self.p.pid


class Job:
    def __init__(self, s, v, k, tag=""):
        self.s, self.v, self.k, self.tag = s, v, k, tag
        d = point_dir(s, v, tag)
        self.log = open(os.path.join(d, "c%03d.log" % k), "w")
        self.t0 = time.time()
        self.p = subprocess.Popen(nice_cmd(chunk_args(s, v, k, tag)), cwd=d, stdout=self.log, stderr=subprocess.STDOUT,
                                  env=mpi_env())
        self.pid = self.p.pid
        RUNNING.add(self.p)


def cpu_of(pid_usage_before):
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - pid_usage_before


def load_plan(path):
    # Lines "SET V T_TARGET [KEY=VALUE ...]" in stages separated by blank lines or "stage"
    # lines; a point is (SET, V, TAG), TAG "" for the study's own points.
    stages, cur = [], []
    with open(path) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if not line or line.startswith("stage"):
                if cur:
                    stages.append(cur)
                    cur = []
                continue
            s, v, t, *var = line.split()
            cur.append((int(s), v if v.endswith("lin") else float(v), float(t), parse_variant(var)))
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
                    busy.discard(prep_key(j.s, j.tag))
                    if r == 0:
                        os.rename(os.path.join(j.d, "prep.json.tmp"), os.path.join(j.d, "prep.json"))
                    print("%s set %d: preparation %s ended (rc %d)" % (dt.datetime.utcnow().strftime("%H:%M:%S"), j.s, j.d, r), flush=True)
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
                busy.discard((j.s, j.v, j.tag))
                wall = time.time() - j.t0
                # CPU time of the child: from /proc not available after exit; use the log's summary
                base = os.path.join(point_dir(j.s, j.v, j.tag), "c%03d" % j.k)
                if r == 0 and os.path.exists(base + ".json.tmp"):
                    cpu = j.cpu
                    finish_chunk(j.s, j.v, j.k, cpu, wall, j.tag)
                    print("%s set %d %s chunk %d done: t = %.0f (%.0f s wall, %.0f s cpu)" %
                          (dt.datetime.utcnow().strftime("%H:%M:%S"), j.s, pname(j.v, j.tag), j.k, time_done(j.s, j.v, j.tag), wall, cpu),
                          flush=True)
                else:
                    print("set %d %s chunk %d failed or stopped (rc %s): removed" % (j.s, pname(j.v, j.tag), j.k, r), flush=True)
                    clean_incomplete(j.s, j.v, j.tag)
                    if r != -15:
                        busy.add(("failed", j.s, j.v, j.tag))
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
            # least progress first; ties in the plan's order (the sensitivity stages list
            # their variants by priority)
            todo = [(time_done(s, v, g) / t, i, s, v, g) for i, (s, v, t, g) in enumerate(stages[si])
                    if time_done(s, v, g) < t - 1e-6 and (s, v, g) not in busy and ("failed", s, v, g) not in busy]
            if not todo:
                if not any((s, v, g) in busy for s, v, _, g in stages[si]):
                    si += 1
                    continue
                break
            todo.sort(key=lambda x: (x[0], x[1]))
            _, _, s, v, g = todo[0]
            if not os.path.exists(os.path.join(prep_dir(s, g), "prep.json")):
                if prep_key(s, g) in busy:
                    break
                jobs.append(PrepJob(s, g))
                busy.add(prep_key(s, g))
                print("%s set %d: preparation %s started" % (dt.datetime.utcnow().strftime("%H:%M:%S"), s, prep_dir(s, g)), flush=True)
                continue
            os.makedirs(point_dir(s, v, g), exist_ok=True)
            clean_incomplete(s, v, g)
            k = next_chunk(s, v, g)
            j = Job(s, v, k, g)
            j.cpu = 0.0
            jobs.append(j)
            busy.add((s, v, g))
            print("%s set %d %s chunk %d started (pid %d)" % (dt.datetime.utcnow().strftime("%H:%M:%S"), s, pname(v, g), k, j.pid),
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



# ---------------------------------------------------------------- restart/ (committed)
def _last_chunk(d):
    """(json, samples, HDF5) of a point directory's last complete chunk, or None."""
    js = sorted(glob.glob(os.path.join(d, "c[0-9][0-9][0-9].json")))
    if not js:
        return None
    return js[-1], js[-1].replace(".json", "_samples.csv.gz"), js[-1].replace(".json", ".h5")


def _pack(src, dst):
    """src -> dst.xz (xz of the whole file: 3x smaller than h5repack's gzip)."""
    import lzma
    tmp = dst + ".xz.tmp"
    with open(src, "rb") as fi, lzma.open(tmp, "wb", preset=9) as fo:
        shutil.copyfileobj(fi, fo)
    os.rename(tmp, dst + ".xz")


def _unpack(src_xz, dst):
    import lzma
    tmp = dst + ".tmp"
    with lzma.open(src_xz, "rb") as fi, open(tmp, "wb") as fo:
        shutil.copyfileobj(fi, fo)
    os.rename(tmp, dst)


def save(args=None):
    """work/ -> restart/: what a fresh checkout needs to continue every point exactly."""
    n = 0
    for setdir in sorted(glob.glob(os.path.join(WORK, "set*"))):
        for prepdir in [setdir] + sorted(glob.glob(os.path.join(setdir, "seed*"))):
            if os.path.exists(os.path.join(prepdir, "prep.json")):
                out = os.path.join(RESTART, os.path.relpath(prepdir, WORK))
                os.makedirs(out, exist_ok=True)
                shutil.copyfile(os.path.join(prepdir, "prep.json"), os.path.join(out, "prep.json"))
                if not os.path.exists(os.path.join(out, "prep.h5.xz")):
                    _pack(os.path.join(prepdir, "prep.h5"), os.path.join(out, "prep.h5"))
        for d in sorted(glob.glob(os.path.join(setdir, "V*"))):
            last = _last_chunk(d)
            if not last:
                continue
            out = os.path.join(RESTART, os.path.relpath(d, WORK))
            have = _last_chunk(out)
            if have and os.path.basename(have[0]) >= os.path.basename(last[0]):
                continue        # restart/ is as far as work/ (never go back)
            os.makedirs(out, exist_ok=True)
            for f in glob.glob(os.path.join(out, "c[0-9][0-9][0-9]*")):
                os.remove(f)
            shutil.copyfile(last[0], os.path.join(out, os.path.basename(last[0])))
            shutil.copyfile(last[1], os.path.join(out, os.path.basename(last[1])))
            _pack(last[2], os.path.join(out, os.path.basename(last[2])))
            n += 1
    print("restart/: %d points saved" % n)


def restore(args=None):
    """restart/ -> work/ for every point (and preparation) where restart/ is ahead."""
    if not os.path.isdir(RESTART):
        return
    for prep in glob.glob(os.path.join(RESTART, "set*", "prep.json")) + glob.glob(os.path.join(RESTART, "set*", "seed*", "prep.json")):
        src = os.path.dirname(prep)
        dst = os.path.join(WORK, os.path.relpath(src, RESTART))
        if not os.path.exists(os.path.join(dst, "prep.json")):
            os.makedirs(dst, exist_ok=True)
            _unpack(os.path.join(src, "prep.h5.xz"), os.path.join(dst, "prep.h5"))
            shutil.copyfile(prep, os.path.join(dst, "prep.json"))
            print("restored %s" % os.path.relpath(dst, HERE))
    for src in sorted(glob.glob(os.path.join(RESTART, "set*", "V*"))):
        dst = os.path.join(WORK, os.path.relpath(src, RESTART))
        ls, ld = _last_chunk(src), _last_chunk(dst)
        if not ls or (ld and os.path.basename(ld[0]) >= os.path.basename(ls[0])):
            continue
        os.makedirs(dst, exist_ok=True)
        for f in glob.glob(os.path.join(dst, "c[0-9][0-9][0-9]*")):
            os.remove(f)
        for f in glob.glob(os.path.join(src, "c[0-9][0-9][0-9]*")):
            if f.endswith(".h5.xz"):
                _unpack(f, os.path.join(dst, os.path.basename(f)[:-3]))
            else:
                shutil.copyfile(f, os.path.join(dst, os.path.basename(f)))
        print("restored %s: its last chunk %s (the earlier ones are in data/)" %
              (os.path.relpath(dst, HERE), os.path.basename(ls[0])[:4]))


def split_name(name):
    """'V1_dt0.01' -> (1.0, 'dt0.01'); 'V0.5lin' -> ('0.5lin', '')."""
    b, _, tag = name[1:].partition("_")
    return (b if b.endswith("lin") else float(b)), tag


def status(args):
    for s in sorted(SETS):
        for d in sorted(glob.glob(os.path.join(WORK, "set%d" % s, "V*")),
                        key=lambda p: (vval(split_name(os.path.basename(p))[0]), split_name(os.path.basename(p))[1])):
            v, tag = split_name(os.path.basename(d))
            cs = chunks_done(s, v, tag)
            cpu = sum(json.load(open(c)).get("cpu_seconds", 0) for c in cs)
            t = time_done(s, v, tag)
            print("set %d %-18s chunks %3d t %7.0f cpu %6.0f s (%.0f t per cpu-minute)" %
                  (s, pname(v, tag), len(cs), t, cpu, t / (cpu / 60) if cpu > 0 else float("nan")))


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prep")
    p.add_argument("set", type=int)
    p.add_argument("settings", nargs="*", help="KEY=VALUE (seed=N: that seed's preparation)")
    p = sub.add_parser("run")
    p.add_argument("--plan", default=os.path.join(HERE, "plan.txt"))
    p.add_argument("-j", type=int, default=2)
    p.add_argument("--deadline", default=None)
    p.add_argument("--stop", default=None)
    sub.add_parser("gather")
    sub.add_parser("status")
    sub.add_parser("save", help="work/ -> restart/ (committed: the last snapshot of every point)")
    sub.add_parser("restore", help="restart/ -> work/ where restart/ is ahead")
    a = ap.parse_args()
    if a.cmd in ("run", "gather", "status", "prep"):
        restore()
    if a.cmd == "prep":
        prep(a.set, parse_variant(a.settings))
    elif a.cmd == "save":
        save(a)
    elif a.cmd == "restore":
        pass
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
