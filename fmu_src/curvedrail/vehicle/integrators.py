"""Time integration of the half-vehicle model: with Hertz contact (:class:`ContactIntegrator`,
:class:`VehicleIntegrator`) and driven by given wheel forces (:class:`ForceDrivenIntegrator`).

:class:`ContactIntegrator`: the linear part, with the contact linearised at the static wheel
loads (k0 ~ 1.19e9 N/m at 70 kN), discretised exactly (``scipy.linalg.expm`` of the augmented
first-order system); over each substep (<= h_max, default 1e-4 s) the input e = r - u is linear
in time and the non-linear remainder g = F(delta) - k0 delta a quadratic in time (value and slope
at the start, value at the end) solved implicitly at the end by Newton's method: exact for a
linear contact, third order in the remainder; substeps where a wheel is out of contact are
refined (8x, 64x where a contact opens or closes). Its accuracy against DOP853:
docs/verification.md (tests/core/test_vehicle.py).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .. import kernels
from .._validate import ParameterError, finite_array, positive
from .contact import hertz_stiffness
from ..errors import ConvergenceError
from .cars import VehicleModel



class ContactIntegrator:
    """Time integrator of M q'' + C q' + K q = f - B F(delta), delta = B^T q + e(t),
    e = -u_rail + r (per wheel), F = Hertz(delta) (Zhai). ``mass``: the diagonal of M (kg, kg m²)
    or the whole symmetric M (a car on two rails in contact coordinates,
    :func:`curvedrail.vehicle.two_sided.contact_coordinates`; the numpy path only).

    Over each substep tau (<= ``h_max``, s) the input e(t) varies linearly between its end
    values; the linear part (with the contact linearised as k0*delta, k0 = dF/ddelta at
    ``F_static``) is propagated exactly (``scipy.linalg.expm`` of the system augmented by
    the input polynomials), and the remainder g = F(delta) - k0*delta is a quadratic in
    time (g and dg/dt at the start, g at the end), solved implicitly at the substep end by
    Newton's method.  Substeps with a wheel out of contact are refined (``refine_factor``,
    ``refine_depth``).  Contact loss is detected at substep ends.
    State: ``x`` = [q, q'] (m, rad, m/s, rad/s), ``F`` (N), ``t`` (s); see :meth:`get_state`.
    """

    def __init__(self, mass, C, K, f, wheel_dofs, G, F_static, h_max: float = 1e-4):
        M = np.asarray(mass, float)
        if M.ndim == 2:                           # a full mass matrix: symmetric positive definite
            if M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)) or not np.allclose(M, M.T, rtol=1e-12, atol=0):
                raise ParameterError("mass is invalid: must be a finite symmetric matrix")
            np.linalg.cholesky(M)                 # LinAlgError if not positive definite
            self.mass = M
        else:
            self.mass = finite_array("mass", mass, positive_values=True)
        n = self.mass.shape[0]
        self.C = np.asarray(C, float).reshape(n, n)
        self.K = np.asarray(K, float).reshape(n, n)
        self.f = np.asarray(f, float).reshape(n)
        self.wheel_dofs = np.asarray(wheel_dofs, int)
        nw = self.wheel_dofs.size
        self.G = np.broadcast_to(np.asarray(G, float), (nw,)).copy()
        self.F_static = finite_array("F_static", F_static, positive_values=True)
        self.h_max = positive("h_max", h_max)
        self.n, self.nw = n, nw
        self.k0 = hertz_stiffness(self.F_static, self.G)
        self._iG, self._c15 = 1.0 / self.G, 1.5 / self.G
        self._wv = n + self.wheel_dofs            # state index of the wheel velocities
        Kt = self.K.copy()
        Kt[self.wheel_dofs, self.wheel_dofs] += self.k0
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        Bin = np.zeros((2 * n, 2 * nw + 1))        # inputs w = [e, g, 1]
        if self.mass.ndim == 2:
            Minv = np.linalg.inv(self.mass)
            minv = np.diag(Minv).copy()
            A[n:, :n] = -Minv @ Kt
            A[n:, n:] = -Minv @ self.C
            Bin[n:, :nw] = -Minv[:, self.wheel_dofs] * self.k0[None, :]
            Bin[n:, nw:2 * nw] = -Minv[:, self.wheel_dofs]
            Bin[n:, 2 * nw] = Minv @ self.f
        else:
            Minv, minv = None, 1.0 / self.mass
            A[n:, :n] = -minv[:, None] * Kt
            A[n:, n:] = -minv[:, None] * self.C
            Bin[n + self.wheel_dofs, np.arange(nw)] = -self.k0 * minv[self.wheel_dofs]
            Bin[n + self.wheel_dofs, nw + np.arange(nw)] = -minv[self.wheel_dofs]
            Bin[n:, 2 * nw] = self.f * minv
        self._A, self._Bin = A, Bin
        self._cache = {}
        self._last_tau, self._last_disc = None, None
        # accelerations of every DOF: qdd = M^-1 (f - C v - K q - B F)
        self._minv = minv
        self._Minv = Minv                           # None for a diagonal mass
        self.x = np.zeros(2 * n)
        self.F = np.zeros(nw)
        self.contact_lost = np.zeros(nw, bool)
        self.contact_lost_in_step = np.zeros(nw, bool)
        self.t = 0.0
        self.newton_tol_m = 1e-15
        self.newton_iterations = 0      # Newton corrections made (diagnostic counter)
        self._work = np.zeros(2 * n + 4 * nw)
        self.refine_factor = 8      # substep refinement where a wheel is out of contact
        self.refine_depth = 2       # levels of refinement (h_max / 64 at contact transitions)
        self.use_jit = Minv is None  # substep_with_rail through the compiled kernel if numba is there
        #                             (its block layout assumes a diagonal mass)

    # ---- discretisation --------------------------------------------------------------
    def _disc(self, tau: float):
        if tau == self._last_tau:
            return self._last_disc
        d = self._disc_build(tau)
        self._last_tau, self._last_disc = tau, d
        return d

    def _disc_build(self, tau: float):
        """Exact discretisation over ``tau`` for inputs w = [e, g, 1] held as polynomials in
        sigma = t/tau: e linear, g quadratic (value and slope at the start, value at the end)."""
        key = round(tau, 15)
        d = self._cache.get(key)
        if d is None:
            n2, m, nw = 2 * self.n, 2 * self.nw + 1, self.nw
            Ma = np.zeros((n2 + 3 * m, n2 + 3 * m))
            Ma[:n2, :n2] = self._A * tau
            Ma[:n2, n2:n2 + m] = self._Bin * tau
            Ma[n2:n2 + m, n2 + m:n2 + 2 * m] = np.eye(m)
            Ma[n2 + m:n2 + 2 * m, n2 + 2 * m:] = np.eye(m)
            E = scipy.linalg.expm(Ma)
            Phi = E[:n2, :n2]
            Ga, Gb, Gc = E[:n2, n2:n2 + m], E[:n2, n2 + m:n2 + 2 * m], E[:n2, n2 + 2 * m:]
            ie, ig = slice(0, nw), slice(nw, 2 * nw)
            big = np.hstack([Phi, Ga[:, ie] - Gb[:, ie], Ga[:, ig] - 2 * Gc[:, ig],
                             Gb[:, ig] - 2 * Gc[:, ig], Gb[:, ie]])
            c = Ga[:, 2 * nw].copy()
            Gg1 = 2 * Gc[:, ig]
            D = Gg1[self.wheel_dofs]
            d = (big, c, np.ascontiguousarray(Gg1), D, np.diag(D).copy())
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = d
        return d

    # ---- one substep -----------------------------------------------------------------
    def _substep(self, tau, e0, e1):
        """Advance x over tau with e linear from e0 to e1; sets x, F, contact_lost."""
        big, c, Gg1, D, dD = self._disc(tau)
        wd, iG, c15, k0, n2, nw = self.wheel_dofs, self._iG, self._c15, self.k0, 2 * self.n, self.nw
        w = self._work
        x0 = self.x
        w[:n2] = x0
        w[n2:n2 + nw] = e0
        d0 = x0[wd] + e0
        dp0 = np.maximum(d0, 0.0) * iG
        s0 = np.sqrt(dp0)
        g0 = dp0 * s0 - k0 * d0                               # remainder g = F - k0 delta
        w[n2 + nw:n2 + 2 * nw] = g0
        tg0 = (c15 * s0 - k0) * (tau * x0[self._wv] + (e1 - e0))   # tau dg/dt at the start
        w[n2 + 2 * nw:n2 + 3 * nw] = tg0
        w[n2 + 3 * nw:] = e1
        xl = big @ w
        xl += c
        dstar = xl[wd] + e1
        delta = dstar + D @ (g0 + tg0)                        # predictor g1 = g0 + tau g0'
        tol2 = self.newton_tol_m ** 2
        for it in range(50):
            dp = np.maximum(delta, 0.0) * iG
            s = np.sqrt(dp)
            F = dp * s
            g = F - k0 * delta
            phi = delta - dstar - D @ g
            if phi @ phi <= tol2:
                self.newton_iterations += it
                break
            delta -= phi / (1.0 - dD * (c15 * s - k0))
        else:
            raise ConvergenceError("contact Newton iteration did not converge; reduce h_max")
        xl += Gg1 @ g
        self.x = xl
        self.F = F
        self.contact_lost = delta <= 0.0

    def _prepare_rail_rows(self, big, c, Gg1, D, dD):
        """The wheel rows of the discretisation ``big`` that the substeps against the rail use,
        and the compiled kernel's arguments after k0 (``_kernel_args``: constants, diagonals and
        the block layout, see _jit_vehicle.substep_with_rail)."""
        wd, n2, nw = self.wheel_dofs, 2 * self.n, self.nw
        big_w = np.ascontiguousarray(big[wd])
        Be = big_w[:, n2 + 3 * nw:] + np.eye(nw)          # d(delta*)/d e1 through the e1 input ...
        Bt = np.ascontiguousarray(big_w[:, n2 + 2 * nw:n2 + 3 * nw])   # ... and through tg0 (times kap)
        Mk = np.eye(nw) + D * self.k0                      # I + D diag(k0)
        c_w, dBe, dBt = c[wd].copy(), np.diag(Be).copy(), np.diag(Bt).copy()
        self._rail_rows = (big, big_w, c_w, Be, Bt, dBe, dBt, Mk)
        self._kernel_args = ((c, dD, c_w, dBe, dBt, np.diag(Mk).copy())
                             + _blocks(big, Gg1, wd, self.n, [Be, Bt, D, Mk]))

    def substep_with_rail(self, tau, e0, r1, u_free, C) -> bool:
        """One substep (tau <= h_max) against a compliant rail: the rail displacement at its end is
        u1 = u_free + C (F0 + F1)/2 (the rail's interface model for the mean force of the
        substep; m, m/N per wheel) and e1 = r1 − u1. The same discretisation and remainder
        polynomial as :meth:`_substep`, with the rail's compliance in the end-point Newton
        iteration (diagonal Jacobian; the wheels couple only through the vehicle, weakly
        within one substep). Returns False, leaving the state unchanged, if a wheel is out of
        contact at either end (the caller then takes the general path). Runs the compiled kernel
        (curvedrail.kernels.vehicle) when numba is there, else the numpy code (the same arithmetic)."""
        if self.contact_lost.any():
            return False
        big, c, Gg1, D, dD = self._disc(tau)
        wd, n2, nw = self.wheel_dofs, 2 * self.n, self.nw
        if getattr(self, "_rail_rows", (None,))[0] is not big:     # wheel rows of the discretisation
            self._prepare_rail_rows(big, c, Gg1, D, dD)
        if self.use_jit and (jit := kernels.load("vehicle")) is not None:
            x1, F1 = np.empty(n2), np.empty(nw)
            it = jit.substep_with_rail(tau, self.x, self.F, np.asarray(e0, float), np.asarray(r1, float),
                                       np.asarray(u_free, float), np.asarray(C, float), wd, self._iG, self._c15,
                                       self.k0, *self._kernel_args, self.newton_tol_m ** 2, self._work, x1, F1)
            if it < 0:
                return False
            self.newton_iterations += it
            self.x, self.F = x1, F1
            self.contact_lost = np.zeros(nw, bool)
            self.contact_lost_in_step = np.zeros(nw, bool)
            self.t += tau
            return True
        return self._substep_with_rail_numpy(tau, e0, r1, u_free, C)

    def substeps_with_rail(self, tau, r, u0, uf_w, Cp, F_sub) -> int:
        """K substeps of :meth:`substep_with_rail` against the rail's substep interface model
        (see TrainModel.step_substeps; uf_w (nw, K) and Cp (nw, K (K + 1) / 2) wheel by wheel) in
        one call of the compiled kernel: r (K + 1, nw) the roughness at the substep ends, u0 the
        rail displacement at the start, F_sub (nw, K) filled with the substeps' mean forces. Returns the substeps done (0 without the kernel or with a
        wheel out of contact; fewer than K if a substep could not take this path: the caller goes
        on from there with the state after those done)."""
        jit = kernels.load("vehicle") if self.use_jit else None
        if jit is None or self.contact_lost.any():
            return 0
        big, c, Gg1, D, dD = self._disc(tau)
        if getattr(self, "_rail_rows", (None,))[0] is not big:
            self._prepare_rail_rows(big, c, Gg1, D, dD)
        x1, F1, iters = np.empty(2 * self.n), np.empty(self.nw), np.zeros(1, np.int64)
        done = jit.substeps_with_rail(tau, self.x, self.F, r, u0, uf_w, Cp, self.wheel_dofs, self._iG,
                                      self._c15, self.k0, *self._kernel_args, self.newton_tol_m ** 2,
                                      self._work, x1, F1, F_sub, iters)
        if done:
            self.newton_iterations += int(iters[0])
            self.x, self.F = x1, F1
            self.contact_lost = np.zeros(self.nw, bool)
            self.contact_lost_in_step = np.zeros(self.nw, bool)
            self.t += done * tau
        return done

    def _substep_with_rail_numpy(self, tau, e0, r1, u_free, C) -> bool:
        """:meth:`substep_with_rail` in numpy (the reference of the compiled kernel)."""
        big, c, Gg1, D, dD = self._disc(tau)
        wd, iG, c15, k0, n2, nw = self.wheel_dofs, self._iG, self._c15, self.k0, 2 * self.n, self.nw
        x0, F0 = self.x, self.F
        d0 = x0[wd] + e0
        dp0 = np.maximum(d0, 0.0) * iG
        s0 = np.sqrt(dp0)
        g0 = dp0 * s0 - k0 * d0
        kap = c15 * s0 - k0                                   # tau dg/dt = kap (tau v + e1 - e0)
        a = r1 - u_free - 0.5 * C * F0                        # e1 = a - b F1
        b = 0.5 * C
        w = self._work
        w[:n2] = x0
        w[n2:n2 + nw] = e0
        w[n2 + nw:n2 + 2 * nw] = g0
        w[n2 + 2 * nw:n2 + 3 * nw] = kap * (tau * x0[self._wv] - e0)
        w[n2 + 3 * nw:] = 0.0
        _, big_w, c_w, Be, Bt, dBe, dBt, _ = self._rail_rows
        xa = big_w @ w + c_w                                  # wheel rows at e1 = 0
        Lw = Be + Bt * kap                                    # delta* = xa + Lw e1
        dL = dBe + dBt * kap
        Lt = Lw + D * kap          # predictor g1 = g0 + tau g0' also moves with e1 (via tg0)
        pred0 = D @ (g0 + w[n2 + 2 * nw:n2 + 3 * nw])
        # predictor: F1 = F0 + F'(delta0) (tau v + e1 - e0), with e1 = a - b F1 (solved), in e1
        F_rate = c15 * s0
        F1 = (F0 + F_rate * (tau * x0[self._wv] + a - e0)) / (1.0 + F_rate * b)
        delta = xa + Lt @ (a - b * F1) + pred0
        # phi(delta) = delta - xa - Lw e1 - D g with e1 = a - b F, g = F - k0 delta, regrouped:
        # phi = (I + k0 D) delta + (Lw b - D) F - (xa + Lw a): two products per iteration
        Mk = self._rail_rows[7]
        M2 = Lw * b - D
        rhs = xa + Lw @ a
        jm = np.diag(Mk)                                      # diagonal Jacobian: jm + jf F'(delta)
        jf = (dL * b - dD) * c15
        tol2 = self.newton_tol_m ** 2
        for it in range(50):
            dp = np.maximum(delta, 0.0) * iG
            s = np.sqrt(dp)
            F = dp * s
            phi = Mk @ delta + M2 @ F - rhs
            if phi @ phi <= tol2:
                self.newton_iterations += it
                break
            delta -= phi / (jm + jf * s)
        else:
            return False
        e1 = a - b * F
        g = F - k0 * delta
        if np.any(delta <= 0.0):
            return False
        w[n2 + 2 * nw:n2 + 3 * nw] = kap * (tau * x0[self._wv] + e1 - e0)
        w[n2 + 3 * nw:] = e1
        xl = big @ w
        xl += c
        xl += Gg1 @ g
        self.x, self.F = xl, F
        self.contact_lost = np.zeros(nw, bool)
        self.contact_lost_in_step = np.zeros(nw, bool)
        self.t += tau
        return True

    def _interval(self, tau, e0, e1, depth):
        """One substep, redone as ``refine_factor`` shorter substeps (recursively, at most
        ``depth`` levels) where a wheel is out of contact at either end; below the first
        level only where a contact opens or closes."""
        x0, F0, lost0 = self.x, self.F, self.contact_lost
        self._substep(tau, e0, e1)
        lost1 = self.contact_lost
        if not np.count_nonzero(lost1) and not np.count_nonzero(lost0):
            return
        if depth == 0 or (depth < self.refine_depth and np.array_equal(lost0, lost1)):
            self.contact_lost_in_step |= lost1
            return
        self.x, self.F, self.contact_lost = x0, F0, lost0
        m = self.refine_factor
        for j in range(m):
            self._interval(tau / m, e0 + (j / m) * (e1 - e0), e0 + ((j + 1) / m) * (e1 - e0),
                           depth - 1)

    def _per_wheel(self, name, a):
        if isinstance(a, np.ndarray) and a.shape == (self.nw,) and a.dtype == float:
            return a
        a = np.asarray(a, float)
        if a.ndim == 0:
            return np.full(self.nw, float(a))
        if a.shape != (self.nw,):
            raise ValueError(f"{name} has shape {a.shape}, expected ({self.nw},) or a scalar")
        return a

    def advance(self, h, u_rail0, u_rail1=None, roughness0=0.0, roughness1=None):
        """Advance the state from t to t + h (s).  Rail displacement under each wheel (m,
        positive down) and combined roughness (m) vary linearly in time from the values at
        t (``*0``) to those at t + h (``*1``); ``None`` for an end value means constant.
        The rail velocity is not needed (Zhai's Hertz law has no contact damping); a caller
        that knows only u and v at t may pass u_rail1 = u + v h.
        Returns the contact forces (N, positive pressing the rail down) at t + h."""
        if not h > 0:
            positive("h", h)
        u0 = self._per_wheel("u_rail0", u_rail0)
        u1 = u0 if u_rail1 is None else self._per_wheel("u_rail1", u_rail1)
        r0 = self._per_wheel("roughness0", roughness0)
        r1 = r0 if roughness1 is None else self._per_wheel("roughness1", roughness1)
        ea = r0 - u0
        nsub = 1 if h <= self.h_max * (1 + 1e-9) else int(math.ceil(h / self.h_max - 1e-9))
        self.contact_lost_in_step = np.zeros(self.nw, bool)
        if nsub == 1:
            self._interval(h, ea, r1 - u1, self.refine_depth)
        else:
            de = (r1 - u1) - ea
            for k in range(nsub):
                self._interval(h / nsub, ea + (k / nsub) * de, ea + ((k + 1) / nsub) * de,
                               self.refine_depth)
        self.t += h
        return self.F

    # ---- outputs ---------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Displacements (m, rad), a copy."""
        return self.x[:self.n].copy()

    @property
    def v(self) -> np.ndarray:
        """Velocities (m/s, rad/s), a copy."""
        return self.x[self.n:].copy()

    def accelerations(self) -> np.ndarray:
        """Accelerations of every DOF (m/s^2, rad/s^2) at the current state."""
        q, v = self.x[:self.n], self.x[self.n:]
        r = self.f - self.C @ v - self.K @ q
        r[self.wheel_dofs] -= self.F
        return r * self._minv if self._Minv is None else self._Minv @ r

    def get_state(self) -> dict:
        """Complete integrator state (copies), for FMU get/set state."""
        return {"x": self.x.copy(), "F": self.F.copy(), "contact_lost": self.contact_lost.copy(),
                "contact_lost_in_step": self.contact_lost_in_step.copy(), "t": float(self.t)}

    def set_state(self, state: dict) -> None:
        """Restore a state returned by :meth:`get_state` (arrays are copied)."""
        x = np.array(state["x"], float)
        if x.shape != self.x.shape:
            raise ValueError(f"state x has shape {x.shape}, expected {self.x.shape}")
        self.x = x
        self.F = np.array(state["F"], float)
        self.contact_lost = np.array(state["contact_lost"], bool)
        self.contact_lost_in_step = np.array(state["contact_lost_in_step"], bool)
        self.t = float(state["t"])


class VehicleIntegrator(ContactIntegrator):
    """:class:`ContactIntegrator` of a :class:`VehicleModel`, started at static equilibrium
    on the rail deflection ``u_rail_static`` (m, per wheel, positive down) and roughness
    ``roughness0`` (m), with the contact linearised at the static wheel loads."""

    def __init__(self, model: VehicleModel | None = None, u_rail_static=0.0, roughness0=0.0,
                 h_max: float = 1e-4):
        self.model = model if model is not None else VehicleModel()
        m = self.model
        q, F = m.static_equilibrium(u_rail_static, roughness0)
        super().__init__(m.mass, m.C, m.K, m.f_gravity, m.wheel_dofs, m.G, F, h_max)
        self.x[:self.n] = q
        self.F = F.copy()
        self._cb, self._bg = m.carbody_dofs, m.bogie_dofs

    def carbody_accelerations(self) -> np.ndarray:
        """Carbody (bounce m/s^2, pitch rad/s^2) per car, shape (n_cars, 2)."""
        return self.accelerations()[self._cb].reshape(-1, 2)

    def bogie_accelerations(self) -> np.ndarray:
        """Bogie (bounce m/s^2, pitch rad/s^2) per car: shape (n_cars, 2 bogies, 2)."""
        return self.accelerations()[self._bg].reshape(-1, 2, 2)


def _blocks(big, Gg1, wd, n: int, wheel_mats) -> tuple:
    """Block-diagonal layout of the substep's discretisation for the compiled kernel: the
    connected parts of the coupling between the states (2n) and the wheels (nw) through big
    (states <- states and the wheels' inputs w = [x | e0 | g0 | tg0 | e1]), Gg1, the wheel rows
    and the wheel-by-wheel matrices ``wheel_mats``; a wheel is tied to its DOF's displacement and
    velocity. For a train, one block per car (the cars couple only through the rail). Returns
    (rows, nr, whl, nwb, cols, nc, Bb, Gb, BWb, WW): per block its states, wheels and input
    columns (index arrays padded, with their counts) and its dense parts of big, Gg1, big[wd] and
    the wheel matrices (zero-padded). Every nonzero of the full matrices lies in a block."""
    from scipy.sparse.csgraph import connected_components

    n2, nw = 2 * n, len(wd)
    node_of_col = np.r_[np.arange(n2), n2 + np.tile(np.arange(nw), 4)]     # w column -> graph node
    adj = np.zeros((n2 + nw, n2 + nw), bool)
    r, col = np.nonzero(big)
    adj[r, node_of_col[col]] = True
    r, j = np.nonzero(Gg1)
    adj[r, n2 + j] = True
    for M in wheel_mats:
        i, j = np.nonzero(M)
        adj[n2 + i, n2 + j] = True
    adj[n2 + np.arange(nw), wd] = adj[n2 + np.arange(nw), n + np.asarray(wd)] = True
    k, label = connected_components(adj, directed=False)
    rows = [np.flatnonzero(label[:n2] == b) for b in range(k)]
    whl = [np.flatnonzero(label[n2:] == b) for b in range(k)]
    cols = [np.r_[rows[b], n2 + (np.arange(4)[:, None] * nw + whl[b][None, :]).ravel()] for b in range(k)]
    mr, mw, mc = max(map(len, rows)), max(max(map(len, whl)), 1), max(map(len, cols))

    def pad(lists, m):
        out = np.zeros((k, m), np.int64)
        for b, x in enumerate(lists):
            out[b, :len(x)] = x
        return out, np.array([len(x) for x in lists], np.int64)
    Bb, Gb, BWb = np.zeros((k, mr, mc)), np.zeros((k, mr, mw)), np.zeros((k, mw, mc))
    WW = np.zeros((len(wheel_mats), k, mw, mw))
    for b in range(k):
        R, W, Cc = rows[b], whl[b], cols[b]
        Bb[b, :len(R), :len(Cc)] = big[np.ix_(R, Cc)]
        Gb[b, :len(R), :len(W)] = Gg1[np.ix_(R, W)]
        BWb[b, :len(W), :len(Cc)] = big[np.ix_(np.asarray(wd)[W], Cc)]
        for q, M in enumerate(wheel_mats):
            WW[q, b, :len(W), :len(W)] = M[np.ix_(W, W)]
    (rows_p, nr), (whl_p, nwb), (cols_p, nc) = pad(rows, mr), pad(whl, mw), pad(cols, mc)
    return rows_p, nr, whl_p, nwb, cols_p, nc, Bb, Gb, BWb, WW


class ForceDrivenIntegrator:
    """M q'' + C q' + K q = f - B F of a :class:`VehicleModel` with the contact forces F (N,
    positive pressing the rail down, so pushing the wheels up) an input held constant over each
    step: the exact (zero-order-hold) discretisation x_{n+1} = Phi x_n + Gamma [F; 1] from
    ``scipy.linalg.expm`` of the augmented system (Van Loan). The vehicle side of the
    contact-in-track form (:mod:`curvedrail.models.contact_track`): it has no contact of its own.

    Starts in static equilibrium under the static wheel loads, at the wheel positions of the
    equilibrium on a rigid, smooth rail (z_wheel = Hertz compression): the origin of the wheel
    coordinates does not matter to the rail, which takes the wheels' positions at the start as
    their static ones. State: ``x`` = [q, q'] (m, rad, m/s, rad/s), ``F`` (the last input)."""

    def __init__(self, model: VehicleModel):
        self.model = m = model
        n, wd = m.ndof, m.wheel_dofs
        self.n, self.nw, self.wheel_dofs = n, wd.size, wd
        q, F = m.static_equilibrium()
        self.F_static = m.static_wheel_loads()
        minv = 1.0 / m.mass
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -minv[:, None] * m.K
        A[n:, n:] = -minv[:, None] * m.C
        B = np.zeros((2 * n, self.nw + 1))           # inputs [F, 1]
        B[n + wd, np.arange(self.nw)] = -minv[wd]
        B[n:, self.nw] = m.f_gravity * minv
        self._A, self._B, self._minv = A, B, minv
        self._disc_h, self._disc = None, None
        self.x = np.zeros(2 * n)
        self.x[:n] = q
        self.F = self.F_static.copy()
        self.t = 0.0

    def _discretise(self, h: float):
        """(Phi, Gamma_F, Gamma_1) for a step h, made once per step size: a master's step sizes that
        differ by round-off (libcosim's come from integer nanoseconds) reuse it (relative 1e-9)."""
        if self._disc_h is None or abs(h - self._disc_h) > 1e-9 * self._disc_h:
            n2, m = 2 * self.n, self.nw + 1
            Ma = np.zeros((n2 + m, n2 + m))
            Ma[:n2, :n2] = self._A * h
            Ma[:n2, n2:] = self._B * h
            E = scipy.linalg.expm(Ma)
            self._disc = (np.ascontiguousarray(E[:n2, :n2]), np.ascontiguousarray(E[:n2, n2:n2 + self.nw]),
                          E[:n2, n2 + self.nw].copy())
            self._disc_h = h
        return self._disc

    def step(self, h: float, F) -> None:
        """Advance by h (s) with the wheel forces F (N) held over the step."""
        Phi, GF, g1 = self._discretise(h)
        self.F = np.asarray(F, float)
        x = Phi @ self.x
        x += GF @ self.F
        x += g1
        self.x = x
        self.t += h

    @property
    def z_wheel(self) -> np.ndarray:
        return self.x[self.wheel_dofs]

    @property
    def v_wheel(self) -> np.ndarray:
        return self.x[self.n + self.wheel_dofs]

    def accelerations(self) -> np.ndarray:
        """Accelerations of every DOF (m/s^2, rad/s^2) at the current state and force."""
        q, v = self.x[:self.n], self.x[self.n:]
        r = self.model.f_gravity - self.model.C @ v - self.model.K @ q
        r[self.wheel_dofs] -= self.F
        return r * self._minv

    def get_state(self) -> dict:
        return {"x": self.x.copy(), "F": self.F.copy(), "t": self.t}

    def set_state(self, state: dict) -> None:
        self.x = np.array(state["x"], float)
        self.F = np.array(state["F"], float)
        self.t = float(state["t"])
