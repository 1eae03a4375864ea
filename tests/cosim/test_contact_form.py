"""The contact-in-track coupling form (issue 15): CurvedRailTrackContact + MetroTrainContact.

References, independent of the contact form's code:
* the monolithic solver (curvedrail.models.monolithic: vehicle with its own implicit Hertz contact and
  the rail integrated together, no FMI, no master) on the same Green's function table, vehicle and
  roughness profile: the yardstick of every coupling error below (rms of the difference of the
  end-of-step contact forces, all wheels, in % of the rms dynamic force, as bench/bench_coupling.py);
* the static wheel loads from the car's statics (VehicleModel.static_wheel_loads);
* a second FMI master, libcosim (C++, libcosimpy), that reads the SSP archive by itself;
* plain fmpy (examples/plain_fmpy.py), which shares no code with railcosim.

Case: one trailer car at 50 km/h over the metro track, EN ISO 3095 limit roughness (seed 1), the
front wheel 2 m before the observation point: the whole car passes it (1.96 s to the last wheel
10 m past it, 19 600 steps of 1e-4 s). Run: PYTHONPATH=fmu_src:cosim pytest tests/cosim/test_contact_form.py
"""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from curvedrail.models import train_model as tm  # noqa: E402
from curvedrail.models.contact_track import ContactTrack  # noqa: E402
from curvedrail.models.monolithic import MonolithicSolver  # noqa: E402
from curvedrail.models.track_model import TrackUnderTrain  # noqa: E402
from curvedrail.vehicle import VehicleModel  # noqa: E402
from railcosim.fmus import build, ssp
from railcosim import cases  # noqa: E402
from railcosim.jobs.contact_form import master_for  # noqa: E402
from railcosim.fmi import Slave  # noqa: E402
from railcosim.coupling.master import Recorder  # noqa: E402
from railcosim.cases import default_duration  # noqa: E402

from libcosim_host import run_ssp  # noqa: E402

DT = 1e-4
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "plain_fmpy.py"


def _case(roughness=None, front=-2.0, dt=DT):
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": front})
    case["roughness"] = roughness if roughness is not None else {"type": "iso3095", "seed": 1}
    case["simulation"].update({"dt_s": dt, "duration_s": 0.0, "substeps": 0})
    case["coupling"] = {"form": "contact"}
    return case


def _parts(case):
    """(vehicle model, rail parameters, the rail FMU's table, roughness) of exactly what the FMUs are built from."""
    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    params = build.rail_parameters_from_case(case, s0)
    table = TrackUnderTrain(params, len(s0), cache_dirs=[None]).table
    pv = tm.validate(build.vehicle_parameters_from_case(case)[0])
    return model, params, table, tm.roughness_from_parameters(pv)


def _error_pct(F, F_ref, F_static, t, t_settle=0.1):
    sel = t >= t_settle - 1e-12
    d = F[sel] - F_ref[sel]
    return 100.0 * float(np.sqrt(np.mean(d ** 2)) / np.sqrt(np.mean((F_ref[sel] - F_static) ** 2)))


@pytest.fixture(scope="module")
def reference():
    """The monolithic run over the whole pass-by: t (s), F (N, end of step), z (wheel, m), F_static."""
    case = _case()
    model, _, table, rough = _parts(case)
    sol = MonolithicSolver(model, table, rough)
    T = default_duration(case)
    n = int(round(T / table.dt))
    F0, z0 = sol.F.copy(), sol.vehicle.x[sol.vehicle.wheel_dofs].copy()
    out = sol.run(n)
    return {"case": case, "t": np.r_[0.0, out["t_s"]], "F": np.vstack([F0, out["F_N"]]),
            "z": np.vstack([z0, out["z_wheel_m"]]), "F_static": sol.F_static, "T": T, "dt": table.dt}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, reference):
    out = tmp_path_factory.mktemp("contact_fmus")
    paths = build.build_contact_fmus(reference["case"], out)
    paths["ssp"] = ssp.write_ssp(paths, out / ssp.ARCHIVE_CONTACT, reference["case"])
    paths["dir"] = out
    return paths


