"""Gather the rheology study: series (data/), the steady state, averages with block errors,
points.csv, the figures and the fits. Called by `rheo.py gather`; reads work/ where it
exists (the chunks), else the committed data/ (so a checkout reproduces the figures)."""
import glob
import gzip
import json
import math
import os
import subprocess

import numpy as np

import timeseries as ts

HERE = os.path.dirname(os.path.abspath(__file__))
WORK = os.path.join(HERE, "work")
DATA = os.path.join(HERE, "data")
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
SETS = {1: dict(n=511, ly=20, lx=20), 2: dict(n=1023, ly=40, lx=20), 4: dict(n=3199, ly=50, lx=50)}
T_SS = {1: 620, 2: 2500, 4: 4000}      # Table 5.1
SAMPLE_DT = 0.2                         # -cd_measure_every 10 at dt 0.02
BLOCK = 5                               # samples per committed 1-time-unit mean
SCOLS = ["time", "mu_eff_stress", "mu_eff_wall", "solid_fraction", "Ly", "inertial_number",
         "inertial_number_boundary", "wall_ft", "wall_fn", "sweeps"]


def split_name(name):
    """'V1_dt0.01' -> ('V1', 'dt0.01'): the point and its variant tag (rheo.py's plan syntax)."""
    base, _, tag = name.partition("_")
    return base, tag


def prep_h5(s, tag):
    seed = None
    for item in (tag.split("_") if tag else []):
        if item.startswith("seed"):
            seed = item[4:]
    d = os.path.join(WORK, "set%d" % s)
    return os.path.join(d, "prep.h5") if seed in (None, "1") else os.path.join(d, "seed%s" % seed, "prep.h5")


def vkey(name):
    b = name[1:]
    return (b.endswith("lin"), float(b.replace("lin", "")))


def git_rev():
    try:
        return subprocess.check_output(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True).strip()
    except Exception:
        return "unknown"


# ------------------------------------------------------------------ work/ -> data/
def build_data(s, vdir):
    import h5py
    name = os.path.basename(vdir)
    cs = sorted(glob.glob(os.path.join(vdir, "c[0-9][0-9][0-9].json")))
    if not cs:
        return
    with h5py.File(prep_h5(s, split_name(name)[1]), "r") as f:
        g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]
        r = g["particles/radius"][:]
        box = g.attrs["box"]
    area, lx = float(np.pi * np.sum(r * r)), float(box[1] - box[0])
    rows, chunks = [], []
    for c in cs:
        js = json.load(open(c))
        a = np.genfromtxt(c.replace(".json", "_samples.csv.gz"), delimiter=",", names=True)
        nb = len(a) // BLOCK
        blk = {k: a[k][:nb * BLOCK].reshape(nb, BLOCK) for k in a.dtype.names}
        out = np.column_stack([
            blk["time"][:, -1],
            np.nanmean(blk["mu_eff_stress"], 1), np.nanmean(blk["mu_eff_wall"], 1), np.nanmean(blk["solid_fraction"], 1),
            np.nanmean(area / (lx * blk["solid_fraction"]), 1),   # Ly from the whole-cell solid fraction
            np.nanmean(blk["inertial_number"], 1), np.nanmean(blk["inertial_number_boundary"], 1),
            np.nanmean(blk["wall_ft"], 1), np.nanmean(blk["wall_fn"], 1), np.nanmean(blk["sweeps"], 1)])
        rows.append(out)
        m = js.get("measurements", {})
        prof = {k: m.get(k) for k in ("stripe_y", "stripe_samples", "velocity_profile", "velocity_profile_error",
                                      "solid_fraction_profile", "sigma_yy_profile", "sigma_xy_profile")}
        chunks.append(dict(file=os.path.basename(c), t_begin=js.get("t_begin"), t_end=js["time"], steps=js["steps"],
                           cpu_seconds=js.get("cpu_seconds"), wall_seconds=js.get("wall_seconds"),
                           sweeps_total=js["sweeps_total"], not_converged_steps=js["not_converged_steps"],
                           diverged_steps=js["diverged_steps"], git_rev=js.get("git_rev"),
                           samples=m.get("samples"),
                           coordination=m.get("coordination"), coordination_error=m.get("coordination_error"),
                           solid_fraction_bulk=m.get("solid_fraction_bulk"),
                           solid_fraction_bulk_error=m.get("solid_fraction_bulk_error"),
                           bulk_margin=m.get("bulk_margin"), largest_disk_mass=m.get("largest_disk_mass"),
                           variant=js.get("variant", ""), variant_args=js.get("variant_args"),
                           Ly_mean=float(np.nanmean(area / (lx * a["solid_fraction"]))), profiles=prof))
    os.makedirs(DATA, exist_ok=True)
    base = os.path.join(DATA, "set%d_%s" % (s, name))
    np.savetxt(base + ".csv", np.vstack(rows), delimiter=",", header=",".join(SCOLS), comments="", fmt="%.8g")
    json.dump(dict(set=s, point=name, area=area, lx=lx, chunks=chunks), open(base + "_chunks.json", "w"), indent=0)


