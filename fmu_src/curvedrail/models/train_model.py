"""The vehicle FMU's model, independent of FMI: flat SI parameters -> train -> integrator -> step.

Parameters (flat dict of SI values, FMI names; every car of the train has the same values; the
defaults are the metro preset of :func:`curvedrail.vehicle.metro_car`, 140 kN axle load):

  car.*       mass_carbody, inertia_carbody (pitch), mass_payload, inertia_payload, length
  bogie.*     mass, inertia (pitch), distance (bogie centres), wheelbase
  wheelset.mass, wheel.radius, contact.tread (0 conical, 1 worn; Zhai's Hertz constant)
  susp.*      k_secondary, c_secondary (per bogie side), k_primary, c_primary (per axle box)
  gravity, speed (m/s, constant), s_front (arc length of the front wheel at t = 0)
  roughness.* type (0 none, 1 EN ISO 3095 limit, 2 CNOSSOS-EU rail M + disc-braked wheel
              (energy sum), 3 FRA class long-wave irregularity (1-50 m), 4 CSV file), seed,
              scale (factor on the profile), length and dx (random profiles: periodic, m),
              fra_class, file (CSV with position_m, roughness_m; relative to ``resources``,
              zero outside the table)
  solver.h_max  the largest internal step (s)

Masses are full-car values (the per-rail model halves them, see :mod:`curvedrail.vehicle`).

The combined (wheel + rail) roughness is one profile along the rail; wheel i sees it at its own
position s_i(t) = s_front - offset_i + V t.

Stepping.  :meth:`TrainModel.step` advances over a communication step h given the rail
displacement u and velocity v under every wheel at the step start (and optionally u at its end;
otherwise u + v h): the rail displacement is taken linear in time over the step and the step is
split into equal internal steps <= ``solver.h_max`` with the roughness evaluated at every
internal step end, so the result does not depend on h beyond the linear rail input.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..vehicle import roughness as rg
from ..params import METRO_SPEED_M_S, RAIL_DISTANCE_M, metro_direct_fixation
from .._validate import ParameterError, ParamSpec
from ..errors import ConvergenceError
from ..vehicle import CarParams, ForceDrivenIntegrator, TrainParams, VehicleIntegrator, VehicleModel, metro_car


TRAIN_PARAMETERS = (
    ParamSpec("car.mass_carbody", "kg", "Carbody mass (full car)"),
    ParamSpec("car.inertia_carbody", "kg.m2", "Carbody pitch inertia (full car)"),
    ParamSpec("car.mass_payload", "kg", "Payload mass, spread over the car length", ("nonneg",)),
    ParamSpec("car.inertia_payload", "kg.m2", "Payload pitch inertia", ("nonneg",)),
    ParamSpec("car.length", "m", "Car length (coupled length, car pitch in the train)"),
    ParamSpec("bogie.mass", "kg", "Bogie mass"),
    ParamSpec("bogie.inertia", "kg.m2", "Bogie pitch inertia"),
    ParamSpec("bogie.distance", "m", "Distance between the bogie centres"),
    ParamSpec("bogie.wheelbase", "m", "Bogie wheelbase"),
    ParamSpec("wheelset.mass", "kg", "Wheelset mass"),
    ParamSpec("wheel.radius", "m", "Wheel rolling radius"),
    ParamSpec("susp.k_secondary", "N/m", "Secondary stiffness per bogie side"),
    ParamSpec("susp.c_secondary", "N.s/m", "Secondary damping per bogie side", ("nonneg",)),
    ParamSpec("susp.k_primary", "N/m", "Primary stiffness per axle box"),
    ParamSpec("susp.c_primary", "N.s/m", "Primary damping per axle box", ("nonneg",)),
    ParamSpec("contact.tread", "", "Hertz contact constant of Zhai: 0 conical (new) tread, 1 worn tread",
              ("choice", 0, 1), "int"),
    ParamSpec("gravity", "m/s2", "Acceleration of gravity"),
    ParamSpec("speed", "m/s", "Train speed along the rail (constant)"),
    ParamSpec("s_front", "m", "Arc length of the front wheel at t = 0", ("finite",)),
    ParamSpec("roughness.type", "", "Roughness: 0 none, 1 EN ISO 3095 limit, 2 CNOSSOS-EU rail M + disc-braked wheel, "
              "3 FRA long-wave irregularity, 4 CSV file", ("choice", 0, 4), "int"),
    ParamSpec("roughness.seed", "", "Seed of the random roughness profile", ("choice", 0, 2**31 - 1), "int"),
    ParamSpec("roughness.scale", "1", "Factor applied to the roughness profile", ("nonneg",)),
    ParamSpec("roughness.length", "m", "Length of the random (periodic) roughness profile"),
    ParamSpec("roughness.dx", "m", "Sampling step of the random roughness profile"),
    ParamSpec("roughness.fra_class", "", "FRA track class 1..6 (roughness.type = 3)", ("choice", 1, 6), "int"),
    ParamSpec("roughness.file", "", "CSV roughness file (position_m, roughness_m); relative to the resources folder",
              ("str",), "str"),
    ParamSpec("solver.h_max", "s", "Largest internal step of the vehicle integrator", ("range", 1e-7, 1e-3)),
)
PARAMETER_NAMES = tuple(p.name for p in TRAIN_PARAMETERS)
_SPECS = {p.name: p for p in TRAIN_PARAMETERS}

# CarParams field -> FMI name (for messages of the cross-checks done by CarParams)
_CAR_FIELDS = {
    "carbody_mass_kg": "car.mass_carbody", "carbody_pitch_inertia_kgm2": "car.inertia_carbody",
    "payload_mass_kg": "car.mass_payload", "payload_pitch_inertia_kgm2": "car.inertia_payload",
    "car_length_m": "car.length", "bogie_mass_kg": "bogie.mass", "bogie_pitch_inertia_kgm2": "bogie.inertia",
    "secondary_stiffness_N_m": "susp.k_secondary", "secondary_damping_Ns_m": "susp.c_secondary",
    "wheelbase_m": "bogie.wheelbase", "bogie_centre_distance_m": "bogie.distance",
    "wheelset_mass_kg": "wheelset.mass", "primary_stiffness_N_m": "susp.k_primary",
    "primary_damping_Ns_m": "susp.c_primary", "wheel_radius_m": "wheel.radius",
}


def train_defaults() -> dict:
    """Default parameter values: the metro car of the reference paper (140 kN axle load)."""
    c = metro_car("T")
    p = {_CAR_FIELDS[f]: float(getattr(c, f)) for f in _CAR_FIELDS}
    p.update({"contact.tread": 0, "gravity": 9.81, "speed": METRO_SPEED_M_S, "s_front": 0.0,
              "roughness.type": 0, "roughness.seed": 1, "roughness.scale": 1.0, "roughness.length": 200.0,
              "roughness.dx": 1e-3, "roughness.fra_class": 6, "roughness.file": "", "solver.h_max": 1e-4})
    return p


def _check(spec: ParamSpec, value):
    """Validated value of one parameter; ParameterError naming it, its value and the range."""
    kind, rule = spec.kind, spec.check
    if kind == "str":
        if not isinstance(value, str):
            raise ParameterError(f"{spec.name} = {value!r} is invalid: must be a string")
        return value
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{spec.name} = {value!r} is invalid: must be a finite number") from None
    if not math.isfinite(x):
        raise ParameterError(f"{spec.name} = {value!r} is invalid: must be a finite number")
    if kind == "int":
        lo, hi = rule[1], rule[2]
        if x != round(x) or not lo <= x <= hi:
            raise ParameterError(f"{spec.name} = {value!r} is invalid: must be an integer in {lo}..{hi}")
        return int(x)
    if rule[0] == "pos" and not x > 0:
        raise ParameterError(f"{spec.name} = {value!r} is invalid: must be > 0 (finite)")
    if rule[0] == "nonneg" and not x >= 0:
        raise ParameterError(f"{spec.name} = {value!r} is invalid: must be >= 0 (finite)")
    if rule[0] == "range" and not rule[1] <= x <= rule[2]:
        raise ParameterError(f"{spec.name} = {value!r} is invalid: must be in [{rule[1]:g}, {rule[2]:g}]")
    return x


#: The vehicle FMU built with lateral outputs (``[fmu] lateral``): the curve and its cant, from
#: which it gives the quasi-static curving force of each wheel (curvedrail.vehicle.curving).
CURVING_PARAMETERS = (
    ParamSpec("track.curvature", "1/m", "Curvature 1/R of the curve (0: straight), as the rail FMU's track.curvature",
              ("range", -0.1, 0.1)),
    ParamSpec("track.cant", "m", "Cant h_t: height of the outer rail over the inner one", ("range", -0.2, 0.2)),
    ParamSpec("track.rail_distance", "m", "Distance between the contact points of the two rails", ("pos",)),
)


def curving_defaults() -> dict:
    """CURVING_PARAMETERS of the metro case: R = 400 m, no cant, 1.5 m between the contact points."""
    return {"track.curvature": metro_direct_fixation().curvature, "track.cant": 0.0, "track.rail_distance": RAIL_DISTANCE_M}


def curving_forces(params: dict, curving: dict, n_cars: int) -> np.ndarray:
    """Y_i = Q_i a_nc / g (N, outward) for every wheel: the static wheel loads Q_i of the train of
    validated ``params`` and a_nc = V² κ − g h_t / s from ``curving`` (CURVING_PARAMETERS, checked
    here) and the train's speed and gravity (curvedrail.vehicle.curving)."""
    from ..vehicle import curving as cv
    c = {spec.name: _check(spec, curving[spec.name]) for spec in CURVING_PARAMETERS}
    k = c["track.curvature"]
    Q = TrainModel(params, n_cars).static_wheel_loads()
    return cv.quasi_static_lateral_forces(Q, params["speed"], math.inf if k == 0.0 else 1.0 / k, c["track.cant"],
                                          c["track.rail_distance"], gravity=params["gravity"])


