"""Both rails of the curve (issue 19): MetroTrainTwoRails on two CurvedRailTrackContact instances
(railcosim.jobs.two_rails), through our master (fmpy).

References: the one-rail contact-form co-simulation (railcosim.jobs.contact_form) of the same case for
the symmetric case (equal rails, no cant deficiency, the same roughness on both rails: each side of
the car is then exactly the one-rail half vehicle, tests/core/test_vehicle_two_sided.py); the hand
formula of the load transfer for the curve (docs/vehicle-two-sided.md: ΔQ_side = [a_nc Σ m h +
a_n Σ m y] / (2 b0), the rigid vehicle's m a_nc h_cg / (2 b0) plus the suspension roll, solved by
Cramer's rule as written out there).

One car (4 wheels per rail), 1e-4 s, Gauss-Seidel; each case's Green's function tables are
computed once into a temporary cache (some 30 s per rail and radius).
"""
import math

import numpy as np
import pytest
from fmu_builds import greens_cache

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from railcosim import cases  # noqa: E402
from railcosim.jobs.contact_form import run_contact_simulation  # noqa: E402
from railcosim.jobs.two_rails import rail_parameters, run_two_rail_simulation, static_loads, vehicle_parameters  # noqa: E402

T = 0.12                     # s: 1.7 m of travel, the car's first wheel past the accelerometer


def _case(radius, cant=0.0, roughness="none"):
    c = cases.load_case("metro_r400")
    c["train"].update({"cars": "T", "front_position_m": -1.0})
    c["track"].update({"radius_m": radius, "rails": 2, "cant_m": cant})
    c["coupling"] = {"form": "contact"}
    c["simulation"]["algorithm"] = "gauss-seidel"
    c["roughness"] = {"type": roughness, "seed": 3, "length_m": 20.0}
    return c


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("CURVEDRAIL_CACHE", str(greens_cache(tmp_path_factory)))
    yield
    mp.undo()


@pytest.fixture(scope="module")
def straight(cache, tmp_path_factory):
    case = _case("inf", roughness="iso3095")
    out = tmp_path_factory.mktemp("straight")
    two = run_two_rail_simulation(case, out / "two", duration=T, fmu_dir=out / "fmus2", progress=False)
    one_case = {**case, "track": {k: x for k, x in case["track"].items() if k != "rails"}}
    one = run_contact_simulation(one_case, out / "one", algorithm="gauss-seidel", duration=T,
                                 fmu_dir=out / "fmus1", progress=False)
    return two, one


def test_equal_rails_without_cant_deficiency_are_the_one_rail_model_on_each_side(straight):
    # Straight track, no cant, the same roughness on both rails: the contact forces, the rail
    # displacements and the accelerometer on each rail equal the one-rail co-simulation's (whose
    # half vehicle is each side of the car), and the car does not roll. Tolerance 1e-9 of each
    # quantity's range (the two cars' static equilibria agree to 1e-11 N, their steps to the
    # round-off of another summation order; measured below), roll below 1e-12 rad.
    two, one = straight
    assert two.report.error is None and one.report.error is None
    a, b = two.columns, one.columns
    worst = 0.0
    for side in ("left", "right"):
        for name in [f"F_contact_{i}_N" for i in range(1, 5)] + [f"u_rail_{i}_m" for i in range(1, 5)] + [
                "obs_u_m", "obs_a_m_per_s2"]:
            mine = a[name.replace("F_contact_", f"F_contact_{side}_").replace("u_rail_", f"u_rail_{side}_")
                     .replace("obs_u_m", f"obs_u_{side}_m").replace("obs_a_m", f"obs_a_{side}_m")]
            ref = b[name]
            scale = np.ptp(ref) or np.abs(ref).max()
            worst = max(worst, np.abs(mine - ref).max() / scale)
    print(f"two rails against one rail: {worst:.2e} of the range")
    assert worst < 1e-9
    roll = max(np.abs(a[k]).max() for k in a if k.endswith(("phi_carbody", "_phi")))
    assert roll < 1e-12
    assert np.ptp(a["F_contact_left_1_N"]) > 100.0            # the roughness does act


