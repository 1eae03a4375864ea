"""Benchmark of the monolithic vehicle-track reference (curvedrail.models.monolithic).

The metro pass-by of the reference paper: 6 cars (T-M-T-M-M-T) at 50 km/h on the R = 400 m
direct-fixation track of the metro case (its rail loss factor 0.02 at 1 kHz included: the undamped
rail rings near its pinned-pinned frequency and loses contact), combined ISO 3095 limit rail roughness, Green's functions from
greens_table (default cache; the first run computes and caches them). Prints the real-time
factor (wall time / simulated time) split into the rail (Green's function convolution) and
the vehicle (vehicle integrator + implicit contact iteration).

    PYTHONPATH=fmu_src:cosim python bench/bench_monolithic.py [--duration S] [--dt S]

Default duration: the whole train passing a fixed point (train length / speed + 1 s).
"""
import argparse
import time

import numpy as np

from curvedrail.vehicle import roughness as rg
from curvedrail.greens import greens_table
from curvedrail.models.monolithic import MonolithicSolver
from curvedrail.vehicle import VehicleModel, metro_train


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="simulated time (s)")
    ap.add_argument("--dt", type=float, default=1e-4, help="target time step (s)")
    a = ap.parse_args(argv)
    V = 50.0 / 3.6
    from railcosim import cases

    model = VehicleModel(metro_train())
    track = cases.track_from(cases.load_case("metro_r400"))       # the metro case's damped rail
    s0 = model.wheel_positions(0.0)
    t0 = time.perf_counter()
    table = greens_table(track, V, s0, a.dt)
    t_table = time.perf_counter() - t0
    length = sum(c.car_length_m for c in model.train.cars)
    duration = a.duration if a.duration is not None else length / V + 1.0
    s, r = rg.generate_band_profile(rg.spectrum("iso3095_2013"), 200.0, 1e-3, np.random.default_rng(0))
    prof = rg.RoughnessProfile(s - 150.0, r, outside="periodic")
    t0 = time.perf_counter()
    sol = MonolithicSolver(model, table, roughness=prof)
    t_init = time.perf_counter() - t0
    n = int(round(duration / table.dt))
    t0 = time.perf_counter()
    out = sol.run(n)
    wall = time.perf_counter() - t0
    T = n * table.dt
    print(f"metro pass-by: {len(model.train.cars)} cars, {model.n_wheels} wheels, 50 km/h, "
          f"dt = {table.dt:.4g} s, memory {table.memory} steps, {table.info['pairs_kept']} wheel pairs")
    print(f"table {t_table:.2f} s (from {table.info.get('cache', 'no cache')}), "
          f"start (preload + equilibrium) {t_init:.2f} s")
    print(f"simulated {T:.3f} s in {wall:.2f} s: real-time factor {wall / T:.2f} "
          f"(rail {sol.time_rail_s / T:.2f}, vehicle+contact {sol.time_vehicle_s / T:.2f}, "
          f"other {(wall - sol.time_rail_s - sol.time_vehicle_s) / T:.2f})")
    print(f"per step: {wall / n * 1e6:.0f} us (rail {sol.time_rail_s / n * 1e6:.0f} us, vehicle "
          f"{sol.time_vehicle_s / n * 1e6:.0f} us); Newton evaluations per step "
          f"{out['iterations'].mean():.2f}")
    dyn = out["F_N"] - sol.F_static
    print(f"contact force: dynamic rms {np.sqrt(np.mean(dyn ** 2)):.0f} N, min {out['F_N'].min():.0f} N, "
          f"max {out['F_N'].max():.0f} N, contact lost {int(out['contact_lost'].any(axis=1).sum())} steps")


if __name__ == "__main__":
    main()
