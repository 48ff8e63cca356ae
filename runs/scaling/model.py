#!/usr/bin/env python3
"""Performance model of the distributed force calculation (issue 12 part 4).

Per solve (a time step's force calculation) on N ranks:

  T_force(N) = max over domains d of [ S * rows_d * t_update(rows_d)
                                       + S * (alpha * messages_d + bytes_d / beta) ]
               + S * reductions * alpha_red * ceil(log2 N)
  T_step(N)  = T_force(N) + c_stage * (natives + ghosts)_max        (detect, migrate,
               assemble, integrate: their measured cost per particle on one rank)

S: sweeps of the solve; rows_d: contacts owned by domain d; t_update(rows): the cost of one
contact update at that local size, from nscd-bench -cd_bench_track (tupdate.csv: the cache
effect that gives Fig. 9.7 its > 100%); messages_d / bytes_d: what domain d sends per sweep
(two PetscSF broadcasts per sweep, contacts and ghosts: 2 messages per neighbour; bytes =
16 per foreign row + 24 per ghost); reductions: per sweep, the wall allreduce and the
criterion-I allreduce (2). alpha, beta, alpha_red: the named network parameter sets below.

Inputs (this folder): tupdate.csv, pingpong.csv, points.csv, overall.csv (run.sh), the JSON
summaries in out/ (their DecomposeStats), and virtual-rank summaries vr/*.json if present:
nscd-sim -cd_virtual_ranks N writes {"virtual_ranks": {"n": N, "sweeps": S, "domains":
[{"rows", "foreign", "ghosts", "neighbors", "messages_per_sweep", "bytes_per_sweep",
"reductions_per_sweep"}, ...]}}: when such a file exists for a system and N, its domains
and sweeps are used; otherwise a geometric stand-in (ORB rectangles of the box, ghosts and
foreign rows per unit of cut length from the 2-rank run, sweeps from the thesis's Eq. 9.9
with Ds/Dp = 1.53), marked "geometric" in the CSVs.

Writes model_params.csv, model_validation.csv, model_strong.csv, model_weak.csv,
model_plumbing.csv, and the plots fig97_model.png, weak_model.png.
"""
import csv
import glob
import json
import math
import os
import re
import statistics as st
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
P = lambda *a: os.path.join(HERE, *a)

# ---------------------------------------------------------------- network parameter sets
# alpha: one-way latency of a small message [s]; beta: bandwidth [B/s]; alpha_red: cost of
# one stage of a small allreduce [s] (a reduction costs alpha_red * ceil(log2 N)).
NETWORKS = {
    # measured here (pingpong.csv): filled in by shm_params()
    "shm": {"label": "this machine, shared memory (measured)", "source": "runs/scaling/pingpong.c, medians of pingpong.csv"},
    # A current InfiniBand cluster (HDR 200 Gb/s links, or NDR 400 Gb/s). alpha: MPI
    # small-message latency below 1 us on InfiniBand (MVAPICH2 project, SC'18 presentation,
    # "<1usec latency, 100Gbps bandwidth"), plus ~0.6 us a switch hop (NVIDIA Quantum-2 NDR
    # port-to-port figure quoted by malgukke.de "Node Communication Improvement"): 1.2 us.
    # beta: the HDR link rate, 200 Gb/s = 25 GB/s (Compute Canada Narval wiki: HDR ports
    # of 200 Gb/s), of which MPI streams reach ~90%: 22 GB/s.
    "ib_hdr": {"label": "InfiniBand HDR cluster", "alpha": 1.2e-6, "beta": 22e9, "alpha_red": 1.2e-6,
               "source": "MVAPICH2 SC'18 slides (IB MPI latency < 1 us); Quantum-2 port-to-port ~0.6 us (malgukke.de); Narval wiki: HDR = 200 Gb/s links"},
    # The thesis's Cray XT6m (24 cores per board, SeaStar2+ 2D torus between boards; thesis
    # 9.5.1: inter-board much slower than intra-board). Inter-board: SeaStar's MPI latency
    # requirement of 2 us between nearest and 5 us between the furthest nodes (Brightwell
    # et al., "Portals 3.3 on the Sandia/Cray Red Storm System") -> 5 us; sustained network
    # bandwidth 2.0 GB/s per node after the SeaStar 2.1 upgrade (Brightwell, Underwood,
    # Vaughan, "Performance Impact of the Red Storm Upgrade"); SeaStar2+ is of that family
    # (numbers for SeaStar2+ itself were not found). Intra-board (N <= 24): this machine's
    # measured shared memory stands in (the thesis gives no figure).
    "xt6m": {"label": "Cray XT6m (SeaStar2+ between 24-core boards)", "alpha": 5e-6, "beta": 2.0e9, "alpha_red": 5e-6, "board": 24,
             "source": "Red Storm SeaStar: MPI latency 2-5 us (Portals 3.3 paper), 2.0 GB/s sustained (Red Storm upgrade paper); thesis 9.5.1: 24 cores per board"},
}

