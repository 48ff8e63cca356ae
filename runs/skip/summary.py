#!/usr/bin/python3
"""runs/skip: medians and before/after ratios of results.csv -> table.md, skip.png.
Ratios are medians of the per-round ratios ref / new (both builds run back to back in a
round), so that a slow period of the shared machine hits both."""
import csv
import os
import statistics as st
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "results.csv")
rows = list(csv.DictReader(open(SRC)))
# results.csv -> table.md, skip.png; another CSV (e.g. results_prep.csv) -> its own .md, .png
STEM = os.path.splitext(os.path.abspath(SRC))[0]
TABLE, PLOT = ((os.path.join(HERE, "table.md"), os.path.join(HERE, "skip.png")) if os.path.basename(SRC) == "results.csv"
               else (STEM + ".md", STEM + ".png"))
keys = []
for r in rows:
    k = (r["config"], int(r["ranks"]))
    if k not in keys:
        keys.append(k)


def get(cfg, np_, b, col):
    return {int(r["round"]): float(r[col]) for r in rows if r["config"] == cfg and int(r["ranks"]) == np_ and r["build"] == b}


out = ["| scene | ranks | time per step ms, before / after | before / after | contact updates per step, before / after | "
       "sweeps per step, before / after | last error, before / after | not converged steps, before / after | rounds |",
       "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
plot = []
for cfg, np_ in keys:
    prep = cfg.startswith("packing_prep")
    col = "wall_s" if prep else "step_s"
    a, b = get(cfg, np_, "ref", col), get(cfg, np_, "new", col)
    common = sorted(set(a) & set(b))
    if not common:
        continue
    ratio = st.median(a[r] / b[r] for r in common)
    ta, tb = st.median(a[r] for r in common), st.median(b[r] for r in common)
    ua, ub = get(cfg, np_, "ref", "updates_per_step"), get(cfg, np_, "new", "updates_per_step")
    sa, sb = get(cfg, np_, "ref", "sweeps_per_step"), get(cfg, np_, "new", "sweeps_per_step")
    ea, eb = get(cfg, np_, "ref", "error_last"), get(cfg, np_, "new", "error_last")
    na, nb = get(cfg, np_, "ref", "not_converged"), get(cfg, np_, "new", "not_converged")
    r0 = common[0]
    unit = 1.0 if prep else 1e3
    name = cfg + (" (whole process, s)" if prep else "")
    upd = "-" if prep else "%.4g / %.4g" % (ua[r0], ub[r0])
    sw = "-" if prep else "%.3g / %.3g" % (sa[r0], sb[r0])
    out.append("| %s | %d | %.4g / %.4g | **%.2fx** | %s | %s | %.2g / %.2g | %d / %d | %d |" % (
        name, np_, unit * ta, unit * tb, ratio, upd, sw, ea[r0], eb[r0], na[r0], nb[r0], len(common)))
    plot.append((cfg, np_, ratio, (ua[r0] / ub[r0]) if not prep and ub[r0] > 0 else float("nan")))
txt = "\n".join(out) + "\n"
print(txt)
open(TABLE, "w").write(txt)
try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4))
    labels = ["%s\n%d rank%s" % (c, n, "s" if n > 1 else "") for c, n, _, _ in plot]
    x = range(len(plot))
    ax.bar([i - 0.2 for i in x], [p[2] for p in plot], 0.4, label="time per step, before / after")
    ax.bar([i + 0.2 for i in x], [p[3] for p in plot], 0.4, label="contact updates per step, before / after")
    ax.axhline(1, color="k", lw=0.8)
    ax.set_yscale("log")
    ax.set_xticks(list(x))
    ax.set_xticklabels(labels, fontsize=6, rotation=60, ha="right")
    ax.set_ylabel("7058a50 / this build")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(PLOT, dpi=120)
except ImportError:
    pass
