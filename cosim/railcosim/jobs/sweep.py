"""`curvedrail sweep`: a parameter study, every point an independent co-simulation on Dask distributed.

The sweep description is a ``[sweep]`` table in the case file, or the same table in a file of its
own (``--sweep FILE``)::

    [sweep]
    mode = "grid"            # "grid": full factorial; "zip": the i-th values of every parameter together
    seeds = 3                # optional: roughness.seed takes 3 values (the case's seed, +1, +2), or a list;
                             # crossed with every point in both modes (Monte-Carlo repetitions)
    [sweep.parameters]       # dotted paths into the case; the key must exist in the case
    "train.speed_m_per_s" = [10.0, 12.5, 15.625]   # a list of values (speed x step must fit the rail lattice)
    "track.support.pad.k_N_per_m" = { start = 2e7, stop = 8e7, num = 4 }  # linspace, ends included
    "track.support.pad.c_Ns_per_m" = { start = 1e4, stop = 1e5, num = 3, spacing = "log" }

A point is the base case with its parameter values set; it runs as :func:`run_simulation` with
the sweep's settings (step, duration, ...) folded into the case's [simulation] table. Its folder is
``DIR/points/<key>/`` (key: a hash of the point's case sections track, train, roughness,
observation and simulation), holding run_simulation's results plus ``point.json`` (parameters,
status, error, wall time, summary). Rerunning skips points whose point.json says ``ok``; failed
points run again. ``DIR/summary.csv`` has one row per point, ``DIR/sweep_<parameter>.png`` the key
figures against each swept parameter, ``DIR/sweep.json`` the case, sweep, settings and versions.

Green's functions: the tables a point needs are named by the same cache keys the rail FMU uses
(greens.table_key, greens.observation_key). The client groups the points by those keys and submits
one task per distinct table (distinct tables are computed in parallel, each exactly once, into the
user cache, CURVEDRAIL_CACHE); a point's task depends on the tasks of its tables, so its FMU build
only loads them. On top of that every table computation (and every point's FMU build) holds an
exclusive lock file ``<cache>/<table>.lock`` (fcntl.flock), so that two sweeps sharing a cache, or
a point whose table task failed, never compute the same table at the same time. On a cluster of
several hosts the cache must be on a shared file system for the tables to be shared between hosts.
"""
from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from curvedrail._validate import ParameterError

from .. import cases

#: Case sections that determine a point (and its key).
SECTIONS = ("track", "train", "roughness", "observation", "simulation")
MODES = ("grid", "zip")
RANGE_KEYS = {"start", "stop", "num", "spacing"}
#: Most points of one sweep (every point is a co-simulation; each is checked before the first runs).
MAX_POINTS = 1000
#: Summary figures per point (columns of summary.csv, before the band levels).
FIGURES = ("a_peak_m_per_s2", "a_rms_m_per_s2", "a_level_dB", "F_peak_N", "F_min_N", "F_dyn_rms_N")


# ----------------------------------------------------------------------------------------------
# The sweep description
# ----------------------------------------------------------------------------------------------
@dataclass
class Sweep:
    """Named parameters (dotted paths) and their values; ``points()`` lists the parameter sets."""

    parameters: dict[str, list]
    mode: str = "grid"

    def points(self) -> list[dict]:
        names = list(self.parameters)
        if not names:
            return [{}]
        if self.mode == "grid":
            combos = itertools.product(*(self.parameters[n] for n in names))
        else:
            combos = zip(*(self.parameters[n] for n in names))
        return [dict(zip(names, c)) for c in combos]


