"""The convolution engines of the rail FMU: the plain ring-buffer convolution, the one with
damped-exponential tails, and the force history with its gathered outputs.

Convolution engine. A ring buffer holds the future displacement under every wheel due to the
forces already applied; applying the forces of one step adds their kernels (a table row per pair)
to it. The response at the end of the step is exact for piecewise-constant forces, up to the
stated truncation and pruning of the table. Its state (buffer, step count) can be saved and
restored exactly.
"""
from __future__ import annotations


import numpy as np

from .. import kernels
from .tables import GreensTable
from .tailfit import TAIL_FIT, TAIL_POLES_TWO_PLANES, class_kinds, exp_tail_tables_cached, tail_file


class Convolution:
    """The rail under the wheels, stepped with piecewise-constant wheel forces (N, positive down).

    ``step(F)`` applies F over one step δt and returns the displacement (m, positive down) under
    every wheel at the end of the step. ``get_state``/``set_state`` copy the whole history.
    """

    def __init__(self, table: GreensTable, initial_forces=None):
        self.table = t = table
        self.n = t.n_wheels
        self.mem = t.memory
        recv, src = np.nonzero(t.pair_class >= 0)
        order = np.argsort(recv, kind="stable")
        self._recv, self._src = recv[order], src[order]
        self._cls = t.pair_class[self._recv, self._src]
        self._starts = np.flatnonzero(np.r_[True, np.diff(self._recv) != 0])
        self._recv_of_group = self._recv[self._starts]
        self.buffer = np.zeros((self.n, self.mem))   # future displacement (ring buffer)
        self.head = 0                                # column of the next step's displacement
        self.k = 0                                   # steps taken
        self.u = np.zeros(self.n)
        if initial_forces is not None:
            self.preload(initial_forces)

    def source_positions(self, k: int) -> np.ndarray:
        """Lattice index in the bay of every wheel at the start of step k."""
        return np.mod(self.table.source_offset + k, self.table.M)

    def preload(self, F):
        """Start as if the forces F had acted for the whole memory (the quasi-static state)."""
        F = np.asarray(F, dtype=float)
        k0 = self.k
        n = self.mem + 3            # the last 3 outputs also see the whole memory (for differences)
        self.k -= n
        for _ in range(n):
            self.step(F)
        self.k = k0

    def free_response(self, steps: int = 1) -> np.ndarray:
        """Displacement ``steps`` steps ahead due to the forces already applied (steps <= memory)."""
        return self.buffer[:, (self.head + steps - 1) % self.mem].copy()

    def predict(self):
        """(u_free, C0) for the coming step: u_end = u_free + C0 @ F for forces F held over it.

        u_free (m) is the displacement at the end of the step due to the forces already applied;
        C0 (m/N, n × n) the compliance of the rail under the wheels over one step (lag-0 kernels).
        Does not advance the engine: for implicit (monolithic) contact solutions.
        """
        q = self.source_positions(self.k)
        C0 = np.zeros((self.n, self.n))
        C0[self._recv, self._src] = self.table.K[self._cls, q[self._src], 0]
        return self.free_response(1), C0

    def step(self, F) -> np.ndarray:
        """Apply the wheel forces F (N, positive down) over one step; displacement at its end."""
        F = np.asarray(F, dtype=float)
        q = self.source_positions(self.k)
        rows = self.table.K[self._cls, q[self._src]]
        rows *= F[self._src, None]
        contrib = np.add.reduceat(rows, self._starts, axis=0)
        h, n = self.head, self.mem
        buf = self.buffer
        g = self._recv_of_group
        buf[g, h:] += contrib[:, : n - h]
        if h:
            buf[g, :h] += contrib[:, n - h:]
        self.u = buf[:, h].copy()
        buf[:, h] = 0.0
        self.head = (h + 1) % n
        self.k += 1
        return self.u

    def get_state(self) -> dict:
        return {"buffer": self.buffer.copy(), "head": self.head, "k": self.k, "u": self.u.copy()}

    def set_state(self, state: dict):
        self.buffer = np.array(state["buffer"], dtype=float, copy=True)
        self.head = int(state["head"])
        self.k = int(state["k"])
        self.u = np.array(state["u"], dtype=float, copy=True)


