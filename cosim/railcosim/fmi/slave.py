"""A thin layer over fmpy's FMU2Slave: variables by name, vectorised get/set, captured log.

The master knows an FMU only through its model description and FMI calls, so any co-simulation
FMU with the same variable names can take the place of ours.
"""
from __future__ import annotations

from ctypes import POINTER
from time import perf_counter as _perf_counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference


def _platform_dir() -> str:
    import fmpy
    return fmpy.platform


def _library_suffix() -> str:
    import fmpy
    return fmpy.sharedLibraryExtension


#: Callback structures handed to FMUs: kept for the life of the process (an FMU may call its
#: logger after the Python object that created it is gone).
_KEEP_ALIVE: list = []


class FMUError(RuntimeError):
    """An FMU call failed: which FMU, which call, when, and what the FMU logged."""

    def __init__(self, fmu: str, call: str, time: float, status: str, log: list[str]):
        self.fmu, self.call, self.time, self.status, self.log = fmu, call, time, status, log
        tail = "; ".join(log[-3:]) if log else "no log message"
        super().__init__(f"FMU '{fmu}' failed in {call} at t = {time:.9g} s ({status}): {tail}")


def union_of(ref_lists):
    """(union, index): the value references of all lists, each once (first-seen order), and per
    list (by its bytes) the positions of its references in the union."""
    ref_lists = [np.asarray(refs, dtype=np.uint32) for refs in ref_lists]
    pos = {}
    for refs in ref_lists:
        for r in refs.tolist():
            pos.setdefault(r, len(pos))
    index = {refs.tobytes(): np.array([pos[r] for r in refs.tolist()], dtype=np.intp) for refs in ref_lists}
    return np.array(list(pos), dtype=np.uint32), index


