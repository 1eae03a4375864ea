"""Roughness spectra, generation and analysis, FRA irregularity and CSV profiles, each
checked against an independent value (second source, closed form, quadrature, Parseval)."""
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from curvedrail._validate import ParameterError
from curvedrail.vehicle.roughness import (FRA_A_V, BandSpectrum, RoughnessProfile, WheelRailRoughness,
                                  band_centre, band_edges, combine_spectra, fra_psd,
                                  fra_variance, generate_band_profile, generate_fra_profile,
                                  spectrum, third_octave_analysis)


def test_band_centres_follow_base_ten_nominal_labels():
    # nominal wavelength labels of the tables, mm: 10**(n/10) m rounds to them within 1.5 %
    nominal = {3: 2000, -4: 400, -5: 315, -9: 125, -19: 12.5, -25: 3.15, -31: 0.8}
    for n, mm in nominal.items():
        assert band_centre(n) * 1e3 == pytest.approx(mm, rel=0.015)
    lo, hi = band_edges(-4)
    assert lo / hi == pytest.approx(10 ** 0.1) and math.sqrt(lo * hi) == pytest.approx(band_centre(-4))


def test_iso3095_limit_equals_cnossos_class_E_on_common_bands():
    # two separately transcribed tables (ISO 3095 Figure 2 / CNOSSOS G-1b column E) agree
    iso, cn = spectrum("iso3095_2013"), spectrum("cnossos_rail_E")
    d = dict(zip(cn.bands, cn.levels_dB))
    assert len(iso.bands) == 22 and iso.bands[0] == -4 and iso.bands[-1] == -25
    assert [d[n] for n in iso.bands] == list(iso.levels_dB)
    assert spectrum("cnossos_rail_M").bands[0] == 3 and len(spectrum("cnossos_rail_M").bands) == 35
    assert len(spectrum("cnossos_wheel_disc").bands) == 32


def test_combining_two_equal_spectra_adds_3dB():
    a = spectrum("iso3095_2013")
    c = combine_spectra(a, a)
    assert np.array(c.levels_dB) == pytest.approx(np.array(a.levels_dB) + 10 * math.log10(2), abs=1e-12)
    # a band present in one spectrum only keeps its level
    w = spectrum("cnossos_wheel_cast_iron")
    cw = combine_spectra(a, w)
    assert dict(zip(cw.bands, cw.levels_dB))[0] == pytest.approx(2.2, abs=1e-12)


def test_generated_profile_matches_band_spectrum_within_1dB():
    sp = spectrum("iso3095_2013")
    dx = 0.5e-3                                           # Nyquist 1000 /m > 356 /m band edge
    s, r = generate_band_profile(sp, 200.0, dx, np.random.default_rng(20260101))
    L = third_octave_analysis(r, dx, sp.bands, segment_length_m=20.0)
    # required: within 1 dB in every band (Welch estimate, 19 averages, >= 12 bins per band)
    assert np.abs(L - np.array(sp.levels_dB)).max() < 1.0
    # Parseval, independent of any band analysis: variance = sum of band mean squares
    assert np.var(r) == pytest.approx(sp.total_rms_m() ** 2, rel=0.01)
    # second, filter-based analysis (6th-order Butterworth band-pass) on three bands; the
    # skirts of a Butterworth 1/3-octave filter pass ~0.5 dB of neighbouring bands
    for n in (-6, -14, -22):
        lw, sw = band_edges(n)
        sos = scipy.signal.butter(6, [1 / lw, 1 / sw], btype="band", fs=1 / dx, output="sos")
        y = scipy.signal.sosfiltfilt(sos, r)[20000:-20000]
        Lf = 10 * math.log10(np.mean(y ** 2) / 1e-12)
        assert Lf == pytest.approx(dict(zip(sp.bands, sp.levels_dB))[n], abs=1.0)


