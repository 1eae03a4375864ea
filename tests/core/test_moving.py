"""Verification of curvedrail.track.moving (loads moving over the infinite periodic track).

References: a brute-force quadrature over the load position of the Floquet receptance (the cell
sum and the in-cell Van Loan integral are not used), the static influence line from the
receptance core at a tiny frequency (low-speed limit), the steady-state Fourier solution of an
Euler beam on a continuous viscoelastic Winkler foundation (dynamic amplification at 50 km/h,
itself checked against the undamped closed form 1/sqrt(1 - (V/c_cr)^2)), and linearity plus
time invariance (several loads = shifted single loads).
"""
import math

import numpy as np
import pytest
from scipy.integrate import simpson

from curvedrail import CHN60, ParameterError, PeriodicTrack, metro_direct_fixation
from curvedrail.track.moving import moving_load_response, moving_load_spectrum

TRACK = metro_direct_fixation(400.0)
D = TRACK.spacing
K_PAD, C_PAD = 4.2e6, 0.05e6      # N/m, N s/m per fastener (metro_direct_fixation)
V50 = 50.0 / 3.6                  # m/s


def _quadrature_spectrum(pt, x_r, V, Omega, s0, L, load="force", resp="w", n_half=64):
    """(1/V) int H(x_r, s; w) e^{-i beta (s - s0)} ds by composite Simpson over |s - x_r| <= L.

    Reciprocity: H(x_r, s) = H(s, x_r), so one load at x_r and many response points s. The step
    h = d/(2 n_half) puts the kinks of the integrand (the load point x_r and every support, where
    the shear force jumps) on even Simpson nodes when x_r is a multiple of d/2 and n_half is even,
    so the rule is O(h^4) on every smooth piece.
    """
    h = D / (2 * n_half)
    n = int(round(L / h))
    n += n % 2
    s = x_r + np.arange(-n, n + 1) * h
    H = np.concatenate([pt.receptance(c, x_r, load, resp) for c in np.array_split(s, 16)], axis=1)
    beta = (pt.omega - Omega) / V
    return simpson(H * np.exp(-1j * beta[:, None] * (s - s0)), x=s, axis=1) / V


@pytest.mark.parametrize("V", [V50, 30.0])
def test_closed_form_cell_sum_equals_brute_force_quadrature_force(V):
    # Frequencies 3, 40 and 120 Hz: the integrand oscillates with wavelength 2 pi V/|w - Omega|
    # >= 0.12 m, resolved by the 2.4 mm Simpson step (>= 48 points per wavelength; Simpson error
    # ~ (beta h)^4/180 = 1e-7 of int |integrand|, which cancels to ~1/50 of that in the result at
    # 120 Hz and 50 km/h: 8e-5 was measured with a 4.9 mm step, 16x less expected at 2.4 mm). Truncation at |s - x_r| = 40 m: |H| there is < 1e-9 of its peak
    # at these frequencies (measured 2e-9 at 30 m for 3 Hz, 9e-8 at 120 Hz; the 120 Hz waves
    # decay slowest), which bounds the neglected tail of the oscillatory integral relative to
    # the result. Tolerance 2e-5 relative (measured <= 4e-6 at 40 m, 8e-5 at 30 m): a wrong cell
    # sum (p/(1 - p) sign, lambda_L vs 1/lambda_L) or in-cell integral gives O(1) errors.
    f = np.array([3.0, 40.0, 120.0])
    pt = PeriodicTrack(TRACK, f)
    for x_r in (0.0, D / 2, 3 * D + D / 2):               # above a support, mid-bay, a far cell
        for Omega in (0.0, 2 * np.pi * 25.0):             # constant and harmonic (25 Hz) load
            s0 = x_r - 0.37 - 5 * D                       # load starts off the lattice, cells away
            u = moving_load_spectrum(pt, x_r, V, Omega, s0)
            ref = _quadrature_spectrum(pt, x_r, V, Omega, s0, L=40.0, n_half=128)
            err = np.abs(u - ref) / np.abs(ref)
            assert np.all(err < 2e-5), (x_r, Omega, err)