# ------------------------------------------------------------------------ the systems
SYSTEMS = {  # disks, Lx, Ly (the presets; large: Ly ~ 7800 for the same solid fraction)
    "small": {"disks": 500, "Lx": 20.0, "Ly": 19.2},
    "medium": {"disks": 8000, "Lx": 20.0, "Ly": 304.5},
    "large": {"disks": 1000000, "Lx": 100.0, "Ly": 7800.0},
}
DS_OVER_DP = 1.53   # thesis 9.5.3, Eq. 9.9 fit
REDUCTIONS_PER_SWEEP = 2  # wall allreduce (sync_walls) + criterion I allreduce


def read(name):
    p = P(name)
    return list(csv.DictReader(open(p))) if os.path.exists(p) else []


def shm_params():
    pp = read("pingpong.csv")
    if not pp:
        return {"alpha": 1e-6, "beta": 5e9, "alpha_red": 1e-6}
    g = lambda kind, b: [float(r["seconds_one_way"]) for r in pp if r["kind"] == kind and int(r["bytes"]) == b]
    alpha = st.median(g("pingpong", 8))
    big = max(int(r["bytes"]) for r in pp if r["kind"] == "pingpong")
    beta = big / max(1e-12, st.median(g("pingpong", big)) - alpha)
    red = st.median(g("allreduce", 64)) if g("allreduce", 64) else alpha
    loads = [float(r["load1"]) for r in pp]
    return {"alpha": alpha, "beta": beta, "alpha_red": red, "load": "%.1f-%.1f" % (min(loads), max(loads))}


# ------------------------------------------------------------ t_update(rows), per core
AUTO_CLIP_ROWS = 4096  # src/ncp/impls/nlgs/particle.cpp kAutoClipRows: -cd_nlgs_kernel auto


class TUpdate:
    """ns per contact update vs local contacts, the minimum over the repetitions of
    nscd-bench -cd_bench_track (1 rank), per kernel; log-linear interpolation, constant
    beyond the ends. The kernel follows -cd_nlgs_kernel auto, which decides on the GLOBAL
    row count: t(rows, global_rows)."""

    def __init__(self):
        rows = [r for r in read("tupdate.csv") if r["ranks"] == "1"]
        self.pts = {}
        for kern in ("branch", "clip"):
            by = {}
            for r in rows:
                if r.get("kernel", "clip") == kern:
                    by.setdefault(int(r["disks"]), []).append((int(r["contacts"]), float(r["ns_per_contact_update"])))
            # the minimum over the repetitions: the machine is shared, its noise only adds time
            pts = sorted((st.median(c for c, _ in v), min(n for _, n in v)) for v in by.values()) or [(1000, 12.0), (2e6, 13.0)]
            # the lower envelope from the large end: a smaller working set is not slower per
            # update with the same kernel (caches only help); it removes single slow sizes
            # (the tiled 4000-disk bench was 20-23 ns in every repetition, both kernels)
            for k in range(len(pts) - 2, -1, -1):
                pts[k] = (pts[k][0], min(pts[k][1], pts[k + 1][1]))
            self.pts[kern] = pts

    def __call__(self, contacts, global_rows=None):
        g = contacts if global_rows is None else global_rows
        pts = self.pts["clip" if g >= AUTO_CLIP_ROWS else "branch"]
        x = math.log(max(1.0, contacts))
        if x <= math.log(pts[0][0]):
            return pts[0][1] * 1e-9
        for (c0, n0), (c1, n1) in zip(pts, pts[1:]):
            x0, x1 = math.log(c0), math.log(c1)
            if x <= x1:
                return (n0 + (n1 - n0) * (x - x0) / (x1 - x0)) * 1e-9
        return pts[-1][1] * 1e-9


# ------------------------------------------------------------------ domains of a run
def orb_neighbors_from_describe(desc, nranks):
    """Neighbours per rank from the ORB tree's 'rank k: cells [a,b) x [c,d)' lines
    (periodic in x: the grid width from 'grid GX x GY')."""
    m = re.search(r"grid (\d+) x (\d+)", desc)
    cells = {int(k): tuple(map(int, v)) for k, *v in re.findall(r"rank (\d+): cells \[(\d+),(\d+)\) x \[(\d+),(\d+)\)", desc)}
    if not m or len(cells) != nranks:
        return None
    gx = int(m.group(1))
    nb = []
    for i, (a0, a1, b0, b1) in cells.items():
        n = 0
        for j, (c0, c1, d0, d1) in cells.items():
            if i == j:
                continue
            ytouch = b0 <= d1 and d0 <= b1
            xt = any(a0 <= c1 + s and c0 + s <= a1 for s in (-gx, 0, gx))
            n += ytouch and xt
        nb.append(n)
    return nb


