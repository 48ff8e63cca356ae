#!/usr/bin/env bash
# The preparation measurements of docs/performance.md ("Preparing dense packings"):
# 10^4 disks (3 seeds, 1 rank), 10^5 disks (2 ranks), the memory of a capped 10^6 run
# (1 and 2 ranks) and the Fig. 9.7 presets saved to $PACKINGS. Every run under nice -n 19
# with the load average before and after it and GNU time's figures (CPU time and peak RSS):
# the machines here are shared, so wall times depend on the other sessions.
#
#   runs/packing/run.sh [what ...]     what: 10k 100k rss presets large old10k (default: all
#                                       but large and old10k)
#   large:  fig97_large (10^6 disks) on 2 ranks, saved to $PACKINGS (about 40 min here)
#   old10k: the 10^4 runs with the protocol before the coarse correction (side by side)
#   OUT=out/packing PACKINGS=/work/packings runs/packing/run.sh 10k
#
# Then: runs/packing/timing.py out/packing/*.log (timings CSV), runs/packing/equilibrium.py
# out/packing/*.h5 (phi, Z, fabric, walls CSV).
set -u
cd "$(dirname "$0")/../.."
SIM=${SIM:-build/nscd-sim}
OUT=${OUT:-out/packing}
PACKINGS=${PACKINGS:-/work/packings}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mkdir -p "$OUT" "$PACKINGS"
what=${*:-10k 100k rss presets}
OLD="-cd_packing_coarse 0 -cd_packing_load 30 -cd_packing_sweeps 500 -cd_grow_final_overlap 1e-6"

run() {  # run LOG command...
  local log=$1; shift
  { uptime; date; nice -n 19 /usr/bin/time -v "$@"; date; uptime; } > "$log" 2>&1
  echo "$log: $(grep 'packing (grow): done' "$log" | cut -c1-160)"
}

for w in $what; do
  case $w in
  10k)
    for s in 1 2 3; do
      run "$OUT/grow_10k_s$s.log" "$SIM" -cd_scene packing -cd_n 10000 -cd_seed $s -cd_steps 0 -cd_packing_save "$OUT/grow_10k_s$s" -cd_progress_interval 10
    done ;;
  old10k)
    for s in 1 2 3; do
      run "$OUT/old_10k_s$s.log" "$SIM" -cd_scene packing -cd_n 10000 -cd_seed $s -cd_steps 0 $OLD -cd_packing_save "$OUT/old_10k_s$s" -cd_progress_interval 10
    done ;;
  100k)
    # aspect 1 (Lx 280, the previous round's sample) and Lx 100 (758 high, the stand-in's shape)
    run "$OUT/grow_100k_np2.log" mpiexec -n 2 "$SIM" -cd_scene packing -cd_n 100000 -cd_seed 1 -cd_steps 0 \
        -cd_packing_save "$OUT/grow_100k_np2" -cd_progress_interval 10
    run "$OUT/grow_100k_lx100_np2.log" mpiexec -n 2 "$SIM" -cd_scene packing -cd_n 100000 -cd_lx 100 -cd_seed 1 -cd_steps 0 \
        -cd_packing_save "$OUT/grow_100k_lx100_np2" -cd_progress_interval 10 ;;
  large)
    run "$OUT/fig97_large_np2.log" mpiexec -n 2 "$SIM" -cd_preset fig97_large -cd_steps 0 -cd_packing_save "$PACKINGS/fig97_large" -cd_progress_interval 30 ;;
  rss)
    # Every structure of a full run allocated at 10^6 disks (fig97_large), the geometry
    # compressed fast and coarse (overlaps 2e-2) and 2 relaxation steps of 50 sweeps:
    # the peak RSS, not a packing.
    RSSOPT="-cd_preset fig97_large -cd_steps 0 -cd_grow_overlap 0.02 -cd_grow_final_overlap 0.02 -cd_grow_rate 0.02 -cd_grow_first_passes 50 -cd_packing_steps 2 -cd_packing_sweeps 50 -cd_progress_interval 20"
    run "$OUT/rss_1m_np1.log" "$SIM" $RSSOPT
    run "$OUT/rss_1m_np2.log" mpiexec -n 2 "$SIM" $RSSOPT ;;
  presets)
    run "$OUT/fig97_small.log" "$SIM" -cd_preset fig97_small -cd_steps 0 -cd_packing_save "$PACKINGS/fig97_small" -cd_progress_interval 10
    run "$OUT/fig97_medium.log" "$SIM" -cd_preset fig97_medium -cd_steps 0 -cd_packing_save "$PACKINGS/fig97_medium" -cd_progress_interval 10 ;;
  *) echo "unknown: $w (10k 100k rss presets large old10k)"; exit 1 ;;
  esac
done
