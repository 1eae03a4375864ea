"""Fidelity of the rail FMU's engine against the exact moving-load solution (issue 16).

Engine: curvedrail.models.track_model.TrackUnderTrain (what CurvedRailTrack.fmu steps): the Green's
kernels under the wheels and the observer at the accelerometer, driven with constant forces equal
to static wheel loads, on the metro track at the FMU's defaults (R = 400 m, 50 km/h, dt = 1e-4 s,
tol = 1e-3, rail loss factor 0.02 at 1 kHz, kernels at 16 positions per bay and every lattice
position within 4.8 ms of the support, observation kernels d/32 apart with their kinks).
Reference: curvedrail.track.moving.moving_load_response, a different method (Floquet cell sum in closed
form, inverse FFT at a fixed receiver; no lattice, no kernels, no interpolation). Its displacement
is sampled at the engine's output times and passed through the same second difference that
defines obs.a (u_n - 2 u_{n-1} + u_{n-2})/dt^2: the comparison is of the displacement samples,
which is what the engine computes; obs.a of both is the acceleration seen through that difference
(sinc^2(f dt): -1.8 dB at 2.5 kHz against the true acceleration, the same on both sides).
Reference bandwidth: the periodic-track solution to f_max = 10 kHz and the free rail's shear waves
in closed form above it to 200 kHz (moving_load_response's f_tail). The shear kink makes the
acceleration spectrum flat (the impulse V F/(k_s G A) at each crossing), so the displacement's
content above 10 kHz reaches the bands through the sampling's images: without it the exact 2 and
2.5 kHz bands read 0.42 and 0.64 dB low. The periodic-track solution itself is not usable above
about 12 kHz (its spectrum rises by 20 dB by 18 kHz, measured); the closed form is its asymptote
(test_free_rail_shear_waves_are_the_periodic_track_s_asymptote).

Windows (linear averages, as the demo's pass-by): from the front wheel 10 m before the observation
point to the last wheel 10 m after. One wheel, and one car (4 wheels; the train is the same
superposition of single wheels with more of them, and its reference over the 10 s pass-by costs
minutes); bands narrower than the window's frequency resolution are undefined and not compared
(the lowest compared band is 3 Hz for one wheel, 2 Hz for the car).
"""
import numpy as np
import pytest

from curvedrail.track.moving import moving_load_response
from curvedrail.models.track_model import TrackUnderTrain, rail_defaults

V = 50.0 / 3.6
X_OBS = 0.3125                     # mid-span, as the metro case
F_STATIC = 70e3                    # N, half the 140 kN axle load
CAR = np.array([0.0, 2.2, 12.6, 14.8])   # wheel offsets behind the front wheel (m), one metro car
F_REF_MAX = 10000.0
F_TAIL = 2e5


def _bands(x, dt):
    from railcosim.output.spectra import band_levels, third_octave_bands

    return band_levels(x, 1.0 / dt, third_octave_bands(1.0, 2500.0))


def _spread(offsets, F, patch):
    """The loads F at ``offsets`` spread over a contact patch of length ``patch`` (m): 48 point
    loads per wheel at the nodes of the Gauss–Chebyshev rule of the second kind, the semi-ellipse
    p(ξ) ∝ √(1 − (ξ/b)²)'s own quadrature (exact for polynomials of degree 95 in ξ), offsets
    shifted by b so that the first load is the front wheel's patch edge."""
    if patch == 0.0:
        return list(zip(offsets, F))
    b, j = 0.5 * patch, np.arange(1, 49)
    xi, w = b * np.cos(j * np.pi / 49), np.sin(j * np.pi / 49) ** 2
    w /= w.sum()
    return [(o + b - x, f * wj) for o, f in zip(offsets, F) for x, wj in zip(xi, w)]


