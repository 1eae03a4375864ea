"""Verification of the rail with both planes (curvedrail.track.field3d, curvedrail.track.periodic3d).

References (docs/physics-lateral.md "Verification"): the hand-written straight Timoshenko and bar
matrices; the existing out-of-plane PeriodicTrack (the 3D model with the section heights set to 0
must reproduce it); the existing solver used as a lateral Timoshenko beam on discrete springs; the
closed-form static Timoshenko beam and bar on a continuous foundation; the closed-form dynamic
Timoshenko beam on a damped Winkler foundation; the fork-supported curved span's sine modes from
an energy (Rayleigh-Ritz with exact modes) 6x6 eigenproblem written independently of the field
matrix, and its inextensional limit against the classic ring formula; a long finite track
assembled from element dynamic stiffness matrices (a second method); reciprocity; passivity.
"""
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.sparse
import scipy.sparse.linalg

import references as ref
from curvedrail import CHN60, DirectFixation, Kelvin, ParameterError, PeriodicTrack, Track
from curvedrail.track.field3d import (LAYOUT12, LAYOUT14, field_matrix3d, layout3d_for, load_jump3d, point_matrix,
                                response_row, state_scale3d, support_stiffness)
from curvedrail.track.lateral import (LateralSection, LateralSupport, Track3D, ballasted_3d,
                                metro_3d)
from curvedrail.track.periodic3d import PeriodicTrack3D, support_stiffness_of

SEC = LateralSection()


def _proxy_lateral_rail(rail, sec):
    """The rail as seen by lateral bending: I -> I_lat, shear coefficient -> the lateral one."""
    return replace(rail, I=rail.I_lat, shear_coef=sec.shear_coef)


# --------------------------------------------------------------------------------------------
# Field matrix
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rail", [CHN60, replace(CHN60, I_w=0.0, loss_factor=0.02)])
def test_trace_zero_hamiltonian_and_straight_split(rail):
    # tr A = 0 (so det T = 1 and the Bloch multipliers pair as lambda, 1/lambda) and the
    # Hamiltonian form J A symmetric with J = [[0, I], [-I, 0]] in work-conjugate variables
    # (reciprocity): exact zeros / round-off (1e-12 of the largest entry).
    w = 2 * np.pi * np.array([3.0, 700.0, 4000.0])
    lay = layout3d_for(rail)
    h = lay.half
    for kappa in (0.0, 1 / 400, -1 / 3):
        A = field_matrix3d(rail, SEC, kappa, w)
        assert np.abs(np.trace(A, axis1=-2, axis2=-1)).max() == 0.0
        s = np.concatenate([lay.conj_sign, np.ones(h)])
        As = A * s[:, None] / s[None, :]                 # the state (s f, q): conjugate pairs
        J = np.block([[np.zeros((h, h)), np.eye(h)], [-np.eye(h), np.zeros((h, h))]])
        JA = J @ As
        assert np.abs(JA - np.swapaxes(JA, -1, -2)).max() <= 1e-12 * np.abs(JA).max()
    # kappa = 0, heights 0: lateral Timoshenko {V, M_z, v, chi} and bar {N, u} split off, each equal
    # to the hand-written matrices (the out-of-plane block is tested in test_field.py).
    A = field_matrix3d(rail, SEC.uncoupled(), 0.0, w)
    lat = [lay.V, lay.Mz, lay.v, lay.chi]
    bar = [lay.N, lay.u]
    oop = list(lay.oop)
    for k, wk in enumerate(w):
        E = rail.E * (1 + 1j * wk * rail.damping_time)
        G = E / (2 * (1 + rail.nu))
        Tl = ref.timoshenko_matrix(SimpleNamespace(E=E, nu=rail.nu, rho=rail.rho, A=rail.A, I=rail.I_lat,
                                                   shear_coef=SEC.shear_coef), wk)
        assert ref.shear_modulus(SimpleNamespace(E=E, nu=rail.nu)) == G
        np.testing.assert_allclose(A[k][np.ix_(lat, lat)], Tl, rtol=1e-14, atol=0)
        Tb = np.array([[0, -rail.rho * rail.A * wk**2], [1 / (E * rail.A), 0]])
        np.testing.assert_allclose(A[k][np.ix_(bar, bar)], Tb, rtol=1e-14, atol=0)
        for blk, rest in ((lat, bar + oop), (bar, lat + oop)):
            assert not A[k][np.ix_(blk, rest)].any() and not A[k][np.ix_(rest, blk)].any()
    # kappa = 0 with the real heights: the bar still splits off; lateral couples with torsion only
    # through the mass centre (rho A e omega^2 in V' and M_x').
    A = field_matrix3d(rail, SEC, 0.0, w)
    rest = [i for i in range(lay.n) if i not in bar]
    assert not A[:, bar][:, :, rest].any() and not A[:, rest][:, :, bar].any()
    assert np.allclose(A[:, lay.V, lay.phi], -rail.rho * rail.A * SEC.e_c * w**2, rtol=1e-14)


