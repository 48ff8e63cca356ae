#!/usr/bin/env python3
"""Ratios and plot of runs/detect_reuse/results.csv (run.sh).

ratios.csv: for every configuration and rank count, the median over the rounds of the
per-round ratios variant / new (time per step, detection per step), so each ratio compares
runs made back to back. detect_reuse.png: time per step and detection time per step
(median over the rounds) per configuration, variants side by side, 1 and 2 ranks."""
import csv
import statistics
import sys
from collections import defaultdict

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

path = sys.argv[1] if len(sys.argv) > 1 else "results.csv"
rows = list(csv.DictReader(open(path)))
variants = ["ref", "main", "off", "new"]
configs = []
for r in rows:
    if r["config"] not in configs:
        configs.append(r["config"])
by = defaultdict(dict)  # (config, ranks, round) -> variant -> row
for r in rows:
    by[(r["config"], int(r["ranks"]), int(r["round"]))][r["variant"]] = r

out = []
for c in configs:
    for np_ in (1, 2):
        keys = [k for k in by if k[0] == c and k[1] == np_]
        if not keys:
            continue
        rec = {"config": c, "ranks": np_}
        for v in variants:
            for fld, short in (("time_per_step", "step"), ("detect_per_step", "detect")):
                vals = [float(by[k][v][fld]) for k in keys if v in by[k]]
                rec["%s_%s_ms" % (short, v)] = "%.3f" % (1e3 * statistics.median(vals)) if vals else ""
                rat = [float(by[k][v][fld]) / float(by[k]["new"][fld]) for k in keys
                       if v in by[k] and "new" in by[k] and float(by[k]["new"][fld]) > 0]
                if v != "new":
                    rec["%s_%s_over_new" % (short, v)] = "%.2f" % statistics.median(rat) if rat else ""
        nb = [by[k]["new"] for k in keys if "new" in by[k]]
        if nb:
            rec["new_list_builds"] = nb[0]["list_builds"]
            rec["new_reuse_steps"] = nb[0]["reuse_steps"]
            rec["new_skin"] = nb[0]["skin"]
        rec["rounds"] = len(keys)
        out.append(rec)
fields = []
for r in out:
    for k in r:
        if k not in fields:
            fields.append(k)
with open("ratios.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=fields)
    w.writeheader()
    w.writerows(out)

fig, axes = plt.subplots(2, 2, figsize=(13, 8))
colors = {"ref": "#999999", "main": "#5577aa", "off": "#aa7755", "new": "#33aa55"}
for col, np_ in enumerate((1, 2)):
    for row, (fld, label) in enumerate((("step", "time per step [ms]"), ("detect", "detection per step [ms]"))):
        ax = axes[row][col]
        recs = [r for r in out if r["ranks"] == np_]
        x = range(len(recs))
        wdt = 0.2
        for i, v in enumerate(variants):
            vals = [float(r["%s_%s_ms" % (fld, v)]) if r.get("%s_%s_ms" % (fld, v)) else 0 for r in recs]
            ax.bar([xx + (i - 1.5) * wdt for xx in x], vals, wdt, label=v, color=colors[v])
        ax.set_xticks(list(x))
        ax.set_xticklabels([r["config"] for r in recs])
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_title("%d rank%s" % (np_, "s" if np_ > 1 else ""))
        if row == 0 and col == 0:
            ax.legend(title="ref = 7058a50, main = branch point, off/new = this build", fontsize=7, title_fontsize=7, loc="upper left", ncol=4)
fig.suptitle("Reused detection (-cd_detect_reuse) and measurements only when asked (-cd_measure): medians over rounds")
fig.tight_layout()
fig.savefig("detect_reuse.png", dpi=110)
print("wrote ratios.csv, detect_reuse.png")
