"""Sleeper-passing harmonics of the rail under one wheel moving with a constant 70 kN force, from
the Green's engine (ExpTailConvolution) with the kernels tabulated at n_xi positions per bay
(0: every lattice point): acceleration amplitude (m/s^2) of the harmonics k x V/d (22.2 Hz on the
metro track) of the displacement under the wheel over one bay (issue 16; docs/kinks.md).

    .venv/bin/python bench/under_wheel_harmonics.py --window 0 16 0     # 16 uniform, every lattice point
    .venv/bin/python bench/under_wheel_harmonics.py 16                  # the default tabulation
"""
import sys

import numpy as np

from curvedrail.greens import ExpTailConvolution, greens_table
from curvedrail.models.track_model import rail_defaults, track_from_parameters


def harmonics(n_xi, window=None, F=70e3):
    p = rail_defaults(1)
    track = track_from_parameters(p)
    g = greens_table(track, p["speed"], [0.0], p["solver.dt"], p["solver.tol"], p["solver.memory"],
                     n_xi if n_xi > 0 else 10**6, support_window_s=window)
    conv = ExpTailConvolution(g, [F])
    u = np.array([conv.step(np.array([F]))[0] for _ in range(2 * g.M)])[g.M:]    # the second bay
    U = 2.0 * np.abs(np.fft.rfft(u - u.mean())) / g.M
    f = np.arange(len(U)) * p["speed"] / p["track.spacing"]
    return g.info["n_xi"], f, U * (2 * np.pi * f) ** 2


def main(args):
    window = None
    if "--window" in args:
        i = args.index("--window")
        window = float(args[i + 1])
        args = args[:i] + args[i + 2:]
    for n in args or [16, 0]:
        n_xi, f, a = harmonics(int(n), window)
        ks = np.r_[1, 5, 9, 13, 17, 25, 33, 41, 49, 57]
        print(f"n_xi {n_xi:3d}: " + "  ".join(f"{f[k]:5.0f} Hz {a[k]:.3f}" for k in ks))


if __name__ == "__main__":
    main(sys.argv[1:])
