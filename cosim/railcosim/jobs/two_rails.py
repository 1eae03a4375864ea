"""Both rails of the curve (``[track] rails = 2``): the whole car on two rail FMUs (docs/two-rails.md).

FMUs (:func:`build_two_rail_fmus`): ``MetroTrainTwoRails`` (inputs F_left[i], F_right[i]; outputs
z_left[i], v_left[i], z_right[i], v_right[i], rolls and accelerations) and one
``CurvedRailTrackContact`` FMU instantiated twice, ``rail_left`` and ``rail_right``, each with its
rail's parameters (the FMU ships both rails' Green's function tables). The contact-in-track form:
each rail holds the Hertz contact and the roughness of its wheels, so that a plain fixed-step
master runs it (``jacobi``, ``gauss-seidel``; railcosim.jobs.contact_form).

Geometry. Sides looking forwards; **left is the inner rail** of the curve (the centre of curvature
on the left). The case's radius, support spacing, wheel positions and observation point are
those of the track centreline; rail i lies at R_i = R ∓ a (a = ``[track] rail_distance_m`` / 2,
inner −), and with radial supports its spacing, the train's speed along it, the wheels' and the
observation point's arc lengths are the centreline's times R_i / R. Both rails' lattice steps are
then the same (spacing / (M speed)). The vehicle's contact points are ±a from the centreline
(``wheelset.b0`` = a), its curve the centreline's with ``[track] cant_m``.
"""
from __future__ import annotations

import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ..fmus import build

from .. import cases
from ..fmi.slave import Slave
from ..coupling.master import Connection, Master, Recorder
from .contact_form import rail_records, run_settings, run_summary, vehicle_records, write_fmu_log

RAILS = ("left", "right")                   # left = inner rail of a curve
FILES = {"rail": "CurvedRailTrackContact.fmu", "vehicle": "MetroTrainTwoRails.fmu"}


def rails_of(case: dict) -> int:
    """``[track] rails``: 1 (one rail under a half vehicle, the default) or 2 (both rails)."""
    n = case.get("track", {}).get("rails", 1)
    if n not in (1, 2) or isinstance(n, bool):
        raise cases.ParameterError(f"[track] rails = {n!r} is invalid: must be 1 or 2")
    return int(n)


def check_two_rails(case: dict) -> None:
    """The rules of a two-rail case, before anything is built: the contact form, a periodic track,
    radii larger than the rails' half distance, a roughness each rail can draw."""
    if build.form_of(case) != "contact":
        raise cases.ParameterError("[track] rails = 2 is invalid with coupling.form = 'force': both rails run in "
                                   "the contact-in-track form (set [coupling] form = \"contact\")")
    if case.get("track", {}).get("support", {}).get("type", "direct_fixation") != "direct_fixation":
        raise cases.ParameterError("[track.support] type = 'double_layer' is invalid with [track] rails = 2: a sleeper "
                                   "carries both rails there, and the rails are built as independent (direct "
                                   "fixation only for now)")
    if cases.track_kind(case) != "periodic":
        raise cases.ParameterError("[track] kind is invalid with [track] rails = 2: must be 'periodic'")
    a = half_distance(case)
    R = centre_radius(case)
    if R <= 2.0 * a:
        raise cases.ParameterError(f"[track] radius_m = {R!r} is invalid with [track] rails = 2: must be > "
                                   f"rail_distance_m = {2 * a!r}")
    rough = case.get("roughness", {})
    if rough.get("rails", "same") == "independent" and rough.get("type", "none") == "file":
        raise cases.ParameterError("[roughness] rails = 'independent' is invalid with type = 'file': one file is "
                                   "one profile (use a random type, or rails = 'same')")


def half_distance(case: dict) -> float:
    """a = ``[track] rail_distance_m`` / 2 (m; default 0.75): the contact points' offset."""
    from curvedrail.params import RAIL_DISTANCE_M
    return 0.5 * float(case.get("track", {}).get("rail_distance_m", RAIL_DISTANCE_M))


