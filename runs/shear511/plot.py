#!/usr/bin/python3
"""Shear cell n = 511 (thesis Table 5.1, set 1): mu_eff vs time by both methods
(Eq. 5.6 from the bulk stress, Eq. 5.7 from the wall forces) and the time-averaged
profiles from summary.json. Usage: plot.py [DIR] (default: this script's folder)."""
import csv, json, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

d = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
rows = list(csv.DictReader(open(os.path.join(d, "shear.csv"))))
t = np.array([float(r["time"]) for r in rows])
ms = np.array([float(r["mu_eff_stress"]) for r in rows])
mw = np.array([float(r["mu_eff_wall"]) for r in rows])
ok = np.isfinite(ms) & np.isfinite(mw)
t, ms, mw = t[ok], ms[ok], mw[ok]
def running(x, w=50):
    k = np.ones(w) / w
    return np.convolve(x, k, mode="valid")
s = json.load(open(os.path.join(d, "summary.json")))
m = s["measurements"]
fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
ax[0].plot(t, ms, ",", color="C0", alpha=0.3)
ax[0].plot(t, mw, ",", color="C1", alpha=0.3)
ax[0].plot(t[49:], running(ms), color="C0", label="Eq. 5.6 (bulk stress), running mean")
ax[0].plot(t[49:], running(mw), color="C1", label="Eq. 5.7 (wall forces), running mean")
ax[0].axhline(m["mu_eff_stress"], color="C0", ls="--", lw=0.8)
ax[0].axhline(m["mu_eff_wall"], color="C1", ls="--", lw=0.8)
ax[0].set_xlabel("time [T]"); ax[0].set_ylabel(r"$\mu_{eff}$"); ax[0].set_ylim(0, 0.6); ax[0].legend(fontsize=8)
ax[0].set_title("n=%d, V=%s: steady-state averages %.3f / %.3f" % (s["particles"], "0.5", m["mu_eff_stress"], m["mu_eff_wall"]))
y = np.array(m["stripe_y"])
ax[1].plot(m["velocity_profile"], y, "o-"); ax[1].set_xlabel(r"$v_x(y)$ (Eq. 5.1)"); ax[1].set_ylabel("y [d]")
ax[1].axvline(-0.5, color="k", lw=0.5); ax[1].axvline(0.5, color="k", lw=0.5); ax[1].set_title("velocity profile (walls at -V, +V)")
ax[2].plot(np.array(m["sigma_yy_profile"]) / 0.25, y, "o-", label=r"$\sigma_{yy}/P$")
ax[2].plot(-np.array(m["sigma_xy_profile"]) / 0.25, y, "s-", label=r"$-\sigma_{xy}/P$")
ax[2].plot(m["solid_fraction_profile"], y, "^-", label=r"$\nu(y)$")
ax[2].set_xlabel("profile"); ax[2].legend(fontsize=8); ax[2].set_title("stress and solid fraction")
fig.tight_layout()
out = os.path.join(d, "shear511.png")
fig.savefig(out, dpi=110)
print(out)