# --------------------------------------------------------------------------------------------
# Coupling off against the uncoupled solutions
# --------------------------------------------------------------------------------------------
def test_heights_zero_reproduce_the_out_of_plane_periodic_track():
    # Same track, heights 0: the in-plane block decouples and the out-of-plane receptances must be
    # those of curvedrail.track.periodic.PeriodicTrack to round-off. Round-off bound as in
    # test_periodic.test_reciprocity: eps x cond(amplitude system) (<= 3e2 here) x cond(Bloch
    # eigenvectors). The last grows near the vertical shear cut-on (~5 kHz), where a wave pair
    # (lambda, 1/lambda) merges: observed <= 1e-9 below 2 kHz and 1.6e-7 at 4.8 kHz, entries scaled
    # by sqrt(|H_rr| |H_ll|) at the point. Tolerances 1e-8 below 2 kHz, 1e-6 above.
    f = np.array([0.05, 10.0, 60.0, 300.0, 560.0, 1000.0, 2500.0, 4800.0])
    for trk in (metro_3d(400.0), ballasted_3d(-250.0)):
        t3 = trk.uncoupled()
        p3, p = PeriodicTrack3D(t3, f), PeriodicTrack(t3.track, f)
        x = np.array([0.0, 0.21, 1.4, -0.9])
        for xi in (0.0, 0.17):
            a = np.stack([[p3.receptance(x, xi, ld, r) for ld in ("force", "torque")] for r in ("w", "phi")])
            b = np.stack([[p.receptance(x, xi, ld, r) for ld in ("force", "torque")] for r in ("w", "phi")])
            # scale each (r, l) entry by sqrt(|H_rr| |H_ll|) at the point: the natural size of a
            # cross term (dimensionally consistent)
            pt = np.abs(b[:, :, :, :1])
            diag = np.stack([pt[0, 0], pt[1, 1]])
            scale = np.sqrt(diag[:, None] * diag[None, :])
            err = (np.abs(a - b) / scale).max(axis=(0, 1, 3))
            assert np.all(err[f < 2000.0] <= 1e-8) and np.all(err <= 1e-6), err
        # ... and no in-plane response to out-of-plane loads (exact zeros are not guaranteed by the
        # eigen-solver mixing degenerate waves: 1e-7 of the lateral point receptance)
        lat = p3.receptance(x, 0.0, "force", "lateral")
        assert np.all(np.abs(lat) <= 1e-7 * np.abs(p3.receptance([0.0], 0.0, "lateral", "lateral")))


def test_straight_uncoupled_lateral_is_a_timoshenko_beam_on_discrete_springs():
    # kappa = 0, heights 0: lateral force -> lateral displacement is a Timoshenko beam (I_lat,
    # k_y = 0.5) on discrete springs k_y + i w c_y: the out-of-plane PeriodicTrack of a proxy rail
    # with those data (its torsion decoupled at kappa = 0, roll restraint off) is the reference.
    # Round-off as above: 1e-7 of the point receptance.
    f = np.array([0.05, 20.0, 90.0, 400.0, 530.0, 900.0, 2000.0, 4500.0])
    t3 = replace(metro_3d(math.inf), section=SEC.uncoupled())
    sup = t3.support.lateral
    proxy = Track(_proxy_lateral_rail(CHN60, SEC), DirectFixation(Kelvin(sup.k, sup.c), pad_width=0.0), spacing=0.625)
    p3, p = PeriodicTrack3D(t3, f), PeriodicTrack(proxy, f)
    x = np.array([0.0, 0.3125, 2.0, -1.1])
    for xi in (0.0, 0.3125):
        a, b = p3.receptance(x, xi, "lateral", "lateral"), p.receptance(x, xi, "force", "w")
        assert np.all(np.abs(a - b) <= 1e-7 * np.abs(b[:, :1])), np.max(np.abs(a - b) / np.abs(b[:, :1]))


def _continuous(t3, kf_lat, kf_long, omega):
    """Foundation per metre: lateral kf_lat on the SC (heights 0), axial kf_long; nothing else."""
    lay = layout3d_for(t3.track.rail)
    return support_stiffness(lay, t3.section, 0.0 * omega, 0.0 * omega, kf_lat, kf_long)


