"""Verification of the parameter sweep on Dask distributed (issue 8).

References, independent of the sweep engine:
* the same sweep on 1 and on 2 worker processes, each with its own fresh Green's function cache
  (so both compute their tables): the results of every point must be identical, bit for bit;
* single runs of run_simulation in this process, with the same case and settings, no Dask: every
  point of a speed sweep must reproduce them exactly;
* hand-written parameter lists (the full factorial and the zip of small lists, linspace ends);
* the file names under which the rail core (TrackUnderTrain) looks up its Green's functions: the
  table tasks of the sweep must produce exactly those files.

Tolerances: none. The co-simulation is deterministic (same inputs, same code, float64 tables
saved losslessly in .npz), so any difference would be a bug in the engine (a wrong parameter
set, a point run twice with different tables, results crossed between points), not round-off.

Run: PYTHONPATH=fmu_src:cosim pytest tests/cosim/test_sweep.py (about 1 min on 2 cores; builds FMUs).
"""
import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")
pytest.importorskip("distributed")

from curvedrail._validate import ParameterError  # noqa: E402
from railcosim import cases  # noqa: E402
from railcosim.jobs import sweep as sw  # noqa: E402

STEP, DURATION = 5e-4, 0.25
# speeds whose lattice step (spacing / (M V)) equals STEP: M = 100 and 90 steps per 0.625 m bay
SPEEDS = [12.5, 0.625 / (90 * STEP)]
PADS = [4.2e6, -1.0e6]          # the second is invalid: those points must fail, the others complete
SWEEP = {"mode": "grid", "histories": True, "parameters": {"train.speed_m_per_s": SPEEDS, "track.support.pad.k_N_per_m": PADS}}
FIGS = ("a_peak_m_per_s2", "a_rms_m_per_s2", "a_level_dB", "F_peak_N", "F_min_N", "F_dyn_rms_N",
        "contact_lost_samples", "dominant_bands", "t_end_s")


def _case():
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["roughness"] = {"type": "none", "seed": 1}
    return case


def _same_results(a, b) -> bool:
    """Whether two run folders hold the same result columns, bit for bit."""
    from railcosim.output.results import read_results
    ra, rb = read_results(a), read_results(b)
    return list(ra) == list(rb) and all(np.array_equal(ra[k], rb[k]) for k in ra)


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The sweep on 1 worker and on 2 workers, each with a fresh Green's function cache."""
    base = tmp_path_factory.mktemp("sweep")
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        for n in (1, 2):
            mp.setenv("CURVEDRAIL_CACHE", str(base / f"cache{n}"))
            out[n] = sw.run_sweep(_case(), base / f"out{n}", sweep=SWEEP, workers=n, step=STEP,
                                  duration=DURATION, progress=False)
    out["base"] = base
    return out


def test_sweep_points_grid_zip_ranges_seeds():
    case = _case()
    s = sw.parse_sweep({"parameters": {"train": {"speed_m_per_s": [1, 2]}, "roughness.seed": [7, 8, 9]}}, case)
    assert s.points() == [{"train.speed_m_per_s": v, "roughness.seed": k} for v in (1, 2) for k in (7, 8, 9)]
    z = sw.parse_sweep({"mode": "zip", "parameters": {"train.speed_m_per_s": [1, 2],
                                                     "track.support.pad.k_N_per_m": {"start": 1e6, "stop": 2e6, "num": 2}}}, case)
    assert z.points() == [{"train.speed_m_per_s": 1, "track.support.pad.k_N_per_m": 1e6},
                          {"train.speed_m_per_s": 2, "track.support.pad.k_N_per_m": 2e6}]
    r = sw.parse_sweep({"parameters": {"train.speed_m_per_s": {"start": 10.0, "stop": 12.0, "num": 5}}}, case)
    assert [p["train.speed_m_per_s"] for p in r.points()] == [10.0, 10.5, 11.0, 11.5, 12.0]
    lg = sw.parse_sweep({"parameters": {"train.speed_m_per_s": {"start": 1.0, "stop": 100.0, "num": 3, "spacing": "log"}}}, case)
    assert [p["train.speed_m_per_s"] for p in lg.points()] == pytest.approx([1.0, 10.0, 100.0], rel=1e-12)
    rough = dict(case, roughness={"type": "iso3095", "seed": 5})
    seeded = sw.parse_sweep({"seeds": 3, "parameters": {"train.speed_m_per_s": [1.0, 2.0]}}, rough)
    assert [(p["train.speed_m_per_s"], p["roughness.seed"]) for p in seeded.points()] == \
        [(1.0, 5), (1.0, 6), (1.0, 7), (2.0, 5), (2.0, 6), (2.0, 7)]
    pc = sw.point_case(case, {"track.support.pad.k_N_per_m": 3e6}, {"dt_s": STEP, "duration_s": None})
    assert pc["track"]["support"]["pad"]["k_N_per_m"] == 3e6 and pc["simulation"]["dt_s"] == STEP
    assert case["track"]["support"]["pad"]["k_N_per_m"] == 4.2e6   # the base case is untouched
    assert sw.point_key(pc) != sw.point_key(sw.point_case(case, {}, {"dt_s": STEP}))
    for bad in ({"mode": "zip", "parameters": {"train.speed_m_per_s": [1, 2], "roughness.seed": [1]}},
                {"parameters": {"train.sped_m_per_s": [1.0]}},          # a typo: not in the case
                {"parameters": {"speed": [1.0]}},                       # not a case section
                {"mode": "random", "parameters": {}},
                {"seeds": 2, "parameters": {}},                         # roughness.type = 'none'
                {"parameters": {"train.speed_m_per_s": {"start": 1.0, "stop": 2.0}}}):
        with pytest.raises(ParameterError):
            sw.parse_sweep(bad, case)