def _hand_load_transfer(pv):
    """ΔQ per wheel (N, outer minus inner over 2) of the car on rigid rails: moment balance of
    the stages (docs/vehicle-two-sided.md), written out from the flat parameters."""
    g, V, R, h, b0 = pv["gravity"], pv["speed"], pv["curve.radius"], pv["curve.cant"], pv["wheelset.b0"]
    th = math.asin(h / (2 * b0))
    a_nc = V ** 2 / R * math.cos(th) - g * math.sin(th)
    a_n = g * math.cos(th) + V ** 2 / R * math.sin(th)
    m_c = pv["car.mass_carbody"] + pv["car.mass_payload"]
    h_c = (pv["car.mass_carbody"] * pv["car.h_carbody"] + pv["car.mass_payload"] * pv["car.h_payload"]) / m_c
    m_b, h_b, m_w, h_w = pv["bogie.mass"], pv["bogie.h"], pv["wheelset.mass"], pv["wheelset.h"]
    h_s, h_p = pv["susp.h_secondary"], pv["susp.h_primary"]
    k_s = 4 * pv["susp.k_secondary"] * pv["susp.b_secondary"] ** 2       # whole car's roll stiffnesses
    k_p = 8 * pv["susp.k_primary"] * pv["susp.b_primary"] ** 2
    # k_s (phi - beta) - a_n m_c (h_c - h_s) phi = a_nc m_c (h_c - h_s)
    # k_p beta - a_n [m_c y_c + 2 m_b y_b] = a_nc [m_c (h_c - h_p) + 2 m_b (h_b - h_p)],
    # y_c = (h_s - h_p) beta + (h_c - h_s) phi, y_b = (h_b - h_p) beta
    A = np.array([[k_s - a_n * m_c * (h_c - h_s), -k_s],
                  [-a_n * m_c * (h_c - h_s), k_p - a_n * (m_c * (h_s - h_p) + 2 * m_b * (h_b - h_p))]])
    rhs = a_nc * np.array([m_c * (h_c - h_s), m_c * (h_c - h_p) + 2 * m_b * (h_b - h_p)])
    phi, beta = np.linalg.solve(A, rhs)
    y_c, y_b = (h_s - h_p) * beta + (h_c - h_s) * phi, (h_b - h_p) * beta
    sum_mh = m_c * h_c + 2 * m_b * h_b + 4 * m_w * h_w
    dQ_side = (a_nc * sum_mh + a_n * (m_c * y_c + 2 * m_b * y_b)) / (2 * b0)
    return dQ_side / 4, a_n * (m_c + 2 * m_b + 4 * m_w) / 8


