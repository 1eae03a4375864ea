"""Loads moving over the infinite periodic track with both planes (issue 18):
curvedrail.track.moving.moving_load_spectrum3d / moving_load_response on a lateral.Track3D.

References: a brute-force quadrature over the load position of the 3D Floquet receptance, taken
the other way round by reciprocity (one load at the receiver, the conjugate response along the
track: H(x_r, s)[r, l] = H(s, x_r)[l, r]; neither the cell sum nor the Van Loan integral is used);
the out-of-plane moving-load solution, which the 3D model must reproduce with the section heights
set to 0 (the planes then split exactly, docs/physics-lateral.md §4); the static lateral
influence line from the receptance core at a tiny frequency (low-speed limit).
"""
import numpy as np
import pytest
from scipy.integrate import simpson

from curvedrail import ParameterError
from curvedrail.track.lateral import metro_3d
from curvedrail.track.moving import moving_load_response, moving_load_spectrum3d
from curvedrail.track.periodic3d import PeriodicTrack3D

TRACK3D = metro_3d(400.0)
D = TRACK3D.track.spacing
V50 = 50.0 / 3.6
CONJ = {"force": "w", "lateral": "lateral", "torque": "phi", "w": "force", "phi": "torque"}


def _quadrature_spectrum(pt, x_r, V, Omega, s0, L, load, resp, n_half=64):
    """(1/V) ∫ H(x_r, s)[resp, load] e^{-iβ(s - s0)} ds by composite Simpson over |s - x_r| <= L,
    with H(x_r, s)[r, l] = H(s, x_r)[l, r] (the conjugate load at x_r, the conjugate response at
    s). Step d/(2 n_half): the kinks (the load point and the supports) on even nodes. Returns the
    integral, its scale (1/V) ∫ |H| ds and |H| at ±L over its peak."""
    h = D / (2 * n_half)
    n = int(round(L / h))
    n += n % 2
    s = x_r + np.arange(-n, n + 1) * h
    H = np.concatenate([pt.receptance(c, x_r, CONJ[resp], CONJ[load]) for c in np.array_split(s, 32)], axis=1)
    beta = (pt.omega - Omega) / V
    ref = simpson(H * np.exp(-1j * beta[:, None] * (s - s0)), x=s, axis=1) / V
    scale = simpson(np.abs(H), x=s, axis=1) / V
    return ref, scale, np.abs(H[:, [0, -1]]).max() / np.abs(H).max()


@pytest.mark.parametrize("load,resp", [("lateral", "lateral"), ("lateral", "w"), ("force", "lateral"), ("lateral", "phi")])
def test_3d_cell_sum_equals_brute_force_quadrature(load, resp):
    # 3, 40 and 90 Hz; a constant and a 25 Hz harmonic load; the receiver above a support and
    # mid-bay. Simpson step 4.9 mm: >= 27 points per wavelength 2πV/|ω - Ω| at 90 Hz. Truncation
    # at 150 m: through the curvature every response carries a little of the rail's axial waves,
    # held only by the longitudinal fastener elements (undamped by default): evanescent below
    # their cut-on √(k_x/(d ρA))/2π = 116 Hz, slowly (0.09 /m at 90 Hz, 0.14 /m at 3 Hz), and
    # propagating without decay above it, where a quadrature over the load position cannot
    # converge (the cell sum's geometric series still can). At 150 m |H| is below 1e-6 of its
    # peak (asserted). Errors relative to the integral's scale (1/V) ∫ |H| ds; tolerance 1e-8
    # (measured below 7e-10; Simpson's error at this step): a wrong load jump, response row or wave sorting gives O(1).
    f = np.array([3.0, 40.0, 90.0])
    pt = PeriodicTrack3D(TRACK3D, f)
    for x_r in (0.0, D / 2):
        for Omega in (0.0, 2 * np.pi * 25.0):
            s0 = x_r - 0.37 - 5 * D
            u = moving_load_spectrum3d(pt, x_r, V50, Omega, s0, resp, load)
            ref, scale, tail = _quadrature_spectrum(pt, x_r, V50, Omega, s0, 150.0, load, resp)
            err = np.abs(u - ref) / scale
            print(load, resp, x_r, Omega, f"tail {tail:.1e}", err)
            assert tail < 1e-6
            assert np.all(err < 1e-8), (x_r, Omega, err)


