"""Verification of curvedrail.track.periodic (Floquet-Bloch receptance of the infinite periodic track).

References: the closed-form infinite Timoshenko beam on a continuous Winkler foundation
(tests/helpers/references.py, dispersion relation + residues), the Winkler estimate F beta/(2k), the
fork-supported single-bay modal 3x3 problem (pinned-pinned frequency), reciprocity, mirror
symmetry in kappa, passivity and the power balance input = dissipation in the supports.
The comparison with a long finite track (a second method) is in test_finite.py.
"""
import math

import numpy as np
import pytest

import references as ref
from curvedrail import (CHN60, DirectFixation, Kelvin, ParameterError, PeriodicTrack, Track,
                        ballasted_double_layer, metro_direct_fixation)

F_AXLE_HALF = 70e3  # N, half of the 140 kN axle load of the metro case (docs/physics.md)


def _winkler_track(d, kf, cf):
    # per-support stiffness = foundation modulus x spacing; no roll restraint (kappa = 0 decouples)
    return Track(CHN60, DirectFixation(Kelvin(kf * d, cf * d), pad_width=0.0), spacing=d)


def test_dense_supports_tend_to_continuous_winkler_timoshenko_beam():
    # Discrete supports at spacing d act on the rail like the continuous foundation plus
    # aliased harmonics at 2 pi n/d; for a smooth response the error is O((k d)^2) with k the
    # largest wavenumber of the response (a midpoint/trapezoid-rule error). Up to 3 kHz,
    # |k| <= 7.6 rad/m, so (k d)^2/12 = 1.2e-2 at d = 0.05 m is a safe bound; the error observed is
    # 2.6e-3. We assert 4e-3 at d = 0.05 m and that halving d divides the error by 4 (+-25 %),
    # which pins the O(d^2) convergence to the closed form.
    kf, cf = 4.2e6 / 0.625, 0.05e6 / 0.625
    f = np.array([0.5, 10.0, 50.0, 100.0, 300.0, 1000.0, 2000.0, 3000.0])
    errs = {}
    for d in (0.05, 0.025):
        pt = PeriodicTrack(_winkler_track(d, kf, cf), f)
        e = np.zeros(len(f))
        for xi in (0.0, d / 2):
            x = np.array([xi, xi + 1.0, xi - 0.7])
            H = pt.receptance(x, xi)
            Hr = np.array([[ref.winkler_timoshenko_receptance(CHN60, kf + 1j * w * cf, w, xx - xi)
                            for xx in x] for w in 2 * np.pi * f])
            e = np.maximum(e, np.abs(H - Hr).max(axis=1) / np.abs(Hr).max(axis=1))
        errs[d] = e
    assert np.all(errs[0.05] < 4e-3)
    ratio = errs[0.05] / errs[0.025]
    assert np.all((ratio > 3.0) & (ratio < 5.0)), ratio


def test_reciprocity_including_cross_terms():
    # H(x, xi) = H(xi, x) for the same quantity; phi per unit force = w per unit torque (Maxwell-
    # Betti; force and w, torque and phi are work conjugates). Round-off: eps * cond of the
    # amplitude system (<= 1.3e5 here, 3e-11) times the conditioning of the Bloch eigenvectors
    # (<~ 1e3 near the torsional band edges at 2.5 kHz) -> 3e-8; tolerance 1e-7 relative.
    # (Measured: 2.5e-10 with the full-size eigenproblem of commit 6388024, 2.6e-8 with the
    # half-size symmetric-cell eigenproblem of 444fb1f, for twist per torque at 2.5 kHz.)
    for trk in (metro_direct_fixation(400.0), ballasted_double_layer(-200.0)):
        f = np.array([1.0, 55.0, 300.0, 1000.0, 2500.0])
        pt = PeriodicTrack(trk, f)
        pts = [0.1, 0.9, -1.7, 2.3]
        for i, a in enumerate(pts):
            for b in pts[i + 1:]:
                for load, resp in (("force", "w"), ("torque", "phi")):
                    Hab = pt.receptance([a], b, load, resp)[:, 0]
                    Hba = pt.receptance([b], a, load, resp)[:, 0]
                    scale = np.abs(pt.receptance([b], b, load, resp)[:, 0])
                    assert np.all(np.abs(Hab - Hba) < 1e-7 * scale)
                pf = pt.receptance([a], b, "force", "phi")[:, 0]
                wt = pt.receptance([b], a, "torque", "w")[:, 0]
                scale = np.sqrt(np.abs(pt.receptance([a], a, "torque", "phi")[:, 0] *
                                       pt.receptance([b], b, "force", "w")[:, 0]))
                assert np.all(np.abs(pf - wt) < 1e-7 * scale)
                assert np.all(np.abs(pf) > 1e-6 * scale)  # the cross term is not trivially zero