def test_failed_point_is_reported_and_the_others_complete(runs):
    for n in (1, 2):
        res = runs[n]
        assert len(res.records) == len(SPEEDS) * len(PADS)
        for r in res.records:
            bad = r["params"]["track.support.pad.k_N_per_m"] < 0
            assert r["status"] == ("failed" if bad else "ok"), r
            if bad:
                assert "pad.k" in r["error"] and "invalid" in r["error"]
            else:
                assert r["error"] is None and (Path(res.out_dir) / "points" / r["key"] / "results.h5").exists()
        head, rows = _read_csv(res.out_dir / "summary.csv")
        assert len(rows) == 4 and {"status", "error", "wall_s", "a_peak_m_per_s2", "F_dyn_rms_N"} <= set(head)
        assert any(h.startswith("L_a_") and h.endswith("_Hz_dB") for h in head)
        col = {h: [row[j] for row in rows] for j, h in enumerate(head)}
        assert col["status"] == [r["status"] for r in res.records]
        for j, r in enumerate(res.records):   # summary row = the point's own record (10 significant digits)
            if r["status"] == "ok":
                assert float(col["a_rms_m_per_s2"][j]) == pytest.approx(r["summary"]["a_rms_m_per_s2"], rel=1e-9)
            else:
                assert math.isnan(float(col["a_peak_m_per_s2"][j]))
        assert list(res.out_dir.glob("sweep_*.png"))
        assert sum(t["computed"] for t in res.tables) == res.n_tables == 4   # 2 greens + 2 obs (both tabulated on each speed's lattice)


def test_one_and_two_workers_give_identical_results(runs):
    r1, r2 = runs[1], runs[2]
    assert [r["key"] for r in r1.records] == [r["key"] for r in r2.records]
    for a, b in zip(r1.records, r2.records):
        assert a["params"] == b["params"] and a["status"] == b["status"]
        if a["status"] != "ok":
            continue
        sa, sb = (json.loads((res.out_dir / "points" / a["key"] / "point.json").read_text())["summary"] for res in (r1, r2))
        for k in FIGS:
            assert sa[k] == sb[k], k
        assert (r1.out_dir / "points" / a["key"] / "spectrum.csv").read_bytes() == \
            (r2.out_dir / "points" / b["key"] / "spectrum.csv").read_bytes()
        assert _same_results(r1.out_dir / "points" / a["key"], r2.out_dir / "points" / b["key"])
    assert len({r["pid"] for r in r2.records}) == 2   # two worker processes did run points


_SINGLE_RUN = """
import json, sys
from railcosim.jobs.simulate import run_simulation
case = json.loads(sys.argv[1])
run_simulation(case, sys.argv[2], step=float(sys.argv[3]), duration=float(sys.argv[4]), progress=False)
"""


