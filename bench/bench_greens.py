"""Benchmark: moving Green's functions of the metro track and the convolution engine.

Prints (issue 3 targets): the time to compute the Green's functions of the 6-car metro train at a
1e-4 s step (target < 10 s) and to load them from the cache (target < 1 s), and the cost of one
convolution step for 1, 4, 8 and 24 wheels (target < 50 µs for 24 wheels) with the rail FMU's
engine (ExpTailConvolution) and with the plain convolution of the whole memory (Convolution),
against a baseline measured in the same run: one numpy dot product of the plain convolution's
total length (its arithmetic floor). Track: the metro case as the rail FMU builds it (rail loss
factor 0.02, curvedrail.models.track_model.rail_defaults).

    python bench/bench_greens.py [--dt 1e-4]
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from curvedrail.greens import Convolution, ExpTailConvolution, compute_greens, greens_table
from curvedrail.models.track_model import rail_defaults, track_from_parameters
from curvedrail.vehicle import VehicleModel, metro_train


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    s_all = VehicleModel(metro_train()).wheel_positions(0.0)
    p = rail_defaults(len(s_all), s_all)
    track, V = track_from_parameters(p), p["speed"]
    with tempfile.TemporaryDirectory() as cache:
        t = time.perf_counter()
        table = greens_table(track, V, s_all, args.dt, tol=1e-3, memory_s=0.3, cache=cache)
        t_compute = time.perf_counter() - t
        t = time.perf_counter()
        greens_table(track, V, s_all, args.dt, tol=1e-3, memory_s=0.3, cache=cache)
        t_load = time.perf_counter() - t
    print(f"Green's functions, 24 wheels, dt = {table.dt:g} s: computed in {t_compute:.2f} s, "
          f"loaded from cache in {t_load:.3f} s; memory {table.info['memory_s']:.3g} s "
          f"({table.memory} steps), {table.info['pairs_kept']} wheel pairs kept")
    def per_step(engine, F):
        t = time.perf_counter()
        for _ in range(args.steps):
            engine.step(F)
        return (time.perf_counter() - t) / args.steps * 1e6

    for n in (1, 4, 8, 24):
        tab = table if n == 24 else compute_greens(track, V, s_all[:n], args.dt, tol=1e-3, memory_s=0.3)
        F = np.full(n, 7e4)
        fast = ExpTailConvolution(tab, initial_forces=F)
        us_fast = per_step(fast, F)
        us_plain = per_step(Convolution(tab, initial_forces=F), F)
        length = tab.info["pairs_kept"] * tab.memory
        a, b = np.random.rand(length), np.random.rand(length)
        t = time.perf_counter()
        for _ in range(args.steps):
            a.dot(b)
        base = (time.perf_counter() - t) / args.steps * 1e6
        fit = fast.fit
        print(f"{n:3d} wheels ({tab.info['pairs_kept']} pairs x {tab.memory} lags): ExpTail {us_fast:7.1f} µs per step "
              f"(exact {fit.get('fine_steps', tab.memory)} lags + {fit.get('poles', 0)} poles, fit error "
              f"{fit.get('max_error_rel', 0):.1e}); plain {us_plain:7.1f} µs; one dot product of the plain length "
              f"{base:6.1f} µs (plain/dot {us_plain / base:4.1f})")


if __name__ == "__main__":
    main()