def _run(offsets, tol=1e-3, patch=0.0):
    """Engine and reference for wheels at ``offsets`` behind the front wheel, which starts 12 m
    before the observation point; with a contact patch of length ``patch`` (m) the engine's
    obs.contact_patch and the reference's load spread over it (_spread). Returns dict of time,
    obs (u, v, a), reference u and a."""
    offsets = np.asarray(offsets, dtype=float)
    s_front = X_OBS - 12.0
    p = rail_defaults(len(offsets), s_front - offsets)
    p["obs.s"], p["solver.tol"], p["obs.contact_patch"] = X_OBS, tol, patch
    tr = TrackUnderTrain(p, len(offsets))
    F = np.full(len(offsets), F_STATIC)
    dt = tr.dt
    n = int(round((X_OBS + 12.0 - (s_front - offsets[-1])) / V / dt))
    tr.initialize(F)
    tr.step_sequence(np.tile(F, (n, 1)))
    t = (np.arange(n) + 1) * dt
    span = 2 * 21.875 + offsets[-1]                                # decay length (1e-6) on both sides + the car
    T = max(3.0, np.ceil(11.0 * span / V) / 10.0)                  # T f_max integer: samples 1/(2 f_max) apart
    ref = moving_load_response(tr.track, V, X_OBS, _spread(offsets, F, patch), f_max=F_REF_MAX, duration=T,
                               f_tail=F_TAIL)
    t_ref = (ref.load_position_m - 0.5 * patch - s_front) / V       # engine time of each reference sample
    j = np.rint((t - t_ref[0]) / (t_ref[1] - t_ref[0])).astype(int)
    assert np.abs(t_ref[j] - t).max() < 1e-9                        # the grids coincide (no interpolation)
    u_ref = ref.response[j]
    a_ref = np.full(n, np.nan)
    a_ref[2:] = (u_ref[2:] - 2.0 * u_ref[1:-1] + u_ref[:-2]) / dt**2   # obs.a's difference, one step late
    v_ref = np.full(n, np.nan)
    v_ref[1:] = (u_ref[1:] - u_ref[:-1]) / dt                           # obs.v's backward difference
    t1, t2 = (X_OBS - 10.0 - s_front) / V, (X_OBS + 10.0 - (s_front - offsets[-1])) / V
    sel = (t >= t1) & (t < t2)
    return {"dt": dt, "t": t[sel], "obs": tr.obs_seq[sel], "u_ref": u_ref[sel], "v_ref": v_ref[sel], "a_ref": a_ref[sel],
            "s_front": s_front, "p": p}


@pytest.fixture(scope="module")
def one_wheel():
    return _run([0.0])


@pytest.fixture(scope="module")
def one_car():
    return _run(CAR)


def _band_errors(r):
    Lr, Le = _bands(r["a_ref"], r["dt"]), _bands(r["obs"][:, 2], r["dt"])
    ok = np.isfinite(Lr.level_dB)
    return Lr.bands.centre_Hz[ok], Le.level_dB[ok] - Lr.level_dB[ok], Lr.level_dB[ok]


@pytest.mark.parametrize("which", ["one_wheel", "one_car"])
def test_observation_displacement_and_velocity_within_half_a_percent_of_their_peaks(which, request):
    # Issue 16: obs.u within 0.5 % of its peak over the window. Measured 0.10 % (one wheel); the
    # error is the truncation at tol = 1e-3 (the influence range and the memory end where the
    # static influence is 1e-3 of its peak; 0.02 % at tol = 1e-4).
    # obs.v (the backward difference of the displacement samples) against the reference's, within
    # 1 % of its peak: measured 0.59 % (one wheel), 0.68 % (one car), all of it in the sample after
    # each crossing, where the velocity has just jumped by V F/(k_s G A) = 4e-3 m/s (16 % of the
    # peak) and the engine's kernels get the jump's first 1e-4 s, which the rail's damping rounds
    # over a few µs, to 4 % of the jump; elsewhere 0.1 % (the truncation at tol = 1e-3).
    r = request.getfixturevalue(which)
    err = np.abs(r["obs"][:, 0] - r["u_ref"]).max() / np.abs(r["u_ref"]).max()
    err_v = np.abs(r["obs"][:, 1] - r["v_ref"]).max() / np.abs(r["v_ref"]).max()
    print(f"{which}: max |obs.u - u_ref| / peak = {err:.2e}, obs.v {err_v:.2e}")
    assert err < 5e-3 and err_v < 1e-2


