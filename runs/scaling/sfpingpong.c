/* The per-message and per-byte cost of a PetscSF broadcast between 2 ranks: the alpha and
 * beta of the performance model's "shm_sf" set (runs/scaling/model.py), i.e. what the
 * solver's two exchanges per sweep (contacts and ghost particles, PetscSF) cost on this
 * machine, packing and unpacking included, where pingpong.c measures bare MPI.
 *   mpicc -O2 -o sfpingpong sfpingpong.c $(pkg-config --cflags --libs PETSc)
 *   mpiexec -n 2 --bind-to core ./sfpingpong [reps]
 * Each rank owns R roots of 3 doubles (a ghost's 24 bytes: velocity and spin) and has L
 * leaves on the other rank's roots, at scattered positions (a fixed random permutation,
 * as ghosts are), both ranks broadcasting at once as in a sweep. Prints CSV:
 * kind,records,bytes,reps,seconds (one PetscSFBcastBegin/End, the median over 15
 * batches of reps each). */
#include <petscsf.h>
#include <stdlib.h>

static int cmp(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

int main(int argc, char **argv)
{
  PetscMPIInt rank, size;
  PetscCall(PetscInitialize(&argc, &argv, NULL, NULL));
  PetscCallMPI(MPI_Comm_rank(PETSC_COMM_WORLD, &rank));
  PetscCallMPI(MPI_Comm_size(PETSC_COMM_WORLD, &size));
  PetscCheck(size == 2, PETSC_COMM_WORLD, PETSC_ERR_ARG_WRONG, "sfpingpong: run on exactly 2 ranks");
  const int reps0 = argc > 1 ? atoi(argv[1]) : 1000;
  const PetscInt counts[] = {1, 16, 128, 512, 2048, 8192, 32768};
  const int ncounts = (int)(sizeof(counts) / sizeof(counts[0]));
  enum { BATCHES = 15 };
  MPI_Datatype unit;
  PetscCallMPI(MPI_Type_contiguous(3, MPI_DOUBLE, &unit));
  PetscCallMPI(MPI_Type_commit(&unit));
  if (!rank) PetscCall(PetscPrintf(PETSC_COMM_SELF, "kind,records,bytes,reps,seconds\n"));
  for (int c = 0; c < ncounts; ++c) {
    const PetscInt L = counts[c], R = 4 * L;  /* the leaves reach a quarter of the roots */
    PetscSF sf;
    PetscSFNode *remote;
    PetscCall(PetscMalloc1(L, &remote));
    srand(7);
    for (PetscInt k = 0; k < L; ++k) {
      remote[k].rank = 1 - rank;
      remote[k].index = (PetscInt)((k * 4 + rand() % 4) % R);
    }
    PetscCall(PetscSFCreate(PETSC_COMM_WORLD, &sf));
    PetscCall(PetscSFSetGraph(sf, R, L, NULL, PETSC_COPY_VALUES, remote, PETSC_OWN_POINTER));
    PetscCall(PetscSFSetUp(sf));
    double *root, *leaf;
    PetscCall(PetscMalloc2(3 * R, &root, 3 * L, &leaf));
    for (PetscInt k = 0; k < 3 * R; ++k) root[k] = k;
    const int reps = L >= 8192 ? reps0 / 10 + 1 : reps0;
    double t[BATCHES];
    for (int b = 0; b < BATCHES; ++b) {
      PetscCallMPI(MPI_Barrier(PETSC_COMM_WORLD));
      const double t0 = MPI_Wtime();
      for (int r = 0; r < reps; ++r) {
        PetscCall(PetscSFBcastBegin(sf, unit, root, leaf, MPI_REPLACE));
        PetscCall(PetscSFBcastEnd(sf, unit, root, leaf, MPI_REPLACE));
        root[0] += leaf[0] * 1e-300; /* a dependence, as the sweep has */
      }
      t[b] = (MPI_Wtime() - t0) / reps;
    }
    double tmax[BATCHES];
    PetscCallMPI(MPI_Allreduce(t, tmax, BATCHES, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD));
    qsort(tmax, BATCHES, sizeof(double), cmp);
    if (!rank) PetscCall(PetscPrintf(PETSC_COMM_SELF, "sfbcast,%" PetscInt_FMT ",%" PetscInt_FMT ",%d,%.6e\n", L, 24 * L, reps, tmax[BATCHES / 2]));
    PetscCall(PetscFree2(root, leaf));
    PetscCall(PetscSFDestroy(&sf));
  }
  PetscCallMPI(MPI_Type_free(&unit));
  PetscCall(PetscFinalize());
  return 0;
}
