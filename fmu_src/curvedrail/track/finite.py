"""Finite curved beams with end conditions and optional discrete supports.

Stable for long spans and high frequencies: the beam is cut into short elements whose exact
dynamic stiffness matrices come from their field transfer matrices; the global matrix is
assembled and solved as a banded system (no long chains of transfer matrices). With the element
transfer matrix in work-conjugate form [f2; u2] = [[T11, T12], [T21, T22]] [f1; u1] and end
forces P1 = −f1, P2 = f2::

    K_e = [[T21⁻¹ T22, −T21⁻¹], [T12 − T11 T21⁻¹ T22, T11 T21⁻¹]]

Natural frequencies of the undamped beam follow from the Wittrick–Williams count
J(ω) = J0 + s{K(ω)} (s: negative eigenvalues of K, from a block LDLᵀ factorisation); elements
are kept short enough that no clamped-element frequency lies below the search limit (J0 = 0).
End conditions: 'fork' (w = phi = 0, M_y = B = 0), 'clamped' (all displacements 0), 'free'.
"""
from __future__ import annotations

import math

import numpy as np

from .. import _validate as v
from .field import field_matrix, layout_for, state_scale, transfer_expm
from ..params import RailSection

END_CONDITIONS = ("fork", "clamped", "free")


def element_stiffness(rail: RailSection, curvature: float, omega, length: float, scale_length: float) -> np.ndarray:
    """Scaled dynamic stiffness K~ = (L³/EI) K of one element, shape omega.shape + (n, n).

    Nodal dofs (w, psi, phi[, gamma]) scaled as in field.state_scale with L = scale_length.
    """
    lay = layout_for(rail)
    A = field_matrix(rail, curvature, omega, scale_length=scale_length)
    T = transfer_expm(A, length)
    g = np.concatenate([lay.conj_sign, np.ones(lay.half)])
    T = T * g[:, None] * g[None, :]
    h = lay.half
    T11, T12, T21, T22 = T[..., :h, :h], T[..., :h, h:], T[..., h:, :h], T[..., h:, h:]
    T21i = np.linalg.inv(T21)
    K11 = T21i @ T22
    K22 = T11 @ T21i
    K21 = T12 - T11 @ K11
    return np.concatenate([np.concatenate([K11, -T21i], -1), np.concatenate([K21, K22], -1)], -2)


def mesh_nodes(length: float, support_positions, extra, h_max: float) -> np.ndarray:
    """Nodes (m) of a finite beam's mesh: the ends, the supports and the ``extra`` points (loads,
    responses), each interval cut into equal elements no longer than h_max."""
    pts = np.concatenate([[0.0, length], support_positions, np.asarray(extra, float).ravel()])
    pts = np.unique(np.round(pts, 12))
    nodes = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        m = max(1, int(math.ceil((b - a) / h_max - 1e-9)))
        nodes.append(np.linspace(a, b, m + 1)[1:])
    return np.concatenate(nodes)


