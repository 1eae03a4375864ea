"""Verification of curvedrail.track.field (field matrix, transfer matrices, support matrix) and of the
parameter objects (validation, support models).

References: hand-written matrices of docs/physics.md (tests/helpers/references.py), the Hamiltonian
(reciprocity) structure of the equations, scipy.linalg.expm as a second method, closed forms for
the Zener loss factor and the 2-dof double-layer support.
"""
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

import references as ref
from curvedrail import (CHN60, DirectFixation, DoubleLayer, Hysteretic, Kelvin, ParameterError,
                        PeriodicTrack, Track, Zener, ballasted_double_layer,
                        metro_direct_fixation)
from curvedrail.track import field

OMEGAS = 2 * np.pi * np.array([0.0, 1.0, 250.0, 3000.0])
KAPPAS = [0.0, 1 / 400.0, -1 / 10.0]
# Work-conjugate pairs (Q,w), (M_y,psi), (M_x,phi), (-B,gamma): the bilinear form
# <S1, S2> = f1.u2 - f2.u1 with f = (Q, M_y, M_x, -B) is conserved along the beam (Betti).
G8 = np.diag([1.0, 1.0, 1.0, -1.0])
J8 = np.block([[np.zeros((4, 4)), G8], [-G8, np.zeros((4, 4))]])


def test_field_matrix_equals_hand_written_curved_timoshenko_vlasov():
    # Same arithmetic on the same floats: only round-off of G = E/(2(1+nu)) can differ (1e-15).
    for kap in KAPPAS:
        for w in OMEGAS:
            A = field.field_matrix(CHN60, kap, w)
            Ar = ref.curved_matrix8(CHN60, kap, w)
            assert np.allclose(A, Ar, rtol=1e-14, atol=0.0)


def test_kappa_zero_splits_into_timoshenko_beam_and_vlasov_bar():
    tb, vb = [0, 1, 4, 5], [2, 3, 6, 7]
    for w in OMEGAS:
        A = field.field_matrix(CHN60, 0.0, w)
        assert np.all(A[np.ix_(tb, vb)] == 0) and np.all(A[np.ix_(vb, tb)] == 0)
        assert np.allclose(A[np.ix_(tb, tb)], ref.timoshenko_matrix(CHN60, w), rtol=1e-14, atol=0)
        assert np.allclose(A[np.ix_(vb, vb)], ref.vlasov_matrix(CHN60, w), rtol=1e-14, atol=0)
    # and a non-zero curvature does couple them (the test above can fail)
    A = field.field_matrix(CHN60, 1 / 400.0, OMEGAS[2])
    assert np.count_nonzero(A[np.ix_(tb, vb)]) == 2


def test_trace_zero_unit_determinant_and_reciprocal_eigenvalue_pairs():
    for trk in (metro_direct_fixation(400.0), ballasted_double_layer(-150.0)):
        d = trk.spacing
        for w in OMEGAS[1:]:
            A = field.field_matrix(trk.rail, trk.curvature, w, scale_length=d)
            assert abs(np.trace(A)) == 0.0  # all diagonal entries vanish identically
            # det of an exponential = e^{tr A} = 1. LU round-off: |d det|/|det| <~ n eps cond(E),
            # so the tolerance is 8 eps cond (cond up to 1e11 over a full bay at 3 kHz, where the
            # observed error is 9e-9); over 5 cm (cond ~5e3) this is a 1e-11 check.
            for L in (0.05, d):
                E = field.transfer_expm(A, L)
                assert abs(np.linalg.det(E) - 1.0) < 8 * 2.2e-16 * np.linalg.cond(E)
            D = field.state_scale(trk.rail, d)
            P = field.point_support_matrix(field.LAYOUT8, trk.support.vertical_stiffness(w),
                                           trk.support.roll_stiffness(w), D)
            T = P @ E
            assert abs(np.linalg.det(T) - 1.0) < 8 * 2.2e-16 * np.linalg.cond(T)
            lam = np.linalg.eigvals(T)
            # each lambda has a partner 1/lambda: eigenvalue error ~ eps*cond(V) ~ 1e-10 relative
            prod = np.abs(lam[:, None] * lam[None, :] - 1.0)
            assert np.all(prod.min(axis=1) < 1e-7)


