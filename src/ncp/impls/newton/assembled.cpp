// The type newton: a semismooth (generalised-Jacobian) Newton method for the frictional
// contact problem, 2D and 3D, on the assembled realisation; its particle realisation
// (particle.cpp) exports the step's problem and solves it here.
//
// Formulation (-cd_newton_formulation). u = W r + q; per contact rho_n = 1/W_nn and
// rho_t = 1/mean(W_tt) (-cd_newton_rho: one fixed value for both), the step of a Gauss-Seidel
// update, as in Alart-Curnier practice.
//  * ac (default), Alart-Curnier (1991) with the radius of the friction disk taken from the
//    projected normal impulse (as Siconos's "Jean-Moreau" variant):
//      F_N = r_N - max(0, r_N - rho_n u_N),  F_T = r_T - P_B(mu max(0, r_N - rho_n u_N))(r_T - rho_t u_T);
//  * natural, the natural map of the de Saxce form (the error measure for rho = 1):
//      F = r - P_K(r - rho u_hat),  u_hat = u + mu ||u_T|| e_N.
// Both have exactly the solutions of the problem as zeros. Why ac is the default: the de Saxce
// term mu ||u_T|| has a kink at u_T = 0, where every contact of a packing at rest starts
// (equal free velocities), so the natural map's Newton direction is often no descent
// direction there (measured: boxes stack 68 against 17 iterations, 00071 13 against 8);
// Alart-Curnier has no such term. Fischer-Burmeister was not chosen: its second-order-cone
// form needs a spectral factorisation per contact and is no better at 1e-10.
//
// Generalised Jacobian (one element of Clarke's), block row c, block column c':
//   J_cc' = delta_cc' A_c + M_c W_cc'  (contact_residual gives A_c, M_c: the derivatives of
//   F_c with respect to r_c and u_c, from the closed-form derivatives of the projections on
//   the half-line, the segment/disk (ac) and the cone (natural): cone_projection_jacobian).
// J is a MATAIJ of block size d with W's block pattern (every block dense), assembled each
// iteration, solved by KSP with the prefix -cd_newton_ (default GMRES(100), block Jacobi /
// ILU(0) with a nonzero pivot shift on the blocks: it works on any number of ranks). After
// the first failed KSP solve a direct LU takes over for the rest of the solve
// (-cd_newton_lu_on_failure; KSP prefix -cd_newton_lu_; MUMPS with null-pivot detection,
// ICNTL(24) = 1, since hyperstatic problems have singular W and so singular J; Debian's PETSc
// has MUMPS, SuperLU_dist and hypre). Inexact Newton: the KSP's relative tolerance is
// min(-cd_newton_forcing, stopping value) (0: KSP's own -cd_newton_ksp_rtol).
//
// Globalisation. Armijo backtracking on the merit theta = 0.5 ||F||^2:
//   ||F(r + t dr)|| <= (1 - 1e-4 t (1 - eta)) ||F(r)||, t = 1, 1/2, ... (-cd_newton_ls_max halvings).
// The hybrid (as Siconos's NSN with its NSGS fallback): when no step is accepted, or an
// accepted step leaves the stopping value above 10 x its best (the merit is rho-weighted,
// the stopping value is not), or 10 accepted steps do not halve it, -cd_newton_fallback_sweeps
// projected Gauss-Seidel sweeps (the nlgs type's assembled sweep map, its relaxation -cd_omega
// and -cd_boundary_omega; twice as many after every consecutive failure, at most 64x)
// are run from the current iterate (from the best one after a blow-up), then Newton goes on.
// -cd_newton_fallback_sweeps 0: a failed line search ends the solve as diverged_breakdown.
//
// Stopping: the package's NcpConvergenceTest on the natural-map ||F||/||q|| and the Signorini
// residual (AssembledError: the numbers of nlgs), after every Newton step or fallback;
// -cd_max_sweeps caps these outer iterations. The best iterate (by the stopping value) is
// returned. The report: newton_its, ksp_its, ls_backtracks, fallbacks, fallback_sweeps,
// ksp_failures, lu.
#include <petscksp.h>

#include <string>

#include "nscd/base/options.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <vector>

#include "../../assembled_op.hpp"
#include "../../solver_impl.hpp"
#include "newton.hpp"

