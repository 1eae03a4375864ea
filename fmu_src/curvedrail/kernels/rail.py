"""Compiled (numba) kernels of the rail engine's steps; see curvedrail.kernels.

Self-contained on purpose (numpy, numba only): curvedrail.kernels imports it from a copy in the user
cache named by its content, so that numba's on-disk cache survives across processes and FMU
extractions. The numpy code in curvedrail.greens (ExpTailConvolution.step, Observer.step) and
curvedrail.models.track_model (TrackUnderTrain.interface, interface_ahead) is the reference: the
arithmetic is the same, only the order of the sums differs
(tests/fmu/test_rail_fmu.py::test_compiled_rail_steps_equal_the_numpy_code compares them). Each
receiver's rows are summed into a local array in one contiguous loop and added to the ring
buffer once: 1.6 times faster than adding them element by element into the buffer.
"""
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def exp_tail_step(F, slot_src, rows, hot, fine, zero_row, buf, h, Y, Y_out, z, tail, u):
    """One step of ExpTailConvolution: the forces F (N) enter the exact part ``buf`` (columns
    h .. h + fine − 1) and, with ``tail``, the exponential state Y (Y ← z Y + β F + Y_out, then
    Y_out ← −β z^mem F: the row of the step ``mem`` steps back, overwritten for ``mem`` steps
    ahead). Writes the displacement at the end of the step into u and returns the new head."""
    return exp_tail_receivers(F, slot_src, rows, hot, fine, zero_row, buf, h, Y, Y_out, z, tail, u, 0, rows.shape[0])


@njit(cache=True, nogil=True)
def exp_tail_receivers(F, slot_src, rows, hot, fine, zero_row, buf, h, Y, Y_out, z, tail, u, i0, i1):
    """exp_tail_step for the receivers i0 .. i1 − 1 only (the others' rows of buf, Y, Y_out and
    u are left as they are); returns the new head."""
    S = rows.shape[1]
    P = z.shape[0]
    width = hot.shape[1] if tail else fine
    acc = np.empty(hot.shape[1])        # Σ_s F_s row_s: [exact part | β F | −β z^mem F as (re, im) pairs]
    for i in range(i0, i1):
        acc[:width] = 0.0
        for s in range(S):
            r = rows[i, s]
            if r == zero_row:
                continue
            Fs = F[slot_src[i, s]]
            row = hot[r]
            for j in range(width):      # one contiguous loop over the row
                acc[j] += Fs * row[j]
        for m in range(fine):
            buf[i, h + m] += acc[m]
        ui = buf[i, h]
        if tail:
            for p in range(P):
                y = Y[i, p] * z[p] + complex(acc[fine + 2 * p], acc[fine + 2 * p + 1]) + Y_out[i, p]
                Y[i, p] = y
                Y_out[i, p] = complex(acc[fine + 2 * P + 2 * p], acc[fine + 2 * P + 2 * p + 1])
                ui += y.real
        u[i] = ui
    if h + 1 == fine:                   # shift the exact part back to column 0
        for i in range(i0, i1):
            for m in range(fine):
                buf[i, m] = buf[i, fine + m]
                buf[i, fine + m] = 0.0
        return 0
    return h + 1


@njit(cache=True, nogil=True)
def conv_sequence(F_w, slot_src, rows_all, k, hot, fine, zero_row, buf, h, Y, Y_out, z, tail, i0, i1, u_seq):
    """K = F_w.shape[1] steps of exp_tail_receivers (receivers i0 .. i1 − 1): source s's force
    F_w[s, j] over step j, the convolution's steps k .. k + K − 1 (rows_all: table rows by step
    mod M; Y_out by step mod mem); u after each step into u_seq[j] (K, n); returns the new head."""
    n, K = F_w.shape
    M = rows_all.shape[0]
    mem = Y_out.shape[0]
    F = np.empty(n)
    for j in range(K):
        for i in range(n):
            F[i] = F_w[i, j]
        kk = k + j
        h = exp_tail_receivers(F, slot_src, rows_all[kk % M], hot, fine, zero_row, buf, h, Y, Y_out[kk % mem], z,
                               tail, u_seq[j], i0, i1)
    return h


@njit(cache=True, nogil=True)
def spread_abs(y, b):
    """∫ p(ξ) |y + ξ| dξ for the normalised semi-ellipse p(ξ) = (2/(π b)) √(1 − ξ²/b²), |ξ| < b
    (a contact patch's pressure; b in the unit of y): |y| for |y| >= b or b = 0, else
    y − (4/π)(y A + b B) with s = y/b, A = (π/2 − s√(1 − s²) − asin s)/2, B = −(1 − s²)^(3/2)/3
    (4 b/(3π) at y = 0). greens.kink_weights' spread kink."""
    ay = abs(y)
    if ay >= b:
        return ay
    s = y / b
    q = math.sqrt(1.0 - s * s)
    return y - (4.0 / math.pi) * (y * 0.5 * (0.5 * math.pi - s * q - math.asin(s)) - b * q * q * q / 3.0)


