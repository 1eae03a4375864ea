"""Tests of the rail FMU (CurvedRailTrack.fmu, pythonfmu) through FMI hosts: fmpy and libcosim.

One small FMU per module (3 wheels, solver.dt = 5e-4 s, built in about 1.5 s with its Green's
functions shipped) and a temporary Green's function cache (CURVEDRAIL_CACHE). References are
independent of the FMU plumbing: the core's static receptance (PeriodicTrack at 1 mHz), the
core's frequency-domain moving-load solution (curvedrail.track.moving, no lattice, no kernels), the
core's TrackUnderTrain stepped directly, linearity, fmpy's model-description validator and a
second FMI master (libcosim, C++).

Known error of the time-domain engine (tests/core/test_greens.py): the kernels' frequency integral
stops at the Nyquist frequency of dt, -0.3..-0.44 % on this track at dt = 5e-4 s; the FMU
defaults truncate the kernels' memory and prune pairs at solver.tol = 1e-3 of the self-kernel's
static sum (at most 0.1 % per kernel, 3 kernels per wheel here). Tolerances are set from these.
"""
import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmu_builds import greens_cache

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
import fmpy.validation  # noqa: E402
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from curvedrail.track.moving import moving_load_response  # noqa: E402
from curvedrail.track.periodic import PeriodicTrack  # noqa: E402
from curvedrail.models.packing import unpack_rows  # noqa: E402
from curvedrail.models.track_model import TrackUnderTrain, rail_defaults, track_from_parameters  # noqa: E402

N_WHEELS = 3
S0 = [0.3, -2.2, -4.7]          # off the support lattice (phi != 0), 2.5 m apart
DT = 5e-4
F_STATIC = 70e3
OK, DISCARD, FATAL = 0, 2, 4
U = [f"u[{i + 1}]" for i in range(N_WHEELS)]
OUT = U + [f"v[{i + 1}]" for i in range(N_WHEELS)] + ["obs.u", "obs.v", "obs.a"]
N_OUT = len(OUT)
I_OBS_U = OUT.index("obs.u")


