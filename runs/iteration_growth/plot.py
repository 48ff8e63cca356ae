#!/usr/bin/python3
"""Plots iteration_growth.csv: N_I(Np)/N_I(1) vs Np per case, with the thesis model."""
import csv, os
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
here = os.path.dirname(os.path.abspath(__file__))
rows = list(csv.DictReader(open(os.path.join(here, "iteration_growth.csv"))))
# The model N_I(Np)/N_I(1) = 1 / (1 - p (1 - 1/1.53)), with the thesis's p = (Np - 1)/n for
# the chain (one diameter per internal boundary) and the measured p elsewhere.
for r in rows:
    p = (int(r["np"]) - 1) / int(r["n"]) if r["case"] == "chain" else float(r["boundary_fraction"])
    r["model"] = str(1.0 / (1.0 - p * (1.0 - 1.0 / 1.53)))
keys = []
for r in rows:
    k = (r["case"], r["n"], r["partition"])
    if k not in keys:
        keys.append(k)
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
for i, k in enumerate(keys):
    rs = [r for r in rows if (r["case"], r["n"], r["partition"]) == k]
    npv = [int(r["np"]) for r in rs]
    ax[0].plot(npv, [float(r["ratio"]) for r in rs], "o-", color="C%d" % i, label="%s n=%s %s" % k)
    ax[0].plot(npv, [float(r["model"]) for r in rs], "x--", color="C%d" % i, lw=0.8)
    ax[1].plot([float(r["boundary_fraction"]) for r in rs], [float(r["ratio"]) for r in rs], "o", color="C%d" % i, label="%s n=%s %s" % k)
import numpy as np
pp = np.linspace(0, 1, 50)
ax[1].plot(pp, 1 / (1 - pp * (1 - 1 / 1.53)), "k--", label="model, D_s/D_p = 1.53")
ax[0].set_xlabel("ranks Np"); ax[0].set_ylabel("N_I(Np) / N_I(1)"); ax[0].legend(fontsize=7); ax[0].set_title("sweeps to tolerance (x: model with measured p)")
ax[1].set_xlabel("boundary-contact fraction p"); ax[1].set_ylabel("N_I(Np) / N_I(1)"); ax[1].legend(fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(here, "iteration_growth.png"), dpi=110)
print(os.path.join(here, "iteration_growth.png"))
