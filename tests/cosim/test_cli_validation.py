"""Bad input at the command line and in case files (issue 17): every sub-command checks all of
its input before it computes anything or makes its output folder.

The property (hypothesis): for case files and flags generated around the shipped cases, with wrong
types, NaN/inf, negative, zero and huge values, missing and unknown keys and missing files, every
sub-command of ``curvedrail`` ends with exit code 0 or 2 (3 only where the test itself stops a
valid job at its heavy step, see below), prints no traceback, leaves no output folder or file
after exit 2, and writes no NaN into a summary it writes. The reference is the specification of
what is valid (docs/cli.md), not the checking code: the example-based tests at the end compare the
exact one-line messages with it for the cases the issue lists.

Speed: the CLI's ``main`` runs in this process. Checking comes before any expensive computation;
where a generated input is valid, the job's heavy step is replaced by a stand-in that records that
it was reached and raises (the FMU build, the moving-load solvers, the sweep's Dask cluster), so
the code in front of it (reading the case, the settings, making the folder) runs for real; the
receptance job runs for real when the study is small (<= 16 frequencies x 4 positions, a few ms)
and its summary and CSV are checked for NaN.

Settings: max_examples = 60 per sub-command (6 sub-commands; the file runs in about 15 s on the
2-core machine), deadline = None (the first example of each sub-command imports scipy and
matplotlib, hundreds of ms, which a per-example deadline would report as flaky; the run time is
bounded by max_examples instead), the example database off (the tests must not write into the
repository).
"""
from __future__ import annotations

import contextlib
import copy
import csv
import io
import json
import math
import os
import re
import tempfile
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from railcosim import cases, cli  # noqa: E402

SETTINGS = settings(max_examples=60, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# ----------------------------------------------------------------------------------------------
# The heavy steps, replaced (valid inputs reach them; invalid ones must not)
# ----------------------------------------------------------------------------------------------
class Reached(Exception):
    """A valid job got to its heavy step (a stand-in raises this there)."""


REACHED: list[str] = []


def _stop(name):
    def stand_in(*args, **kwargs):
        REACHED.append(name)
        raise Reached(name)
    return stand_in


@pytest.fixture(scope="module", autouse=True)
def heavy_steps_replaced():
    from railcosim.jobs import build_fmus, moving_finite_job, moving_job, receptance, simulate, sweep

    real_compute = receptance.compute

    def compute(case, s, load="force", response="w"):
        if len(s.frequency_Hz) * len(s.response_positions_m) <= 64:
            return real_compute(case, s, load, response)
        return _stop("receptance")(case, s)

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CURVEDRAIL_CACHE", tempfile.mkdtemp(prefix="cli_validation_cache_"))
        mp.delenv("CURVEDRAIL_TRACEBACK", raising=False)
        mp.setattr(receptance, "compute", compute)
        mp.setattr(receptance, "plot_receptance", lambda path, *a, **k: Path(path))
        mp.setattr(build_fmus, "build_fmus", _stop("build-fmus"))
        mp.setattr(simulate, "ensure_fmus", _stop("simulate"))
        mp.setattr(moving_job, "moving_load_response", _stop("moving-load"))
        mp.setattr(moving_finite_job, "moving_load_response", _stop("moving-load"))
        mp.setattr(sweep, "_run_on_dask", _stop("sweep"))
        try:
            from railcosim.jobs import contact_form
            mp.setattr(contact_form, "ensure_contact_fmus", _stop("simulate"))
        except (ImportError, AttributeError):
            pass
        from railcosim.jobs import two_rails
        mp.setattr(two_rails, "ensure_fmus", _stop("simulate"))
        yield


# ----------------------------------------------------------------------------------------------
# Writing case files (TOML, with nan and inf)
# ----------------------------------------------------------------------------------------------
def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else repr(x)
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list):
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(x)


