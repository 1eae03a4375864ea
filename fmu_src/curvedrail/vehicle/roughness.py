"""Wheel/rail roughness and long-wave track irregularity.

Bands.  1/3-octave wavelength bands in base 10: band n has the centre wavelength
lambda_n = 10**(n/10) m and the edges lambda_n * 10**(-1/20), lambda_n * 10**(+1/20).
Nominal labels: n = 3 -> 2000 mm, n = -4 -> 400 mm (40 cm), n = -31 -> 0.8 mm.
A band level is L = 10 log10(r_rms^2 / r_0^2), r_0 = 1 um, with r_rms the rms roughness
in that band (dB re 1 um).

Sources of the tables (dB re 1 um):
* EN ISO 3095:2013, Figure 2, limit of rail roughness for the reference track, 40 cm to
  0.315 cm (22 bands).  Numbers as transcribed from the printed figure labels in the
  phonometry project (jmrplens/phonometry, tests/reference_data/rolling_stock_noise.py,
  FIGURE_2_LIMIT_DB), which checks them against the second printing in EN 15610:2009
  Annex B.9.2; the same numbers are the "EN ISO 3095:2013" column of CNOSSOS-EU Table G-1b.
* CNOSSOS-EU, Directive (EU) 2015/996 Appendix G as amended by Commission Delegated
  Directive (EU) 2021/1226 Annex point (20)(a): Table G-1b rail roughness L_r,TR,i,
  classes E ("EN ISO 3095:2013, well maintained and very smooth") and M ("average
  network, normally maintained smooth"), 2000 mm to 0.8 mm (35 bands).  Cross-checked
  between two independent transcriptions: phonometry (src .../cnossos railway module,
  _TABLE_G1B) and NoiseModelling (Universite-Gustave-Eiffel/NoiseModelling,
  noisemodelling-emission/.../railway/RailwayEmissionCnossos.json, Track/RailRoughness
  EU3, EU4); they agree to 0.05 dB.  The 2015/996 original (legislation.gov.uk
  eudr/2015/996 Appendix G) prints a different M column (11.0 dB at 1000 mm); 2021/1226
  replaced it.
* CNOSSOS-EU Table G-1a wheel roughness L_r,VEH,i (not replaced by 2021/1226): cast-iron
  tread brake, composite brake, disc brake, 1000 mm to 0.8 mm (32 bands; printed labels
  120, 12, 3.2 and 1.2 mm are the 125, 12.5, 3.15 and 1.25 mm bands).  Checked between
  legislation.gov.uk (2015/996 Appendix G, Table G-1), phonometry (_TABLE_G1A) and
  NoiseModelling (WheelRoughness EU3-EU5, agree to 0.05 dB).

Long-wave irregularity (US FRA, as used by Zhai and many Chinese codes):
S_v(Omega) = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2)), k = 0.25,
Omega_c = 0.8245 rad/m, A_v in cm^2 rad/m, S_v in cm^2/(rad/m), Omega in rad/m.  Read as a
ONE-SIDED PSD in angular wavenumber: variance = integral of S_v over Omega > 0.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np

from .._validate import ParameterError, finite_array, positive

R0 = 1e-6  # m, reference roughness of the band levels

# ----------------------------------------------------------------------------------------
# Band tables: (first band index n, levels in dB re 1 um from long to short wavelength)
# ----------------------------------------------------------------------------------------
_ISO3095 = (-4, (17.1, 15.0, 13.0, 11.0, 9.0, 7.0, 4.9, 2.9, 0.9, -1.1, -3.2,
                 -5.0, -5.6, -6.2, -6.8, -7.4, -8.0, -8.6, -9.2, -9.8, -10.4, -11.0))
_CNOSSOS_RAIL_E = (3, (17.1, 17.1, 17.1, 17.1, 17.1, 17.1, 17.1, 17.1, 15.0, 13.0, 11.0, 9.0,
                       7.0, 4.9, 2.9, 0.9, -1.1, -3.2, -5.0, -5.6, -6.2, -6.8, -7.4, -8.0,
                       -8.6, -9.2, -9.8, -10.4, -11.0, -11.6, -12.2, -12.8, -13.4, -14.0,
                       -14.0))
_CNOSSOS_RAIL_M = (3, (35.0, 31.0, 28.0, 25.0, 23.0, 20.0, 17.0, 13.5, 10.5, 9.0, 6.5, 5.5,
                       5.0, 3.5, 2.0, 0.1, -0.2, -0.3, -0.8, -3.0, -5.0, -7.0, -8.0, -9.0,
                       -10.0, -12.0, -13.0, -14.0, -15.0, -16.0, -17.0, -18.0, -19.0, -19.0,
                       -19.0))
_CNOSSOS_WHEEL_CAST_IRON = (0, (2.2, 2.2, 2.2, 2.2, 2.2, 2.2, 2.2, 2.2, 2.4, 0.6, 2.6, 5.8, 8.8,
                                11.1, 11.0, 9.8, 7.5, 5.1, 3.0, 1.3, 0.2, -0.7, -1.2, -1.0, 0.3,
                                0.2, 1.3, 3.1, 3.1, 3.1, 3.1, 3.1))
_CNOSSOS_WHEEL_COMPOSITE = (0, (-4.0, -4.0, -4.0, -4.0, -4.0, -4.0, -4.0, -4.0, -4.0, -4.0, -4.0,
                                -4.3, -4.6, -4.9, -5.2, -6.3, -6.8, -7.2, -7.3, -7.3, -7.1, -6.9,
                                -6.7, -6.0, -3.7, -2.4, -2.6, -2.5, -2.5, -2.5, -2.5, -2.5))
_CNOSSOS_WHEEL_DISC = (0, (-5.9, -5.9, -5.9, -5.9, -5.9, -5.9, 2.3, 2.8, 2.6, 1.2, 2.1, 0.9, -0.3,
                           -1.6, -2.9, -4.9, -7.0, -8.6, -9.3, -9.5, -10.1, -10.3, -10.3, -10.8,
                           -10.9, -9.5, -9.5, -9.5, -9.5, -9.5, -9.5, -9.5))

SPECTRA = {
    "iso3095_2013": _ISO3095,
    "cnossos_rail_E": _CNOSSOS_RAIL_E,
    "cnossos_rail_M": _CNOSSOS_RAIL_M,
    "cnossos_wheel_cast_iron": _CNOSSOS_WHEEL_CAST_IRON,
    "cnossos_wheel_composite": _CNOSSOS_WHEEL_COMPOSITE,
    "cnossos_wheel_disc": _CNOSSOS_WHEEL_DISC,
}

FRA_A_V = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}  # cm^2 rad/m
FRA_OMEGA_C = 0.8245  # rad/m
FRA_K = 0.25


@dataclass(frozen=True)
class BandSpectrum:
    """A 1/3-octave wavelength-band spectrum: band indices n (lambda = 10**(n/10) m) and
    levels (dB re 1 um)."""

    bands: tuple
    levels_dB: tuple

    def __post_init__(self):
        b = np.asarray(self.bands)
        if b.ndim != 1 or b.size == 0 or np.any(b != np.round(b)):
            raise ParameterError(f"bands = {self.bands!r} is invalid: must be integers")
        lv = finite_array("levels_dB", self.levels_dB)
        if lv.size != b.size:
            raise ParameterError(f"levels_dB has {lv.size} values, must have {b.size} (one per band)")
        object.__setattr__(self, "bands", tuple(int(x) for x in b))
        object.__setattr__(self, "levels_dB", tuple(float(x) for x in lv))

    @property
    def wavelengths_m(self) -> np.ndarray:
        """Exact centre wavelengths 10**(n/10) (m)."""
        return band_centre(np.array(self.bands))

    @property
    def rms_m(self) -> np.ndarray:
        """rms roughness in each band (m)."""
        return R0 * 10 ** (np.array(self.levels_dB) / 20)

    def total_rms_m(self) -> float:
        """rms roughness over all bands (m)."""
        return float(np.sqrt(np.sum(self.rms_m ** 2)))


def band_centre(n):
    """Centre wavelength (m) of 1/3-octave band n: 10**(n/10)."""
    return 10.0 ** (np.asarray(n, float) / 10)


def band_edges(n):
    """(long, short) edge wavelengths (m) of band n: 10**(n/10 +- 1/20)."""
    c = band_centre(n)
    return c * 10 ** 0.05, c * 10 ** -0.05


def spectrum(name: str) -> BandSpectrum:
    """A tabulated band spectrum by name (see ``SPECTRA``)."""
    if name not in SPECTRA:
        raise ParameterError(f"spectrum = {name!r} is invalid: must be one of {sorted(SPECTRA)}")
    n0, lv = SPECTRA[name]
    return BandSpectrum(tuple(range(n0, n0 - len(lv), -1)), lv)


def combine_spectra(*spectra: BandSpectrum) -> BandSpectrum:
    """Energy sum of spectra (e.g. wheel + rail) on the union of their bands; a band missing
    from a spectrum contributes nothing: L = 10 log10(sum 10**(L_j/10))."""
    energy = {}
    for sp in spectra:
        for n, L in zip(sp.bands, sp.levels_dB):
            energy[n] = energy.get(n, 0.0) + 10 ** (L / 10)
    bands = sorted(energy, reverse=True)
    return BandSpectrum(tuple(bands), tuple(10 * math.log10(energy[n]) for n in bands))


# ----------------------------------------------------------------------------------------
# Long-wave irregularity, US FRA
# ----------------------------------------------------------------------------------------
def fra_psd(omega_rad_m, track_class: int = 6, k: float = FRA_K):
    """FRA vertical-profile PSD S_v (m^2/(rad/m), one-sided) at angular wavenumber Omega
    (rad/m): k A_v Omega_c^2/(Omega^2 (Omega^2+Omega_c^2)) * 1e-4 (cm^2 -> m^2)."""
    A = _fra_A(track_class)
    w = np.asarray(omega_rad_m, float)
    with np.errstate(divide="ignore"):
        return 1e-4 * k * A * FRA_OMEGA_C ** 2 / (w ** 2 * (w ** 2 + FRA_OMEGA_C ** 2))


def fra_variance(omega1, omega2, track_class: int = 6, k: float = FRA_K) -> float:
    """Variance (m^2) of the FRA profile between Omega1 and Omega2 (rad/m), closed form:
    1e-4 k A_v [1/Omega - atan(Omega/Omega_c)/Omega_c] from Omega2 to Omega1."""
    A = _fra_A(track_class)
    prim = lambda w: -1.0 / w - math.atan(w / FRA_OMEGA_C) / FRA_OMEGA_C  # noqa: E731
    return 1e-4 * k * A * (prim(omega2) - prim(omega1))


def _fra_A(track_class):
    if track_class not in FRA_A_V:
        raise ParameterError(f"track_class = {track_class!r} is invalid: must be an integer in 1..6")
    return FRA_A_V[track_class]


# ----------------------------------------------------------------------------------------
# Random profiles
# ----------------------------------------------------------------------------------------
def band_psd(spec: BandSpectrum):
    """One-sided PSD (m^2/(rad/m)) as a function of Omega (rad/m) that is flat within each
    band and carries the band's mean square r_rms^2; zero outside the bands."""
    n = np.array(spec.bands)
    lo_w, hi_w = band_edges(n)                    # long, short edges (m)
    om_lo, om_hi = 2 * np.pi / lo_w, 2 * np.pi / hi_w
    dens = spec.rms_m ** 2 / (om_hi - om_lo)
    order = np.argsort(om_lo)
    om_lo, om_hi, dens = om_lo[order], om_hi[order], dens[order]

    def psd(omega):
        w = np.asarray(omega, float)
        i = np.searchsorted(om_lo, w, side="right") - 1
        ok = (i >= 0) & (w < om_hi[np.clip(i, 0, None)])
        return np.where(ok, dens[np.clip(i, 0, None)], 0.0)

    return psd


