#!/usr/bin/python3
"""How often do the study's convergence tests fail on series that ARE stationary, and how
often do they catch a drift? (issue 15: "the two halves of its sampling window agree within
their error bars"; the detector of timeseries.py.)

Synthetic series: AR(1), x_t = a x_{t-1} + sqrt(1 - a^2) e_t (unit variance), with the
integrated autocorrelation time tau (Sokal's convention of timeseries.py: the variance of
a mean of n samples is 2 tau / n) set by a = (2 tau - 1) / (2 tau + 1); lengths L = k tau
in samples (the study's samples are 1-time-unit means; its tau are 5-170 samples, its
steady parts 500-15 000 samples, i.e. 10-150 tau). For every (tau, k), `--trials` series:

  * the halves test of gather.py on the whole series: the two halves' block averages
    (timeseries.block_average: blocks of 6 tau estimated, at least 8 blocks), and
      - "sum":  |m1 - m2| <= e1 + e2           (gather.py's *_halves_agree, literal)
      - "z2":   |m1 - m2| <= 2 sqrt(e1^2 + e2^2)
      - "z3":   |m1 - m2| <= 3 sqrt(e1^2 + e2^2)
    and the rms of z = (m1 - m2) / sqrt(e1^2 + e2^2) (1 when the error bars are right);
  * the steady-state detector (timeseries.detect_steady_state, strict, one series;
    min_taus 100 and, for comparison, 0): the fraction of stationary series NOT declared
    steady from their start or a later window ("false alarm"), by reason;
  * with --drift D: the same with a linear drift of D standard deviations of the series
    over its length added (the tests' power).

Writes calibrate.csv and prints a markdown table (docs/results.md, "How the convergence
tests were calibrated"). Deterministic (--seed). About 3 min with the defaults.

Usage: calibrate.py [--trials 300] [--seed 1] [--drift 0,0.5]"""
import argparse
import csv
import math
import os

import numpy as np
from scipy.signal import lfilter

import timeseries as ts

HERE = os.path.dirname(os.path.abspath(__file__))
ap = argparse.ArgumentParser()
ap.add_argument("--trials", type=int, default=300)
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--taus", default="5,20,100")
ap.add_argument("--ks", default="12,25,50,100,200")
ap.add_argument("--drift", default="0,0.5")
ap.add_argument("--csv", default=os.path.join(HERE, "calibrate.csv"))
args = ap.parse_args()
rng = np.random.default_rng(args.seed)


def ar1(tau, n, m):
    a = (2 * tau - 1) / (2 * tau + 1)
    e = rng.standard_normal((m, n))
    e[:, 1:] *= math.sqrt(1 - a * a)            # x_0 ~ N(0, 1): stationary from the start
    return lfilter([1.0], [1.0, -a], e, axis=1)


rows = []
for drift in [float(d) for d in args.drift.split(",")]:
    for tau in [float(t) for t in args.taus.split(",")]:
        for k in [int(k) for k in args.ks.split(",")]:
            n = int(k * tau)
            X = ar1(tau, n, args.trials) + drift * np.linspace(-0.5, 0.5, n)[None, :]
            z, tau_est = [], []
            fail = dict(sum=0, z2=0, z3=0)
            not_steady = {100.0: 0, 0.0: 0}
            reasons = {}
            for x in X:
                h = n // 2
                A, B = ts.block_average(x[:h]), ts.block_average(x[h:])
                tau_est.append(ts.autocorrelation_time(x))
                if not (np.isfinite(A["error"]) and np.isfinite(B["error"])):
                    for key in fail:
                        fail[key] += 1
                    continue
                d, s = abs(A["mean"] - B["mean"]), math.hypot(A["error"], B["error"])
                z.append((A["mean"] - B["mean"]) / s)
                fail["sum"] += d > A["error"] + B["error"]
                fail["z2"] += d > 2 * s
                fail["z3"] += d > 3 * s
                for mt in not_steady:
                    st = ts.detect_steady_state([x], strict=True, min_taus=mt)
                    if not st["reached"]:
                        not_steady[mt] += 1
                        r = st["reason"].split(" (")[0].split(" of ")[0] if mt else st["reason"]
                        reasons[(mt, r)] = reasons.get((mt, r), 0) + 1
            m = args.trials
            row = dict(drift=drift, tau=tau, k=k, n=n, trials=m, tau_est_median=float(np.median(tau_est)),
                       z_rms=float(np.sqrt(np.mean(np.square(z)))) if z else math.nan,
                       fail_sum=fail["sum"] / m, fail_z2=fail["z2"] / m, fail_z3=fail["z3"] / m,
                       not_steady_100=not_steady[100.0] / m, not_steady_0=not_steady[0.0] / m,
                       reasons=";".join("%s%s:%d" % ("" if mt else "no(d) ", r, c) for (mt, r), c in sorted(reasons.items())))
            rows.append(row)
            print("drift %.2f tau %5.0f L %3d tau (%6d samples): tau est %6.1f, z rms %.2f, halves fail sum %.2f z2 %.2f z3 %.3f;"
                  " not steady: with (d) %.2f, without %.2f  [%s]" %
                  (drift, tau, k, n, row["tau_est_median"], row["z_rms"], row["fail_sum"], row["fail_z2"], row["fail_z3"],
                   row["not_steady_100"], row["not_steady_0"], row["reasons"]), flush=True)

with open(args.csv, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)

print()
print("| drift (std over L) | tau (samples) | L / tau | tau estimated (median) | rms z of the halves | halves fail: e1 + e2 | 2 sigma | 3 sigma | detector: not steady, with (d) 100 tau | without (d) |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for r in rows:
    print("| %g | %g | %d | %.1f | %.2f | %.2f | %.2f | %.3f | %.2f | %.2f |" %
          (r["drift"], r["tau"], r["k"], r["tau_est_median"], r["z_rms"], r["fail_sum"], r["fail_z2"], r["fail_z3"],
           r["not_steady_100"], r["not_steady_0"]))