@njit(cache=True, nogil=True)
def observer_step(x0, order, F, c, lo, hi, K, buf, h, xk, Jk, bk):
    """One step of Observer: the wheels lo..hi−1 (sorted by table coordinate x0, at x0 − c this
    step) add their Catmull–Rom blend of the kernel rows K, plus the part of every kink (table
    coordinates xk, sorted; slope jumps Jk) that the blend misses (greens.kink_weights), to the
    future displacement ``buf`` (columns h .. h + mem − 1); bk: the contact patch's half-length
    in table units (0: a point load; at most 1), over which each kink is spread (spread_abs).
    Returns the displacement at the end of the step (column h)."""
    mem = K.shape[1]
    acc = np.zeros(mem)                 # the wheels' sum, added to buf once (a local array: vectorised)
    for j in range(lo, hi):
        x = x0[j] - c
        i = int(x)
        t = x - i
        f = 0.5 * F[order[j]]
        w0 = f * ((2.0 - t) * t - 1.0) * t
        w1 = f * ((3.0 * t - 5.0) * t * t + 2.0)
        w2 = f * ((4.0 - 3.0 * t) * t + 1.0) * t
        w3 = f * (t - 1.0) * t * t
        r0, r1, r2, r3 = K[i - 1], K[i], K[i + 1], K[i + 2]
        for m in range(mem):
            acc[m] += w0 * r0[m] + w1 * r1[m] + w2 * r2[m] + w3 * r3[m]
        k1 = np.searchsorted(xk, i + 2.0, side="left")
        for k in range(np.searchsorted(xk, i - 1.0, side="right"), k1):
            a = xk[k]                    # (F/2)(|x − a| − CR[|· − a|](x)), in table units (× dr in Jk)
            e = f * (spread_abs(x - a, bk) - (0.5 * ((2.0 - t) * t - 1.0) * t * abs(i - 1.0 - a)
                                   + 0.5 * ((3.0 * t - 5.0) * t * t + 2.0) * abs(i - a)
                                   + 0.5 * ((4.0 - 3.0 * t) * t + 1.0) * t * abs(i + 1.0 - a)
                                   + 0.5 * (t - 1.0) * t * t * abs(i + 2.0 - a)))
            Jrow = Jk[k]
            for m in range(mem):
                acc[m] += e * Jrow[m]
    for m in range(mem):
        buf[h + m] += acc[m]
    return buf[h]


@njit(cache=True, nogil=True)
def interface_one_step(F_last, slot_src, rows, K0, self_slot, buf, h, Y, Y_out, z, tail, u_free, C):
    """TrackUnderTrain.interface for a step of one internal step: the free displacement at its end
    (exact part, column h, plus the exponential state advanced once without new force) plus the
    other wheels' lag-0 kernels times F_last, into u_free; the own lag-0 kernel into C."""
    n, S = rows.shape
    P = z.shape[0]
    for i in range(n):
        ui = buf[i, h]
        if tail:
            for p in range(P):
                ui += (Y[i, p] * z[p] + Y_out[i, p]).real
        ci = 0.0
        for s in range(S):
            kv = K0[rows[i, s]]
            if s == self_slot[i]:
                ci = kv
            else:
                ui += kv * F_last[slot_src[i, s]]
        u_free[i] = ui
        C[i] = ci


@njit(cache=True, nogil=True)
def interface_two_steps(F_last, slot_src, rows_a, rows_b, K01, self_slot, buf, h, Y, Y_out_a, Y_out_b, z, tail,
                        u_free2, C_lag1, C2):
    """TrackUnderTrain.interface_ahead: the free displacement at the end of the step after next
    (exact part column h + 1, the exponential state advanced twice without new force) plus the
    other wheels' kernels (lag 1 of the next step's rows_a, lag 0 of the following step's rows_b)
    times F_last, into u_free2; the own lag-1 and lag-0 kernels into C_lag1 and C2. K01: the
    kernels' first two lags per table row."""
    n, S = rows_a.shape
    P = z.shape[0]
    for i in range(n):
        ui = buf[i, h + 1]
        if tail:
            for p in range(P):
                ui += ((Y[i, p] * z[p] + Y_out_a[i, p]) * z[p] + Y_out_b[i, p]).real
        for s in range(S):
            k1 = K01[rows_a[i, s], 1]
            k0 = K01[rows_b[i, s], 0]
            if s == self_slot[i]:
                C_lag1[i] = k1
                C2[i] = k0
            else:
                ui += (k1 + k0) * F_last[slot_src[i, s]]
        u_free2[i] = ui