def centre_radius(case: dict) -> float:
    """The centreline's radius (m; inf on straight track)."""
    k = cases.track_from(case).curvature
    return math.inf if k == 0.0 else 1.0 / k


def rail_scales(case: dict) -> dict[str, float]:
    """R_i / R of each rail (1 on straight track)."""
    R, a = centre_radius(case), half_distance(case)
    if math.isinf(R):
        return {"left": 1.0, "right": 1.0}
    return {"left": (R - a) / R, "right": (R + a) / R}


def vehicle_parameters(case: dict) -> tuple[dict, int]:
    """Flat parameters of MetroTrainTwoRails and the number of cars: the train's (as the one-rail
    vehicle), the contact points' offset, the curve and cant, ``[train.roll]``."""
    from curvedrail.models.two_rail_train import ROLL_CASE_KEYS, validate_two_sided
    p, n_cars = build.vehicle_parameters_from_case(case)
    R = centre_radius(case)
    p.update({"wheelset.b0": half_distance(case), "curve.radius": 0.0 if math.isinf(R) else R,
              "curve.cant": float(case.get("track", {}).get("cant_m", 0.0)), "curve.inner_side": 0})
    roll = case.get("train", {}).get("roll", {})
    p.update({ROLL_CASE_KEYS[k]: float(x) for k, x in roll.items()})
    try:
        p = validate_two_sided(p)
    except cases.ParameterError as exc:
        msg = str(exc)
        for key, name in ROLL_CASE_KEYS.items():
            msg = msg.replace(f"{name} =", f"[train.roll] {key} =")
        raise cases.ParameterError(msg) from None
    return p, n_cars


def static_loads(pv: dict, n_cars: int) -> dict[str, np.ndarray]:
    """The wheel loads of each rail in static equilibrium on rigid rails (N): the rails' preload."""
    from curvedrail.models.two_rail_train import ForceDrivenTrain2s
    t = ForceDrivenTrain2s(pv, n_cars)
    return {"left": t.F_static_left, "right": t.F_static_right}


def rail_parameters(case: dict, loads: dict[str, np.ndarray]) -> dict[str, dict]:
    """CurvedRailTrackContact's parameters for each rail: the centreline's scaled by R_i / R
    (spacing, speed, wheel and observation positions), curvature 1/R_i, the rail's static loads;
    with ``[roughness] rails = 'independent'`` the right rail's profile drawn with seed + 1."""
    from curvedrail.vehicle import VehicleModel
    s0 = VehicleModel(cases.train_from(case)).wheel_positions(cases.front_position(case))
    n = len(s0)
    out = {}
    for side, sc in rail_scales(case).items():
        p = build.rail_contact_parameters_from_case(case, s0 * sc, loads[side])
        p["track.spacing"] *= sc
        p["speed"] *= sc
        p["obs.s"] *= sc
        p["track.curvature"] = p["track.curvature"] / sc
        if side == "right" and case.get("roughness", {}).get("rails", "same") == "independent":
            p["roughness.seed"] = (int(p["roughness.seed"]) + 1) % (2 ** 31 - 1)
        assert all(f"wheel.s0[{i}]" in p for i in range(1, n + 1))
        out[side] = p
    return out


def curving_forces(pv: dict, n_cars: int) -> dict[str, np.ndarray]:
    """The quasi-static lateral force of each wheel on its rail (N, outward at the head): the
    car's static loads on each rail times a_nc / a_n (vehicle2s.TwoSidedVehicleModel.curving_forces)."""
    from curvedrail.models.two_rail_train import ForceDrivenTrain2s
    t = ForceDrivenTrain2s(pv, n_cars)
    Y = t.model.curving_forces(t.F_static_left, t.F_static_right)
    return {"left": Y[0], "right": Y[1]}