class FiniteBeam:
    """A curved beam of finite length with end conditions and discrete supports.

    Parameters
    ----------
    rail : RailSection
        The rail's section.
    length : float
        Arc length (m).
    curvature : float
        1/R (1/m; 0 straight).
    left, right : str
        End conditions, one of :data:`END_CONDITIONS`.
    support : DirectFixation or DoubleLayer, optional
        The support placed at each of ``support_positions``.
    support_positions : sequence of float
        Arc lengths of the supports (m, inside [0, length]).
    f_max_Hz : float
        Highest frequency asked for (Hz): it sets the element size, so that the element matrices
        stay well conditioned and the Wittrick–Williams count is exact up to it.
    """

    def __init__(self, rail: RailSection, length: float, curvature: float = 0.0, left: str = "fork",
                 right: str = "fork", support=None, support_positions=(), f_max_Hz: float = 5000.0):
        self.rail = rail
        self.length = v.positive("beam.length_m", length)
        self.curvature = v.finite("beam.curvature_per_m", curvature)
        for name, bc in (("beam.left", left), ("beam.right", right)):
            if bc not in END_CONDITIONS:
                raise v.ParameterError(f"{name} = {bc!r} is invalid: must be one of {END_CONDITIONS}")
        self.left, self.right = left, right
        self.support = support
        sp = np.sort(v.finite_array("beam.support_positions_m", support_positions)) if len(support_positions) else np.zeros(0)
        if sp.size and (sp[0] < 0 or sp[-1] > self.length):
            bad = sp[0] if sp[0] < 0 else sp[-1]
            raise v.ParameterError(f"beam.support_positions_m = {bad!r} is invalid: must be in [0, {self.length:g}]")
        if sp.size and support is None:
            raise v.ParameterError("beam.support = None is invalid: support positions need a support model")
        self.support_positions = sp
        self.f_max_Hz = v.positive("beam.f_max_Hz", f_max_Hz)
        self.layout = layout_for(rail)
        self.h_max = self._max_element(2.0 * math.pi * self.f_max_Hz)
        self.D = state_scale(rail, self.h_max)

    def _max_element(self, w_max: float) -> float:
        """Element length keeping clamped-element frequencies above 2 ω_max and e^{|A| h} modest."""
        r = self.rail
        c_b = math.sqrt(r.E * r.I / (r.rho * r.A))
        h_bend = math.sqrt(22.37 * c_b / (2.0 * w_max))
        h_tors = math.pi * math.sqrt(r.G * r.J / (r.rho * r.I_p)) / (2.0 * w_max)
        h_shear = math.pi * math.sqrt(r.E / r.rho) / (2.0 * w_max)
        h_warp = math.sqrt(r.E * r.I_w / (r.G * r.J)) if r.has_warping else math.inf
        h = min(h_bend, h_tors, h_shear, 2.0 * h_warp, self.length)
        return h

    # -- mesh ---------------------------------------------------------------------------------
    def _nodes(self, extra) -> np.ndarray:
        return mesh_nodes(self.length, self.support_positions, extra, self.h_max)

    def _fixed(self, bc: str) -> list[int]:
        lay = self.layout
        h = lay.half
        if bc == "fork":
            return [lay.w - h, lay.phi - h]
        if bc == "clamped":
            return list(range(h))
        return []

    def _assemble(self, omega, nodes):
        """Scaled global matrix as a dense block-tridiagonal array: diag (nf, N, m, m), off (nf, N-1, m, m)."""
        lay, m = self.layout, self.layout.half
        w = np.atleast_1d(omega)
        N = len(nodes)
        diag = np.zeros((len(w), N, m, m), dtype=complex)
        off = np.zeros((len(w), N - 1, m, m), dtype=complex)
        lengths = np.diff(nodes)
        cache = {}
        for e, L in enumerate(lengths):
            key = round(L, 12)
            if key not in cache:
                cache[key] = element_stiffness(self.rail, self.curvature, w, L, self.h_max)
            K = cache[key]
            diag[:, e] += K[:, :m, :m]
            diag[:, e + 1] += K[:, m:, m:]
            off[:, e] = K[:, m:, :m]  # block (e+1, e)
        if self.support_positions.size:
            scale = self.h_max**3 / (self.rail.E * self.rail.I)
            kv = self.support.vertical_stiffness(w) * scale
            kr = self.support.roll_stiffness(w) * scale * self.D[lay.phi] ** 2
            idx = np.searchsorted(nodes, np.round(self.support_positions, 12))
            iw, ip = lay.w - m, lay.phi - m
            for i in idx:
                diag[:, i, iw, iw] += kv
                diag[:, i, ip, ip] += kr
        # end conditions: replace fixed dofs by identity rows/columns
        for node, bc in ((0, self.left), (N - 1, self.right)):
            for j in self._fixed(bc):
                diag[:, node, j, :] = 0.0
                diag[:, node, :, j] = 0.0
                diag[:, node, j, j] = 1.0
                if node > 0:
                    off[:, node - 1, j, :] = 0.0
                if node < N - 1:
                    off[:, node, :, j] = 0.0
        return diag, off

    @staticmethod
    def _to_banded(diag, off):
        nf, N, m, _ = diag.shape
        n = N * m
        bw = 2 * m - 1
        ab = np.zeros((nf, 2 * bw + 1, n), dtype=complex)
        for i in range(N):
            for r in range(m):
                for c in range(m):
                    row, col = i * m + r, i * m + c
                    ab[:, bw + row - col, col] = diag[:, i, r, c]
                    if i < N - 1:
                        # lower block (i+1, i) and its transpose (i, i+1)
                        ab[:, bw + (row + m) - col, col] = off[:, i, r, c]
                        ab[:, bw + row - (col + m), col + m] = off[:, i, c, r]
        return ab, bw

    # -- responses ----------------------------------------------------------------------------
    def displacements(self, frequency_Hz, xi: float, force: float = 1.0, torque: float = 0.0, x=(), *,
                      omega=None):
        """Nodal displacements (w, psi, phi[, gamma]) for a unit load at ξ.

        Returns (nodes, U) with U of shape (nf, n_nodes, n/2), unscaled (m, rad, rad, 1/m).
        ``x`` adds nodes at response positions. Keyword ``omega``: circular frequencies (rad/s,
        may be complex, e.g. ω − iη for an exponential window) used instead of ``frequency_Hz``
        (pass None for it); support models must then accept complex ω.
        """
        if omega is not None:
            if frequency_Hz is not None:
                raise v.ParameterError("frequency_Hz and omega are both given: pass one of them")
            w_in = np.atleast_1d(np.asarray(omega, dtype=complex)).ravel()
            if not np.all(np.isfinite(w_in)):
                raise v.ParameterError(f"omega = {omega!r} is invalid: must be finite")
            f = w_in / (2.0 * np.pi)
        else:
            f = v.finite_array("frequency_Hz", frequency_Hz, positive_values=True)
        xi = v.in_range("xi_m", xi, 0.0, self.length)
        x = np.atleast_1d(np.asarray(x, float)).ravel()
        for i, xv in enumerate(x):  # a node outside [0, L] would silently lengthen the beam
            v.in_range(f"x_m[{i}]", float(xv), 0.0, self.length)
        nodes = self._nodes(np.concatenate([[xi], x]))
        diag, off = self._assemble(2.0 * np.pi * f, nodes)
        ab, bw = self._to_banded(diag, off)
        lay, m = self.layout, self.layout.half
        rhs = np.zeros(len(nodes) * m, dtype=complex)
        i = int(np.searchsorted(nodes, round(xi, 12)))
        scale = self.h_max**3 / (self.rail.E * self.rail.I)
        rhs[i * m + lay.w - m] = force * scale * self.D[lay.w]
        rhs[i * m + lay.phi - m] = torque * scale * self.D[lay.phi]
        for node, bc in ((0, self.left), (len(nodes) - 1, self.right)):
            for j in self._fixed(bc):
                rhs[node * m + j] = 0.0
        import scipy.linalg    # here, not at the top: the FMUs do not need it
        U = np.stack([scipy.linalg.solve_banded((bw, bw), ab[k], rhs, check_finite=False) for k in range(len(f))])
        U = U.reshape(len(f), len(nodes), m) * self.D[m:]
        return nodes, U

    def receptance(self, frequency_Hz, x, xi: float, load: str = "force", response: str = "w") -> np.ndarray:
        """Receptance H(x, ξ, ω) of the finite beam.

        Parameters
        ----------
        frequency_Hz : array_like
            Frequencies (Hz, > 0, at most f_max_Hz).
        x : array_like
            Response positions (m, inside [0, length]).
        xi : float
            Load position (m).
        load : {'force', 'torque'}
        response : {'w', 'phi'}
            As :meth:`curvedrail.track.periodic.PeriodicTrack.receptance`.

        Returns
        -------
        numpy.ndarray
            Complex, shape (len(frequency_Hz), len(x)).
        """
        x = np.atleast_1d(np.asarray(x, float))
        if load not in ("force", "torque"):
            raise v.ParameterError(f"load = {load!r} is invalid: must be one of ('force', 'torque')")
        if response not in ("w", "psi", "phi"):
            raise v.ParameterError(f"response = {response!r} is invalid: must be one of ('w', 'psi', 'phi')")
        F, T = {"force": (1.0, 0.0), "torque": (0.0, 1.0)}[load]
        nodes, U = self.displacements(frequency_Hz, xi, F, T, x)
        idx = np.searchsorted(nodes, np.round(x, 12))
        j = getattr(self.layout, response) - self.layout.half
        return U[:, idx, j]

    # -- natural frequencies ------------------------------------------------------------------
    def count_below(self, omega: float) -> int:
        """Wittrick–Williams count of natural frequencies below ω (undamped: real parts only)."""
        nodes = self._nodes([])
        diag, off = self._assemble(np.array([omega]), nodes)
        diag, off = diag[0].real, off[0].real
        count = 0
        Dk = diag[0]
        for i in range(len(nodes)):
            if i > 0:
                Li = off[i - 1] @ np.linalg.inv(Dk)
                Dk = diag[i] - Li @ off[i - 1].T
            count += int(np.sum(np.linalg.eigvalsh(0.5 * (Dk + Dk.T)) < 0.0))
        return count

    def natural_frequencies(self, f_max_Hz: float | None = None, rtol: float = 1e-11) -> np.ndarray:
        """All undamped natural frequencies (Hz) below f_max (default the beam's f_max), by bisection."""
        f_max = self.f_max_Hz if f_max_Hz is None else v.positive("f_max_Hz", f_max_Hz)
        if f_max > self.f_max_Hz:
            raise v.ParameterError(f"f_max_Hz = {f_max!r} is invalid: must be <= the beam's f_max_Hz = {self.f_max_Hz:g}")
        w_hi = 2.0 * math.pi * f_max
        n_total = self.count_below(w_hi)
        out = []
        lo_prev = 1e-9 * w_hi
        for j in range(1, n_total + 1):
            lo, hi = lo_prev, w_hi
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi)
                if self.count_below(mid) >= j:
                    hi = mid
                else:
                    lo = mid
            out.append(0.5 * (lo + hi))
            lo_prev = lo
        return np.array(out) / (2.0 * math.pi)
