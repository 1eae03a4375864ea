"""The rail FMU in both planes (issue 18): CurvedRailTrack.fmu built with lateral = true (inputs
Fy[i], outputs uy[i], phi[i]) through fmpy, and the engine it steps (TrackUnderTrain with
``lateral`` = 1: a vertical and a lateral channel per wheel, greens.compute_greens' kinds).

A small FMU (2 wheels 2.2 m apart, solver.dt = 5e-4 s, Green's functions shipped) and a temporary
Green's cache. References: the frequency-domain moving-load solution in both planes (curvedrail.
moving on the lateral.Track3D: the closed-form cell sum, no lattice, no kernels; tests/
test_moving_lateral.py), TrackUnderTrain stepped directly (the FMU adds only plumbing), and the
interface model's own definition (u at the end of the next step = u_free + C F). Known error of the
engine at 5e-4 s: the kernels' frequency integral stops at the Nyquist frequency (1 kHz),
-0.3..-0.45 % of the vertical deflection (tests/fmu/test_rail_fmu.py) and of the same order for the
lateral; the truncation at solver.tol = 1e-3 adds at most 0.1 % per kernel.
"""
import re

import numpy as np
import pytest
from fmu_builds import greens_cache

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from curvedrail.track.moving import moving_load_response  # noqa: E402
from curvedrail.models.track_model import (TrackUnderTrain, lateral_defaults, rail_defaults,  # noqa: E402
                                    track3d_from_parameters)

N = 2
S0 = [0.3, -1.9]
DT = 5e-4
F = np.array([70e3, 65e3])
FY = np.array([10e3, -4e3])
STEPS = 150                 # 2.08 m of travel: each wheel over three bays and more
K_SUB = 4                   # the FMU's substep interface (built in; off unless coupling.substeps = 4)