namespace nscd {

namespace {

// dP_K(z) (d x d, row-major) of the cone {||t|| <= mu n} at z = (n, t).
void cone_projection_jacobian(PetscInt d, double mu, const double *z, double *D)
{
  std::fill(D, D + d * d, 0.0);
  const double n = z[0];
  double tau2 = 0;
  for (PetscInt a = 1; a < d; ++a) tau2 += z[a] * z[a];
  const double tau = std::sqrt(tau2);
  if (tau <= mu * n) {  // inside (the apex included)
    for (PetscInt a = 0; a < d; ++a) D[a * d + a] = 1;
    return;
  }
  if (mu * tau <= -n) return;  // polar cone: P = 0
  // tau > 0 here
  const double k = 1.0 / (1.0 + mu * mu), np = (mu * tau + n) * k;
  double e[2] = {0, 0};
  for (PetscInt a = 1; a < d; ++a) e[a - 1] = z[a] / tau;
  D[0] = k;
  for (PetscInt a = 1; a < d; ++a) {
    D[a] = mu * k * e[a - 1];
    D[a * d] = mu * k * e[a - 1];
    for (PetscInt b = 1; b < d; ++b) {
      const double ee = e[a - 1] * e[b - 1];
      D[a * d + b] = mu * mu * k * ee + (d == 3 ? mu * np / tau * ((a == b ? 1.0 : 0.0) - ee) : 0.0);
    }
  }
}

// One contact's residual F_c and, when A and M are given, its generalised Jacobian in the form
// J_cc' = delta_cc' A + M W_cc' (A, M: d x d, row-major).
// Natural map (ac = false): F = r - P_K(z), z = r - rho u_hat; A = I - D, M = rho D B.
// Alart-Curnier (ac = true), with x_N = r_N - rho u_N, p_N = max(0, x_N), x_T = r_T - rho_t u_T:
//   F_N = r_N - p_N,  F_T = r_T - P_B(mu p_N)(x_T)  (B(R): the disk/segment of radius R);
//   h = [x_N > 0]; P_B(R)(x) = x inside (Dx = I, dR = 0), else R x/|x| (Dx = R/|x| (I - e e^T),
//   dR = e = x/|x|); A = [[1 - h, 0], [-mu h dR, I - Dx]], M = [[h rho, 0], [mu h rho dR, rho_t Dx]].
inline void contact_residual(PetscInt d, bool ac, double mu, double rho, double rho_t, const double *r, const double *u,
                             double *F, double *A, double *M)
{
  if (!ac) {
    double nut = 0;
    for (PetscInt a = 1; a < d; ++a) nut += u[a] * u[a];
    nut = std::sqrt(nut);
    double z[3], p[3];
    z[0] = r[0] - rho * (u[0] + mu * nut);
    for (PetscInt a = 1; a < d; ++a) z[a] = r[a] - rho * u[a];
    for (PetscInt a = 0; a < d; ++a) p[a] = z[a];
    project(d, mu, p);
    for (PetscInt a = 0; a < d; ++a) F[a] = r[a] - p[a];
    if (!A) return;
    double D[9], B[9] = {0};
    cone_projection_jacobian(d, mu, z, D);
    for (PetscInt a = 0; a < d; ++a) B[a * d + a] = 1;
    if (nut > 0)
      for (PetscInt a = 1; a < d; ++a) B[a] = mu * u[a] / nut;
    for (PetscInt i = 0; i < d; ++i)
      for (PetscInt j = 0; j < d; ++j) {
        double sum = 0;
        for (PetscInt k = 0; k < d; ++k) sum += D[i * d + k] * B[k * d + j];
        M[i * d + j] = rho * sum;
        A[i * d + j] = (i == j ? 1.0 : 0.0) - D[i * d + j];
      }
    return;
  }
  const double xn = r[0] - rho * u[0], pn = std::max(0.0, xn), R = mu * pn;
  const double h = xn > 0 ? 1.0 : 0.0;
  F[0] = r[0] - pn;
  double x[2] = {0, 0}, nx = 0;
  for (PetscInt a = 1; a < d; ++a) {
    x[a - 1] = r[a] - rho_t * u[a];
    nx += x[a - 1] * x[a - 1];
  }
  nx = std::sqrt(nx);
  const bool inside = nx <= R;
  for (PetscInt a = 1; a < d; ++a) F[a] = r[a] - (inside ? x[a - 1] : (nx > 0 ? R * x[a - 1] / nx : 0.0));
  if (!A) return;
  std::fill(A, A + d * d, 0.0);
  std::fill(M, M + d * d, 0.0);
  A[0] = 1 - h;
  M[0] = h * rho;
  double e[2] = {0, 0};
  if (!inside && nx > 0)
    for (PetscInt a = 0; a < d - 1; ++a) e[a] = x[a] / nx;
  for (PetscInt a = 1; a < d; ++a) {
    const double dR = inside ? 0.0 : e[a - 1];
    A[a * d] = -mu * h * dR;
    M[a * d] = mu * h * rho * dR;
    for (PetscInt b = 1; b < d; ++b) {
      const double Dx = inside ? (a == b ? 1.0 : 0.0) : (nx > 0 ? R / nx * ((a == b ? 1.0 : 0.0) - e[a - 1] * e[b - 1]) : 0.0);
      A[a * d + b] = (a == b ? 1.0 : 0.0) - Dx;
      M[a * d + b] = rho_t * Dx;
    }
  }
}

struct Newton {
  const AssembledProblem *P = nullptr;
  PetscInt d = 0, nb = 0;
  // W's owned block rows: contact c's blocks [bptr[c], bptr[c+1]), global block column bcol[k],
  // dense d x d values at bval[k d^2]; bdiag[c]: the index of its diagonal block.
  std::vector<PetscInt> bptr, bcol, bdiag;
  std::vector<double> bval, rho, rho_t;
  bool ac = true;  // Alart-Curnier, else the natural map
  Mat J = nullptr;
  KSP ksp = nullptr, ksp_lu = nullptr;  // ksp_lu: after a failure of ksp (lu_on_failure)
  Vec u = nullptr, F = nullptr, dx = nullptr, rt = nullptr, ut = nullptr, Ft = nullptr;