@pytest.mark.parametrize("which", ["one_wheel", "one_car"])
def test_observation_acceleration_bands_against_the_exact_solution(which, request):
    # Issue 16: every 1/3-octave band of obs.a from 1 Hz to 2.5 kHz within 0.5 dB of the exact
    # solution. Measured (docs/verification.md): within 0.13 dB up to 2 kHz, +0.21 dB (one wheel)
    # and +0.25 dB (one car) at 2.5 kHz. The reference's content above 10 kHz (the free rail's
    # shear waves, test_free_rail_shear_waves_are_the_periodic_track_s_asymptote) matters: its
    # images raise the exact 2 and 2.5 kHz bands by 0.42 and 0.64 dB; without it the engine
    # looked 0.48 and 0.85 dB high there.
    f, dL, L = _band_errors(request.getfixturevalue(which))
    for fc, e, lev in zip(f, dL, L):
        print(f"{which}: {fc:7.1f} Hz  exact {lev:6.2f} dB  engine - exact {e:+.2f} dB")
    assert np.all(np.abs(dL) <= 0.5), list(zip(f[np.abs(dL) > 0.5], dL[np.abs(dL) > 0.5]))


def test_free_rail_shear_waves_are_the_periodic_track_s_asymptote():
    # The reference's spectrum above 10 kHz (moving_load_response's f_tail) is the closed form
    # free_rail_moving_load_spectrum. Checked against the periodic-track solution (a different
    # method: Bloch waves of the supported rail, Van Loan cell integrals) where both hold: the mean
    # of their complex ratio over each 1/3-octave band from 2 to 10 kHz within 1 % of 1 (measured
    # within 0.3 %); the ratio's scatter about its mean is the supports' reflections, which the free
    # rail leaves out: its power, the mean of |ratio - mean|^2, falls with frequency (measured 13 %
    # at 2 kHz, 2 % at 8-10 kHz). And the closed form's own limit: without damping and for V << c
    # its acceleration -ω²û tends to the crossing impulse -V/(k_s G A) (per N; the velocity of the
    # deflection drops as the kink passes) at the crossing time, e^{-iω(x_r - s0)/V}, times
    # 1/(1 - V²/c²) (the waves' Doppler factor, 5e-5 here), to 1e-6.
    import dataclasses

    from curvedrail.track.moving import free_rail_moving_load_spectrum, moving_load_spectrum
    from curvedrail.track.periodic import PeriodicTrack
    from curvedrail.models.track_model import track_from_parameters

    track = track_from_parameters(rail_defaults(1))
    scatter = []
    for fc in [2000, 2500, 3150, 4000, 5000, 6300, 8000, 10000]:
        f = np.linspace(fc * 2 ** (-1 / 6), fc * 2 ** (1 / 6), 300)
        ratio = (moving_load_spectrum(PeriodicTrack(track, f), X_OBS, V, 0.0, X_OBS - 7.0)
                 / free_rail_moving_load_spectrum(track.rail, X_OBS, V, f, 0.0, X_OBS - 7.0))
        m = ratio.mean()
        scatter.append(np.mean(np.abs(ratio - m) ** 2))
        print(f"{fc:6d} Hz  mean ratio {m:.4f}  scatter power {scatter[-1]:.3f}")
        assert abs(m - 1.0) < 0.01
    assert scatter[-1] < scatter[0] and max(scatter[-3:]) < 0.05
    rail = dataclasses.replace(track.rail, loss_factor=0.0)
    c = np.sqrt(rail.shear_coef * rail.G / rail.rho)
    f = np.array([1e6, 3e6])
    a = -(2 * np.pi * f) ** 2 * free_rail_moving_load_spectrum(rail, 0.3, V, f, 0.0, -1.7)
    expect = -V / (rail.shear_coef * rail.G * rail.A) * np.exp(-2j * np.pi * f * 2.0 / V) / (1 - (V / c) ** 2)
    assert np.abs(a / expect - 1).max() < 1e-6