def load_point(base):
    a = np.genfromtxt(base + ".csv", delimiter=",", names=True)
    ch = json.load(open(base + "_chunks.json"))
    return a, ch


# ------------------------------------------------------------------ analysis
P_CONF = 0.25


def profile_I(c):
    """I = |gamma_dot| sqrt(m / P) from the chunk's time-averaged velocity profile (the
    thesis's way: profiles averaged over time, then the slope), bulk h < y < Ly - h and the
    two boundary layers; with the slope's error from the stripes' errors."""
    pr = c["profiles"]
    y = np.array(pr["stripe_y"], float)
    v = np.array(pr["velocity_profile"], float)
    ev = np.array(pr["velocity_profile_error"] or [np.nan] * len(v), float)
    h, Ly = c["bulk_margin"], c["Ly_mean"]
    k = math.sqrt(c["largest_disk_mass"] / P_CONF)

    def slope(lo, hi):
        m = np.isfinite(y) & np.isfinite(v) & (y >= lo) & (y <= hi)
        if m.sum() < 2:
            return math.nan, math.nan
        yy, vv, ee = y[m], v[m], ev[m]
        wts = (yy - yy.mean()) / np.sum((yy - yy.mean()) ** 2)
        return float(np.sum(wts * vv)), float(math.sqrt(np.nansum((wts * ee) ** 2)))
    gb, eb = slope(h, Ly - h)
    g0, e0 = slope(0, h)
    g1, e1 = slope(Ly - h, Ly)
    return gb * k, eb * k, 0.5 * (abs(g0) + abs(g1)) * k, 0.5 * math.hypot(e0, e1) * k   # bulk: signed


def wmean(vals, errs, w):
    vals, errs, w = np.array(vals, float), np.array(errs, float), np.array(w, float)
    m = float(np.sum(w * vals) / np.sum(w))
    if len(vals) >= 3:
        return m, float(np.std(vals, ddof=1) / math.sqrt(len(vals)))
    if not np.isfinite(errs).any():
        return m, math.nan
    return m, float(np.sqrt(np.nansum((w * errs) ** 2)) / np.sum(w))

def halves(x, ratio_den=None):
    n = len(x)
    h = n // 2
    if ratio_den is None:
        a, b = ts.block_average(x[:h]), ts.block_average(x[h:])
    else:
        a, b = ts.ratio_block_average(x[:h], ratio_den[:h]), ts.ratio_block_average(x[h:], ratio_den[h:])
    agree = bool(abs(a["mean"] - b["mean"]) <= (a["error"] + b["error"])) if np.isfinite(a["error"]) and np.isfinite(b["error"]) else False
    return a["mean"], a["error"], b["mean"], b["error"], agree


