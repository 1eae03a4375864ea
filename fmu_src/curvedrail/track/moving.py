"""Loads moving at constant speed over the infinite periodic track: fixed-receiver response.

A load F e^{iΩt} at s(t) = s0 + V t gives at a fixed receiver x (the paper's Eqs. 2 and 6)::

    û(x, ω) = (F/V) ∫ H(x, s; ω) e^{−iβ(s − s0)} ds,     β = (ω − Ω)/V.

Cut s = n d + σ. By periodicity the cell sum is geometric: with p_R = λ_R e^{iβd} and
p_L = e^{−iβd}/λ_L (|p| < 1 for a damped track) the sum over cells is p/(1 − p). The remaining
integral over the load position σ in the cell is exact, because the wave amplitudes of a load at σ
are [a; b](σ) = W⁻¹ e^{−Aσ} ΔS (W = [V_R, −V_L]), so that

    ∫_0^x [a; b](σ) e^{−iβσ} dσ = W⁻¹ J(x),   J(x) = ∫_0^x e^{−(A + iβ)σ} dσ ΔS,

which is the top-right column of expm([[−(A + iβ), ΔS], [0, 0]] x) (Van Loan). No quadrature of
the oscillatory integrand is needed at any speed or frequency. The time history follows by an
inverse real FFT; the real response to F cos Ωt is the mean of the responses to e^{±iΩt}.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _validate as v
from .field import expm_fast, load_jump, shear_wave_constants
from .periodic import PeriodicTrack


def _van_loan_integral(A: np.ndarray, beta: np.ndarray, dS: np.ndarray, x: float) -> np.ndarray:
    """J(x) = ∫_0^x e^{−(A + iβ)σ} dσ ΔS for each frequency: shape (nf, n)."""
    nf, n, _ = A.shape
    M = np.zeros((nf, n + 1, n + 1), dtype=complex)
    M[:, :n, :n] = -A - 1j * beta[:, None, None] * np.eye(n)
    M[:, :n, n] = dS
    return expm_fast(M * x)[:, :n, n]


def _amplitude_integral_halves(pt, beta, dS, x: float, d: float) -> np.ndarray:
    """∫_0^x [a; b](σ) e^{−iβσ} dσ (nf, n, 1) with each load position reached from its nearer
    support: W⁻¹ J(x) for x ≤ d/2; beyond, the amplitudes of a load at σ > d/2 are
    We⁻¹ e^{A(d − σ)} ΔS (We: the waves at the support ahead), whose integral from d/2 to x is
    We⁻¹ e^{−iβd} [K(d/2) − K(d − x)], K(y) = ∫_0^y e^{(A + iβ)u} du ΔS (Van Loan with −A, −β)."""
    Winv = np.linalg.inv(pt._W)
    if x <= 0.5 * d:
        return Winv @ _van_loan_integral(pt.A, beta, dS, x)[..., None]
    first = Winv @ _van_loan_integral(pt.A, beta, dS, 0.5 * d)[..., None]
    K = _van_loan_integral(-pt.A, -beta, dS, 0.5 * d)
    if d - x > 0:
        K = K - _van_loan_integral(-pt.A, -beta, dS, d - x)
    return first + np.linalg.solve(pt._We, (np.exp(-1j * beta * d)[:, None] * K)[..., None])


def _cell_sum(pt, d: float, dS: np.ndarray, row: np.ndarray, x_r: float, V: float, Omega: float,
              s0: float) -> np.ndarray:
    """û(x_r, ω) (module docstring) on a Bloch decomposition ``pt`` (PeriodicTrack or
    PeriodicTrack3D: A, _W, lam_R/L, V_R/L, _E1, _local in scaled states) of bay d (m), for the
    scaled unit-load jump dS (n,) and the scaled response row (n,)."""
    beta = (pt.omega - Omega) / V
    n_r, x_loc = pt._local(x_r)
    h = pt.layout.half
    if hasattr(pt, "_We"):           # both planes: no transfer longer than half a bay (PeriodicTrack3D._waves_at)
        Jd = _amplitude_integral_halves(pt, beta, dS, d, d)
        Jx = _amplitude_integral_halves(pt, beta, dS, x_loc, d) if x_loc > 0 else np.zeros_like(Jd)
    else:
        Winv = np.linalg.inv(pt._W)
        Jd = Winv @ _van_loan_integral(pt.A, beta, dS, d)[..., None]
        Jx = Winv @ _van_loan_integral(pt.A, beta, dS, x_loc)[..., None] if x_loc > 0 else np.zeros_like(Jd)
    Ia_d, Ib_d = Jd[:, :h, 0], Jd[:, h:, 0]
    Ia_x, Ib_x = Jx[:, :h, 0], Jx[:, h:, 0]
    ph = np.exp(1j * beta * d)[:, None]
    pR = pt.lam_R * ph
    pL = 1.0 / (pt.lam_L * ph)
    ampR = pR / (1.0 - pR) * Ia_d + Ia_x
    ampL = pL / (1.0 - pL) * Ib_d + (Ib_d - Ib_x)
    E, V_R, V_L = (pt._waves_at(x_loc)[:3] if hasattr(pt, "_We") else (pt._E1(x_loc), pt.V_R, pt.V_L))
    r = np.einsum("i,fij->fj", row, E)
    GR = np.einsum("fi,fir->fr", r, V_R)
    GL = np.einsum("fi,fir->fr", r, V_L)
    u = np.sum(GR * ampR, axis=-1) + np.sum(GL * ampL, axis=-1)
    return u * np.exp(1j * beta * (s0 - n_r * d)) / V


def moving_load_spectrum(pt: PeriodicTrack, x_r: float, speed: float, Omega: float = 0.0,
                         s0: float = 0.0, response: str = "w", load: str = "force") -> np.ndarray:
    """û(x_r, ω) at the PeriodicTrack's frequencies for a unit load e^{iΩt} starting at s0.

    Units: m/N per (rad/s) (response 'w') or rad/N per (rad/s) ('phi'); unit upward force (or
    torque) with w up, so that the same number is the downward deflection per downward load.
    """
    V = v.positive("speed_m_per_s", speed)
    Omega = v.finite("Omega_rad_per_s", Omega)
    lay = pt.layout
    F, T = (1.0, 0.0) if load == "force" else (0.0, 1.0)
    row = np.zeros(lay.n)
    row[getattr(lay, response)] = pt.D[getattr(lay, response)]
    return _cell_sum(pt, pt.track.spacing, load_jump(lay, F, T, pt.D), row, x_r, V, Omega, s0)


def moving_load_spectrum3d(pt, x_r: float, speed: float, Omega: float = 0.0, s0: float = 0.0,
                           response: str = "w", load: str = "force") -> np.ndarray:
    """:func:`moving_load_spectrum` on the track with both planes (a periodic3d.PeriodicTrack3D):
    load 'force' (vertical, up), 'lateral' (at the top of the head, outward) or 'torque';
    response any of field3d.RESPONSES3D ('w' up, 'lateral' the head's outward displacement v + z_h φ,
    'phi', ...). Each response is the work conjugate of the load of the same name (docs/physics-lateral.md §5)."""
    from .field3d import LOADS3D, RESPONSES3D, response_row

    V = v.positive("speed_m_per_s", speed)
    Omega = v.finite("Omega_rad_per_s", Omega)
    if load not in LOADS3D:
        raise v.ParameterError(f"load = {load!r} is invalid: must be one of {LOADS3D}")
    if response not in RESPONSES3D:
        raise v.ParameterError(f"response = {response!r} is invalid: must be one of {RESPONSES3D}")
    row = response_row(pt.layout, pt.track3d.section, response) * pt.D
    return _cell_sum(pt, pt.track3d.track.spacing, pt._jumps((load,))[:, 0], row, x_r, V, Omega, s0)


def free_rail_moving_load_spectrum(rail, x_r: float, speed: float, f: np.ndarray, Omega: float = 0.0,
                                   s0: float = 0.0) -> np.ndarray:
    """û(x_r, ω) (m/N per rad/s, as :func:`moving_load_spectrum`) at the frequencies f (Hz) for a
    unit load e^{iΩt} starting at s0 on the free rail's shear waves, H_s = e^{−ik*|r|}/(iωZ*)
    (field.shear_waves, k* = ω/c*): the track's receptance well above the cut-on of its second
    wave branch, where the supports no longer reflect. The moving-load integral in closed form,

        (1/V) ∫ H_s(x_r − s) e^{−iβ(s − s0)} ds = e^{iβ(s0 − x_r)} 2k* / (i(k*² − β²)) / (iωZ* V),

    β = (ω − Ω)/V. For τ = 0 and V ≪ c its acceleration −ω²û tends to the impulse V/(k_s G A) of
    the shear kink crossing the receiver (docs/kinks.md). Response: the vertical displacement."""
    V = v.positive("speed_m_per_s", speed)
    c, Z = shear_wave_constants(rail)
    w = 2.0 * np.pi * np.asarray(f, dtype=float)
    sq = np.sqrt(1.0 + 1j * w * rail.damping_time)
    k = w / (c * sq)
    beta = (w - Omega) / V
    return np.exp(1j * beta * (s0 - x_r)) * 2.0 * k / (1j * (k * k - beta * beta)) / (1j * w * Z * sq * V)


@dataclass
class MovingLoadResult:
    """Time history at a fixed receiver; positive w is the deflection in the load's direction."""

    time_s: np.ndarray
    load_position_m: np.ndarray      # position of the first load
    response: np.ndarray             # w (m) or phi (rad) per the loads given (N)
    settings: dict = field(default_factory=dict)