@pytest.fixture(scope="module")
def params(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("CURVEDRAIL_CACHE", str(greens_cache(tmp_path_factory)))
    p = rail_defaults(N, S0)
    p.update(lateral_defaults())
    p["solver.dt"] = DT
    yield p
    mp.undo()


@pytest.fixture(scope="module")
def fmu(params, tmp_path_factory):
    from railcosim.fmus.build import build_rail_fmu

    out = tmp_path_factory.mktemp("fmu_lateral")
    path = build_rail_fmu(params, N, out, static_forces=F, lateral=True, static_lateral_forces=FY, substeps=K_SUB)
    return path, read_model_description(path), extract(path, unzipdir=str(out / "x"))


def _engine(params):
    tr = TrackUnderTrain({**params, "lateral": 1}, N)
    tr.set_lateral_forces(FY)
    tr.initialize(F)
    out = [np.r_[tr.step(DT, F).copy(), tr.uy, tr.phi] for _ in range(STEPS)]
    return tr, np.array(out)


def _passing(t3, V, x, loads, load, resp):
    """The response at x at the instant the loads (offset behind x's wheel, N) pass as they do:
    the middle of moving_load_response's window is the instant the load at offset 0 passes x."""
    m = max(abs(o) for o, _ in loads)
    r = moving_load_response(t3, V, x, list(loads) + [(-m - 1.0, 0.0), (m + 1.0, 0.0)], load=load, response=resp,
                             f_max=1000.0, duration=3.0)
    i = len(r.time_s) // 2
    assert abs(r.load_position_m[i] - x) < 1e-9
    return r.response[i]


def test_engine_in_both_planes_against_the_moving_load_solution(params):
    # After STEPS steps, the vertical deflection, lateral head displacement and twist under each
    # wheel against the moving-load solution for both wheels' constant vertical and lateral forces
    # (signs: down per downward load, outward per outward load, the twist positive moving the head
    # outward). Tolerance 1 % of the largest of each quantity over the wheels (the Nyquist
    # truncation at 5e-4 s, see the module docstring; wheel 2's lateral force opposes wheel 1's,
    # so its own uy is a difference; measured: at most 0.55 % for u, 0.22 % for uy, 0.27 % for φ).
    tr, _ = _engine(params)
    t3, V = track3d_from_parameters(params), params["speed"]
    pos = np.array(S0) + V * STEPS * tr.dt
    got, ref = [], []
    for i in range(N):
        x = pos[i]
        vert = [(x - pj, Fj) for pj, Fj in zip(pos, F)]           # offsets behind the wheel at x
        lat = [(x - pj, Fj) for pj, Fj in zip(pos, FY)]
        uz = _passing(t3, V, x, vert, "force", "w") - _passing(t3, V, x, lat, "lateral", "w")
        uy = _passing(t3, V, x, lat, "lateral", "lateral") - _passing(t3, V, x, vert, "force", "lateral")
        ph = _passing(t3, V, x, lat, "lateral", "phi") - _passing(t3, V, x, vert, "force", "phi")
        got.append((tr.u[i], tr.uy[i], tr.phi[i]))
        ref.append((uz, uy, ph))
    got, ref = np.array(got), np.array(ref)
    err = np.abs(got - ref) / np.abs(ref).max(axis=0)
    print("engine, reference (rows: wheels; u, uy, phi):", got, ref, "errors of the largest:", err, sep="\n")
    assert err.max() < 1e-2


def test_twist_and_lateral_displacement_are_the_plain_convolution(params):
    # The engine gathers phi[i] and uy[i] at the end of each step from the force history over the
    # whole memory (greens.GatherOutput, kernels relabelled by the lattice position at the
    # output). Reference: greens.Convolution, the plain convolution of the same tables, stepped
    # one internal step at a time with the same forces (vertical forces varying, lateral ones
    # changed between steps). Tolerance 1e-12 of the largest value: both are sums of the same
    # ~1e3 products in another order (the gather's reassociated), so only their rounding may
    # differ. The vertical u under the wheels comes from the tail-fitted convolution: against the
    # plain one within 1e-3 of the largest (solver.tol, the truncation the tables are built to).
    from curvedrail.greens import Convolution
    tr = TrackUnderTrain({**params, "lateral": 1}, N)
    tr.set_lateral_forces(FY)
    tr.initialize(F)
    ref, ref_phi = Convolution(tr.table), Convolution(tr.roll_table)
    ref.preload(np.r_[F, FY])
    ref_phi.preload(np.r_[F, FY])
    rng = np.random.default_rng(7)
    got, want = [], []
    for block in range(40):
        if block % 10 == 5:
            tr.set_lateral_forces(FY * (1.0 + 0.5 * rng.standard_normal(N)))
        F_w = F[:, None] * (1.0 + 0.05 * rng.standard_normal((N, 4)))
        u = tr.step_sequence(F_w, wheel_major=True)
        for j in range(4):
            full = np.r_[F_w[:, j], tr.Fy]
            r, r_phi = ref.step(full), ref_phi.step(full)
        got.append(np.r_[tr.uy, tr.phi, u[-1]])
        want.append(np.r_[r[N:], r_phi[:N], r[:N]])
    got, want = np.array(got), np.array(want)
    scale = np.abs(want).reshape(len(want), 3, N).max(axis=(0, 2))
    err = np.abs(got - want).reshape(len(want), 3, N).max(axis=(0, 2)) / scale
    print("uy, phi, u: error over the largest value", err)
    assert err[0] < 1e-12 and err[1] < 1e-12
    assert err[2] < 1e-3


def test_the_fmu_steps_the_engine_bit_for_bit_and_its_interface_holds(params, fmu):
    # The FMU (fmpy) against TrackUnderTrain stepped directly with the same forces: u, uy, phi
    # equal to the bit. The interface model with the lateral forces held: u after the next step
    # = u_free + C F for the wheel's own force (the others' and the lateral forces as they were),
    # to 1e-9 of u (rounding of sums of ~1e3 terms).
    path, md, unzipped = fmu
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [f"u[{i}]" for i in (1, 2)] + [f"uy[{i}]" for i in (1, 2)] + [f"phi[{i}]" for i in (1, 2)]
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["Fy[1]"] == "N" and units["uy[2]"] == "m" and units["phi[1]"] == "rad"
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="rail3d")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr[f"F[{i}]"] for i in (1, 2)], list(F))
    s.setReal([vr[f"Fy[{i}]"] for i in (1, 2)], list(FY))
    s.exitInitializationMode()
    out = []
    for k in range(STEPS):
        s.setReal([vr[f"F[{i}]"] for i in (1, 2)], list(F))
        if k == STEPS - 1:
            u_free, C = (np.array(s.getReal([vr[f"{x}[{i}]"] for i in (1, 2)])) for x in ("u_free", "C"))
        s.doStep(k * DT, DT)
        out.append(s.getReal([vr[n] for n in names]))
    s.terminate()
    s.freeInstance()
    _, ref = _engine(params)
    assert np.array_equal(np.array(out), ref)
    pred = u_free + C * F
    assert np.abs(pred - ref[-1, :2]).max() < 1e-9 * np.abs(ref[-1, :2]).max()