def to_toml(case: dict) -> str:
    lines, tables = [], []
    for k, v in case.items():
        (tables if isinstance(v, dict) and k != "sweep" else lines).append((k, v))
    out = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in lines]

    def table(prefix, t):
        simple = [(k, v) for k, v in t.items() if not isinstance(v, dict)]
        sub = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        out.append(f"[{prefix}]")
        out.extend(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in simple)
        for k, v in sub:
            table(f"{prefix}.{json.dumps(k)}", v)
    for k, v in tables:
        table(json.dumps(k), v)
    return "\n".join(out) + "\n"


def _base(name: str) -> dict:
    """A shipped case, made small where a small study is the usual one."""
    case = cases.load_case(name)
    case.pop("name", None)
    if name == "metro_r400":
        case["train"]["cars"] = "T"
        case["train"]["front_position_m"] = -1.0
        case["simulation"]["duration_s"] = 0.02
        case["receptance"]["n_frequencies"] = 8
    else:
        case["receptance"]["n_frequencies"] = 8
    return case


def _paths(t: dict, prefix=()) -> list[tuple]:
    out = []
    for k, v in t.items():
        out.append(prefix + (k,))
        if isinstance(v, dict):
            out += _paths(v, prefix + (k,))
    return out


# values: wrong types, NaN/inf, negative, zero, huge, and ordinary ones
ODD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 0, -3, 1e300, -1e300, 1e-300, 1e9,
                               2**40, 0.5, 1.0, 12.0, 400.0])
VALUES = st.one_of(ODD_NUMBERS, st.sampled_from(["fast", "", "inf", "nan", "file", "none", "kelvin", "CHN60",
                                                 "TMT", "X", "1e3"]),
                   st.booleans(), st.just([]), st.just([1.0, "a"]), st.just({"a": 1}),
                   st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12))
EXTRA_KEYS = [("train", "sped_m_per_s"), ("simulation", "dt"), ("unknown_table",), ("track", "support", "pad", "k"),
              ("coupling", "form"), ("coupling", "step_s"), ("coupling", "vehicle_fmu"), ("roughness", "file"),
              ("moving_load", "t_end_s"), ("moving_load", "ds_m"), ("track", "rail", "E_Pa"),
              ("track", "support", "ballast", "k_N_per_m"), ("track", "support", "sleeper_mass_kg")]


@st.composite
def case_files(draw, name):
    """(case dict, roughness file state): the base case with 0-3 mutations."""
    case = _base(name)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        action = draw(st.sampled_from(["set", "set", "delete", "add", "roughness"]))
        paths = _paths(case)
        if action == "set" and paths:
            path = draw(st.sampled_from(paths))
            _set(case, path, copy.deepcopy(draw(VALUES)))     # values are shared between examples: copies
        elif action == "delete" and paths:
            path = draw(st.sampled_from(paths))
            _delete(case, path)
        elif action == "add":
            _set(case, draw(st.sampled_from(EXTRA_KEYS)), copy.deepcopy(draw(VALUES)))
        elif action == "roughness":
            case["roughness"] = {"type": "file", "file": draw(st.sampled_from(["rough.csv", "missing.csv", "",
                                                                               "bad.csv", "/no/such/rough.csv"]))}
    return case


def _set(case, path, value):
    t = case
    for k in path[:-1]:
        if not isinstance(t.get(k), dict):
            t[k] = {}
        t = t[k]
    t[path[-1]] = value


def _delete(case, path):
    t = case
    for k in path[:-1]:
        t = t.get(k) if isinstance(t.get(k), dict) else {}
    t.pop(path[-1], None)


ODD_FLAG_VALUES = st.sampled_from(["nan", "-1", "0", "1e300", "inf", "-inf", "abc", "", "1e-300", "2.5", "-0.5",
                                   "1e9"])