def analyse(s, name, a, ch):
    V = float(name[1:].replace("lin", ""))
    t = a["time"]
    # the detector of nscd-sim -cd_steady auto: nu, mu_eff (5.6) and I_bulk, strict; for
    # comparison the issue-15 one (nu and mu_eff, tests (a) and (b) only) and the strict one
    # on nu and mu_eff alone
    series = [a["solid_fraction"], a["mu_eff_stress"], a["inertial_number"]]
    st = ts.detect_steady_state(series, strict=True)
    old = ts.detect_steady_state(series[:2], strict=False)
    st2 = ts.detect_steady_state(series[:2], strict=True)
    # averages from t_ss, but never from the first detector window (a transient shorter than
    # a window can pass the window tests: t_ss = 0 at V = 0.7 after 1750 time units)
    start = max(st["start"], st["window"]) if st["reached"] else st["start"]
    tss = float(t[st["start"]] - 1.0) if len(t) else math.nan      # block ends at t[i]: it starts 1 earlier
    t_from = float(t[start] - 1.0) if len(t) else math.nan
    sl = slice(start, None)
    p = dict(set=s, n=SETS[s]["n"], V=V, start="linear" if name.endswith("lin") else "ramp",
             t_total=float(t[-1]) if len(t) else 0.0, shear_distance=float(2 * V * t[-1]) if len(t) else 0.0,
             steady=st["reached"], steady_reason=st["reason"], t_ss=tss if st["reached"] else math.nan,
             t_ss_issue15=float(t[old["start"]] - 1.0) if old["reached"] else math.nan,
             t_ss_strict_nu_mu=float(t[st2["start"]] - 1.0) if st2["reached"] else math.nan,
             t_avg_from=t_from, t_avg_to=float(t[-1]), tau_detector=st["tau"])
    for key, col in [("I_bulk", "inertial_number"), ("I_boundary", "inertial_number_boundary"),
                     ("mu_stress", "mu_eff_stress"), ("nu", "solid_fraction"), ("Ly", "Ly")]:
        e = ts.block_average(a[col][sl])
        p[key], p[key + "_err"], p[key + "_tau"] = e["mean"], e["error"], e["tau"]
    e = ts.ratio_block_average(a["wall_ft"][sl], a["wall_fn"][sl])
    p["mu_wall"], p["mu_wall_err"] = e["mean"], e["error"]
    conv = True
    for key, col, den in [("mu_stress", "mu_eff_stress", None), ("mu_wall", "wall_ft", "wall_fn"),
                          ("nu", "solid_fraction", None), ("I_bulk", "inertial_number", None)]:
        h = halves(a[col][sl], a[den][sl] if den else None)
        p[key + "_half1"], p[key + "_half1_err"], p[key + "_half2"], p[key + "_half2_err"] = h[:4]
        p[key + "_halves_agree"] = h[4]
        conv = conv and h[4]
    p["converged"] = bool(conv and st["reached"])
    # Z, nu_bulk and the profiles: chunk averages over the chunks mostly after t_ss
    chunks = ch["chunks"]
    use = [c for c in chunks if c["t_begin"] is not None and (c["t_begin"] + c["t_end"]) / 2 >= t_from]
    if not use:
        use = chunks[-1:]
    w = np.array([c["samples"] for c in use], float)
    for key, ck in [("Z", "coordination"), ("nu_bulk", "solid_fraction_bulk")]:
        v = np.array([c[ck] for c in use], float)
        ee = np.array([c[ck + "_error"] if c[ck + "_error"] is not None else np.nan for c in use], float)
        p[key] = float(np.sum(w * v) / np.sum(w))
        if len(v) >= 3:
            p[key + "_err"] = float(np.std(v, ddof=1) / math.sqrt(len(v)))
        else:
            p[key + "_err"] = float(np.sqrt(np.nansum((w * ee) ** 2)) / np.sum(w))
    Ip = [profile_I(c) for c in use]
    p["I_prof"], p["I_prof_err"] = wmean([q[0] for q in Ip], [q[1] for q in Ip], w)
    p["I_prof"] = abs(p["I_prof"])     # |mean slope|: no noise floor from |.| of each chunk
    p["I_prof_boundary"], p["I_prof_boundary_err"] = wmean([q[2] for q in Ip], [q[3] for q in Ip], w)
    # Eq. 5.6 as a ratio of time averages: -sum sigma_xy / sum sigma_yy over the bulk
    # stripes of the chunk profiles (nscd-sim's mu_eff_stress is the mean of per-sample ratios)
    def mu_tavg(c):
        pr = c["profiles"]
        y = np.array(pr["stripe_y"], float)
        sxy, syy = np.array(pr["sigma_xy_profile"], float), np.array(pr["sigma_yy_profile"], float)
        m = np.isfinite(y) & np.isfinite(sxy) & np.isfinite(syy) & (y >= c["bulk_margin"]) & (y <= c["Ly_mean"] - c["bulk_margin"])
        return float(-sxy[m].sum() / syy[m].sum()) if m.any() else math.nan
    mt = [mu_tavg(c) for c in use]
    p["mu_stress_tavg"], p["mu_stress_tavg_err"] = wmean(mt, [math.nan] * len(mt), w)
    p["profile_chunks"] = len(use)
    p["profile_t_from"] = float(use[0]["t_begin"])
    cpu = sum(c["cpu_seconds"] for c in chunks if c["cpu_seconds"] is not None and np.isfinite(c["cpu_seconds"]))
    p["cpu_minutes"] = cpu / 60
    p["t_per_cpu_minute"] = p["t_total"] / (cpu / 60) if cpu > 0 else math.nan
    p["sweeps_per_step"] = sum(c["sweeps_total"] for c in chunks) / max(1, sum(c["steps"] for c in chunks))
    p["not_converged_steps"] = sum(c["not_converged_steps"] for c in chunks)
    p["git_rev_runs"] = ",".join(sorted(set(str(c["git_rev"]) for c in chunks)))
    # profiles: sample-weighted over the chunks used, on the fixed stripe grid
    prof = {}
    # stripes inside the cell in at least 90% of the samples (the top ones are above the
    # momentary wall part of the time)
    L = max(len(c["profiles"]["stripe_samples"] or []) for c in use)
    inside = np.zeros(L)
    for c in use:
        ss = np.array(c["profiles"]["stripe_samples"], float)
        inside[:len(ss)] += ss
    prof["inside"] = inside >= 0.9 * sum(c["samples"] for c in use)
    for k in ("stripe_y", "velocity_profile", "solid_fraction_profile", "sigma_yy_profile", "sigma_xy_profile"):
        L = max(len(c["profiles"][k] or []) for c in use)
        acc, wt = np.zeros(L), np.zeros(L)
        for c, wc in zip(use, w):
            v = np.array(c["profiles"][k], float)
            m = np.isfinite(v)
            acc[:len(v)][m] += wc * v[m]
            wt[:len(v)][m] += wc
        prof[k] = np.where(wt > 0, acc / np.maximum(wt, 1e-300), np.nan)
    return p, prof


# ------------------------------------------------------------------ fits
def fit_mu(I, mu, err):
    from scipy.optimize import curve_fit
    f = lambda x, m0, A, B: m0 + A * x ** B
    popt, pcov = curve_fit(f, I, mu, p0=(0.2, 0.5, 1.0), sigma=err, absolute_sigma=True, maxfev=20000)
    chi2 = float(np.sum(((mu - f(I, *popt)) / err) ** 2))
    dof = len(I) - 3
    return popt, np.sqrt(np.diag(pcov)), chi2, dof


