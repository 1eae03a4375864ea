"""The rail with the wheel-rail contact inside: the contact-in-track coupling form (no FMI here).

A fixed-step master that exchanges contact forces and rail displacements (the force form) has to
pass the stiff Hertz spring (about 1.2e9 N/m) through its communication step, and plain Jacobi
or Gauss-Seidel diverge at practical steps. In this form the rail solves the contact itself,
implicitly, in every internal step; what crosses the FMU boundary is the wheel's motion (in) and
the contact force (out), so the exchange passes through the wheelset's mass, against the series
stiffness of Hertz and rail (about 2e8 N/m for 710 kg: a loop near 85 Hz), which a plain fixed-step
master handles.

Discretisation (internal step dt, the Green's function table's, as :mod:`curvedrail.models.monolithic`):
per internal step k the rail carries F_rail,k = (F_k + F_{k+1}) / 2, the trapezoidal mean of the
contact forces at the step ends, so u_{k+1} = u_free + C0 F_rail,k (:meth:`Convolution.predict`);
the contact force at the step end is F_{k+1} = Hertz(delta_{k+1}) with

    delta = delta_0 + (z - z_0) - (u - u_0) + (r - r_0)          (per wheel, m, positive = compressed)

z the wheel's displacement at the contact point (positive down), u the rail's, r the combined
roughness (positive = bump) and _0 their values at the start, when the train stands in static
equilibrium: delta_0 = G F_static^(2/3) (Zhai's Hertz law). The rail is preloaded with the static
loads, so F = F_static at the start whatever the origin of the vehicle's coordinates (for a linear,
statically determinate vehicle, such as every car of :class:`~curvedrail.vehicle.VehicleModel`,
this is exactly the monolithic solver's start). Over a communication step h from t_n the wheel
moves along z_n + v_n (t - t_n), from the inputs at t_n (the FMI meaning of an input at doStep).
The n equations of a step are solved by Newton's method on delta with the wheels' own compliances
(the lag-0 coupling between wheels, a few metres apart, is tiny: it enters the residual exactly and
the iteration converges to it).
"""
from __future__ import annotations

import numpy as np

from .. import kernels

from . import train_model
from .._validate import ParameterError
from ..vehicle.contact import contact_constant, hertz_compression
from ..errors import ConvergenceError
from .track_model import TrackUnderTrain

#: What the rail needs to know of the wheels and the running surfaces besides their positions and
#: speed (its own parameters) and their static loads: the vehicle FMU's own parameter specs.
CONTACT_PARAMETERS = tuple(s for s in train_model.TRAIN_PARAMETERS
                           if s.name in ("wheel.radius", "contact.tread") or s.name.startswith("roughness."))


def contact_defaults() -> dict:
    """Default values of :data:`CONTACT_PARAMETERS` (the metro car's)."""
    d = train_model.train_defaults()
    return {s.name: d[s.name] for s in CONTACT_PARAMETERS}


