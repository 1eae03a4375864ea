"""The rail engine with static wheel loads against the exact moving-load solution (issue 16).

Drives curvedrail.models.track_model.TrackUnderTrain (the rail FMU's engine, metro case defaults) with
constant forces equal to the static wheel loads over the pass-by and compares obs.u and the
1/3-octave bands of obs.a with curvedrail.track.moving.moving_load_response (f_max 10 kHz and the free
rail's shear waves above it up to f_tail 200 kHz: the images of the kink), sampled at the engine's times and passed through obs.a's second difference. Window: front wheel 10 m before
to last wheel 10 m after the observation point.

    .venv/bin/python bench/fidelity_bands.py --wheels train     # 24 wheels (about 2-3 min)
    .venv/bin/python bench/fidelity_bands.py --wheels one       # one wheel
    .venv/bin/python bench/fidelity_bands.py --wheels car --lateral 3440 --f-tail 0
        # the rail in both planes, a lateral force per wheel (N, outward): obs.uy and the bands of
        # obs.ay against the moving-load solution in both planes (lateral and vertical loads)
"""
import argparse
import time

import numpy as np

from curvedrail.track.moving import moving_load_response
from curvedrail.models.track_model import TrackUnderTrain
from railcosim import cases
from railcosim.fmus.build import rail_parameters_from_case
from railcosim.output.spectra import band_levels, third_octave_bands


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--wheels", choices=["one", "car", "train"], default="train")
    ap.add_argument("--f-ref", type=float, default=10000.0, help="reference f_max (Hz)")
    ap.add_argument("--f-tail", type=float, default=2e5, help="reference's shear-wave content up to (Hz); 0: none")
    ap.add_argument("--set", nargs="*", default=[], help="rail parameters name=value (e.g. rail.loss_factor=0.005)")
    ap.add_argument("--lateral", type=float, default=None, help="a lateral force per wheel (N): the rail in both planes")
    ap.add_argument("--vertical-scale", type=float, default=1.0, help="the static wheel loads times this (0: none)")
    a = ap.parse_args()
    case = cases.load_case("metro_r400")
    from curvedrail.vehicle import VehicleModel
    model = VehicleModel(cases.train_from(case))
    P, offs = model.static_wheel_loads(), np.asarray(model.wheel_offsets_m)
    n = {"one": 1, "car": 4, "train": len(P)}[a.wheels]
    P, offs = P[:n] * a.vertical_scale, offs[:n]
    V = case["train"]["speed_m_per_s"]
    x_obs = case["observation"]["position_m"]
    s_front = x_obs - 12.0
    if a.lateral is not None:
        case["fmu"] = {"lateral": True}
    p = rail_parameters_from_case(case, s_front - offs)
    if a.lateral is not None:
        p["lateral"] = 1
    for kv in a.set:
        k, val = kv.split("=")
        p[k] = float(val)
    t0 = time.perf_counter()
    tr = TrackUnderTrain(p, n)
    print(f"tables {time.perf_counter() - t0:.1f} s")
    dt = tr.dt
    steps = int(round((x_obs + 12.0 - (s_front - offs[-1])) / V / dt))
    if a.lateral is not None:
        tr.set_lateral_forces(np.full(n, a.lateral))
    tr.initialize(P)
    tr.step_sequence(np.tile(P, (steps, 1)))
    t = (np.arange(steps) + 1) * dt
    span = 2 * 21.875 + offs[-1]
    T = max(3.0, np.ceil(11.0 * span / V) / 10.0)
    t0 = time.perf_counter()
    if a.lateral is None:
        ref = moving_load_response(tr.track, V, x_obs, list(zip(offs, P)), f_max=a.f_ref, duration=T,
                                   f_tail=a.f_tail or None)
    else:       # the head's lateral motion: from the lateral forces, less (outward vs down) from the vertical
        kw = dict(f_max=a.f_ref, duration=T, response="lateral")
        ref = moving_load_response(tr.track3d, V, x_obs, [(o, a.lateral) for o in offs], load="lateral", **kw)
        ref_v = moving_load_response(tr.track3d, V, x_obs, list(zip(offs, P)), load="force", **kw)
        ref.response = ref.response - ref_v.response
    print(f"reference {time.perf_counter() - t0:.1f} s, window {T} s")
    t_ref = (ref.load_position_m - s_front) / V
    j = np.rint((t - t_ref[0]) / (t_ref[1] - t_ref[0])).astype(int)
    assert np.abs(t_ref[j] - t).max() < 1e-9
    u = ref.response[j]
    a_ref = np.full(steps, np.nan)
    a_ref[2:] = (u[2:] - 2 * u[1:-1] + u[:-2]) / dt**2
    t1, t2 = (x_obs - 10 - s_front) / V, (x_obs + 10 - (s_front - offs[-1])) / V
    sel = (t >= t1) & (t < t2)
    obs = tr.obs_seq[sel] if a.lateral is None else tr.obs_lateral_seq[sel]
    print(f"obs.u: max |error| / peak = {np.abs(obs[:, 0] - u[sel]).max() / np.abs(u[sel]).max():.2e}")
    bands = third_octave_bands(1.0, 2500.0)
    Lr = band_levels(a_ref[sel], 1 / dt, bands).level_dB
    Le = band_levels(obs[:, 2], 1 / dt, bands).level_dB
    print("band_Hz  exact_dB  engine_dB  diff_dB")
    for fc, x, y in zip(bands.centre_Hz, Lr, Le):
        if np.isfinite(x):
            print(f"{fc:7.1f}  {x:7.2f}  {y:8.2f}  {y - x:+6.2f}")


if __name__ == "__main__":
    main()