def _changed(F_last, Fy_last, i, rng, L):
    """Wheel i's forces changed (vertical ones over L internal steps, lateral), the other wheel's
    held at their last values: the interface model is exact for exactly that."""
    F_seq = np.repeat(np.asarray(F_last, dtype=float)[None], L, axis=0)
    F_seq[:, i] *= 1.0 + 0.3 * rng.standard_normal(L)
    Fy = np.array(Fy_last, dtype=float)
    Fy[i] = 0.4 * Fy[i] + 3e3
    return F_seq, Fy


def test_the_interface_model_in_both_planes_is_the_next_step(params):
    # The 2x2 (vertical-lateral) interface model at each wheel (TrackUnderTrain.interface_lateral
    # with interface / interface_substeps) against the steps themselves: from a state after 40
    # steps of varying forces, wheel i's vertical force changed over L internal steps (held, or
    # varying from step to step) and its lateral force changed, the other wheel's held:
    #   u after step m = u_free_sub[m] + sum_j C_sub[m,j] F_j + C_zy_sub[m] (Fy - Fy_last),
    #   uy at the end  = uy_free + C_yy Fy + sum_j C_yz_sub[j] (F_j - F_last).
    # The steps go through the tail-fitted convolution (u) and the gather (uy), the model through
    # the kernels' first lags: tolerance 1e-12 of the value (rounding; measured 6e-16).
    # Independent check: Maxwell-Betti reciprocity of the cross terms, C_zy (vertical per lateral
    # force) = C_yz (lateral per vertical force), exact for the rail at rest; here the pair moves
    # with the train (the moving-frame kernels are reciprocal only with the speed reversed) by
    # 8-25 mm over the 1-3 steps, 1-4 % of a bay; measured 2.6e-4..1.1e-3, tolerance 5e-3.
    tr = TrackUnderTrain({**params, "lateral": 1}, N)
    tr.set_lateral_forces(FY)
    tr.initialize(F)
    rng = np.random.default_rng(3)
    for _ in range(40):
        tr.step(DT, F * (1.0 + 0.05 * rng.standard_normal(N)))
    F_last, Fy_last = F * 1.01, FY.copy()
    tr.step(DT, F_last)
    start = tr.get_state()
    worst, recip = 0.0, 0.0
    for L in (1, 3):
        u_free, C = tr.interface(L * tr.dt, F_last)
        u_free_sub, G = tr.interface_substeps(L, F_last)
        uy_free, C_yy, C_yz_sub, C_zy_sub = tr.interface_lateral(L, F_last)
        C_zy, C_yz = C_zy_sub[:, -1], C_yz_sub.sum(axis=1)
        recip = max(recip, np.abs(C_zy / C_yz - 1.0).max())
        for i in range(N):
            F_seq, Fy = _changed(F_last, Fy_last, i, rng, L)
            tr.set_state(start)                            # held over the L steps
            tr.set_lateral_forces(Fy)
            tr.step(L * tr.dt, F_seq[0])
            u = u_free[i] + C[i] * F_seq[0, i] + C_zy[i] * (Fy[i] - Fy_last[i])
            uy = uy_free[i] + C_yy[i] * Fy[i] + C_yz[i] * (F_seq[0, i] - F_last[i])
            worst = max(worst, abs(tr.u[i] - u) / abs(tr.u[i]), abs(tr.uy[i] - uy) / abs(tr.uy[i]))
            tr.set_state(start)                            # varying over the L steps
            tr.set_lateral_forces(Fy)
            u_seq = tr.step_sequence(F_seq)[:, i]
            u = u_free_sub[:, i] + G[:, :, i] @ F_seq[:, i] + C_zy_sub[i] * (Fy[i] - Fy_last[i])
            uy = uy_free[i] + C_yy[i] * Fy[i] + C_yz_sub[i] @ (F_seq[:, i] - F_last[i])
            worst = max(worst, np.abs(u_seq - u).max() / abs(tr.u[i]), abs(tr.uy[i] - uy) / abs(tr.uy[i]))
        tr.set_state(start)
    print(f"interface model against the steps: {worst:.2e} of the value; C_zy/C_yz - 1 up to {recip:.2e}")
    assert worst < 1e-12
    assert recip < 5e-3


