"""Compiled (numba) kernel of ContactTrack._solve; see curvedrail.kernels.

Self-contained on purpose (math, numpy, numba only): curvedrail.kernels imports it from a copy in
the user cache named by its content. The numpy implementation in curvedrail.models.contact_track is the
reference (the same iteration; tests/cosim/test_contact_form.py compares them).
"""
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def hertz_solve(base, c, off, cross, d, iG15, tol2, max_iter, F):
    """delta with delta = base - C0 F(delta) / 2, F = (max(delta, 0))^(3/2) iG15 per wheel, C0 =
    diag(c) + off (off used if ``cross``): quasi-Newton on the own compliances c, from the start
    values in d (overwritten with the solution; F receives the forces). Returns the iterations
    made, or -1 if not converged within max_iter."""
    n = d.shape[0]
    R = np.empty(n)
    s = np.empty(n)
    for it in range(max_iter):
        for i in range(n):
            dp = d[i] if d[i] > 0.0 else 0.0
            s[i] = math.sqrt(dp)
            F[i] = dp * s[i] * iG15[i]
        rr = 0.0
        for i in range(n):
            r = d[i] - base[i] + 0.5 * c[i] * F[i]
            if cross:
                acc = 0.0
                for j in range(n):
                    acc += off[i, j] * F[j]
                r += 0.5 * acc
            R[i] = r
            rr += r * r
        if rr <= tol2:
            return it
        for i in range(n):
            d[i] -= R[i] / (1.0 + 0.75 * c[i] * s[i] * iG15[i])
    return -1


def warm_up():
    """Compile hertz_solve for ContactTrack's argument types on one wheel."""
    one = np.ones(1)
    hertz_solve(1e-4 * one, 1e-9 * one, np.zeros((1, 1)), False, 1e-4 * one, 1e12 * one, 1e-30, 60, np.zeros(1))
