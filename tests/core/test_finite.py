"""Verification of curvedrail.track.finite (dynamic-stiffness finite beams, Wittrick-Williams).

References: the fork-supported span's sine-mode 3x3 eigenproblem per n (docs/physics.md, with the
warping-inertia mass term derived in tests/helpers/references.py), Culver's (1967) closed form in its
Euler-Bernoulli limit, the exact modal sine series of the receptance, reciprocity, mirror
symmetry, passivity, and the infinite periodic track (a second method: Floquet-Bloch waves),
with the number of bays chosen from independently computed Bloch multipliers.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

import references as ref
from curvedrail import (CHN60, DirectFixation, FiniteBeam, Kelvin, ParameterError, PeriodicTrack,
                        ballasted_double_layer, metro_direct_fixation)

NO_WARPING_INERTIA = replace(CHN60, warping_inertia=False)


# --------------------------------------------------------------------------------------------
# Natural frequencies of the fork-supported curved span
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rail", [CHN60, NO_WARPING_INERTIA], ids=["warping_inertia", "no_warping_inertia"])
@pytest.mark.parametrize("R", [math.inf, 400.0, 10.0])
def test_fork_span_natural_frequencies_match_sine_modes(rail, R):
    # Sine modes satisfy w = M_y = phi = B = 0 exactly, so the 3x3 problem per n is exact; the
    # dynamic-stiffness beam is exact too. Tolerance 1e-6 relative; bisection to 1e-9 and the
    # eigen-solvers' 1e-13 leave the observed agreement at 4e-12. (Bending, shear-coupled and
    # torsion-dominated modes up to 2 kHz, several per n at R = 10 m.)
    L, f_max = 1.2, 2000.0
    kap = 0.0 if math.isinf(R) else 1.0 / R
    fb = FiniteBeam(rail, L, kap, f_max_Hz=f_max)
    fn = fb.natural_frequencies(rtol=1e-9)
    fr = ref.fork_modal_frequencies(rail, kap, L, f_max)
    assert len(fn) == len(fr) >= 6
    assert np.allclose(fn, fr, rtol=1e-6, atol=0)


def test_warping_inertia_term_of_the_modal_mass_matters():
    # Makes the two parametrisations above discriminating: at R = 10 m the rho I_w gamma_t^2
    # term moves the torsion-dominated modes by far more than the 1e-6 tolerance.
    L, kap = 1.2, 0.1
    f_wi = ref.fork_modal_frequencies(CHN60, kap, L, 2000.0)
    f_no = ref.fork_modal_frequencies(NO_WARPING_INERTIA, kap, L, 2000.0)
    assert len(f_wi) == len(f_no) and np.max(np.abs(f_wi / f_no - 1)) > 1e-4


def test_culver_closed_form_in_the_euler_bernoulli_limit():
    # Clean limit: A -> s A, rho -> rho/s keeps rho A, EI, GJ but divides rho I and the shear
    # flexibility 1/(k_s G A) by s = 10; I_p -> 1e-12 removes the torsional inertia; I_w = 0
    # (6-state, C_t = GJ). The first-order Timoshenko correction is
    # df/f = -(r^2 k^2 / 2)(1 + E/(k_s G)), r^2 = I/A: 2e-6 for n = 1 up to 2.7e-4 for n = 8
    # (L = 60 m, R = 100 m). Tolerance: 1.2 x that estimate per mode, plus 1e-9.
    s = 10.0
    rail = replace(CHN60, A=CHN60.A * s, rho=CHN60.rho / s, I_w=0.0, I_p=1e-12, warping_inertia=False)
    L, kap = 60.0, 1.0 / 100.0
    EI, rhoA = rail.E * rail.I, rail.rho * rail.A
    Ct = ref.shear_modulus(rail) * rail.J
    fb = FiniteBeam(rail, L, kap, f_max_Hz=200.0)
    fn = fb.natural_frequencies(f_max_Hz=10.0, rtol=1e-11)
    k = np.arange(1, len(fn) + 1) * math.pi / L
    fc = np.array([ref.culver_frequency(EI, rhoA, Ct, kap, kk) for kk in k])
    assert len(fn) >= 6 and np.all(np.diff(fc) > 0)  # Culver's bending modes, ordered
    est = 0.5 * (rail.I / rail.A) * k**2 * (1 + rail.E / (rail.shear_coef * rail.G))
    assert np.all(np.abs(fn / fc - 1) <= 1.2 * est + 1e-9)
    # curvature matters at this scale (so the check is one of the curved formula)
    f_straight = np.array([ref.culver_frequency(EI, rhoA, Ct, 0.0, kk) for kk in k])
    assert abs(fc[0] / f_straight[0] - 1) > 0.1


# --------------------------------------------------------------------------------------------
# Receptance of the fork-supported span: exact modal sine series
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kap", [0.0, 1.0 / 50.0])
def test_fork_span_receptance_matches_modal_series(kap):
    # 20000 modes; the truncation bound (2/L)|q_N| N of the series (terms ~ 1/n^2 beyond the
    # resonances) is <= 1.5e-4 relative at the load point, far less elsewhere. Tolerance: that
    # bound plus 1e-8 relative (banded solve round-off).
    L = 3.0
    fb = FiniteBeam(CHN60, L, kap, f_max_Hz=3000.0)
    f = np.array([10.0, 200.0, 777.0, 2500.0])
    x, xi = np.array([0.7, 1.3]), 1.3
    cases = [("force", "w"), ("torque", "phi")] + ([("force", "phi")] if kap else [])
    for load, resp in cases:
        H = fb.receptance(f, x, xi, load, resp)
        for i, w in enumerate(2 * np.pi * f):
            for j, xx in enumerate(x):
                Hr, tail = ref.fork_modal_receptance(CHN60, kap, L, w, xx, xi, load, resp)
                assert abs(H[i, j] - Hr) <= tail + 1e-8 * abs(Hr), (load, resp, f[i], xx)


# --------------------------------------------------------------------------------------------
# Symmetries and passivity of a supported curved beam
# --------------------------------------------------------------------------------------------
def _supported_beam(R, bays=12):
    trk = metro_direct_fixation(R)
    d = trk.spacing
    return FiniteBeam(trk.rail, bays * d, trk.curvature, support=trk.support,
                      support_positions=np.arange(bays + 1) * d, f_max_Hz=3000.0), d


def test_finite_reciprocity_including_cross_terms():
    # The assembled dynamic stiffness is complex symmetric, so H(x, xi) = H(xi, x) and
    # phi/force = w/torque; LU round-off ~ eps * cond (< 1e7 here) -> tolerance 1e-8.
    fb, d = _supported_beam(250.0)
    f = np.array([5.0, 70.0, 650.0, 1000.0, 2800.0])
    a, b = 1.1, 5.3
    for load, resp in (("force", "w"), ("torque", "phi")):
        Hab = fb.receptance(f, [a], b, load, resp)[:, 0]
        Hba = fb.receptance(f, [b], a, load, resp)[:, 0]
        scale = np.abs(fb.receptance(f, [a], a, load, resp)[:, 0])
        assert np.all(np.abs(Hab - Hba) <= 1e-8 * scale)
    pf = fb.receptance(f, [a], b, "force", "phi")[:, 0]
    wt = fb.receptance(f, [b], a, "torque", "w")[:, 0]
    scale = np.sqrt(np.abs(fb.receptance(f, [a], a, "torque", "phi")[:, 0]
                           * fb.receptance(f, [b], b, "force", "w")[:, 0]))
    assert np.all(np.abs(pf - wt) <= 1e-8 * scale) and np.all(np.abs(pf) > 1e-6 * scale)


def test_finite_flipping_curvature_keeps_w_and_reverses_phi():
    fp, _ = _supported_beam(120.0)
    fm, _ = _supported_beam(-120.0)
    f = np.array([3.0, 90.0, 1200.0])
    x, xi = [0.4, 2.0, 6.1], 2.0
    assert np.allclose(fm.receptance(f, x, xi, "force", "w"), fp.receptance(f, x, xi, "force", "w"),
                       rtol=1e-9, atol=0)
    pp = fp.receptance(f, x, xi, "force", "phi")
    assert np.abs(pp).max() > 0
    assert np.allclose(fm.receptance(f, x, xi, "force", "phi"), -pp, rtol=1e-9, atol=1e-9 * np.abs(pp).max())


def test_finite_curvature_only_softens_and_damped_beam_is_passive():
    f = np.array([0.5])
    h = [(_supported_beam(R)[0]).receptance(f, [3.4], 3.4)[0, 0].real for R in (math.inf, 200.0, 30.0, 8.0)]
    assert np.all(np.diff(h) > 0), h
    # passivity -w/2 Im H >= 0 (e^{i w t}) for the damped supported beam
    fb, _ = _supported_beam(300.0)
    f = np.geomspace(1.0, 3000.0, 40)
    for load, resp in (("force", "w"), ("torque", "phi")):
        H = fb.receptance(f, [3.4], 3.4, load, resp)[:, 0]
        assert np.all(H.imag < 0)


# --------------------------------------------------------------------------------------------
# Long finite track vs infinite periodic track
# --------------------------------------------------------------------------------------------
def _half_bays(trk, f, reflection=1e-4):
    """Per frequency, the bays from the load to each end so that the slowest Bloch wave (from the
    hand-written cell matrix) loses a factor `reflection` over the round trip load-end-load."""
    s = trk.support
    n = []
    for w in 2 * np.pi * f:
        lam = np.abs(ref.bloch_multipliers(trk.rail, trk.curvature, trk.spacing,
                                           s.vertical_stiffness(w), s.roll_stiffness(w), w))
        n.append(int(math.ceil(math.log(reflection) / (2 * math.log(lam[lam < 1].max())))))
    return np.array(n)


@pytest.mark.parametrize("make", [metro_direct_fixation, ballasted_double_layer])
def test_long_finite_track_matches_periodic_track(make):
    # A wave reflected at a fork end returns with amplitude ~ |lambda|^(2 n) (reflection
    # coefficient ~ 1 for the propagating wave). n is chosen per frequency so this is 1e-4 for the
    # slowest wave (|lambda| = 0.952 metro, 0.985 ballasted at 3 kHz: 95 and 310 bays each side;
    # 0.991 at the metro pinned-pinned frequency 1006 Hz, where the supports sit at the nodes of
    # the wave: 506 bays, done on a second, longer beam). Tolerance 1e-3 relative (10x margin).
    trk = make(400.0)
    d = trk.spacing
    f = np.concatenate([np.geomspace(1.0, 3000.0, 16), [55.0, 1006.0]])
    n_f = _half_bays(trk, f)
    assert n_f.max() < 600  # keeps the run time down; fails loudly if the presets change
    short = n_f <= 350
    groups = [(f[short], n_f[short].max())] + ([(f[~short], n_f[~short].max())] if (~short).any() else [])
    for fg, n in groups:
        bays = 2 * n + 1
        fb = FiniteBeam(trk.rail, bays * d, trk.curvature, support=trk.support,
                        support_positions=np.arange(bays + 1) * d, f_max_Hz=3000.0)
        pt = PeriodicTrack(trk, fg)
        x0 = n * d
        x_loc = np.array([0.0, 0.31, -0.45, 1.6])
        for load, resp in (("force", "w"), ("torque", "phi")):
            for xl in (0.0, 0.31):
                Hp = pt.receptance(x_loc + xl, xl, load, resp)
                Hf = np.concatenate([fb.receptance(fg[i:i + 9], x0 + xl + x_loc, x0 + xl, load, resp)
                                     for i in range(0, len(fg), 9)])
                err = np.abs(Hf - Hp).max(axis=1) / np.abs(Hp).max(axis=1)
                assert np.all(err < 1e-3), (load, resp, xl, err.max())


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [0.0, -2.0, float("nan")])
def test_bad_length_raises(bad):
    with pytest.raises(ParameterError, match="length") as e:
        FiniteBeam(CHN60, bad)
    assert repr(bad) in str(e.value)


def test_bad_beam_inputs_raise():
    nan = float("nan")
    sup = DirectFixation(Kelvin(4.2e6))
    cases = [
        (lambda: FiniteBeam(CHN60, 3.0, nan), "curvature"),
        (lambda: FiniteBeam(CHN60, 3.0, left="pinned"), "beam.left"),
        (lambda: FiniteBeam(CHN60, 3.0, support=sup, support_positions=[1.0, 3.5]), "support_positions"),
        (lambda: FiniteBeam(CHN60, 3.0, support=sup, support_positions=[1.0, nan]), "support_positions"),
        (lambda: FiniteBeam(CHN60, 3.0, support_positions=[1.0]), "support"),
        (lambda: FiniteBeam(CHN60, 3.0, f_max_Hz=0.0), "f_max_Hz"),
    ]
    fb = FiniteBeam(CHN60, 3.0)
    for bad in (0.0, -5.0, nan):
        cases.append((lambda bad=bad: fb.receptance([10.0, bad], [1.0], 1.5), "frequency_Hz"))
    cases += [
        (lambda: fb.receptance([10.0], [1.0], nan), "xi_m"),
        (lambda: fb.receptance([10.0], [1.0], 3.5), "xi_m"),
        (lambda: fb.receptance([10.0], [nan], 1.5), "x_m"),
        (lambda: fb.receptance([10.0], [3.5], 1.5), "x_m"),   # would lengthen the beam (fixed)
        (lambda: fb.receptance([10.0], [1.0], 1.5, load="moment"), "load"),
        (lambda: fb.receptance([10.0], [1.0], 1.5, response="theta"), "response"),
        (lambda: fb.natural_frequencies(f_max_Hz=1e5), "f_max_Hz"),
    ]
    for fn, name in cases:
        with pytest.raises(ParameterError) as e:
            fn()
        assert name in str(e.value), str(e.value)