def build_two_rail_fmus(case: dict, out_dir: Path, ship_greens: bool = True) -> dict:
    """DIR/CurvedRailTrackContact.fmu (the left rail's parameters as defaults; both rails' tables
    shipped) and DIR/MetroTrainTwoRails.fmu; returns {'rail': path, 'vehicle': path,
    'rail_parameters': {side: the parameters that differ from the FMU's defaults}}. With ``[fmu]
    lateral = true`` both in both planes: the rails take the lateral forces Fy[i] (the vehicle's
    Fy_left[i], Fy_right[i]: the quasi-static curving forces) and give uy[i], phi[i], obs.uy/vy/ay."""
    check_two_rails(case)
    lateral = build.lateral_of(case)
    pv, n_cars = vehicle_parameters(case)
    rails = rail_parameters(case, static_loads(pv, n_cars))
    left = rails["left"]
    n = sum(1 for k in left if k.startswith("wheel.s0["))
    dt = left["solver.dt"]
    experiment = {"startTime": 0.0, "stopTime": 1.0, "stepSize": dt}
    extra = {}
    build._roughness_file_resource(left, extra)
    rail_config = {"n_wheels": n, "parameters": left}
    if lateral:
        rail_config.update(lateral=True, static_lateral_forces=curving_forces(pv, n_cars)["left"].tolist())
    with tempfile.TemporaryDirectory(prefix="greens_") as tmp:
        if ship_greens:
            for p in rails.values():
                extra["greens"] = build._greens_for({**p, "lateral": int(lateral)}, n, Path(tmp))
        rail = build.build_fmu("CurvedRailTrackContact", rail_config, out_dir, build.contact_rail_units(n, lateral),
                               True, extra, experiment)
    vehicle = build.build_fmu("MetroTrainTwoRails", {"n_cars": n_cars, "parameters": pv, "lateral": lateral}, out_dir,
                              vehicle_units(n_cars, lateral), True, None, experiment)
    diffs = {side: {k: x for k, x in p.items() if left.get(k) != x} for side, p in rails.items()}
    (Path(out_dir) / "two_rails.json").write_text(json.dumps(diffs, indent=1))
    return {"rail": rail, "vehicle": vehicle, "rail_parameters": diffs}


ARCHIVE = "CurvedRailCosimTwoRails.ssp"


def write_ssp(built: dict, path: Path, case: dict) -> Path:
    """The two-rail system as an SSP 1.0 archive (railcosim.fmus.ssp's layout): components rail_left,
    rail_right (both the one rail FMU, each with its rail's parameter set) and vehicle, wired for
    a Jacobi fixed-step master (the rails' F_end to the vehicle), the communication step of the case."""
    import xml.etree.ElementTree as ET
    import zipfile

    from fmpy import read_model_description

    from ..fmus import ssp

    fmus = {"rail": built["rail"], "vehicle": built["vehicle"]}
    n = sum(1 for v in read_model_description(str(fmus["rail"])).modelVariables if v.name.startswith("z_wheel["))
    lateral = any(v.name == "Fy[1]" for v in read_model_description(str(fmus["rail"])).modelVariables)
    con = [(c.src, c.src_var, c.dst, c.dst_var) for c in connections(n, "jacobi", lateral)]
    comps = {"rail_left": "rail", "rail_right": "rail", "vehicle": "vehicle"}
    T = float(case.get("simulation", {}).get("duration_s") or 0.0) or cases.default_duration(case)
    root = ssp.system_structure(fmus, build.contact_steps(case)[1], T, name="CurvedRailCosimTwoRails",
                                components=comps, con=con)
    pv, n_cars = vehicle_parameters(case)
    rails = rail_parameters(case, static_loads(pv, n_cars))
    for p in rails.values():                     # a roughness file travels inside the rail FMU
        if p.get("roughness.file"):
            p["roughness.file"] = Path(p["roughness.file"]).name
    values = {"rail_left": rails["left"], "rail_right": rails["right"], "vehicle": pv}
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        ET.indent(root)
        z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for comp, key in comps.items():
            ps = ssp.parameter_set(read_model_description(str(fmus[key])), comp, values[comp])
            ET.indent(ps)
            z.writestr(f"resources/{comp}.ssv", ET.tostring(ps, encoding="UTF-8", xml_declaration=True))
        for key in ("rail", "vehicle"):
            z.write(fmus[key], f"resources/{Path(fmus[key]).name}", compress_type=zipfile.ZIP_STORED)
    tmp.replace(path)
    return path


