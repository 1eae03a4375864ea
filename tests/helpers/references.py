"""Independent reference models for the verification of the curvedrail core.

Everything here is written from first principles (docs/physics.md re-derived by hand),
with numpy/scipy only. Nothing in this module imports the code under test except that callers
pass its parameter objects (RailSection, pads), whose attributes are read as plain numbers.

Conventions: time dependence e^{i w t}; w up, upward force positive; shear strain w' + psi.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg


# --------------------------------------------------------------------------------------------
# Hand-written field matrices (state order of docs/physics.md: {Q, M_y, M_x, B, w, psi, phi, gamma})
# --------------------------------------------------------------------------------------------
def shear_modulus(rail) -> float:
    return rail.E / (2.0 * (1.0 + rail.nu))


def timoshenko_matrix(rail, omega: float) -> np.ndarray:
    """Straight Timoshenko beam, state {Q, M_y, w, psi}.

    Q = kGA (w' + psi), M_y = EI psi'; Q' = -rhoA w^2 w ... written out row by row:
    Q' = -rho A w^2 w;  M_y' = Q - rho I w^2 psi;  w' = Q/kGA - psi;  psi' = M_y/EI.
    """
    G = shear_modulus(rail)
    kGA = rail.shear_coef * G * rail.A
    w2 = omega**2
    return np.array([
        [0.0, 0.0, -rail.rho * rail.A * w2, 0.0],
        [1.0, 0.0, 0.0, -rail.rho * rail.I * w2],
        [1.0 / kGA, 0.0, 0.0, -1.0],
        [0.0, 1.0 / (rail.E * rail.I), 0.0, 0.0],
    ], dtype=complex)


def vlasov_matrix(rail, omega: float) -> np.ndarray:
    """Straight Vlasov torsion bar, state {M_x, B, phi, gamma} (gamma = phi' when kappa = 0).

    M_x = GJ gamma + B', B = -EI_w gamma'; M_x' = -rho I_p w^2 phi (torque balance),
    so B' = M_x - GJ* gamma, phi' = gamma, gamma' = -B/EI_w, GJ* = GJ - rho I_w w^2.
    """
    G = shear_modulus(rail)
    GJs = G * rail.J - (rail.rho * rail.I_w * omega**2 if rail.warping_inertia else 0.0)
    return np.array([
        [0.0, 0.0, -rail.rho * rail.I_p * omega**2, 0.0],
        [1.0, 0.0, 0.0, -GJs],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, -1.0 / (rail.E * rail.I_w), 0.0, 0.0],
    ], dtype=complex)


def curved_matrix8(rail, kappa: float, omega: float) -> np.ndarray:
    """Full 8-state curved matrix assembled from the two straight blocks plus the kappa couplings.

    Couplings (docs/physics.md): M_y' gets -kappa M_x, M_x' gets +kappa M_y (moment equilibrium of a
    curved bar), psi' gets -kappa phi (bending strain psi' + kappa phi), phi' gets +kappa psi
    (gamma = phi' - kappa psi).
    """
    A = np.zeros((8, 8), dtype=complex)
    tb = [0, 1, 4, 5]  # Q, M_y, w, psi
    vb = [2, 3, 6, 7]  # M_x, B, phi, gamma
    A[np.ix_(tb, tb)] = timoshenko_matrix(rail, omega)
    A[np.ix_(vb, vb)] = vlasov_matrix(rail, omega)
    A[1, 2] -= kappa
    A[2, 1] += kappa
    A[5, 6] -= kappa
    A[6, 5] += kappa
    return A


# --------------------------------------------------------------------------------------------
# Fork-supported span: sine modes (docs/physics.md), q = [W, Psi, Phi]
#   w = W sin(kx), psi = Psi cos(kx), phi = Phi sin(kx)
# --------------------------------------------------------------------------------------------
def fork_modal_matrices(rail, kappa: float, k, torsional_inertia: bool = True):
    """Stiffness and mass matrices (per unit L/2) of the modes k = n pi / L (k scalar or 1-D).

    shear strain  w' + psi          = (k W + Psi) cos
    bending       psi' + kappa phi  = (-k Psi + kappa Phi) sin
    twist         gamma             = (k Phi - kappa Psi) cos,  gamma' = -k (k Phi - kappa Psi) sin
    Kinetic energy density rhoA w_t^2 + rho I psi_t^2 + rho I_p phi_t^2 + rho I_w gamma_t^2 (the
    last only with warping inertia, which the field matrix represents by GJ* = GJ - rho I_w w^2).
    Returns K, M of shape k.shape + (3, 3).
    """
    k = np.asarray(k, dtype=float)
    G = shear_modulus(rail)
    kGA = rail.shear_coef * G * rail.A
    EI = rail.E * rail.I
    Ct = G * rail.J + rail.E * rail.I_w * k**2
    z = np.zeros_like(k)
    one = np.ones_like(k)

    def mat(rows):
        return np.stack([np.stack(r, -1) for r in rows], -2)

    shear = mat([[k * k, k, z], [k, one, z], [z, z, z]])
    twist = mat([[z, z, z], [z, kappa**2 * one, -k * kappa], [z, -k * kappa, k * k]])
    bend = mat([[z, z, z], [z, k * k, -k * kappa], [z, -k * kappa, kappa**2 * one]])
    K = kGA * shear + EI * bend + Ct[..., None, None] * twist
    M = np.broadcast_to(np.diag([rail.rho * rail.A, rail.rho * rail.I,
                                 rail.rho * rail.I_p if torsional_inertia else 0.0]), K.shape).copy()
    if rail.warping_inertia and rail.I_w > 0:
        M = M + rail.rho * rail.I_w * twist
    return K, M


def fork_modal_frequencies(rail, kappa: float, L: float, f_max: float, n_max: int = 400) -> np.ndarray:
    """All natural frequencies (Hz) below f_max of the fork-supported span from the 3x3 problems."""
    out = []
    for n in range(1, n_max + 1):
        K, M = fork_modal_matrices(rail, kappa, n * math.pi / L)
        lam = scipy.linalg.eigh(K, M, eigvals_only=True)
        f = np.sqrt(np.clip(lam, 0.0, None)) / (2 * math.pi)
        out.extend(f[f < f_max])
    return np.sort(np.array(out))


def culver_frequency(EI, rhoA, Ct, kappa, k) -> float:
    """Culver (1967): omega^2 = EI k^2 (k^2 - kappa^2)^2 / [rho A (k^2 + kappa^2 EI / C_t)], in Hz."""
    w2 = EI * k**2 * (k**2 - kappa**2) ** 2 / (rhoA * (k**2 + kappa**2 * EI / Ct))
    return math.sqrt(w2) / (2 * math.pi)


def fork_modal_receptance(rail, kappa, L, omega, x, xi, load="force", response="w", n_modes=20000):
    """Modal sine series of the fork-supported span (complex receptance, undamped).

    Unit generalized load: force F at xi -> (L/2)(K - w^2 M) q = F sin(k xi) e_W; torque T ->
    T sin(k xi) e_Phi. Response w = sum W sin(kx), phi = sum Phi sin(kx).
    Returns (H, tail) with tail a bound on the truncated terms (point terms decay like 1/n^2).
    """
    n = np.arange(1, n_modes + 1)
    k = n * math.pi / L
    Ks, Ms = fork_modal_matrices(rail, kappa, k)
    Z = Ks - omega**2 * Ms
    jl = 0 if load == "force" else 2
    jr = 0 if response == "w" else 2
    rhs = np.zeros((len(n), 3))
    rhs[:, jl] = 1.0
    # Singular (Phi-free) rows cannot occur for kappa != 0; for kappa = 0 the blocks decouple and the
    # torsional inertia keeps Z regular at omega > 0.
    q = np.linalg.solve(Z, rhs[..., None])[..., 0]
    terms = (2.0 / L) * np.sin(k * x) * np.sin(k * xi) * q[:, jr]
    # Beyond the bending and torsion resonances |q_n| falls like 1/n^2 (shear or St Venant
    # stiffness dominates), so with |sin sin| <= 1: sum_{m>N} (2/L)|q_m| <= (2/L)|q_N| N.
    tail = (2.0 / L) * abs(q[-1, jr]) * n_modes
    return terms.sum(), tail


# --------------------------------------------------------------------------------------------
# Infinite straight Timoshenko beam on a continuous Winkler foundation (kf complex, N/m^2)
# --------------------------------------------------------------------------------------------
def winkler_timoshenko_receptance(rail, kf, omega, x=0.0) -> complex:
    """w(x)/F for an upward unit force at 0, from the dispersion relation and residues.

    Fourier transform w(x) = (1/2pi) int W(k) e^{ikx} dk of
      kGA (w'' + psi') - (kf - rhoA w^2) w = -F delta,   EI psi'' - kGA (w' + psi) + rho I w^2 psi = 0
    gives W = F D(k) / P(k^2) with D = EI k^2 + kGA - rho I w^2 and
      P(s) = kGA EI s^2 + [(kf - rhoA w^2) EI - kGA rho I w^2] s + (kf - rhoA w^2)(kGA - rho I w^2).
    Closing in the upper half plane (x >= 0): w = i sum_j D(k_j) e^{i k_j |x|} / (2 k_j P'(s_j)),
    k_j = sqrt(s_j) with Im k_j > 0 (needs a lossy foundation so no pole is real).
    """
    G = shear_modulus(rail)
    kGA = rail.shear_coef * G * rail.A
    EI = rail.E * rail.I
    rA, rI = rail.rho * rail.A, rail.rho * rail.I
    w2 = omega**2
    a = kGA * EI
    b = (kf - rA * w2) * EI - kGA * rI * w2
    c = (kf - rA * w2) * (kGA - rI * w2)
    s = np.roots([a, b, c])
    H = 0.0j
    for j in range(2):
        kj = np.sqrt(complex(s[j]))
        if kj.imag < 0:
            kj = -kj
        Dj = EI * s[j] + kGA - rI * w2
        dP = a * (s[j] - s[1 - j])
        H += 1j * Dj * np.exp(1j * kj * abs(x)) / (2.0 * kj * dP)
    return H


def winkler_euler_static(EI, k) -> float:
    """Static point receptance of an infinite Euler-Bernoulli beam on Winkler foundation: beta/(2k)."""
    beta = (k / (4.0 * EI)) ** 0.25
    return beta / (2.0 * k)


# --------------------------------------------------------------------------------------------
# Supports
# --------------------------------------------------------------------------------------------
def double_layer_by_dof(kr, kb, Ms, omega):
    """Support stiffness from the 2-dof model: rail displacement w imposed, sleeper u free.

    -Ms w^2 u = kr (w - u) - kb u  ->  u = kr w / (kr + kb - Ms w^2); force on rail side kr (w - u).
    """
    u = kr / (kr + kb - Ms * omega**2)
    return kr * (1.0 - u)


def zener_loss_factor(eta_max, f_peak, f):
    """Loss factor of a standard linear solid with peak eta_max at f_peak: 2 eta_max x/(1 + x^2)."""
    x = np.asarray(f, float) / f_peak
    return 2.0 * eta_max * x / (1.0 + x * x)


# --------------------------------------------------------------------------------------------
# Bloch multipliers of the periodic cell, from the hand-written matrix (for decay estimates)
# --------------------------------------------------------------------------------------------
def bloch_multipliers(rail, kappa, d, k_v, k_roll, omega) -> np.ndarray:
    """Eigenvalues of T = P e^{A d} (8-state), P = I + k_v e_Q e_w^T + k_roll e_Mx e_phi^T.

    The state is scaled by forces EI/d^k and rotations 1/d (any diagonal similarity leaves the
    eigenvalues unchanged; it only keeps expm and eig well conditioned).
    """
    EI = rail.E * rail.I
    D = np.array([EI / d**3, EI / d**2, EI / d**2, EI / d, 1.0, 1.0 / d, 1.0 / d, 1.0 / d**2])
    A = curved_matrix8(rail, kappa, omega)
    As = A * (D[None, :] / D[:, None])
    P = np.eye(8, dtype=complex)
    P[0, 4] = k_v * D[4] / D[0]
    P[2, 6] = k_roll * D[6] / D[2]
    return np.linalg.eigvals(P @ scipy.linalg.expm(As * d))


# --------------------------------------------------------------------------------------------
# The rail with both planes (docs/physics-lateral.md): fork-supported span, sine modes
#   w = W sin, psi = Psi cos, phi = Phi sin, v = V sin, chi = X cos, u = U cos (k = n pi / L)
# --------------------------------------------------------------------------------------------
def fork_modal_matrices_3d(rail, kappa, k, lat_shear_coef, e_c):
    """Stiffness and mass (per unit L/2) in q = [W, Psi, Phi, V, X, U] from the energies.

    Strains (v outward, e the centroid above the SC, u the centroid's axial displacement):
      w' + psi                         = (k W + Psi) cos
      psi' + kappa phi                 = (-k Psi + kappa Phi) sin
      gamma = phi' - kappa psi         = (k Phi - kappa Psi) cos     (torsion GJ + EI_w k^2)
      v' + chi - kappa (u - e psi)     = (kappa e Psi + k V + X - kappa U) cos
      chi'                             = -k X sin
      u' + kappa (v + e phi)           = (kappa e Phi + kappa V - k U) sin
    Kinetic energy: rho [A w^2 + I psi^2 + I_lat chi^2 + A u^2 + A (v + e phi)^2
    + (I_p - A e^2) phi^2 + I_w gamma^2]: the mass couples V and Phi by rho A e.
    """
    G = shear_modulus(rail)
    z = 0.0
    b = [(rail.shear_coef * G * rail.A, [k, 1, z, z, z, z]),
         (rail.E * rail.I, [z, -k, kappa, z, z, z]),
         (G * rail.J + rail.E * rail.I_w * k**2, [z, -kappa, k, z, z, z]),
         (lat_shear_coef * G * rail.A, [z, kappa * e_c, z, k, 1, -kappa]),
         (rail.E * rail.I_lat, [z, z, z, z, -k, z]),
         (rail.E * rail.A, [z, z, kappa * e_c, kappa, z, -k])]
    K = sum(c * np.outer(v, v) for c, v in b)
    rho = rail.rho
    M = np.diag([rho * rail.A, rho * rail.I, rho * rail.I_p, rho * rail.A, rho * rail.I_lat, rho * rail.A])
    M[2, 3] = M[3, 2] = rho * rail.A * e_c
    if rail.warping_inertia and rail.I_w > 0:
        t = np.array([z, -kappa, k, z, z, z])
        M = M + rho * rail.I_w * np.outer(t, t)
    return K, M


def fork_modal_frequencies_3d(rail, kappa, L, lat_shear_coef, e_c, n_max):
    """Natural frequencies (Hz) of the fork-supported span, six per half-wave number n <= n_max,
    returned as (n, f) pairs sorted by f."""
    out = []
    for n in range(1, n_max + 1):
        K, M = fork_modal_matrices_3d(rail, kappa, n * math.pi / L, lat_shear_coef, e_c)
        lam = scipy.linalg.eigh(K, M, eigvals_only=True)
        out += [(n, math.sqrt(max(x, 0.0)) / (2 * math.pi)) for x in lam]
    return sorted(out, key=lambda p: p[1])


def ring_inextensional_frequency(EI, rhoA, kappa, k) -> float:
    """Classic in-plane inextensional Euler-Bernoulli arc/ring mode (Hz), e.g. Love; Blevins:
    omega^2 = EI k^2 (k^2 - kappa^2)^2 / [rho A (k^2 + kappa^2)]; for a ring k = n/R."""
    return math.sqrt(EI * k**2 * (k**2 - kappa**2) ** 2 / (rhoA * (k**2 + kappa**2))) / (2 * math.pi)


def winkler_timoshenko_static(EI, kGA, kf, x=0.0) -> float:
    """Static deflection per unit force of an infinite Timoshenko beam on a Winkler foundation kf
    (N/m^2), by residues of W(k) = (EI k^2 + kGA)/(kGA EI k^4 + kf EI k^2 + kf kGA) (the static
    case of winkler_timoshenko_receptance; the two roots s = k^2 are complex for rail data)."""
    a, b, c = kGA * EI, kf * EI, kf * kGA
    s = np.roots([a, b, c]).astype(complex)
    H = 0.0j
    for j in range(2):
        kj = np.sqrt(s[j])
        if kj.imag < 0:
            kj = -kj
        H += 1j * (EI * s[j] + kGA) * np.exp(1j * kj * abs(x)) / (2.0 * kj * a * (s[j] - s[1 - j]))
    return float(H.real)


def winkler_bar_static(EA, kf) -> float:
    """Static axial displacement per unit axial force of an infinite bar on a foundation kf (N/m^2):
    u(0) = 1/(2 sqrt(EA kf))."""
    return 1.0 / (2.0 * math.sqrt(EA * kf))


def straight_lateral_torsional_receptance(rail, lat_shear_coef, z_h, z_f, e_c, k_lat, k_roll, omega, x=0.0):
    """Head-to-head lateral receptance (v + z_h phi per outward force at the head) of an infinite
    straight rail on a continuous foundation: lateral k_lat (N/m^2, complex) at the foot height
    z_f and roll k_roll (N m/rad per m), by the Fourier integral of the 3x3 dynamic stiffness in
    q = [V, X, Phi] for v = V e^{ikx}, chi = X e^{ikx}, phi = Phi e^{ikx}:

      k_y GA |ik V + X|^2 + EI_lat k^2 |X|^2 + (GJ k^2 + EI_w k^4) |Phi|^2 + k_lat |V + z_f Phi|^2
      + k_roll |Phi|^2 - w^2 [rho A |V + e Phi|^2 + rho I_lat |X|^2 + (rho I_p - rho A e^2) |Phi|^2
      + rho I_w k^2 |Phi|^2]

    H(x) = (1/2 pi) int c^H Z(k)^-1 c e^{ikx} dk, c = [1, 0, z_h]; even in k, integrated on [0, inf)
    by scipy.integrate.quad (cos weight for x != 0). Needs a lossy foundation or omega below the
    first cut-on (no real pole)."""
    import scipy.integrate

    G = shear_modulus(rail)
    kGA, EIl = lat_shear_coef * G * rail.A, rail.E * rail.I_lat
    rho, w2 = rail.rho, omega**2
    c = np.array([1.0, 0.0, z_h])

    def g(k):
        Z = np.zeros((3, 3), dtype=complex)
        a = np.array([1j * k, 1.0, 0.0])
        Z += kGA * np.outer(np.conj(a), a)
        Z[1, 1] += EIl * k * k - rho * rail.I_lat * w2
        Z[2, 2] += G * rail.J * k * k + rail.E * rail.I_w * k**4 + k_roll \
            - w2 * (rho * rail.I_p - rho * rail.A * e_c**2 + rho * rail.I_w * k * k)
        b = np.array([1.0, 0.0, z_f])
        Z += k_lat * np.outer(b, b)
        m = np.array([1.0, 0.0, e_c])
        Z -= w2 * rho * rail.A * np.outer(m, m)
        return c @ np.linalg.solve(Z, c)

    out = 0.0j
    for part in (np.real, np.imag):
        fn = lambda k: float(part(g(k)))  # noqa: E731
        if x == 0.0:
            val = scipy.integrate.quad(fn, 0.0, np.inf, epsabs=0.0, epsrel=1e-11, limit=400)[0]
        else:
            # finite pieces with the cos weight (QAWO); beyond k = 1e4 rad/m the integrand is below
            # 1e-8 of its value at 0 (it falls like 1/k^2) and its cos-weighted tail like 1/(x k^2)
            edges = np.concatenate([[0.0], np.geomspace(1.0, 1e4, 41)])
            val = sum(scipy.integrate.quad(fn, a, b, weight="cos", wvar=abs(x), epsabs=0.0, epsrel=1e-11,
                                           limit=400)[0] for a, b in zip(edges[:-1], edges[1:]))
        out += (1.0 if part is np.real else 1j) * val / math.pi
    return out
