"""Verification of curvedrail.track.moving_finite (moving load on a finite beam, frequency domain with
an exponential window) against methods that share none of its numerics.

(a) Yang, Wu & Yau (2001) curved beam (fork supports, 6-state Timoshenko + St Venant torsion,
    no damping): an independent modal series written here. For fork supports the sine/cosine
    modes w = W sin kx, ψ = Ψ cos kx, φ = Φ sin kx (k = nπ/L) satisfy the end conditions exactly,
    so each n gives a 3×3 eigenproblem (docs/physics.md, C_t = GJ). The moving load's generalised
    force on W is −(2P/L) sin(kVt) (0 ≤ t ≤ L/V); each undamped mode is integrated in closed form
    (Duhamel), then free vibration after the load leaves. No FFT, no window, no FE mesh, no
    transfer matrices.
(b) Straight beam (R = ∞), quasi-static: peak = P L³/(48 EI) + P L/(4 k_s G A).
(c) Curved beam, quasi-static: the whole time history against −P × the static influence line
    from FiniteBeam.receptance with the load placed at each position (no reciprocity, no
    Filon integral, no FFT).
"""
import math
import time
from dataclasses import replace

import numpy as np
import pytest

from curvedrail import ParameterError
from curvedrail.track.finite import FiniteBeam
from curvedrail.track.moving_finite import filon_linear, moving_load_response
from curvedrail.params import DirectFixation, Hysteretic, Kelvin
from railcosim import cases

P_YANG = 9.8 * 29.9e3
V_YANG = 40.0


def yang_beam(**rail_changes):
    case = cases.load_case("yang2001")
    beam = cases.beam_from(case, f_max_Hz=200.0)
    if rail_changes:
        beam = FiniteBeam(replace(beam.rail, **rail_changes), beam.length, beam.curvature, "fork", "fork",
                          f_max_Hz=200.0)
    return beam


# --------------------------------------------------------------------------------------------
# Independent modal series
# --------------------------------------------------------------------------------------------
def modal_series(rail, L, kappa, P, V, x_r, t, n_modes=4000, load_frequency_Hz=0.0):
    """w(x_r, t), φ(x_r, t) (state signs: w up) for a downward load P·cos(Ω t) crossing at V."""
    E, G = rail.E, rail.G
    kGA, EI, Ct = rail.shear_coef * G * rail.A, E * rail.I, G * rail.J  # no warping: C_t = GJ
    n = np.arange(1, n_modes + 1)
    n = n[np.abs(np.sin(n * math.pi * x_r / L)) > 1e-12]       # modes with a node at x_r add nothing
    k = n * math.pi / L
    z = np.zeros_like(k)
    K = (kGA * np.array([[k**2, k, z], [k, z + 1, z], [z, z, z]])
         + EI * np.array([[z, z, z], [z, k**2, -k * kappa], [z, -k * kappa, z + kappa**2]])
         + Ct * np.array([[z, z, z], [z, z + kappa**2, -k * kappa], [z, -k * kappa, k**2]]))
    K = np.moveaxis(K, -1, 0)                                  # (n, 3, 3)
    m = np.array([rail.rho * rail.A, rail.rho * rail.I, rail.rho * rail.I_p])
    Ms = 1.0 / np.sqrt(m)
    lam, Y = np.linalg.eigh(K * Ms[None, :, None] * Ms[None, None, :])
    om = np.sqrt(lam)                                          # (n, 3)
    X = Y * Ms[None, :, None]                                  # mass-normalised modes (n, 3dof, 3modes)
    b = -(2.0 * P / L) * X[:, 0, :]                            # modal force amplitude on W
    Om = 2 * math.pi * load_frequency_Hz
    # sin(kVt) cos(Ωt) = ½ sin((kV+Ω)t) + ½ sin((kV−Ω)t)
    terms = [(k * V, 1.0)] if Om == 0.0 else [(k * V + Om, 0.5), (k * V - Om, 0.5)]
    tL = L / V
    t = np.asarray(t, float)
    w_out = np.zeros_like(t)
    p_out = np.zeros_like(t)
    for j in range(3):
        wj = om[:, j][:, None]
        qj = np.zeros((len(n), len(t)))
        qL = np.zeros((len(n), 1))
        vL = np.zeros((len(n), 1))
        for a, c in terms:
            a = a[:, None]
            A = (c * b[:, j])[:, None] / (wj**2 - a**2)
            tc = np.minimum(t, tL)[None, :]
            on = A * (np.sin(a * tc) - a / wj * np.sin(wj * tc))
            qj += np.where(t[None, :] <= tL, on, 0.0)
            qL += A * (np.sin(a * tL) - a / wj * np.sin(wj * tL))
            vL += A * a * (np.cos(a * tL) - np.cos(wj * tL))
        tau = (t - tL)[None, :]
        free = qL * np.cos(wj * tau) + vL / wj * np.sin(wj * tau)
        qj = np.where(t[None, :] > tL, free, qj)
        w_out += np.sum(X[:, 0, j][:, None] * np.sin(k * x_r)[:, None] * qj, axis=0)
        p_out += np.sum(X[:, 2, j][:, None] * np.sin(k * x_r)[:, None] * qj, axis=0)
    return w_out, p_out


