"""Tests of the vehicle FMU (MetroTrain.fmu, pythonfmu) through fmpy, and of its glue
curvedrail.models.train_model.

One small FMU per module (1 car, 4 wheels, ISO 3095 roughness), built here with a minimal
builder call (the contract of the project's builder: script fmu_src/MetroTrain.py, project files
the curvedrail package + MetroTrain.json). References independent of the FMU plumbing: fmpy's
model-description validator; the vehicle core (VehicleIntegrator) stepped directly with the
roughness profile built by hand from the roughness module; exact state save/restore.
"""
import json
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
import fmpy.validation  # noqa: E402
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

import curvedrail  # noqa: E402
from curvedrail import ParameterError  # noqa: E402
from curvedrail.vehicle import roughness as rg  # noqa: E402
from curvedrail.models.train_model import TrainModel, train_defaults, validate  # noqa: E402
from curvedrail.vehicle import TrainParams, VehicleIntegrator, VehicleModel, metro_car  # noqa: E402

N_CARS, N = 1, 4
PARAMS = {"roughness.type": 1, "roughness.seed": 7, "roughness.length": 50.0, "s_front": 3.0}
OK, DISCARD = 0, 2
SCRIPT = Path(__file__).resolve().parents[2] / "fmu_src" / "MetroTrain.py"


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    tmp = tmp_path_factory.mktemp("vehicle_fmu")
    cfg = tmp / "MetroTrain.json"
    cfg.write_text(json.dumps({"n_cars": N_CARS, "parameters": PARAMS}))
    path = FmuBuilder.build_FMU(SCRIPT, dest=tmp, project_files=[Path(curvedrail.__file__).parent, SCRIPT.parent / "curvedrail_fmi.py", cfg],
                                canGetAndSetFMUstate=True, canSerializeFMUstate=True, needsExecutionTool=True)
    return Path(path)


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(fmu)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    return extract(fmu, unzipdir=str(tmp_path_factory.mktemp("unzipped")))


from fmi_logger import Logger  # noqa: E402


class Train:
    def __init__(self, md, unzipped, name="train"):
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = Logger()
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.s.instantiate(callbacks=self.log.cb, loggingOn=True)
        self.t = 0.0
        self.F = [self.vr[f"F[{i + 1}]"] for i in range(N)]
        self.u = [self.vr[f"u_rail[{i + 1}]"] for i in range(N)]
        self.v = [self.vr[f"v_rail[{i + 1}]"] for i in range(N)]
        self.out = [v.valueReference for v in md.modelVariables if v.causality == "output"]

    def init(self, reals=None, u=None):
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        for k, x in (reals or {}).items():
            self.s.setReal([self.vr[k]], [x])
        if u is not None:
            self.s.setReal(self.u, list(u))
        self.s.exitInitializationMode()
        return self

    def step(self, h, u=None, v=None):
        if u is not None:
            self.s.setReal(self.u, list(u))
        if v is not None:
            self.s.setReal(self.v, list(v))
        self.s.doStep(self.t, h)
        self.t += h
        return np.array(self.s.getReal(self.F))

    def outputs(self):
        return np.array(self.s.getReal(self.out))

    def free(self):
        self.s.terminate()
        self.s.freeInstance()


def test_validate_fmu_reports_no_problems(fmu, md):
    assert fmpy.validation.validate_fmu(str(fmu)) == []
    names = {v.name: v for v in md.modelVariables}
    for i in range(1, N + 1):
        assert names[f"u_rail[{i}]"].causality == "input" and names[f"F[{i}]"].causality == "output"
        assert names[f"contact_lost[{i}]"].causality == "output"
    assert names["car[1].a_carbody"].causality == "output" and names["car[1].bogie[2].a"].causality == "output"
    # start values = the JSON defaults (attributes at build time)
    assert float(names["roughness.length"].start) == 50.0
    assert float(names["susp.k_primary"].start) == train_defaults()["susp.k_primary"]


def _core_reference(h, n_steps):
    """VehicleIntegrator on a rigid rail with the roughness profile rebuilt from the roughness module:
    ISO 3095 limit spectrum, length 50 m, dx 1 mm, seed 7, centred on s_front; the profile is sampled
    at the internal step ends (h split into equal steps <= 1e-4 s)."""
    model = VehicleModel(TrainParams(cars=(metro_car("T"),)))
    s, r = rg.generate_band_profile(rg.spectrum("iso3095_2013"), 50.0, 1e-3, np.random.default_rng(7))
    prof = rg.RoughnessProfile(s + 3.0 - 25.0, r, outside="periodic")
    V = 50 / 3.6
    pos = lambda t: model.wheel_positions(3.0 + V * t)  # noqa: E731
    itg = VehicleIntegrator(model, 0.0, prof(pos(0.0)), 1e-4)
    nsub = int(np.ceil(h / 1e-4 - 1e-9))
    tau = h / nsub
    out, t = [], 0.0
    for _ in range(n_steps):
        for k in range(nsub):
            itg.advance(tau, 0.0, 0.0, prof(pos(t + k * tau)), prof(pos(t + (k + 1) * tau)))
        t += h
        out.append(itg.F.copy())
    return np.array(out)


