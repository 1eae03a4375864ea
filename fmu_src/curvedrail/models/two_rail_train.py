"""The train on both rails as the MetroTrainTwoRails FMU runs it: its flat FMI parameters (the
train model's and the roll data of the car), their defaults and checks, and the force-driven train."""
from __future__ import annotations

import math

import numpy as np

from . import train_model
from .._validate import ParameterError, ParamSpec
from ..vehicle.two_sided import SIDES, Curve, RollParams, TwoSidedForceDrivenIntegrator, TwoSidedVehicleModel, metro_roll


def _specs():
    return (
        ParamSpec("wheelset.b0", "m", "Half the lateral distance between the contact points of a wheelset's wheels"),
        ParamSpec("susp.b_secondary", "m", "Half the lateral spacing of the secondary springs"),
        ParamSpec("susp.b_primary", "m", "Half the lateral spacing of the primary springs (axle boxes)"),
        ParamSpec("car.h_carbody", "m", "Height of the empty carbody's centre of gravity above the top of rail",
                  ("nonneg",)),
        ParamSpec("car.h_payload", "m", "Height of the payload's centre of gravity above the top of rail", ("nonneg",)),
        ParamSpec("bogie.h", "m", "Height of the bogie's centre of gravity above the top of rail", ("nonneg",)),
        ParamSpec("wheelset.h", "m", "Height of the wheelset's centre of gravity above the top of rail", ("nonneg",)),
        ParamSpec("susp.h_secondary", "m", "Height of the secondary roll centre (lateral joint carbody-bogie)",
                  ("nonneg",)),
        ParamSpec("susp.h_primary", "m", "Height of the primary roll centre (lateral joint bogie-wheelset)",
                  ("nonneg",)),
        ParamSpec("car.inertia_roll_carbody", "kg.m2", "Roll inertia of the empty carbody about its centre of gravity"),
        ParamSpec("car.inertia_roll_payload", "kg.m2", "Roll inertia of the payload about its centre of gravity",
                  ("nonneg",)),
        ParamSpec("bogie.inertia_roll", "kg.m2", "Bogie roll inertia"),
        ParamSpec("wheelset.inertia_roll", "kg.m2", "Wheelset roll inertia"),
        ParamSpec("curve.radius", "m", "Curve radius (0: straight track)", ("nonneg",)),
        ParamSpec("curve.cant", "m", "Cant: the outer rail's height over the inner one's, over 2 wheelset.b0",
                  ("finite",)),
        ParamSpec("curve.inner_side", "", "Side of the centre of curvature, looking forwards: 0 left, 1 right",
                  ("choice", 0, 1), "int"),
    )


_ROLL_FIELDS = {
    "contact_half_spacing_m": "wheelset.b0", "secondary_half_spacing_m": "susp.b_secondary",
    "primary_half_spacing_m": "susp.b_primary", "carbody_cg_height_m": "car.h_carbody",
    "payload_cg_height_m": "car.h_payload", "bogie_cg_height_m": "bogie.h", "wheelset_cg_height_m": "wheelset.h",
    "secondary_roll_centre_height_m": "susp.h_secondary", "primary_roll_centre_height_m": "susp.h_primary",
    "carbody_roll_inertia_kgm2": "car.inertia_roll_carbody", "payload_roll_inertia_kgm2": "car.inertia_roll_payload",
    "bogie_roll_inertia_kgm2": "bogie.inertia_roll", "wheelset_roll_inertia_kgm2": "wheelset.inertia_roll",
}
#: The car's roll data as a case file names it (``[train.roll]``: the RollParams fields) -> its FMI
#: parameter (the contact points' half distance comes from the track's rail distance instead).
ROLL_CASE_KEYS = {k: name for k, name in _ROLL_FIELDS.items() if k != "contact_half_spacing_m"}
#: The two-sided car's parameters beyond :data:`curvedrail.models.train_model.TRAIN_PARAMETERS` (ParamSpec).
TWO_SIDED_PARAMETERS = _specs()


