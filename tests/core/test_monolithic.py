"""Verification of curvedrail.models.monolithic (vehicle + rail integrated together, implicit contact).

References: the static point receptance of the periodic track (frequency-domain Floquet solver, a
different method from the time-domain Green's functions) and Hertz's law in closed form for a
single wheel under a constant load; the vehicle core on a rigid rail (VehicleIntegrator with
u_rail = 0, no Green's functions) as the stiff-pad limit; the momentum balance of the vehicle
(impulse given to the rail = impulse taken from the vehicle); exact state save/restore;
self-convergence in dt (the finest step as reference).
"""
from types import SimpleNamespace

import numpy as np

from curvedrail import DirectFixation, PeriodicTrack, metro_direct_fixation
from curvedrail.vehicle import roughness as rg
from curvedrail.vehicle.contact import contact_constant, hertz_compression
from curvedrail.greens import compute_greens, greens_table
from curvedrail.models.monolithic import MonolithicSolver
from curvedrail.vehicle import TrainParams, VehicleIntegrator, VehicleModel, metro_car

TRACK = metro_direct_fixation(400.0)
D = TRACK.spacing
V50 = 50.0 / 3.6
ONE_CAR = VehicleModel(TrainParams(cars=(metro_car("T"),)))


def _short_wave_profile(seed=1, lam_min=0.025):
    """ISO 3095 limit roughness, bands with centre wavelength >= lam_min (m), 40 m periodic."""
    sp = rg.spectrum("iso3095_2013")
    keep = [i for i, n in enumerate(sp.bands) if rg.band_centre(n) >= lam_min]
    sp = rg.BandSpectrum(tuple(sp.bands[i] for i in keep), tuple(sp.levels_dB[i] for i in keep))
    s, r = rg.generate_band_profile(sp, 40.0, 0.001, np.random.default_rng(seed))
    return rg.RoughnessProfile(s - 20.0, r, outside="periodic")


def test_single_wheel_constant_load_static_deflection():
    # One wheel (mass 710 kg, no suspension) pressed by a constant 70 kN at 5 m/s over the metro
    # track. Kernels as in test_greens' sleeper-passing test (dt = 5e-4 s, f_max = 3 kHz: mean
    # deflection error of the table -0.17 %, its Nyquist truncation). Checks:
    # * rail deflection under the wheel, averaged over the bays crossed, within 0.3 % of
    #   P * Re H0(s, s) (static point receptance at 1 mHz, averaged over the same positions):
    #   the table's truncation; the wheel's inertia adds F variations of m (2 pi 8 Hz)^2 * 7 um
    #   ~ 20 N (3e-4 of P) at the sleeper-passing frequency 8 Hz;
    # * contact force within 2e-3 of P at every step: the inertia bound above, plus the kink of
    #   the deflection under the wheel where it crosses a support (Timoshenko shear and the support
    #   reaction, docs/kinks.md), whose velocity jump the wheel follows through the Hertz spring:
    #   with the kernels at every lattice point 1.40e-3 at the crossing, with the default table
    #   (refined at the support) 1.56e-3; a table with only 16 positions per bay rounded the kink
    #   off (9.7e-4, within the former bound of 1e-3);
    # * compression z_w - u = G P^(2/3) (Hertz, closed form) within 1.4e-3 relative
    #   (F = P (1 +- 2e-3) -> delta within (2/3) 2e-3; measured 1.04e-3).
    P, m_w = 70e3, 710.0
    G = float(contact_constant(0.42))
    wheel = SimpleNamespace(mass=np.array([m_w]), C=np.zeros((1, 1)), K=np.zeros((1, 1)),
                            f_gravity=np.array([P]), wheel_dofs=np.array([0]), G=np.array([G]),
                            wheel_offsets_m=np.array([0.0]), static_wheel_loads=lambda: np.array([P]))
    V = 5.0
    g = compute_greens(TRACK, V, [0.0], 5e-4, f_max=3000.0)
    sol = MonolithicSolver(wheel, g)
    out = sol.run(3 * g.M)                        # three bays
    u, F, z = out["u_rail_m"][:, 0], out["F_N"][:, 0], out["z_wheel_m"][:, 0]
    s = sol.s0[0] + V * out["t_s"]
    ps = PeriodicTrack(TRACK, [1e-3])
    H0 = np.array([ps.receptance([x], x)[0, 0].real for x in s[:g.M]])   # one bay, repeats
    H0 = np.tile(H0, 3)
    assert abs(u.mean() / (P * H0.mean()) - 1) < 3e-3
    assert np.max(np.abs(F / P - 1)) < 2e-3
    assert np.max(np.abs((z - u) / hertz_compression(P, G) - 1)) < 1.4e-3
    assert not out["contact_lost"].any()


def _stiff_track(factor):
    return TRACK.with_(support=DirectFixation(TRACK.support.pad.scaled(factor), TRACK.support.pad_width))


