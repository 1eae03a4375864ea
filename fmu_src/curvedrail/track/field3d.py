"""Field matrix of the horizontally curved Timoshenko rail with both planes (docs/physics-lateral.md).

State (14 with warping, 12 without: B and gamma dropped), forces first, then their
work-conjugate displacements in the same order::

    S = {Q, M_y, M_x, B, V, M_z, N,  w, psi, phi, gamma, v, chi, u}

Out of plane (as :mod:`.field`): Q vertical shear, M_y vertical bending moment (about the
centroid), M_x torque about the SC, B bimoment; w, psi, phi, gamma. In plane: V lateral shear
force (outward), M_z lateral bending moment, N axial force (at the centroid); v outward
displacement of the SC, chi the lateral bending rotation (shear strain v' + chi − κu), u the
axial displacement of the centroid. Heights from the SC: e = centroid, z_f = foot, z_h = head.

dS/ds = A S adds to the out-of-plane rows of :func:`.field.field_matrix`::

    N'   = −κ V − ρAω² u                 u'   = N/EA − κ (v + e φ)
    V'   =  κ N − ρAω² (v + e φ)          v'   = V/(k_y GA) − χ + κ (u − e ψ)
    M_z' =  V − ρI_lat ω² χ               χ'   = M_z/(E I_lat)
    M_y' += κ e V                        M_x' += κ e N − ρAeω² v
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .field import LAYOUT6, LAYOUT8, field_matrix
from .lateral import LateralSection
from ..params import RailSection


@dataclass(frozen=True)
class Layout3D:
    """Indices of the 3D state; ``B`` and ``gamma`` are None in the 12-state model. ``oop`` lists
    the indices of the out-of-plane states in the order of :mod:`.field`'s layout."""

    n: int
    names: tuple

    def __getattr__(self, name):
        if name.startswith("__") or name == "names":
            raise AttributeError(name)
        try:
            return self.names.index(name)
        except ValueError:
            if name in ("B", "gamma"):
                return None
            raise AttributeError(name) from None

    @property
    def half(self) -> int:
        return self.n // 2

    @property
    def conj_sign(self) -> np.ndarray:
        """Signs s such that (s_i S_i, S_{i+n/2}) are work-conjugate (−B pairs with gamma)."""
        s = np.ones(self.half)
        if "B" in self.names:
            s[self.names.index("B")] = -1.0
        return s

    @property
    def oop(self) -> np.ndarray:
        lay = LAYOUT8 if "B" in self.names else LAYOUT6
        return np.array([self.names.index(nm) for nm in lay.names])

    @property
    def inplane(self) -> np.ndarray:
        return np.array([self.names.index(nm) for nm in ("V", "Mz", "N", "v", "chi", "u")])


LAYOUT14 = Layout3D(14, ("Q", "My", "Mx", "B", "V", "Mz", "N", "w", "psi", "phi", "gamma", "v", "chi", "u"))
LAYOUT12 = Layout3D(12, ("Q", "My", "Mx", "V", "Mz", "N", "w", "psi", "phi", "v", "chi", "u"))


def layout3d_for(rail: RailSection) -> Layout3D:
    """14-state layout if the rail has a warping constant, else the 12-state layout."""
    return LAYOUT14 if rail.has_warping else LAYOUT12


def state_scale3d(rail: RailSection, length: float) -> np.ndarray:
    """Diagonal D of S = D S~: shear forces EI/L³, moments EI/L², B EI/L, N EA/L, displacements 1,
    rotations 1/L, gamma 1/L² (N by EA/L keeps the axial block O(1) next to the bending ones)."""
    EI, L = rail.E * rail.I, float(length)
    lay = layout3d_for(rail)
    val = {"Q": EI / L**3, "V": EI / L**3, "N": rail.E * rail.A / L, "My": EI / L**2, "Mx": EI / L**2,
           "Mz": EI / L**2, "B": EI / L, "w": 1.0, "v": 1.0, "u": 1.0, "psi": 1.0 / L, "phi": 1.0 / L,
           "chi": 1.0 / L, "gamma": 1.0 / L**2}
    return np.array([val[nm] for nm in lay.names])


def _moduli(rail: RailSection, w):
    """E*, G* with the rail's Kelvin–Voigt damping (as :func:`.field.field_matrix`)."""
    E, G = rail.E, rail.G
    if rail.loss_factor > 0.0:
        visc = 1.0 + 1j * w * rail.damping_time
        E, G = E * visc, G * visc
    return E, G


