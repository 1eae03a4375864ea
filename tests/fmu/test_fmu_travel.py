"""The FMUs travel: a vehicle team gets CurvedRailTrack.fmu and MetroTrain.fmu, not this repository.

- Each FMU carries resources/requirements.txt (numpy, scipy, numba with the project's version
  ranges), so that `pythonfmu deploy -f X.fmu` installs what its Python code needs.
- In a fresh virtual environment with only fmpy, pythonfmu (for its deploy command) and what the
  FMUs' requirements name (not this project: `import curvedrail` fails there), the two FMUs run a
  short co-simulation with plain fmpy, and give the same outputs as in this project's environment.
  Needs the package registry (pip); CURVEDRAIL_OFFLINE=1 skips it.
- The build option `[fmu] master_variables = false` leaves out the variables only our master uses
  (substep interface, own-kernel tables): counts checked here, listed in docs/fmus.md.
"""
import importlib.util
import json
import os
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
from fmpy import read_model_description  # noqa: E402
from fmu_builds import small_fmus  # noqa: E402

#: Jacobi coupling of the two FMUs at the rail's internal step with plain fmpy; prints the
#: vehicle's forces and the rail's displacements of every step as JSON.
_COSIM = textwrap.dedent("""
    import json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    d, n, h = sys.argv[1], int(sys.argv[2]), 5e-4
    fmus, vrs = {}, {}
    for name, file in (("rail", "CurvedRailTrack.fmu"), ("vehicle", "MetroTrain.fmu")):
        md = read_model_description(f"{d}/{file}")
        fmus[name] = FMU2Slave(guid=md.guid, unzipDirectory=extract(f"{d}/{file}"),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
    rail, veh, rv, vv = fmus["rail"], fmus["vehicle"], vrs["rail"], vrs["vehicle"]
    nw = sum(1 for k in rv if k.startswith("F["))
    F_out, F_in = [vv[f"F_mean[{i}]"] for i in range(1, nw + 1)], [rv[f"F[{i}]"] for i in range(1, nw + 1)]
    u_out, u_in = [rv[f"u[{i}]"] for i in range(1, nw + 1)], [vv[f"u_rail[{i}]"] for i in range(1, nw + 1)]
    for f in (rail, veh):
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    rail.setReal(F_in, veh.getReal(F_out))
    rail.exitInitializationMode()
    veh.setReal(u_in, rail.getReal(u_out))
    veh.exitInitializationMode()
    rows = []
    for k in range(n):
        F, u = veh.getReal(F_out), rail.getReal(u_out)
        rows.append(F + u)
        rail.setReal(F_in, F)
        veh.setReal(u_in, u)
        rail.doStep(k * h, h)
        veh.doStep(k * h, h)
    for f in (rail, veh):
        f.terminate()
        f.freeInstance()
    import curvedrail, numpy
    from curvedrail import kernels
    print("ROWS:" + json.dumps(rows))
    print("FROM:" + json.dumps([curvedrail.__file__, numpy.__version__]))
    print("KERNELS:" + json.dumps({k: m is not None for k, m in kernels._loaded.items()}))
""")
N_STEPS = 40


def _requirements(fmu):
    with zipfile.ZipFile(fmu) as z:
        return z.read("resources/requirements.txt").decode()


def test_each_fmu_carries_its_requirements(tmp_path_factory):
    fmus = small_fmus(tmp_path_factory)
    for name in ("CurvedRailTrack.fmu", "MetroTrain.fmu"):
        lines = [ln for ln in _requirements(fmus / name).splitlines() if ln and not ln.startswith("#")]
        assert [ln.split(">")[0] for ln in lines] == ["numpy", "scipy", "numba"], lines
        assert all(">=" in ln and ",<" in ln for ln in lines), lines          # pinned ranges


def test_each_fmu_ships_the_modules_of_its_roles_only(tmp_path_factory):
    # An FMU ships the curvedrail modules its entry script imports (railcosim.fmus.build.shipped_modules,
    # found in the source). Reference, stated here apart from that function: the packages' roles
    # (docs/fmus.md): the vehicle FMU carries no beam, Green's function or rail-model module, the
    # rail FMU no vehicle module; both carry the shared ones. That what is shipped suffices is the
    # fresh-environment test below (curvedrail is not installed there).
    fmus = small_fmus(tmp_path_factory)

    def shipped(name):
        with zipfile.ZipFile(fmus / name) as z:
            return {n[len("resources/curvedrail/"):] for n in z.namelist()
                    if n.startswith("resources/curvedrail/") and n.endswith(".py")}
    rail, vehicle = shipped("CurvedRailTrack.fmu"), shipped("MetroTrain.fmu")
    shared = {"__init__.py", "_copies.py", "errors.py", "_validate.py", "params.py", "models/packing.py", "kernels/__init__.py"}
    assert shared <= rail and shared <= vehicle
    assert {"greens/engines.py", "track/periodic.py", "models/track_model.py", "kernels/rail.py"} <= rail
    assert {"vehicle/integrators.py", "models/train_model.py", "kernels/vehicle.py"} <= vehicle
    assert not {n for n in rail if n.startswith("vehicle/")} | {"models/train_model.py"} & rail
    assert not {n for n in vehicle if n.startswith(("track/", "greens/"))} | {"models/track_model.py"} & vehicle
    assert "track/moving.py" not in rail and "models/monolithic.py" not in rail | vehicle   # references only


