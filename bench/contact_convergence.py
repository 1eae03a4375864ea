"""Convergence of the smooth-rail dynamic contact force in the kernels' positions per bay (n_xi)
and the time step, and the rail loss factor's effect (issue 16).

One metro car (4 wheels; the leading wheel's force on a smooth rail is the sleeper-passing
excitation of its own car, the other cars 19 m and more away add below 1e-3 of it through the
rail) on the metro track, coupled monolithically (curvedrail.models.monolithic.MonolithicSolver: the
rail's Green's kernels and the vehicle with Hertz contact in one implicit step). Dynamic force of
the leading wheel F - F_static over t in [t0, t0 + T]: rms total and in octave bands 16 Hz - 2 kHz.

    .venv/bin/python bench/contact_convergence.py --n-xi 16                    # the default tabulation
    .venv/bin/python bench/contact_convergence.py --n-xi 16 32 64 0 --window 0   # uniform; 0: every lattice point
    .venv/bin/python bench/contact_convergence.py --n-xi 16 --dt 5e-5
    .venv/bin/python bench/contact_convergence.py --n-xi 16 --loss 0.005
"""
import argparse
import time

import numpy as np

from curvedrail.greens import greens_table
from curvedrail.models.monolithic import MonolithicSolver
from curvedrail.models.track_model import rail_defaults, track_from_parameters
from curvedrail.vehicle import TrainParams, VehicleModel, metro_car

OCTAVES = 1000.0 * 2.0 ** np.arange(-6, 2)      # 15.6 Hz .. 2 kHz


def octave_rms(x, dt):
    """rms of x in octave bands centred on OCTAVES (edges x 2^(-1/2), 2^(1/2)), FFT band integration."""
    X = np.fft.rfft(x - x.mean())
    f = np.fft.rfftfreq(len(x), dt)
    p = 2.0 * np.abs(X) ** 2 / len(x) ** 2
    return np.array([np.sqrt(p[(f >= c / 2**0.5) & (f < c * 2**0.5)].sum()) for c in OCTAVES])


def run(n_xi, dt, loss, t0, T, window=None):
    p = rail_defaults(1)
    p["rail.loss_factor"] = loss
    track = track_from_parameters(p)
    model = VehicleModel(TrainParams(cars=(metro_car("T"),)))
    s0 = -12.0 - np.asarray(model.wheel_offsets_m)
    tic = time.perf_counter()
    g = greens_table(track, p["speed"], s0, dt, 1e-3, 0.3, n_xi if n_xi > 0 else 10**6, support_window_s=window)
    build = time.perf_counter() - tic
    sol = MonolithicSolver(model, g)
    n = int(round((t0 + T) / g.dt))
    tic = time.perf_counter()
    out = sol.run(n)
    t = out["t_s"]
    sel = t > t0
    dF = out["F_N"][sel, 0] - sol.F_static[0]
    return {"build_s": build, "run_s": time.perf_counter() - tic, "rms": float(dF.std()),
            "oct": octave_rms(dF, g.dt), "n_xi": g.info["n_xi"], "dt": g.dt,
            "cached": "computed" not in g.info}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-xi", type=int, nargs="+", default=[16])
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-4])
    ap.add_argument("--loss", type=float, nargs="+", default=[0.02])
    ap.add_argument("--t0", type=float, default=0.3)
    ap.add_argument("--T", type=float, default=1.2)
    ap.add_argument("--window", type=float, default=None,
                    help="support_window_s (s) of the kernels' tabulation; default the library's, 0: uniform only")
    a = ap.parse_args()
    print("n_xi      dt    loss  rms_N   " + "  ".join(f"{c:6.0f}" for c in OCTAVES) + "   (octave rms, N)  build_s run_s")
    for loss in a.loss:
        for dt in a.dt:
            for n_xi in a.n_xi:
                r = run(n_xi, dt, loss, a.t0, a.T, a.window)
                print(f"{r['n_xi']:4d}  {r['dt']:.1e}  {loss:5.3f}  {r['rms']:6.1f}  "
                      + "  ".join(f"{x:6.1f}" for x in r["oct"])
                      + f"   {r['build_s']:7.1f}{' (cache)' if r['cached'] else ''} {r['run_s']:5.1f}", flush=True)


if __name__ == "__main__":
    main()
