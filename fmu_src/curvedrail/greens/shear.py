"""The free rail's shear waves: the part of the kernels above the receptance's frequency range
(integrated per lag, exact Kelvin–Voigt damping) and the blend of the receptance into it."""
from __future__ import annotations

import math

import numpy as np

from ..track.field import shear_wave_constants, shear_waves as _shear_waves
from ..params import Track


def _shear_wave_tail(rail, r, dt: float, n_mem: int, w_top: float, n_gauss: int = 16) -> np.ndarray:
    """The part of the kernels h[m](r) (m/N, shape (len(r), n_mem); r (m): distances from the
    source, one per row, or one per row and lag, shape (rows, n_mem)) above the quadrature's upper
    limit w_top (rad/s), from the high-frequency form of the rail's receptance: a point force
    sends shear waves both ways, H ≈ e^{−iω|r|/c*}/(iωZ), c* = c √(1 + iωτ), c = √(k_s G/ρ),
    Z = 2√(ρA k_s G A) (supports left out up there). For ωτ ≪ 1 the rail's damping τ is a Gaussian
    e^{−ω²σ²/2}, σ² = τ|r|/c, i.e. τ t at the wave front r = c t; taken as σ_m² = τ mδt (smooth in r:
    the front of lag m is where it matters), so that with T_m = mδt − |r|/c

        h_top[m](r) = −(1/(πZ)) [F_σ(T_{m+1}) − F_σ(T_m)],  σ = σ_{m+1}, σ_m,  F_σ(T) = ∫_{w_top}^∞ cos(ωT) e^{−ω²σ²/2}/ω² dω
                    = E_ξ F_0(T + σξ) (ξ standard normal; Gauss–Hermite, ``n_gauss`` nodes),
        F_0(T) = cos(w_top T)/w_top − |T| (π/2 − Si(w_top |T|)).

    This is what a quadrature up to the Nyquist frequency leaves out, and near the load it is not
    small: the shear kink (the jump 1/(k_s G A) of the slope of the deflection under a point load,
    at every frequency) is a response that does not decay with frequency, of which the quadrature
    keeps half (see docs/kinks.md). The damping rounds the shear wave fronts (r = c mδt); its
    amplitude factor 1/(1 + iωτ) is taken as the scale 1 − (2/π) arctan(w_top τ), exact for the
    static kink. Lags ≥ 1 are lumped into lag 1 (their sum, the tail's quasi-static part and the
    rest of the kink, kept): the fronts of this idealised non-dispersive shear wave are sharper than
    the rail's above 5 kHz, and with them the observation point's 1/3-octave levels from 200 Hz to
    2.5 kHz came out 0.2–1.6 dB above the exact moving-load solution, without them within 0.5 dB
    up to 2 kHz (docs/kinks.md).
    Used only where the quadrature reaches the shear-wave range (:func:`shear_tail_applies`)."""
    import scipy.special

    c, Z = shear_wave_constants(rail)
    r = np.abs(np.asarray(r, dtype=float))
    r = np.broadcast_to(r[:, None], (len(r), n_mem)) if r.ndim == 1 else r        # (rows, lags)
    t = np.arange(n_mem + 1) * dt
    sigma = np.sqrt(rail.damping_time * t)
    xi, wt = np.polynomial.hermite_e.hermegauss(n_gauss)
    wt = wt / wt.sum()
    out = np.zeros(r.shape)
    for lo, sign in ((0, 1.0), (1, -1.0)):        # −[F(T_{m+1}) − F(T_m)]
        T = t[None, lo:lo + n_mem] - r / c
        for x, g in zip(xi, wt):
            Ts = np.abs(T + sigma[None, lo:lo + n_mem] * x)
            out += (sign * g) * (np.cos(w_top * Ts) / w_top - Ts * (0.5 * np.pi - scipy.special.sici(w_top * Ts)[0]))
    # the rail's damping in the amplitude, 1/(k_s G* A) = 1/(k_s G A (1 + iωτ)): of the static kink
    # the part above w_top is 1/2 − arctan(w_top τ)/π instead of 1/2
    out *= (1.0 - 2.0 / np.pi * math.atan(w_top * rail.damping_time)) / (np.pi * Z)
    if n_mem > 2:                 # lags >= 1 lumped into lag 1 (see the docstring)
        out[:, 1] = out[:, 1:].sum(axis=1)
        out[:, 2:] = 0.0
    return out