class ExpTailConvolution(Convolution):
    """:class:`Convolution` with each kernel's tail represented by damped exponentials.

    The first ``fine`` lags are convolved exactly (8 ms by default, else 20 or 50 ms: the first of
    ``fine_s`` whose tail fit is within ``max_fit_error``); beyond, every kernel is fitted as
    h[m] ≈ Re Σ_p α_p(class, q) z_p^{m − fine} with poles z_p shared by all kernels (matrix pencil
    on a few strong tails, least squares for the α; ``_fit_tails``). The fit error is reported in
    ``fit`` (largest pointwise error over the peak kernel value, and of the kernel sums over the
    largest sum; per kind of kernel for a table with both planes, which gets
    TAIL_POLES_TWO_PLANES poles by default) and checked against :class:`Convolution` in tests/core/test_greens.py; if it exceeds
    ``max_fit_error`` the tail is not used (plain convolution of the whole memory).

    Evaluation. The exponentials are extended back to lag 0, h[m] = r[m] + Re Σ_p β_p z_p^m with
    β = α z^(−fine) and the residual r = h − Re Σ β z^m on the first ``fine`` lags (exact there).
    A force then enters the recursive state of its receiver, Y ← z Y + β F (the poles are shared,
    so all pairs of a receiver share one state), in the step it is applied, and leaves it
    (−β z^mem F) ``mem`` steps later, where the table's kernels end. The pairs are laid out by
    receiver in fixed slots, and the table row (class, source position) of every slot for every
    position of the train in the bay is precomputed: one gather of [r | β | β z^mem] rows and one
    batched product per step give the whole update.
    """

    def __init__(self, table: GreensTable, initial_forces=None, fine_s=TAIL_FIT[0], n_poles: int | None = None,
                 max_fit_error: float = TAIL_FIT[2]):
        super().__init__(table)
        if n_poles is None:
            n_poles = TAIL_FIT[1] if class_kinds(table) is None else TAIL_POLES_TWO_PLANES
        K, mem, M = table.K, self.mem, table.M
        self.fine, z, self._hot, self.fit = exp_tail_tables_cached(table, fine_s, n_poles, max_fit_error)
        self.tail_file = tail_file(table, fine_s, n_poles, max_fit_error)     # where the fit is kept
        self._z = z
        f, P = self.fine, len(z)
        Kf = K[:, :, :f].reshape(-1, f)
        self._Kfine = np.concatenate([Kf, np.zeros((1, f))])                         # exact first lags
        # slots: the pairs of receiver i in [i, 0..S-1] (S: most pairs of one receiver; unused
        # slots read the zero row); the table row of every slot for every step mod M
        npairs = len(self._src)
        counts = np.diff(np.r_[self._starts, npairs])
        slot = np.arange(npairs) - np.repeat(self._starts, counts)
        pair = np.full((self.n, counts.max()), -1)
        pair[self._recv, slot] = np.arange(npairs)
        used = pair >= 0
        if not np.all(np.diag(table.pair_class) >= 0):
            raise ValueError("every wheel must keep its own kernel (pair_class[i, i] >= 0)")
        q = np.mod(table.source_offset[None, :] + np.arange(M)[:, None], M)          # (M, wheels)
        rows = self._cls[None, :] * M + q[:, self._src]                                # (M, pairs)
        # (M, n, S), C order: the rows of one step lie together (the kernels read them per step)
        self._rows = np.ascontiguousarray(np.where(used[None], rows[:, np.maximum(pair, 0)], len(Kf)))
        self._slot_src = np.where(used, self._src[np.maximum(pair, 0)], 0)            # (n, S)
        self._self_slot = np.argmax((self._slot_src == np.arange(self.n)[:, None]) & used, axis=1)
        #: the receivers 0 .. active − 1 that the compiled steps update (the others' displacements
        #: are left stale: receivers read by a GatherOutput instead)
        self.active = self.n
        self.buffer = np.zeros((self.n, 2 * f))      # exact part: columns head .. head + fine − 1
        self.Y = np.zeros((self.n, P), dtype=complex)                # exponential state per receiver
        self.Y_out = np.zeros((mem, self.n, P), dtype=complex)       # −β z^mem F, by step mod mem
        if initial_forces is not None:
            self.preload(initial_forces)

    @property
    def lags01(self) -> np.ndarray:
        """The first two lags of the kernel of every table row (m/N, rows × 2; last: the zero row)."""
        try:
            return self._K01
        except AttributeError:
            self._K01 = np.ascontiguousarray(self._Kfine[:, :2])
            self._K0 = np.ascontiguousarray(self._K01[:, 0])
            return self._K01

    @property
    def lag0(self) -> np.ndarray:
        """The lag-0 kernel of every table row (contiguous, from :attr:`lags01`)."""
        try:
            return self._K0
        except AttributeError:
            self.lags01
            return self._K0

    @property
    def _tail(self) -> bool:
        return self.fit.get("used", False)

    def free_response(self, steps: int = 1) -> np.ndarray:
        """Displacement ``steps`` steps ahead due to the forces already applied (steps <= fine)."""
        u = self.buffer[:, self.head + steps - 1].copy()
        Y = self.Y
        for s in range(steps):
            Y = Y * self._z + self.Y_out[(self.k + s) % self.mem]
        return u + Y.sum(axis=1).real

    def predict(self):
        C0 = np.zeros((self.n, self.n))
        np.add.at(C0, (np.arange(self.n)[:, None], self._slot_src), self._Kfine[self._rows[self.k % self.table.M], 0])
        return self.free_response(1), C0

    def held_compliance(self, steps: int) -> np.ndarray:
        """Displacement of receiver i at the end of the next ``steps`` steps per unit force of the
        source in slot [i, s] (``_slot_src``) held over them (m/N, shape (n, S); steps <= fine)."""
        if steps == 1:                                                  # the usual case: lag 0 only
            return self.lag0[self._rows[self.k % self.table.M]]
        s = np.arange(steps)
        rows = self._rows[(self.k + s) % self.table.M]                  # (steps, n, S)
        return self._Kfine[rows, (steps - 1 - s)[:, None, None]].sum(axis=0)

    #: step through the compiled kernel (curvedrail.kernels.rail) when numba is there
    use_jit = True

    def step(self, F) -> np.ndarray:
        F = np.asarray(F, dtype=float)
        if self.use_jit and (jit := kernels.load("rail")) is not None:
            k = self.k
            u = np.zeros(self.n)
            self.head = jit.exp_tail_receivers(F, self._slot_src, self._rows[k % self.table.M], self._hot, self.fine,
                                               len(self._hot) - 1, self.buffer, self.head, self.Y,
                                               self.Y_out[k % self.mem], self._z, self._tail, u, 0, self.active)
            self.u = u
            self.k = k + 1
            return u
        return self._step_numpy(F)

    def _step_numpy(self, F) -> np.ndarray:
        """:meth:`step` in numpy (the reference of the compiled kernel)."""
        k, h, f = self.k, self.head, self.fine
        out = np.matmul(F[self._slot_src][:, None, :], self._hot[self._rows[k % self.table.M]])[:, 0]
        buf = self.buffer
        buf[:, h:h + f] += out[:, :f]
        if self._tail:
            P, slot = len(self._z), k % self.mem
            Y = self.Y * self._z
            Y += out[:, f:f + 2 * P].view(complex)
            Y += self.Y_out[slot]
            self.Y = Y
            self.Y_out[slot] = out[:, f + 2 * P:].view(complex)    # leaves the state mem steps later
            u = buf[:, h] + Y.real.sum(axis=1)
        else:
            u = buf[:, h].copy()
        if h + 1 == f:                               # shift the exact part back to column 0
            buf[:, :f] = buf[:, f:]
            buf[:, f:] = 0.0
            self.head = 0
        else:
            self.head = h + 1
        self.u = u
        self.k = k + 1
        return u

    def get_state(self) -> dict:
        st = super().get_state()
        st.update({"Y": self.Y.copy(), "Y_out": self.Y_out.copy()})
        return st

    def set_state(self, state: dict):
        super().set_state(state)
        self.Y = np.array(state["Y"], dtype=complex, copy=True)
        self.Y_out = np.array(state["Y_out"], dtype=complex, copy=True)


