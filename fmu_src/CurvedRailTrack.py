"""pythonfmu entry script of the rail FMU: FMI variables <-> curvedrail.models.track_model (no physics here).

Variables (wheels i = 1..N numbered from the front of the train; positions are arc lengths):
  inputs      F[i]      contact force on the rail at wheel i (N, positive pressing the rail down)
  outputs     u[i], v[i]  rail displacement and velocity under wheel i (m, m/s, positive down; with
                          eccentric contact wheel.e[i] != 0 that of the contact point)
              phi[i]    rail twist under wheel i (rad), when built with roll outputs (or lateral)
  lateral     (built with lateral = true: the rail in both planes, docs/physics-lateral.md)
              Fy[i] in  lateral force on the rail head at wheel i (N, positive towards the outside of
                        the curve); uy[i] out: the head's lateral displacement under wheel i (m,
                        outward); phi[i] out: the twist (rad, positive moving the head outward);
                        obs.uy, obs.vy, obs.ay (and obs.*y_sub[k]) out: the head's lateral motion at obs.s;
                        parameters rail.lateral_shear_coef, rail.head_height, rail.foot_height,
                        support.lateral_*, support.longitudinal_*, ballast.lateral_*;
                        the interface model's lateral part uy_free[i], C_yy[i], C_zy[i], C_yz[i]
                        (and C_zy_sub[i,k], C_yz_sub[i,k] with substeps): see _register_lateral_interface
              u_free[i], C[i]  interface model of the next step: u[i] at its end = u_free[i] + C[i] F[i]
              u_free2[i], C2_lag1[i], C2[i]  the same two steps ahead (for a pipelined master)
              obs.u, obs.v, obs.a  at the fixed observation point (m, m/s, m/s2, positive down)
              (built with substeps K: F_sub in; u_sub, u_free_sub, C_sub, u_next, u_free_sub_next,
              C_sub_next, obs.*_sub out; calculated parameters own.*: the own-kernel table)
  parameters  speed, track.*, rail.*, support.type, pad.*, sleeper.mass, ballast.*, wheel.s0[i],
              obs.s, solver.*  (see curvedrail.models.track_model.RAIL_PARAMETERS)
The number of wheels and the default values come from CurvedRailTrack.json in the resources
folder (written by `curvedrail build-fmus`). Status on failure: an invalid parameter makes
fmi2ExitInitializationMode return fmi2Fatal (pythonfmu turns exceptions into fmi2Fatal) with the
message in the log; a NaN/inf input force or a step size that is not a multiple of the internal
step makes fmi2DoStep return fmi2Discard with the message logged at error level.
"""
import json
from pathlib import Path

import numpy as np

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial

import curvedrail_fmi
curvedrail_fmi.join_package(__file__)   # before any curvedrail import: the FMUs of a process share it
import curvedrail.track.periodic
from curvedrail._validate import ParameterError
from curvedrail.models.packing import pack_rows
from curvedrail.models.track_model import (LATERAL_PARAMETERS, RAIL_PARAMETERS, TrackUnderTrain, lateral_defaults,
                                   rail_defaults)
from curvedrail_fmi import ModelSlave

CONFIG = "CurvedRailTrack.json"
LATERAL_OBS = (("obs.uy", "displacement"), ("obs.vy", "velocity"), ("obs.ay", "acceleration"))
# No worker threads inside the FMU: it runs inside its host's interpreter through pythonfmu, and
# Python threads started from there have coincided with crashed hosts.
curvedrail.track.periodic.THREADS = 1


