#!/usr/bin/python3
"""runs/local3d: medians of points.csv per file, case and binary (markdown)."""
import csv
import statistics as st
import sys

rows = list(csv.DictReader(open(sys.argv[1])))
bins = []
for r in rows:
    if r["binary"] not in bins:
        bins.append(r["binary"])
files = []
for r in rows:
    if r["file"] not in files:
        files.append(r["file"])


def med(f, c, b, col):
    v = [float(r[col]) for r in rows if r["file"] == f and r["case"] == c and r["binary"] == b]
    return st.median(v) if v else float("nan")


for col, what in (("ns_per_update", "the sweeps alone (time_sweeps)"), ("ns_per_update_solve", "the whole solve, error checks included")):
    print("Cost per contact update of plain nlgs (3000 sweeps), %s, ns, medians of 3:\n" % what)
    print("| file | contacts | " + " | ".join(bins) + " | " + " | ".join("%s / %s" % (b, bins[-1]) for b in bins[:-1]) + " |")
    print("| --- | --- |" + " --- |" * (2 * len(bins) - 1))
    for f in files:
        c = next(r["contacts"] for r in rows if r["file"] == f)
        v = [med(f, "fixed", b, col) for b in bins]
        print("| %s | %s | " % (f, c) + " | ".join("%.0f" % x for x in v) + " | " +
              " | ".join("%.2fx" % (x / v[-1]) for x in v[:-1]) + " |")
    print()
print("\nTo -cd_tol 1e-8 (at most 10^5 sweeps): sweeps, error, solve time [ms] (medians of 3):\n")
print("| file | solver | " + " | ".join(bins) + " |")
print("| --- | --- |" + " --- |" * len(bins))
for f in files:
    for c in ("nlgs", "anderson"):
        cells = []
        for b in bins:
            sw = med(f, c, b, "sweeps")
            cells.append("-" if sw != sw else "%d, %.2g, %.3g" % (sw, med(f, c, b, "error"), 1e3 * med(f, c, b, "time")))
        print("| %s | %s | " % (f, c) + " | ".join(cells) + " |")
