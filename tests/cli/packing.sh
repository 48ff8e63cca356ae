#!/usr/bin/env bash
# The packing preparation "grow" and the Fig. 9.7 presets from the command line (issue 12,
# part 1): bad preset names and parameters end with one clear message and exit 1; -help
# lists the options; a preset is built, written once (-cd_packing_save) and reused with
# -cd_load (no rebuild, the stored impulses as warm start: the first step converges at
# once); progress lines unless -cd_quiet; forces from zero on a loaded packing, and the
# thesis's overall case (-cd_scene piston -cd_load) on 1 and 2 ranks.
set -u
. "$(dirname "$0")/../support/cli_common.sh"
expect_fail "Unknown preset -cd_preset fig97_huge \(known: fig97_small, fig97_medium, fig97_large\)" -cd_preset fig97_huge
expect_fail "cd_preset needs a name" -cd_preset
expect_fail "cd_preset fig97_small is a packing: it does not go with -cd_scene chain" -cd_scene chain -cd_preset fig97_small
expect_fail "cd_packing_prep nosuch: compress, grow or auto" -cd_scene packing -cd_n 100 -cd_packing_prep nosuch
expect_fail "cd_grow_momentum 2\.? must lie in \[0, 1\)" -cd_preset fig97_small -cd_grow_momentum 2
expect_fail "cd_packing_load 0.5 must be >= 1" -cd_preset fig97_small -cd_packing_load 0.5
expect_fail "narrower than 4 diameters" -cd_scene packing -cd_n 100 -cd_packing_prep grow -cd_lx 3
expect_fail "cd_lx" -cd_preset fig97_small -cd_lx nan
expect_fail "cd_packing_save writes the packing of -cd_packing_prep grow" -cd_scene packing -cd_n 200 -cd_packing_prep compress -cd_packing_save "$T/nothing"
expect_fail "cd_packing_save writes the packing of -cd_packing_prep grow" -cd_scene shear -cd_n 200 -cd_packing_save "$T/nothing"

h=$("$SIM" -help 2>&1)
for o in -cd_preset -cd_packing_prep -cd_lx -cd_grow_overlap -cd_grow_final_overlap -cd_grow_rate -cd_grow_momentum -cd_grow_passes \
         -cd_packing_tol -cd_packing_sweeps -cd_packing_steps -cd_packing_load -cd_packing_wall_tol -cd_packing_save -cd_progress_interval \
         -cd_grow_skin -cd_grow_first_passes -cd_grow_settle -cd_grow_cache -cd_grow_open -cd_packing_dt_factor; do
  echo "$h" | grep -q -- "$o" || { echo "FAIL: -help does not list $o"; fail=1; }
done
echo "$h" | grep -q "fig97_medium" || { echo "FAIL: -help does not name the presets"; fail=1; }

# Build the small preset once, with a progress line at every chance.
"$SIM" -cd_preset fig97_small -cd_steps 0 -cd_packing_save "$T/small" -cd_progress_interval 0 > "$T/build.log" 2>&1 \
  || { echo "FAIL: building fig97_small"; tail -5 "$T/build.log"; fail=1; }
[ -s "$T/small.h5" ] && echo "ok: fig97_small written to small.h5" || { echo "FAIL: no small.h5"; fail=1; }
grep -q "packing geometry: pass" "$T/build.log" && grep -q "packing relaxation: stage" "$T/build.log" \
  && echo "ok: progress lines" || { echo "FAIL: no progress lines"; fail=1; }