def test_static_lateral_and_axial_on_a_continuous_foundation():
    # Straight, heights 0, no fasteners, continuous lateral foundation 16 MN/m^2 (10 MN/m per
    # 0.625 m) and axial 32 MN/m^2: at 1e-4 Hz (static to (f/f_cut)^2 ~ 1e-12) the lateral
    # deflection against the closed-form static Timoshenko beam on Winkler foundation and the
    # axial one against 1/(2 sqrt(EA k)); both to 1e-9 (round-off of the Bloch solve).
    t3 = replace(metro_3d(math.inf), section=SEC.uncoupled())
    f = np.array([1e-4])
    w = 2 * np.pi * f
    kl, kx = 10e6 / 0.625, 20e6 / 0.625
    p3 = PeriodicTrack3D(t3, f, foundation=_continuous(t3, kl, kx, w), point_supports=False)
    rail = CHN60
    EI, kGA = rail.E * rail.I_lat, SEC.shear_coef * rail.G * rail.A
    x = np.array([0.0, 0.4, 1.5, -3.0])
    for xi in (0.0, 0.2):
        H = p3.receptance(x + xi, xi, "lateral", "lateral")[0]
        Hr = np.array([ref.winkler_timoshenko_static(EI, kGA, kl, xx) for xx in x])
        np.testing.assert_allclose(H.real, Hr, rtol=0, atol=1e-9 * abs(Hr[0]))
        u = p3.response([xi], xi, response_row(p3.layout, t3.section, "u"), ("axial",))[0, 0, 0, 0]
        assert abs(u - ref.winkler_bar_static(rail.E * rail.A, kx)) <= 1e-9 * abs(u)
    # Euler-Bernoulli check of the reference itself: beta/(2k) is within the shear correction
    # (a few percent for this foundation), far closer than the two differ from each other's scale.
    eb = ref.winkler_euler_static(EI, kl)
    assert 1.0 < ref.winkler_timoshenko_static(EI, kGA, kl) / eb < 1.05


def test_dynamic_lateral_on_a_continuous_damped_foundation():
    # As above with the foundation damped (0.05 MN s/m per 0.625 m): the closed-form dynamic
    # Timoshenko beam on a Winkler foundation (residues of the dispersion relation) with the lateral
    # rail data; 1e-8 of the point receptance (round-off; the model is exact here).
    t3 = replace(metro_3d(math.inf), section=SEC.uncoupled())
    f = np.array([5.0, 80.0, 300.0, 1200.0, 3000.0])
    w = 2 * np.pi * f
    kl = (10e6 + 1j * w * 0.05e6) / 0.625
    p3 = PeriodicTrack3D(t3, f, foundation=_continuous(t3, kl, 0.0 * w, w), point_supports=False)
    proxy = _proxy_lateral_rail(CHN60, SEC)
    x = np.array([0.0, 0.5, 2.5])
    H = p3.receptance(x, 0.0, "lateral", "lateral")
    Hr = np.array([[ref.winkler_timoshenko_receptance(proxy, kl[k], w[k], xx) for xx in x] for k in range(len(f))])
    assert np.all(np.abs(H - Hr) <= 1e-8 * np.abs(Hr[:, :1]))


def test_heights_on_a_straight_rail_against_a_fourier_integral():
    # The couplings by the heights (force at the head z_h, lateral foundation at the foot z_f, roll
    # foundation, mass centre e with its inertia) on a straight rail with a continuous damped
    # foundation (the metro fastener values per metre), against a second method: the Fourier
    # integral of the 3x3 dynamic stiffness in (v, chi, phi) written from the energies
    # (references.straight_lateral_torsional_receptance, scipy quad). Head-to-head receptance at
    # 0 and 0.7 m from the load; 2e-8 relative (quadrature: observed <= 3e-9, model round-off 2e-13).
    t3 = metro_3d(math.inf)
    sec = t3.section
    f = np.array([1e-4, 40.0, 300.0, 900.0])
    w = 2 * np.pi * f
    kl = (10e6 + 1j * w * 0.05e6) / 0.625
    kr = (4.2e6 + 1j * w * 0.05e6) * 0.15**2 / 12 / 0.625
    K = support_stiffness(layout3d_for(CHN60), sec, 0 * w, kr, kl, 0 * w)
    pt = PeriodicTrack3D(t3, f, foundation=K, point_supports=False)
    for x in (0.0, 0.7):
        H = pt.receptance([x], 0.0, "lateral", "lateral")[:, 0]
        Hr = np.array([ref.straight_lateral_torsional_receptance(CHN60, sec.shear_coef, sec.z_head, sec.z_foot,
                                                                 sec.e_c, kl[i], kr[i], w[i], x) for i in range(len(f))])
        assert np.all(np.abs(H - Hr) <= 2e-8 * np.abs(Hr)), np.abs(H - Hr) / np.abs(Hr)


# --------------------------------------------------------------------------------------------
# Curved span: natural frequencies against the sine-mode energy solution
# --------------------------------------------------------------------------------------------
def _fork_determinant(rail, sec, kappa, L):
    """det of the block of e^{A L} mapping the unknown end values (Q, M_x, gamma, psi, V, chi, u)
    at s = 0 to the fork conditions (w, M_y, phi, B, v, M_z, N) at s = L (all zero at s = 0)."""
    lay = layout3d_for(rail)
    zero = [i for i in (lay.w, lay.My, lay.phi, lay.B, lay.v, lay.Mz, lay.N) if i is not None]
    free = [i for i in (lay.Q, lay.Mx, lay.gamma, lay.psi, lay.V, lay.chi, lay.u) if i is not None]

    def det(f):
        A = field_matrix3d(rail, sec, kappa, 2 * np.pi * f, scale_length=L).real
        T = scipy.linalg.expm(A * L)
        return np.linalg.det(T[np.ix_(zero, free)])
    return det


