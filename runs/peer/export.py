#!/usr/bin/python3
"""FCLIB local problem (HDF5) -> the binary file of siconos_nsgs.c (Debian's Siconos has no
FCLIB reader): int32 dim, nc, n, nnz; int64 colptr[n+1], rowidx[nnz]; double x[nnz], q[n],
mu[nc]; W in compressed columns (FCLIB's compressed storage; a triplet W is compressed)."""
import sys

import h5py
import numpy as np

f = h5py.File(sys.argv[1], "r")["fclib_local"]
W = f["W"]
n = int(W["n"][0]); m = int(W["m"][0]); nz = int(W["nz"][0])
i = W["i"][()].astype(np.int64); p = W["p"][()].astype(np.int64); x = W["x"][()].astype(np.float64)
if nz >= 0:  # triplet (i, p = column, x) -> compressed columns
    order = np.lexsort((i[:nz], p[:nz]))
    cols = p[:nz][order]; i = i[:nz][order]; x = x[:nz][order]
    p = np.zeros(n + 1, np.int64)
    np.add.at(p, cols + 1, 1)
    p = np.cumsum(p)
else:
    nnz = int(p[n]); i = i[:nnz]; x = x[:nnz]
q = f["vectors/q"][()].astype(np.float64); mu = f["vectors/mu"][()].astype(np.float64)
dim = int(f["spacedim"][0])
assert m == n and q.size == n and mu.size * dim == n, (m, n, q.size, mu.size, dim)
with open(sys.argv[2], "wb") as o:
    np.array([dim, mu.size, n, i.size], np.int32).tofile(o)
    p.astype(np.int64).tofile(o); i.astype(np.int64).tofile(o); x.tofile(o); q.tofile(o); mu.tofile(o)
