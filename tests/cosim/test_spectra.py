"""Tests of railcosim.output.spectra against closed forms, statistics and the IEC 61260-1 tables."""
import numpy as np
import pytest

from railcosim.output import spectra as sp

# Exact mid-band frequencies as printed (5 significant digits) in IEC 61260-1:2014 Annex E,
# base-10 one-third-octave bands, keyed by nominal frequency.
IEC_EXACT_HZ = {
    25: 25.119, 31.5: 31.623, 40: 39.811, 50: 50.119, 63: 63.096, 80: 79.433, 100: 100.00,
    125: 125.89, 160: 158.49, 200: 199.53, 250: 251.19, 315: 316.23, 400: 398.11, 500: 501.19,
    630: 630.96, 800: 794.33, 1000: 1000.0, 1250: 1258.9, 1600: 1584.9, 2000: 1995.3,
    2500: 2511.9, 3150: 3162.3, 4000: 3981.1, 5000: 5011.9, 6300: 6309.6, 8000: 7943.3,
    10000: 10000, 12500: 12589, 16000: 15849, 20000: 19953,
}
# Nominal frequencies below 25 Hz: the R10 preferred numbers of ISO 266 used by the standard.
NOMINAL_LOW_HZ = [1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20]


def test_band_centres_and_nominals_match_iec_table():
    b = sp.third_octave_bands(1.0, 20000.0)
    assert list(b.nominal_Hz) == NOMINAL_LOW_HZ + list(IEC_EXACT_HZ)
    assert b.label[:3] == ("1", "1.25", "1.6") and b.label[15] == "31.5" and b.label[-1] == "20000"
    # The table is rounded to 5 significant digits: half a unit in the 5th digit is 5e-5.
    for nom, exact in IEC_EXACT_HZ.items():
        i = list(b.nominal_Hz).index(nom)
        assert b.centre_Hz[i] == pytest.approx(exact, rel=5e-5)
    assert b.centre_Hz[list(b.nominal_Hz).index(31.5)] == pytest.approx(31.623, abs=5e-4)


def test_band_edges_formula_and_contiguity():
    b = sp.third_octave_bands(1.0, 5000.0)
    n = b.index
    np.testing.assert_allclose(b.centre_Hz, 1000.0 * 10.0 ** (n / 10.0), rtol=1e-14)
    np.testing.assert_allclose(b.lower_Hz, b.centre_Hz * 10.0 ** (-1 / 20), rtol=1e-14)
    np.testing.assert_allclose(b.upper_Hz, b.centre_Hz * 10.0 ** (1 / 20), rtol=1e-14)
    np.testing.assert_allclose(b.upper_Hz[:-1], b.lower_Hz[1:], rtol=1e-13)  # no gaps/overlaps
    # 1 kHz band: 891.25 Hz .. 1122.0 Hz (IEC 61260-1 edges, 5 digits).
    k = list(b.nominal_Hz).index(1000)
    assert b.lower_Hz[k] == pytest.approx(891.25, rel=5e-5)
    assert b.upper_Hz[k] == pytest.approx(1122.0, rel=5e-5)