def domains_from_summary(d):
    """(N, sweeps, [domain dicts], source) from an nscd-sim JSON summary: its
    virtual_ranks object when present, else the real ranks' DecomposeStats (an even split
    but for the largest domain, which carries contact_imbalance x the mean)."""
    if "virtual_ranks" in d:
        v = d["virtual_ranks"]
        return int(v["n"]), int(v["sweeps"]), list(v["domains"]), "virtual_ranks"
    n = int(d["ranks"])
    sweeps = int(d["sweeps_total"])
    contacts = float(d["contacts"])
    if n == 1:
        return 1, sweeps, [{"rows": contacts, "foreign": 0, "ghosts": 0, "neighbors": 0, "messages_per_sweep": 0,
                            "bytes_per_sweep": 0, "reductions_per_sweep": 0}], "real"
    p = d["partition"]
    owned = float(p.get("owned", contacts))
    imb = float(p.get("contact_imbalance", 1.0))
    nb = orb_neighbors_from_describe(p.get("describe", ""), n) or [min(n - 1, 8)] * n
    big = imb * owned / n
    rest = (owned - big) / (n - 1)
    doms = []
    for k in range(n):
        doms.append({"rows": big if k == 0 else rest, "foreign": p.get("foreign", 0) / n, "ghosts": p.get("ghosts", 0) / n,
                     "neighbors": nb[k], "messages_per_sweep": 2 * nb[k], "bytes_per_sweep": float(p["bytes_per_sweep"]) / n,
                     "reductions_per_sweep": REDUCTIONS_PER_SWEEP})
    return n, sweeps, doms, "real"


def net_for(name, n, shm):
    """alpha, beta, alpha_red of the set `name` at N ranks (the XT6m: shared memory within
    a 24-core board, SeaStar beyond); `name` may be a dict (a set of its own)."""
    if isinstance(name, dict):
        return name["alpha"], name["beta"], name["alpha_red"]
    q = dict(shm) if name == "shm" else dict(NETWORKS[name])
    if name == "xt6m" and n <= NETWORKS["xt6m"]["board"]:
        q.update({k: shm[k] for k in ("alpha", "beta", "alpha_red")})
    return q["alpha"], q["beta"], q["alpha_red"]


class SfCost:
    """The cost of one PetscSF broadcast between 2 ranks against its bytes, both ranks
    sending at once (runs/scaling/sfpingpong.c, sfpingpong.csv: the median over its
    repetitions per size, log-log interpolation, the smallest size below it): what one of
    the solver's messages costs with PetscSF's packing, unpacking and bookkeeping, where
    pingpong.c's alpha and beta are bare MPI."""

    def __init__(self):
        by = {}
        for r in read("sfpingpong.csv"):
            by.setdefault(int(r["bytes"]), []).append(float(r["seconds"]))
        self.pts = sorted((b, st.median(v)) for b, v in by.items())

    def __bool__(self):
        return len(self.pts) >= 2

    def __call__(self, nbytes):
        pts = self.pts
        if nbytes <= pts[0][0]:
            return pts[0][1]
        for (b0, t0), (b1, t1) in zip(pts, pts[1:]):
            if nbytes <= b1:
                f = math.log(nbytes / b0) / math.log(b1 / b0)
                return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))
        (b0, t0), (b1, t1) = pts[-2], pts[-1]
        return t1 + (nbytes - b1) * (t1 - t0) / (b1 - b0)


def sf_messages(dm, sf):
    """Per sweep, a domain's two PetscSF broadcasts per neighbour (contacts: 16 bytes per
    foreign row; ghosts: 24 per ghost), each priced by the measured SfCost."""
    nb = max(1, int(dm.get("neighbors", 1) or 1))
    if not dm.get("messages_per_sweep"):
        return 0.0
    fb = 16.0 * float(dm.get("foreign", 0)) / nb
    gb = 24.0 * float(dm.get("ghosts", 0)) / nb
    if fb + gb <= 0:
        fb = gb = float(dm.get("bytes_per_sweep", 0)) / (2 * nb)
    return nb * (sf(fb) + sf(gb))


def t_force(n, sweeps, doms, tu, net, shm, sf=None):
    """The model's force-calculation time and its parts (compute, messages, reductions)
    for the slowest domain. sf: price the messages by the measured PetscSF broadcast
    (SfCost) instead of alpha x messages + bytes / beta."""
    alpha, beta, ared = net_for(net, n, shm)
    best = None
    grows = sum(dm["rows"] for dm in doms)
    for dm in doms:
        comp = sweeps * dm["rows"] * tu(dm["rows"], grows)
        if sf:
            msg = sweeps * sf_messages(dm, sf)
        else:
            msg = sweeps * (alpha * dm["messages_per_sweep"] + dm["bytes_per_sweep"] / beta)
        if best is None or comp + msg > best[0] + best[1]:
            best = (comp, msg)
    red_per = max(dm.get("reductions_per_sweep", REDUCTIONS_PER_SWEEP) for dm in doms) if n > 1 else 0
    red = sweeps * red_per * ared * math.ceil(math.log2(n)) if n > 1 else 0.0
    return best[0] + best[1] + red, best[0], best[1], red


# --------------------------------------------------- geometric stand-in for N > 2
def orb_rects(x0, y0, w, h, n):
    """ORB of a w x h box into n rectangles of equal area: cut the longer side."""
    if n == 1:
        return [(x0, y0, w, h)]
    a = n // 2
    f = a / n
    if w >= h:
        return orb_rects(x0, y0, w * f, h, a) + orb_rects(x0 + w * f, y0, w * (1 - f), h, n - a)
    return orb_rects(x0, y0, w, h * f, a) + orb_rects(x0, y0 + h * f, w, h * (1 - f), n - a)


