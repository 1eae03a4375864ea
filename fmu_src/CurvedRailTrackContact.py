"""pythonfmu entry script of the rail FMU in the contact-in-track form (no physics here).

The rail holds the wheel-rail Hertz contact and the combined roughness and solves them with the
rail in every internal step (curvedrail.models.contact_track): wheel motion in, contact force out, so
that a plain fixed-step master (Jacobi, Gauss-Seidel) stays stable.

Variables (wheels i = 1..N from the front of the train; displacements positive down):
  inputs      z_wheel[i], v_wheel[i]  displacement and velocity of wheel i at its contact point (m, m/s);
                          within a step the wheel moves along z_wheel + v_wheel (t - t_start); the
                          values at the first step are taken as the static positions
  outputs     F[i]        contact force at wheel i, mean over the last step (N, pressing the rail down)
              F_end[i]    contact force at wheel i at the end of the last step (N)
              u[i], v[i]  rail displacement and velocity under wheel i (m, m/s)
              contact_lost[i]  1 if wheel i was out of contact during the last step, else 0
              obs.u, obs.v, obs.a  at the fixed observation point (m, m/s, m/s2)
  parameters  as CurvedRailTrack (speed, track.*, rail.*, support.type, pad.*, sleeper.mass,
              ballast.*, wheel.s0[i], obs.s, solver.*) and wheel.F_static[i] (static wheel loads,
              N), wheel.radius, contact.tread (Zhai's Hertz constant), roughness.* (as MetroTrain)
  lateral     (built with lateral = true: the rail in both planes) Fy[i] in: lateral force on the
              head at wheel i (N, outward, held over the step); uy[i], phi[i] out: the head's lateral
              displacement (m, outward) and the twist under wheel i (summed when first read after a
              step); obs.uy, obs.vy, obs.ay out; the parameters of track_model.LATERAL_PARAMETERS
Defaults and the number of wheels come from CurvedRailTrackContact.json in the resources folder.
Status: an invalid parameter makes fmi2ExitInitializationMode return fmi2Fatal (logged); a NaN/inf
input or a step that is not a multiple of the internal step makes fmi2DoStep return fmi2Discard.
"""
import json
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial

import curvedrail_fmi
curvedrail_fmi.join_package(__file__)   # before any curvedrail import: the FMUs of a process share it
import curvedrail.track.periodic
from curvedrail._validate import ParameterError
from curvedrail.errors import CurvedRailError
from curvedrail.models.contact_track import CONTACT_PARAMETERS, ContactTrack, contact_defaults
from curvedrail.models.track_model import LATERAL_PARAMETERS, RAIL_PARAMETERS, TrackUnderTrain, lateral_defaults, rail_defaults
from curvedrail_fmi import ModelSlave

CONFIG = "CurvedRailTrackContact.json"
curvedrail.track.periodic.THREADS = 1          # no worker threads inside a host's interpreter


