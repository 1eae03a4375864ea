"""Verification of curvedrail.greens (moving Green's functions and the convolution engine).

References: the frequency-domain moving-load solution of curvedrail.track.moving (a different method:
Floquet cell sum in closed form + inverse FFT at a fixed receiver, no lattice, no kernels), for
constant and harmonic wheel forces, one and two wheels; the static influence line of the
receptance core (sleeper-passing modulation at low speed); exact save/restore and cache identity.

Known error of the engine: the kernels' frequency integral stops at the Nyquist frequency of dt,
a first-order error in dt (on the metro track -0.8 % at dt = 1e-3 s, -0.4 % at 5e-4 s, measured
here); a larger f_max (compute_greens(f_max=...)) reduces it. Tolerances below are set from it.
"""
import time

import numpy as np
import pytest

from curvedrail import Hysteretic, DirectFixation, ParameterError, PeriodicTrack, Track, CHN60, metro_direct_fixation
from curvedrail.greens import Convolution, compute_greens, greens_table, table_key
from curvedrail.track.moving import moving_load_response, moving_load_spectrum

TRACK = metro_direct_fixation(400.0)
D = TRACK.spacing
V50 = 50.0 / 3.6


def _passing_value(x_r, loads, f_max=1000.0):
    """Displacement at x_r at the instant the first load passes it (moving_load_response puts the
    middle of the train at the middle of its window; the first load's passage is interpolated
    linearly between samples V dt ~ 6 mm apart: error ~ (V dt)^2 u''/8, below 1e-5 of u)."""
    r = moving_load_response(TRACK, V50, x_r=x_r, loads=loads, f_max=f_max)
    return float(np.interp(x_r, r.load_position_m, r.response))