def fit_nu(I, nu, err):
    A = np.column_stack([np.ones_like(I), -I]) / err[:, None]
    coef, *_ = np.linalg.lstsq(A, nu / err, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    chi2 = float(np.sum(((nu - (coef[0] - coef[1] * I)) / err) ** 2))
    return coef, np.sqrt(np.diag(cov)), chi2, len(I) - 2


def write_table(points, fits):
    f = lambda x, e, d=3: ("%.*f +- %.*f" % (d, x, d, e)) if np.isfinite(e) else ("%.*f" % (d, x))
    g = lambda x, e: ("%.2g +- %.1g" % (x, e)) if np.isfinite(e) else ("%.2g" % x)
    L = ["| set | V | start | t run | shear dist. 2Vt | t_ss (strict) | averages over | t_ss (issue 15) | halves agree | I (profile) | I_bulk (mean of per-sample) | I_boundary | mu_eff 5.6 | mu_eff 5.6, ratio of time averages | mu_eff 5.7 | nu (cell) | nu (bulk) | Z | CPU min |",
         "| --- " * 19 + "|"]
    for p in points:
        L.append("| %d | %g | %s | %.0f | %.0f | %s | %.0f-%.0f | %s | %s | %s | %s | %.2g | %s | %s | %s | %s | %s | %s | %.1f |" % (
            p["set"], p["V"], p["start"], p["t_total"], p["shear_distance"],
            ("%.0f" % p["t_ss"]) if p["steady"] else "not steady", p["t_avg_from"], p["t_avg_to"],
            ("%.0f" % p["t_ss_issue15"]) if np.isfinite(p["t_ss_issue15"]) else "-",
            ("yes" if p["converged"] else "no") if p["steady"] else "-",
            g(p["I_prof"], p["I_prof_err"]), g(p["I_bulk"], p["I_bulk_err"]), p["I_prof_boundary"],
            f(p["mu_stress"], p["mu_stress_err"]), f(p["mu_stress_tavg"], p["mu_stress_tavg_err"]), f(p["mu_wall"], p["mu_wall_err"]), f(p["nu"], p["nu_err"], 4),
            f(p["nu_bulk"], p["nu_bulk_err"], 4), f(p["Z"], p["Z_err"], 2), p["cpu_minutes"]))
    L.append("")
    for _, F in sorted(fits.items()):
        L.append("Fit, set %d, %s: %d points (V = %s)%s; parameter errors scaled by sqrt(chi2 / dof) where that exceeds 1:" % (
            F["set"], F["kind"], F["points"], ", ".join("%g" % v for v in F["V"]),
            " steady, I resolved" if F["kind"] == "steady" else
            " with I > 1e-3 resolved, steady or not (not steady: averages over the last half, errors without the drift)"))
        L.append("")
        for key, lab in (("mu_stress", "mu_eff 5.6"), ("mu_wall", "mu_eff 5.7")):
            q = F[key]
            if "mu0" in q:
                L.append("* %s = mu_0 + A I^B: mu_0 = %.4f +- %.4f, A = %.3f +- %.3f, B = %.3f +- %.3f (chi2 %.1f for %d dof)" %
                         (lab, q["mu0"], q["mu0_err"], q["A"], q["A_err"], q["B"], q["B_err"], q["chi2"], q["dof"]))
            else:
                L.append("* %s: fit failed (%s)" % (lab, q.get("error")))
        for key, lab in (("nu_bulk", "nu (bulk)"), ("nu", "nu (cell)")):
            q = F[key]
            L.append("* %s = nu_0 - b I: nu_0 = %.4f +- %.4f, b = %.3f +- %.3f (chi2 %.1f for %d dof)" %
                     (lab, q["nu0"], q["nu0_err"], q["b"], q["b_err"], q["chi2"], q["dof"]))
        L.append("")
    if not any(F["kind"] == "steady" for F in fits.values()):
        L.append("No steady fit yet: fewer than 4 steady points with a resolved I in every set.")
        L.append("")
    if not fits:
        L.append("No fit yet: fewer than 4 points with a resolved I in every set.")
        L.append("")
    txt = "\n".join(L)
    open(os.path.join(HERE, "table.md"), "w").write(txt)
    doc = os.path.join(ROOT, "docs", "results.md")
    d = open(doc).read()
    a, b = "<!-- rheology-table: generated by runs/rheology/gather.py -->", "<!-- end rheology-table -->"
    if a in d and b in d:
        d = d[:d.index(a) + len(a)] + "\n" + txt + "\n" + d[d.index(b):]
        open(doc, "w").write(d)


# ------------------------------------------------------------------ sensitivity
# (quantity key in analyse(), label, decimals)
SENS_Q = [("mu_stress", "mu_eff 5.6", 4), ("mu_stress_tavg", "mu_eff 5.6, ratio of time averages", 4),
          ("mu_wall", "mu_eff 5.7", 4), ("nu_bulk", "nu (bulk)", 4),
          ("I_prof", "I_bulk (profile)", 4), ("Z", "Z", 3)]
SENS_SETTING = {"dt": "time step", "tol": "solver tolerance", "seed": "seed (packing)", "wallmass": "wall mass"}


def _setting(tag):
    keys = [k for k in ("wallmass", "seed", "tol", "dt") if any(i.startswith(k) for i in tag.split("_"))]
    return "+".join(sorted(keys))


def sensitivity(points, variants):
    """Each variant against the study's point of the same set and V (the baseline: dt 0.02,
    tol 1e-3, seed 1, wall mass of one layer of disks): difference in units of the combined
    error bar sqrt(e_v^2 + e_b^2) for mu_eff both ways, the bulk nu, the bulk I and Z.
    Writes sensitivity.csv and sensitivity.md (also into docs/results.md between its
    markers); a setting moves a figure when |d| / e > 2 anywhere."""
    if not variants:
        return
    base = {(p["set"], p["V"]): p for p in points if p["start"] == "ramp"}
    rows = []
    for v in sorted(variants, key=lambda p: (p["set"], p["V"], list(SENS_SETTING).index(_setting(p["variant"]).split("+")[0])
                                             if _setting(p["variant"]).split("+")[0] in SENS_SETTING else 9, p["variant"])):
        b = base.get((v["set"], v["V"]))
        if b is None:
            continue
        r = dict(set=v["set"], V=v["V"], variant=v["variant"], setting=_setting(v["variant"]),
                 t_total=v["t_total"], t_avg_from=v["t_avg_from"], steady=v["steady"], converged=v["converged"],
                 base_t_total=b["t_total"], base_t_avg_from=b["t_avg_from"], cpu_minutes=v["cpu_minutes"],
                 sweeps_per_step=v["sweeps_per_step"], base_sweeps_per_step=b["sweeps_per_step"],
                 not_converged_steps=v["not_converged_steps"])
        zmax = 0.0
        for q, _, _ in SENS_Q:
            e = math.hypot(v[q + "_err"], b[q + "_err"])
            d = v[q] - b[q]
            z = d / e if e > 0 else math.nan
            r.update({q: v[q], q + "_err": v[q + "_err"], q + "_base": b[q], q + "_base_err": b[q + "_err"],
                      q + "_diff": d, q + "_z": z, q + "_rel": d / b[q] if b[q] else math.nan})
            if np.isfinite(z):
                zmax = max(zmax, abs(z))
        r["max_abs_z"] = zmax
        rows.append(r)
    if not rows:
        return
    keys = list(rows[0].keys())
    with open(os.path.join(HERE, "sensitivity.csv"), "w") as f:
        f.write(",".join(keys) + ",git_rev_gather\n")
        rev = git_rev()
        for r in rows:
            f.write(",".join(("%.6g" % r[k]) if isinstance(r[k], float) else str(r[k]) for k in keys) + "," + rev + "\n")
    # the seeds among themselves: the scatter of the three packings about their mean against
    # the error bars (chi2 per dof ~ 1 when the error bars cover the packing-to-packing spread)
    seedchi = {}
    for V in sorted(set(r["V"] for r in rows)):
        sv = [r for r in rows if r["V"] == V and r["setting"] == "seed"]
        if not sv:
            continue
        S = [base[(sv[0]["set"], V)]] + [next(p for p in variants if p["set"] == r["set"] and p["V"] == V and p["variant"] == r["variant"])
                                         for r in sv]
        if len(S) < 3:
            continue
        for q, _, _ in SENS_Q:
            x = np.array([p[q] for p in S])
            e = np.array([p[q + "_err"] for p in S])
            w = 1 / e ** 2
            m = np.sum(w * x) / np.sum(w)
            seedchi[(V, q)] = (float(np.sum(((x - m) / e) ** 2)), len(S) - 1, float(np.std(x, ddof=1)), float(np.mean(e)))
    fmt = lambda x, e, d: ("%.*f +- %.*f" % (d, x, d, e)) if np.isfinite(e) else ("%.*f" % (d, x))
    L = ["| set | V | variant | t run (avg. from) | steady | sweeps/step | " + " | ".join(
        "%s | d/e" % lab for _, lab, _ in SENS_Q) + " | max abs d/e |",
         "| --- " * (6 + 2 * len(SENS_Q) + 1) + "|"]
    done_base = set()
    for r in rows:
        b = base[(r["set"], r["V"])]
        if (r["set"], r["V"]) not in done_base:
            done_base.add((r["set"], r["V"]))
            L.append("| %d | %g | **baseline** (dt 0.02, tol 1e-3, seed 1) | %.0f (%.0f) | %s | %.1f | %s | %.2f |" % (
                r["set"], r["V"], b["t_total"], b["t_avg_from"], "yes" if b["steady"] else "no", b["sweeps_per_step"],
                " | ".join("%s | -" % fmt(b[q], b[q + "_err"], d) for q, _, d in SENS_Q), 0.0))
        L.append("| %d | %g | %s | %.0f (%.0f) | %s | %.1f | %s | %.1f |" % (
            r["set"], r["V"], r["variant"], r["t_total"], r["t_avg_from"], "yes" if r["steady"] else "no", r["sweeps_per_step"],
            " | ".join("%s | %s" % (fmt(r[q], r[q + "_err"], d), ("%+.1f" % r[q + "_z"]) if np.isfinite(r[q + "_z"]) else "no error")
                       for q, _, d in SENS_Q), r["max_abs_z"]))
    L.append("")
    L.append("d/e: (variant - baseline) / sqrt(e_variant^2 + e_baseline^2), e the block-averaged error bars "
             "(Z, the bulk nu, I_bulk from the profile and the ratio of time averages: the scatter of the 250-unit "
             "chunk values after t_ss). mu_eff 5.6 is the mean of per-sample ratios (nscd-sim's mu_eff_stress); "
             "Z counts the contacts with a positive normal impulse in the sampled step.")
    L.append("")
    L.append("Verdicts (a figure moves when |d/e| > 2; with %d comparisons per setting and V, one |d/e| of 2-3 "
             "is expected by chance now and then, 3 is not):" % len(SENS_Q))
    L.append("")
    for st in ("seed", "dt", "tol", "wallmass"):
        R = [r for r in rows if r["setting"] == st]
        if not R:
            L.append("* %s: not run" % SENS_SETTING[st])
            continue
        parts = []
        for r in R:
            moved = ["%s %+.1f" % (lab, r[q + "_z"]) for q, lab, _ in SENS_Q if np.isfinite(r[q + "_z"]) and abs(r[q + "_z"]) > 2]
            parts.append("V = %g %s: %s" % (r["V"], r["variant"], ("moves " + ", ".join(moved)) if moved else
                                            "within (max |d/e| %.1f)" % r["max_abs_z"]))
        zz = max(r["max_abs_z"] for r in R)
        verdict = "within the error bars" if zz <= 2 else ("marginal (2 < |d/e| <= 3)" if zz <= 3 else "MOVES beyond the error bars")
        L.append("* %s: **%s** -- %s" % (SENS_SETTING[st], verdict, "; ".join(parts)))
    if seedchi:
        L.append("")
        L.append("Seeds 1-3 among themselves (chi2 of the three about their weighted mean, 2 dof; spread = their "
                 "standard deviation against the mean error bar):")
        L.append("")
        for V in sorted(set(k[0] for k in seedchi)):
            L.append("* V = %g: " % V + "; ".join("%s chi2 %.1f, spread %.2g vs error %.2g" % (
                lab, seedchi[(V, q)][0], seedchi[(V, q)][2], seedchi[(V, q)][3]) for q, lab, _ in SENS_Q))
    txt = "\n".join(L)
    open(os.path.join(HERE, "sensitivity.md"), "w").write(txt + "\n")
    doc = os.path.join(ROOT, "docs", "results.md")
    d = open(doc).read()
    a_, b_ = "<!-- rheology-sensitivity: generated by runs/rheology/gather.py -->", "<!-- end rheology-sensitivity -->"
    if a_ in d and b_ in d:
        d = d[:d.index(a_) + len(a_)] + "\n" + txt + "\n" + d[d.index(b_):]
        open(doc, "w").write(d)
    print(txt)


# ------------------------------------------------------------------ main
def main():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if os.path.isdir(WORK):
        for s in SETS:
            for vdir in glob.glob(os.path.join(WORK, "set%d" % s, "V*")):
                build_data(s, vdir)
    points, profs, series = [], {}, {}
    variants = []        # the sensitivity study's points (data/setS_V<V>_<TAG>.csv)
    for base in sorted(glob.glob(os.path.join(DATA, "set*_V*.csv"))):
        b = os.path.basename(base)[:-4]
        s, full = int(b.split("_")[0][3:]), b.split("_", 1)[1]
        name, tag = split_name(full)
        a, ch = load_point(base[:-4])
        if tag:
            if a.ndim == 0 or len(np.atleast_1d(a)) < 20:
                continue
            p, _ = analyse(s, name, a, ch)
            p["variant"] = tag
            variants.append(p)
            continue
        if a.ndim == 0 or len(np.atleast_1d(a)) < 20:
            continue
        p, prof = analyse(s, name, a, ch)
        points.append(p)
        profs[(s, name)] = prof
        series[(s, name)] = (a, p)
    points.sort(key=lambda p: (p["set"], p["start"] != "ramp", p["V"]))
    rev = git_rev()
    keys = list(points[0].keys()) + ["git_rev_gather"]
    with open(os.path.join(HERE, "points.csv"), "w") as f:
        f.write(",".join(keys) + "\n")
        for p in points:
            p["git_rev_gather"] = rev
            f.write(",".join(("%.6g" % p[k]) if isinstance(p[k], float) else str(p[k]) for k in keys) + "\n")
    # fits per set: over the steady points ("steady", when there are 4), and "provisional"
    # over every flowing point (I resolved, > 1e-3), steady or not (then last-half averages)
    fits = {}
    for s in SETS:
        for kind in ("steady", "provisional"):
            P = [p for p in points if p["set"] == s and p["start"] == "ramp" and np.isfinite(p["mu_stress_err"])
                 and p["I_prof"] > 2 * p["I_prof_err"] and (p["steady"] if kind == "steady" else p["I_prof"] >= 1e-3)]
            if len(P) < 4:
                continue
            I = np.array([p["I_prof"] for p in P])
            out = {"set": s, "kind": kind, "points": len(P), "V": [p["V"] for p in P]}
            for key in ("mu_stress", "mu_wall"):
                mu = np.array([p[key] for p in P])
                er = np.array([max(p[key + "_err"], 1e-4) for p in P])
                try:
                    popt, perr, chi2, dof = fit_mu(I, mu, er)
                    sc = max(1.0, math.sqrt(chi2 / dof)) if dof > 0 else 1.0
                    out[key] = dict(mu0=popt[0], A=popt[1], B=popt[2], mu0_err=sc * perr[0], A_err=sc * perr[1],
                                    B_err=sc * perr[2], chi2=chi2, dof=dof)
                except Exception as ex:
                    out[key] = dict(error=str(ex))
            for key in ("nu_bulk", "nu"):
                nu = np.array([p[key] for p in P])
                er = np.array([max(p[key + "_err"], 1e-5) for p in P])
                coef, cerr, chi2, dof = fit_nu(I, nu, er)
                sc = max(1.0, math.sqrt(chi2 / dof)) if dof > 0 else 1.0
                out[key] = dict(nu0=coef[0], b=coef[1], nu0_err=sc * cerr[0], b_err=sc * cerr[1], chi2=chi2, dof=dof)
            fits["set%d_%s" % (s, kind)] = out
    json.dump(fits, open(os.path.join(HERE, "fits.json"), "w"), indent=1, default=float)
    # ---- figures
    mk = {1: "o", 2: "s", 4: "^"}
    col = {1: "C0", 2: "C1", 4: "C2"}
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    for s in SETS:
        for key, a_, fill in (("mu_stress", ax[0], True), ("mu_wall", ax[1], True)):
            P = [p for p in points if p["set"] == s and p["start"] == "ramp" and p["t_total"] >= 200]   # (not a 40-unit chunk)
            for p in P:
                face = col[s] if p["converged"] else ("white" if p["steady"] else "none")
                a_.errorbar(max(p["I_prof"], 1e-5), p[key], xerr=p["I_prof_err"], yerr=p[key + "_err"], fmt=mk[s], color=col[s],
                            mfc=face, ms=6, capsize=2, alpha=1.0 if p["steady"] else 0.5)
            a_.plot([], [], mk[s], color=col[s], label="set %d (n = %d)" % (s, SETS[s]["n"]))
            for kind, ls in (("steady", "-"), ("provisional", "--")):
                FF = fits.get("set%d_%s" % (s, kind))
                if FF and "mu0" in FF.get(key, {}):
                    F = FF[key]
                    x = np.logspace(-3, math.log10(0.3), 200)
                    a_.plot(x, F["mu0"] + F["A"] * x ** F["B"], ls, color=col[s], lw=1,
                            label=r"%s fit $\mu_0$=%.3f$\pm$%.3f A=%.2f$\pm$%.2f B=%.2f$\pm$%.2f" %
                            (kind, F["mu0"], F["mu0_err"], F["A"], F["A_err"], F["B"], F["B_err"]))
    for a_, t in zip(ax, [r"$\mu_{eff}$ Eq. 5.6 (bulk stress, $h<y<L_y-h$)", r"$\mu_{eff}$ Eq. 5.7 (wall forces)"]):
        a_.set_xscale("log")
        a_.set_xlabel(r"$I = \dot\gamma\sqrt{m/P}$, $\dot\gamma$ of the time-averaged bulk profile")
        a_.set_title(t, fontsize=10)
        a_.grid(alpha=0.3)
        a_.legend(fontsize=7)
    ax[0].set_ylabel(r"$\mu_{eff}$")
    fig.suptitle("filled: steady and converged (halves agree); open: steady, halves disagree; faint: not steady (last half)",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "mu_I.png"), dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    for s in SETS:
        for key, a_ in (("nu_bulk", ax[0]), ("nu", ax[1])):
            for p in [p for p in points if p["set"] == s and p["start"] == "ramp" and p["t_total"] >= 200]:
                face = col[s] if p["converged"] else ("white" if p["steady"] else "none")
                a_.errorbar(max(p["I_prof"], 1e-5), p[key], xerr=p["I_prof_err"], yerr=p[key + "_err"], fmt=mk[s], color=col[s],
                            mfc=face, ms=6, capsize=2, alpha=1.0 if p["steady"] else 0.5)
            a_.plot([], [], mk[s], color=col[s], label="set %d" % s)
            for kind, ls in (("steady", "-"), ("provisional", "--")):
                FF = fits.get("set%d_%s" % (s, kind))
                if FF:
                    F = FF[key]
                    x = np.linspace(0, max(p["I_prof"] for p in points if p["set"] == s), 50)
                    a_.plot(x, F["nu0"] - F["b"] * x, ls, color=col[s], lw=1,
                            label=r"%s fit $\nu_0$=%.4f$\pm$%.4f b=%.3f$\pm$%.3f" % (kind, F["nu0"], F["nu0_err"], F["b"], F["b_err"]))
    ax[0].set_title(r"$\nu$ in the bulk $h<y<L_y-h$ (chunk means after $t_{ss}$)", fontsize=10)
    ax[1].set_title(r"$\nu$ of the whole cell", fontsize=10)
    for a_ in ax:
        a_.set_xlabel(r"$I$ (time-averaged bulk profile)")
        a_.grid(alpha=0.3)
        a_.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "nu_I.png"), dpi=110)
    plt.close(fig)
    # profiles per V, one figure per set
    for s in SETS:
        keys_ = sorted([k for k in profs if k[0] == s], key=lambda k: vkey(k[1]))
        if not keys_:
            continue
        fig, ax = plt.subplots(1, 4, figsize=(15, 4.5), sharey=True)
        cm = plt.get_cmap("viridis")
        for i, k in enumerate(keys_):
            pr = profs[k]
            p = [q for q in points if q["set"] == s and ("V" + ("%g" % q["V"]) + ("lin" if q["start"] == "linear" else "")) == k[1]][0]
            y = np.where(pr["inside"][:len(pr["stripe_y"])], pr["stripe_y"], np.nan)
            c = cm(i / max(1, len(keys_) - 1))
            ls = "--" if k[1].endswith("lin") else "-"
            lab = "%s I=%.2g%s" % (k[1], p["I_prof"], "" if p["steady"] else " (not steady)")
            ax[0].plot(pr["velocity_profile"] / p["V"], y, ls, color=c, label=lab)
            ax[1].plot(pr["solid_fraction_profile"], y, ls, color=c)
            ax[2].plot(-pr["sigma_yy_profile"], y, ls, color=c)
            with np.errstate(invalid="ignore", divide="ignore"):
                ax[3].plot(-pr["sigma_xy_profile"] / pr["sigma_yy_profile"], y, ls, color=c)
        ax[0].set_xlabel(r"$v_x / V$")
        ax[1].set_xlabel(r"$\nu$")
        ax[1].set_xlim(0.6, 0.9)
        ax[2].set_xlabel(r"$-\sigma_{yy}$")
        ax[3].set_xlabel(r"$-\sigma_{xy}/\sigma_{yy}$")
        ax[3].set_xlim(0, 0.6)
        ax[0].set_ylabel("y above the bottom wall")
        ax[0].legend(fontsize=7)
        for a_ in ax:
            a_.grid(alpha=0.3)
        fig.suptitle("set %d (n = %d): profiles averaged after t_ss (or over the last chunk)" % (s, SETS[s]["n"]), fontsize=10)
        fig.tight_layout()
        fig.savefig(os.path.join(HERE, "profiles_set%d.png" % s), dpi=100)
        plt.close(fig)
    # time series with t_ss (the detector's validation)
    for s in SETS:
        keys_ = sorted([k for k in series if k[0] == s], key=lambda k: vkey(k[1]))
        if not keys_:
            continue
        fig, ax = plt.subplots(len(keys_), 3, figsize=(14, 1.9 * len(keys_)), squeeze=False)
        for i, k in enumerate(keys_):
            a, p = series[k]
            for j, (col_, lab) in enumerate((("solid_fraction", r"$\nu$"), ("mu_eff_stress", r"$\mu_{5.6}$"), ("Ly", r"$L_y$"))):
                ax[i, j].plot(a["time"], a[col_], lw=0.5)
                if p["steady"]:
                    ax[i, j].axvline(p["t_ss"], color="g", lw=1)
                if np.isfinite(p["t_ss_issue15"]):
                    ax[i, j].axvline(p["t_ss_issue15"], color="r", ls=":", lw=1)
                ax[i, j].set_ylabel(lab)
                ax[i, j].set_title("set %d %s" % (s, k[1]), fontsize=8)
        fig.suptitle("1-time-unit means; green: t_ss of the strict detector; red dotted: issue-15 detector", fontsize=9)
        fig.tight_layout()
        fig.savefig(os.path.join(HERE, "series_set%d.png" % s), dpi=80)
        plt.close(fig)
    write_table(points, fits)
    sensitivity(points, variants)
    for p in points:
        print("set %d %-7s %-6s t %6.0f steady %-5s t_ss %6.0f (issue15 %6.0f) I %.3g+-%.2g Iprof %.3g+-%.2g Ibd %.3g mu %.4f+-%.4f / %.4f+-%.4f nu %.4f+-%.4f Z %.3f conv %s %s" % (
            p["set"], "%g" % p["V"], p["start"], p["t_total"], p["steady"], p["t_ss"], p["t_ss_issue15"], p["I_bulk"], p["I_bulk_err"], p["I_prof"], p["I_prof_err"], p["I_prof_boundary"],
            p["mu_stress"], p["mu_stress_err"], p["mu_wall"], p["mu_wall_err"], p["nu"], p["nu_err"], p["Z"], p["converged"],
            p["steady_reason"]))
    print(json.dumps(fits, indent=1, default=float))
