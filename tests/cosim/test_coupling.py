"""Verification of the co-simulation coupling (issue 6): master + rail FMU + vehicle FMU.

References, independent of the master and the FMUs:
* the monolithic solver (curvedrail.models.monolithic: vehicle and rail integrated in one process,
  contact implicit per step, no FMI, no master) on the same Green's function table, the same
  vehicle and the same roughness profile;
* for the failure test, the time at which the front wheel reaches an obstacle in the roughness
  file, from the train's position and speed alone;
* for the pass-by, the car length over the speed and the wheel passage times from the car
  geometry (CarParams), not from the simulation.

Run: PYTHONPATH=fmu_src:cosim pytest tests/cosim/test_coupling.py (about 1 min; builds the FMUs).
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from curvedrail.vehicle import roughness as rg  # noqa: E402
from curvedrail.models import train_model as tm  # noqa: E402
from curvedrail.models.monolithic import MonolithicSolver  # noqa: E402
from curvedrail.models.track_model import TrackUnderTrain  # noqa: E402
from curvedrail.vehicle import VehicleModel, metro_car  # noqa: E402
from railcosim.fmus import build
from railcosim import cases  # noqa: E402
from railcosim.output.results import read_results  # noqa: E402
from railcosim.jobs.simulate import run_simulation  # noqa: E402

V = 50.0 / 3.6


def _case(cars="T", roughness=None, dt=1e-4, duration=0.2, front=-12.0):
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": cars, "front_position_m": front})
    case["roughness"] = roughness or {"type": "none"}
    case["simulation"].update({"dt_s": dt, "duration_s": duration})
    return case


def _same_results(a, b, rtol: float = 0.0) -> bool:
    """Whether two run folders hold the same result columns: bit for bit, or within ``rtol`` of
    each column's largest magnitude."""
    ra, rb = read_results(a), read_results(b)
    return list(ra) == list(rb) and all(
        np.array_equal(ra[k], rb[k]) if rtol == 0 else
        np.max(np.abs(ra[k] - rb[k]), initial=0.0) <= rtol * np.max(np.abs(ra[k]), initial=0.0) for k in ra)


def _monolithic(case, n_steps):
    """Monolithic run on exactly what the FMUs are built from: the rail FMU's table (same
    parameters -> same cached table), the case's train (checked equal to the vehicle FMU's flat
    parameters) and the vehicle FMU's roughness profile (same generator, seed, length, dx)."""
    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    table = TrackUnderTrain(build.rail_parameters_from_case(case, s0), len(s0), cache_dirs=[None]).table
    pv, n_cars = build.vehicle_parameters_from_case(case)
    pv = tm.validate(pv)
    fmu_model = tm.TrainModel(pv, n_cars).model
    for a, b in ((fmu_model.mass, model.mass), (fmu_model.K, model.K), (fmu_model.C, model.C),
                 (fmu_model.f_gravity, model.f_gravity), (fmu_model.G, model.G)):
        np.testing.assert_allclose(a, b, rtol=1e-12)
    sol = MonolithicSolver(model, table, tm.roughness_from_parameters(pv))
    F0 = sol.F.copy()
    out = sol.run(n_steps)
    return F0, out, sol.F_static