@pytest.mark.parametrize("rail, kappa, L, n_max, f_max", [
    (CHN60, 1 / 2.0, 1.0, 3, 6000.0),                     # R = 2 m over 1 m, with warping
    (replace(CHN60, I_w=0.0), 1 / 5.0, 3.0, 4, 3000.0),   # the 12-state model, R = 5 m over 3 m
    (CHN60, 1 / 400.0, 0.625, 1, 8000.0)])                # one metro bay (pinned-pinned modes)
def test_fork_span_natural_frequencies(rail, kappa, L, n_max, f_max):
    # The fork-supported span (w = M_y = phi = B = 0, v = M_z = N = 0 at both ends) has exact sine
    # modes in both planes; the 6x6 energy eigenproblem per half-wave number (references.py) gives
    # its natural frequencies. The transfer-matrix determinant must change sign within +-1e-4 of
    # each (the tolerance; observed root errors <= 1.5e-9: both are exact). Strong
    # curvature makes every in-plane/out-of-plane coupling term visible. With warping the span is
    # kept to a few warping lengths sqrt(E I_w/GJ) = 0.13 m: e^{AL} grows like e^{L/0.13 m} and the
    # determinant loses those digits (3 m with warping lost 5 digits: the chaining trap).
    det = _fork_determinant(rail, SEC, kappa, L)
    modes = [(n, fr) for n, fr in ref.fork_modal_frequencies_3d(rail, kappa, L, SEC.shear_coef, SEC.e_c, n_max)
             if 1.0 < fr < f_max]
    assert len(modes) >= 5
    for n, fr in modes:
        root = scipy.optimize.brentq(det, fr * (1 - 1e-4), fr * (1 + 1e-4), xtol=1e-13 * fr)
        assert abs(root - fr) <= 1e-4 * fr, (n, fr, root)


def test_in_plane_arc_modes_tend_to_the_classic_inextensional_formula():
    # The in-plane modes (heights 0) of a fork-supported arc of the field matrix, in the limit
    # EA, k GA -> 1e6 x and no rotary inertia (rho I_lat -> 0 via I_lat-only stiffening is not
    # possible, so the mass is kept and the rotary term is 1e-5 of rho A L^2), against
    # omega^2 = EI k^2 (k^2 - kappa^2)^2 / (rho A (k^2 + kappa^2)) (Love; Blevins, Formulas for
    # Natural Frequency and Mode Shape, ring modes with k = n/R): 1e-4 relative (the residual stiffness/rotary terms are <= 1e-5).
    rail = replace(CHN60, A=CHN60.A * 1e6, rho=CHN60.rho / 1e6, I=CHN60.I, I_lat=CHN60.I_lat, I_p=CHN60.I_p)
    sec = SEC.uncoupled()
    kappa, L = 1 / 2.0, 3.0
    det = _fork_determinant(rail, sec, kappa, L)
    for n in (2, 3, 4):
        k = n * math.pi / L
        fr = ref.ring_inextensional_frequency(rail.E * rail.I_lat, rail.rho * rail.A, kappa, k)
        root = scipy.optimize.brentq(det, fr * (1 - 2e-3), fr * (1 + 2e-3), xtol=1e-12 * fr)
        assert abs(root - fr) <= 1e-4 * fr, (n, fr, root)