#: values that are valid on the shipped cases (half of the flags drawn take one of these)
GOOD_FLAG_VALUES = {
    "--f-min": ["1", "10.5"], "--f-max": ["200", "5000"], "--n": ["2", "8"], "--load-position": ["support", "midspan", "0.1"],
    "--response-offsets": ["0", "0.3"], "--load": ["force", "torque", "lateral"], "--response": ["w", "phi", "lateral"],
    "--speed": ["13.9", "40"], "--load@moving-load": ["70000", "-1000"], "--receiver": ["0.3", "12"], "--f-max@moving-load": ["500"],
    "--lateral-load": ["10000", "-5000"],
    "--algorithm": ["jacobi", "gauss-seidel", "pipelined", "iterative"], "--step": ["1e-4", "5e-4"],
    "--substeps": ["0", "4", "8"], "--duration": ["0.01", "0.05"], "--record-every": ["1", "2"], "--workers": ["1"],
    "--form": ["force", "contact"], "--form@build-fmus": ["force", "contact", "both"],
}


FLAGS = {
    "receptance": ["--f-min", "--f-max", "--n", "--load-position", "--response-offsets", "--load", "--response"],
    "moving-load": ["--speed", "--load", "--receiver", "--f-max", "--train", "--lateral-load"],
    "build-fmus": ["--no-greens", "--form"],
    "simulate": ["--algorithm", "--step", "--substeps", "--duration", "--record-every", "--no-progress", "--form", "--csv"],
    "demo": ["--algorithm", "--step", "--substeps", "--duration", "--record-every", "--no-progress", "--form", "--csv",
             "--lateral"],
    "sweep": ["--algorithm", "--step", "--duration", "--record-every", "--workers", "--no-progress", "--sweep"],
}
SWITCHES = {"--train", "--no-progress", "--no-greens", "--csv", "--lateral"}
WORDS = {"--form": ["x", "Force"], "--load@receptance": ["push", "x"], "--response": ["psi", "x", ""], "--algorithm": ["x", "Jacobi", "nan"], "--load-position": ["nan", "top", "-1", "1e9"]}


@st.composite
def command_lines(draw, command):
    argv = []
    for flag in draw(st.lists(st.sampled_from(FLAGS[command]), max_size=3, unique=True)):
        if flag in SWITCHES:
            argv.append(flag)
        elif flag == "--sweep":
            argv += [flag, draw(st.sampled_from(["sweep.toml", "missing.toml", "bad.toml"]))]
        else:
            good = GOOD_FLAG_VALUES.get(f"{flag}@{command}", GOOD_FLAG_VALUES.get(flag, ["1"]))
            words = WORDS.get(f"{flag}@{command}", WORDS.get(flag))
            bad = st.sampled_from(words) if words else ODD_FLAG_VALUES
            argv += [f"{flag}={draw(st.one_of(st.sampled_from(good), bad))}"]
    return argv


# ----------------------------------------------------------------------------------------------
# Running the command and the property
# ----------------------------------------------------------------------------------------------
def run(argv, cwd: Path):
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    REACHED.clear()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main([str(a) for a in argv])
    finally:
        os.chdir(old)
    return code, out.getvalue(), err.getvalue(), list(REACHED)


def _write_files(folder: Path):
    (folder / "rough.csv").write_text("position_m,roughness_m\n0.0,0.0\n1.0,1e-6\n2.0,0.0\n")
    (folder / "bad.csv").write_text("x,y\n1,2\n")
    (folder / "sweep.toml").write_text('[sweep]\n[sweep.parameters]\n"train.speed_m_per_s" = [12.5, 13.0]\n')
    (folder / "bad.toml").write_text("[sweep\n")


