"""Compiled (numba) kernel of ContactIntegrator.substep_with_rail; see curvedrail.kernels.

Self-contained on purpose (math, numpy, numba only): curvedrail.kernels imports it from a copy in
the user cache named by its content, so that numba's on-disk cache survives across processes
and FMU extractions. The numpy implementation in curvedrail.vehicle is the reference: the
arithmetic is the same, only the order of the sums differs (tests/core/test_vehicle.py compares them).
"""
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, fastmath=True)
def _dot(a, b, n):
    """a[:n] · b[:n] (contiguous: vectorised)."""
    acc = 0.0
    for q in range(n):
        acc += a[q] * b[q]
    return acc


@njit(cache=True, nogil=True)
def substep_with_rail(tau, x0, F0, e0, r1, u_free, C, wd, iG, c15, k0, c, dD, c_w, dBe, dBt, dMk,
                      rows, nr, whl, nwb, cols, nc, Bb, Gb, BWb, WW, tol2, w, x_out, F_out):
    """One substep against the rail's interface model (the algorithm of
    ContactIntegrator.substep_with_rail, written out per wheel). Writes the new state into
    x_out and the end forces into F_out and returns the Newton corrections made, or -1 if the
    iteration failed or a wheel is out of contact at the end (the outputs are then garbage and
    the caller keeps its state). ``w``: work vector of length 2n + 4 nw.

    Block layout (ContactIntegrator._prepare_rail_rows): the cars couple only through the rail,
    so the discretisation is block diagonal. Block b has the states rows[b, :nr[b]], the wheels
    whl[b, :nwb[b]] and the inputs w[cols[b, :nc[b]]]; Bb[b], Gb[b], BWb[b] are its parts of
    big, Gg1 and the wheel rows big_w, WW[:, b] its parts of Be, Bt, D and I + D diag(k0)
    (dense, zero-padded); dBe, dBt, dMk, dD are the diagonals of those, c and c_w the constants."""
    n2 = x0.shape[0]
    nw = F0.shape[0]
    n = n2 // 2
    nb = rows.shape[0]
    g0 = np.empty(nw)
    kap = np.empty(nw)
    a = np.empty(nw)
    b = np.empty(nw)
    F1 = np.empty(nw)
    for i in range(nw):
        d0 = x0[wd[i]] + e0[i]
        dp0 = max(d0, 0.0) * iG[i]
        s0 = math.sqrt(dp0)
        g0[i] = dp0 * s0 - k0[i] * d0
        kap[i] = c15[i] * s0 - k0[i]
        a[i] = r1[i] - u_free[i] - 0.5 * C[i] * F0[i]
        b[i] = 0.5 * C[i]
        rate = c15[i] * s0
        F1[i] = (F0[i] + rate * (tau * x0[n + wd[i]] + a[i] - e0[i])) / (1.0 + rate * b[i])
    for j in range(n2):
        w[j] = x0[j]
    for i in range(nw):
        w[n2 + i] = e0[i]
        w[n2 + nw + i] = g0[i]
        w[n2 + 2 * nw + i] = kap[i] * (tau * x0[n + wd[i]] - e0[i])
        w[n2 + 3 * nw + i] = 0.0
    # delta* = xa + Lw e1, Lw = Be + Bt diag(kap); predictor with Lt = Lw + D diag(kap)
    e_pred = np.empty(nw)
    q0 = np.empty(nw)
    for j in range(nw):
        e_pred[j] = a[j] - b[j] * F1[j]
        q0[j] = g0[j] + w[n2 + 2 * nw + j]
    delta = np.empty(nw)
    rhs = np.empty(nw)
    mw = WW.shape[2]
    M2 = np.empty((nb, mw, mw))
    wb = np.empty(cols.shape[1])
    for blk in range(nb):
        for q in range(nc[blk]):
            wb[q] = w[cols[blk, q]]
        m = nwb[blk]
        for li in range(m):
            i = whl[blk, li]
            xa = _dot(BWb[blk, li], wb, nc[blk]) + c_w[i]
            acc_d = xa
            acc_r = xa
            for lj in range(m):
                j = whl[blk, lj]
                Dij = WW[2, blk, li, lj]
                lw = WW[0, blk, li, lj] + WW[1, blk, li, lj] * kap[j]
                acc_d += (lw + Dij * kap[j]) * e_pred[j] + Dij * q0[j]
                acc_r += lw * a[j]
                M2[blk, li, lj] = lw * b[j] - Dij
            delta[i] = acc_d
            rhs[i] = acc_r
    jm = np.empty(nw)
    jf = np.empty(nw)
    for i in range(nw):
        jm[i] = dMk[i]
        jf[i] = ((dBe[i] + dBt[i] * kap[i]) * b[i] - dD[i]) * c15[i]
    F = F_out
    s = np.empty(nw)
    phi = np.empty(nw)
    it = 0
    converged = False
    while it < 50:
        for i in range(nw):
            dp = max(delta[i], 0.0) * iG[i]
            s[i] = math.sqrt(dp)
            F[i] = dp * s[i]
        norm2 = 0.0
        for blk in range(nb):
            m = nwb[blk]
            for li in range(m):
                i = whl[blk, li]
                acc = -rhs[i]
                for lj in range(m):
                    j = whl[blk, lj]
                    acc += WW[3, blk, li, lj] * delta[j] + M2[blk, li, lj] * F[j]
                phi[i] = acc
                norm2 += acc * acc
        if norm2 <= tol2:
            converged = True
            break
        for i in range(nw):
            delta[i] -= phi[i] / (jm[i] + jf[i] * s[i])
        it += 1
    if not converged:
        return -1
    for i in range(nw):
        if delta[i] <= 0.0:
            return -1
    g = np.empty(nw)
    for i in range(nw):
        e1 = a[i] - b[i] * F[i]
        g[i] = F[i] - k0[i] * delta[i]
        w[n2 + 2 * nw + i] = kap[i] * (tau * x0[n + wd[i]] + e1 - e0[i])
        w[n2 + 3 * nw + i] = e1
    gb = np.empty(mw)
    for blk in range(nb):
        for q in range(nc[blk]):
            wb[q] = w[cols[blk, q]]
        m = nwb[blk]
        for lj in range(m):
            gb[lj] = g[whl[blk, lj]]
        for r in range(nr[blk]):
            row = rows[blk, r]
            x_out[row] = _dot(Bb[blk, r], wb, nc[blk]) + _dot(Gb[blk, r], gb, m) + c[row]
    return it