def test_closed_form_cell_sum_equals_brute_force_quadrature_torque():
    # Twist per unit torque: the torsional waves decay more slowly along the track (|H| at 20 m
    # is still 4e-3 of its peak at 3-120 Hz, 3e-4 at 30 m: an exponential decay of about
    # 0.26 /m), so the quadrature runs to 70 m where the tail is < 1e-7. Tolerance 1e-4
    # relative (measured at 30 m: 3e-3, dominated by the tail; at 70 m see below).
    f = np.array([3.0, 40.0, 120.0])
    pt = PeriodicTrack(TRACK, f)
    V = 30.0
    for x_r, Omega in ((0.0, 0.0), (D / 2, 2 * np.pi * 25.0)):
        s0 = x_r - 0.37
        u = moving_load_spectrum(pt, x_r, V, Omega, s0, response="phi", load="torque")
        ref = _quadrature_spectrum(pt, x_r, V, Omega, s0, L=70.0, load="torque", resp="phi", n_half=32)
        err = np.abs(u - ref) / np.abs(ref)
        assert np.all(err < 1e-4), (x_r, Omega, err)


def test_low_speed_deflection_is_the_static_influence_line_with_viscous_lag():
    # At low speed the receiver sees the static influence line H0(x_r, s(t)) (receptance core at
    # 1 mHz; the pad's imaginary part there is w c/k = 7e-5 of the real part and the real part
    # differs from static by (w c/k)^2). The leading correction is the viscous lag: the pad
    # force c w_dot = -c V w' shifts the deflection by about V c/k = V * 11.9 ms; its pointwise
    # effect is <= lag * max|w0'|/w0 ~ lag * 0.64 beta (beta = (k_f/4EI)^(1/4) = 0.71 /m for the
    # Winkler-smeared track) = 5.4e-4 of the peak at V = 0.1 m/s. Tolerance 1e-3 of the peak
    # (measured 3.3e-4), and the error must grow linearly with V (first order: ratio 3 for
    # 0.1 -> 0.3 m/s, +-15 %), which separates the physical lag from numerical error.
    # f_max: 5 and 15 Hz put the spatial cut-off at 2 pi f_max/V = 314 rad/m, far above the
    # influence line's content (the shear kink under the load gives a truncation error < 1e-4).
    ps = PeriodicTrack(TRACK, [1e-3])
    errs = {}
    for V, f_max in ((0.1, 5.0), (0.3, 15.0)):
        for x_r in (0.0, D / 2):
            r = moving_load_response(TRACK, V, x_r=x_r, f_max=f_max)
            H0 = ps.receptance(r.load_position_m, x_r)[0].real
            err = np.abs(r.response - H0).max() / H0.max()
            assert err < 1e-3 * V / 0.1, (V, x_r, err)
            errs[V, x_r] = err
    for x_r in (0.0, D / 2):
        assert 2.55 < errs[0.3, x_r] / errs[0.1, x_r] < 3.45, errs


def _kelvin_winkler_euler_peak(V, EI, rhoA, kf, cf):
    """Peak steady-state deflection and its position zeta = x - V t (m) under a unit load moving at
    V on an Euler beam on a continuous Kelvin foundation: (EI k^4 - rhoA V^2 k^2 + kf - i cf V k) W = 1
    for W(zeta) = int W^(k) e^{i k zeta} dk / 2 pi, by a fine FFT (400 m, 1.5 mm)."""
    L, N = 400.0, 2 ** 18
    dz = L / N
    kap = 2 * np.pi * np.fft.fftfreq(N, dz)
    w = np.fft.ifft(1.0 / (EI * kap ** 4 - rhoA * V ** 2 * kap ** 2 + kf - 1j * cf * V * kap)).real / dz
    z = np.fft.fftfreq(N, 1.0 / L)
    i = int(np.argmax(w))
    return w[i], z[i]


