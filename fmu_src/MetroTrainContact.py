"""pythonfmu entry script of the vehicle FMU in the contact-in-track form (no physics here).

The train without contact (curvedrail.models.train_model.ForceDrivenTrain): the contact forces come in
from the rail FMU CurvedRailTrackContact, which holds the Hertz contact and the roughness.

Variables (wheels i = 1..N from the front, cars k = 1..n_cars, bogies j = 1, 2 front to rear;
displacements, velocities and accelerations positive down, pitch positive nose down):
  inputs      F[i]        contact force at wheel i (N, pressing the rail down, pushing the wheel up),
                          held over the step
  outputs     z_wheel[i], v_wheel[i]  displacement and velocity of wheel i (m, m/s; origin: wheel on
                          an undeflected smooth rail with zero force; the train starts in static
                          equilibrium on a rigid rail, which the rail FMU takes as the static position)
              car[k].a_carbody, car[k].a_pitch, car[k].bogie[j].a, car[k].bogie[j].a_pitch
  parameters  as MetroTrain (car.*, bogie.*, wheelset.mass, wheel.radius, susp.*, contact.tread,
              gravity; speed, s_front, roughness.*, solver.h_max are listed for a common parameter
              set and not used)
Status: an invalid parameter gives fmi2Fatal at fmi2ExitInitializationMode, a NaN/inf force
fmi2Discard at fmi2DoStep (logged).
"""
import json
from pathlib import Path

import curvedrail_fmi
curvedrail_fmi.join_package(__file__)   # before any curvedrail import: the FMUs of a process share it
from curvedrail._validate import ParameterError
from curvedrail.models.train_model import TRAIN_PARAMETERS, ForceDrivenTrain, train_defaults
from curvedrail_fmi import ModelSlave, car_acceleration_rows

CONFIG = "MetroTrainContact.json"


class MetroTrainContact(ModelSlave):
    author = "curvedrail contributors"
    description = ("Vertical metro train model (Zhai 10-DOF cars, one rail) without contact: contact forces in, "
                   "wheel displacements out (for the rail FMU with the contact inside)")
    version = "0.1.0"
    STATE = ("_F", "_z", "_vz", "_acc")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = {}
        if self.resources and (Path(self.resources) / CONFIG).exists():
            cfg = json.loads((Path(self.resources) / CONFIG).read_text())
        nc = self.n_cars = int(cfg.get("n_cars", 1))
        n = self.n = 4 * nc
        self.p = train_defaults()
        self.p.update(cfg.get("parameters", {}))
        self.model = None
        try:
            start = ForceDrivenTrain(self.p, nc)
            loads, z = start.static_wheel_loads().tolist(), start.z_wheel.tolist()
        except ParameterError:
            loads, z = [0.0] * n, [0.0] * n
        self._F, self._z, self._vz = list(loads), list(z), [0.0] * n
        self._acc = [0.0] * (6 * nc)
        for spec in TRAIN_PARAMETERS:
            self.register_spec(spec, self.p)
        self.register_reals("F", self._F, "Contact force at wheel {i}, positive pressing the rail down (pushing the "
                            "wheel up), held over the step", "input")
        self.register_reals("z_wheel", self._z, "Displacement of wheel {i} at its contact point, positive down")
        self.register_reals("v_wheel", self._vz, "Velocity of wheel {i}, positive down")
        self.register_outputs([row for k in range(nc) for row in car_acceleration_rows(k + 1, self._acc, 6 * k)])

    def _publish(self):
        m = self.model
        self._z[:] = m.z_wheel.tolist()
        self._vz[:] = m.v_wheel.tolist()
        self._acc[:] = m.car_accelerations().ravel().tolist()

    def exit_initialization_mode(self):
        try:
            self.model = ForceDrivenTrain(self.p, self.n_cars)
        except ParameterError as exc:
            self.log_error(f"invalid parameter: {exc}")
            raise
        self._publish()

    def do_step(self, current_time, step_size):
        try:
            self.model.step(step_size, self._F)
        except ParameterError as exc:
            self.log_error(f"t = {current_time:.9g} s: {exc}")
            return False
        self._publish()
        return True
