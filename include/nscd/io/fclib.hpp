// Part io: FCLIB local problems in HDF5 (tests/data/fclib/README.md): find r with
// u = W r + q, r in K_mu, u + mu ||u_T|| e_N in K_mu*, r orthogonal to it. Thesis: the
// frictional contact problem of 4.2.3-4.2.4 in FCLIB's form (its 3D cone has no
// counterpart in the thesis).
//
// Reader and writer use the plain HDF5 C API and run on one process (no MPI calls): the
// assembled problem (assembled.hpp) reads on rank 0 and distributes. The matrix is kept
// in the layout of the file (CSR nz = -2, CSC nz = -1, triplet nz >= 0) so that a
// problem is written back exactly as it was read; fclib_to_csr converts any layout.
//
//   /fclib_local/spacedim            int32[1]
//   /fclib_local/W/{nzmax,m,n,nz}    int32[1]; W/p, W/i int32; W/x float64
//   /fclib_local/vectors/{q,mu}      float64[m], float64[m/d]
//   /fclib_local/info/{title,description,math_info}   strings (optional)
//   /solution/{u,r}                  float64[m] (optional)
#pragma once
#include "nscd/ncp/assembled.hpp"

#include <petscsys.h>

#include <string>
#include <vector>

namespace nscd {

// A sparse matrix as FCLIB stores it (fclib_matrix). CSR: p = m+1 row pointers,
// i = column indices; CSC: p = n+1 column pointers, i = row indices; triplet (nz >= 0
// entries): i = row, p = column of each entry (duplicates are summed).
struct FclibMatrix {
  int m = 0, n = 0, nzmax = 0, nz = -2;
  std::vector<int> p, i;
  std::vector<double> x;
};

struct FclibLocal {
  int spacedim = 0;  // 2 or 3
  FclibMatrix W;
  std::vector<double> q, mu;
  std::string title, description, math_info;
  int contacts() const { return spacedim > 0 ? W.m / spacedim : 0; }
};

struct FclibSolution {
  std::vector<double> u, r;  // empty when absent
};

// CSR (assembled.hpp) with sorted columns and duplicates summed, from any FCLIB layout.
CsrMatrix fclib_to_csr(const FclibMatrix &A);
// FCLIB matrix in the given layout (-2 CSR, -1 CSC, 0 triplet) from a CSR matrix.
FclibMatrix fclib_from_csr(const CsrMatrix &A, int layout = -2);

// Checks the sizes and indices of a problem (what the reader checks after reading).
// Returns "" when consistent, else what is wrong.
std::string fclib_check(const FclibLocal &p);

// Reads /fclib_local (and /solution when sol != nullptr and present). Serial.
// Returns "" on success, else a message naming the file and what is wrong; never aborts.
std::string fclib_read_local(const std::string &path, FclibLocal &p, FclibSolution *sol = nullptr);

// Writes /fclib_local in the layout of p.W (and /solution/{u,r} when sol has them),
// truncating the file. Serial. Returns "" on success, else a message.
std::string fclib_write_local(const std::string &path, const FclibLocal &p,
                              const FclibSolution *sol = nullptr);

// The assembled problem (assembled.hpp) of an FCLIB problem held on rank 0 (p is ignored on
// the other ranks; it must pass fclib_check): AssembledFromCsr of its W, q and mu.
// With partition = PETSC_TRUE (and more than one rank) the contacts are partitioned by
// METIS; else contiguous blocks of contacts in file order. Collective.
PetscErrorCode AssembledFromFclib(MPI_Comm comm, const FclibLocal *p, PetscBool partition, AssembledProblem *P);

} // namespace nscd