def _flatten(table: dict, prefix: str = "") -> dict:
    """{'train': {'speed_m_per_s': [...]}} and {'train.speed_m_per_s': [...]} both -> dotted keys;
    a table whose keys are among start/stop/num/spacing is a range, not a level of nesting."""
    out = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and not (set(v) <= RANGE_KEYS and "num" in v):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def _values(name: str, spec) -> list:
    where = f"sweep.parameters.{name}"
    if isinstance(spec, dict):
        missing = {"start", "stop", "num"} - set(spec)
        if missing:
            raise ParameterError(f"{where} = {spec!r} is invalid: a range needs start, stop and num")
        unknown = sorted(set(spec) - RANGE_KEYS)
        if unknown:
            raise ParameterError(f"{where}.{unknown[0]} is invalid: a range has start, stop, num and spacing")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_POINTS:
            raise ParameterError(f"{where}.num = {num!r} is invalid: must be an integer in [1, {MAX_POINTS}]")
        a, b = cases.finite(f"{where}.start", spec["start"]), cases.finite(f"{where}.stop", spec["stop"])
        spacing = spec.get("spacing", "linear")
        if spacing == "linear":
            vals = np.linspace(a, b, num)
        elif spacing == "log":
            if not (a > 0 and b > 0):
                raise ParameterError(f"{where} = {spec!r} is invalid: a log range needs start, stop > 0")
            vals = np.geomspace(a, b, num)
        else:
            raise ParameterError(f"{where}.spacing = {spacing!r} is invalid: must be 'linear' or 'log'")
        return [float(x) for x in vals]
    vals = list(spec) if isinstance(spec, (list, tuple)) else [spec]
    if not 1 <= len(vals) <= MAX_POINTS:
        raise ParameterError(f"{where} = {cases._short(vals)} is invalid: needs 1 to {MAX_POINTS} values")
    for x in vals:
        if not isinstance(x, (int, float, str, bool)):
            raise ParameterError(f"{where} value {x!r} is invalid: must be a number, string or boolean")
    return vals


def _lookup(case: dict, path: str):
    """(table, key) of a dotted path into the case; the key must exist (roughness.seed may be new)."""
    parts = path.split(".")
    if parts[0] not in SECTIONS:
        raise ParameterError(f"sweep parameter {path!r} is invalid: must start with one of {SECTIONS}")
    table = case
    for i, p in enumerate(parts[:-1]):
        nxt = table.get(p, {} if path == "roughness.seed" else None)
        if not isinstance(nxt, dict):
            raise ParameterError(f"sweep parameter {path!r} is invalid: {'.'.join(parts[:i + 1])} is not a table of the case")
        table.setdefault(p, nxt)
        table = nxt
    if parts[-1] not in table and path != "roughness.seed":
        raise ParameterError(f"sweep parameter {path!r} is invalid: {parts[-1]!r} is not in the case's "
                             f"[{'.'.join(parts[:-1])}] table (add it with its base value)")
    return table, parts[-1]


def parse_sweep(spec: dict, case: dict) -> Sweep:
    """The validated Sweep of a [sweep] table (``spec``) for the base ``case``."""
    if "sweep" in spec and isinstance(spec["sweep"], dict):
        spec = spec["sweep"]
    unknown = set(spec) - {"mode", "parameters", "seeds", "histories"}
    if unknown:
        raise ParameterError(f"sweep.{sorted(unknown)[0]} is invalid: the [sweep] table has mode, seeds, histories "
                             f"and parameters")
    if not isinstance(spec.get("histories", False), bool):
        raise ParameterError(f"sweep.histories = {spec['histories']!r} is invalid: must be true or false")
    mode = spec.get("mode", "grid")
    if mode not in MODES:
        raise ParameterError(f"sweep.mode = {mode!r} is invalid: must be one of {MODES}")
    params = {name: _values(name, v) for name, v in _flatten(spec.get("parameters", {})).items()}
    probe = json.loads(json.dumps(case))
    for name in params:
        _lookup(probe, name)
    if mode == "zip" and len({len(v) for v in params.values()}) > 1:
        raise ParameterError("sweep.mode = 'zip' is invalid for parameters of different lengths: "
                             + ", ".join(f"{k} ({len(v)})" for k, v in params.items()))
    sweep = Sweep(params, mode)
    n_points = math.prod(len(v) for v in params.values()) if mode == "grid" else len(next(iter(params.values()), [0]))
    if n_points > MAX_POINTS:
        raise ParameterError(f"sweep.parameters = {n_points} points is invalid: must be at most {MAX_POINTS} points")
    seeds = spec.get("seeds")
    if seeds is not None:
        if "roughness.seed" in params:
            raise ParameterError("sweep.seeds is invalid together with the parameter 'roughness.seed': give one of them")
        if str(case.get("roughness", {}).get("type", "none")) == "none":
            raise ParameterError("sweep.seeds is invalid: the case's roughness.type is 'none' (no random roughness)")
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if not 1 <= seeds * n_points <= MAX_POINTS:
                raise ParameterError(f"sweep.seeds = {seeds!r} is invalid: must be >= 1 or a list of seeds, at most "
                                     f"{MAX_POINTS} points with the parameters' {n_points}")
            base = int(case.get("roughness", {}).get("seed", 1))
            seeds = list(range(base, base + seeds))
        elif not (isinstance(seeds, list) and seeds and all(isinstance(s, int) and not isinstance(s, bool)
                                                            for s in seeds) and len(seeds) * n_points <= MAX_POINTS):
            raise ParameterError(f"sweep.seeds = {cases._short(seeds)} is invalid: must be a count or a list of "
                                 f"integers, at most {MAX_POINTS} points with the parameters' {n_points}")
        sweep = _SeededSweep(params, mode, list(seeds))
    return sweep