def test_transfer_matrices_are_symplectic_reciprocity():
    # T^T J T = J (Betti reciprocity) for the field and for the support point matrix, damped or
    # not, in unscaled form (scale_length None) with the tolerance relative to |T|^2.
    trk = metro_direct_fixation(400.0)
    for kap in KAPPAS:
        for w in OMEGAS[1:]:
            A = field.field_matrix(CHN60, kap, w)
            assert np.allclose(A.T @ J8 + J8 @ A, 0.0, atol=1e-9 * np.abs(A).max())
            P = field.point_support_matrix(field.LAYOUT8, trk.support.vertical_stiffness(w),
                                           trk.support.roll_stiffness(w))
            assert np.allclose(P.T @ J8 @ P, J8, atol=1e-12 * np.abs(P).max())
            # scaled state: D J D = (EI/L^3) J for these work-conjugate scalings, so the scaled
            # matrices satisfy the same identities with J itself; entries O(1): atol 1e-10 |E|^2.
            As = field.field_matrix(CHN60, kap, w, scale_length=0.625)
            assert np.allclose(As.T @ J8 + J8 @ As, 0.0, atol=1e-12 * np.abs(As).max())
            Es = field.transfer_expm(As, 0.3)
            assert np.allclose(Es.T @ J8 @ Es, J8, atol=1e-10 * np.abs(Es).max() ** 2)


def test_transfer_pim_agrees_with_expm():
    # PIM: 4th-order Taylor on tau = L/2^20, truncation (|A tau|^5/120 ~ 1e-30 per step) is
    # negligible; the incremental squaring keeps the round-off at ~N eps |e^{AL}| -> 1e-12 relative
    # in norm (observed 2e-15). The scaled matrices of the metro track up to 3 kHz and d.
    for w in OMEGAS[1:]:
        A = field.field_matrix(CHN60, 1 / 400.0, w, scale_length=0.625)
        for L in (0.05, 0.625):
            Te = field.transfer_expm(A, L)
            Tp = field.transfer_pim(A, L)
            assert np.linalg.norm(Tp - Te) / np.linalg.norm(Te) < 1e-12
        # batch over lengths broadcasts like expm
        Tb = field.transfer_pim(A[None], np.array([0.05, 0.625]))
        assert np.allclose(Tb[1], field.transfer_expm(A, 0.625), rtol=1e-12, atol=1e-12)
    # and both against an eigen-decomposition exponential of the Timoshenko block (third method)
    At = ref.timoshenko_matrix(CHN60, OMEGAS[2])
    lam, V = np.linalg.eig(At * 0.3)
    Eref = (V * np.exp(lam)) @ np.linalg.inv(V)
    A = field.field_matrix(CHN60, 0.0, OMEGAS[2])
    Te = field.transfer_expm(A, 0.3)[np.ix_([0, 1, 4, 5], [0, 1, 4, 5])]
    assert np.allclose(Te, Eref, rtol=1e-8, atol=1e-8 * np.abs(Eref).max())


@pytest.mark.skipif(not hasattr(field, "expm_fast"), reason="expm_fast not in this version")
def test_expm_fast_agrees_with_scipy_expm():
    # Taylor order 12 on |M| <= 0.5: truncation 0.5^13/13! = 2e-14; squarings add ~s eps.
    w = 2 * np.pi * np.geomspace(1.0, 5000.0, 9)
    A = field.field_matrix(CHN60, 1 / 400.0, w, scale_length=0.625)
    for L in (0.05, 0.3125, 0.625):
        assert np.allclose(field.expm_fast(A * L), scipy.linalg.expm(A * L), rtol=1e-11,
                           atol=1e-11 * np.abs(scipy.linalg.expm(A * L)).max())