def test_reference_levels():
    # ISO 1683: 1 m/s^2 rms is 20*log10(1/1e-6) = 120 dB exactly; the reference itself is 0 dB.
    assert sp.acceleration_level_dB(1.0) == pytest.approx(120.0, abs=1e-12)
    assert sp.acceleration_level_dB(1e-6) == pytest.approx(0.0, abs=1e-12)
    assert sp.level_dB(1e-9, sp.VELOCITY_REFERENCE_M_S) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("window, rel_tol, neighbour_max_dB", [
    # Rectangular window: the tone (20 s record, not bin-centred) leaks a sinc^2 tail; the
    # nearest outside edge is 69 bins away, leaking ~1/(pi^2*69) = 0.15 % of the power per
    # side -> band rms low by < 0.2 %; neighbours ~ -28 dB (so assert < -20 dB).
    ("boxcar", 2e-3, -20.0),
    # Hann: sidelobes decay as 1/k^6, leakage outside the band is negligible (< 1e-6).
    ("hann", 1e-5, -80.0),
])
def test_sine_at_band_centre(window, rel_tol, neighbour_max_dB):
    fs, A, fc = 1024.0, 2.0, 1000.0 * 10 ** (-15 / 10)  # 31.623 Hz, the 31.5 Hz band
    t = np.arange(int(20 * fs)) / fs
    L = sp.band_levels(A * np.sin(2 * np.pi * fc * t), fs, sp.third_octave_bands(20, 50),
                       window=window)
    i = L.bands.label.index("31.5")
    assert L.rms[i] == pytest.approx(A / np.sqrt(2), rel=rel_tol)
    assert L.level_dB[i] == pytest.approx(20 * np.log10(A / np.sqrt(2) / 1e-6), abs=0.02)
    others = np.delete(L.level_dB, i) - L.level_dB[i]
    assert np.all(others < neighbour_max_dB)


def test_white_noise_band_power_equals_psd_times_bandwidth():
    # Gaussian white noise of variance s^2 at fs has one-sided PSD 2 s^2/fs (units^2/Hz).
    rng = np.random.default_rng(1)
    fs, T, s = 2048.0, 100.0, 0.3
    x = s * rng.standard_normal(int(fs * T))
    b = sp.third_octave_bands(10.0, 800.0)
    L = sp.band_levels(x, fs, b)
    expected = 2 * s**2 / fs * b.bandwidth_Hz
    # A band holds B*T periodogram bins, each an independent chi^2_2/2 variate, so the band
    # power has relative standard deviation 1/sqrt(B*T) (2.1 % at 10 Hz, B*T = 232); allow 4 sigma.
    rel_sigma = 1.0 / np.sqrt(b.bandwidth_Hz * T)
    np.testing.assert_array_less(np.abs(L.rms**2 / expected - 1.0), 4 * rel_sigma)


def test_parseval_band_powers_sum_to_mean_square():
    # A random broadband signal built with all its content between 20 and 700 Hz: the bands
    # 20..800 Hz (edges 17.8 .. 891 Hz) cover it, so their powers must add up to mean(x^2),
    # computed in the time domain, to rounding (1e-10 relative).
    rng = np.random.default_rng(2)
    fs, N = 4096.0, 3 * 4096 + 7  # odd length: no Nyquist bin, bins not aligned with edges
    f = np.fft.rfftfreq(N, 1 / fs)
    X = (rng.standard_normal(len(f)) + 1j * rng.standard_normal(len(f))) * ((f >= 20) & (f <= 700))
    x = np.fft.irfft(X, N)
    L = sp.band_levels(x, fs, sp.third_octave_bands(20, 800))
    assert np.sum(L.rms**2) == pytest.approx(np.mean(x**2), rel=1e-10)
    # The same holds for a signal with a mean: the 0 Hz power is outside every band.
    L1 = sp.band_levels(x + 5.0, fs, sp.third_octave_bands(20, 800))
    assert np.sum(L1.rms**2) == pytest.approx(np.mean(x**2), rel=1e-10)


def test_pass_by_window_is_linear_average_over_window():
    # Sine of amplitude A only during 2 s of a 10 s record: over the window the band rms is
    # A/sqrt(2); over the whole record the mean square is diluted by 2/10 (closed form).
    fs, A = 2000.0, 1.5
    t = np.arange(int(10 * fs)) / fs
    fc = 1000.0 * 10 ** (-2 / 10)  # 630 Hz band, 630.96 Hz
    x = np.where((t >= 4.0) & (t < 6.0), A * np.sin(2 * np.pi * fc * t), 0.0)
    b = sp.third_octave_bands(630, 630)
    # Tolerance 1 %: the gated tone's spectrum has sinc^2 tails (2 s window, bins 0.5 Hz);
    # the band edges lie 69 Hz away, leaking < 0.2 % of the power.
    win = sp.band_levels(x, fs, b, t_range_s=(4.0, 6.0))
    assert win.rms[0] == pytest.approx(A / np.sqrt(2), rel=1e-2)
    assert win.duration_s == pytest.approx(2.0)
    whole = sp.band_levels(x, fs, b)
    assert whole.rms[0] == pytest.approx(A / np.sqrt(2) * np.sqrt(0.2), rel=1e-2)
    assert "linear" in win.averaging


