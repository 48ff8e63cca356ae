// FCLIB HDF5 reader and writer (fclib.hpp), plain HDF5 C API.
#include "nscd/io/fclib.hpp"
#include "nscd/io/io.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <fstream>
#include <stdexcept>
#include <type_traits>

namespace nscd {

namespace {

// Thrown inside this file only; the public functions turn it into a message.
struct Fail : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Closes an HDF5 handle on scope exit.
struct H5Handle {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  H5Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~H5Handle()
  {
    if (id >= 0 && close) close(id);
  }
  H5Handle(const H5Handle &) = delete;
  H5Handle &operator=(const H5Handle &) = delete;
  operator hid_t() const { return id; }
};

// Silences HDF5's automatic error stack printing for the lifetime of the object.
struct H5Quiet {
  H5E_auto2_t func = nullptr;
  void *data = nullptr;
  H5Quiet()
  {
    H5Eget_auto2(H5E_DEFAULT, &func, &data);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~H5Quiet() { H5Eset_auto2(H5E_DEFAULT, func, data); }
};

// " (<HDF5's innermost error>)" or "".
std::string h5_why()
{
  const std::string t = hdf5_error_text();
  return t.empty() ? t : " (" + t + ")";
}

bool exists(hid_t loc, const std::string &path)
{
  // Check every component so that a missing group is not an error.
  std::string::size_type pos = 0;
  while (true) {
    pos = path.find('/', pos + 1);
    const std::string part = path.substr(0, pos);
    if (!part.empty() && part != "/" && H5Lexists(loc, part.c_str(), H5P_DEFAULT) <= 0) return false;
    if (pos == std::string::npos) return true;
  }
}

template <class T> hid_t native_type();
template <> hid_t native_type<int>() { return H5T_NATIVE_INT; }
template <> hid_t native_type<double>() { return H5T_NATIVE_DOUBLE; }

template <class T> std::vector<T> read_vec(hid_t file, const std::string &name)
{
  if (!exists(file, name)) throw Fail("missing dataset " + name);
  H5Handle ds(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds < 0) throw Fail("cannot open dataset " + name);
  H5Handle sp(H5Dget_space(ds), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(sp);
  if (rank < 0 || rank > 1) throw Fail("dataset " + name + " is not one-dimensional");
  hssize_t n = H5Sget_simple_extent_npoints(sp);
  if (n < 0) throw Fail("cannot get the size of " + name);
  H5Handle ty(H5Dget_type(ds), H5Tclose);
  const H5T_class_t cls = H5Tget_class(ty);
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) throw Fail("dataset " + name + " is not numeric");
  std::vector<T> v((size_t)n);
  if (n > 0 && H5Dread(ds, native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
    throw Fail("cannot read dataset " + name);
  return v;
}

int read_scalar_int(hid_t file, const std::string &name)
{
  const auto v = read_vec<int>(file, name);
  if (v.size() != 1) throw Fail("dataset " + name + " should hold one integer");
  return v[0];
}

std::string read_string(hid_t file, const std::string &name)
{
  if (!exists(file, name)) return "";
  H5Handle ds(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds < 0) return "";
  H5Handle ty(H5Dget_type(ds), H5Tclose);
  if (H5Tget_class(ty) != H5T_STRING) return "";
  H5Handle sp(H5Dget_space(ds), H5Sclose);
  if (H5Sget_simple_extent_npoints(sp) != 1) return "";
  if (H5Tis_variable_str(ty) > 0) {
    H5Handle mt(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mt, H5T_VARIABLE);
    H5Tset_cset(mt, H5Tget_cset(ty));
    char *s = nullptr;
    if (H5Dread(ds, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, &s) < 0) return "";
    std::string out = s ? s : "";
    H5Dvlen_reclaim(mt, sp, H5P_DEFAULT, &s);
    return out;
  }
  const size_t n = H5Tget_size(ty);
  std::vector<char> buf(n + 1, '\0');
  H5Handle mt(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(mt, n + 1);
  H5Tset_strpad(mt, H5T_STR_NULLTERM);
  if (H5Dread(ds, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) < 0) return "";
  return std::string(buf.data());
}

template <class T> void write_vec(hid_t loc, const std::string &name, const std::vector<T> &v)
{
  hsize_t dim = v.size();
  H5Handle sp(H5Screate_simple(1, &dim, nullptr), H5Sclose);
  const hid_t ftype = std::is_same<T, int>::value ? H5T_STD_I32LE : H5T_IEEE_F64LE;
  H5Handle ds(H5Dcreate2(loc, name.c_str(), ftype, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
              H5Dclose);
  if (ds < 0) throw Fail("cannot create dataset " + name);
  if (dim > 0 && H5Dwrite(ds, native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
    throw Fail("cannot write dataset " + name);
}

void write_int(hid_t loc, const std::string &name, int v) { write_vec<int>(loc, name, {v}); }

// Fixed-length, null-terminated ASCII string (what FCLIB's H5LTmake_dataset_string writes).
void write_string(hid_t loc, const std::string &name, const std::string &s)
{
  H5Handle ty(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(ty, s.size() + 1);
  H5Tset_strpad(ty, H5T_STR_NULLTERM);
  H5Handle sp(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle ds(H5Dcreate2(loc, name.c_str(), ty, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
              H5Dclose);
  if (ds < 0) throw Fail("cannot create dataset " + name);
  if (H5Dwrite(ds, ty, H5S_ALL, H5S_ALL, H5P_DEFAULT, s.c_str()) < 0)
    throw Fail("cannot write dataset " + name);
}

hid_t make_group(hid_t loc, const std::string &name)
{
  const hid_t g = H5Gcreate2(loc, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (g < 0) throw Fail("cannot create group " + name);
  return g;
}

std::string check_matrix(const FclibMatrix &A)
{
  if (A.m < 0 || A.n < 0) return "W has negative size";
  if (A.nz < -2) return "W/nz = " + std::to_string(A.nz) + " is not a known layout (-2, -1 or >= 0)";
  auto bad_index = [](const std::vector<int> &v, size_t count, int lim) {
    for (size_t k = 0; k < count; ++k)
      if (v[k] < 0 || v[k] >= lim) return true;
    return false;
  };
  if (A.nz >= 0) {
    const size_t nz = (size_t)A.nz;
    if (A.i.size() < nz || A.p.size() < nz || A.x.size() < nz)
      return "W (triplet) has fewer than nz = " + std::to_string(A.nz) + " entries";
    if (bad_index(A.i, nz, A.m)) return "W (triplet) has a row index out of range";
    if (bad_index(A.p, nz, A.n)) return "W (triplet) has a column index out of range";
    return "";
  }
  const int outer = A.nz == -2 ? A.m : A.n, inner = A.nz == -2 ? A.n : A.m;
  const char *kind = A.nz == -2 ? "CSR" : "CSC";
  if (A.p.size() < (size_t)outer + 1)
    return std::string("W (") + kind + ") has " + std::to_string(A.p.size()) + " pointers, expected " +
           std::to_string(outer + 1);
  if (A.p[0] != 0) return std::string("W (") + kind + ") pointers do not start at 0";
  for (int k = 0; k < outer; ++k)
    if (A.p[k + 1] < A.p[k]) return std::string("W (") + kind + ") pointers decrease";
  const size_t nnz = (size_t)A.p[outer];
  if (A.i.size() < nnz || A.x.size() < nnz)
    return std::string("W (") + kind + ") has fewer indices or values than its pointers say";
  if (bad_index(A.i, nnz, inner)) return std::string("W (") + kind + ") has an index out of range";
  return "";
}

} // namespace

CsrMatrix fclib_to_csr(const FclibMatrix &A)
{
  CsrMatrix C;
  C.m = A.m; C.n = A.n;
  // Collect (row, col, val) then sort and sum duplicates.
  struct E { int r, c; double v; };
  std::vector<E> e;
  if (A.nz >= 0) {
    for (int k = 0; k < A.nz; ++k) e.push_back({A.i[k], A.p[k], A.x[k]});
  } else if (A.nz == -1) {
    for (int c = 0; c < A.n; ++c)
      for (int k = A.p[c]; k < A.p[c + 1]; ++k) e.push_back({A.i[k], c, A.x[k]});
  } else {
    for (int r = 0; r < A.m; ++r)
      for (int k = A.p[r]; k < A.p[r + 1]; ++k) e.push_back({r, A.i[k], A.x[k]});
  }
  std::stable_sort(e.begin(), e.end(), [](const E &a, const E &b) {
    return a.r != b.r ? a.r < b.r : a.c < b.c;
  });
  C.rowptr.assign(A.m + 1, 0);
  for (size_t k = 0; k < e.size(); ++k) {
    if (k > 0 && e[k].r == e[k - 1].r && e[k].c == e[k - 1].c) {
      C.val.back() += e[k].v;
      continue;
    }
    C.col.push_back(e[k].c);
    C.val.push_back(e[k].v);
    C.rowptr[e[k].r + 1]++;
  }
  for (int r = 0; r < A.m; ++r) C.rowptr[r + 1] += C.rowptr[r];
  return C;
}

FclibMatrix fclib_from_csr(const CsrMatrix &A, int layout)
{
  FclibMatrix F;
  F.m = A.m; F.n = A.n;
  const int nnz = A.nnz();
  F.nzmax = nnz;
  if (layout == -2) {
    F.nz = -2; F.p = A.rowptr; F.i = A.col; F.x = A.val;
  } else if (layout == -1) {
    F.nz = -1;
    F.p.assign(A.n + 1, 0);
    for (int k = 0; k < nnz; ++k) F.p[A.col[k] + 1]++;
    for (int c = 0; c < A.n; ++c) F.p[c + 1] += F.p[c];
    F.i.resize(nnz); F.x.resize(nnz);
    std::vector<int> next(F.p.begin(), F.p.end() - 1);
    for (int r = 0; r < A.m; ++r)
      for (int k = A.rowptr[r]; k < A.rowptr[r + 1]; ++k) {
        const int dst = next[A.col[k]]++;
        F.i[dst] = r; F.x[dst] = A.val[k];
      }
  } else {
    F.nz = nnz;
    F.i.resize(nnz); F.p.resize(nnz); F.x = A.val;
    for (int r = 0; r < A.m; ++r)
      for (int k = A.rowptr[r]; k < A.rowptr[r + 1]; ++k) { F.i[k] = r; F.p[k] = A.col[k]; }
  }
  return F;
}

std::string fclib_check(const FclibLocal &p)
{
  if (p.spacedim != 2 && p.spacedim != 3)
    return "spacedim = " + std::to_string(p.spacedim) + " (expected 2 or 3)";
  if (p.W.m != p.W.n)
    return "W is " + std::to_string(p.W.m) + " x " + std::to_string(p.W.n) + ", not square";
  if (p.W.m % p.spacedim != 0)
    return "W has " + std::to_string(p.W.m) + " rows, not a multiple of spacedim " + std::to_string(p.spacedim);
  const std::string m = check_matrix(p.W);
  if (!m.empty()) return m;
  if (p.q.size() != (size_t)p.W.m)
    return "q has " + std::to_string(p.q.size()) + " entries, W has " + std::to_string(p.W.m) + " rows";
  if (p.mu.size() != (size_t)p.contacts())
    return "mu has " + std::to_string(p.mu.size()) + " entries, expected " + std::to_string(p.contacts()) + " contacts";
  for (double v : p.q)
    if (!std::isfinite(v)) return "q has a non-finite entry";
  for (double v : p.mu)
    if (!std::isfinite(v) || v < 0) return "mu has a negative or non-finite entry";
  for (double v : p.W.x)
    if (!std::isfinite(v)) return "W has a non-finite entry";
  return "";
}

std::string fclib_read_local(const std::string &path, FclibLocal &p, FclibSolution *sol)
{
  if (!std::ifstream(path).good()) return path + ": cannot open (missing or unreadable file)";
  H5Quiet quiet;
  if (H5Fis_hdf5(path.c_str()) <= 0) return path + ": not an HDF5 file (or cannot be opened)";
  H5Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (file < 0) return path + ": cannot open";
  try {
    if (!exists(file, "/fclib_local")) {
      if (exists(file, "/fclib_global"))
        throw Fail("holds a global FCLIB problem (/fclib_global); only local problems are supported");
      throw Fail("no /fclib_local group: not an FCLIB local problem");
    }
    FclibLocal r;
    r.spacedim = read_scalar_int(file, "/fclib_local/spacedim");
    r.W.nzmax = read_scalar_int(file, "/fclib_local/W/nzmax");
    r.W.m = read_scalar_int(file, "/fclib_local/W/m");
    r.W.n = read_scalar_int(file, "/fclib_local/W/n");
    r.W.nz = read_scalar_int(file, "/fclib_local/W/nz");
    r.W.p = read_vec<int>(file, "/fclib_local/W/p");
    r.W.i = read_vec<int>(file, "/fclib_local/W/i");
    r.W.x = read_vec<double>(file, "/fclib_local/W/x");
    r.q = read_vec<double>(file, "/fclib_local/vectors/q");
    r.mu = read_vec<double>(file, "/fclib_local/vectors/mu");
    r.title = read_string(file, "/fclib_local/info/title");
    r.description = read_string(file, "/fclib_local/info/description");
    r.math_info = read_string(file, "/fclib_local/info/math_info");
    const std::string bad = fclib_check(r);
    if (!bad.empty()) throw Fail(bad);
    if (sol) {
      *sol = FclibSolution();
      if (exists(file, "/solution/u")) sol->u = read_vec<double>(file, "/solution/u");
      if (exists(file, "/solution/r")) sol->r = read_vec<double>(file, "/solution/r");
    }
    p = std::move(r);
  } catch (const Fail &f) {
    return path + ": " + f.what();
  } catch (const std::exception &f) {
    return path + ": " + f.what();
  }
  return "";
}

std::string fclib_write_local(const std::string &path, const FclibLocal &p, const FclibSolution *sol)
{
  const std::string bad = fclib_check(p);
  if (!bad.empty()) return path + ": refusing to write an inconsistent problem: " + bad;
  H5Quiet quiet;
  H5Handle file(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  if (file < 0) return path + ": cannot create" + h5_why();
  try {
    {
      H5Handle g(make_group(file, "/fclib_local"), H5Gclose);
      write_int(g, "spacedim", p.spacedim);
      {
        H5Handle w(make_group(g, "W"), H5Gclose);
        const FclibMatrix &A = p.W;
        write_int(w, "nzmax", A.nzmax);
        write_int(w, "m", A.m);
        write_int(w, "n", A.n);
        write_int(w, "nz", A.nz);
        write_vec(w, "p", A.p);
        write_vec(w, "i", A.i);
        write_vec(w, "x", A.x);
      }
      {
        H5Handle v(make_group(g, "vectors"), H5Gclose);
        write_vec(v, "q", p.q);
        write_vec(v, "mu", p.mu);
      }
      {
        H5Handle info(make_group(g, "info"), H5Gclose);
        write_string(info, "title", p.title);
        write_string(info, "description", p.description);
        write_string(info, "math_info", p.math_info);
      }
    }
    if (sol && (!sol->u.empty() || !sol->r.empty())) {
      if ((!sol->u.empty() && sol->u.size() != p.q.size()) || (!sol->r.empty() && sol->r.size() != p.q.size()))
        throw Fail("solution vectors do not match the problem size");
      H5Handle s(make_group(file, "/solution"), H5Gclose);
      if (!sol->u.empty()) write_vec(s, "u", sol->u);
      if (!sol->r.empty()) write_vec(s, "r", sol->r);
    }
  } catch (const Fail &f) {
    return path + ": " + f.what() + h5_why();
  }
  // One close, which flushes: a full disk shows up here at the latest.
  const hid_t id = file.id;
  file.id = -1;
  if (H5Fclose(id) < 0) return path + ": cannot flush and close the file" + h5_why();
  return "";
}

PetscErrorCode AssembledFromFclib(MPI_Comm comm, const FclibLocal *p, PetscBool partition, AssembledProblem *P)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  CsrMatrix A;
  const bool ok = rank == 0 && p && fclib_check(*p).empty();
  if (ok) A = fclib_to_csr(p->W);
  PetscCall(AssembledFromCsr(comm, ok ? p->spacedim : 0, ok ? &A : nullptr, ok ? p->q.data() : nullptr, ok ? p->mu.data() : nullptr,
                               partition, P));
  PetscFunctionReturn(0);
}

} // namespace nscd
