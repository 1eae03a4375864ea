"""Quasi-static curving (curvedrail.vehicle.curving) and the case keys that feed the rail FMU's lateral
forces (railcosim.fmus.build.curving_forces, [track] cant_m, rail_distance_m, [fmu] lateral).

References: EN 13803's practical form of the cant deficiency for standard gauge, h_d = 11.8 V²/R − h_t
(V in km/h, R in m, h in mm; 11.8 is 1500 / (3.6² 9.81) = 11.797 rounded, so it agrees to 3e-4);
the balance cant, at which a_nc and the lateral forces vanish; the issue's figure for the metro case
(400 m, 50 km/h, no cant: about 0.48 m/s²)."""
import math

import numpy as np
import pytest

from curvedrail import ParameterError
from curvedrail.vehicle.curving import cant_deficiency, non_compensated_acceleration, quasi_static_lateral_forces


@pytest.mark.parametrize("V_kmh,R,h_mm", [(50.0, 400.0, 0.0), (80.0, 600.0, 60.0), (120.0, 1200.0, 150.0),
                                          (40.0, -300.0, 0.0)])
def test_cant_deficiency_against_en_13803(V_kmh, R, h_mm):
    h_d = cant_deficiency(V_kmh / 3.6, R, h_mm / 1e3) * 1e3
    en = 11.8 * V_kmh**2 / R - h_mm
    assert abs(h_d - en) <= 3e-4 * abs(11.8 * V_kmh**2 / R) + 1e-9


def test_balance_cant_and_the_metro_figure():
    V, R, s = 50 / 3.6, 400.0, 1.5
    a = non_compensated_acceleration(V, R)
    assert abs(a - 0.482) < 1e-3                     # the "about 0.48 m/s²"
    h_eq = s * V**2 / (9.81 * R)                      # the balance cant
    assert abs(non_compensated_acceleration(V, R, h_eq, s)) < 1e-12
    Y = quasi_static_lateral_forces([70e3, 65e3], V, R, h_eq, s)
    assert np.abs(Y).max() < 1e-8
    Y = quasi_static_lateral_forces([70e3, 65e3], V, R)
    assert np.allclose(Y / np.array([70e3, 65e3]), a / 9.81, rtol=1e-12) and Y[0] > 0      # outward
    assert non_compensated_acceleration(V, math.inf, 0.1) < 0                            # cant on straight track


def test_bad_curving_input_is_named():
    with pytest.raises(ParameterError, match=r"track\.rail_distance = "):
        non_compensated_acceleration(10.0, 400.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match=r"track\.cant = "):
        non_compensated_acceleration(10.0, 400.0, float("nan"))


def test_case_keys_of_the_lateral_build():
    from railcosim.fmus import build
    from railcosim import cases

    case = cases.load_case("metro_r400")
    case["track"]["cant_m"] = 0.05
    case.setdefault("fmu", {})["lateral"] = True
    cases.check_keys(case)
    build.check_fmu_inputs(case)
    Y, a, h_d = build.curving_forces(case, [70e3])
    assert abs(h_d - (11.8 * 50**2 / 400 - 50) / 1e3) < 1e-4 and Y[0] > 0
    case["track"]["cant_m"] = 1.0
    with pytest.raises(ParameterError, match=r"\[track\] cant_m"):
        cases.check_keys(case)
        cases.check_limits(case, ("track",))
    case["track"]["cant_m"] = 0.0
    case["fmu"]["lateral"] = "yes"
    with pytest.raises(ParameterError, match="lateral"):
        cases.check_keys(case)
    case["fmu"]["lateral"] = True
    case.setdefault("coupling", {})["form"] = "contact"
    with pytest.raises(ParameterError, match="contact"):
        build.check_fmu_inputs(case)
