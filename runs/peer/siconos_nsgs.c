/* The peer of issue 14: Siconos numerics' NSGS (Debian's libsiconos-numerics 4.4) on one
 * frictional contact problem, for the cost per iteration and the iteration counts.
 *   siconos_nsgs PROBLEM.bin TOL MAXIT [REPS [light]]
 * light (3D only): the error evaluated lightly (incremental) every iteration and in full
 * at the end (SICONOS_FRICTION_3D_NSGS_ERROR_EVALUATION_LIGHT_WITH_FULL_FINAL); 2D NSGS
 * has no such option in 4.4 (its NSGS evaluates lightly and in full at the end by itself).
 * PROBLEM.bin: written by export.py from an FCLIB file (Debian's Siconos is built without
 * FCLIB/HDF5): int32 dim, nc, n, nnz; int64 colptr[n+1], rowidx[nnz]; double x[nnz],
 * q[n], mu[nc] (W in compressed columns). W becomes a sparse block matrix (SBM_from_csparse,
 * dim x dim blocks) and the problem is solved by fc2d_driver / fc3d_driver with NSGS
 * (2D: SICONOS_FRICTION_2D_NSGS; 3D: SICONOS_FRICTION_3D_NSGS, its default one-contact
 * solver), from r = 0, TOL on Siconos's own error (||r - P_K(r - u_hat)|| / ||q|| for
 * fc3d with the default full evaluation). Prints one JSON line: iterations, Siconos's
 * error, the time of the fastest of REPS solves (default 3), ns per contact per iteration.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cs.h>  /* struct cs_dl_sparse (SuiteSparse CSparse) */
#include <siconos/numerics/CSparseMatrix.h>
#include <siconos/numerics/FrictionContactProblem.h>
#include <siconos/numerics/Friction_cst.h>
#include <siconos/numerics/NonSmoothDrivers.h>
#include <siconos/numerics/NumericsMatrix.h>
#include <siconos/numerics/SolverOptions.h>
#include <siconos/numerics/SparseBlockMatrix.h>

static double now(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void rd(void *p, size_t sz, size_t n, FILE *f)
{
  if (fread(p, sz, n, f) != n) { fprintf(stderr, "siconos_nsgs: short read\n"); exit(2); }
}

int main(int argc, char **argv)
{
  if (argc < 4) { fprintf(stderr, "usage: siconos_nsgs PROBLEM.bin TOL MAXIT [REPS]\n"); return 2; }
  const double tol = atof(argv[2]);
  const int maxit = atoi(argv[3]), reps = argc > 4 ? atoi(argv[4]) : 3;
  const int light = argc > 5 && strcmp(argv[5], "light") == 0;
  FILE *f = fopen(argv[1], "rb");
  if (!f) { fprintf(stderr, "siconos_nsgs: cannot open %s\n", argv[1]); return 2; }
  int32_t hdr[4];
  rd(hdr, 4, 4, f);
  const int dim = hdr[0], nc = hdr[1], n = hdr[2], nnz = hdr[3];
  CSparseMatrix *A = (CSparseMatrix *)calloc(1, sizeof(CSparseMatrix));
  A->m = A->n = n; A->nzmax = nnz; A->nz = -1;
  A->p = malloc(sizeof(*A->p) * (n + 1)); A->i = malloc(sizeof(*A->i) * nnz); A->x = malloc(sizeof(double) * nnz);
  int64_t *tmp = malloc(sizeof(int64_t) * (n + 1 > nnz ? n + 1 : nnz));
  rd(tmp, 8, n + 1, f); for (int k = 0; k <= n; ++k) A->p[k] = tmp[k];
  rd(tmp, 8, nnz, f); for (int k = 0; k < nnz; ++k) A->i[k] = tmp[k];
  rd(A->x, 8, nnz, f);
  double *q = malloc(sizeof(double) * n), *mu = malloc(sizeof(double) * nc);
  rd(q, 8, n, f); rd(mu, 8, nc, f);
  fclose(f);
  SparseBlockStructuredMatrix *sbm = SBM_new();
  if (SBM_from_csparse(dim, A, sbm)) { fprintf(stderr, "siconos_nsgs: SBM_from_csparse failed\n"); return 1; }
  NumericsMatrix *M = NM_create_from_data(NM_SPARSE_BLOCK, n, n, sbm);
  FrictionContactProblem *P = frictionContactProblem_new_with_data(dim, nc, M, q, mu);
  double *r = calloc(n, sizeof(double)), *u = calloc(n, sizeof(double));
  double best = 1e300, err = NAN;
  int iters = -1, info = -1;
  for (int rep = 0; rep < reps; ++rep) {
    SolverOptions *o = solver_options_create(dim == 2 ? SICONOS_FRICTION_2D_NSGS : SICONOS_FRICTION_3D_NSGS);
    o->iparam[SICONOS_IPARAM_MAX_ITER] = maxit;
    o->dparam[SICONOS_DPARAM_TOL] = tol;
    if (light && dim == 3) o->iparam[SICONOS_FRICTION_3D_IPARAM_ERROR_EVALUATION] = SICONOS_FRICTION_3D_NSGS_ERROR_EVALUATION_LIGHT_WITH_FULL_FINAL;
    memset(r, 0, sizeof(double) * n);
    memset(u, 0, sizeof(double) * n);
    const double t0 = now();
    info = dim == 2 ? fc2d_driver(P, r, u, o) : fc3d_driver(P, r, u, o);
    const double t = now() - t0;
    if (t < best) best = t;
    iters = o->iparam[SICONOS_IPARAM_ITER_DONE];
    err = o->dparam[SICONOS_DPARAM_RESIDU];
    solver_options_delete(o);
  }
  printf("{\"peer\": \"siconos-numerics 4.4 NSGS\", \"light\": %d, \"dim\": %d, \"contacts\": %d, \"tol\": %g, \"iterations\": %d, \"info\": %d, "
         "\"error_siconos\": %.6e, \"time\": %.6e, \"ns_per_contact_iteration\": %.2f}\n",
         light, dim, nc, tol, iters, info, err, best, iters > 0 ? 1e9 * best / ((double)iters * nc) : NAN);
  return 0;
}