def test_constant_forces_reproduce_frequency_domain_moving_load_two_wheels():
    # Two wheels 2.5 m apart, off the lattice (phi != 0), 70 kN each, preloaded and stepped over a
    # bay. The displacement under wheel i when it is at s_i equals the fixed-receiver response at
    # x_r = s_i at the instant wheel i passes, with the other wheel offset by s_i - s_j (interaction
    # through the rail). Reference: f_max = 1 kHz (spectral energy in the top 10 % of the band
    # ~1e-12, truncation of the shear kink ~1e-4). Tolerance 0.6 % at dt = 5e-4 s: the Nyquist
    # truncation error (module docstring) measured -0.30..-0.42 % here; and the error must halve
    # with dt (first order: ratio 2 +- 15 % between 1e-3 and 5e-4 s at one bay position), which
    # identifies it as that truncation and not as a lattice/geometry error (those are O(1) or
    # would not scale). At dt = 1e-3 s the error is -0.6..-0.82 %, within the 1 %.
    pos0 = np.array([0.3, -2.2])
    F = np.array([70e3, 70e3])
    errs = {}
    for dt in (5e-4, 1e-3):
        g = compute_greens(TRACK, V50, pos0, dt)
        assert g.info["pairs_kept"] == 4                 # both self and both cross kernels
        c = Convolution(g, F)                            # preload: the quasi-static state
        out = np.array([c.step(F).copy() for _ in range(g.M)])
        ks = range(0, g.M, g.M // 3) if dt == 5e-4 else [0]
        for k in ks:
            s = pos0 + (k + 1) * g.dx                    # wheel positions at the end of step k
            for i in range(2):
                ref = _passing_value(s[i], [(s[i] - s[j], F[j]) for j in range(2)])
                errs[dt, k, i] = out[k, i] / ref - 1.0
    print({k: f"{v:.2e}" for k, v in errs.items()})
    for (dt, k, i), e in errs.items():
        assert abs(e) < (6e-3 if dt == 5e-4 else 1e-2), (dt, k, i, e)
    for i in range(2):
        assert 1.7 < errs[1e-3, 0, i] / errs[5e-4, 0, i] < 2.3


def test_single_wheel_constant_force_over_a_bay():
    # One wheel on the lattice, unit force, at 5 positions in the bay: as above, tolerance 0.6 %.
    g = compute_greens(TRACK, V50, [0.0], 5e-4)
    c = Convolution(g, [1.0])
    out = np.array([c.step([1.0])[0] for _ in range(g.M)])
    errs = []
    for k in range(0, g.M, g.M // 5):
        x = (k + 1) * g.dx
        errs.append(out[k] / _passing_value(x, [(0.0, 1.0)]) - 1.0)
    print(np.round(errs, 5))
    assert np.all(np.abs(errs) < 6e-3), errs


def _moving_receptance_reference(Omega, n_pos=6, f_max=1000.0):
    """alpha(Omega): the e^{i Omega t} component of the displacement under a moving load e^{i Omega t},
    from moving.py. For the load at sigma_j (s0 = sigma_j, t = 0) the value under it is
    u(0) = (1/2 pi) int u^(w) dw over all w; negative w from the real system: u^_Omega(-w) =
    conj(u^_{-Omega}(w)). Averaging u(0) over n_pos equispaced bay positions keeps the component
    at Omega (the others are Omega + n 2 pi V/d, aliased only for |n| >= n_pos: the sideband
    amplitudes fall fast with n, the modulation being 0.4 % at n = 1).
    Frequency grid: df = 1/4.7 s (the window of moving_load_response, periodising at 4.7 s,
    where the response has decayed to 1e-6), trapezoid on [0, f_max]."""
    T = 4.725
    nf = int(np.ceil(f_max * T))
    f = np.arange(nf + 1) / T
    f[0] = 1e-4 / T
    pt = PeriodicTrack(TRACK, f)
    wts = np.ones(nf + 1)
    wts[0] = wts[-1] = 0.5
    vals = []
    for sig in np.arange(n_pos) * D / n_pos:
        up = moving_load_spectrum(pt, sig, V50, Omega, s0=sig)
        um = moving_load_spectrum(pt, sig, V50, -Omega, s0=sig)
        vals.append(np.sum(wts * (up + np.conj(um))) / T)
    return np.mean(vals)


@pytest.mark.parametrize("f_hz", [20.0, 60.0, 150.0])
def test_harmonic_force_on_moving_wheel_reproduces_moving_receptance(f_hz, _harmonic_table):
    # Engine: wheel force cos and sin (Omega t) held over each step at its midpoint value, u from
    # the step ends, combined to the response to e^{i Omega t}. The memory of the table is
    # finite, so after `memory` steps the response is exactly periodic-steady; the e^{i Omega t}
    # component is the mean of u e^{-i Omega t} over whole bays (M steps each: the sleeper-passing
    # sidebands Omega + n 2 pi V/d cancel exactly). The zero-order hold of a harmonic has its
    # fundamental reduced by sinc(Omega dt/2) (0.99 at 150 Hz), divided out.
    # Tolerance 1.5 % in magnitude and 0.04 rad in phase: the Nyquist truncation of the kernels
    # (-0.4 % at constant force; at 150 Hz, where the receptance is mostly imaginary, its small
    # real part is what the truncation error hits, hence the phase), the reference's f_max = 1 kHz
    # truncation (~1e-4) and the sideband aliasing of the 6-point bay average.
    g = _harmonic_table
    W = 2 * np.pi * f_hz
    n_bays = 3
    n = g.memory + n_bays * g.M
    tmid = (np.arange(n) + 0.5) * g.dt
    tend = (np.arange(n) + 1.0) * g.dt
    u = np.zeros(n, dtype=complex)
    for part, force in ((1.0, np.cos(W * tmid)), (1j, np.sin(W * tmid))):
        c = Convolution(g)
        u += part * np.array([c.step([Fk])[0] for Fk in force])
    sl = slice(g.memory, n)
    alpha = np.mean(u[sl] * np.exp(-1j * W * tend[sl])) / np.sinc(W * g.dt / 2 / np.pi)
    ref = _moving_receptance_reference(W)
    print(f_hz, alpha, ref, abs(alpha / ref) - 1, np.angle(alpha / ref))
    assert abs(abs(alpha / ref) - 1) < 1.5e-2
    assert abs(np.angle(alpha / ref)) < 4e-2
    # damped (pads c w/k = 1.5 at 20 Hz): the displacement lags the force (reference phase -0.77,
    # -1.2, -1.5 rad at 20, 60, 150 Hz), so the phase check is not trivially about a real number
    assert np.angle(ref) < -0.5
    # measured: |alpha/ref| - 1 = -0.40 %, -0.33 %, +0.48 %; phase -0.004, -0.011, -0.025 rad


@pytest.fixture(scope="module")
def _harmonic_table():
    return compute_greens(TRACK, V50, [0.0], 5e-4)


def test_sleeper_passing_modulation_matches_static_point_receptance():
    # Constant load at 5 m/s: the displacement under it vs its bay position against the static
    # point receptance H0(xi, xi) (1 mHz). On this stiff direct-fixation track the modulation is
    # only 0.36 % of the mean, smaller than the Nyquist truncation error (0.44 % at dt = 5e-4 s,
    # which varies across the bay: with f_max = Nyquist only 66 % of the modulation is
    # reproduced), so the kernels here use f_max = 3 kHz (mean error then -0.17 %).
    # Checks: mean within 0.3 % (the truncation at 3 kHz); the modulation (value - bay mean)
    # within 15 % of the static peak-to-peak modulation (measured 6 %, amplitude ratio 1.011); the first-
    # order viscous correction -(cV/2) d/ds sum_n H0(nd, s)^2 is 1.4e-4 of the mean, i.e. <4 % of
    # the modulation, and inertia is O((V/c_cr)^2) = 1e-4.
    V = 5.0
    g = compute_greens(TRACK, V, [0.0], 5e-4, f_max=3000.0)
    c = Convolution(g, [1.0])
    u = np.array([c.step([1.0])[0] for _ in range(g.M)])
    sig = (np.arange(g.M) + 1) * g.dx
    ps = PeriodicTrack(TRACK, [1e-3])
    H0 = np.array([ps.receptance([s], s)[0, 0].real for s in sig])
    assert abs(u.mean() / H0.mean() - 1) < 3e-3
    du, dH = u - u.mean(), H0 - H0.mean()
    p2p = dH.max() - dH.min()
    assert p2p > 3e-3 * H0.mean()                        # the modulation is really there
    print(np.abs(du - dH).max() / p2p)
    assert np.abs(du - dH).max() < 0.15 * p2p
    # maximum at mid-bay, minimum above the support (the rail is softest between supports)
    assert abs(sig[np.argmax(u)] - D / 2) < 0.05 * D
    assert min(sig[np.argmin(u)], D - sig[np.argmin(u)]) < 0.05 * D


def test_state_save_restore_is_bit_identical():
    # Exactness, not accuracy: the same operations in the same order must give the same bits.
    g = compute_greens(TRACK, V50, [0.0, -2.5], 1e-3)
    rng = np.random.default_rng(1)
    F = 60e3 + 5e3 * rng.standard_normal((3 * g.memory, 2))
    c = Convolution(g, F[0])
    for k in range(57):
        c.step(F[k])
    st = c.get_state()
    a = np.array([c.step(F[k]).copy() for k in range(57, len(F))])
    c.set_state(st)
    b = np.array([c.step(F[k]).copy() for k in range(57, len(F))])
    c2 = Convolution(g)
    c2.set_state(st)
    b2 = np.array([c2.step(F[k]).copy() for k in range(57, len(F))])
    assert np.array_equal(a, b) and np.array_equal(a, b2)
    # the saved state is a copy: stepping after get_state did not change it
    c.set_state(st)
    assert np.array_equal(c.step(F[57]), a[0])


def test_cache_roundtrip_and_key(tmp_path):
    args = (TRACK, V50, [0.0, -2.5], 1e-3)
    t0 = time.perf_counter()
    a = greens_table(*args, cache=tmp_path)
    t1 = time.perf_counter()
    b = greens_table(*args, cache=tmp_path)
    t2 = time.perf_counter()
    assert len(list(tmp_path.glob("greens-*.npz"))) == 1
    assert b.info["cache"] == a.info["cache"]
    for name in ("K", "pair_class", "source_offset", "wheel_positions"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert (a.M, a.dx, a.dt, a.speed) == (b.M, b.dx, b.dt, b.speed)
    assert t2 - t1 < 0.5 * (t1 - t0)                     # loosely: loading is faster than computing
    key = table_key(*args, 1e-4, 0.25, 16)
    assert key in a.info["cache"]
    for other in ((TRACK, V50 + 1, [0.0, -2.5], 1e-3), (TRACK, V50, [0.0, -2.4], 1e-3),
                  (TRACK, V50, [0.0, -2.5], 5e-4), (metro_direct_fixation(300.0), V50, [0.0, -2.5], 1e-3)):
        assert table_key(*other, 1e-4, 0.25, 16) != key
    assert table_key(*args, 1e-5, 0.25, 16) != key and table_key(*args, 1e-4, 0.25, 8) != key


def test_tail_fit_kept_beside_the_cached_table(tmp_path):
    # ExpTailConvolution's fit of the kernels' tails is saved beside the table's cache file and
    # loaded from there (exp_tail_tables_cached). Reference: exp_tail_tables computed afresh on
    # the same kernels: the engine built from the saved fit has the same exact part, poles, rows
    # and report, bit for bit; a second table (another speed) gets a fit of its own.
    from curvedrail.greens import TAIL_FIT, ExpTailConvolution, exp_tail_tables, tail_cache_path

    tab = greens_table(TRACK, V50, [0.0, -2.5], 2e-4, memory_s=0.3, cache=tmp_path)
    side = tail_cache_path(tab.info["cache"], *TAIL_FIT)
    assert not side.exists()
    first = ExpTailConvolution(tab)
    assert side.exists() and first.fit["used"]
    again = ExpTailConvolution(greens_table(TRACK, V50, [0.0, -2.5], 2e-4, memory_s=0.3, cache=tmp_path))
    fine, z, hot, fit = exp_tail_tables(tab.K, tab.dt, *TAIL_FIT)
    for eng in (first, again):
        assert eng.fine == fine and np.array_equal(eng._z, z) and np.array_equal(eng._hot, hot) and eng.fit == fit
    other = greens_table(TRACK, V50 + 1.0, [0.0, -2.5], 2e-4, memory_s=0.3, cache=tmp_path)
    assert tail_cache_path(other.info["cache"], *TAIL_FIT) != side


def test_bad_input_names_the_parameter():
    for bad in (0.0, -5.0):
        with pytest.raises(ParameterError, match="speed_m_per_s"):
            compute_greens(TRACK, bad, [0.0], 1e-3)
        with pytest.raises(ParameterError, match="dt_s"):
            compute_greens(TRACK, V50, [0.0], bad)
    with pytest.raises(ParameterError, match=r"wheel_positions_m\[1\]"):
        compute_greens(TRACK, V50, [0.0, float("nan")], 1e-3)
    hyst = Track(CHN60, DirectFixation(Hysteretic(4.2e6, 0.25)), spacing=D, radius=400.0)
    with pytest.raises(ParameterError, match="support"):
        compute_greens(hyst, V50, [0.0], 1e-3)


def test_eccentric_contact_quasi_static_against_the_receptances(tmp_path):
    # A downward force F at lateral offset y is an upward force -F and a torque -y F at the shear
    # centre; the contact point moves down by u - y phi. At low speed the engine must give the
    # static superposition from the receptance core (independent: PeriodicTrack at 0.01 Hz, the
    # four receptances H_wF, H_wT, H_phiF, H_phiT). Tolerance 1 %: the first-order truncation of the
    # frequency integral (f_max = 1 kHz at dt = 1e-3 s, V = 2 m/s: measured 0.2-0.5 %), the viscous
    # lag V c/k (0.02 %) and the memory truncation (tol 1e-4).
    y, F, V = 0.03, 7e4, 2.0
    kw = dict(tol=1e-4, memory_s=0.6, f_max=1000.0, offsets=[y])
    tc = compute_greens(TRACK, V, [0.0], 1e-3, **kw)
    tp = compute_greens(TRACK, V, [0.0], 1e-3, response="phi", **kw)
    u_c, phi = Convolution(tc, [F]).u[0], Convolution(tp, [F]).u[0]
    pt = PeriodicTrack(TRACK, [0.01])
    xs = -0.5 * tc.dx                        # the load sits at the middle of its last step

    def H(load, resp):
        return pt.receptance([0.0], xs, load, resp)[0, 0].real

    ref_phi = -F * (H("force", "phi") + y * H("torque", "phi"))
    ref_u = F * (H("force", "w") + y * H("torque", "w")) - y * ref_phi
    assert abs(phi / ref_phi - 1) < 0.01
    assert abs(u_c / ref_u - 1) < 0.01
    # the offset matters: the twist is far from the centred-load twist (curvature coupling only)
    assert abs(ref_phi) > 10 * abs(F * H("force", "phi"))


def test_exponential_tail_engine_against_the_plain_convolution():
    # ExpTailConvolution convolves the first 8 ms (or 20, 50 ms) exactly and fits the rest of every kernel with
    # shared damped exponentials. Reference: the plain Convolution on the same table (a second,
    # independent evaluation of the same sum). Tolerances from the reported fit error (<= 2e-3 of
    # the peak kernel, accepted only then): the quasi-static state within 1e-3 of u, the response
    # to force fluctuations within 5e-3 of its range; predict() exact; restore bit-identical.
    import dataclasses

    from curvedrail.greens import ExpTailConvolution

    damped = dataclasses.replace(TRACK, rail=dataclasses.replace(TRACK.rail, loss_factor=0.02))
    s0 = [0.3, -1.9, -12.3, -14.5]
    tab = compute_greens(damped, V50, s0, 2e-4, tol=1e-3, memory_s=0.3)
    rng = np.random.default_rng(3)
    n = 1500
    F0 = np.full(4, 7e4)
    dF = 2e3 * np.sin(0.2 * np.arange(n)[:, None] + np.arange(4)) + rng.normal(0.0, 500.0, (n, 4))
    ref, ref0 = Convolution(tab, F0), Convolution(tab)
    exp, exp0 = ExpTailConvolution(tab, F0), ExpTailConvolution(tab)
    assert exp.fit["used"] and exp.fit["max_error_rel"] < 2e-3
    A = np.array([ref.step(F0 + d) for d in dF])
    B = np.array([exp.step(F0 + d) for d in dF])
    A0 = np.array([ref0.step(d) for d in dF])
    B0 = np.array([exp0.step(d) for d in dF])
    assert np.abs(A - B).max() < 1e-3 * np.abs(A).max()
    assert np.abs(A0 - B0).max() < 5e-3 * np.abs(A0).max()
    u_free, C0 = exp.predict()
    assert np.allclose(u_free + C0 @ F0, exp.step(F0), rtol=0, atol=1e-15)
    state = exp.get_state()
    a = [exp.step(F0 + d) for d in dF[:20]]
    exp.set_state(state)
    b = [exp.step(F0 + d) for d in dF[:20]]
    assert np.array_equal(np.array(a), np.array(b))