@pytest.mark.parametrize("cant", [0.0, 0.12])
def test_the_load_transfer_on_each_rail_against_the_hand_formula(cache, tmp_path, cant):
    # The 400 m curve at 50 km/h without cant (cant deficiency, a_nc = +0.48 m/s²) and with the
    # code's maximum 120 mm (cant excess, a_nc = -0.30 m/s²), smooth rails: the contact forces on
    # the outer (right) and the inner (left) rail. Their mean over the run against the hand
    # formula, within 0.1 % of the load transfer (issue 19). The co-simulation starts in the car's
    # static equilibrium on rigid rails (the rails take it as their static position) and the
    # supports' passing excites the wheels by some 200 N, whose mean over whole bays is the
    # static load (measured: within the tolerance, see the print). The Hertz contact's roll of the
    # wheelsets (a_n phi_w / a_nc = 1.5e-4 of the transfer, docs/vehicle-two-sided.md) is left
    # out of the hand formula and inside the tolerance.
    case = _case(400.0, cant)
    pv, n_cars = vehicle_parameters(case)
    dQ, Q0 = _hand_load_transfer(pv)
    r = run_two_rail_simulation(case, tmp_path / "run", duration=T, fmu_dir=tmp_path / "fmus", progress=False)
    assert r.report.error is None
    c, t = r.columns, r.columns["time_s"]
    bay = 0.625 / pv["speed"]
    sel = t > t[-1] - 2 * bay                                    # the last two whole bays
    F = {s: np.array([c[f"F_contact_{s}_{i}_N"] for i in range(1, 5)]) for s in ("left", "right")}
    got = (F["right"][:, sel].mean() - F["left"][:, sel].mean()) / 2
    start = (F["right"][:, 0].mean() - F["left"][:, 0].mean()) / 2
    print(f"cant {cant}: hand dQ {dQ:.2f} N (Q0 {Q0:.1f} N); co-simulation: start {start:.2f}, mean {got:.2f} N")
    assert abs(start - dQ) < 1e-3 * abs(dQ)
    assert abs(got - dQ) < 1e-3 * abs(dQ)
    assert (got > 0) == (cant == 0.0)                           # deficiency loads the outer rail, excess the inner
    # both rails carry the car's weight in the track plane (a_n m / 8 per wheel)
    assert (F["right"][:, sel].mean() + F["left"][:, sel].mean()) / 2 == pytest.approx(Q0, rel=1e-3)


def test_each_rail_lies_at_its_radius_with_radial_supports(cache):
    # The rails' parameters against the geometry by hand: inner (left) rail at R - 0.75 m, outer at
    # R + 0.75 m; spacing, speed, wheel and observation positions scaled by R_i / R, so that both
    # lattices have the same internal step (spacing / speed).
    case = _case(400.0)
    pv, n_cars = vehicle_parameters(case)
    p = rail_parameters(case, static_loads(pv, n_cars))
    for side, R_i in (("left", 399.25), ("right", 400.75)):
        assert p[side]["track.curvature"] == pytest.approx(1.0 / R_i, rel=1e-12)
        assert p[side]["track.spacing"] == pytest.approx(0.625 * R_i / 400.0, rel=1e-12)
        assert p[side]["obs.s"] == pytest.approx(0.3125 * R_i / 400.0, rel=1e-12)
        assert p[side]["track.spacing"] / p[side]["speed"] == pytest.approx(0.625 / pv["speed"], rel=1e-12)
    assert p["right"]["wheel.F_static[1]"] > p["left"]["wheel.F_static[1]"]


@pytest.mark.parametrize("edit, message", [
    (lambda c: c["track"].update(rails=3), "[track] rails = 3 is invalid: must be 1 or 2"),
    (lambda c: c.__setitem__("coupling", {"form": "force"}), "[track] rails = 2 is invalid with coupling.form = 'force'"),
    (lambda c: c["train"].__setitem__("roll", {"bogie_cg_height_m": -0.5}), "[train.roll] bogie_cg_height_m = -0.5 is invalid"),
    (lambda c: c["track"]["support"].update(type="double_layer"), "[track.support] type = 'double_layer' is invalid"),
    (lambda c: c["roughness"].update(rails="independent", type="file", file="x.csv"),
     "[roughness] rails = 'independent' is invalid with type = 'file'"),
])
def test_bad_two_rail_input_is_named_before_anything_is_built(edit, message):
    from railcosim.jobs.simulate import check_simulation
    case = _case(400.0)
    edit(case)
    with pytest.raises(cases.ParameterError) as exc:
        check_simulation(case)
    assert message in str(exc.value)


