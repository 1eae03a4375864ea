"""The cars of the vertical half-vehicle model: a train of N cars on ONE rail, with Hertz contact.

Per car (Zhai's 10-DOF vertical model, cars not coupled): carbody bounce z_c and pitch th_c, two
bogies (z_b, th_b), four wheelsets (z_w); primary and secondary suspensions are linear springs
with viscous dampers in parallel, per axle box and per bogie side (the reading of the paper's
Table 1 and the payload that brings the axle load to 140 kN: docs/physics.md, the vehicle).

Conventions: displacements absolute, from the configuration with every spring unstretched and
every wheel just touching an undeflected smooth rail; vertical positive DOWN; x forward (+s),
pitch positive nose DOWN (a body point at x moves down by z + x th); contact compression
delta_i = z_w,i - u_i + r_i (r: combined roughness, positive = bump), force F_i = Hertz(delta_i)
>= 0 pressing the rail down. Wheels are numbered 1..N from the front; car length 19 m (the car
pitch), bogie centres 12.6 m apart, wheelbase 2.2 m.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .._validate import ParameterError, nonnegative, positive
from .contact import HertzContact, hertz_force, hertz_stiffness
from ..errors import ConvergenceError



GRAVITY = 9.81  # m/s^2, the value used for the 140 kN axle load of the preset

#: Degrees of freedom of one car, in order: carbody bounce & pitch, bogie 1 (front)
#: bounce & pitch, bogie 2 (rear) bounce & pitch, wheelsets 1..4 (front to rear) bounce.
CAR_DOFS = ("z_c", "th_c", "z_b1", "th_b1", "z_b2", "th_b2", "z_w1", "z_w2", "z_w3", "z_w4")
NDOF_CAR = len(CAR_DOFS)


@dataclass(frozen=True)
class CarParams:
    """Parameters of one car (SI).  Masses/inertias are FULL-car values (halved per rail);
    stiffness/damping are per bogie side (secondary) and per axle box (primary)."""

    carbody_mass_kg: float = 35.0e3
    carbody_pitch_inertia_kgm2: float = 1700.0e3
    payload_mass_kg: float = 0.0
    payload_pitch_inertia_kgm2: float = 0.0
    car_length_m: float = 19.0
    bogie_mass_kg: float = 4.6e3
    bogie_pitch_inertia_kgm2: float = 9.62e3
    secondary_stiffness_N_m: float = 2080.0e3
    secondary_damping_Ns_m: float = 240.0e3
    wheelbase_m: float = 2.2
    bogie_centre_distance_m: float = 12.6
    wheelset_mass_kg: float = 1.42e3
    primary_stiffness_N_m: float = 2450.0e3
    primary_damping_Ns_m: float = 24.0e3
    wheel_radius_m: float = 0.42
    kind: str = "T"

    def __post_init__(self):
        pos = ("carbody_mass_kg", "carbody_pitch_inertia_kgm2", "car_length_m",
               "bogie_mass_kg", "bogie_pitch_inertia_kgm2", "secondary_stiffness_N_m",
               "wheelbase_m", "bogie_centre_distance_m", "wheelset_mass_kg",
               "primary_stiffness_N_m", "wheel_radius_m")
        nonneg = ("payload_mass_kg", "payload_pitch_inertia_kgm2", "secondary_damping_Ns_m",
                  "primary_damping_Ns_m")
        for n in pos:
            object.__setattr__(self, n, positive(n, getattr(self, n)))
        for n in nonneg:
            object.__setattr__(self, n, nonnegative(n, getattr(self, n)))
        if not self.wheelbase_m < self.bogie_centre_distance_m:
            raise ParameterError(
                f"wheelbase_m = {self.wheelbase_m!r} is invalid: must be < "
                f"bogie_centre_distance_m = {self.bogie_centre_distance_m!r}")
        if not self.bogie_centre_distance_m + self.wheelbase_m <= self.car_length_m:
            raise ParameterError(
                f"bogie_centre_distance_m = {self.bogie_centre_distance_m!r} is invalid: must be "
                f"<= car_length_m - wheelbase_m = {self.car_length_m - self.wheelbase_m!r}")
        if not isinstance(self.kind, str):
            raise ParameterError(f"kind = {self.kind!r} is invalid: must be a string such as 'T' or 'M'")

    @property
    def unladen_mass_kg(self) -> float:
        """Mass of the car without payload (kg): carbody + 2 bogies + 4 wheelsets."""
        return self.carbody_mass_kg + 2 * self.bogie_mass_kg + 4 * self.wheelset_mass_kg

    @property
    def total_mass_kg(self) -> float:
        """Total mass of the car including payload (kg)."""
        return self.unladen_mass_kg + self.payload_mass_kg

    def axle_load_N(self, g: float = GRAVITY) -> float:
        """Static axle load (N) = total mass * g / 4."""
        return self.total_mass_kg * g / 4.0

    def wheel_x_m(self) -> np.ndarray:
        """Longitudinal wheel coordinates x (m) about the car centre, front first."""
        b, a = self.bogie_centre_distance_m / 2, self.wheelbase_m / 2
        return np.array([b + a, b - a, -b + a, -b - a])


def payload_for_axle_load(car: CarParams, axle_load_N: float, g: float = GRAVITY) -> float:
    """Payload mass (kg) that brings ``car`` to the static axle load ``axle_load_N`` (N)."""
    m = 4.0 * positive("axle_load_N", axle_load_N) / positive("g", g) - car.unladen_mass_kg
    if m < 0:
        raise ParameterError(f"axle_load_N = {axle_load_N!r} is invalid: must be >= "
                             f"{car.unladen_mass_kg * g / 4:.6g} (the unladen axle load)")
    return m


def metro_car(kind: str = "T", axle_load_N: float = 140e3, g: float = GRAVITY) -> CarParams:
    """Metro car of the reference paper (Table 1) loaded to ``axle_load_N`` by a payload
    spread uniformly over the car length (pitch inertia m L^2/12)."""
    base = CarParams(kind=kind)
    m = payload_for_axle_load(base, axle_load_N, g)
    return CarParams(kind=kind, payload_mass_kg=m,
                     payload_pitch_inertia_kgm2=m * base.car_length_m ** 2 / 12.0)


@dataclass(frozen=True)
class TrainParams:
    """A train: tuple of cars (front first), gravity (m/s^2) and the Hertz tread type."""

    cars: tuple = field(default_factory=lambda: tuple(metro_car(k) for k in "TMTMMT"))
    gravity_m_s2: float = GRAVITY
    tread: str = "conical"

    def __post_init__(self):
        cars = tuple(self.cars)
        if len(cars) == 0:
            raise ParameterError("cars = () is invalid: must hold at least one CarParams")
        for i, c in enumerate(cars):
            if not isinstance(c, CarParams):
                raise ParameterError(f"cars[{i}] = {c!r} is invalid: must be a CarParams")
        object.__setattr__(self, "cars", cars)
        object.__setattr__(self, "gravity_m_s2", positive("gravity_m_s2", self.gravity_m_s2))
        HertzContact(0.42, self.tread)  # validates the tread name

    @property
    def n_wheels(self) -> int:
        """Number of wheels on the rail (4 per car)."""
        return 4 * len(self.cars)


def metro_train(kinds: str = "TMTMMT", axle_load_N: float = 140e3) -> TrainParams:
    """The 6-car metro train of the reference paper (T-M-T-M-M-T, 140 kN axle load)."""
    return TrainParams(cars=tuple(metro_car(k, axle_load_N) for k in kinds))


def _car_matrices(car: CarParams, g: float):
    """Per-rail mass vector, damping, stiffness matrices and gravity load of one car."""
    mc = (car.carbody_mass_kg + car.payload_mass_kg) / 2
    jc = (car.carbody_pitch_inertia_kgm2 + car.payload_pitch_inertia_kgm2) / 2
    mb, jb, mw = car.bogie_mass_kg / 2, car.bogie_pitch_inertia_kgm2 / 2, car.wheelset_mass_kg / 2
    m = np.array([mc, jc, mb, jb, mb, jb, mw, mw, mw, mw])
    K = np.zeros((NDOF_CAR, NDOF_CAR))
    C = np.zeros((NDOF_CAR, NDOF_CAR))
    xb = car.bogie_centre_distance_m / 2
    a = car.wheelbase_m / 2
    for j, x_j in enumerate((xb, -xb)):          # secondary: e = z_b - (z_c + x th_c)
        v = np.zeros(NDOF_CAR)
        v[0], v[1], v[2 + 2 * j] = -1.0, -x_j, 1.0
        K += car.secondary_stiffness_N_m * np.outer(v, v)
        C += car.secondary_damping_Ns_m * np.outer(v, v)
        for w, d in enumerate((a, -a)):          # primary: e = z_w - (z_b + d th_b)
            v = np.zeros(NDOF_CAR)
            v[2 + 2 * j], v[3 + 2 * j], v[6 + 2 * j + w] = -1.0, -d, 1.0
            K += car.primary_stiffness_N_m * np.outer(v, v)
            C += car.primary_damping_Ns_m * np.outer(v, v)
    f = m * g
    f[[1, 3, 5]] = 0.0                           # no gravity moment on pitch DOFs
    return m, C, K, f


class VehicleModel:
    """Assembled linear vehicle model M q'' + C q' + K q = f_g - B F of a train on one rail.

    Attributes: ``mass`` (diagonal of M, kg or kg m^2), ``C`` (N s/m), ``K`` (N/m), ``f_gravity``
    (N), ``wheel_dofs`` (DOF index of wheel i, front first), ``G`` (Hertz constant per wheel),
    ``wheel_offsets_m`` (distance of wheel i behind the front wheel, m), ``dof_names``.
    """

    def __init__(self, train: TrainParams | None = None):
        self.train = train if train is not None else metro_train()
        cars = self.train.cars
        n = NDOF_CAR * len(cars)
        self.ndof = n
        self.mass = np.zeros(n)
        self.C = np.zeros((n, n))
        self.K = np.zeros((n, n))
        self.f_gravity = np.zeros(n)
        names, offsets, G = [], [], []
        start = 0.0                               # distance of car k's front behind the train front
        for k, car in enumerate(cars):
            m, C, K, f = _car_matrices(car, self.train.gravity_m_s2)
            s = slice(NDOF_CAR * k, NDOF_CAR * (k + 1))
            self.mass[s], self.C[s, s], self.K[s, s], self.f_gravity[s] = m, C, K, f
            names += [f"car{k + 1}.{d}" for d in CAR_DOFS]
            offsets += list(start + car.car_length_m / 2 - car.wheel_x_m())
            G += [HertzContact(car.wheel_radius_m, self.train.tread).G] * 4
            start += car.car_length_m
        self.dof_names = tuple(names)
        self.wheel_dofs = np.concatenate([NDOF_CAR * k + np.arange(6, 10) for k in range(len(cars))])
        offsets = np.array(offsets)
        self.wheel_offsets_m = offsets - offsets[0]
        self.G = np.array(G)
        self.n_wheels = len(self.wheel_dofs)
        self.carbody_dofs = np.concatenate([NDOF_CAR * k + np.array([0, 1]) for k in range(len(cars))])
        self.bogie_dofs = np.concatenate([NDOF_CAR * k + np.arange(2, 6) for k in range(len(cars))])

    @property
    def M(self) -> np.ndarray:
        """Dense (diagonal) mass matrix."""
        return np.diag(self.mass)

    def wheel_positions(self, s_front_m: float) -> np.ndarray:
        """Arc length (m) of each wheel, front first, when the front wheel is at ``s_front_m``."""
        return float(s_front_m) - self.wheel_offsets_m

    def static_wheel_loads(self) -> np.ndarray:
        """Static wheel loads (N) from statics alone (each car is statically determinate)."""
        out = []
        g = self.train.gravity_m_s2
        for car in self.train.cars:
            mc = (car.carbody_mass_kg + car.payload_mass_kg) / 2
            w = (mc / 4 + car.bogie_mass_kg / 4 + car.wheelset_mass_kg / 2) * g
            out += [w] * 4
        return np.array(out)

    def static_equilibrium(self, u_rail_m=0.0, roughness_m=0.0, tol=1e-14, maxiter=60):
        """Static displacements q (m, rad) with Hertz contact on a rail deflected by
        ``u_rail_m`` (per wheel, positive down) with roughness ``roughness_m``.
        Returns (q, F): displacements and contact forces (N)."""
        return static_equilibrium(self.K, self.f_gravity, self.wheel_dofs, self.G,
                                  u_rail_m, roughness_m, tol, maxiter)

    def rigid_track_frequencies(self):
        """Undamped natural frequencies (Hz) with wheelsets held fixed, sorted ascending,
        and the mode shapes (columns, non-wheel DOFs only)."""
        keep = np.setdiff1d(np.arange(self.ndof), self.wheel_dofs)
        Kr = self.K[np.ix_(keep, keep)]
        w2, V = scipy.linalg.eigh(Kr, np.diag(self.mass[keep]))
        return np.sqrt(np.abs(w2)) / (2 * np.pi), V, keep


def static_equilibrium(K, f, wheel_dofs, G, u_rail_m=0.0, roughness_m=0.0, tol=1e-14, maxiter=60):
    """Solve K q + B F(B^T q - u + r) = f for q (Newton); B selects ``wheel_dofs``.
    Returns (q, F).  ``tol`` is on the compression update (m)."""
    nw = len(wheel_dofs)
    e = np.broadcast_to(-np.asarray(u_rail_m, float) + np.asarray(roughness_m, float), (nw,)).copy()
    G = np.broadcast_to(np.asarray(G, float), (nw,))
    # first guess: linear contact at the load shared equally by the wheels
    F_guess = max(f.sum() / nw, 1.0)
    k = hertz_stiffness(F_guess, G) / 1.5          # secant stiffness F/delta = k_tangent/1.5
    q = None
    for it in range(maxiter):
        J = K.copy()
        J[wheel_dofs, wheel_dofs] += k
        if q is None:                              # secant solve: F ~ k delta
            rhs = f.copy()
            rhs[wheel_dofs] -= k * e
            q = np.linalg.solve(J, rhs)
            continue
        delta = q[wheel_dofs] + e
        F = hertz_force(delta, G)
        R = K @ q - f
        R[wheel_dofs] += F
        kt = 1.5 * np.sqrt(np.maximum(delta, 0.0)) / G ** 1.5
        J = K.copy()
        J[wheel_dofs, wheel_dofs] += np.maximum(kt, 1e-3 * k)
        dq = np.linalg.solve(J, -R)
        # keep every wheel in contact during the iteration (damped step)
        d_new = delta + dq[wheel_dofs]
        lam = 1.0
        if np.any(d_new <= 0):
            lam = 0.9 * np.min(np.where(d_new <= 0, delta / (delta - d_new), 1.0))
        q = q + lam * dq
        if np.max(np.abs(lam * dq[wheel_dofs])) < tol and lam == 1.0:
            break
    else:
        raise ConvergenceError("static_equilibrium did not converge")
    F = hertz_force(q[wheel_dofs] + e, G)
    return q, F


