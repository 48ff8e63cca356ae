#!/usr/bin/env python3
"""Medians and ratios of runs/settled/work.csv and the seed spread of stats.csv (run.sh)."""
import csv, os, statistics as S, sys

D = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
w = list(csv.DictReader(open(os.path.join(D, "work.csv"))))
keys = sorted({(r["config"], int(r["ranks"])) for r in w})
print("| config | ranks | runs off/on | load (median) | row updates per step off / on | skipped | sweeps per step off / on | time_sweeps off / on (s, median) | ratio | time per step off / on (ms, median) | ratio | max error |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for c, n in keys:
    g = {m: [r for r in w if r["config"] == c and int(r["ranks"]) == n and r["settled"] == m] for m in ("off", "on")}
    if not g["off"] or not g["on"]: continue
    med = lambda m, k: S.median(float(r[k]) for r in g[m])
    steps = float(g["off"][0]["steps"])
    print("| %s | %d | %d/%d | %.1f | %.0f / %.0f | %.1f%% | %.0f / %.0f | %.3f / %.3f | %.2f | %.2f / %.2f | %.2f | %.1e |" % (
        c, n, len(g["off"]), len(g["on"]), S.median(float(r["load1"]) for r in g["off"] + g["on"]),
        med("off", "row_updates") / steps, med("on", "row_updates") / steps, 100 * med("on", "skipped_fraction"),
        med("off", "sweeps") / steps, med("on", "sweeps") / steps,
        med("off", "time_sweeps"), med("on", "time_sweeps"), med("on", "time_sweeps") / med("off", "time_sweeps"),
        1e3 * med("off", "time_per_step"), 1e3 * med("on", "time_per_step"), med("on", "time_per_step") / med("off", "time_per_step"),
        max(float(r["error_last"]) for r in g["off"] + g["on"])))
p = os.path.join(D, "stats.csv")
if os.path.exists(p):
    s = list(csv.DictReader(open(p)))
    print()
    print("| settled | seeds | steps | mu_eff per seed | mean (seed spread) | solid fraction per seed | mean (seed spread) | skipped |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for m in ("off", "on"):
        g = [r for r in s if r["settled"] == m]
        if not g: continue
        mu = [float(r["mu_eff"]) for r in g]; nu = [float(r["solid_fraction"]) for r in g]
        sd = lambda x: S.stdev(x) if len(x) > 1 else float("nan")
        print("| %s | %s | %s | %s | %.4f (%.4f) | %s | %.4f (%.4f) | %.1f%% |" % (
            m, " ".join(r["seed"] for r in g), g[0]["steps"], " ".join("%.4f+-%.4f" % (float(r["mu_eff"]), float(r["mu_eff_error"])) for r in g),
            S.mean(mu), sd(mu), " ".join("%.4f+-%.4f" % (float(r["solid_fraction"]), float(r["solid_fraction_error"])) for r in g),
            S.mean(nu), sd(nu), 100 * S.mean(float(r["skipped_fraction"]) for r in g)))
