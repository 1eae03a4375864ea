"""pythonfmu entry script of the vehicle FMU: FMI variables <-> curvedrail.models.train_model (no physics here).

Variables (wheels i = 1..N numbered from the front of the train, cars k = 1..n_cars, bogies j = 1, 2
front to rear; displacements, velocities and accelerations positive down, pitch positive nose down):
  inputs      u_rail[i], v_rail[i]   rail displacement and velocity under wheel i (m, m/s)
              u_rail_free[i], C_rail[i]  optional interface model of the rail for the coming step (m, m/N):
                                     with every C_rail > 0 the contact is solved together with
                                     u(t + h) = u_rail_free + C_rail F_mean (implicit coupling)
  outputs     F[i]                   contact force at wheel i at the end of the step (N, positive pressing the rail down)
              F_mean[i]              mean contact force over the last step (N)
              z_wheel[i]             wheel displacement (m)
              contact_lost[i]        1 if wheel i was out of contact during the last step, else 0
              Fy[i]                  (built with lateral outputs) lateral force of wheel i on the rail head (N,
                                     towards the outside of the curve): the quasi-static curving force
                                     Q_i a_nc / g, a_nc = V^2 track.curvature - g track.cant / track.rail_distance
                                     (curvedrail.vehicle.curving), constant over the run
              car[k].a_carbody, car[k].a_pitch            carbody bounce (m/s2) and pitch (rad/s2) acceleration
              car[k].bogie[j].a, car[k].bogie[j].a_pitch  bogie bounce (m/s2) and pitch (rad/s2) acceleration
  parameters  car.*, bogie.*, wheelset.mass, wheel.radius, susp.*, contact.tread, gravity, speed, s_front,
              roughness.*, solver.h_max  (see curvedrail.models.train_model.TRAIN_PARAMETERS)
              track.curvature, track.cant, track.rail_distance  (built with lateral outputs)
              coupling.substeps, rail_own.*  (built with substeps: the substep interface, and the
                                     rail's own-kernel table that replaces the C_rail_sub inputs)
The number of cars and the default values come from MetroTrain.json in the resources folder
({"n_cars": ..., "parameters": {...}}, written by the builder). The rail inputs at the end of
initialization are the static rail displacements under the wheels: the train starts in static
equilibrium on them. Within a step the rail displacement is u_rail + v_rail (t - t_start).
Status on failure: an invalid parameter makes fmi2ExitInitializationMode return fmi2Fatal
(exception) with the message logged; a NaN/inf input makes fmi2DoStep return fmi2Discard with
the message logged at error level.
"""
import json
from pathlib import Path

import numpy as np

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial

import curvedrail_fmi
curvedrail_fmi.join_package(__file__)   # before any curvedrail import: the FMUs of a process share it
from curvedrail import kernels
from curvedrail._validate import ParameterError
from curvedrail.errors import CurvedRailError
from curvedrail.models.packing import own_compliance_lookup
from curvedrail.models.train_model import (CURVING_PARAMETERS, TRAIN_PARAMETERS, TrainModel, curving_defaults, curving_forces,
                                    train_defaults)
from curvedrail_fmi import ModelSlave, car_acceleration_rows

CONFIG = "MetroTrain.json"


