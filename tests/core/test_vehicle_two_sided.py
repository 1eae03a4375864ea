"""Whole-car model on both rails (curvedrail.vehicle.two_sided), each check against something independent
of its assembly: the one-rail half vehicle, hand statics of load transfer, closed-form roll
equilibria and roll frequencies derived by moment balance, and mirror symmetry."""
import dataclasses
import math

import numpy as np
import pytest

from curvedrail.vehicle import ForceDrivenIntegrator, TrainParams, VehicleModel, metro_car
from curvedrail.vehicle.two_sided import (Curve, TwoSidedForceDrivenIntegrator, TwoSidedVehicleModel,
                                  equilibrium_cant_m, load_transfer_per_side, loaded_carbody,
                                  metro_roll, track_plane_accelerations)

g = 9.81
V = 50 / 3.6          # metro case: 50 km/h on R = 400 m
R = 400.0


def one_car(curve=None, car=None, roll=None):
    car = car or metro_car("T")
    return TwoSidedVehicleModel(TrainParams(cars=(car,)), roll or metro_roll(car), curve)


def hand_masses_heights():
    """Masses (kg) and heights (m) of the metro car's bodies, written out from the presets."""
    car, r = metro_car("T"), metro_roll()
    m_pay = 4 * 140e3 / g - 49880.0                          # payload to 140 kN axle load
    assert car.payload_mass_kg == pytest.approx(m_pay, rel=1e-12)
    mc = 35000.0 + m_pay
    hc = (35000.0 * 1.60 + m_pay * 2.00) / mc
    return mc, hc, 4600.0, 0.60, 1420.0, 0.42, car, r


# ---------------------------------------------------------------- matrices -------------
def test_matrices_symmetric_positive_and_blocks_decoupled():
    m = TwoSidedVehicleModel()                               # the 6-car train
    for A in (m.M, m.K, m.C):
        # assembly of symmetric outer products: asymmetry at round-off of the largest entry
        assert np.abs(A - A.T).max() <= 1e-14 * np.abs(A).max()
    assert np.linalg.eigvalsh(m.M).min() > 0
    # bounce/pitch and roll decouple exactly for equal sides (left/right cross terms cancel)
    vr = np.ix_(m.vertical_dofs, m.roll_dofs)
    assert not np.any(m.M[vr]) and not np.any(m.K[vr]) and not np.any(m.C[vr])
    # on rigid track (wheelsets held) the stiffness, with the gravity (P-delta) terms, stays
    # positive definite; the free car has one negative roll stiffness (it would tip over)
    held = np.concatenate([m.wheel_z_dofs, m.wheel_roll_dofs])
    free = np.setdiff1d(np.arange(m.ndof), held)
    assert np.linalg.eigvalsh(m.K[np.ix_(free, free)]).min() > 0


def test_mirror_symmetry_of_the_matrices():
    # reflecting left <-> right flips every roll (P = diag(1.., -1..)): M, K, C are invariant
    m = one_car(Curve(R, V, 0.0))
    P = np.ones(m.ndof)
    P[m.roll_dofs] = -1
    for A in (m.M, m.K, m.C):
        assert np.array_equal(P[:, None] * A * P[None, :], A)
    # the curve's lateral load is odd under the reflection: it loads only the rolls
    assert np.array_equal(one_car(Curve(R, V, 0.0, "right")).f * P, m.f)


def test_bounce_pitch_block_is_twice_the_half_vehicle():
    m, h = one_car(), VehicleModel(TrainParams(cars=(metro_car("T"),)))
    v = np.ix_(m.vertical_dofs, m.vertical_dofs)
    # the same springs on two sides and full masses: exactly 2x (power-of-two scaling; observed 0)
    assert np.array_equal(m.K[v], 2 * h.K) and np.array_equal(m.C[v], 2 * h.C)
    assert np.array_equal(np.diag(m.M[v]), 2 * h.mass)
    assert np.array_equal(m.f[m.vertical_dofs], 2 * h.f_gravity)