@njit(cache=True, nogil=True)
def free_response(i, L, k, buf, h, Y, Y_out, z, tail, out):
    """Receiver i's displacement after each of the next L steps due to the forces already
    applied (exact part columns h .. h + L − 1, the exponential state advanced without new
    force) into out[:L]; k: the steps done."""
    P = z.shape[0]
    mem = Y_out.shape[0]
    Yi = np.empty(P, dtype=np.complex128)
    for p in range(P):
        Yi[p] = Y[i, p]
    for m in range(L):
        ui = buf[i, h + m]
        if tail:
            yo = (k + m) % mem
            for p in range(P):
                Yi[p] = Yi[p] * z[p] + Y_out[yo, i, p]
                ui += Yi[p].real
        out[m] = ui


@njit(cache=True, nogil=True)
def interface_substeps(F_last, slot_src, rows, k, Kfine, self_slot, buf, h, Y, Y_out, z, tail, u_free, G):
    """TrackUnderTrain.interface_substeps for L = len(u_free) steps: the free displacement after
    each (exact part columns h .. h + L - 1, the exponential state advanced without new force)
    plus the other wheels' kernels of the steps' rows times F_last, into u_free (L, n); the own
    kernels into G[m, j, i] (m >= j; G comes zeroed). rows: the table rows of every slot by step
    mod M; k: the steps done."""
    L, n = u_free.shape
    M, _, S = rows.shape
    col = np.empty(L)
    for i in range(n):
        free_response(i, L, k, buf, h, Y, Y_out, z, tail, col)
        for m in range(L):
            u_free[m, i] = col[m]
        for j in range(L):
            q = (k + j) % M
            for s in range(S):
                row = rows[q, i, s]
                if s == self_slot[i]:
                    for m in range(j, L):
                        G[m, j, i] = Kfine[row, m - j]
                else:
                    Fs = F_last[slot_src[i, s]]
                    for m in range(j, L):
                        u_free[m, i] += Kfine[row, m - j] * Fs


@njit(cache=True, nogil=True)
def free_after(L, k, buf, h, Y, Y_out, z, tail, out):
    """free_response of every receiver for the next L steps into out (n, L)."""
    for i in range(out.shape[0]):
        free_response(i, L, k, buf, h, Y, Y_out, z, tail, out[i])


@njit(cache=True, nogil=True)
def interface_after(F_w, slot_src, rows, k, Kfine, self_slot, buf, h, Y, Y_out, z, tail, u_end, u_free, Cp):
    """TrackUnderTrain.interface_after for the forces F_w[i, j] (wheel i, j-th of the coming K
    steps): the displacement after them into u_end (n), and the substep model of the K steps
    after those (as interface_substeps, the others' forces held at F_w[:, K - 1]) wheel by wheel:
    u_free[i, m] (n, K) and the own kernels packed by rows, Cp[i, m (m + 1) / 2 + j] for j <= m
    (n, K (K + 1) / 2). Requires 2 K <= the exact part."""
    n, K = F_w.shape
    free = np.empty((n, 2 * K))
    free_after(2 * K, k, buf, h, Y, Y_out, z, tail, free)
    interface_after_from(F_w, free, slot_src, rows, k, Kfine, self_slot, u_end, u_free, Cp)


