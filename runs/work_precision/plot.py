#!/usr/bin/python3
"""Plots work_precision.csv: error against time, one panel per problem."""
import csv, os
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
here = os.path.dirname(os.path.abspath(__file__))
rows = list(csv.DictReader(open(os.path.join(here, "work_precision.csv"))))
probs = []
for r in rows:
    if r["problem"] not in probs:
        probs.append(r["problem"])
fig, axs = plt.subplots(1, len(probs), figsize=(4.2 * len(probs), 4))
for ax, p in zip(axs, probs):
    sols = []
    for r in rows:
        if r["problem"] == p and r["solver"] not in sols:
            sols.append(r["solver"])
    for s in sols:
        rs = [r for r in rows if r["problem"] == p and r["solver"] == s and float(r["error"]) > 0]
        ax.loglog([max(float(r["time"]), 1e-6) for r in rs], [float(r["error"]) for r in rs], "o-", label=s, ms=3)
    ax.set_title(p, fontsize=9); ax.set_xlabel("solve time [s]"); ax.set_ylabel("||F|| / ||q||"); ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(here, "work_precision.png"), dpi=100)
print(os.path.join(here, "work_precision.png"))