# --------------------------------------------------------------------------------------------
# Periodic against a long finite track
# --------------------------------------------------------------------------------------------
def _finite_track_receptance(t3, f, n_bays, xi_node, n_el=4):
    """Point receptance matrix (3 x 3: w/lateral/phi per force/lateral/torque) at a node of a long
    free-free track of n_bays bays with fasteners at the bay ends, each bay split into n_el
    elements whose dynamic stiffness comes from the element transfer matrix (a second method:
    assembly and a sparse solve, no Bloch waves). xi_node: the load's node offset from the
    centre support (0: on it, n_el/2: mid-bay)."""
    rail, d = t3.track.rail, t3.track.spacing
    lay = layout3d_for(rail)
    h = lay.half
    D = state_scale3d(rail, d)
    ell = d / n_el
    n_nodes = n_bays * n_el + 1
    centre = (n_bays // 2) * n_el + xi_node
    out = np.zeros((len(f), 3, 3), dtype=complex)
    for k, fk in enumerate(f):
        w = 2 * np.pi * fk
        A = field_matrix3d(rail, t3.section, t3.track.curvature, w, scale_length=d)
        T = scipy.linalg.expm(A * ell)
        Tff, Tfq, Tqf, Tqq = T[:h, :h], T[:h, h:], T[h:, :h], T[h:, h:]
        X = np.linalg.inv(Tqf)
        K11, K12 = X @ Tqq, -X                             # -f_L = K11 q_L + K12 q_R
        K21, K22 = Tfq - Tff @ X @ Tqq, Tff @ X            # f_R = K21 q_L + K22 q_R
        Ks = point_matrix(lay, support_stiffness_of(t3, np.array([w])), D)[0][:h, h:]
        blocks = {}
        for e in range(n_nodes - 1):
            for (i, j), Kb in (((e, e), K11), ((e, e + 1), K12), ((e + 1, e), K21), ((e + 1, e + 1), K22)):
                blocks[(i, j)] = blocks.get((i, j), 0) + Kb
        for s in range(0, n_nodes, n_el):
            blocks[(s, s)] = blocks[(s, s)] + Ks
        rows, cols, vals = [], [], []
        for (i, j), Kb in blocks.items():
            r, c = np.meshgrid(np.arange(h) + i * h, np.arange(h) + j * h, indexing="ij")
            rows.append(r.ravel()), cols.append(c.ravel()), vals.append(Kb.ravel())
        G = scipy.sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                    shape=(n_nodes * h, n_nodes * h))
        rhs = np.zeros((n_nodes * h, 3), dtype=complex)
        for m, ld in enumerate(("force", "lateral", "torque")):
            rhs[centre * h:(centre + 1) * h, m] = -(load_jump3d(lay, t3.section, ld) / D)[:h]
        q = scipy.sparse.linalg.spsolve(G, rhs)[centre * h:(centre + 1) * h]
        for r, name in enumerate(("w", "lateral", "phi")):
            row = response_row(lay, t3.section, name) * D
            out[k, r] = row[h:] @ q
    return out


def test_periodic_against_a_long_finite_track():
    # A damped variant of the metro track (rail loss factor 0.1 at 1 kHz, longitudinal damping
    # 0.5 MN s/m) so that waves reflected at the far ends of a 250 m track decay far below 1e-8; the
    # periodic receptance matrix at a support and at mid-bay against the finite track's centre.
    # The issue asks 1e-3 (as for the vertical); both methods are exact for the same field, so
    # the difference is round-off plus the end reflections (< 1e-10 with this damping): observed
    # <= 4e-11 of the largest entry of each matrix; asserted 1e-8. Frequencies keep clear of the
    # elements' clamped resonances (> 2 kHz for d/4 elements).
    base = metro_3d(400.0)
    t3 = base.with_(track=base.track.with_(rail=replace(CHN60, loss_factor=0.1)),
                    support=replace(base.support, longitudinal=Kelvin(20e6, 0.5e6, "longitudinal")))
    f = np.array([30.0, 150.0, 450.0, 900.0])
    pt = PeriodicTrack3D(t3, f)
    for xi_node, xi in ((0, 0.0), (2, 0.3125)):
        Hp = pt.receptance_matrix([xi], xi)[:, 0]
        Hf = _finite_track_receptance(t3, f, 400, xi_node)
        err = np.abs(Hp - Hf).max(axis=(1, 2)) / np.abs(Hp).max(axis=(1, 2))
        assert np.all(err < 1e-8), err


def test_the_finite_3d_track_against_the_periodic_one():
    # curvedrail.track.finite3d.FiniteTrack3D (element dynamic stiffness, assembly, a sparse solve)
    # over 250 m of the damped metro variant of the test above, fasteners every bay, free ends,
    # against PeriodicTrack3D (Bloch waves): point and transfer (0.4 m) receptances for a load on a
    # support and 0.2 m into the bay, four load/response pairs, 30 Hz–2.5 kHz. Two methods,
    # exact for the same field; the end reflections are below 1e-10 with this damping, the
    # elements' round-off grows with frequency: observed ≤ 2.4e-8 of the largest (at 2.5 kHz);
    # asserted 1e-7.
    from curvedrail.track.finite3d import FiniteTrack3D
    base = metro_3d(400.0)
    t3 = base.with_(track=base.track.with_(rail=replace(CHN60, loss_factor=0.1)),
                    support=replace(base.support, longitudinal=Kelvin(20e6, 0.5e6, "longitudinal")))
    f = np.array([30.0, 450.0, 2500.0])
    d, n = t3.track.spacing, 400
    fb = FiniteTrack3D(t3, n * d, support_positions=np.arange(n + 1) * d, f_max_Hz=3000.0)
    pt = PeriodicTrack3D(t3, f)
    for xi in (0.5 * n * d, 0.5 * n * d + 0.2):
        for resp, load in (("w", "force"), ("lateral", "lateral"), ("phi", "torque"), ("lateral", "force")):
            Hf = fb.receptance(f, [xi, xi + 0.4], xi, load, resp)
            Hp = pt.receptance([xi - 0.5 * n * d, xi - 0.5 * n * d + 0.4], xi - 0.5 * n * d, load, resp)
            err = np.abs(Hf - Hp).max(axis=1) / np.abs(Hp).max(axis=1)
            assert np.all(err < 1e-7), (xi, resp, load, err)


