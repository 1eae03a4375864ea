"""An FMU in a worker process of its own, driven like an in-process :class:`railcosim.fmi.Slave`.

Python FMUs (pythonfmu) run inside their host's interpreter and hold its global interpreter lock,
so two of them in one process never run at the same time. :class:`RemoteSlave` loads the FMU with
fmpy in a child process (``python -m railcosim.fmi.remote`` on one end of a socket pair; off POSIX,
multiprocessing's spawn) and forwards every call to it; the pipelined algorithm
(:mod:`railcosim.coupling.pipelined`) starts the FMU's step with :meth:`RemoteSlave.step_async` and
collects its outputs with :meth:`RemoteSlave.step_wait` while the other FMU steps in the master's
process, on the other core.

Messages are pickled tuples; the step's inputs and outputs travel as float64 bytes. Both sides
poll the connection for 2 ms (``CURVEDRAIL_SPIN_S``) before they block on it (a blocked process
takes tens of µs to wake up; a step takes about 100 µs). An FMU failure in the worker comes back as the same
:class:`FMUError` (FMU, call, time, status, log); a worker that dies is reported as a failure of
its FMU with its exit code.
"""
from __future__ import annotations

import multiprocessing
import os
import pickle
import select
import socket
import subprocess
import sys
import time as _time
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from .slave import FMUError, Slave, union_of

_SPIN_S = float(os.environ.get("CURVEDRAIL_SPIN_S", "2e-3"))   # poll this long before blocking on the pipe


class _Channel:
    """One end of the pipe: messages are bytes, either a step (b"S" + float64 values) or a pickle.
    ``recv`` polls for up to _SPIN_S before it blocks."""

    def __init__(self, conn):
        self.conn = conn
        if hasattr(select, "poll"):
            p = select.poll()
            p.register(conn.fileno(), select.POLLIN)
            self._poll = p.poll
        else:                              # Windows: the connection's own poll (timeout in s)
            self._poll = lambda timeout=None: conn.poll(None if timeout is None else timeout / 1000.0)

    def send(self, msg):
        self.conn.send_bytes(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))

    def send_values(self, values: np.ndarray):
        self.conn.send_bytes(b"S" + values.tobytes())

    def recv(self):
        """A pickled message (unpickled), or the float64 array of a step message."""
        poll = self._poll
        if not poll(0):
            t_end = _time.perf_counter() + _SPIN_S
            while not poll(0):
                if _time.perf_counter() > t_end:
                    poll()                  # block
                    break
        data = self.conn.recv_bytes()
        if data[:1] == b"S":
            return np.frombuffer(data, offset=1)
        return pickle.loads(data)

    def close(self):
        self.conn.close()


def _error(exc) -> tuple:
    if isinstance(exc, FMUError):
        return ("fmu_error", exc.fmu, exc.call, exc.time, exc.status, list(exc.log))
    return ("error", f"{type(exc).__name__}: {exc}")


def _serve(conn, name: str, path: str, unzip_dir: str | None):
    """Worker process: load the FMU and execute the master's messages until 'quit'."""
    conn = _Channel(conn)
    try:
        s = Slave.load(name, Path(path), unzip_dir)
    except BaseException as exc:  # noqa: BLE001 - reported to the master
        conn.send(_error(exc))
        return
    conn.send(("ok", s.unzip_dir))
    step_wall, in_refs, out_refs, early_refs = 0.0, None, None, None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break
        if isinstance(msg, np.ndarray):             # a step: [t, h, inputs...] -> the outputs
            try:
                s.set_real(in_refs, msg[2:])
                if early_refs is not None:          # outputs that depend on these inputs, before the step
                    t0 = _time.perf_counter()
                    early = s._read(early_refs)
                    s.io_wall_s += _time.perf_counter() - t0
                    conn.send_values(early)
                t0 = _time.perf_counter()
                s.do_step(float(msg[0]), float(msg[1]))
                step_wall += _time.perf_counter() - t0
                conn.send_values(s.get_real(out_refs))
            except BaseException as exc:  # noqa: BLE001 - reported to the master, the worker lives on
                conn.send(_error(exc))
            continue
        kind = msg[0]
        try:
            if kind == "step_setup":                # the value references of the steps to come
                in_refs, out_refs = msg[1], msg[2]
                early_refs = msg[3] if len(msg) > 3 else None
                reply = ("ok", None)
            elif kind == "call":                    # an fmpy FMU2Slave method through Slave.call
                _, what, fname, args = msg
                reply = ("ok", s.call(what, getattr(s.fmu, fname), *args))
            elif kind == "method":                  # a Slave method
                _, mname, args = msg
                out = getattr(s, mname)(*args)
                reply = ("ok", out.tobytes() if isinstance(out, np.ndarray) else None if out is s else out)
            elif kind == "stats":
                reply = ("ok", {"log": list(s.log), "io_wall_s": s.io_wall_s, "io_wall_init_s": s.io_wall_init_s,
                                "step_wall_s": step_wall})
            elif kind == "quit":
                s.terminate()
                conn.send(("ok", None))
                break
            else:
                reply = ("error", f"unknown message {kind!r}")
        except BaseException as exc:  # noqa: BLE001 - reported to the master, the worker lives on
            reply = _error(exc)
        conn.send(reply)


