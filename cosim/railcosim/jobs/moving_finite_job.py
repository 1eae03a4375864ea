"""The moving-load job on a finite beam (track.kind = 'finite'): compute, write CSV + JSON, plot.

Settings come from the case's ``[moving_load]`` table (speed_m_per_s, load_N, receiver_m, and
optionally load_frequency_Hz, t_end_s, rtol), overridden by explicit arguments. The load is
downward (gravity) for load_N > 0. CSV columns (state signs of the core: w positive UP, phi about
the tangent e_x)::

    time_s, load_position_m, w_midspan_m, w_down_midspan_m, phi_midspan_rad

``load_position_m`` = V t (values > L: the load has left the beam); ``w_down_*`` = −w, the
deflection positive down. For a receiver elsewhere than mid-span the columns are named
``w_receiver_m``, ``w_down_receiver_m``, ``phi_receiver_rad`` (the position is in the JSON).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from curvedrail._validate import ParameterError
from curvedrail.track.moving_finite import MovingLoadResult, moving_load_response, plot_moving_load

from .. import cases
from ..output.results import write_csv, write_metadata


@dataclass
class MovingFiniteResult:
    csv: Path
    meta: Path
    plot: Path | None
    result: MovingLoadResult

    def summary(self) -> str:
        r = self.result
        pk = r.peaks()
        w, tw, sw = pk["w_m"]
        p, tp, sp = pk["phi_rad"]
        s, e = r.settings, r.errors
        return "\n".join([
            f"wrote {self.csv} and {self.meta}" + (f" and {self.plot}" if self.plot else ""),
            f"load {r.load_N:g} N (down) at {r.speed_m_per_s:g} m/s, receiver at {r.receiver_m:g} m of {r.length_m:g} m",
            f"peak w = {w:.6g} m (up positive; deflection {-w * 1e3:.4f} mm down) at t = {tw:.4f} s, load at {sw:.3f} m",
            f"peak phi = {p:.6g} rad at t = {tp:.4f} s, load at {sp:.3f} m",
            f"window: T = {s['T_s']:.4g} s, eta = {s['eta_per_s']:.4g} 1/s (eta T = {s['eta_T']:.3g}), "
            f"df = {s['delta_f_Hz']:.4g} Hz, f_max = {s['f_max_Hz']:.4g} Hz, {s['n_frequencies']} frequencies, "
            f"{s['n_influence_nodes']} influence-line nodes",
            f"error estimates (of the peak): aliasing {e['alias_w_rel']:.1e}, truncation {e['truncation_w_rel']:.1e}, "
            f"spatial {e['spatial_w_rel']:.1e} (w); {e['alias_phi_rel']:.1e}, {e['truncation_phi_rel']:.1e}, "
            f"{e['spatial_phi_rel']:.1e} (phi)",
        ])


def _setting(explicit, table: dict, key: str):
    if explicit is not None:
        return explicit
    if key not in table:
        raise ParameterError(f"moving_load.{key} is missing from the case (and not given)")
    return table[key]


#: Limits of the job's settings that bound its cost (frequencies, influence-line nodes).
MAX_FREQUENCIES = 1_000_000
MAX_NODES = 100_000


def check_moving_load_finite(case: dict, speed_m_per_s=None, load_N=None, receiver_m=None) -> None:
    """The [moving_load] table and the flags (--speed, --load, --receiver) checked with the
    rules of :func:`curvedrail.track.moving_finite.moving_load_response`, without computing anything."""
    cases.check_keys(case)
    beam = cases.check_track(case)
    table = dict(case.get("moving_load", {}))
    lab = lambda key: cases.label("moving_load", key)  # noqa: E731

    def setting(flag, value, key):
        if value is not None:
            return flag, value
        return lab(key), _setting(None, table, key)

    name_v, V = setting("--speed", speed_m_per_s, "speed_m_per_s")
    V = cases.positive(name_v, V)
    name, P = setting("--load", load_N, "load_N")
    cases.finite(name, P)
    L = beam.length
    name, x_r = ("--receiver", receiver_m) if receiver_m is not None else (lab("receiver_m"), table.get("receiver_m", 0.5 * L))
    try:
        cases.v.in_range(name, x_r, 0.0, L)
    except ParameterError:
        raise ParameterError(f"{name} = {x_r!r} is invalid: must be a position on the beam, in [0, {L:g}] m") from None
    rules = {"load_frequency_Hz": (0.0, cases.MAX_FREQUENCY_HZ), "window_factor": (1.5, 100.0),
             "alias_tol": (1e-12, 0.1), "rtol": (1e-8, 0.5), "f_max_Hz": (0.0, cases.MAX_FREQUENCY_HZ),
             "f_cap_Hz": (0.0, cases.MAX_FREQUENCY_HZ), "t_end_s": (0.0, 100.0 * L / V), "ds_m": (L / MAX_NODES, L)}
    for key, (lo, hi) in rules.items():
        if key in table:
            try:
                cases.v.in_range(lab(key), table[key], lo, hi, lo_open=lo == 0.0 and key != "load_frequency_Hz")
            except ParameterError:
                opn = "(" if lo == 0.0 and key != "load_frequency_Hz" else "["
                raise ParameterError(f"{lab(key)} = {table[key]!r} is invalid: must be in {opn}{lo:g}, {hi:g}]") from None
    f_top = float(table.get("f_max_Hz") or table.get("f_cap_Hz", 2000.0))
    cases.check_beam_elements(cases.beam_from(case, f_max_Hz=f_top))     # the beam the job builds
    T = float(table.get("window_factor", 4.0)) * float(table.get("t_end_s", 1.5 * L / V))
    if f_top * T > MAX_FREQUENCIES:
        raise ParameterError(f"{name_v} = {V!r} is invalid for this beam: the "
                             f"window holds {f_top * T:.3g} frequencies, must be <= {MAX_FREQUENCIES:g} "
                             f"(a faster load, a shorter t_end_s or a lower f_max_Hz)")


def run_moving_load_finite(case: dict | str | Path, out_csv: Path, plot: Path | None = None, speed_m_per_s=None,
                           load_N=None, receiver_m=None, **options) -> MovingFiniteResult:
    """Moving load across the case's finite beam; writes the CSV, a JSON beside it and the PNG.

    ``options`` go to :func:`curvedrail.track.moving_finite.moving_load_response` (load_frequency_Hz,
    t_end_s, window_factor, alias_tol, rtol, f_max_Hz, ds_m, ...); the case's [moving_load] table
    may set the same keys.
    """
    if not isinstance(case, dict):
        case = cases.load_case(case)
    if cases.track_kind(case) != "finite":
        raise ParameterError("track.kind = 'periodic' is invalid for this job: must be 'finite'")
    table = dict(case.get("moving_load", {}))
    V = float(_setting(speed_m_per_s, table, "speed_m_per_s"))
    P = float(_setting(load_N, table, "load_N"))
    L = float(case["track"]["length_m"])
    x_r = float(receiver_m if receiver_m is not None else table.get("receiver_m", 0.5 * L))
    opts = {k: table[k] for k in ("load_frequency_Hz", "t_end_s", "window_factor", "alias_tol", "rtol",
                                  "f_max_Hz", "f_cap_Hz", "ds_m") if k in table}
    opts.update(options)
    # the beam's f_max only bounds its element length (conditioning); the moving-load band is
    # chosen by moving_load_response
    beam = cases.beam_from(case, f_max_Hz=float(opts.get("f_max_Hz") or opts.get("f_cap_Hz", 2000.0)))
    res = moving_load_response(beam, V, P, x_r, **opts)

    tag = "midspan" if math.isclose(x_r, 0.5 * L, rel_tol=0, abs_tol=1e-9 * L) else "receiver"
    cols = {"time_s": res.time_s, "load_position_m": res.load_position_m,
            f"w_{tag}_m": res.w_m, f"w_down_{tag}_m": res.w_down_m, f"phi_{tag}_rad": res.phi_rad}
    out = write_csv(Path(out_csv), cols)
    meta = write_metadata(out.with_suffix(".json"), case,
                          {"job": "moving_load_finite", "speed_m_per_s": V, "load_N": P,
                           "load_direction": "down (gravity) for load_N > 0", "receiver_m": x_r,
                           "sign_convention": "w positive up (state sign), w_down = -w; phi about the tangent e_x",
                           "load_position": "V t from the left end; > length_m once the load has left",
                           **{k: v for k, v in opts.items()}, **res.settings},
                          errors=res.errors, peaks=res.peaks())
    png = None
    if plot:
        Path(plot).parent.mkdir(parents=True, exist_ok=True)
        title = f"{case.get('name')}: {case.get('description', '')}\n" \
                f"P = {P:g} N down, V = {V:g} m/s, receiver at {x_r:g} m"
        png = Path(plot_moving_load(Path(plot), res, title))
    return MovingFiniteResult(out, meta, png, res)