def field_matrix3d(rail: RailSection, section: LateralSection, curvature: float, omega,
                   scale_length: float | None = None, foundation=None) -> np.ndarray:
    """A(ω) of dS/ds = A S for the 3D state, shape omega.shape + (n, n), complex.

    The out-of-plane block is :func:`.field.field_matrix` unchanged. ``foundation``: optional
    continuous (Winkler) support per unit length, an array (..., n/2, n/2) mapping displacements to
    force jumps per metre (as :func:`support_stiffness`); it adds A[forces, displacements] += K_f.
    With ``scale_length`` the matrix of the scaled state D⁻¹ S is returned.
    """
    w = np.asarray(omega)
    w = w.astype(complex) if np.iscomplexobj(w) else w.astype(float)
    lay = layout3d_for(rail)
    A = np.zeros(w.shape + (lay.n, lay.n), dtype=complex)
    o = lay.oop
    A[..., o[:, None], o[None, :]] = field_matrix(rail, curvature, w)
    k, e = float(curvature), section.e_c
    E, G = _moduli(rail, w)
    rA, w2 = rail.rho * rail.A, w**2
    Q, My, Mx, V, Mz, N = lay.Q, lay.My, lay.Mx, lay.V, lay.Mz, lay.N
    psi, phi, vv, chi, u = lay.psi, lay.phi, lay.v, lay.chi, lay.u
    A[..., N, V] = -k
    A[..., N, u] = -rA * w2
    A[..., V, N] = k
    A[..., V, vv] = -rA * w2
    A[..., V, phi] = -rA * e * w2
    A[..., Mz, V] = 1.0
    A[..., Mz, chi] = -rail.rho * rail.I_lat * w2
    A[..., My, V] = k * e
    A[..., Mx, N] = k * e
    A[..., Mx, vv] = -rA * e * w2
    A[..., u, N] = 1.0 / (E * rail.A)
    A[..., u, vv] = -k
    A[..., u, phi] = -k * e
    A[..., vv, V] = 1.0 / (section.shear_coef * G * rail.A)
    A[..., vv, chi] = -1.0
    A[..., vv, u] = k
    A[..., vv, psi] = -k * e
    A[..., chi, Mz] = 1.0 / (E * rail.I_lat)
    if foundation is not None:
        h = lay.half
        A[..., :h, h:] += np.asarray(foundation)
    if scale_length is not None:
        D = state_scale3d(rail, scale_length)
        A = A * (D[None, :] / D[:, None])
    return A


def support_stiffness(lay: Layout3D, section: LateralSection, k_v, k_roll, k_lat, k_long) -> np.ndarray:
    """Stiffness K (..., n/2, n/2) of a fastener from displacements (w, psi, phi, [gamma], v, chi, u)
    to the force jumps (Q, M_y, M_x, [B], V, M_z, N): ΔQ = k_v w; lateral k_lat on the foot's
    outward displacement v + z_f φ (ΔV, ΔM_x = z_f ΔV); roll k_roll φ; longitudinal k_long on the
    foot's axial displacement u + (z_f − e) ψ (ΔN, ΔM_y = (z_f − e) ΔN). Symmetric."""
    kv = np.asarray(k_v, dtype=complex)
    shape = np.broadcast_shapes(kv.shape, np.shape(k_roll), np.shape(k_lat), np.shape(k_long))
    h = lay.half
    K = np.zeros(shape + (h, h), dtype=complex)
    j = lambda name: getattr(lay, name) - h      # displacement index within the half  # noqa: E731
    zf, a = section.z_foot, section.z_foot - section.e_c
    K[..., lay.Q, j("w")] = kv
    K[..., lay.V, j("v")] = k_lat
    K[..., lay.V, j("phi")] = np.multiply(k_lat, zf)
    K[..., lay.Mx, j("v")] = np.multiply(k_lat, zf)
    K[..., lay.Mx, j("phi")] = np.multiply(k_lat, zf * zf) + np.asarray(k_roll)
    K[..., lay.N, j("u")] = k_long
    K[..., lay.N, j("psi")] = np.multiply(k_long, a)
    K[..., lay.My, j("u")] = np.multiply(k_long, a)
    K[..., lay.My, j("psi")] = np.multiply(k_long, a * a)
    return K


