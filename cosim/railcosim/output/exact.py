"""The exact rail response to the case's train with constant wheel loads, on a run's time grid.

The yardstick the demo's spectrum plot shows beside the co-simulation: what the rail does under the
static wheel loads alone (curvedrail.track.moving.moving_load_response, the Floquet solution in the
frequency domain; no vehicle dynamics, no lattice, no kernels), so that the difference is what the
vehicle's dynamics add. The displacement at the observation point is computed at 1/(2 f_ref) with
f_ref = 1/dt up to 10 kHz (2 samples per record step), with the free rail's shear waves in closed
form above f_ref up to F_TAIL_HZ (moving_load_response's f_tail: the images of the shear kink's
flat acceleration spectrum that any sampled record holds), taken at the record's times and passed
through the second difference that defines the rail FMU's obs.a,
(u_n - 2 u_{n-1} + u_{n-2}) / dt^2: the like-for-like comparison of tests/fmu/test_fidelity.py. With ``[observation] contact_patch_m``
the loads are spread over the patch as the rail FMU's observer sees them (moving.spread_over_patch).
Results are cached by content beside the Green's function tables (CURVEDRAIL_CACHE).
"""
from __future__ import annotations

import hashlib
import json
import math

import numpy as np

from .. import cases

#: Highest reference bandwidth (Hz): above about 12 kHz the periodic-track solution loses accuracy
#: (tests/fmu/test_fidelity.py's module docstring).
F_REF_MAX_HZ = 10_000.0
#: Upper frequency (Hz) of the reference's shear-wave content above f_ref: 1e5 and 4e5 give the
#: same bands within 0.006 dB (the rail's damping, ωτ = 4 at 200 kHz, ends it).
F_TAIL_HZ = 2e5
#: Version of the cached files' content: raise it when the computation changes.
CACHE_VERSION = 2


def reference_bandwidth(dt: float) -> tuple[float, int] | None:
    """(f_ref in Hz, q samples per record step) for a record step dt (s): f_ref = q / (2 dt) with
    q = 2 where that stays within F_REF_MAX_HZ, else q = 1; None if even 1 / (2 dt) exceeds it."""
    for q in (2, 1):
        f = q / (2.0 * dt)
        if f <= F_REF_MAX_HZ * (1 + 1e-12):
            return f, q
    return None


def _loads(case: dict):
    from curvedrail.vehicle import VehicleModel

    model = VehicleModel(cases.train_from(case))
    return np.asarray(model.wheel_offsets_m, float), np.asarray(model.static_wheel_loads(), float)


def _displacement(case: dict, dt: float):
    """(u on the reference grid, the grid's step, the record time of its first sample): the
    displacement (m, positive down) at the observation point for the case's train with its static
    wheel loads, cached."""
    from curvedrail.greens import cache_dir
    from curvedrail.track.moving import _decay_length, moving_load_response, spread_over_patch

    f_ref, _ = reference_bandwidth(dt)
    track = cases.track_from(case)
    V = float(case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    x_r = float(case.get("observation", {}).get("position_m", 0.0))
    s_front = cases.front_position(case)
    offs, P = _loads(case)
    patch = float(case.get("observation", {}).get("contact_patch_m", 0.0))
    L_dec = _decay_length(track, 0.5, 1e-6, "w")
    nf = int(math.ceil(1.1 * (2.0 * L_dec + offs.max()) / V * f_ref))   # the decay length (1e-6) both sides, +10 %
    T = nf / f_ref                                                       # T f_ref = nf: samples 1/(2 f_ref) apart
    dt_ref = T / (2 * nf)
    t_mid = (x_r + 0.5 * (offs.max() + offs.min()) - s_front) / V     # the train's middle passes x_r
    m = int(round((t_mid - 0.5 * T) / dt_ref))                         # the grid starts at a record time
    s0 = s_front + V * m * dt_ref                                      # the front wheel at t = 0 of the grid
    key = {"version": CACHE_VERSION, "track": repr(track), "V": V, "x_r": x_r, "offsets": offs.tolist(),
           "loads": P.tolist(), "nf": nf, "f_ref": f_ref, "s0": s0, "patch": patch,
           "f_tail": F_TAIL_HZ}
    name = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    path = cache_dir() / "exact" / f"{name}.npz"
    if path.is_file():
        try:
            return np.load(path)["u"], dt_ref, m * dt_ref
        except (OSError, ValueError, KeyError):
            pass                                                       # damaged: computed again
    loads = spread_over_patch(list(zip(offs, P)), patch)               # the first load: the patch's front edge
    res = moving_load_response(track, V, x_r, loads, f_max=f_ref * (1 - 1e-12), duration=T, s0=s0 + 0.5 * patch,
                               f_tail=F_TAIL_HZ)
    u = res.response
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, u=u)
        tmp.replace(path)
    except OSError:
        pass                                                           # no cache: computed each time
    return u, dt_ref, m * dt_ref


def constant_load_response(case: dict, times_s: np.ndarray, dt: float):
    """(u in m, a in m/s^2) at the observation point at ``times_s`` (s, multiples of the rail's
    step dt, as the rail FMU's outputs) for the case's train with constant loads equal to its static wheel loads; a as obs.a, the
    second difference of u over dt. NaN where the reference window does not reach. None if dt is
    too small for the reference's bandwidth (reference_bandwidth)."""
    if reference_bandwidth(dt) is None:
        return None
    u_ref, dt_ref, t_start = _displacement(case, dt)
    q = int(round(dt / dt_ref))
    t = np.asarray(times_s, float)
    k = np.rint((t - t_start) / dt_ref).astype(np.int64)
    ok = (k >= 2 * q) & (k < len(u_ref)) & (np.abs(t_start + k * dt_ref - t) < 1e-6 * dt)
    u, a = np.full(len(t), np.nan), np.full(len(t), np.nan)
    kk = k[ok]
    u[ok] = u_ref[kk]
    a[ok] = (u_ref[kk] - 2.0 * u_ref[kk - q] + u_ref[kk - 2 * q]) / dt**2
    return u, a


def constant_load_bands(case: dict, times_s: np.ndarray, dt: float, record_dt: float, like, t_range_s):
    """The 1/3-octave levels of the constant-load acceleration (constant_load_response with the
    rail's step dt, at the record's times ``times_s`` of step record_dt, s) in the bands, window
    and averaging of ``like`` (the run's spectra.BandLevels over ``t_range_s``), or None where the
    reference cannot be formed (too small a step, or its window does not cover the pass-by)."""
    from .spectra import band_levels

    r = constant_load_response(case, times_s, dt)
    if r is None:
        return None
    t = np.asarray(times_s, float)
    sel = (t >= t_range_s[0]) & (t <= t_range_s[1])
    if not sel.any() or not np.isfinite(r[1][sel]).all():
        return None
    a = np.where(np.isfinite(r[1]), r[1], 0.0)
    return band_levels(a, 1.0 / record_dt, like.bands, t_range_s=tuple(t_range_s), t0_s=float(t[0]))
