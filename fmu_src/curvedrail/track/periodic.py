"""Infinite periodically supported curved rail: Floquet–Bloch waves and receptances.

Cell n spans [n d, (n+1) d) with its support at s = n d. The cell matrix T = P e^{A d} maps the
state just right of one support to the state just right of the next. Its eigenpairs (λ, v) are the
Bloch waves: |λ| < 1 decay to the right (right-going), |λ| > 1 to the left; in undamped pass bands
(|λ| = 1) the direction is that of the energy flux. The eigenpairs come from the cell taken
symmetric about its support (mid-bay to mid-bay), whose mirror symmetry halves the eigenproblem
(:func:`bloch_waves`). A unit load at ξ makes the state jump by ΔS;
with E(x) = e^{A x}::

    E(ξ_loc) [V_R, −V_L] [a; b] = ΔS
    S(x) = E(x_loc) V_R λ_R^{Δn} a   (x ≥ ξ)      S(x) = E(x_loc) V_L λ_L^{Δn} b   (x < ξ)

where Δn is the number of cells between the load's cell and the receiver's. Everything is done
in the scaled state (field.state_scale with L = d) and vectorized over frequency.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .. import _validate as v
from .field import expm_fast, field_matrix, layout_for, load_jump, point_support_matrix, state_scale
from ..params import Track

QUANTITIES = ("w", "phi")
LOADS = ("force", "torque")


def energy_flux(layout, S, omega) -> np.ndarray:
    """Time-averaged power flowing in +s through a section with state S (unscaled), per wave.

    Π = −(ω/2) Im(f · conj(u)), f = (Q, M_y, M_x, −B) the section forces on the positive face and
    u = (w, psi, phi, gamma) (the left part does work −f·u̇ on the right part). S: (..., n, m).
    """
    h = layout.half
    f = S[..., :h, :] * layout.conj_sign[:, None]
    u = S[..., h:, :]
    return -0.5 * omega[..., None] * np.imag(np.sum(f * np.conj(u), axis=-2))


#: Worker threads for the large batched eigenproblems (LAPACK releases the GIL); 1 disables.
THREADS = min(2, os.cpu_count() or 1)


def _in_threads(fn, stack: np.ndarray, *args):
    """fn(stack, *args) on halves of a large stack in two threads, results concatenated."""
    if THREADS < 2 or len(stack) < 1024:
        return fn(stack, *args)
    parts = np.array_split(stack, THREADS)
    with ThreadPoolExecutor(THREADS) as ex:
        outs = list(ex.map(lambda a: fn(a, *args), parts))
    if isinstance(outs[0], tuple):
        return tuple(np.concatenate(o, axis=0) for o in zip(*outs))
    return np.concatenate(outs, axis=0)


def mirror_signs(layout) -> np.ndarray:
    """Signs R of the state under the mirror s → −s: R A R = −A, so R T R = T⁻¹ for a cell that is
    symmetric about its support. Even: Q, M_x, psi, gamma; odd: M_y, B, w, phi."""
    r = np.ones(layout.n)
    for name in ("My", "B", "w", "phi"):
        i = getattr(layout, name)
        if i is not None:
            r[i] = -1.0
    return r


def bloch_waves(T_sym: np.ndarray, signs: np.ndarray):
    """Eigenpairs of a symmetric cell matrix (R T R = T⁻¹) from a half-size eigenproblem.

    With even/odd parts x_e, x_o: T + T⁻¹ = 2 blockdiag(T_ee, T_oo), so T_ee x_e = (μ/2) x_e with
    μ = λ + 1/λ, and x_o = T_eo⁻¹ x_e (λ − 1/λ)/2. Returns (lam, V) with the pairs λ, 1/λ in the
    columns j and j + n/2.
    """
    e, o = np.flatnonzero(signs > 0), np.flatnonzero(signs < 0)
    Tee = T_sym[..., e[:, None], e[None, :]]
    Teo = T_sym[..., e[:, None], o[None, :]]
    m, Y = np.linalg.eig(Tee)
    root = np.sqrt(m * m - 1.0 + 0j)
    lam1 = m + root
    lam = np.concatenate([lam1, 1.0 / lam1], axis=-1)
    c = 0.5 * (lam1 - 1.0 / lam1)
    Xo = np.linalg.solve(Teo, Y)
    n = T_sym.shape[-1]
    V = np.zeros(T_sym.shape[:-2] + (n, n), dtype=complex)
    h = n // 2
    V[..., e[:, None], np.arange(h)[None, :]] = Y
    V[..., o[:, None], np.arange(h)[None, :]] = Xo * c[..., None, :]
    V[..., e[:, None], h + np.arange(h)[None, :]] = Y
    V[..., o[:, None], h + np.arange(h)[None, :]] = -Xo * c[..., None, :]
    return lam, V


def _decaying_power(lam, n):
    """λ**n for |λ|**n <= 1 (n integer), exactly 0 where it underflows below 1e-300."""
    with np.errstate(divide="ignore", invalid="ignore"):     # λ = 0 (underflowed): log = −inf
        tiny = n * np.log(np.abs(lam)) < -690.0
    tiny &= n != 0                                            # λ^0 = 1, also for λ = 0
    return np.where(tiny, 0.0, lam ** np.where(tiny, 0, n))


class PeriodicTrack:
    """Bloch decomposition of an infinite periodic curved track at a set of frequencies.

    Build once, then ask for receptances or states at any load and response positions (arc
    length in m, supports at integer multiples of the spacing d).

    Parameters
    ----------
    track : Track
        Rail, support and spacing (:mod:`curvedrail.params`).
    frequency_Hz : array_like
        1-D frequencies (Hz, > 0).
    """

    def __init__(self, track: Track, frequency_Hz):
        f = v.finite_array("frequency_Hz", frequency_Hz, positive_values=True)
        self.track = track
        self.frequency_Hz = f
        self.omega = 2.0 * np.pi * f
        rail, d = track.rail, track.spacing
        self.layout = lay = layout_for(rail)
        if rail.has_warping:
            ell_w = np.sqrt(rail.E * rail.I_w / (rail.G * rail.J))   # warping decay length
            if d / ell_w > 20.0:
                raise v.ParameterError(
                    f"rail.I_w_m6 = {rail.I_w!r} is invalid for spacing {d:g} m: the warping length "
                    f"sqrt(E I_w/(G J)) = {ell_w:.3g} m is below spacing/20, where the 8-state model loses "
                    f"all accuracy (growth e^(d/l_w) over a bay); use I_w = 0 (the 6-state model)")
        self.D = state_scale(rail, d)
        self.A = field_matrix(rail, track.curvature, self.omega, scale_length=d)
        self._Ecache = {}
        Eh = self._E1(0.5 * d)
        kv = track.support.vertical_stiffness(self.omega)
        kr = track.support.roll_stiffness(self.omega)
        self.P = point_support_matrix(lay, kv, kr, self.D)
        # Symmetric cell mid-bay -> mid-bay; its waves moved to the reference point 0+ (after the support).
        lam, Vm = _in_threads(bloch_waves, Eh @ self.P @ Eh, mirror_signs(lay))
        V = self.P @ Eh @ Vm
        V = V / np.linalg.norm(V, axis=-2, keepdims=True)
        h = lay.half
        flux = energy_flux(lay, V * self.D[:, None], self.omega)
        # Each pair (λ, 1/λ) sits in columns (j, j + h): keep the right-going one first.
        a, b = np.abs(lam[:, :h]), np.abs(lam[:, h:])
        with np.errstate(divide="ignore"):                   # a wave so evanescent that λ underflowed to 0
            near = np.abs(np.log(a)) < 1e-7
        first_right = np.where(near, flux[:, :h] > 0, a < b)
        idx = np.arange(h)[None, :]
        iR = np.where(first_right, idx, idx + h)
        iL = np.where(first_right, idx + h, idx)
        self.lam_R = np.take_along_axis(lam, iR, -1)
        self.lam_L = np.take_along_axis(lam, iL, -1)
        self.V_R = np.take_along_axis(V, iR[:, None, :], -1)
        self.V_L = np.take_along_axis(V, iL[:, None, :], -1)
        self._W = np.concatenate([self.V_R, -self.V_L], axis=-1)

    # -- building blocks ---------------------------------------------------------------------
    def _local(self, s):
        d = self.track.spacing
        s = np.asarray(s, dtype=float)
        n = np.floor(s / d)
        return n.astype(int), s - n * d

    def _E1(self, x: float) -> np.ndarray:
        """e^{A~ x} for one local position x, cached: shape (nf, n, n)."""
        key = round(float(x), 12)
        E = self._Ecache.get(key)
        if E is None:
            E = (np.broadcast_to(np.eye(self.layout.n, dtype=complex), self.A.shape) if key == 0.0
                 else _in_threads(expm_fast, self.A * key))
            self._Ecache[key] = E
        return E

    def _E(self, x_loc):
        """e^{A~ x} for local positions x (nx,): shape (nf, nx, n, n)."""
        x = np.atleast_1d(np.asarray(x_loc, dtype=float))
        return np.stack([self._E1(xi) for xi in x], axis=1)

    def amplitudes(self, xi: float, force: float = 1.0, torque: float = 0.0):
        """Wave amplitudes (a, b), each (nf, n/2), for a load at ξ (upward force N, torque N·m)."""
        _, xl = self._local(xi)
        E = self._E1(xl)
        dS = load_jump(self.layout, force, torque, self.D)
        c = np.linalg.solve(E @ self._W, np.broadcast_to(dS, (len(self.omega), self.layout.n))[..., None])[..., 0]
        h = self.layout.half
        return c[:, :h], c[:, h:]

    def condition_number(self, xi: float = 0.0) -> np.ndarray:
        """2-norm condition number of the wave-amplitude system at each frequency."""
        _, xl = self._local(xi)
        return np.linalg.cond(self._E1(xl) @ self._W)

    def state(self, x, xi: float, force: float = 1.0, torque: float = 0.0) -> np.ndarray:
        """Full (unscaled) state S at positions x (nx,) for a load at ξ: shape (nf, nx, n)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        v.finite_array("x_m", x)
        v.finite("xi_m", xi)
        a, b = self.amplitudes(xi, force, torque)
        n_xi, _ = self._local(xi)
        n_x, x_loc = self._local(x)
        dn = (n_x - n_xi)[None, :, None]
        right = (x >= xi)[None, :, None]
        # Right of the load dn >= 0 with |λ_R| < 1, left dn <= 0 with |λ_L| > 1: each branch only
        # sees its own sign of dn (no overflow in the unused branch), and a power that underflows
        # is set to 0 (complex λ**dn overflows to inf/nan for |λ|^|dn| > 1e308 far from the load).
        ampl = np.where(right, _decaying_power(self.lam_R[:, None, :], np.maximum(dn, 0)) * a[:, None, :],
                        _decaying_power(self.lam_L[:, None, :], np.minimum(dn, 0)) * b[:, None, :])
        Vsel = np.where(right[..., None], self.V_R[:, None], self.V_L[:, None])
        Sx = (self._E(x_loc) @ (Vsel @ ampl[..., None]))[..., 0]
        return Sx * self.D

    def receptance(self, x, xi: float, load: str = "force", response: str = "w") -> np.ndarray:
        """Receptance H(x, ξ, ω) of the infinite periodic track (docs/physics.md).

        Parameters
        ----------
        x : array_like
            Response positions (m, arc length).
        xi : float
            Load position (m).
        load : {'force', 'torque'}
            Unit vertical force or unit torque about the rail axis.
        response : {'w', 'phi'}
            Vertical displacement or twist.

        Returns
        -------
        numpy.ndarray
            Complex, shape (n_frequencies, len(x)): m/N, rad/N, m/(N·m) or rad/(N·m).
            Displacement and force share their sign convention, so H is the same for 'positive down'.
        """
        if load not in LOADS:
            raise v.ParameterError(f"load = {load!r} is invalid: must be one of {LOADS}")
        if response not in QUANTITIES:
            raise v.ParameterError(f"response = {response!r} is invalid: must be one of {QUANTITIES}")
        F, T = (1.0, 0.0) if load == "force" else (0.0, 1.0)
        # An upward force F_z is positive up like w; the torque T_x is positive like phi.
        return self.component(x, xi, getattr(self.layout, response), F, T)

    def component(self, x, xi: float, index: int, force: float = 1.0, torque: float = 0.0) -> np.ndarray:
        """One (unscaled) state component at positions x for a load at ξ: shape (nf, nx).

        Same as ``state(...)[..., index]`` but builds only the row e_iᵀ e^{A x_loc} V for each
        distinct local position, so that many response points cost little.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        v.finite_array("x_m", x)
        v.finite("xi_m", xi)
        a, b = self.amplitudes(xi, force, torque)
        n_xi, _ = self._local(xi)
        n_x, x_loc = self._local(x)
        dn = n_x - n_xi
        right = x >= xi
        keys, inv = np.unique(np.round(x_loc, 12), return_inverse=True)
        out = np.empty((len(self.omega), len(x)), dtype=complex)
        for k, xl in enumerate(keys):
            row = self._E1(xl)[:, index, :]                                  # (nf, n)
            for sel, V, lam, amp, sgn in ((right, self.V_R, self.lam_R, a, 1), (~right, self.V_L, self.lam_L, b, -1)):
                cols = np.flatnonzero(sel & (inv == k))
                if cols.size == 0:
                    continue
                g = np.einsum("fi,fir->fr", row, V) * amp                     # (nf, h)
                p = _decaying_power(lam[:, None, :], (sgn * np.maximum(sgn * dn[cols], 0))[None, :, None])
                out[:, cols] = np.einsum("fr,fcr->fc", g, p)
        return out * self.D[index]