grep -q "packing (grow): done" "$T/build.log" || { echo "FAIL: no summary line"; fail=1; }
grep -q "warning: packing relaxation stopped" "$T/build.log" && { echo "FAIL: the relaxation hit its cap"; fail=1; }
# -cd_grow_cache: the geometry written once, read back the second time, the same packing.
"$SIM" -cd_preset fig97_small -cd_steps 0 -cd_grow_cache "$T/geo.bin" > "$T/cache1.log" 2>&1 || { echo "FAIL: cache write"; fail=1; }
"$SIM" -cd_preset fig97_small -cd_steps 0 -cd_grow_cache "$T/geo.bin" > "$T/cache2.log" 2>&1 || { echo "FAIL: cache read"; fail=1; }
grep -q "read from" "$T/cache2.log" || { echo "FAIL: -cd_grow_cache not read back"; fail=1; }
d1=$(grep "packing (grow): done" "$T/cache1.log" | sed 's/.*phi/phi/'); d2=$(grep "packing (grow): done" "$T/cache2.log" | sed 's/.*phi/phi/')
[ -n "$d1" ] && [ "$d1" = "$d2" ] && echo "ok: -cd_grow_cache reproduces the packing ($d1)" || { echo "FAIL: cached geometry differs: '$d1' vs '$d2'"; fail=1; }
expect_fail "was not written for 400 disks" -cd_scene packing -cd_n 400 -cd_lx 20 -cd_packing_prep grow -cd_grow_cache "$T/geo.bin"
# -cd_grow_split (default): the geometry's passes split over the ranks by bands of cell
# rows. A tall packing (2000 disks, Lx 10, ~200 high) built on 2 and 3 ranks is still a CD
# equilibrium: the stored impulses converge at once when reloaded (on 1 rank), both walls
# carry the load; -cd_grow_split 0 computes the same geometry on 2 ranks as on 1.
geo_line() { grep "packing geometry: done" "$1" | sed 's/, split over the ranks//; s/, [0-9.]* \(s\|min\)$//'; }
"$SIM" -cd_scene packing -cd_n 2000 -cd_lx 10 -cd_packing_prep grow -cd_steps 0 -cd_progress_interval 1000 > "$T/split1.log" 2>&1 || { echo "FAIL: tall packing on 1 rank"; fail=1; }
mpiexec -n 2 --oversubscribe "$SIM" -cd_scene packing -cd_n 2000 -cd_lx 10 -cd_packing_prep grow -cd_steps 0 -cd_progress_interval 1000 -cd_grow_split 0 > "$T/nosplit2.log" 2>&1 \
  || { echo "FAIL: -cd_grow_split 0 on 2 ranks"; fail=1; }
g1=$(geo_line "$T/split1.log"); g2=$(geo_line "$T/nosplit2.log")
[ -n "$g1" ] && [ "$g1" = "$g2" ] && echo "ok: -cd_grow_split 0 on 2 ranks: the 1-rank geometry ($g1)" || { echo "FAIL: -cd_grow_split 0: '$g2' vs 1 rank '$g1'"; fail=1; }
for np in 2 3; do
  mpiexec -n $np --oversubscribe "$SIM" -cd_scene packing -cd_n 2000 -cd_lx 10 -cd_packing_prep grow -cd_steps 0 -cd_progress_interval 1000 -cd_packing_save "$T/split$np" > "$T/split$np.log" 2>&1 \
    || { echo "FAIL: split geometry on $np ranks"; tail -5 "$T/split$np.log"; fail=1; }
  grep -q "split over the ranks)" "$T/split$np.log" || { echo "FAIL: the geometry was not split on $np ranks"; fail=1; }
  gs=$(geo_line "$T/split$np.log")
  [ "$gs" != "$g1" ] && echo "ok: split on $np ranks: a geometry of its own ($gs)" || { echo "FAIL: split on $np ranks gave the 1-rank geometry"; fail=1; }
  "$SIM" -cd_load "$T/split$np.h5" -cd_steps 1 -cd_summary "$T/split$np.json" -cd_csv "$T/split$np.csv" -cd_measure all > "$T/split${np}_reuse.log" 2>&1 \
    || { echo "FAIL: -cd_load of the $np-rank packing"; fail=1; }
  /usr/bin/python3 - "$T/split$np.json" "$T/split$np.log" <<'PY' || fail=1
import json, re, sys
d = json.load(open(sys.argv[1]))
line = [l for l in open(sys.argv[2]) if l.startswith("packing (grow): done")][0]
err, ov, bw = (float(re.search(k + r" ([-0-9.e+]+)", line).group(1)) for k in ("error", "overlap", "bottom wall"))
ok = d["particles"] == 2000 and d["status_last"] == "converged" and d["sweeps_last"] <= 100 and d["max_penetration"] <= 1e-3 \
     and err <= 1e-4 and ov <= 1e-3 and abs(bw - 1) <= 0.02