def vehicle_units(n_cars: int, lateral: bool = False) -> dict[str, str]:
    from curvedrail.models.train_model import TRAIN_PARAMETERS
    from curvedrail.models.two_rail_train import TWO_SIDED_PARAMETERS

    units = {p.name: p.unit for p in TRAIN_PARAMETERS + TWO_SIDED_PARAMETERS if p.kind == "real"}
    for i in range(1, 4 * n_cars + 1):
        for side in RAILS:
            units.update({f"F_{side}[{i}]": "N", f"z_{side}[{i}]": "m", f"v_{side}[{i}]": "m/s"})
            if lateral:
                units[f"Fy_{side}[{i}]"] = "N"
    for k in range(1, n_cars + 1):
        c = f"car[{k}]"
        units.update({f"{c}.a_carbody": "m/s2", f"{c}.a_pitch": "rad/s2", f"{c}.phi_carbody": "rad",
                      f"{c}.a_roll": "rad/s2"})
        for j in (1, 2):
            units.update({f"{c}.bogie[{j}].a": "m/s2", f"{c}.bogie[{j}].a_pitch": "rad/s2", f"{c}.bogie[{j}].phi": "rad"})
    return units


def connections(n: int, algorithm: str, lateral: bool = False) -> list[Connection]:
    """Vehicle side s's wheel motion to rail_s's z_wheel, v_wheel; rail_s's force (F_end for
    Jacobi, the step's mean F for Gauss-Seidel, as railcosim.jobs.contact_form) to the vehicle's F_s;
    in both planes the vehicle's Fy_s to rail_s's Fy."""
    force = "F_end" if algorithm == "jacobi" else "F"
    con = []
    for side in RAILS:
        rail = f"rail_{side}"
        for i in range(1, n + 1):
            con += [Connection("vehicle", f"z_{side}[{i}]", rail, f"z_wheel[{i}]"),
                    Connection("vehicle", f"v_{side}[{i}]", rail, f"v_wheel[{i}]"),
                    Connection(rail, f"{force}[{i}]", "vehicle", f"F_{side}[{i}]")]
            if lateral:
                con.append(Connection("vehicle", f"Fy_{side}[{i}]", rail, f"Fy[{i}]"))
    return con


def ensure_fmus(case: dict, fmu_dir: Path | None = None) -> dict:
    """The case's two-rail FMUs: from the FMU cache, or built in ``fmu_dir`` (unless a build of
    the same case is there)."""
    import hashlib
    stamp = build.stamp(case, ("CurvedRailTrackContact", "MetroTrainTwoRails"))
    stamp = hashlib.sha256((stamp + Path(__file__).read_text()).encode()).hexdigest()[:16]   # this file's rules too
    if fmu_dir is None:
        from ..fmi.fmu_cache import cached

        def make(folder):
            built = build_two_rail_fmus(case, folder)
            return {"rail": built["rail"], "vehicle": built["vehicle"]}
        paths = cached("two_rails", stamp, make)
    else:
        fmu_dir = Path(fmu_dir)
        stamp_file = fmu_dir / "build-stamp-two-rails.txt"
        paths = {k: fmu_dir / f for k, f in FILES.items()}
        if not (stamp_file.exists() and stamp_file.read_text().strip() == stamp
                and all(p.exists() for p in paths.values()) and (fmu_dir / "two_rails.json").exists()):
            build_two_rail_fmus(case, fmu_dir)
            stamp_file.write_text(stamp)
    folder = Path(paths["rail"]).parent
    diffs = json.loads((folder / "two_rails.json").read_text())
    return {**{k: Path(v) for k, v in paths.items()}, "rail_parameters": diffs}


