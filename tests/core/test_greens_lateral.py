"""The moving Green's functions of the rail in both planes (issue 18): compute_greens with
``track3d`` and a vertical and a lateral channel per wheel, stepped by ExpTailConvolution (what the
rail FMU steps), against the frequency-domain moving-load solution in both planes
(moving_load_response on the lateral.Track3D: the closed-form cell sum, no lattice, no kernels;
itself checked in tests/core/test_moving_lateral.py), and the out-of-plane kernels as the heights-0 limit.
"""
import numpy as np
import pytest

from curvedrail.greens import ExpTailConvolution, compute_greens
from curvedrail.track.lateral import Track3D, metro_3d
from curvedrail.track.moving import moving_load_response
from curvedrail.models.track_model import rail_defaults, track_from_parameters

V = 50.0 / 3.6
TRACK = track_from_parameters(rail_defaults(1))          # the rail FMU's metro track (loss factor 0.02)
TRACK3D = Track3D(TRACK, metro_3d().section, metro_3d().support)
FZ, FY = 70e3, 10e3


@pytest.fixture(scope="module")
def table():
    # one wheel, both channels; the FMU's step, tol 1e-4, 16 positions per bay and the support's
    return compute_greens(TRACK, V, [0.0, 0.0], 1e-4, 1e-4, 0.3, 16, track3d=TRACK3D, kinds=["vertical", "lateral"])


def _passing(x, load, resp, F):
    """The response at x at the instant a load F moving at V passes it (the window's middle)."""
    r = moving_load_response(TRACK3D, V, x, [(0.0, F)], load=load, response=resp, f_max=2500.0, duration=3.0)
    i = len(r.time_s) // 2
    assert abs(r.load_position_m[i] - x) < 1e-9
    return r.response[i]


def test_both_planes_under_a_moving_wheel_against_the_moving_load_solution(table):
    # A wheel with a constant downward 70 kN and an outward 10 kN at the head, each alone, the
    # rail under it in both planes at 3 positions of a bay (the support, a quarter, mid-bay),
    # sleeper-passing modulation included. Signs: vertical down per downward load, lateral
    # outward per outward load; the reference's vertical channel is per upward load (the same
    # number), its cross terms change sign. Tolerances: the vertical own response within 2e-4 of
    # itself (the 0.2 % of the static deflection is 2e-3; measured 8.6e-5), the lateral
    # within 4e-4 (measured 2.0e-4: the kernels with a lateral channel end their quadrature at the
    # Nyquist frequency, 5 kHz, and have no shear tail, their second branch cutting on at 13.9 kHz,
    # so the first-order truncation stays); the cross terms within 3e-3 of themselves (measured
    # 9.8e-4; they are 1.2 % and 0.2 % of the own ones).
    assert table.info["kinds"] == ["vertical", "lateral"] and (table.pair_class >= 0).all()
    s = table.dx * (np.arange(2 * table.M) + 1)          # the wheel at the end of each step
    ks = table.M + np.array([0, table.M // 4, table.M // 2])
    for F in (np.array([FZ, 0.0]), np.array([0.0, FY])):
        conv = ExpTailConvolution(table, F)
        u = np.array([conv.step(F) for _ in range(ks.max() + 1)])
        for k in ks:
            if F[0]:
                own, cross = _passing(s[k], "force", "w", FZ), -_passing(s[k], "force", "lateral", FZ)
                e_own, e_cross = u[k, 0] / own - 1, u[k, 1] / cross - 1
            else:
                own, cross = _passing(s[k], "lateral", "lateral", FY), -_passing(s[k], "lateral", "w", FY)
                e_own, e_cross = u[k, 1] / own - 1, u[k, 0] / cross - 1
            print(F, k, f"own {e_own:+.1e}  cross {e_cross:+.1e}  (cross/own {abs(cross / own):.1e})")
            assert abs(e_own) < (2e-4 if F[0] else 4e-4) and abs(e_cross) < 3e-3
    assert table.info["memory_tail_rel"] < 1e-4


def test_heights_zero_vertical_kernels_are_the_out_of_plane_ones():
    # With the section heights at 0 the out-of-plane states split off the 3D field exactly
    # (docs/physics-lateral.md §4), so the vertical channel's kernels from the 3D Bloch waves
    # must be those of the out-of-plane model. The 3D eigenvectors lose digits at the vertical
    # shear cut-on (4.9 kHz, where a Bloch pair merges; docs/physics-lateral.md §6), so: to 2e-9
    # of the peak kernel with the quadrature to 2 kHz (measured 6e-10), 5e-6 with the default to
    # 5 kHz at 2e-4 s (measured 1.3e-6; 2e-7 to 4 kHz). Two wheels, one eccentric.
    for f_max, tol in ((2000.0, 2e-9), (None, 5e-6)):
        kw = dict(tol=1e-3, memory_s=0.05, n_xi=8, offsets=[0.0, 0.01], f_max=f_max)
        a = compute_greens(TRACK, V, [0.1, -2.1], 2e-4, **kw)
        b = compute_greens(TRACK, V, [0.1, -2.1], 2e-4, track3d=TRACK3D.uncoupled(), **kw)
        assert np.array_equal(a.pair_class, b.pair_class) and a.K.shape == b.K.shape
        err = np.abs(a.K - b.K).max() / np.abs(a.K).max()
        print(f"3D heights 0 against out of plane, f_max {a.info['f_max_Hz']:.0f} Hz: {err:.1e}")
        assert err < tol


def test_channels_are_checked():
    from curvedrail import ParameterError

    with pytest.raises(ParameterError, match="kinds"):
        compute_greens(TRACK, V, [0.0], 1e-4, kinds=["lateral"])
    with pytest.raises(ParameterError, match="kinds"):
        compute_greens(TRACK, V, [0.0], 1e-4, track3d=TRACK3D, kinds=["sideways"])
    with pytest.raises(ParameterError, match="track3d.track"):
        compute_greens(metro_3d().track, V, [0.0], 1e-4, track3d=TRACK3D)
