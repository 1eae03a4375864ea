"""What a co-simulation run leaves: its result columns, summary, spectra and wall-time split.

Shared by both coupling forms' runs (railcosim.jobs.simulate, railcosim.jobs.contact_form), below them in the
layers: it knows the case (railcosim.cases) and the spectra, not the masters.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import cases


@dataclass
class SimulationResult:
    out_dir: Path
    columns: dict
    summary: dict
    report: object

    def summary_text(self) -> str:
        s = self.summary
        lines = [f"results in {self.out_dir}"]
        if self.report.error:
            lines.append(f"STOPPED EARLY: {self.report.error}")
        if s.get("algorithm_note"):
            lines.append(f"note: {s['algorithm_note']}")
        lines += [
            f"simulated {s['t_end_s']:.3f} s in {s['wall_s']:.1f} s wall (real-time factor {s['real_time_factor']:.2f}), "
            f"{s['algorithm']} at {s['step_s']:g} s; wall time: "
            + ", ".join(f"{k} {v:.1f} s" for k, v in s.get("wall_split_s", {}).items()),
            f"rail acceleration at the observation point: peak {s['a_peak_m_per_s2']:.3g} m/s², "
            f"rms {s['a_rms_m_per_s2']:.3g} m/s² ({s['a_level_dB']:.1f} dB re 1e-6 m/s², pass-by window)",
            "dominant 1/3-octave bands: " + ", ".join(f"{lab} Hz ({lev:.1f} dB)" for lab, _, lev in s["dominant_bands"]),
            f"contact force: peak {s['F_peak_N'] / 1e3:.2f} kN, min {s['F_min_N'] / 1e3:.2f} kN, "
            f"rms dynamic {s['F_dyn_rms_N'] / 1e3:.3f} kN; contact lost at {s['contact_lost_samples']} samples",
        ]
        if "uy_max_m" in s:
            c = s.get("curving", {})
            lines.append(f"lateral: quasi-static curving force {c.get('Y_N', [float('nan')])[0] / 1e3:.2f} kN per wheel "
                         f"(a_nc {c.get('a_nc_m_per_s2', float('nan')):.3f} m/s², cant deficiency "
                         f"{c.get('cant_deficiency_m', float('nan')) * 1e3:.1f} mm); rail head under the wheels "
                         f"{s['uy_max_m'] * 1e3:.3f} mm outward at most, twist {s['phi_max_rad']:.2e} rad")
        if "ay_rms_m_per_s2" in s:
            lines.append(f"lateral at the observation point: head {s['obs_uy_max_m'] * 1e3:.3f} mm outward at most, "
                         f"acceleration peak {s['ay_peak_m_per_s2']:.3g} m/s², rms {s['ay_rms_m_per_s2']:.3g} m/s² "
                         f"({s['ay_level_dB']:.1f} dB)")
        return "\n".join(lines)


def wall_split(wall: float, report, master) -> dict[str, float]:
    """Where the wall time of a run went (s): the FMUs' instantiation and initialisation, each
    FMU's doStep (its physics and the pythonfmu glue of the call), each FMU's getReal/setReal
    after initialisation (the master's exchange and recording), and the master's own stepping
    and recording bookkeeping (the rest)."""
    out = {"initialisation": float(report.init_wall_s)}
    out.update({f"{n}.doStep": float(t) for n, t in report.step_wall_s.items()})
    out.update({f"{n}.getReal/setReal": float(s.io_wall_s - s.io_wall_init_s)
                for n, s in master.slaves.items()})
    if getattr(master, "algorithm", "") == "pipelined" and hasattr(master.slaves["rail"], "step_async"):
        # the rail runs in its worker process at the same time: its parts are not in the sum, and
        # the rest includes the master's waiting for it
        par = {f"{k} (worker process, in parallel)": out.pop(k) for k in ("rail.doStep", "rail.getReal/setReal")}
        out["master (rest, incl. waiting for the rail)"] = float(wall - sum(out.values()))
        out.update(par)
        return out
    out["master (rest)"] = float(wall - sum(out.values()))
    return out


def unpack_dirs(paths: dict[str, Path], out_dir: Path, suffix: str = "") -> dict[str, str]:
    """Where each FMU is unpacked: beside it once, for a cached build (railcosim.fmi.fmu_cache), else in
    out_dir/fmus/unpacked/<name><suffix>."""
    from ..fmi import fmu_cache

    out = {}
    for name in ("rail", "vehicle"):
        p = Path(paths[name])
        if p.parent.parent == fmu_cache.root():
            out[name] = str(fmu_cache.unpacked(p))
        else:
            out[name] = str(Path(out_dir) / "fmus" / "unpacked" / f"{name}{suffix}")
    return out


def result_columns(raw: dict) -> dict:
    """Result columns with units in the names."""
    out = {"time_s": raw.pop("time_s")}
    for k, v in raw.items():
        src, var = k.split(".", 1)
        if src == "rail" and var.startswith("F["):
            out[f"F_contact_{var[2:-1]}_N"] = v
        elif src == "vehicle" and var.startswith("F_mean["):     # recorded from F_sub with substeps
            out[f"F_contact_{var[7:-1]}_N"] = v
        elif var.startswith("u["):
            out[f"u_rail_{var[2:-1]}_m"] = v
        elif src == "rail" and var.startswith("uy["):               # the rail in both planes
            out[f"uy_rail_{var[3:-1]}_m"] = v
        elif src == "rail" and var.startswith("phi["):
            out[f"phi_rail_{var[4:-1]}_rad"] = v
        elif var == "obs.u":
            out["obs_u_m"] = v
        elif var == "obs.v":
            out["obs_v_m_per_s"] = v
        elif var == "obs.a":
            out["obs_a_m_per_s2"] = v
        elif var in ("obs.uy", "obs.vy", "obs.ay"):                 # the rail in both planes
            out[{"obs.uy": "obs_uy_m", "obs.vy": "obs_vy_m_per_s", "obs.ay": "obs_ay_m_per_s2"}[var]] = v
        else:
            out[f"{src}_{var}".replace("[", "_").replace("]", "").replace(".", "_")] = v
    return out


def passby_window(case: dict, t: np.ndarray) -> tuple[float, float]:
    """Time window from the front wheel 2 m before to the last wheel 2 m after the observation point."""
    from curvedrail.vehicle import VehicleModel

    model = VehicleModel(cases.train_from(case))
    V = float(case.get("train", {}).get("speed_m_per_s", 50 / 3.6))
    x_obs = float(case.get("observation", {}).get("position_m", 0.0))
    s_front = cases.front_position(case)
    t1 = (x_obs - 2.0 - s_front) / V
    t2 = (x_obs + 2.0 - (s_front - model.wheel_offsets_m[-1])) / V
    return max(t1, float(t[0])), min(t2, float(t[-1]))


def reference_bands(case: dict, cols: dict, dt: float, record_dt: float, bands, summary: dict):
    """The 1/3-octave levels of the rail under the case's train with constant static loads
    (railcosim.output.exact) in the run's bands and pass-by window, or None. A failure is reported in
    ``summary['reference_error']``, not raised: the curve is an extra, the run's results stay."""
    if bands is None or "passby_window_s" not in summary:
        return None
    try:
        from .exact import constant_load_bands

        return constant_load_bands(case, cols["time_s"], dt, record_dt, bands, summary["passby_window_s"])
    except Exception as exc:  # noqa: BLE001 - see the docstring
        summary["reference_error"] = repr(exc)
        return None


def spectrum_columns(bands, reference=None, lateral=None) -> dict:
    """spectrum.csv's columns: the resolved bands, with the constant-load reference's level
    (level_constant_loads_dB) beside the run's when there is one, and the rail head's lateral
    acceleration's (level_lateral_dB) for the rail in both planes."""
    cols = bands.columns()
    if reference is not None:
        cols["level_constant_loads_dB"] = reference.level_dB
    if lateral is not None:
        cols["level_lateral_dB"] = lateral.level_dB
    keep = np.isfinite(np.asarray(bands.level_dB, dtype=float))
    return {k: np.asarray(v)[keep] for k, v in cols.items()}


def summarize(cols: dict, case: dict, dt: float) -> dict:
    """Peak and rms acceleration, 1/3-octave levels over the pass-by, peak contact forces."""
    from .spectra import acceleration_level_dB, band_levels, dominant_bands, third_octave_bands

    t = cols["time_s"]
    a = cols.get("obs_a_m_per_s2", np.zeros_like(t))
    F = np.array([v for k, v in cols.items() if k.startswith("F_contact_")])
    out = {"_bands": None, "dominant_bands": []}
    if len(t) > 8:
        t1, t2 = passby_window(case, t)
        sel = (t >= t1) & (t <= t2)
        if sel.sum() <= 8:   # the run stopped before (or does not reach) the pass-by: the whole record
            t1, t2 = float(t[0]), float(t[-1]) + 0.5 * dt
            sel = np.ones(len(t), bool)
        a_w = a[sel]
        a_rms = float(np.sqrt(np.mean(a_w**2)))
        f_hi = min(5000.0, 0.5 / dt / 1.13)
        bands = band_levels(a, 1.0 / dt, third_octave_bands(1.0, f_hi), t_range_s=(t1, t2), t0_s=float(t[0]))
        out.update({"_bands": bands, "dominant_bands": [tuple(b) for b in dominant_bands(bands, 3)],
                    "a_peak_m_per_s2": float(np.abs(a_w).max()), "a_rms_m_per_s2": a_rms,
                    "a_level_dB": float(acceleration_level_dB(a_rms)), "passby_window_s": [t1, t2],
                    "band_averaging": bands.averaging})
    else:
        out.update({"a_peak_m_per_s2": float("nan"), "a_rms_m_per_s2": float("nan"), "a_level_dB": float("nan")})
    if F.size:
        F0 = F[:, :1]
        out.update({"F_peak_N": float(F.max()), "F_min_N": float(F.min()),
                    "F_dyn_rms_N": float(np.sqrt(np.mean((F - F0) ** 2))),
                    "contact_lost_samples": int((F <= 0.0).sum())})
    else:
        out.update({"F_peak_N": float("nan"), "F_min_N": float("nan"), "F_dyn_rms_N": float("nan"),
                    "contact_lost_samples": 0})
    uy = [v for k, v in cols.items() if k.startswith("uy_rail_")]
    if uy:                                        # the rail in both planes
        out["uy_max_m"] = float(np.max(uy))
        out["phi_max_rad"] = float(np.max([v for k, v in cols.items() if k.startswith("phi_rail_")]))
    if "obs_ay_m_per_s2" in cols and out["_bands"] is not None:
        ay = cols["obs_ay_m_per_s2"]
        t1, t2 = out["passby_window_s"]
        w = ay[(t >= t1) & (t <= t2)]
        out.update({"obs_uy_max_m": float(cols["obs_uy_m"].max()), "ay_peak_m_per_s2": float(np.abs(w).max()),
                    "ay_rms_m_per_s2": float(np.sqrt(np.mean(w ** 2))),
                    "ay_level_dB": float(acceleration_level_dB(np.sqrt(np.mean(w ** 2))))})
        out["_bands_lateral"] = band_levels(ay, 1.0 / dt, out["_bands"].bands, t_range_s=(t1, t2), t0_s=float(t[0]))
    return out