def test_speed_points_reproduce_single_runs(runs, tmp_path):
    # Each single run in a process of its own, as a user would start it: pythonfmu FMUs driven
    # from this process while the Dask client's threads are alive have crashed it (segfault in a
    # later garbage collection), which says nothing about the results compared here.
    import os
    import subprocess
    import sys

    env = dict(os.environ, CURVEDRAIL_CACHE=str(runs["base"] / "cache2"))
    res = runs[2]
    for r in res.records:
        if r["status"] != "ok":
            continue
        case = _case()
        case["train"]["speed_m_per_s"] = r["params"]["train.speed_m_per_s"]
        out = tmp_path / r["key"]
        subprocess.run([sys.executable, "-c", _SINGLE_RUN, json.dumps(case), str(out), repr(STEP), repr(DURATION)],
                       check=True, env=env, timeout=600)
        single = json.loads((out / "results.json").read_text())["summary"]
        for k in FIGS:
            assert r["summary"][k] == single[k], k
        assert _same_results(res.out_dir / "points" / r["key"], tmp_path / r["key"])


def test_tables_are_the_ones_the_rail_core_looks_up(runs, monkeypatch):
    from curvedrail.models.track_model import TrackUnderTrain
    from curvedrail.vehicle import VehicleModel
    from railcosim.fmus import build

    cache = runs["base"] / "cache1"
    monkeypatch.setenv("CURVEDRAIL_CACHE", str(cache))
    for r in runs[1].records:
        if r["status"] != "ok":
            continue
        case = sw.point_case(_case(), r["params"], {"dt_s": STEP, "duration_s": DURATION})
        s0 = VehicleModel(cases.train_from(case)).wheel_positions(cases.front_position(case))
        core = TrackUnderTrain(build.rail_parameters_from_case(case, s0), len(s0), cache_dirs=[None])
        names = {Path(core.table.info["cache"]).name, Path(core.obs_table.info["cache"]).name}
        assert names == set(sw.table_specs(case))
        assert all(Path(cache / n).exists() for n in names)


def test_rerun_skips_points_already_done(runs):
    res = runs[2]
    before = {r["key"]: os.stat(res.out_dir / "points" / r["key"] / "point.json").st_mtime_ns for r in res.records}
    again = sw.run_sweep(_case(), res.out_dir, sweep=SWEEP, workers=2, step=STEP, duration=DURATION, progress=False)
    for r in again.records:
        mtime = os.stat(res.out_dir / "points" / r["key"] / "point.json").st_mtime_ns
        if r["status"] == "ok":
            assert r["reused"] and mtime == before[r["key"]]
        else:   # failed points are tried again
            assert not r["reused"] and mtime > before[r["key"]]
    assert [r["summary"] for r in again.records if r["status"] == "ok"] == \
        [r["summary"] for r in res.records if r["status"] == "ok"]


_POINT_RUN = """
import json, sys
from railcosim.jobs import sweep as sw
rec = sw.run_point(json.loads(sys.argv[1]))
print(rec["status"], rec["error"])
"""


def test_point_with_cached_tables_does_not_wait_for_their_locks(runs, tmp_path):
    # A point whose tables are all in the cache must not take their locks: otherwise the FMU
    # builds of concurrent points are serialised on the shared observation table (this made two
    # workers only 1.3x faster than one). Reference: the point completes while this process holds
    # every lock it could wait for; the 300 s timeout is 50x its run time.
    import fcntl
    import subprocess
    import sys

    cache = runs["base"] / "cache2"
    r = next(r for r in runs[2].records if r["status"] == "ok")
    case = sw.point_case(_case(), r["params"], {"dt_s": STEP, "duration_s": DURATION})
    names = sorted(sw.table_specs(case))
    assert all((cache / n).exists() for n in names)
    point = {"index": 0, "key": r["key"], "params": r["params"], "case": case, "dir": str(tmp_path / "p"),
             "tables": names}
    handles = []
    try:
        for n in names:
            fh = open(cache / f"{n}.lock", "w")
            fcntl.flock(fh, fcntl.LOCK_EX)
            handles.append(fh)
        env = dict(os.environ, CURVEDRAIL_CACHE=str(cache))
        proc = subprocess.run([sys.executable, "-c", _POINT_RUN, json.dumps(point)], capture_output=True,
                              text=True, env=env, timeout=300)
    finally:
        for fh in handles:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
    assert proc.returncode == 0 and proc.stdout.split()[0] == "ok", proc.stdout + proc.stderr
