"""Python ports of src/measure/averages.cpp: autocorrelation time (Sokal's window with
coarse-graining), block averages, the ratio of time averages (Eq. 5.7) and the steady-state
detector, both the one of issue 15 (strict=False) and the stricter one (strict=True, the
default now in nscd-sim). Kept line for line with the C++ so that the study's numbers and
nscd-sim's summary agree on the same samples."""
import math

import numpy as np


def _sokal(x, wmax):
    n = len(x)
    m = x.mean()
    d = x - m
    c0 = float(d @ d) / n
    if not c0 > 0:
        return 0.5, True
    t = 0.5
    wlim = min(wmax, n // 2)
    for w in range(1, wlim + 1):
        c = float(d[:-w] @ d[w:])
        t += c / (n * c0)
        if w >= 5 * t:
            return max(t, 0.5), True
    return max(t, 0.5), False


def autocorrelation_time(x0):
    x = np.asarray(x0, float)
    x = x[np.isfinite(x)]
    if len(x) < 4:
        return math.nan
    scale = 1.0
    while True:
        t, ok = _sokal(x, 1000)
        if ok or len(x) < 64:
            return scale * t
        v = x.var()
        y = 0.5 * (x[0:2 * (len(x) // 2):2] + x[1:2 * (len(x) // 2):2])
        vy = y.var()
        if not (v > 0 and vy > 0):
            return scale * t
        scale *= 2 * vy / v
        x = y


def block_length(tau, n):
    if n < 8:
        return 1
    b = int(math.ceil(6 * tau)) if math.isfinite(tau) else 1
    b = max(b, 1)
    if n // b < 8:
        b = max(1, n // 8)
    return b


def block_average(x0, block=0):
    x = np.asarray(x0, float)
    x = x[np.isfinite(x)]
    n = len(x)
    e = dict(mean=math.nan, error=math.nan, tau=math.nan, block=0, blocks=0, samples=n, few_blocks=False)
    if n == 0:
        return e
    e["mean"] = float(x.mean())
    e["tau"] = autocorrelation_time(x)
    e["block"] = block if block > 0 else block_length(e["tau"], n)
    e["blocks"] = n // e["block"]
    e["few_blocks"] = bool(math.isfinite(e["tau"]) and e["block"] < 6 * e["tau"])
    if e["blocks"] < 2:
        return e
    bm = x[:e["blocks"] * e["block"]].reshape(e["blocks"], e["block"]).mean(axis=1)
    e["error"] = float(math.sqrt(((bm - bm.mean()) ** 2).sum() / (e["blocks"] - 1) / e["blocks"]))
    return e


def ratio_block_average(num, den, block=0):
    a, b = np.asarray(num, float), np.asarray(den, float)
    m = np.isfinite(a) & np.isfinite(b)
    a, b = a[m], b[m]
    if len(a) == 0 or b.sum() == 0:
        return dict(mean=math.nan, error=math.nan, samples=len(a))
    R = a.sum() / b.sum()
    e = block_average((a - R * b) / b.mean(), block)
    e["mean"] = float(R)
    return e


def _detrended_lrv(y, t):
    A = np.column_stack([t, np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    tau = autocorrelation_time(r)
    tau = max(tau, 0.5) if math.isfinite(tau) else 0.5
    return r.var() * 2 * tau, tau


def _mean(x, a, b):
    y = x[a:b]
    y = y[np.isfinite(y)]
    return y.mean() if len(y) else math.nan


def detect_steady_state(series, windows=10, z=3.0, strict=True, min_taus=100.0):
    """Returns dict(reached, start, window, tau, reason). strict adds to the issue-15 tests
    (a) window against the rest and (b) the two halves of [s, n):
      (c) no linear trend over [s, n): |slope| L <= z sqrt(12 lrv / L);
      (d) [s, n) holds at least min_taus autocorrelation times of every series (each half
          then holds the 8 blocks of 6 tau of a block error): a run too short to show a
          drift slower than itself is not declared steady."""
    series = [np.asarray(x, float) for x in series]
    n = min(len(x) for x in series)
    windows = max(windows, 3)
    w = n // windows
    st = dict(reached=False, start=n // 2, window=w, tau=math.nan, reason="")
    if w < 4:
        st["reason"] = "too short"
        return st
    lrv, taus = [], []
    for x in series:
        idx = np.arange(n // 2, n)
        y = x[n // 2:n]
        m = np.isfinite(y)
        if m.sum() < 8:
            st["reason"] = "too few finite samples"
            return st
        v, tau = _detrended_lrv(y[m], idx[m].astype(float))
        lrv.append(v)
        taus.append(tau)
    st["tau"] = max(taus)

    def err2(q, L):
        return lrv[q] / L if L > 0 else math.inf

    for j in range(0, windows - 1):
        s = j * w
        L = n - s
        h = L // 2
        ok = True
        why = ""
        for q, x in enumerate(series):
            a, b = _mean(x, s, s + w), _mean(x, s + w, n)
            c, d = _mean(x, s, s + h), _mean(x, s + h, n)
            if not (abs(a - b) <= z * math.sqrt(err2(q, w) + err2(q, L - w))
                    and abs(c - d) <= z * math.sqrt(err2(q, h) + err2(q, L - h))):
                ok, why = False, "drift"
                break
            if strict:
                t = np.arange(s, n, dtype=float)
                y = x[s:n]
                mm = np.isfinite(y)
                slope = np.polyfit(t[mm], y[mm], 1)[0]
                if abs(slope) * L > z * math.sqrt(12 * lrv[q] / L):
                    ok, why = False, "trend"
                    break
        if ok:
            if strict and L < min_taus * st["tau"]:
                st["reason"] = "steady part of %d samples < %g tau (tau %.1f samples)" % (L, min_taus, st["tau"])
                return st
            st["reached"] = True
            st["start"] = s
            return st
        st["reason"] = why
    return st
