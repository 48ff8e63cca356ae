#!/usr/bin/env python3
"""Ratios of runs/islands/results.csv: per configuration and rank count, the median over
the rounds of time per step, solve time per step and row updates per step of each variant,
and the ratios off / auto and off / on (> 1: the islands are faster)."""
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1] if len(sys.argv) > 1 else "results.csv")))
keys = sorted({(r["config"], int(r["ranks"])) for r in rows})
print("%-12s %2s %-5s %12s %12s %12s %12s %8s %8s" % ("config", "np", "var", "step [ms]", "solve [ms]", "updates", "full", "saved", "islands"))
for cfg, np in keys:
    med = {}
    for v in ("off", "auto", "on"):
        rr = [r for r in rows if r["config"] == cfg and int(r["ranks"]) == np and r["variant"] == v]
        if not rr: continue
        m = {k: statistics.median(float(r[k]) for r in rr) for k in ("time_per_step", "solve_per_step", "updates_per_step", "full_updates_per_step", "saved_fraction", "islands")}
        med[v] = m
        print("%-12s %2d %-5s %12.3f %12.3f %12.0f %12.0f %8.3f %8.0f" % (cfg, np, v, 1e3 * m["time_per_step"], 1e3 * m["solve_per_step"],
              m["updates_per_step"], m["full_updates_per_step"], m["saved_fraction"], m["islands"]))
    for v in ("auto", "on"):
        if "off" in med and v in med:
            o, n = med["off"], med[v]
            print("%-12s %2d off/%-4s step %.2fx  solve %.2fx  updates %.2fx" % (cfg, np, v, o["time_per_step"] / n["time_per_step"],
                  o["solve_per_step"] / n["solve_per_step"], o["updates_per_step"] / max(n["updates_per_step"], 1)))
