"""The ``simulate`` and ``demo`` jobs: build the FMUs if needed, co-simulate, write, post-process, plot.

Result folder: ``results.h5`` (HDF5, one column per recorded variable, units in the names; also
``results.csv`` with ``csv=True``, one row per recorded step; railcosim.output.results),
``results.json`` (case, versions, algorithm, step, timings, summary, and the error if the run
stopped early), ``spectrum.csv`` (1/3-octave levels of the rail acceleration) and PNG plots.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from ..fmus import build as _build

from .. import cases
from ..cases import DEFAULT_MAPPING, default_duration
from ..fmi.slave import Slave
from ..coupling.master import Connection, Master, Recorder, SubstepRecorder
from ..output.outcome import (SimulationResult, reference_bands, result_columns, spectrum_columns, summarize, unpack_dirs,
                      wall_split)
from ..coupling.pipelined import ALGORITHMS
from ..output.results import write_csv, write_metadata, write_results

#: the master's algorithms and the pipelined one (railcosim.coupling.pipelined)

def ensure_fmus(case: dict, fmu_dir: Path | None = None) -> dict[str, Path]:
    """The case's FMUs (force form): from the FMU cache (railcosim.fmi.fmu_cache; built there unless a
    build of the same case, versions and sources is there), or, with ``fmu_dir``, in that folder
    (built unless the same build is there)."""
    from .build_fmus import build_fmus

    stamp = _build.stamp(case)
    if fmu_dir is None:
        from ..fmi.fmu_cache import cached
        got = cached("force", stamp, lambda d: build_fmus(case, d, forms=["force"]))
        return {k: got[k] for k in ("rail", "vehicle", "ssp") if k in got}
    fmu_dir = Path(fmu_dir)
    stamp_file = fmu_dir / "build-stamp.txt"
    paths = {"rail": fmu_dir / "CurvedRailTrack.fmu", "vehicle": fmu_dir / "MetroTrain.fmu"}
    if stamp_file.exists() and stamp_file.read_text().strip() == stamp and all(p.exists() for p in paths.values()):
        return paths
    built = build_fmus(case, fmu_dir, forms=["force"])
    stamp_file.write_text(stamp)
    return {k: Path(built[k]) for k in paths}


def coupling_mapping(case: dict, vehicle: Slave) -> dict:
    """The vehicle-side names: the defaults, then the case's [coupling.mapping]; an empty string
    leaves that connection out. Our MetroTrain without F_mean falls back to F."""
    user = dict(case.get("coupling", {}).get("mapping", {}))
    unknown = set(user) - set(DEFAULT_MAPPING)
    if unknown:
        raise cases.ParameterError(f"coupling.mapping keys {sorted(unknown)} are invalid: must be among "
                                   f"{sorted(DEFAULT_MAPPING)}")
    m = {**DEFAULT_MAPPING, **user}
    if "force" not in user and m["force"].format(i=1) not in vehicle.vrs:
        m["force"] = "F[{i}]"
    for key in ("interface_displacement", "interface_compliance"):
        if key not in user and m[key].format(i=1) not in vehicle.vrs:
            m[key] = ""
    return m


def connections(rail: Slave, vehicle: Slave, n: int, interface: bool, mapping: dict | None = None) -> list[Connection]:
    """The wiring by variable names (docs/cosimulation.md): the vehicle's mean force over the step -> F, u ->
    u_rail, v -> v_rail; with ``interface`` also the rail's interface model u_free -> u_rail_free,
    C -> C_rail. ``mapping``: the vehicle-side names (see DEFAULT_MAPPING)."""
    m = mapping or coupling_mapping({}, vehicle)
    pairs = [("force", None, "F"), ("rail_displacement", "u", None), ("rail_velocity", "v", None)]
    if interface:
        pairs += [("interface_displacement", "u_free", None), ("interface_compliance", "C", None)]
    con = []
    for i in range(1, n + 1):
        for key, rail_out, rail_in in pairs:
            name = m.get(key, "")
            if not name:
                continue
            veh = name.format(i=i)
            if rail_in:
                con.append(Connection("vehicle", veh, "rail", f"{rail_in}[{i}]"))
            else:
                con.append(Connection("rail", f"{rail_out}[{i}]", "vehicle", veh))
    return con


def lateral_connections(rail: Slave, vehicle: Slave, n: int) -> list[Connection]:
    """Both planes: the vehicle's Fy[i] -> the rail's Fy[i] (lateral forces on the rail head), when
    both FMUs have them (else none: the rail keeps its Fy start values)."""
    if "Fy[1]" in rail.vrs and "Fy[1]" in vehicle.vrs:
        return [Connection("vehicle", f"Fy[{i}]", "rail", f"Fy[{i}]") for i in range(1, n + 1)]
    return []


def vehicle_has_substeps(vehicle: Slave, K: int) -> bool:
    var = vehicle.variables.get("coupling.substeps")
    return var is not None and f"F_sub[1,{K}]" in vehicle.vrs and f"C_rail_sub[1,{K},{K}]" in vehicle.vrs


def _n_wheels(slave: Slave) -> int:
    return sum(1 for name in slave.vrs if name.startswith("F[") and name.endswith("]"))


def vehicle_substep_parameters(vehicle, h: float) -> dict:
    """With the interface model the vehicle must take the communication step in one substep (the
    rail's promise is for the mean force of the whole step; with several substeps the coupling
    error grows from 0.4 % to 22 % at 2e-4 s, bench/coupling_table.md): for a step longer than the
    vehicle FMU's default solver.h_max, set solver.h_max = h."""
    var = vehicle.variables.get("solver.h_max")
    if var is None or var.start is None or h <= float(var.start) * (1.0 + 1e-9):
        return {}
    return {"vehicle": {"solver.h_max": h}}