def test_the_finite_3d_fork_span_bends_laterally_as_a_timoshenko_beam():
    # A straight span without fasteners, fork ends (v = w = φ = 0, rotations free), heights 0 so
    # that the lateral force at the head acts at the shear centre: at 1 mHz its mid-span lateral
    # deflection under a unit force is the simply supported Timoshenko beam's,
    # L³/(48 E I_lat) + L/(4 k_y G A) (closed form), within 1e-6 (the quasi-static inertia at
    # 1 mHz is 1e-12 of it; the rest is round-off). The fixed ends: no lateral displacement there.
    from curvedrail.track.finite3d import FiniteTrack3D
    rail = replace(CHN60, loss_factor=0.0)
    t3 = Track3D(Track(rail, DirectFixation(Kelvin(1e6, 0.0)), spacing=0.625, radius=math.inf),
                 LateralSection().uncoupled())
    span = 3.0
    fb = FiniteTrack3D(t3, span, "fork", "fork", support_positions=[], f_max_Hz=2000.0)
    H = fb.receptance([1e-3], [0.5 * span, 0.0, span], 0.5 * span, "lateral", "lateral")[0]
    k_y = t3.section.shear_coef
    exact = span ** 3 / (48.0 * rail.E * rail.I_lat) + span / (4.0 * k_y * rail.G * rail.A)
    assert abs(H[0].real / exact - 1.0) < 1e-6, (H[0], exact)
    assert abs(H[1]) < 1e-12 * abs(H[0]) and abs(H[2]) < 1e-12 * abs(H[0])


def test_the_receptance_is_continuous_across_a_support_up_to_12_kHz():
    # The displacements and the twist are continuous at a support (the fastener only makes the
    # forces jump): the receptance just left and just right of the support at d = 0.625 m, ±1e-9
    # m, must agree; the slope (at most some 1e-9 m/N per m here) accounts for 2e-18 of the
    # ~1e-10 values. Tolerance 1e-6 relative. Before the second half of a bay was reached from
    # the support ahead (PeriodicTrack3D._waves_at), the second branch's evanescent waves, grown
    # by e^{k d} over the bay, made the lateral receptance jump by 0.4 % at 5 kHz and 10 % at
    # 8 kHz. Also Maxwell–Betti with points in both halves of bays, to 8 kHz: 2e-6 (the
    # conditioning of the amplitude system grows with frequency; observed 4.7e-8 at 5 kHz, 9.2e-7
    # at 8 kHz, where the transfer over whole bays gave 4.5e-4 and 4.7e-3).
    t3 = metro_3d(400.0)
    f = np.array([3000.0, 5000.0, 8000.0, 12000.0])
    pt = PeriodicTrack3D(t3, f)
    d = t3.track.spacing
    for xi in (0.3125, 0.5, 0.9):
        for resp, load in (("lateral", "lateral"), ("w", "force"), ("phi", "torque"), ("lateral", "force")):
            H = pt.receptance([d - 1e-9, d + 1e-9], xi, load, resp)
            jump = np.abs(H[:, 0] - H[:, 1]) / np.abs(H).max(axis=1)
            assert np.all(jump < 1e-6), (xi, resp, load, jump)
    _assert_reciprocal(PeriodicTrack3D(t3, f[:3]), [0.1, 0.45, 0.55, 1.2], 2e-6)


def _assert_reciprocal(pt, xs, tol):
    """H(x, ξ)[r, l] = H(ξ, x)[l, r] for every pair of xs, within tol of √(|H_rr(x,x)| |H_ll(ξ,ξ)|)."""
    Hp = {x: pt.receptance_matrix([x], x)[:, 0] for x in xs}
    for x in xs:
        for xi in xs:
            if x == xi:
                continue
            a = pt.receptance_matrix([x], xi)[:, 0]
            b = np.swapaxes(pt.receptance_matrix([xi], x)[:, 0], 1, 2)
            dx = np.abs(np.diagonal(Hp[x], axis1=1, axis2=2))
            dxi = np.abs(np.diagonal(Hp[xi], axis1=1, axis2=2))
            scale = np.sqrt(dx[:, :, None] * dxi[:, None, :])
            assert np.all(np.abs(a - b) <= tol * scale), (x, xi, np.max(np.abs(a - b) / scale))