def test_libcosim_runs_the_two_rail_archive_like_our_master(cache, tmp_path):
    # The two-rail SSP archive (components rail_left, rail_right: one FMU with two parameter
    # sets; vehicle) in libcosim (its own SSP reader, initialisation and fixed-step Jacobi)
    # against our master's Jacobi run of the same FMUs, the curve without cant, 300 steps of
    # 1e-4 s: the contact forces on both rails equal within 1e-9 of their range (the same
    # arithmetic in another process; the contact form is well conditioned, as the one-rail
    # archive's test in tests/cosim/test_contact_form.py). That the right rail carries the outer load
    # shows that libcosim applied the right rail's parameter set.
    from libcosim_host import run_ssp
    from railcosim.jobs.two_rails import ensure_fmus, write_ssp
    case = _case(400.0)
    paths = ensure_fmus(case, tmp_path / "fmus")
    archive = write_ssp(paths, tmp_path / "two_rails.ssp", case)
    steps, n = 300, 4
    names = [[f"rail_{s}", [f"F[{i}]" for i in range(1, n + 1)]] for s in ("left", "right")]
    got, slaves = run_ssp(archive, 1e-4, steps, names)
    assert slaves == ["rail_left", "rail_right", "vehicle"]
    ours = run_two_rail_simulation(case, tmp_path / "run", algorithm="jacobi", duration=steps * 1e-4,
                                   fmu_dir=tmp_path / "fmus", progress=False)
    c = ours.columns
    ref = np.column_stack([c[f"F_contact_{s}_{i}_N"] for s in ("left", "right") for i in range(1, n + 1)])[1:]
    diff = np.abs(got - ref).max() / np.ptp(ref)
    print(f"libcosim vs our master, {steps} steps: {diff:.2e} of the force range")
    assert got.shape == ref.shape and diff <= 1e-9
    assert got[:, n:].mean() > got[:, :n].mean() + 10e3


@pytest.fixture(scope="module")
def curve_rough():
    """The 400 m curve without cant, EN ISO 3095 limit roughness drawn independently for each rail
    (seeds 3 and 4), 0.6 s from static equilibrium; the monolithic reference of it."""
    from railcosim.jobs.two_rails import monolithic
    case = _case(400.0, 0.0, roughness="iso3095")
    case["roughness"].update(rails="independent", length_m=50.0)
    return case, monolithic(case, 0.6)


@pytest.mark.parametrize("algorithm, bound", [("gauss-seidel", 1.0), ("jacobi", 2.0)])
def test_co_simulation_on_both_rails_against_the_monolithic_reference(cache, tmp_path, curve_rough, algorithm, bound):
    # Issue 19: the co-simulation with both rails against the monolithic solver (curvedrail.
    # monolithic: the car in contact coordinates, vehicle2s.ContactCoordinates, and both rails'
    # Green's functions integrated together, the contact solved implicitly; no FMI, no master),
    # within the one-rail targets (tests/cosim/test_contact_form.py: Gauss-Seidel 1 %, Jacobi 2 %):
    # rms of the end-of-step contact force difference over t >= 0.1 s, all wheels of both rails,
    # in % of the rms dynamic force. Measured: 0.54 % and 1.62 % (one rail: 0.62 %, 1.86 %).
    case, ref = curve_rough
    r = run_two_rail_simulation(case, tmp_path / "run", algorithm=algorithm, duration=0.6,
                                fmu_dir=tmp_path.parent / "fmus_curve_rough", progress=False)
    assert r.report.error is None
    c = r.columns
    F = np.column_stack([c[f"F_end_{s}_{i}_N"] for s in ("left", "right") for i in range(1, 5)])
    sel = c["time_s"] >= 0.1 - 1e-12
    d = F[sel] - ref["F"][sel]
    err = 100 * np.sqrt(np.mean(d ** 2)) / np.sqrt(np.mean((ref["F"][sel] - ref["F_static"]) ** 2))
    print(f"{algorithm}: {err:.3f} % of the rms dynamic force")
    assert err <= bound