def test_displacement_under_a_moving_wheel_within_0p2_percent_of_static():
    # Issue 16: the displacement under a wheel moving with a constant force, from the Green's
    # engine (ExpTailConvolution as the FMU steps it), against the moving-load solution at that
    # wheel (the fixed-receiver response at x_r at the instant the load passes x_r, 6 points
    # over a bay including the support and mid-span), sleeper-passing modulation included (0.4 %
    # peak to peak here), within 0.2 % of the static deflection. tol = 1e-4 (at the FMU's 1e-3
    # the memory truncation alone is -0.09 %); measured 0.008 % (0.08 % before the kernels' shear
    # tail: the quadrature up to Nyquist then left out half of the shear kink's share).
    from curvedrail.greens import ExpTailConvolution, greens_table
    from curvedrail.models.track_model import track_from_parameters

    track = track_from_parameters(rail_defaults(1))
    tab = greens_table(track, V, [0.0], 1e-4, 1e-4, 0.3, 16)
    conv = ExpTailConvolution(tab, [F_STATIC])
    u = np.array([conv.step(np.array([F_STATIC]))[0] for _ in range(2 * tab.M)])
    s = tab.dx * (np.arange(2 * tab.M) + 1)                  # the wheel at the end of each step
    ks = tab.M + np.arange(0, tab.M, tab.M // 6)[:6]
    errs, refs = [], []
    for k in ks:
        ref = moving_load_response(track, V, s[k], [(0.0, F_STATIC)], f_max=2500.0, duration=3.0)
        i = len(ref.time_s) // 2                             # the load passes x_r mid-window, on a sample
        assert abs(ref.load_position_m[i] - s[k]) < 1e-9
        refs.append(ref.response[i])
        errs.append(u[k] - ref.response[i])
    static = np.mean(refs)
    # the reference's truncation at 2.5 kHz: the kink under the load makes its spectrum fall as
    # 1/f^2, so the value at the load errs by ~ (F/(k_s G A)) V/(2 pi f_max) ~ 4e-5 of static.
    print("errors / static:", np.round(np.array(errs) / static, 6), "modulation", np.ptp(refs) / static)
    assert np.ptp(refs) / static > 2e-3                     # the modulation is there to be checked
    assert np.all(np.abs(errs) < 2e-3 * static)


def test_the_demo_plots_reference_is_the_exact_solution_on_the_run_s_grid(one_car):
    # railcosim.output.exact gives the spectrum plot's second curve: the exact solution for the case's
    # train with constant static loads, on the record's times (its own window, started on the
    # record's grid through moving_load_response's s0), through obs.a's second difference.
    # References: (1) the engine the rail FMU steps (one_car: the metro car's 4 wheels), obs.u
    # within 0.5 % of its peak as test_observation_displacement... asserts for the engine;
    # (2) the same solution aligned by this module's own reference window (u_ref, a_ref): the
    # same Floquet sum with another window start, so equal to the truncation of the spectra
    # (1e-6 of the peak asserted, measured 3e-9; the engine 2.1e-3), and its bands within 0.01 dB.
    from railcosim import cases
    from railcosim.fmus.build import rail_parameters_from_case
    from railcosim.output.exact import constant_load_response
    from curvedrail.vehicle import VehicleModel

    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": one_car["s_front"]})
    offs = np.asarray(VehicleModel(cases.train_from(case)).wheel_offsets_m)
    assert np.allclose(offs, CAR)
    p_case = rail_parameters_from_case(case, one_car["s_front"] - offs)
    track_keys = [k for k in p_case if k.startswith(("rail.", "track.", "pad.", "sleeper.", "ballast.", "support."))]
    diff = {k: (p_case[k], one_car["p"].get(k)) for k in track_keys + ["obs.s"] if p_case[k] != one_car["p"].get(k)}
    assert len(track_keys) > 10 and not diff, diff     # the case's track is the engine's
    P = VehicleModel(cases.train_from(case)).static_wheel_loads()
    assert np.ptp(P) < 1e-9 * P[0]               # equal loads: the fixture's 70 kN scales
    u, a = constant_load_response(case, one_car["t"], one_car["dt"])
    u, a = u * F_STATIC / P[0], a * F_STATIC / P[0]
    peak = np.abs(one_car["u_ref"]).max()
    err_engine = np.abs(u - one_car["obs"][:, 0]).max() / peak
    err_ref = np.abs(u - one_car["u_ref"]).max() / peak
    print(f"u against the engine {err_engine:.2e}, against the fixture's reference {err_ref:.2e} of the peak")
    assert err_engine < 5e-3 and err_ref < 1e-6
    La, Lr = _bands(a, one_car["dt"]).level_dB, _bands(one_car["a_ref"], one_car["dt"]).level_dB
    ok = np.isfinite(Lr)
    assert np.abs(La[ok] - Lr[ok]).max() < 0.01


def test_contact_patch_spreads_the_kinks_as_the_exact_solution_for_a_spread_load(one_wheel):
    # obs.contact_patch = 11 mm (the metro wheel's Hertz patch at 70 kN, docs/kinks.md): the
    # observer spreads every kink of its kernels over the patch's semi-elliptic pressure in
    # closed form (greens.spread_abs). Reference: the exact solution for the load spread over
    # the patch as 48 point loads (_spread). One wheel. The same tolerances as the point load
    # (test_observation_acceleration_bands_against_the_exact_solution), and the patch's own
    # effect must be large where it is asserted (the spread load 4-25 dB below the point load's
    # exact bands from 1.25 kHz up), so that the check has teeth. obs.u within 0.5 % of its peak.
    r = _run([0.0], patch=0.011)
    point = _bands(one_wheel["a_ref"], r["dt"]).level_dB
    f, dL, L = _band_errors(r)
    for fc, e, lev in zip(f, dL, L):
        print(f"patch: {fc:7.1f} Hz  exact (spread) {lev:6.2f} dB  engine - exact {e:+.2f} dB")
    assert np.all(np.abs(dL) <= 0.5), list(zip(f[np.abs(dL) > 0.5], dL[np.abs(dL) > 0.5]))
    ok = np.isfinite(point)
    effect = (point[ok] - _bands(r["a_ref"], r["dt"]).level_dB[ok])
    fc = _bands(r["a_ref"], r["dt"]).bands.centre_Hz[ok]
    print("patch effect on the exact bands (dB):", dict(zip(np.round(fc), np.round(effect, 2))))
    assert effect[fc > 1200].min() > 4.0
    err = np.abs(r["obs"][:, 0] - r["u_ref"]).max() / np.abs(r["u_ref"]).max()
    assert err < 5e-3


def test_spread_kink_is_the_patch_average_of_the_kink():
    # greens.spread_abs and its compiled twin _jit_rail.spread_abs: ∫ p(ξ)|y + ξ| dξ for the
    # normalised semi-ellipse of half-width b, against a direct quadrature (midpoint rule on
    # 200 000 cells; its error, from the kink and the square-root ends, below 1e-6 b), at
    # points inside and outside the patch; 4b/(3π) at y = 0, |y| outside.
    from curvedrail.greens import spread_abs

    b = 0.3
    xi = (np.arange(200_000) + 0.5) / 200_000 * 2 * b - b
    p = np.sqrt(1 - (xi / b) ** 2)
    p /= p.sum()
    y = np.array([-0.5, -0.3, -0.29, -0.1, 0.0, 0.05, 0.2, 0.299, 0.3, 0.7])
    direct = np.array([(p * np.abs(yy + xi)).sum() for yy in y])
    assert np.abs(spread_abs(y, b) - direct).max() < 1e-6 * b
    assert abs(spread_abs(np.array([0.0]), b)[0] - 4 * b / (3 * np.pi)) < 1e-15
    assert np.array_equal(spread_abs(y, 0.0), np.abs(y))
    try:
        from curvedrail.kernels.rail import spread_abs as compiled
    except ImportError:
        return
    assert max(abs(compiled(yy, b) - x) for yy, x in zip(y, spread_abs(y, b))) < 1e-15


def test_smooth_rail_contact_force_converged_in_the_time_step():
    # Issue 16: the smooth-rail dynamic contact force of the leading wheel of one metro car
    # (monolithic: the Green's kernels and the vehicle with Hertz contact, implicit in every
    # step), rms over 0.3-1.5 s, total and in octave bands 16 Hz - 2 kHz, at the default step
    # 1e-4 s against 5e-5 s: the total within 1 %, every octave within 10 % (the issue's
    # criterion). Kernels at 16 positions per bay for both (the tabulation's own convergence is
    # bench/contact_convergence.py's, docs/verification.md). Measured: total -0.5 %, octaves
    # within 4.3 % (2 kHz; 125 Hz -1.7 %); before the wheel kernels went on to 10 kHz at 1e-4 s,
    # the 125 Hz octave was 19 % low and the total 3.4 %.
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import contact_convergence as cc

    a = cc.run(16, 1e-4, 0.02, 0.3, 1.2, window=0.0)
    b = cc.run(16, 5e-5, 0.02, 0.3, 1.2, window=0.0)
    print("1e-4:", round(a["rms"], 2), np.round(a["oct"], 2), "5e-5:", round(b["rms"], 2), np.round(b["oct"], 2))
    assert abs(a["rms"] / b["rms"] - 1.0) < 0.01
    assert np.all(np.abs(a["oct"] / b["oct"] - 1.0) < 0.10), a["oct"] / b["oct"]


def test_the_rail_fmu_over_the_metro_pass_by_with_static_loads(tmp_path):
    # Issue 16's check on the artefact itself: CurvedRailTrack.fmu of the metro case as
    # `curvedrail demo` builds it (24 wheels, substep interface K = 8, Green's functions shipped),
    # through fmpy, driven with constant forces equal to the static wheel loads over the whole
    # pass-by, against the exact solution for the same train (railcosim.output.exact: the periodic-track
    # solution to 10 kHz, the free rail's shear waves above; another method, no lattice, no
    # kernels). Over the window (front wheel 10 m before to last wheel 10 m after the
    # accelerometer): obs.u within 0.5 % of its peak, obs.v within 1 % of its peak (the sample
    # after each crossing, test_observation_displacement_and_velocity...), every 1/3-octave band
    # of obs.a from 1 Hz to 2.5 kHz within 0.5 dB. Measured: see the print (docs/verification.md).
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from railcosim.fmus import build

    from railcosim import cases
    from railcosim.output.exact import constant_load_response
    from railcosim.output.spectra import band_levels, third_octave_bands
    from curvedrail.vehicle import VehicleModel

    case = cases.load_case("metro_r400")
    model = VehicleModel(cases.train_from(case))
    s0, P = model.wheel_positions(cases.front_position(case)), model.static_wheel_loads()
    n, K = len(s0), build.substeps_of(case)
    fmu = build.build_rail_fmu(build.rail_parameters_from_case(case, s0), n, tmp_path, static_forces=P,
                               ship_greens=True, substeps=K)
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, unzipdir=str(tmp_path / "x")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="rail")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([vr["coupling.substeps"]], [K])
    f_vr = [vr[f"F_sub[{i + 1},{k + 1}]"] for i in range(n) for k in range(K)]
    s.setReal(f_vr, [float(P[i]) for i in range(n) for k in range(K)])
    s.exitInitializationMode()
    dt = float(case["simulation"]["dt_s"])
    V, x_r = float(case["train"]["speed_m_per_s"]), float(case["observation"]["position_m"])
    s_front, last = float(s0[0]), float(s0[0] - s0[-1])
    t_end = (x_r + 10.0 + last - s_front) / V
    n_comm = int(np.ceil(t_end / (K * dt)))
    out_vr = [vr[f"obs.{q}_sub[{k + 1}]"] for q in "uva" for k in range(K)]
    obs = np.empty((n_comm * K, 3))
    for j in range(n_comm):
        s.setReal(f_vr, [float(P[i]) for i in range(n) for k in range(K)])
        s.doStep(j * K * dt, K * dt)
        obs[j * K:(j + 1) * K] = np.reshape(s.getReal(out_vr), (3, K)).T
    s.terminate()
    s.freeInstance()
    t = (np.arange(n_comm * K) + 1) * dt
    u_ref, a_ref = constant_load_response(case, t, dt)
    v_ref = np.full(len(t), np.nan)
    v_ref[1:] = (u_ref[1:] - u_ref[:-1]) / dt
    sel = (t >= (x_r - 10.0 - s_front) / V) & (t < t_end)
    assert np.isfinite(u_ref[sel]).all() and np.isfinite(a_ref[sel]).all()
    err_u = np.abs(obs[sel, 0] - u_ref[sel]).max() / np.abs(u_ref[sel]).max()
    err_v = np.abs(obs[sel, 1] - v_ref[sel]).max() / np.abs(v_ref[sel]).max()
    bands = third_octave_bands(1.0, 2500.0)
    Lr = band_levels(a_ref[sel], 1.0 / dt, bands).level_dB
    dL = band_levels(obs[sel, 2], 1.0 / dt, bands).level_dB - Lr
    ok = np.isfinite(Lr)
    print(f"rail FMU, {n} wheels, {sel.sum() * dt:.2f} s: obs.u {err_u:.2e}, obs.v {err_v:.2e} of the peak; "
          f"bands engine - exact: " + ", ".join(f"{f:.0f} Hz {d:+.2f}" for f, d in zip(bands.centre_Hz[ok], dL[ok])))
    assert ok.sum() >= 33                        # 1 Hz to 2.5 kHz: the window (8.3 s) resolves them all
    assert err_u < 5e-3 and err_v < 1e-2
    assert np.all(np.abs(dL[ok]) <= 0.5), list(zip(bands.centre_Hz[ok][np.abs(dL[ok]) > 0.5], dL[ok][np.abs(dL[ok]) > 0.5]))
