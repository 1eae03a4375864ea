"""Benchmark: periodic-track receptance, 4000 frequencies from 1 Hz to 5 kHz, two load positions.

Prints frequencies per second of the vectorized solver (curvedrail.track.periodic.PeriodicTrack) and the
ratio against a straightforward per-frequency loop measured in the same run (one scipy.linalg.expm
and one eigen-decomposition per frequency in plain Python). Targets (issue 2): >= 10 000 frequencies
per second, >= 10 x the plain loop.

    python bench/bench_receptance.py [--n 4000]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg

from curvedrail import PeriodicTrack, metro_direct_fixation
from curvedrail.track.field import field_matrix, layout_for, load_jump, point_support_matrix, state_scale


def plain_loop(track, f, load_positions, x):
    """Reference implementation: one frequency at a time, the receptance at x for each load."""
    rail, d = track.rail, track.spacing
    lay = layout_for(rail)
    D = state_scale(rail, d)
    h = lay.half
    out = np.zeros((len(load_positions), len(f)), dtype=complex)
    for k, fk in enumerate(f):
        w = 2 * np.pi * fk
        A = field_matrix(rail, track.curvature, w, scale_length=d)
        P = point_support_matrix(lay, track.support.vertical_stiffness(w), track.support.roll_stiffness(w), D)
        lam, V = np.linalg.eig(P @ scipy.linalg.expm(A * d))
        order = np.argsort(np.abs(lam))
        VR, VL = V[:, order[:h]], V[:, order[h:]]
        for j, xi in enumerate(load_positions):
            c = np.linalg.solve(scipy.linalg.expm(A * xi) @ np.hstack([VR, -VL]), load_jump(lay, 1.0, 0.0, D))
            S = scipy.linalg.expm(A * x) @ (VR @ c[:h] if x >= xi else VL @ c[h:])  # x, xi in cell 0
            out[j, k] = S[lay.w] * D[lay.w]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000)
    args = ap.parse_args()
    track = metro_direct_fixation()
    f = np.geomspace(1.0, 5000.0, args.n)
    xis = [0.0, 0.3125]
    x = 0.3125

    t = time.perf_counter()
    ref = plain_loop(track, f, xis, x)
    t_loop = time.perf_counter() - t

    t = time.perf_counter()
    pt = PeriodicTrack(track, f)
    H = np.stack([pt.receptance([x], xi)[:, 0] for xi in xis])
    t_vec = time.perf_counter() - t

    err = np.max(np.abs(H - ref) / np.abs(ref))
    print(f"frequencies: {args.n}, load positions: {xis}, response at {x} m (metro_r400)")
    print(f"plain loop : {t_loop:8.3f} s  {args.n / t_loop:10.0f} frequencies/s")
    print(f"vectorized : {t_vec:8.3f} s  {args.n / t_vec:10.0f} frequencies/s")
    print(f"speed-up   : {t_loop / t_vec:8.1f} x   (max relative difference {err:.1e})")


if __name__ == "__main__":
    main()