def test_the_fmu_lateral_interface_holds_over_substeps(params, fmu):
    # The FMU's lateral interface variables with the substep interface on (coupling.substeps = 4):
    # from a state after 20 steps of constant forces, wheel 1's F_sub varied and Fy[1] changed
    # (wheel 2's held), the outputs after the step against the FMU's own promise:
    #   u_sub[1,k] = u_free_sub[1,k] + sum_j C_sub[1,k,j] F_sub[1,j] + C_zy_sub[1,k] (Fy[1] - Fy_last)
    #   uy[1]      = uy_free[1] + C_yy[1] Fy[1] + sum_k C_yz_sub[1,k] (F_sub[1,k] - F_last),
    # and the one-step variables C_zy[1], C_yz[1] = the substep ones summed over the held force.
    # Tolerance 1e-9 of the value (rounding of sums of ~1e3 terms, as the vertical test above).
    path, md, unzipped = fmu
    vr = {v.name: v.valueReference for v in md.modelVariables}
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["C_zy[1]"] == "m/N" and units["uy_free[2]"] == "m" and units["C_yz_sub[2,4]"] == "m/N"
    K = K_SUB
    get = (lambda names: np.array(s.getReal([vr[x] for x in names])))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="rail3d_sub")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([vr["coupling.substeps"]], [K])
    s.setReal([vr[f"F[{i}]"] for i in (1, 2)], list(F))
    s.setReal([vr[f"Fy[{i}]"] for i in (1, 2)], list(FY))
    s.exitInitializationMode()
    F_sub = [vr[f"F_sub[{i},{k}]"] for i in (1, 2) for k in range(1, K + 1)]
    for n in range(20):
        s.setReal(F_sub, list(np.repeat(F, K)))
        s.doStep(n * K * DT, K * DT)
    u_free = get([f"u_free_sub[1,{k}]" for k in range(1, K + 1)])
    C_sub = np.zeros((K, K))
    for k in range(K):
        C_sub[k, :k + 1] = get([f"C_sub[1,{k + 1},{j}]" for j in range(1, k + 2)])
    C_zy_sub, C_yz_sub = (get([f"{x}[1,{k}]" for k in range(1, K + 1)]) for x in ("C_zy_sub", "C_yz_sub"))
    uy_free, C_yy = get(["uy_free[1]", "C_yy[1]"])
    C_zy, C_yz = get(["C_zy[1]", "C_yz[1]"])
    F_seq, Fy = _changed(F, FY, 0, np.random.default_rng(5), K)
    s.setReal(F_sub, list(F_seq.T.ravel()))
    s.setReal([vr["Fy[1]"], vr["Fy[2]"]], list(Fy))
    s.doStep(20 * K * DT, K * DT)
    u_sub = get([f"u_sub[1,{k}]" for k in range(1, K + 1)])
    uy = get(["uy[1]"])[0]
    s.terminate()
    s.freeInstance()
    pred_u = u_free + C_sub @ F_seq[:, 0] + C_zy_sub * (Fy[0] - FY[0])
    pred_uy = uy_free + C_yy * Fy[0] + C_yz_sub @ (F_seq[:, 0] - F[0])
    print("u_sub, predicted:", u_sub, pred_u, "uy, predicted:", uy, pred_uy)
    assert np.abs(u_sub - pred_u).max() < 1e-9 * np.abs(u_sub).max()
    assert abs(uy - pred_uy) < 1e-9 * abs(uy)
    assert C_zy == pytest.approx(C_zy_sub[-1], rel=1e-12) and C_yz == pytest.approx(C_yz_sub.sum(), rel=1e-12)