def test_rigid_rail_limit_reproduces_vehicle_core():
    # Pads 1000x stiffer (and 1000x the damping) against the vehicle core on a rigid rail
    # (VehicleIntegrator, u_rail = 0), one car at 50 km/h over long-wave roughness (FRA class
    # 6, wavelengths 1-20 m, 1.3 mm rms, ramped in over 3 m so that both start at rest) that
    # drives the carbody and bogie modes (1-10 Hz). A rail on stiff *discrete* supports is not
    # a rigid rail: the deflection under the wheel swings between 0.23 and 1.24 nm/N over a bay
    # (static receptance at the support and at mid-span), a 22 Hz parametric excitation that
    # alone gives 1.2 kN rms of dynamic force. It is removed by subtracting the run on the
    # smooth rail: F(rough) - F(smooth) vs F_rigid - F_static. Measured (0.4 s): rms difference
    # / rms = 3.0e-2 for k x 1000 (what remains: the Hertz non-linearity couples the parametric and
    # roughness responses, and the rail compliance, ~0.7 nm/N, is of the order of Hertz's
    # 0.84 nm/N), 0.123 for the nominal pad. Asserted: < 6e-2, and the nominal track differs
    # at least 3x more (the limit is approached).
    s, r = rg.generate_fra_profile(6, 200.0, 0.01, np.random.default_rng(3), 1.0, 20.0)
    base = rg.RoughnessProfile(s - 100.0, r, outside="periodic")
    s0 = ONE_CAR.wheel_positions(0.0)

    def prof(x):
        w = np.clip((x - s0[0] - 1.0) / 3.0, 0.0, 1.0)
        return np.sin(0.5 * np.pi * w) ** 2 * (base(x) - base(s0[0] + 1.0))

    n_steps = 4000                                         # 0.4 s at dt = 1e-4 s
    errs = {}
    for factor in (1.0, 1000.0):
        tr = _stiff_track(factor)
        g = greens_table(tr, V50, s0, 1e-4, memory_s=0.1)   # Nyquist 5 kHz > pad resonance 1.7 kHz
        smooth = MonolithicSolver(ONE_CAR, g).run(n_steps)["F_N"]
        sol = MonolithicSolver(ONE_CAR, g, roughness=prof)
        dF = sol.run(n_steps)["F_N"] - smooth
        rig = VehicleIntegrator(ONE_CAR, 0.0, prof(s0), h_max=sol.vehicle.h_max)
        Fr = np.array([rig.advance(g.dt, 0.0, 0.0, prof(sol.wheel_positions(k * g.dt)),
                                   prof(sol.wheel_positions((k + 1) * g.dt))).copy()
                       for k in range(n_steps)])
        dFr = Fr - sol.F_static
        errs[factor] = np.sqrt(np.mean((dF - dFr) ** 2)) / np.sqrt(np.mean(dFr ** 2))
    print(errs)
    assert errs[1000.0] < 6e-2
    assert errs[1.0] > 3 * errs[1000.0]


def test_impulse_balance_and_state_restore():
    # Momentum of the vehicle: sum(m v)(T) = T sum(f_g) - (impulse of the contact forces on the
    # vehicle). The rail received sum_k dt F_rail,k (trapezoidal means). The two impulses
    # differ only by the quadrature of F over each step (O(dt^2) relative): asserted within 1e-5
    # of the static impulse T sum(F_static) (measured -4.6e-7). Then: save the state, run on,
    # restore, rerun: bit-identical.
    prof = _short_wave_profile()
    g = greens_table(TRACK, V50, ONE_CAR.wheel_positions(0.0), D / (V50 * 224), memory_s=0.1)
    sol = MonolithicSolver(ONE_CAR, g, roughness=prof)
    n = 1000
    out = sol.run(n)
    T = n * g.dt
    veh = sol.vehicle
    bounce = [i for i, nm in enumerate(ONE_CAR.dof_names) if ".th" not in nm]   # not pitch
    p = veh.mass[bounce] @ veh.x[veh.n:][bounce]   # kg m/s, down
    imp_vehicle = T * veh.f[bounce].sum() - p              # N s taken from the vehicle by the contacts
    imp_rail = g.dt * out["F_rail_N"].sum()
    ref = T * sol.F_static.sum()
    print((imp_vehicle - imp_rail) / ref)
    assert abs(imp_vehicle - imp_rail) < 1e-5 * ref
    assert np.std(out["F_N"]) > 100.0              # there is a dynamic force to balance
    st = sol.get_state()
    a = sol.run(200)
    sol.set_state(st)
    b = sol.run(200)
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_convergence_with_time_step():
    # One car, 50 km/h, ISO 3095 limit roughness (bands >= 25 mm, i.e. up to 560 Hz), 0.161 s.
    # Lattices M = 112 * 2^j steps per bay (dt = 4.02e-4, 2.01e-4, 1.00e-4, 5.02e-5 s), so
    # that the coarse times are a subset of the fine ones. Error: rms over wheels and the
    # coarse times of F(dt) - F(5.02e-5 s). Measured: 147, 35.2, 11.9 N against an rms dynamic
    # force of 825 N (17.8 %, 4.3 %, 1.4 %); the ratios 4.2 and 3.0 are those of a
    # second-order scheme with the first-order Nyquist truncation of the kernels mixed in.
    # Asserted: monotone, error(1e-4) < 3 % of the dynamic rms, error(4e-4)/error(1e-4) > 8
    # (overall order > 1.5).
    prof = _short_wave_profile()
    Ms = (112, 224, 448, 896)
    F = {}
    for M in Ms:
        g = greens_table(TRACK, V50, ONE_CAR.wheel_positions(0.0), D / (V50 * M), memory_s=0.1)
        assert g.M == M
        sol = MonolithicSolver(ONE_CAR, g, roughness=prof)
        F[M] = sol.run(400 * M // 112)["F_N"]
    ref = F[896]
    dyn = np.sqrt(np.mean((ref - sol.F_static) ** 2))
    err = {M: np.sqrt(np.mean((F[M] - ref[896 // M - 1::896 // M]) ** 2)) for M in Ms[:-1]}
    print("rms error (N):", err, "dynamic rms (N):", dyn)
    assert err[112] > err[224] > err[448]
    assert err[448] < 0.03 * dyn
    assert err[112] / err[448] > 8.0