#: The blend band (multiples of the quadrature's upper frequency f_top, the Nyquist frequency by
#: default) over which the rail's receptance goes over into the shear waves' form
#: (_blend_into_shear_waves): 9-12 kHz at the metro case's 1e-4 s, where the periodic-track
#: solution still holds (it loses accuracy above about 12 kHz).
BLEND_FROM, BLEND_TO = 1.8, 2.4


def _blend_into_shear_waves(rail, H: np.ndarray, w: np.ndarray, r: np.ndarray, w_a: float, w_b: float):
    """The receptance H (nf, nr) at ω = w (rad/s) and distances r (m) from the source, blended over
    [w_a, w_b] into the free rail's shear waves, which :func:`_shear_wave_lags` continues above
    w_b: σ H + (1 − σ) H_s, σ a raised cosine from 1 at w_a to 0 at w_b, H_s = :func:`_shear_waves`
    (H itself below the blend). Why: a quadrature of H that stops where a tail of another form
    starts leaves the jump between the two in the kernels as a ripple in r of wavelength c/f at
    that frequency, which a wheel passing the observation point reads at V f/c. With the former
    closed-form tail (_shear_wave_tail, its damping approximate) at 5 kHz that was 35 Hz at
    50 km/h, +1.3 dB in the 40 Hz band (docs/kinks.md)."""
    if w.max() <= w_a:
        return H
    sig = np.where(w <= w_a, 1.0, 0.5 * (1.0 + np.cos(np.pi * np.clip((w - w_a) / (w_b - w_a), 0.0, 1.0))))[:, None]
    return sig * H + (1.0 - sig) * _shear_waves(rail, w, r)


#: Upper limit (Hz) and points of the log-spaced quadrature of _shear_wave_lags.
SHEAR_F_MAX_HZ = 2e7
SHEAR_POINTS = 40_000
#: Lags of the shear waves' part kept apart (the rest summed into the last), and the upper limit
#: (Hz) and spacing (Hz) of their uniform quadrature; above it lag 0 and the rest in lag 1. In 12
#: lags of 1e-4 s the front travels c 12 δt = 2.4 m, by which the waves above 12 kHz have decayed
#: to 2e-5 (e^{−ω²τ r/(2c)}): what is summed into the last lag is nearly nothing.
SHEAR_LAGS = 12
SHEAR_LAG_F_HZ = 2e5
SHEAR_LAG_DF_HZ = 50.0


def _shear_wave_lags(rail, r: np.ndarray, dt: float, w_b: float, chunk: int = 2000,
                     lag0_only: bool = False) -> np.ndarray:
    """The shear waves' part of the kernels above w_b (rad/s), (len(r), SHEAR_LAGS + 1), or its
    lag 0 alone (len(r),) with ``lag0_only``: lags
    m < SHEAR_LAGS, (1/π) Re ∫ H_s Z e^{iωmδt} dω, and the later lags' sum in the last column,
    (1/π) Re ∫ H_s (−1/(iω) − Σ_{m<SHEAR_LAGS} Z e^{iωmδt}) dω (the sum of Z e^{iωmδt} over the
    later lags, its e^{iωMδt} part left out: the step response's change after the memory, zero
    for the shear waves' fronts that have passed), Z = (e^{iωδt} − 1)/(iω), H_s =
    :func:`_shear_waves`. Up to SHEAR_LAG_F_HZ on a uniform grid, above it by the trapezoid rule
    in ln ω up to SHEAR_F_MAX_HZ with lag 0 apart and the rest summed (the rail's damping makes
    the waves at |r| > c/(ω √(ωτ)) vanish, so the grid need not resolve them). The static shear
    kink's share above the limit is left out: 1e-3 of 1/(k_s G A) for the metro rail."""
    nl = SHEAR_LAGS
    out = np.zeros((len(r), 1 if lag0_only else nl + 1))
    w1 = max(w_b, 2.0 * np.pi * SHEAR_LAG_F_HZ) if nl > 1 else w_b
    if w1 > w_b:
        dw = 2.0 * np.pi * SHEAR_LAG_DF_HZ
        w = w_b + (np.arange(int(math.ceil((w1 - w_b) / dw))) + 0.5) * dw
        w1 = w_b + len(w) * dw
        for k in range(0, len(w), chunk):
            ww = w[k:k + chunk]
            Z = (np.exp(1j * ww * dt) - 1.0) / (1j * ww) * dw / np.pi
            Hs = _shear_waves(rail, ww, r)
            if lag0_only:
                out[:, 0] += np.real(Hs.T @ Z)
                continue
            E = Z[:, None] * np.exp(1j * np.outer(ww, np.arange(nl) * dt))          # (nf, nl)
            out[:, :nl] += np.real(Hs.T @ E)
            out[:, nl] += np.real(Hs.T @ (-dw / np.pi / (1j * ww) - E.sum(axis=1)))
    w = np.geomspace(w1, 2.0 * np.pi * SHEAR_F_MAX_HZ, SHEAR_POINTS)
    wt = np.full(len(w), math.log(w[1] / w[0])) * w / np.pi           # trapezoid in ln ω, dω = ω d ln ω
    wt[[0, -1]] *= 0.5
    for k in range(0, len(w), chunk):
        ww, g = w[k:k + chunk], wt[k:k + chunk]
        Z = (np.exp(1j * ww * dt) - 1.0) / (1j * ww)
        Hs = _shear_waves(rail, ww, r)                              # (nf, nr)
        out[:, 0] += np.real(Hs.T @ (Z * g))
        if not lag0_only:
            out[:, 1] += np.real(Hs.T @ ((-1.0 / (1j * ww) - Z) * g))   # damped within a step's travel: lag 1
    return out[:, 0] if lag0_only else out