def test_unresolved_and_above_nyquist_bands_are_nan():
    fs = 1000.0
    x = np.random.default_rng(3).standard_normal(2000)  # 2 s: bins 0.5 Hz
    L = sp.band_levels(x, fs, sp.third_octave_bands(1, 500))
    b = L.bands
    bad = (b.bandwidth_Hz < 0.5) | (b.upper_Hz > 500.0)
    assert np.all(np.isnan(L.rms[bad])) and np.all(np.isfinite(L.rms[~bad]))
    assert b.label[0] == "1" and bad[0] and bad[-1]  # 1 Hz: B = 0.23 Hz; 500 Hz: upper 561 Hz


def test_psd_of_white_noise_and_its_integral():
    rng = np.random.default_rng(4)
    fs, s = 1000.0, 2.0
    x = s * rng.standard_normal(200_000)
    f, p = sp.psd(x, fs, segment_s=1.0)
    # Welch with 399 half-overlapping Hann segments: each bin's relative std is about
    # 1/sqrt(399 * 0.95) ~ 5 % (overlap correlation for Hann at 50 % is ~0.17); the mean over
    # 499 interior bins has relative std < 0.3 %; allow 1.5 %.
    interior = (f > 5) & (f < 495)
    assert np.mean(p[interior]) == pytest.approx(2 * s**2 / fs, rel=1.5e-2)
    # Integral of the PSD is the variance (Hann scaling keeps power), sample variance: 0.3 %.
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=1e-2)


def test_band_power_from_psd_of_flat_spectrum_is_bandwidth():
    # A flat PSD of 1 unit^2/Hz integrates to the band width exactly, bins split at edges.
    f = np.arange(0, 1000.0, 0.37)
    b = sp.third_octave_bands(5, 500)
    np.testing.assert_allclose(sp.band_power_from_psd(f, np.ones_like(f), b), b.bandwidth_Hz,
                               rtol=1e-12)


def test_rms_peak_of_sine():
    fs, A = 1000.0, 3.0
    t = np.arange(1000) / fs
    x = A * np.sin(2 * np.pi * 10 * t + 0.3)  # 10 whole periods: rms = A/sqrt(2) exactly
    assert sp.rms(x) == pytest.approx(A / np.sqrt(2), rel=1e-12)
    # Sample at 1 kHz lands within 2*pi*10/1000/2 rad of the crest: peak >= A*cos(0.0315).
    assert A * np.cos(np.pi * 10 / fs) <= sp.peak(x) <= A


def test_running_rms_exponential_step_and_sine():
    fs, tau = 1000.0, 0.125
    x = np.full(2000, 2.0)
    r = sp.running_rms(x, fs, tau)
    k = np.arange(len(x))
    # A constant c switched on at sample 0: ms[k] = c^2 (1 - exp(-(k+1)/(fs tau))), exactly.
    np.testing.assert_allclose(r, 2.0 * np.sqrt(1 - np.exp(-(k + 1) / (fs * tau))), rtol=1e-12)
    # Sine A at f after 10 tau: x^2 = A^2/2 (1 - cos 2wt); the low pass leaves a ripple of
    # relative amplitude 1/sqrt(1 + (2 w tau)^2) on ms, i.e. 0.64 % at 20 Hz, tau 0.125 s.
    A, f = 1.0, 20.0
    t = np.arange(int(3 * fs)) / fs
    r = sp.running_rms(A * np.sin(2 * np.pi * f * t), fs, tau)[int(10 * tau * fs):]
    ripple = 1 / np.sqrt(1 + (2 * 2 * np.pi * f * tau) ** 2)
    assert np.all(np.abs(r**2 / (A**2 / 2) - 1) <= ripple * 1.01 + np.exp(-10))


