"""Infinite periodic curved track with both planes: Floquet–Bloch receptances (docs/physics-lateral.md).

The method of :mod:`.periodic` on the 14-state (12 without warping) field of :mod:`.field3d`:
the symmetric cell (mid-bay – support – mid-bay) with its half-size eigenproblem, waves moved to
just right of the support, energy-flux sorting of undamped pass-band waves, scaled states. The
cell matrix never condenses the bay's interior onto its ends, so it has no poles at the bay's
clamped resonances; at undamped pinned–pinned modes (the fasteners at their nodes) the amplitude
system is singular and :meth:`PeriodicTrack3D.condition_number` says so.
"""
from __future__ import annotations

import numpy as np

from .. import _validate as v
from .field3d import (LOADS3D, RESPONSES3D, expm_mirror, field_matrix3d, layout3d_for, load_jump3d, mirror_signs3d,
                      point_matrix, response_row, state_scale3d, support_stiffness)
from .lateral import Track3D
from .periodic import _decaying_power, _in_threads, bloch_waves, energy_flux


def support_stiffness_of(track3d: Track3D, omega) -> np.ndarray:
    """The fastener stiffness K(ω) (nf, n/2, n/2) of a 3D track (unscaled)."""
    t, s = track3d.track, track3d.support
    lay = layout3d_for(t.rail)
    return support_stiffness(lay, track3d.section, t.support.vertical_stiffness(omega),
                             t.support.roll_stiffness(omega), s.lateral_stiffness(omega, t.support),
                             s.longitudinal_stiffness(omega))


