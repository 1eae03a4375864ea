"""Hertz contact (Zhai): closed forms, round trips, linearised stiffness, bad parameters."""
import math

import numpy as np
import pytest

from curvedrail._validate import ParameterError
from curvedrail.vehicle.contact import (HertzContact, contact_constant, hertz_compression, hertz_force,
                                hertz_stiffness)

R_W = 0.42  # m, 840 mm wheel


def test_contact_constant_hand_value():
    # Hand evaluation of 4.57e-8 * 0.42^-0.149 through logarithms; rounding only (1e-12).
    G_hand = 4.57e-8 * math.exp(-0.149 * math.log(0.42))
    assert contact_constant(R_W) == pytest.approx(G_hand, rel=1e-12)
    assert contact_constant(R_W, "worn") == pytest.approx(3.86e-8 * math.exp(-0.115 * math.log(0.42)), rel=1e-12)


def test_round_trips_and_no_tension():
    G = contact_constant(R_W)
    F = np.array([0.0, 1e3, 7e4, 3e5])
    # F -> delta -> F and delta -> F -> delta are exact up to float rounding (1e-12).
    assert hertz_force(hertz_compression(F, G), G) == pytest.approx(F, rel=1e-12, abs=1e-9)
    d = np.array([1e-6, 5e-5, 2e-4])
    assert hertz_compression(hertz_force(d, G), G) == pytest.approx(d, rel=1e-12)
    # no force without compression (loss of contact), never a tensile force
    assert np.all(hertz_force(np.array([-1e-4, -1e-9, 0.0]), G) == 0.0)


def test_three_halves_power_law():
    # F(2 delta)/F(delta) = 2^1.5 exactly for a Hertz law (float rounding tolerance).
    G = contact_constant(R_W)
    assert hertz_force(2e-4, G) / hertz_force(1e-4, G) == pytest.approx(2 ** 1.5, rel=1e-12)


def test_linearised_stiffness_at_70kN():
    c = HertzContact(R_W)
    k = c.stiffness(70e3)
    # second method: central finite difference of the force law at the static compression;
    # step 1e-9 m on 8.8e-5 m gives a truncation error ~ (h/delta)^2 ~ 1e-10, rounding ~1e-7.
    d0 = c.compression(70e3)
    k_fd = (c.force(d0 + 1e-9) - c.force(d0 - 1e-9)) / 2e-9
    assert k == pytest.approx(k_fd, rel=1e-6)
    # "about 1.2e9 N/m for 70 kN": 1.19e9 from the closed form 1.5 F^(1/3)/G.
    assert 1.15e9 < k < 1.25e9
    assert hertz_stiffness(0.0, c.G) == 0.0


def test_static_compression_hand_value():
    # delta = G F^(2/3): 5.2006e-8 * 70000^(2/3) = 88.3 um (hand calculation).
    assert HertzContact(R_W).compression(70e3) == pytest.approx(5.2006e-8 * 70000 ** (2 / 3), rel=1e-4)
    assert HertzContact(R_W).compression(70e3) == pytest.approx(88.3e-6, rel=1e-3)


@pytest.mark.parametrize("kw,name", [({"wheel_radius_m": -0.42}, "wheel_radius_m"),
                                     ({"wheel_radius_m": float("nan")}, "wheel_radius_m"),
                                     ({"tread": "flat"}, "tread")])
def test_bad_parameters_name_the_parameter(kw, name):
    with pytest.raises(ParameterError, match=name):
        HertzContact(**kw)