@pytest.fixture(scope="module")
def yang():
    beam = yang_beam()
    t0 = time.perf_counter()
    res = moving_load_response(beam, V_YANG, P_YANG, 12.0)
    res.elapsed = time.perf_counter() - t0
    w_m, p_m = modal_series(beam.rail, beam.length, beam.curvature, P_YANG, V_YANG, 12.0, res.time_s)
    return beam, res, w_m, p_m


def test_modal_series_is_converged_and_reduces_to_the_static_closed_form():
    # The yardstick itself: static limit (V → 0 at the mid-span crossing) equals the closed form
    # of a straight Timoshenko beam, and the series is converged in the number of modes.
    beam = yang_beam()
    r = beam.rail
    L = beam.length
    V = 1e-5   # speed parameter πV/(L ω1) ≈ 4e-8: static to well below the tolerance
    t = np.array([0.5 * L / V])
    w, p = modal_series(r, L, 0.0, P_YANG, V, 0.5 * L, t)
    exact = P_YANG * L**3 / (48 * r.E * r.I) + P_YANG * L / (4 * r.shear_coef * r.G * r.A)
    # Series tail: the shear part (1.6 % of w here) converges like Σ_{odd n>N} 1/n², a fraction
    # 4/(π² N) = 1e-4 of it for N = 4000, i.e. 1.6e-6 of w; bending terms (1/n⁴) are negligible.
    assert abs(-w[0] - exact) <= 2.5e-6 * exact
    assert p[0] == 0.0 or abs(p[0]) < 1e-20
    tt = np.linspace(0, 0.9, 50)
    w1, p1 = modal_series(r, L, beam.curvature, P_YANG, V_YANG, 12.0, tt, n_modes=4000)
    w2, p2 = modal_series(r, L, beam.curvature, P_YANG, V_YANG, 12.0, tt, n_modes=8000)
    assert np.max(np.abs(w1 - w2)) < 1e-6 * np.max(np.abs(w1))
    assert np.max(np.abs(p1 - p2)) < 1e-6 * np.max(np.abs(p1))


def test_yang_midspan_displacement_matches_modal_series(yang):
    # Requirement: peak and whole curve (0 ≤ t ≤ L/V) within 1 % of the peak. The solver's own
    # error budget (aliasing 2e-4, last-octave truncation < 1e-3, Filon < 1e-4 of the peak) is
    # about 1e-3; we assert 0.3 % (3 × the budget) so that a real regression cannot hide under
    # the 1 % requirement.
    beam, res, w_m, p_m = yang
    on = res.crossing
    peak_m = np.max(np.abs(w_m[on]))
    peak = np.max(np.abs(res.w_m[on]))
    assert abs(peak - peak_m) <= 3e-3 * peak_m
    assert np.max(np.abs(res.w_m[on] - w_m[on])) <= 3e-3 * peak_m
    # and after the load has left (free vibration, 0.5 L/V): same tolerance
    assert np.max(np.abs(res.w_m[~on] - w_m[~on])) <= 3e-3 * peak_m
    # the solver's own estimates are honest: actual error below the sum of the estimates
    e = res.errors
    assert np.max(np.abs(res.w_m - w_m)) <= e["alias_w_m"] + e["truncation_w_m"] + e["spatial_w_m"]
    # downward load gives downward (negative, state sign) deflection
    assert res.w_m[np.argmax(np.abs(res.w_m))] < 0
    assert res.elapsed < 15.0


