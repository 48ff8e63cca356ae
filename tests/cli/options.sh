#!/usr/bin/env bash
# The app's interface: -help lists every option with its default, bad options and
# impossible scenes end with one clear message and a non-zero exit, a good run prints
# its options and writes the CSV, HDF5/XDMF and JSON it was asked for.
set -u
. "$(dirname "$0")/../support/cli_common.sh"
expect_fail "Unknown scene" -cd_scene nosuch
expect_fail "cd_n .* must be >= 1" -cd_scene chain -cd_n -5
expect_fail "cd_mu .* must be >= 0" -cd_scene chain -cd_mu -0.5
expect_fail "cd_dt .* must be positive" -cd_scene chain -cd_dt -1
expect_fail "cd_omega" -cd_scene chain -cd_omega 3
expect_fail "Unknown solver type" -cd_scene chain -cd_solver_type nosolver
expect_fail "Unknown option nosuch for -cd_nlgs_kernel" -cd_scene chain -cd_nlgs_kernel nosuch
expect_fail "cd_steps" -cd_scene chain -cd_steps -2
expect_fail "narrower than 4 diameters" -cd_scene packing -cd_n 3
expect_fail "cannot open" -cd_scene chain -cd_n 1 -cd_load /nonexistent.h5
expect_fail "did not converge" -cd_scene chain -cd_n 64 -cd_steps 1 -cd_convergence natural -cd_tol 1e-14 -cd_max_sweeps 3 -cd_error_if_not_converged
# A diverging solve (Jacobi on a dense packing) stops the run with a message and exit 1,
# without integrating the garbage (this once hung in the periodic wrap), and the summary
# says where it stopped.
expect_fail "step 1 diverged .* the run stopped there" -cd_scene packing -cd_n 200 -cd_solver_type jacobi -cd_steps 5 -cd_from_scratch -cd_tol 1e-10 -cd_max_sweeps 2000 -cd_summary "$T/div.json"
/usr/bin/python3 -c "import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if d['status_last']=='diverged' and d['stopped_at_step']==1 else 1)" "$T/div.json" \
  && echo "ok: the diverged run's summary says status diverged, stopped at step 1" || { echo "FAIL: summary of the diverged run"; fail=1; }

# -help lists the options with defaults.
h=$("$SIM" -help 2>&1)
for o in -cd_scene -cd_n -cd_steps -cd_dt -cd_seed -cd_tol -cd_max_sweeps -cd_mu -cd_mu_wall -cd_mu_roll -cd_pressure -cd_velocity -cd_output -cd_summary -cd_solver_type -cd_nlgs_order -cd_convergence -cd_alpha -cd_omega; do
  echo "$h" | grep -q -- "$o" || { echo "FAIL: -help does not list $o"; fail=1; }
done

# A good run: options printed, files written, JSON has the required keys.
"$SIM" -cd_scene chain -cd_n 16 -cd_steps 3 -cd_output "$T/c" -cd_summary "$T/s.json" > "$T/log" 2>&1 || { echo "FAIL: chain run"; cat "$T/log"; fail=1; }
grep -q "options in effect" "$T/log" || { echo "FAIL: options in effect not printed"; fail=1; }
for f in c.h5 c.xdmf c.csv s.json; do [ -s "$T/$f" ] || { echo "FAIL: $f missing"; fail=1; }; done
/usr/bin/python3 - "$T/s.json" <<'PY' || fail=1
import json, sys
d = json.load(open(sys.argv[1]))
need = ["scene", "particles", "contacts", "ranks", "steps", "solver", "sweeps_total", "sweeps_last", "error_last",
        "max_penetration", "time_detect", "time_solve", "time_integrate", "time_total", "ns_per_contact_update",
        "kernel", "sweeps_clip_total", "git_rev"]
miss = [k for k in need if k not in d]
if miss: print("FAIL: summary lacks", miss); sys.exit(1)
if d["particles"] != 16 or d["steps"] != 3: print("FAIL: summary values", d["particles"], d["steps"]); sys.exit(1)
# The chain is frictionless: one kernel, never the clip one.
if d["kernel"] != "auto" or d["sweeps_clip_total"] != 0: print("FAIL: kernel", d["kernel"], d["sweeps_clip_total"]); sys.exit(1)
if not d["git_rev"]: print("FAIL: empty git_rev"); sys.exit(1)
print("ok: summary keys")
PY
h5dump -H "$T/c.h5" > /dev/null || { echo "FAIL: h5dump cannot read the snapshot"; fail=1; }
# Export of a step's NCP in FCLIB format, solved again by nscd-solve from its stored solution.
"$SIM" -cd_scene chain -cd_n 16 -cd_steps 2 -cd_export "$T/chain.hdf5" -cd_export_step 1 -cd_tol 1e-10 -cd_max_sweeps 100000 -cd_quiet > /dev/null 2>&1 || { echo "FAIL: export run"; fail=1; }
h5dump -d /fclib_local/W/x "$T/chain.hdf5" > /dev/null || { echo "FAIL: exported file has no W"; fail=1; }
"$B/nscd-solve" "$T/chain.hdf5" -cd_guess -cd_tol 1e-9 | grep -q '"sweeps": 0' || { echo "FAIL: the exported solution does not solve the exported problem"; fail=1; }
# Restart (-cd_load): the walls come from the file with their mu and mass; an explicit
# -cd_mu_wall sets every wall's mu, an explicit -cd_wall_mass the free walls' mass, and the
# run says so in one line; without them the file's values stay (docs/stability.md, limitation 2).
wall_check() {  # wall_check FILE.h5 "mu_bottom mu_top" "mass_top": the last snapshot's walls
  /usr/bin/python3 - "$@" <<'PY'
import h5py, math, sys
f = h5py.File(sys.argv[1], "r")
g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]["walls"]
names = [n.decode() if isinstance(n, bytes) else str(n) for n in g["name"][()]]
mu = dict(zip(names, g["mu"][()])); mass = dict(zip(names, g["mass"][()]))
want_mu = [float(x) for x in sys.argv[2].split()]
ok = abs(mu["bottom"] - want_mu[0]) < 1e-12 and abs(mu["top"] - want_mu[1]) < 1e-12 \
     and math.isinf(mass["bottom"]) and abs(mass["top"] - float(sys.argv[3])) < 1e-12