def check_property(command, case, argv):
    with tempfile.TemporaryDirectory(prefix="cli_validation_") as tmp:
        tmp = Path(tmp)
        _write_files(tmp)
        out = tmp / ("r.csv" if command in ("receptance", "moving-load") else "result")
        full = [command] + ([] if command == "demo" else ["case.toml"]) + ["--out", out] + argv
        if case is not None:
            (tmp / "case.toml").write_text(to_toml(case))
        code, stdout, stderr, reached = run(full, tmp)
        text = stdout + stderr
        assert "Traceback" not in text, text
        assert code in (0, 2, 3), (code, text)
        if code == 2:
            assert not reached, (reached, text)          # checked before the heavy step
            assert not out.exists(), text                 # no output folder or file after an error
            assert not out.with_suffix(".json").exists(), text
            lines = stderr.strip().splitlines()
            assert len(lines) == 1 and "error:" in lines[0], stderr
        elif code == 3:
            assert reached, text                          # only the stand-in may stop a valid job
            assert "Reached" in stderr and len(stderr.strip().splitlines()) == 1, stderr
        else:
            assert command == "receptance", text
            meta = json.loads(out.with_suffix(".json").read_text())
            assert all(math.isfinite(x) for x in _numbers(meta)), meta
            assert not NAN.search(stdout), stdout
            with out.open() as fh:
                rows = list(csv.reader(fh))
            assert len(rows) > 2 and all(math.isfinite(float(c)) for r in rows[1:] for c in r), rows[:3]


NAN = re.compile(r"\b(nan|inf|infinity)\b", re.IGNORECASE)


def _numbers(x):
    """Every float in a JSON document (NaN and Infinity are what json writes for them)."""
    if isinstance(x, float):
        yield x
    elif isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _numbers(v)


@SETTINGS
@given(case=case_files("metro_r400"), argv=command_lines("simulate"))
def test_simulate_property(case, argv):
    check_property("simulate", case, argv)


@SETTINGS
@given(argv=command_lines("demo"))
def test_demo_property(argv):
    check_property("demo", None, argv)


@SETTINGS
@given(case=case_files("metro_r400"), argv=command_lines("build-fmus"))
def test_build_fmus_property(case, argv):
    check_property("build-fmus", case, argv)


@SETTINGS
@given(case=st.one_of(case_files("metro_r400"), case_files("yang2001")), argv=command_lines("receptance"))
def test_receptance_property(case, argv):
    check_property("receptance", case, argv)


@SETTINGS
@given(case=st.one_of(case_files("metro_r400"), case_files("yang2001")), argv=command_lines("moving-load"))
def test_moving_load_property(case, argv):
    check_property("moving-load", case, argv)


@st.composite
def sweep_cases(draw):
    case = draw(case_files("metro_r400"))
    if draw(st.sampled_from([True, True, True, False])):
        values = copy.deepcopy(draw(st.lists(st.one_of(VALUES, st.sampled_from([12.5, 13.0, 4.2e6, 0.3])),
                                             min_size=1, max_size=3)))
        name = draw(st.sampled_from(["train.speed_m_per_s", "track.support.pad.k_N_per_m", "train.sped",
                                     "simulation.dt_s", "observation.position_m"]))
        case["sweep"] = {"mode": draw(st.sampled_from(["grid", "grid", "zip", "random"])), "parameters": {name: values}}
        if draw(st.booleans()):
            case["sweep"]["seeds"] = copy.deepcopy(draw(st.sampled_from([2, 0, -1, 10**9, [1, 2], [True], "x"])))
        if draw(st.booleans()):
            case["sweep"]["parameters"]["track.spacing_m"] = {"start": draw(VALUES), "stop": 0.7,
                                                              "num": draw(st.sampled_from([0, 2, 10**9, 2.5]))}
    return case


@SETTINGS
@given(case=sweep_cases(), argv=command_lines("sweep"))
def test_sweep_property(case, argv):
    check_property("sweep", case, argv)