class ForceHistory:
    """The forces of the last ``mem`` steps of every source (N), newest first in a contiguous
    window (a doubled ring), for :class:`GatherOutput`."""

    def __init__(self, n: int, mem: int):
        self.H = np.zeros((n, 2 * mem))
        self.mem = mem
        self.p = 0                      # H[:, p + m]: the force m steps before the newest

    def push(self, F_w):
        """The forces F_w[:, j] (n, K) of K more steps, oldest first."""
        F_w = np.ascontiguousarray(F_w, dtype=float)
        if (jit := kernels.load("rail")) is not None:
            self.p = jit.history_push(F_w, self.H, self.p)
            return
        mem = self.mem
        for F in F_w.T:
            self.p = self.p - 1 if self.p > 0 else mem - 1
            self.H[:, self.p] = self.H[:, self.p + mem] = F

    def preload(self, F):
        """As if the forces F had acted for the whole memory."""
        self.H[:] = np.asarray(F, dtype=float)[:, None]

    def get_state(self) -> dict:
        return {"H": self.H.copy(), "p": self.p}

    def set_state(self, state: dict):
        self.H = np.array(state["H"], dtype=float, copy=True)
        self.p = int(state["p"])


class GatherOutput:
    """The displacement of some receivers of a table at the end of a step, summed from the force
    history (:class:`ForceHistory`) over the whole memory: the plain convolution of
    :class:`Convolution`, evaluated only when it is read (outputs that nothing inside a step
    needs, such as the twist and the lateral displacement under the wheels),

        u_i(k) = Σ_j Σ_{m < mem} K[c_ij, (ℓ_j + k − m) mod M, m] F_j(k − m),

    with k the last step taken. The kernels are stored by the source's lattice position at the
    output, D[c, q, m] = K[c, (q − m) mod M, m], so that each sum over m is contiguous."""

    def __init__(self, table: GreensTable, receivers):
        t = table
        self.receivers = np.asarray(receivers, dtype=np.int64)
        pc = t.pair_class[self.receivers]                                # (receivers, sources)
        used = np.unique(pc[pc >= 0])
        remap = np.full(t.K.shape[0], -1)
        remap[used] = np.arange(len(used))
        S = int((pc >= 0).sum(axis=1).max())
        self.slot_src = np.zeros((len(self.receivers), S), dtype=np.int64)
        self.slot_cls = np.full((len(self.receivers), S), -1, dtype=np.int64)
        for r, row in enumerate(pc):
            js = np.flatnonzero(row >= 0)
            self.slot_src[r, :len(js)] = js
            self.slot_cls[r, :len(js)] = remap[row[js]]
        M, mem = t.M, t.memory
        q, m = np.arange(M)[:, None], np.arange(mem)[None, :]
        self.D = np.ascontiguousarray(t.K[used][:, (q - m) % M, m])      # (classes, M, mem)
        self.offset = np.ascontiguousarray(t.source_offset, dtype=np.int64)
        self.mem = mem

    def value(self, history: ForceHistory, k: int) -> np.ndarray:
        """The receivers' displacement at the end of step k (the newest in ``history``)."""
        out = np.empty(len(self.receivers))
        H, p = history.H, history.p
        if (jit := kernels.load("rail")) is not None:
            jit.gather(H, p, self.D, self.slot_src, self.slot_cls, self.offset, k, out)
            return out
        M = self.D.shape[1]
        rows = self.D[np.maximum(self.slot_cls, 0), (self.offset[self.slot_src] + k) % M]   # (r, S, mem)
        hist = H[self.slot_src, p:p + self.mem]
        return np.where(self.slot_cls >= 0, (rows * hist).sum(axis=2), 0.0).sum(axis=1)