# --------------------------------------------------------------------------------------------
# Reciprocity, passivity, supports
# --------------------------------------------------------------------------------------------
def test_reciprocity_of_the_full_receptance_matrix():
    # H(x, xi)[r, l] = H(xi, x)[l, r] with (force, w), (lateral, lateral at the head), (torque, phi)
    # the work-conjugate pairs (Maxwell-Betti); also the 12-state (no warping) model. Scaled by sqrt(|H_rr(x,x)| |H_ll(xi,xi)|); tolerance
    # 1e-7 as for the vertical (round-off times the conditioning of the Bloch eigenvectors).
    f = np.array([1.0, 55.0, 300.0, 540.0, 1000.0, 2500.0])
    no_warping = metro_3d(300.0).with_(track=metro_3d(300.0).track.with_(rail=replace(CHN60, I_w=0.0)))
    for trk in (metro_3d(400.0), ballasted_3d(-200.0), no_warping):
        pt = PeriodicTrack3D(trk, f)
        assert pt.layout.n == (12 if trk is no_warping else 14)
        _assert_reciprocal(pt, [0.0, 0.13, 0.3125, 1.9], 1e-7)


def test_flipping_the_curvature_reverses_only_the_vertical_to_lateral_cross_terms():
    # kappa -> -kappa is the mirror image of the track in its vertical plane: w is kept, v and phi
    # (defined along -e_y, outward for kappa > 0) reverse. So H[w, lateral] and H[w, phi] (and
    # their reciprocals) change sign, every other entry of the 3x3 matrix is kept. Round-off:
    # 1e-9 of sqrt(|H_rr| |H_ll|).
    f = np.array([2.0, 120.0, 460.0, 1500.0])
    a = PeriodicTrack3D(metro_3d(150.0), f).receptance_matrix([0.0, 0.4], 0.1)
    b = PeriodicTrack3D(metro_3d(-150.0), f).receptance_matrix([0.0, 0.4], 0.1)
    sign = np.array([[1, -1, -1], [-1, 1, 1], [-1, 1, 1]])
    diag = np.abs(np.diagonal(a, axis1=2, axis2=3))[:, :1]
    scale = np.sqrt(diag[..., :, None] * diag[..., None, :])
    assert np.all(np.abs(b - sign * a) <= 1e-9 * scale)
    assert np.all(np.abs(a[:, :, 0, 1]) > 1e-6 * scale[:, :, 0, 1])     # the cross term is there


def test_passivity_of_the_point_receptance_matrix():
    # Power into the track for any combination of the three loads at a point,
    # -(omega/2) Im(F^H H F) >= 0: the Hermitian part of (H - H^H)/(2i) is negative semi-definite
    # and each point receptance has Im H <= 0 (e^{i w t}). Tolerance: 1e-9 of |H| (round-off).
    f = np.geomspace(1.0, 5000.0, 60)
    for trk in (metro_3d(400.0), ballasted_3d(math.inf)):
        pt = PeriodicTrack3D(trk, f)
        for xi in (0.0, 0.2, 0.3125):
            H = pt.receptance_matrix([xi], xi)[:, 0]
            Z = (H - np.conj(np.swapaxes(H, 1, 2))) / 2j
            ev = np.linalg.eigvalsh(Z)
            assert np.all(ev.max(axis=1) <= 1e-9 * np.abs(H).max(axis=(1, 2)))
            assert np.all(np.diagonal(H, axis1=1, axis2=2).imag <= 1e-9 * np.abs(H).max(axis=(1, 2))[:, None])


def test_double_layer_lateral_stiffness_by_dof():
    # pad - sleeper mass - ballast in series, against the 2-dof model of references.py: 1e-12.
    trk = ballasted_3d()
    w = 2 * np.pi * np.array([1.0, 50.0, 150.0, 900.0])
    k = trk.support.lateral_stiffness(w, trk.track.support)
    kr, kb = trk.support.lateral.stiffness(w), trk.support.ballast.stiffness(w)
    np.testing.assert_allclose(k, ref.double_layer_by_dof(kr, kb, trk.track.support.sleeper_mass, w), rtol=1e-12)
    with pytest.raises(ParameterError, match="lateral_ballast"):
        LateralSupport(Kelvin(1e7), Kelvin(2e7)).lateral_stiffness(w, trk.track.support)


def test_support_matrix_is_symmetric_and_acts_at_the_foot():
    # The fastener's lateral spring on v + z_f phi and the longitudinal one on u + (z_f - e) psi:
    # K symmetric, and a rigid rotation about the foot line (v = -z_f phi) loads no lateral spring.
    lay = LAYOUT14
    K = support_stiffness(lay, SEC, 4e6, 8e3, 1e7, 2e7)
    assert np.allclose(K, K.T, rtol=0, atol=0)
    q = np.zeros(lay.half)
    q[lay.phi - lay.half], q[lay.v - lay.half] = 1.0, -SEC.z_foot
    f = K @ q
    assert abs(f[lay.V]) == 0.0 and f[lay.Mx] == pytest.approx(8e3)
    assert LAYOUT12.n == 12 and LAYOUT12.B is None