def test_fra_variance_closed_form_against_quadrature():
    for cls in range(1, 7):
        w1, w2 = 2 * math.pi / 50.0, 2 * math.pi / 1.0
        quad = scipy.integrate.quad(lambda w: fra_psd(w, cls), w1, w2, limit=200)[0]
        assert fra_variance(w1, w2, cls) == pytest.approx(quad, rel=1e-9)
    # units: cm^2 -> m^2; class 6 between 1 and 50 m wavelength is 2.3 mm rms (hand:
    # 0.25*0.0339*[1/w1 - 1/w2 - (atan(w2/wc) - atan(w1/wc))/wc] cm^2)
    w1, w2, wc = 2 * math.pi / 50, 2 * math.pi, 0.8245
    hand = 0.25 * 0.0339 * (1 / w1 - 1 / w2 - (math.atan(w2 / wc) - math.atan(w1 / wc)) / wc) * 1e-4
    assert fra_variance(w1, w2, 6) == pytest.approx(hand, rel=1e-12)
    assert math.sqrt(hand) == pytest.approx(2.3e-3, rel=0.01)
    # classes are ordered: lower class number = rougher track
    assert all(FRA_A_V[c] > FRA_A_V[c + 1] for c in range(1, 6))


def test_generated_fra_profile_variance_matches_analytic_integral():
    s, r = generate_fra_profile(5, 20000.0, 0.2, np.random.default_rng(7), 1.0, 50.0)
    w1, w2 = 2 * math.pi / 50.0, 2 * math.pi / 1.0
    # deterministic amplitudes: the variance is a Riemann sum of the PSD with dOmega =
    # 2 pi / 20 km; its error is dominated by the steep low end, ~ dOmega/(2 Omega1) = 0.13 %
    assert np.var(r) == pytest.approx(fra_variance(w1, w2, 5), rel=0.01)


def test_csv_round_trip_and_interpolation_per_wheel(tmp_path):
    s = np.linspace(0.0, 10.0, 101)
    prof = RoughnessProfile(s, 3e-6 * s + 1e-6)          # linear: interpolation is exact
    path = tmp_path / "rough.csv"
    prof.to_csv(path)
    assert path.read_text().splitlines()[0] == "position_m,roughness_m"
    back = RoughnessProfile.from_csv(path)
    wheels = np.array([9.87, 7.65, 2.2, 0.013])          # each wheel at its own position
    assert back(wheels) == pytest.approx(3e-6 * wheels + 1e-6, rel=1e-12)
    with pytest.raises(ValueError):
        back(np.array([10.5]))
    assert RoughnessProfile(s, s * 0 + 1.0, outside="zero")(np.array([-1.0, 5.0])) == pytest.approx([0.0, 1.0])
    per = RoughnessProfile(s[:-1], np.sin(2 * np.pi * s[:-1] / 10.0), outside="periodic")
    assert per(np.array([2.5 + 10.0, 2.5 - 30.0])) == pytest.approx([1.0, 1.0], abs=2e-3)


def test_wheel_plus_rail_roughness_adds_the_two():
    s = np.linspace(0.0, 100.0, 1001)
    rail = RoughnessProfile(s, 1e-6 * np.ones_like(s))
    c = 2 * math.pi * 0.42                                # wheel circumference
    sw = np.linspace(0.0, c, 200, endpoint=False)
    wheel = RoughnessProfile(sw, 2e-6 * np.sin(2 * np.pi * sw / c), outside="periodic")
    comb = WheelRailRoughness(rail, [wheel, wheel], s_start=np.array([50.0, 40.0]))
    out = comb(np.array([50.0 + c / 4 + 3 * c, 40.0]))
    assert out == pytest.approx([3e-6, 1e-6], abs=1e-9)


@pytest.mark.parametrize("call,name", [
    (lambda: spectrum("iso9999"), "spectrum"),
    (lambda: fra_psd(1.0, 7), "track_class"),
    (lambda: RoughnessProfile([0.0, 0.0, 1.0], [0.0, 0.0, 0.0]), "position_m"),
    (lambda: RoughnessProfile([0.0, 1.0], [0.0, float("nan")]), "roughness_m"),
    (lambda: generate_band_profile(spectrum("iso3095_2013"), -1.0, 1e-3, np.random.default_rng()), "length_m"),
    (lambda: BandSpectrum((1, 2), (0.0,)), "levels_dB"),
])
def test_bad_parameters_name_the_parameter(call, name):
    with pytest.raises(ParameterError, match=name):
        call()