def test_rigid_track_bounce_pitch_frequencies_equal_the_half_vehicle():
    f2, _, _ = one_car().rigid_track_frequencies("vertical")
    f1, _, _ = VehicleModel(TrainParams(cars=(metro_car("T"),))).rigid_track_frequencies()
    assert f2 == pytest.approx(f1, rel=1e-12)                 # same eigenproblem, scaled by 2


# ---------------------------------------------------------------- statics --------------
def test_static_equilibrium_equal_sides_equals_the_half_vehicle():
    m = TwoSidedVehicleModel()
    h = VehicleModel()
    q, (FL, FR) = m.static_equilibrium()
    q1, F1 = h.static_equilibrium()
    # both Newton solutions converged to 1e-14 m on delta ~ 8.8e-5 m: 1e-9 relative is ample
    assert FL == pytest.approx(F1, rel=1e-9) and FR == pytest.approx(F1, rel=1e-9)
    assert q[m.vertical_dofs] == pytest.approx(q1, rel=1e-9, abs=1e-15)
    assert np.abs(q[m.roll_dofs]).max() < 1e-15              # no roll
    assert FL == pytest.approx(np.full(24, 70e3), rel=1e-9)


def test_track_plane_accelerations_by_hand():
    # zero cant: a_nc = V^2/R = 13.889^2/400 = 0.48225 m/s^2 (issue 19: "about 0.48")
    a_nc, a_n = track_plane_accelerations(R, V, 0.0, 1.5)
    assert a_nc == pytest.approx((50 / 3.6) ** 2 / 400, rel=1e-15) and a_n == g
    assert a_nc == pytest.approx(0.48225, abs=1e-5)
    # 75 mm over 1.5 m: sin = 0.05, cos = sqrt(1 - 0.0025)
    a_nc, a_n = track_plane_accelerations(R, V, 0.075, 1.5)
    c, ac = math.sqrt(1 - 0.05 ** 2), 2500 / 3.6 ** 2 / 400
    assert a_nc == pytest.approx(ac * c - g * 0.05, rel=1e-12)      # -0.00885: slight cant excess
    assert a_n == pytest.approx(g * c + ac * 0.05, rel=1e-12)
    # the small-angle design rule h = 11.8 V^2/R (mm, km/h, m; over 1500 mm) vs the exact one
    assert equilibrium_cant_m(R, V, 1.5) * 1e3 == pytest.approx(11.8 * 50 ** 2 / R, rel=2e-3)
    assert track_plane_accelerations(R, V, equilibrium_cant_m(R, V, 1.5), 1.5)[0] == pytest.approx(0, abs=1e-15)


def test_rigid_vehicle_load_transfer_against_the_hand_formula():
    # dQ per side = m a_nc h_cg / (2 b0), required within 0.1 % (issue 19): suspensions made
    # 1e4 times stiffer, so the bodies do not roll on them (that correction shrinks by 1e4)
    mc, hc, mb, hb, mw, hw, car, r = hand_masses_heights()
    stiff = dataclasses.replace(car, secondary_stiffness_N_m=2080e7, primary_stiffness_N_m=2450e7)
    m = one_car(Curve(R, V, 0.0), car=stiff, roll=r)
    mass = mc + 2 * mb + 4 * mw
    h_cg = (mc * hc + 2 * mb * hb + 4 * mw * hw) / mass             # 1.372 m
    dQ_hand = mass * (V ** 2 / R) * h_cg / 1.5                      # 25.18 kN per side
    assert h_cg == pytest.approx(1.3719, abs=1e-4) and dQ_hand == pytest.approx(25178.4, abs=0.1)
    # on rigid track: only the stiff suspensions' roll remains (3.7 % / 1e4), observed 3.7e-6
    _, (FL, FR) = m.rigid_track_statics()                           # left inner, right outer
    dQ = (FR.sum() - FL.sum()) / 2
    assert abs(dQ / dQ_hand - 1) < 1e-5
    # on the Hertz contact the whole car also leans with the wheelsets' roll phi_w (the outer
    # wheels compress more): relative excess a_n phi_w / a_nc = 1.47e-4, inside the 0.1 %
    q, (FL, FR) = m.static_equilibrium()
    dQ = (FR.sum() - FL.sum()) / 2
    assert dQ == pytest.approx(dQ_hand, rel=1e-3)
    phi_w = q[m.wheel_roll_dofs].mean()
    assert dQ / dQ_hand - 1 == pytest.approx(m.a_n * phi_w / m.a_nc, abs=1e-5)
    assert FL + FR == pytest.approx(np.full(4, mass * g / 4), rel=1e-9)   # normal loads