def test_flipping_curvature_keeps_w_and_reverses_phi():
    # Mirror y -> -y maps kappa -> -kappa, w -> w, phi -> -phi (docs/physics.md); tolerance as above.
    f = np.array([2.0, 80.0, 700.0, 2000.0])
    x, xi = np.array([0.0, 0.2, 1.4, -3.1]), 0.2
    p = PeriodicTrack(metro_direct_fixation(150.0), f)
    m = PeriodicTrack(metro_direct_fixation(-150.0), f)
    for load in ("force", "torque"):
        for resp, sgn in (("w", 1.0), ("phi", -1.0)):
            Hp, Hm = p.receptance(x, xi, load, resp), m.receptance(x, xi, load, resp)
            same = 1.0 if load == "force" else -1.0  # a torque also flips under the mirror
            assert np.allclose(Hm, sgn * same * Hp, rtol=1e-8, atol=1e-8 * np.abs(Hp).max())
    assert np.abs(p.receptance(x, xi, "force", "phi")).max() > 0


def test_curvature_only_softens_the_static_vertical_response():
    # static point receptance (0.5 Hz) of the metro track rises strictly with |kappa| and is even
    # in kappa; the changes are tiny for R >= 400 m (coupling ~ (kappa/beta)^2), so compare the
    # values themselves (differences are > 1e-9 relative, far above the 1e-12 solve error).
    f = np.array([0.5])
    Rs = [math.inf, 400.0, 100.0, 30.0, 10.0]
    h = [PeriodicTrack(metro_direct_fixation(R), f).receptance([0.3], 0.3)[0, 0].real for R in Rs]
    assert np.all(np.diff(h) > 0), h
    hm = PeriodicTrack(metro_direct_fixation(-30.0), f).receptance([0.3], 0.3)[0, 0].real
    assert hm == pytest.approx(h[3], rel=1e-10)


def test_static_limit_against_winkler_estimate():
    # Winkler (Euler-Bernoulli, continuous) w = F beta/(2k), k = k_r/d, beta = (k/4EI)^(1/4):
    # 3.696 mm under 70 kN. Expected differences: shear flexibility +2.0 % (the continuous
    # Timoshenko reference gives 3.768 mm), discreteness -0.2 % on / +0.2 % between supports
    # ((beta d)^2 = 0.19 but the foundation reaction is smooth), the dashpot at 0.5 Hz 0.07 %,
    # curvature R = 400 m < 1e-6. Measured -0.14 % above a support and +0.22 % mid-bay against
    # Timoshenko (3.764 and 3.778 mm), +1.8 % and +2.2 % against Euler. Assert +0.5 % .. +4 %
    # vs Euler-Winkler and 0.4 % vs Timoshenko (the discreteness and the dashpot, 0.3 %, with a
    # margin).
    trk = metro_direct_fixation(400.0)
    d = trk.spacing
    k = 4.2e6 / d
    EI = CHN60.E * CHN60.I
    w_eb = F_AXLE_HALF * ref.winkler_euler_static(EI, k)
    w_ti = F_AXLE_HALF * abs(ref.winkler_timoshenko_receptance(CHN60, k + 1j * np.pi * 0.05e6 / d, np.pi))
    pt = PeriodicTrack(trk, [0.5])
    for xi in (0.0, d / 2):
        w = F_AXLE_HALF * abs(pt.receptance([xi], xi)[0, 0])
        assert 1.005 < w / w_eb < 1.04
        assert abs(w / w_ti - 1) < 0.004


def test_pinned_pinned_peak_near_single_bay_fork_frequency():
    # At 1 kHz the Kelvin pad is ~75x stiffer than its spring, so the supports are nearly rigid
    # and the wave of wavelength 2d is the fork-supported single-bay first bending mode
    # (modal 3x3, 1005.8 Hz for CHN60, d = 0.625 m). Damping and the finite support stiffness
    # shift the peak of the mid-span point receptance a little: tolerance 3 %.
    trk = metro_direct_fixation(400.0)
    d = trk.spacing
    f = np.arange(800.0, 1300.0, 1.0)
    pt = PeriodicTrack(trk, f)
    Hm = np.abs(pt.receptance([d / 2], d / 2)[:, 0])
    Hs = np.abs(pt.receptance([0.0], 0.0)[:, 0])
    f_peak, f_ratio = f[np.argmax(Hm)], f[np.argmax(Hm / Hs)]
    K, M = ref.fork_modal_matrices(CHN60, trk.curvature, math.pi / d)
    import scipy.linalg
    lam, vec = scipy.linalg.eigh(K, M)
    bending = np.argmax(np.abs(vec[0]) / np.linalg.norm(vec, axis=0))  # W-dominated mode
    f_pp = math.sqrt(lam[bending]) / (2 * math.pi)
    assert 950 < f_pp < 1060
    assert abs(f_peak / f_pp - 1) < 0.03 and abs(f_ratio / f_pp - 1) < 0.03
    assert Hm.max() > 2 * Hs[np.argmax(Hm)]  # a marked peak, not a flat maximum