def test_heights_zero_reproduce_the_out_of_plane_moving_load():
    # With the section heights at 0 the out-of-plane states split off exactly, so the 3D moving
    # load (vertical force; w and φ) must be the out-of-plane one: to 1e-8 of the peak (the
    # receptances agree to 1e-8 below 2 kHz, docs/physics-lateral.md §7; measured 2e-13). A
    # constant and a harmonic load, f_max 500 Hz.
    for Omega in (0.0, 2 * np.pi * 30.0):
        for resp in ("w", "phi"):
            a = moving_load_response(TRACK3D.uncoupled(), V50, D / 2, f_max=500.0, duration=3.0, Omega=Omega,
                                     response=resp)
            b = moving_load_response(TRACK3D.track, V50, D / 2, f_max=500.0, duration=3.0, Omega=Omega, response=resp)
            err = np.abs(a.response - b.response).max() / np.abs(b.response).max()
            print(Omega, resp, err)
            assert err < 1e-8


def test_low_speed_lateral_deflection_is_the_static_influence_line():
    # A lateral force moving at 0.1 and 0.3 m/s: the head's lateral displacement at the receiver
    # is the static influence line H0(x_r, s(t)) (receptance at 1 mHz) up to the viscous lag of
    # the fasteners (c_y/k_y = 5 ms, the pads' c/k 12 ms for the roll), first order in V.
    # Tolerance 3e-4 of the peak at 0.1 m/s (measured 6.2e-5), and the error grows linearly with
    # V (ratio 3 ± 15 % from 0.1 to 0.3 m/s; measured 3.00), which tells the physical lag from a
    # numerical error.
    ps = PeriodicTrack3D(TRACK3D, [1e-3])
    errs = {}
    for V, f_max in ((0.1, 5.0), (0.3, 15.0)):
        for x_r in (0.0, D / 2):
            r = moving_load_response(TRACK3D, V, x_r=x_r, f_max=f_max, load="lateral", response="lateral")
            H0 = ps.receptance(r.load_position_m, x_r, "lateral", "lateral")[0].real
            err = np.abs(r.response - H0).max() / H0.max()
            print(V, x_r, err)
            assert err < 3e-4 * V / 0.1, (V, x_r, err)
            errs[V, x_r] = err
    for x_r in (0.0, D / 2):
        assert 2.55 < errs[0.3, x_r] / errs[0.1, x_r] < 3.45, errs


def test_bad_load_names_the_parameter():
    with pytest.raises(ParameterError, match="load = 'lateral'"):
        moving_load_response(TRACK3D.track, V50, 0.0, load="lateral")
    with pytest.raises(ParameterError, match="load = 'sideways'"):
        moving_load_response(TRACK3D, V50, 0.0, load="sideways", f_max=50.0)
    with pytest.raises(ParameterError, match="f_tail"):
        moving_load_response(TRACK3D, V50, 0.0, load="lateral", f_max=50.0, f_tail=1000.0)


def test_moving_load_job_with_a_lateral_load(tmp_path):
    # `curvedrail moving-load CASE --lateral-load N` (railcosim.jobs.moving_job): at 0.5 m/s the
    # columns are the static influence lines of the rail in both planes for a 10 kN lateral force
    # at the head (no vertical load): the head's lateral displacement peaks at the static point
    # receptance (PeriodicTrack3D at 1 mHz; 3.461 mm mid-span, docs/physics-lateral.md §8), the
    # twist likewise, both positive (outward, head outward), and the vertical deflection is the
    # cross receptance's (the curvature's coupling, -0.0065 mm). Tolerance 2e-3 of each peak for
    # the lateral and the twist (the fasteners' viscous lag at 0.5 m/s: 3e-4 measured at 0.1 m/s
    # scales to 1.5e-3 at most; measured 3e-4, 1e-3), 5e-3 for the vertical cross term, which
    # also lags by the vertical pads' c/k = 12 ms (measured 2.8e-3).
    from railcosim import cases
    from railcosim.jobs.moving_job import run_moving_load

    case = cases.load_case("metro_r400")
    res = run_moving_load(case, tmp_path / "m.csv", speed_m_per_s=0.5, load_N=0.0, lateral_N=1e4, f_max_Hz=20.0)
    c = res.columns
    x_r = float(case["observation"]["position_m"])
    ps = PeriodicTrack3D(cases.track3d_from(case), [1e-3])
    H = {r: ps.receptance(c["load_position_m"], x_r, "lateral", r)[0].real * 1e4 for r in ("lateral", "phi", "w")}
    for col, r, sign in (("lateral_receiver_m", "lateral", 1.0), ("phi_receiver_rad", "phi", 1.0), ("w_down_receiver_m", "w", -1.0)):
        err = np.abs(c[col] - sign * H[r]).max() / np.abs(H[r]).max()
        print(col, f"peak {np.abs(c[col]).max():.4e}", f"err {err:.1e}")
        assert err < (5e-3 if r == "w" else 2e-3), (col, err)
    assert 3.45e-3 < c["lateral_receiver_m"].max() < 3.47e-3 and c["phi_receiver_rad"].max() > 0
    assert "lateral peak" not in res.summary() and "lateral head displacement 3.46" in res.summary()