def closed_form_static_rolls(a_y, a_n):
    """Carbody roll phi and bogie roll beta (rad) of the metro car on rigid track by moment
    balance: carbody about the secondary roll centre, car above the primary roll centre."""
    mc, hc, mb, hb, mw, hw, car, r = hand_masses_heights()
    hs, hp = 0.90, 0.42
    ks, kp = 4 * 2080e3 * 1.0 ** 2, 8 * 2450e3 * 1.0 ** 2    # roll stiffness of the stages
    # ks (phi - beta) - a_n mc (hc - hs) phi = a_y mc (hc - hs)
    # kp beta - a_n [mc ((hs-hp) beta + (hc-hs) phi) + 2 mb (hb-hp) beta]
    #        = a_y [mc (hc - hp) + 2 mb (hb - hp)]
    A = np.array([[ks - a_n * mc * (hc - hs), -ks],
                  [-a_n * mc * (hc - hs), kp - a_n * (mc * (hs - hp) + 2 * mb * (hb - hp))]])
    b = np.array([a_y * mc * (hc - hs), a_y * (mc * (hc - hp) + 2 * mb * (hb - hp))])
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    phi = (b[0] * A[1, 1] - A[0, 1] * b[1]) / det
    beta = (A[0, 0] * b[1] - A[1, 0] * b[0]) / det
    y = mc * ((hs - hp) * beta + (hc - hs) * phi) + 2 * mb * (hb - hp) * beta   # sum m_i y_i
    return phi, beta, y


def test_suspension_roll_on_rigid_track_against_closed_form():
    m = one_car(Curve(R, V, 0.0))
    q, (FL, FR) = m.rigid_track_statics()
    phi, beta, my = closed_form_static_rolls(m.a_nc, m.a_n)
    pc, pb = m.static_rolls(q)
    # linear solves of the same equations assembled differently: 1e-9 relative
    assert pc[0] == pytest.approx(phi, rel=1e-9) and pb[0] == pytest.approx([beta, beta], rel=1e-9)
    assert phi == pytest.approx(3.418e-3, rel=1e-3) and beta == pytest.approx(1.408e-3, rel=1e-3)
    mc, hc, mb, hb, mw, hw, _, _ = hand_masses_heights()
    rigid = m.a_nc * (mc * hc + 2 * mb * hb + 4 * mw * hw) / 1.5
    roll = m.a_n * my / 1.5
    assert (FR.sum() - FL.sum()) / 2 == pytest.approx(rigid + roll, rel=1e-9)
    assert roll / rigid == pytest.approx(0.0366, abs=5e-4)     # the suspension-roll correction


def test_static_under_cant_deficiency_with_hertz_contact():
    for cant in (0.0, 0.075, 0.120):
        m = one_car(Curve(R, V, cant))
        q, (FL, FR) = m.static_equilibrium()
        lt = load_transfer_per_side(m, q)
        # moment balance of the car about the track centreline is exact in the model
        assert (FR.sum() - FL.sum()) / 2 == pytest.approx(lt["total"][0], rel=1e-9)
        # every wheelset carries the same transfer (the car is symmetric fore and aft)
        assert FR - FL == pytest.approx(np.full(4, (FR - FL).mean()), rel=1e-9)
        # normal load per wheelset: statically determinate, m a_n / 4
        assert FL + FR == pytest.approx(np.full(4, metro_car().total_mass_kg * m.a_n / 4), rel=1e-9)
    # balanced cant: no transfer and no roll
    m = one_car(Curve(R, V, equilibrium_cant_m(R, V, 1.5)))
    q, (FL, FR) = m.static_equilibrium()
    assert FR == pytest.approx(FL, rel=1e-12) and np.abs(q[m.roll_dofs]).max() < 1e-15