def test_default_coupling_matches_monolithic(tmp_path):
    # The case default: pipelined Gauss-Seidel with the rail's substep interface model, a
    # communication step of 5 internal steps of 1e-4 s (5e-4 s; implicit contact in every
    # substep in the vehicle FMU; the rail in a worker process), one car, ISO 3095 limit
    # roughness, 0.2 s from static equilibrium; a row per internal step.
    # Compared: the force the rail carries over each internal step (vehicle F_sub; monolithic
    # F_rail at 1e-4 s, the trapezoidal mean (F_k + F_k+1)/2, the same quantity).
    # Criterion of issue 6: rms error <= 1 % of the rms dynamic force over t >= 0.05 s (the
    # first 0.05 s excluded only so the window is not dominated by the start). Measured 0.132 %
    # (0.122 % at 2 and 5 substeps); what remains is mostly the rail engine's tail fit (8 ms
    # exact + 16 poles), not the monolithic solver's plain convolution, and the interface model's
    # omission of the other wheels' force changes within a step. Asserted: 0.3 %, the claim of
    # docs/cosimulation.md with a margin of 2.3x for the tail fit, which moves with the Green's
    # function tabulation (0.109 % with the tabulation before cache version 6).
    case = _case(roughness={"type": "iso3095", "seed": 1}, dt=1e-4, duration=0.2)
    res = run_simulation(case, tmp_path / "run", progress=False)
    assert res.report.error is None
    assert res.summary["algorithm"] == "pipelined" and res.summary["interface_model"]
    assert res.summary["substeps"] == 8 and res.summary["step_s"] == pytest.approx(8e-4)
    n = int(round(0.2 / 1e-4))
    F0, out, F_static = _monolithic(case, n)
    cols = res.columns
    F_co = np.array([cols[f"F_contact_{i}_N"] for i in range(1, 5)]).T
    assert F_co.shape == (n + 1, 4)
    np.testing.assert_allclose(F_co[0], F0, rtol=1e-9)          # same static start
    np.testing.assert_allclose(cols["time_s"][1:], out["t_s"], rtol=0, atol=1e-12)
    sel = out["t_s"] >= 0.05
    dyn = np.sqrt(np.mean((out["F_rail_N"][sel] - F_static) ** 2))
    assert dyn > 500.0                                            # the roughness does excite the contact
    err = np.sqrt(np.mean((F_co[1:][sel] - out["F_rail_N"][sel]) ** 2)) / dyn
    print(f"default: coupling error {100 * err:.3f} %")
    assert err < 0.003, f"coupling error {100 * err:.3f} % of the dynamic force"


@pytest.mark.parametrize("K", [2, 5, 8])
def test_substep_coupling_matches_monolithic(tmp_path, K):
    # Gauss-Seidel with a communication step of K = 5 internal steps of the rail (5e-4 s), coupled
    # through the substep interface model (exact for each wheel's own force history over the
    # step; the other wheels' forces held at their last value), against the monolithic solver at
    # the rail's internal step 1e-4 s: same case and criterion as above (issue 6: rms error <= 1 %
    # of the rms dynamic force). Measured 0.122 % at K = 2 and 5, 0.132 % at 8; asserted 0.3 % as
    # above (docs/cosimulation.md, "Substeps"). The recorded rows are
    # one per internal step: the forces of every substep (the vehicle's F_sub), at the
    # monolithic solver's times.
    case = _case(roughness={"type": "iso3095", "seed": 1}, dt=1e-4, duration=0.2)
    res = run_simulation(case, tmp_path / "run", progress=False, algorithm="gauss-seidel", substeps=K)
    assert res.report.error is None
    assert res.summary["substeps"] == K and res.summary["step_s"] == pytest.approx(K * res.summary["rail_step_s"])
    n = int(round(0.2 / 1e-4))
    F0, out, F_static = _monolithic(case, n)
    cols = res.columns
    F_co = np.array([cols[f"F_contact_{i}_N"] for i in range(1, 5)]).T
    assert F_co.shape == (n + 1, 4)
    np.testing.assert_allclose(F_co[0], F0, rtol=1e-9)
    np.testing.assert_allclose(cols["time_s"][1:], out["t_s"], rtol=0, atol=1e-12)
    sel = out["t_s"] >= 0.05
    dyn = np.sqrt(np.mean((out["F_rail_N"][sel] - F_static) ** 2))
    assert dyn > 500.0
    err = np.sqrt(np.mean((F_co[1:][sel] - out["F_rail_N"][sel]) ** 2)) / dyn
    print(f"substeps {K}: coupling error {100 * err:.3f} %")
    assert err < 0.003, f"coupling error {100 * err:.3f} % of the dynamic force"


