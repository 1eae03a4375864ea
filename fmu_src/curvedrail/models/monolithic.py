"""Monolithic vehicle-track reference solver: the yardstick for every co-simulation algorithm.

The same vehicle (:class:`~curvedrail.vehicle.ContactIntegrator`) and the same rail (moving
Green's functions, :class:`~curvedrail.greens.Convolution`) integrated together in one process,
the wheel-rail contact solved implicitly at every step k: t_k -> t_k + dt (dt = ``table.dt``,
the table's lattice step):

* rail: over the step it carries the trapezoidal mean F_rail,k = (F_k + F_{k+1}) / 2 of the
  contact forces at the step's ends, exact for the table (u_{k+1} = u_free + C0 F_rail,k,
  :meth:`Convolution.predict`);
* vehicle: the rail displacement under each wheel (and the roughness) linear in time over the
  step; the integrator's substeps <= ``h_max``;
* coupling: u_{k+1} solves R(u) = u - u_free - C0 (F_k + F_{k+1}(u)) / 2 = 0 by Newton's method
  (contact loss included), to max|R| <= ``tol_u`` (m); each residual restarts the vehicle at t_k.

Both holds make local errors O(dt^3): second order in dt for the coupling (the table itself
depends on dt: tests/core/test_monolithic.py measures the whole). Start: the rail preloaded
with the static wheel loads, the vehicle in static equilibrium on that deflection. Signs as
everywhere: displacements positive down, contact force positive pressing the rail down,
roughness positive = bump (compression delta = z_w - u + r). Use a damped rail for time-domain
runs (docs/physics.md, rail damping).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._validate import ParameterError, positive
from ..errors import ConvergenceError
from ..greens import Convolution, GreensTable
from ..vehicle import ContactIntegrator, static_equilibrium


@dataclass
class StepResult:
    """Outputs at the end of one step (copies)."""

    t: float                  # s, end of the step
    F: np.ndarray             # N, contact force per wheel at t (end of step)
    F_rail: np.ndarray        # N, force held on the rail over the step (trapezoidal mean)
    u_rail: np.ndarray        # m, rail displacement under each wheel at t (positive down)
    v_rail: np.ndarray        # m/s, mean rail velocity under each wheel over the step
    z_wheel: np.ndarray       # m, wheel displacement (positive down)
    contact_lost: np.ndarray  # bool, out of contact at t or at any substep end of the step
    iterations: int           # residual evaluations of the coupled Newton iteration


class MonolithicSolver:
    """Vehicle + rail integrated together (see the module docstring).

    ``model``: a :class:`~curvedrail.vehicle.VehicleModel` or any object with ``mass``, ``C``,
    ``K``, ``f_gravity``, ``wheel_dofs``, ``G`` and ``wheel_offsets_m`` (distance of each wheel
    behind the first, m); optional ``static_wheel_loads()``, ``carbody_dofs``, ``bogie_dofs``.
    ``table``: the rail's :class:`GreensTable` for these wheels (``table.wheel_positions`` are
    the wheel positions at t = 0, in the model's wheel order).  ``roughness``: None or a
    callable of the wheel positions (m) returning the combined roughness per wheel (m), e.g.
    :class:`~curvedrail.vehicle.roughness.WheelRailRoughness`.  ``h_max``: the vehicle's largest
    substep (s; default dt / n with n the
    number of equal substeps no longer than 1.05e-4 s).  ``tol_u``: Newton tolerance on the rail displacement
    residual (m).
    """

    def __init__(self, model, table: GreensTable, roughness=None, h_max: float | None = None,
                 tol_u: float = 1e-12, max_iter: int = 30):
        self.model, self.table = model, table
        self.dt = float(table.dt)
        self.speed = float(table.speed)
        self.s0 = np.asarray(table.wheel_positions, float)
        wd = np.asarray(model.wheel_dofs, int)
        nw = wd.size
        if self.s0.size != nw:
            raise ParameterError(f"table.wheel_positions has {self.s0.size} wheels, the model {nw}")
        off = np.asarray(model.wheel_offsets_m, float)
        if not np.allclose(self.s0[0] - self.s0, off, rtol=0, atol=1e-9):
            raise ParameterError("table.wheel_positions is invalid: must be s_front - model.wheel_offsets_m "
                                 f"(got offsets {self.s0[0] - self.s0}, model {off})")
        self.nw = nw
        self.roughness = roughness
        self.tol_u = positive("tol_u", tol_u)
        self.max_iter = int(max_iter)
        if h_max is None:          # dt split into equal substeps close to (at most 5 % above) 1e-4 s
            h_max = self.dt / max(1, int(np.ceil(self.dt / 1e-4 - 0.05)))
        h_max = positive("h_max", h_max)
        # static wheel loads and rail preload
        if hasattr(model, "static_wheel_loads"):
            F_static = np.asarray(model.static_wheel_loads(), float)
        else:
            F_static = static_equilibrium(model.K, model.f_gravity, wd, model.G)[1]
        self.F_static = F_static
        self.rail = Convolution(table, initial_forces=F_static)
        self.u = self.rail.u.copy()                  # rail under the wheels at t
        r0 = self.roughness_at(0.0)
        q, F = static_equilibrium(model.K, model.f_gravity, wd, model.G, self.u, r0)
        self.vehicle = veh = ContactIntegrator(model.mass, model.C, model.K, model.f_gravity, wd,
                                               model.G, F, h_max)
        veh.x[:veh.n] = q
        veh.F = F.copy()
        self.r = r0
        self.F_prev = F.copy()                       # contact force one step earlier (predictor)
        self.k = 0
        self.v_rail = np.zeros(nw)
        self.time_rail_s = 0.0                       # wall time spent in the rail (s)
        self.time_vehicle_s = 0.0                    # wall time in the vehicle and the coupling (s)
        self._jac_cache = None
        self._cb = getattr(model, "carbody_dofs", None)
        self._bg = getattr(model, "bogie_dofs", None)

    # ---- helpers ---------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time (s) at the end of the last step."""
        return self.k * self.dt

    @property
    def F(self) -> np.ndarray:
        """Contact forces (N) at t."""
        return self.vehicle.F

    def wheel_positions(self, t: float) -> np.ndarray:
        """Arc length (m) of every wheel at time t (s)."""
        return self.s0 + self.speed * t

    def roughness_at(self, t: float) -> np.ndarray:
        if self.roughness is None:
            return np.zeros(self.nw)
        r = np.asarray(self.roughness(self.wheel_positions(t)), float)
        return np.broadcast_to(r, (self.nw,)).copy()

    def _jacobian_parts(self):
        """Rows of the one-substep discretisation (tau = dt) that map e1 to the wheel DOFs."""
        if self._jac_cache is None:
            veh = self.vehicle
            big, c, Gg1, D, dD = veh._disc_build(self.dt)
            n2, nw, wd = 2 * veh.n, veh.nw, veh.wheel_dofs
            self._jac_cache = (big[wd, n2 + 3 * nw:].copy(), big[wd, n2 + 2 * nw:n2 + 3 * nw].copy(),
                               D.copy())
        return self._jac_cache

    def _jacobian(self, C0, x0, e0, F1):
        """dR/du1 = I + C0/2 diag(F'(delta1)) S, S = d(delta1)/d(e1) of one substep of length dt."""
        veh = self.vehicle
        Be1, Btg, D = self._jacobian_parts()
        d0 = x0[veh.wheel_dofs] + e0
        a0 = veh._c15 * np.sqrt(np.maximum(d0, 0.0) * veh._iG) - veh.k0   # dg/d(delta) at t_k
        Pe = np.eye(self.nw) + Be1 + Btg * a0[None, :]
        Fp = 1.5 * np.cbrt(F1) / veh.G                                      # dF/d(delta) at t_k+1
        S = np.linalg.solve(np.eye(self.nw) - D * (Fp - veh.k0)[None, :], Pe)
        return np.eye(self.nw) + 0.5 * C0 @ (Fp[:, None] * S)

    # ---- one step --------------------------------------------------------------------
    def step(self) -> StepResult:
        """Advance vehicle and rail together by one step dt."""
        veh, dt = self.vehicle, self.dt
        t0 = time.perf_counter()
        u_free, C0 = self.rail.predict()
        t1 = time.perf_counter()
        r1 = self.roughness_at((self.k + 1) * dt)
        u0, r0 = self.u, self.r
        F0 = veh.F.copy()
        state = veh.get_state()
        e0 = r0 - u0
        F1g = np.maximum(2.0 * F0 - self.F_prev, 0.0)
        u1 = u_free + 0.5 * (C0 @ (F0 + F1g))
        for it in range(1, self.max_iter + 1):
            if it > 1:
                veh.set_state(state)
            F1 = veh.advance(dt, u0, u1, r0, r1)
            R = u1 - u_free - 0.5 * (C0 @ (F0 + F1))
            if np.max(np.abs(R)) <= self.tol_u:
                break
            J = self._jacobian(C0, state["x"], e0, F1)
            u1 = u1 - np.linalg.solve(J, R)
        else:
            raise ConvergenceError(f"monolithic contact iteration did not converge at t = {self.t:.6g} s "
                               f"(max residual {np.max(np.abs(R)):.3g} m)")
        F_rail = 0.5 * (F0 + F1)
        t2 = time.perf_counter()
        u_end = self.rail.step(F_rail)
        t3 = time.perf_counter()
        self.time_rail_s += (t1 - t0) + (t3 - t2)
        self.time_vehicle_s += t2 - t1
        self.v_rail = (u_end - u0) / dt
        self.u = u_end.copy()
        self.r = r1
        self.F_prev = F0
        self.k += 1
        lost = veh.contact_lost | veh.contact_lost_in_step
        return StepResult(self.t, F1.copy(), F_rail, self.u.copy(), self.v_rail.copy(),
                          veh.x[veh.wheel_dofs].copy(), lost.copy(), it)

    def run(self, n_steps: int) -> dict:
        """``n_steps`` steps; arrays over the steps (first axis): 't_s', 'F_N', 'F_rail_N',
        'u_rail_m', 'v_rail_m_s', 'z_wheel_m', 'contact_lost', 'iterations', and when the model
        has them 'a_carbody' (n_cars, 2: m/s^2, rad/s^2) and 'a_bogie' (n_cars, 2, 2)."""
        n = int(n_steps)
        out = {k: [] for k in ("t_s", "F_N", "F_rail_N", "u_rail_m", "v_rail_m_s", "z_wheel_m",
                               "contact_lost", "iterations")}
        acc = self._cb is not None and self._bg is not None
        if acc:
            out["a_carbody"], out["a_bogie"] = [], []
        for _ in range(n):
            s = self.step()
            for key, val in zip(("t_s", "F_N", "F_rail_N", "u_rail_m", "v_rail_m_s", "z_wheel_m",
                                 "contact_lost", "iterations"),
                                (s.t, s.F, s.F_rail, s.u_rail, s.v_rail, s.z_wheel, s.contact_lost,
                                 s.iterations)):
                out[key].append(val)
            if acc:
                a = self.vehicle.accelerations()
                out["a_carbody"].append(a[self._cb].reshape(-1, 2))
                out["a_bogie"].append(a[self._bg].reshape(-1, 2, 2))
        return {k: np.array(v) for k, v in out.items()}

    # ---- state -----------------------------------------------------------------------
    def get_state(self) -> dict:
        """Complete state (copies): vehicle, rail, interface values, step count."""
        return {"vehicle": self.vehicle.get_state(), "rail": self.rail.get_state(),
                "u": self.u.copy(), "r": self.r.copy(), "F_prev": self.F_prev.copy(),
                "v_rail": self.v_rail.copy(), "k": self.k}

    def set_state(self, state: dict) -> None:
        self.vehicle.set_state(state["vehicle"])
        self.rail.set_state(state["rail"])
        self.u = np.array(state["u"], float)
        self.r = np.array(state["r"], float)
        self.F_prev = np.array(state["F_prev"], float)
        self.v_rail = np.array(state["v_rail"], float)
        self.k = int(state["k"])


