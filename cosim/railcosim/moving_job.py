"""The ``moving-load`` job: constant (or harmonic) loads moving over the case's track, no vehicle.

Periodic track: the receiver is the case's observation point; the loads are one static wheel load
of the case's train (70 kN for the metro preset), or with ``train=True`` every wheel of the train
at its offset. Finite beam: delegated to :mod:`railcosim.moving_finite_job`. CSV columns (periodic):
``time_s, load_position_m, w_down_receiver_m, phi_receiver_rad`` (deflection positive down for the
downward loads; load position of the front load).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from curvedrail.moving import moving_load_response

from . import cases
from .results import write_csv, write_metadata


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
        return "\n".join([
            f"wrote {self.csv} and {self.meta}" + (f" and {self.plot}" if self.plot else ""),
            f"peak deflection {w[i] * 1e3:.4f} mm at t = {self.columns['time_s'][i]:.4f} s "
            f"(front load at {self.columns['load_position_m'][i]:.3f} m); "
            f"peak |twist| {np.abs(self.columns['phi_receiver_rad']).max():.3e} rad",
            f"window {s['window_s']:.3g} s, df {s['df_Hz']:.3g} Hz, f_max {s['f_max_Hz']:.4g} Hz, "
            f"spectral energy in the top 10 % of the band {s['spectral_energy_top10pct']:.1e}",
        ])


#: Most frequencies of the periodic job's window (its cost and memory grow with them; a very low
#: speed makes the window long).
MAX_FREQUENCIES = 2_000_000


def check_moving_load(case: dict, speed_m_per_s=None, load_N=None, receiver_m=None, train: bool = False,
                      f_max_Hz=None) -> None:
    """Every input of :func:`run_moving_load` checked without computing the response (flags named
    --speed, --load, --receiver, --f-max); ParameterError naming the first bad one."""
    cases.check_keys(case)
    track = cases.check_track(case)
    if cases.track_kind(case) == "finite":
        from .moving_finite_job import check_moving_load_finite

        if train or f_max_Hz is not None:
            raise cases.ParameterError(f"{'--train' if train else '--f-max'} is invalid for a finite beam "
                                       f"([track] kind = 'finite'): a periodic track's option")
        return check_moving_load_finite(case, speed_m_per_s, load_N, receiver_m)
    from curvedrail import moving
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
                    receiver_m=None, train: bool = False, f_max_Hz=None):
    """Moving-load job for a periodic case (finite cases go to run_moving_load_finite)."""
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
    w = moving_load_response(track, V, x_r, loads, f_max=f_max_Hz)
    phi = moving_load_response(track, V, x_r, loads, f_max=f_max_Hz, response="phi", duration=w.settings["window_s"])
    cols = {"time_s": w.time_s, "load_position_m": w.load_position_m, "w_down_receiver_m": w.response,
            "phi_receiver_rad": phi.response}
    out = write_csv(Path(out_csv), cols)
    meta = write_metadata(out.with_suffix(".json"), case,
                          {"job": "moving_load", "speed_m_per_s": V, "receiver_m": x_r,
                           "loads_offset_m_N": [(float(a), float(b)) for a, b in loads], **w.settings})
    png = _plot(plot, cols, f"{case.get('name')}: {len(loads)} load(s) at {V:.4g} m/s, receiver {x_r:g} m") if plot else None
    return MovingPeriodicResult(out, meta, png, cols, w.settings)


def _plot(path, cols, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5))
    t, s = cols["time_s"], cols["load_position_m"]
    for j, (x, lab) in enumerate(((t, "time (s)"), (s, "front load position (m)"))):
        ax[0, j].plot(x, cols["w_down_receiver_m"] * 1e3)
        ax[0, j].set_ylabel("deflection (mm, down)")
        ax[1, j].plot(x, cols["phi_receiver_rad"])
        ax[1, j].set_ylabel("twist (rad)")
        ax[1, j].set_xlabel(lab)
        for a in ax[:, j]:
            a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
