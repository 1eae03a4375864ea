"""Finite curved rail in both planes on discrete fasteners (docs/physics-lateral.md §6).

The method of :mod:`.finite` on the 14-state (12 without warping) field of :mod:`.field3d`: the
rail is cut into short elements whose exact dynamic stiffness comes from the element transfer
matrix T = e^{A L} in the state [forces; displacements] (scaled, ``field3d.state_scale3d``),

    −f_1 = K11 q_1 + K12 q_2,   f_2 = K21 q_1 + K22 q_2,
    K11 = T_qf⁻¹ T_qq,  K12 = −T_qf⁻¹,  K21 = T_fq − T_ff T_qf⁻¹ T_qq,  K22 = T_ff T_qf⁻¹,

assembled with the fasteners' stiffness (``periodic3d.support_stiffness_of``, the same elements as
the periodic track) at the support positions and solved as one sparse system (no long chains of
transfer matrices). Elements are kept short enough that no clamped-element resonance lies below
twice the frequency limit. End conditions: 'free', 'fork' (w = v = φ = 0: displacements of the
shear centre and the twist held, rotations, warping and the axial displacement free),
'clamped' (every displacement-like state held).
"""
from __future__ import annotations

import math

import numpy as np

from .. import _validate as v
from .field3d import expm_mirror, field_matrix3d, layout3d_for, load_jump3d, mirror_signs3d, point_matrix, response_row
from .field3d import LOADS3D, RESPONSES3D, state_scale3d
from .finite import mesh_nodes
from .lateral import Track3D

END_CONDITIONS3D = ("free", "fork", "clamped")