#: Both FMUs in one fmpy process, in the order given, with every curvedrail import served from the
#: FMUs' own resources (a finder ahead of the installed package looks only there); prints where
#: each curvedrail module came from and which compiled kernels loaded.
_OWN_COPIES = textwrap.dedent("""
    import importlib.machinery, json, sys
    class FromFMUsOnly:
        def find_spec(self, name, path=None, target=None):
            if name != "curvedrail":
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, [p for p in sys.path if p.endswith("resources")])
            if spec is None:
                raise ModuleNotFoundError("curvedrail: not in any FMU's resources")
            return spec
    sys.meta_path.insert(0, FromFMUsOnly())
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    d, files = sys.argv[1], sys.argv[2:]
    dirs, slaves = [], []
    for f in files:
        md = read_model_description(f"{d}/{f}")
        dirs.append(str(extract(f"{d}/{f}")))
        s = FMU2Slave(guid=md.guid, unzipDirectory=dirs[-1], modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f)
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        slaves.append(s)
    for k in range(5):
        for s in slaves:
            s.doStep(k * 5e-4, 5e-4)
    from curvedrail import kernels
    files = {n: m.__file__ for n, m in sys.modules.items() if n.split(".")[0] == "curvedrail" and getattr(m, "__file__", None)}
    print("OUT:" + json.dumps({"dirs": dirs, "files": files, "kernels": {k: m is not None for k, m in kernels._loaded.items()}}))
""")


@pytest.mark.parametrize("order", [("CurvedRailTrack.fmu", "MetroTrain.fmu"), ("MetroTrain.fmu", "CurvedRailTrack.fmu")])
def test_fmus_run_from_their_own_copies_in_one_process(tmp_path_factory, tmp_path, order):
    # Each FMU ships only its modules and the first FMU's curvedrail is the one imported; the
    # second FMU's modules must come from its own copy (curvedrail_fmi.join_package). Reference:
    # where Python actually loaded every curvedrail module from, with the installed package out of
    # reach (no package registry needed, unlike the fresh-environment test below), in both orders.
    fmus = small_fmus(tmp_path_factory)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), CURVEDRAIL_CACHE=str(tmp_path / "greens"))
    r = subprocess.run([sys.executable, "-c", _OWN_COPIES, str(fmus), *order], capture_output=True, text=True,
                       env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.split("OUT:")[1].splitlines()[0])
    outside = {n: f for n, f in out["files"].items() if not any(f.startswith(d) for d in out["dirs"])}
    assert not outside, outside
    first = {n for n, f in out["files"].items() if f.startswith(out["dirs"][0])}
    assert len(first) < len(out["files"])           # the second FMU served modules the first lacks
    if importlib.util.find_spec("numba") is not None:
        assert out["kernels"] == {"rail": True, "vehicle": True}


