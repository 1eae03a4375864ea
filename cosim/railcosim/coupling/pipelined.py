"""Pipelined Gauss–Seidel with the rail's interface model: the vehicle one step ahead of the rail.

Gauss–Seidel with the interface model (``railcosim.coupling.master``, the vehicle first) is exact for the
linear rail but sequential: the vehicle's step n needs u_free(n), which the rail can only give
after it has applied the force of step n − 1. That dependence is linear and known,

    u_free(n) = u_free2 + C2_lag1 · F(n − 1),      C(n) = C2,

where u_free2, C2_lag1, C2 (per wheel, the rail FMU's "interface model two steps ahead") are
available after the rail's step n − 2. So the vehicle's step n and the rail's step n − 1 run at
the same time, the rail in a worker process (:class:`railcosim.fmi.remote.RemoteSlave`) on the other
core. The vehicle starts each step from the displacement the rail promised for its end,
u(n) = u_free(n − 1) + C(n − 1) · F(n − 1), and v = its change over the step (the rail's own
outputs arrive one step later and are what is recorded). The one difference from sequential
Gauss–Seidel: the other wheels' lag-0 and lag-1 kernels act on their force of the step before
(F(n − 1) instead of F(n)), a term far below the coupling error (the bogie's wheels are 2.5 m
apart: a wave needs several steps to cross). Recorded rows pair the vehicle's outputs at t_n with
the rail's at t_n.

Requires the rail's outputs u_free2[i], C2_lag1[i], C2[i], the vehicle's inputs for the interface
model, and a communication step of one internal step of the rail. Works with an in-process rail
too (then sequentially: the same numbers; tests use it).
"""
from __future__ import annotations

import time as _time

import numpy as np

from ..fmi.slave import FMUError
from .master import ALGORITHMS as _MASTER_ALGORITHMS, Master, Recorder, RunReport

#: The force form's algorithms (railcosim.jobs.simulate): the plain master's and the pipelined one
ALGORITHMS = _MASTER_ALGORITHMS + ("pipelined",)