def generate_profile(psd, length_m: float, dx_m: float, rng: np.random.Generator,
                     omega_min: float = 0.0, omega_max: float = np.inf):
    """Random profile r(s) (m) on s = 0, dx, ..., (N-1) dx with one-sided PSD ``psd(Omega)``
    (m^2/(rad/m)), by spectral synthesis: r = sum_k A_k cos(Omega_k s + phi_k) with
    Omega_k = 2 pi k / L, A_k = sqrt(2 S(Omega_k) dOmega), phases uniform (``rng``).
    The profile is periodic with period L = N dx.  Returns (s, r)."""
    L, dx = positive("length_m", length_m), positive("dx_m", dx_m)
    N = int(round(L / dx))
    if N < 4:
        raise ParameterError(f"length_m = {length_m!r} is invalid: must be >= 4 dx_m")
    L = N * dx
    om = 2 * np.pi * np.arange(N // 2 + 1) / L
    S = np.zeros_like(om)
    sel = (om > 0) & (om >= omega_min) & (om <= omega_max)
    S[sel] = psd(om[sel])
    if N % 2 == 0:
        S[-1] = 0.0                               # Nyquist bin: keep a real cosine series
    A = np.sqrt(2 * S * (2 * np.pi / L))
    X = 0.5 * N * A * np.exp(1j * rng.uniform(0, 2 * np.pi, om.size))
    r = np.fft.irfft(X, n=N)
    return np.arange(N) * dx, r


def generate_band_profile(spec: BandSpectrum, length_m, dx_m, rng):
    """Random profile (s, r) (m) with the band spectrum ``spec`` (see :func:`generate_profile`).
    Bands beyond the Nyquist wavenumber pi/dx are lost: choose dx below half the shortest
    band's short edge."""
    return generate_profile(band_psd(spec), length_m, dx_m, rng)


def generate_fra_profile(track_class, length_m, dx_m, rng, wavelength_min_m=1.0,
                         wavelength_max_m=50.0, k=FRA_K):
    """Random FRA long-wave profile (s, r) (m) limited to the given wavelength range (m)."""
    lmin, lmax = positive("wavelength_min_m", wavelength_min_m), positive("wavelength_max_m", wavelength_max_m)
    return generate_profile(lambda w: fra_psd(w, track_class, k), length_m, dx_m, rng,
                            2 * np.pi / lmax, 2 * np.pi / lmin)


# ----------------------------------------------------------------------------------------
# Band analysis
# ----------------------------------------------------------------------------------------
def third_octave_analysis(r_m, dx_m: float, bands, segment_length_m: float = 10.0):
    """1/3-octave band levels (dB re 1 um) of profile ``r_m`` sampled at ``dx_m`` (m):
    Welch PSD (Hann window, 50 % overlap, linear detrend per segment) integrated over each
    band's wavenumber range, bins weighted by the fraction of their width inside the band."""
    dx = positive("dx_m", dx_m)
    r = np.asarray(r_m, float)
    nseg = min(r.size, int(round(segment_length_m / dx)))
    import scipy.signal          # here: the vehicle FMU does not need it to run

    nu, P = scipy.signal.welch(r, fs=1.0 / dx, window="hann", nperseg=nseg, detrend="linear",
                               scaling="density")   # P: m^2/(cycle/m), one-sided
    dnu = nu[1] - nu[0]
    lo_b, hi_b = nu - dnu / 2, nu + dnu / 2
    out = []
    for n in np.atleast_1d(bands):
        lw, sw = band_edges(n)
        a, b = 1.0 / lw, 1.0 / sw                 # band edges in cycles/m
        frac = np.clip((np.minimum(hi_b, b) - np.maximum(lo_b, a)) / dnu, 0.0, 1.0)
        ms = np.sum(P * frac) * dnu
        out.append(10 * np.log10(ms / R0 ** 2) if ms > 0 else -np.inf)
    return np.array(out)


# ----------------------------------------------------------------------------------------
# Profiles along the track
# ----------------------------------------------------------------------------------------
class RoughnessProfile:
    """Roughness r(s) (m, positive = bump) tabulated at positions s (m), linearly
    interpolated.  Outside [s[0], s[-1]], ``outside`` = 'error' (default) raises, 'zero'
    gives 0, 'periodic' repeats the table with period s[-1] - s[0] + (s[1] - s[0])."""

    def __init__(self, position_m, roughness_m, outside: str = "error"):
        s = finite_array("position_m", position_m)
        r = finite_array("roughness_m", roughness_m)
        if s.size != r.size or s.size < 2:
            raise ParameterError(f"position_m and roughness_m have {s.size} and {r.size} values: "
                                 "must be equal and >= 2")
        if np.any(np.diff(s) <= 0):
            raise ParameterError("position_m is invalid: must be strictly increasing")
        if outside not in ("error", "zero", "periodic"):
            raise ParameterError(f"outside = {outside!r} is invalid: must be 'error', 'zero' or 'periodic'")
        self.s, self.r, self.outside = s, r, outside
        self.period = s[-1] - s[0] + (s[1] - s[0])
        self._s_closed = np.append(s, s[0] + self.period)    # one period, closed (periodic lookup)
        self._r_closed = np.append(r, r[0])

    @classmethod
    def from_csv(cls, path, outside: str = "error") -> "RoughnessProfile":
        """Read a CSV with header columns ``position_m`` and ``roughness_m``."""
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        if not rows or "position_m" not in rows[0] or "roughness_m" not in rows[0]:
            raise ParameterError(f"roughness file {path!s} is invalid: needs columns position_m, roughness_m")
        return cls([float(x["position_m"]) for x in rows], [float(x["roughness_m"]) for x in rows], outside)

    def to_csv(self, path) -> None:
        """Write the profile as CSV (columns position_m, roughness_m)."""
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["position_m", "roughness_m"])
            for a, b in zip(self.s, self.r):
                w.writerow([repr(float(a)), repr(float(b))])

    def __call__(self, position_m):
        """r at arbitrary positions (m), e.g. one per wheel."""
        x = np.asarray(position_m, float)
        if self.outside == "periodic":
            xs = self.s[0] + np.mod(x - self.s[0], self.period)
            return np.interp(xs, self._s_closed, self._r_closed)
        inside = (x >= self.s[0]) & (x <= self.s[-1])
        if self.outside == "error" and not np.all(inside):
            raise ValueError(f"position outside the roughness profile [{self.s[0]}, {self.s[-1]}] m")
        return np.where(inside, np.interp(x, self.s, self.r), 0.0)


class WheelRailRoughness:
    """Combined roughness seen by each wheel: rail profile at the wheel's position plus an
    optional wheel profile (periodic with the wheel circumference) at the distance the wheel
    has rolled since the start position ``s_start`` (m, one per wheel)."""

    def __init__(self, rail: RoughnessProfile | None, wheels=None, s_start=None):
        self.rail = rail
        self.wheels = wheels
        self.s_start = None if s_start is None else np.asarray(s_start, float)

    def __call__(self, wheel_positions_m):
        """Combined roughness (m) per wheel at the given wheel positions (m)."""
        x = np.asarray(wheel_positions_m, float)
        r = np.zeros_like(x) if self.rail is None else self.rail(x)
        if self.wheels is not None:
            d = x - (self.s_start if self.s_start is not None else 0.0)
            r = r + np.array([w(di) for w, di in zip(self.wheels, d)])
        return r