# ----------------------------------------------------------------------------------------------
# fixtures and helpers
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    d = greens_cache(tmp_path_factory)
    mp = pytest.MonkeyPatch()
    mp.setenv("CURVEDRAIL_CACHE", str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def params():
    p = rail_defaults(N_WHEELS, S0)
    p["solver.dt"] = DT
    return p


@pytest.fixture(scope="module")
def fmu(cache_dir, params, tmp_path_factory):
    from railcosim.fmus.build import build_rail_fmu

    out = tmp_path_factory.mktemp("fmu")
    return build_rail_fmu(params, N_WHEELS, out, static_forces=[F_STATIC] * N_WHEELS)


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(fmu)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    return extract(fmu, unzipdir=str(tmp_path_factory.mktemp("unzipped")))


from fmi_logger import Logger  # noqa: E402


class Rail:
    """One FMU2Slave instance, by variable name."""

    def __init__(self, md, unzipped, name="rail", logger=None):
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.logger = logger or Logger()
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.s.instantiate(callbacks=self.logger.cb, loggingOn=True)
        self.t = 0.0
        self.extra = [v.name for v in md.modelVariables if v.causality == "output" and v.name not in OUT]

    def init(self, reals=None, ints=None, F=None):
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        for k, x in (reals or {}).items():
            self.s.setReal([self.vr[k]], [x])
        for k, x in (ints or {}).items():
            self.s.setInteger([self.vr[k]], [int(x)])
        if F is not None:
            self.set_F(F)
        self.s.exitInitializationMode()
        self.t = 0.0
        return self

    def set_F(self, F):
        self.s.setReal([self.vr[f"F[{i + 1}]"] for i in range(N_WHEELS)], [float(x) for x in F])

    def outputs(self):
        """All outputs, in the order of OUT (u, v, obs: the physical outputs first)."""
        return np.array(self.s.getReal([self.vr[n] for n in OUT + self.extra]))

    def step(self, h, F=None):
        if F is not None:
            self.set_F(F)
        self.s.doStep(self.t, h)
        self.t += h
        return self.outputs()

    def free(self):
        self.s.terminate()
        self.s.freeInstance()


def _status_of(call):
    try:
        call()
    except FMICallException as exc:
        return exc.status
    return OK


# ----------------------------------------------------------------------------------------------
# model description
# ----------------------------------------------------------------------------------------------
# Base-unit exponents written here by hand (independent of railcosim.fmus.build.UNITS).
_BASE = {"N": {"kg": 1, "m": 1, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2}, "Hz": {"s": -1},
         "m": {"m": 1}, "s": {"s": 1}, "kg": {"kg": 1}}


def _parse_unit(unit: str) -> dict:
    """'N.s/m' -> {'kg': 1, 's': -1}; 'kg/m3', 'm/s2', '1/m' too."""
    num, _, den = unit.partition("/")
    out = {}
    for part, sign in ((num, 1), (den, -1)):
        for tok in filter(None, part.split(".")):
            if tok == "1":
                continue
            base = tok.rstrip("0123456789")
            power = int(tok[len(base):] or 1)
            for b, e in _BASE[base].items():
                out[b] = out.get(b, 0) + sign * power * e
    return {k: e for k, e in out.items() if e}


def test_validate_fmu_reports_no_problems(fmu):
    assert fmpy.validation.validate_fmu(str(fmu)) == []


def test_model_description_units_causality_dependencies(fmu, md):
    var = {v.name: v for v in md.modelVariables}
    expected = {"F[{}]": "N", "u[{}]": "m", "v[{}]": "m/s"}
    for i in range(1, N_WHEELS + 1):
        for pat, unit in expected.items():
            assert var[pat.format(i)].unit == unit, pat.format(i)
        assert var[f"wheel.s0[{i}]"].unit == "m"
        assert var[f"F[{i}]"].causality == "input"
    for name, unit in (("obs.u", "m"), ("obs.v", "m/s"), ("obs.a", "m/s2"), ("obs.s", "m"), ("speed", "m/s"),
                       ("pad.k", "N/m"), ("pad.c", "N.s/m"), ("rail.E", "Pa"), ("rail.I", "m4"),
                       ("rail.rho", "kg/m3"), ("track.curvature", "1/m"), ("solver.dt", "s"),
                       ("pad.f_peak", "Hz"), ("ballast.c", "N.s/m"), ("sleeper.mass", "kg")):
        assert var[name].unit == unit, name
    # every Real parameter has a unit unless it is dimensionless
    dimensionless = {"rail.nu", "rail.shear_coef", "pad.eta_max", "solver.tol", "rail.loss_factor"}
    for v in md.modelVariables:
        if v.causality == "parameter" and v.type == "Real" and v.name not in dimensionless:
            assert v.unit, v.name
        assert v.description and v.description.strip(), v.name
    # UnitDefinitions agree with the unit names (parsed here)
    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    defs = {u.get("name"): {k: int(e) for k, e in u.find("BaseUnit").attrib.items()}
            for u in root.iter("Unit")}
    used = {v.unit for v in md.modelVariables if v.unit}
    assert used <= set(defs)
    for name in used:
        assert {k: e for k, e in defs[name].items() if e} == _parse_unit(name), name
    # outputs: initial exact, no direct feedthrough; parameters: fixed, exact
    outs = [v for v in md.modelVariables if v.causality == "output"]
    assert set(OUT) <= {v.name for v in outs}
    for i in range(1, N_WHEELS + 1):                  # interface-model outputs (if present)
        if f"C[{i}]" in var:
            assert var[f"C[{i}]"].unit == "m/N" and var[f"u_free[{i}]"].unit == "m"
    assert all(v.initial == "exact" for v in outs)
    assert [o.variable.name for o in md.outputs] == [v.name for v in outs]
    assert all(o.dependencies == [] for o in md.outputs)
    xml_outputs = root.find("ModelStructure/Outputs")
    assert all(u.get("dependencies") == "" for u in xml_outputs)
    assert all(v.variability == "fixed" and v.initial == "exact"
               for v in md.modelVariables if v.causality == "parameter")
    de = md.defaultExperiment
    assert de is not None and float(de.startTime) == 0.0 and float(de.stopTime) > 0 and float(de.stepSize) == DT
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


# ----------------------------------------------------------------------------------------------
# physics through the FMI interface
# ----------------------------------------------------------------------------------------------
def test_low_speed_constant_forces_give_static_deflection(md, unzipped, params):
    # Speed 1 m/s (the FMU recomputes its Green's functions at init: M = 1250 steps per bay).
    # Reference: static receptance of the core (PeriodicTrack at 1 mHz) superposed over the
    # wheels at their current positions, u_i = sum_j H0(s_i, s_j) F_j, and at obs.s.
    # Tolerance 1.2 %: the Nyquist truncation (-0.44 % mean on this track at dt = 5e-4 s), memory
    # truncation and pruning at solver.tol = 1e-3 (<= 0.1 % per kernel, 3 kernels per wheel);
    # the speed effects are O(c V / k-scale) ~ 3e-5 at 1 m/s (test_greens: 1.4e-4 at 5 m/s).
    # The sleeper-passing modulation (0.36 %) is below the tolerance: the check is the level and
    # the interaction between wheels (the cross terms are 19 % of u[2] here, checked below).
    V = 1.0
    F = np.array([60e3, 80e3, 70e3])
    r = Rail(md, unzipped).init({"speed": V}, F=F)
    pt = PeriodicTrack(track_from_parameters(params), [1e-3])
    h = 25 * DT
    errs = []
    cross_share = None
    for k in range(26):                       # 0.65 s: wheels cross a whole bay
        y = r.outputs() if k == 0 else r.step(h)
        s = np.array(S0) + V * r.t
        H = np.array([pt.receptance(s, sj)[0].real for sj in s]).T   # H[i, j] = H0(s_i, s_j)
        u_ref = H @ F
        obs_ref = pt.receptance(s, params["obs.s"])[0].real @ F         # reciprocity: H(x_obs, s_j)
        errs.append(np.r_[y[:N_WHEELS] / u_ref - 1.0, y[I_OBS_U] / obs_ref - 1.0])
        cross_share = 1.0 - H[1, 1] * F[1] / u_ref[1]
    r.free()
    errs = np.array(errs)
    print("static: max |err| per output", np.abs(errs).max(axis=0))
    assert np.abs(errs).max() < 1.2e-2
    assert cross_share > 0.1                  # the wheels' interaction is a real part of the check
    # measured max |err|: u[1] 0.95 %, u[2] 0.59 %, u[3] 0.29 %, obs.u 0.95 % (budget above:
    # 0.44 % Nyquist + up to 3 x 0.1 % memory/pruning + the sleeper modulation the engine
    # reproduces only partly at f_max = Nyquist, test_greens: 66 %); bound 1.2 %.


def _passing_value(track, x_r, loads, V, f_max=1000.0):
    """Fixed-receiver response at x_r at the instant the first load passes it (curvedrail.track.moving
    puts the middle of the loads at the middle of its window: with loads symmetric about the
    first load the first load passes at sample N/2)."""
    offs = [o for o, _ in loads]
    # mirror pad with zero loads so that the middle of the train is the first load
    m = max(abs(min(offs)), abs(max(offs)))
    res = moving_load_response(track, V, x_r=x_r, loads=list(loads) + [(-m, 0.0), (m, 0.0)], f_max=f_max)
    k = len(res.time_s) // 2
    assert abs(res.load_position_m[k] - x_r) < 1e-9
    return res.response[k]


def test_constant_forces_at_50_kmh_reproduce_frequency_domain_moving_load(md, unzipped, params):
    # Reference: curvedrail.track.moving.moving_load_response (frequency domain, Floquet cell sum,
    # f_max = 1 kHz: truncation ~1e-4) at the wheel's position when it passes, the other wheels
    # offset by s_i - s_j. Tolerance 1 % (the issue's): Nyquist truncation -0.3..-0.44 % at
    # dt = 5e-4 s plus memory truncation/pruning <= 0.3 %.
    V = params["speed"]
    F = np.array([70e3, 50e3, 90e3])
    r = Rail(md, unzipped).init(F=F)
    track = track_from_parameters(params)
    M = int(round(params["track.spacing"] / (V * DT)))
    steps = {10: None, 40: None, 75: None}    # three places in the bay
    for k in range(1, max(steps) + 1):
        y = r.step(DT)
        if k in steps:
            steps[k] = (y.copy(), np.array(S0) + k * params["track.spacing"] / M)
    r.free()
    errs = []
    for k, (y, s) in steps.items():
        for i in range(N_WHEELS):
            ref = _passing_value(track, s[i], [(s[i] - s[j], F[j]) for j in range(N_WHEELS)], V)
            errs.append(y[i] / ref - 1.0)
    print("moving 50 km/h: errors", np.round(errs, 5))
    assert np.all(np.abs(errs) < 1e-2), errs
    # measured: -0.44 .. -0.58 %


def test_harmonic_forces_fmu_equals_core_bit_for_bit(md, unzipped, params, cache_dir, tmp_path):
    # FMU plumbing only: the same forces through FMI and through the core's TrackUnderTrain
    # (Green's functions computed afresh here in a separate cache, not read from the FMU)
    # must give the same bits. Two-step communication interval (the FMU substeps).
    t = np.arange(120) * 2 * DT
    F = F_STATIC + 20e3 * np.sin(2 * np.pi * np.outer(t + DT, [40.0, 55.0, 90.0]))
    core = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    assert core.table.info.get("computed")
    core.initialize(F[0])
    r = Rail(md, unzipped).init(F=F[0])
    a, b = [r.outputs()[:N_OUT]], [np.r_[core.u, core.v, core.obs]]
    for Fk in F:
        a.append(r.step(2 * DT, Fk)[:N_OUT])
        core.step(2 * DT, Fk)
        b.append(np.r_[core.u, core.v, core.obs])
    r.free()
    a, b = np.array(a), np.array(b)
    assert np.array_equal(a, b)
    assert np.ptp(a[:, 0]) > 1e-2 * np.abs(a[:, 0]).mean()   # the forces really varied the output


# ----------------------------------------------------------------------------------------------
# FMU state, reset, instances, memory
# ----------------------------------------------------------------------------------------------
def _forces(n, seed):
    rng = np.random.default_rng(seed)
    return F_STATIC + 5e3 * rng.standard_normal((n, N_WHEELS))


def test_get_set_and_serialized_fmu_state_are_bit_identical(md, unzipped):
    F = _forces(200, 3)
    r = Rail(md, unzipped).init(F=F[0])
    for Fk in F[:37]:
        r.step(DT, Fk)
    st = r.s.getFMUstate()
    blob = r.s.serializeFMUstate(st)
    t_saved = r.t
    a = np.array([r.step(DT, Fk) for Fk in F[37:]])
    r.s.setFMUstate(st)
    r.t = t_saved
    b = np.array([r.step(DT, Fk) for Fk in F[37:]])
    assert np.array_equal(a, b)
    # serialized state into a second, fresh instance (initialized with other inputs)
    r2 = Rail(md, unzipped, name="rail2").init(F=[1e3, 2e3, 3e3])
    st2 = r2.s.deSerializeFMUstate(blob)
    r2.s.setFMUstate(st2)
    r2.t = t_saved
    c = np.array([r2.step(DT, Fk) for Fk in F[37:]])
    assert np.array_equal(a, c)
    # not trivially equal: the restored outputs differ from a run that was not restored
    assert not np.array_equal(a[5], r.step(DT, F[42]))
    r.s.freeFMUstate(st)
    r2.s.freeFMUstate(st2)
    r.free()
    r2.free()


def test_reset_and_independent_instances(md, unzipped):
    F = _forces(60, 5)
    solo = Rail(md, unzipped, "solo").init(F=F[0])
    ref = np.array([solo.step(DT, Fk) for Fk in F])
    # reset, then the same run again: the same bits
    solo.s.reset()
    solo.init(F=F[0])
    again = np.array([solo.step(DT, Fk) for Fk in F])
    solo.free()
    assert np.array_equal(ref, again)
    # two instances stepped alternately with different inputs: A with F, B with F / 2.
    A = Rail(md, unzipped, "A").init(F=F[0])
    B = Rail(md, unzipped, "B").init(F=0.5 * F[0])
    ya, yb = [], []
    for Fk in F:
        ya.append(A.step(DT, Fk))
        yb.append(B.step(DT, 0.5 * Fk))
    A.free()
    B.free()
    ya, yb = np.array(ya), np.array(yb)
    assert np.array_equal(ya, ref)                  # A is not disturbed by B
    # linearity: B = A / 2 to rounding (the engine is linear in F; the factor 0.5 is exact in
    # binary, so the difference is at most a few ulp of the sums: 1e-12 relative)
    ya, yb = ya[:, :N_OUT], yb[:, :N_OUT]            # (C[i], a compliance, does not scale with F)
    scale = np.abs(ya).max(axis=0)
    assert np.all(np.abs(yb - 0.5 * ya) <= 1e-12 * scale)


def test_repeated_instantiate_free_does_not_grow_memory(md, unzipped):
    """Instantiate -> initialise -> 5 steps -> free, repeated in one process: what stays behind per
    cycle, measured where it is allocated (tracemalloc sees Python objects and numpy's buffers;
    RSS did not: with 20 whole instances kept alive it grew 4 MB against a 17 MB bound, because
    the allocator reuses freed memory). Checked: no instance stays alive, the memory left per
    cycle is below LEAK_BOUND, the entry module's dict keeps its reference count (pythonfmu
    0.7.0's findClass releases it once per instantiation) and sys.path does not grow (it inserts
    the resources folder each time). The measurement is calibrated in the test itself: with the
    instances kept alive (a planted leak) the same measurement must exceed the bound.
    Without the fix in curvedrail_fmi (CURVEDRAIL_FINDCLASS_FIX=0: findClass's copy of the slave
    class kept, about 50 kB per cycle) this test fails."""
    import gc
    import tracemalloc

    LEAK_BOUND = 20e3                                # bytes per cycle
    n = 8

    def cycle(k, keep=None):
        x = Rail(md, unzipped, f"cycle{k}").init()
        for _ in range(5):
            x.step(DT)
        if keep is not None:                          # the planted leak: the slave object itself
            keep.extend(o for o in gc.get_objects() if type(o).__name__ == "CurvedRailTrack"
                        and type(o).__module__ == "CurvedRailTrack")
        x.s.terminate()
        x.s.fmi2FreeInstance(x.s.component)          # the library stays loaded (conftest.py)

    def per_cycle(keep=None):
        """Bytes left per cycle: the smaller of two consecutive windows of n cycles (a one-off
        resize, e.g. of the interned strings' table, 1.9 MB once here, lands in one of them)."""
        gc.collect()
        tracemalloc.start()
        marks = [tracemalloc.get_traced_memory()[0]]
        for _ in range(2):
            for k in range(n):
                cycle(k, keep)
            gc.collect()
            marks.append(tracemalloc.get_traced_memory()[0])
        tracemalloc.stop()
        return min(marks[1] - marks[0], marks[2] - marks[1]) / n

    for k in range(3):                               # warm up: imports, plans, caches
        cycle(k)
    gc.collect()
    module = sys.modules["CurvedRailTrack"]
    refs0, path0 = sys.getrefcount(vars(module)), len(sys.path)
    leaked = per_cycle()
    gc.collect()
    live = sum(type(o).__name__ == "CurvedRailTrack" and type(o).__module__ == "CurvedRailTrack"
               for o in gc.get_objects())
    refs1, path1 = sys.getrefcount(vars(module)), len(sys.path)
    kept = []
    planted = per_cycle(kept)
    print(f"left per cycle: {leaked / 1e3:.1f} kB; with the instances kept alive {planted / 1e3:.0f} kB; "
          f"module dict refs {refs0} -> {refs1}; sys.path {path0} -> {path1}")
    assert planted > LEAK_BOUND                      # the measurement sees a leaked instance
    assert leaked < LEAK_BOUND
    assert live == 0
    assert refs1 == refs0 and path1 == path0


# ----------------------------------------------------------------------------------------------
# errors: statuses and messages
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("reals, ints, name", [
    ({"pad.k": -4.2e6}, {}, "pad.k"),
    ({"speed": 0.0}, {}, "speed"),
    ({"wheel.s0[3]": -2.0}, {}, "wheel.s0[3]"),      # behind wheel 2 at -2.2: out of order
    ({"rail.E": float("nan")}, {}, "rail.E"),
    ({"pad.width": -0.1}, {}, "pad.width"),
    ({"solver.dt": 0.0}, {}, "solver.dt"),
    ({}, {"support.type": 7}, "support.type"),
])
def test_invalid_parameter_is_fatal_and_named(md, unzipped, reals, ints, name):
    r = Rail(md, unzipped)
    status = _status_of(lambda: r.init(reals, ints))
    assert status == FATAL
    errors = r.logger.text(status=3) + r.logger.text(status=4)
    assert f"{name} = " in errors and "invalid" in errors, r.logger.messages   # the FMI name, as set
    r.s.freeInstance()


def test_failed_calls_leave_the_host_intact(md, unzipped):
    """Python's own reference counts after instantiate -> invalid parameter (fmi2Fatal) -> free,
    repeated: the slave class (shared by every instance in this process) keeps its count and the
    failed instances are released, each exactly once. pythonfmu 0.7.0 alone releases the class,
    the instance and its log queue twice per failed call (curvedrail_fmi._guarded): the class
    count then drops by one per cycle until the class is freed under the host."""
    import gc
    probe = Rail(md, unzipped, "probe")
    cls = type(next(o for o in gc.get_objects() if type(o).__name__ == "CurvedRailTrack"
                    and type(o).__module__ == "CurvedRailTrack"))
    probe.free()

    def live():
        gc.collect()
        return sum(type(o) is cls for o in gc.get_objects())

    live0 = live()
    refs0 = sys.getrefcount(cls)
    for k in range(6):
        r = Rail(md, unzipped, f"fail{k}")
        assert _status_of(lambda: r.init({"pad.k": -1.0})) == FATAL
        r.s.freeInstance()
    assert live() == live0
    assert sys.getrefcount(cls) == refs0, (sys.getrefcount(cls), refs0)


def test_nan_force_and_bad_step_size_are_discard(md, unzipped):
    r = Rail(md, unzipped).init()
    y0 = r.step(DT)
    r.set_F([70e3, float("nan"), 70e3])
    assert _status_of(lambda: r.s.doStep(r.t, DT)) == DISCARD
    assert "F[2]" in r.logger.text(status=3)
    r2 = Rail(md, unzipped, "r2").init()
    assert _status_of(lambda: r2.s.doStep(0.0, 1.5 * DT)) == DISCARD
    assert "step_size" in r2.logger.text(status=3)
    # a discarded step leaves the instance usable with a valid step
    r2.step(2 * DT)
    assert np.all(np.isfinite(r2.outputs()))
    assert np.all(np.isfinite(y0))
    r.s.freeInstance()
    r2.free()


def test_wheel_off_the_rail_is_not_an_error(md, unzipped):
    # F[1] = 0 (wheel lifted): OK, and by linearity u(0, F2, F3) = u(F1, F2, F3) - u(F1, 0, 0)
    # to rounding (1e-9 of the largest output: sums of ~1e3 terms of mixed sign).
    F = np.array([70e3, 65e3, 75e3])
    runs = {}
    for key, Fk in (("all", F), ("off", F * [0, 1, 1]), ("one", F * [1, 0, 0])):
        r = Rail(md, unzipped, key).init(F=F)       # all start loaded; wheel 1 lifts at t = 0
        runs[key] = np.array([r.step(DT, Fk) for _ in range(50)])
        assert r.logger.text(status=3) == ""
        r.free()
    # every run starts from the same loaded state: y = free(initial state) + forced(inputs), so
    # off - all + one = free + forced(0) = the run with all wheels lifted.
    free_resp = runs["off"] - runs["all"] + runs["one"]
    r = Rail(md, unzipped, "none").init(F=F)
    zero = np.array([r.step(DT, [0.0, 0.0, 0.0]) for _ in range(50)])
    r.free()
    scale = np.abs(runs["all"]).max()
    assert np.all(np.abs(free_resp - zero) <= 1e-9 * scale)
    assert np.all(np.isfinite(runs["off"]))
    assert np.abs(runs["off"][-1, 0] - runs["all"][-1, 0]) > 0.1 * abs(runs["all"][-1, 0])  # lifted: smaller


_PERCENT_SCRIPT = textwrap.dedent("""
    import sys
    from ctypes import byref
    from fmpy import extract, read_model_description, calloc, free
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
    from fmpy.logging import addLoggerProxy
    fmu, where = sys.argv[1], sys.argv[2]
    md = read_model_description(fmu)
    d = extract(fmu, unzipdir=where)
    msgs = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, st, cat, msg: msgs.append(msg.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="pct")
    s.instantiate(callbacks=cb, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s.setReal([vr["speed"]], [float(sys.argv[3])])
    s.exitInitializationMode()
    s.terminate()
    s.fmi2FreeInstance(s.component)   # not s.freeInstance(): see the test
    print("MESSAGES:" + repr(msgs), flush=True)
""")


def test_percent_in_a_log_message_does_not_crash_the_host(fmu, tmp_path, params):
    # The init message names the Green's function file. Put the tables of another speed in a
    # user cache (CURVEDRAIL_CACHE) whose folder name holds printf directives; the FMU, set to
    # that speed, finds them there (not in its resources) and logs the path. Unescaped, %s/%n
    # would read/write through garbage pointers in fmpy's formatting proxy. In a subprocess, so
    # that a crash fails this test and not the whole session.
    # (Not tested: an FMU *extracted* into a folder with '%' in its name segfaults inside
    # pythonfmu 0.7's fmi2Instantiate even with logging off, before any of our code runs.)
    # The script frees the instance (keeping the FMU's library loaded, as our master and the
    # test session do, conftest.py), prints the messages and exits normally: the exit code
    # covers the interpreter's finalisation too. (Earlier aborts at that exit, 2 of about 60
    # runs, were pythonfmu's write into freed memory at exit, fixed in curvedrail_fmi:
    # tests/fmu/test_host_exit.py.)
    pct = tmp_path / "cache%s%n%d"
    V = 0.9 * params["speed"]
    TrackUnderTrain(dict(params, speed=V), N_WHEELS, cache_dirs=[pct])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), CURVEDRAIL_CACHE=str(pct))
    res = subprocess.run([sys.executable, "-c", _PERCENT_SCRIPT, str(fmu), str(tmp_path / "x"), repr(V)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("MESSAGES:")][0]
    assert "cache%s%n%d" in line                     # printed literally, after the printf proxy


# ----------------------------------------------------------------------------------------------
# other masters: fmpy.simulate_fmu and libcosim (C++)
# ----------------------------------------------------------------------------------------------
N_HOST_STEPS = 40
F_HOST = 55e3


def _simulate_fmpy(fmu):
    names = [f"F[{i + 1}]" for i in range(N_WHEELS)]
    sig = np.array([(0.0,) + (F_HOST,) * N_WHEELS, (1.0,) + (F_HOST,) * N_WHEELS],
                   dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
    out = OUT
    res = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=N_HOST_STEPS * DT, step_size=DT,
                            output_interval=DT, input=sig, output=out)
    return res["time"], np.column_stack([res[n] for n in out])


def test_fmpy_simulate_fmu_equals_direct_fmi_calls(fmu, md, unzipped):
    t, y = _simulate_fmpy(fmu)
    assert len(t) == N_HOST_STEPS + 1 and abs(t[-1] - N_HOST_STEPS * DT) < 1e-12
    r = Rail(md, unzipped).init(F=[F_HOST] * N_WHEELS)
    ref = np.array([r.outputs()[:N_OUT]] + [r.step(DT)[:N_OUT] for _ in range(N_HOST_STEPS)])
    r.free()
    scale = np.abs(ref).max(axis=0)
    assert np.all(np.abs(y - ref) <= 1e-12 * scale)
    # the input reached the FMU: u scales with the force (55 kN, not the 70 kN start value)
    r = Rail(md, unzipped).init()
    y70 = r.outputs()
    r.free()
    assert abs(y[0, 0] / y70[0] - F_HOST / F_STATIC) < 1e-9


_LIBCOSIM_SCRIPT = textwrap.dedent("""
    import sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
    log_output_level(CosimLogLevel.ERROR)
    fmu, dt_ns, n, F, nw = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
    ex = CosimExecution.from_step_size(step_size=dt_ns)          # nanoseconds
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=fmu, instance_name="rail"))
    vr = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference for v in ex.slave_variables(idx)}
    out = [f"u[{i + 1}]" for i in range(nw)] + [f"v[{i + 1}]" for i in range(nw)] + ["obs.u", "obs.v", "obs.a"]
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    for i in range(nw):
        ex.real_initial_value(idx, vr[f"F[{i + 1}]"], F)
    rows = []
    for k in range(n):
        ex.step(1)
        rows.append(obs.last_real_values(idx, [vr[x] for x in out]))
    print("ROWS:" + repr(rows))
""")


def test_libcosim_equals_fmpy(fmu, cache_dir):
    # libcosim (C++ master, via libcosimpy) loads the pythonfmu FMU in this Python process's
    # interpreter (libpython is already loaded: no preload needed). In a subprocess: libcosim
    # unpacks and loads its own copy of the FMU binary, and a crash must not take the session.
    # Note: CosimExecution.from_step_size takes nanoseconds (a float 5e-4 becomes int 0 and
    # add_local_slave then segfaults).
    pytest.importorskip("libcosimpy")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    res = subprocess.run([sys.executable, "-c", _LIBCOSIM_SCRIPT, str(fmu), str(int(round(DT * 1e9))),
                          str(N_HOST_STEPS), repr(F_HOST), str(N_WHEELS)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("ROWS:")][0]
    y_cosim = np.array(eval(line[5:]))
    _, y_fmpy = _simulate_fmpy(fmu)
    scale = np.abs(y_fmpy).max(axis=0)
    assert y_cosim.shape == y_fmpy[1:].shape
    assert np.all(np.abs(y_cosim - y_fmpy[1:]) <= 1e-12 * scale)


def test_eccentric_contact_roll_outputs_equal_the_core(cache_dir, params, tmp_path):
    # With lateral contact offsets the FMU is built with phi[i] outputs; through fmpy it must give
    # the core TrackUnderTrain's contact displacements and twists bit for bit (same tables, same
    # arithmetic), and the twist must be the large, offset-driven one (the core's own physics is
    # checked against the receptances in tests/core/test_greens.py).
    from railcosim.fmus.build import build_rail_fmu

    p = dict(params)
    for i in range(1, N_WHEELS + 1):
        p[f"wheel.e[{i}]"] = 0.02
    path = build_rail_fmu(p, N_WHEELS, tmp_path / "ecc", static_forces=[F_STATIC] * N_WHEELS)
    md_e = read_model_description(path)
    var = {v.name: v for v in md_e.modelVariables}
    assert var["phi[1]"].unit == "rad" and var["wheel.e[2]"].unit == "m"
    ud = extract(path, unzipdir=str(tmp_path / "ecc_x"))
    f = FMU2Slave(guid=md_e.guid, unzipDirectory=ud, modelIdentifier=md_e.coSimulation.modelIdentifier,
                  instanceName="ecc")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md_e.modelVariables}
    F = [vr[f"F[{i + 1}]"] for i in range(N_WHEELS)]
    outs = [vr[f"u[{i + 1}]"] for i in range(N_WHEELS)] + [vr[f"phi[{i + 1}]"] for i in range(N_WHEELS)]
    core = TrackUnderTrain(p, N_WHEELS, roll=True)
    core.initialize([F_STATIC] * N_WHEELS)
    for k in range(10):
        forces = [F_STATIC + 1e3 * (k + i) for i in range(N_WHEELS)]
        f.setReal(F, forces)
        f.doStep(k * DT, DT)
        core.step(DT, forces)
        assert f.getReal(outs) == list(core.u) + list(core.phi)
    f.terminate()
    f.freeInstance()
    assert abs(core.phi[0]) > 1e-3   # 20 mm offset: about 0.02 rad on the soft metro pads


# ----------------------------------------------------------------------------------------------
# Interface models and compiled kernels of the core
# ----------------------------------------------------------------------------------------------
def test_interface_models_predict_the_next_steps_exactly(params, tmp_path):
    # The rail is linear, so its interface models are exact for the forces they assume: with the
    # other wheels' forces held at F_last, u at the end of the next step is u_free + C F (one
    # step) and at the end of the step after next u_free2 + C2_lag1 F_next + C2 F_after
    # (interface_ahead). Reference: the engine stepped with those forces from a saved state.
    # Tolerance: round-off of sums of ~10 terms of 1e-3 m (1e-12 of the displacement).
    core = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    F = _forces(40, 5)
    core.initialize(F[0])
    for Fk in F[1:]:
        core.step(DT, Fk)
    F_last = F[-1]
    u_free, C = core.interface(DT, F_last)
    u_free2, C_lag1, C2 = core.interface_ahead(F_last)
    assert np.all(C > 0) and np.all(C2 > 0) and np.all(C_lag1 > 0)
    state = core.get_state()
    for j in range(N_WHEELS):
        F_next, F_after = F_last.copy(), F_last.copy()
        F_next[j], F_after[j] = 1.3 * F_last[j], 0.6 * F_last[j]
        u1 = core.step(DT, F_next)[j]
        u2 = core.step(DT, F_after)[j]
        core.set_state(state)
        assert abs(u1 - (u_free[j] + C[j] * F_next[j])) < 1e-12 * abs(u1)
        assert abs(u2 - (u_free2[j] + C_lag1[j] * F_next[j] + C2[j] * F_after[j])) < 1e-12 * abs(u2)


def test_substep_interface_model_is_exact_for_the_own_force_history(params, tmp_path):
    # interface_substeps(K, F_last): u after internal step m = u_free[m] + sum_{j<=m} G[m, j] F_j
    # for the wheel's own forces F_j, the others held at F_last. The rail is linear, so this is
    # exact. Reference: the engine stepped K times with such forces from a saved state (one
    # wheel's history changed at a time, the others held). K = 6 spans the wrap-around of the
    # exact part's ring buffer at some start (40 steps done, 2 x 8 lags at least). Tolerance:
    # round-off (1e-12 of the displacement). Also: K = 1 is the one-step model interface().
    core = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    F = _forces(40, 11)
    core.initialize(F[0])
    rng = np.random.default_rng(5)
    for Fk in F[1:]:
        core.step(DT, Fk)
    K, F_last = 6, F[-1]
    for start in range(3):                     # three starting points in the ring buffer
        u_free, G = core.interface_substeps(K, F_last)
        u1, C1 = core.interface(DT, F_last)
        assert np.abs(u_free[0] - u1).max() < 1e-12 * np.abs(u1).max() and np.allclose(G[0, 0], C1, rtol=1e-12)
        assert np.all(G[np.triu_indices(K, 1)] == 0.0) and np.all(np.diagonal(G, axis1=0, axis2=1) > 0)
        state = core.get_state()
        for i in range(N_WHEELS):
            F_seq = np.tile(F_last, (K, 1))
            F_seq[:, i] *= 1.0 + 0.5 * rng.standard_normal(K)
            u_seq = core.step_sequence(F_seq)
            core.set_state(state)
            pred = u_free[:, i] + G[:, :, i] @ F_seq[:, i]
            assert np.abs(u_seq[:, i] - pred).max() < 1e-12 * np.abs(u_seq[:, i]).max()
        core.step(DT, F_last * (1 + 0.1 * start))


@pytest.mark.parametrize("jit", [True, False])
def test_model_after_the_coming_step_is_exact(params, tmp_path, jit):
    # interface_after(F_seq): given every wheel's forces over the coming K steps, the
    # displacement after them and the substep model of the K steps after those (the others held
    # at F_seq[-1]), without stepping. Reference: the engine stepped with F_seq, then with the
    # own forces of one wheel varied over the next K steps (others held). The compiled kernel
    # evaluates the kernels directly; the numpy fallback steps and goes back: both against the
    # same stepping. Tolerance: round-off, 1e-12 of the displacement.
    core = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    core.conv.use_jit = jit
    F = _forces(40, 12)
    core.initialize(F[0])
    for Fk in F[1:]:
        core.step(DT, Fk)
    rng = np.random.default_rng(8)
    K = 4
    F_seq = F[-1] * (1.0 + 0.3 * rng.standard_normal((K, N_WHEELS)))
    state = core.get_state()
    u_end, u_free, G = core.interface_after(F_seq)
    u_e2, uf_w, Cp = core.interface_after(np.ascontiguousarray(F_seq.T), packed=True)   # the FMU's layout
    assert np.array_equal(u_e2, u_end) and np.array_equal(uf_w.T, u_free) and np.array_equal(unpack_rows(Cp, K), G)
    assert np.array_equal(core.own_kernels_after(K), Cp)           # the force-free part, on its own
    core.prepare_after(K)                    # the free response evaluated beforehand: the same numbers
    assert all(np.array_equal(a, b) for a, b in zip(core.interface_after(F_seq), (u_end, u_free, G)))
    after = core.get_state()
    assert np.array_equal(after["conv"]["buffer"], state["conv"]["buffer"]) and after["conv"]["k"] == state["conv"]["k"]
    u1 = core.step_sequence(F_seq)[-1]
    assert np.abs(u1 - u_end).max() < 1e-12 * np.abs(u1).max()
    mid = core.get_state()
    for i in range(N_WHEELS):
        F2 = np.tile(F_seq[-1], (K, 1))
        F2[:, i] *= 1.0 + 0.5 * rng.standard_normal(K)
        u2 = core.step_sequence(F2)[:, i]
        core.set_state(mid)
        assert np.abs(u2 - (u_free[:, i] + G[:, :, i] @ F2[:, i])).max() < 1e-12 * np.abs(u2).max()


def test_own_kernel_table_gives_the_stepped_own_response(params, tmp_path):
    # own_kernel_table(K): the own kernels of every wheel as one table T[p, lag] and each
    # wheel's lattice position phase0 at step 0, so that G[m, j] of the steps k0 .. k0 + K - 1
    # is T[(phase0 + k0 + j) mod M, m - j] (own_compliances). Reference: the engine stepped,
    # the response of wheel i to an extra 1 kN over one internal step j (the rail is linear: the
    # difference of two stepped runs from one saved state), at k0 before, at and after the
    # table's wrap-around (M steps per bay). Tolerance 1e-9 of the kernel: round-off of the
    # difference of displacements ~1e-3 m for a 1e-5 m effect. Unequal contact offsets: None.
    from curvedrail.models.packing import own_compliances

    core = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    K, M = 4, core.table.M
    phase0, T = core.own_kernel_table(K)
    assert T.shape == (M, K) and phase0.shape == (N_WHEELS,) and np.all(T[:, 0] > 0)
    F = np.full(N_WHEELS, F_STATIC)
    core.initialize(F)
    for k0 in (3, M - 2, M + 5):
        while core.conv.k < k0:
            core.step(DT, F)
        Cp = own_compliances(T, phase0, k0)
        state = core.get_state()
        base = core.step_sequence(np.tile(F, (K, 1)))
        core.set_state(state)
        for i in range(N_WHEELS):
            for j in range(K):
                F_seq = np.tile(F, (K, 1))
                F_seq[j, i] += 1e3
                col = (core.step_sequence(F_seq)[:, i] - base[:, i]) / 1e3
                core.set_state(state)
                for m in range(j, K):
                    assert abs(col[m] - Cp[i, m * (m + 1) // 2 + j]) < 1e-9 * T[:, 0].max(), (k0, i, m, j)
    p = dict(params, **{"wheel.e[1]": 0.01})
    assert TrackUnderTrain(p, N_WHEELS, cache_dirs=[tmp_path]).own_kernel_table(K) is None


def test_fused_step_sequence_equals_single_steps(params, tmp_path):
    # TrackUnderTrain.step_sequence runs K internal steps of the convolution and the observer in
    # one call of a compiled kernel (_jit_rail.step_sequence). Reference: the same steps one at a
    # time (the same kernels called from Python, fused=False), for 60 calls of K = 7 (the exact
    # part and the observer's buffer wrap around). The same arithmetic in the same order:
    # displacements, observer outputs and the engines' states bit for bit.
    pytest.importorskip("numba")
    from curvedrail import kernels

    assert kernels.load("rail") is not None, kernels.reason_unavailable   # else both sides are numpy
    a = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    b = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    F = _forces(420, 9)
    a.initialize(F[0])
    b.initialize(F[0])
    fused_calls = []
    compiled = a._step_sequence_jit
    a._step_sequence_jit = lambda *args: fused_calls.append(1) or compiled(*args)   # counts the kernel's calls
    for blk in F.reshape(60, 7, N_WHEELS):
        ua, ub = a.step_sequence(blk), b.step_sequence(blk, fused=False)
        assert np.array_equal(ua, ub) and np.array_equal(a.obs_seq, b.obs_seq)
        assert np.array_equal(a.v, b.v) and np.array_equal(a.obs, b.obs)
    sa, sb = a.get_state(), b.get_state()
    for part in ("conv", "obs"):
        for key, x in sa[part].items():
            assert np.array_equal(np.asarray(x), np.asarray(sb[part][key])), (part, key)
    assert np.ptp(a.obs_seq[:, 2]) > 0
    assert len(fused_calls) == 60            # every block went through the fused kernel


@pytest.mark.parametrize("patch", [0.0, 0.011])
def test_compiled_rail_steps_equal_the_numpy_code(params, tmp_path, patch):
    # The engine's steps (exact part and exponential tail, the observer, the interface
    # models) run numba kernels (curvedrail.kernels.rail) when numba is installed. Reference: the
    # numpy code they were written from (use_jit = False), fed the same forces for 300 steps
    # (0.15 s: the exact part wraps around many times). Only the order of the sums differs:
    # agreement within 1e-12 of the displacement (measured ~1e-16), v and a
    # accordingly. With and without a contact patch (the observer's spread kinks; the wheels
    # cross supports, i.e. kinks, in these steps).
    pytest.importorskip("numba")
    from curvedrail import kernels

    assert kernels.load("rail") is not None, kernels.reason_unavailable
    params = dict(params, **{"obs.contact_patch": patch})
    a = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    b = TrackUnderTrain(params, N_WHEELS, cache_dirs=[tmp_path])
    b.conv.use_jit = b.observer.use_jit = False
    F = _forces(300, 7)
    a.initialize(F[0])
    b.initialize(F[0])
    scale = np.abs(a.u).max()
    for Fk in F:
        ua, ub = a.step(DT, Fk).copy(), b.step(DT, Fk).copy()
        assert np.abs(ua - ub).max() < 1e-12 * scale
        # v and a are first and second differences of u: round-off of u times 2/dt and 4/dt^2
        assert np.all(np.abs(a.obs - b.obs) <= 1e-12 * abs(b.obs[0]) * np.array([1.0, 2 / DT, 4 / DT**2]))
        for x, y in zip(a.interface(DT, Fk) + a.interface_ahead(Fk) + a.interface_substeps(5, Fk),
                        b.interface(DT, Fk) + b.interface_ahead(Fk) + b.interface_substeps(5, Fk)):
            assert np.abs(x - y).max() <= 1e-12 * np.abs(y).max()
    assert np.ptp(a.obs) > 0