def point_matrix(lay: Layout3D, K: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """Point matrix P = [[I, K], [0, I]] (S+ = P S−) of a support with stiffness K; scaled with D."""
    h = lay.half
    P = np.broadcast_to(np.eye(lay.n, dtype=complex), K.shape[:-2] + (lay.n, lay.n)).copy()
    P[..., :h, h:] = K
    if scale is not None:
        P = P * (scale[None, :] / scale[:, None])
    return P


#: Loads: unit vertical force (up, at the head), lateral force at the head (outward), torque.
LOADS3D = ("force", "lateral", "torque")
#: Responses: vertical displacement, lateral displacement of the head (outward), twist; also the
#: SC's lateral displacement, the foot's lateral displacement and the centroid's axial one.
RESPONSES3D = ("w", "lateral", "phi", "v", "v_foot", "u")


def load_jump3d(lay: Layout3D, section: LateralSection, load: str) -> np.ndarray:
    """ΔS for a unit load: force → ΔQ = −1; lateral (outward at the head) → ΔV = −1,
    ΔM_x = −z_h; torque → ΔM_x = −1; axial (at the centroid, along +s) → ΔN = −1."""
    dS = np.zeros(lay.n, dtype=complex)
    if load == "force":
        dS[lay.Q] = -1.0
    elif load == "lateral":
        dS[lay.V] = -1.0
        dS[lay.Mx] = -section.z_head
    elif load == "torque":
        dS[lay.Mx] = -1.0
    elif load == "axial":
        dS[lay.N] = -1.0
    else:
        raise ValueError(load)
    return dS


def response_row(lay: Layout3D, section: LateralSection, response: str) -> np.ndarray:
    """Row c with response = c · S: w; lateral = v + z_h φ; phi; v; v_foot = v + z_f φ; u."""
    c = np.zeros(lay.n)
    if response == "lateral":
        c[lay.v], c[lay.phi] = 1.0, section.z_head
    elif response == "v_foot":
        c[lay.v], c[lay.phi] = 1.0, section.z_foot
    elif response in ("w", "phi", "v", "u"):
        c[getattr(lay, response)] = 1.0
    else:
        raise ValueError(response)
    return c


def mirror_signs3d(lay: Layout3D) -> np.ndarray:
    """R with R A R = −A and R P R = P⁻¹ (mirror s → −s). Even: Q, M_x, V, psi, gamma, chi, u;
    odd: M_y, B, M_z, N, w, phi, v."""
    return np.array([-1.0 if nm in ("My", "B", "Mz", "N", "w", "phi", "v") else 1.0 for nm in lay.names])


def expm_mirror(M: np.ndarray, signs: np.ndarray, theta2: float = 0.25) -> np.ndarray:
    """e^{M} for a stack of matrices with R M R = −M (R = diag(signs)), from 7×7 blocks.

    With even/odd parts M = [[0, B], [C, 0]] and X = BC: e^{M} = [[I + c, S B], [C S, I + C G B]],
    c = cosh√X − I = X G, G = (cosh√X − I)/X, S = sinh√X/√X (power series, no root taken). The
    series run on X/4^s with ‖X/4^s‖₁ ≤ theta2 (truncation ≤ theta2⁷/15! ≈ 5e-17), then s
    doublings c ← 4c + 2c², S ← 2S(I + c), G ← 2G(2I + c). One diagonal balancing for the stack.
    """
    M = np.asarray(M)
    import scipy.linalg    # here, not at the top (as field.expm_fast)
    big = np.abs(M).reshape(-1, *M.shape[-2:]).max(axis=0)
    _, (sc, _) = scipy.linalg.matrix_balance(big + np.eye(M.shape[-1]) * 1e-300, permute=False, separate=True)
    e, o = np.flatnonzero(signs > 0), np.flatnonzero(signs < 0)
    B = M[..., e[:, None], o[None, :]] * (sc[o][None, :] / sc[e][:, None])
    C = M[..., o[:, None], e[None, :]] * (sc[e][None, :] / sc[o][:, None])
    X = B @ C
    norm = np.abs(X).sum(axis=-2).max()
    s = max(0, int(np.ceil(np.log(norm / theta2) / np.log(4.0)))) if norm > 0 else 0
    X = X / 4.0**s
    m = X.shape[-1]
    eye = np.eye(m)
    X2 = X @ X
    X3 = X2 @ X
    f = [1.0 / math.factorial(j) for j in range(16)]

    def series(a):      # a[0] I + a[1] X + ... + a[6] X^6
        return a[0] * eye + a[1] * X + a[2] * X2 + a[3] * X3 + X3 @ (a[4] * X + a[5] * X2 + a[6] * X3)
    S = series([f[2 * j + 1] for j in range(7)])          # sinh√X/√X
    G = series([f[2 * j + 2] for j in range(7)])          # (cosh√X − 1)/X
    c = X @ G
    S, G = S / 2.0**s, G / 4.0**s                          # S(y) = y sinhc, G(y) = y² g at y = 2^-s
    for _ in range(s):
        G = 2.0 * (2.0 * G + G @ c)
        S = 2.0 * (S + S @ c)
        c = 4.0 * c + 2.0 * (c @ c)
    n = M.shape[-1]
    out = np.empty(M.shape, dtype=np.result_type(M, complex))
    out[..., e[:, None], e[None, :]] = eye + c
    out[..., e[:, None], o[None, :]] = S @ B
    out[..., o[:, None], e[None, :]] = C @ S
    out[..., o[:, None], o[None, :]] = np.eye(n - m) + C @ G @ B
    return out * (sc[:, None] / sc[None, :])