def test_substeps_need_gauss_seidel_with_the_interface_model(tmp_path):
    from railcosim.cases import ParameterError

    # A communication step of several internal steps is coupled through the substep interface
    # model only: with another algorithm, or without the interface model, it is an error that
    # names the parameter (before anything is built).
    case = _case(duration=0.01)
    for kwargs in ({"algorithm": "jacobi"}, {"algorithm": "gauss-seidel", "interface": False}):
        with pytest.raises(ParameterError, match="simulation.substeps = 3"):
            run_simulation(case, tmp_path / "run", progress=False, substeps=3, **kwargs)
    with pytest.raises(ParameterError, match=r"simulation.substeps = 99 is invalid: must be a whole number in \[0, 16\]"):
        run_simulation(case, tmp_path / "run", progress=False, algorithm="gauss-seidel", substeps=99)


@pytest.mark.parametrize("K, bound", [(0, 3e-4), (5, 1e-9)])
def test_pipelined_coupling_against_gauss_seidel_and_in_process(tmp_path, K, bound):
    # The pipelined algorithm (railcosim.coupling.pipelined; the default, checked against the monolithic
    # solver above) against sequential Gauss-Seidel with the interface model on the same case.
    # K = 0 (one internal step per communication step, the two-step model): they differ only
    # by the other wheels' lag-0 and lag-1 kernels acting on their force of the step before
    # (measured 0.009 % of the rms dynamic force; bound 0.03 %, 3x). K = 5 (the substep model; the
    # rail states the model of the next step from the forces it is given, before its step): the
    # same linear algebra in another order, equal to round-off (bound 1e-9; measured ~1e-13).
    # The rail's recorded outputs are its own (not the promises made to the vehicle): within
    # 1e-3 of Gauss-Seidel's. With the rail in this process (the same arithmetic, sequentially)
    # the results are the same to round-off: 1e-10 of each column's range (the other process's
    # BLAS may sum in another order; the CSV files compared before held 10 significant digits).
    case = _case(roughness={"type": "iso3095", "seed": 1}, dt=1e-4, duration=0.2)
    fmus = tmp_path / "fmus"
    pipe = run_simulation(case, tmp_path / "pipe", progress=False, algorithm="pipelined", fmu_dir=fmus, substeps=K)
    gs = run_simulation(case, tmp_path / "gs", progress=False, algorithm="gauss-seidel", fmu_dir=fmus, substeps=K)
    assert pipe.report.error is None and pipe.summary["algorithm"] == "pipelined"
    assert pipe.summary["own_kernel_table"] == (K > 0)   # C_sub built by the vehicle; GS sends it
    F_pipe = np.array([pipe.columns[f"F_contact_{i}_N"] for i in range(1, 5)]).T
    F_gs = np.array([gs.columns[f"F_contact_{i}_N"] for i in range(1, 5)]).T
    assert F_pipe.shape == F_gs.shape == (int(round(0.2 / 1e-4)) + 1, 4)
    np.testing.assert_allclose(pipe.columns["time_s"], gs.columns["time_s"], rtol=0, atol=1e-12)
    sel = gs.columns["time_s"] >= 0.05
    dyn = np.sqrt(np.mean((F_gs[sel] - F_gs[0]) ** 2))
    assert dyn > 500.0
    diff = np.sqrt(np.mean((F_pipe[sel] - F_gs[sel]) ** 2)) / dyn
    print(f"substeps {K}: pipelined vs Gauss-Seidel {diff:.3g} of the dynamic force")
    assert diff < bound, f"pipelined vs Gauss-Seidel {100 * diff:.4f} % of the dynamic force"
    assert np.ptp(pipe.columns["obs_a_m_per_s2"]) > 0
    np.testing.assert_allclose(pipe.columns["u_rail_1_m"], gs.columns["u_rail_1_m"], rtol=1e-3)
    local = run_simulation(case, tmp_path / "local", progress=False, algorithm="pipelined", fmu_dir=fmus,
                           rail_process=False, substeps=K)
    assert local.report.error is None
    assert _same_results(tmp_path / "local", tmp_path / "pipe", rtol=1e-10)
    split = pipe.summary["wall_split_s"]
    assert split["rail.doStep (worker process, in parallel)"] > 0