print(("ok" if ok else "FAIL") + ": %s: error %.2e overlap %.2e bottom wall %.4f P Lx; reloaded: first step %s in %d sweeps, overlap %.2e"
      % (sys.argv[2].split("/")[-1], err, ov, bw, d["status_last"], d["sweeps_last"], d["max_penetration"]))
sys.exit(0 if ok else 1)
PY
done
# Quiet: no progress lines.
"$SIM" -cd_preset fig97_small -cd_steps 0 -cd_quiet > "$T/quiet.log" 2>&1 || { echo "FAIL: quiet build"; fail=1; }
grep -q "packing geometry\|packing relaxation" "$T/quiet.log" && { echo "FAIL: progress lines with -cd_quiet"; fail=1; } || echo "ok: -cd_quiet prints no progress"
# Reuse: no rebuild, the first step converges at once from the stored impulses.
"$SIM" -cd_preset fig97_small -cd_load "$T/small.h5" -cd_steps 1 -cd_summary "$T/reuse.json" > "$T/reuse.log" 2>&1 \
  || { echo "FAIL: -cd_load of the preset"; tail -5 "$T/reuse.log"; fail=1; }
grep -q "packing (grow)" "$T/reuse.log" && { echo "FAIL: -cd_load rebuilt the packing"; fail=1; }
/usr/bin/python3 - "$T/reuse.json" <<'PY' || fail=1
import json, sys
d = json.load(open(sys.argv[1]))
ok = d["particles"] == 500 and d["status_last"] == "converged" and d["sweeps_last"] <= 100 and d["max_penetration"] <= 1e-3
print(("ok" if ok else "FAIL") + ": reused fig97_small: %d disks, first step %s in %d sweeps, error %.2e, overlap %.2e"
      % (d["particles"], d["status_last"], d["sweeps_last"], d["error_last"], d["max_penetration"]))
sys.exit(0 if ok else 1)
PY
# The Fig. 9.7 force benchmark (runs/scaling): forces from zero impulses on the loaded
# packing (-cd_from_scratch) to the local criterion: many more sweeps than the warm start.
"$SIM" -cd_load "$T/small.h5" -cd_steps 1 -cd_from_scratch -cd_convergence local -cd_max_sweeps 100000 -cd_quiet \
  -cd_summary "$T/zero.json" > /dev/null 2>&1 || { echo "FAIL: forces from zero on the loaded packing"; fail=1; }
# The thesis's "overall" case: -cd_scene piston -cd_load makes the packing a piston (top
# wall removed, gravity, the bottom wall pushed up), on 1 and 2 ranks.
for np in 1 2; do
  mpiexec -n $np --oversubscribe "$SIM" -cd_scene piston -cd_load "$T/small.h5" -cd_steps 10 -cd_convergence local -cd_max_sweeps 100000 \
    -cd_csv "$T/piston$np.csv" -cd_summary "$T/piston$np.json" > "$T/piston$np.log" 2>&1 || { echo "FAIL: piston from -cd_load on $np rank(s)"; tail -5 "$T/piston$np.log"; fail=1; }
  grep -q "as a piston: 1 of 2 walls kept (top wall removed)" "$T/piston$np.log" || { echo "FAIL: no piston line on $np rank(s)"; fail=1; }
done
/usr/bin/python3 - "$T/zero.json" "$T/reuse.json" "$T"/piston1.csv "$T"/piston2.csv <<'PY' || fail=1
import csv, json, sys
z, r = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
ok = z["status_last"] == "converged" and z["sweeps_last"] > 3 * max(1, r["sweeps_last"])
print(("ok" if ok else "FAIL") + ": forces from zero: %d sweeps to the local criterion (warm start: %d)" % (z["sweeps_last"], r["sweeps_last"]))
for f in sys.argv[3:]:
    rows = list(csv.DictReader(open(f)))
    ke = [float(x["kinetic_energy"]) for x in rows]
    good = len(rows) == 10 and all(x["status"] == "0" for x in rows) and ke[-1] > 10 * ke[0] > 0 and rows[-1]["wall_top_y"] == "nan"
    ok = ok and good
    print(("ok" if good else "FAIL") + ": piston %s: 10 steps converged, no top wall, kinetic energy %.2e -> %.2e (pushed up)" % (f.split("/")[-1], ke[0], ke[-1]))
sys.exit(0 if ok else 1)
PY
rm -rf "$T"
exit $fail