class _Process:
    """A worker started with subprocess, with the bits of multiprocessing.Process used here."""

    def __init__(self, popen):
        self._p = popen

    @property
    def exitcode(self):
        return self._p.poll()

    def join(self, timeout=None):
        try:
            self._p.wait(timeout)
        except subprocess.TimeoutExpired:
            pass

    def is_alive(self):
        return self._p.poll() is None

    def kill(self):
        self._p.kill()
        self._p.wait()


def _start_worker(name: str, path: str, unzip_dir: str | None):
    """(connection, process) of a new worker. POSIX: ``python -m railcosim.fmi.remote`` on one end of a
    socket pair (no re-import of the caller's main module, unlike multiprocessing's spawn);
    elsewhere multiprocessing's spawn (the caller's main module then needs the usual
    ``if __name__ == "__main__"`` guard)."""
    if os.name == "posix":
        a, b = socket.socketpair()
        proc = subprocess.Popen([sys.executable, "-m", "railcosim.fmi.remote", str(b.fileno()), name, path, unzip_dir or ""],
                                pass_fds=(b.fileno(),))
        b.close()
        return Connection(a.detach()), _Process(proc)
    ctx = multiprocessing.get_context("spawn")
    conn, child = ctx.Pipe()
    proc = ctx.Process(target=_serve, args=(child, name, path, unzip_dir), daemon=True, name=f"fmu-{name}")
    proc.start()
    child.close()
    return conn, proc


class _Fn:
    """Stands for the fmpy FMU2Slave method ``fname`` of the remote FMU (see RemoteSlave.call)."""

    def __init__(self, fname: str):
        self.fname = fname


class _FMUProxy:
    def __getattr__(self, fname: str) -> _Fn:
        return _Fn(fname)


