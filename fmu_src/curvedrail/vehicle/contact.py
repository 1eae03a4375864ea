"""Non-linear Hertz wheel/rail contact after Zhai.

Contact law (Zhai, *Vehicle-Track Coupled Dynamics*; docs/physics.md)::

    F = (delta / G) ** 1.5   for delta > 0,   F = 0 otherwise,

with ``delta`` the contact compression (m), ``F`` the normal contact force (N, positive when
the wheel presses the rail down) and the contact constant ``G`` (m/N^(2/3))::

    G = 4.57e-8 * R_w ** -0.149    conical (new) tread
    G = 3.86e-8 * R_w ** -0.115    worn tread

``R_w`` is the wheel rolling radius in m. Every function takes numpy arrays (one value per
wheel) or scalars and is vectorised.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import ParameterError, positive

#: Zhai's contact-constant coefficients (coefficient in m/N^(2/3), exponent of R_w in m).
TREAD_COEFFICIENTS = {"conical": (4.57e-8, -0.149), "worn": (3.86e-8, -0.115)}


def contact_constant(wheel_radius_m, tread: str = "conical"):
    """Hertz contact constant G (m/N^(2/3)) of Zhai for wheel radius ``wheel_radius_m`` (m)."""
    if tread not in TREAD_COEFFICIENTS:
        raise ParameterError(
            f"tread = {tread!r} is invalid: must be one of {sorted(TREAD_COEFFICIENTS)}")
    r = np.asarray(wheel_radius_m, dtype=float)
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ParameterError(f"wheel_radius_m = {wheel_radius_m!r} is invalid: must be > 0 (finite)")
    a, b = TREAD_COEFFICIENTS[tread]
    return a * r ** b


def hertz_force(delta_m, G):
    """Contact force F = (max(delta, 0)/G)^(3/2) (N) for compression ``delta_m`` (m)."""
    d = np.maximum(np.asarray(delta_m, dtype=float), 0.0) / G
    return d * np.sqrt(d)


def hertz_compression(force_N, G):
    """Inverse law: compression delta = G F^(2/3) (m) for a force F >= 0 (N)."""
    f = np.asarray(force_N, dtype=float)
    if np.any(f < 0):
        raise ValueError("hertz_compression needs force_N >= 0 (a contact cannot pull)")
    return G * np.cbrt(f) ** 2


def hertz_stiffness(force_N, G):
    """Linearised stiffness dF/d(delta) = 1.5 F^(1/3) / G (N/m) at the load ``force_N`` (N)."""
    f = np.asarray(force_N, dtype=float)
    if np.any(f < 0):
        raise ValueError("hertz_stiffness needs force_N >= 0")
    return 1.5 * np.cbrt(f) / G


@dataclass(frozen=True)
class HertzContact:
    """Zhai's Hertz contact of one wheel: wheel radius (m) and tread type ('conical'/'worn')."""

    wheel_radius_m: float = 0.42
    tread: str = "conical"

    def __post_init__(self):
        object.__setattr__(self, "wheel_radius_m", positive("wheel_radius_m", self.wheel_radius_m))
        contact_constant(self.wheel_radius_m, self.tread)  # validates the tread name

    @property
    def G(self) -> float:
        """Contact constant G (m/N^(2/3))."""
        return float(contact_constant(self.wheel_radius_m, self.tread))

    def force(self, delta_m):
        """Contact force (N) for compression ``delta_m`` (m); zero when delta <= 0."""
        return hertz_force(delta_m, self.G)

    def compression(self, force_N):
        """Compression (m) that carries ``force_N`` (N)."""
        return hertz_compression(force_N, self.G)

    def stiffness(self, force_N):
        """Linearised stiffness (N/m) at the static load ``force_N`` (N)."""
        return hertz_stiffness(force_N, self.G)