@dataclass
class Slave:
    """One FMU instance. ``name`` is the instance name used in messages and result columns."""

    name: str
    path: Path
    md: object = None
    fmu: FMU2Slave = None
    unzip_dir: str = None
    log: list = field(default_factory=list)
    time: float = 0.0
    _arrays: dict = field(default_factory=dict)
    io_wall_s: float = 0.0      # wall time in getReal/setReal of this FMU through get_real/set_real
    io_wall_init_s: float = 0.0  # the part of io_wall_s spent up to the end of initialisation
    _group_index: dict = field(default_factory=dict)     # see group_reads
    _group_values: np.ndarray = None

    @classmethod
    def load(cls, name: str, path: Path, unzip_dir: str | None = None) -> "Slave":
        """An FMU's slave, not yet instantiated.

        Parameters
        ----------
        name : str
            The instance name (the master's and the log's).
        path : path
            The .fmu file.
        unzip_dir : str, optional
            Where it is (or is to be) unpacked; default a temporary folder.

        Returns
        -------
        Slave
            With ``vrs`` (variable name -> value reference) and ``variables`` read.
        """
        s = cls(name, Path(path).resolve())
        if unzip_dir is not None:           # fmpy hands the FMU its resources as a file URI: absolute
            unzip_dir = str(Path(unzip_dir).resolve())
        path = s.path
        s.md = read_model_description(str(path))
        from .fmu_cache import UNPACKED
        if unzip_dir is not None and (Path(unzip_dir) / UNPACKED).exists():   # unpacked once (fmu_cache)
            s.unzip_dir = unzip_dir
        else:
            s.unzip_dir = str(extract(str(path), unzipdir=unzip_dir))
        lib = Path(s.unzip_dir) / "binaries" / _platform_dir() / (s.md.coSimulation.modelIdentifier + _library_suffix())
        if not lib.is_file():   # e.g. the archive was read while another process rewrote it: once more
            s.unzip_dir = str(extract(str(path), unzipdir=unzip_dir))
            if not lib.is_file():
                raise FileNotFoundError(f"FMU '{name}' ({path}) has no binary {lib.relative_to(s.unzip_dir)}")
        s.vrs = {v.name: v.valueReference for v in s.md.modelVariables}
        s.types = {v.name: v.type for v in s.md.modelVariables}
        s.variables = {v.name: v for v in s.md.modelVariables}
        return s

    def _logger(self, component, instance, status, category, message):
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        text = text.replace("%%", "%")
        self.log.append(f"[{category.decode() if isinstance(category, bytes) else category}] {text}")

    def instantiate(self, logging: bool = True):
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE, fmi2StepFinishedTYPE)
        from fmpy import calloc, free

        # keep references to the callbacks: ctypes must not garbage-collect them
        self._callbacks = cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.stepFinished = fmi2StepFinishedTYPE()
        cb.componentEnvironment = None
        # Not fmpy.logging.addLoggerProxy: it keeps ONE global pointer to the last logger it
        # wrapped, so with several instances every FMU would log into the last one, and into
        # freed memory once that instance is gone (heap corruption seen at interpreter exit).
        # Our FMUs escape '%' (see curvedrail_fmi); the format string is shown as it comes.
        _KEEP_ALIVE.append(cb)   # the FMU may log until the process ends
        self.call("fmi2Instantiate", self.fmu.instantiate, False, cb, logging)
        return self

    def call(self, what: str, fn, *args):
        """Run an FMI call; an exception becomes FMUError with this FMU's log. Any call but
        fmi2GetReal may change the outputs: the grouped read (see group_reads) is then stale."""
        if what != "fmi2GetReal":
            self._group_values = None
        try:
            return fn(*args)
        except Exception as exc:  # fmpy raises FMICallException with the status
            raise FMUError(self.name, what, self.time, str(exc), list(self.log)) from exc

    def refs(self, names) -> np.ndarray:
        missing = [n for n in names if n not in self.vrs]
        if missing:
            raise KeyError(f"FMU '{self.name}' has no variable(s) {missing[:5]}")
        return np.array([self.vrs[n] for n in names], dtype=np.uint32)

    def set(self, names, values):
        """Set variables by name (Real or Integer, as the model description says)."""
        names = list(names)
        real = [n for n in names if self.types[n] == "Real"]
        vals = dict(zip(names, np.atleast_1d(values)))
        if real:
            self.call("fmi2SetReal", self.fmu.setReal, list(self.refs(real)), [float(vals[n]) for n in real])
        ints = [n for n in names if self.types[n] in ("Integer", "Enumeration")]
        if ints:
            self.call("fmi2SetInteger", self.fmu.setInteger, list(self.refs(ints)), [int(vals[n]) for n in ints])
        bools = [n for n in names if self.types[n] == "Boolean"]
        if bools:
            self.call("fmi2SetBoolean", self.fmu.setBoolean, list(self.refs(bools)), [bool(vals[n]) for n in bools])

    def get(self, names) -> list:
        """Values of variables by name (Real as float, Integer as int), e.g. calculated parameters."""
        names = list(names)
        out = {}
        real = [n for n in names if self.types[n] == "Real"]
        if real:
            out.update(zip(real, self.call("fmi2GetReal", self.fmu.getReal, list(self.refs(real)))))
        ints = [n for n in names if self.types[n] in ("Integer", "Enumeration")]
        if ints:
            out.update(zip(ints, self.call("fmi2GetInteger", self.fmu.getInteger, list(self.refs(ints)))))
        return [out[n] for n in names]

    def _buffers(self, refs):
        """ctypes value references and a value buffer for this list of references, made once: the
        master exchanges the same lists every step (fmpy's getReal/setReal rebuild both per call)."""
        refs = np.asarray(refs, dtype=np.uint32)
        key = refs.tobytes()
        b = self._arrays.get(key)
        if b is None:
            buf = np.zeros(len(refs))
            b = ((fmi2ValueReference * len(refs))(*refs.tolist()), len(refs), buf, buf.ctypes.data_as(POINTER(fmi2Real)))
            self._arrays[key] = b
        return b

    def group_reads(self, ref_lists):
        """Declare the lists of value references the master reads from this FMU. Between two calls
        that may change the FMU (doStep, setReal, setFMUstate, ...) they are then served by one
        fmi2GetReal of their union: one pythonfmu call costs some 10-20 µs whatever its length."""
        self._group, self._group_index = union_of(ref_lists)
        self._group_values = None

    def get_real(self, refs) -> np.ndarray:
        t0 = _perf_counter()
        idx = self._group_index.get(refs.tobytes()) if self._group_index and isinstance(refs, np.ndarray) else None
        if idx is not None:
            if self._group_values is None:
                self._group_values = self._read(self._group)
            out = self._group_values[idx]
        else:
            out = self._read(refs)
        self.io_wall_s += _perf_counter() - t0
        return out

    def _read(self, refs) -> np.ndarray:
        vr, n, buf, ptr = self._buffers(refs)
        self.call("fmi2GetReal", self.fmu.fmi2GetReal, self.fmu.component, vr, n, ptr)
        return buf.copy()

    def set_real(self, refs, values):
        t0 = _perf_counter()
        vr, n, buf, ptr = self._buffers(refs)
        buf[:] = values
        self.call("fmi2SetReal", self.fmu.fmi2SetReal, self.fmu.component, vr, n, ptr)
        self.io_wall_s += _perf_counter() - t0

    def do_step(self, t: float, h: float):
        self.time = t
        self.call("fmi2DoStep", self.fmu.doStep, t, h)
        self.time = t + h

    def get_state(self):
        return self.call("fmi2GetFMUstate", self.fmu.getFMUstate)

    def set_state(self, state):
        self.call("fmi2SetFMUstate", self.fmu.setFMUstate, state)

    def free_state(self, state):
        self.call("fmi2FreeFMUstate", self.fmu.freeFMUstate, state)

    def terminate(self):
        if self.fmu is None:
            return
        if getattr(self.fmu, "component", None) is None:   # instantiation failed: nothing to free
            self.fmu = None                                  # (a NULL component crashes the FMU)
            return
        try:
            self.fmu.terminate()
        except Exception:
            pass
        try:
            # fmi2FreeInstance only. fmpy's freeInstance also unloads the shared library; a
            # pythonfmu binary unloaded while the process's (shared) interpreter still holds
            # objects made through it has crashed later garbage collections (segfault). The
            # library stays loaded until the process ends.
            self.fmu.fmi2FreeInstance(self.fmu.component)
        except Exception:
            pass
        self.fmu = None