def master_for(slaves: dict, algorithm: str, h: float, rail_parameters: dict) -> Master:
    from .contact_form import ALGORITHMS
    if algorithm not in ALGORITHMS:
        raise cases.ParameterError(f"simulation.algorithm = {algorithm!r} is invalid with [track] rails = 2: must be "
                                   f"one of {list(ALGORITHMS)}")
    n = sum(1 for name in slaves["rail_left"].vrs if name.startswith("z_wheel["))
    params = {f"rail_{side}": p for side, p in rail_parameters.items() if p}
    lateral = "Fy[1]" in slaves["rail_left"].vrs
    return Master(slaves, connections(n, algorithm, lateral), order=["rail_left", "rail_right", "vehicle"],
                  init_order=["vehicle", "rail_left", "rail_right"], algorithm=algorithm, step=h, parameters=params)


#: A rail instance's variable -> its result column, of the rail (side) and the wheel (i).
RAIL_COLUMNS = {"F": "F_contact_{side}_{i}_N", "F_end": "F_end_{side}_{i}_N", "u": "u_rail_{side}_{i}_m",
                "contact_lost": "contact_lost_{side}_{i}", "uy": "uy_rail_{side}_{i}_m", "phi": "phi_rail_{side}_{i}_rad",
                "obs.u": "obs_u_{side}_m", "obs.v": "obs_v_{side}_m_per_s", "obs.a": "obs_a_{side}_m_per_s2",
                "obs.uy": "obs_uy_{side}_m", "obs.vy": "obs_vy_{side}_m_per_s", "obs.ay": "obs_ay_{side}_m_per_s2"}


def result_columns(raw: dict) -> dict:
    """Result columns with the rail (left, right) and units in the names (:data:`RAIL_COLUMNS`)."""
    out = {"time_s": raw.pop("time_s")}
    for k, v in raw.items():
        src, var = k.split(".", 1)
        base, _, index = var.partition("[")
        pattern = RAIL_COLUMNS.get(base if index else var) if src.startswith("rail_") else None
        if pattern:
            out[pattern.format(side=src[len("rail_"):], i=index[:-1])] = v
        else:
            out[f"{src}_{var}".replace("[", "_").replace("]", "").replace(".", "_")] = v
    return out


def one_rail_view(cols: dict, side: str) -> dict:
    """The columns of one rail under the one-rail names (for railcosim.output.outcome.summarize)."""
    out = {"time_s": cols["time_s"]}
    tag = f"_{side}_"                      # every rail column holds it (F_contact_left_1_N, obs_a_left_m_per_s2)
    for k, v in cols.items():
        if tag in k:
            out[k.replace(f"_{side}", "", 1)] = v
    return out