def validate(params: dict) -> dict:
    """Complete, validated parameter dict (defaults filled in); unknown names are errors."""
    unknown = sorted(set(params) - set(PARAMETER_NAMES))
    if unknown:
        raise ParameterError(f"{unknown[0]} = {params[unknown[0]]!r} is invalid: not a parameter of the train "
                             f"(known: {', '.join(PARAMETER_NAMES)})")
    p = train_defaults()
    p.update(params)
    return {name: _check(_SPECS[name], p[name]) for name in PARAMETER_NAMES}


def train_from_parameters(params: dict, n_cars: int) -> TrainParams:
    """The :class:`TrainParams` of ``n_cars`` identical cars from validated parameters."""
    if int(n_cars) != n_cars or n_cars < 1:
        raise ParameterError(f"n_cars = {n_cars!r} is invalid: must be an integer >= 1")
    kw = {f: params[name] for f, name in _CAR_FIELDS.items()}
    try:
        car = CarParams(**kw)
    except ParameterError as exc:     # cross-checks: translate the field names to FMI names
        msg = str(exc)
        for f, name in _CAR_FIELDS.items():
            msg = msg.replace(f, name)
        raise ParameterError(msg) from None
    return TrainParams(cars=(car,) * int(n_cars), gravity_m_s2=params["gravity"],
                       tread=("conical", "worn")[params["contact.tread"]])