def _pipelined_master(rail, vehicle, n, con, use_interface, mapping, h, params=None):
    """The pipelined algorithm's master (``rail``: a RemoteSlave to run the rail in a worker process)."""
    from ..coupling.pipelined import PipelinedMaster

    need = [f"{q}[{i}]" for q in ("u_free2", "C2_lag1", "C2") for i in range(1, n + 1)]
    if not use_interface or any(x not in rail.vrs for x in need):
        rail.terminate()
        raise cases.ParameterError("simulation.algorithm = 'pipelined' is invalid here: it needs the rail's interface "
                                   "model (u_free2[i], C2_lag1[i], C2[i]) and a vehicle with the interface inputs "
                                   "(coupling.mapping interface_displacement, interface_compliance)")
    wheels = range(1, n + 1)
    roles = {"force": [mapping["force"].format(i=i) for i in wheels], "rail_force": [f"F[{i}]" for i in wheels],
             "u_rail": [mapping["rail_displacement"].format(i=i) for i in wheels],
             "v_rail": [mapping["rail_velocity"].format(i=i) for i in wheels] if mapping.get("rail_velocity") else None,
             "u_rail_free": [mapping["interface_displacement"].format(i=i) for i in wheels],
             "C_rail": [mapping["interface_compliance"].format(i=i) for i in wheels]}
    roles.update({q: [f"{q}[{i}]" for i in wheels] for q in ("u", "u_free", "C", "u_free2", "C2_lag1", "C2")})
    return PipelinedMaster({"rail": rail, "vehicle": vehicle}, con, roles, step=h, parameters=params)


def substep_connections(n: int, K: int) -> list[Connection]:
    """The wiring of the substep interface (communication step of K internal steps of the rail):
    the vehicle's F_sub -> the rail's F_sub, the rail's u -> u_rail, u_free_sub -> u_rail_free_sub,
    C_sub -> C_rail_sub; grouped by variable (each FMU exchanges a few contiguous runs)."""
    W, Ks = range(1, n + 1), range(1, K + 1)
    con = [Connection("vehicle", f"F_sub[{i},{k}]", "rail", f"F_sub[{i},{k}]") for i in W for k in Ks]
    con += [Connection("rail", f"u[{i}]", "vehicle", f"u_rail[{i}]") for i in W]
    con += [Connection("rail", f"u_free_sub[{i},{k}]", "vehicle", f"u_rail_free_sub[{i},{k}]") for i in W for k in Ks]
    con += [Connection("rail", f"C_sub[{i},{k},{j}]", "vehicle", f"C_rail_sub[{i},{k},{j}]")
            for i in W for k in Ks for j in range(1, k + 1)]
    return con