def run_two_rail_simulation(case: dict, out_dir: Path, algorithm: str | None = None, step: float | None = None,
                            duration: float | None = None, record_every: int | None = None, progress: bool = True,
                            fmu_dir: Path | None = None, csv: bool = False):
    """``curvedrail simulate`` of a two-rail case: results of both rails, their spectra, a plot."""
    from ..output.outcome import summarize, unpack_dirs
    from ..output.results import write_csv, write_metadata, write_results

    check_two_rails(case)
    sim = case.get("simulation", {})
    asked = algorithm
    algorithm = algorithm or sim.get("algorithm", "gauss-seidel")
    note = None
    if algorithm == "pipelined" and asked is None:
        note = "the case's algorithm 'pipelined' is for the force form: ran 'gauss-seidel' ([track] rails = 2)"
        algorithm = "gauss-seidel"
    case, dt, h, T = run_settings(case, step, duration)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = ensure_fmus(case, Path(fmu_dir) if fmu_dir else None)
    files = {"rail": paths["rail"], "vehicle": paths["vehicle"]}
    if not fmu_dir:
        from ..fmi.fmu_cache import link_into
        link_into(files, out_dir / "fmus")
    unpack = unpack_dirs(files, out_dir, "_two_rails")
    slaves = {f"rail_{side}": Slave.load(f"rail_{side}", paths["rail"], unpack["rail"]) for side in RAILS}
    slaves["vehicle"] = Slave.load("vehicle", paths["vehicle"], unpack["vehicle"])
    master = master_for(slaves, algorithm, h, paths["rail_parameters"])
    n = sum(1 for name in slaves["rail_left"].vrs if name.startswith("z_wheel["))
    every = int(record_every or sim.get("record_every", 1))
    rec = [r for side in RAILS for r in rail_records(f"rail_{side}", slaves[f"rail_{side}"], n, end_forces=True)]
    recorder = Recorder(rec + vehicle_records(slaves["vehicle"]), every)
    t0 = time.perf_counter()
    report = master.run(T, recorder, progress=progress)
    wall = time.perf_counter() - t0
    cols = result_columns(recorder.result())
    summary = {"rails": {}}
    bands = {}
    for side in RAILS:
        s = summarize(one_rail_view(cols, side), case, h * every)
        bands[side] = s.pop("_bands")
        s.pop("_bands_lateral", None)
        summary["rails"][side] = s
    if note:
        summary["algorithm_note"] = note
    summary.update(run_summary(report, wall, master, algorithm, h, dt))
    summary["inner_rail"] = "left"
    if bands["left"] is not None:
        b = bands["left"].bands
        write_csv(out_dir / "spectrum.csv", {"band_centre_Hz": b.centre_Hz,
                                              **{f"level_{side}_dB": bands[side].level_dB for side in RAILS}})
    write_results(out_dir, cols, csv)
    write_fmu_log(out_dir, master)
    write_metadata(out_dir / "results.json", case,
                   {"job": "simulate", "coupling_form": "contact", "rails": 2, "algorithm": algorithm, "step_s": h,
                    "rail_step_s": dt, "duration_s": T, "record_every": every,
                    "fmus": {k: str(v) for k, v in files.items()}},
                   summary=summary, error=report.error, failed_fmu=report.failed_fmu,
                   failed_time_s=report.failed_time, steps=report.steps)
    try:
        plot_two_rails(out_dir, cols, summary, bands)
    except Exception as exc:                # the results are out; a plot failure is reported, not raised
        summary["plot_error"] = repr(exc)
    return TwoRailResult(out_dir, cols, summary, report)


def monolithic(case: dict, duration: float) -> dict:
    """The monolithic reference of a two-rail case (curvedrail.models.monolithic: the car and both rails
    integrated together, the contact solved implicitly, no FMI): the car in contact coordinates
    (vehicle2s.ContactCoordinates), both rails' tables merged (no kernel between them), each
    rail's roughness as its FMU draws it. As the co-simulation, the rails' static deflection
    under the static loads is the reference position (the contact sees the rail's motion from
    there). Returns t (s), F (N, end of each step, [left wheels, right wheels]), F_static."""
    from curvedrail.models import train_model as tm
    from curvedrail.models.contact_track import CONTACT_PARAMETERS
    from curvedrail.greens import Convolution
    from curvedrail.models.monolithic import MonolithicSolver, merge_tables
    from curvedrail.models.track_model import TrackUnderTrain
    from curvedrail.vehicle import VehicleModel
    from curvedrail.vehicle.two_sided import ContactCoordinates
    from curvedrail.models.two_rail_train import model_from_parameters

    check_two_rails(case)
    pv, n_cars = vehicle_parameters(case)
    rails = rail_parameters(case, static_loads(pv, n_cars))
    s0 = VehicleModel(cases.train_from(case)).wheel_positions(cases.front_position(case))
    n = len(s0)
    tables = [TrackUnderTrain(rails[side], n, cache_dirs=[None]).table for side in RAILS]
    table = merge_tables(tables, np.r_[s0, s0], float(pv["speed"]))
    car = ContactCoordinates(model_from_parameters(pv, n_cars))
    profiles, scale = [], rail_scales(case)
    for side in RAILS:
        p = rails[side]
        c = tm.validate({**{spec.name: p[spec.name] for spec in CONTACT_PARAMETERS},
                         "s_front": p["wheel.s0[1]"], "speed": p["speed"]})
        profiles.append(tm.roughness_from_parameters(c))

    def rough(pos):             # centreline positions of [left, right] wheels -> each rail's roughness
        out = np.zeros(2 * n)
        for k, (side, prof) in enumerate(zip(RAILS, profiles)):
            if prof is not None:
                out[k * n:(k + 1) * n] = prof(np.asarray(pos[k * n:(k + 1) * n]) * scale[side])
        return out

    F_static = car.static_wheel_loads()
    u0 = Convolution(table, initial_forces=F_static).u.copy()
    r0 = rough(np.r_[s0, s0])
    sol = MonolithicSolver(car, table, lambda pos: rough(pos) + (u0 - r0))
    F0 = sol.F.copy()
    out = sol.run(int(round(duration / table.dt)))
    return {"t": np.r_[0.0, out["t_s"]], "F": np.vstack([F0, out["F_N"]]), "F_static": F_static}