@pytest.mark.parametrize("h", [1e-4, 1e-3])
def test_rigid_rail_reproduces_core_vehicle(md, unzipped, h):
    # u_rail = v_rail = 0: the FMU must give the core integrator's forces; same arithmetic, so
    # agreement to round-off (asserted 1e-9 N, i.e. 1e-14 of the 70 kN load; measured 0).
    n = int(round(0.05 / h))
    ref = _core_reference(h, n)
    tr = Train(md, unzipped).init(u=[0.0] * N)
    F = np.array([tr.step(h, [0.0] * N, [0.0] * N) for _ in range(n)])
    tr.free()
    assert np.std(ref) > 50.0                          # the roughness does excite
    assert np.max(np.abs(F - ref)) <= 1e-9


def test_train_model_matches_fmu_and_static_start(md, unzipped):
    # The glue alone on a deflected rail: static equilibrium on u_static (contact forces = static
    # wheel loads from statics, exact: each car is statically determinate; asserted 1e-6 N)
    # and the FMU initialised with the same u gives the same first steps (round-off).
    u_static = np.array([3.1e-3, 3.3e-3, 3.3e-3, 3.1e-3])
    p = dict(PARAMS, **{"roughness.type": 0})
    tm = TrainModel(p, 1)
    F0 = tm.initialize(u_static)
    assert np.allclose(F0, tm.static_wheel_loads(), rtol=0, atol=1e-6)
    tr = Train(md, unzipped).init(reals={"roughness.scale": 0.0}, u=u_static)
    for _ in range(20):
        Ff = tr.step(5e-4, u_static, [0.0] * N)
        Fm = tm.step(5e-4, u_static, 0.0)
        assert np.max(np.abs(Ff - Fm)) <= 1e-9
    assert np.max(np.abs(Fm - tm.static_wheel_loads())) < 1e-3   # equilibrium is kept (round-off)
    tr.free()


def test_state_save_restore_bit_identical(md, unzipped):
    tr = Train(md, unzipped).init(u=[0.0] * N)
    for _ in range(10):
        tr.step(1e-3, [1e-4, 0, 0, 0], [0.01, 0, 0, 0])
    st = tr.s.getFMUstate()
    blob = tr.s.serializeFMUstate(st)
    a = [tr.step(1e-3, [2e-4, 0, 0, 0], [0.0] * N) for _ in range(10)] + [tr.outputs()]
    tr.s.setFMUstate(st)
    tr.t -= 10e-3
    b = [tr.step(1e-3, [2e-4, 0, 0, 0], [0.0] * N) for _ in range(10)] + [tr.outputs()]
    st2 = tr.s.deSerializeFMUstate(blob)
    tr.s.setFMUstate(st2)
    tr.t -= 10e-3
    c = [tr.step(1e-3, [2e-4, 0, 0, 0], [0.0] * N) for _ in range(10)] + [tr.outputs()]
    tr.s.freeFMUstate(st)
    tr.s.freeFMUstate(st2)
    tr.free()
    for x, y, z in zip(a, b, c):
        assert np.array_equal(x, y) and np.array_equal(x, z)


def test_bad_parameter_gives_error_status_and_names_it(md, unzipped):
    tr = Train(md, unzipped, name="bad")
    with pytest.raises(FMICallException) as exc:
        tr.init(reals={"susp.k_primary": -1.0})
    assert exc.value.status != OK
    assert "susp.k_primary" in tr.log.text() and "-1.0" in tr.log.text()


def test_nan_input_gives_discard(md, unzipped):
    tr = Train(md, unzipped, name="nan").init(u=[0.0] * N)
    tr.step(1e-3, [0.0] * N, [0.0] * N)
    with pytest.raises(FMICallException) as exc:
        tr.step(1e-3, [0.0, float("nan"), 0.0, 0.0], [0.0] * N)
    assert exc.value.status == DISCARD
    assert "u_rail[2]" in tr.log.text()
    tr.free()


def test_parameter_errors_name_value_and_range():
    with pytest.raises(ParameterError, match=r"susp\.k_primary = -1 is invalid: must be > 0"):
        validate({"susp.k_primary": -1})
    with pytest.raises(ParameterError, match=r"roughness\.type = 9 is invalid: must be an integer in 0\.\.4"):
        validate({"roughness.type": 9})
    with pytest.raises(ParameterError, match=r"bogie\.wheelbase = 20\.0 is invalid: must be < bogie\.distance"):
        TrainModel({"bogie.wheelbase": 20.0}, 1)
    with pytest.raises(ParameterError, match="not a parameter"):
        validate({"car.mass": 1.0})