def two_sided_defaults() -> dict:
    """Defaults of :data:`TWO_SIDED_PARAMETERS`: the metro car's roll data, straight track."""
    r = metro_roll()
    p = {name: float(getattr(r, f)) for f, name in _ROLL_FIELDS.items()}
    p.update({"curve.radius": 0.0, "curve.cant": 0.0, "curve.inner_side": 0})
    return p


def validate_two_sided(params: dict) -> dict:
    """Complete, validated dict of the train's and the two-sided parameters (defaults filled in)."""
    own = {s.name: s for s in TWO_SIDED_PARAMETERS}
    p = train_model.validate({k: v for k, v in params.items() if k not in own})
    q = two_sided_defaults()
    q.update({k: v for k, v in params.items() if k in own})
    p.update({k: train_model._check(own[k], q[k]) for k in own})
    return p


def model_from_parameters(params: dict, n_cars: int) -> TwoSidedVehicleModel:
    """The :class:`TwoSidedVehicleModel` of ``n_cars`` identical cars from flat parameters
    (:func:`validate_two_sided`); the speed is the train model's ``speed``."""
    p = validate_two_sided(params)
    train = train_model.train_from_parameters(p, n_cars)
    roll = RollParams(**{f: p[name] for f, name in _ROLL_FIELDS.items()})
    R = p["curve.radius"]
    curve = Curve(math.inf if R == 0 else R, p["speed"], p["curve.cant"], SIDES[p["curve.inner_side"]])
    return TwoSidedVehicleModel(train, roll, curve)


class ForceDrivenTrain2s:
    """The train on two rails without contact, driven by the contact forces of both rails:
    the vehicle of two contact-in-track rail FMUs (one per rail). ``params``: flat parameters
    (:func:`validate_two_sided`). :meth:`step` holds F_left, F_right (N) over the step. Outputs
    ``z_left``, ``z_right``, ``v_left``, ``v_right`` (m, m/s, positive down), :meth:`rolls`,
    ``F_static_left``, ``F_static_right`` (the rail FMUs' wheel.F_static[i])."""

    def __init__(self, params: dict, n_cars: int):
        self.model = model_from_parameters(params, n_cars)
        self.n_wheels, self.n_cars = self.model.n_wheels, int(n_cars)
        self.integrator = TwoSidedForceDrivenIntegrator(self.model)
        self.F_static_left = self.integrator.F_static_left.copy()
        self.F_static_right = self.integrator.F_static_right.copy()

    def _forces(self, name, F) -> np.ndarray:
        F = np.asarray(F, float)
        if F.shape != (self.n_wheels,):
            raise ParameterError(f"{name} has {F.size} values: must have {self.n_wheels} (one per wheel)")
        bad = ~np.isfinite(F)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(f"{name}[{i + 1}] = {float(F[i])!r} is invalid: must be a finite force in N")
        return F

    def step(self, h: float, F_left, F_right) -> None:
        """Advance by h (s) with the contact forces of each side (N, wheel 1 first) held."""
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ParameterError(f"step size h = {h!r} is invalid: must be > 0 (finite)")
        self.integrator.step(h, self._forces("F_left", F_left), self._forces("F_right", F_right))

    @property
    def z_left(self) -> np.ndarray:
        return self.integrator.z_left

    @property
    def z_right(self) -> np.ndarray:
        return self.integrator.z_right

    @property
    def v_left(self) -> np.ndarray:
        return self.integrator.v_left

    @property
    def v_right(self) -> np.ndarray:
        return self.integrator.v_right

    def rolls(self) -> np.ndarray:
        """Per car (rows): roll of carbody, bogie 1, bogie 2 (rad, positive right side down)."""
        q = self.integrator.x[:self.model.ndof]
        return q[np.column_stack([self.model.carbody_roll_dofs, self.model.bogie_roll_dofs.reshape(-1, 2)])]

    def roll_accelerations(self) -> np.ndarray:
        """Per car (rows): roll acceleration of carbody, bogie 1, bogie 2 (rad/s^2)."""
        a = self.integrator.accelerations()
        return a[np.column_stack([self.model.carbody_roll_dofs, self.model.bogie_roll_dofs.reshape(-1, 2)])]

    def get_state(self) -> dict:
        return self.integrator.get_state()

    def set_state(self, state: dict) -> None:
        self.integrator.set_state(state)
