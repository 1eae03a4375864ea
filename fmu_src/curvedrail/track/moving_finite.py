"""Moving load on a finite curved beam (:class:`~curvedrail.track.finite.FiniteBeam`), frequency domain.

A vertical load of magnitude P (downward, i.e. gravity, for P > 0; optionally P cos(Ω t)) enters
the beam at s = 0 at t = 0, moves at constant speed V to s = L (t = L/V) and leaves. The response
at a receiver x_r (vertical displacement w and twist phi) is returned as a time history.

Method
------
The downward load is the distributed upward force f_z(s, t) = −P δ(s − V t) on 0 ≤ t ≤ L/V, whose
Fourier transform (e^{−iωt} convention, the core's e^{iωt} time dependence) is
f̂_z(s, ω) = −(P/V) e^{−iωs/V} on 0 ≤ s ≤ L. Hence::

    û(x_r, ω) = −(P/V) ∫_0^L H_u(x_r, s; ω) e^{−iωs/V} ds

with H_u the receptance per unit upward force. By reciprocity H_wF(x_r, s) = H_wF(s, x_r) and
H_φF(x_r, s) = H_wT(s, x_r) (work-conjugate pairs (F_z, w), (T_x, φ)), so two banded solves per
frequency (unit force, unit torque, both at x_r) give both influence lines over all load positions
s on a fine node grid. Between nodes H is interpolated linearly and the product with the
exponential is integrated exactly (Filon-type rule; the integrand oscillates ωL/(2πV) times).

The beam may be undamped: exponential window (complex frequency). The spectrum is evaluated at
ω̃ = ω − iη on the grid ω_k = 2π k Δf, k = 0 … f_max/Δf; the inverse FFT over the period T = 1/Δf
returns u(t) e^{−ηt} periodised with period T, and multiplying by e^{ηt} gives::

    u(t) + Σ_{m≥1} u(t + mT) e^{−ηmT}          (the wrap-around, i.e. aliasing, error)

Choices (all reported in :class:`MovingLoadResult`): output window t_end (default 1.5 L/V: the
crossing and half a crossing time of free vibration), T = window_factor·t_end (default 4),
ηT = ln(1/alias_tol) (default 1e-4 → ηT = 9.2), Δf = 1/T, f_max doubled from a start value
until the contribution of the last octave is below ``rtol`` times the peak.

Error estimates: aliasing ≤ U e^{−ηT}/(1 − e^{−ηT}) with U = 2 max|u| over the output window (an
undamped beam keeps vibrating after the load leaves; the factor 2 allows for beating); frequency
truncation ≈ the time-domain contribution (max over the output window, e^{ηt} included) of the
last octave [f_max/2, f_max] (this equals the remaining tail beyond f_max when |û| ~ f^−2, the
decay set by the Timoshenko shear kink of the influence line at the receiver; conservative for
faster decay); spatial (Filon) error from the same integral on every second node, (u_h − u_2h)/3.

Signs: the core's w is positive up and φ positive about the tangent e_x (docs/physics.md). The
output keeps these state signs (``w_*_m`` is negative under a downward load) and adds
``w_down_*_m`` = −w (deflection, positive down) for convenience.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from .. import _validate as v
from .finite import FiniteBeam
from ..params import DirectFixation, DoubleLayer, Hysteretic, Kelvin, Zener


# --------------------------------------------------------------------------------------------
# Support models at complex frequency (analytic continuation of the causal models)
# --------------------------------------------------------------------------------------------
def _element_stiffness_complex(el, w):
    w = np.asarray(w, dtype=complex)
    if isinstance(el, Kelvin):
        return el.k + 1j * w * el.c
    if isinstance(el, Zener):
        r = el.ratio
        w0 = 2.0 * math.pi * el.f_peak
        tau_s = 1.0 / (w0 * math.sqrt(r))
        tau_e = r * tau_s
        return el.k * (1.0 + 1j * w * tau_e) / (1.0 + 1j * w * tau_s)
    if isinstance(el, Hysteretic):
        raise v.ParameterError("support pad model = 'hysteretic' is invalid for a moving-load time history: "
                               "it is not causal (use 'kelvin' or 'zener')")
    raise v.ParameterError(f"support element {type(el).__name__} is invalid: unknown model")


class _ComplexSupport:
    """Wraps DirectFixation / DoubleLayer so that k_v(ω), k_roll(ω) accept complex ω."""

    def __init__(self, support):
        if not isinstance(support, (DirectFixation, DoubleLayer)):
            raise v.ParameterError(f"support {type(support).__name__} is invalid: unknown support model")
        self.s = support
        _element_stiffness_complex(support.pad, 0.0)
        if isinstance(support, DoubleLayer):
            _element_stiffness_complex(support.ballast, 0.0)

    def vertical_stiffness(self, w):
        s = self.s
        kr = _element_stiffness_complex(s.pad, w)
        if isinstance(s, DirectFixation):
            return kr
        kb = _element_stiffness_complex(s.ballast, w) - s.sleeper_mass * np.asarray(w, dtype=complex) ** 2
        return kr * kb / (kr + kb)

    def roll_stiffness(self, w):
        return _element_stiffness_complex(self.s.pad, w) * (self.s.pad_width**2 / 12.0)


def _complex_ready(beam: FiniteBeam) -> FiniteBeam:
    if beam.support is None or not beam.support_positions.size:
        return beam
    b = copy.copy(beam)
    b.support = _ComplexSupport(beam.support)
    return b


# --------------------------------------------------------------------------------------------
# Filon-type integral of a piecewise-linear function times e^{-i q s}
# --------------------------------------------------------------------------------------------
def _phi_weights(z):
    """a(z) = ∫_0^1 (1−τ) e^{zτ} dτ, b(z) = ∫_0^1 τ e^{zτ} dτ (series for small |z|)."""
    z = np.asarray(z, dtype=complex)
    a = np.empty_like(z)
    b = np.empty_like(z)
    small = np.abs(z) < 0.5
    zs = z[small]
    # Σ z^k / (k! (k+1)(k+2)) and Σ z^k / (k! (k+2)); 20 terms: error < 0.5^20/20! ≈ 4e-25
    sa = np.zeros_like(zs)
    sb = np.zeros_like(zs)
    term = np.ones_like(zs)
    for k in range(20):
        sa += term / ((k + 1) * (k + 2))
        sb += term / (k + 2)
        term = term * zs / (k + 1)
    a[small], b[small] = sa, sb
    zl = z[~small]
    ez = np.exp(zl)
    a[~small] = (ez - 1.0 - zl) / zl**2
    b[~small] = (ez * (zl - 1.0) + 1.0) / zl**2
    return a, b


def filon_linear(nodes: np.ndarray, H: np.ndarray, q: np.ndarray) -> np.ndarray:
    """∫ H(s) e^{−i q s} ds over [nodes[0], nodes[-1]], H linear between nodes, exact in q.

    nodes (N,), H (nq, N), q (nq,) complex wavenumbers; returns (nq,).
    """
    s = np.asarray(nodes, float)
    h = np.diff(s)
    q = np.asarray(q, dtype=complex)[:, None]
    z = -1j * q * h[None, :]
    a, b = _phi_weights(z)
    e0 = np.exp(-1j * q * s[None, :-1])
    return np.sum(h[None, :] * e0 * (H[:, :-1] * a + H[:, 1:] * b), axis=1)


# --------------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------------
@dataclass
class MovingLoadResult:
    """Time history at the receiver and the numerical settings that produced it."""

    time_s: np.ndarray
    load_position_m: np.ndarray
    w_m: np.ndarray            # vertical displacement at the receiver, positive up (state sign)
    phi_rad: np.ndarray        # twist at the receiver, about e_x (state sign)
    receiver_m: float
    speed_m_per_s: float
    load_N: float
    load_frequency_Hz: float
    length_m: float
    settings: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)

    @property
    def w_down_m(self) -> np.ndarray:
        """Deflection positive down (−w)."""
        return -self.w_m

    @property
    def crossing(self) -> np.ndarray:
        """Mask of the samples with the load on the beam (0 ≤ t ≤ L/V)."""
        return self.time_s <= self.length_m / self.speed_m_per_s + 1e-12

    def peaks(self) -> dict:
        """Largest |w| and |phi| over the output window, with their times and load positions."""
        out = {}
        for name, y in (("w_m", self.w_m), ("phi_rad", self.phi_rad)):
            i = int(np.argmax(np.abs(y)))
            out[name] = (float(y[i]), float(self.time_s[i]), float(self.load_position_m[i]))
        return out


def _unit_load_solves(beam: FiniteBeam, x_r: float, s_grid, omega):
    """Nodal w for a unit upward force and for a unit torque at x_r: (nodes, wF (nω, N), wT (nω, N)).

    Same assembly as FiniteBeam.displacements (its mesh, scaling and end conditions, via its
    _nodes/_assemble/_to_banded), with both right-hand sides in one banded solve so that the
    element matrices are computed once (tests/core/test_moving_finite.py checks the equality).
    """
    import scipy.linalg

    nodes = beam._nodes(np.concatenate([[x_r], np.asarray(s_grid, float)]))
    diag, off = beam._assemble(np.asarray(omega, dtype=complex), nodes)
    ab, bw = beam._to_banded(diag, off)
    lay, m = beam.layout, beam.layout.half
    i = int(np.searchsorted(nodes, round(x_r, 12)))
    scale = beam.h_max**3 / (beam.rail.E * beam.rail.I)
    rhs = np.zeros((len(nodes) * m, 2), dtype=complex)
    rhs[i * m + lay.w - m, 0] = scale * beam.D[lay.w]
    rhs[i * m + lay.phi - m, 1] = scale * beam.D[lay.phi]
    for node, bc in ((0, beam.left), (len(nodes) - 1, beam.right)):
        for j in beam._fixed(bc):
            rhs[node * m + j] = 0.0
    jw = lay.w - m
    U = np.stack([scipy.linalg.solve_banded((bw, bw), ab[k], rhs, check_finite=False) for k in range(len(omega))])
    U = U.reshape(len(omega), len(nodes), m, 2)[:, :, jw, :] * beam.D[lay.w]
    return nodes, U[..., 0], U[..., 1]


def _spectrum(beam, x_r, s_grid, omega_t, P, V, Omega, chunk=96):
    """û_w, û_φ at complex frequencies omega_t (downward load P), the same on every second node
    (spatial error estimate), and the node grid."""
    nodes = None
    Uw = np.zeros(len(omega_t), complex)
    Up = np.zeros(len(omega_t), complex)
    Uw2 = np.zeros(len(omega_t), complex)
    Up2 = np.zeros(len(omega_t), complex)
    for i0 in range(0, len(omega_t), chunk):
        w = omega_t[i0:i0 + chunk]
        # H_wF(x_r, s) = H_wF(s, x_r) and H_phiF(x_r, s) = H_wT(s, x_r) (reciprocity)
        nodes, HwF, HwT = _unit_load_solves(beam, x_r, s_grid, w)
        sub = _coarse_nodes(nodes, x_r)
        if Omega == 0.0:
            terms = [(w / V, 1.0)]
        else:  # P cos(Ωt) = (P/2)(e^{iΩt} + e^{−iΩt})
            terms = [((w - Omega) / V, 0.5), ((w + Omega) / V, 0.5)]
        for Hs, out, out2 in ((HwF, Uw, Uw2), (HwT, Up, Up2)):
            acc = np.zeros(len(w), complex)
            acc2 = np.zeros(len(w), complex)
            for q, c in terms:
                acc += c * filon_linear(nodes, Hs, q)
                acc2 += c * filon_linear(nodes[sub], Hs[:, sub], q)
            out[i0:i0 + chunk] = -(P / V) * acc
            out2[i0:i0 + chunk] = -(P / V) * acc2
    return Uw, Up, Uw2, Up2, nodes


def _coarse_nodes(nodes, x_r):
    """Every second node (keeping both ends and the receiver) for the spatial error estimate."""
    idx = set(range(0, len(nodes), 2)) | {0, len(nodes) - 1, int(np.argmin(np.abs(nodes - x_r)))}
    return np.array(sorted(idx))


def _bending_wavelength(beam, f):
    r = beam.rail
    w = 2 * math.pi * f
    k_b = (r.rho * r.A * w**2 / (r.E * r.I)) ** 0.25
    k_t = w / math.sqrt(r.G * r.J / (r.rho * r.I_p))
    k = max(k_b, k_t, 1e-12)
    return 2 * math.pi / k


def moving_load_response(beam: FiniteBeam, speed_m_per_s: float, load_N: float, receiver_m: float,
                         load_frequency_Hz: float = 0.0, t_end_s: float | None = None,
                         window_factor: float = 4.0, alias_tol: float = 1e-4, rtol: float = 1e-3,
                         f_max_Hz: float | None = None, f_start_Hz: float | None = None,
                         f_cap_Hz: float = 2000.0, ds_m: float | None = None,
                         n_out: int = 2000) -> MovingLoadResult:
    """Response at ``receiver_m`` to a load ``load_N`` (downward for > 0) crossing the beam.

    ``load_frequency_Hz`` Ω/2π: the load is P cos(Ω t) (0: a constant load). ``t_end_s``: output
    window (default 1.5 L/V). ``f_max_Hz`` fixes the band; otherwise it is doubled from
    ``f_start_Hz`` (default max(20 Hz, 25 V/L, 4 Ω/2π)) until the truncation estimate is below
    ``rtol``·peak (at most ``f_cap_Hz``). ``ds_m``: node spacing of the influence lines (default
    min(L/240, λ(f_max)/30), λ the shortest bending or torsion wavelength at f_max).
    """
    V = v.positive("speed_m_per_s", speed_m_per_s)
    P = v.finite("load_N", load_N)
    L = beam.length
    x_r = v.in_range("receiver_m", receiver_m, 0.0, L)
    f0 = v.nonnegative("load_frequency_Hz", load_frequency_Hz)
    Omega = 2 * math.pi * f0
    t_cross = L / V
    t_end = v.positive("t_end_s", t_end_s) if t_end_s is not None else 1.5 * t_cross
    wf = v.in_range("window_factor", window_factor, 1.5, 100.0)
    alias_tol = v.in_range("alias_tol", alias_tol, 1e-12, 0.1)
    rtol = v.in_range("rtol", rtol, 1e-8, 0.5)
    T = wf * t_end
    eta = math.log(1.0 / alias_tol) / T
    df = 1.0 / T
    beam_c = _complex_ready(beam)

    adaptive = f_max_Hz is None
    fm = (v.positive("f_max_Hz", f_max_Hz) if not adaptive else
          (v.positive("f_start_Hz", f_start_Hz) if f_start_Hz is not None else max(20.0, 25.0 * V / L, 4.0 * f0)))
    f_cap = v.positive("f_cap_Hz", f_cap_Hz)
    # influence-line grid, fixed for all bands: resolves λ(f)/24 up to 8 f_start (or f_max)
    f_grid = fm if not adaptive else min(8.0 * fm, f_cap)
    h = ds_m if ds_m is not None else min(L / 240.0, _bending_wavelength(beam, f_grid) / 24.0)
    n_seg = max(8, int(math.ceil(L / v.positive("ds_m", h) - 1e-9)))
    n_seg += n_seg % 2
    s_grid = np.linspace(0.0, L, n_seg + 1)

    spec = [np.zeros(0, complex) for _ in range(4)]
    nodes = None
    history = []
    prev = None
    while True:
        nf = int(math.ceil(fm / df - 1e-9)) + 1
        k0 = len(spec[0])
        f_new = np.arange(k0, nf) * df
        if f_new.size:
            *parts, nodes = _spectrum(beam_c, x_r, s_grid, 2 * math.pi * f_new - 1j * eta, P, V, Omega)
            spec = [np.concatenate([a, b]) for a, b in zip(spec, parts)]
        Uw, Up, Uw2, Up2 = spec
        f = np.arange(nf) * df
        fm_eff = float(f[-1])

        # inverse FFT: u(t) = e^{ηt} Δf Σ_k û_k e^{iω_k t} (Hermitian extension), zero padded
        n_fft = 2 ** int(math.ceil(math.log2(max(4 * (nf - 1), n_out * T / t_end, 16))))
        dt = T / n_fft
        t = np.arange(n_fft) * dt
        keep = t <= t_end + 1e-12
        grow = np.exp(eta * t[keep])
        inv = lambda U: (np.fft.irfft(U, n_fft) * n_fft * df)[keep] * grow  # noqa: E731
        w_t, p_t = inv(Uw), inv(Up)
        peak_w = float(np.max(np.abs(w_t)))
        peak_p = float(np.max(np.abs(p_t)))
        if prev is not None:
            # contribution of the last octave (time domain, window included): the truncation
            # estimate (equal to the remaining tail for |û| ~ f^-2, conservative for faster decay)
            band = np.arange(nf) >= prev
            trunc_w = float(np.max(np.abs(inv(np.where(band, Uw, 0.0)))))
            trunc_p = float(np.max(np.abs(inv(np.where(band, Up, 0.0)))))
            history.append({"f_max_Hz": fm_eff, "last_band_w_rel": trunc_w / peak_w if peak_w else 0.0,
                            "last_band_phi_rel": trunc_p / peak_p if peak_p else 0.0})
            if trunc_w <= rtol * peak_w and trunc_p <= rtol * peak_p:
                break
        if not adaptive or fm_eff >= f_cap:
            if prev is None:  # fixed band: estimate from its upper half
                band = f > 0.5 * fm_eff
                trunc_w = float(np.max(np.abs(inv(np.where(band, Uw, 0.0)))))
                trunc_p = float(np.max(np.abs(inv(np.where(band, Up, 0.0)))))
            break
        prev = nf
        fm = min(2.0 * fm_eff, f_cap)

    ea = math.exp(-eta * T)
    alias_w = 2.0 * peak_w * ea / (1.0 - ea)
    alias_p = 2.0 * peak_p * ea / (1.0 - ea)
    spat_w = float(np.max(np.abs(inv(Uw - Uw2)))) / 3.0
    spat_p = float(np.max(np.abs(inv(Up - Up2)))) / 3.0
    settings = {"T_s": T, "eta_per_s": eta, "eta_T": eta * T, "delta_f_Hz": df, "f_max_Hz": fm_eff,
                "n_frequencies": nf, "t_end_s": t_end, "dt_s": dt, "n_fft": n_fft,
                "window_factor": wf, "alias_tol": alias_tol, "rtol": rtol,
                "n_influence_nodes": int(len(nodes)), "ds_m": float(np.max(np.diff(nodes))),
                "adaptive_f_max": adaptive, "f_max_history": history,
                "beam_element_max_m": beam.h_max}
    errors = {"alias_w_m": alias_w, "alias_phi_rad": alias_p,
              "truncation_w_m": trunc_w, "truncation_phi_rad": trunc_p,
              "spatial_w_m": spat_w, "spatial_phi_rad": spat_p,
              "alias_w_rel": alias_w / peak_w if peak_w else 0.0,
              "truncation_w_rel": trunc_w / peak_w if peak_w else 0.0,
              "spatial_w_rel": spat_w / peak_w if peak_w else 0.0,
              "alias_phi_rel": alias_p / peak_p if peak_p else 0.0,
              "truncation_phi_rel": trunc_p / peak_p if peak_p else 0.0,
              "spatial_phi_rel": spat_p / peak_p if peak_p else 0.0}
    return MovingLoadResult(time_s=t[keep], load_position_m=V * t[keep], w_m=w_t, phi_rad=p_t,
                            receiver_m=x_r, speed_m_per_s=V, load_N=P, load_frequency_Hz=f0, length_m=L,
                            settings=settings, errors=errors)


def plot_moving_load(path, res: MovingLoadResult, title: str = "") -> "object":
    """PNG with deflection (positive down, mm) and twist (state sign, mrad) against time and
    against load position (the layout of Yang, Wu & Yau 2001, Fig. 9)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    t, s = res.time_s, res.load_position_m
    on = res.crossing
    ax[0, 0].plot(t, 1e3 * res.w_down_m)
    ax[0, 0].set_ylabel("deflection at receiver, down (mm)")
    ax[1, 0].plot(t, 1e3 * res.phi_rad, color="C1")
    ax[1, 0].set_ylabel("twist at receiver (mrad)")
    ax[1, 0].set_xlabel("time (s)")
    ax[0, 1].plot(s[on], 1e3 * res.w_down_m[on])
    ax[1, 1].plot(s[on], 1e3 * res.phi_rad[on], color="C1")
    ax[1, 1].set_xlabel("load position (m)")
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.axhline(0.0, color="k", lw=0.5)
    for a in ax[:, 0]:
        a.axvline(res.length_m / res.speed_m_per_s, color="k", lw=0.5, ls="--")
    fig.suptitle(title or f"moving load {res.load_N:g} N at {res.speed_m_per_s:g} m/s, receiver at "
                 f"{res.receiver_m:g} m", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