@njit(cache=True, nogil=True)
def substeps_with_rail(tau, x0, F0, r, u0, uf_w, Cp, wd, iG, c15, k0, c, dD, c_w, dBe, dBt, dMk,
                       rows, nr, whl, nwb, cols, nc, Bb, Gb, BWb, WW, tol2, w, x_out, F_out, F_sub, iters):
    """K = uf_w.shape[1] substeps of :func:`substep_with_rail` against the rail's substep
    interface model (TrainModel.step_substeps), given wheel by wheel as the FMU lists hold it:
    substep m sees u_free = uf_w[i, m] + Σ_{j<m} G[m, j] F_sub[i, j], C = G[m, m], with
    G[m, j] = Cp[i, m (m + 1) / 2 + j], the rail at its start at the promised displacement
    (u0 for m = 0) and the roughness r[m] -> r[m + 1]. Writes the state and end forces after the
    substeps done into x_out, F_out, their mean forces into F_sub (nw, K), the Newton
    corrections into iters[0]; returns the substeps done (< K if one failed: the caller goes on
    from there)."""
    nw, K = uf_w.shape
    x = x0.copy()
    F = F0.copy()
    u = u0.copy()
    e0 = np.empty(nw)
    uf = np.empty(nw)
    C = np.empty(nw)
    x_new = np.empty(x0.shape[0])
    F_new = np.empty(nw)
    iters[0] = 0
    for m in range(K):
        row = m * (m + 1) // 2
        for i in range(nw):
            acc = uf_w[i, m]
            for j in range(m):
                acc += Cp[i, row + j] * F_sub[i, j]
            uf[i] = acc
            C[i] = Cp[i, row + m]
            e0[i] = r[m, i] - u[i]
        it = substep_with_rail(tau, x, F, e0, r[m + 1], uf, C, wd, iG, c15, k0, c, dD, c_w, dBe, dBt, dMk,
                               rows, nr, whl, nwb, cols, nc, Bb, Gb, BWb, WW, tol2, w, x_new, F_new)
        if it < 0:
            x_out[:] = x
            F_out[:] = F
            return m
        iters[0] += it
        for i in range(nw):
            F_sub[i, m] = 0.5 * (F[i] + F_new[i])
            u[i] = uf[i] + C[i] * F_sub[i, m]
            F[i] = F_new[i]
        x[:] = x_new
    x_out[:] = x
    F_out[:] = F
    return K


def warm_up():
    """Compile substep_with_rail for the argument types of ContactIntegrator (float64 C arrays,
    int64 wheel DOFs and block indices) on a one-wheel system, so that the first real substep
    does not wait."""
    one = np.ones(1)
    n2, nw = 2, 1
    i1 = np.ones(1, np.int64)
    substep_with_rail(1e-4, np.array([1e-4, 0.0]), 1e4 * one, 0.0 * one, 0.0 * one, 0.0 * one, 1e-10 * one,
                      np.zeros(1, np.int64), 1e-3 * one, 1e-3 * one, 1e8 * one, np.zeros(n2), 0.0 * one, 0.0 * one,
                      one.copy(), 0.0 * one, one.copy(), np.array([[0, 1]], np.int64), 2 * i1,
                      np.zeros((1, 1), np.int64), i1, np.zeros((1, 6), np.int64), 6 * i1, np.zeros((1, 2, 6)),
                      np.zeros((1, 2, 1)), np.zeros((1, 1, 6)), np.ones((4, 1, 1, 1)), 1e-30, np.zeros(n2 + 4 * nw),
                      np.zeros(n2), np.zeros(nw))