def test_own_kernel_table_gives_the_compliances_sent_every_step(tmp_path, monkeypatch):
    # The pipelined master copies the rail's own-kernel table (own.*) to the vehicle once, and
    # the vehicle builds C_sub of every step from it (packing.own_compliance_lookup). Reference:
    # the same run with C_sub_next read from the rail and sent to the vehicle every step (what
    # the master does when either FMU lacks the table): the lookup gives the same numbers, so
    # the results are identical, and the rail's own.* are as the engine's table says.
    from railcosim.jobs import simulate

    case = _case(roughness={"type": "iso3095", "seed": 1}, dt=1e-4, duration=0.05)
    case["simulation"]["substeps"] = 8
    fmus = tmp_path / "fmus"
    own = run_simulation(case, tmp_path / "own", progress=False, algorithm="pipelined", fmu_dir=fmus)
    monkeypatch.setattr(simulate, "own_table_links", lambda *a: None)
    sent = run_simulation(case, tmp_path / "sent", progress=False, algorithm="pipelined", fmu_dir=fmus)
    assert own.summary["own_kernel_table"] and not sent.summary["own_kernel_table"]
    assert own.report.error is None and sent.report.error is None
    assert _same_results(tmp_path / "own", tmp_path / "sent")
    # the table's calculated parameters are declared as FMI 2.0 wants (InitialUnknowns): fmpy's validator
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus / "CurvedRailTrack.fmu")) == [] and validate_fmu(str(fmus / "MetroTrain.fmu")) == []
    # a table that does not fit the vehicle's build is an initialisation error that names it
    from railcosim.fmi import FMUError, Slave

    cases_bad = (({"rail_own.M": 7}, "rail_own.M = 7 is invalid: must be 0 or"),
                 ({"rail_own.M": 450, "rail_own.dt": 1e-4, "rail_own.phase0[2]": 450},
                  "rail_own.phase0[2] = 450 is invalid: must be in [0, 449]"))
    for k, (bad, text) in enumerate(cases_bad):
        # (a folder of its own each: the library of the one before stays loaded)
        veh = Slave.load("vehicle", fmus / "MetroTrain.fmu", str(tmp_path / f"unz{k}")).instantiate()
        veh.call("fmi2SetupExperiment", veh.fmu.setupExperiment, None, 0.0, None)
        veh.call("fmi2EnterInitializationMode", veh.fmu.enterInitializationMode)
        veh.set(["coupling.substeps", *bad], [8, *bad.values()])
        with pytest.raises(FMUError):
            veh.call("fmi2ExitInitializationMode", veh.fmu.exitInitializationMode)
        assert text in "\n".join(veh.log)
        veh.terminate()


def test_pipelined_default_without_interface_model_runs_gauss_seidel(tmp_path):
    # The metro case's default algorithm is 'pipelined', which needs the interface model. A case
    # that disconnects it (simulation.interface = false, or a vehicle FMU without the interface
    # inputs) still runs, with sequential Gauss-Seidel and a note saying so; asking for
    # 'pipelined' explicitly without it is an error that names the parameter.
    from railcosim.cases import ParameterError

    case = _case(dt=1e-4, duration=0.005)
    case["simulation"]["interface"] = False
    res = run_simulation(case, tmp_path / "run", progress=False, fmu_dir=tmp_path / "fmus")
    assert res.report.error is None and res.summary["algorithm"] == "gauss-seidel"
    assert "pipelined" in res.summary["algorithm_note"] and "note:" in res.summary_text()
    with pytest.raises(ParameterError, match="simulation.algorithm = 'pipelined' is invalid"):
        run_simulation(case, tmp_path / "run2", progress=False, fmu_dir=tmp_path / "fmus", algorithm="pipelined")