def roughness_from_parameters(params: dict, resources=None):
    """The combined roughness profile (callable of positions, m) or None."""
    kind, scale = params["roughness.type"], params["roughness.scale"]
    if kind == 0 or scale == 0.0:
        return None
    rng = np.random.default_rng(params["roughness.seed"])
    L, dx = params["roughness.length"], params["roughness.dx"]
    if kind in (1, 2, 3) and L < 4 * dx:
        raise ParameterError(f"roughness.length = {L!r} is invalid: must be >= 4 roughness.dx = {4 * dx!r}")
    if kind == 1:
        s, r = rg.generate_band_profile(rg.spectrum("iso3095_2013"), L, dx, rng)
    elif kind == 2:
        spec = rg.combine_spectra(rg.spectrum("cnossos_rail_M"), rg.spectrum("cnossos_wheel_disc"))
        s, r = rg.generate_band_profile(spec, L, dx, rng)
    elif kind == 3:
        s, r = rg.generate_fra_profile(params["roughness.fra_class"], L, dx, rng, 1.0, 50.0)
    else:
        name = params["roughness.file"]
        if not name:
            raise ParameterError("roughness.file = '' is invalid: must name a CSV file when roughness.type = 4")
        path = Path(name)
        if not path.is_absolute() and resources is not None:
            path = Path(resources) / path
        if not path.exists():
            raise ParameterError(f"roughness.file = {name!r} is invalid: file not found ({path})")
        prof = rg.RoughnessProfile.from_csv(path, outside="zero")
        return rg.RoughnessProfile(prof.s, scale * prof.r, outside="zero")
    return rg.RoughnessProfile(s + params["s_front"] - L / 2, scale * r, outside="periodic")