# ----------------------------------------------------------------------------------------------
# The cases the issue lists, with the exact message (parameter, value, what is valid)
# ----------------------------------------------------------------------------------------------
def _one_line(tmp_path, argv, case=None, cwd=None):
    _write_files(tmp_path)
    if case is not None:
        (tmp_path / "case.toml").write_text(to_toml(case))
    code, stdout, stderr, reached = run(argv, cwd or tmp_path)
    assert code == 2 and not reached, (code, stdout, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stdout + stderr, stderr
    return lines[0]


def test_speed_fast(tmp_path):
    case = _base("metro_r400")
    case["train"]["speed_m_per_s"] = "fast"
    line = _one_line(tmp_path, ["simulate", "case.toml", "--out", "out"], case)
    assert line == "curvedrail simulate: error: [train] speed_m_per_s = 'fast' is invalid: must be a finite number > 0 (m/s)"
    assert not (tmp_path / "out").exists()


def test_roughness_file_missing_and_resolved_against_the_case_folder(tmp_path):
    case = _base("metro_r400")
    case["roughness"] = {"type": "file", "file": "profile.csv"}
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "case.toml").write_text(to_toml(case))
    # profile.csv in the current folder, not beside the case: not found, and the message says where it looked
    (tmp_path / "profile.csv").write_text("position_m,roughness_m\n0,0\n1,1e-6\n")
    line = _one_line(tmp_path, ["simulate", "cases/case.toml", "--out", "out"])
    expected = str(tmp_path.resolve() / "cases" / "profile.csv")
    assert line == (f"curvedrail simulate: error: [roughness] file = {expected!r} is invalid: no such file "
                    f"(a relative path is taken from the case file's folder)")
    assert not (tmp_path / "out").exists()
    # beside the case file it is found (the run gets to the FMU build), from any current folder
    (tmp_path / "cases" / "profile.csv").write_text("position_m,roughness_m\n0,0\n1,1e-6\n")
    other = tmp_path / "elsewhere"
    other.mkdir()
    code, _, stderr, reached = run(["simulate", str(tmp_path / "cases" / "case.toml"), "--out", "out"], other)
    assert reached == ["simulate"] and code == 3, stderr
    assert cases.load_case(tmp_path / "cases" / "case.toml")["roughness"]["file"] == \
        str(tmp_path.resolve() / "cases" / "profile.csv")


@pytest.mark.parametrize("argv, message", [
    (["--duration", "nan"], "--duration = nan is invalid: must be a finite number > 0"),
    (["--duration=-1"], "--duration = -1.0 is invalid: must be a finite number > 0"),
    (["--duration", "0"], "--duration = 0.0 is invalid: must be a finite number > 0"),
    # the rail's internal step is the vehicle's (solver.h_max in [1e-7, 1e-3] s)
    (["--step", "0"], "--step = 0.0 is invalid: must be in [1e-07, 0.001]"),
    (["--step", "nan"], "--step = nan is invalid: must be a finite number"),
    (["--step", "abc"], "--step = 'abc' is invalid: must be a number (see curvedrail simulate --help)"),
    (["--substeps", "17"], "--substeps = 17 is invalid: must be a whole number in [0, 16]"),
    (["--record-every", "0"], "--record-every = 0 is invalid: must be an integer in [1, 10000000]"),
])
def test_simulate_flags(tmp_path, argv, message):
    line = _one_line(tmp_path, ["simulate", "metro_r400", "--out", "out"] + argv)
    assert line.startswith("curvedrail simulate: error: ") and line.endswith(message), line
    assert not (tmp_path / "out").exists()


def test_demo_duration_nan(tmp_path):
    line = _one_line(tmp_path, ["demo", "--out", "demo", "--duration", "nan"])
    assert line == "curvedrail demo: error: --duration = nan is invalid: must be a finite number > 0"
    assert not (tmp_path / "demo").exists()


def test_demo_lateral_runs_the_shipped_case_in_both_planes(tmp_path):
    # `curvedrail demo --lateral` checks (and would run) metro_r400_lateral, the pass-by with the
    # rail in both planes; without the flag, metro_r400. Reference: the shipped cases' names and
    # their [fmu] lateral key.
    from railcosim.cli import build_parser
    for argv, name, lateral in ((["demo", "--lateral"], "metro_r400_lateral", True), (["demo"], "metro_r400", False)):
        args = build_parser().parse_args(argv + ["--out", str(tmp_path / "out")])
        args.check(args)
        assert args.case["name"] == name and args.case.get("fmu", {}).get("lateral", False) is lateral


