#!/bin/bash
# Peak RSS of the 10^6-disk preparation's relaxation and HDF5 write (issue 12, memory per
# disk), the geometry read from a cache so that a run takes 2 minutes:
#   runs/packing/peak_rss.sh GEOMETRY_CACHE [RANKS] [BINARY]
# GEOMETRY_CACHE: written by a full preparation with -cd_grow_cache FILE (fig97_large).
# Prints GNU time's maximum RSS and the largest sampled RSS (every 0.2 s, all ranks), KB.
set -u
GEO=$1; NP=${2:-1}; BIN=${3:-$(dirname "$0")/../../build/nscd-sim}
W=$(mktemp -d); cp "$BIN" "$W/nscd-sim-rss"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
( while true; do l=$(ps -C nscd-sim-rss -o rss= | tr '\n' ' '); [ -n "$l" ] && echo "$(date +%s.%N | cut -c1-14) $l"; sleep 0.2; done > "$W/rss.txt" ) &
SP=$!
/usr/bin/time -v mpiexec -n "$NP" "$W/nscd-sim-rss" -cd_preset fig97_large -cd_steps 0 -cd_packing_save "$W/out" \
  -cd_grow_cache "$GEO" -cd_progress_interval 30 > "$W/log.txt" 2>&1
kill $SP
grep "Maximum resident\|Elapsed" "$W/log.txt"
echo "largest sampled process RSS [KB]: $(awk '{for(i=2;i<=NF;i++) if($i>m) m=$i} END {print m}' "$W/rss.txt")"
echo "(log, samples and the packing in $W)"
