"""pythonfmu entry script of the whole-car vehicle FMU on both rails (contact-in-track form; no physics here).

The train on two rails without contact (curvedrail.models.two_rail_train.ForceDrivenTrain2s: bounce, pitch
and roll of carbodies, bogies and wheelsets, the load transfer of a curve with cant): the contact
forces of each rail come in from one CurvedRailTrackContact instance per rail, which holds the
Hertz contact and the roughness of its rail (docs/two-rails.md).

Variables (wheels i = 1..N per side from the front, left wheel i and right wheel i on one wheelset,
sides looking forwards; cars k = 1..n_cars, bogies j = 1, 2; displacements positive down, pitch
nose down, roll positive right side down):
  inputs      F_left[i], F_right[i]  contact force at wheel i of the left / right rail (N, pressing the
                          rail down), held over the step
  outputs     z_left[i], v_left[i], z_right[i], v_right[i]  displacement and velocity of the wheel's
                          contact point (m, m/s; the train starts in static equilibrium on rigid rails,
                          which the rail FMUs take as the static positions)
              car[k].a_carbody, car[k].a_pitch, car[k].bogie[j].a, car[k].bogie[j].a_pitch,
              car[k].phi_carbody, car[k].bogie[j].phi (rad), car[k].a_roll (rad/s2)
              Fy_left[i], Fy_right[i] (built with lateral = true) the quasi-static curving force of
                          wheel i on each rail's head (N, outward): its static load times a_nc / a_n
  parameters  as MetroTrainContact, and wheelset.b0, susp.b_*, the heights and roll inertias,
              curve.radius, curve.cant, curve.inner_side (curvedrail.models.two_rail_train.TWO_SIDED_PARAMETERS)
Status: an invalid parameter gives fmi2Fatal at fmi2ExitInitializationMode, a NaN/inf force
fmi2Discard at fmi2DoStep (logged).
"""
import json
from pathlib import Path

import curvedrail_fmi
curvedrail_fmi.join_package(__file__)   # before any curvedrail import: the FMUs of a process share it
from curvedrail._validate import ParameterError
from curvedrail.models.train_model import TRAIN_PARAMETERS, train_defaults
from curvedrail.vehicle.two_sided import NDOF_CAR_2S
from curvedrail.models.two_rail_train import TWO_SIDED_PARAMETERS, ForceDrivenTrain2s, two_sided_defaults
from curvedrail_fmi import ModelSlave, car_acceleration_rows

CONFIG = "MetroTrainTwoRails.json"
SIDES = ("left", "right")


class MetroTrainTwoRails(ModelSlave):
    author = "curvedrail contributors"
    description = ("Metro train on both rails (bounce, pitch and roll; load transfer in a canted curve) without "
                   "contact: each rail's contact forces in, its wheels' displacements out")
    version = "0.1.0"
    STATE = ("_F_left", "_F_right", "_z_left", "_v_left", "_z_right", "_v_right", "_acc", "_roll_acc")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = {}
        if self.resources and (Path(self.resources) / CONFIG).exists():
            cfg = json.loads((Path(self.resources) / CONFIG).read_text())
        nc = self.n_cars = int(cfg.get("n_cars", 1))
        n = self.n = 4 * nc
        self.p = {**train_defaults(), **two_sided_defaults()}
        self.p.update(cfg.get("parameters", {}))
        self.model = None
        try:
            start = ForceDrivenTrain2s(self.p, nc)
            out = [start.F_static_left, start.F_static_right, start.z_left, start.v_left, start.z_right,
                   start.v_right, *start.model.curving_forces(start.F_static_left, start.F_static_right)]
            out = [x.tolist() for x in out]
        except ParameterError:
            out = [[0.0] * n for _ in range(8)]
        Y_start = out[6:]
        out = out[:6]
        self._F_left, self._F_right, self._z_left, self._v_left, self._z_right, self._v_right = out
        self._acc = [0.0] * (9 * nc)       # per car: 6 accelerations of the vertical DOFs, 3 rolls
        self._roll_acc = [0.0] * nc
        for spec in TRAIN_PARAMETERS + TWO_SIDED_PARAMETERS:
            self.register_spec(spec, self.p)
        for side in SIDES:
            self.register_reals(f"F_{side}", getattr(self, f"_F_{side}"), f"Contact force at wheel {{i}} of the {side} "
                                "rail, positive pressing the rail down (pushing the wheel up), held over the step", "input")
        outs = []
        for side in SIDES:
            outs += [(f"z_{side}[{i + 1}]", f"Displacement of the contact point of wheel {i + 1} on the {side} rail, "
                      f"positive down", getattr(self, f"_z_{side}"), i) for i in range(n)]
            outs += [(f"v_{side}[{i + 1}]", f"Velocity of the contact point of wheel {i + 1} on the {side} rail, "
                      f"positive down", getattr(self, f"_v_{side}"), i) for i in range(n)]
        for k in range(nc):
            c, a = f"car[{k + 1}]", 9 * k
            outs += car_acceleration_rows(k + 1, self._acc, a)
            outs += [(f"{c}.phi_carbody", "Carbody roll relative to the track plane, positive right side down",
                      self._acc, a + 6)]
            outs += [(f"{c}.bogie[{j + 1}].phi", f"Bogie {j + 1} roll relative to the track plane, positive right "
                      f"side down", self._acc, a + 7 + j) for j in range(2)]
        for k in range(nc):
            outs.append((f"car[{k + 1}].a_roll", "Carbody roll acceleration, positive right side down", self._roll_acc, k))
        self.lateral = bool(cfg.get("lateral", False))
        if self.lateral:               # both planes: the quasi-static curving forces on each rail
            self._Fy_left, self._Fy_right = Y_start         # start values: those of the default parameters
            self.STATE = self.STATE + ("_Fy_left", "_Fy_right")
            for side in SIDES:
                outs += [(f"Fy_{side}[{i + 1}]", f"Lateral force of wheel {i + 1} on the head of the {side} rail, "
                          f"positive towards the outside of the curve: its static load times a_nc / a_n (set at the "
                          f"end of initialisation)", getattr(self, f"_Fy_{side}"), i) for i in range(n)]
        self.register_outputs(outs)

    def _publish(self):
        m, mod = self.model, self.model.model
        self._z_left[:], self._v_left[:] = m.z_left.tolist(), m.v_left.tolist()
        self._z_right[:], self._v_right[:] = m.z_right.tolist(), m.v_right.tolist()
        acc = m.integrator.accelerations()
        q = m.integrator.x[:mod.ndof]
        vals = []
        for k in range(self.n_cars):
            base = NDOF_CAR_2S * k
            vals += acc[base:base + 6].tolist()
            vals += [float(q[mod.carbody_roll_dofs[k]])] + q[mod.bogie_roll_dofs[2 * k:2 * k + 2]].tolist()
        self._acc[:] = vals
        self._roll_acc[:] = acc[mod.carbody_roll_dofs].tolist()

    def exit_initialization_mode(self):
        try:
            self.model = ForceDrivenTrain2s(self.p, self.n_cars)
        except ParameterError as exc:
            self.log_error(f"invalid parameter: {exc}")
            raise
        if self.lateral:
            m = self.model
            Y = m.model.curving_forces(m.F_static_left, m.F_static_right)
            self._Fy_left[:], self._Fy_right[:] = Y[0].tolist(), Y[1].tolist()
        self._publish()

    def do_step(self, current_time, step_size):
        try:
            self.model.step(step_size, self._F_left, self._F_right)
        except ParameterError as exc:
            self.log_error(f"t = {current_time:.9g} s: {exc}")
            return False
        self._publish()
        return True
