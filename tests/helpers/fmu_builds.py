"""The FMUs of a small case, built once per test session and shared by the test modules that run
them in fresh host processes (test_host_exit.py, test_fmu_travel.py).

A 1-car train (4 wheels) on the metro_r400 track with its Green's functions shipped, as
`curvedrail build-fmus` writes them: DIR/CurvedRailTrack.fmu, DIR/MetroTrain.fmu and
DIR/CurvedRailCosim.ssp. The Green's function cache used while building is the session's (greens_cache).
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

_built: dict = {}
_greens: list = []


def greens_cache(tmp_path_factory) -> Path:
    """The Green's function cache of the test session, shared by the tests that need tables but do
    not test the cache itself: a table is a function of its key alone (curvedrail.greens.table_key
    holds everything it depends on), so a table computed for one test serves another unchanged."""
    if not _greens:
        _greens.append(tmp_path_factory.mktemp("greens_session"))
    return _greens[0]


def small_case(**fmu):
    from railcosim import cases

    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["simulation"].update({"dt_s": 5e-4, "duration_s": 0.075})
    case["roughness"] = {"type": "iso3095", "seed": 3, "length_m": 20.0}
    if fmu:
        case.setdefault("fmu", {}).update(fmu)
    return case


def small_fmus(tmp_path_factory, **fmu) -> Path:
    """The folder with the small case's FMUs (and SSP), built on the first call of the session
    (per set of ``[fmu]`` build options)."""
    key = tuple(sorted(fmu.items()))
    if key not in _built:
        from railcosim.jobs.build_fmus import build_fmus

        out = tmp_path_factory.mktemp("small_fmus")
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("CURVEDRAIL_CACHE", str(greens_cache(tmp_path_factory)))
            build_fmus(small_case(**fmu), out)
        _built[key] = out
    return _built[key]


def host_env(tmp_path_factory) -> dict:
    """Environment of a host subprocess: this interpreter's sys.path, a fresh Green's cache."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(os.sys.path),
                CURVEDRAIL_CACHE=str(tmp_path_factory.mktemp("host_greens")))
