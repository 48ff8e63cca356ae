#!/usr/bin/env bash
# The 511-disk planar shear cell (thesis Table 5.1, set 1: n = 511, Lx ~ Ly ~ 20, P = 0.25,
# mu_P = mu_W = 0.5), walls at -V and +V with V = 0.5, 25 000 steps of dt = 0.02 (t = 500);
# time averages over the last 60% of the run. About 2.5 minutes on one core.
# The committed shear.csv keeps only the rows with measurements (every 10th step).
set -euo pipefail
cd "$(dirname "$0")"
B=${B:-../../build}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
"$B/nscd-sim" -cd_scene shear -cd_n 511 -cd_steps 25000 -cd_dt 0.02 -cd_velocity 0.5 \
  -cd_nlgs_order random -cd_convergence natural -cd_tol 1e-3 -cd_max_sweeps 500 -cd_steady_fraction 0.4 \
  -cd_output shear -cd_output_every 5000 -cd_summary summary.json | tee log.txt
/usr/bin/python3 plot.py .
/usr/bin/python3 ../plot_snapshot.py shear.h5 -o snapshot.png