def geometric_domains(sysname, n, calib):
    """Domains of an ORB of the system's box into n ranks: rows = contacts / n; foreign
    rows, ghosts and boundary rows per unit of cut length from the 2-rank orb run of
    (calib: per unit length, one cut of length Lx there); neighbours from the rectangles."""
    s = SYSTEMS[sysname]
    Lx, Ly = s["Lx"], s["Ly"]
    C = calib["contacts_per_disk"] * s["disks"]
    rects = orb_rects(0.0, 0.0, Lx, Ly, n)
    eps = 1e-9
    doms, cut_total = [], 0.0
    for i, (x, y, w, h) in enumerate(rects):
        per = 0.0
        if y > eps: per += w
        if y + h < Ly - eps: per += w
        if w < Lx - eps: per += 2 * h
        cut_total += per
        nb = 0
        for j, (x2, y2, w2, h2) in enumerate(rects):
            if i == j:
                continue
            yt = y <= y2 + h2 + eps and y2 <= y + h + eps
            xt = any(x <= x2 + w2 + sft + eps and x2 + sft <= x + w + eps for sft in (-Lx, 0.0, Lx))
            nb += yt and xt
        ghosts = calib["ghosts_per_len"] * per / 2  # both sides of a cut hold ghosts
        foreign = calib["foreign_per_len"] * per / 2
        doms.append({"rows": C / n, "foreign": foreign, "ghosts": ghosts, "neighbors": nb, "messages_per_sweep": 2 * nb,
                     "bytes_per_sweep": 16 * foreign + 24 * ghosts, "reductions_per_sweep": REDUCTIONS_PER_SWEEP,
                     "natives": s["disks"] / n})
    p = min(1.0, calib["boundary_per_len"] * cut_total / 2 / C)  # boundary rows / all rows
    sweep_factor = 1.0 / (p / DS_OVER_DP + (1 - p))             # thesis Eq. 9.9
    return doms, p, sweep_factor


def calibration(points_json):
    """Per unit of cut length from a 2-rank orb run: one horizontal cut of length Lx."""
    d = points_json
    p = d["partition"]
    Lx = SYSTEMS[d["_system"]]["Lx"]
    return {"contacts_per_disk": d["contacts"] / d["particles"],
            "ghosts_per_len": p["ghosts"] / Lx, "foreign_per_len": p["foreign"] / Lx,
            "boundary_per_len": p["boundary"] / Lx}


def lockstep(system, rep):
    """The per-sweep synchronisation cost measured (pingpong.c lockstep) just before
    repetition `rep` of `system` in the benchmark, at the work per sweep nearest to
    `work_s`: {work_us: seconds}."""
    out = {}
    for r in read("lockstep.csv"):
        if r["system"] == system and r["rep"] == str(rep):
            out[int(r["work_us"])] = float(r["seconds_per_sweep_beyond_work"])
    return out


def shm_run(system, rep, work_s, shm):
    """The 'shm as loaded' set of one benchmark repetition: the lockstep cost per sweep at
    the nearest work level spread over the sweep's 2 messages and 2 reductions of a 2-rank
    run (alpha = alpha_red = cost / 4); the quiet ping-pong values when not measured."""
    ls = lockstep(system, rep)
    if not ls:
        return None
    w = min(ls, key=lambda k: abs(math.log(k * 1e-6) - math.log(max(1e-6, work_s))))
    c = max(ls[w], 0.0)
    return {"alpha": c / 4, "beta": shm["beta"], "alpha_red": c / 4, "lockstep_work_us": w, "lockstep_s": c}