class MetroTrain(ModelSlave):
    author = "curvedrail contributors"
    description = "Vertical metro train model (Zhai 10-DOF cars, one rail) with Hertz contact: rail displacements in, contact forces out"
    version = "0.1.0"
    STATE = ("_u", "_v", "_F", "_F_mean", "_z", "_lost", "_acc", "_u_free", "_C")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = {}
        if self.resources and (Path(self.resources) / CONFIG).exists():
            cfg = json.loads((Path(self.resources) / CONFIG).read_text())
        self.n_cars = int(cfg.get("n_cars", 1))
        self.n = 4 * self.n_cars
        self.p = train_defaults()
        self.p.update(cfg.get("parameters", {}))
        self.model = None
        self._t_start, self._own_table = 0.0, None
        n, nc = self.n, self.n_cars
        self._u = [0.0] * n
        self._v = [0.0] * n
        loads = TrainModel(self.p, nc).static_wheel_loads() if _valid(self.p, nc) else [0.0] * n
        self._F = [float(x) for x in loads]
        self._F_mean = list(self._F)
        self._z = [0.0] * n
        self._lost = [0.0] * n
        self._acc = [0.0] * (6 * nc)     # per car: carbody a, pitch, bogie 1 a, pitch, bogie 2 a, pitch
        for spec in TRAIN_PARAMETERS:
            self.register_spec(spec, self.p)
        self.register_reals("u_rail", self._u, "Rail displacement under wheel {i}, positive down", "input")
        self.register_reals("v_rail", self._v, "Rail velocity under wheel {i}, positive down", "input")
        self._u_free = [0.0] * n
        self._C = [0.0] * n
        self.register_reals("u_rail_free", self._u_free, "Rail interface model: rail displacement under wheel {i} at "
                            "the end of the step without its own force, positive down", "input")
        self.register_reals("C_rail", self._C, "Rail interface model: compliance under wheel {i} over the step (0: not "
                            "connected, explicit coupling)", "input")
        self.register_reals("F", self._F, "Contact force at wheel {i} (end of step), positive pressing the rail down")
        self.register_reals("F_mean", self._F_mean, "Contact force at wheel {i}, mean over the last step")
        self.register_reals("z_wheel", self._z, "Displacement of wheel {i}, positive down")
        self.register_reals("contact_lost", self._lost, "1 if wheel {i} lost contact during the last step, else 0")
        self.register_outputs([row for k in range(nc) for row in car_acceleration_rows(k + 1, self._acc, 6 * k)])
        self._register_curving(bool(cfg.get("lateral", False)), cfg.get("curving", {}))
        self._register_substep_variables(int(cfg.get("substeps", 0)))
        self._register_own_table(int(cfg.get("own_table_rows", 0)) if self.K_sub else 0)
        kernels.load("vehicle")   # load the compiled contact kernel now (numba's start-up), not in a step

    def _register_curving(self, lateral: bool, values: dict):
        """Built with lateral outputs: the parameters CURVING_PARAMETERS (defaults from the build
        config) and the outputs Fy[i], the quasi-static curving forces (set at the end of
        initialisation; their start values from the defaults)."""
        self.lateral = lateral
        if not lateral:
            return
        self.p_curving = {**curving_defaults(), **values}
        try:
            Y = curving_forces(self.p, self.p_curving, self.n_cars).tolist()
        except ParameterError:
            Y = [0.0] * self.n
        self._Fy = [float(x) for x in Y]
        self.STATE = self.STATE + ("_Fy",)
        for spec in CURVING_PARAMETERS:
            self.register_spec(spec, self.p_curving)
        self.register_reals("Fy", self._Fy, "Lateral force of wheel {i} on the rail head, towards the outside of the "
                            "curve: the quasi-static curving force")

    def _register_substep_variables(self, K):
        """The substep interface for a communication step of K internal steps of the rail (K from
        the build config; none if 0), active with the parameter coupling.substeps = K: inputs
        u_rail_free_sub[i,k], C_rail_sub[i,k,j] (j <= k; the rail FMU's u_free_sub, C_sub), output
        F_sub[i,k] (mean force over substep k). Lists are wheel-major, C_rail_sub row by row."""
        self.K_sub = K
        self._substeps_param = 0         # not in self.p: TrainModel accepts its own parameters only
        self._substeps = 0
        if K <= 0:
            return
        n, C, V = self.n, Fmi2Causality, Fmi2Variability
        self.register_variable(Integer("coupling.substeps", causality=C.parameter, variability=V.fixed,
                                       initial=Fmi2Initial.exact,
                                       description=f"Substeps of a communication step against the rail's substep "
                                                   f"interface model (u_rail_free_sub, C_rail_sub in; F_sub out): "
                                                   f"0 (off) or {K}",
                                       getter=lambda: self._substeps_param,
                                       setter=lambda value: setattr(self, "_substeps_param", int(value))))
        self._u_free_sub = [0.0] * (n * K)
        self._C_sub = [0.0] * (n * K * (K + 1) // 2)
        self._F_sub = [x for x in self._F for _ in range(K)]
        self.STATE = self.STATE + ("_u_free_sub", "_C_sub", "_F_sub", "_substeps")
        self.register_reals("u_rail_free_sub", self._u_free_sub, "Rail substep interface model: rail displacement "
                            "under wheel {i} after substep {k} without its own force over the step", "input", shape=(n, K))
        self.register_packed("C_rail_sub", self._C_sub, n, K, "Rail substep interface model: displacement under wheel "
                             "{i} after substep {k} per unit own mean force over substep {j}", "input")
        self.register_reals("F_sub", self._F_sub, "Contact force at wheel {i}, mean over substep {k} of the last step "
                            "(coupling.substeps > 0)", shape=(n, K))

    def _register_own_table(self, M):
        """Parameters rail_own.M, rail_own.dt, rail_own.phase0[i], rail_own.C[p,l] (p <= M from the
        build config, l <= K): the rail FMU's own-kernel table (its calculated parameters own.*,
        copied once by the master). With rail_own.M > 0 the vehicle builds the substep model's
        compliances C_rail_sub of every step from it (curvedrail.models.packing.own_compliance_lookup) and
        its C_rail_sub inputs are not used; with 0 (the default) they are."""
        self.M_own, self._own = M, {"M": 0, "dt": 0.0}
        if M <= 0:
            return
        n, K, V = self.n, self.K_sub, Fmi2Variability
        self._own_phase0, self._own_C = [0] * n, [0.0] * (M * K)
        own = self._own

        def param(cls, name, desc, getter, setter):
            self.register_variable(cls(name, causality=Fmi2Causality.parameter, variability=V.fixed,
                                       initial=Fmi2Initial.exact, description=desc, getter=getter, setter=setter))
        param(Integer, "rail_own.M", f"Rows of the rail's own-kernel table rail_own.C (the rail FMU's own.M, at most "
              f"{M}); 0: use the inputs C_rail_sub", lambda: own["M"], lambda x: own.__setitem__("M", int(x)))
        param(Real, "rail_own.dt", "Internal time step of the rail's own-kernel table (the rail FMU's own.dt)",
              lambda: own["dt"], lambda x: own.__setitem__("dt", float(x)))
        for i in range(n):
            param(Integer, f"rail_own.phase0[{i + 1}]", f"Row of wheel {i + 1} in the own-kernel table at the start "
                  f"(the rail FMU's own.phase0[{i + 1}])", self._get(self._own_phase0, i), self._set(self._own_phase0, i))
        for q in range(M):
            for lag in range(K):
                param(Real, f"rail_own.C[{q + 1},{lag + 1}]", f"The rail FMU's own.C[{q + 1},{lag + 1}]",
                      self._get(self._own_C, q * K + lag), self._set(self._own_C, q * K + lag))

    def _check_own_table(self):
        """(lookup k0 -> C_rail_sub packed, rail_own.dt) of the own-kernel table, or None if
        rail_own.M = 0; bad values raise ParameterError."""
        M = self._own["M"]
        if not self.M_own or M == 0:
            return None
        if M != self.M_own:
            raise ParameterError(f"rail_own.M = {M!r} is invalid: must be 0 or {self.M_own} (the FMU's build)")
        dt = self._own["dt"]
        if not dt > 0.0:
            raise ParameterError(f"rail_own.dt = {dt!r} is invalid: must be > 0 (s) with rail_own.M > 0")
        phase0 = np.array(self._own_phase0, dtype=np.int64)
        if phase0.min() < 0 or phase0.max() >= M:
            i = int(np.flatnonzero((phase0 < 0) | (phase0 >= M))[0])
            raise ParameterError(f"rail_own.phase0[{i + 1}] = {int(phase0[i])} is invalid: must be in [0, {M - 1}]")
        T = np.array(self._own_C).reshape(M, self.K_sub)
        if not T[:, 0].min() > 0.0:
            raise ParameterError("rail_own.C[p,1] must be > 0 (the rail's own-kernel table copied) with rail_own.M > 0")
        return own_compliance_lookup(T, phase0), dt

    # -- variable plumbing ---------------------------------------------------------------------
    def _publish(self):
        m = self.model
        self._F[:] = m.F.tolist()
        self._F_mean[:] = m.F_mean.tolist()
        self._z[:] = m.z_wheel.tolist()
        self._lost[:] = m.contact_lost.astype(float).tolist()
        self._acc[:] = m.car_accelerations().ravel().tolist()

    # -- FMI -------------------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t_start = float(start_time)

    def exit_initialization_mode(self):
        try:
            self.model = TrainModel(self.p, self.n_cars, self.resources)
            self.model.initialize(list(self._u))
            K = self._substeps_param
            if K not in (0, self.K_sub):
                raise ParameterError(f"coupling.substeps = {K!r} is invalid: must be 0 or {self.K_sub} (the FMU's build)")
            self._substeps = K
            self._own_table = self._check_own_table() if K else None
            if self.lateral:
                self._Fy[:] = curving_forces(self.model.params, self.p_curving, self.n_cars).tolist()
        except ParameterError as exc:
            self.log_error(f"invalid parameter: {exc}")
            raise
        self._publish()
        self._kernel_logged = False
        if self.K_sub:   # the diagonal C_rail_sub[i,k,k] in a wheel's row of the list
            self._diag = np.array([k * (k + 1) // 2 + k for k in range(self.K_sub)])

    def _log_kernel(self, substep):
        if not self._kernel_logged and substep <= self.model.h_max * (1 + 1e-9):
            self._kernel_logged = True   # the kernel is loaded (compiled once per machine) by the first such step
            kernel = kernels.load("vehicle")
            self.log_info("contact substeps against the rail's interface model: " + (
                f"compiled kernel ({kernel.__file__})" if kernel is not None else f"numpy ({kernels.reason_unavailable})"))

    def do_step(self, current_time, step_size):
        try:
            if self._substeps:       # the rail's substep interface model: implicit contact in every substep
                K = self._substeps
                if self._own_table is not None:      # C_rail_sub from the rail's own-kernel table
                    lookup, dt = self._own_table
                    if abs(step_size - K * dt) > 1e-9 * step_size:
                        raise ParameterError(f"step_size = {step_size!r} is invalid: with coupling.substeps = {K} "
                                             f"it must be {K} steps of rail_own.dt ({K * dt!r} s)")
                    Cp = lookup(round((current_time - self._t_start) / dt))
                else:
                    Cp = np.array(self._C_sub).reshape(self.n, -1)
                    if not Cp[:, self._diag].min() > 0.0:
                        raise ParameterError("C_rail_sub[i,k,k] must be > 0 (the rail's substep interface model "
                                             "connected) with coupling.substeps > 0")
                F_sub = self.model.step_substeps(step_size, self._u, np.array(self._u_free_sub).reshape(self.n, K), Cp)
                self._F_sub[:] = F_sub.ravel().tolist()
                self._log_kernel(step_size / K)
            elif min(self._C) > 0.0:   # the rail's interface model is connected: implicit contact
                self.model.step_interface(step_size, self._u, self._u_free, self._C)
                self._log_kernel(step_size)
            else:
                self.model.step(step_size, self._u, self._v)
        except CurvedRailError as exc:   # bad input or no convergence: fmi2Discard
            self.log_error(f"t = {current_time:.9g} s: {exc}")
            return False
        self._publish()
        return True


def _valid(p, n_cars) -> bool:
    try:
        TrainModel(p, n_cars)
        return True
    except ParameterError:
        return False