def test_the_fmu_ships_every_table_it_reads(params, tmp_path, monkeypatch):
    # The FMU's resources hold every table its engine reads (the contact table with its tail fit,
    # the twist table, the three observation tables), also when the build found them in the user
    # cache: instantiated with an empty user cache, the FMU computes nothing. Reference: the
    # files on disk. Nothing may be written, neither beside the shipped tables (a tail fit or a
    # table computed at instantiation) nor in the user cache.
    from pathlib import Path

    from railcosim.fmus.build import build_rail_fmu
    TrackUnderTrain({**params, "lateral": 1}, N)      # every table in the (module's) user cache first
    path = build_rail_fmu(params, N, tmp_path, static_forces=F, lateral=True, static_lateral_forces=FY)
    md, unzipped = read_model_description(path), extract(path, unzipdir=str(tmp_path / "x"))
    greens_dir = Path(unzipped) / "resources" / "greens"
    shipped = sorted(p.name for p in greens_dir.iterdir())
    assert sum(".tail-" in n for n in shipped) == 1 and sum(n.startswith("obs-") for n in shipped) == 3
    user = tmp_path / "empty_cache"
    user.mkdir()
    monkeypatch.setenv("CURVEDRAIL_CACHE", str(user))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="rail3d_cold")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.terminate()
    s.freeInstance()
    assert sorted(p.name for p in greens_dir.iterdir()) == shipped
    assert list(user.rglob("*.npz")) == []


def test_a_nan_lateral_force_is_discard_and_named(fmu):
    path, md, unzipped = fmu
    vr = {v.name: v.valueReference for v in md.modelVariables}
    from fmi_logger import Logger

    log = Logger()
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="nan")
    s.instantiate(callbacks=log.cb, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["Fy[2]"]], [float("nan")])
    from fmpy.fmi1 import FMICallException
    status = 0
    try:
        s.doStep(0.0, DT)
    except FMICallException as exc:
        status = exc.status
    assert status == 2 and "Fy[2]" in log.text(status=3)
    s.setReal([vr["Fy[2]"]], [0.0])
    s.doStep(0.0, DT)                         # usable again
    s.terminate()
    s.freeInstance()


_REFS: dict = {}


def _head_references(t3, V, pos, P):
    """The head's lateral displacement under each wheel (at positions pos, m) by §11's moving-load
    solution, the instant they pass as they do: per unit lateral force at every wheel, and from
    the vertical forces P (the cross term, outward per downward load); cached per case."""
    key = (tuple(np.round(pos, 12)), tuple(P), V, repr(t3))
    if key not in _REFS:
        lat = np.array([_passing(t3, V, x, [(x - pj, 1.0) for pj in pos], "lateral", "lateral") for x in pos])
        vert = np.array([_passing(t3, V, x, [(x - pj, Pj) for pj, Pj in zip(pos, P)], "force", "lateral") for x in pos])
        _REFS[key] = lat, vert
    return _REFS[key]