def test_relative_output_folder_and_a_failed_instantiation(tmp_path, monkeypatch):
    # The README's first command writes to a relative folder (--out out/demo). fmpy hands an FMU
    # its resources as a file URI, which needs an absolute path: the FMUs are extracted under the
    # resolved folder, here and in the rail's worker process. And a slave whose instantiation
    # failed is not terminated with a NULL component (that crashed the host: segmentation fault).
    from fmpy.fmi2 import FMU2Slave

    from railcosim.fmi import Slave

    monkeypatch.chdir(tmp_path)
    case = _case(dt=1e-4, duration=0.003)
    res = run_simulation(case, "out/run", progress=False, fmu_dir="out/fmus")
    assert res.report.error is None and res.summary["algorithm"] == "pipelined"
    assert (tmp_path / "out" / "run" / "results.h5").is_file()
    s = Slave.load("rail", "out/fmus/CurvedRailTrack.fmu", "out/unz")
    assert Path(s.unzip_dir).is_absolute()
    s.fmu = FMU2Slave(guid=s.md.guid, unzipDirectory=s.unzip_dir, modelIdentifier=s.md.coSimulation.modelIdentifier)
    s.terminate()                                  # never instantiated: must return, not crash
    assert s.fmu is None


def test_rail_in_a_worker_process_reports_its_failures(tmp_path):
    # RemoteSlave: an FMU failure in the worker comes back as the same FMUError (FMU, call, time,
    # status, the FMU's own message), the worker lives on for the next calls, and a worker that
    # dies is reported as a failure of its FMU instead of hanging the master.
    from railcosim.fmi import FMUError
    from railcosim.fmi.remote import RemoteSlave
    from railcosim.jobs.simulate import ensure_fmus

    case = _case(dt=1e-4, duration=0.01)
    paths = ensure_fmus(case, tmp_path / "fmus")
    r = RemoteSlave("rail", paths["rail"], str(tmp_path / "unz"))
    r.instantiate()
    r.call("fmi2SetupExperiment", r.fmu.setupExperiment, None, 0.0, None)
    r.call("fmi2EnterInitializationMode", r.fmu.enterInitializationMode)
    r.call("fmi2ExitInitializationMode", r.fmu.exitInitializationMode)
    F = r.refs([f"F[{i}]" for i in range(1, 5)])
    u = r.refs([f"u[{i}]" for i in range(1, 5)])
    r.group_reads([u])
    r.step_async(0.0, 1e-4, F, [7e4, 7e4, float("nan"), 7e4])
    with pytest.raises(FMUError) as e:
        r.step_wait()
    assert e.value.fmu == "rail" and "F[3] = nan is invalid" in str(e.value)
    r.step_async(0.0, 1e-4, F, [7e4] * 4)      # the worker is still there
    r.step_wait()
    assert np.all(r.get_real(u) > 1e-3)        # the static deflection, positive down
    r._proc.kill()
    with pytest.raises(FMUError, match="worker process"):
        r.step_async(1e-4, 1e-4, F, [7e4] * 4)
        r.step_wait()
    r.terminate()


def test_grouped_reads_give_the_results_of_one_read_per_connection(tmp_path, monkeypatch):
    # The master reads each FMU's coupling and recorded outputs with one getReal per change of
    # that FMU (Slave.group_reads), and the FMUs answer from precomputed (list, index) plans
    # (curvedrail_fmi.ModelSlave). Reference: the same run with one getReal per connection and
    # per recorded group, and every value through its own getter (the plans disabled). Same
    # FMUs, same arithmetic: the results must be identical, bit for bit.
    from railcosim.fmi import Slave

    case = _case(roughness={"type": "iso3095", "seed": 1}, dt=1e-4, duration=0.032)   # whole steps of 8e-4 s
    case["simulation"]["algorithm"] = "gauss-seidel"      # the sequential master's grouped reads
    run_simulation(case, tmp_path / "grouped", progress=False)
    monkeypatch.setattr(Slave, "group_reads", lambda self, ref_lists: None)
    monkeypatch.setenv("CURVEDRAIL_FMI_PLANS", "0")
    run_simulation(case, tmp_path / "single", progress=False)
    assert len(read_results(tmp_path / "grouped")["time_s"]) == int(round(0.032 / 1e-4)) + 1
    assert _same_results(tmp_path / "grouped", tmp_path / "single")