def test_point_support_matrix_and_load_jump_follow_physics_sign_convention():
    # S+ = S- + k_v w e_Q + k_roll phi e_Mx (spring pushes the rail back: f_z = -k w, dQ = -f_z);
    # an upward force F makes dQ = -F, a torque T makes dM_x = -T.
    kv, kr = 3e7 + 2e5j, 4e3 + 1e2j
    S = np.arange(1.0, 9.0) + 0.5j
    P = field.point_support_matrix(field.LAYOUT8, np.array(kv), np.array(kr))
    dS = np.zeros(8, complex)
    dS[0], dS[2] = kv * S[4], kr * S[6]
    assert np.allclose(P @ S, S + dS, rtol=1e-15)
    D = field.state_scale(CHN60, 0.6)
    Ps = field.point_support_matrix(field.LAYOUT8, np.array(kv), np.array(kr), D)
    assert np.allclose(D[:, None] * Ps / D[None, :], P, rtol=1e-14)
    jump = field.load_jump(field.LAYOUT8, force=2.0, torque=3.0)
    assert jump[0] == -2.0 and jump[2] == -3.0 and np.count_nonzero(jump) == 2
    j6 = field.load_jump(field.LAYOUT6, force=2.0, torque=3.0)
    assert j6[field.LAYOUT6.Q] == -2.0 and j6[field.LAYOUT6.Mx] == -3.0


def test_six_state_matrix_is_st_venant_torsion():
    # 6-state: phi' = M_x/GJ + kappa psi (docs/physics.md), i.e. the 8-state with B = 0, gamma = M_x/GJ.
    r6 = replace(CHN60, I_w=0.0)
    w, kap = OMEGAS[2], 1 / 400.0
    A6 = field.field_matrix(r6, kap, w)
    assert A6.shape == (6, 6)
    A8 = ref.curved_matrix8(CHN60, kap, w)
    keep = [0, 1, 2, 4, 5, 6]
    Aref = A8[np.ix_(keep, keep)].copy()
    Aref[5, 2] = 1.0 / (ref.shear_modulus(CHN60) * CHN60.J)
    assert np.allclose(A6, Aref, rtol=1e-14, atol=0)


def test_six_state_is_the_zero_warping_limit_of_the_eight_state_receptance():
    # With warping length l_w = sqrt(E I_w / G J) the Vlasov bar differs from St Venant's by a
    # boundary layer of width l_w at the load and at each support: the twist-per-torque receptance
    # differs by O(l_w/ell) (ell the torsional decay or wave length), linear in l_w. Check that
    # the difference / l_w is the same constant (within 10 %, the O(l_w^2) remainder observed at
    # l_w = 0.13 m is 3 %) for I_w scaled by 1, 0.3, 0.1, so it vanishes as I_w -> 0.
    # (Below I_w ~ 0.05 x CHN60's the 8-state cell matrix has growth e^{d/l_w} > 1e10 and the
    # Bloch solution degrades: the documented reason for the 6-state model.)
    trk = metro_direct_fixation(400.0)
    f = np.array([1.0, 30.0, 100.0])
    x, xi = [0.0, 0.3], 0.3
    p6 = PeriodicTrack(trk.with_(rail=replace(CHN60, I_w=0.0)), f)
    H6t = p6.receptance(x, xi, "torque", "phi")
    H6w = p6.receptance(x, xi, "force", "w")
    ratios = []
    for fac in (1.0, 0.3, 0.1):
        rail = replace(CHN60, I_w=CHN60.I_w * fac)
        lw = math.sqrt(rail.E * rail.I_w / (rail.G * rail.J))
        p = PeriodicTrack(trk.with_(rail=rail), f)
        Ht = p.receptance(x, xi, "torque", "phi")
        ratios.append(np.abs(Ht - H6t).max(axis=1) / np.abs(H6t).max(axis=1) / lw)
        # vertical response: the torsion couples only through kappa d = 1.6e-3; change < 1e-5
        Hw = p.receptance(x, xi, "force", "w")
        assert np.all(np.abs(Hw - H6w) / np.abs(H6w) < 1e-5)
    ratios = np.array(ratios)
    assert np.all(np.abs(ratios / ratios[-1] - 1.0) < 0.10)