def shear_tail_applies(track: Track, f_top: float, dt: float | None = None) -> bool:
    """Whether :func:`_shear_wave_tail` (a free rail's shear waves) holds above the quadrature's
    upper frequency f_top (Hz): f_top and the step's Nyquist frequency 1/(2δt) ≥ f_s/2,
    f_s = √(k_s G A/(ρ I))/(2π) the cut-on of the rail's second wave branch (4.9 kHz for CHN60:
    δt ≤ 2e-4 s; below, the receptance above f_top is bending's, not yet the shear waves', and a
    step longer than the tail's fast part lumps it too coarsely), and the supports softer there than the rail's shear
    impedance, |k_v(ω_top)|/ω_top < Z (0.21 Z for the metro pads; stiffer supports reflect the
    waves within a bay, and the free-rail form does not hold). Otherwise the tail is left out."""
    rail = track.rail
    f_s = math.sqrt(rail.shear_coef * rail.G * rail.A / (rail.rho * rail.I)) / (2.0 * math.pi)
    w = 2.0 * math.pi * f_top
    Z = shear_wave_constants(rail)[1]
    k_v = complex(np.atleast_1d(track.support.vertical_stiffness(np.array([w])))[0])
    return f_top >= 0.5 * f_s and (dt is None or 0.5 / dt >= 0.5 * f_s) and abs(k_v) / w < Z


def _wheel_shear_tail(rail, classes, dx: float, dt: float, n_mem: int, w_top: float) -> np.ndarray:
    """:func:`_shear_wave_tail` of every pair class (rows) of :func:`compute_greens`: the receiver at
    the end of step k + m, the load at the middle of step k, at x = (Δℓ + m + 1) δx + φ_i − φ_j − δx/2
    from it. Lag 0 with the load where it is at the end of the step, δx/2 further: the lag-0 kernel
    is the near field the shear waves have spread over within the step, a tent (δt − |x|/c)/Z about
    the load (Z, c of :func:`_shear_wave_tail`) whose top follows the load; that tent is moved by δx/2."""
    m = np.arange(n_mem)
    x = np.array([(dl + m + 1) * dx + ph_i - ph_j - 0.5 * dx for (dl, ph_j, ph_i, *_) in classes]).reshape(-1, n_mem)
    out = _shear_wave_tail(rail, x, dt, n_mem, w_top)
    c, Z = shear_wave_constants(rail)

    def tent(r):
        return np.maximum(dt - np.abs(r) / c, 0.0) / Z
    out[:, 0] += tent(x[:, 0] - 0.5 * dx) - tent(x[:, 0])
    return out


