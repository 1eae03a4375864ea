"""Parameters of the rail in three dimensions: section heights, lateral and longitudinal supports.

See docs/physics-lateral.md. Heights z are measured upward from the shear centre (SC); lateral
displacements are positive away from the centre of curvature (outward), the twist phi positive
when it moves the head outward, so a point at height z moves outward by v + z phi.

- :class:`LateralSection`: lateral shear coefficient, head and foot heights, centroid offset.
- :class:`LateralSupport`: per fastener, a lateral element at the rail foot, a longitudinal
  element at the foot and (double-layer supports) a lateral sleeper/ballast element.
- :class:`Track3D`: a :class:`~curvedrail.params.Track` with both.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .. import _validate as v
from ..params import DoubleLayer, Hysteretic, Kelvin, Track, Zener, ballasted_double_layer, metro_direct_fixation


@dataclass(frozen=True)
class LateralSection:
    """In-plane data of a rail section about its shear centre (SC), SI units.

    shear_coef: lateral shear coefficient (k_y GA is the lateral shear stiffness); z_head: height
    of the top of the head above the SC (where lateral wheel forces act, m); z_foot: height of the
    rail base (where the fastener holds the rail; negative, below the SC); e_c: height of the
    centroid (= mass centre) above the SC. CHN60 defaults (docs/physics.md): 0.5, 0.134, −0.042, 0.039.
    """

    shear_coef: float = 0.5
    z_head: float = 0.134
    z_foot: float = -0.042
    e_c: float = 0.039

    def __post_init__(self):
        s = object.__setattr__
        s(self, "shear_coef", v.in_range("rail.lateral_shear_coef", self.shear_coef, 0.0, 1.0, lo_open=True))
        s(self, "z_head", v.finite("rail.head_height", self.z_head))
        s(self, "z_foot", v.finite("rail.foot_height", self.z_foot))
        s(self, "e_c", v.finite("rail.centroid_height", self.e_c))

    def uncoupled(self) -> "LateralSection":
        """The same section with every height 0: loads, fasteners and mass centre at the SC, so
        that in-plane and out-of-plane motions decouple (the doubly-symmetric idealisation)."""
        return replace(self, z_head=0.0, z_foot=0.0, e_c=0.0)


Element = Kelvin | Zener | Hysteretic


@dataclass(frozen=True)
class LateralSupport:
    """Per-fastener lateral and longitudinal restraint of the rail foot.

    lateral: element between the rail foot and the slab (direct fixation) or the sleeper
    (double layer), N/m; longitudinal: element on the axial displacement of the foot, N/m (to
    ground in both kinds); ballast: lateral sleeper/ballast element per rail seat (double layer
    only; the sleeper mass is that of the vertical support).
    """

    lateral: Element
    longitudinal: Element
    ballast: Element | None = None

    def lateral_stiffness(self, omega, vertical_support=None):
        """Complex lateral stiffness at the foot per fastener, N/m: the pad, or for a double-layer
        vertical support k_p (k_b − M_s ω²)/(k_p + k_b − M_s ω²) with its sleeper mass."""
        kp = self.lateral.stiffness(omega)
        if isinstance(vertical_support, DoubleLayer):
            if self.ballast is None:
                raise v.ParameterError("support.lateral_ballast = None is invalid for a double-layer support: "
                                       "must be a lateral sleeper/ballast element")
            w = np.asarray(omega, dtype=float)
            kb = self.ballast.stiffness(w) - vertical_support.sleeper_mass * w**2
            return kp * kb / (kp + kb)
        return kp

    def longitudinal_stiffness(self, omega):
        """Complex longitudinal stiffness at the foot per fastener, N/m."""
        return self.longitudinal.stiffness(omega)

    @property
    def causal(self) -> bool:
        return all(e.causal for e in (self.lateral, self.longitudinal, self.ballast) if e is not None)


#: Metro direct fixation (issue 18): lateral 10 MN/m + 0.05 MN·s/m, longitudinal 20 MN/m.
METRO_LATERAL = LateralSupport(Kelvin(10e6, 0.05e6, "lateral"), Kelvin(20e6, 0.0, "longitudinal"))

#: Ballasted track: lateral pad 50 MN/m + 15 kN·s/m, longitudinal 20 MN/m, lateral ballast
#: 30 MN/m + 40 kN·s/m per rail seat (assumed values of the usual order, not from the paper).
BALLASTED_LATERAL = LateralSupport(Kelvin(50e6, 15e3, "lateral"), Kelvin(20e6, 0.0, "longitudinal"),
                                   Kelvin(30e6, 40e3, "lateral_ballast"))


@dataclass(frozen=True)
class Track3D:
    """A periodic curved track with both planes: the out-of-plane :class:`Track` plus the rail's
    in-plane data and the fasteners' lateral and longitudinal elements."""

    track: Track
    section: LateralSection = LateralSection()
    support: LateralSupport = METRO_LATERAL

    def uncoupled(self) -> "Track3D":
        """The same track with the section heights set to 0 (see :meth:`LateralSection.uncoupled`)."""
        return replace(self, section=self.section.uncoupled())

    def with_(self, **changes) -> "Track3D":
        return replace(self, **changes)


def metro_3d(radius: float = 400.0) -> Track3D:
    """The metro track of the paper (R = 400 m) with the CHN60 section heights and the issue-18
    fastener defaults."""
    return Track3D(metro_direct_fixation(radius), LateralSection(), METRO_LATERAL)


def ballasted_3d(radius: float = float("inf")) -> Track3D:
    """The ballasted double-layer preset with a lateral sleeper/ballast element."""
    return Track3D(ballasted_double_layer(radius), LateralSection(), BALLASTED_LATERAL)