@pytest.fixture(scope="module")
def case_greens(tmp_path_factory):
    """One Green's function cache for the tests that run the one-car case at 5e-4 s (the same
    tables: computed once, some 60 s)."""
    return greens_cache(tmp_path_factory)


def test_a_case_with_the_rail_in_both_planes_runs_end_to_end(tmp_path, monkeypatch, case_greens):
    # `[fmu] lateral = true` on the metro case (one car, 5e-4 s, 0.2 s, Gauss-Seidel): the
    # master records uy[i] and phi[i]; the rail's Fy[i] start at the quasi-static curving forces
    # Y_i = Q_i a_nc / g (a_nc = V²/R = 0.482 m/s² without cant, tests/core/test_curving.py), and the
    # lateral head displacement under each wheel at the end equals the moving-load solution in
    # both planes for those forces and the static vertical loads (their cross term) within 1 %
    # of the largest (the Nyquist truncation at 5e-4 s, as test_engine_in_both_planes...; the
    # vertical forces' dynamic part, 0.1 % of them, is left out of the reference).
    from railcosim import cases
    from railcosim.fmus.build import curving_forces, rail_parameters_from_case
    from railcosim.jobs.simulate import run_simulation
    from curvedrail.vehicle import VehicleModel

    monkeypatch.setenv("CURVEDRAIL_CACHE", str(case_greens))
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["simulation"].update({"dt_s": 5e-4, "duration_s": 0.2, "substeps": 0, "algorithm": "gauss-seidel"})
    case["fmu"] = {"lateral": True}
    res = run_simulation(case, tmp_path / "out", progress=False)
    c, s = res.columns, res.summary
    model = VehicleModel(cases.train_from(case))
    P, offs = model.static_wheel_loads(), np.asarray(model.wheel_offsets_m)
    Y = curving_forces(case, P)[0]
    assert abs(s["curving"]["a_nc_m_per_s2"] - 0.482) < 1e-3 and np.allclose(s["curving"]["Y_N"], Y)
    assert "lateral: quasi-static curving force 3.44 kN" in res.summary_text()
    assert {"obs_uy_m", "obs_ay_m_per_s2"} <= set(c) and s["obs_uy_max_m"] > 0 and s["ay_rms_m_per_s2"] > 0
    spectrum = (tmp_path / "out" / "spectrum.csv").read_text().splitlines()[0]
    assert "level_lateral_dB" in spectrum
    t3 = track3d_from_parameters(rail_parameters_from_case(case, -1.0 - offs))
    V = case["train"]["speed_m_per_s"]
    pos = -1.0 - offs + V * c["time_s"][-1]
    got = np.array([c[f"uy_rail_{i + 1}_m"][-1] for i in range(len(P))])
    assert np.allclose(Y, Y[0], rtol=1e-12)            # equal wheel loads: one lateral force
    lat, vert = _head_references(t3, V, pos, P)
    ref = lat * Y[0] - vert
    err = np.abs(got - ref).max() / np.abs(ref).max()
    print("uy under the wheels", got, "reference", ref, f"error {err:.1e} of the largest")
    assert err < 1e-2 and got.min() > 0


