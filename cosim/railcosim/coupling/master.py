"""Co-simulation master on fmpy: fixed-step coupling of co-simulation FMUs connected by name.

Call order (documented, as in libcosim: algorithm, observer and scenario are separate pieces):
instantiate all -> setupExperiment -> enterInitializationMode -> parameters -> for each slave in
``init_order``: its inputs from the others' current outputs, exitInitializationMode -> record t0 ->
steps. A step from t to t + h, per algorithm:

- ``jacobi``: every slave gets its inputs from the outputs at t, then all step (parallel in
  principle; one step of lag in every coupling).
- ``gauss-seidel``: slaves step one after the other in ``order``; each gets its inputs from the
  latest outputs (those of the slaves before it are already at t + h).
- ``iterative``: Gauss–Seidel repeated on the same step with rollback through the FMU state until
  the coupling inputs change by less than ``tol`` (relative), at most ``max_iter`` times.

(``railcosim.coupling.pipelined`` adds ``pipelined``: Gauss–Seidel with the interface model, the rail one
step behind the vehicle in a worker process.)

For the wheel–rail pair the order is (vehicle, rail): the vehicle steps on the rail state at t and
outputs the mean contact force over the step, which the rail then applies over the same step.
Connecting the rail's interface model (u_free, C) to the vehicle makes Gauss–Seidel implicit in the
contact (docs/cosimulation.md).
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..fmi.slave import FMUError, Slave

ALGORITHMS = ("jacobi", "gauss-seidel", "iterative")


@dataclass(frozen=True)
class Connection:
    src: str        # slave name
    src_var: str
    dst: str
    dst_var: str


@dataclass
class Recorder:
    """Records variables (slave, name) every ``every`` steps into preallocated arrays."""

    variables: list
    every: int = 1
    columns: dict = field(default_factory=dict)
    times: list = field(default_factory=list)
    rows: list = field(default_factory=list)

    def attach(self, slaves: dict[str, Slave]):
        self._plan = []
        for sname in dict.fromkeys(s for s, _ in self.variables):
            names = [n for s, n in self.variables if s == sname]
            self._plan.append((slaves[sname], slaves[sname].refs(names), names))

    def record(self, t: float):
        vals = [s.get_real(refs) for s, refs, _ in self._plan]
        self.times.append(t)
        self.rows.append(np.concatenate(vals) if vals else np.zeros(0))

    def due(self, steps_done: int) -> bool:
        """Whether the master calls :meth:`record` after this many communication steps."""
        return steps_done % self.every == 0

    def reads(self):
        """(slave, refs) the recorder reads at each record (for the master's grouped reads)."""
        return [(s, refs) for s, refs, _ in getattr(self, "_plan", [])]

    def result(self) -> dict[str, np.ndarray]:
        """Columns: time_s and '<slave>.<variable>' (units in the model descriptions)."""
        out = {"time_s": np.array(self.times)}
        if not hasattr(self, "_plan"):   # never attached: the run failed in initialisation
            out.update({f"{s}.{n}": np.zeros(0) for s, n in self.variables})
            return out
        width = sum(len(n) for *_, n in self._plan)
        data = np.array(self.rows).reshape(len(self.rows), width) if self.rows else np.zeros((0, width))
        return self._columns(out, data)

    def _columns(self, out: dict, data: np.ndarray, by_column: bool = False) -> dict:
        """``out`` with one contiguous array per recorded variable from ``data`` (rows, columns),
        or (columns, rows) if ``by_column``."""
        cols = data if by_column else np.ascontiguousarray(data.T)
        k = 0
        for s, _, names in self._plan:
            for n in names:
                out[f"{s.name}.{n}"] = cols[k]
                k += 1
        return out


@dataclass
class SubstepRecorder(Recorder):
    """A :class:`Recorder` for communication steps of ``substeps`` K internal steps: a row per
    internal step (every ``every``-th), where a recorded variable listed in ``sub_names``
    ((slave, name) -> the K names of its values after each internal step of the last step, e.g.
    the rail's obs.a -> obs.a_sub[1..K]) takes those values. The others are known at the
    communication points only: linearly interpolated in between, or held at the value of the
    step's end for those in ``hold`` (flags such as "contact lost during the last step")."""

    substeps: int = 1
    sub_names: dict = field(default_factory=dict)
    hold: frozenset = frozenset()

    def attach(self, slaves: dict[str, Slave]):
        super().attach(slaves)
        self._sub_plan, cols, k = [], [], 0
        for s, _, names in self._plan:
            sub = [(j, self.sub_names[(s.name, n)]) for j, n in enumerate(names) if (s.name, n) in self.sub_names]
            if sub:
                self._sub_plan.append((s, s.refs([x for _, names_k in sub for x in names_k])))
                cols += [k + j for j, _ in sub]
            k += len(names)
        self._sub_cols = np.array(cols, dtype=np.intp)
        flat = [(s.name, n) for s, _, names in self._plan for n in names]
        self._hold = np.array([x in self.hold for x in flat], dtype=bool)
        self._steps, self._count, self._prev = [], 0, None
        self._tblocks, self._cblocks = [], []      # the rows made of the steps, block by block (by column)

    def reads(self):
        return super().reads() + list(getattr(self, "_sub_plan", []))

    def due(self, steps_done: int) -> bool:
        return True

    def read(self, slave_name: str | None = None) -> dict:
        """The values to record, now, of one slave (or all): {"plain": [...], "sub": [...]} arrays
        by plan entry (for a master that records one FMU's outputs later than the other's)."""
        return {"plain": [s.get_real(refs) if slave_name in (None, s.name) else None for s, refs, _ in self._plan],
                "sub": [s.get_real(refs) if slave_name in (None, s.name) else None for s, refs in self._sub_plan]}

    @staticmethod
    def merge(*parts: dict) -> dict:
        """Combine :meth:`read` results of different slaves."""
        return {k: [next((p[k][i] for p in parts if p[k][i] is not None), None) for i in range(len(parts[0][k]))]
                for k in ("plain", "sub")}

    def record(self, t: float, values: dict | None = None):
        """Add the rows up to t (one at the start, then one per internal step of the last step),
        from ``values`` (:meth:`read`, :meth:`merge`) or read now. The step's values are kept as
        they come; the rows are made in :meth:`result`."""
        values = values or self.read()
        plain = np.concatenate(values["plain"]) if values["plain"] else np.zeros(0)
        if not self.times and not self._steps:             # the start: one row
            self.times.append(t)
            self.rows.append(plain)
            return
        sub = np.concatenate(values["sub"]) if values["sub"] else np.zeros(0)
        self._steps.append((t, plain, sub))

    def _rows_of_steps(self):
        """The rows of the steps recorded so far, by internal step (every ``every``-th)."""
        if not self._steps:
            return
        K = self.substeps
        T = np.array([x[0] for x in self._steps])
        P = np.array([x[1] for x in self._steps])                          # (steps, columns)
        SUB = np.array([x[2] for x in self._steps]).reshape(len(T), -1, K)  # (steps, sub columns, K)
        t_prev, p_prev = self._prev or (self.times[0], self.rows[0])        # the step before: the start
        T0 = np.r_[t_prev, T[:-1]]
        P0 = np.vstack([p_prev, P[:-1]])
        frac = np.arange(1, K + 1) / K                                      # (K,)
        width = P.shape[1]
        is_sub = np.zeros(width, bool)
        is_sub[self._sub_cols] = True
        lin, held = ~is_sub & ~self._hold, ~is_sub & self._hold
        cols = np.empty((width, len(T), K))                                 # column by column
        cols[lin] = P0.T[lin][:, :, None] + (P - P0).T[lin][:, :, None] * frac
        cols[held] = P.T[held][:, :, None]
        cols[self._sub_cols] = SUB.transpose(1, 0, 2)
        times = T0[:, None] + frac[None, :] * (T - T0)[:, None]
        times[:, -1] = T
        idx = self._count + np.arange(1, len(T) * K + 1)
        keep = idx % self.every == 0
        self._count += len(T) * K
        sel = slice(None) if keep.all() else keep
        self._tblocks.append(times.ravel()[sel])
        self._cblocks.append(cols.reshape(width, -1)[:, sel])
        self._prev = T[-1], P[-1]
        self._steps = []

    def result(self) -> dict[str, np.ndarray]:
        if getattr(self, "_steps", None):
            self._rows_of_steps()
        if not getattr(self, "_cblocks", None):
            return super().result()
        width = self._cblocks[0].shape[0]
        out = {"time_s": np.concatenate([np.asarray(self.times, dtype=float)] + self._tblocks)}
        start = np.array(self.rows).reshape(len(self.rows), width).T
        return self._columns(out, np.hstack([start] + self._cblocks), by_column=True)


@dataclass
class RunReport:
    """What happened: steps done, timings, and the failure if any."""

    t_end: float
    steps: int
    wall_s: float
    step_wall_s: dict
    iterations: int = 0
    error: str | None = None
    failed_fmu: str | None = None
    failed_time: float | None = None
    init_wall_s: float = 0.0        # of wall_s: instantiation and initialisation of the FMUs


class Master:
    """Fixed-step co-simulation master: the interface every algorithm has (``initialize``,
    ``step``, ``run``; :class:`railcosim.coupling.pipelined.PipelinedMaster` overrides ``run``).

    Parameters
    ----------
    slaves : dict of str to Slave
        Name -> slave (loaded, not instantiated).
    connections : list of Connection
        Output of one slave -> input of another, by names.
    order : list of str
        The Gauss-Seidel order.
    algorithm : str
        One of :data:`ALGORITHMS`: 'jacobi', 'gauss-seidel' or 'iterative' (Gauss-Seidel repeated
        with state restore until the inputs change by less than ``tol``, at most ``max_iter``).
    step : float
        Communication step (s).
    parameters : dict, optional
        Slave name -> {variable: value}, set before initialisation.
    tol : float
        Convergence tolerance of the iterative algorithm (relative change of the inputs).
    max_iter : int
        Iterations per step of the iterative algorithm.
    init_order : list of str, optional
        The order in which the slaves leave initialisation mode, each fed with the others'
        outputs just before (default ``order``).
    """

    def __init__(self, slaves: dict[str, Slave], connections: list[Connection], order: list[str],
                 algorithm: str = "gauss-seidel", step: float = 1e-4, parameters: dict | None = None,
                 tol: float = 1e-6, max_iter: int = 10, init_order: list[str] | None = None):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm = {algorithm!r} is invalid: must be one of {ALGORITHMS}")
        if not step > 0:
            raise ValueError(f"step = {step!r} is invalid: must be > 0")
        self.slaves, self.connections, self.order = slaves, connections, list(order)
        self.init_order = list(init_order or order)
        self.algorithm, self.h, self.parameters = algorithm, float(step), parameters or {}
        self.tol, self.max_iter = tol, max_iter
        self.t, self._t0, self._n = 0.0, 0.0, 0
        # inputs of each slave: arrays of (source slave, source refs, destination refs)
        self._inputs = {}
        for name in self.slaves:
            plan = {}
            for c in connections:
                if c.dst == name:
                    plan.setdefault(c.src, ([], []))
                    plan[c.src][0].append(c.src_var)
                    plan[c.src][1].append(c.dst_var)
            self._inputs[name] = plan

    def _resolve(self):
        self._plans = {}
        for name, plan in self._inputs.items():
            dst = self.slaves[name]
            self._plans[name] = [(self.slaves[src], self.slaves[src].refs(a), dst.refs(b)) for src, (a, b) in plan.items()]

    def _feed(self, name: str):
        dst = self.slaves[name]
        for src, src_refs, dst_refs in self._plans[name]:
            dst.set_real(dst_refs, src.get_real(src_refs))

    def initialize(self, t0: float = 0.0, t_end: float | None = None):
        self.t, self._t0, self._n = t0, t0, 0       # t_n = t0 + n h, as the pipelined master forms it
        for s in self.slaves.values():     # an FMU in a worker process instantiates meanwhile
            s.instantiate()
        for s in self.slaves.values():
            s.time = t0
            s.call("fmi2SetupExperiment", s.fmu.setupExperiment, None, t0, t_end)
            s.call("fmi2EnterInitializationMode", s.fmu.enterInitializationMode)
            if s.name in self.parameters:
                p = self.parameters[s.name]
                s.set(list(p), list(p.values()))
        self._resolve()
        for name in self.init_order:
            self._feed(name)
            s = self.slaves[name]
            s.call("fmi2ExitInitializationMode", s.fmu.exitInitializationMode)

    def _group_reads(self, recorder: Recorder):
        """Each slave serves the master's reads (coupling and recording) from one getReal per change."""
        reads = {name: [] for name in self.slaves}
        for plans in self._plans.values():
            for src, src_refs, _ in plans:
                reads[src.name].append(src_refs)
        for s, refs in recorder.reads():
            reads[s.name].append(refs)
        for name, ref_lists in reads.items():
            self.slaves[name].group_reads(ref_lists)

    def _inputs_snapshot(self) -> np.ndarray:
        vals = [src.get_real(refs) for name in self.order for src, refs, _ in self._plans[name]]
        return np.concatenate(vals) if vals else np.zeros(0)

    def step(self):
        """One communication step; returns the number of Gauss–Seidel sweeps done."""
        t, h = self.t, self.h
        if self.algorithm == "jacobi":
            values = {name: [(dst_refs, src.get_real(src_refs)) for src, src_refs, dst_refs in self._plans[name]]
                      for name in self.order}
            for name in self.order:
                s = self.slaves[name]
                for dst_refs, vals in values[name]:
                    s.set_real(dst_refs, vals)
                t0 = _time.perf_counter()
                s.do_step(t, h)
                self.step_wall[name] += _time.perf_counter() - t0
            sweeps = 1
        elif self.algorithm == "gauss-seidel":
            self._sweep(t, h)
            sweeps = 1
        else:
            states = {n: self.slaves[n].get_state() for n in self.order}
            prev = None
            for sweeps in range(1, self.max_iter + 1):
                self._sweep(t, h)
                cur = self._inputs_snapshot()
                if prev is not None and np.all(np.abs(cur - prev) <= self.tol * (np.abs(cur) + 1e-30)):
                    break
                prev = cur
                for n in self.order:
                    self.slaves[n].set_state(states[n])
            for n in self.order:
                self.slaves[n].free_state(states[n])
        self._n += 1
        self.t = self._t0 + self._n * h
        return sweeps

    def _sweep(self, t, h):
        for name in self.order:
            self._feed(name)
            s = self.slaves[name]
            t0 = _time.perf_counter()
            s.do_step(t, h)
            self.step_wall[name] += _time.perf_counter() - t0

    def run(self, t_end: float, recorder: Recorder, progress: bool = False) -> RunReport:
        """Initialise, step to t_end and record; on an FMU failure stop and report it.

        Parameters
        ----------
        t_end : float
            End time (s).
        recorder : Recorder
            What to record and how often; it keeps what was recorded before a failure.
        progress : bool
            A progress bar (tqdm).

        Returns
        -------
        RunReport
            t_end reached, steps, the failure (error, failed FMU and time) if any, wall times per slave.
        """
        self.step_wall = {n: 0.0 for n in self.slaves}
        n_steps = int(round((t_end - self.t) / self.h))
        wall0 = _time.perf_counter()
        done, iters = 0, 0
        bar = None
        t_init = 0.0
        try:
            self.initialize(self.t, t_end)
            t_init = _time.perf_counter() - wall0
            for s in self.slaves.values():      # exchange during initialisation is part of t_init
                s.io_wall_init_s = s.io_wall_s
            recorder.attach(self.slaves)
            self._group_reads(recorder)
            recorder.record(self.t)
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=n_steps, unit="step", mininterval=1.0, desc="co-simulation")
            for k in range(n_steps):
                iters += self.step()
                done += 1
                if recorder.due(done):
                    recorder.record(self.t)
                if bar is not None and done % 500 == 0:
                    bar.update(500)
            return RunReport(self.t, done, _time.perf_counter() - wall0, dict(self.step_wall), iters,
                             init_wall_s=t_init)
        except FMUError as exc:
            return RunReport(self.t, done, _time.perf_counter() - wall0, dict(self.step_wall), iters,
                             error=str(exc), failed_fmu=exc.fmu, failed_time=exc.time, init_wall_s=t_init)
        except (Exception, KeyboardInterrupt) as exc:   # results so far are kept by the caller
            what = "interrupted by the user" if isinstance(exc, KeyboardInterrupt) else f"master error: {exc!r}"
            return RunReport(self.t, done, _time.perf_counter() - wall0, dict(self.step_wall), iters,
                             error=f"{what} at t = {self.t:.9g} s", failed_time=self.t, init_wall_s=t_init)
        finally:
            if bar is not None:
                bar.close()
            for s in self.slaves.values():
                s.terminate()
