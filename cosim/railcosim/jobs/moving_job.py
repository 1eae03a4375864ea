"""The ``moving-load`` job: constant (or harmonic) loads moving over the case's track, no vehicle.

Periodic track: the receiver is the case's observation point; the loads are one static wheel load
of the case's train (70 kN for the metro preset), or with ``train=True`` every wheel of the train
at its offset. Finite beam: delegated to :mod:`railcosim.jobs.moving_finite_job`. CSV columns (periodic):
``time_s, load_position_m, w_down_receiver_m, phi_receiver_rad`` (deflection positive down for the
downward loads; φ the twist about the tangent under them, the core's sign as the finite beam's
job; load position of the front load). With a lateral load per wheel (``lateral_N``,
at the top of the head, positive outward) the track is the one with both planes
(cases.track3d_from, docs/physics-lateral.md) for every column, and ``lateral_receiver_m`` (the
head's lateral displacement, outward) is added; φ is then positive when the head moves outward.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from curvedrail.track.moving import moving_load_response

from .. import cases
from ..output.results import write_csv, write_metadata


@dataclass
class MovingPeriodicResult:
    csv: Path
    meta: Path
    plot: Path | None
    columns: dict
    settings: dict

    def summary(self) -> str:
        w = self.columns["w_down_receiver_m"]
        i = int(np.argmax(w))
        s = self.settings
        lat = self.columns.get("lateral_receiver_m")
        return "\n".join([
            f"wrote {self.csv} and {self.meta}" + (f" and {self.plot}" if self.plot else ""),
            f"peak deflection {w[i] * 1e3:.4f} mm at t = {self.columns['time_s'][i]:.4f} s "
            f"(front load at {self.columns['load_position_m'][i]:.3f} m); "
            f"peak |twist| {np.abs(self.columns['phi_receiver_rad']).max():.3e} rad"
            + (f"; peak lateral head displacement {lat[np.argmax(np.abs(lat))] * 1e3:.4f} mm (outward +)"
               if lat is not None else ""),
            f"window {s['window_s']:.3g} s, df {s['df_Hz']:.3g} Hz, f_max {s['f_max_Hz']:.4g} Hz, "
            f"spectral energy in the top 10 % of the band {s['spectral_energy_top10pct']:.1e}",
        ])


#: Most frequencies of the periodic job's window (its cost and memory grow with them; a very low
#: speed makes the window long).
MAX_FREQUENCIES = 2_000_000


def check_moving_load(case: dict, speed_m_per_s=None, load_N=None, receiver_m=None, train: bool = False,
                      f_max_Hz=None, lateral_N=None) -> None:
    """Every input of :func:`run_moving_load` checked without computing the response (flags named
    --speed, --load, --receiver, --f-max, --lateral-load); ParameterError naming the first bad one."""
    cases.check_keys(case)
    track = cases.check_track(case)
    if cases.track_kind(case) == "finite":
        from .moving_finite_job import check_moving_load_finite

        if train or f_max_Hz is not None or lateral_N is not None:
            flag = "--train" if train else "--f-max" if f_max_Hz is not None else "--lateral-load"
            raise cases.ParameterError(f"{flag} is invalid for a finite beam "
                                       f"([track] kind = 'finite'): a periodic track's option")
        return check_moving_load_finite(case, speed_m_per_s, load_N, receiver_m)
    if lateral_N is not None:
        cases.finite("--lateral-load", lateral_N)
        cases.check_track3d(case)
    from curvedrail.track import moving
    from curvedrail.vehicle import VehicleModel

    cases.check_limits(case, ("train",))
    tr = case.get("train", {})
    V = cases.positive("--speed", speed_m_per_s) if speed_m_per_s is not None else \
        cases.positive(cases.label("train", "speed_m_per_s"), tr.get("speed_m_per_s", 50 / 3.6))
    if receiver_m is not None:
        cases.finite("--receiver", receiver_m)
    if load_N is not None:
        cases.finite("--load", load_N)
    model = VehicleModel(cases.train_from(case))
    if f_max_Hz is not None:
        f_max = cases.v.in_range("--f-max", cases.positive("--f-max", f_max_Hz), 0.0, cases.MAX_FREQUENCY_HZ)
    else:
        f_max = min(5000.0, max(50.0 * V / track.spacing, 200.0))     # moving_load_response's default
    offs = model.wheel_offsets_m if train else [0.0]
    T = 1.5 * (2.0 * moving._decay_length(track, 0.5) + max(offs) - min(min(offs), 0.0)) / V
    if f_max * T > MAX_FREQUENCIES:
        name = "--speed" if speed_m_per_s is not None else cases.label("train", "speed_m_per_s")
        raise cases.ParameterError(f"{name} = {V!r} is invalid for moving-load: must be >= {V * f_max * T / MAX_FREQUENCIES:.3g} "
                                   f"m/s here (a slower load needs more than {MAX_FREQUENCIES:g} frequencies)")


def run_moving_load(case_name, out_csv: Path, plot: Path | None = None, speed_m_per_s=None, load_N=None,
                    receiver_m=None, train: bool = False, f_max_Hz=None, lateral_N=None):
    """Moving-load job for a periodic case (finite cases go to run_moving_load_finite). ``lateral_N``:
    a lateral force per wheel at the head (N, outward), besides the vertical loads."""
    case = cases.load_case(case_name) if not isinstance(case_name, dict) else case_name
    if cases.track_kind(case) == "finite":
        from .moving_finite_job import run_moving_load_finite

        return run_moving_load_finite(case, out_csv, plot, speed_m_per_s, load_N, receiver_m)
    from curvedrail.vehicle import VehicleModel

    track = cases.track_from(case)
    V = float(speed_m_per_s if speed_m_per_s is not None else case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    x_r = float(receiver_m if receiver_m is not None else case.get("observation", {}).get("position_m", 0.0))
    model = VehicleModel(cases.train_from(case))
    P = model.static_wheel_loads()
    if load_N is not None:
        P = np.full_like(P, float(load_N))
    loads = list(zip(model.wheel_offsets_m, P)) if train else [(0.0, float(P[0]))]
    extra = {}
    if lateral_N is None:
        w = moving_load_response(track, V, x_r, loads, f_max=f_max_Hz)
        phi = moving_load_response(track, V, x_r, loads, f_max=f_max_Hz, response="phi", duration=w.settings["window_s"])
        cols = {"time_s": w.time_s, "load_position_m": w.load_position_m, "w_down_receiver_m": w.response,
                "phi_receiver_rad": -phi.response}      # the twist under the downward loads (per upward: +)
    else:
        t3 = cases.track3d_from(case)
        lat = [(o, float(lateral_N)) for o, _ in loads]
        w = moving_load_response(t3, V, x_r, loads, f_max=f_max_Hz)      # its window covers the lateral decay too
        kw = dict(f_max=f_max_Hz, duration=w.settings["window_s"], s0=w.settings["s0_m"])
        cols = {"time_s": w.time_s, "load_position_m": w.load_position_m}
        # downward vertical loads: the core's up-positive w and φ per upward force, with the sign
        # of moving_load_response's "deflection in the load's direction"; lateral loads outward
        cols["w_down_receiver_m"] = w.response - moving_load_response(t3, V, x_r, lat, load="lateral", **kw).response
        cols["lateral_receiver_m"] = (moving_load_response(t3, V, x_r, lat, load="lateral", response="lateral", **kw).response
                                      - moving_load_response(t3, V, x_r, loads, response="lateral", **kw).response)
        cols["phi_receiver_rad"] = (moving_load_response(t3, V, x_r, lat, load="lateral", response="phi", **kw).response
                                    - moving_load_response(t3, V, x_r, loads, response="phi", **kw).response)
        extra = {"lateral_load_N": float(lateral_N), "model": "both planes (docs/physics-lateral.md)"}
    out = write_csv(Path(out_csv), cols)
    meta = write_metadata(out.with_suffix(".json"), case,
                          {"job": "moving_load", "speed_m_per_s": V, "receiver_m": x_r,
                           "loads_offset_m_N": [(float(a), float(b)) for a, b in loads], **extra, **w.settings})
    png = _plot(plot, cols, f"{case.get('name')}: {len(loads)} load(s) at {V:.4g} m/s, receiver {x_r:g} m") if plot else None
    return MovingPeriodicResult(out, meta, png, cols, w.settings)


def _plot(path, cols, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("w_down_receiver_m", 1e3, "deflection (mm, down)"), ("phi_receiver_rad", 1.0, "twist (rad)")]
    if "lateral_receiver_m" in cols:
        rows.insert(1, ("lateral_receiver_m", 1e3, "head lateral (mm, outward)"))
    fig, ax = plt.subplots(len(rows), 2, figsize=(11, 3.25 * len(rows)))
    t, s = cols["time_s"], cols["load_position_m"]
    for j, (x, lab) in enumerate(((t, "time (s)"), (s, "front load position (m)"))):
        for i, (name, scale, ylab) in enumerate(rows):
            ax[i, j].plot(x, cols[name] * scale)
            ax[i, j].set_ylabel(ylab)
        ax[-1, j].set_xlabel(lab)
        for a in ax[:, j]:
            a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