def test_yang_midspan_twist_matches_modal_series(yang):
    # Twist is driven by curvature coupling only; the same error budget applies (relative to its
    # own peak, which is what the estimates report): 0.3 % of the peak twist.
    beam, res, w_m, p_m = yang
    on = res.crossing
    peak_m = np.max(np.abs(p_m[on]))
    assert abs(np.max(np.abs(res.phi_rad[on])) - peak_m) <= 3e-3 * peak_m
    assert np.max(np.abs(res.phi_rad - p_m)) <= 3e-3 * peak_m
    e = res.errors
    assert np.max(np.abs(res.phi_rad - p_m)) <= e["alias_phi_rad"] + e["truncation_phi_rad"] + e["spatial_phi_rad"]


def test_harmonic_moving_load_matches_modal_series():
    # P cos(Ω t) with Ω/2π = 3 Hz (near the first bending mode, strongly dynamic), same tolerance.
    beam = yang_beam()
    res = moving_load_response(beam, V_YANG, P_YANG, 12.0, load_frequency_Hz=3.0)
    w_m, p_m = modal_series(beam.rail, beam.length, beam.curvature, P_YANG, V_YANG, 12.0, res.time_s,
                            load_frequency_Hz=3.0)
    assert np.max(np.abs(res.w_m - w_m)) <= 3e-3 * np.max(np.abs(w_m))
    assert np.max(np.abs(res.phi_rad - p_m)) <= 3e-3 * np.max(np.abs(p_m))


def test_straight_beam_quasi_static_peak_closed_form():
    # R = ∞, low density (ρ/10⁴: f1 ≈ 510 Hz) and V = 10 m/s: speed parameter α = πV/(L ω1) ≈ 4e-4,
    # so dynamic effects are O(α) = 4e-4 of the peak. Closed form: bending + Timoshenko shear
    # (the shear term is 1.6 % here, so it is resolved by the 0.1 % tolerance).
    base = yang_beam()
    rail = replace(base.rail, rho=0.25)
    beam = FiniteBeam(rail, base.length, 0.0, "fork", "fork", f_max_Hz=200.0)
    res = moving_load_response(beam, 10.0, P_YANG, 12.0, t_end_s=base.length / 10.0)
    L, E, I = beam.length, rail.E, rail.I
    exact = P_YANG * L**3 / (48 * E * I) + P_YANG * L / (4 * rail.shear_coef * rail.G * rail.A)
    i = int(np.argmax(res.w_down_m))
    assert abs(res.w_down_m[i] - exact) <= 1e-3 * exact
    assert abs(res.load_position_m[i] - 12.0) < 0.2
    assert np.max(np.abs(res.phi_rad)) < 1e-12 * exact   # no curvature: no twist


def test_curved_beam_quasi_static_history_equals_static_influence_line():
    # Second method: FiniteBeam.receptance at 1e-4 Hz with the load AT each position s and the
    # response at mid-span (direct, no reciprocity), against the moving-load history at the same
    # positions. Low density (ρ/10⁴) and V = 10 m/s: α ≈ 4e-4; tolerance 0.2 % of the peak.
    base = yang_beam()
    rail = replace(base.rail, rho=0.25)
    beam = FiniteBeam(rail, base.length, base.curvature, "fork", "fork", f_max_Hz=200.0)
    V = 10.0
    res = moving_load_response(beam, V, P_YANG, 12.0, t_end_s=base.length / V)
    s = np.linspace(0.6, 23.4, 20)
    Hw = np.array([beam.receptance([1e-4], [12.0], si, "force", "w")[0, 0] for si in s]).real
    Hp = np.array([beam.receptance([1e-4], [12.0], si, "force", "phi")[0, 0] for si in s]).real
    w_i = np.interp(s, res.load_position_m, res.w_m)
    p_i = np.interp(s, res.load_position_m, res.phi_rad)
    assert np.max(np.abs(w_i - (-P_YANG * Hw))) <= 2e-3 * np.max(np.abs(P_YANG * Hw))
    assert np.max(np.abs(p_i - (-P_YANG * Hp))) <= 2e-3 * np.max(np.abs(P_YANG * Hp))
    # curvature softens the vertical response (docs/physics.md)
    assert np.max(res.w_down_m) > P_YANG * beam.length**3 / (48 * rail.E * rail.I)


