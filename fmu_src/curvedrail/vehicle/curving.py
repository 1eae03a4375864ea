"""Quasi-static curving: the non-compensated lateral acceleration and the wheels' lateral forces.

In a curve of radius R with cant h_t (the height of the outer rail over the inner one) between
contact points s apart (1.5 m for standard gauge), a vehicle at speed V feels, in the track plane
and for small cant angles, the non-compensated lateral acceleration

    a_nc = V²/R − g h_t / s,

and the cant deficiency is h_d = s V²/(g R) − h_t (with s = 1.5 m, V in km/h and h in mm the
familiar h_d = 11.8 V²/R − h_t, EN 13803). The model here, the simplest quasi-static one: every
wheel pushes the rail outward (positive a_nc) with its share of the vehicle's non-compensated
centrifugal force, in proportion to its static load Q_i,

    Y_i = Q_i a_nc / g

(the quasi-static lateral force of, e.g., Esveld, Modern Railway Track, 2nd ed. 2001, ch. 2). It
leaves out what curving adds on top: the creep forces of the wheelsets' yaw and the flange
contact, which put the largest guiding force on the leading outer wheel; a vehicle model with
lateral dynamics brings those through the rail FMU's Fy[i].
"""
from __future__ import annotations

import math

import numpy as np

from .. import _validate as v
from ..params import RAIL_DISTANCE_M

G = 9.81


def non_compensated_acceleration(speed: float, radius: float, cant: float = 0.0, rail_distance: float = RAIL_DISTANCE_M,
                                 gravity: float = G) -> float:
    """a_nc (m/s²) = V²/R − g h_t/s: speed (m/s), radius (m, signed: negative bends the other way;
    inf for straight track), cant h_t (m), rail_distance s (m, between the contact points),
    gravity g (m/s²)."""
    V = v.nonnegative("speed_m_per_s", speed)
    s = v.positive("track.rail_distance", rail_distance)
    h = v.finite("track.cant", cant)
    R = float(radius)
    curv = 0.0 if math.isinf(R) else 1.0 / R
    return V * V * curv - gravity * h / s


def cant_deficiency(speed: float, radius: float, cant: float = 0.0, rail_distance: float = RAIL_DISTANCE_M) -> float:
    """h_d (m) = s V²/(g R) − h_t: the cant that would make a_nc zero, minus the cant there is."""
    return non_compensated_acceleration(speed, radius, cant, rail_distance) * rail_distance / G


def quasi_static_lateral_forces(static_loads, speed: float, radius: float, cant: float = 0.0,
                                rail_distance: float = RAIL_DISTANCE_M, gravity: float = G) -> np.ndarray:
    """Y_i = Q_i a_nc / g (N, positive towards the outside of the curve) for the static wheel
    loads Q_i (N)."""
    Q = np.asarray(static_loads, dtype=float)
    return Q * non_compensated_acceleration(speed, radius, cant, rail_distance, gravity) / gravity