def _run_master(paths, algorithm, h, T, roughness_case=None):
    rail, veh = Slave.load("rail", paths["rail"]), Slave.load("vehicle", paths["vehicle"])
    n = sum(1 for name in rail.vrs if name.startswith("z_wheel["))
    m = master_for(rail, veh, algorithm, h)
    rec = Recorder([("rail", f"F_end[{i}]") for i in range(1, n + 1)] + [("rail", f"F[{i}]") for i in range(1, n + 1)]
                   + [("vehicle", f"z_wheel[{i}]") for i in range(1, n + 1)] + [("rail", "obs.a")])
    rep = m.run(T, rec)
    assert rep.error is None, rep.error
    r = rec.result()
    return {"t": r["time_s"], "F": np.array([r[f"rail.F_end[{i}]"] for i in range(1, n + 1)]).T,
            "F_mean": np.array([r[f"rail.F[{i}]"] for i in range(1, n + 1)]).T,
            "z": np.array([r[f"vehicle.z_wheel[{i}]"] for i in range(1, n + 1)]).T, "a_obs": r["rail.obs.a"]}


def test_contact_track_on_the_monolithic_wheel_path_gives_its_forces(reference):
    """The rail with the contact inside, driven along the monolithic run's own wheel path (z at the
    step start, v = the step's mean velocity, so the path ends where the wheel does), solves the
    same discretised equations as the monolithic solver's coupling (trapezoidal rail force, Hertz
    at the step end). With the monolithic solver's rail engine (the plain convolution of the whole
    memory) the forces must agree to the Newton tolerances (1e-15 m on the compression, 1e-12 m on
    the rail; 1e-7 of the dynamic rms allowed); with the FMU's engine (tails fitted by
    exponentials, 3.4e-4 of the peak kernel) within 0.2 %, far below the 1 % coupling target
    (measured 0.115 %)."""
    from curvedrail.greens import Convolution

    case = reference["case"]
    model, params, _, rough = _parts(case)
    z, F_ref, n = reference["z"], reference["F"], 6000
    for engine, bound in (("plain", 1e-5), ("exp-tail", 0.2)):
        track = TrackUnderTrain(params, model.n_wheels, cache_dirs=[None])
        if engine == "plain":
            track.conv = Convolution(track.table)
        ct = ContactTrack(track, model.G, model.static_wheel_loads(), rough)
        F = [ct.F.copy()]
        for k in range(n):
            ct.step(DT, z[k], (z[k + 1] - z[k]) / DT)
            F.append(ct.F.copy())
        F = np.array(F)
        assert np.allclose(F[0], reference["F_static"], rtol=1e-12)
        err = _error_pct(F, F_ref[:n + 1], reference["F_static"], reference["t"][:n + 1])
        print(f"contact track on the monolithic wheel path, {engine} engine: {err:.3g} % of the dynamic rms")
        assert err < bound


