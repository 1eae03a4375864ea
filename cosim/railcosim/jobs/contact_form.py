"""The contact-in-track coupling form: the rail FMU holds the Hertz contact and the roughness.

FMUs (``build.build_contact_fmus``): ``CurvedRailTrackContact`` (inputs z_wheel[i], v_wheel[i];
outputs F[i] mean over the step, F_end[i], u[i], v[i], contact_lost[i], obs.*) and
``MetroTrainContact`` (input F[i]; outputs z_wheel[i], v_wheel[i], car accelerations). Plain
fixed-step algorithms, no interface variables:

- ``jacobi``: both FMUs take the other's outputs at t and step; the vehicle takes the rail's
  ``F_end`` (the force at t: half a step of lag, against a whole step for the mean of the step
  before), the rail the wheels' z, v at t;
- ``gauss-seidel``: the rail steps first on the wheels' z, v at t, then the vehicle with the
  rail's mean force ``F`` over the same step (the impulse the rail received: momentum is exchanged
  exactly).

The communication step is ``[coupling] step_s`` (default: the rail's internal step
``simulation.dt_s``), a whole number of internal steps; a step shorter than dt_s becomes the
internal step too.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from ..fmus import build

from .. import cases
from ..fmi.slave import Slave
from ..coupling.master import Master, Recorder
from ..output.results import write_csv, write_metadata, write_results

ALGORITHMS = ("jacobi", "gauss-seidel")
FILES = {"rail": "CurvedRailTrackContact.fmu", "vehicle": "MetroTrainContact.fmu"}


def ensure_contact_fmus(case: dict, fmu_dir: Path | None = None) -> dict[str, Path]:
    """The case's contact-form FMUs: from the FMU cache (railcosim.fmi.fmu_cache), or, with
    ``fmu_dir``, in that folder (built unless a build of the same case is there)."""
    stamp = build.stamp(case, ("CurvedRailTrackContact", "MetroTrainContact"))
    if fmu_dir is None:
        from ..fmus import ssp
        from ..fmi.fmu_cache import cached

        def make(folder):
            built = build.build_contact_fmus(case, folder)
            return {**built, "ssp": ssp.write_ssp(built, Path(folder) / ssp.ARCHIVE_CONTACT, case)}
        return cached("contact", stamp, make)
    fmu_dir = Path(fmu_dir)
    stamp_file = fmu_dir / "build-stamp-contact.txt"
    paths = {k: fmu_dir / f for k, f in FILES.items()}
    if stamp_file.exists() and stamp_file.read_text().strip() == stamp and all(p.exists() for p in paths.values()):
        return paths
    built = build.build_contact_fmus(case, fmu_dir)
    stamp_file.write_text(stamp)
    return {k: Path(v) for k, v in built.items()}


def master_for(rail: Slave, vehicle: Slave, algorithm: str, h: float) -> Master:
    """A plain fixed-step master of the pair (the vehicle's F start values are the static loads and
    the rail starts preloaded with them, so either may leave initialisation first)."""
    if algorithm not in ALGORITHMS:
        raise cases.ParameterError(f"simulation.algorithm = {algorithm!r} is invalid with coupling.form = 'contact': "
                                   f"must be one of {list(ALGORITHMS)}")
    n = sum(1 for name in rail.vrs if name.startswith("z_wheel["))
    return Master({"rail": rail, "vehicle": vehicle}, build.contact_connections(n, algorithm), order=["rail", "vehicle"],
                  init_order=["vehicle", "rail"], algorithm=algorithm, step=h)


def run_settings(case: dict, step: float | None, duration: float | None) -> tuple:
    """(case, dt, h, T) of a contact-form run: the case's copy with the internal step dt and the
    communication step h on the rail's lattice (fmus.build.contact_steps), no substeps, and the
    duration T (s: the argument, the case's, else cases.default_duration)."""
    sim = case.get("simulation", {})
    dt, h = build.contact_steps(case, step)
    case = json.loads(json.dumps(case))
    case.setdefault("simulation", {})["dt_s"] = dt
    case["simulation"]["substeps"] = 0
    case.setdefault("coupling", {})["step_s"] = h
    T = float(duration or sim.get("duration_s") or 0.0) or cases.default_duration(case)
    return case, dt, h, T


def rail_records(name: str, rail: Slave, n: int, end_forces: bool = False) -> list:
    """What a run records of a contact-form rail FMU instance ``name``: u, F (F_end too if asked),
    the accelerometer, contact_lost; in both planes uy, phi and the lateral accelerometer too."""
    wheels = lambda var: [(name, f"{var}[{i}]") for i in range(1, n + 1)]      # noqa: E731
    rec = wheels("u") + wheels("F") + (wheels("F_end") if end_forces else [])
    rec += [(name, "obs.u"), (name, "obs.v"), (name, "obs.a")] + wheels("contact_lost")
    if end_forces and "Fy[1]" in rail.vrs:
        rec += wheels("uy") + wheels("phi") + [(name, "obs.uy"), (name, "obs.vy"), (name, "obs.ay")]
    return rec


def vehicle_records(vehicle: Slave) -> list:
    """The vehicle FMU's per-car outputs (accelerations, rolls)."""
    return [("vehicle", name) for name in vehicle.vrs if name.startswith("car[")
            and vehicle.variables[name].causality == "output"]


def run_summary(report, wall: float, master: Master, algorithm: str, h: float, dt: float) -> dict:
    """The summary entries every contact-form run reports: time, wall time, real-time factor,
    algorithm, steps and the wall-time split."""
    from ..output.outcome import wall_split

    return {"t_end_s": report.t_end, "wall_s": wall, "real_time_factor": wall / max(report.t_end, 1e-12),
            "algorithm": algorithm, "coupling_form": "contact", "step_s": h, "rail_step_s": dt,
            "fmu_wall_s": report.step_wall_s, "wall_split_s": wall_split(wall, report, master)}


def write_fmu_log(out_dir: Path, master: Master):
    """fmu_log.txt: every instance's captured log lines, prefixed by its name."""
    (Path(out_dir) / "fmu_log.txt").write_text("".join(f"{name}: {line}\n" for name in master.slaves
                                                       for line in master.slaves[name].log))


def run_contact_simulation(case: dict, out_dir: Path, algorithm: str | None = None, step: float | None = None,
                           duration: float | None = None, record_every: int | None = None, progress: bool = True,
                           fmu_dir: Path | None = None, csv: bool = False):
    """``curvedrail simulate`` of the contact form: results, spectra and plots as the force form's."""
    from ..output.outcome import (SimulationResult, reference_bands, result_columns, spectrum_columns, summarize,
                                  unpack_dirs)

    sim = case.get("simulation", {})
    asked = algorithm
    algorithm = algorithm or sim.get("algorithm", "jacobi")
    note = None
    if algorithm not in ALGORITHMS and asked is None:      # e.g. the metro case's 'pipelined'
        note = f"the case's algorithm {algorithm!r} is for the force form: ran 'jacobi' (coupling.form = 'contact')"
        algorithm = "jacobi"
    if algorithm not in ALGORITHMS:
        raise cases.ParameterError(f"algorithm = {algorithm!r} is invalid with coupling.form = 'contact': must be one "
                                   f"of {list(ALGORITHMS)}")
    case, dt, h, T = run_settings(case, step, duration)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = ensure_contact_fmus(case, Path(fmu_dir) if fmu_dir else None)
    if not fmu_dir:
        from ..fmi.fmu_cache import link_into
        link_into(paths, out_dir / "fmus")
    unpack = unpack_dirs(paths, out_dir, "_contact")
    rail = Slave.load("rail", paths["rail"], unpack["rail"])
    vehicle = Slave.load("vehicle", paths["vehicle"], unpack["vehicle"])
    master = master_for(rail, vehicle, algorithm, h)
    n = sum(1 for name in rail.vrs if name.startswith("z_wheel["))
    every = int(record_every or sim.get("record_every", 1))
    recorder = Recorder(rail_records("rail", rail, n) + vehicle_records(vehicle), every)
    t0 = time.perf_counter()
    report = master.run(T, recorder, progress=progress)
    wall = time.perf_counter() - t0
    cols = result_columns(recorder.result())
    summary = summarize(cols, case, h * every)
    if note:
        summary["algorithm_note"] = note
    summary.update(run_summary(report, wall, master, algorithm, h, dt))
    summary.update({"interface_model": False, "substeps": 0})
    bands = summary.pop("_bands")
    reference = reference_bands(case, cols, dt, h * every, bands, summary)
    if bands is not None:
        write_csv(out_dir / "spectrum.csv", spectrum_columns(bands, reference))
    from ..output.plots import PlotJob
    plots = PlotJob(out_dir, cols, summary, bands, case, reference)     # beside the results
    write_results(out_dir, cols, csv)
    write_fmu_log(out_dir, master)

    def metadata():
        write_metadata(out_dir / "results.json", case,
                       {"job": "simulate", "coupling_form": "contact", "algorithm": algorithm, "step_s": h,
                        "rail_step_s": dt, "duration_s": T, "record_every": every,
                        "fmus": {k: str(v) for k, v in paths.items()}},
                       summary=summary, error=report.error, failed_fmu=report.failed_fmu,
                       failed_time_s=report.failed_time, steps=report.steps)
    metadata()                                       # the results are out before the plots are awaited
    err = plots.finish()
    if err:
        summary["plot_error"] = err
        metadata()
    return SimulationResult(out_dir, cols, summary, report)