class TrainModel:
    """The train on one rail, stepped by communication steps (see the module docstring).

    ``params``: flat dict of FMI parameter values (missing ones take the defaults);
    ``n_cars``: number of cars (structural: fixes the number of wheels, 4 per car).
    Call :meth:`initialize` with the static rail displacement under the wheels, then
    :meth:`step`. Outputs: ``F`` (N, end of step), ``F_mean`` (mean over the last step,
    trapezoidal over the internal steps), ``contact_lost`` (bool per wheel, in the last step),
    :meth:`carbody_accelerations`, :meth:`bogie_accelerations`, ``z_wheel``.
    """

    def __init__(self, params: dict, n_cars: int, resources=None):
        self.params = p = validate(params)
        self.train = train_from_parameters(p, n_cars)
        self.model = VehicleModel(self.train)
        self.n_wheels = self.model.n_wheels
        self.n_cars = int(n_cars)
        self.speed, self.s_front, self.h_max = p["speed"], p["s_front"], p["solver.h_max"]
        self.roughness = roughness_from_parameters(p, resources)
        self.integrator = None
        self.t = 0.0
        self.F_mean = None
        self.contact_lost = np.zeros(self.n_wheels, bool)

    def static_wheel_loads(self) -> np.ndarray:
        return self.model.static_wheel_loads()

    def wheel_positions(self, t: float) -> np.ndarray:
        return self.model.wheel_positions(self.s_front + self.speed * t)

    def roughness_at(self, t: float) -> np.ndarray:
        """Roughness under every wheel at time t (m; the last two evaluations are kept: a step
        asks for its end, and the next step for the same time as its start)."""
        memo = getattr(self, "_r_memo", ())
        for t_m, r in memo:
            if t_m == t:
                return r.copy()
        r = (np.zeros(self.n_wheels) if self.roughness is None
             else np.asarray(self.roughness(self.wheel_positions(t)), float))
        self._r_memo = (memo[-1], (t, r)) if memo else ((t, r),)
        return r.copy()

    def roughness_seq(self, times) -> np.ndarray:
        """Roughness under every wheel at each of ``times`` (m, shape (len(times), n))."""
        times = np.asarray(times, float)
        if self.roughness is None:
            return np.zeros((len(times), self.n_wheels))
        pos = (self.s_front + self.speed * times)[:, None] - self.model.wheel_offsets_m[None, :]
        return np.asarray(self.roughness(pos.ravel()), float).reshape(pos.shape)

    def _wheels(self, name, a) -> np.ndarray:
        if type(a) is list and len(a) == self.n_wheels and math.isfinite(sum(a)):   # the FMU's inputs
            return np.array(a, float)
        a = np.asarray(a, float)
        if a.shape == (self.n_wheels,) and math.isfinite(a.sum()):    # the usual case, checked cheaply
            return a
        if a.ndim == 0:
            a = np.full(self.n_wheels, float(a))
        if a.shape != (self.n_wheels,):
            raise ParameterError(f"{name} has shape {a.shape}: must have {self.n_wheels} values (one per wheel)")
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(f"{name}[{i + 1}] = {a[i]!r} is invalid: must be finite")
        return a

    def initialize(self, u_rail_static=0.0, t0: float = 0.0):
        """Static equilibrium on the rail displacement under the wheels (m, positive down) and the
        roughness at time t0."""
        u = self._wheels("u_rail", u_rail_static)
        self.t = float(t0)
        self.integrator = VehicleIntegrator(self.model, u, self.roughness_at(self.t), self.h_max)
        self.F_mean = self.integrator.F.copy()
        self.contact_lost = np.zeros(self.n_wheels, bool)
        return self.integrator.F

    def step(self, h: float, u_rail, v_rail=0.0, u_rail_end=None) -> np.ndarray:
        """Advance from t to t + h (s). Rail under the wheels: u (m) and v (m/s) at t, optionally u
        at t + h (else u + v h), linear in time. Returns F (N) at t + h."""
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ParameterError(f"step size h = {h!r} is invalid: must be > 0 (finite)")
        u0 = self._wheels("u_rail", u_rail)
        u1 = u0 + self._wheels("v_rail", v_rail) * h if u_rail_end is None else self._wheels("u_rail_end", u_rail_end)
        itg = self.integrator
        n = max(1, int(math.ceil(h / self.h_max - 1e-9)))
        tau = h / n
        lost = np.zeros(self.n_wheels, bool)
        Fsum = 0.5 * itg.F
        r0 = self.roughness_at(self.t)
        for k in range(1, n + 1):
            r1 = self.roughness_at(self.t + k * tau)
            itg.advance(tau, u0 + ((k - 1) / n) * (u1 - u0), u0 + (k / n) * (u1 - u0), r0, r1)
            lost |= itg.contact_lost_in_step | itg.contact_lost
            Fsum = Fsum + (itg.F if k < n else 0.5 * itg.F)
            r0 = r1
        self.t += h
        self.F_mean = Fsum / n
        self.contact_lost = lost
        return itg.F

    def step_interface(self, h: float, u_rail, u_free, C, tol_u: float = 1e-10, max_iter: int = 20) -> np.ndarray:
        """Advance by h, solving the contact together with the rail's interface model.

        The rail promises u(t + h) = u_free + C · F_mean for the mean contact force F_mean over the
        step (C: compliance under each wheel, m/N; see the rail FMU's u_free[i], C[i]); the rail
        displacement varies linearly from u_rail (at t) to u(t + h). A step of one substep with
        every wheel in contact solves this inside the contact Newton iteration
        (ContactIntegrator.substep_with_rail); otherwise per wheel by secant iterations on
        u(t + h), each a full vehicle step restarted from the state at t, until the rail
        displacement changes by less than tol_u (m). Returns F at t + h.
        """
        n = self.n_wheels
        if (type(u_rail) is list and type(u_free) is list and type(C) is list and len(u_rail) == len(u_free) == len(C) == n
                and math.isfinite(sum(u_rail) + sum(u_free) + sum(C))):        # the FMU's inputs: one conversion
            u0, uf, Cr = np.array((u_rail, u_free, C), float)
        else:
            u0, uf, Cr = self._wheels("u_rail", u_rail), self._wheels("u_rail_free", u_free), self._wheels("C_rail", C)
        itg = self.integrator
        if h <= self.h_max * (1.0 + 1e-9):    # one substep, all wheels in contact: the rail in the Newton
            F0 = itg.F
            if itg.substep_with_rail(h, self.roughness_at(self.t) - u0, self.roughness_at(self.t + h), uf, Cr):
                self.t += h
                self.F_mean = 0.5 * (F0 + itg.F)
                self.contact_lost = np.zeros(self.n_wheels, bool)
                return itg.F
        start = self.get_state()

        def residual(u1):
            self.set_state(start)
            self.step(h, u0, u_rail_end=u1)
            return u1 - uf - Cr * self.F_mean

        x0 = uf + Cr * self.F_mean           # predictor: the last mean force
        g0 = residual(x0)
        # first secant point from the linearised contact: dF_mean/du1 ~ -k_H / 2 (trapezoid)
        k = 1.5 * np.cbrt(np.maximum(self.F_mean, 1.0)) / self.model.G
        x1 = x0 - g0 / (1.0 + 0.5 * Cr * k)
        for _ in range(max_iter):
            g1 = residual(x1)
            if np.all(np.abs(g1) <= tol_u):
                return self.integrator.F
            dg = g1 - g0
            slope = np.where(np.abs(dg) > 0.0, dg / np.where(x1 != x0, x1 - x0, 1.0), 1.0)
            slope = np.where(np.abs(slope) > 1e-6, slope, 1.0)
            x0, g0, x1 = x1, g1, x1 - g1 / slope
        raise ConvergenceError(f"interface coupling did not converge in {max_iter} iterations: "
                           f"max residual {np.abs(g1).max():.3g} m")

    def step_substeps(self, h: float, u_rail, u_free_w, Cp) -> np.ndarray:
        """Advance by h in K equal substeps against the rail's substep interface model (the rail
        FMU's u_free_sub, C_sub, wheel by wheel as its lists hold them): after substep m the rail
        is at

            u_m = u_free_w[i, m] + Σ_{j ≤ m} G[m, j] F_mean_j,   G[m, j] = Cp[i, m (m + 1) / 2 + j]

        (per wheel i; m, m/N) with F_mean_j the wheel's mean contact force over substep j.
        Substep m is then a step of :meth:`step_interface` with u_free = u_free_w[:, m] +
        Σ_{j < m} G[m, j] F_mean_j and C = G[m, m]; all K run in one call of the compiled kernel
        while every wheel stays in contact. Returns the mean forces per substep (N, shape (n, K));
        ``F_mean`` is their mean over h and ``contact_lost`` whether a wheel lost contact in any
        substep."""
        u_free_w, Cp = np.ascontiguousarray(u_free_w, dtype=float), np.ascontiguousarray(Cp, dtype=float)
        K = u_free_w.shape[1]
        if Cp.shape != (self.n_wheels, K * (K + 1) // 2) or u_free_w.shape[0] != self.n_wheels:
            raise ParameterError(f"the substep interface model has shapes {u_free_w.shape}, {Cp.shape}: must be "
                                 f"({self.n_wheels}, K) and ({self.n_wheels}, K (K + 1) / 2)")
        tau = h / K
        u = self._wheels("u_rail", u_rail)
        F_sub = np.empty((self.n_wheels, K))
        lost = np.zeros(self.n_wheels, bool)
        start = 0
        if tau <= self.h_max * (1.0 + 1e-9) and math.isfinite(u_free_w.sum() + Cp.sum()):
            r = self.roughness_seq(self.t + tau * np.arange(K + 1))
            start = self.integrator.substeps_with_rail(tau, r, u, u_free_w, Cp, F_sub)   # compiled: all at once
            if start:
                self.t += start * tau
                self._r_memo = ((self.t, r[start].copy()),)
        rows = [m * (m + 1) // 2 for m in range(K)]
        if start and start < K:            # the rail's position after the substeps done
            m = start - 1
            u = u_free_w[:, m] + np.einsum("ij,ij->i", Cp[:, rows[m]:rows[m] + m + 1], F_sub[:, :m + 1])
        for m in range(start, K):
            G_m = Cp[:, rows[m]:rows[m] + m + 1]             # G[m, 0..m] per wheel
            uf = u_free_w[:, m] + np.einsum("ij,ij->i", G_m[:, :m], F_sub[:, :m])
            C = G_m[:, m].copy()
            self.step_interface(tau, u, uf, C)
            F_sub[:, m] = self.F_mean
            lost |= self.contact_lost
            u = uf + C * self.F_mean
        self.F_mean = F_sub.sum(axis=1) / K            # = mean(axis=1), without its overhead
        self.contact_lost = lost
        return F_sub

    # ---- outputs ---------------------------------------------------------------------
    @property
    def F(self) -> np.ndarray:
        return self.integrator.F

    @property
    def z_wheel(self) -> np.ndarray:
        itg = self.integrator
        return itg.x[itg.wheel_dofs].copy()

    def carbody_accelerations(self) -> np.ndarray:
        return self.integrator.carbody_accelerations()

    def bogie_accelerations(self) -> np.ndarray:
        return self.integrator.bogie_accelerations()

    def car_accelerations(self) -> np.ndarray:
        """Per car (rows): carbody bounce, pitch, front bogie bounce, pitch, rear bogie bounce,
        pitch (m/s², rad/s²), from one evaluation of the accelerations."""
        itg = self.integrator
        if getattr(self, "_car_rows", (None,))[0] is not itg:
            # only these rows of (f - K q - C v)/m: no wheel DOF among them, so no contact force
            idx = np.hstack([itg._cb.reshape(-1, 2), itg._bg.reshape(-1, 4)])
            sel = idx.ravel()
            KC = np.hstack([itg.K[sel], itg.C[sel]]) * itg._minv[sel, None]
            self._car_rows = (itg, idx.shape, KC, itg.f[sel] * itg._minv[sel])
        _, shape, KC, f = self._car_rows
        return (f - KC @ itg.x).reshape(shape)

    def get_state(self) -> dict:
        return {"integrator": self.integrator.get_state(), "t": self.t, "F_mean": self.F_mean.copy(),
                "contact_lost": self.contact_lost.copy()}

    def set_state(self, state: dict) -> None:
        self.integrator.set_state(state["integrator"])
        self.t = float(state["t"])
        self.F_mean = np.array(state["F_mean"], float)
        self.contact_lost = np.array(state["contact_lost"], bool)


class ForceDrivenTrain:
    """The train without contact, driven by the contact forces: the vehicle FMU of the
    contact-in-track form (:mod:`curvedrail.models.contact_track` holds the contact and the roughness).

    ``params``: flat dict of FMI parameter values, as :class:`TrainModel` (the roughness and
    contact values only place the wheels at the start: in static equilibrium on a rigid, smooth
    rail). :meth:`step` holds the forces F (N) over the step (exact discretisation,
    :class:`~curvedrail.vehicle.ForceDrivenIntegrator`). Outputs: ``z_wheel``, ``v_wheel`` (m,
    m/s, positive down) and :meth:`car_accelerations`."""

    def __init__(self, params: dict, n_cars: int):
        self.params = p = validate(params)
        self.model = VehicleModel(train_from_parameters(p, n_cars))
        self.n_wheels, self.n_cars = self.model.n_wheels, int(n_cars)
        self.integrator = ForceDrivenIntegrator(self.model)
        m = self.model
        self._car_rows = np.hstack([m.carbody_dofs.reshape(-1, 2), m.bogie_dofs.reshape(-1, 4)])

    def static_wheel_loads(self) -> np.ndarray:
        return self.model.static_wheel_loads()

    def step(self, h: float, F) -> None:
        """Advance by h (s) with the contact forces F (N, one per wheel) held over the step."""
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ParameterError(f"step size h = {h!r} is invalid: must be > 0 (finite)")
        F = np.asarray(F, float)
        if F.shape != (self.n_wheels,):
            raise ParameterError(f"F has {F.size} values: must have {self.n_wheels} (one per wheel)")
        bad = ~np.isfinite(F)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(f"F[{i + 1}] = {float(F[i])!r} is invalid: must be a finite force in N")
        self.integrator.step(h, F)

    @property
    def z_wheel(self) -> np.ndarray:
        return self.integrator.z_wheel.copy()

    @property
    def v_wheel(self) -> np.ndarray:
        return self.integrator.v_wheel.copy()

    def car_accelerations(self) -> np.ndarray:
        """Per car (rows): carbody bounce, pitch, front bogie bounce, pitch, rear bogie bounce,
        pitch (m/s², rad/s²)."""
        return self.integrator.accelerations()[self._car_rows]

    def get_state(self) -> dict:
        return self.integrator.get_state()

    def set_state(self, state: dict) -> None:
        self.integrator.set_state(state)