@pytest.mark.parametrize("algorithm, substeps", [("gauss-seidel", 0), ("pipelined", 4)])
def test_the_vehicle_fmu_drives_the_rail_with_its_curving_forces(tmp_path, monkeypatch, algorithm, substeps,
                                                                  case_greens):
    # The vehicle FMU built with lateral outputs gives Fy[i] = Q a_nc / g, the hand calculation
    # with the static wheel load Q = axle load / 2 (70 kN) and a_nc = V²/R − g h_t/s, to 1e-9. The
    # master wires them to the rail's Fy[i]: with a vehicle built for a cant of 0.05 m and a rail
    # built for none (its Fy start values are the forces without cant), the rail head's lateral
    # displacement under the wheels at the end is the moving-load solution for the vehicle's
    # forces, not the rail's start values (1 % of the largest, as the test above; the two
    # references differ by two thirds of the larger). Both masters: Gauss-Seidel (generic connections) and
    # pipelined with substeps (the lateral forces sent with the vertical ones).
    import copy
    import shutil

    from fmpy import read_model_description as rmd
    from railcosim import cases
    from railcosim.fmus.build import build_vehicle_fmu, rail_parameters_from_case
    from railcosim.jobs.simulate import ensure_fmus, run_simulation
    from curvedrail.vehicle import VehicleModel

    monkeypatch.setenv("CURVEDRAIL_CACHE", str(case_greens))
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["simulation"].update({"dt_s": 5e-4, "duration_s": 0.2, "substeps": substeps, "algorithm": algorithm})
    case["fmu"] = {"lateral": True}
    canted = copy.deepcopy(case)
    canted["track"]["cant_m"] = 0.05
    fmu_dir = tmp_path / "fmus"
    ensure_fmus(case, fmu_dir)                       # the rail (and a vehicle) for no cant
    import zipfile
    with zipfile.ZipFile(fmu_dir / "CurvedRailCosim.ssp") as z:  # the SSP archive wires them too
        ssd = z.read("SystemStructure.ssd").decode()
    assert all(f'startConnector="Fy[{i}]" endElement="rail" endConnector="Fy[{i}]"' in ssd for i in range(1, 5))
    other = build_vehicle_fmu(canted, tmp_path / "canted")
    shutil.copy2(other, fmu_dir / "MetroTrain.fmu")  # the vehicle for 0.05 m of cant
    V, R, g, s_rail = case["train"]["speed_m_per_s"], 400.0, 9.81, 1.5
    a_nc = {0.0: V * V / R, 0.05: V * V / R - g * 0.05 / s_rail}
    hand = {h: 140e3 / 2 * a / g for h, a in a_nc.items()}
    start = {v.name: float(v.start) for v in rmd(fmu_dir / "MetroTrain.fmu").modelVariables if v.name.startswith("Fy[")}
    assert len(start) == 4 and all(abs(x - hand[0.05]) < 1e-9 * hand[0.05] for x in start.values())
    res = run_simulation(case, tmp_path / "out", progress=False, fmu_dir=fmu_dir)
    assert res.report.error is None
    c = res.columns
    model = VehicleModel(cases.train_from(case))
    P, offs = model.static_wheel_loads(), np.asarray(model.wheel_offsets_m)
    t3 = track3d_from_parameters(rail_parameters_from_case(case, -1.0 - offs))
    pos = -1.0 - offs + V * c["time_s"][-1]
    got = np.array([c[f"uy_rail_{i + 1}_m"][-1] for i in range(len(P))])
    lat, vert = _head_references(t3, V, pos, P)
    ref = {h: lat * Y - vert for h, Y in hand.items()}
    err = {h: np.abs(got - r).max() / np.abs(r).max() for h, r in ref.items()}
    print(algorithm, "uy", got, "references (cant 0.05, 0)", ref[0.05], ref[0.0], "errors", err)
    assert err[0.05] < 1e-2 and err[0.0] > 0.3


def test_the_lateral_kernels_keep_the_whole_lateral_shear_kink(params):
    # Under a lateral force the slope of the head's lateral deflection jumps by 1/(k_y G A) at
    # the load (the lateral shear force jumps by the force; the twist of its height is smooth,
    # warping): closed form. The lateral observation kernels hold it as their kinks at the load
    # (r = 0 and, for the lag-0 kernel, r = V δt/2): the slope jumps summed over the lags within
    # 1e-3 of −1/(k_y G A) (the vertical kernels' tolerance, docs/kinks.md; the quadrature alone
    # keeps half, −0.51 of it here; the sum reaches −0.9991).
    from curvedrail.greens import compute_observation, lateral_shear_rail
    tr = TrackUnderTrain({**params, "lateral": 1}, N)
    tab = tr.lateral_observers[0].table                          # lateral force -> lateral head
    rail = lateral_shear_rail(tr.track3d)
    J0 = 1.0 / (rail.shear_coef * rail.G * rail.A)
    shift = 0.5 * tr.speed * tr.dt                               # the lag-0 kernel's kink
    near = np.isclose(tab.kink_r, 0.0, atol=1e-12) | np.isclose(tab.kink_r, shift, atol=1e-12)
    assert near.sum() == 2
    total = tab.kink_J[near].sum()
    half = compute_observation(tr.track, tab.x_obs, tr.dt, params["solver.tol"], params["solver.memory"],
                               speed=tr.speed, track3d=tr.track3d, load="lateral", response="lateral", shear_kink=False)
    total_half = half.kink_J[np.isclose(half.kink_r, 0.0, atol=1e-12)].sum()
    print("kink at the load / (1/(k_y G A)):", total / J0, "without the part above Nyquist:", total_half / J0)
    assert abs(total / J0 + 1.0) < 1e-3