class FiniteTrack3D:
    """The rail of ``track3d`` (section, curvature, fasteners) over an arc of ``length`` m with end
    conditions ``left``, ``right`` and fasteners at ``support_positions`` (m, in [0, length];
    default: every track spacing from half a spacing, as a periodic track cut at mid-bays).
    ``f_max_Hz`` sets the element length (the results hold up to it)."""

    def __init__(self, track3d: Track3D, length: float, left: str = "free", right: str = "free",
                 support_positions=None, f_max_Hz: float = 5000.0):
        self.track3d = track3d
        self.length = L = v.positive("beam.length_m", length)
        for name, bc in (("beam.left", left), ("beam.right", right)):
            if bc not in END_CONDITIONS3D:
                raise v.ParameterError(f"{name} = {bc!r} is invalid: must be one of {END_CONDITIONS3D}")
        self.left, self.right = left, right
        d = track3d.track.spacing
        if support_positions is None:
            support_positions = np.arange(0.5 * d, L, d)
        sp = np.sort(v.finite_array("beam.support_positions_m", support_positions)) if len(support_positions) \
            else np.zeros(0)
        if sp.size and (sp[0] < 0 or sp[-1] > L):
            bad = sp[0] if sp[0] < 0 else sp[-1]
            raise v.ParameterError(f"beam.support_positions_m = {bad!r} is invalid: must be in [0, {L:g}]")
        self.support_positions = sp
        self.f_max_Hz = v.positive("beam.f_max_Hz", f_max_Hz)
        rail = track3d.track.rail
        self.layout = layout3d_for(rail)
        self.scale = d                                   # the states' scale length (as the periodic track)
        self.D = state_scale3d(rail, d)
        self.h_max = self._max_element(2.0 * math.pi * self.f_max_Hz)

    def _max_element(self, w_max: float) -> float:
        """Element length keeping clamped-element resonances above 2 ω_max (bending in the softer
        plane, torsion, the shear and axial waves) and e^{|A| h} modest (the warping length)."""
        r = self.track3d.track.rail
        c_b = math.sqrt(r.E * min(r.I, r.I_lat) / (r.rho * r.A))
        h_bend = math.sqrt(22.37 * c_b / (2.0 * w_max))
        h_tors = math.pi * math.sqrt(r.G * r.J / (r.rho * r.I_p)) / (2.0 * w_max)
        h_shear = math.pi * math.sqrt(r.E / r.rho) / (2.0 * w_max)
        h_warp = math.sqrt(r.E * r.I_w / (r.G * r.J)) if r.has_warping else math.inf
        return min(h_bend, h_tors, h_shear, 2.0 * h_warp, self.length, self.track3d.track.spacing / 4.0)

    def _fixed(self, bc: str) -> list[int]:
        names, h = self.layout.names, self.layout.half
        disp = list(names[h:])
        if bc == "fork":
            return [disp.index(nm) for nm in ("w", "v", "phi")]
        if bc == "clamped":
            return list(range(h))
        return []

    def _element(self, A: np.ndarray, L: float, signs) -> tuple:
        T = expm_mirror(A[None] * L, signs)[0]
        h = self.layout.half
        Tff, Tfq, Tqf, Tqq = T[:h, :h], T[:h, h:], T[h:, :h], T[h:, h:]
        X = np.linalg.inv(Tqf)
        return X @ Tqq, -X, Tfq - Tff @ X @ Tqq, Tff @ X

    def response(self, frequency_Hz, x, xi: float, rows: np.ndarray, loads=("force",)) -> np.ndarray:
        """Responses (rows c, (nr, n), unscaled; field3d.response_row) at x (nx,) to unit loads at
        ξ (names of LOADS3D): shape (nf, nx, nr, m)."""
        import scipy.sparse
        import scipy.sparse.linalg      # here, not at the top: the FMUs do not need them
        from .periodic3d import support_stiffness_of

        f = v.finite_array("frequency_Hz", frequency_Hz, positive_values=True)
        xi = v.in_range("xi_m", xi, 0.0, self.length)
        x = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
        for i, xv in enumerate(x):
            v.in_range(f"x_m[{i}]", float(xv), 0.0, self.length)
        t3, lay = self.track3d, self.layout
        h = lay.half
        nodes = mesh_nodes(self.length, self.support_positions, np.concatenate([[xi], x]), self.h_max)
        N = len(nodes)
        rows = np.atleast_2d(rows) * self.D[None, :]
        jumps = np.stack([load_jump3d(lay, t3.section, ld) for ld in loads], axis=-1) / self.D[:, None]
        i_xi = int(np.searchsorted(nodes, round(xi, 12)))
        i_x = np.searchsorted(nodes, np.round(x, 12))
        i_sup = np.searchsorted(nodes, np.round(self.support_positions, 12))
        fixed = [(0, j) for j in self._fixed(self.left)] + [(N - 1, j) for j in self._fixed(self.right)]
        signs = mirror_signs3d(lay)
        out = np.empty((len(f), len(x), rows.shape[0], len(loads)), dtype=complex)
        for k, fk in enumerate(f):
            w = 2.0 * np.pi * fk
            A = field_matrix3d(t3.track.rail, t3.section, t3.track.curvature, np.array([w]), scale_length=self.scale)[0]
            Ks = point_matrix(lay, support_stiffness_of(t3, np.array([w])), self.D)[0][:h, h:]
            blocks: dict = {}
            cache: dict = {}
            for e, Le in enumerate(np.diff(nodes)):
                key = round(float(Le), 12)
                if key not in cache:
                    cache[key] = self._element(A, key, signs)
                K11, K12, K21, K22 = cache[key]
                for ij, Kb in (((e, e), K11), ((e, e + 1), K12), ((e + 1, e), K21), ((e + 1, e + 1), K22)):
                    blocks[ij] = blocks.get(ij, 0) + Kb
            for s in i_sup:
                blocks[(s, s)] = blocks[(s, s)] + Ks
            r_, c_, vals = [], [], []
            for (i, j), Kb in blocks.items():
                rr, cc = np.meshgrid(np.arange(h) + i * h, np.arange(h) + j * h, indexing="ij")
                r_.append(rr.ravel()), c_.append(cc.ravel()), vals.append(np.asarray(Kb).ravel())
            G = scipy.sparse.csr_matrix((np.concatenate(vals), (np.concatenate(r_), np.concatenate(c_))),
                                        shape=(N * h, N * h)).tolil()
            rhs = np.zeros((N * h, len(loads)), dtype=complex)
            rhs[i_xi * h:(i_xi + 1) * h] = -jumps[:h]
            for node, j in fixed:                        # a held dof: its row and column the identity's
                dof = node * h + j
                G[dof, :] = 0.0
                G[:, dof] = 0.0
                G[dof, dof] = 1.0
                rhs[dof] = 0.0
            q = scipy.sparse.linalg.spsolve(G.tocsc(), rhs).reshape(N, h, len(loads))
            out[k] = np.einsum("ri,xil->xrl", rows[:, h:], q[i_x])
        return out

    def receptance(self, frequency_Hz, x, xi: float, load: str = "force", response: str = "w") -> np.ndarray:
        """H(x, ξ, ω), shape (nf, nx): as PeriodicTrack3D.receptance (the same loads and
        responses, signs and units)."""
        if load not in LOADS3D:
            raise v.ParameterError(f"load = {load!r} is invalid: must be one of {LOADS3D}")
        if response not in RESPONSES3D:
            raise v.ParameterError(f"response = {response!r} is invalid: must be one of {RESPONSES3D}")
        row = response_row(self.layout, self.track3d.section, response)
        return self.response(frequency_Hz, x, xi, row, (load,))[:, :, 0, 0]