def test_failure_mid_run_leaves_readable_partial_result(tmp_path):
    # Injected failure: the vehicle's roughness file (a valid file: finite values; a NaN is
    # rejected at initialisation, see curvedrail.vehicle.roughness.RoughnessProfile) holds an impossible
    # obstacle, a 1 km high wall 5 mm long at s = -10.005..-9.985 m. In the communication step
    # in which the front wheel (s = -10.3 m + V t) reaches it, the vehicle's contact Newton
    # iteration cannot converge: the vehicle FMU's do_step returns fmi2Discard with a message.
    # Expected: the run stops in that step or the next one (failed_time = the failing step's
    # start, in [t_wall - H, t_wall + H] for the communication step H (the default: 5 internal
    # steps of 1e-4 s), t_wall from position and speed alone; the wheel reaches
    # the wall 60 % into its step, and whether the iteration already fails on that last 40 %
    # depends on the rail engine: it did with the plain convolution, the next step with
    # ExpTailConvolution), results.csv
    # holds every row (one per internal step) up to the failure, results.json the error naming the vehicle FMU and the
    # time. (A 0.5 m wall is still integrated: 360 MN contact force, no failure.)
    s = np.array([-50.0, -10.005, -10.0, -9.99, -9.985, 50.0])
    r = np.array([0.0, 0.0, 1e3, 1e3, 0.0, 0.0])
    csv_path = tmp_path / "wall.csv"
    rg.RoughnessProfile(s, r, outside="zero").to_csv(csv_path)
    h = 1e-4
    case = _case(roughness={"type": "file", "file": str(csv_path)}, dt=h, duration=0.05, front=-10.3)
    res = run_simulation(case, tmp_path / "run", progress=False)
    t_wall = (-10.005 - (-10.3)) / V
    rep = res.report
    assert rep.error is not None and rep.failed_fmu == "vehicle"
    assert "FMU 'vehicle' failed in fmi2DoStep" in rep.error and "did not converge" in rep.error
    assert f"t = {rep.failed_time:.9g} s" in rep.error
    H, K = res.summary["step_s"], max(res.summary["substeps"], 1)
    assert H == pytest.approx(K * h)
    assert t_wall - H - 1e-9 <= rep.failed_time <= t_wall + H + 1e-9
    cols = read_results(tmp_path / "run")
    t = cols["time_s"]
    assert len(t) == K * rep.steps + 1                     # t = 0 and every internal step of every completed step
    np.testing.assert_allclose(np.diff(t), h, rtol=1e-9)
    assert abs(t[-1] - rep.failed_time) < 1e-9
    assert np.all(np.isfinite(cols["F_contact_1_N"]))
    meta = json.loads((tmp_path / "run" / "results.json").read_text())
    assert meta["failed_fmu"] == "vehicle" and meta["error"] == rep.error
    assert abs(meta["failed_time_s"] - rep.failed_time) < 1e-12 and meta["steps"] == rep.steps
    assert "STOPPED EARLY" in res.summary_text() and "vehicle" in res.summary_text()
    # the FMUs' own messages are kept too: the vehicle's reason and the rail's start-up report
    log = (tmp_path / "run" / "fmu_log.txt").read_text()
    assert any(line.startswith("vehicle:") and "did not converge" in line for line in log.splitlines())
    assert any(line.startswith("rail:") and "Green's functions" in line for line in log.splitlines())


