"""Benchmark: receptance of the full 3D cell (both planes) against the vertical one, same run.

4000 frequencies from 1 Hz to 5 kHz on the metro track (R = 400 m), loads above a support and
at mid-span, the response at mid-span: the 3D solver (curvedrail.track.periodic3d.PeriodicTrack3D,
14 states, the whole 3 x 3 receptance matrix of vertical force / lateral force at the head /
torque against vertical / lateral head displacement / twist) and the existing vertical one
(curvedrail.track.periodic.PeriodicTrack, 8 states, the vertical point/transfer receptance). Each
timing is the best of --repeat runs (other processes share the cores). Target (issue 18): the
3D cell at >= 5 000 frequencies per second.

    python bench/bench_lateral.py [--n 4000] [--repeat 3]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from curvedrail.track.lateral import metro_3d
from curvedrail.track.periodic import PeriodicTrack
from curvedrail.track.periodic3d import PeriodicTrack3D


def vertical(track, f, xis, x):
    pt = PeriodicTrack(track, f)
    return [pt.receptance([x], xi) for xi in xis]


def full3d(track3d, f, xis, x):
    pt = PeriodicTrack3D(track3d, f)
    return [pt.receptance_matrix([x], xi) for xi in xis]


def best(fn, repeat, *args):
    t_best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn(*args)
        t_best = min(t_best, time.perf_counter() - t)
    return t_best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    t3 = metro_3d(400.0)
    f = np.geomspace(1.0, 5000.0, args.n)
    d = t3.track.spacing
    xis, x = [0.0, 0.5 * d], 0.5 * d
    full3d(t3, f[:50], xis, x)                       # warm-up (imports, thread pool)
    t_v = best(vertical, args.repeat, t3.track, f, xis, x)
    t_3 = best(full3d, args.repeat, t3, f, xis, x)
    print(f"vertical (8 states, 1 receptance):        {args.n / t_v:9.0f} frequencies/s  ({t_v:.3f} s)")
    print(f"3D cell (14 states, 3x3 receptance matrix): {args.n / t_3:9.0f} frequencies/s  ({t_3:.3f} s)")
    print(f"ratio 3D / vertical (time): {t_3 / t_v:.2f}; target >= 5000 frequencies/s: "
          f"{'met' if args.n / t_3 >= 5000 else 'NOT met'}")


if __name__ == "__main__":
    main()