# --------------------------------------------------------------------------------------------
# Support models
# --------------------------------------------------------------------------------------------
def test_zener_loss_factor_peaks_at_f_peak_and_never_exceeds_eta_max():
    for eta_max, fp in ((0.25, 120.0), (1.5, 30.0)):
        z = Zener(5e7, eta_max, fp)
        f = np.geomspace(fp / 1e3, fp * 1e3, 2001)
        k = z.stiffness(2 * np.pi * f)
        eta = k.imag / k.real
        # closed form 2 eta_max x/(1+x^2), x = f/f_peak, independent of the parametrisation
        assert np.allclose(eta, ref.zener_loss_factor(eta_max, fp, f), rtol=1e-12, atol=1e-15)
        assert eta.max() <= eta_max * (1 + 1e-12)
        kp = z.stiffness(2 * np.pi * fp)
        assert kp.imag / kp.real == pytest.approx(eta_max, rel=1e-12)
        # static value k; high-frequency value r k with (r - 1)/(2 sqrt r) = eta_max
        assert abs(z.stiffness(0.0) - 5e7) < 1e-6
        r = abs(z.stiffness(2 * np.pi * fp * 1e9)) / 5e7
        assert (r - 1) / (2 * math.sqrt(r)) == pytest.approx(eta_max, rel=1e-6)  # 1e-9 Hz left


def test_double_layer_stiffness_against_two_dof_model():
    s = ballasted_double_layer().support
    w = 2 * np.pi * np.array([0.0, 10.0, 100.0, 160.0, 500.0, 3000.0])
    kr, kb = 100e6 + 1j * w * 15e3, 60e6 + 1j * w * 50e3
    ref_kv = ref.double_layer_by_dof(kr, kb, 150.0, w)
    assert np.allclose(s.vertical_stiffness(w), ref_kv, rtol=1e-12)
    # static: pad and ballast in series
    assert s.static_stiffness() == pytest.approx(100e6 * 60e6 / 160e6, rel=1e-12)
    assert np.allclose(s.roll_stiffness(w), kr * 0.15**2 / 12, rtol=1e-12)
    # direct fixation: k_v = pad, Kelvin k + i w c
    df = metro_direct_fixation().support
    assert np.allclose(df.vertical_stiffness(w), 4.2e6 + 1j * w * 0.05e6, rtol=1e-15)
    # Documented, not a requirement: the Kelvin dashpot makes the metro pad 7.5x stiffer than its
    # spring at 100 Hz and ~220x at 3 kHz (|k*|/k = |1 + i w c/k|): nearly rigid at high frequency.
    assert abs(df.vertical_stiffness(2 * np.pi * 3000.0)) / 4.2e6 > 200


def test_hysteretic_pad_has_constant_loss_factor():
    h = Hysteretic(1e8, 0.2)
    k = h.stiffness(2 * np.pi * np.array([1.0, 100.0, 1e4]))
    assert np.allclose(k, 1e8 * (1 + 0.2j), rtol=1e-15)


# --------------------------------------------------------------------------------------------
# Bad input: ParameterError (a ValueError) naming parameter and value
# --------------------------------------------------------------------------------------------
def _raises(fn, *names):
    with pytest.raises(ParameterError) as e:
        fn()
    assert isinstance(e.value, ValueError)
    msg = str(e.value)
    for n in names:
        assert n in msg, msg
    return msg


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_stiffness_raises(bad):
    # messages name the FMU parameter (docs/code.md: one name per parameter), here pad.k
    _raises(lambda: Kelvin(bad), "pad.k = ", repr(bad))
    _raises(lambda: Zener(bad, 0.3, 100.0), "pad.k = ", repr(bad))
    _raises(lambda: Hysteretic(bad, 0.1), "pad.k = ", repr(bad))
    _raises(lambda: Kelvin(bad, 0.0, "support.lateral_{}"), "support.lateral_k = ", repr(bad))