def test_nan_in_roughness_file_fails_initialisation_cleanly(tmp_path):
    # A NaN in the vehicle's roughness file is rejected when the vehicle FMU leaves
    # initialisation (RoughnessProfile checks every value), before any step: the run stops at
    # t = 0 with the error naming the vehicle FMU and the bad value, and results.csv / results.json
    # are still written (header only; the error in the JSON).
    path = tmp_path / "nan.csv"
    path.write_text("position_m,roughness_m\n-50,0\n-10,nan\n50,0\n")
    case = _case(roughness={"type": "file", "file": str(path)}, dt=1e-4, duration=0.01)
    res = run_simulation(case, tmp_path / "run", progress=False)
    rep = res.report
    assert rep.failed_fmu == "vehicle" and rep.failed_time == 0.0 and rep.steps == 0
    assert "fmi2ExitInitializationMode" in rep.error and "roughness_m" in rep.error and "nan" in rep.error
    meta = json.loads((tmp_path / "run" / "results.json").read_text())
    assert meta["failed_fmu"] == "vehicle" and meta["error"] == rep.error
    assert list(read_results(tmp_path / "run"))[0] == "time_s"


def test_two_car_passby_one_signature_per_car(tmp_path):
    # Two trailer cars on the smooth rail pass the observation point (x = 0.3125 m): front
    # wheel 2 m before it to the last wheel 2 m past it, communication step 5e-4 s, the
    # default coupling. References independent of the FMUs and the master:
    # * the frequency-domain moving-load solver (curvedrail.track.moving: Floquet receptances, exact
    #   integral over the load position, no Green's function table, no time stepping) for the
    #   eight static wheel loads: the displacement at the point within 1.5 % of its peak at every
    #   sample (measured 0.48 %; left out of the reference: the dynamic part of the contact
    #   forces on the smooth rail, sleeper-passing excitation at V/d = 22 Hz, and the Green's
    #   function table's truncation, tol = 1e-3), so each car's signature is where and as large
    #   as the geometry says;
    # * the car length over the speed, L / V = 19 m / 13.89 m/s = 1.368 s (CarParams): the second
    #   car's signature is the first one delayed by L / V, cross-correlation lag within two steps
    #   (1 ms): the neighbouring car's bogie tails (6.4 m between the cars) shift the maximum of
    #   the correlation by 1 ms in the reference solution as well.
    # Note: a bogie's peak is not at its centre's passage: on this soft track its two wheels 2.2 m
    # apart give a double hump; the reference has the front bogie's maximum with the bogie
    # centre 0.64 m past the point, as the co-simulation.
    from curvedrail.track.moving import moving_load_response

    L = metro_car("T").car_length_m
    x_obs = 0.3125
    front = x_obs - 2.0
    model = VehicleModel(cases.train_from({"train": {"cars": "TT"}}))
    offs = model.wheel_offsets_m
    dt = 5e-4
    T = dt * math.ceil((offs[-1] + 4.0) / V / dt)
    case = _case(cars="TT", dt=dt, duration=T, front=front)
    res = run_simulation(case, tmp_path / "run", progress=False)
    assert res.report.error is None
    t, u = res.columns["time_s"], res.columns["obs_u_m"]
    ref = moving_load_response(cases.track_from(case), V, x_obs, list(zip(offs, model.static_wheel_loads())))
    u_ref = np.interp(front + V * t, ref.load_position_m, ref.response)
    dev = np.abs(u - u_ref).max() / u_ref.max()
    assert dev < 0.015, f"max deviation from the moving-load solution {100 * dev:.2f} % of its peak"
    n_lag = int(round(L / V / dt))
    du = u - u[0]
    lags = np.arange(n_lag - 40, n_lag + 41)
    a = du[:len(du) - lags[-1]]
    corr = [np.dot(a, du[m:m + len(a)]) for m in lags]
    assert abs(lags[int(np.argmax(corr))] * dt - L / V) <= 2 * dt + 1e-9