class RemoteSlave:
    """A :class:`railcosim.fmi.Slave` whose FMU runs in a worker process (same methods as far as
    the masters use them; FMU states are not supported: they cannot leave their process)."""

    def __init__(self, name: str, path: Path, unzip_dir: str | None = None):
        self.name, self.path = name, Path(path).resolve()
        path = self.path
        unzip_dir = None if unzip_dir is None else str(Path(unzip_dir).resolve())   # the worker's cwd may differ
        self.md = read_model_description(str(path))
        self.vrs = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.fmu = _FMUProxy()
        self.time = 0.0
        self.log: list = []
        self.io_wall_s = self.io_wall_init_s = self.step_wall_s = 0.0
        self._cache, self._cache_index, self._pending, self._deferred = None, {}, None, None
        self._step_key, self._step_buf, self._early = None, None, False
        conn, self._proc = _start_worker(name, str(path), unzip_dir)
        self._conn = _Channel(conn)
        self.unzip_dir = self._reply("fmi2Instantiate")

    @classmethod
    def load(cls, name: str, path: Path, unzip_dir: str | None = None) -> "RemoteSlave":
        return cls(name, path, unzip_dir)

    # -- messages ---------------------------------------------------------------------------------
    def _reply(self, what: str):
        try:
            msg = self._conn.recv()
        except (EOFError, OSError):
            raise self._died(what) from None
        if isinstance(msg, np.ndarray):
            return msg
        if msg[0] == "ok":
            return msg[1]
        if msg[0] == "fmu_error":
            _, fmu, call, t, status, log = msg
            self.log = log
            raise FMUError(fmu, call, t, status, log)
        raise FMUError(self.name, what, self.time, msg[1], self.log)

    def _rpc(self, what: str, msg: tuple):
        if self._pending is not None:
            raise RuntimeError(f"FMU '{self.name}': a step is in flight (call step_wait first)")
        if self._deferred is not None:       # the reply of a call sent without waiting (instantiate)
            what0, self._deferred = self._deferred, None
            self._reply(what0)
        try:
            self._conn.send(msg)
        except OSError:
            raise self._died(what) from None
        return self._reply(what)

    def _died(self, what: str) -> FMUError:
        self._proc.join(1.0)
        return FMUError(self.name, what, self.time, f"its worker process died (exit code {self._proc.exitcode})",
                        self.log)

    def call(self, what: str, fn, *args):
        self._cache = None
        return self._rpc(what, ("call", what, fn.fname, args))

    def _method(self, mname: str, *args):
        return self._rpc(mname, ("method", mname, args))

    # -- the Slave interface ----------------------------------------------------------------------
    def instantiate(self, logging: bool = True):
        """Start fmi2Instantiate in the worker and return at once: the next call waits for it (and
        raises its error), so the master instantiates its other FMUs meanwhile."""
        if self._pending is not None or self._deferred is not None:
            raise RuntimeError(f"FMU '{self.name}': a call is in flight")
        try:
            self._conn.send(("method", "instantiate", (logging,)))
        except OSError:
            raise self._died("fmi2Instantiate") from None
        self._deferred = "fmi2Instantiate"
        return self

    refs = Slave.refs

    def set(self, names, values):
        self._cache = None
        self._method("set", list(names), [float(x) for x in np.atleast_1d(values)])

    def get(self, names) -> list:
        return self._method("get", list(names))

    def group_reads(self, ref_lists):
        """As Slave.group_reads; the union is also what step_async's reply carries."""
        ref_lists = [np.asarray(r, dtype=np.uint32) for r in ref_lists]
        self._group, self._cache_index = union_of(ref_lists)
        self._cache, self._step_key = None, None
        self._method("group_reads", ref_lists)

    def get_real(self, refs) -> np.ndarray:
        refs = np.asarray(refs, dtype=np.uint32)
        idx = self._cache_index.get(refs.tobytes())
        if idx is not None:
            if self._cache is None:
                self._cache = np.frombuffer(self._method("get_real", self._group))
            return self._cache[idx]
        return np.frombuffer(self._method("get_real", refs)).copy()

    def set_real(self, refs, values):
        self._cache = None
        self._method("set_real", np.asarray(refs, dtype=np.uint32), np.asarray(values, dtype=float))

    def do_step(self, t: float, h: float):
        self._cache = None
        self.time = t
        self._method("do_step", t, h)
        self.time = t + h

    def step_async(self, t: float, h: float, in_refs, values, early_refs=None):
        """Start set_real(in_refs, values) + doStep(t, h) + the grouped read in the worker. With
        ``early_refs``, the worker reads those outputs between the set_real and the doStep and
        sends them at once: collect them with :meth:`early_wait` while the step runs."""
        if self._pending is not None:
            raise RuntimeError(f"FMU '{self.name}': a step is already in flight")
        early = None if early_refs is None else np.asarray(early_refs, dtype=np.uint32)
        key = np.asarray(in_refs, dtype=np.uint32).tobytes() + b"|" + (b"" if early is None else early.tobytes())
        if key != self._step_key:
            self._rpc("step_setup", ("step_setup", np.asarray(in_refs, dtype=np.uint32).copy(), self._group, early))
            self._step_key = key
        self._early = early is not None
        self._cache = None
        self.time = t
        buf = self._step_buf
        if buf is None or len(buf) != len(values) + 2:
            buf = self._step_buf = np.empty(len(values) + 2)
        buf[0], buf[1] = t, h
        buf[2:] = values
        try:
            self._conn.send_values(buf)
        except OSError:
            raise self._died("fmi2DoStep") from None
        self._pending = t + h

    def early_wait(self) -> np.ndarray:
        """The early outputs of the step in flight (see step_async)."""
        self._early = False
        try:
            return self._reply("fmi2GetReal")
        except FMUError:
            self._pending = None            # the worker skipped the step
            raise

    def step_wait(self):
        """Wait for the step started by step_async; its outputs then serve get_real."""
        if self._early:                     # not collected: drop them
            self.early_wait()
        t_next, self._pending = self._pending, None
        self._cache = self._reply("fmi2DoStep")
        self.time = t_next

    def get_state(self):
        raise NotImplementedError(f"FMU '{self.name}' runs in a worker process: its FMU states cannot be used here")

    set_state = free_state = get_state

    def terminate(self):
        """Terminate and free the FMU, fetch its log and timings, end the worker."""
        if self._proc is None:
            return
        try:
            if self._pending is not None:
                try:
                    self.step_wait()
                except FMUError:
                    pass
            st = self._rpc("stats", ("stats",))
            self.log, self.io_wall_s, self.io_wall_init_s = st["log"], st["io_wall_s"], st["io_wall_init_s"]
            self.step_wall_s = st["step_wall_s"]
            self._rpc("fmi2Terminate", ("quit",))
        except FMUError:
            pass
        finally:
            self._conn.close()
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.kill()
            code = self._proc.exitcode
            if code not in (0, None):      # after its last reply: the results are complete, but say so
                self.log.append(f"[master] the worker process of FMU '{self.name}' ended with exit code {code} "
                                f"after the run")
            self._proc = None


if __name__ == "__main__":       # the worker: python -m railcosim.fmi.remote FD NAME PATH UNZIP_DIR
    _fd, _name, _path, _unzip = sys.argv[1:5]
    _serve(Connection(int(_fd)), _name, _path, _unzip or None)
    # A normal exit: the aborts at exit seen here (about 1 in 10 runs) were pythonfmu 0.7.0's
    # write into freed memory at exit, which curvedrail_fmi prevents (tests/fmu/test_host_exit.py).