def test_inner_side_right_mirrors_the_loads():
    qa, (La, Ra) = one_car(Curve(R, V, 0.0, "left")).static_equilibrium()
    qb, (Lb, Rb) = one_car(Curve(R, V, 0.0, "right")).static_equilibrium()
    assert La == pytest.approx(Rb, rel=1e-12) and Ra == pytest.approx(Lb, rel=1e-12)


# ---------------------------------------------------------------- roll frequencies -----
def test_roll_frequencies_on_rigid_track_against_closed_forms():
    mc, hc, mb, hb, mw, hw, car, r = hand_masses_heights()
    _, _, jc = loaded_carbody(car, r)
    jb, hs, hp, a_n = 2.0e3, 0.90, 0.42, g
    ks_b, kp_b = 2 * 2080e3, 4 * 2450e3         # roll stiffness per bogie: 2 springs x 1 m^2, 4 boxes
    # bogies rolling in antiphase: the carbody stays still (its joint moves by the mean)
    Kb = ks_b + kp_b - a_n * (mb * (hb - hp) + mc * (hs - hp) / 2)
    f_anti = math.sqrt(Kb / (jb + mb * (hb - hp) ** 2)) / (2 * math.pi)
    # in phase (beta for both bogies) with the carbody roll phi: Lagrange in (phi, beta)
    Mq = np.array([[jc + mc * (hc - hs) ** 2, mc * (hc - hs) * (hs - hp)],
                   [mc * (hc - hs) * (hs - hp), 2 * jb + 2 * mb * (hb - hp) ** 2 + mc * (hs - hp) ** 2]])
    Kq = np.array([[2 * ks_b - a_n * mc * (hc - hs), -2 * ks_b], [-2 * ks_b, 2 * Kb]])
    # det(Kq - w2 Mq) = 0: a w2^2 - b w2 + c = 0
    a = Mq[0, 0] * Mq[1, 1] - Mq[0, 1] ** 2
    b = Kq[0, 0] * Mq[1, 1] + Kq[1, 1] * Mq[0, 0] - 2 * Kq[0, 1] * Mq[0, 1]
    c = Kq[0, 0] * Kq[1, 1] - Kq[0, 1] ** 2
    w2 = (b + np.array([-1, 1]) * math.sqrt(b * b - 4 * a * c)) / (2 * a)
    f_ref = np.sort(np.r_[np.sqrt(w2) / (2 * math.pi), f_anti])
    f, _, _ = one_car().rigid_track_frequencies("roll")
    assert f == pytest.approx(f_ref, rel=1e-10)              # eigh vs closed forms: round-off
    assert f == pytest.approx([1.272, 8.673, 12.778], abs=1e-3)