@pytest.mark.parametrize("algorithm, bound", [("gauss-seidel", 1.0), ("jacobi", 2.0)])
def test_plain_algorithms_match_monolithic_over_the_passby(fmus, reference, algorithm, bound):
    """Issue 15's targets at 1e-4 s over the whole one-car pass-by: Gauss-Seidel (rail first,
    vehicle on the rail's mean force of the step) <= 1 %, Jacobi (vehicle on the rail's force at
    t) <= 2 % of the dynamic rms. Measured (bench/coupling_table_contact.md, 0.6 s): 0.67 % and
    1.96 %; the Jacobi figure is the half-step lag of the force the vehicle holds."""
    res = _run_master(fmus, algorithm, DT, reference["T"])
    assert res["F"].shape == reference["F"].shape
    err = _error_pct(res["F"], reference["F"], reference["F_static"], reference["t"])
    print(f"{algorithm} at 1e-4 s over {reference['T']:.2f} s: {err:.3f} % of the dynamic rms")
    assert err <= bound


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_stable_at_a_millisecond(fmus, reference, algorithm):
    """Stable at 1e-3 s (10 internal steps per communication step; the force form diverges there
    with either plain algorithm): over 0.5 s of the ISO 3095 roughness the contact never opens
    and the forces stay within the monolithic run's range widened by its dynamic amplitude
    (accuracy at this step: bench/coupling_table_contact.md, 12 % Gauss-Seidel, 48 % Jacobi)."""
    res = _run_master(fmus, algorithm, 1e-3, 0.5)
    F_ref = reference["F"][: int(round(0.5 / DT)) + 1]
    lo, hi = F_ref.min(), F_ref.max()
    assert np.all(np.isfinite(res["F"]))
    assert res["F"].min() > lo - (hi - lo) and res["F"].max() < hi + (hi - lo)
    assert res["F"].min() > 0.0


@pytest.fixture(scope="module")
def smooth_fmus(tmp_path_factory):
    case = _case(roughness={"type": "none"})
    out = tmp_path_factory.mktemp("contact_fmus_smooth")
    paths = build.build_contact_fmus(case, out)
    paths["ssp"] = ssp.write_ssp(paths, out / ssp.ARCHIVE_CONTACT, case)
    paths["F_static"] = VehicleModel(cases.train_from(case)).static_wheel_loads()
    return paths


def test_smooth_rail_starts_in_static_equilibrium(smooth_fmus):
    """On a smooth rail the only excitation is sleeper passing (a few hundred N): the contact
    forces stay within 1 % of the static loads over the first 0.1 s from the very first step,
    in our master and in libcosim (its own initialisation: it exchanges the FMUs' start values,
    which are the static equilibrium, in initialisation mode)."""
    res = _run_master(smooth_fmus, "jacobi", DT, 0.1)
    F_static = smooth_fmus["F_static"]
    assert np.allclose(res["F"][0], F_static, rtol=1e-12)
    dev = np.abs(res["F"] / F_static - 1).max()
    got = run_libcosim(smooth_fmus["ssp"], DT, 1000, [["rail", [f"F_end[{i}]" for i in range(1, 5)]]])
    dev_lc = np.abs(got / F_static - 1).max()
    print(f"smooth rail, first 0.1 s: largest deviation {100 * dev:.3f} % (our master), {100 * dev_lc:.3f} % "
          f"(libcosim) of the static load")
    assert dev < 0.01 and dev_lc < 0.01