def _resolve_substeps(case, sim, substeps, algorithm, asked, use_interface):
    """(K, note): the substeps of the run (0: one internal step per communication step). They
    need Gauss–Seidel (sequential or pipelined) with the interface model: an explicit
    ``substeps`` that cannot run is an error, the case's own value gives way (with a note)."""
    from ..fmus.build import substeps_of

    K = substeps_of({"simulation": {"substeps": sim.get("substeps", 0) if substeps is None else substeps}})
    if K and (algorithm not in ("gauss-seidel", "pipelined") or not use_interface):
        return _substeps_conflict(K, substeps is not None, f"algorithm {algorithm!r}, interface model {use_interface}")
    return K, None


def _substeps_conflict(K: int, explicit: bool, got: str):
    why = (f"simulation.substeps = {K} (a communication step of {K} internal steps of the rail) needs "
           f"algorithm 'pipelined' or 'gauss-seidel' with the rail's interface model and a vehicle FMU with the "
           f"substep interface (coupling.substeps, u_rail_free_sub, C_rail_sub, F_sub)")
    if explicit:
        raise cases.ParameterError(f"{why}; got {got}")
    return 0, f"{why}; got {got}: ran with one internal step per communication step"


def own_table_links(rail, vehicle, n: int, K: int) -> dict | None:
    """The rail FMU's own-kernel table (calculated parameters own.*) and the vehicle parameters
    rail_own.* it is copied to, as {"M": (src, dst), "table": (src names, dst names)}; None if
    either FMU lacks them or their sizes differ (the master then sends C_sub every step)."""
    M = sum(1 for x in rail.vrs if x.startswith("own.C[")) // max(K, 1)
    if not M or "rail_own.M" not in vehicle.vrs or f"rail_own.C[{M},{K}]" not in vehicle.vrs \
            or f"rail_own.C[{M + 1},1]" in vehicle.vrs:
        return None
    src = ["own.dt"] + [f"own.phase0[{i}]" for i in range(1, n + 1)]
    src += [f"own.C[{p},{lag}]" for p in range(1, M + 1) for lag in range(1, K + 1)]
    return {"M": ("own.M", "rail_own.M"), "table": (src, ["rail_" + x for x in src])}


def _pipelined_substep_master(rail, vehicle, n, K, con, h, params):
    """The pipelined algorithm with the substep interface (railcosim.coupling.pipelined.PipelinedSubstepMaster)."""
    from ..coupling.pipelined import PipelinedSubstepMaster

    W, Ks = range(1, n + 1), range(1, K + 1)
    tri = [(k, j) for k in Ks for j in range(1, k + 1)]

    def names(u, uf, C):
        return ([f"{u}[{i}]" for i in W] + [f"{uf}[{i},{k}]" for i in W for k in Ks]
                + [f"{C}[{i},{k},{j}]" for i in W for k, j in tri])
    if f"u_next[{n}]" not in rail.vrs:
        rail.terminate()
        raise cases.ParameterError(f"simulation.algorithm = 'pipelined' with simulation.substeps = {K} is invalid with "
                                   f"this rail FMU: it has no u_next[i], u_free_sub_next, C_sub_next")
    lat = [(c.src_var, c.dst_var) for c in con if c.dst_var.startswith("Fy[")]     # sent with the forces
    roles = {"F_veh": [f"F_sub[{i},{k}]" for i in W for k in Ks] + [a for a, _ in lat],
             "F_rail": [f"F_sub[{i},{k}]" for i in W for k in Ks] + [b for _, b in lat],
             "veh_in": names("u_rail", "u_rail_free_sub", "C_rail_sub"),
             "early": names("u_next", "u_free_sub_next", "C_sub_next")[:n * (K + 1)],
             "C_next": names("u_next", "u_free_sub_next", "C_sub_next")[n * (K + 1):],
             "first": names("u", "u_free_sub", "C_sub")}
    roles["own"] = own_table_links(rail, vehicle, n, K)
    return PipelinedSubstepMaster({"rail": rail, "vehicle": vehicle}, con, roles, K, step=h, parameters=params)