class TwoRailResult:
    """What :func:`run_two_rail_simulation` returns: out_dir, columns, summary (``summary['rails']``
    per rail as railcosim.output.outcome.summarize's), the master's report."""

    def __init__(self, out_dir, columns, summary, report):
        self.out_dir, self.columns, self.summary, self.report = out_dir, columns, summary, report

    def summary_text(self) -> str:
        s = self.summary
        lines = [f"results in {self.out_dir}"]
        if self.report.error:
            lines.append(f"STOPPED EARLY: {self.report.error}")
        if s.get("algorithm_note"):
            lines.append(f"note: {s['algorithm_note']}")
        lines.append(f"simulated {s['t_end_s']:.3f} s in {s['wall_s']:.1f} s wall (real-time factor "
                     f"{s['real_time_factor']:.2f}), both rails, {s['algorithm']} at {s['step_s']:g} s; wall time: "
                     + ", ".join(f"{k} {v:.1f} s" for k, v in s.get("wall_split_s", {}).items()))
        for side in RAILS:
            r = s["rails"][side]
            lines.append(
                f"{side} ({'inner' if side == 'left' else 'outer'}) rail: acceleration at the observation point peak "
                f"{r['a_peak_m_per_s2']:.3g} m/s², rms {r['a_rms_m_per_s2']:.3g} m/s² ({r['a_level_dB']:.1f} dB); "
                f"contact force {r['F_min_N'] / 1e3:.2f}..{r['F_peak_N'] / 1e3:.2f} kN, contact lost at "
                f"{r['contact_lost_samples']} samples")
            if "ay_rms_m_per_s2" in r:
                lines.append(f"  lateral: head under the wheels {r['uy_max_m'] * 1e3:.3f} mm outward at most, at the "
                             f"observation point {r['obs_uy_max_m'] * 1e3:.3f} mm, acceleration rms "
                             f"{r['ay_rms_m_per_s2']:.3g} m/s² ({r['ay_level_dB']:.1f} dB)")
        return "\n".join(lines)


def plot_two_rails(out_dir: Path, cols: dict, summary: dict, bands: dict) -> Path:
    """out_dir/two_rails.png: the vertical rail acceleration at the observation point on each rail
    over the pass-by, and its 1/3-octave levels."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7))
    t = cols["time_s"]
    for side, colour in zip(RAILS[::-1], ("C3", "C0")):          # the inner rail drawn over the outer
        name = f"{side} ({'inner' if side == 'left' else 'outer'})"
        s = summary["rails"][side]
        ax1.plot(t, cols[f"obs_a_{side}_m_per_s2"], colour, lw=0.6,
                 label=f"{name}: rms {s.get('a_rms_m_per_s2', float('nan')):.3g} m/s²")
        if bands.get(side) is not None:
            ax2.semilogx(bands[side].bands.centre_Hz, bands[side].level_dB, colour + "o-", ms=3, label=name)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("rail acceleration at obs (m/s², down)")
    ax1.legend()
    ax2.set_xlabel("1/3-octave band centre (Hz)")
    ax2.set_ylabel("level (dB re 1e-6 m/s²)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend()
    fig.tight_layout()
    path = Path(out_dir) / "two_rails.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