def test_running_rms_rectangular():
    fs, A = 1000.0, 1.0
    t = np.arange(3000) / fs
    x = A * np.sin(2 * np.pi * 5 * t)
    r = sp.running_rms(x, fs, 1.0, kind="rectangular")
    # Once the 1 s window is full it spans 5 whole periods: rms A/sqrt(2) to rounding.
    np.testing.assert_allclose(r[999:], A / np.sqrt(2), rtol=1e-9)
    assert r[0] == pytest.approx(0.0, abs=1e-15)  # first sample sin(0) = 0


def test_dominant_bands_order():
    fs = 4096.0
    t = np.arange(int(10 * fs)) / fs
    amps = {"63": 1.0, "250": 3.0, "1000": 0.5, "40": 0.1}
    x = sum(a * np.sin(2 * np.pi * float(k) * t) for k, a in amps.items())
    L = sp.band_levels(x, fs, sp.third_octave_bands(20, 1600), window="hann")
    top = sp.dominant_bands(L, 3)
    assert [lab for lab, _, _ in top] == ["250", "63", "1000"]
    # Level of the leading band: 20 log10(3/sqrt(2)/1e-6) = 126.53 dB (Hann: leakage < 1e-5).
    assert top[0][2] == pytest.approx(20 * np.log10(3 / np.sqrt(2) / 1e-6), abs=1e-3)


@pytest.mark.parametrize("f_Hz", [50.0, 500.0])
def test_derivatives_against_closed_form(f_Hz):
    fs = 10000.0
    h, w = 1 / fs, 2 * np.pi * f_Hz
    t = np.arange(4000) * h
    a_exact = -w**2 * np.sin(w * t)
    # Interior gains derived analytically for the stencils (not from the code): central first
    # difference sin(wh)/(wh); three-point second difference (sin(wh/2)/(wh/2))^2.
    a_v = sp.velocity_to_acceleration(w * np.cos(w * t), fs)
    np.testing.assert_allclose(a_v[1:-1], np.sin(w * h) / (w * h) * a_exact[1:-1],
                               atol=1e-9 * w**2)
    a_u = sp.displacement_to_acceleration(np.sin(w * t), fs)
    np.testing.assert_allclose(a_u[1:-1], (np.sin(w * h / 2) / (w * h / 2)) ** 2 * a_exact[1:-1],
                               atol=1e-7 * w**2)
    # Documented accuracy: relative error about (wh)^2/6 and (wh)^2/12 (x1.1 for the next term);
    # the second-order end stencils err by O((wh)^2) too: allow (wh)^2 there.
    peak = w**2
    assert np.max(np.abs(a_v[1:-1] - a_exact[1:-1])) <= 1.1 * (w * h) ** 2 / 6 * peak
    assert np.max(np.abs(a_u[1:-1] - a_exact[1:-1])) <= 1.1 * (w * h) ** 2 / 12 * peak
    for a in (a_v, a_u):
        assert abs(a[0] - a_exact[0]) <= (w * h) ** 2 * peak
        assert abs(a[-1] - a_exact[-1]) <= (w * h) ** 2 * peak


def test_numpy_periodogram_equals_scipy_signal():
    # The band levels' periodogram is numpy.fft for the rectangular and Hann windows (to keep
    # scipy.signal's import out of every run). Reference: scipy.signal.periodogram with the same
    # settings, odd and even lengths (the Nyquist bin is not doubled). Same formula, another FFT
    # and summation order: 1e-12 of the largest bin.
    from scipy import signal

    rng = np.random.default_rng(4)
    for n in (999, 1000):
        x = rng.standard_normal(n) + 0.3
        for window in ("boxcar", "hann"):
            f, p = sp._periodogram(x, 2000.0, window)
            f_ref, p_ref = signal.periodogram(x, fs=2000.0, window=window, detrend=False, scaling="density")
            np.testing.assert_allclose(f, f_ref, rtol=1e-14)
            np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-12 * p_ref.max())