print(("ok" if ok else "FAIL") + ": %s walls mu %s mass %s" % (sys.argv[1].split("/")[-1], mu, mass))
sys.exit(0 if ok else 1)
PY
}
"$SIM" -cd_scene chain -cd_n 8 -cd_steps 2 -cd_mu_wall 0.2 -cd_wall_mass 1.5 -cd_output "$T/r0" > "$T/r0.log" 2>&1 || { echo "FAIL: restart source run"; tail -5 "$T/r0.log"; fail=1; }
wall_check "$T/r0.h5" "0.2 0.2" 1.5 || fail=1
"$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_load "$T/r0.h5" -cd_output "$T/r1" > "$T/r1.log" 2>&1 || { echo "FAIL: plain restart"; tail -5 "$T/r1.log"; fail=1; }
wall_check "$T/r1.h5" "0.2 0.2" 1.5 || fail=1
grep -q "walls overridden" "$T/r1.log" && { echo "FAIL: a restart without -cd_mu_wall/-cd_wall_mass says it overrode the walls"; fail=1; }
"$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_load "$T/r0.h5" -cd_mu_wall 0.3 -cd_output "$T/r2" > "$T/r2.log" 2>&1 || { echo "FAIL: restart with -cd_mu_wall"; tail -5 "$T/r2.log"; fail=1; }
wall_check "$T/r2.h5" "0.3 0.3" 1.5 || fail=1
[ "$(grep -c "walls overridden: -cd_mu_wall 0.3 on 2 wall(s)" "$T/r2.log")" = 1 ] && echo "ok: $(grep "walls overridden" "$T/r2.log")" \
  || { echo "FAIL: the restart with -cd_mu_wall 0.3 did not print one override line"; fail=1; }
"$SIM" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_load "$T/r0.h5" -cd_mu_wall 0.3 -cd_wall_mass 4 -cd_output "$T/r3" > "$T/r3.log" 2>&1 || { echo "FAIL: restart with -cd_wall_mass"; tail -5 "$T/r3.log"; fail=1; }
wall_check "$T/r3.h5" "0.3 0.3" 4 || fail=1
grep -q "cd_wall_mass 4 on 1 free wall(s) (was top 1.5)" "$T/r3.log" && echo "ok: $(grep "walls overridden" "$T/r3.log")" \
  || { echo "FAIL: the restart with -cd_wall_mass 4 did not say so"; fail=1; }
expect_fail "cd_wall_mass 0\.?: on a restart" -cd_scene chain -cd_n 8 -cd_steps 1 -cd_load "$T/r0.h5" -cd_wall_mass 0
# The packing preparation (compression, -cd_prep_steps) warns, once, when it stops at its
# cap before the packing came to rest, and the summary says prep_capped; with a cap it does
# not reach (60 disks come to rest in ~1700 steps) it says nothing.
prep_run() {  # prep_run CAP TAG
  "$SIM" -cd_scene packing -cd_n 60 -cd_steps 0 -cd_prep_steps "$1" -cd_summary "$T/$2.json" > "$T/$2.log" 2>&1 || { echo "FAIL: packing with -cd_prep_steps $1"; tail -5 "$T/$2.log"; fail=1; }
}
prep_capped() { /usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1])).get('prep_capped'))" "$1"; }
prep_run 2 pcap
[ "$(grep -c "^warning: packing preparation stopped at the -cd_prep_steps cap 2 before .*; raise -cd_prep_steps" "$T/pcap.log")" = 1 ] \
  && echo "ok: $(grep "^warning: packing" "$T/pcap.log")" || { echo "FAIL: -cd_prep_steps 2 did not warn once"; cat "$T/pcap.log" | head -5; fail=1; }
[ "$(prep_capped "$T/pcap.json")" = True ] && echo "ok: summary prep_capped true" || { echo "FAIL: summary prep_capped is not true at the cap"; fail=1; }
prep_run 20000 pfree
grep -q "warning: packing preparation" "$T/pfree.log" && { echo "FAIL: a preparation that came to rest warned"; fail=1; }
[ "$(prep_capped "$T/pfree.json")" = False ] && echo "ok: no warning and prep_capped false under a generous cap" || { echo "FAIL: summary prep_capped is not false"; fail=1; }
rm -rf "$T"
exit $fail