  ~Newton()
  {
    MatDestroy(&J);
    KSPDestroy(&ksp);
    KSPDestroy(&ksp_lu);
    for (Vec *v : {&u, &F, &dx, &rt, &ut, &Ft}) VecDestroy(v);
  }

  PetscErrorCode setup(const AssembledProblem &A, double rho_fixed)
  {
    PetscFunctionBeginUser;
    P = &A;
    d = A.dim; nb = A.n_owned();
    PetscInt rstart, rend;
    PetscCall(MatGetOwnershipRange(A.W, &rstart, &rend));
    PetscCheck(rend - rstart == nb * d && rstart == A.cstart * d, A.comm, PETSC_ERR_ARG_SIZ, "newton: W rows do not match the contacts");
    bptr.assign(nb + 1, 0);
    bcol.clear(); bval.clear(); bdiag.assign(nb, -1);
    std::vector<PetscInt> dnnz(nb, 0), onnz(nb, 0);
    for (PetscInt c = 0; c < nb; ++c) {
      std::map<PetscInt, std::vector<double>> blocks;
      blocks[A.cstart + c].assign(d * d, 0.0);  // J always has the diagonal block
      for (PetscInt a = 0; a < d; ++a) {
        PetscInt nc;
        const PetscInt *cols;
        const PetscScalar *vals;
        PetscCall(MatGetRow(A.W, rstart + c * d + a, &nc, &cols, &vals));
        for (PetscInt k = 0; k < nc; ++k) {
          std::vector<double> &b = blocks[cols[k] / d];
          if (b.empty()) b.assign(d * d, 0.0);
          b[a * d + cols[k] % d] += PetscRealPart(vals[k]);
        }
        PetscCall(MatRestoreRow(A.W, rstart + c * d + a, &nc, &cols, &vals));
      }
      for (const auto &kv : blocks) {
        if (kv.first == A.cstart + c) bdiag[c] = (PetscInt)bcol.size();
        bcol.push_back(kv.first);
        bval.insert(bval.end(), kv.second.begin(), kv.second.end());
        if (kv.first >= A.cstart && kv.first < A.cend) ++dnnz[c];
        else ++onnz[c];
      }
      bptr[c + 1] = (PetscInt)bcol.size();
      const double wnn = bval[(size_t)bdiag[c] * d * d];
      rho.push_back(rho_fixed > 0 ? rho_fixed : wnn > 0 ? 1.0 / wnn : 1.0);
      double wtt = 0;
      for (PetscInt a = 1; a < d; ++a) wtt += bval[(size_t)bdiag[c] * d * d + a * d + a] / (d - 1);
      rho_t.push_back(rho_fixed > 0 ? rho_fixed : wtt > 0 ? 1.0 / wtt : rho.back());
    }
    PetscCall(MatCreate(A.comm, &J));
    PetscCall(MatSetSizes(J, nb * d, nb * d, PETSC_DETERMINE, PETSC_DETERMINE));
    PetscCall(MatSetType(J, MATAIJ));
    PetscCall(MatSetBlockSize(J, d));
    PetscCall(MatXAIJSetPreallocation(J, d, dnnz.data(), onnz.data(), nullptr, nullptr));
    PetscCall(MatSetOption(J, MAT_NEW_NONZERO_ALLOCATION_ERR, PETSC_TRUE));
    for (Vec *v : {&u, &F, &dx, &rt, &ut, &Ft}) PetscCall(VecDuplicate(A.q, v));
    PetscFunctionReturn(0);
  }

  // u = W r + q, F = r - P_K(r - rho u_hat), *norm = ||F|| (collective).
  PetscErrorCode eval(Vec r, Vec uo, Vec Fo, double *norm)
  {
    PetscFunctionBeginUser;
    PetscCall(MatMultAdd(P->W, r, P->q, uo));
    const PetscScalar *ra, *ua, *ma;
    PetscScalar *fa;
    PetscCall(VecGetArrayRead(r, &ra));
    PetscCall(VecGetArrayRead(uo, &ua));
    PetscCall(VecGetArrayRead(P->mu, &ma));
    PetscCall(VecGetArray(Fo, &fa));
    double loc = 0;
    for (PetscInt c = 0; c < nb; ++c) {
      contact_residual(d, ac, ma[c], rho[c], rho_t[c], ra + c * d, ua + c * d, fa + c * d, nullptr, nullptr);
      for (PetscInt a = 0; a < d; ++a) loc += fa[c * d + a] * fa[c * d + a];
    }
    PetscCall(VecRestoreArrayRead(r, &ra));
    PetscCall(VecRestoreArrayRead(uo, &ua));
    PetscCall(VecRestoreArrayRead(P->mu, &ma));
    PetscCall(VecRestoreArray(Fo, &fa));
    double g;
    PetscCallMPI(MPI_Allreduce(&loc, &g, 1, MPI_DOUBLE, MPI_SUM, P->comm));
    *norm = std::sqrt(g);
    PetscFunctionReturn(0);
  }