class CurvedRailTrackContact(ModelSlave):
    author = "curvedrail contributors"
    description = ("Flexible curved rail on periodic discrete supports with the wheel-rail Hertz contact and roughness "
                   "inside: wheel displacements in, contact forces out (for any fixed-step master)")
    version = "0.1.0"
    STATE = ("_F", "_F_end", "_u", "_v", "_lost", "_obs")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = {}
        if self.resources and (Path(self.resources) / CONFIG).exists():
            cfg = json.loads((Path(self.resources) / CONFIG).read_text())
        n = self.n = int(cfg.get("n_wheels", 4))
        self.p = rail_defaults(n)
        self.p.update({f"wheel.F_static[{i}]": 70e3 for i in range(1, n + 1)})
        self.c = contact_defaults()
        self.lateral = bool(cfg.get("lateral", False))
        if self.lateral:
            self.p.update(lateral_defaults(False))
        for key, value in cfg.get("parameters", {}).items():
            (self.c if key in self.c else self.p)[key] = value
        self.p["lateral"] = int(self.lateral)         # the build's, not a parameter: it shapes the variables
        F0 = [float(self.p[f"wheel.F_static[{i}]"]) for i in range(1, n + 1)]
        self._z, self._vz = [0.0] * n, [0.0] * n
        self._F, self._F_end = list(F0), list(F0)
        self._u, self._v, self._lost = [0.0] * n, [0.0] * n, [0.0] * n
        self._obs = [0.0, 0.0, 0.0]
        self.model = None
        self._cache_dirs = [Path(self.resources) / "greens"] if self.resources else []
        for spec in RAIL_PARAMETERS:
            self.register_parameter(spec.name, self.p, spec.description, "int" if spec.integer else "real")
        for i in range(1, n + 1):
            self.register_parameter(f"wheel.s0[{i}]", self.p, f"Position of wheel {i} at t = 0 (arc length)")
        for i in range(1, n + 1):
            self.register_parameter(f"wheel.F_static[{i}]", self.p, f"Static load of wheel {i} (N): the rail is "
                                                                     f"preloaded with it and the contact starts there")
        for spec in CONTACT_PARAMETERS:
            self.register_spec(spec, self.c)
        C, V, I = Fmi2Causality, Fmi2Variability, Fmi2Initial
        for name, lst, desc in (("z_wheel", self._z, "Displacement of wheel {i} at its contact point, positive down "
                                                     "(any origin: its value at the start is the static position)"),
                                ("v_wheel", self._vz, "Velocity of wheel {i} at its contact point, positive down")):
            self.register_reals(name, lst, desc, "input")
        outs = (("F", self._F, "Contact force at wheel {i}, mean over the last step, positive pressing the rail down"),
                ("F_end", self._F_end, "Contact force at wheel {i} at the end of the last step"),
                ("u", self._u, "Rail displacement under wheel {i}, positive down"),
                ("v", self._v, "Rail velocity under wheel {i} (mean over the last internal step), positive down"),
                ("contact_lost", self._lost, "1 if wheel {i} was out of contact during the last step, else 0"))
        for name, lst, desc in outs:
            self.register_reals(name, lst, desc)
        for k, (name, what) in enumerate((("obs.u", "displacement"), ("obs.v", "velocity"), ("obs.a", "acceleration"))):
            self.register_variable(Real(name, causality=C.output, variability=V.continuous, initial=I.exact,
                                        description=f"Rail vertical {what} at the observation point obs.s, positive down",
                                        getter=self._get(self._obs, k)))
        if self.lateral:
            self._register_lateral(cfg)

    def _register_lateral(self, cfg):
        """The rail in both planes: Fy[i] in; uy[i], phi[i] (summed on first read after a step),
        obs.uy, obs.vy, obs.ay out; LATERAL_PARAMETERS."""
        C, V, I, n = Fmi2Causality, Fmi2Variability, Fmi2Initial, self.n
        self._Fy = [float(x) for x in cfg.get("static_lateral_forces", [0.0] * n)]
        self._uy, self._phi, self._obs_lat = [0.0] * n, [0.0] * n, [0.0] * 3
        self._lat_stale = False
        self.STATE = self.STATE + ("_Fy", "_uy", "_phi", "_obs_lat", "_lat_stale")
        for spec in LATERAL_PARAMETERS:
            self.register_parameter(spec.name, self.p, spec.description)
        self.register_reals("Fy", self._Fy, "Lateral force on the rail head at wheel {i}, positive towards the "
                            "outside of the curve, held over the step", "input")
        for name, lst, desc in (("uy", self._uy, "Lateral displacement of the rail head under wheel {i}, positive "
                                                 "towards the outside of the curve"),
                                ("phi", self._phi, "Rail twist under wheel {i}, positive moving the head outward")):
            self.register_reals(name, lst, desc, before=self._lateral_outputs)
        for k, (name, what) in enumerate((("obs.uy", "displacement"), ("obs.vy", "velocity"),
                                          ("obs.ay", "acceleration"))):
            self.register_variable(Real(name, causality=C.output, variability=V.continuous, initial=I.exact,
                                        description=f"Lateral {what} of the rail head at the observation point obs.s, "
                                                    f"positive towards the outside of the curve",
                                        getter=self._get(self._obs_lat, k)))

    def _lateral_outputs(self):
        """uy, phi of the last step (summed from the force history on the first read after it)."""
        if not self._lat_stale:
            return
        tr = self.model.track
        tr.gather_outputs()
        self._uy[:], self._phi[:] = tr.uy.tolist(), tr.phi.tolist()
        self._lat_stale = False

    def _get_fmu_state(self):
        if self.lateral:
            self._lateral_outputs()
        return super()._get_fmu_state()

    def _publish(self):
        m = self.model
        self._F[:] = m.F_mean.tolist()
        self._F_end[:] = m.F.tolist()
        self._u[:] = m.u.tolist()
        self._v[:] = m.v.tolist()
        self._lost[:] = m.contact_lost.astype(float).tolist()
        self._obs[:] = list(m.obs)
        if self.lateral:
            self._obs_lat[:] = m.track.obs_lateral.tolist()
            self._lat_stale = True

    # -- FMI -------------------------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            track = TrackUnderTrain(self.p, self.n, self._cache_dirs + [None])
            if self.lateral:
                track.set_lateral_forces(self._Fy)
            F0 = [self.p[f"wheel.F_static[{i}]"] for i in range(1, self.n + 1)]
            self.model = ContactTrack.from_parameters(track, F0, self.c, self.resources)
        except ParameterError as exc:
            self.log_error(f"invalid parameter: {exc}")
            raise
        self._publish()
        info = self.model.track.table.info
        self.log_info(f"rail with contact: dt = {self.model.dt:.6g} s, memory {info['memory_s']:.3g} s, "
                      f"{info['pairs_kept']} wheel pairs, source {info.get('cache', 'computed')}")

    def do_step(self, current_time, step_size):
        try:
            if self.lateral:
                self.model.track.set_lateral_forces(self._Fy)      # held over the step
            self.model.step(step_size, self._z, self._vz)
        except CurvedRailError as exc:   # bad input or no convergence: fmi2Discard
            self.log_error(f"t = {current_time:.9g} s: {exc}")
            return False
        self._publish()
        return True