def main():
    shm = shm_params()
    NETWORKS["shm"].update(shm)
    tu = TUpdate()
    sf = SfCost()
    with open(P("model_params.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["set", "label", "alpha_s", "beta_B_per_s", "alpha_red_s", "source"])
        for k, v in NETWORKS.items():
            w.writerow([k, v["label"], "%.3e" % v["alpha"], "%.3e" % v["beta"], "%.3e" % v["alpha_red"], v["source"]])
        for kern, pts in tu.pts.items():
            w.writerow(["t_update_" + kern, "ns per contact update vs contacts (nscd-bench -cd_bench_track -cd_nlgs_kernel %s; minimum over repetitions, lower envelope)" % kern, "", "", "",
                        " ".join("%d:%.2f" % (c, n) for c, n in pts)])
        if sf:
            w.writerow(["shm_sf", "one PetscSF broadcast between 2 ranks vs bytes (both ranks at once; runs/scaling/sfpingpong.c)", "", "", "",
                        " ".join("%d:%.3e" % (b, t) for b, t in sf.pts)])

    # ---- validation on the real 1- and 2-rank runs (force calculation of Fig. 9.7)
    out = os.path.join(HERE, "out")
    val = []
    for r in read("points.csv"):
        j = os.path.join(out, "b_%s_%s_%s_%s.json" % (r["system"], r["ranks"], r["partition"], r["rep"]))
        if not os.path.exists(j):
            continue
        d = json.load(open(j))
        n, S, doms, _ = domains_from_summary(d)
        T, comp, msg, red = t_force(n, S, doms, tu, "shm", shm)
        meas = float(r["time_solve"])
        # the same with the synchronisation cost measured beside this repetition
        run = shm_run(r["system"], r["rep"], comp / max(1, S), shm) if n > 1 else None
        Tr = t_force(n, S, doms, tu, run, shm)[0] if run else T
        Ts = t_force(n, S, doms, tu, "shm", shm, sf)[0] if sf else T
        val.append({"kind": "force", "system": r["system"], "rep": r["rep"], "ranks": n, "partition": r["partition"], "load1": r["load1"],
                    "competitors": r.get("competitors", ""),
                    "sweeps": S, "measured_s": "%.6f" % meas, "predicted_s": "%.6f" % T, "rel_error": "%.4f" % (T / meas - 1),
                    "predicted_run_s": "%.6f" % Tr, "rel_error_run": "%.4f" % (Tr / meas - 1),
                    "predicted_sf_s": "%.6f" % Ts, "rel_error_sf": "%.4f" % (Ts / meas - 1),
                    "lockstep_s": "%.3e" % run["lockstep_s"] if run else "",
                    "pred_compute_s": "%.6f" % comp, "pred_messages_s": "%.6f" % msg, "pred_reductions_s": "%.6f" % red,
                    "measured_sweeps_max_s": r["time_sweeps_max"]})
    # ---- the step: the overall case (whole steps), stages from the 1-rank per-particle cost
    ov = read("overall.csv")
    c_stage = []
    for r in ov:
        if r["ranks"] == "1":
            c_stage.append((float(r["time_total"]) - float(r["time_measure"]) - float(r["time_solve"])) / (int(r["steps"]) * SYSTEMS["medium"]["disks"]))
    c_stage = st.median(c_stage) if c_stage else 0.0
    for r in ov:
        j = os.path.join(out, "o_%s_%s.json" % (r["ranks"], r["rep"]))
        if not os.path.exists(j):
            continue
        d = json.load(open(j))
        n, S, doms, _ = domains_from_summary(d)
        Tf, comp, msg, red = t_force(n, S, doms, tu, "shm", shm)
        p = d["partition"]
        nat = p.get("natives_max", d["particles"]) if n > 1 else d["particles"]
        stages = c_stage * (nat + (p.get("ghosts", 0) / n if n > 1 else 0)) * int(d["steps"])
        meas_step = float(r["time_total"]) - float(r["time_measure"])
        run = shm_run("overall", r["rep"], comp / max(1, S), shm) if n > 1 else None
        Tfr = t_force(n, S, doms, tu, run, shm)[0] if run else Tf
        Tfs = t_force(n, S, doms, tu, "shm", shm, sf)[0] if sf else Tf
        val.append({"kind": "step", "system": "medium piston", "rep": r["rep"], "ranks": n, "partition": r["partition"], "load1": r["load1"],
                    "competitors": r.get("competitors", ""),
                    "sweeps": S, "measured_s": "%.6f" % meas_step, "predicted_s": "%.6f" % (Tf + stages), "rel_error": "%.4f" % ((Tf + stages) / meas_step - 1),
                    "predicted_run_s": "%.6f" % (Tfr + stages), "rel_error_run": "%.4f" % ((Tfr + stages) / meas_step - 1),
                    "predicted_sf_s": "%.6f" % (Tfs + stages), "rel_error_sf": "%.4f" % ((Tfs + stages) / meas_step - 1),
                    "lockstep_s": "%.3e" % run["lockstep_s"] if run else "",
                    "pred_compute_s": "%.6f" % comp, "pred_messages_s": "%.6f" % msg, "pred_reductions_s": "%.6f" % red, "measured_sweeps_max_s": ""})
        val.append({"kind": "step_force", "system": "medium piston", "rep": r["rep"], "ranks": n, "partition": r["partition"], "load1": r["load1"],
                    "competitors": r.get("competitors", ""),
                    "sweeps": S, "measured_s": r["time_solve"], "predicted_s": "%.6f" % Tf, "rel_error": "%.4f" % (Tf / float(r["time_solve"]) - 1),
                    "predicted_run_s": "%.6f" % Tfr, "rel_error_run": "%.4f" % (Tfr / float(r["time_solve"]) - 1),
                    "predicted_sf_s": "%.6f" % Tfs, "rel_error_sf": "%.4f" % (Tfs / float(r["time_solve"]) - 1),
                    "lockstep_s": "%.3e" % run["lockstep_s"] if run else "",
                    "pred_compute_s": "%.6f" % comp, "pred_messages_s": "%.6f" % msg, "pred_reductions_s": "%.6f" % red, "measured_sweeps_max_s": ""})
    # The scene-calibrated variant: t_update of the bench scaled by the scene's own cost per
    # update, k = measured / predicted compute of its 1-rank runs (median; the force of the
    # 1-rank run has no messages). The bench's tiled packing and a scene's rows differ in
    # cost (the overall case's rows: 14.2 ns in the run against the bench's 13.0), a
    # difference the bench alone cannot see; the 1-rank runs then no longer validate
    # anything, the 2-rank ones still do (their partition, messages and balance).
    kcal = {}
    for v in val:
        base = "step_force" if v["kind"] == "step" else v["kind"]
        if int(v["ranks"]) == 1 and v["kind"] != "step":
            kcal.setdefault((base, v["system"]), []).append(float(v["measured_s"]) / float(v["pred_compute_s"]))
    for v in val:
        base = "step_force" if v["kind"] == "step" else v["kind"]
        k = st.median(kcal.get((base, v["system"]), [1.0]))
        pc = float(v["predicted_sf_s"]) + float(v["pred_compute_s"]) * (k - 1)
        v["calibration_k"] = "%.4f" % k
        v["predicted_cal_s"] = "%.6f" % pc
        v["rel_error_cal"] = "%.4f" % (pc / float(v["measured_s"]) - 1)
    if val:
        with open(P("model_validation.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(val[0].keys()))
            w.writeheader()
            w.writerows(val)
        print("validation (median relative error of the prediction, shm parameters):")
        keys = sorted({(v["kind"], v["system"], v["ranks"], v["partition"]) for v in val}, key=str)
        summ = []
        for k in keys:
            sel = [v for v in val if (v["kind"], v["system"], v["ranks"], v["partition"]) == k]
            e = [float(v["rel_error"]) for v in sel]
            e2 = [float(v["rel_error_run"]) for v in sel]
            e3 = [float(v["rel_error_sf"]) for v in sel]
            m = [float(v["measured_s"]) for v in sel]
            pmin = float(sel[m.index(min(m))]["predicted_s"])
            summ.append({"kind": k[0], "system": k[1], "ranks": k[2], "partition": k[3], "runs": len(e),
                         "measured_median_s": "%.5f" % st.median(m), "measured_min_s": "%.5f" % min(m),
                         "predicted_pingpong_s": "%.5f" % pmin,
                         "err_pingpong_vs_median": "%.4f" % st.median(e), "err_pingpong_vs_min": "%.4f" % (pmin / min(m) - 1),
                         "err_lockstep_median": "%.4f" % st.median(e2), "err_lockstep_min": "%.4f" % min(e2, key=abs), "err_lockstep_max": "%.4f" % max(e2, key=abs),
                         "predicted_sf_s": "%.5f" % float(sel[m.index(min(m))]["predicted_sf_s"]),
                         "err_sf_vs_median": "%.4f" % st.median(e3), "err_sf_vs_min": "%.4f" % (float(sel[m.index(min(m))]["predicted_sf_s"]) / min(m) - 1),
                         "calibration_k": sel[0]["calibration_k"],
                         "err_cal_vs_median": "%.4f" % st.median(float(v["rel_error_cal"]) for v in sel),
                         "err_cal_vs_min": "%.4f" % (float(sel[m.index(min(m))]["predicted_cal_s"]) / min(m) - 1)})
            print("  %-10s %-14s N=%s %-6s: ping-pong alpha %+.1f%% of the median (%+.1f%% of the fastest run); lockstep of each run: median %+.1f%% (%+.1f%% .. %+.1f%%); PetscSF-priced messages %+.1f%% of the median; %d runs" % (
                k[0], k[1], k[2], k[3], 100 * st.median(e), 100 * (pmin / min(m) - 1), 100 * st.median(e2), 100 * min(e2), 100 * max(e2), 100 * st.median(e3), len(e)))
        with open(P("model_validation_summary.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(summ[0].keys()))
            w.writeheader()
            w.writerows(summ)

    # ---- the model's plumbing on real runs of 1, 2 and 4 (oversubscribed) ranks: sweeps and
    # traffic as measured, the prediction for each parameter set
    plumb = []
    for j in sorted(glob.glob(os.path.join(out, "plumb_*.json")) + glob.glob(os.path.join(out, "ownpack", "plumb_*.json"))):
        d = json.load(open(j))
        n, S, doms, src = domains_from_summary(d)
        row = {"file": os.path.relpath(j, out), "ranks": n, "sweeps": S, "source": src,
               "rows_max": "%.0f" % max(x["rows"] for x in doms), "neighbors_max": max(x["neighbors"] for x in doms),
               "bytes_per_sweep_max": "%.0f" % max(x["bytes_per_sweep"] for x in doms), "measured_time_solve_s": d["time_solve"]}
        for net in NETWORKS:
            row["pred_" + net + "_s"] = "%.5f" % t_force(n, S, doms, tu, net, shm)[0]
        plumb.append(row)
    if plumb:
        with open(P("model_plumbing.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(plumb[0].keys()))
            w.writeheader()
            w.writerows(plumb)

    # ---- predictions: strong scaling of the three systems, N = 1 .. 1024
    calibs = {}
    for s in SYSTEMS:
        cands = sorted(glob.glob(os.path.join(out, "b_%s_2_orb_*.json" % s)))
        if cands:
            d = json.load(open(cands[0]))
            d["_system"] = s
            calibs[s] = calibration(d)
    if "large" not in calibs and "medium" in calibs:
        calibs["large"] = dict(calibs["medium"])  # same packing density and disks: per unit length alike
    vr = {}
    for j in glob.glob(os.path.join(HERE, "vr", "*.json")):
        d = json.load(open(j))
        m = re.match(r"vr_(\w+?)_(\w+)_(\d+)\.json", os.path.basename(j))
        if m and "virtual_ranks" in d:
            vr[(m.group(1), m.group(2), int(m.group(3)))] = d
    # Virtual-rank points kept only as rows of virtual_sweeps.csv (virtual_sweeps.py; the
    # large system's): the largest domain's rows, messages and bytes, each the maximum over
    # the domains (so at most slightly pessimistic), nlgs with boundary omega 0.5.
    vr_csv = {}
    for r in read("virtual_sweeps.csv"):
        if r["solver"] != "nlgs" or r.get("boundary_omega", "0.5") not in ("0.5", "") or r["system"] not in SYSTEMS or not r["sweeps"]:
            continue
        n = int(r["N"])
        dom = {"rows": float(r["max_rows"]), "messages_per_sweep": float(r["max_messages_per_sweep"] or 0),
               "bytes_per_sweep": float(r["max_bytes_per_sweep"] or 0), "neighbors": float(r["max_messages_per_sweep"] or 0) / 2,
               "reductions_per_sweep": float(r["reductions_per_sweep"] or REDUCTIONS_PER_SWEEP)}
        vr_csv[(r["system"], r["partition"], n)] = (int(r["sweeps"]), [dom], float(r["boundary_fraction"] or 0))
    Ns = [1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024]
    strong = []
    seq_sweeps = {}  # the real 1-rank sweep count of each system (the base of S(N) / S(1))
    for r in read("points.csv"):
        if r["ranks"] == "1":
            seq_sweeps[r["system"]] = int(r["sweeps"])
    for s in SYSTEMS:
        if s not in calibs:
            continue
        C = calibs[s]["contacts_per_disk"] * SYSTEMS[s]["disks"]
        S1 = 1000  # cancels in S(N) / S(1): the efficiency does not depend on it
        for part in ("orb", "metis"):
            have_vr = any(k[0] == s and k[1] == part for k in vr)
            use_csv = not have_vr and any(k[0] == s and k[1] == part and k[2] > 1 for k in vr_csv)
            have_vr = have_vr or use_csv
            if part == "metis" and not have_vr:
                continue  # the geometric stand-in is an ORB
            for net in NETWORKS:
                T1 = t_force(1, S1, [{"rows": C, "messages_per_sweep": 0, "bytes_per_sweep": 0}], tu, net, shm)[0]
                for n in Ns:
                    if (s, part, n) in vr:
                        n_, S, doms, src = domains_from_summary(vr[(s, part, n)])
                        base = domains_from_summary(vr[(s, part, 1)])[1] if (s, part, 1) in vr else (seq_sweeps.get(s) or S)
                        sf = S / base
                        p = float(vr[(s, part, n)]["virtual_ranks"].get("boundary_fraction", float("nan")))
                        Sn = S1 * sf
                    elif use_csv and (s, part, n) in vr_csv:
                        S, doms, p = vr_csv[(s, part, n)]
                        base = vr_csv.get((s, part, 1)) or vr_csv.get((s, "orb", 1))
                        sf = S / (base[0] if base else (seq_sweeps.get(s) or S))
                        src, Sn = "virtual_ranks_csv", S1 * sf
                        if n == 1:
                            doms = [{"rows": C, "messages_per_sweep": 0, "bytes_per_sweep": 0}]
                    elif have_vr:
                        continue  # beyond the virtual-rank runs (e.g. small above 64)
                    else:
                        doms, p, sf = geometric_domains(s, n, calibs[s]) if n > 1 else ([{"rows": C, "messages_per_sweep": 0, "bytes_per_sweep": 0, "natives": SYSTEMS[s]["disks"]}], 0.0, 1.0)
                        src, Sn = "geometric", S1 * sf
                    T, comp, msg, red = t_force(n, Sn, doms, tu, net, shm)
                    strong.append({"system": s, "partition": part, "network": net, "N": n, "source": src, "rows_per_rank": "%.1f" % (C / n),
                                   "boundary_fraction": "%.4f" % p, "sweep_factor": "%.4f" % sf,
                                   "neighbors_max": max(dm.get("neighbors", 0) for dm in doms),
                                   "bytes_per_sweep_max": "%.0f" % max(dm["bytes_per_sweep"] for dm in doms),
                                   "t_update_ns": "%.2f" % (1e9 * tu(C / n, C)), "T_over_T1": "%.6f" % (T / T1),
                                   "speedup": "%.4f" % (T1 / T), "efficiency": "%.4f" % (T1 / (n * T)),
                                   "compute_share": "%.4f" % (comp / T), "message_share": "%.4f" % (msg / T), "reduction_share": "%.4f" % (red / T)})
    with open(P("model_strong.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(strong[0].keys()))
        w.writeheader()
        w.writerows(strong)

    # ---- weak scaling: 10^4 disks per rank, square box (periodic x), time per sweep
    weak = []
    cal = calibs.get("medium") or next(iter(calibs.values()))
    area_per_disk = SYSTEMS["medium"]["Lx"] * SYSTEMS["medium"]["Ly"] / SYSTEMS["medium"]["disks"]
    for net in NETWORKS:
        t1 = None
        for n in Ns:
            disks = 10000 * n
            L = math.sqrt(disks * area_per_disk)
            SYSTEMS["_weak"] = {"disks": disks, "Lx": L, "Ly": L}
            C = cal["contacts_per_disk"] * disks
            if n == 1:
                doms, p, sf = [{"rows": C, "messages_per_sweep": 0, "bytes_per_sweep": 0}], 0.0, 1.0
            else:
                doms, p, sf = geometric_domains("_weak", n, cal)
            T, comp, msg, red = t_force(n, sf, doms, tu, net, shm)  # one sequential-equivalent sweep
            t1 = T if n == 1 else t1
            weak.append({"network": net, "N": n, "disks": disks, "boundary_fraction": "%.4f" % p, "sweep_factor": "%.4f" % sf,
                         "time_per_sweep_s": "%.6e" % T, "weak_efficiency": "%.4f" % (t1 / T),
                         "compute_share": "%.4f" % (comp / T), "message_share": "%.4f" % (msg / T), "reduction_share": "%.4f" % (red / T)})
    SYSTEMS.pop("_weak", None)
    with open(P("model_weak.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(weak[0].keys()))
        w.writeheader()
        w.writerows(weak)
    plots(strong, weak)


def plots(strong, weak):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pairs = read("fig97_pairs.csv")
    nets = list(NETWORKS)
    fig, ax = plt.subplots(2, len(nets), figsize=(5 * len(nets), 8.5), sharex=True)
    style = {"small": ("s", "C0"), "medium": ("o", "C1"), "large": ("D", "C2")}
    for j, net in enumerate(nets):
        for s, (mk, col) in style.items():
            for part, ls in (("orb", "-"), ("metis", "--")):
                R = [r for r in strong if r["system"] == s and r["network"] == net and r["partition"] == part]
                if not R:
                    continue
                N = [int(r["N"]) for r in R]
                lab = "%s %s (model, %s)" % (s, part, "virtual ranks" if R[-1]["source"] == "virtual_ranks" else "geometric")
                ax[0, j].plot(N, [float(r["speedup"]) for r in R], ls, marker=mk, ms=3, color=col, mfc="none", label=lab)
                ax[1, j].plot(N, [100 * float(r["efficiency"]) for r in R], ls, marker=mk, ms=3, color=col, mfc="none")
            for part, mfc in (("orb", col), ("metis", "white")):
                e = [float(p["efficiency"]) for p in pairs if p["system"] == s and p["partition"] == part]
                if e and net == "shm":
                    m = st.median(e)
                    ax[0, j].plot([1, 2], [1, 2 * m], linestyle="none", marker=mk, color=col, mfc=mfc, ms=8, label="%s measured, %s" % (s, part))
                    ax[1, j].plot([2], [100 * m], linestyle="none", marker=mk, color=col, mfc=mfc, ms=8)
        # the thesis's statements about Fig. 9.7 (its text gives no data points)
        ax[1, j].axhspan(95, 105, xmin=0, xmax=math.log(256) / math.log(1024), color="0.85", zorder=0)
        ax[1, j].text(1.1, 106, "thesis: large ~100% to 256 ranks", fontsize=7)
        ax[1, j].axvline(24, color="0.5", ls=":", lw=1)
        ax[1, j].text(25, 12, "thesis: medium breaks\ndown at 24 (board)", fontsize=7)
        ax[1, j].plot([4, 32], [50, 50], "kx", ms=6)
        ax[1, j].text(4.5, 44, "thesis: 20% boundary at N=4 (small), 32 (medium)", fontsize=7)
        ax[0, j].plot([1, 1024], [1, 1024], "k--", lw=0.6)
        ax[0, j].set_xscale("log", base=2); ax[0, j].set_yscale("log", base=2)
        ax[0, j].set_title(NETWORKS[net]["label"], fontsize=9)
        ax[1, j].set_xscale("log", base=2)
        ax[1, j].set_ylim(0, 130)
        ax[1, j].set_xlabel("ranks N")
        ax[0, 0].set_ylabel("speedup S(N) of the force calculation")
        ax[1, 0].set_ylabel("efficiency E(N) [%]")
    ax[0, 0].legend(fontsize=7)
    fig.suptitle("Fig. 9.7 (thesis 9.5.1): model (lines; sweeps and traffic: geometric stand-in unless virtual ranks) and 1-2 real ranks (points)", fontsize=10)
    fig.tight_layout()
    fig.savefig(P("fig97_model.png"), dpi=110)
    fig, ax = plt.subplots(figsize=(6, 4))
    for net in nets:
        R = [r for r in weak if r["network"] == net]
        ax.plot([int(r["N"]) for r in R], [100 * float(r["weak_efficiency"]) for r in R], "-o", ms=3, label=NETWORKS[net]["label"])
    ax.set_xscale("log", base=2)
    ax.set_ylim(0, 110)
    ax.set_xlabel("ranks N (10^4 disks each)")
    ax.set_ylabel("weak efficiency per sweep [%]")
    ax.legend(fontsize=7)
    ax.set_title("weak scaling, 10^4 disks per rank (model)", fontsize=10)
    fig.tight_layout()
    fig.savefig(P("weak_model.png"), dpi=110)


if __name__ == "__main__":
    sys.exit(main())