def run_simulation(case_name, out_dir: Path, algorithm: str | None = None, step: float | None = None,
                   duration: float | None = None, record_every: int | None = None, progress: bool = True,
                   fmu_dir: Path | None = None, interface: bool | None = None,
                   rail_process: bool = True, substeps: int | None = None, form: str | None = None,
                   csv: bool = False, histories: bool = True, link_fmus: bool = True) -> SimulationResult:
    """Co-simulate the case's rail and vehicle FMUs (``curvedrail simulate``); write results,
    spectra and plots. A case with ``[track] rails = 2`` runs on both rails (:mod:`.two_rails`),
    one of the contact form in :mod:`.contact_form`. Arguments left None take the case's values.

    Parameters
    ----------
    case_name : str, path or dict
        A shipped case's name, a TOML file, or the parsed case.
    out_dir : path
        Folder of the results (made if needed).
    algorithm : str, optional
        'jacobi', 'gauss-seidel', 'iterative' or 'pipelined' (the force form).
    step : float, optional
        The rail's internal step (s), also the communication step unless ``substeps`` > 0; snapped
        to the rail's lattice (both reported).
    duration : float, optional
        Simulated time (s).
    record_every : int, optional
        Record every that many communication steps.
    progress : bool
        A progress bar (tqdm).
    fmu_dir : path, optional
        Build or take the FMUs there instead of the FMU cache.
    interface : bool, optional
        Use the rail's interface model (force form).
    rail_process : bool
        With the pipelined algorithm, the rail FMU in a worker process (else in this one,
        sequentially: the same numbers).
    substeps : int, optional
        K internal steps per communication step through the substep interface model.
    form : {'force', 'contact'}, optional
        The coupling form.
    csv : bool
        results.csv besides results.h5.
    histories : bool
        False: neither, nor the plots (results.json and spectrum.csv only).
    link_fmus : bool
        Hard links to the cached FMUs in out_dir/fmus.

    Returns
    -------
    SimulationResult
        The result columns, the summary (railcosim.output.outcome) and the master's report; what
        was computed before a failure is written and returned too.
    """
    case = cases.load_case(case_name) if not isinstance(case_name, dict) else case_name
    if form is not None:
        case = {**case, "coupling": {**case.get("coupling", {}), "form": form}}
    from .two_rails import rails_of
    if rails_of(case) == 2:
        from .two_rails import run_two_rail_simulation
        return run_two_rail_simulation(case, out_dir, algorithm, step, duration, record_every, progress, fmu_dir, csv)
    if _build.form_of(case) == "contact":
        from .contact_form import run_contact_simulation
        return run_contact_simulation(case, out_dir, algorithm, step, duration, record_every, progress, fmu_dir, csv)
    sim = dict(case.get("simulation", {}))
    asked = algorithm
    algorithm = algorithm or sim.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise cases.ParameterError(f"simulation.algorithm = {algorithm!r} is invalid: must be one of {ALGORITHMS}")
    K, note = _resolve_substeps(case, sim, substeps, algorithm, asked,
                                interface if interface is not None else bool(sim.get("interface", True)))
    h_asked = cases.v.positive("step" if step is not None else "[simulation] dt_s",
                               step if step is not None else sim.get("dt_s", 1e-4))
    h = _build.lattice_step(case, h_asked)
    if step is not None or h != h_asked or K != sim.get("substeps", 0):   # what the FMUs are built for
        case = json.loads(json.dumps(case))
        case.setdefault("simulation", {})["dt_s"] = h
        case["simulation"]["substeps"] = K
    dt_rail, h = h, h * max(K, 1)               # the rail's internal step, the communication step
    if duration is not None:
        T = cases.v.positive("duration", duration)
    else:
        T = cases.v.nonnegative("[simulation] duration_s", sim.get("duration_s", 0.0)) or default_duration(case)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    job = {}                                        # wall time of the job's phases (s)
    tick = time.perf_counter()
    paths = ensure_fmus(case, Path(fmu_dir) if fmu_dir else None)
    if not fmu_dir and link_fmus:                   # the cached build, linked into the result folder
        from ..fmi.fmu_cache import link_into
        link_into(paths, out_dir / "fmus")
    own = case.get("coupling", {}).get("vehicle_fmu")
    if own:   # a vehicle FMU from elsewhere: it must carry the case's train geometry (wheel positions)
        paths["vehicle"] = Path(own)
        if not paths["vehicle"].is_file():
            raise cases.ParameterError(f"coupling.vehicle_fmu = {own!r} is invalid: no such file")
    unpack = unpack_dirs(paths, out_dir)             # not in a system temp folder
    vehicle = Slave.load("vehicle", paths["vehicle"], unpack["vehicle"])
    mapping = coupling_mapping(case, vehicle)
    use_interface = interface if interface is not None else bool(sim.get("interface", True))
    use_interface = use_interface and bool(mapping["interface_displacement"]) and bool(mapping["interface_compliance"])
    if K and not (use_interface and vehicle_has_substeps(vehicle, K)):   # built for K, runs with one
        K, note = _substeps_conflict(K, substeps is not None, "a vehicle FMU or mapping without it")
        h = dt_rail
    if algorithm == "pipelined" and not use_interface and asked is None:   # the case's default cannot run
        algorithm = "gauss-seidel"
        note = "; ".join(x for x in (note, "the case's algorithm 'pipelined' needs the rail's interface model "
                                           "connected to the vehicle (coupling.mapping interface_displacement and "
                                           "interface_compliance, simulation.interface): ran 'gauss-seidel'") if x)
    if algorithm == "pipelined" and rail_process:   # the rail in its worker process (which extracts it)
        from ..fmi.remote import RemoteSlave
        rail = RemoteSlave.load("rail", paths["rail"], unpack["rail"])
    else:
        rail = Slave.load("rail", paths["rail"], unpack["rail"])
    n = _n_wheels(rail)
    con = substep_connections(n, K) if K else connections(rail, vehicle, n, use_interface, mapping)
    con += lateral_connections(rail, vehicle, n)
    params = vehicle_substep_parameters(vehicle, dt_rail) if use_interface else {}
    if K:
        params = {"rail": {"coupling.substeps": K},
                  "vehicle": {**params.get("vehicle", {}), "coupling.substeps": K}}
    if algorithm == "pipelined" and K:
        master = _pipelined_substep_master(rail, vehicle, n, K, con, h, params)
    elif algorithm == "pipelined":
        master = _pipelined_master(rail, vehicle, n, con, use_interface, mapping, h, params)
        rail = master.slaves["rail"]
    else:
        master = Master({"rail": rail, "vehicle": vehicle}, con, order=["vehicle", "rail"],
                        init_order=["rail", "vehicle"], algorithm=algorithm, step=h, parameters=params)
    every = int(record_every or sim.get("record_every", 1))
    rec_vars = ([("rail", f"u[{i}]") for i in range(1, n + 1)] + [("rail", f"F[{i}]") for i in range(1, n + 1)]
                + [("rail", f"{q}[{i}]") for q in ("uy", "phi") for i in range(1, n + 1) if f"{q}[{i}]" in rail.vrs]
                + [("rail", "obs.u"), ("rail", "obs.v"), ("rail", "obs.a")]
                + [("rail", q) for q in ("obs.uy", "obs.vy", "obs.ay") if q in rail.vrs]
                + [("vehicle", name) for name in vehicle.vrs if name.startswith(("car[", "contact_lost["))
                   and vehicle.variables[name].causality == "output" and vehicle.types[name] == "Real"])
    if K:   # a row per internal step: the rail's outputs after each, the vehicle's interpolated
        # the forces from the vehicle's F_sub (read for the coupling anyway), not the rail's inputs
        rec_vars = [x for x in rec_vars if not (x[0] == "rail" and x[1].startswith("F["))]
        rec_vars = [("vehicle", f"F_mean[{i}]") for i in range(1, n + 1)] + rec_vars
        sub = {("rail", f"u[{i}]"): [f"u_sub[{i},{k}]" for k in range(1, K + 1)] for i in range(1, n + 1)}
        sub.update({("vehicle", f"F_mean[{i}]"): [f"F_sub[{i},{k}]" for k in range(1, K + 1)] for i in range(1, n + 1)})
        sub.update({("rail", q): [f"{q}_sub[{k}]" for k in range(1, K + 1)] for q in ("obs.u", "obs.v", "obs.a")})
        sub.update({("rail", q): [f"{q}_sub[{k}]" for k in range(1, K + 1)] for q in ("obs.uy", "obs.vy", "obs.ay")
                    if f"{q}_sub[1]" in rail.vrs})
        recorder = SubstepRecorder(rec_vars, every, substeps=K, sub_names=sub,
                                   hold=frozenset(x for x in rec_vars if x[1].startswith("contact_lost[")))
    else:
        recorder = Recorder(rec_vars, every)
    t0 = time.perf_counter()
    job["FMUs (build or cache) and loading"] = t0 - tick
    report = master.run(T, recorder, progress=progress)
    wall = time.perf_counter() - t0
    job["co-simulation"] = wall
    tick = time.perf_counter()
    cols = result_columns(recorder.result())
    summary = summarize(cols, case, (dt_rail if K else h) * every)
    if "uy_max_m" in summary:
        from curvedrail.vehicle import VehicleModel

        Y, a_nc, h_d = _build.curving_forces(case, VehicleModel(cases.train_from(case)).static_wheel_loads())
        summary["curving"] = {"Y_N": Y.tolist(), "a_nc_m_per_s2": a_nc, "cant_deficiency_m": h_d,
                              "model": "quasi-static, Y_i = Q_i a_nc / g (curvedrail.vehicle.curving)"}
    if note:
        summary["algorithm_note"] = note
    summary.update({"t_end_s": report.t_end, "wall_s": wall, "real_time_factor": wall / max(report.t_end, 1e-12),
                    "algorithm": algorithm, "step_s": h, "interface_model": use_interface, "substeps": K,
                    "rail_step_s": dt_rail, "own_kernel_table": bool(getattr(master, "own_table", False)),
                    "fmu_wall_s": report.step_wall_s, "wall_split_s": wall_split(wall, report, master)})
    bands = summary.pop("_bands")
    bands_lateral = summary.pop("_bands_lateral", None)
    reference = reference_bands(case, cols, dt_rail, (dt_rail if K else h) * every, bands, summary) if histories else None
    if bands is not None:
        write_csv(out_dir / "spectrum.csv", spectrum_columns(bands, reference, bands_lateral))
    job["spectra and summary"] = time.perf_counter() - tick
    plots = None
    if histories:                                    # the plots beside the results (plots.PlotJob)
        from ..output.plots import PlotJob
        plots = PlotJob(out_dir, cols, summary, bands, case, reference, bands_lateral)
    tick = time.perf_counter()
    if histories:
        write_results(out_dir, cols, csv)
    (out_dir / "fmu_log.txt").write_text("".join(f"{name}: {line}\n" for name in ("rail", "vehicle")
                                                 for line in master.slaves[name].log))
    results_s = time.perf_counter() - tick
    summary["job_split_s"] = job                     # wall time of the job's phases (s)

    def metadata():
        write_metadata(out_dir / "results.json", case,
                       {"job": "simulate", "algorithm": algorithm, "step_s": h, "step_requested_s": h_asked,
                        "substeps": K, "rail_step_s": dt_rail,
                        "duration_s": T, "record_every": every,
                        "interface_model": use_interface, "fmus": {k: str(v) for k, v in paths.items()}},
                       summary=summary, error=report.error, failed_fmu=report.failed_fmu,
                       failed_time_s=report.failed_time, steps=report.steps)
    job["results"] = results_s
    metadata()                                       # the results are out before the plots are awaited
    if plots is not None:
        tick = time.perf_counter()
        err = plots.finish()
        if err:
            summary["plot_error"] = err
        job["plots (the rest after the results)"] = time.perf_counter() - tick
        summary["plots_wall_s"] = plots.wall_s       # the whole plotting, beside the results
        metadata()
    return SimulationResult(out_dir, cols, summary, report)