class PeriodicTrack3D:
    """Bloch decomposition of the infinite periodic 3D track at a set of frequencies (Hz, > 0).

    ``foundation``: optional continuous support per metre (nf, n/2, n/2), as
    :func:`.field3d.support_stiffness` per unit length; ``point_supports=False`` drops the
    fasteners (a continuously supported rail; the cell is then only a computational period).
    """

    def __init__(self, track3d: Track3D, frequency_Hz, foundation=None, point_supports: bool = True):
        f = v.finite_array("frequency_Hz", frequency_Hz, positive_values=True)
        self.track3d = track3d
        track = track3d.track
        self.frequency_Hz = f
        self.omega = w = 2.0 * np.pi * f
        rail, d = track.rail, track.spacing
        self.layout = lay = layout3d_for(rail)
        if rail.has_warping:
            ell_w = np.sqrt(rail.E * rail.I_w / (rail.G * rail.J))
            if d / ell_w > 20.0:
                raise v.ParameterError(
                    f"rail.I_w_m6 = {rail.I_w!r} is invalid for spacing {d:g} m: the warping length "
                    f"sqrt(E I_w/(G J)) = {ell_w:.3g} m is below spacing/20; use I_w = 0 (the 12-state model)")
        self.D = D = state_scale3d(rail, d)
        self.A = field_matrix3d(rail, track3d.section, track.curvature, w, scale_length=d, foundation=foundation)
        self._Ecache = {}
        self._signs = mirror_signs3d(lay)
        Eh = self._E1(0.5 * d)
        if point_supports:
            self.P = point_matrix(lay, support_stiffness_of(track3d, w), D)
        else:
            self.P = np.broadcast_to(np.eye(lay.n, dtype=complex), self.A.shape).copy()
        lam, Vm = _in_threads(bloch_waves, Eh @ self.P @ Eh, self._signs)
        V = self.P @ Eh @ Vm
        V = V / np.linalg.norm(V, axis=-2, keepdims=True)
        h = lay.half
        flux = energy_flux(lay, V * D[:, None], w)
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
        # the same waves just left of the next support, S(d−) = λ P⁻¹ S(0+): positions in the second
        # half of a bay are reached from there (e^{A (x − d)}), so that no transfer is longer than
        # half a bay (over a whole bay the second branch's evanescent waves grow by e^{k d}, 1e15 at
        # 8 kHz for the metro rail laterally, and the response lost continuity at the supports)
        PV = np.linalg.solve(self.P, np.concatenate([self.V_R, self.V_L], axis=-1))
        h = lay.half
        self.Ve_R = PV[..., :h] * self.lam_R[:, None, :]
        self.Ve_L = PV[..., h:] * self.lam_L[:, None, :]
        self._We = np.concatenate([self.Ve_R, -self.Ve_L], axis=-1)

    # -- building blocks ---------------------------------------------------------------------
    def _local(self, s):
        d = self.track3d.track.spacing
        s = np.asarray(s, dtype=float)
        n = np.floor(s / d)
        return n.astype(int), s - n * d

    def _E1(self, x: float) -> np.ndarray:
        """e^{A~ x} for one local position x, cached: shape (nf, n, n)."""
        key = round(float(x), 12)
        E = self._Ecache.get(key)
        if E is None:
            E = (np.broadcast_to(np.eye(self.layout.n, dtype=complex), self.A.shape) if key == 0.0
                 else _in_threads(expm_mirror, self.A * key, self._signs))
            self._Ecache[key] = E
        return E

    def _jumps(self, loads) -> np.ndarray:
        """Scaled jumps (n, m) of the named unit loads."""
        sec = self.track3d.section
        return np.stack([load_jump3d(self.layout, sec, ld) for ld in loads], axis=-1) / self.D[:, None]

    def _waves_at(self, xl: float):
        """(e^{A x_ref}, V_R, V_L, W) for the local position xl: from the support behind it
        (x_ref = xl) in the first half of the bay, from the one ahead (x_ref = xl − d, the waves
        as they arrive there) in the second half."""
        d = self.track3d.track.spacing
        if xl <= 0.5 * d:
            return self._E1(xl), self.V_R, self.V_L, self._W
        return self._E1(xl - d), self.Ve_R, self.Ve_L, self._We

    def amplitudes(self, xi: float, loads=("force",)):
        """Wave amplitudes (a, b), each (nf, n/2, m), for unit loads at ξ (names of LOADS3D)."""
        _, xl = self._local(xi)
        E, _, _, W = self._waves_at(xl)
        c = np.linalg.solve(E @ W, np.broadcast_to(self._jumps(loads), (len(self.omega),) +
                                                    (self.layout.n, len(loads))))
        h = self.layout.half
        return c[:, :h], c[:, h:]

    def condition_number(self, xi: float = 0.0) -> np.ndarray:
        """2-norm condition number of the wave-amplitude system at each frequency."""
        _, xl = self._local(xi)
        E, _, _, W = self._waves_at(xl)
        return np.linalg.cond(E @ W)

    # -- results -----------------------------------------------------------------------------
    def response(self, x, xi: float, rows: np.ndarray, loads=("force",)) -> np.ndarray:
        """Responses c_r · S (rows c, (nr, n), unscaled) at positions x (nx,) to unit loads at ξ:
        shape (nf, nx, nr, m)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        v.finite_array("x_m", x)
        v.finite("xi_m", xi)
        rows = np.atleast_2d(rows) * self.D[None, :]
        a, b = self.amplitudes(xi, loads)
        n_xi, _ = self._local(xi)
        n_x, x_loc = self._local(x)
        dn = n_x - n_xi
        right = x >= xi
        keys, inv = np.unique(np.round(x_loc, 12), return_inverse=True)
        out = np.empty((len(self.omega), len(x), rows.shape[0], len(loads)), dtype=complex)
        for k, xl in enumerate(keys):
            E, V_R, V_L, _ = self._waves_at(xl)
            R = rows @ E                                                            # (nf, nr, n)
            for sel, V, lam, amp, sgn in ((right, V_R, self.lam_R, a, 1), (~right, V_L, self.lam_L, b, -1)):
                cols = np.flatnonzero(sel & (inv == k))
                if cols.size == 0:
                    continue
                g = R @ V                                                           # (nf, nr, h)
                p = _decaying_power(lam[:, None, :], (sgn * np.maximum(sgn * dn[cols], 0))[None, :, None])
                out[:, cols] = (g[:, None, :, :] * p[:, :, None, :]) @ amp[:, None]
        return out

    def receptance(self, x, xi: float, load: str = "force", response: str = "w") -> np.ndarray:
        """Receptance H(x, ξ, ω), shape (nf, nx) complex.

        load: 'force' (vertical, up), 'lateral' (at the head, outward) or 'torque' (about the
        rail axis); response: 'w' (vertical), 'lateral' (head, outward), 'phi' (twist), or 'v'
        (SC), 'v_foot', 'u' (axial). Units m or rad per N or N·m.
        """
        if load not in LOADS3D:
            raise v.ParameterError(f"load = {load!r} is invalid: must be one of {LOADS3D}")
        if response not in RESPONSES3D:
            raise v.ParameterError(f"response = {response!r} is invalid: must be one of {RESPONSES3D}")
        row = response_row(self.layout, self.track3d.section, response)
        return self.response(x, xi, row, (load,))[:, :, 0, 0]

    def receptance_matrix(self, x, xi: float) -> np.ndarray:
        """H[f, j, r, l] for responses r = (w, lateral, phi) at x_j and loads l = (force,
        lateral, torque) at ξ: each load is the work conjugate of the response of the same index,
        so reciprocity reads H(x, ξ)[r, l] = H(ξ, x)[l, r]."""
        sec, lay = self.track3d.section, self.layout
        rows = np.stack([response_row(lay, sec, r) for r in ("w", "lateral", "phi")])
        return self.response(x, xi, rows, LOADS3D)