  // J at (r, u) (u = W r + q).
  PetscErrorCode jacobian(Vec r, Vec uv)
  {
    PetscFunctionBeginUser;
    const PetscScalar *ra, *ua, *ma;
    PetscCall(VecGetArrayRead(r, &ra));
    PetscCall(VecGetArrayRead(uv, &ua));
    PetscCall(VecGetArrayRead(P->mu, &ma));
    std::vector<double> vals;
    std::vector<PetscInt> cols;
    for (PetscInt c = 0; c < nb; ++c) {
      double Fc[3], A[9], M[9];
      contact_residual(d, ac, ma[c], rho[c], rho_t[c], ra + c * d, ua + c * d, Fc, A, M);
      const PetscInt nblk = bptr[c + 1] - bptr[c];
      cols.assign(bcol.begin() + bptr[c], bcol.begin() + bptr[c + 1]);
      vals.assign((size_t)nblk * d * d, 0.0);
      const PetscInt ld = nblk * d;  // row-oriented: d rows of nblk*d values
      for (PetscInt b = 0; b < nblk; ++b) {
        const double *Wb = bval.data() + (size_t)(bptr[c] + b) * d * d;
        const bool diag = bptr[c] + b == bdiag[c];
        for (PetscInt i = 0; i < d; ++i)
          for (PetscInt j = 0; j < d; ++j) {
            double s = 0;
            for (PetscInt k = 0; k < d; ++k) s += M[i * d + k] * Wb[k * d + j];
            if (diag) s += A[i * d + j];
            vals[i * ld + b * d + j] = s;
          }
      }
      const PetscInt row = P->cstart + c;
      PetscCall(MatSetValuesBlocked(J, 1, &row, nblk, cols.data(), vals.data(), INSERT_VALUES));
    }
    PetscCall(VecRestoreArrayRead(r, &ra));
    PetscCall(VecRestoreArrayRead(uv, &ua));
    PetscCall(VecRestoreArrayRead(P->mu, &ma));
    PetscCall(MatAssemblyBegin(J, MAT_FINAL_ASSEMBLY));
    PetscCall(MatAssemblyEnd(J, MAT_FINAL_ASSEMBLY));
    PetscFunctionReturn(0);
  }
};

// The KSP of the Newton steps: prefix <S's prefix>newton_, GMRES(100) with block Jacobi /
// ILU(0) by default; a nonzero-pivot shift on the factor of the blocks (or of a direct LU)
// unless the options choose one (hyperstatic problems have singular W, so singular J).
PetscErrorCode ksp_create(NcpSolver S, const AssembledProblem &P, KSP *ksp)
{
  PetscFunctionBeginUser;
  const std::string pre = S->prefix + "newton_";
  PetscCall(KSPCreate(P.comm, ksp));
  PetscCall(KSPSetOptionsPrefix(*ksp, pre.c_str()));
  PetscCall(KSPSetType(*ksp, KSPGMRES));
  PetscCall(KSPGMRESSetRestart(*ksp, 100));
  PetscCall(KSPSetTolerances(*ksp, 1e-8, 1e-300, PETSC_DEFAULT, 1000));
  PC pc;
  PetscCall(KSPGetPC(*ksp, &pc));
  PetscCall(PCSetType(pc, PCBJACOBI));
  PetscCall(KSPSetFromOptions(*ksp));
  PetscFunctionReturn(0);
}

// After the first KSPSetUp: the shift on every factorisation the PC does (blocks of bjacobi /
// asm, or the PC itself), unless -<pre>[sub_]pc_factor_shift_type is given.
PetscErrorCode ksp_shift(NcpSolver S, KSP ksp)
{
  PetscFunctionBeginUser;
  const std::string pre = "-" + S->prefix + "newton_";
  PetscBool set_sub = PETSC_FALSE, set_top = PETSC_FALSE;
  PetscCall(PetscOptionsHasName(nullptr, nullptr, (pre + "sub_pc_factor_shift_type").c_str(), &set_sub));
  PetscCall(PetscOptionsHasName(nullptr, nullptr, (pre + "pc_factor_shift_type").c_str(), &set_top));
  PC pc;
  PetscCall(KSPGetPC(ksp, &pc));
  PetscBool bj, as, fac;
  PetscCall(PetscObjectTypeCompare((PetscObject)pc, PCBJACOBI, &bj));
  PetscCall(PetscObjectTypeCompare((PetscObject)pc, PCASM, &as));
  if ((bj || as) && !set_sub) {
    PetscInt nl, first;
    KSP *sub;
    if (bj) PetscCall(PCBJacobiGetSubKSP(pc, &nl, &first, &sub));
    else PetscCall(PCASMGetSubKSP(pc, &nl, &first, &sub));
    for (PetscInt k = 0; k < nl; ++k) {
      PC spc;
      PetscCall(KSPGetPC(sub[k], &spc));
      PetscCall(PetscObjectTypeCompareAny((PetscObject)spc, &fac, PCILU, PCLU, PCICC, PCCHOLESKY, ""));
      if (fac) PetscCall(PCFactorSetShiftType(spc, MAT_SHIFT_NONZERO));
    }
  } else if (!set_top) {
    PetscCall(PetscObjectTypeCompareAny((PetscObject)pc, &fac, PCILU, PCICC, ""));
    if (fac) PetscCall(PCFactorSetShiftType(pc, MAT_SHIFT_NONZERO));
  }
  PetscFunctionReturn(0);
}

// The direct solver a failed KSP falls back to: prefix <S's prefix>newton_lu_, preonly + LU,
// MUMPS with its null-pivot detection (ICNTL(24) = 1: a hyperstatic J is singular, and
// MUMPS then returns one solution of the consistent part) where PETSc has MUMPS, else
// PETSc's LU with a nonzero-pivot shift (one rank only).
PetscErrorCode ksp_lu_create(NcpSolver S, const AssembledProblem &P, Mat J, KSP *ksp)
{
  PetscFunctionBeginUser;
  const std::string pre = S->prefix + "newton_lu_";
  PetscCall(KSPCreate(P.comm, ksp));
  PetscCall(KSPSetOptionsPrefix(*ksp, pre.c_str()));
  PetscCall(KSPSetType(*ksp, KSPPREONLY));
  PC pc;
  PetscCall(KSPGetPC(*ksp, &pc));
  PetscCall(PCSetType(pc, PCLU));
#if defined(PETSC_HAVE_MUMPS)
  PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERMUMPS));
#else
  PetscCall(PCFactorSetShiftType(pc, MAT_SHIFT_NONZERO));
#endif
  PetscCall(KSPSetOperators(*ksp, J, J));
  PetscCall(KSPSetFromOptions(*ksp));
#if defined(PETSC_HAVE_MUMPS)
  {
    MatSolverType t;
    PetscBool mumps, set;
    PetscCall(PCFactorGetMatSolverType(pc, &t));
    PetscCall(PetscStrcmp(t, MATSOLVERMUMPS, &mumps));
    PetscCall(PetscOptionsHasName(nullptr, nullptr, ("-" + pre + "mat_mumps_icntl_24").c_str(), &set));
    if (mumps && !set) {
      Mat F;
      PetscCall(PCFactorSetUpMatSolverType(pc));
      PetscCall(PCFactorGetMatrix(pc, &F));
      PetscCall(MatMumpsSetIcntl(F, 24, 1));
    }
  }
#endif
  PetscFunctionReturn(0);
}