class PipelinedMaster(Master):
    """Two slaves, "vehicle" and "rail", coupled by ``roles``: dict of rail/vehicle variable
    names per wheel (lists): force (vehicle) -> rail_force (rail); rail u, u_free, C, u_free2,
    C2_lag1, C2 (rail) -> vehicle u_rail, v_rail (or None), u_rail_free, C_rail."""

    def __init__(self, slaves, connections, roles: dict, step: float = 1e-4, parameters=None,
                 init_order=("rail", "vehicle")):
        super().__init__(slaves, connections, order=["vehicle", "rail"], algorithm="gauss-seidel", step=step,
                         parameters=parameters, init_order=list(init_order))
        self.algorithm = "pipelined"
        self.roles = roles

    def _refs(self):
        r, v, q = self.slaves["rail"], self.slaves["vehicle"], self.roles
        self._F_veh = v.refs(q["force"])
        self._F_rail = r.refs(q["rail_force"])
        self._rail_first = {k: r.refs(q[k]) for k in ("u_free", "C")}      # read once, for the first step
        # read after every step, in this order: [u | u_free2 | C2_lag1 | C2]
        self._rail_out = np.concatenate([r.refs(q[k]) for k in ("u", "u_free2", "C2_lag1", "C2")])
        use = [k for k in ("u_rail", "v_rail", "u_rail_free", "C_rail") if q.get(k)]
        self._veh_in_refs = np.concatenate([v.refs(q[k]) for k in use])   # one setReal per step
        self._veh_in_use = [k in use for k in ("u_rail", "v_rail", "u_rail_free", "C_rail")]

    def _group_reads(self, recorder: Recorder):
        """One read per FMU and step: the rail's [outputs above | its recorded outputs] (its recorded
        inputs F[i] are the forces the master sent: not read back), the vehicle's [force |
        recorded]; the recorded row is gathered from [rail read | F sent] and the vehicle read."""
        rail, veh, n = self.slaves["rail"], self.slaves["vehicle"], len(self._F_rail)
        F_pos = {x: k for k, x in enumerate(self._F_rail.tolist())}
        rail_read, veh_read = list(self._rail_out.tolist()), list(self._F_veh.tolist())
        plan = []
        for s, refs, _ in recorder._plan:
            if s is rail:
                idx = []
                for x in refs.tolist():
                    if x in F_pos:
                        idx.append(-n + F_pos[x])      # from the forces sent (appended at the end)
                    else:
                        if x not in rail_read:
                            rail_read.append(x)
                        idx.append(rail_read.index(x))
                plan.append(("rail", idx))
            else:
                for x in refs.tolist():
                    if x not in veh_read:
                        veh_read.append(x)
                plan.append(("vehicle", [veh_read.index(x) for x in refs.tolist()]))
        self._rail_read = np.array(rail_read, dtype=np.uint32)
        self._veh_read = np.array(veh_read, dtype=np.uint32)
        rail.group_reads([self._rail_read])
        veh.group_reads([self._veh_read])
        n_r = len(rail_read)
        self._rec_rail = np.array([i if i >= 0 else n_r + n + i for k, idx in plan if k == "rail" for i in idx],
                                  dtype=np.intp)
        self._rec_veh = np.array([i for k, idx in plan if k == "vehicle" for i in idx], dtype=np.intp)
        self._rec_order = [k for k, _ in plan]
        if self._rec_order != sorted(self._rec_order, key=("rail", "vehicle").index):
            raise ValueError("the recorder must list the rail's variables before the vehicle's")

    def _record(self, recorder: Recorder, t: float, rail_vals: np.ndarray, F_sent: np.ndarray, veh_vals: np.ndarray):
        recorder.times.append(t)
        recorder.rows.append(np.concatenate((np.concatenate((rail_vals, F_sent))[self._rec_rail],
                                             veh_vals[self._rec_veh])))

    def run(self, t_end: float, recorder: Recorder, progress: bool = False) -> RunReport:
        """Initialise, step to t_end, record; on an FMU failure stop and report it (results kept)."""
        self.step_wall = {n: 0.0 for n in self.slaves}
        wall0 = _time.perf_counter()
        self._t_init, self._done, bar = 0.0, 0, None
        err = {}
        try:
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=int(round((t_end - self.t) / self.h)), unit="step", mininterval=1.0,
                           desc="co-simulation (pipelined)")
            self._loop(t_end, recorder, wall0, bar)
        except FMUError as exc:
            err = {"error": str(exc), "failed_fmu": exc.fmu, "failed_time": exc.time}
        except (Exception, KeyboardInterrupt) as exc:   # results so far are kept by the caller
            what = "interrupted by the user" if isinstance(exc, KeyboardInterrupt) else f"master error: {exc!r}"
            err = {"error": f"{what} at t = {self.t:.9g} s", "failed_time": self.t}
        finally:
            if bar is not None:
                bar.close()
            for s in self.slaves.values():
                s.terminate()
        rail = self.slaves["rail"]
        if hasattr(rail, "step_async"):
            self.step_wall["rail"] = rail.step_wall_s        # measured in the worker
        return RunReport(self.t, self._done, _time.perf_counter() - wall0, dict(self.step_wall), self._done,
                         init_wall_s=self._t_init, **err)

    def _start(self, t_end, recorder, wall0):
        """Initialise the FMUs and the recorder's reads; (rail, vehicle, remote, h, n_steps)."""
        rail, veh = self.slaves["rail"], self.slaves["vehicle"]
        h = self.h
        n_steps = int(round((t_end - self.t) / h))
        self.initialize(self.t, t_end)
        self._t_init = _time.perf_counter() - wall0
        for s in self.slaves.values():
            s.io_wall_init_s = s.io_wall_s
        self._refs()
        recorder.attach(self.slaves)
        self._group_reads(recorder)
        return rail, veh, hasattr(rail, "step_async"), h, n_steps

    def _loop(self, t_end, recorder, wall0, bar):
        rail, veh, remote, h, n_steps = self._start(t_end, recorder, wall0)
        t0 = t_rail = self.t
        n_w = len(self._F_rail)
        rail_vals = rail.get_real(self._rail_read)
        F_sent = rail.get_real(self._F_rail)              # the static forces of initialisation
        first = {k: rail.get_real(r) for k, r in self._rail_first.items()}
        veh_vals = veh.get_real(self._veh_read)
        self._record(recorder, t0, rail_vals, F_sent, veh_vals)

        def rail_step(F):                  # start the rail's step from t_rail
            if remote:
                rail.step_async(t_rail, h, self._F_rail, F)
            else:
                rail.set_real(self._F_rail, F)
                ts = _time.perf_counter()
                rail.do_step(t_rail, h)
                self.step_wall["rail"] += _time.perf_counter() - ts

        u_start, u_free, C = rail_vals[:n_w], first["u_free"], first["C"]
        v_start = np.zeros_like(u_start)
        F_prev = None
        for n in range(n_steps):
            t = t0 + n * h
            if n > 0:                      # the rail's step n − 1 runs while the vehicle takes step n
                rail_step(F_prev)
                u_end = u_free + C * F_prev                          # what the rail promised for t_n
                u_free = rail_vals[n_w:2 * n_w] + rail_vals[2 * n_w:3 * n_w] * F_prev
                C = rail_vals[3 * n_w:4 * n_w]
                v_start, u_start = (u_end - u_start) / h, u_end
            veh.set_real(self._veh_in_refs, np.concatenate([x for x, use in zip((u_start, v_start, u_free, C),
                                                                               self._veh_in_use) if use]))
            ts = _time.perf_counter()
            try:
                veh.do_step(t, h)
            except FMUError:               # keep the rail's step in flight: both reached t_n
                if n > 0:
                    if remote:
                        rail.step_wait()
                    self._done, self.t = n, t
                    if n % recorder.every == 0:
                        self._record(recorder, t, rail.get_real(self._rail_read), F_prev, veh_vals)
                raise
            self.step_wall["vehicle"] += _time.perf_counter() - ts
            veh_new = veh.get_real(self._veh_read)
            if n > 0:
                if remote:
                    rail.step_wait()
                t_rail = t
                rail_vals = rail.get_real(self._rail_read)
                if n == 1 and not np.all(rail_vals[3 * n_w:4 * n_w] > 0.0):
                    raise ValueError(f"the rail's two-step interface model is zero after a step of {h!r} s: the "
                                     "pipelined algorithm needs a communication step of one internal step of the rail")
                self._done = n
                self.t = t
                if n % recorder.every == 0:
                    self._record(recorder, t, rail_vals, F_prev, veh_vals)
            F_prev, veh_vals = veh_new[:n_w], veh_new
            if bar is not None and n % 500 == 499:
                bar.update(500)
        if n_steps > 0:                    # drain: the rail's last step
            rail_step(F_prev)
            if remote:
                rail.step_wait()
            self._done = n_steps
            self.t = t0 + n_steps * h
            if n_steps % recorder.every == 0:
                self._record(recorder, self.t, rail.get_real(self._rail_read), F_prev, veh_vals)