def _decay_length(track, f_low: float, tol: float = 1e-6, response: str = "w", load: str = "force") -> float:
    """Distance (m) beyond which the low-frequency transfer receptance (of ``response`` to
    ``load``; a vertical force by default) falls below tol × its largest value. ``track``: a
    Track or a lateral.Track3D."""
    from .lateral import Track3D

    if isinstance(track, Track3D):
        from .periodic3d import PeriodicTrack3D

        pt, d = PeriodicTrack3D(track, [f_low]), track.track.spacing
    else:
        pt, d = PeriodicTrack(track, [f_low]), track.spacing
    n = np.arange(0, 2001, 5)
    H = np.abs(pt.receptance(n * d, 0.0, load, response)[0])
    below = np.flatnonzero((H < tol * H.max()) & (np.arange(len(n)) > np.argmax(H)))
    return float((n[below[0]] if below.size else n[-1]) * d)


def spread_over_patch(loads, patch_m: float, nodes: int = 48) -> list:
    """(offset, amplitude) loads, each spread over a contact patch of length patch_m (m) with the
    semi-elliptic pressure p(ξ) ∝ √(1 − (ξ/b)²), b = patch_m/2: ``nodes`` point loads at the
    nodes ξ_j = b cos(jπ/(nodes + 1)) of the Gauss–Chebyshev rule of the second kind (weights ∝
    sin²(jπ/(nodes + 1)); exact for polynomials in ξ up to degree 2 nodes − 1). Offsets grow by
    b: the first load is the first patch's front edge. The loads as they are for patch_m = 0."""
    if patch_m == 0.0:
        return list(loads)
    b, j = 0.5 * patch_m, np.arange(1, nodes + 1)
    xi, w = b * np.cos(j * np.pi / (nodes + 1)), np.sin(j * np.pi / (nodes + 1)) ** 2
    w /= w.sum()
    return [(o + b - x, a * wj) for o, a in loads for x, wj in zip(xi, w)]