class ContactTrack:
    """Rail under n wheels with Hertz contact inside, stepped by communication steps.

    ``track``: the rail (:class:`TrackUnderTrain`, not yet initialised); ``G``: Hertz constant per
    wheel (m/N^(2/3)); ``F_static``: static wheel loads (N > 0), which preload the rail;
    ``roughness``: None or a callable of arc lengths (m) giving the combined roughness (m).
    Outputs after :meth:`step`: ``F_mean`` (N, the force the rail carried, mean over the step),
    ``F`` (N, contact force at the end of the step), ``u``/``v`` (rail under the wheels at the
    end, m, m/s), ``delta`` (m, contact compression), ``contact_lost`` (bool, in the last step),
    ``obs`` (u, v, a at the observation point).
    """

    newton_tol_m = 1e-15          # on the compression (m)
    max_iter = 60

    def __init__(self, track: TrackUnderTrain, G, F_static, roughness=None):
        self.track = track
        n = self.n = track.n
        self.G = np.broadcast_to(np.asarray(G, float), (n,)).copy()
        F0 = np.asarray(F_static, float)
        if F0.shape != (n,) or not np.all(np.isfinite(F0)) or not np.all(F0 > 0):
            i = int(np.flatnonzero(~(np.isfinite(F0) & (F0 > 0)))[0]) if F0.shape == (n,) else 0
            raise ParameterError(f"wheel.F_static[{i + 1}] = {F0.ravel()[i] if F0.size else F0!r} is invalid: "
                                 f"must be a static wheel load > 0 (N), one per wheel ({n})")
        self.F_static = F0.copy()
        self.roughness = roughness
        self.dt = track.dt
        track.initialize(F0)
        self.u0 = track.u.copy()
        self.delta0 = hertz_compression(F0, self.G)
        self._C0_cache, self._r_block = {}, None
        self.r0 = self._roughness_next(0).copy()
        self.F = F0.copy()
        self.F_mean = F0.copy()
        self.delta = self.delta0.copy()
        self.contact_lost = np.zeros(n, bool)
        self.z0 = None                   # the wheels' displacement at the start (set by the first step)
        self.k = 0                       # internal steps taken
        self._iG15 = self.G ** -1.5
        self._C0_cache, self._r_block = {}, None

    @classmethod
    def from_parameters(cls, track: TrackUnderTrain, F_static, params: dict, resources=None) -> "ContactTrack":
        """From :data:`CONTACT_PARAMETERS` values (validated as the vehicle FMU's; a roughness file
        relative to ``resources``); the roughness profile is the one the vehicle FMU would make
        for the same parameters with its front wheel at ``track``'s first wheel."""
        p = train_model.validate({**params, "s_front": float(track.s0[0]), "speed": float(track.speed)})
        G = contact_constant(p["wheel.radius"], ("conical", "worn")[p["contact.tread"]])
        return cls(track, G, F_static, train_model.roughness_from_parameters(p, resources))

    # ---- helpers ---------------------------------------------------------------------
    def check_inputs(self, z, v) -> tuple[np.ndarray, np.ndarray]:
        """z, v as arrays; ParameterError naming the first non-finite value."""
        z, v = np.asarray(z, float), np.asarray(v, float)
        for name, a in (("z_wheel", z), ("v_wheel", v)):
            if a.shape != (self.n,):
                raise ParameterError(f"{name} has {a.size} values: must have {self.n} (one per wheel)")
            bad = ~np.isfinite(a)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ParameterError(f"{name}[{i + 1}] = {float(a[i])!r} is invalid: must be finite")
        return z, v

    def _C0(self):
        """The lag-0 compliance matrix of the coming internal step (m/N, n x n) split into its
        diagonal and the rest, and (rail in both planes) the vertical displacements' lag-0
        compliance to the lateral forces (n x n, else None): periodic in the step (the lattice of
        the bay), made once per phase."""
        conv, n = self.track.conv, self.n
        phase = conv.k % conv.table.M
        got = self._C0_cache.get(phase)
        if got is None:
            C0 = conv.predict()[1]
            zy = np.ascontiguousarray(C0[:n, n:]) if self.track.lateral else None
            C0 = C0[:n, :n]
            c = np.ascontiguousarray(np.diag(C0))
            off = np.ascontiguousarray(C0 - np.diag(c))
            got = self._C0_cache[phase] = (c, off, bool(off.any()), zy)
        return got

    def _roughness_next(self, k: int) -> np.ndarray:
        """Roughness under the wheels at internal step k (evaluated in blocks of steps ahead)."""
        blk = self._r_block
        if blk is None or not blk[0] <= k < blk[0] + len(blk[1]):
            ks = k + np.arange(self.ROUGHNESS_BLOCK)
            if self.roughness is None:
                r = np.zeros((len(ks), self.n))
            else:
                s = self.track.s0[None, :] + self.track.speed * (ks[:, None] * self.dt)
                r = np.asarray(self.roughness(s.ravel()), float).reshape(len(ks), self.n)
            blk = self._r_block = (k, r)
        return blk[1][k - blk[0]]

    ROUGHNESS_BLOCK = 512
    use_jit = True          # the contact solve through the compiled kernel when numba is there

    def _solve(self, A, F_prev):
        """(delta, F) with delta = A - C0 (F_prev + F(delta)) / 2 (quasi-Newton on the own
        compliances, the lag-0 coupling between wheels in the residual)."""
        c, off, cross, _ = self._C0()
        base = A - 0.5 * c * F_prev
        if cross:
            base -= 0.5 * (off @ F_prev)
        d = np.maximum(self.delta, 1e-12)                   # start from the last compression
        iG15 = self._iG15
        tol2 = self.newton_tol_m ** 2
        if self.use_jit and (jit := kernels.load("contact")) is not None:
            F = np.empty(self.n)
            if jit.hertz_solve(base, c, off, cross, d, iG15, tol2, self.max_iter, F) >= 0:
                return d, F
            raise ConvergenceError("contact iteration in the rail did not converge")
        for _ in range(self.max_iter):
            dp = np.maximum(d, 0.0)
            s = np.sqrt(dp)
            F = dp * s * iG15
            R = d - base + 0.5 * c * F
            if cross:
                R += 0.5 * (off @ F)
            if R @ R <= tol2:
                return d, F
            d = d - R / (1.0 + 0.75 * c * s * iG15)
        raise ConvergenceError(f"contact iteration in the rail did not converge (max residual {np.max(np.abs(R)):.3g} m)")

    # ---- one communication step -------------------------------------------------------
    def step(self, h: float, z, v) -> np.ndarray:
        """Advance by h (a multiple of dt) with the wheels moving along z + v (t - t_n) (m, m/s,
        positive down, at the step start). Returns F_mean (N) over the step."""
        z, v = self.check_inputs(z, v)
        K = self.track.substeps(h)
        if self.z0 is None:
            self.z0 = z.copy()
        tr, conv, dt = self.track, self.track.conv, self.dt
        lost = np.zeros(self.n, bool)
        F_sum = np.zeros(self.n)
        F_prev = self.F
        zr = z - self.z0 + self.delta0 + self.u0 - self.r0            # delta = zr + v tau - u + r
        n = self.n
        for j in range(1, K + 1):
            A = zr + v * (j * dt) + self._roughness_next(self.k + 1) - conv.free_response(1)[:n]
            if tr.lateral:                           # the lateral forces held over the step
                A -= self._C0()[3] @ tr.Fy
            d, F = self._solve(A, F_prev)
            F_rail = 0.5 * (F_prev + F)
            tr.step(dt, F_rail, gather=False)        # phi, uy when read (TrackUnderTrain.gather_outputs)
            self.delta = d
            lost |= d <= 0.0
            F_sum += F_rail
            F_prev = F
            self.k += 1
        self.F = F_prev
        self.F_mean = F_sum / K
        self.contact_lost = lost
        return self.F_mean

    # ---- outputs and state ------------------------------------------------------------
    @property
    def u(self) -> np.ndarray:
        return self.track.u

    @property
    def v(self) -> np.ndarray:
        return self.track.v

    @property
    def obs(self) -> np.ndarray:
        return self.track.obs

    def get_state(self) -> dict:
        return {"track": self.track.get_state(), "F": self.F.copy(), "F_mean": self.F_mean.copy(),
                "delta": self.delta.copy(), "lost": self.contact_lost.copy(),
                "z0": None if self.z0 is None else self.z0.copy(), "k": self.k}

    def set_state(self, s: dict):
        self.track.set_state(s["track"])
        self.F, self.F_mean = np.array(s["F"], float), np.array(s["F_mean"], float)
        self.delta, self.contact_lost = np.array(s["delta"], float), np.array(s["lost"], bool)
        self.z0 = None if s["z0"] is None else np.array(s["z0"], float)
        self.k = int(s["k"])
