"""Field matrix of the out-of-plane curved Timoshenko beam and its transfer matrices.

State vector (docs/physics.md, the paper's order), 8-state Vlasov model with warping::

    S = {Q, M_y, M_x, B, w, psi, phi, gamma}

and the 6-state St Venant model (no warping) ``S = {Q, M_y, M_x, w, psi, phi}``. Time dependence
e^{iωt}. w is the vertical displacement (up), psi the bending rotation, phi the twist about the
tangent, gamma = phi' − kappa psi. The work-conjugate pairs are (Q, w), (M_y, psi), (M_x, phi),
(−B, gamma).

dS/ds = A(ω) S with (GJ* = GJ − ρ I_w ω²)::

    Q'   = −ρAω² w              w'     = Q/(k_s G A) − psi
    M_y' =  Q − κ M_x − ρIω² ψ  psi'   = M_y/(E I) − κ phi
    M_x' =  κ M_y − ρI_p ω² φ   phi'   = κ psi + gamma        (6-state: M_x/GJ + κ psi)
    B'   =  M_x − GJ* γ         gamma' = −B/(E I_w)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import RailSection


@dataclass(frozen=True)
class StateLayout:
    """Indices of the state components; ``B`` and ``gamma`` are None in the 6-state model."""

    n: int
    names: tuple
    Q: int
    My: int
    Mx: int
    B: int | None
    w: int
    psi: int
    phi: int
    gamma: int | None

    @property
    def half(self) -> int:
        return self.n // 2

    @property
    def conj_sign(self) -> np.ndarray:
        """Signs s such that (s_i S_i, S_{i+n/2}) are work-conjugate (−B pairs with gamma)."""
        s = np.ones(self.half)
        if self.B is not None:
            s[self.B] = -1.0
        return s


LAYOUT8 = StateLayout(8, ("Q", "My", "Mx", "B", "w", "psi", "phi", "gamma"), 0, 1, 2, 3, 4, 5, 6, 7)
LAYOUT6 = StateLayout(6, ("Q", "My", "Mx", "w", "psi", "phi"), 0, 1, 2, None, 3, 4, 5, None)


def layout_for(rail: RailSection) -> StateLayout:
    """8-state layout if the rail has a warping constant, else the 6-state layout."""
    return LAYOUT8 if rail.has_warping else LAYOUT6


def state_scale(rail: RailSection, length: float) -> np.ndarray:
    """Diagonal D of the scaling S = D S~ (docs/physics.md): forces by EI/L^k, rotations by 1/L."""
    EI, L = rail.E * rail.I, float(length)
    if rail.has_warping:
        return np.array([EI / L**3, EI / L**2, EI / L**2, EI / L, 1.0, 1.0 / L, 1.0 / L, 1.0 / L**2])
    return np.array([EI / L**3, EI / L**2, EI / L**2, 1.0, 1.0 / L, 1.0 / L])


def field_matrix(rail: RailSection, curvature: float, omega, scale_length: float | None = None) -> np.ndarray:
    """A(ω) of dS/ds = A S, shape omega.shape + (n, n), complex. ``omega`` may be complex.

    With ``scale_length`` L the matrix of the scaled state S~ = D⁻¹ S is returned,
    A~ = D⁻¹ A D (see :func:`state_scale`); its entries are O(1) for ω and L of the problem.
    """
    w = np.asarray(omega)
    # a complex circular frequency (ω − iη, exponential-window methods) is allowed; real input
    # stays float as before
    w = w.astype(complex) if np.iscomplexobj(w) else w.astype(float)
    lay = layout_for(rail)
    n = lay.n
    k = float(curvature)
    E, G = rail.E, rail.G
    if rail.loss_factor > 0.0:          # Kelvin–Voigt rail damping (causal)
        visc = 1.0 + 1j * w * rail.damping_time
        E, G = E * visc, G * visc
    rho = rail.rho
    w2 = w**2
    A = np.zeros(w.shape + (n, n), dtype=complex)
    Q, My, Mx, wi, psi, phi = lay.Q, lay.My, lay.Mx, lay.w, lay.psi, lay.phi
    A[..., Q, wi] = -rho * rail.A * w2
    A[..., My, Q] = 1.0
    A[..., My, Mx] = -k
    A[..., My, psi] = -rho * rail.I * w2
    A[..., Mx, My] = k
    A[..., Mx, phi] = -rho * rail.I_p * w2
    A[..., wi, Q] = 1.0 / (rail.shear_coef * G * rail.A)
    A[..., wi, psi] = -1.0
    A[..., psi, My] = 1.0 / (E * rail.I)
    A[..., psi, phi] = -k
    A[..., phi, psi] = k
    if lay.B is not None:
        B, gam = lay.B, lay.gamma
        GJs = G * rail.J - (rho * rail.I_w * w2 if rail.warping_inertia else 0.0)
        A[..., B, Mx] = 1.0
        A[..., B, gam] = -GJs
        A[..., phi, gam] = 1.0
        A[..., gam, B] = -1.0 / (E * rail.I_w)
    else:
        A[..., phi, Mx] = 1.0 / (G * rail.J)
    if scale_length is not None:
        D = state_scale(rail, scale_length)
        A = A * (D[None, :] / D[:, None])
    return A


def transfer_expm(A: np.ndarray, length) -> np.ndarray:
    """Field transfer matrix e^{A·length} by scipy.linalg.expm (batched over leading axes).

    ``length`` may be an array broadcasting against A's leading axes.
    """
    L = np.asarray(length, dtype=float)
    import scipy.linalg    # here, not at the top: a rail FMU that loads its tables never needs it
    return scipy.linalg.expm(A * L[..., None, None])


def _taylor_squaring(X: np.ndarray, squarings: int, order: int) -> np.ndarray:
    """I + T_a with T_a = e^{X} − I by a Taylor series (Paterson–Stockmeyer evaluation in X⁴
    blocks when order = 12), then ``squarings`` incremental squarings T_a ← 2 T_a + T_a², which
    returns e^{X·2^squarings} without the round-off of adding I to a small increment."""
    n = X.shape[-1]
    eye = np.eye(n)
    if order == 12:
        X2 = X @ X
        X3 = X2 @ X
        X4 = X2 @ X2
        c = 1.0 / np.array([math.factorial(k) for k in range(13)])
        Q = lambda j: c[4 * j] * eye + c[4 * j + 1] * X + c[4 * j + 2] * X2 + c[4 * j + 3] * X3  # noqa: E731
        Ta = Q(0) - eye + X4 @ (Q(1) + X4 @ (Q(2) + X4 * c[12]))
    else:
        P = eye + X / order
        for k in range(order - 1, 1, -1):
            P = eye + (X @ P) / k
        Ta = X @ P
    for _ in range(squarings):
        Ta = 2.0 * Ta + Ta @ Ta
    return eye + Ta


def transfer_pim(A: np.ndarray, length, N: int = 20, order: int = 4) -> np.ndarray:
    """e^{A·length} by the precise integration method (the paper's Eq. 23, Zhong's form).

    e^{Aτ} = I + T_a with τ = length/2^N and a Taylor T_a of the given order; the 2^N-fold
    squaring is done on the increment, T_a ← 2 T_a + T_a², so that I + T_a keeps full precision.
    """
    L = np.asarray(length, dtype=float)
    return _taylor_squaring(A * (L[..., None, None] / 2.0**N), N, order)


def expm_fast(M: np.ndarray, theta: float = 0.5, order: int = 12) -> np.ndarray:
    """e^{M} for a stack of small matrices: one diagonal balancing for the whole stack, then the
    precise integration method with as many squarings as the largest norm needs.

    Truncation error per step ≤ θ^{order+1}/(order+1)! (2e-14 for the defaults); agrees with
    scipy.linalg.expm to round-off (tests/core/test_field.py) and is several times faster on stacks.
    """
    M = np.asarray(M)
    if M.ndim == 2:
        return expm_fast(M[None], theta, order)[0]
    big = np.abs(M).reshape(-1, *M.shape[-2:]).max(axis=0)
    import scipy.linalg    # here, not at the top: a rail FMU that loads its tables never needs it
    _, (sc, _) = scipy.linalg.matrix_balance(big + np.eye(M.shape[-1]) * 1e-300, permute=False, separate=True)
    Mb = M * (sc[None, :] / sc[:, None])
    norm = np.abs(Mb).sum(axis=-2).max()
    s = max(0, int(np.ceil(np.log2(norm / theta)))) if norm > 0 else 0
    E = _taylor_squaring(Mb / 2.0**s, s, order)
    return E * (sc[:, None] / sc[None, :])


def point_support_matrix(layout: StateLayout, k_v, k_roll=None, scale: np.ndarray | None = None) -> np.ndarray:
    """Support point matrix P with S+ = P S−: ΔQ = k_v w, ΔM_x = k_roll phi (docs/physics.md).

    k_v (N/m) and k_roll (N·m/rad) are arrays over frequency; with ``scale`` (D of
    :func:`state_scale`) the matrix acts on scaled states.
    """
    kv = np.asarray(k_v, dtype=complex)
    P = np.broadcast_to(np.eye(layout.n, dtype=complex), kv.shape + (layout.n, layout.n)).copy()
    d = np.ones(layout.n) if scale is None else scale
    P[..., layout.Q, layout.w] = kv * d[layout.w] / d[layout.Q]
    if k_roll is not None:
        kr = np.asarray(k_roll, dtype=complex)
        P[..., layout.Mx, layout.phi] = kr * d[layout.phi] / d[layout.Mx]
    return P


def load_jump(layout: StateLayout, force: float = 0.0, torque: float = 0.0, scale: np.ndarray | None = None) -> np.ndarray:
    """Jump ΔS at a point load: upward force F_z gives ΔQ = −F_z, torque T_x gives ΔM_x = −T_x."""
    dS = np.zeros(layout.n, dtype=complex)
    dS[layout.Q] = -force
    dS[layout.Mx] = -torque
    if scale is not None:
        dS = dS / scale
    return dS


def shear_wave_constants(rail: RailSection) -> tuple[float, float]:
    """(c, Z) of the free rail's shear waves: the speed c = √(k_s G/ρ) (m/s) and the impedance a
    point force sees, Z = 2√(ρA k_s G A) (N·s/m, the waves going both ways; Z c = 2 k_s G A)."""
    return (math.sqrt(rail.shear_coef * rail.G / rail.rho),
            2.0 * math.sqrt(rail.rho * rail.A * rail.shear_coef * rail.G * rail.A))


def shear_waves(rail: RailSection, w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """H_s = e^{−iω|r|/c*}/(iωZ*) (m/N, shape (nf, nr)): the free rail's receptance at ω = w (rad/s)
    and distances r (m) from a point force, where only its shear waves remain (well above the
    cut-on of the second wave branch, supports softer than Z); c* = c √(1 + iωτ), Z* = Z √(1 + iωτ),
    (c, Z) = :func:`shear_wave_constants`, τ the rail's damping time (docs/kinks.md)."""
    c, Z = shear_wave_constants(rail)
    w = np.asarray(w, dtype=float)
    sq = np.sqrt(1.0 + 1j * w * rail.damping_time)[:, None]
    return np.exp(-1j * w[:, None] * np.abs(np.asarray(r, dtype=float))[None, :] / (c * sq)) / (1j * w[:, None] * Z * sq)