def _load_example():
    import importlib.util
    spec = importlib.util.spec_from_file_location("plain_fmpy_example", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_has_no_railcosim():
    text = EXAMPLE.read_text().split('"""', 2)[2]
    assert "railcosim" not in text and "curvedrail" not in text


def test_plain_fmpy_example_over_the_whole_passby(fmus, reference):
    """examples/plain_fmpy.py (plain fmpy, Jacobi, 1e-4 s) over the whole pass-by: within 2 % of
    the monolithic reference (issue 15), and the same numbers as our master's Jacobi to round-off
    (both call the same FMUs in the same order; 1e-9 of the force range)."""
    res = _load_example().run(fmus["dir"], reference["T"], DT)
    err = _error_pct(res["F"], reference["F"], reference["F_static"], reference["t"])
    print(f"plain fmpy, Jacobi 1e-4 s, whole pass-by: {err:.3f} % of the dynamic rms")
    assert err <= 2.0
    ours = _run_master(fmus, "jacobi", DT, reference["T"])
    assert np.abs(res["F"] - ours["F"]).max() <= 1e-9 * np.ptp(ours["F"])


def run_libcosim(path, h, n_steps, names):
    return run_ssp(path, h, n_steps, names)[0]


def test_libcosim_runs_the_contact_archive_like_our_master(fmus, reference):
    """libcosim (its own SSP reader, initialisation and fixed-step Jacobi) over 0.5 s of the
    pass-by at 1e-4 s: its contact forces equal our master's Jacobi run of the same pair and step
    (the same arithmetic in another process; the contact form is well conditioned, so round-off
    does not grow: 1e-9 of the force range over the whole window) and, through them, the
    monolithic reference within the Jacobi target (2 %)."""
    n, T = 4, 0.5
    steps = int(round(T / DT))
    names = [["rail", [f"F_end[{i}]" for i in range(1, n + 1)]]]
    got = run_libcosim(fmus["ssp"], DT, steps, names)
    ours = _run_master(fmus, "jacobi", DT, T)
    assert got.shape == (steps, n)
    diff = np.abs(got - ours["F"][1:]).max() / np.ptp(ours["F"])
    print(f"libcosim vs our master, {steps} steps: max difference {diff:.2e} of the force range")
    assert diff <= 1e-9
    F_ref = reference["F"][1:steps + 1]
    err = _error_pct(got, F_ref, reference["F_static"], reference["t"][1:steps + 1])
    assert err <= 2.0


def test_bad_input_is_discarded_and_a_bad_parameter_is_fatal(fmus):
    """NaN wheel input: fmi2Discard from doStep with the variable and its value named in the
    log; an invalid parameter: fmi2Error/fmi2Fatal at fmi2ExitInitializationMode with the
    parameter, its value and the valid range logged; the host goes on (a new instance steps)."""
    from railcosim.fmi import FMUError

    def started(params=None):
        s = Slave.load("rail", fmus["rail"]).instantiate()
        s.call("fmi2SetupExperiment", s.fmu.setupExperiment, None, 0.0, None)
        s.call("fmi2EnterInitializationMode", s.fmu.enterInitializationMode)
        if params:
            s.set(list(params), list(params.values()))
        s.call("fmi2ExitInitializationMode", s.fmu.exitInitializationMode)
        return s

    s = started()
    s.set(["z_wheel[2]"], [float("nan")])
    with pytest.raises(FMUError) as exc:
        s.do_step(0.0, DT)
    assert "discard" in exc.value.status.lower() and "z_wheel[2] = nan is invalid" in " ".join(exc.value.log)
    s.terminate()
    with pytest.raises(FMUError) as exc:
        started({"speed": -1.0})
    assert ("fatal" in exc.value.status.lower() or "error" in exc.value.status.lower())
    assert "speed" in " ".join(exc.value.log) and "-1.0" in " ".join(exc.value.log)
    s = started()                                        # the host lives: a fresh instance steps
    s.do_step(0.0, DT)
    s.terminate()


def test_compiled_contact_solve_equals_the_numpy_code(reference):
    """The contact solve through the numba kernel (curvedrail.kernels.contact) against the numpy
    code it was written from (the same iteration and arithmetic): forces equal to 1e-12 of the
    static load over 500 steps of the rough-rail run, with the kernel shown to be loaded."""
    from curvedrail import kernels

    if kernels.load("contact") is None:
        pytest.fail(f"the compiled contact kernel is not available: {kernels.reason_unavailable}")
    case = reference["case"]
    model, params, _, rough = _parts(case)
    z = reference["z"]
    out = {}
    for use_jit in (True, False):
        ct = ContactTrack(TrackUnderTrain(params, model.n_wheels, cache_dirs=[None]), model.G,
                          model.static_wheel_loads(), rough)
        ct.use_jit = use_jit
        F = []
        for k in range(500):
            ct.step(DT, z[k], (z[k + 1] - z[k]) / DT)
            F.append(ct.F.copy())
        out[use_jit] = np.array(F)
    assert np.abs(out[True] - out[False]).max() <= 1e-12 * reference["F_static"].max()
