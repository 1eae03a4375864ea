"""Rail vibration post-processing: 1/3-octave band levels, PSD, rms, running rms, derivatives.

Bands are the base-10 one-third-octave bands of IEC 61260-1:2014: exact mid-band frequencies
f_m = 1000 Hz * 10^(n/10), edges f_m * 10^(-1/20) and f_m * 10^(+1/20), nominal labels from the
R10 series (1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8 per decade; IEC 61260-1 Annex E, ISO 266).
Levels are L = 20 log10(x_rms / x_ref) dB with the ISO 1683:2015 references (acceleration
1e-6 m/s^2, velocity 1e-9 m/s, displacement 1e-12 m).

Method: FFT band integration. The averaging window (the whole record, or a time range such as
the pass-by) is transformed once (one-sided periodogram, rectangular window by default); each
band's mean square is the integral of that spectrum between the exact band edges, with the two
bins cut by an edge split in proportion to their overlap. With the rectangular window this is
the *linear (equal-weight) time average* over the window, and by Parseval the band powers of a
signal whose content lies inside the covered bands add up exactly to its mean square. The bands
are therefore ideal (brick-wall) band-pass filters, the response that the IEC 61260-1 class-1
tolerance masks surround; this is not a real-time filter bank, and a pure tone within a few
frequency bins of an edge is split between the two bands rather than attenuated by a filter
skirt. The resolution is 1/T for a window of T seconds: bands narrower than `min_bins` bins
(default one bin, i.e. T >= 4.3 periods of the mid-band frequency) and bands reaching above the
Nyquist frequency are returned as NaN instead of a number that means little.

Why no library: `acoustics` (python-acoustics, last release 0.2.6 in 2022, repository archived)
is unmaintained; its maintained fork `acoustic-toolbox` (0.2.2) pulls in pandas, numba,
pysoundfile, pyoctaveband, tabulate and six for what is here a few lines, designs its Butterworth
band filters at the full sampling rate without decimation (ill-conditioned for 1-20 Hz bands at
the co-simulation's kHz rates) and bins its FFT band sums by whole bins; `phonometry` (the IEC
61260-1 successor of PyOctaveBand, which is now a shim for it) needs Python >= 3.13 while this
project supports 3.11. So this module builds on numpy.fft and scipy.signal only. The rectangular
and Hann periodograms of the band levels are numpy.fft directly: importing scipy.signal costs
about 0.9 s and 0.2 s more at the interpreter's exit, a tenth of the demo's whole job;
`tests/cosim/test_spectra.py` checks them against scipy.signal.periodogram.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ACCELERATION_REFERENCE_M_S2",
    "VELOCITY_REFERENCE_M_S",
    "DISPLACEMENT_REFERENCE_M",
    "ThirdOctaveBands",
    "BandLevels",
    "third_octave_bands",
    "level_dB",
    "acceleration_level_dB",
    "band_power_from_psd",
    "band_levels",
    "psd",
    "rms",
    "peak",
    "running_rms",
    "dominant_bands",
    "velocity_to_acceleration",
    "displacement_to_acceleration",
]

ACCELERATION_REFERENCE_M_S2 = 1e-6
"""Reference acceleration of ISO 1683:2015 (m/s^2)."""
VELOCITY_REFERENCE_M_S = 1e-9
"""Reference velocity of ISO 1683:2015 (m/s)."""
DISPLACEMENT_REFERENCE_M = 1e-12
"""Reference displacement of ISO 1683:2015 (m)."""

_R10_MANTISSAS = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)
_HALF_BAND = 10.0 ** (1.0 / 20.0)


@dataclass(frozen=True)
class ThirdOctaveBands:
    """Base-10 one-third-octave bands of IEC 61260-1; index n gives f_m = 1000*10^(n/10) Hz."""

    index: np.ndarray
    centre_Hz: np.ndarray
    lower_Hz: np.ndarray
    upper_Hz: np.ndarray
    nominal_Hz: np.ndarray
    label: tuple

    def __len__(self) -> int:
        return len(self.index)

    @property
    def bandwidth_Hz(self) -> np.ndarray:
        """Band widths upper - lower (Hz), 0.2316 times the mid-band frequency."""
        return self.upper_Hz - self.lower_Hz


def third_octave_bands(f_min_Hz: float = 1.0, f_max_Hz: float = 5000.0) -> ThirdOctaveBands:
    """Bands whose nominal mid-band frequency lies in [f_min_Hz, f_max_Hz] (IEC 61260-1, base 10)."""
    if not (0.0 < f_min_Hz <= f_max_Hz):
        raise ValueError(f"need 0 < f_min_Hz <= f_max_Hz, got f_min_Hz={f_min_Hz}, f_max_Hz={f_max_Hz}")
    # Nominal and exact mid-band frequencies differ by < 3 %, a tenth of a band: round the index.
    n0 = int(np.round(10.0 * np.log10(f_min_Hz / 1000.0)))
    n1 = int(np.round(10.0 * np.log10(f_max_Hz / 1000.0)))
    n = np.arange(n0, n1 + 1)
    nominal = np.array([float(f"{_R10_MANTISSAS[k % 10] * 10.0 ** (3 + k // 10):.3g}") for k in n])
    keep = (nominal >= f_min_Hz * (1 - 1e-12)) & (nominal <= f_max_Hz * (1 + 1e-12))
    n, nominal = n[keep], nominal[keep]
    centre = 1000.0 * 10.0 ** (n / 10.0)
    labels = tuple(f"{v:g}" for v in nominal)
    return ThirdOctaveBands(n, centre, centre / _HALF_BAND, centre * _HALF_BAND, nominal, labels)


def level_dB(x_rms, ref: float = ACCELERATION_REFERENCE_M_S2):
    """Level 20*log10(x_rms/ref) in dB; -inf for zero; ref defaults to 1e-6 m/s^2 (ISO 1683)."""
    x = np.asarray(x_rms, dtype=float)
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(x / ref)


def acceleration_level_dB(a_rms_m_s2):
    """Acceleration level L_a = 20*log10(a_rms / 1e-6 m/s^2) in dB (ISO 1683:2015)."""
    return level_dB(a_rms_m_s2, ACCELERATION_REFERENCE_M_S2)


def band_power_from_psd(f_Hz, psd_per_Hz, bands: ThirdOctaveBands) -> np.ndarray:
    """Band mean squares (units^2) integrated from a one-sided PSD (units^2/Hz) on a grid 0, df, 2df, ...

    scipy.signal's one-sided convention: psd[k]*df is the power of bin k (so sum(psd)*df is
    the mean square). That power is spread evenly over [f_k - df/2, f_k + df/2] ([0, df/2]
    for the 0 Hz bin); bins cut by a band edge contribute in proportion to their overlap.
    Bands reaching above the last bin boundary are NaN.
    """
    f = np.asarray(f_Hz, dtype=float)
    p = np.asarray(psd_per_Hz, dtype=float)
    if f.ndim != 1 or f.shape != p.shape or len(f) < 2 or f[0] != 0.0:
        raise ValueError("f_Hz must be a 1-D grid starting at 0 Hz, the same shape as psd_per_Hz")
    df = f[1] - f[0]
    if not np.allclose(np.diff(f), df, rtol=1e-9, atol=0.0):
        raise ValueError("f_Hz must be uniformly spaced")
    bounds = np.concatenate(([0.0], f[1:] - 0.5 * df, [f[-1] + 0.5 * df]))
    cum = np.concatenate(([0.0], np.cumsum(p * df)))
    power = np.interp(bands.upper_Hz, bounds, cum) - np.interp(bands.lower_Hz, bounds, cum)
    power[bands.upper_Hz > bounds[-1] * (1 + 1e-12)] = np.nan
    return power


def _periodogram(x: np.ndarray, fs_Hz: float, window: str):
    """One-sided periodogram (units^2/Hz) of x; its integral is the window-weighted mean square.

    scipy.signal.periodogram(x, fs_Hz, window, detrend=False, scaling='density'): for 'boxcar'
    and 'hann' (periodic, as scipy.signal.get_window makes it) computed here with numpy.fft,
    p_k = c_k |X_k|^2 / (fs sum w^2), c_k = 2 but for 0 Hz and the Nyquist bin; other windows
    through scipy.signal."""
    n = len(x)
    if window in ("boxcar", "hann"):
        w = np.ones(n) if window == "boxcar" else 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)
        p = np.abs(np.fft.rfft(x * w)) ** 2 / (fs_Hz * np.sum(w * w))
        p[1:n // 2 + 1 if n % 2 else n // 2] *= 2.0
        return np.fft.rfftfreq(n, 1.0 / fs_Hz), p
    from scipy import signal

    return signal.periodogram(x, fs=fs_Hz, window=window, detrend=False, return_onesided=True, scaling="density")


@dataclass(frozen=True)
class BandLevels:
    """1/3-octave band rms values and levels of one signal over one averaging window."""

    bands: ThirdOctaveBands
    rms: np.ndarray
    level_dB: np.ndarray
    reference: float
    averaging: str
    duration_s: float

    def columns(self, resolved: bool = False) -> dict:
        """CSV-ready columns keyed by names that carry units ('rms' in the signal's unit);
        ``resolved``: only the bands the record resolves (finite levels; the others are NaN)."""
        cols = {
            "nominal_frequency_Hz": self.bands.nominal_Hz,
            "centre_frequency_Hz": self.bands.centre_Hz,
            "lower_frequency_Hz": self.bands.lower_Hz,
            "upper_frequency_Hz": self.bands.upper_Hz,
            "rms": self.rms,
            "level_dB": self.level_dB,
        }
        if resolved:
            keep = np.isfinite(np.asarray(self.level_dB, dtype=float))
            cols = {k: np.asarray(v)[keep] for k, v in cols.items()}
        return cols


def band_levels(x, fs_Hz: float, bands: ThirdOctaveBands | None = None, *,
                t_range_s: tuple | None = None, t0_s: float = 0.0,
                ref: float = ACCELERATION_REFERENCE_M_S2, window: str = "boxcar",
                min_bins: float = 1.0) -> BandLevels:
    """1/3-octave band rms (signal unit) and levels (dB re ref) of x sampled at fs_Hz.

    Averaging: linear over the samples with t0_s + k/fs_Hz in [t_range_s[0], t_range_s[1])
    (the whole record if t_range_s is None) with the default rectangular window; window='hann'
    lowers leakage of tones into distant bands but weights the middle of the window (not a
    linear average; power of stationary signals is kept). Bands (default 1 Hz .. min(5 kHz,
    Nyquist)) narrower than min_bins frequency bins (bin = fs/N), or reaching above fs/2, are NaN.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or len(x) < 2:
        raise ValueError("x must be a 1-D signal with at least 2 samples")
    if not fs_Hz > 0:
        raise ValueError(f"fs_Hz must be positive, got {fs_Hz}")
    if t_range_s is not None:
        t = t0_s + np.arange(len(x)) / fs_Hz
        sel = (t >= t_range_s[0]) & (t < t_range_s[1])
        x = x[sel]
        if len(x) < 2:
            raise ValueError(f"t_range_s={t_range_s} holds fewer than 2 samples")
        what = f"{t_range_s[0]:g} s to {t_range_s[1]:g} s"
    else:
        what = "the whole record"
    if bands is None:
        bands = third_octave_bands(1.0, min(5000.0, fs_Hz / 2.0 / _HALF_BAND))
    f, p = _periodogram(x, fs_Hz, window)
    power = band_power_from_psd(f, p, bands)
    df = fs_Hz / len(x)
    power[(bands.bandwidth_Hz < min_bins * df) | (bands.upper_Hz > fs_Hz / 2.0)] = np.nan
    band_rms = np.sqrt(power)
    kind = "linear" if window == "boxcar" else f"{window}-weighted"
    averaging = (f"{kind} average over {what} ({len(x)} samples, {len(x) / fs_Hz:g} s), "
                 f"FFT band integration, ideal bands per IEC 61260-1 base 10")
    return BandLevels(bands, band_rms, level_dB(band_rms, ref), ref, averaging, len(x) / fs_Hz)


def psd(x, fs_Hz: float, segment_s: float | None = None, window: str = "hann",
        overlap: float = 0.5):
    """Narrow-band one-sided PSD by Welch's method: (f_Hz, psd in units^2/Hz).

    segment_s is the segment length (s; default: the whole record, one segment); the
    resolution is 1/segment_s Hz. Sum(psd)*df approximates the mean square of x.
    """
    x = np.asarray(x, dtype=float)
    nperseg = len(x) if segment_s is None else min(len(x), int(round(segment_s * fs_Hz)))
    from scipy import signal

    f, p = signal.welch(x, fs=fs_Hz, window=window, nperseg=nperseg,
                      noverlap=int(overlap * nperseg), detrend=False, scaling="density")
    return f, p


def rms(x) -> float:
    """Root mean square of x over all its samples (signal unit)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x)))


def peak(x) -> float:
    """Largest absolute value of x (signal unit)."""
    return float(np.max(np.abs(np.asarray(x, dtype=float))))


def running_rms(x, fs_Hz: float, window_s: float = 0.125, kind: str = "exponential") -> np.ndarray:
    """Running rms of x at each sample (signal unit).

    kind='exponential': sqrt of x^2 through a first-order low pass of time constant window_s
    (0.125 s 'fast', 1 s 'slow' of IEC 61672-1), discretised exactly for a piecewise-constant
    input: ms[k] = a*ms[k-1] + (1-a)*x[k]^2, a = exp(-1/(fs_Hz*window_s)), starting from zero.
    kind='rectangular': rms of the last round(window_s*fs_Hz) samples (trailing window; over
    the samples available at the start); window_s = 1 s gives the running rms of ISO 2631-1.
    """
    x = np.asarray(x, dtype=float)
    x2 = x * x
    if kind == "exponential":
        a = np.exp(-1.0 / (fs_Hz * window_s))
        from scipy import signal

        ms = signal.lfilter([1.0 - a], [1.0, -a], x2)
    elif kind == "rectangular":
        n = max(1, int(round(window_s * fs_Hz)))
        c = np.concatenate(([0.0], np.cumsum(x2)))
        k = np.arange(1, len(x) + 1)
        start = np.maximum(k - n, 0)
        ms = (c[k] - c[start]) / (k - start)
    else:
        raise ValueError(f"kind must be 'exponential' or 'rectangular', got {kind!r}")
    return np.sqrt(np.maximum(ms, 0.0))


def dominant_bands(levels: BandLevels, count: int = 3) -> list:
    """The count bands of highest level, highest first: [(label, centre_Hz, level_dB), ...]."""
    L = np.asarray(levels.level_dB, dtype=float)
    ok = np.flatnonzero(np.isfinite(L))
    order = ok[np.argsort(-L[ok], kind="stable")][:count]
    return [(levels.bands.label[i], float(levels.bands.centre_Hz[i]), float(L[i])) for i in order]


def velocity_to_acceleration(v, fs_Hz: float) -> np.ndarray:
    """Acceleration (m/s^2) from velocity v (m/s) sampled uniformly at fs_Hz.

    Central differences (a[k] = (v[k+1]-v[k-1]) * fs/2) inside, second-order one-sided at the
    ends. A component at f is scaled by sin(w h)/(w h), w = 2 pi f, h = 1/fs, with no phase
    error: relative amplitude error about (w h)^2/6, e.g. 1.6 % at f = fs/20, 0.07 % at fs/100.
    """
    return np.gradient(np.asarray(v, dtype=float), 1.0 / fs_Hz, edge_order=2)


def displacement_to_acceleration(u, fs_Hz: float) -> np.ndarray:
    """Acceleration (m/s^2) from displacement u (m) sampled uniformly at fs_Hz.

    Three-point second difference (u[k+1] - 2u[k] + u[k-1]) * fs^2 inside; the end values use
    the second-order one-sided stencil (2u0 - 5u1 + 4u2 - u3) * fs^2. A component at f is
    scaled by (sin(w h/2)/(w h/2))^2, no phase error: relative error about (w h)^2/12, e.g.
    0.8 % at f = fs/20, 0.03 % at fs/100.
    """
    u = np.asarray(u, dtype=float)
    if len(u) < 4:
        raise ValueError("need at least 4 samples")
    fs2 = fs_Hz * fs_Hz
    a = np.empty_like(u)
    a[1:-1] = (u[2:] - 2.0 * u[1:-1] + u[:-2]) * fs2
    a[0] = (2.0 * u[0] - 5.0 * u[1] + 4.0 * u[2] - u[3]) * fs2
    a[-1] = (2.0 * u[-1] - 5.0 * u[-2] + 4.0 * u[-3] - u[-4]) * fs2
    return a
