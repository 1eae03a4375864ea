"""Whole-car vertical model on BOTH rails: bounce, pitch and roll, cant and cant deficiency.

Per car (cars not coupled) 17 DOFs, ``CAR_DOFS_2S``: the 10 of
:data:`curvedrail.vehicle.CAR_DOFS` then the rolls of the carbody, the bogies and the four
wheelsets. Secondary springs at +-b_s, primary at +-b_p, contact points at +-b0, with the values
of :class:`~curvedrail.vehicle.CarParams` per bogie side and per axle box, so that each side of
this car is exactly the half vehicle of :mod:`curvedrail.vehicle`. Left and right looking
forwards, vertical positive DOWN, pitch nose DOWN, roll positive RIGHT SIDE DOWN; the inner rail
is ``inner_side`` (default left). The lateral load path through the roll centres (no lateral
DOFs), the quasi-static curving accelerations a_nc, a_n and the load transfer per side are
derived in docs/vehicle-two-sided.md (Model; Quasi-static curving and load transfer), with the
conventions in full.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validate import ParameterError, finite, nonnegative, positive
from .contact import HertzContact, hertz_force
from ..errors import ConvergenceError
from ..params import RAIL_DISTANCE_M
from .cars import CAR_DOFS, GRAVITY, NDOF_CAR, CarParams, TrainParams, metro_car

ROLL_DOFS = ("phi_c", "phi_b1", "phi_b2", "phi_w1", "phi_w2", "phi_w3", "phi_w4")
#: DOFs of one car: the one-rail model's 10 (bounce, pitch) then the 7 rolls.
CAR_DOFS_2S = CAR_DOFS + ROLL_DOFS
NDOF_CAR_2S = len(CAR_DOFS_2S)
SIDES = ("left", "right")
_RC, _RB, _RW = 10, 11, 13            # index of phi_c, phi_b1, phi_w1 in a car


@dataclass(frozen=True)
class RollParams:
    """Lateral geometry, heights and roll inertias of one car (SI). Spacings are half-spacings
    (centreline to one side); heights above the plane of the contact points (top of rail)."""

    contact_half_spacing_m: float = 0.5 * RAIL_DISTANCE_M   # b0: 2 b0 = 1.5 m, standard gauge 1435 mm
    secondary_half_spacing_m: float = 1.0         # b_s: secondary springs 2.0 m apart
    primary_half_spacing_m: float = 1.0           # b_p: primary springs (axle boxes) 2.0 m apart
    carbody_cg_height_m: float = 1.60             # empty carbody
    payload_cg_height_m: float = 2.00             # passengers: floor 1.1 m + 0.9 m
    bogie_cg_height_m: float = 0.60
    wheelset_cg_height_m: float = 0.42            # axle centre = wheel radius
    secondary_roll_centre_height_m: float = 0.90  # h_s: lateral joint carbody-bogie
    primary_roll_centre_height_m: float = 0.42    # h_p: lateral joint bogie-wheelset (axle box)
    carbody_roll_inertia_kgm2: float = 44.0e3     # about its own centre of gravity
    payload_roll_inertia_kgm2: float = 0.0        # about its own centre of gravity
    bogie_roll_inertia_kgm2: float = 2.0e3
    wheelset_roll_inertia_kgm2: float = 700.0

    def __post_init__(self):
        for n in ("contact_half_spacing_m", "secondary_half_spacing_m", "primary_half_spacing_m",
                  "carbody_roll_inertia_kgm2", "bogie_roll_inertia_kgm2", "wheelset_roll_inertia_kgm2"):
            object.__setattr__(self, n, positive(n, getattr(self, n)))
        for n in ("carbody_cg_height_m", "payload_cg_height_m", "bogie_cg_height_m", "wheelset_cg_height_m",
                  "secondary_roll_centre_height_m", "primary_roll_centre_height_m", "payload_roll_inertia_kgm2"):
            object.__setattr__(self, n, nonnegative(n, getattr(self, n)))


def metro_roll(car: CarParams | None = None) -> RollParams:
    """Roll data of the metro car: the :class:`RollParams` defaults (estimates and design values,
    see docs/vehicle-two-sided.md) with the payload of ``car`` as a layer 2.8 m wide (roll
    inertia m w^2/12)."""
    car = car if car is not None else metro_car("T")
    return RollParams(payload_roll_inertia_kgm2=car.payload_mass_kg * 2.8 ** 2 / 12.0)


@dataclass(frozen=True)
class Curve:
    """Quasi-static curving: radius (m, inf = straight), speed (m/s), cant (m, over
    ``cant_width_m``; None = 2 b0), ``inner_side`` 'left' or 'right'."""

    radius_m: float = math.inf
    speed_m_s: float = 0.0
    cant_m: float = 0.0
    inner_side: str = "left"
    cant_width_m: float | None = None

    def __post_init__(self):
        if self.radius_m != math.inf:
            positive("radius_m", self.radius_m)
        nonnegative("speed_m_s", self.speed_m_s)
        finite("cant_m", self.cant_m)
        if self.inner_side not in SIDES:
            raise ParameterError(f"inner_side = {self.inner_side!r} is invalid: must be 'left' or 'right'")
        if self.cant_width_m is not None:
            positive("cant_width_m", self.cant_width_m)

    @property
    def outer_sign(self) -> float:
        """+1 if the outer rail is on the right (+y), -1 if on the left."""
        return 1.0 if self.inner_side == "left" else -1.0


def cant_angle(cant_m: float, width_m: float) -> float:
    """Cant angle theta (rad) = asin(h / w) for cant h (m, outer rail raised) over width w (m)."""
    if not abs(cant_m) < width_m:
        raise ParameterError(f"cant_m = {cant_m!r} is invalid: must be smaller than the width {width_m!r}")
    return math.asin(cant_m / width_m)


def track_plane_accelerations(radius_m: float, speed_m_s: float, cant_m: float, width_m: float,
                              g: float = GRAVITY) -> tuple[float, float]:
    """(a_nc, a_n) (m/s^2): non-compensated lateral acceleration in the track plane (positive
    towards the outer rail) and the acceleration normal to it (into the track)."""
    th = cant_angle(cant_m, width_m)
    ac = 0.0 if radius_m == math.inf else speed_m_s ** 2 / radius_m
    return ac * math.cos(th) - g * math.sin(th), g * math.cos(th) + ac * math.sin(th)


def equilibrium_cant_m(radius_m: float, speed_m_s: float, width_m: float, g: float = GRAVITY) -> float:
    """Cant (m) over ``width_m`` at which a_nc = 0: w sin(atan(V^2/(g R)))."""
    return width_m * math.sin(math.atan(speed_m_s ** 2 / (g * radius_m)))


# ---------------------------------------------------------------- one car --------------
def loaded_carbody(car: CarParams, roll: RollParams) -> tuple[float, float, float]:
    """Carbody with payload: mass (kg), centre-of-gravity height (m) and roll inertia about
    that centre (kg m^2, parallel axes)."""
    m1, m2 = car.carbody_mass_kg, car.payload_mass_kg
    h1, h2 = roll.carbody_cg_height_m, roll.payload_cg_height_m
    m = m1 + m2
    h = (m1 * h1 + m2 * h2) / m
    j = (roll.carbody_roll_inertia_kgm2 + m1 * (h1 - h) ** 2
         + roll.payload_roll_inertia_kgm2 + m2 * (h2 - h) ** 2)
    return m, h, j


def body_masses_heights(car: CarParams, roll: RollParams) -> tuple[np.ndarray, np.ndarray]:
    """Masses (kg) and centre-of-gravity heights (m) of the 7 bodies: carbody (loaded), bogies
    1-2, wheelsets 1-4."""
    mc, hc, _ = loaded_carbody(car, roll)
    m = np.array([mc] + [car.bogie_mass_kg] * 2 + [car.wheelset_mass_kg] * 4)
    h = np.array([hc] + [roll.bogie_cg_height_m] * 2 + [roll.wheelset_cg_height_m] * 4)
    return m, h


def lateral_jacobian(car: CarParams, roll: RollParams) -> np.ndarray:
    """T (7 x 7): lateral displacement (m, +y) of each body's centre of gravity per roll
    (rad) of [phi_c, phi_b1, phi_b2, phi_w1..4] through the lateral joints of the module
    docstring. Rows: carbody, bogie 1-2, wheelset 1-4."""
    _, hc, _ = loaded_carbody(car, roll)
    hs, hp = roll.secondary_roll_centre_height_m, roll.primary_roll_centre_height_m
    hb, hw = roll.bogie_cg_height_m, roll.wheelset_cg_height_m
    T = np.zeros((7, 7))
    for w in range(4):
        T[3 + w, 3 + w] = hw                          # wheelset rolls about its contact line
    for j in range(2):
        ws = [3 + 2 * j, 4 + 2 * j]
        T[1 + j, ws] = hp / 2                          # bogie joint: mean of its wheelsets at h_p
        T[1 + j, 1 + j] = hb - hp
        T[0, ws] = hp / 4                              # carbody joint: mean of the bogies at h_s
        T[0, 1 + j] = (hs - hp) / 2
    T[0, 0] = hc - hs
    return T


def _spring_rows(car: CarParams, roll: RollParams):
    """(k, c, v) of every spring: elongation e = v . q (q: the car's 17 DOFs)."""
    xb, a = car.bogie_centre_distance_m / 2, car.wheelbase_m / 2
    bs, bp = roll.secondary_half_spacing_m, roll.primary_half_spacing_m
    out = []
    for j, xj in enumerate((xb, -xb)):
        zb, tb, pb = 2 + 2 * j, 3 + 2 * j, _RB + j
        for y in (-bs, bs):                            # secondary: bogie side - carbody above it
            v = np.zeros(NDOF_CAR_2S)
            v[[zb, pb]] = 1.0, y
            v[[0, 1, _RC]] = -1.0, -xj, -y
            out.append((car.secondary_stiffness_N_m, car.secondary_damping_Ns_m, v))
        for w, d in enumerate((a, -a)):
            zw, pw = 6 + 2 * j + w, _RW + 2 * j + w
            for y in (-bp, bp):                        # primary: axle box - bogie frame above it
                v = np.zeros(NDOF_CAR_2S)
                v[[zw, pw]] = 1.0, y
                v[[zb, tb, pb]] = -1.0, -d, -y
                out.append((car.primary_stiffness_N_m, car.primary_damping_Ns_m, v))
    return out


def car_matrices_2s(car: CarParams, roll: RollParams, a_y: float, a_n: float):
    """Full-car M, C, K (17 x 17) and the constant load f (17) for lateral acceleration a_y
    (m/s^2, towards +y) and normal acceleration a_n (m/s^2) at every centre of gravity."""
    mc, _, jc = loaded_carbody(car, roll)
    mb, mw = car.bogie_mass_kg, car.wheelset_mass_kg
    jp = car.carbody_pitch_inertia_kgm2 + car.payload_pitch_inertia_kgm2
    mv = np.array([mc, jp, mb, car.bogie_pitch_inertia_kgm2, mb, car.bogie_pitch_inertia_kgm2,
                   mw, mw, mw, mw])
    m_body, _ = body_masses_heights(car, roll)
    T = lateral_jacobian(car, roll)
    Ix = np.array([jc] + [roll.bogie_roll_inertia_kgm2] * 2 + [roll.wheelset_roll_inertia_kgm2] * 4)
    M = np.zeros((NDOF_CAR_2S, NDOF_CAR_2S))
    M[:NDOF_CAR, :NDOF_CAR] = np.diag(mv)
    M[NDOF_CAR:, NDOF_CAR:] = np.diag(Ix) + T.T @ (m_body[:, None] * T)
    K = np.zeros_like(M)
    C = np.zeros_like(M)
    for k, c, v in _spring_rows(car, roll):
        K += k * np.outer(v, v)
        C += c * np.outer(v, v)
    K[NDOF_CAR:, NDOF_CAR:] -= a_n * np.diag(T.T @ m_body)
    f = np.zeros(NDOF_CAR_2S)
    f[[0, 2, 4, 6, 7, 8, 9]] = mv[[0, 2, 4, 6, 7, 8, 9]] * a_n
    f[NDOF_CAR:] = a_y * (T.T @ m_body)
    return M, C, K, f


# ---------------------------------------------------------------- the train ------------
class TwoSidedVehicleModel:
    """Assembled M q'' + C q' + K q = f - B [F_left; F_right] of a train on two rails.

    ``train``: :class:`~curvedrail.vehicle.TrainParams` (masses FULL car, springs per bogie side
    and axle box); ``roll``: one :class:`RollParams` for every car or a tuple (one per car);
    ``curve``: :class:`Curve`. DOFs car by car (``CAR_DOFS_2S``). Wheel i's contact point on
    side s moves down by z_w,i + y_s phi_w,i (y_left = -b0, y_right = +b0): B = [B_left, B_right].
    """

    def __init__(self, train: TrainParams | None = None, roll=None, curve: Curve | None = None):
        from .cars import metro_train
        self.train = train if train is not None else metro_train()
        cars = self.train.cars
        if roll is None:
            roll = tuple(metro_roll(c) for c in cars)
        self.roll = tuple(roll) if isinstance(roll, (tuple, list)) else (roll,) * len(cars)
        if len(self.roll) != len(cars):
            raise ParameterError(f"roll has {len(self.roll)} entries: must have one per car ({len(cars)})")
        self.curve = curve if curve is not None else Curve()
        b0s = {r.contact_half_spacing_m for r in self.roll}
        if len(b0s) != 1:
            raise ParameterError("contact_half_spacing_m must be the same for every car (one track)")
        self.b0 = b0s.pop()
        g = self.train.gravity_m_s2
        w = self.curve.cant_width_m or 2 * self.b0
        self.a_nc, self.a_n = track_plane_accelerations(self.curve.radius_m, self.curve.speed_m_s,
                                                        self.curve.cant_m, w, g)
        self.a_y = self.curve.outer_sign * self.a_nc
        nc = len(cars)
        self.ndof = n = NDOF_CAR_2S * nc
        self.M, self.C, self.K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        self.f = np.zeros(n)
        names, G = [], []
        for k, (car, rp) in enumerate(zip(cars, self.roll)):
            s = slice(NDOF_CAR_2S * k, NDOF_CAR_2S * (k + 1))
            self.M[s, s], self.C[s, s], self.K[s, s], self.f[s] = car_matrices_2s(car, rp, self.a_y, self.a_n)
            names += [f"car{k + 1}.{d}" for d in CAR_DOFS_2S]
            G += [HertzContact(car.wheel_radius_m, self.train.tread).G] * 4
        self.dof_names = tuple(names)
        base = NDOF_CAR_2S * np.arange(nc)[:, None]
        self.wheel_z_dofs = (base + np.arange(6, 10)).ravel()
        self.wheel_roll_dofs = (base + np.arange(_RW, _RW + 4)).ravel()
        self.vertical_dofs = (base + np.arange(NDOF_CAR)).ravel()
        self.roll_dofs = (base + np.arange(NDOF_CAR, NDOF_CAR_2S)).ravel()
        self.carbody_roll_dofs = (base[:, 0] + _RC)
        self.bogie_roll_dofs = (base + np.arange(_RB, _RB + 2)).ravel()
        self.n_wheels = nw = 4 * nc                     # per side
        self.G = np.array(G)
        self.B = np.zeros((n, 2 * nw))                  # columns: left wheels, then right wheels
        for side, y in enumerate((-self.b0, self.b0)):
            self.B[self.wheel_z_dofs, side * nw + np.arange(nw)] = 1.0
            self.B[self.wheel_roll_dofs, side * nw + np.arange(nw)] = y
        self.n_cars = nc

    def curving_forces(self, F_left, F_right) -> tuple[np.ndarray, np.ndarray]:
        """The quasi-static lateral force of each wheel on its rail (N, positive towards the
        outside of the curve, in the track plane) for the wheel loads F_left, F_right (N): each
        wheel carries its share of the car's non-compensated force in proportion to its load,
        Y = Q a_nc / a_n, so that ΣY = m a_nc exactly (one rail's Q a_nc / g, curvedrail.vehicle.curving,
        with the load normal to the canted track plane). The creep and flange forces of curving,
        which load the leading outer wheel most, are a lateral vehicle model's."""
        k = self.a_nc / self.a_n
        return np.asarray(F_left, float) * k, np.asarray(F_right, float) * k

    def wheel_displacements(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(z_left, z_right) (m, positive down) at the contact points for displacements q."""
        z = self.B.T @ np.asarray(q, float)
        return z[:self.n_wheels], z[self.n_wheels:]

    def static_equilibrium(self, u_left=0.0, u_right=0.0, tol=1e-14, maxiter=60):
        """Static q (m, rad) and wheel loads (F_left, F_right) (N) with Hertz contact on rails
        deflected by u (m, positive down, per wheel)."""
        nw = self.n_wheels
        e = np.concatenate([np.broadcast_to(-np.asarray(u, float), (nw,)) for u in (u_left, u_right)])
        q, F = static_equilibrium_2s(self.K, self.f, self.B, np.tile(self.G, 2), e, tol, maxiter)
        return q, (F[:nw], F[nw:])

    def rigid_track_statics(self):
        """Static q and wheel loads (F_left, F_right) with every wheelset held (z_w = phi_w = 0):
        the reactions of a rigid track."""
        held = np.concatenate([self.wheel_z_dofs, self.wheel_roll_dofs])
        free = np.setdiff1d(np.arange(self.ndof), held)
        q = np.zeros(self.ndof)
        q[free] = np.linalg.solve(self.K[np.ix_(free, free)], self.f[free])
        R = self.f - self.K @ q                          # generalized reactions at the held DOFs
        Rz, Rphi = R[self.wheel_z_dofs], R[self.wheel_roll_dofs]
        return q, ((Rz - Rphi / self.b0) / 2, (Rz + Rphi / self.b0) / 2)

    def rigid_track_frequencies(self, block: str = "roll"):
        """Undamped natural frequencies (Hz, ascending) with the wheelsets held, of the
        ``block`` 'roll' or 'vertical' (the two decouple), and the modes (columns)."""
        dofs = self.roll_dofs if block == "roll" else self.vertical_dofs
        keep = np.setdiff1d(dofs, np.concatenate([self.wheel_z_dofs, self.wheel_roll_dofs]))
        w2, V = scipy.linalg.eigh(self.K[np.ix_(keep, keep)], self.M[np.ix_(keep, keep)])
        return np.sqrt(np.abs(w2)) / (2 * np.pi), V, keep

    def static_rolls(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(carbody roll per car, bogie rolls per car (n_cars, 2)) (rad) from q."""
        q = np.asarray(q, float)
        return q[self.carbody_roll_dofs], q[self.bogie_roll_dofs].reshape(-1, 2)

    def lateral_cg_shifts(self, q) -> np.ndarray:
        """Lateral displacement (m, +y) of every body's centre of gravity, (n_cars, 7)."""
        q = np.asarray(q, float)
        return np.array([lateral_jacobian(c, r) @ q[self.roll_dofs.reshape(-1, 7)[k]]
                         for k, (c, r) in enumerate(zip(self.train.cars, self.roll))])


def static_equilibrium_2s(K, f, B, G, e, tol=1e-14, maxiter=60):
    """Solve K q + B F(B^T q + e) = f (Newton, Hertz F(delta) = (delta/G)^1.5) for q.
    Returns (q, F). ``tol`` is on the compression update (m)."""
    nw = B.shape[1]
    k = np.cbrt(max(f.sum() / nw, 1.0)) / G                      # secant stiffness F/delta at the mean load
    q = np.linalg.solve(K + (B * k) @ B.T, f - B @ (k * e))
    for _ in range(maxiter):
        delta = B.T @ q + e
        if np.any(delta <= 0):
            raise ConvergenceError("static_equilibrium_2s: a wheel lifted off in the iteration")
        F = hertz_force(delta, G)
        R = K @ q + B @ F - f
        kt = 1.5 * np.sqrt(delta) / G ** 1.5
        dq = np.linalg.solve(K + (B * kt) @ B.T, -R)
        q = q + dq
        if np.max(np.abs(B.T @ dq)) < tol:
            break
    else:
        raise ConvergenceError("static_equilibrium_2s did not converge")
    return q, hertz_force(B.T @ q + e, G)


class ContactCoordinates:
    """The car on two rails with the contact points' displacements as coordinates, for the
    one-rail machinery that needs a wheel to be a DOF (:class:`curvedrail.vehicle.ContactIntegrator`,
    :class:`curvedrail.models.monolithic.MonolithicSolver`): each wheelset's (z_w, phi_w) replaced by
    (z_left, z_right), z_w = (z_left + z_right)/2, phi_w = (z_right - z_left)/(2 b0), i.e.
    q = T q' and M' = Tᵀ M T, C' = Tᵀ C T, K' = Tᵀ K T, f' = Tᵀ f (M' is full: the rolls' mass
    couples through the lateral Jacobian). The contact force on wheel w then acts on DOF
    ``wheel_dofs[w]`` alone (wheels: the left ones, then the right ones, front to rear)."""

    def __init__(self, model: TwoSidedVehicleModel):
        from .cars import VehicleModel
        self.two_sided = model
        n, b0 = model.ndof, model.b0
        T = np.eye(n)
        for zw, pw in zip(model.wheel_z_dofs, model.roll_dofs[np.searchsorted(model.roll_dofs, model.wheel_roll_dofs)]):
            T[zw, zw], T[zw, pw] = 0.5, 0.5               # new coordinates: z_left at zw, z_right at pw
            T[pw, zw], T[pw, pw] = -0.5 / b0, 0.5 / b0
        self.T = T
        self.mass = T.T @ model.M @ T
        self.mass = 0.5 * (self.mass + self.mass.T)
        self.C, self.K, self.f_gravity = T.T @ model.C @ T, T.T @ model.K @ T, T.T @ model.f
        self.wheel_dofs = np.concatenate([model.wheel_z_dofs, model.wheel_roll_dofs])
        self.G = np.concatenate([model.G, model.G])
        self.wheel_offsets_m = np.tile(VehicleModel(model.train).wheel_offsets_m, 2)
        self.ndof = n

    def static_wheel_loads(self) -> np.ndarray:
        """[F_left, F_right] (N) in static equilibrium on rigid, smooth rails."""
        _, (FL, FR) = self.two_sided.static_equilibrium()
        return np.concatenate([FL, FR])

    def q_of(self, q_contact) -> np.ndarray:
        """The model's displacements (m, rad) from the contact coordinates'."""
        return self.T @ np.asarray(q_contact, float)


def load_transfer_per_side(model: TwoSidedVehicleModel, q=None) -> dict:
    """Quasi-static load transfer towards the OUTER rail, per car and side (N): 'rigid' =
    a_nc sum(m h)/(2 b0), 'roll' = a_n sum(m y)/(2 b0) with y the outward centre-of-gravity
    shifts at q (default: the static equilibrium), 'total' their sum."""
    if q is None:
        q, _ = model.static_equilibrium()
    y = model.lateral_cg_shifts(q) * model.curve.outer_sign
    rigid, rollc = [], []
    for k, (c, r) in enumerate(zip(model.train.cars, model.roll)):
        m, h = body_masses_heights(c, r)
        rigid.append(model.a_nc * (m @ h) / (2 * model.b0))
        rollc.append(model.a_n * (m @ y[k]) / (2 * model.b0))
    rigid, rollc = np.array(rigid), np.array(rollc)
    return {"rigid": rigid, "roll": rollc, "total": rigid + rollc}


def quasi_static_summary(model: TwoSidedVehicleModel) -> dict:
    """Static state of car 1 on rigid, smooth rails with Hertz contact: 'a_nc', 'a_n' (m/s^2),
    'Q_inner', 'Q_outer' (its 4 wheels' loads on each rail, N), 'dQ_rigid', 'dQ_roll', 'dQ_total'
    (load transfer per side, N, :func:`load_transfer_per_side`), 'phi_carbody', 'phi_bogie'
    (rolls of carbody and bogie 1 relative to the track plane, rad, positive leaning outwards)."""
    q, (FL, FR) = model.static_equilibrium()
    s = model.curve.outer_sign
    inner, outer = (FL, FR) if s > 0 else (FR, FL)
    pc, pb = model.static_rolls(q)
    lt = load_transfer_per_side(model, q)
    return {"a_nc": model.a_nc, "a_n": model.a_n, "Q_inner": inner[:4], "Q_outer": outer[:4],
            "dQ_rigid": lt["rigid"][0], "dQ_roll": lt["roll"][0], "dQ_total": lt["total"][0],
            "phi_carbody": s * pc[0], "phi_bogie": s * pb[0, 0]}


# ---------------------------------------------------------------- force-driven ---------
class TwoSidedForceDrivenIntegrator:
    """M q'' + C q' + K q = f - B [F_left; F_right] with the contact forces (N, positive pressing
    the rail down) held over each step: exact zero-order-hold discretisation (Van Loan, expm),
    done separately for the bounce/pitch block (driven by F_left + F_right) and the roll block
    (driven by F_right - F_left), which decouple. The vehicle of two contact-in-track rail FMUs.

    Starts in static equilibrium on rigid, smooth rails (z = Hertz compression); ``F_static_left``,
    ``F_static_right``: its wheel loads (N), the rail FMUs' wheel.F_static[i]. State ``x`` =
    [q, q'] (m, rad, m/s, rad/s), ``F_left``, ``F_right`` (the last inputs), ``t``."""

    def __init__(self, model: TwoSidedVehicleModel):
        self.model = m = model
        self.n, self.nw = m.ndof, m.n_wheels
        q, (FL, FR) = m.static_equilibrium()
        self.F_static_left, self.F_static_right = FL.copy(), FR.copy()
        self._blocks = []
        for dofs in (m.vertical_dofs, m.roll_dofs):
            Mb = m.M[np.ix_(dofs, dofs)]
            Kb, Cb = m.K[np.ix_(dofs, dofs)], m.C[np.ix_(dofs, dofs)]
            bz = m.B[dofs, self.nw:]                    # the right wheels' column (left: +-)
            A, Bin = _first_order(Mb, Kb, Cb, np.column_stack([bz, m.f[dofs]]))
            self._blocks.append((np.concatenate([dofs, self.n + dofs]), A, Bin))
        # the wheels' rows in the block states [q_b, q_b']: bounce in the vertical, roll in the roll block
        nv, nr = m.vertical_dofs.size, m.roll_dofs.size
        self._iz = np.searchsorted(m.vertical_dofs, m.wheel_z_dofs)
        self._ip = np.searchsorted(m.roll_dofs, m.wheel_roll_dofs)
        self._nv, self._nr = nv, nr
        self._Minv = np.linalg.inv(m.M)
        self._disc_h, self._disc = None, None
        x = np.zeros(2 * self.n)
        x[:self.n] = q
        self.x = x
        self.F_left, self.F_right = FL.copy(), FR.copy()
        self.t = 0.0

    @property
    def x(self) -> np.ndarray:
        """State [q, q'] (m, rad, m/s, rad/s) in the model's DOF order (a new array)."""
        x = np.empty(2 * self.n)
        x[self._blocks[0][0]] = self._xv
        x[self._blocks[1][0]] = self._xr
        return x

    @x.setter
    def x(self, value) -> None:
        value = np.asarray(value, float)
        if value.shape != (2 * self.n,):
            raise ValueError(f"state x has shape {value.shape}, expected ({2 * self.n},)")
        self._xv, self._xr = value[self._blocks[0][0]], value[self._blocks[1][0]]
        self._outputs()

    def _outputs(self) -> None:
        """The wheels' displacements and velocities per side, from the block states."""
        b0, nv, nr = self.model.b0, self._nv, self._nr
        z, p = self._xv[self._iz], b0 * self._xr[self._ip]
        vz, vp = self._xv[nv + self._iz], b0 * self._xr[nr + self._ip]
        self._out = (z - p, z + p, vz - vp, vz + vp)

    def _discretise(self, h: float):
        if h != self._disc_h:
            self._disc = [_zoh(A, Bin, h) for _, A, Bin in self._blocks]
            self._disc_h = h
        return self._disc

    def step(self, h: float, F_left, F_right) -> None:
        """Advance by h (s) with the wheel forces on each side (N, front wheel first) held."""
        FL, FR = np.asarray(F_left, float), np.asarray(F_right, float)
        if FL.shape != (self.nw,) or FR.shape != (self.nw,):
            raise ParameterError(f"F_left, F_right must have {self.nw} values each (one per wheel)")
        (Pv, Gv, gv), (Pr, Gr, gr) = self._discretise(h)
        # vertical block: B = 1 for both sides; roll block: B = -b0 (left), +b0 (right)
        xv = Pv @ self._xv
        xv += Gv @ (FL + FR)
        xv += gv
        xr = Pr @ self._xr
        xr += Gr @ (FR - FL)
        xr += gr
        self._xv, self._xr, self.F_left, self.F_right = xv, xr, FL.copy(), FR.copy()
        self._outputs()
        self.t += h

    @property
    def z_left(self) -> np.ndarray:
        """Left wheels' displacement at the contact point (m, positive down), a copy."""
        return self._out[0].copy()

    @property
    def z_right(self) -> np.ndarray:
        """Right wheels' displacement at the contact point (m, positive down), a copy."""
        return self._out[1].copy()

    @property
    def v_left(self) -> np.ndarray:
        """Left wheels' velocity (m/s, positive down), a copy."""
        return self._out[2].copy()

    @property
    def v_right(self) -> np.ndarray:
        """Right wheels' velocity (m/s, positive down), a copy."""
        return self._out[3].copy()

    def accelerations(self) -> np.ndarray:
        """Accelerations of every DOF (m/s^2, rad/s^2) at the current state and forces."""
        m = self.model
        q, v = self.x[:self.n], self.x[self.n:]
        r = m.f - m.C @ v - m.K @ q - m.B @ np.concatenate([self.F_left, self.F_right])
        return self._Minv @ r

    def get_state(self) -> dict:
        return {"x": self.x, "F_left": self.F_left.copy(), "F_right": self.F_right.copy(), "t": self.t}

    def set_state(self, state: dict) -> None:
        self.x = np.array(state["x"], float)
        self.F_left, self.F_right = np.array(state["F_left"], float), np.array(state["F_right"], float)
        self.t = float(state["t"])


def _first_order(M, K, C, Bq):
    """A (2n x 2n) and B (2n x m) of x' = A x + B u for M q'' + C q' + K q = -Bq[:, :-1] u + Bq[:, -1]:
    the last column of Bq is the constant load (u = 1), the others the wheel inputs (pushing up)."""
    n = M.shape[0]
    diagonal = not np.count_nonzero(M - np.diag(np.diag(M)))
    Mi = np.diag(1.0 / np.diag(M)) if diagonal else np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Mi @ K
    A[n:, n:] = -Mi @ C
    B = np.zeros((2 * n, Bq.shape[1]))
    B[n:, :-1] = -Mi @ Bq[:, :-1]
    B[n:, -1] = Mi @ Bq[:, -1]
    return A, B


def _zoh(A, B, h):
    """(Phi, Gamma_u, gamma_1): exact discretisation over h of x' = A x + B [u; 1], u held."""
    n2, m = A.shape[0], B.shape[1]
    Ma = np.zeros((n2 + m, n2 + m))
    Ma[:n2, :n2] = A * h
    Ma[:n2, n2:] = B * h
    E = scipy.linalg.expm(Ma)
    return E[:n2, :n2].copy(), E[:n2, n2:n2 + m - 1].copy(), E[:n2, n2 + m - 1].copy()