def _passing(t3, V, x, loads, load, resp, f_max):
    """The response at x the instant the loads (offset behind x, N) pass as they do: the middle
    of moving_load_response's window (as tests/fmu/test_rail_fmu_lateral.py)."""
    from curvedrail.track.moving import moving_load_response
    m = max(abs(o) for o, _ in loads)
    r = moving_load_response(t3, V, x, list(loads) + [(-m - 1.0, 0.0), (m + 1.0, 0.0)], load=load, response=resp,
                             f_max=f_max, duration=3.0)
    i = len(r.time_s) // 2
    assert abs(r.load_position_m[i] - x) < 1e-9
    return r.response[i]


def test_both_rails_in_both_planes_carry_their_curving_forces(cache, tmp_path):
    # [fmu] lateral = true with both rails: the vehicle's quasi-static lateral forces (each wheel's
    # static load times a_nc / a_n, positive outward) on each rail's head, the rails in both
    # planes (contact form). The case: straight track with 100 mm of cant (both rails share their
    # tables, half the cost of a curve; a_nc = -g sin(theta) = -0.65 m/s², the car leans onto the
    # lower, left rail). References: the forces by hand (ΣY = m a_nc over the car), and the head's
    # lateral displacement under each wheel at the end against the moving-load solution in both
    # planes of that rail (the closed-form cell sum, tests/core/test_moving_lateral.py) for its static
    # vertical loads and lateral forces, within 1 % of the largest (the engine at 1e-3 s against
    # the reference cut at the same Nyquist frequency, 500 Hz; the contact forces' dynamic part,
    # 0.3 % of them, is left out of the reference; measured 0.48 %).
    from curvedrail.models.track_model import track3d_from_parameters
    from railcosim.jobs.two_rails import curving_forces
    case = _case("inf", 0.1)
    case["fmu"] = {"lateral": True}
    case["simulation"]["dt_s"] = 1e-3
    case["coupling"]["step_s"] = 1e-3
    T = 0.2
    r = run_two_rail_simulation(case, tmp_path / "run", duration=T, fmu_dir=tmp_path / "fmus", progress=False)
    assert r.report.error is None
    pv, n_cars = vehicle_parameters(case)
    Y = curving_forces(pv, n_cars)
    m_car = pv["car.mass_carbody"] + pv["car.mass_payload"] + 2 * pv["bogie.mass"] + 4 * pv["wheelset.mass"]
    a_nc = -pv["gravity"] * 0.1 / (2 * pv["wheelset.b0"])           # -g sin(theta), sin(theta) = h / (2 b0)
    assert (Y["left"].sum() + Y["right"].sum()) == pytest.approx(m_car * a_nc, rel=1e-9)
    rails = rail_parameters(case, static_loads(pv, n_cars))
    loads = static_loads(pv, n_cars)
    c, worst = r.columns, 0.0
    for side in ("left", "right"):
        p = rails[side]
        t3, V = track3d_from_parameters({**p, "lateral": 1}), p["speed"]
        dt = r.summary["rail_step_s"]
        pos = np.array([p[f"wheel.s0[{i}]"] for i in range(1, 5)]) + V * T
        got, ref = [], []
        for i, x in enumerate(pos):
            lat = [(x - pj, Yj) for pj, Yj in zip(pos, Y[side])]
            vert = [(x - pj, Fj) for pj, Fj in zip(pos, loads[side])]
            ref.append(_passing(t3, V, x, lat, "lateral", "lateral", 0.5 / dt)
                       - _passing(t3, V, x, vert, "force", "lateral", 0.5 / dt))
            got.append(c[f"uy_rail_{side}_{i + 1}_m"][-1])
        err = np.abs(np.array(got) - ref).max() / np.abs(ref).max()
        print(f"{side}: uy {np.round(np.array(got) * 1e3, 4)} mm, reference {np.round(np.array(ref) * 1e3, 4)} mm, "
              f"error {err:.2e} of the largest")
        worst = max(worst, err)
    assert worst < 1e-2
    assert c["uy_rail_left_1_m"][-1] < c["uy_rail_right_1_m"][-1] < 0.0      # inward; the lower rail carries more