def test_unknown_and_missing_keys(tmp_path):
    case = _base("metro_r400")
    case["train"]["sped_m_per_s"] = 12.0
    line = _one_line(tmp_path, ["simulate", "case.toml", "--out", "out"], case)
    assert line.startswith("curvedrail simulate: error: [train] sped_m_per_s = 12.0 is invalid: not a key of [train]")
    assert "speed_m_per_s" in line          # the known keys are listed
    case = _base("metro_r400")
    del case["track"]["support"]["pad"]["k_N_per_m"]
    line = _one_line(tmp_path, ["receptance", "case.toml", "--out", "r.csv"], case)
    assert line == "curvedrail receptance: error: [track.support.pad] k_N_per_m is missing from the case file"


@pytest.mark.parametrize("key, value, message", [
    (("track", "support", "pad", "k_N_per_m"), -1.0, "[track.support.pad] k_N_per_m = -1.0 is invalid: must be > 0 (finite)"),
    (("track", "spacing_m"), math.nan, "[track] spacing_m = nan is invalid: must be a finite number"),
    (("track", "rail_loss_factor"), 2.0, "[track] rail_loss_factor = 2.0 is invalid: must be in [0, 1]"),
    (("train", "axle_load_N"), 1.0, "[train] axle_load_N = 1.0 is invalid: must be >= "),
    (("roughness", "type"), "rough", "[roughness] type = 'rough' is invalid: must be one of "
                                     "['none', 'iso3095', 'cnossos', 'fra', 'file']"),
    (("simulation", "tol"), 0.5, "[simulation] tol = 0.5 is invalid: must be in (0, 0.1]"),
    (("train", "contact_offset_m"), 0.2, "[train] contact_offset_m = 0.2 is invalid: must be in [-0.05, 0.05]"),
])
def test_case_values_named_as_in_the_case_file(tmp_path, key, value, message):
    case = _base("metro_r400")
    _set(case, key, value)
    line = _one_line(tmp_path, ["build-fmus", "case.toml", "--out", "fmus"], case)
    assert line.startswith("curvedrail build-fmus: error: " + message), line
    assert not (tmp_path / "fmus").exists()


def test_receptance_and_moving_load_flags(tmp_path):
    assert _one_line(tmp_path, ["receptance", "metro_r400", "--out", "r.csv", "--f-max", "1e300"]) == \
        "curvedrail receptance: error: --f-max = 1e+300 is invalid: must be in (0, 20000]"
    assert _one_line(tmp_path, ["receptance", "yang2001", "--out", "r.csv", "--load-position", "30"]) == \
        "curvedrail receptance: error: --load-position = 30.0 is invalid: must be in [0, 24]"
    assert _one_line(tmp_path, ["moving-load", "yang2001", "--out", "m.csv", "--speed", "-1"]) == \
        "curvedrail moving-load: error: --speed = -1.0 is invalid: must be a finite number > 0"
    assert _one_line(tmp_path, ["moving-load", "yang2001", "--out", "m.csv", "--receiver", "nan"]) == \
        "curvedrail moving-load: error: --receiver = nan is invalid: must be a position on the beam, in [0, 24] m"
    assert not list(tmp_path.glob("*.csv")) or {p.name for p in tmp_path.glob("*.csv")} <= {"rough.csv", "bad.csv"}


def test_sweep_point_checked_before_any_runs(tmp_path):
    case = _base("metro_r400")
    case["sweep"] = {"parameters": {"track.support.pad.k_N_per_m": [4.2e6, -1e6]}}
    line = _one_line(tmp_path, ["sweep", "case.toml", "--out", "sweep"], case)
    assert line == ("curvedrail sweep: error: sweep point 1 {'track.support.pad.k_N_per_m': -1000000.0}: "
                    "[track.support.pad] k_N_per_m = -1000000.0 is invalid: must be > 0 (finite)")
    assert not (tmp_path / "sweep").exists()