# ----------------------------------------------------------------------------------------------
# The input of a run, checked before anything is built or written
# ----------------------------------------------------------------------------------------------
#: Most communication steps of one run, and fewest recorded samples (the summary's spectra and
#: pass-by figures need some; run_simulation itself takes any duration).
MAX_STEPS = 10_000_000
MIN_SAMPLES = 16


def _source(flag: str, value, key: str, sim: dict, default):
    """(name for messages, value): the flag if given, else the case's [simulation] key."""
    if value is not None:
        return flag, value
    return cases.label("simulation", key), sim.get(key, default)


def check_simulation(case: dict, algorithm=None, step=None, duration=None, substeps=None, record_every=None,
                     flags: dict | None = None, form: str | None = None) -> dict:
    """Every input of :func:`run_simulation` for ``case`` and the command-line overrides, checked
    without building or computing anything; ParameterError naming the first bad one (flags by
    their names, ``flags`` maps the arguments to them). Returns the resolved settings."""
    from curvedrail.models import train_model

    from ..fmus.build import form_of, substeps_of

    fl = {"algorithm": "--algorithm", "step": "--step", "duration": "--duration", "substeps": "--substeps",
          "record_every": "--record-every", **(flags or {})}
    cases.check_keys(case)
    form = form if form is not None else form_of(case)
    from .two_rails import check_two_rails, rails_of, vehicle_parameters
    if rails_of(case) == 2:
        check_two_rails({**case, "coupling": {**case.get("coupling", {}), "form": form}})
        vehicle_parameters(case)
    _build.check_fmu_inputs(case)
    sim = case.get("simulation", {})
    if form == "contact":
        out = _check_contact(case, algorithm, step, duration, record_every, fl)
        if rails_of(case) == 2 and algorithm is None:      # railcosim.jobs.two_rails' default
            out["algorithm"] = sim.get("algorithm") if sim.get("algorithm") in ("jacobi", "gauss-seidel") else \
                "gauss-seidel"
        return out
    name, alg = _source(fl["algorithm"], algorithm, "algorithm", sim, "gauss-seidel")
    if alg not in ALGORITHMS:
        raise cases.ParameterError(f"{name} = {alg!r} is invalid: must be one of {list(ALGORITHMS)}")
    name, K = _source(fl["substeps"], substeps, "substeps", sim, 0)
    with cases.case_names(extra={"simulation.substeps": name}):
        K = substeps_of({"simulation": {"substeps": K}})
    use_interface = bool(sim.get("interface", True))
    with cases.case_names(extra={"simulation.substeps": name}):
        _resolve_substeps(case, sim, substeps, alg, algorithm, use_interface)
    # the rail's internal step becomes the vehicle's internal step (vehicle_substep_parameters):
    # the range of the vehicle's solver.h_max applies
    name, h_asked = _source(fl["step"], step, "dt_s", sim, 1e-4)
    with cases.case_names(extra={"solver.h_max": name}):
        train_model._check(train_model._SPECS["solver.h_max"], h_asked)
        dt_rail = _build.lattice_step(case, float(h_asked))
        if dt_rail != h_asked:
            train_model._check(train_model._SPECS["solver.h_max"], dt_rail)
    # the range of the Green's functions' tolerance (curvedrail.models.track_model.TrackUnderTrain)
    cases.v.in_range(cases.label("simulation", "tol"), sim.get("tol", 1e-3), 0.0, 0.1, lo_open=True)
    h = dt_rail * max(K, 1)
    every = _record_every(case, record_every, fl["record_every"])
    name, T = _duration(case, duration, fl["duration"])
    dt_rec = (dt_rail if K else h) * every
    _check_duration(case, name, duration, T, dt_rec, h)
    _check_coupling(case)
    return {"algorithm": alg, "substeps": K, "step_s": h, "rail_step_s": dt_rail, "duration_s": T,
            "record_every": every}