def test_the_lateral_observation_point_against_the_moving_load_solution(params):
    # The rail head's lateral displacement at the observation point (obs.uy: the lateral
    # observers' kernels from the 3D Bloch waves, lateral and vertical loads) for one wheel with
    # 70 kN down and 10 kN outward passing it, against the moving-load solution in both planes at
    # the fixed receiver (the same samples, 5e-4 s apart). Within 1 % of its peak (the Nyquist
    # truncation at 5e-4 s; measured 0.21 %). Its velocity and acceleration are the same backward
    # differences as obs.v, obs.a.
    p = {**params, "lateral": 1, "obs.s": 0.3125, "wheel.s0[1]": -6.0}
    del p["wheel.s0[2]"]
    tr = TrackUnderTrain(p, 1)
    tr.set_lateral_forces([FY[0]])
    tr.initialize([F[0]])
    n = int(round(12.0 / tr.speed / tr.dt))
    tr.step_sequence(np.tile([F[0]], (n, 1)))
    got = tr.obs_lateral_seq
    t = (np.arange(n) + 1) * tr.dt
    t3 = track3d_from_parameters(p)
    ref = 0.0
    for load, A, sign in (("lateral", FY[0], 1.0), ("force", F[0], -1.0)):
        r = moving_load_response(t3, tr.speed, 0.3125, [(0.0, A)], load=load, response="lateral", f_max=1000.0,
                                 duration=4.0, s0=-6.0)
        k = np.rint(t / (r.time_s[1] - r.time_s[0])).astype(int)
        assert np.abs(r.time_s[k] - t).max() < 1e-9
        ref = ref + sign * r.response[k]
    err = np.abs(got[:, 0] - ref).max() / np.abs(ref).max()
    print(f"obs.uy peak {got[:, 0].max():.4e} (reference {ref.max():.4e}), error {err:.1e} of the peak")
    assert err < 1e-2
    a = (got[2:, 0] - 2 * got[1:-1, 0] + got[:-2, 0]) / tr.dt**2   # round-off: 1e-18 m / dt² = 4e-12 m/s²
    assert np.abs(got[2:, 2] - a).max() < 1e-9 * max(1.0, np.abs(a).max())


@pytest.mark.parametrize("name, value", [("support.lateral_k", -1.0), ("support.longitudinal_c", float("nan")),
                                         ("ballast.lateral_k", 0.0), ("rail.head_height", float("inf")),
                                         ("rail.lateral_shear_coef", 0.0)])
def test_bad_lateral_parameters_are_named_as_the_fmu_calls_them(name, value):
    # The messages of the model behind the rail FMU's lateral parameters name the FMI variable the
    # user set (docs/code.md: one name per parameter), not the core's field or a case-file key.
    from curvedrail import ParameterError
    from curvedrail.models.track_model import track3d_from_parameters
    p = rail_defaults(N, S0)
    double = name.startswith("ballast.")
    p.update(lateral_defaults(double_layer=double), **({"support.type": 1} if double else {}))
    p[name] = value
    with pytest.raises(ParameterError, match=rf"^{re.escape(name)} = "):
        track3d_from_parameters(p)
