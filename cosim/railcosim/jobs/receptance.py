"""The ``receptance`` job: compute, write CSV + JSON, plot."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from curvedrail.track.periodic import PeriodicTrack

from .. import cases
from ..output.results import write_csv, write_metadata

UNITS = {("force", "w"): "m_per_N", ("force", "phi"): "rad_per_N",
         ("torque", "w"): "m_per_Nm", ("torque", "phi"): "rad_per_Nm",
         ("force", "lateral"): "m_per_N", ("lateral", "w"): "m_per_N", ("lateral", "lateral"): "m_per_N",
         ("lateral", "phi"): "rad_per_N", ("torque", "lateral"): "m_per_Nm"}


def is_lateral(load: str, response: str) -> bool:
    """True if the pair needs the rail with both planes (curvedrail.track.periodic3d)."""
    return "lateral" in (load, response)


def _periodic(case: dict, f, load: str, response: str):
    """The periodic solver of the pair: out of plane only (as before) or both planes."""
    if is_lateral(load, response):
        from curvedrail.track.periodic3d import PeriodicTrack3D

        with cases.case_names("track"):
            return PeriodicTrack3D(cases.track3d_from(case), f)
    return PeriodicTrack(cases.track_from(case), f)


@dataclass
class ReceptanceResult:
    csv: Path
    meta: Path
    plot: Path | None
    frequency_Hz: np.ndarray
    H: np.ndarray            # (nf, nx)
    x_m: np.ndarray
    xi_m: float
    unit: str

    def summary(self) -> str:
        i = int(np.argmax(np.abs(self.H[:, 0])))
        lines = [f"wrote {self.csv} and {self.meta}" + (f" and {self.plot}" if self.plot else ""),
                 f"point receptance at {self.xi_m:g} m: |H| = {abs(self.H[0, 0]):.4g} {self.unit} at "
                 f"{self.frequency_Hz[0]:g} Hz; largest {abs(self.H[i, 0]):.4g} {self.unit} at {self.frequency_Hz[i]:.4g} Hz"]
        return "\n".join(lines)


def compute(case: dict, settings: cases.ReceptanceSettings, load="force", response="w"):
    """H (nf, nx) for the case's track at the settings' frequencies and positions."""
    f, x, xi = settings.frequency_Hz, settings.response_positions_m, settings.load_position_m
    if cases.track_kind(case) == "periodic":
        return _periodic(case, f, load, response).receptance(x, xi, load, response)
    return _beam(case, f, load, response).receptance(f, x, xi, load, response)


def _beam(case: dict, f, load: str, response: str):
    """The finite beam of the pair: out of plane (curvedrail.track.finite) or both planes (finite3d)."""
    f_max = max(float(np.max(f)), 100.0)
    if is_lateral(load, response):
        with cases.case_names("track"):
            return cases.beam3d_from(case, f_max_Hz=f_max)
    return cases.beam_from(case, f_max_Hz=f_max)


def standard_curves(case: dict, f: np.ndarray, load="force", response="w") -> dict[str, np.ndarray]:
    """The curves a track engineer expects: point and transfer receptances above a support and
    at mid-span (periodic track), or at mid-span and quarter span (finite beam)."""
    if cases.track_kind(case) == "periodic":
        d = case["track"]["spacing_m"]
        pt = _periodic(case, f, load, response)
        Hs = pt.receptance([0.0, 0.5 * d], 0.0, load, response)
        Hm = pt.receptance([0.5 * d], 0.5 * d, load, response)
        return {"point, above support": Hs[:, 0], "point, mid-span": Hm[:, 0],
                "transfer, support to mid-span": Hs[:, 1]}
    L = case["track"]["length_m"]
    H = _beam(case, f, load, response).receptance(f, [0.5 * L, 0.25 * L], 0.5 * L, load, response)
    return {"point, mid-span": H[:, 0], "transfer, mid-span to quarter span": H[:, 1]}


def _standard_load_positions(case: dict) -> np.ndarray:
    if cases.track_kind(case) == "periodic":
        d = case["track"]["spacing_m"]
        return np.array([0.0, 0.5 * d])
    return np.array([0.5 * case["track"]["length_m"]])


def plot_receptance(path: Path, f, curves: dict, title: str, unit: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for label, H in curves.items():
        ax1.loglog(f, np.abs(H), label=label)
        ax2.semilogx(f, np.degrees(np.angle(H)), label=label)
    ax1.set_ylabel(f"|receptance| ({unit.replace('_per_', '/')})")
    ax1.set_title(title, fontsize=10)
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend()
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylim(-185, 185)
    ax2.set_yticks([-180, -90, 0, 90, 180])
    ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_receptance(case_name, out, plot=None, f_min=None, f_max=None, n=None, load_position=None,
                   response_offsets=None, load="force", response="w") -> ReceptanceResult:
    case = cases.load_case(case_name) if not isinstance(case_name, dict) else case_name
    s = cases.receptance_settings(case, f_min, f_max, n, load_position, response_offsets)
    H = compute(case, s, load, response)
    unit = UNITS[(load, response)]
    f, x = s.frequency_Hz, s.response_positions_m
    cols = {
        "frequency_Hz": np.repeat(f, len(x)),
        "load_position_m": np.full(H.size, s.load_position_m),
        "response_position_m": np.tile(x, len(f)),
        f"receptance_re_{unit}": H.real.ravel(),
        f"receptance_im_{unit}": H.imag.ravel(),
        f"magnitude_{unit}": np.abs(H).ravel(),
        "phase_deg": np.degrees(np.angle(H)).ravel(),
    }
    out = write_csv(Path(out), cols)
    meta = write_metadata(out.with_suffix(".json"), case,
                          {"job": "receptance", "load": load, "response": response,
                           "load_position_m": s.load_position_m, "response_positions_m": x,
                           "f_min_Hz": f[0], "f_max_Hz": f[-1], "n_frequencies": len(f)})
    png = None
    if plot:
        curves = standard_curves(case, f, load, response)
        standard_xi = _standard_load_positions(case)
        if not np.any(np.isclose(s.load_position_m, standard_xi)):
            for j, xj in enumerate(x):
                curves[f"requested: load {s.load_position_m:g} m, response {xj:g} m"] = H[:, j]
        title = f"{case.get('name')}\n{case.get('description', '')}"
        png = plot_receptance(plot, f, curves, title, unit)
    return ReceptanceResult(out, meta, png, f, H, x, s.load_position_m, unit)