def moving_load_response(track, speed: float, x_r: float = 0.0, loads=((0.0, 1.0),),
                         Omega: float = 0.0, f_max: float | None = None, duration: float | None = None,
                         response: str = "w", tol: float = 1e-6, s0: float | None = None,
                         f_tail: float | None = None, load: str = "force") -> MovingLoadResult:
    """Response at a fixed receiver to loads moving over the infinite periodic track, as a time history.

    Frequency domain (the Floquet cell sum, docs/physics.md), then an inverse FFT. Chosen
    automatically and reported in ``settings``: the window T (the influence length on both sides
    plus the train, x1.5), df = 1/T, f_max (default the larger of 50 V/d and 200 Hz, at most
    5 kHz) and the spectral content in the top 10 % of the band (an estimate of the truncation
    error).

    Parameters
    ----------
    track : Track or lateral.Track3D
        Out of plane (response 'w' or 'phi', vertical loads) or both planes (``load`` 'force',
        'lateral' or 'torque', any response of field3d.RESPONSES3D).
    speed : float
        Speed of the loads (m/s).
    x_r : float
        Receiver position (m, arc length).
    loads : sequence of (float, float)
        (offset behind the first load in m, amplitude in N or N·m) pairs, e.g. a train's axles;
        positive down for a vertical force, outward at the head for a lateral one.
    Omega : float
        Angular frequency (rad/s) of harmonic loads F cos(Omega t); 0: constant loads.
    f_max : float, optional
        Highest frequency of the spectrum (Hz).
    duration : float, optional
        Length of the window (s).
    response : str
        'w', 'phi' (out of plane) or a response of field3d.RESPONSES3D.
    tol : float
        Relative decay that sets the influence length.
    s0 : float, optional
        The first load's position at t = 0 (m); by default the middle of the train passes x_r at
        the middle of the window (the response must have decayed at both ends).
    f_tail : float, optional
        Hz > f_max (response 'w' to vertical loads): the spectrum from f_max to f_tail is the free
        rail's shear waves in closed form (:func:`free_rail_moving_load_spectrum`), the samples
        still 1/(2 f_max) apart: what a sampled record of the rail holds (docs/kinks.md). Raised
        to a whole multiple of f_max.
    load : str
        'force' (vertical), 'lateral' or 'torque'.

    Returns
    -------
    MovingLoadResult
        time_s, load_position_m (of the first load), response (m or rad), settings.
    """
    from .lateral import Track3D

    V = v.positive("speed_m_per_s", speed)
    three_d = isinstance(track, Track3D)
    if not three_d and load != "force":
        raise v.ParameterError(f"load = {load!r} is invalid for the out-of-plane track: a lateral or torque load "
                               f"needs a lateral.Track3D")
    base = track.track if three_d else track
    d = base.spacing
    offs = np.array([v.finite("load offset_m", o) for o, _ in loads])
    amps = np.array([v.finite("load amplitude_N", a) for _, a in loads])
    if f_max is None:
        f_max = min(5000.0, max(50.0 * V / d, 200.0))
    f_max = v.positive("f_max_Hz", f_max)
    L_dec = _decay_length(track, 0.5, tol, response, load)
    if duration is None:
        duration = 1.5 * (2.0 * L_dec + offs.max() - min(offs.min(), 0.0)) / V
    T = v.positive("duration_s", duration)
    df = 1.0 / T
    nf = int(math.ceil(f_max / df))
    N = 2 * nf
    f = np.arange(nf + 1) * df
    f[0] = 1e-4 * df  # the DC bin: the spectrum is smooth at 0
    if three_d:
        from .periodic3d import PeriodicTrack3D

        pt = PeriodicTrack3D(track, f)
    else:
        pt = PeriodicTrack(track, f)
    spectrum = moving_load_spectrum3d if three_d else moving_load_spectrum
    a_mid = 0.5 * (offs.max() + offs.min())
    if s0 is None:
        s0 = x_r - 0.5 * T * V + a_mid   # the middle of the train passes x_r at T/2
    s0 = v.finite("s0_m", s0)
    spec = np.zeros(nf + 1, dtype=complex)
    for sign in ((1.0,) if Omega == 0.0 else (1.0, -1.0)):
        U = spectrum(pt, x_r, V, sign * Omega, s0, response, load)
        beta = (pt.omega - sign * Omega) / V
        spec += U * np.sum(amps[None, :] * np.exp(-1j * beta[:, None] * offs[None, :]), axis=1)
    if Omega != 0.0:
        spec *= 0.5
    total = np.sum(np.abs(spec) ** 2)
    top = np.sum(np.abs(spec[int(0.9 * nf):]) ** 2) / total if total > 0.0 else 0.0     # 0: zero loads
    q = 1
    if f_tail is not None:
        if response != "w" or load != "force":
            raise v.ParameterError(f"f_tail = {f_tail}: the shear-wave tail is the vertical displacement's under "
                                   f"vertical loads; response is {response!r}, load {load!r}")
        q = int(math.ceil(v.positive("f_tail_Hz", f_tail) / (nf * df) - 1e-9))
        if q < 2:
            raise v.ParameterError(f"f_tail_Hz = {f_tail} is invalid: must exceed f_max = {nf * df} Hz")
        f_hi = np.arange(nf + 1, q * nf + 1) * df
        tail = np.zeros(len(f_hi), dtype=complex)
        for sign in ((1.0,) if Omega == 0.0 else (1.0, -1.0)):
            U = free_rail_moving_load_spectrum(base.rail, x_r, V, f_hi, sign * Omega, s0)
            beta = 2.0 * np.pi * f_hi / V - sign * Omega / V
            for o, a in zip(offs, amps):                  # load by load: (frequencies × loads) is large
                tail += a * U * np.exp(-1j * beta * o)
        if Omega != 0.0:
            tail *= 0.5
        spec = np.concatenate([spec, tail])
    u = np.fft.irfft(spec, n=q * N)[::q] * (q * N) / T
    t = np.arange(N) * (T / N)
    settings = {"window_s": T, "df_Hz": df, "f_max_Hz": nf * df, "dt_s": T / N, "decay_length_m": L_dec,
                "s0_m": s0, "spectral_energy_top10pct": float(top), "f_tail_Hz": q * nf * df if q > 1 else None}
    return MovingLoadResult(t, s0 + V * t, u, settings)