@dataclass
class _SeededSweep(Sweep):
    seeds: list = field(default_factory=list)

    def points(self) -> list[dict]:
        return [dict(p, **{"roughness.seed": s}) for p in super().points() for s in self.seeds]


def point_case(case: dict, params: dict, settings: dict | None = None) -> dict:
    """The base case with the point's parameter values and the run settings folded in."""
    out = json.loads(json.dumps({k: v for k, v in case.items() if k != "sweep"}))
    for name, value in params.items():
        table, key = _lookup(out, name)
        table[key] = value
    sim = out.setdefault("simulation", {})
    for key, value in (settings or {}).items():
        if value is not None:
            sim[key] = value
    return out


def point_key(case: dict) -> str:
    """Hash of the point's case sections (everything that determines its co-simulation)."""
    spec = json.dumps({k: case.get(k) for k in SECTIONS}, sort_keys=True)
    return hashlib.sha256(spec.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------------------
# Green's function tables: one task per distinct table, and lock files
# ----------------------------------------------------------------------------------------------
def table_specs(case: dict) -> dict:
    """The Green's function tables a point's rail FMU needs: {file name: (kind, arguments)}, named
    by the same keys as the cache of the rail FMU (arguments as TrackUnderTrain passes them)."""
    from curvedrail import greens
    from curvedrail import _validate as v
    from curvedrail.models.track_model import track_from_parameters, wheel_offsets_from, wheel_positions_from
    from curvedrail.vehicle import VehicleModel

    from ..fmus import build

    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    p = build.rail_parameters_from_case(case, s0)
    track = track_from_parameters(p)
    speed = v.positive("speed_m_per_s", p["speed"])
    s0 = wheel_positions_from(p, len(s0))
    dt, tol, mem, n_xi = float(p["solver.dt"]), float(p["solver.tol"]), float(p["solver.memory"]), int(p["solver.n_xi"])
    f_max = float(p.get("solver.f_max", 0.0)) or None
    e = wheel_offsets_from(p, len(s0))
    offsets = e if np.any(e != 0.0) else None      # eccentric contact: the build adds the twist table
    g_args = [(track, speed, s0, dt, tol, mem, n_xi, f_max, offsets, "contact")]
    if offsets is not None:
        g_args.append((track, speed, s0, dt, tol, mem, n_xi, f_max, offsets, "phi"))
    _, _, dt_lattice = greens.lattice(track.spacing, speed, dt)
    x_obs = float(p["obs.s"])
    o_args = (track, x_obs, dt_lattice, tol, mem, speed)
    out = {f"greens-{greens.table_key(*a)}.npz": ("greens", a) for a in g_args}
    out[f"obs-{greens.observation_key(*o_args)}.npz"] = ("obs", o_args)
    return out


@contextlib.contextmanager
def table_lock(cache: Path, name: str):
    """Exclusive lock ``cache/<name>.lock`` while a table is computed (no-op without fcntl)."""
    cache = Path(cache)
    cache.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(cache / f"{name}.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def compute_table(name: str, kind: str, args: tuple) -> dict:
    """Task: the table into the user cache (loaded if it is there). Never raises: the point that
    needs a table that cannot be computed fails with its own error."""
    from curvedrail import greens

    cache = greens.cache_dir()
    t0 = time.perf_counter()
    try:
        with table_lock(cache, name):
            existed = (cache / name).exists()
            if kind == "greens":
                greens.greens_table(*args[:7], cache=[cache], f_max=args[7], offsets=args[8], response=args[9])
            else:
                greens.observation_table(*args[:5], cache=[cache], speed=args[5])
        return {"name": name, "computed": not existed, "wall_s": time.perf_counter() - t0,
                "pid": os.getpid(), "error": None}
    except Exception as exc:
        return {"name": name, "computed": False, "wall_s": time.perf_counter() - t0, "pid": os.getpid(),
                "error": f"{type(exc).__name__}: {exc}"}


# ----------------------------------------------------------------------------------------------
# One point
# ----------------------------------------------------------------------------------------------
def run_point(point: dict, *tables) -> dict:
    """Task: one co-simulation in ``point['dir']``; returns (and writes as point.json) its record.
    Never raises: an error is recorded with its traceback. ``tables``: the results of the table
    tasks this point depends on (only their order in the task graph matters)."""
    from curvedrail import greens

    from .simulate import ensure_fmus, run_simulation

    out = Path(point["dir"])
    out.mkdir(parents=True, exist_ok=True)
    rec = {k: point[k] for k in ("index", "key", "params")}
    rec.update({"status": "failed", "error": None, "summary": None, "pid": os.getpid(), "host": os.uname().nodename})
    t0 = time.perf_counter()
    try:
        case = point["case"]
        cache = greens.cache_dir()
        # A table missing from the cache is computed by this build: hold its lock (sorted: no
        # deadlock) so that no other point computes it too. Tables already there need no lock
        # (they are written atomically), so that builds of different points run in parallel.
        missing = sorted(n for n in point.get("tables", []) if not (cache / n).exists())
        with contextlib.ExitStack() as stack:
            for name in missing:
                stack.enter_context(table_lock(cache, name))
            ensure_fmus(case)            # the FMU cache: points with the same FMUs build them once
        # rail_process=False: the sweep already keeps every core busy with points, so the pipelined
        # algorithm runs its two FMUs in this process (sequentially: the same numbers). Without
        # [sweep] histories = true a point keeps what its summary needs: results.json, spectrum.csv
        res = run_simulation(case, out, progress=False, rail_process=False, histories=point.get("histories", False),
                             link_fmus=False)
        summary = {k: v for k, v in res.summary.items()}
        rec["summary"] = summary
        if res.report.error:
            rec["error"] = f"stopped early at t = {res.report.failed_time} s: {res.report.error}"
        else:
            rec["status"] = "ok"
    except Exception as exc:
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc()
    rec["wall_s"] = time.perf_counter() - t0
    text = json.dumps(rec, indent=2, default=_jsonable)
    tmp = out / "point.json.tmp"
    tmp.write_text(text)
    os.replace(tmp, out / "point.json")
    return json.loads(text)   # the record as a rerun reads it back


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _done(point_dir: Path) -> dict | None:
    f = Path(point_dir) / "point.json"
    if not f.exists():
        return None
    try:
        rec = json.loads(f.read_text())
    except (OSError, ValueError):
        return None
    return rec if rec.get("status") == "ok" else None


# ----------------------------------------------------------------------------------------------
# The sweep
# ----------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    out_dir: Path
    records: list[dict]          # one per point, in point order
    n_tables: int                # distinct Green's function tables the points need
    tables: list[dict]           # results of the table tasks that ran
    wall_s: float
    cluster_start_s: float
    workers: int | None
    scheduler: str | None

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records if r["status"] != "ok"]

    def summary_text(self) -> str:
        n, nf = len(self.records), len(self.failed)
        reused = sum(1 for r in self.records if r.get("reused"))
        computed = sum(1 for t in self.tables if t.get("computed"))
        lines = [f"sweep in {self.out_dir}: {n} points, {n - nf} ok, {nf} failed, {reused} reused from an earlier run",
                 f"Green's function tables: {self.n_tables} distinct, {computed} computed in this run "
                 f"(one task each), the rest loaded from the cache",
                 f"wall {self.wall_s:.1f} s ({self.cluster_start_s:.1f} s starting the cluster) on "
                 + (f"the cluster at {self.scheduler}" if self.scheduler else f"{self.workers} local worker processes"),
                 f"summary: {self.out_dir / 'summary.csv'}"]
        lines += [f"table task {t['name']} failed (its points computed it themselves): {t['error']}"
                  for t in self.tables if t.get("error")]
        lines += [f"FAILED point {r['index']} {r['params']}: {r['error']}" for r in self.failed]
        return "\n".join(lines)


def default_workers(n_points: int) -> int:
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        n = os.cpu_count() or 1
    return max(1, min(n, n_points))


def read_sweep(case: dict, sweep: dict | Path | None) -> dict:
    """The [sweep] table: the case's own (``sweep`` None), a dict, or read from a TOML file."""
    import tomllib

    if sweep is None:
        if "sweep" not in case:
            raise ParameterError("[sweep] is missing from the case file: give a [sweep] table in the case or --sweep FILE")
        spec = case["sweep"]
    elif isinstance(sweep, dict):
        spec = sweep
    else:
        try:
            spec = tomllib.loads(Path(sweep).read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ParameterError(f"--sweep = {str(sweep)!r} is invalid: {str(exc).splitlines()[0]}") from None
    if not isinstance(spec, dict):
        raise ParameterError(f"[sweep] = {cases._short(spec)} is invalid: must be a table")
    return spec


def check_sweep(case: dict, sweep: dict | Path | None = None, workers: int | None = None, step=None, duration=None,
                algorithm=None, record_every=None) -> Sweep:
    """Everything run_sweep takes, checked before any point runs or any folder is made: the case,
    the [sweep] table, the settings (flags --step, --duration, --algorithm, --record-every,
    --workers) and every point's case as `simulate` checks it. Returns the Sweep."""
    from .simulate import check_simulation

    cases.check_keys(case)
    spec = read_sweep(case, sweep)
    sw = parse_sweep(spec, case)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ParameterError(f"--workers = {workers!r} is invalid: must be an integer >= 1")
    base = {k: v for k, v in case.items() if k != "sweep"}
    check_simulation(base, algorithm, step, duration, None, record_every)
    settings = {"dt_s": step, "duration_s": duration, "algorithm": algorithm, "record_every": record_every}
    for i, params in enumerate(sw.points()):
        try:
            check_simulation(point_case(case, params, settings))
        except ParameterError as exc:
            raise ParameterError(f"sweep point {i} {params}: {exc}") from None
    return sw


def run_sweep(case_name, out_dir: Path, sweep: dict | Path | None = None, workers: int | None = None,
              scheduler: str | None = None, step: float | None = None, duration: float | None = None,
              algorithm: str | None = None, record_every: int | None = None, progress: bool = True,
              plots: bool = True) -> SweepResult:
    """Run every point of the sweep as an independent co-simulation on Dask distributed.

    ``sweep``: a [sweep] table (dict), a TOML file holding one, or None (the case's own [sweep]).
    ``workers``: local worker processes (1 thread each; default: the CPUs, at most the points);
    ``scheduler``: address of an existing Dask scheduler instead (``workers`` is then ignored).
    """
    t_start = time.perf_counter()
    case = cases.load_case(case_name) if not isinstance(case_name, dict) else json.loads(json.dumps(case_name))
    spec = read_sweep(case, sweep)
    sw = parse_sweep(spec, case)
    if workers is not None and workers < 1:
        raise ParameterError(f"workers = {workers!r} is invalid: must be >= 1")
    settings = {"dt_s": step, "duration_s": duration, "algorithm": algorithm, "record_every": record_every}
    out_dir = Path(out_dir).resolve()
    (out_dir / "points").mkdir(parents=True, exist_ok=True)

    points, records = [], {}
    for i, params in enumerate(sw.points()):
        pc = point_case(case, params, settings)
        key = point_key(pc)
        pt = {"index": i, "key": key, "params": params, "case": pc, "dir": str(out_dir / "points" / key),
              "histories": bool(spec.get("sweep", spec).get("histories", False))}
        try:
            pt["tables"] = table_specs(pc)
        except Exception:   # an invalid point: it runs anyway and fails with its own error in the worker
            pt["tables"] = {}
        points.append(pt)
        done = _done(pt["dir"])
        if done is not None:
            records[i] = dict(done, index=i, reused=True)
    todo = [p for p in points if p["index"] not in records]
    all_tables = {name: spec for p in points for name, spec in p["tables"].items()}
    need = {name: all_tables[name] for p in todo for name in p["tables"]}
    if scheduler is None:
        # On a local cluster the workers share this cache: a table already in it needs no task,
        # and the points then have no dependencies to pull them onto the worker that ran it.
        from curvedrail import greens
        need = {name: spec for name, spec in need.items() if not (greens.cache_dir() / name).exists()}

    table_results, t_cluster, n_workers = [], 0.0, None
    if todo:
        table_results, t_cluster, n_workers = _run_on_dask(todo, need, records, workers, scheduler, progress)
    recs = [records[p["index"]] for p in points]
    for r, p in zip(recs, points):
        r.setdefault("reused", False)
        r["params"] = p["params"]
    write_summary(out_dir / "summary.csv", recs, list(sw.parameters) + (["roughness.seed"] if isinstance(sw, _SeededSweep) else []), out_dir)
    from ..output.results import write_metadata
    wall = time.perf_counter() - t_start
    write_metadata(out_dir / "sweep.json", {k: v for k, v in case.items() if k != "sweep"},
                   {"job": "sweep", "sweep": spec, "settings": settings, "workers": n_workers, "scheduler": scheduler},
                   points=[{k: r.get(k) for k in ("index", "key", "params", "status", "error", "wall_s", "reused", "pid")}
                           for r in recs],
                   greens_tables={"distinct": sorted(all_tables), "tasks": table_results}, wall_s=wall)
    if plots:
        try:
            plot_sweep(out_dir, recs, list(sw.parameters) + (["roughness.seed"] if isinstance(sw, _SeededSweep) else []))
        except Exception as exc:  # a plotting problem must not lose the results
            print(f"sweep plots failed: {exc!r}")
    return SweepResult(out_dir, recs, len(all_tables), table_results, wall, t_cluster, n_workers, scheduler)


def _run_on_dask(todo, need, records, workers, scheduler, progress):
    """Submit one task per needed table, then the points (each depending on its tables)."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        # a point that kills its worker (a crash in an FMU) is tried once, not three times
        stack.enter_context(dask.config.set({"distributed.scheduler.allowed-failures": 0}))
        if scheduler:
            client = stack.enter_context(Client(scheduler))
            n_workers = len(client.scheduler_info().get("workers", {}))
        else:
            n_workers = workers or default_workers(len(todo))
            cluster = stack.enter_context(LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                                       dashboard_address=None))
            client = stack.enter_context(Client(cluster))
        t_cluster = time.perf_counter() - t0
        tfut = {name: client.submit(compute_table, name, kind, args, key=f"table-{name}", pure=False)
                for name, (kind, args) in need.items()}
        pfut = {}
        for p in todo:
            deps = [tfut[n] for n in sorted(p["tables"]) if n in tfut]
            task = {k: v for k, v in p.items() if k != "tables"}
            task["tables"] = sorted(p["tables"])
            f = client.submit(run_point, task, *deps, key=f"point-{p['index']}-{p['key']}", pure=False, retries=0)
            pfut[f] = p
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(pfut), unit="point", desc="sweep")
        for f in as_completed(list(pfut)):
            p = pfut[f]
            try:
                rec = f.result()
            except Exception as exc:   # the worker died (or the task could not run)
                rec = {"index": p["index"], "key": p["key"], "params": p["params"], "status": "failed",
                       "error": f"{type(exc).__name__}: {exc}", "summary": None, "wall_s": float("nan")}
            records[p["index"]] = rec
            if bar is not None:
                bar.update(1)
                if rec["status"] != "ok":
                    bar.write(f"point {p['index']} {p['params']} failed: {rec['error']}")
        if bar is not None:
            bar.close()
        table_results = [f.result() for f in tfut.values()]
    return table_results, t_cluster, n_workers


# ----------------------------------------------------------------------------------------------
# Summary table and plots
# ----------------------------------------------------------------------------------------------
def _band_levels(point_dir: Path) -> dict[str, float]:
    f = Path(point_dir) / "spectrum.csv"
    if not f.exists():
        return {}
    from ..output.results import read_csv
    s = read_csv(f)
    return {f"L_a_{nom:g}_Hz_dB": float(lev) for nom, lev in zip(s["nominal_frequency_Hz"], s["level_dB"])}


def summary_rows(records: list[dict], names: list[str], out_dir: Path) -> dict[str, list]:
    """Columns of summary.csv: point, key, parameters, figures, band levels, status, error, wall time."""
    bands = [_band_levels(Path(out_dir) / "points" / r["key"]) if r["status"] == "ok" else {} for r in records]
    band_cols = []
    for b in bands:
        band_cols += [c for c in b if c not in band_cols]
    band_cols = [c for c in band_cols if any(math.isfinite(b.get(c, math.nan)) for b in bands)]
    cols = {"point": [r["index"] for r in records], "key": [r["key"] for r in records]}
    for n in names:
        cols[n] = [r["params"].get(n) for r in records]
    nan = float("nan")
    for k in FIGURES:
        cols[k] = [float((r.get("summary") or {}).get(k, nan)) if r["status"] == "ok" else nan for r in records]
    for c in band_cols:
        cols[c] = [b.get(c, nan) for b in bands]
    cols["status"] = [r["status"] for r in records]
    cols["error"] = [(r.get("error") or "").replace("\n", " ") for r in records]
    cols["reused"] = [int(bool(r.get("reused"))) for r in records]
    cols["wall_s"] = [float(r.get("wall_s", nan)) for r in records]
    return cols


def write_summary(path: Path, records: list[dict], names: list[str], out_dir: Path) -> Path:
    import csv

    cols = summary_rows(records, names, out_dir)
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for row in zip(*cols.values()):
            w.writerow([f"{x:.10g}" if isinstance(x, float) else x for x in row])
    return path


def plot_sweep(out_dir: Path, records: list[dict], names: list[str]) -> list[Path]:
    """sweep_<parameter>.png: the key figures against each swept parameter; the points that share
    the other parameters' values are joined by a line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in records if r["status"] == "ok" and r.get("summary")]
    figs = [("a_peak_m_per_s2", "peak rail acceleration, m/s²"), ("a_rms_m_per_s2", "rms rail acceleration, m/s²"),
            ("F_peak_N", "peak contact force, N"), ("F_dyn_rms_N", "rms dynamic contact force, N")]
    written = []
    for name in names:
        vals = [r["params"][name] for r in ok]
        if len(set(map(str, vals))) < 2 or not all(isinstance(x, (int, float)) for x in vals):
            continue
        others = [n for n in names if n != name]
        groups: dict = {}
        for r in ok:
            groups.setdefault(tuple((n, r["params"][n]) for n in others), []).append(r)
        fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
        for (key, label), ax in zip(figs, axes.ravel()):
            for g, rs in groups.items():
                rs = sorted(rs, key=lambda r: r["params"][name])
                ax.plot([r["params"][name] for r in rs], [r["summary"][key] for r in rs], "o-",
                        label=", ".join(f"{n}={v:g}" if isinstance(v, float) else f"{n}={v}" for n, v in g) or None)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel(name)
        if 1 < len(groups) <= 8:
            axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"sweep of {name} ({len(ok)} points)")
        fig.tight_layout()
        p = Path(out_dir) / f"sweep_{name.replace('.', '_')}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    return written