def _record_every(case: dict, record_every, flag: str) -> int:
    name, every = _source(flag, record_every, "record_every", case.get("simulation", {}), 1)
    if isinstance(every, bool) or not isinstance(every, int) or not 1 <= every <= MAX_STEPS:
        raise cases.ParameterError(f"{name} = {every!r} is invalid: must be an integer in [1, {MAX_STEPS}]")
    return every


def _duration(case: dict, duration, flag: str) -> tuple[str, float]:
    if duration is not None:
        return flag, cases.positive(flag, duration)
    name = cases.label("simulation", "duration_s")
    return name, cases.v.nonnegative(name, case.get("simulation", {}).get("duration_s", 0.0)) or default_duration(case)


def _check_contact(case: dict, algorithm, step, duration, record_every, fl) -> dict:
    """The contact form's settings (railcosim.jobs.contact_form): its algorithms, the communication
    step ([coupling] step_s or --step, > 0; the internal step [simulation] dt_s)."""
    from .contact_form import ALGORITHMS as CONTACT_ALGORITHMS

    if algorithm is not None and algorithm not in CONTACT_ALGORITHMS:
        raise cases.ParameterError(f"{fl['algorithm']} = {algorithm!r} is invalid with [coupling] form = 'contact': "
                                   f"must be one of {list(CONTACT_ALGORITHMS)}")
    name = fl["step"] if step is not None else cases.label("coupling", "step_s")
    if step is not None or "step_s" in case.get("coupling", {}):
        cases.positive(name, step if step is not None else case["coupling"]["step_s"])
    cases.positive(cases.label("simulation", "dt_s"), case.get("simulation", {}).get("dt_s", 1e-4))
    dt, h = _build.contact_steps(case, step)
    from curvedrail.vehicle import VehicleModel

    from ..fmus.build import rail_contact_parameters_from_case
    model = VehicleModel(cases.train_from(case))
    with cases.case_names(extra={"train.contact_offset_m": cases.label("train", "contact_offset_m")}):
        rail_contact_parameters_from_case(case, model.wheel_positions(cases.front_position(case)),
                                          model.static_wheel_loads())
    every = _record_every(case, record_every, fl["record_every"])
    name, T = _duration(case, duration, fl["duration"])
    _check_duration(case, name, duration, T, h * every, h)
    _check_coupling(case)
    return {"algorithm": algorithm or "jacobi", "substeps": 0, "step_s": h, "rail_step_s": dt, "duration_s": T,
            "record_every": every}