# ---------------------------------------------------------------- force-driven ---------
def test_force_driven_equal_sides_reproduces_the_half_vehicle():
    train = TrainParams(cars=(metro_car("T"), metro_car("M")))
    two = TwoSidedForceDrivenIntegrator(TwoSidedVehicleModel(train))
    half = ForceDrivenIntegrator(VehicleModel(train))
    assert two.F_static_left == pytest.approx(half.F_static, rel=1e-9)
    assert two.F_static_right == pytest.approx(half.F_static, rel=1e-9)
    t = 1e-4 * np.arange(1, 3001)                            # 0.3 s
    rng = np.random.default_rng(3)
    amp, fr = rng.uniform(2e3, 20e3, 8), rng.uniform(5, 400, 8)
    zr = 0.0
    for k, tk in enumerate(t):
        F = half.F_static + amp * np.sin(2 * np.pi * fr * tk)
        two.step(1e-4, F, F.copy())
        half.step(1e-4, F)
        dz = max(np.abs(two.z_left - half.z_wheel).max(), np.abs(two.z_right - half.z_wheel).max())
        dv = max(np.abs(two.v_left - half.v_wheel).max(), np.abs(two.v_right - half.v_wheel).max())
        zr = max(zr, dz / np.abs(half.z_wheel).max(), dv / np.abs(half.v_wheel).max())
    # the bounce/pitch block's matrices are exactly twice the half vehicle's and its static start
    # agrees to 1e-21 m: observed bit for bit (zr = 0); 1e-12 allows another BLAS's round-off
    assert zr <= 1e-12
    assert np.abs(two.x[two.model.roll_dofs]).max() < 1e-15          # the roll stays zero
    assert np.array_equal(two.z_left, two.z_right)


def test_force_driven_mirrored_forces_mirror_the_response():
    m = TwoSidedVehicleModel(TrainParams(cars=(metro_car("T"),)))
    a, b = TwoSidedForceDrivenIntegrator(m), TwoSidedForceDrivenIntegrator(m)
    for k in range(500):
        s = math.sin(2 * math.pi * 30 * k * 1e-4)
        FL = a.F_static_left + 5e3 * s * np.array([1, 0.5, -0.3, 0.2])
        FR = a.F_static_right - 3e3 * s * np.array([0.4, 1, 0.1, -0.7])
        a.step(1e-4, FL, FR)
        b.step(1e-4, FR, FL)
    # reflection: the two runs' sides are exchanged (exact arithmetic of negated inputs)
    assert np.array_equal(a.z_left, b.z_right) and np.array_equal(a.z_right, b.z_left)
    assert np.abs(a.x[m.roll_dofs]).max() > 1e-7                      # and it did roll


def test_force_driven_starts_in_equilibrium_on_a_curve():
    m = TwoSidedVehicleModel(TrainParams(cars=(metro_car("T"),)), curve=Curve(R, V, 0.0))
    it = TwoSidedForceDrivenIntegrator(m)
    q0, (FL, FR) = m.static_equilibrium()
    assert it.F_static_left == pytest.approx(FL, rel=1e-12) and it.F_static_right == pytest.approx(FR, rel=1e-12)
    z0 = np.r_[it.z_left, it.z_right]
    for _ in range(1000):                                    # 0.1 s with the static loads held
        it.step(1e-4, it.F_static_left, it.F_static_right)
    # residual of the static solve (~1e-5 N) over 0.1 s: sub-nanometre
    assert np.abs(np.r_[it.z_left, it.z_right] - z0).max() < 1e-9
    assert np.abs(it.accelerations()).max() < 1e-4


# ---------------------------------------------------------------- flat parameters ------
def test_flat_parameters_build_the_metro_model_and_name_bad_values():
    from curvedrail._validate import ParameterError
    from curvedrail.models.two_rail_train import ForceDrivenTrain2s, model_from_parameters
    p = {"curve.radius": 400.0, "curve.cant": 0.0, "speed": V}
    m = model_from_parameters(p, 1)
    ref = one_car(Curve(R, V, 0.0))
    assert np.array_equal(m.K, ref.K) and np.array_equal(m.M, ref.M) and np.array_equal(m.f, ref.f)
    assert model_from_parameters({}, 1).a_nc == 0.0                  # radius 0: straight track
    tr = ForceDrivenTrain2s(p, 1)
    assert tr.F_static_right.sum() > tr.F_static_left.sum()          # outer = right by default
    tr.step(1e-4, tr.F_static_left, tr.F_static_right)
    assert np.abs(tr.roll_accelerations()).max() < 1e-6
    assert tr.rolls()[0, 0] == pytest.approx(3.4259e-3, rel=1e-4)
    for bad, name in (({"susp.b_secondary": -1.0}, "susp.b_secondary"), ({"curve.inner_side": 2}, "curve.inner_side"),
                      ({"car.h_carbody": float("nan")}, "car.h_carbody")):
        with pytest.raises(ParameterError, match=name.replace(".", r"\.")):
            model_from_parameters(bad, 1)
    with pytest.raises(ParameterError, match=r"F_left\[2\]"):
        tr.step(1e-4, [1.0, float("nan"), 1.0, 1.0], tr.F_static_right)