def test_track_cut_on_frequency():
    # The wave k = 0 (rail translating on its springs) cuts on at f0 = sqrt(k_r/(d rho A))/2pi
    # = 53.0 Hz for the metro track; there the point receptance of a lightly damped beam on an
    # elastic foundation is singular ((omega0 - omega)^(-3/4) for Euler-Bernoulli), so its peak
    # sits at f0. With c = 1 kN s/m per fastener (damping ratio 0.04), tolerance 2 %.
    # The paper's c_r = 0.05 MN s/m gives a damping ratio 2.0: overdamped, |H| falls from 1 Hz and
    # the phase of the point receptance only crosses -90 deg at ~155 Hz (not asserted).
    trk = metro_direct_fixation(400.0)
    light = trk.with_(support=DirectFixation(Kelvin(4.2e6, 1e3)))
    f = np.arange(30.0, 80.0, 0.25)
    H = np.abs(PeriodicTrack(light, f).receptance([0.0], 0.0)[:, 0])
    f0 = math.sqrt(4.2e6 / trk.spacing / (CHN60.rho * CHN60.A)) / (2 * math.pi)
    assert abs(f[np.argmax(H)] / f0 - 1) < 0.02


@pytest.mark.parametrize("make", [metro_direct_fixation, ballasted_double_layer])
def test_passivity_and_power_balance(make):
    # e^{i w t}: power into the track by a unit force F = 1 is 1/2 Re(F conj(i w H)) = -w/2 Im H
    # >= 0 (Im H <= 0) at every frequency, for force/w and torque/phi.
    trk = make(300.0)
    f = np.geomspace(1.0, 3000.0, 60)
    pt = PeriodicTrack(trk, f)
    for load, resp in (("force", "w"), ("torque", "phi")):
        H = pt.receptance([0.2], 0.2, load, resp)[:, 0]
        assert np.all(-0.5 * pt.omega * H.imag > 0)
    # Power balance: with a lossless rail all the input power is dissipated in the supports,
    # P_in = sum_n w/2 [Im k_v |w_n|^2 + Im k_roll |phi_n|^2]. Sum over +-N supports with
    # |lambda|^(2N) < 1e-9 (|lambda| <= 0.986 here), so truncation < 1e-8; tolerance 1e-6.
    f = np.array([3.0, 60.0, 400.0, 1500.0])
    pt = PeriodicTrack(trk, f)
    d = trk.spacing
    N = 750
    xs = np.arange(-N, N + 1) * d
    lay = pt.layout
    for load, resp in (("force", "w"), ("torque", "phi")):
        F, T = (1.0, 0.0) if load == "force" else (0.0, 1.0)
        S = pt.state(xs, 0.31, force=F, torque=T)
        kv = trk.support.vertical_stiffness(pt.omega)
        kr = trk.support.roll_stiffness(pt.omega)
        P_d = 0.5 * pt.omega * (kv.imag * np.sum(np.abs(S[:, :, lay.w]) ** 2, axis=1)
                                + kr.imag * np.sum(np.abs(S[:, :, lay.phi]) ** 2, axis=1))
        H = pt.receptance([0.31], 0.31, load, resp)[:, 0]
        P_in = -0.5 * pt.omega * H.imag
        assert np.allclose(P_d, P_in, rtol=1e-6)


def test_state_far_from_the_load_is_finite_and_decays():
    # Regression (fixed in 7cbf263): complex lam**dn overflowed to nan 99 cells left of the load
    # at 1.5 kHz. The response far away must be finite and bounded by the slowest decay
    # |lambda|^n times the near-field magnitude (x 10 for the mix of waves).
    trk = metro_direct_fixation(300.0)
    pt = PeriodicTrack(trk, [1500.0])
    n = np.arange(-400, 401)
    S = pt.state(n * trk.spacing, 0.31)
    w = np.abs(S[0, :, pt.layout.w])
    assert np.all(np.isfinite(S))
    slow = max(np.abs(pt.lam_R).max(), 1 / np.abs(pt.lam_L).min())
    assert np.all(w <= 10 * w[400] * slow ** (np.abs(n) - 1.0))


@pytest.mark.parametrize("bad", [0.0, -10.0, float("nan"), float("inf")])
def test_bad_frequency_raises(bad):
    with pytest.raises(ParameterError, match="frequency_Hz"):
        PeriodicTrack(metro_direct_fixation(), [10.0, bad])
    with pytest.raises(ParameterError) as e:
        PeriodicTrack(metro_direct_fixation(), [bad])
    assert repr(float(bad)) in str(e.value) or str(bad) in str(e.value)


def test_bad_positions_and_names_raise():
    pt = PeriodicTrack(metro_direct_fixation(), [10.0])
    with pytest.raises(ParameterError, match="x_m"):
        pt.receptance([0.0, float("nan")], 0.0)
    with pytest.raises(ParameterError, match="xi_m"):
        pt.receptance([0.0], float("nan"))
    with pytest.raises(ParameterError, match="load"):
        pt.receptance([0.0], 0.0, load="moment")
    with pytest.raises(ParameterError, match="response"):
        pt.receptance([0.0], 0.0, response="psi_z")