PetscErrorCode solve_assembled(NcpSolver S, const AssembledProblem &P, Vec r, Vec u, AssembledSolveResult *res)
{
  const SolverOptions &o = S->opt;
  NewtonData *nd = static_cast<NewtonData *>(S->data);
  PetscFunctionBeginUser;
  nd->last = NewtonStats();
  NewtonStats &st = nd->last;
  NcpConvergenceTest test(o, 0, 0);
  NcpReason reason = NcpReason::Iterating;
  if (P.n_contacts == 0) {
    res->reason = NcpReason::ConvergedEmpty;
    nd->solved = true;
    PetscFunctionReturn(0);
  }
  // Start in the cones (a warm start from elsewhere may not be).
  {
    PetscScalar *ra;
    const PetscScalar *ma;
    PetscCall(VecGetArray(r, &ra));
    PetscCall(VecGetArrayRead(P.mu, &ma));
    for (PetscInt c = 0; c < P.n_owned(); ++c) project(P.dim, ma[c], ra + c * P.dim);
    PetscCall(VecRestoreArray(r, &ra));
    PetscCall(VecRestoreArrayRead(P.mu, &ma));
  }
  Newton N;
  PetscCall(N.setup(P, o.newton_rho));
  N.ac = o.newton_formulation == "ac";
  PetscCall(ksp_create(S, P, &N.ksp));
  // The fallback: the nlgs sweep map and a solver object of type nlgs that drives it for
  // fallback_sweeps sweeps (its automatic relaxation; stops at -cd_tol).
  NcpSolver G = nullptr;
  std::unique_ptr<NcpSweepMap> map;
  std::vector<double> xbuf;
  if (o.newton_fallback_sweeps > 0) {
    PetscCall(NcpSolverCreate(P.comm, &G));
    SolverOptions go = o;
    go.type = "nlgs";
    go.max_sweeps = o.newton_fallback_sweeps;
    go.min_sweeps = 1;
    go.monitor = PETSC_FALSE;
    PetscCall(NcpSolverSetOptions(G, go));
    G->inner = true;
    NcpSweepMap *m = nullptr;
    PetscCall(G->ops.map_assembled(G, P, r, &m));
    map.reset(m);
    xbuf.resize(m->n);
  }
  char note[256];
  double normF;
  PetscCall(N.eval(r, N.u, N.F, &normF));
  NcpError e;
  PetscCall(AssembledError(P, r, &e));
  PetscInt it = 0;
  reason = test.check(it, e.error, e.signorini);
  {
    NcpMonitorInfo info;
    info.sweep = 0;
    info.error = e.stop_value();
    PetscCall(NcpSolverMonitor(S, info));
  }
  bool ksp_shift_done = false;
  const PetscInt kStall = 10;
  double best = e.stop_value(), ref = best;
  PetscInt since = 0, consecutive = 0;
  Vec rbest;
  PetscCall(VecDuplicate(r, &rbest));
  PetscCall(VecCopy(r, rbest));
  while (reason == NcpReason::Iterating) {
    ++it;
    bool accepted = false;
    // Newton step J dr = -F.
    PetscCall(N.jacobian(r, N.u));
    double eta = 0;
    KSPConvergedReason kr = KSP_CONVERGED_ITERATING;
    PetscReal ndx = 0;
    for (int attempt = 0; attempt < 2; ++attempt) {
      KSP ksp = N.ksp_lu ? N.ksp_lu : N.ksp;
      PetscCall(KSPSetOperators(ksp, N.J, N.J));
      if (!N.ksp_lu) {
        if (o.newton_forcing > 0) {
          eta = std::min(o.newton_forcing, std::max(e.stop_value(), 1e-14));
          PetscCall(KSPSetTolerances(ksp, eta, 1e-300, PETSC_DEFAULT, PETSC_DEFAULT));
        } else {
          PetscReal rtol;
          PetscCall(KSPGetTolerances(ksp, &rtol, nullptr, nullptr, nullptr));
          eta = rtol;
        }
        if (!ksp_shift_done) {
          PetscCall(KSPSetUp(ksp));
          PetscCall(ksp_shift(S, ksp));
          ksp_shift_done = true;
        }
      } else eta = 0;
      PetscCall(VecScale(N.F, -1.0));
      PetscCall(VecSet(N.dx, 0.0));
      PetscCall(KSPSolve(ksp, N.F, N.dx));
      PetscCall(VecScale(N.F, -1.0));
      PetscInt kits;
      PetscCall(KSPGetConvergedReason(ksp, &kr));
      PetscCall(KSPGetIterationNumber(ksp, &kits));
      st.ksp_its += kits;
      PetscCall(VecNorm(N.dx, NORM_2, &ndx));
      if (kr >= 0) break;
      ++st.ksp_failures;
      PetscCall(PetscSNPrintf(note, sizeof note, "newton %" PetscInt_FMT ": KSP %s after %" PetscInt_FMT " its%s", it, KSPConvergedReasons[kr], kits,
                              !N.ksp_lu && o.newton_lu_on_failure ? ": LU from now on" : ""));
      PetscCall(NcpSolverMonitorNote(S, it, note));
      if (N.ksp_lu || !o.newton_lu_on_failure) break;
      PetscCall(ksp_lu_create(S, P, N.J, &N.ksp_lu));
      st.lu = 1;
    }
    if (std::isfinite(ndx)) {
      // Armijo backtracking on ||F||; a failed KSP's direction is tried too (eta_eff = 1 then
      // asks only for a decrease).
      const double eta_eff = kr < 0 ? 1.0 : std::min(eta, 1.0);
      double t = 1;
      for (PetscInt ls = 0; ls <= o.newton_ls_max; ++ls) {
        PetscCall(VecWAXPY(N.rt, t, N.dx, r));
        double nt;
        PetscCall(N.eval(N.rt, N.ut, N.Ft, &nt));
        if (std::isfinite(nt) && nt <= (1 - 1e-4 * t * (1 - eta_eff)) * normF && (nt < normF || normF == 0)) {
          accepted = true;
          PetscCall(VecCopy(N.rt, r));
          PetscCall(VecCopy(N.ut, N.u));
          PetscCall(VecCopy(N.Ft, N.F));
          normF = nt;
          break;
        }
        if (ls < o.newton_ls_max) {
          t *= 0.5;
          ++st.ls_backtracks;
        }
      }
    }
    // The hybrid's guards on the stopping value v (the error every type reports): an accepted
    // step whose v exceeds 10 x the best (the merit is rho-weighted, v is not), or
    // kStall accepted steps without halving v, count as failures like a failed line search.
    bool fallback = !accepted;
    const char *why = "no descent";
    if (accepted) {
      ++st.newton_its;
      PetscCall(AssembledError(P, r, &e));
      const double v = e.stop_value();
      if (!(v <= 10 * best)) {
        fallback = true;
        why = "error above 10 x its best";
      } else if (v <= 0.5 * ref) {
        ref = v;
        since = 0;
        consecutive = 0;
      } else if (++since >= kStall) {
        fallback = true;
        why = "stalled";
      }
      if (v < best) {
        best = v;
        PetscCall(VecCopy(r, rbest));
      }
    }
    if (fallback && G) {
      // Projected Gauss-Seidel sweeps (twice as many after every consecutive failure) from the
      // current iterate, or from the best one after a blow-up; then Newton again.
      ++st.fallbacks;
      const PetscInt sweeps = o.newton_fallback_sweeps << std::min<PetscInt>(consecutive, 6);
      ++consecutive;
      since = 0;
      G->opt.max_sweeps = sweeps;
      {
        const PetscScalar *ra;
        Vec from = e.stop_value() > 10 * best ? rbest : r;
        PetscCall(VecGetArrayRead(from, &ra));
        std::copy(ra, ra + map->n, xbuf.begin());
        PetscCall(VecRestoreArrayRead(from, &ra));
      }
      PetscCall(map->set(xbuf.data()));
      // The last sweep's iterate, not the best one seen (NcpFixedPointSolve's): projected
      // sweeps often raise the error before they lower it, and the start would come back.
      struct {
        PetscInt sweeps = 0;
      } fp;
      // Cross-rank rows: -cd_boundary_omega, or 0.5 when it is automatic (0; the automatic
      // halving is NcpFixedPointSolve's): undamped block Jacobi across ranks diverged on the
      // periobox on 3 ranks.
      if (map->adapt == 1) map->omega_b = 0.5 * map->omega;
      for (PetscInt k = 0; k < sweeps; ++k) PetscCall(map->sweep(true));
      fp.sweeps = sweeps;
      st.fallback_sweeps += fp.sweeps;
      map->get(xbuf.data());
      {
        PetscScalar *ra;
        PetscCall(VecGetArray(r, &ra));
        std::copy(xbuf.begin(), xbuf.end(), ra);
        PetscCall(VecRestoreArray(r, &ra));
      }
      PetscCall(N.eval(r, N.u, N.F, &normF));
      PetscCall(AssembledError(P, r, &e));
      if (e.stop_value() < best) {
        best = e.stop_value();
        PetscCall(VecCopy(r, rbest));
      }
      ref = std::min(ref, e.stop_value());
      PetscCall(PetscSNPrintf(note, sizeof note, "newton %" PetscInt_FMT ": %s, %" PetscInt_FMT " nlgs sweeps", it, why, fp.sweeps));
      PetscCall(NcpSolverMonitorNote(S, it, note));
    } else if (fallback) {
      PetscCall(PetscSNPrintf(note, sizeof note, "newton %" PetscInt_FMT ": %s and no fallback (-%snewton_fallback_sweeps 0)", it, why, S->prefix.c_str()));
      PetscCall(NcpSolverMonitorNote(S, it, note));
      PetscCall(PetscInfo(nullptr, "%s\n", note));
      if (!accepted) reason = NcpReason::DivergedBreakdown;
    }
    NcpMonitorInfo info;
    info.sweep = it;
    info.error = e.stop_value();
    PetscCall(NcpSolverMonitor(S, info));
    if (reason == NcpReason::Iterating) reason = test.check(it, e.error, e.signorini);
  }
  // The best iterate (by the stopping value) is returned.
  if (best < e.stop_value()) PetscCall(VecCopy(rbest, r));
  PetscCall(VecDestroy(&rbest));
  st.iterations = it;
  PetscCall(AssembledComputeU(P, r, u));
  res->sweeps = it;
  res->reason = reason;
  nd->solved = true;
  if (G) {
    map.reset();
    PetscCall(NcpSolverDestroy(&G));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode setfromoptions(NcpSolver S, PetscOptionItems *PetscOptionsObject)
{
  SolverOptions &o = S->opt;
  PetscBool set;
  PetscFunctionBeginUser;
  PetscOptionsHeadBegin(PetscOptionsObject, "newton options (the linear solver: -cd_newton_ksp_type, -cd_newton_pc_type, ...)");
  PetscCall(NscdOptionsInt("-newton_ls_max", "newton: Armijo halvings of the step before the fallback", "NcpSolverSetFromOptions", o.newton_ls_max, &o.newton_ls_max, &set));
  PetscCall(NscdOptionsInt("-newton_fallback_sweeps", "newton: nlgs sweeps when the line search fails (0: no fallback, the solve ends as diverged_breakdown)", "NcpSolverSetFromOptions", o.newton_fallback_sweeps, &o.newton_fallback_sweeps, &set));
  PetscCall(PetscOptionsBool("-newton_lu_on_failure", "newton: after a failed KSP solve, a direct LU (MUMPS, null-pivot detection; options -cd_newton_lu_) for the rest of the solve", "NcpSolverSetFromOptions", o.newton_lu_on_failure, &o.newton_lu_on_failure, &set));
  {
    const char *const forms[] = {"ac", "natural"};
    PetscInt f = o.newton_formulation == "natural" ? 1 : 0;
    PetscCall(PetscOptionsEList("-newton_formulation", "newton: F(r) = 0 as Alart-Curnier (ac) or the natural map with the de Saxce term (natural)", "NcpSolverSetFromOptions", forms, 2, forms[f], &f, &set));
    o.newton_formulation = forms[f];
  }
  PetscCall(NscdOptionsReal("-newton_rho", "newton: rho_n = rho_t of the formulation (0: 1/W_nn and 1/W_tt of each contact)", "NcpSolverSetFromOptions", o.newton_rho, &o.newton_rho, &set));
  PetscCall(NscdOptionsReal("-newton_forcing", "newton: KSP relative tolerance min(forcing, error) (0: -cd_newton_ksp_rtol)", "NcpSolverSetFromOptions", o.newton_forcing, &o.newton_forcing, &set));
  PetscOptionsHeadEnd();
  PetscCheck(o.newton_ls_max >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%snewton_ls_max must be >= 0", S->prefix.c_str());
  PetscCheck(o.newton_fallback_sweeps >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%snewton_fallback_sweeps must be >= 0", S->prefix.c_str());
  PetscCheck(o.newton_rho >= 0, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%snewton_rho must be >= 0", S->prefix.c_str());
  PetscCheck(o.newton_forcing >= 0 && o.newton_forcing < 1, S->comm, PETSC_ERR_ARG_OUTOFRANGE, "-%snewton_forcing must lie in [0, 1)", S->prefix.c_str());
  PetscFunctionReturn(0);
}

// The KSP options (-cd_newton_ksp_*, -cd_newton_pc_*, -cd_newton_sub_*, -cd_newton_lu_*, a
// solver's -cd_newton_mat_*) are read by KSPSetFromOptions and PCSetUp during the solve, after
// the apps' check for unused -cd_ options: a KSP set from them now reads the top-level ones
// (a bad type fails here), and the rest are marked as used.
PetscErrorCode setfromoptions_after(NcpSolver S)
{
  PetscFunctionBeginUser;
  KSP ksp;
  PetscCall(KSPCreate(S->comm, &ksp));
  PetscCall(KSPSetOptionsPrefix(ksp, (S->prefix + "newton_").c_str()));
  PetscCall(KSPSetType(ksp, KSPGMRES));  // the defaults of ksp_create, so -help shows them
  {
    PC pc;
    PetscCall(KSPGetPC(ksp, &pc));
    PetscCall(PCSetType(pc, PCBJACOBI));
  }
  PetscCall(KSPSetFromOptions(ksp));
  PetscCall(KSPDestroy(&ksp));
  PetscInt n = 0;
  char **names = nullptr, **values = nullptr;
  PetscCall(PetscOptionsLeftGet(nullptr, &n, &names, &values));
  const std::string pre = S->prefix + "newton_";
  std::vector<std::string> left;
  for (PetscInt i = 0; i < n; ++i)
    if (std::string(names[i]).compare(0, pre.size(), pre) == 0) left.push_back("-" + std::string(names[i]));
  PetscCall(PetscOptionsLeftRestore(nullptr, &n, &names, &values));
  for (const std::string &nm : left) {
    PetscBool has;
    PetscCall(PetscOptionsHasName(nullptr, nullptr, nm.c_str(), &has));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode view(NcpSolver S, PetscViewer v)
{
  const SolverOptions &o = S->opt;
  PetscFunctionBeginUser;
  PetscCall(PetscViewerASCIIPrintf(v, "  newton: formulation %s, rho %s; ls_max %" PetscInt_FMT " fallback_sweeps %" PetscInt_FMT " forcing %g lu_on_failure %s (KSP: -%snewton_ksp_view)\n",
                                   o.newton_formulation.c_str(), o.newton_rho > 0 ? "fixed" : "1/W_nn, 1/W_tt", o.newton_ls_max, o.newton_fallback_sweeps, o.newton_forcing, o.newton_lu_on_failure ? "true" : "false", S->prefix.c_str()));
  PetscFunctionReturn(0);
}

PetscErrorCode report(NcpSolver S, std::vector<NcpReportField> *f)
{
  const NewtonData *d = static_cast<NewtonData *>(S->data);
  PetscFunctionBeginUser;
  if (!d->solved) PetscFunctionReturn(0);
  const NewtonStats &s = d->last;
  f->push_back({"newton_its", (double)s.newton_its, true});
  f->push_back({"ksp_its", (double)s.ksp_its, true});
  f->push_back({"ls_backtracks", (double)s.ls_backtracks, true});
  f->push_back({"fallbacks", (double)s.fallbacks, true});
  f->push_back({"fallback_sweeps", (double)s.fallback_sweeps, true});
  f->push_back({"ksp_failures", (double)s.ksp_failures, true});
  f->push_back({"lu", (double)s.lu, true});
  PetscFunctionReturn(0);
}

PetscErrorCode destroy(NcpSolver S)
{
  PetscFunctionBeginUser;
  delete static_cast<NewtonData *>(S->data);
  S->data = nullptr;
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode NcpCreate_Newton(NcpSolver S)
{
  PetscFunctionBeginUser;
  S->data = new NewtonData;
  S->ops.setfromoptions = setfromoptions;
  S->ops.setfromoptions_after = setfromoptions_after;
  S->ops.solve_assembled = solve_assembled;
  S->ops.solve_particle = NcpNewtonSolveParticle;
  S->ops.view = view;
  S->ops.report = report;
  S->ops.destroy = destroy;
  PetscFunctionReturn(0);
}

} // namespace nscd