# ---------------------------------------------------------------- the docs' figures ----
@pytest.mark.parametrize("kmh, cant, row", [
    (50, 0.0, (0.4823, 63.47, 76.53, 6.295, 0.233, 3.426, 1.415)),
    (50, 0.075, (-0.0089, 70.20, 69.96, -0.116, -0.004, -0.063, -0.026)),
    (50, 0.120, (-0.3041, 74.17, 65.93, -3.969, -0.147, -2.160, -0.893)),
    (0, 0.075, (-0.4905, 76.55, 63.27, -6.402, -0.236, -3.484, -1.440)),
])
def test_metro_figures_of_the_docs(kmh, cant, row):
    from curvedrail.vehicle.two_sided import quasi_static_summary
    s = quasi_static_summary(one_car(Curve(R, kmh / 3.6, cant)))
    got = (s["a_nc"], s["Q_inner"][0] / 1e3, s["Q_outer"][0] / 1e3, s["dQ_rigid"] / 4e3,
           s["dQ_roll"] / 4e3, s["phi_carbody"] * 1e3, s["phi_bogie"] * 1e3)
    half_digit = (5e-5, 5e-3, 5e-3, 5e-4, 5e-4, 5e-4, 5e-4)      # half the table's last digit
    for x, ref, tol in zip(got, row, half_digit):
        assert abs(x - ref) <= tol * 1.0001


def test_force_driven_reciprocity_between_the_sides():
    # Maxwell-Betti: the displacement of wheel a after a force step at wheel b equals that of
    # wheel b after the same step at wheel a (symmetric M, K, C; checks the sides' input and
    # output maps, including the roll block's F_right - F_left)
    m = TwoSidedVehicleModel(TrainParams(cars=(metro_car("T"),)), curve=Curve(R, V, 0.0))

    def response(side, i, steps=200):
        it = TwoSidedForceDrivenIntegrator(m)
        z0 = np.r_[it.z_left, it.z_right]
        dF = np.zeros(8)
        dF[4 * side + i] = 1e3
        for _ in range(steps):
            it.step(1e-4, it.F_static_left + dF[:4], it.F_static_right + dF[4:])
        return np.r_[it.z_left, it.z_right] - z0
    a, b = response(0, 0), response(1, 2)                 # left wheel 1, right wheel 3
    assert a[4 + 2] == pytest.approx(b[0], rel=1e-9)      # observed 6e-13 (round-off)
    assert abs(a[4 + 2]) > 1e-8                           # a response worth comparing
    c = response(1, 0)                                    # right wheel 1
    assert a[4] == pytest.approx(c[0], rel=1e-9)


