#!/usr/bin/python3
"""The table of runs/acceleration/points.csv: per file and rank count, plain nlgs against
anderson before and after (medians over the repetitions of sweeps and time), and the time
ratio of each anderson to plain."""
import csv, statistics as st, sys
rows = list(csv.DictReader(open(sys.argv[1] if len(sys.argv) > 1 else "points.csv")))
key = lambda r: (r["file"], int(r["ranks"]))
cells = {}
for r in rows:
    if r["status"] == "failed":
        continue
    cells.setdefault(key(r), {}).setdefault((r["binary"], r["solver"]), []).append(r)
print("| file | contacts | ranks | plain: sweeps, error, time [s] | anderson before: sweeps, error, time | anderson after: sweeps, error, time | time / plain before | after |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for k in sorted(cells):
    c = cells[k]
    def cell(b, s):
        v = c.get((b, s))
        if not v:
            return "-", None
        t = st.median(float(x["time"]) for x in v)
        e = max(float(x["error"]) for x in v)
        sw = st.median(int(x["sweeps"]) for x in v)
        tag = "" if v[0]["status"] == "converged" else " (%s)" % v[0]["status"]
        return "%d, %.1e%s, %.4f" % (sw, e, tag, t), t
    p, tp = cell("after", "nlgs")
    a0, t0 = cell("before", "anderson")
    a1, t1 = cell("after", "anderson")
    contacts = next(iter(c.values()))[0]["contacts"]
    r = lambda t: "%.2f" % (t / tp) if t is not None and tp else "-"
    print("| %s | %s | %d | %s | %s | %s | %s | %s |" % (k[0], contacts, k[1], p, a0, a1, r(t0), r(t1)))
