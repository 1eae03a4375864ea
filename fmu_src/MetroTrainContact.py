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

from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial

import curvedrail_fmi
curvedrail_fmi.join_package(__file__)   # before any curvedrail import: the FMUs of a process share it
from curvedrail._validate import ParameterError
from curvedrail.models.train_model import TRAIN_PARAMETERS, ForceDrivenTrain, train_defaults
from curvedrail_fmi import ModelSlave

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
        C, V, I = Fmi2Causality, Fmi2Variability, Fmi2Initial
        for spec in TRAIN_PARAMETERS:
            self.register_spec(spec, self.p)
        for i in range(n):
            self.register_variable(Real(f"F[{i + 1}]", causality=C.input, variability=V.continuous,
                                        description=f"Contact force at wheel {i + 1}, positive pressing the rail down "
                                                    f"(pushing the wheel up), held over the step",
                                        getter=self._get(self._F, i), setter=self._set(self._F, i)))
        outs = [(f"z_wheel[{i + 1}]", f"Displacement of wheel {i + 1} at its contact point, positive down", self._z, i)
                for i in range(n)]
        outs += [(f"v_wheel[{i + 1}]", f"Velocity of wheel {i + 1}, positive down", self._vz, i) for i in range(n)]
        for k in range(nc):
            c = f"car[{k + 1}]"
            outs += [(f"{c}.a_carbody", "Carbody bounce acceleration, positive down", self._acc, 6 * k),
                     (f"{c}.a_pitch", "Carbody pitch acceleration, positive nose down", self._acc, 6 * k + 1)]
            for j in range(2):
                outs += [(f"{c}.bogie[{j + 1}].a", f"Bogie {j + 1} bounce acceleration, positive down", self._acc,
                          6 * k + 2 + 2 * j),
                         (f"{c}.bogie[{j + 1}].a_pitch", f"Bogie {j + 1} pitch acceleration, positive nose down",
                          self._acc, 6 * k + 3 + 2 * j)]
        for name, desc, lst, i in outs:
            self.register_variable(Real(name, causality=C.output, variability=V.continuous, initial=I.exact,
                                        description=desc, getter=self._get(lst, i)))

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
