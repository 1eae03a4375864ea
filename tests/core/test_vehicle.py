"""Vehicle model and integrator, each checked against something independent of the code:
hand statics, hand-assembled eigenproblems, single-DOF decay, frequency-response solutions
and a general-purpose ODE solver."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from curvedrail._validate import ParameterError
from curvedrail.vehicle.contact import hertz_compression, hertz_stiffness
from curvedrail.vehicle import (CarParams, ContactIntegrator, TrainParams, VehicleIntegrator,
                                VehicleModel, metro_car, metro_train)

g = 9.81
G042 = 4.57e-8 * 0.42 ** -0.149          # Zhai's contact constant for the 0.42 m wheel


def one_car(car=None):
    return VehicleModel(TrainParams(cars=(car or metro_car("T"),)))


# ---------------------------------------------------------------- statics ---------------
def test_preset_reaches_the_paper_axle_load():
    train = metro_train()
    assert [c.kind for c in train.cars] == list("TMTMMT")
    for c in train.cars:
        # Table 2: axle load 140 kN; payload from 4*140e3/g - (35 + 2*4.6 + 4*1.42) t by hand
        assert c.axle_load_N(g) == pytest.approx(140e3, rel=1e-12)
        assert c.payload_mass_kg == pytest.approx(4 * 140e3 / g - 49880.0, rel=1e-12)


def test_static_wheel_loads_and_deflections_by_hand():
    m = VehicleModel(metro_train())
    q, F = m.static_equilibrium()
    # every wheel carries 70 kN (Table 2); solver tolerance 1e-14 m on delta -> ~1e-9 relative
    assert F == pytest.approx(np.full(24, 70e3), rel=1e-9)
    c = m.train.cars[0]
    mc = c.carbody_mass_kg + c.payload_mass_kg
    # per rail: carbody half on 2 secondary springs, bogie half on 2 primary springs
    sec = (mc / 4) * g / c.secondary_stiffness_N_m                       # 49.8 mm
    prim = (mc / 8 + c.bogie_mass_kg / 4) * g / c.primary_stiffness_N_m   # 25.7 mm
    hz = G042 * 70e3 ** (2 / 3)                                           # 88.3 um
    zc, zb, zw = q[0], q[2], q[6]
    assert zw == pytest.approx(hz, rel=1e-9)
    assert zb - zw == pytest.approx(prim, rel=1e-9)
    assert zc - zb == pytest.approx(sec, rel=1e-9)
    assert abs(q[1]) < 1e-15 and abs(q[3]) < 1e-15                        # symmetric: no pitch
    assert sec == pytest.approx(0.0498, abs=1e-4) and prim == pytest.approx(0.0257, abs=1e-4)


def test_unladen_wheel_load_by_hand():
    car = CarParams()                                  # Table 1 without payload
    q, F = one_car(car).static_equilibrium()
    # (35000/8 + 4600/4 + 1420/2) kg * g = 61.16 kN per wheel (statically determinate)
    assert F == pytest.approx(np.full(4, (35000 / 8 + 4600 / 4 + 1420 / 2) * g), rel=1e-9)


def test_static_on_deflected_rail_shifts_the_wheels():
    # a rail sagging by u = 2 mm under the front bogie only: wheel loads unchanged (the car is
    # statically determinate), the front wheels and bogie move down by u, the carbody centre
    # by u/2 and it pitches nose-down by u / (bogie centre distance), by hand.
    m = one_car()
    u = np.array([2e-3, 2e-3, 0.0, 0.0])
    q0, F0 = m.static_equilibrium()
    q, F = m.static_equilibrium(u_rail_m=u)
    assert F == pytest.approx(F0, rel=1e-9)
    assert q[6:] - q0[6:] == pytest.approx(u, abs=1e-12)
    assert q[0] - q0[0] == pytest.approx(1e-3, abs=1e-12)
    assert q[1] - q0[1] == pytest.approx(2e-3 / 12.6, abs=1e-12)


def test_started_at_equilibrium_there_is_no_transient():
    vi = VehicleIntegrator(VehicleModel(metro_train()))
    F0 = vi.F.copy()
    for _ in range(500):                                # 0.05 s on a rigid smooth rail
        vi.advance(1e-4, 0.0)
    # equilibrium residual only: 1e-14 m on delta * 1.2e9 N/m ~ 1e-5 N
    assert vi.F == pytest.approx(F0, abs=1e-3)
    assert np.abs(vi.carbody_accelerations()).max() < 1e-9


# ---------------------------------------------------------------- geometry --------------
def test_wheel_positions_from_car_length_and_bogie_centres():
    m = VehicleModel(metro_train())
    # hand: overhang (19 - 12.6)/2 = 3.2 m; wheels 2.1, 4.3, 14.7, 16.9 m behind each car front
    per_car = np.array([2.1, 4.3, 14.7, 16.9])
    expect = np.concatenate([per_car + 19.0 * k for k in range(6)]) - 2.1
    assert m.wheel_offsets_m == pytest.approx(expect, abs=1e-12)
    s = m.wheel_positions(500.0)
    assert s[0] == 500.0 and np.all(np.diff(s) < 0)     # wheel 1 in front, largest s
    assert s[3] - s[4] == pytest.approx(2 * 3.2 - 2.2)  # inter-car gap 4.2 m
    assert m.n_wheels == 24 and m.ndof == 60
    assert [m.dof_names[d] for d in m.wheel_dofs[:4]] == [f"car1.z_w{i}" for i in range(1, 5)]


# ---------------------------------------------------------------- eigenfrequencies ------
def _hand_rigid_track_car(c):
    """6-DOF car with the wheelsets held fixed, written from the free-body diagrams:
    q = [z_c, th_c, z_b1, th_b1, z_b2, th_b2], per rail (masses halved)."""
    ks, kp = c.secondary_stiffness_N_m, c.primary_stiffness_N_m
    l, a = c.bogie_centre_distance_m / 2, c.wheelbase_m / 2
    M = np.diag([(c.carbody_mass_kg + c.payload_mass_kg) / 2,
                 (c.carbody_pitch_inertia_kgm2 + c.payload_pitch_inertia_kgm2) / 2,
                 c.bogie_mass_kg / 2, c.bogie_pitch_inertia_kgm2 / 2,
                 c.bogie_mass_kg / 2, c.bogie_pitch_inertia_kgm2 / 2])
    K = np.array([
        [2 * ks, 0, -ks, 0, -ks, 0],
        [0, 2 * ks * l * l, -ks * l, 0, ks * l, 0],
        [-ks, -ks * l, ks + 2 * kp, 0, 0, 0],
        [0, 0, 0, 2 * kp * a * a, 0, 0],
        [-ks, ks * l, 0, 0, ks + 2 * kp, 0],
        [0, 0, 0, 0, 0, 2 * kp * a * a]])
    return M, K


def _two_dof_freqs(m1, m2, k11, k12, k22):
    """Closed-form frequencies (Hz) of a 2-DOF system by the quadratic formula."""
    a = m1 * m2
    b = -(k11 * m2 + k22 * m1)
    cc = k11 * k22 - k12 ** 2
    disc = math.sqrt(b * b - 4 * a * cc)
    return sorted(math.sqrt(x) / (2 * math.pi) for x in ((-b - disc) / (2 * a), (-b + disc) / (2 * a)))


def test_rigid_track_frequencies_against_hand_models():
    c = metro_car("T")
    f_code = np.sort(one_car(c).rigid_track_frequencies()[0])
    M, K = _hand_rigid_track_car(c)
    w2 = np.linalg.eigvals(np.linalg.solve(M, K)).real
    f_hand = np.sort(np.sqrt(w2) / (2 * np.pi))
    assert f_code == pytest.approx(f_hand, rel=1e-9)           # two assemblies, rounding only

    ks, kp = c.secondary_stiffness_N_m, c.primary_stiffness_N_m
    l, a = c.bogie_centre_distance_m / 2, c.wheelbase_m / 2
    mc, jc = M[0, 0], M[1, 1]
    mb, jb = M[2, 2], M[3, 3]
    # exact decoupled closed forms (symmetry): bounce = carbody + in-phase bogies,
    # pitch = carbody pitch + anti-phase bogies, bogie pitch alone
    fb_c, fb_b = _two_dof_freqs(mc, 2 * mb, 2 * ks, -2 * ks, 2 * (ks + 2 * kp))
    fp_c, fp_b = _two_dof_freqs(jc, 2 * mb, 2 * ks * l * l, -2 * ks * l, 2 * (ks + 2 * kp))
    f_bp = math.sqrt(2 * kp * a * a / jb) / (2 * math.pi)
    expect = sorted([fb_c, fb_b, fp_c, fp_b, f_bp, f_bp])
    assert f_code == pytest.approx(expect, rel=1e-9)
    # the suspension reading gives typical metro values (carbody 1-2 Hz, bogie 5-10 Hz)
    assert 1.0 < fp_c < fb_c < 2.0 and 5.0 < f_bp < fb_b < 10.0


# ---------------------------------------------------------------- free decay ------------
def _peaks(z, dt):
    i = np.flatnonzero((z[1:-1] > z[:-2]) & (z[1:-1] >= z[2:]) & (z[1:-1] > 0)) + 1
    a, b, c = z[i - 1], z[i], z[i + 1]
    d = 0.5 * (a - c) / (a - 2 * b + c)                 # parabolic refinement of the peak
    return (i + d) * dt, b - 0.25 * (a - c) * d


def test_wheelset_free_decay_on_hertz_contact():
    # SDOF limit: the half wheelset on (Hertz k0 + primary k_p) with primary damping c_p,
    # the bogie (~9 Hz) acting as a fixed frame at ~206 Hz.
    vi = VehicleIntegrator(one_car())
    q0 = vi.q
    x = vi.x.copy()
    x[6] += 1e-7                                          # 0.1 um: linear regime
    vi.x = x
    dt = 2e-5
    z = np.array([(vi.advance(dt, 0.0), vi.x[6] - q0[6])[1] for _ in range(4000)])
    t, pk = _peaks(z, dt)
    ld = math.log(pk[0] / pk[10]) / 10
    zeta = ld / math.sqrt(4 * math.pi ** 2 + ld ** 2)
    c = metro_car("T")
    k0, mw = hertz_stiffness(70e3, G042), c.wheelset_mass_kg / 2
    zeta_sdof = c.primary_damping_Ns_m / (2 * math.sqrt((k0 + c.primary_stiffness_N_m) * mw))
    fd_sdof = math.sqrt((k0 + c.primary_stiffness_N_m) / mw) / (2 * math.pi) * math.sqrt(1 - zeta_sdof ** 2)
    # tolerances: the bogie is not quite fixed (mass ratio / frequency ratio ~ 1e-3) and the
    # Hertz non-linearity at 0.1 um adds ~1e-3; 2 % on zeta, 0.2 % on the frequency
    assert zeta == pytest.approx(zeta_sdof, rel=0.02)
    assert 10 / (t[10] - t[0]) == pytest.approx(fd_sdof, rel=2e-3)


def test_carbody_free_decay_single_dof_limit():
    # stiff primary (1000x) and light secondary damping make carbody bounce a SDOF:
    # m = m_c/2 on 2 k_s with 2 c_s (per rail)
    car = dataclasses.replace(metro_car("T"), primary_stiffness_N_m=2.45e9,
                              secondary_damping_Ns_m=20e3, primary_damping_Ns_m=0.0)
    vi = VehicleIntegrator(one_car(car))
    q0 = vi.q
    x = vi.x.copy()
    x[0] += 1e-3
    vi.x = x
    dt = 2e-3                                             # 20 substeps of 1e-4 s per call
    z = np.array([(vi.advance(dt, 0.0), vi.x[0] - q0[0])[1] for _ in range(1200)])
    t, pk = _peaks(z, dt)
    ld = math.log(pk[0] / pk[3]) / 3
    zeta = ld / math.sqrt(4 * math.pi ** 2 + ld ** 2)
    mc = (car.carbody_mass_kg + car.payload_mass_kg) / 2
    zeta_sdof = 2 * car.secondary_damping_Ns_m / (2 * math.sqrt(2 * car.secondary_stiffness_N_m * mc))
    # residual flexibility of primary + Hertz in series (~1e-3) and peak interpolation: 1 %
    assert zeta == pytest.approx(zeta_sdof, rel=0.01)


# ---------------------------------------------------------------- sinusoidal roughness --
MW, KP, CP = 710.0, 2.45e6, 24e3                          # half wheelset, one axle box


def single_wheel():
    """One half wheelset on its primary suspension (to a fixed bogie) and Hertz contact on a
    rigid rail; the static force is 70 kN."""
    d_s = hertz_compression(70e3, G042)
    f = 70e3 + KP * d_s
    ci = ContactIntegrator([MW], [[CP]], [[KP]], [f], [0], G042, [70e3])
    ci.x[0] = d_s
    ci.F[:] = 70e3
    return ci, f, d_s


@pytest.mark.parametrize("freq", [50.0, 200.0, 1000.0])
def test_small_sinusoidal_roughness_matches_linear_solution(freq):
    ci, f, d_s = single_wheel()
    a, w, h = 1e-7, 2 * math.pi * freq, 2e-5
    n = int(0.5 / h)
    r = a * np.sin(w * h * np.arange(n + 1))
    F = np.array([ci.advance(h, 0.0, None, r[i], r[i + 1])[0] for i in range(n)])
    t = h * np.arange(1, n + 1)
    sel = t > 0.3                      # transient decays as exp(-zeta w0 t): e^-5 by 0.3 s
    A = np.c_[np.sin(w * t[sel]), np.cos(w * t[sel]), np.ones(sel.sum())]
    co = np.linalg.lstsq(A, F[sel], rcond=None)[0]
    amp = math.hypot(co[0], co[1])
    k0 = hertz_stiffness(70e3, G042)
    Z = -k0 / (k0 + KP + 1j * w * CP - MW * w ** 2)        # wheel receptance x contact stiffness
    amp_lin = abs(k0 * (1 + Z)) * a
    # 0.5 %: Hertz non-linearity at resonance (wheel amplitude 1.5 um on 88 um) ~5e-4,
    # linear interpolation of the roughness over h (w h)^2/12 < 2e-4, residual transient
    assert amp == pytest.approx(amp_lin, rel=5e-3)


def test_large_roughness_loses_contact_and_agrees_with_ode_solver():
    ci, f, d_s = single_wheel()
    freq, a, h = 600.0, 30e-6, 1e-3                       # communication step 1 ms
    n = 60
    ts = h * np.arange(n + 1)
    r = a * np.sin(2 * math.pi * freq * ts)
    z, F, lost = [], [], []
    for i in range(n):
        ci.advance(h, 0.0, None, r[i], r[i + 1])
        z.append(ci.x[0]); F.append(ci.F[0]); lost.append(ci.contact_lost_in_step[0])
    z, F = np.array(z), np.array(F)
    assert sum(lost) >= 3 and F.min() >= 0.0

    def rhs(t, y):                                        # same piecewise-linear roughness
        d = y[0] + np.interp(t, ts, r)
        return [y[1], (f - KP * y[0] - CP * y[1] - (max(d, 0.0) / G042) ** 1.5) / MW]

    ref = solve_ivp(rhs, (0, ts[-1]), [d_s, 0.0], method="DOP853", rtol=1e-12, atol=1e-15,
                    t_eval=ts[1:], max_step=5e-6)
    # measured error of the default h_max = 1e-4 s on this case: 6.5e-4 of the range
    # (third-order hold of the Hertz remainder); 0.5 % leaves margin for other platforms
    assert np.abs(z - ref.y[0]).max() < 5e-3 * np.ptp(ref.y[0])
    # contact is lost exactly where the reference wheel leaves the rail (delta < 0)
    d_ref = ref.y[0] + r[1:]
    assert np.all(np.array(ci.contact_lost) == (d_ref[-1] < 0))


def test_state_save_restore_reproduces_the_run():
    vi = VehicleIntegrator(one_car())
    rng = np.random.default_rng(3)
    rr = rng.normal(0, 5e-6, (40, 4))
    for i in range(10):
        vi.advance(1e-4, 0.0, None, rr[i], rr[i + 1])
    st = vi.get_state()
    run1 = [vi.advance(1e-4, 0.0, None, rr[i], rr[i + 1]).copy() for i in range(10, 39)]
    vi.set_state(st)
    st["x"][:] = 0.0                                      # set_state must have copied
    run2 = [vi.advance(1e-4, 0.0, None, rr[i], rr[i + 1]).copy() for i in range(10, 39)]
    assert np.array_equal(np.array(run1), np.array(run2))


# ---------------------------------------------------------------- parameters ------------
@pytest.mark.parametrize("kw,name", [
    ({"bogie_mass_kg": -4600.0}, "bogie_mass_kg"),
    ({"primary_stiffness_N_m": 0.0}, "primary_stiffness_N_m"),
    ({"secondary_damping_Ns_m": -1.0}, "secondary_damping_Ns_m"),
    ({"carbody_mass_kg": float("inf")}, "carbody_mass_kg"),
    ({"wheelbase_m": 13.0}, "wheelbase_m"),
    ({"bogie_centre_distance_m": 18.0}, "bogie_centre_distance_m"),
])
def test_bad_car_parameters_name_the_parameter(kw, name):
    with pytest.raises(ParameterError, match=name):
        CarParams(**kw)


def test_bad_train_parameters():
    with pytest.raises(ParameterError, match="cars"):
        TrainParams(cars=())
    with pytest.raises(ParameterError, match="gravity_m_s2"):
        TrainParams(gravity_m_s2=-9.81)
    with pytest.raises(ParameterError, match="axle_load_N"):
        metro_car("T", axle_load_N=50e3)                  # below the unladen 122 kN
    with pytest.raises(ParameterError, match="h_max"):
        VehicleIntegrator(one_car(), h_max=0.0)


def test_contact_with_rail_interface_model_equals_secant_solution():
    # TrainModel.step_interface solves the vehicle with the rail's interface model
    # u(t + h) = u_free + C F_mean inside the contact Newton iteration. Reference (a second
    # method, written here): secant iterations on u(t + h), each a full vehicle step restarted
    # from the state at t. Rail: compliance 1e-9 m/N under every wheel (the order of the metro
    # rail's over one 1e-4 s step) and a free displacement swinging 40 µm at 90 Hz, rough wheels.
    # Both converge far below the tolerance: secant to 1e-11 m in u (k_H 1.2e9 N/m -> 0.012 N);
    # forces agree within 0.1 N of 70 kN.
    from curvedrail.models.train_model import TrainModel, train_defaults

    p = train_defaults()
    p.update({"roughness.type": 1, "roughness.seed": 3})
    fast, ref = TrainModel(p, 1), TrainModel(p, 1)
    n, h, C = fast.n_wheels, 1e-4, np.full(4, 1e-9)
    u_a = u_b = np.zeros(n)
    fast.initialize(0.0)
    ref.initialize(0.0)
    F_a, F_b = [], []
    for k in range(300):
        uf = 40e-6 * np.sin(2 * np.pi * 90.0 * (k + 1) * h + np.arange(n))
        F_a.append(fast.step_interface(h, u_a, uf, C).copy())
        u_a = uf + C * fast.F_mean
        start = ref.get_state()

        def g(u1):
            ref.set_state(start)
            ref.step(h, u_b, u_rail_end=u1)
            return u1 - uf - C * ref.F_mean

        x0 = uf + C * ref.F_mean
        x1 = x0 + 1e-7
        g0 = g(x0)
        for _ in range(30):
            g1 = g(x1)
            if np.all(np.abs(g1) < 1e-11):
                break
            x0, g0, x1 = x1, g1, x1 - g1 * (x1 - x0) / np.where(g1 != g0, g1 - g0, 1.0)
        F_b.append(ref.F.copy())
        u_b = x1
    F_a, F_b = np.array(F_a), np.array(F_b)
    assert np.ptp(F_b) > 1e3                    # the rail and the roughness do move the forces
    assert np.abs(F_a - F_b).max() < 0.1


def test_compiled_substep_with_rail_equals_the_numpy_code():
    # ContactIntegrator.substep_with_rail runs a numba kernel (curvedrail.kernels.vehicle) when numba
    # is installed. Reference: the numpy implementation of the same algorithm
    # (_substep_with_rail_numpy), on the six-car train with rough wheels and a rail swinging
    # 40 µm at 90 Hz. Only the order of the sums differs, so states agree to round-off: the
    # forces within 1e-6 N of 70 kN (1e-11 relative; measured 6e-9 N) over 400 steps, and the
    # Newton iterations exactly.
    pytest.importorskip("numba")
    from curvedrail import kernels
    from curvedrail.models.train_model import TrainModel, train_defaults

    assert kernels.load("vehicle") is not None, kernels.reason_unavailable
    p = train_defaults()
    p.update({"roughness.type": 1, "roughness.seed": 3})
    jit, ref = TrainModel(p, 6), TrainModel(p, 6)
    jit.initialize(1e-3)
    ref.initialize(1e-3)
    ref.integrator.use_jit = False
    jit.integrator._substep_with_rail_numpy = None   # the kernel must do every substep
    n, h = jit.n_wheels, 1e-4
    C = np.full(n, 2e-10)
    u_a = u_b = np.full(n, 1e-3 + 2e-10 * 7e4)
    F_a, F_b = [], []
    for k in range(400):
        uf = 1e-3 + 40e-6 * np.sin(2 * np.pi * 90.0 * (k + 1) * h + np.arange(n))
        F_a.append(jit.step_interface(h, u_a, uf, C).copy())
        F_b.append(ref.step_interface(h, u_b, uf, C).copy())
        u_a, u_b = uf + C * jit.F_mean, uf + C * ref.F_mean
    F_a, F_b = np.array(F_a), np.array(F_b)
    assert np.ptp(F_b) > 1e3                    # the rail and the roughness do move the forces
    assert np.abs(F_a - F_b).max() < 1e-6
    assert jit.integrator.newton_iterations == ref.integrator.newton_iterations > 0
    np.testing.assert_allclose(jit.integrator.x, ref.integrator.x, rtol=0, atol=1e-12 * np.abs(ref.integrator.x).max())


def test_block_layout_holds_every_nonzero_one_block_per_car():
    # The compiled kernel multiplies only the blocks found by vehicle.integrators._blocks (the connected
    # parts of the discretisation). Reference: the dense matrices themselves. For the six-car
    # train: six blocks of 20 states and 4 wheels (the cars couple only through the rail), and
    # the blocks put back together give big, Gg1 and the wheel rows exactly (no nonzero lost).
    from curvedrail.models.train_model import TrainModel, train_defaults
    from curvedrail.vehicle.integrators import _blocks

    tm_ = TrainModel(train_defaults(), 6)
    tm_.initialize(1e-3)
    itg = tm_.integrator
    big, c, Gg1, D, dD = itg._disc(1e-4)
    itg._prepare_rail_rows(big, c, Gg1, D, dD)
    Be, Bt, Mk = itg._rail_rows[3], itg._rail_rows[4], itg._rail_rows[7]
    rows, nr, whl, nwb, cols, nc, Bb, Gb, BWb, WW = _blocks(big, Gg1, itg.wheel_dofs, itg.n, [Be, Bt, D, Mk])
    assert len(rows) == 6 and set(nr) == {20} and set(nwb) == {4} and set(nc) == {36}
    B2, G2, W2 = np.zeros_like(big), np.zeros_like(Gg1), np.zeros((itg.nw, big.shape[1]))
    M2 = [np.zeros_like(Be) for _ in range(4)]
    for b in range(len(rows)):
        R, W, C = rows[b, :nr[b]], whl[b, :nwb[b]], cols[b, :nc[b]]
        B2[np.ix_(R, C)] = Bb[b, :nr[b], :nc[b]]
        G2[np.ix_(R, W)] = Gb[b, :nr[b], :nwb[b]]
        W2[np.ix_(W, C)] = BWb[b, :nwb[b], :nc[b]]
        for q in range(4):
            M2[q][np.ix_(W, W)] = WW[q, b, :nwb[b], :nwb[b]]
    assert np.array_equal(B2, big) and np.array_equal(G2, Gg1) and np.array_equal(W2, big[itg.wheel_dofs])
    assert all(np.array_equal(a, b) for a, b in zip(M2, (Be, Bt, D, Mk)))


def test_substeps_in_one_kernel_call_equal_the_substep_loop():
    # TrainModel.step_substeps runs the K substeps of a communication step in one call of the
    # compiled kernel (_jit_vehicle.substeps_with_rail). Reference: the same steps one substep at
    # a time through step_interface (the fallback loop, taken when the kernel is off), on the
    # six-car train with rough wheels against a substep model whose free displacement swings
    # 40 µm at 90 Hz and whose lag kernels couple the substeps (G[m, j] = 2e-10 * 0.7^(m - j)).
    # Same arithmetic per substep, in another order: forces within 1e-6 N of 70 kN, states to
    # round-off, the same Newton iterations. Also: the substeps' mean forces average to F_mean.
    pytest.importorskip("numba")
    from curvedrail.models.train_model import TrainModel, train_defaults

    p = train_defaults()
    p.update({"roughness.type": 1, "roughness.seed": 3})
    jit, ref = TrainModel(p, 6), TrainModel(p, 6)
    jit.initialize(1e-3)
    ref.initialize(1e-3)
    ref.integrator.use_jit = False                 # no kernel: the loop of step_interface
    from curvedrail import kernels

    assert kernels.load("vehicle") is not None, kernels.reason_unavailable
    done_by_kernel = []
    compiled = jit.integrator.substeps_with_rail
    jit.integrator.substeps_with_rail = lambda *a: done_by_kernel.append(compiled(*a)) or done_by_kernel[-1]
    n, K, dt = jit.n_wheels, 5, 1e-4
    Cp = np.array([[2e-10 * 0.7 ** (m - j) for m in range(K) for j in range(m + 1)]] * n)
    u_a = u_b = np.full(n, 1e-3 + 2e-10 * 7e4)
    F_a, F_b = [], []
    for step in range(80):
        t = (step * K + 1 + np.arange(K)) * dt
        uf = 1e-3 + 40e-6 * np.sin(2 * np.pi * 90.0 * t[None, :] + np.arange(n)[:, None])   # (n, K)
        Fa, Fb = jit.step_substeps(K * dt, u_a, uf, Cp), ref.step_substeps(K * dt, u_b, uf, Cp)
        np.testing.assert_allclose(Fa.mean(axis=1), jit.F_mean, rtol=1e-14)
        G_last = Cp[:, K * (K - 1) // 2:]
        u_a, u_b = uf[:, -1] + (G_last * Fa).sum(axis=1), uf[:, -1] + (G_last * Fb).sum(axis=1)
        F_a.append(Fa)
        F_b.append(Fb)
    F_a, F_b = np.array(F_a), np.array(F_b)
    assert np.ptp(F_b) > 1e3
    assert np.abs(F_a - F_b).max() < 1e-6
    assert jit.integrator.newton_iterations == ref.integrator.newton_iterations > 0
    np.testing.assert_allclose(jit.integrator.x, ref.integrator.x, rtol=0, atol=1e-12 * np.abs(ref.integrator.x).max())
    assert done_by_kernel == [K] * 80        # every step's K substeps in the compiled kernel


def test_car_accelerations_equal_the_full_evaluation():
    # TrainModel.car_accelerations evaluates only the carbody and bogie rows of
    # (f - K q - C v)/m. Reference: ContactIntegrator.accelerations (every DOF, with the contact
    # forces) picked at the carbody and bogie DOFs, on a rough-wheel run of two cars. Same
    # equations, sums in another order: equal within 1e-9 of the largest value.
    from curvedrail.models.train_model import TrainModel, train_defaults

    p = train_defaults()
    p.update({"roughness.type": 1, "roughness.seed": 2})
    m = TrainModel(p, 2)
    m.initialize(0.0)
    for _ in range(200):
        m.step(1e-4, np.zeros(m.n_wheels))
    itg = m.integrator
    full = itg.accelerations()
    ref = np.hstack([full[itg._cb].reshape(-1, 2), full[itg._bg].reshape(-1, 4)])
    got = m.car_accelerations()
    assert got.shape == (2, 6) and np.abs(ref).max() > 1e-3     # the roughness does shake the bodies
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
