"""Result files, the FMU cache and plot decimation (issue 20).

References independent of the code under test: h5py's and the csv module's own readers (the
documented two-line example reads results.h5 with h5py alone), the file system's inode numbers
(hard links), numpy's min/max of the full signal (what a decimated drawing must keep), and a
build counter (the cache must not build twice).
"""
import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from railcosim.output import results


def _columns(n=5000):
    rng = np.random.default_rng(3)
    t = np.arange(n) * 1e-4
    return {"time_s": t, "F_contact_1_N": 7e4 + 1e3 * rng.standard_normal(n), "obs_a_m_per_s2": rng.standard_normal(n)}


def test_hdf5_reads_back_with_h5py_alone_and_matches_the_csv(tmp_path):
    """results.h5 read as the docs show (h5py only) holds every column bit for bit, in order;
    results.csv (written with --csv) holds the same values to its 10 significant digits."""
    import h5py

    cols = _columns()
    results.write_results(tmp_path, cols, csv=True)
    with h5py.File(tmp_path / "results.h5") as f:
        t, a = f["time_s"][:], f["obs_a_m_per_s2"][:]
        order = json.loads(f.attrs["columns"])
    assert order == list(cols)
    assert np.array_equal(t, cols["time_s"]) and np.array_equal(a, cols["obs_a_m_per_s2"])
    with open(tmp_path / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == list(cols)
    data = np.array(rows[1:], float)
    for j, name in enumerate(cols):
        assert np.allclose(data[:, j], cols[name], rtol=1e-9, atol=0)
    assert results.read_results(tmp_path).keys() == cols.keys()
    # compressed: well below the CSV's size (random data compresses least; the demo's 124 -> 23 MB)
    assert (tmp_path / "results.h5").stat().st_size < (tmp_path / "results.csv").stat().st_size


def test_fmu_cache_builds_once_and_links(tmp_path, monkeypatch):
    """The same build asked for twice is built once; the links in a result folder are the cached
    files themselves (same inode); another stamp is another build; the cache keeps KEEP builds."""
    from railcosim.fmi import fmu_cache

    monkeypatch.setenv("CURVEDRAIL_CACHE", str(tmp_path / "cache"))
    builds = []

    def build(folder):
        builds.append(folder)
        (Path(folder) / "A.fmu").write_bytes(b"PK fake")
        return {"rail": Path(folder) / "A.fmu", "none": None}

    a = fmu_cache.cached("force", "s1", build)
    b = fmu_cache.cached("force", "s1", build)
    assert a == b and len(builds) == 1 and a["rail"].read_bytes() == b"PK fake"
    links = fmu_cache.link_into(a, tmp_path / "out" / "fmus")
    assert links["rail"].stat().st_ino == a["rail"].stat().st_ino
    fmu_cache.cached("force", "s2", build)
    assert len(builds) == 2
    for k in range(fmu_cache.KEEP + 2):            # builds used just now are not removed ...
        fmu_cache.cached("force", f"x{k}", build)
    assert len([p for p in fmu_cache.root().iterdir() if (p / "build.json").exists()]) == fmu_cache.KEEP + 4
    monkeypatch.setattr(fmu_cache, "GRACE_S", -1.0)     # ... those unused for the grace time are
    fmu_cache.cached("force", "last", build)
    assert len([p for p in fmu_cache.root().iterdir() if (p / "build.json").exists()]) == fmu_cache.KEEP


def test_drawing_envelope_keeps_every_extreme():
    """Decimated for drawing only: at most DRAW_POINTS points per line, and the drawn curve reaches
    the signal's true minimum and maximum (a 2 kHz burst of 1 ms in 9.5 s at 1e-4 s)."""
    from railcosim.output.plots import DRAW_POINTS, band, envelope

    t = np.arange(95121) * 1e-4
    y = 1e-3 * np.sin(2 * np.pi * 3.0 * t)
    burst = (t > 4.0) & (t < 4.001)
    y[burst] += np.sin(2 * np.pi * 2000.0 * t[burst])
    te, ye = envelope(t, y)
    assert len(te) == len(ye) <= DRAW_POINTS
    assert ye.max() == y.max() and ye.min() == y.min()
    tb, lo, hi = band(t, y - 1, y + 1)
    assert len(tb) <= DRAW_POINTS and lo.min() == (y - 1).min() and hi.max() == (y + 1).max()


@pytest.mark.filterwarnings("ignore")
def test_run_without_histories_writes_only_what_the_summary_needs(tmp_path):
    """A sweep point's files without [sweep] histories: results.json (with the summary and the
    job's split), spectrum.csv and the FMU log; no histories, plots or FMU links."""
    pytest.importorskip("pythonfmu")
    from railcosim import cases
    from railcosim.jobs.simulate import run_simulation

    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["simulation"].update({"dt_s": 5e-4, "substeps": 0, "algorithm": "gauss-seidel"})
    run_simulation(case, tmp_path / "point", duration=0.05, progress=False, histories=False, link_fmus=False)
    assert sorted(p.name for p in (tmp_path / "point").iterdir()) == ["fmu_log.txt", "results.json", "spectrum.csv"]

    def no_constant(name):            # json's reader meets NaN, Infinity, -Infinity only as constants
        raise AssertionError(f"results.json holds {name}")

    meta = json.loads((tmp_path / "point" / "results.json").read_text(), parse_constant=no_constant)
    assert {"FMUs (build or cache) and loading", "co-simulation", "results"} <= set(meta["summary"]["job_split_s"])
    # 0.05 s: the train does not reach the accelerometer, so some figures do not exist (null, not
    # NaN), and the record resolves only the bands above 1 / 0.05 s: spectrum.csv lists those only
    from railcosim.output.results import read_csv
    spec = read_csv(tmp_path / "point" / "spectrum.csv")
    assert len(spec["level_dB"]) > 0 and np.all(np.isfinite(spec["level_dB"]))
    assert spec["lower_frequency_Hz"].min() > 1 / 0.05 * 0.2


def _short_run(tmp_path, name="run"):
    from railcosim import cases
    from railcosim.jobs.simulate import run_simulation

    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["simulation"].update({"dt_s": 5e-4, "substeps": 0, "algorithm": "gauss-seidel"})
    return run_simulation(case, tmp_path / name, duration=0.05, progress=False, link_fmus=False)


@pytest.mark.filterwarnings("ignore")
def test_plots_are_drawn_beside_the_results(tmp_path):
    """The plots are drawn in a child process while the results are written (plots.PlotJob):
    every figure is there and readable as PNG after the run, and results.json records the
    plotting's wall time and no error."""
    pytest.importorskip("pythonfmu")
    res = _short_run(tmp_path)
    for name in ("acceleration.png", "contact_forces.png"):
        data = (res.out_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    meta = json.loads((res.out_dir / "results.json").read_text())["summary"]
    assert "plot_error" not in meta and meta["plots_wall_s"] > 0
    assert (res.out_dir / "results.h5").stat().st_size > 0


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("how", ["raises", "dies"])
def test_a_failing_plot_loses_no_result(tmp_path, monkeypatch, how):
    """A plot that raises, or a plotting process that dies outright, is reported in results.json's
    summary.plot_error; the results (results.h5, the summary's figures) are complete."""
    pytest.importorskip("pythonfmu")
    import os

    from railcosim.output import plots

    def broken(*args):
        if how == "raises":
            raise RuntimeError("no ink")
        os._exit(3)                 # in the child on Linux; elsewhere the test is meaningless

    if how == "dies" and not sys.platform.startswith("linux"):
        pytest.skip("the plots run in a child process on Linux only")
    monkeypatch.setattr(plots, "plot_simulation", broken)
    res = _short_run(tmp_path)
    meta = json.loads((res.out_dir / "results.json").read_text())["summary"]
    assert ("no ink" if how == "raises" else "exit code 3") in meta["plot_error"]
    assert meta["F_peak_N"] > 1e4                  # the summary's figures are there (a static load of ~70 kN)
    from railcosim.output.results import read_results
    cols = read_results(res.out_dir)
    assert len(cols["time_s"]) == len(res.columns["time_s"]) > 50