@njit(cache=True, nogil=True)
def interface_after_from(F_w, free, slot_src, rows, k, Kfine, self_slot, u_end, u_free, Cp):
    """interface_after with the free response of the next 2 K steps given (free, (n, 2 K), from
    free_after): only the forces' part is evaluated here."""
    n, K = F_w.shape
    L = 2 * K
    M, _, S = rows.shape
    tmp = np.empty(L)
    for i in range(n):
        for m in range(L):
            tmp[m] = free[i, m]
        for j in range(K):                       # the coming step: every wheel's given forces
            q = (k + j) % M
            for s in range(S):
                row = rows[q, i, s]
                Fs = F_w[slot_src[i, s], j]
                for m in range(j, L):
                    tmp[m] += Kfine[row, m - j] * Fs
        for j in range(K, L):                    # the step after: own kernels, the others held
            q = (k + j) % M
            for s in range(S):
                row = rows[q, i, s]
                if s == self_slot[i]:
                    for m in range(j, L):
                        mm = m - K
                        Cp[i, mm * (mm + 1) // 2 + j - K] = Kfine[row, m - j]
                else:
                    Fs = F_w[slot_src[i, s], K - 1]
                    for m in range(j, L):
                        tmp[m] += Kfine[row, m - j] * Fs
        u_end[i] = tmp[K - 1]
        for m in range(K):
            u_free[i, m] = tmp[K + m]


@njit(cache=True, nogil=True)
def observer_sequence(F_w, x0, order, dxdk, obs_k, xmax, Kobs, obs_buf, obs_h, obs_u, xk, Jk, bk):
    """K = F_w.shape[1] steps of the observer (observer_step), wheel i's force F_w[i, j] over step
    j, its steps obs_k .. (the wheels lo .. hi − 1 of its sorted table coordinates x0 − c inside
    [2, xmax]: bisection as Observer.step; kinks xk, Jk, patch bk); its displacement after each
    into obs_u (K); returns the head of its buffer."""
    n, K = F_w.shape
    omem = Kobs.shape[1]
    F = np.empty(n)
    for j in range(K):
        for i in range(n):
            F[i] = F_w[i, j]
        c = dxdk * (obs_k + j + 0.5)
        lo = np.searchsorted(x0, 2.0 + c, side="left")
        hi = np.searchsorted(x0, xmax + c, side="right")
        obs_u[j] = observer_step(x0, order, F, c, lo, hi, Kobs, obs_buf, obs_h, xk, Jk, bk) if hi > lo else obs_buf[obs_h]
        obs_h += 1
        if obs_h == omem:               # shift the future back to column 0
            for m in range(omem):
                obs_buf[m] = obs_buf[omem + m]
                obs_buf[omem + m] = 0.0
            obs_h = 0
    return obs_h


@njit(cache=True, nogil=True)
def step_sequence(F_w, slot_src, rows_all, k, hot, fine, zero_row, buf, h, Y, Y_out, z, tail, i0, i1,
                  x0, order, dxdk, obs_k, xmax, Kobs, obs_buf, obs_h, u_seq, obs_u, heads, xk, Jk, bk):
    """TrackUnderTrain.step_sequence's compiled part: conv_sequence of the receivers i0 .. i1 − 1
    and observer_sequence of the first x0.size rows of F_w (the vertical forces) in one call;
    the heads of the exact part and of the observer's buffer into heads (2)."""
    heads[0] = conv_sequence(F_w, slot_src, rows_all, k, hot, fine, zero_row, buf, h, Y, Y_out, z, tail, i0, i1, u_seq)
    heads[1] = observer_sequence(F_w[:x0.shape[0]], x0, order, dxdk, obs_k, xmax, Kobs, obs_buf, obs_h, obs_u, xk, Jk,
                                 bk)


@njit(cache=True, nogil=True)
def history_push(F_w, H, p):
    """ForceHistory.push: the forces F_w[:, j] of K steps, newest last, into the doubled ring
    H (n, 2 mem) at decreasing positions; returns the newest's position p (H[:, p + m] is the
    force m steps before the newest, m < mem)."""
    n, K = F_w.shape
    mem = H.shape[1] // 2
    for j in range(K):
        p = p - 1 if p > 0 else mem - 1
        for i in range(n):
            x = F_w[i, j]
            H[i, p] = x
            H[i, p + mem] = x
    return p


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def gather(H, p, D, slot_src, slot_cls, offset, k, out):
    """GatherOutput.value: out[i] = Σ_s Σ_m D[c, (ℓ_j + k) mod M, m] H[j, p + m] over receiver
    i's slots (source j, class c; c < 0: unused), each sum over m one contiguous loop (its
    terms reassociated, so that it vectorises: the sum's rounding, 1e-16 relative, is all it
    changes)."""
    nr, S = slot_src.shape
    M, mem = D.shape[1], D.shape[2]
    for i in range(nr):
        acc = 0.0
        for s in range(S):
            c = slot_cls[i, s]
            if c < 0:
                continue
            j = slot_src[i, s]
            row = D[c, (offset[j] + k) % M]
            hist = H[j, p:p + mem]
            part = 0.0
            for m in range(mem):
                part += row[m] * hist[m]
            acc += part
        out[i] = acc


def warm_up():
    """Compile (or load from numba's cache) the kernels for the argument types the engine uses."""
    n, S, f, P = 2, 2, 3, 2
    hot = np.zeros((3, f + 4 * P))
    exp_tail_step(np.ones(n), np.zeros((n, S), dtype=np.int64), np.zeros((n, S), dtype=np.int64), hot, f, 2,
                  np.zeros((n, 2 * f)), 0, np.zeros((n, P), dtype=np.complex128),
                  np.zeros((n, P), dtype=np.complex128), np.zeros(P, dtype=np.complex128), True, np.zeros(n))
    interface_one_step(np.ones(n), np.zeros((n, S), dtype=np.int64), np.zeros((n, S), dtype=np.int64), np.zeros(3),
                       np.zeros(n, dtype=np.int64), np.zeros((n, 2 * f)), 0, np.zeros((n, P), dtype=np.complex128),
                       np.zeros((n, P), dtype=np.complex128), np.zeros(P, dtype=np.complex128), True, np.zeros(n),
                       np.zeros(n))
    interface_two_steps(np.ones(n), np.zeros((n, S), dtype=np.int64), np.zeros((n, S), dtype=np.int64),
                        np.zeros((n, S), dtype=np.int64), np.zeros((3, 2)), np.zeros(n, dtype=np.int64),
                        np.zeros((n, 2 * f)), 0, np.zeros((n, P), dtype=np.complex128),
                        np.zeros((n, P), dtype=np.complex128), np.zeros((n, P), dtype=np.complex128),
                        np.zeros(P, dtype=np.complex128), True, np.zeros(n), np.zeros(n), np.zeros(n))
    interface_substeps(np.ones(n), np.zeros((n, S), dtype=np.int64), np.zeros((3, n, S), dtype=np.int64), 0,
                       np.zeros((3, f)), np.zeros(n, dtype=np.int64), np.zeros((n, 2 * f)), 0,
                       np.zeros((n, P), dtype=np.complex128), np.zeros((4, n, P), dtype=np.complex128),
                       np.zeros(P, dtype=np.complex128), True, np.zeros((2, n)), np.zeros((2, 2, n)))
    interface_after(np.ones((n, 1)), np.zeros((n, S), dtype=np.int64), np.zeros((3, n, S), dtype=np.int64), 0,
                    np.zeros((3, f)), np.zeros(n, dtype=np.int64), np.zeros((n, 2 * f)), 0,
                    np.zeros((n, P), dtype=np.complex128), np.zeros((4, n, P), dtype=np.complex128),
                    np.zeros(P, dtype=np.complex128), True, np.zeros(n), np.zeros((n, 1)), np.zeros((n, 1)))
    free_after(2, 0, np.zeros((n, 2 * f)), 0, np.zeros((n, P), dtype=np.complex128),
               np.zeros((4, n, P), dtype=np.complex128), np.zeros(P, dtype=np.complex128), True, np.zeros((n, 2)))
    step_sequence(np.ones((n, 2)), np.zeros((n, S), dtype=np.int64), np.zeros((3, n, S), dtype=np.int64), 0, hot, f, 2,
                  np.zeros((n, 2 * f)), 0, np.zeros((n, P), dtype=np.complex128),
                  np.zeros((4, n, P), dtype=np.complex128), np.zeros(P, dtype=np.complex128), True, 0, n,
                  np.array([5.0, 6.0]), np.array([1, 0], dtype=np.int64), 0.5, 0, 7.0, np.zeros((10, 4)), np.zeros(8),
                  0, np.zeros((2, n)), np.zeros(2), np.zeros(2, dtype=np.int64), np.array([5.5]), np.zeros((1, 4)), 0.0)
    observer_step(np.array([5.0, 6.0]), np.array([1, 0], dtype=np.int64), np.ones(2), 0.5, 0, 2,
                  np.zeros((10, 4)), np.zeros(8), 0, np.array([5.5]), np.zeros((1, 4)), 0.0)
    conv_sequence(np.ones((n, 2)), np.zeros((n, S), dtype=np.int64), np.zeros((3, n, S), dtype=np.int64), 0, hot, f, 2,
                  np.zeros((n, 2 * f)), 0, np.zeros((n, P), dtype=np.complex128),
                  np.zeros((4, n, P), dtype=np.complex128), np.zeros(P, dtype=np.complex128), True, 0, n,
                  np.zeros((2, n)))
    observer_sequence(np.ones((n, 2)), np.array([5.0, 6.0]), np.array([1, 0], dtype=np.int64), 0.5, 0, 7.0,
                      np.zeros((10, 4)), np.zeros(8), 0, np.zeros(2), np.array([5.5]), np.zeros((1, 4)), 0.0)
    history_push(np.ones((n, 2)), np.zeros((n, 8)), 0)
    gather(np.zeros((n, 8)), 1, np.zeros((1, 3, 4)), np.zeros((n, S), dtype=np.int64),
           np.zeros((n, S), dtype=np.int64), np.zeros(n, dtype=np.int64), 5, np.zeros(n))