class CurvedRailTrack(ModelSlave):
    author = "curvedrail contributors"
    description = "Flexible curved rail on periodic discrete supports (moving Green's functions): contact forces in, rail displacements out"
    version = "0.1.0"
    STATE = ("_F", "_u", "_v", "_obs", "_u_free", "_C", "_h", "_phi", "_u_free2", "_C2_lag1", "_C2", "_Fy", "_uy",
             "_obs_lat")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = {}
        if self.resources and (Path(self.resources) / CONFIG).exists():
            cfg = json.loads((Path(self.resources) / CONFIG).read_text())
        self.n = int(cfg.get("n_wheels", 4))
        self.lateral = bool(cfg.get("lateral", False))
        self.roll = bool(cfg.get("roll_outputs", False)) or self.lateral
        self.p = rail_defaults(self.n)
        self.p.update(cfg.get("parameters", {}))
        self.p["lateral"] = int(self.lateral)          # the build's, not a parameter: it shapes the variables
        if self.lateral:
            for k, x in lateral_defaults(int(self.p["support.type"]) == 1).items():
                self.p.setdefault(k, x)
        self._Fy = [float(x) for x in cfg.get("static_lateral_forces", [0.0] * self.n)]
        self._uy = [0.0] * self.n
        F0 = cfg.get("static_forces", [0.0] * self.n)
        self._F = [float(x) for x in F0]
        self._u = [0.0] * self.n
        self._v = [0.0] * self.n
        self._obs = [0.0, 0.0, 0.0]   # names without '.': pythonfmu would bind obs.u to self.u
        self._u_free = [0.0] * self.n
        self._C = [0.0] * self.n
        self._u_free2, self._C2_lag1, self._C2 = [0.0] * self.n, [0.0] * self.n, [0.0] * self.n
        self._ahead_of = None                 # the same for u_free2, C2_lag1, C2 (_interface_ahead)
        self._h = float(self.p["solver.dt"])  # step of the interface model until the first doStep
        self._interface_of = None             # forces of the last step while u_free, C are not computed
        self.model = None
        self._cache_dirs = [Path(self.resources) / "greens"] if self.resources else []
        C, V, I = Fmi2Causality, Fmi2Variability, Fmi2Initial
        for spec in RAIL_PARAMETERS + (LATERAL_PARAMETERS if self.lateral else ()):
            self._rail_parameter(spec.name, spec.description, spec.integer)
        for i in range(1, self.n + 1):
            self._rail_parameter(f"wheel.s0[{i}]", f"Position of wheel {i} at t = 0 (arc length)", False)
        for i in range(1, self.n + 1):
            self.p.setdefault(f"wheel.e[{i}]", 0.0)
            self._rail_parameter(f"wheel.e[{i}]", f"Lateral offset of the contact point of wheel {i} from the shear "
                                                      f"centre, positive towards the centre of curvature", False)
        self._phi = [0.0] * self.n
        self.register_reals("F", self._F, "Contact force on the rail at wheel {i}, positive down", "input")
        self.register_reals("u", self._u, "Rail displacement under wheel {i}, positive down")
        self.register_reals("v", self._v, "Rail velocity under wheel {i} (mean over the last internal step), positive down")
        self.register_reals("u_free", self._u_free, "Interface model: rail displacement under wheel {i} at the end "
                            "of the next step (same size as the last) if its force were zero and the others' stayed "
                            "as they are, positive down", before=self._interface)
        self.register_reals("C", self._C, "Interface model: compliance under wheel {i} over the next step, u[{i}] at "
                            "its end = u_free[{i}] + C[{i}] F[{i}]", before=self._interface)
        for name, lst, desc in (
                ("u_free2", self._u_free2, "Interface model two steps ahead (for a master that runs the vehicle one "
                                           "step ahead of the rail): rail displacement under wheel {i} at the end of "
                                           "the step after next if its forces were zero and the others' stayed as "
                                           "they are, positive down"),
                ("C2_lag1", self._C2_lag1, "Interface model two steps ahead: compliance under wheel {i} at the end of "
                                           "the step after next for its own force over the next step; u[{i}] there = "
                                           "u_free2[{i}] + C2_lag1[{i}] F_next + C2[{i}] F_after"),
                ("C2", self._C2, "Interface model two steps ahead: compliance under wheel {i} over the step after "
                                 "next for its own force over that step")):
            self.register_reals(name, lst, desc, before=self._interface_ahead)
        if self.lateral:
            self.register_reals("Fy", self._Fy, "Lateral force on the rail head at wheel {i}, positive towards the "
                                "outside of the curve", "input")
            self.register_reals("uy", self._uy, "Lateral displacement of the rail head under wheel {i}, positive "
                                "towards the outside of the curve")
            self._register_lateral_interface()
        if self.roll:
            self.register_reals("phi", self._phi, "Rail twist (roll about the rail axis) under wheel {i}"
                                + (", positive moving the head outward" if self.lateral else ""))
        for k, (name, what) in enumerate((("obs.u", "displacement"), ("obs.v", "velocity"), ("obs.a", "acceleration"))):
            self.register_variable(Real(name, causality=C.output, variability=V.continuous, initial=I.exact,
                                        description=f"Rail vertical {what} at the observation point obs.s, positive down",
                                        getter=self._get(self._obs, k)))
        self._obs_lat = [0.0, 0.0, 0.0]
        if self.lateral:
            for k, (name, what) in enumerate(LATERAL_OBS):
                self.register_variable(Real(name, causality=C.output, variability=V.continuous, initial=I.exact,
                                            description=f"Lateral {what} of the rail head at the observation point "
                                                        f"obs.s, positive towards the outside of the curve",
                                            getter=self._get(self._obs_lat, k)))
        self._register_substep_variables(int(cfg.get("substeps", 0)))
        self._register_own_table(int(cfg.get("own_table_rows", 0)) if self.K_sub else 0)

    # -- variable plumbing ---------------------------------------------------------------------
    def _register_substep_variables(self, K):
        """The substep interface for a communication step of K internal steps (K from the build
        config; none if 0), active with the parameter coupling.substeps = K. Lists are wheel-major:
        F_sub[i,k] at (i-1) K + k-1; C_sub[i,k,j] (j <= k) row by row."""
        self.K_sub = K
        self.p.setdefault("coupling.substeps", 0)
        self._substeps = 0
        if K <= 0:
            return
        n = self.n
        self._rail_parameter("coupling.substeps", f"Communication step in internal steps for the substep interface "
                                 f"(F_sub in; u_sub, u_free_sub, C_sub, obs.*_sub out): 0 (off) or {K}", True)
        self._F_sub = [x for x in self._F for _ in range(K)]
        self._u_sub, self._u_free_sub = [0.0] * (n * K), [0.0] * (n * K)
        self._C_sub = [0.0] * (n * K * (K + 1) // 2)
        self._obs_sub = [0.0] * (3 * K)
        self._sub_of = None
        self.STATE = self.STATE + ("_F_sub", "_u_sub", "_u_free_sub", "_C_sub", "_obs_sub", "_substeps")
        self.register_reals("F_sub", self._F_sub, "Contact force on the rail at wheel {i} over internal step {k} of "
                            f"the step (coupling.substeps = {K}), positive down", "input", shape=(n, K))
        self.register_reals("u_sub", self._u_sub, "Rail displacement under wheel {i} after internal step {k} of the "
                            "last step", shape=(n, K))
        self.register_reals("u_free_sub", self._u_free_sub, "Substep interface model: rail displacement under wheel "
                            "{i} after internal step {k} of the next step if its force were zero over it and the "
                            "others' stayed as they are", shape=(n, K), before=self._interface_sub)
        self.register_packed("C_sub", self._C_sub, n, K, "Substep interface model: displacement under wheel {i} after "
                             "internal step {k} of the next step per unit own force over its internal step {j}; "
                             "u_sub[{i},k] = u_free_sub[{i},k] + sum_j C_sub[{i},k,j] F_sub[{i},j]",
                             before=self._interface_sub)
        # the model after the coming step, given the F_sub set for it (direct feedthrough)
        self._u_next, self._u_free_sub_next = [0.0] * n, [0.0] * (n * K)
        self._C_sub_next = [0.0] * (n * K * (K + 1) // 2)
        self._next_of, self._C_next_done, self._next_used = None, False, False
        self.STATE = self.STATE + ("_u_next", "_u_free_sub_next", "_C_sub_next")
        self.register_reals("u_next", self._u_next, "Rail displacement under wheel {i} at the end of the coming step "
                            "under the forces F_sub set for it (before doStep)", before=self._interface_next)
        self.register_reals("u_free_sub_next", self._u_free_sub_next, "As u_free_sub[{i},{k}], for the step after "
                            "the coming one, given the F_sub set for the coming one (the other wheels' forces then "
                            "held at their last value)", shape=(n, K), before=self._interface_next)
        self.register_packed("C_sub_next", self._C_sub_next, n, K, "As C_sub[{i},{k},{j}], for the step after the "
                             "coming one (independent of the inputs)", before=self._interface_C_next)
        for q, (name, what) in enumerate((("obs.u", "displacement"), ("obs.v", "velocity"), ("obs.a", "acceleration"))):
            self.register_reals(f"{name}_sub", self._obs_sub, f"Rail vertical {what} at the observation point after "
                                "internal step {i} of the last step", shape=(K,), offset=q * K)
        self._obs_lat_sub = [0.0] * (3 * K)
        if self.lateral:
            self._register_lateral_substeps(K)
            self.STATE = self.STATE + ("_obs_lat_sub",)
            for q, (name, what) in enumerate(LATERAL_OBS):
                self.register_reals(f"{name}_sub", self._obs_lat_sub, f"Lateral {what} of the rail head at the "
                                    "observation point after internal step {i} of the last step, outward",
                                    shape=(K,), offset=q * K)

    def _register_lateral_interface(self):
        """The interface model's lateral rows and columns (both planes; TrackUnderTrain.
        interface_lateral), over the next step (same size as the last) with the forces held:
        u[i] = u_free[i] + C[i] F[i] + C_zy[i] (Fy[i] - Fy_last[i]),
        uy[i] = uy_free[i] + C_yy[i] Fy[i] + C_yz[i] (F[i] - F_last[i]);
        F_last, Fy_last: the wheel's forces over the last (internal) step. Computed on first read."""
        n = self.n
        self._uy_free, self._C_yy, self._C_zy, self._C_yz = ([0.0] * n for _ in range(4))
        self._lat_of = None                   # forces of the last step while those are not computed
        self.STATE = self.STATE + ("_uy_free", "_C_yy", "_C_zy", "_C_yz")
        for name, lst, desc in (
                ("uy_free", self._uy_free, "Interface model: lateral head displacement under wheel {i} at the end of "
                                           "the next step (same size as the last) if its lateral force were zero, "
                                           "its vertical force stayed at its last value and the other wheels' forces "
                                           "stayed as they are, outward"),
                ("C_yy", self._C_yy, "Interface model: lateral compliance under wheel {i} over the next step; "
                                     "uy[{i}] at its end = uy_free[{i}] + C_yy[{i}] Fy[{i}] + C_yz[{i}] (F[{i}] - F_last)"),
                ("C_zy", self._C_zy, "Interface model: vertical displacement under wheel {i} at the end of the next "
                                     "step per unit own lateral force; u[{i}] = u_free[{i}] + C[{i}] F[{i}] + "
                                     "C_zy[{i}] (Fy[{i}] - Fy_last)"),
                ("C_yz", self._C_yz, "Interface model: lateral displacement under wheel {i} at the end of the next "
                                     "step per unit own vertical force (see C_yy)")):
            self.register_reals(name, lst, desc, before=self._interface_lateral)

    def _register_lateral_substeps(self, K):
        """The substep interface's lateral columns (both planes): C_zy_sub[i,k], C_yz_sub[i,k]."""
        n = self.n
        self._C_zy_sub, self._C_yz_sub = [0.0] * (n * K), [0.0] * (n * K)
        self._lat_sub_of = None
        self.STATE = self.STATE + ("_C_zy_sub", "_C_yz_sub")
        for name, lst, desc in (
                ("C_zy_sub", self._C_zy_sub, "Substep interface model: vertical displacement under wheel {i} after "
                                             "internal step {k} of the next step per unit own lateral force (held over "
                                             "the step); u_sub[{i},{k}] = u_free_sub[{i},{k}] + sum_j C_sub[{i},{k},j] "
                                             "F_sub[{i},j] + C_zy_sub[{i},{k}] (Fy[{i}] - Fy_last)"),
                ("C_yz_sub", self._C_yz_sub, "Substep interface model: lateral displacement under wheel {i} at the end "
                                             "of the next step per unit own vertical force over its internal step {k}; "
                                             "uy[{i}] = uy_free[{i}] + C_yy[{i}] Fy[{i}] + sum_k C_yz_sub[{i},k] "
                                             "(F_sub[{i},k] - F_last)")):
            self.register_reals(name, lst, desc, shape=(n, K), before=self._interface_lateral_sub)

    def _interface_lateral(self):
        """uy_free, C_yy, C_zy, C_yz of the coming step (computed on the first read after a step)."""
        if self._lat_of is None:
            return
        uy_free, C_yy, C_yz, C_zy = self.model.published_interface_lateral(self._h, self._lat_of)
        self._uy_free[:], self._C_yy[:] = uy_free.tolist(), C_yy.tolist()
        self._C_yz[:], self._C_zy[:] = C_yz.tolist(), C_zy.tolist()
        self._lat_of = None

    def _interface_lateral_sub(self):
        """C_zy_sub, C_yz_sub of the coming step of K_sub internal steps (first read after a step)."""
        if self._lat_sub_of is None:
            return
        _, _, C_yz, C_zy = self.model.interface_lateral(self.K_sub, self._lat_sub_of)
        self._C_yz_sub[:], self._C_zy_sub[:] = C_yz.ravel().tolist(), C_zy.ravel().tolist()
        self._lat_sub_of = None

    def _register_own_table(self, M):
        """The wheels' own kernels as one table (calculated parameters, set at the end of
        initialisation; TrackUnderTrain.own_kernel_table): own.M, own.dt, own.phase0[i],
        own.C[p,l] for p = 1..M (M from the build config: the rail's internal steps per bay),
        l = 1..K. A vehicle that reads them once builds C_sub of every step itself, so C_sub need
        not cross the FMU boundary every step. own.M = 0 if they do not apply (logged)."""
        self._own_M, self._own_dt, self.M_own = 0, 0.0, M
        if M <= 0:
            return
        n, K, C, V, I = self.n, self.K_sub, Fmi2Causality, Fmi2Variability, Fmi2Initial
        self._own_phase0, self._own_C = [0] * n, [0.0] * (M * K)

        def calc(cls, name, desc, getter):
            self.register_variable(cls(name, causality=C.calculatedParameter, variability=V.fixed,
                                       initial=I.calculated, description=desc, getter=getter))
        calc(Integer, "own.M", f"Rows of the own-kernel table own.C (the rail's internal steps per bay; {M} as built), "
             f"0 if the table does not apply (another lattice or unequal contact offsets)", lambda: self._own_M)
        calc(Real, "own.dt", "Internal time step of the own-kernel table (s)", lambda: self._own_dt)
        for i in range(n):
            calc(Integer, f"own.phase0[{i + 1}]", f"Row (0-based lattice position in the bay) of wheel {i + 1} in the "
                 f"own-kernel table at the start; at internal step k it is (own.phase0 + k) mod own.M",
                 self._get(self._own_phase0, i))
        for p in range(M):
            for lag in range(K):
                calc(Real, f"own.C[{p + 1},{lag + 1}]", f"Own kernel: displacement under a wheel {lag} internal steps "
                     f"after the end of an internal step started at lattice position {p}, per unit force over it; "
                     f"C_sub[i,k,j] = own.C[(own.phase0[i] + k0 + j - 1) mod own.M + 1, k - j + 1]",
                     self._get(self._own_C, p * K + lag))

    def _fill_own_table(self):
        if not self.M_own:
            return
        table, M = self.model.own_kernel_table(self.K_sub), self.model.table.M
        if table is None or M != self.M_own:
            why = (f"the rail's lattice has {M} steps per bay, the FMU was built for {self.M_own}" if table is not None
                   else "the wheels' own kernels differ (contact offsets)")
            self.log_info(f"own-kernel table not available (own.M = 0): {why}; use C_sub")
            self._own_M = 0
            return
        phase0, T = table
        self._own_M, self._own_dt = M, float(self.model.dt)
        self._own_phase0[:] = phase0.tolist()
        self._own_C[:] = T.ravel().tolist()

    def _interface_next(self):
        """u_next, u_free_sub_next for the F_sub now set (recomputed when they change or after a
        step)."""
        if self.model is None or (self._next_of is not None and self._next_of == self._F_sub):
            return
        K = self.K_sub
        self._next_used = True
        F_w = self._F_w = np.array(self._F_sub).reshape(self.n, K)       # kept for the coming doStep
        u_end, u_free, _ = self.model.interface_after(F_w, packed=True)
        self._u_next[:] = u_end.tolist()
        self._u_free_sub_next[:] = u_free.ravel().tolist()
        self._next_of = list(self._F_sub)

    def _interface_C_next(self):
        """C_sub_next (it depends on the wheels' positions only: computed on the first read after
        a step)."""
        if self.model is None or self._C_next_done:
            return
        self._C_sub_next[:] = self.model.own_kernels_after(self.K_sub).ravel().tolist()
        self._C_next_done = True

    def _interface_sub(self):
        """u_free_sub, C_sub of the coming step (computed on the first read after a step)."""
        if self._sub_of is None:
            return
        K = self.K_sub
        u_free, G = self.model.interface_substeps(K, self._sub_of)
        self._u_free_sub[:] = u_free.T.ravel().tolist()
        self._C_sub[:] = pack_rows(G).ravel().tolist()
        self._sub_of = None

    def _rail_parameter(self, name, description, integer):
        self.register_parameter(name, self.p, description, "int" if integer else "real")

    def _publish(self):
        m = self.model
        self._u[:] = m.u.tolist()
        self._v[:] = m.v.tolist()
        self._obs[:] = m.observer.values()
        if self.roll:
            self._phi[:] = m.phi.tolist()
        if self.lateral:
            self._uy[:] = m.uy.tolist()
            self._obs_lat[:] = m.obs_lateral.tolist()
        # the last forces (of the last internal step): u_free, C computed when first read
        # (_interface); u_free2, C2_lag1, C2 (_interface_ahead) and u_free_sub, C_sub likewise
        F_last = self._F_sub[self.K_sub - 1::self.K_sub] if self._substeps else list(self._F)
        self._interface_of = self._ahead_of = F_last
        if self.lateral:
            self._lat_of = F_last
            if self.K_sub:
                self._lat_sub_of = F_last
        if self.K_sub:
            self._sub_of = F_last
            self._next_of = None
            self._C_next_done = False

    def _interface(self):
        """u_free and C of the coming step, from the state and forces of the last step (computed on
        the first read of one of them after a step: a master that does not use them pays nothing)."""
        if self._interface_of is None:
            return
        u_free, C = self.model.published_interface(self._h, self._interface_of)
        self._u_free[:] = u_free.tolist()
        self._C[:] = C.tolist()
        self._interface_of = None

    def _interface_ahead(self):
        """u_free2, C2_lag1, C2 (computed on the first read of one of them after a step)."""
        if self._ahead_of is None:
            return
        u_free2, C_lag1, C2 = self.model.published_interface_ahead(self._h, self._ahead_of)
        self._u_free2[:], self._C2_lag1[:], self._C2[:] = u_free2.tolist(), C_lag1.tolist(), C2.tolist()
        self._ahead_of = None

    def _get_fmu_state(self):
        self._interface()                     # a saved state holds u_free, C computed
        self._interface_ahead()
        if self.K_sub:
            self._interface_sub()
        if self.lateral:
            self._interface_lateral()
            if self.K_sub:
                self._interface_lateral_sub()
        return super()._get_fmu_state()

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        self._interface_of = self._ahead_of = self._sub_of = self._next_of = None
        self._lat_of = self._lat_sub_of = None
        self._C_next_done = False

    # -- FMI -------------------------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            self.model = TrackUnderTrain(self.p, self.n, self._cache_dirs + [None], roll=self.roll)
            if self.lateral:
                self.model.set_lateral_forces(self._Fy)
            self.model.initialize(self._F)
        except ParameterError as exc:
            self.log_error(f"invalid parameter: {exc}")
            raise
        self._h = self.model.dt * max(1, round(self._h / self.model.dt))
        K = int(self.p.get("coupling.substeps", 0))
        if K not in (0, self.K_sub):
            msg = f"coupling.substeps = {K!r} is invalid: must be 0 or {self.K_sub} (the FMU's build)"
            self.log_error(f"invalid parameter: {msg}")
            raise ParameterError(msg)
        self._substeps = K
        self._fill_own_table()
        self._publish()
        info = self.model.table.info
        fit = self.model.conv.fit
        engine = (f"exact {fit['fine_steps']} steps + {fit['poles']} shared poles (fit error {fit['max_error_rel']:.1e} "
                  f"of the peak kernel)" if fit.get("used") else "plain convolution of the whole memory")
        self.log_info(f"Green's functions: dt = {self.model.dt:.6g} s, memory {info['memory_s']:.3g} s, "
                      f"{info['pairs_kept']} wheel pairs, source {info.get('cache', 'computed')}; engine: {engine}")

    def do_step(self, current_time, step_size):
        try:
            if self.lateral:
                self.model.set_lateral_forces(self._Fy)     # held over the step
            if self._substeps:
                K = self._substeps
                self.model.check_substeps(step_size, K)
                if self._next_of is not None and self._next_of == self._F_sub:   # read by _interface_next
                    F_w = self._F_w
                else:
                    F_w = np.array(self._F_sub).reshape(self.n, K)
                u_seq = self.model.step_sequence(F_w, wheel_major=True)
                self._u_sub[:] = u_seq.T.ravel().tolist()
                self._obs_sub[:] = self.model.obs_seq.T.ravel().tolist()
                if self.lateral:
                    self._obs_lat_sub[:] = self.model.obs_lateral_seq.T.ravel().tolist()
                if self._next_used:          # a master reads u_next, u_free_sub_next: their force-free
                    self.model.prepare_after(K)   # part now, so that reading them after setReal is quick
            else:
                self.model.step(step_size, self._F)
            self._h = step_size
        except ParameterError as exc:
            self.log_error(f"t = {current_time:.9g} s: {exc}")
            return False
        self._publish()
        return True