def _check_duration(case, name, duration, T, dt_rec, h):
    sim = case.get("simulation", {})
    if not MIN_SAMPLES * dt_rec <= T <= MAX_STEPS * h:
        shown = T if duration is not None or sim.get("duration_s") else sim.get("duration_s", 0.0)
        why = "" if shown == T else f" (the default: {T:.6g} s, the whole train past the observation point)"
        raise cases.ParameterError(
            f"{name} = {shown!r}{why} is invalid: must be in [{MIN_SAMPLES * dt_rec:.6g}, {MAX_STEPS * h:.6g}] s "
            f"({MIN_SAMPLES} recorded samples of {dt_rec:.6g} s to {MAX_STEPS:g} steps of {h:.6g} s)")


def _check_coupling(case):
    coupling = case.get("coupling", {})
    own = coupling.get("vehicle_fmu")
    if own is not None and not Path(own).is_file():
        raise cases.ParameterError(f"[coupling] vehicle_fmu = {own!r} is invalid: no such file (a relative path is "
                                   f"taken from the case file's folder)")
    for key, value in coupling.get("mapping", {}).items():
        try:
            value.format(i=1)
        except (KeyError, IndexError, ValueError):
            raise cases.ParameterError(f"[coupling.mapping] {key} = {value!r} is invalid: must be a variable name "
                                       f"with {{i}} for the wheel number, e.g. 'F[{{i}}]', or ''") from None