def test_bad_names_raise():
    pt = PeriodicTrack3D(metro_3d(), [10.0])
    with pytest.raises(ParameterError, match="load"):
        pt.receptance([0.0], 0.0, "vertical", "w")
    with pytest.raises(ParameterError, match="response"):
        pt.receptance([0.0], 0.0, "force", "y")
    with pytest.raises(ParameterError):
        LateralSection(shear_coef=0.0)


def test_case_keys_and_the_receptance_job(tmp_path):
    # The case keys reach the model (one changed value each) and the receptance job's lateral
    # pair equals the solver called directly (same numbers: 0 difference).
    from railcosim import cases
    from railcosim.jobs.receptance import run_receptance

    case = cases.load_case("metro_r400")
    case["track"]["support"].update(lateral_k_N_per_m=12e6, longitudinal_k_N_per_m=25e6, lateral_c_Ns_per_m=0.04e6)
    cases.check_keys(case)
    t3 = cases.check_track3d(case)
    assert (t3.support.lateral.k, t3.support.lateral.c, t3.support.longitudinal.k) == (12e6, 0.04e6, 25e6)
    assert (t3.section.z_head, t3.section.z_foot, t3.section.e_c) == (0.134, -0.042, CHN60.e_sc)
    res = run_receptance(case, tmp_path / "r.csv", n=12, load="lateral", response="phi")
    H = PeriodicTrack3D(t3, res.frequency_Hz).receptance(res.x_m, res.xi_m, "lateral", "phi")
    assert np.array_equal(res.H, H) and res.unit == "rad_per_N"
    bad = dict(case, track=dict(case["track"], support=dict(case["track"]["support"], lateral_k_N_per_m=-1.0)))
    with pytest.raises(ParameterError, match=r"\[track.support\] lateral_k_N_per_m"):
        cases.check_track3d(bad)


def test_the_receptance_job_on_a_finite_beam_in_both_planes(tmp_path):
    # A finite case ([track] kind = 'finite', 40 m of the metro track, fork ends) with a lateral
    # pair runs curvedrail.track.finite3d through the job. Reference: the periodic track of the same
    # rail and fasteners (PeriodicTrack3D), load and response mid-bay at mid-length, 20 m from
    # the ends: at 5–60 Hz the lateral point receptance within 1e-3 (what is left of the ends'
    # reflections there: the lateral waves decay over some metres on these fasteners; observed
    # 1.2e-4).
    from railcosim import cases
    from railcosim.jobs.receptance import run_receptance

    periodic = cases.load_case("metro_r400")
    case = {"name": "finite_3d", "track": {**periodic["track"], "kind": "finite", "length_m": 40.0,
                                           "left": "fork", "right": "fork"}}
    cases.check_keys(case)
    xi = 20.0 + 0.3125
    res = run_receptance(case, tmp_path / "r.csv", f_min=5.0, f_max=60.0, n=6, load_position=xi,
                         response_offsets=[0.0], load="lateral", response="lateral")
    H = PeriodicTrack3D(cases.track3d_from(periodic), res.frequency_Hz).receptance([0.3125], 0.3125, "lateral",
                                                                                     "lateral")
    err = np.abs(res.H - H).max() / np.abs(H).max()
    print("finite 40 m against periodic, lateral point receptance mid-bay:", err)
    assert err < 1e-3 and res.unit == "m_per_N"


def test_the_metro_figures_of_the_docs():
    # docs/physics-lateral.md section 8, reproduced (4 digits as printed: 1e-3 relative): static
    # head displacement and twist under 10 kN outward at the head (0.01 Hz), above a support and
    # at mid-span; the lateral pinned-pinned frequency 460.4 Hz as the fork mode of one bay and as
    # the mid-span receptance peak of the undamped periodic track (0.1 Hz grid).
    from scipy.signal import find_peaks

    t3, d = metro_3d(400.0), 0.625
    pt = PeriodicTrack3D(t3, [0.01])
    for xi, head, twist in ((0.0, 3.454e-3, 0.01738), (d / 2, 3.461e-3, 0.01739)):
        H = pt.receptance_matrix([xi], xi)[0, 0] * 1e4
        assert H[1, 1].real == pytest.approx(head, rel=1e-3) and H[2, 1].real == pytest.approx(twist, rel=1e-3)
    modes = [fr for n, fr in ref.fork_modal_frequencies_3d(CHN60, 1 / 400, d, SEC.shear_coef, SEC.e_c, 1)]
    assert modes[0] == pytest.approx(460.4, abs=0.05) and modes[1] == pytest.approx(829.7, abs=0.05)
    f = np.arange(440.0, 480.0, 0.1)
    Hm = np.abs(PeriodicTrack3D(t3, f).receptance([d / 2], d / 2, "lateral", "lateral")[:, 0])
    pk, _ = find_peaks(Hm)
    assert len(pk) == 1 and abs(f[pk[0]] - modes[0]) <= 0.1