@pytest.mark.parametrize("bad", [0.0, -0.6, float("nan")])
def test_bad_spacing_raises(bad):
    _raises(lambda: Track(CHN60, DirectFixation(Kelvin(4e6)), spacing=bad), "spacing", repr(bad))


@pytest.mark.parametrize("bad", [0.0, float("nan"), 0.3, -0.3])
def test_bad_radius_raises(bad):
    _raises(lambda: Track(CHN60, DirectFixation(Kelvin(4e6)), spacing=0.6, radius=bad), "radius", repr(bad))


def test_nan_anywhere_in_parameters_raises():
    nan = float("nan")
    for attr in ("E", "nu", "rho", "A", "I", "I_lat", "J", "I_w", "shear_coef", "e_sc", "I_p"):
        _raises(lambda: replace(CHN60, **{attr: nan}), f"rail.{attr} = ", "nan")     # the FMU's names
    _raises(lambda: Kelvin(4e6, nan), "pad.c = ", "nan")
    _raises(lambda: Kelvin(4e6, -1.0), "pad.c = ", "-1.0")
    _raises(lambda: Zener(4e6, nan, 100.0), "eta_max", "nan")
    _raises(lambda: Zener(4e6, 0.3, 0.0), "f_peak", "0.0")
    _raises(lambda: Hysteretic(4e6, nan), "eta", "nan")
    _raises(lambda: DirectFixation(Kelvin(4e6), pad_width=nan), "pad.width = ", "nan")
    _raises(lambda: DoubleLayer(Kelvin(4e6), 0.0, Kelvin(6e7)), "sleeper.mass = ", "0.0")
    _raises(lambda: DoubleLayer(Kelvin(4e6), nan, Kelvin(6e7)), "sleeper.mass = ", "nan")
    _raises(lambda: replace(CHN60, shear_coef=1.5), "shear_coef", "1.5")
    _raises(lambda: replace(CHN60, E=-2e11), "rail.E = ", "-2")


def test_rail_damping_is_kelvin_voigt_with_the_given_loss_factor():
    # Kelvin-Voigt rail damping: E* = E (1 + i w tau) and G* = G (1 + i w tau), tau = eta/(2 pi f_ref),
    # so that Im/Re = eta at f_ref (closed form) and the loss factor grows linearly with frequency
    # (causal: a polynomial in i w). Compared entry by entry with the undamped matrix scaled by hand;
    # tolerance 1e-13 (a few roundings of the same products).
    import dataclasses
    from curvedrail.track.field import field_matrix, LAYOUT8

    eta, f_ref = 0.02, 1000.0
    damped = dataclasses.replace(CHN60, loss_factor=eta, loss_frequency=f_ref)
    w = 2 * np.pi * np.array([100.0, 1000.0, 3000.0])
    A0 = field_matrix(CHN60, 1 / 400.0, w)
    A1 = field_matrix(damped, 1 / 400.0, w)
    visc = 1 + 1j * w * eta / (2 * np.pi * f_ref)
    L = LAYOUT8
    assert np.allclose(A1[:, L.w, L.Q], A0[:, L.w, L.Q] / visc, rtol=1e-13, atol=0)       # 1/(k G* A)
    assert np.allclose(A1[:, L.psi, L.My], A0[:, L.psi, L.My] / visc, rtol=1e-13, atol=0)  # 1/(E* I)
    assert np.allclose(A1[:, L.gamma, L.B], A0[:, L.gamma, L.B] / visc, rtol=1e-13, atol=0)
    assert abs(visc[1].imag / visc[1].real - eta) < 1e-15
    assert np.allclose(A1[:, L.Q, L.w], A0[:, L.Q, L.w], rtol=0, atol=0)                  # inertia unchanged