class PipelinedSubstepMaster(PipelinedMaster):
    """The pipelined algorithm with the substep interface (communication steps of K internal
    steps of the rail). The rail FMU, given the forces F_sub of its coming step, states at once
    (outputs with direct feedthrough, read between its setReal and its doStep) the displacement
    at that step's end and the substep model of the step after it: u_next[i],
    u_free_sub_next[i,k], C_sub_next[i,k,j]. So the master sends the vehicle's forces of step n to
    the rail, takes that model back (a short round trip: no convolution step is needed for it) and
    runs the vehicle's step n + 1 while the rail takes its step n in its worker process. The
    compliances C_sub_next do not depend on the forces: they come with the rail's outputs after
    its step n − 1, off the round trip. The numbers are those of sequential Gauss–Seidel with the
    substep interface (the same linear rail, evaluated before instead of after its step).
    ``roles``: "F_veh", "F_rail" (the forces, vehicle outputs and rail inputs, wheel-major),
    "veh_in" (the vehicle's u_rail, u_rail_free_sub, C_rail_sub), "early" (u_next,
    u_free_sub_next), "C_next" (C_sub_next) and "first" (u, u_free_sub, C_sub: the model of the
    first step); optional "own" (``railcosim.jobs.simulate.own_table_links``): the rail's own-kernel
    table, copied to the vehicle once in initialisation when the rail offers it (own.M > 0).
    The vehicle then builds C_sub of every step itself and C_sub_next is neither read nor sent
    (864 values per step each way in the metro demo); else they are."""

    def __init__(self, slaves, connections, roles: dict, substeps: int, step: float = 5e-4, parameters=None):
        super().__init__(slaves, connections, roles, step=step, parameters=parameters)
        self.substeps = int(substeps)
        self.own_table = False                 # set in initialisation (_feed)

    def _refs(self):
        r, v, q = self.slaves["rail"], self.slaves["vehicle"], self.roles
        self._F_veh, self._F_rail = v.refs(q["F_veh"]), r.refs(q["F_rail"])
        veh_in, self._early, self._first = v.refs(q["veh_in"]), r.refs(q["early"]), r.refs(q["first"])
        self._C_next = r.refs(q["C_next"])
        nu = len(veh_in) - len(self._C_next)
        self._veh_u, self._veh_C = veh_in[:nu], veh_in[nu:]     # u_rail, u_rail_free_sub | C_rail_sub

    def _feed(self, name: str):
        """Before the vehicle leaves initialisation: copy the rail's own-kernel table (the rail has
        left it: its calculated parameters are set), if it offers one."""
        super()._feed(name)
        own = self.roles.get("own")
        if name == "vehicle" and own:
            rail, veh = self.slaves["rail"], self.slaves["vehicle"]
            M = int(rail.get([own["M"][0]])[0])
            if M > 0:
                src, dst = own["table"]
                veh.set(dst, rail.get(src))
                veh.set([own["M"][1]], [M])
                self.own_table = True

    def _group_reads(self, recorder):
        """One read per FMU and step: the vehicle's [F_sub | recorded], the rail's recorded
        outputs (its late reply); the rail's early outputs are read on their own."""
        v, r = self.slaves["vehicle"], self.slaves["rail"]
        v.group_reads([self._F_veh] + [refs for s, refs in recorder.reads() if s is v])
        r.group_reads(([] if self.own_table else [self._C_next]) + [refs for s, refs in recorder.reads() if s is r])

    def _loop(self, t_end, recorder, wall0, bar):
        rail, veh, remote, h, n_steps = self._start(t_end, recorder, wall0)
        t0 = self.t
        recorder.record(t0)
        first = rail.get_real(self._first)          # u, u_free_sub, C_sub for the first step
        nu = len(first) - len(self._C_next)
        u_model = first[:nu]                        # u at the start, u_free_sub of the step
        own = self.own_table                        # the vehicle makes C_sub itself: none sent
        C = {} if own else {1: rail.get_real(self._C_next)}        # C_sub by step
        if not own:
            veh.set_real(self._veh_C, first[nu:])
        veh_rec = None
        for n in range(n_steps):
            t = t0 + n * h
            veh.set_real(self._veh_u, u_model)
            ts = _time.perf_counter()
            try:
                veh.do_step(t, h)
            except FMUError:               # the rail's step n - 1 in flight: let it finish, record it
                if n > 0 and remote:
                    rail.step_wait()
                    self._done, self.t = n, t
                    recorder.record(t, recorder.merge(veh_rec, recorder.read("rail")))
                raise
            self.step_wall["vehicle"] += _time.perf_counter() - ts
            F = veh.get_real(self._F_veh)
            rail_rec = None
            if n > 0 and remote:           # the rail's step n - 1 (it ran during the vehicle's step n)
                rail.step_wait()
                self._done, self.t = n, t
                rail_rec = recorder.read("rail")
                if not own:
                    C[n + 1] = rail.get_real(self._C_next)
            veh_rec_prev, veh_rec = veh_rec, recorder.read("vehicle")
            if remote:
                rail.step_async(t, h, self._F_rail, F, early_refs=self._early)
                if not own:
                    veh.set_real(self._veh_C, C.pop(n + 1))     # while the rail evaluates the model
                if rail_rec is not None:
                    recorder.record(t, recorder.merge(veh_rec_prev, rail_rec))
                u_model = rail.early_wait()
            else:                          # the same sequence in this process
                rail.set_real(self._F_rail, F)
                if not own:
                    veh.set_real(self._veh_C, C.pop(n + 1))
                u_model = rail.get_real(self._early)
                ts = _time.perf_counter()
                rail.do_step(t, h)
                self.step_wall["rail"] += _time.perf_counter() - ts
                self._done, self.t = n + 1, t0 + (n + 1) * h     # t_n = t0 + n h on both paths
                recorder.record(self.t, recorder.merge(veh_rec, recorder.read("rail")))
                if not own:
                    C[n + 2] = rail.get_real(self._C_next)
            if bar is not None and n % 100 == 99:
                bar.update(100)
        if n_steps > 0 and remote:         # drain: the rail's last step
            rail.step_wait()
            self._done, self.t = n_steps, t0 + n_steps * h
            recorder.record(self.t, recorder.merge(veh_rec, recorder.read("rail")))