def test_two_load_solve_equals_finite_beam_displacements():
    # the moving-load solver's banded solve (both loads at once, FiniteBeam's private assembly)
    # against the public FiniteBeam.displacements at a complex frequency
    from curvedrail.track.moving_finite import _unit_load_solves
    beam = yang_beam()
    w = np.array([2 * np.pi * 7.0 - 2.5j, -0.3j])
    s = np.linspace(0, beam.length, 25)
    nodes, wF, wT = _unit_load_solves(beam, 12.0, s, w)
    nF, UF = beam.displacements(None, 12.0, 1.0, 0.0, s, omega=w)
    nT, UT = beam.displacements(None, 12.0, 0.0, 1.0, s, omega=w)
    assert np.array_equal(nodes, nF)
    assert np.allclose(wF, UF[:, :, 0], rtol=1e-12, atol=0) and np.allclose(wT, UT[:, :, 0], rtol=1e-12, atol=0)
    # reciprocity that the solver relies on: H_phiF(x_r, s) = H_wT(s, x_r)
    for si in (3.0, 17.5):
        n2, U2 = beam.displacements(None, si, 1.0, 0.0, [12.0], omega=w)
        j = int(np.searchsorted(n2, 12.0))
        i = int(np.searchsorted(nodes, si))
        assert np.allclose(U2[:, j, 2], wT[:, i], rtol=1e-9)
        assert np.allclose(U2[:, j, 0], wF[:, i], rtol=1e-9)


def test_filon_rule_is_exact_for_linear_times_exponential():
    s = np.array([0.0, 0.3, 1.0, 2.5])
    q = np.array([0.0, 1e-6, 3.0 - 0.2j, 40.0])
    H = np.tile(2.0 - 0.7 * s, (len(q), 1))
    # ∫_0^b (2 − 0.7 x) e^{−iqx} dx in closed form (q ≠ 0), and at q = 0
    b = s[-1]
    out = filon_linear(s, H, q)
    for qi, oi in zip(q, out):
        if abs(qi) < 1e-3:
            ref = 2 * b - 0.35 * b**2 + (-1j * qi) * (b**2 - 0.7 * b**3 / 3)  # first-order Taylor
        else:
            z = -1j * qi
            ref = 2 * (np.exp(z * b) - 1) / z - 0.7 * (np.exp(z * b) * (z * b - 1) + 1) / z**2
        assert abs(oi - ref) <= 1e-12 * abs(ref)


def test_supported_beam_and_invalid_inputs():
    base = yang_beam()
    rail = replace(base.rail, rho=0.25)
    # a Kelvin support at mid-span (causal: analytic at complex frequency), quasi-static as above
    beam = FiniteBeam(rail, base.length, 0.0, "fork", "fork", DirectFixation(Kelvin(1e10, 1e6), 0.0),
                      [12.0], f_max_Hz=200.0)
    res = moving_load_response(beam, 10.0, P_YANG, 12.0, t_end_s=base.length / 10.0)
    H = beam.receptance([1e-4], [12.0], 12.0)[0, 0].real
    assert abs(np.max(res.w_down_m) - P_YANG * H) <= 2e-3 * P_YANG * H
    hyst = FiniteBeam(rail, base.length, 0.0, "fork", "fork", DirectFixation(Hysteretic(1e10, 0.1), 0.0),
                      [12.0], f_max_Hz=200.0)
    with pytest.raises(ParameterError, match="not causal"):
        moving_load_response(hyst, 1.0, P_YANG, 12.0)
    with pytest.raises(ParameterError, match="receiver_m"):
        moving_load_response(base, 40.0, P_YANG, 30.0)
    with pytest.raises(ParameterError, match="speed_m_per_s"):
        moving_load_response(base, 0.0, P_YANG, 12.0)


def test_job_writes_csv_with_state_signs(tmp_path, yang):
    # the job reproduces the solver's result (same settings) and writes the documented columns
    from railcosim.jobs.moving_finite_job import run_moving_load_finite
    from railcosim.output.results import read_csv
    beam, res, w_m, p_m = yang
    out = run_moving_load_finite(cases.load_case("yang2001"), tmp_path / "m.csv", tmp_path / "m.png")
    cols = read_csv(out.csv)
    assert list(cols) == ["time_s", "load_position_m", "w_midspan_m", "w_down_midspan_m", "phi_midspan_rad"]
    assert np.allclose(cols["load_position_m"], V_YANG * cols["time_s"])
    assert np.allclose(cols["w_down_midspan_m"], -cols["w_midspan_m"])
    assert np.allclose(cols["w_midspan_m"], res.w_m, rtol=0, atol=1e-9 * np.max(np.abs(res.w_m)) + 1e-15)
    assert out.plot.stat().st_size > 10_000 and out.meta.is_file()
    assert "peak w" in out.summary()