def test_force_driven_against_an_ode_solver_with_asymmetric_forces():
    from scipy.integrate import solve_ivp
    m = TwoSidedVehicleModel(TrainParams(cars=(metro_car("T"),)), curve=Curve(R, V, 0.0))
    it = TwoSidedForceDrivenIntegrator(m)
    FL = it.F_static_left + np.array([3e3, -1e3, 0.0, 2e3])
    FR = it.F_static_right + np.array([-2e3, 0.0, 4e3, 1e3])
    x0 = it.x.copy()
    for _ in range(500):                                  # 0.05 s, forces constant: ZOH exact
        it.step(1e-4, FL, FR)
    n, Minv = m.ndof, np.linalg.inv(m.M)
    r = m.f - m.B @ np.r_[FL, FR]

    def rhs(t, x):
        return np.r_[x[n:], Minv @ (r - m.K @ x[:n] - m.C @ x[n:])]
    sol = solve_ivp(rhs, (0, 0.05), x0, method="DOP853", rtol=1e-12, atol=1e-15)
    zl, zr = m.wheel_displacements(sol.y[:n, -1])
    d0l, d0r = m.wheel_displacements(x0[:n])
    span = np.abs(np.r_[zl - d0l, zr - d0r]).max()
    # expm vs DOP853 at rtol 1e-12: 1e-8 of the motion is ample (observed 2.6e-13)
    assert np.abs(np.r_[it.z_left - zl, it.z_right - zr]).max() < 1e-8 * span
    dphi = sol.y[m.roll_dofs, -1] - x0[m.roll_dofs]
    assert np.abs(dphi).max() > 1e-5                      # the forces rolled the car
    assert np.abs(it.x[m.roll_dofs] - sol.y[m.roll_dofs, -1]).max() < 1e-8 * np.abs(dphi).max()


def test_contact_coordinates_with_the_contact_integrator_against_dop853():
    # The car on the curve in contact coordinates (ContactCoordinates: each wheelset's z_w, phi_w
    # replaced by its two contact points' displacements, full mass matrix) stepped by the one-rail
    # ContactIntegrator (its full-mass path) over 20 ms on rigid rails, a 20 µm bump under left
    # wheel 2 ramped in over the first 1e-4 s. Reference: DOP853 (rtol 1e-10) of the assembled
    # model's M q'' + C q' + K q = f - B F(B^T q + r) in the original coordinates, with the
    # Hertz law written out. Tolerance 1e-4 of the motion from equilibrium: the integrator's hold
    # of the Hertz remainder (quadratic over each 1e-4 s substep; measured 1e-5). Start: both in
    # the static equilibrium, whose accelerations vanish to 1e-12.
    from scipy.integrate import solve_ivp

    from curvedrail.vehicle.contact import hertz_force
    from curvedrail.vehicle import ContactIntegrator, static_equilibrium
    from curvedrail.vehicle.two_sided import ContactCoordinates
    m = one_car(Curve(400.0, 13.8889, 0.0))
    cc = ContactCoordinates(m)
    q, F = static_equilibrium(cc.K, cc.f_gravity, cc.wheel_dofs, cc.G)
    assert np.allclose(F, cc.static_wheel_loads(), rtol=1e-9)
    veh = ContactIntegrator(cc.mass, cc.C, cc.K, cc.f_gravity, cc.wheel_dofs, cc.G, F, 1e-4)
    veh.x[:veh.n], veh.F = q, F.copy()
    assert np.abs(veh.accelerations()).max() < 1e-12
    nw = len(cc.wheel_dofs)
    r = np.zeros(nw)
    r[1] = 20e-6
    for k in range(200):
        veh.advance(1e-4, np.zeros(nw), np.zeros(nw), r if k else 0 * r, r)
    G2 = np.r_[m.G, m.G]

    def rhs(t, y):
        qq, vv = y[:m.ndof], y[m.ndof:]
        zl, zr = m.wheel_displacements(qq)
        Fc = hertz_force(np.r_[zl, zr] + r * min(t / 1e-4, 1.0), G2)
        return np.r_[vv, np.linalg.solve(m.M, m.f - m.C @ vv - m.K @ qq - m.B @ Fc)]
    q_eq = cc.q_of(q)
    sol = solve_ivp(rhs, (0.0, 0.02), np.r_[q_eq, np.zeros(m.ndof)], method="DOP853", rtol=1e-10, atol=1e-14)
    q_ref = sol.y[:m.ndof, -1]
    err = np.abs(cc.q_of(veh.x[:veh.n]) - q_ref).max() / np.abs(q_ref - q_eq).max()
    print(f"contact coordinates + ContactIntegrator against DOP853: {err:.2e} of the motion")
    assert err < 1e-4
