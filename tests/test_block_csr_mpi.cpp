// The assembled path's block CSR (src/ncp/assembled_op.hpp, LocalOp::build_blocks; issue 14
// part 1): on the four FCLIB test problems, split over 1-4 ranks by METIS, every rank's
// owned rows are taken as block rows (the ghost blocks complete), the blocks hold exactly
// the scalar CSR's entries, and W x + q over the blocks equals the scalar CSR's product
// and PETSc's MatMultAdd to round-off.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <cmath>
#include <string>
#include <vector>

#include "../src/ncp/assembled_op.hpp"
#include "nscd/io/fclib.hpp"
#include "nscd_test.hpp"

namespace {

const char *kFiles[] = {"fc2d-siconos-problem00031", "fc2d-siconos-problem00071", "fc3d-fclib-boxes-stack-48",
                        "fc3d-lmgc90-periobox-60"};

std::string path_of(const std::string &name) { return nscd_test::shared_data("fclib/" + name + ".hdf5"); }

TEST(BlockCsr, SameOperatorAsTheScalarCsr)
{
  for (const char *f : kFiles) {
    nscd::FclibLocal p;
    ASSERT_EQ(nscd::fclib_read_local(path_of(f), p), "");
    nscd::AssembledProblem P;
    PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledFromFclib(PETSC_COMM_WORLD, &p, PETSC_TRUE, &P));
    nscd::LocalOp op;
    PetscCallAbort(PETSC_COMM_WORLD, op.setup(P));
    bool ok = op.blocked;
    // The blocks' entries: as many nonzeros as the scalar CSR, the same sum of values.
    double sb = 0, ss = 0;
    PetscInt nzb = 0;
    for (double v : op.bval) { sb += std::abs(v); nzb += v != 0; }
    PetscInt nzs = 0;
    for (double v : op.val) { ss += std::abs(v); nzs += v != 0; }
    ok = ok && nzb == nzs && std::abs(sb - ss) <= 1e-12 * ss;
    // W x + q: blocks against the scalar rows, on a deterministic x with current ghosts.
    nscd::LocalOp::Buf x;
    PetscCallAbort(PETSC_COMM_WORLD, op.make(x));
    for (PetscInt k = 0; k < op.nown; ++k) x.a[k] = std::sin(0.37 * (k + 1) + P.cstart);
    PetscCallAbort(PETSC_COMM_WORLD, op.exchange(x));
    std::vector<double> ub(op.nown), us(op.nown);
    op.apply(x.a.data(), ub.data());
    op.blocked = false;
    op.apply(x.a.data(), us.data());
    double err = 0, scale = 0;
    for (PetscInt k = 0; k < op.nown; ++k) {
      err = std::max(err, std::abs(ub[k] - us[k]));
      scale = std::max(scale, std::abs(us[k]));
    }
    // and PETSc's own product
    Vec xv, uv;
    PetscCallAbort(PETSC_COMM_WORLD, VecDuplicate(P.q, &xv));
    PetscCallAbort(PETSC_COMM_WORLD, VecDuplicate(P.q, &uv));
    {
      PetscScalar *a;
      PetscCallAbort(PETSC_COMM_WORLD, VecGetArray(xv, &a));
      for (PetscInt k = 0; k < op.nown; ++k) a[k] = x.a[k];
      PetscCallAbort(PETSC_COMM_WORLD, VecRestoreArray(xv, &a));
    }
    PetscCallAbort(PETSC_COMM_WORLD, MatMultAdd(P.W, xv, P.q, uv));
    double errp = 0;
    {
      const PetscScalar *a;
      PetscCallAbort(PETSC_COMM_WORLD, VecGetArrayRead(uv, &a));
      for (PetscInt k = 0; k < op.nown; ++k) errp = std::max(errp, std::abs(ub[k] - PetscRealPart(a[k])));
      PetscCallAbort(PETSC_COMM_WORLD, VecRestoreArrayRead(uv, &a));
    }
    ok = ok && err <= 1e-13 * std::max(1.0, scale) && errp <= 1e-12 * std::max(1.0, scale);
    EXPECT_TRUE(nscd_test::all_ranks(ok)) << f << ": blocked " << op.blocked << " nnz " << nzb << "/" << nzs << " |blocks - scalar| " << err
                                          << " |blocks - MatMultAdd| " << errp << " scale " << scale;
    PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&xv));
    PetscCallAbort(PETSC_COMM_WORLD, VecDestroy(&uv));
    nscd::LocalOp::free(x);
    op.destroy();
    PetscCallAbort(PETSC_COMM_WORLD, nscd::AssembledDestroy(&P));
  }
}

} // namespace