def merge_tables(tables, wheel_positions, speed: float) -> GreensTable:
    """One :class:`GreensTable` of the wheels of several structurally independent rails (two rails
    on direct fixation), for :class:`MonolithicSolver`: the tables' wheels one after the other,
    their pair classes stacked, no kernel between rails (pair_class −1). The tables must share the
    lattice (M, dt); ``wheel_positions`` (m) and ``speed`` (m/s) are the merged wheels' (e.g. the
    track centreline's: they set only where the roughness is read)."""
    t0 = tables[0]
    if any(t.M != t0.M or abs(t.dt - t0.dt) > 1e-12 * t0.dt for t in tables):
        raise ParameterError("tables is invalid: the rails' lattices differ (M, dt)")
    mem = max(t.memory for t in tables)
    K = np.concatenate([np.pad(t.K, ((0, 0), (0, 0), (0, mem - t.memory))) for t in tables])
    n = sum(t.n_wheels for t in tables)
    pc = np.full((n, n), -1, dtype=t0.pair_class.dtype)
    i = c = 0
    for t in tables:
        w = t.n_wheels
        pc[i:i + w, i:i + w] = np.where(t.pair_class >= 0, t.pair_class + c, -1)
        i, c = i + w, c + t.K.shape[0]
    offsets = np.concatenate([np.asarray(t.source_offset) for t in tables])
    pos = np.asarray(wheel_positions, float)
    if pos.shape != (n,):
        raise ParameterError(f"wheel_positions has {pos.size} values: must have one per wheel of the tables ({n})")
    return GreensTable(t0.M, t0.dx, t0.dt, float(speed), pos, K, pc, offsets, {"merged": [t.info for t in tables]})