def test_fmus_run_with_plain_fmpy_in_a_fresh_environment(tmp_path_factory, tmp_path):
    if os.environ.get("CURVEDRAIL_OFFLINE") == "1":
        pytest.skip("CURVEDRAIL_OFFLINE=1: no package registry")
    fmus = small_fmus(tmp_path_factory)
    env_dir = tmp_path / "env"
    subprocess.run([sys.executable, "-m", "venv", str(env_dir)], check=True, timeout=300)
    py = env_dir / ("Scripts" if os.name == "nt" else "bin") / "python"
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    clean.update(CURVEDRAIL_JIT_CACHE=str(tmp_path / "jit"), CURVEDRAIL_CACHE=str(tmp_path / "greens"),
                 PIP_DISABLE_PIP_VERSION_CHECK="1")

    def run(*args, timeout=900):
        r = subprocess.run([str(py), *map(str, args)], capture_output=True, text=True, env=clean, cwd=tmp_path,
                           timeout=timeout)
        assert r.returncode == 0, (args, r.stdout[-2000:], r.stderr[-3000:])
        return r.stdout

    run("-m", "pip", "install", "-q", "fmpy>=0.3.20,<0.4", "pythonfmu>=0.6.5,<0.8")
    deploy = env_dir / ("Scripts" if os.name == "nt" else "bin") / "pythonfmu"
    for name in ("CurvedRailTrack.fmu", "MetroTrain.fmu"):      # pip install -r resources/requirements.txt
        r = subprocess.run([str(deploy), "deploy", "-f", str(fmus / name)], capture_output=True, text=True,
                           env=clean, cwd=tmp_path, timeout=900)
        assert r.returncode == 0, (name, r.stdout[-2000:], r.stderr[-3000:])
    assert "No module named 'curvedrail'" in subprocess.run(
        [str(py), "-c", "import curvedrail"], capture_output=True, text=True, env=clean, cwd=tmp_path).stderr
    out = run("-c", _COSIM, fmus, N_STEPS)
    rows = np.array(json.loads(out.split("ROWS:")[1].splitlines()[0]))
    where, numpy_version = json.loads(out.split("FROM:")[1].splitlines()[0])
    assert str(fmus) not in where and "site-packages" not in where      # the copy inside the extracted FMU
    # each FMU ships only its modules, the first FMU's package is the one imported: the vehicle's
    # compiled kernel comes from its own copy (curvedrail_fmi.join_package), not the numpy fallback
    assert json.loads(out.split("KERNELS:")[1].splitlines()[0]) == {"rail": True, "vehicle": True}
    print(f"fresh environment: numpy {numpy_version}, curvedrail from {where}")
    # the same run in this project's environment
    here = subprocess.run([sys.executable, "-c", _COSIM, str(fmus), str(N_STEPS)], capture_output=True, text=True,
                          env=dict(clean, PYTHONPATH=os.pathsep.join(sys.path)), cwd=tmp_path, timeout=300)
    assert here.returncode == 0, here.stderr[-3000:]
    ref = np.array(json.loads(here.stdout.split("ROWS:")[1].splitlines()[0]))
    assert rows.shape == ref.shape == (N_STEPS, 8)
    assert np.all(np.isfinite(rows)) and np.all(rows[:2, :4] > 40e3)   # starts in contact (Jacobi: not for long)
    scale = np.abs(ref).max(axis=0)
    assert np.all(np.abs(rows - ref) <= 1e-9 * scale)                  # other package versions: round-off


@pytest.mark.parametrize("master_variables", [True, False])
def test_variable_counts_of_the_builds(tmp_path_factory, master_variables):
    from railcosim import cases
    from railcosim.fmus.build import master_variables_of, substeps_of
    from railcosim.jobs.build_fmus import build_fmus  # noqa: F401  (the same path as build-fmus)

    case = cases.load_case("metro_r400")             # the shipped case: substeps = 8, 24 wheels
    case.setdefault("fmu", {})["master_variables"] = master_variables
    assert master_variables_of(case) is master_variables and substeps_of(case) == 8
    out = tmp_path_factory.mktemp("counts")
    paths = build_fmus(case, out, ship_greens=False)
    counts = {k: len(read_model_description(str(paths[k])).modelVariables) for k in ("rail", "vehicle")}
    names = {v.name for v in read_model_description(str(paths["rail"])).modelVariables}
    print(f"master_variables = {master_variables}: {counts}")
    if master_variables:
        assert "own.C[1,1]" in names and "C_sub[1,1,1]" in names and counts["rail"] > 6000
    else:
        assert not any(n.startswith(("own.", "C_sub", "F_sub", "u_sub", "u_free_sub", "C_sub_next")) for n in names)
        assert {"F[24]", "u[24]", "v[24]", "u_free[24]", "C[24]", "obs.a"} <= names
        assert counts["rail"] < 500 and counts["vehicle"] < 1000


def test_generic_build_runs_with_plain_fmpy(tmp_path_factory, tmp_path):
    # [fmu] master_variables = false: the pair for other masters, coupled with plain fmpy (this
    # project's environment); the same first steps as the default build (the substep variables
    # are extra outputs, the physics is the same)
    runs = {}
    for master_variables in (True, False):
        fmus = small_fmus(tmp_path_factory, master_variables=master_variables)
        r = subprocess.run([sys.executable, "-c", _COSIM, str(fmus), "10"], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)), cwd=tmp_path, timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
        runs[master_variables] = np.array(json.loads(r.stdout.split("ROWS:")[1].splitlines()[0]))
    names = {v.name for v in read_model_description(str(fmus / "CurvedRailTrack.fmu")).modelVariables}
    assert "F_sub[1,1]" not in names and "own.M" not in names
    assert np.array_equal(runs[True], runs[False])
