#!/usr/bin/python3
# Issue 14 part 3, session 10: a prototype, not part of nscd (docs/results.md, "Newton",
# "Tried in session 10"). Cadoux's fixed point on the de Saxce shift s = mu |u_t|: with s
# fixed, the 2D frictional problem is a convex cone complementarity problem, and since a
# 2D Coulomb cone is the wedge of two rays, r = E x with x >= 0, it is the monotone LCP
# x >= 0, E^T (W E x + q + s) >= 0, complementary. Each LCP is solved by a primal-dual
# interior-point method (sparse LU of M + X^-1 Y) to 1e-14; then s is recomputed from
# u = W r + q (damped by THETA) and the natural-map error ||F|| / ||q|| is printed.
#
#   /usr/bin/python3 runs/prototypes/cadoux.py FILE.hdf5 [THETA]     (2D FCLIB files)
#
# Measured on runs/acceleration's exports (/tmp/nscd_acc). The inner LCPs take 19-42 IPM
# iterations each. The outer fixed point on s is what fails on dense packings:
# - p100_s1: it oscillates at 2e-3 undamped; 1.3e-4 after 60 outer iterations at THETA 0.2.
# - packing400: 9e-5 - 1.2e-4 after 20-60 at THETA 0.2.
# - shear511 (flowing): it converges linearly (x ~0.85 per outer iteration): 4.6e-7 after
#   60 at THETA 1.
import sys, time, h5py, numpy as np, scipy.sparse as sp, scipy.sparse.linalg as spl
f = h5py.File(sys.argv[1], 'r'); g = f['fclib_local']
assert int(g['spacedim'][0]) == 2
n = int(g['W/n'][0]); W = sp.csc_matrix((g['W/x'][:], g['W/i'][:], g['W/p'][:]), shape=(n, n))
q = g['vectors/q'][:]; mu = g['vectors/mu'][:]; nc = n // 2
def proj(mu, rn, rt):
    # projection on |rt| <= mu rn (nscd's project_cone_2d)
    rn = rn.copy(); rt = rt.copy()
    inside = np.abs(rt) <= mu * rn
    polar = (mu * np.abs(rt) <= -rn)
    out = ~inside & ~polar
    a = (rn + mu * np.abs(rt)) / (1 + mu * mu)
    rn2 = np.where(polar, 0, np.where(out, a, rn)); rt2 = np.where(polar, 0, np.where(out, mu * a * np.sign(rt), rt))
    return rn2, rt2
def err(r):
    u = W @ r + q
    rn, rt, un, ut = r[0::2], r[1::2], u[0::2], u[1::2]
    n_, t_ = proj(mu, rn - (un + mu * np.abs(ut)), rt - ut)
    F = np.concatenate([rn - n_, rt - t_])
    sig = np.minimum(rn, un)
    return np.linalg.norm(F) / np.linalg.norm(q), np.linalg.norm(sig) / np.linalg.norm(q)
# E: r = E x, per contact columns (1, mu), (1, -mu)
rows = np.repeat(np.arange(n), 2); cols = np.empty(2 * n, int); vals = np.empty(2 * n)
for c in range(nc):
    cols[4*c:4*c+4] = [2*c, 2*c+1, 2*c, 2*c+1]; vals[4*c:4*c+4] = [1, 1, mu[c], -mu[c]]
E = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
M = (E.T @ W @ E).tocsc()
def lcp_ipm(M, c, x0=None, tol=1e-14, maxit=200):
    m = M.shape[0]
    x = np.ones(m) if x0 is None else np.maximum(x0, 1e-3)
    y = np.maximum(M @ x + c, 1e-3)
    for it in range(maxit):
        rp = M @ x + c - y
        mu_ = x @ y / m
        if max(np.linalg.norm(rp, np.inf), mu_) < tol: break
        sigma = 0.1
        # (M + X^-1 Y) dx = -rp + ... ; y = M x + c - rp
        D = sp.diags(y / x)
        rhs = -(rp) - (x * y - sigma * mu_) / x
        dx = spl.spsolve((M + D).tocsc(), rhs)
        dy = M @ dx + rp
        a = 1.0
        for v, dv in ((x, dx), (y, dy)):
            neg = dv < 0
            if neg.any(): a = min(a, 0.995 * np.min(-v[neg] / dv[neg]))
        x = x + a * dx; y = y + a * dy
    return x, it
t0 = time.time()
s = np.zeros(n); x = None; r = np.zeros(n)
for k in range(60):
    c = E.T @ (q + s)
    x, its = lcp_ipm(M, c, x)
    r = E @ x
    u = W @ r + q
    snew = np.zeros(n); snew[0::2] = mu * np.abs(u[1::2])
    e, sg = err(r)
    print("outer %2d ipm its %3d  natural-map error %.3e  signorini %.3e  |ds| %.3e  t %.1f s" % (k, its, e, sg, np.linalg.norm(snew - s), time.time() - t0), flush=True)
    if e < 1e-10 and sg < 1e-10: break
    th = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
    s = (1 - th) * s + th * snew
