#!/usr/bin/env bash
# The shear cell's measurements in nscd-sim (issue 15): every sample enters the summary
# (with its error bar and the steady state), the bulk margin is clipped with a note in a
# thin cell, the thesis's preparation is the default, -cd_load followed by a new -cd_velocity applies the new wall speed (the
# file's speed was kept before), -cd_velocity_ramp rises linearly, on 1 and 2 ranks.
set -u
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
B=${1:?build dir}
SIM="$B/nscd-sim"
PY=/usr/bin/python3
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail=0
check() { if "$PY" -c "$2"; then echo "ok: $1"; else echo "FAIL: $1"; fail=1; fi; }

# 1. Every sample counted: 60 steps measured every 3rd -> 20 samples, all averaged with
#    -cd_steady fraction -cd_steady_fraction 0; errors and the steady state reported.
out=$("$SIM" -cd_scene shear -cd_n 100 -cd_steps 60 -cd_measure_every 3 -cd_steady fraction -cd_steady_fraction 0 \
      -cd_summary "$T/s.json" -cd_csv "$T/s.csv" 2>&1) || { echo "FAIL: run 1"; echo "$out" | tail -3; fail=1; }
echo "$out" | grep -Eq "note: -cd_bulk_margin 10\.? clipped to" && echo "ok: the bulk margin is clipped with a note" || { echo "FAIL: no clipping note"; fail=1; }
check "20 of 20 samples averaged, with errors" "
import json, math, sys
m = json.load(open('$T/s.json'))['measurements']
ok = m['samples'] == 20 and m['steady_state']['samples_measured'] == 20 and m['profile_samples'] == 20
ok &= m['stripe_samples'][0] == 20
for k in ('mu_eff_stress', 'mu_eff_wall', 'solid_fraction', 'coordination', 'inertial_number', 'inertial_number_boundary'):
    ok &= (k + '_error') in m and k in m['statistics']
ok &= len(m['velocity_profile_error']) == len(m['velocity_profile'])
ok &= abs(m['largest_disk_mass'] - math.pi / 4) < 1e-2 and m['bulk_margin'] < 10
sys.exit(0 if ok else 1)"
check "Eq. 5.7 is the ratio of the time averages of the CSV's wall sums" "
import csv, json, sys
m = json.load(open('$T/s.json'))['measurements']
r = [x for x in csv.DictReader(open('$T/s.csv')) if x['wall_fn'] not in ('nan', '')]
ft = sum(float(x['wall_ft']) for x in r); fn = sum(float(x['wall_fn']) for x in r)
sys.exit(0 if len(r) == 20 and abs(m['mu_eff_wall'] - ft / fn) < 1e-9 else 1)"

# -cd_steady_fraction alone keeps the old rule (the recipes that give it).
"$SIM" -cd_scene shear -cd_n 60 -cd_steps 40 -cd_measure_every 2 -cd_steady_fraction 0.5 -cd_summary "$T/f.json" -cd_quiet > /dev/null 2>&1 || { echo "FAIL: run f"; fail=1; }
check "-cd_steady_fraction 0.5 alone: fraction mode, the last 10 of 20 samples" "
import json, sys
m = json.load(open('$T/f.json'))['measurements']
sys.exit(0 if m['steady_state']['mode'] == 'fraction' and m['samples'] == 10 else 1)"

# 2. A restart with a new -cd_velocity (1 and 2 ranks), at once and with a ramp.
"$SIM" -cd_scene shear -cd_n 100 -cd_steps 10 -cd_velocity 0.5 -cd_output "$T/a" -cd_quiet > /dev/null 2>&1 || { echo "FAIL: run a"; fail=1; }
for np in 1 2; do
  mpiexec -n $np --oversubscribe "$SIM" -cd_scene shear -cd_n 100 -cd_steps 10 -cd_load "$T/a.h5" -cd_velocity 2 -cd_csv "$T/b$np.csv" > "$T/b$np.log" 2>&1 \
    || { echo "FAIL: restart on $np rank(s)"; tail -3 "$T/b$np.log"; fail=1; }
  grep -q "walls overridden: -cd_velocity 2 on 2 horizontal wall(s)" "$T/b$np.log" && echo "ok: $np rank(s): the override is reported" || { echo "FAIL: $np rank(s): no override line"; fail=1; }
  check "$np rank(s): the restart runs at the new wall speed" "
import csv, sys
r = list(csv.DictReader(open('$T/b$np.csv')))
sys.exit(0 if all(abs(float(x['wall_top_vt']) - 2) < 1e-12 for x in r) else 1)"
done
"$SIM" -cd_scene shear -cd_n 100 -cd_steps 20 -cd_load "$T/a.h5" -cd_velocity 2 -cd_velocity_ramp 0.2 -cd_csv "$T/c.csv" > /dev/null 2>&1 || { echo "FAIL: ramp run"; fail=1; }
check "-cd_velocity_ramp 0.2: linear from 0.5 to 2 over 10 steps of 0.02, then 2" "
import csv, sys
r = list(csv.DictReader(open('$T/c.csv')))
t0 = 0.2
ok = True
for x in r:
    t = float(x['time']); want = 0.5 + 1.5 * min(1.0, (t - t0) / 0.2)
    ok &= abs(float(x['wall_top_vt']) - want) < 1e-9
sys.exit(0 if ok and len(r) == 20 else 1)"
# 3. The shear cell's preparation: the thesis's (5.2, the default) fixes Ly = sqrt(A) and
#    finds Lx with the piston; vertical fixes Lx = sqrt(A). A = 100 * 0.6388 / 0.82.
for prep in thesis vertical; do
  "$SIM" -cd_scene shear -cd_n 100 -cd_steps 1 -cd_shear_prep $prep -cd_summary "$T/p_$prep.json" > "$T/p_$prep.log" 2>&1 || { echo "FAIL: prep $prep"; fail=1; }
done
check "the default is the thesis's preparation; vertical kept" "
import json, math, re, sys
A = math.sqrt(100 * 0.6388 / 0.82)
def box(f):
    m = re.search(r'box \[([-0-9.e]+), ([-0-9.e]+)\] x \[([-0-9.e]+), ([-0-9.e]+)\] periodic in x', open(f).read())
    return [float(v) for v in m.groups()]
t, v = box('$T/p_thesis.log'), box('$T/p_vertical.log')
ok = 'shear_prep thesis' in open('$T/p_thesis.log').read()
ok &= abs(t[3] - t[2] - A) < 1e-4 and abs(v[1] - v[0] - A) < 1e-4 and abs(t[1] - t[0] - A) > 1e-2
for p in ('thesis', 'vertical'):
    s = json.load(open('$T/p_%s.json' % p))
    ok &= not s['prep_capped'] and s['max_penetration'] < 1e-3 and s['status_last'] in ('converged', 'max_sweeps')
sys.exit(0 if ok else 1)"
# 4. Options out of range.
for bad in "-cd_bulk_margin -1" "-cd_steady sometimes" "-cd_velocity_ramp -2" "-cd_steady_windows 2" "-cd_shear_prep sideways" "-cd_prep_gravity 0"; do
  "$SIM" -cd_scene shear -cd_n 60 -cd_steps 1 $bad > "$T/bad.log" 2>&1 && { echo "FAIL: $bad accepted"; fail=1; } || echo "ok: $bad refused: $(grep -m1 -o -- "-cd_[a-z_]* [^ ]* *[a-z(].*" "$T/bad.log" | cut -c1-80)"
done
exit $fail