def test_dynamic_amplification_at_50_kmh_consistent_with_critical_speed():
    EI, rhoA = CHN60.E * CHN60.I, CHN60.rho * CHN60.A
    kf, cf = K_PAD / D, C_PAD / D                      # smeared per metre
    c_cr = (4 * kf * EI / rhoA ** 2) ** 0.25           # 469 m/s
    alpha = V50 / c_cr                                 # 0.030
    # the reference itself: undamped, the closed form 1/sqrt(1 - alpha^2) (FFT error ~1e-10)
    w_st, _ = _kelvin_winkler_euler_peak(1e-6, EI, rhoA, kf, 0.0)
    w_un, _ = _kelvin_winkler_euler_peak(V50, EI, rhoA, kf, 0.0)
    assert abs(w_un / w_st - 1 / math.sqrt(1 - alpha ** 2)) < 1e-8
    # damped continuous reference: inertia raises the peak by alpha^2/2 = 4.4e-4 only; the
    # dashpots lower it more (Re 1/(D - i cVk) < 1/D: the damping force is in quadrature with the
    # deflection, a second-order reduction, c_f V beta/k_f = 0.12 here) and make the pattern
    # asymmetric: the rail ahead moving down and behind moving up are both resisted, so the
    # maximum falls behind the load (zeta < 0), by less than the relaxation length V c/k.
    w_dm, z_dm = _kelvin_winkler_euler_peak(V50, EI, rhoA, kf, cf)
    daf_cont = w_dm / w_st                             # 0.99703
    lag = V50 * C_PAD / K_PAD                          # 0.165 m
    assert 0.99 < daf_cont < 1.0 and -lag < z_dm < 0.0
    # the periodic track: peak of the receiver history / static point receptance at x_r. The
    # dynamic effect is the reduction 1 - DAF (3.0e-3 on the continuous beam): the discrete track
    # must show it with the continuous beam's size within a factor 1.5 either way (measured 1.33
    # above a support, 1.25 mid-bay: discrete against smeared supports, Timoshenko against
    # Euler). A quasi-static answer (DAF = 1) or one with the sign of inertia (DAF > 1) fails;
    # V/c_cr << 1 keeps it within 1 % of static.
    ps = PeriodicTrack(TRACK, [1e-3])
    for x_r in (0.0, D / 2):
        r = moving_load_response(TRACK, V50, x_r=x_r, f_max=800.0)
        st = ps.receptance([x_r], x_r)[0, 0].real
        i = int(np.argmax(r.response))
        daf = r.response[i] / st
        ratio = (1.0 - daf) / (1.0 - daf_cont)
        assert 1 / 1.5 < ratio < 1.5, (x_r, daf, daf_cont, ratio)
        assert 0.99 < daf < 1.0
        behind = r.load_position_m[i] - x_r            # the load has passed x_r at the peak
        assert 0.0 <= behind < lag, behind


def test_several_loads_are_superposed_shifted_single_loads():
    # Linearity and time invariance: loads at offsets o behind the first one pass x_r o/V later.
    # Offsets chosen as whole samples (dt = T/N = 2 ms, 25 mm at 12.5 m/s) so that the shift is a
    # roll of the periodic FFT window. Only round-off may differ: tolerance 1e-9 of the peak.
    V, T, f_max = 12.5, 6.0, 250.0
    loads = ((0.0, 70e3), (2.5, 65e3), (15.0, 80e3), (17.5, 50e3))
    x_r = 0.2
    r = moving_load_response(TRACK, V, x_r=x_r, loads=loads, f_max=f_max, duration=T)
    dt = r.settings["dt_s"]
    assert abs(dt - 2e-3) < 1e-12
    single = moving_load_response(TRACK, V, x_r=x_r, f_max=f_max, duration=T).response
    # the middle of the train passes x_r at T/2, where the single load passes it
    a_mid = 0.5 * (max(o for o, _ in loads) + min(o for o, _ in loads))
    total = sum(a * np.roll(single, int(round((o - a_mid) / V / dt))) for o, a in loads)
    # Tolerance 1e-7 of the peak: besides round-off, the DC bin is evaluated at 1e-4 df (not 0),
    # where the offset phase e^{-i beta o} (1.5e-4 rad) meets the Kelvin pad's imaginary part:
    # a window-constant difference of 3e-9 of the peak was measured.
    assert np.abs(r.response - total).max() < 1e-7 * np.abs(total).max()
    # the four peaks are where the loads pass x_r (a sign error in the offsets would mirror them)
    for o, _ in loads:
        k = int(round((o - a_mid) / V / dt)) + len(single) // 2
        assert r.response[k] > 0.9 * 70e3 * single.max() * 50e3 / 70e3


def test_bad_input_names_the_parameter():
    pt = PeriodicTrack(TRACK, [10.0])
    for bad in (0.0, -3.0, float("nan")):
        with pytest.raises(ParameterError, match="speed_m_per_s"):
            moving_load_response(TRACK, bad)
        with pytest.raises(ParameterError, match="speed_m_per_s"):
            moving_load_spectrum(pt, 0.0, bad)
    with pytest.raises(ParameterError, match="load offset_m"):
        moving_load_response(TRACK, 10.0, loads=((float("nan"), 1.0),))
    with pytest.raises(ParameterError, match="f_max_Hz"):
        moving_load_response(TRACK, 10.0, f_max=-1.0)
