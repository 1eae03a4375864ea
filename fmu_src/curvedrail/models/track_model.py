"""The rail under a moving train, as the rail FMU sees it: flat SI parameters in, a stepper out.

This is the physics side of ``fmu_src/CurvedRailTrack.py`` (which only maps FMI variables):
parameters -> :class:`curvedrail.params.Track` -> moving Green's functions (cached) ->
:class:`curvedrail.greens.ExpTailConvolution` under the wheels and an :class:`Observer` at the fixed
observation point. Positions are arc lengths (m) of the rail's centreline; wheel 1 is the front
wheel (largest position); the train moves in +s at constant speed. Forces are positive pressing
the rail down, displacements positive down.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import kernels
from .. import _validate as v
from .._validate import ParamSpec
from .. import greens
from .packing import _tril, pack_rows, unpack_rows
from ..params import (METRO_SPEED_M_S, DirectFixation, DoubleLayer, Kelvin, RailSection, Track, Zener,
                     ballasted_double_layer, metro_direct_fixation)


def _rail(name: str, unit: str, description: str, integer: bool = False) -> ParamSpec:
    """A rail FMU parameter (checked by TrackUnderTrain and the track objects it builds)."""
    return ParamSpec(name, unit, description, (), "int" if integer else "real")


RAIL_PARAMETERS = (
    _rail("speed", "m/s", "Train speed along the rail (constant)"),
    _rail("track.spacing", "m", "Support (fastener or sleeper) spacing along the arc"),
    _rail("track.curvature", "1/m", "Curvature 1/R of the horizontal curve (0: straight)"),
    _rail("rail.E", "Pa", "Young's modulus of the rail"),
    _rail("rail.nu", "1", "Poisson's ratio of the rail"),
    _rail("rail.rho", "kg/m3", "Density of the rail"),
    _rail("rail.A", "m2", "Cross-section area"),
    _rail("rail.I", "m4", "Second moment of area for vertical bending"),
    _rail("rail.I_lat", "m4", "Second moment of area for lateral bending"),
    _rail("rail.J", "m4", "St Venant torsion constant"),
    _rail("rail.I_w", "m6", "Warping constant (0: no warping)"),
    _rail("rail.shear_coef", "1", "Vertical shear coefficient"),
    _rail("rail.e_sc", "m", "Shear centre below the centroid"),
    _rail("rail.I_p", "m4", "Polar moment of inertia about the shear-centre axis"),
    _rail("rail.loss_factor", "1", "Rail loss factor at rail.loss_frequency (Kelvin-Voigt, causal); 0: undamped"),
    _rail("rail.loss_frequency", "Hz", "Frequency at which the rail loss factor is rail.loss_factor"),
    _rail("support.type", "", "Support: 0 direct fixation (pad on slab), 1 double layer (pad, sleeper, ballast)", True),
    _rail("pad.model", "", "Pad model: 0 Kelvin (k, c), 1 Zener (k, eta_max, f_peak)", True),
    _rail("pad.k", "N/m", "Pad (static) stiffness per support"),
    _rail("pad.c", "N.s/m", "Pad viscous damping per support (Kelvin)"),
    _rail("pad.eta_max", "1", "Pad peak loss factor (Zener)"),
    _rail("pad.f_peak", "Hz", "Frequency of the pad's peak loss factor (Zener)"),
    _rail("pad.width", "m", "Rail-foot width on the pad (roll stiffness k w^2/12)"),
    _rail("sleeper.mass", "kg", "Sleeper mass per rail seat (double layer)"),
    _rail("ballast.k", "N/m", "Ballast/subgrade stiffness per rail seat (double layer)"),
    _rail("ballast.c", "N.s/m", "Ballast/subgrade damping per rail seat (double layer)"),
    _rail("obs.s", "m", "Arc-length position of the observation point (accelerometer)"),
    _rail("obs.contact_patch", "m", "Contact patch length along the rail over which the observation point sees "
              "each wheel's load spread (0: a point load; at most d/16)"),
    _rail("solver.dt", "s", "Target internal time step; the step used is d/(M V) with M integer"),
    _rail("solver.tol", "1", "Truncation and pruning tolerance of the Green's functions"),
    _rail("solver.memory", "s", "Longest memory of the Green's functions"),
    _rail("solver.n_xi", "", "Load positions per bay at which the Green's functions are tabulated", True),
    _rail("solver.f_max", "Hz", "Upper limit of the frequency integral of the Green's functions (0: twice the Nyquist "
              "frequency of the step, at most 10 kHz, at least the Nyquist frequency)"),
)


#: The rail in both planes (built with ``lateral`` = 1; docs/physics-lateral.md): section heights
#: and the fasteners' lateral and longitudinal elements.
LATERAL_PARAMETERS = (
    _rail("rail.lateral_shear_coef", "1", "Lateral shear coefficient (k_y G A: the lateral shear stiffness)"),
    _rail("rail.head_height", "m", "Top of the rail head above the shear centre, where the lateral forces act"),
    _rail("rail.foot_height", "m", "Rail base from the shear centre (negative: below), where the fastener holds it"),
    _rail("support.lateral_k", "N/m", "Fastener's lateral stiffness at the rail base, per support"),
    _rail("support.lateral_c", "N.s/m", "Fastener's lateral damping at the rail base, per support"),
    _rail("support.longitudinal_k", "N/m", "Fastener's longitudinal stiffness at the rail base, per support"),
    _rail("support.longitudinal_c", "N.s/m", "Fastener's longitudinal damping at the rail base, per support"),
    _rail("ballast.lateral_k", "N/m", "Sleeper's lateral ballast stiffness per rail seat (double layer)"),
    _rail("ballast.lateral_c", "N.s/m", "Sleeper's lateral ballast damping per rail seat (double layer)"),
)


def lateral_defaults(double_layer: bool = False) -> dict:
    """Defaults of LATERAL_PARAMETERS: CHN60's heights and the issue-18 fastener values (metro
    direct fixation; the ballasted preset's for a double layer), curvedrail.track.lateral."""
    from ..track.lateral import BALLASTED_LATERAL, METRO_LATERAL, LateralSection

    sec, sup = LateralSection(), BALLASTED_LATERAL if double_layer else METRO_LATERAL
    ballast = BALLASTED_LATERAL.ballast
    return {"rail.lateral_shear_coef": sec.shear_coef, "rail.head_height": sec.z_head, "rail.foot_height": sec.z_foot,
            "support.lateral_k": sup.lateral.k, "support.lateral_c": sup.lateral.c,
            "support.longitudinal_k": sup.longitudinal.k, "support.longitudinal_c": sup.longitudinal.c,
            "ballast.lateral_k": ballast.k, "ballast.lateral_c": ballast.c}


def track3d_from_parameters(p: dict):
    """The rail in both planes (lateral.Track3D) described by the flat parameters: the Track of
    :func:`track_from_parameters` and LATERAL_PARAMETERS (the centroid height is rail.e_sc)."""
    from ..track.lateral import LateralSection, LateralSupport, Track3D

    track = track_from_parameters(p)
    sec = LateralSection(p["rail.lateral_shear_coef"], p["rail.head_height"], p["rail.foot_height"], track.rail.e_sc)
    ballast = (Kelvin(p["ballast.lateral_k"], p["ballast.lateral_c"], "ballast.lateral_{}")
               if isinstance(track.support, DoubleLayer) else None)
    return Track3D(track, sec, LateralSupport(Kelvin(p["support.lateral_k"], p["support.lateral_c"], "support.lateral_{}"),
                                              Kelvin(p["support.longitudinal_k"], p["support.longitudinal_c"],
                                                     "support.longitudinal_{}"), ballast))


def rail_defaults(n_wheels: int, wheel_positions=None) -> dict:
    """The rail FMU's default parameter values: the paper's metro track (params.metro_direct_fixation,
    R = 400 m) at its speed (params.METRO_SPEED_M_S) under n wheels, the rail damped (loss factor
    0.02 at 1 kHz: docs/physics.md, rail damping); the double layer's values are those of
    params.ballasted_double_layer."""
    t, dl = metro_direct_fixation(), ballasted_double_layer().support
    r, pad = t.rail, t.support.pad
    p = {
        "speed": METRO_SPEED_M_S, "track.spacing": t.spacing, "track.curvature": t.curvature,
        "rail.E": r.E, "rail.nu": r.nu, "rail.rho": r.rho, "rail.A": r.A, "rail.I": r.I, "rail.I_lat": r.I_lat,
        "rail.J": r.J, "rail.I_w": r.I_w, "rail.shear_coef": r.shear_coef, "rail.e_sc": r.e_sc, "rail.I_p": r.I_p,
        "rail.loss_factor": 0.02, "rail.loss_frequency": 1000.0,
        "support.type": 0, "pad.model": 0, "pad.k": pad.k, "pad.c": pad.c, "pad.eta_max": 0.3, "pad.f_peak": 100.0,
        "pad.width": t.support.pad_width, "sleeper.mass": dl.sleeper_mass, "ballast.k": dl.ballast.k,
        "ballast.c": dl.ballast.c,
        "obs.s": 0.3125, "obs.contact_patch": 0.0, "solver.dt": 1e-4, "solver.tol": 1e-3, "solver.memory": 0.3, "solver.n_xi": 16, "solver.f_max": 0.0,
    }
    if wheel_positions is None:
        wheel_positions = -2.2 * np.arange(n_wheels)
    for i, s in enumerate(wheel_positions, start=1):
        p[f"wheel.s0[{i}]"] = float(s)
    return p


def track_from_parameters(p: dict) -> Track:
    """The Track described by the flat parameter dict (validated by the parameter objects)."""
    rail = RailSection("custom", p["rail.E"], p["rail.nu"], p["rail.rho"], p["rail.A"], p["rail.I"], p["rail.I_lat"],
                       p["rail.J"], p["rail.I_w"], p["rail.shear_coef"], p["rail.e_sc"], p["rail.I_p"],
                       loss_factor=p.get("rail.loss_factor", 0.0), loss_frequency=p.get("rail.loss_frequency", 1000.0))
    model = int(p["pad.model"])
    if model == 0:
        pad = Kelvin(p["pad.k"], p["pad.c"])
    elif model == 1:
        pad = Zener(p["pad.k"], p["pad.eta_max"], p["pad.f_peak"])
    else:
        raise v.ParameterError(f"pad.model = {model!r} is invalid: must be 0 (Kelvin) or 1 (Zener)")
    kind = int(p["support.type"])
    if kind == 0:
        support = DirectFixation(pad, p["pad.width"])
    elif kind == 1:
        support = DoubleLayer(pad, p["sleeper.mass"], Kelvin(p["ballast.k"], p["ballast.c"], "ballast"), p["pad.width"])
    else:
        raise v.ParameterError(f"support.type = {kind!r} is invalid: must be 0 (direct fixation) or 1 (double layer)")
    kappa = v.finite("track.curvature", p["track.curvature"])
    radius = math.inf if kappa == 0.0 else 1.0 / kappa
    return Track(rail, support, p["track.spacing"], radius)


def wheel_offsets_from(p: dict, n: int) -> np.ndarray:
    """wheel.e[1..n]: lateral offset of each contact point from the shear centre (m, positive
    towards the centre of curvature); |e| must stay within the rail head (< 0.05 m)."""
    return np.array([v.in_range(f"wheel.e[{i}]", p.get(f"wheel.e[{i}]", 0.0), -0.05, 0.05) for i in range(1, n + 1)])


def wheel_positions_from(p: dict, n: int) -> np.ndarray:
    """wheel.s0[1..n]; wheel 1 in front: positions must strictly decrease."""
    s = np.array([v.finite(f"wheel.s0[{i}]", p[f"wheel.s0[{i}]"]) for i in range(1, n + 1)])
    for i in range(1, n):
        if not s[i] < s[i - 1]:
            raise v.ParameterError(f"wheel.s0[{i + 1}] = {s[i]!r} is invalid: wheels are numbered from the front, "
                                   f"so it must be < wheel.s0[{i}] = {s[i - 1]!r}")
    return s


class TrackUnderTrain:
    """Rail displacement under n wheels and at a fixed observation point, stepped in time.

    Eccentric contact: with offsets ``wheel.e[i]`` the forces also twist the rail, ``u`` is the
    displacement of the contact points (u − e φ) and, with ``roll=True``, ``phi`` the twist of
    the rail under each wheel (rad). The observation point sees the forces at the shear centre
    (the torque's vertical effect there, through the curvature, is left out).

    ``cache_dirs``: folders searched for precomputed Green's function tables (the first is also
    where new tables are written; a shipped FMU lists its resources folder first).

    Both planes: with ``lateral`` = 1 in ``p`` (and LATERAL_PARAMETERS) the kernels come from the
    rail in both planes, each wheel has a vertical and a lateral channel (greens.compute_greens'
    kinds), the lateral forces Fy (N, outward at the top of the head; :meth:`set_lateral_forces`,
    held until set again) act beside the vertical ones, ``uy`` is the head's lateral displacement
    under each wheel (m, outward) and ``phi`` the twist there (rad, positive moving the head
    outward). The interface models stay per wheel for the vertical forces (the lateral forces
    held at their values); the observation point sees the vertical forces only.

    Parameters
    ----------
    p : dict
        The rail FMU's flat parameters (:data:`RAIL_PARAMETERS`, with ``wheel.s0[i]``,
        ``wheel.e[i]``, and :data:`LATERAL_PARAMETERS` in both planes; :func:`rail_defaults`).
    n_wheels : int
        Number of wheels.
    cache_dirs : sequence of paths
        Folders searched for the Green's function tables (the first is written).
    roll : bool
        Also the twist ``phi`` under each wheel.
    """

    def __init__(self, p: dict, n_wheels: int, cache_dirs=(), roll: bool = False):
        self.n = int(n_wheels)
        self.lateral = bool(int(p.get("lateral", 0)))
        self.track = track_from_parameters(p)
        self.speed = v.positive("speed", p["speed"])
        self.s0 = wheel_positions_from(p, self.n)
        self.e = wheel_offsets_from(p, self.n)
        offsets = self.e if np.any(self.e != 0.0) else None
        self.x_obs = v.finite("obs.s", p["obs.s"])
        dt = v.positive("solver.dt", p["solver.dt"])
        tol = v.in_range("solver.tol", p["solver.tol"], 0.0, 0.1, lo_open=True)
        mem = v.positive("solver.memory", p["solver.memory"])
        n_xi = int(p["solver.n_xi"])
        if n_xi < 2:
            raise v.ParameterError(f"solver.n_xi = {n_xi!r} is invalid: must be >= 2")
        f_max = v.nonnegative("solver.f_max", p.get("solver.f_max", 0.0)) or None
        cache = [greens.cache_dir() if c is None else Path(c) for c in cache_dirs] if cache_dirs else True
        pos, kw = self.s0, {}
        if self.lateral:
            self.track3d = track3d_from_parameters(p)
            pos, offsets = np.r_[self.s0, self.s0], np.r_[self.e, np.zeros(self.n)]
            kw = {"track3d": self.track3d, "kinds": ["vertical"] * self.n + ["lateral"] * self.n}
            roll = True
        self.table = greens.greens_table(self.track, self.speed, pos, dt, tol, mem, n_xi, cache=cache, f_max=f_max,
                                         offsets=offsets, **kw)
        self.roll_table = (greens.greens_table(self.track, self.speed, pos, dt, tol, mem, n_xi, cache=cache,
                                               f_max=f_max, offsets=offsets, response="phi", **kw) if roll else None)
        self.obs_table = greens.observation_table(self.track, self.x_obs, self.table.dt, tol, mem, cache=cache,
                                                  speed=self.speed)
        self.dt = self.table.dt
        # exact for the first 8 ms (else 20 or 50 ms), damped exponentials beyond (falls back to the plain
        # convolution if the fit is worse than 2e-3 of the peak kernel; see ExpTailConvolution)
        self.conv = greens.ExpTailConvolution(self.table)
        # the convolution steps the vertical channels (the coupling's); the twist and the lateral
        # displacement under the wheels, read at the end of a step only, are gathered there from the
        # force history over the whole memory (greens.GatherOutput: the plain convolution)
        self.conv.active = self.n
        self.gather_phi = greens.GatherOutput(self.roll_table, range(self.n)) if roll else None
        self.gather_uy = greens.GatherOutput(self.table, range(self.n, 2 * self.n)) if self.lateral else None
        self.history = (greens.ForceHistory(self.conv.n, max(self.table.memory, self.roll_table.memory))
                        if roll else None)
        self.phi = np.zeros(self.n)
        self.Fy = np.zeros(self.n)
        self.uy = np.zeros(self.n)
        patch = v.in_range("obs.contact_patch", p.get("obs.contact_patch", 0.0), 0.0, 2.0 * self.obs_table.dr)
        self.observer = greens.Observer(self.obs_table, self.speed, self.s0, patch)
        self.lateral_observers = []           # both planes: the head's lateral motion at obs.s (from Fy, from F)
        if self.lateral:
            for load in ("lateral", "force"):
                t = greens.observation_table(self.track, self.x_obs, self.table.dt, tol, mem, cache=cache,
                                             speed=self.speed, track3d=self.track3d, load=load, response="lateral",
                                             n_per_bay=greens.LATERAL_OBS_PER_BAY if load == "lateral" else 32)
                self.lateral_observers.append(greens.Observer(t, self.speed, self.s0))
        self.obs_lateral_seq = np.zeros((0, 3))
        self.u = np.zeros(self.n)
        self.v = np.zeros(self.n)
        self.time = 0.0

    def set_lateral_forces(self, Fy):
        """The lateral forces (N, outward at the top of the head) from now on, one per wheel."""
        Fy = self.check_forces(Fy, "Fy")
        if Fy.shape != (self.n,):
            raise v.ParameterError(f"Fy has {Fy.size} values: must have one per wheel ({self.n})")
        self.Fy = Fy.copy()

    def _full(self, F) -> np.ndarray:
        """The convolution's forces: the vertical ones, then (both planes) the lateral ones."""
        return np.concatenate([F, self.Fy]) if self.lateral else F

    def _split(self, u):
        """The vertical displacements under the wheels of the convolution's output."""
        return u[:self.n].copy() if self.lateral else u

    def _gather(self, F_w=None, now: bool = True):
        """After a step: the forces F_w (channels, K) of its K internal steps into the history,
        then (``now``, else on :meth:`gather_outputs`) the twist and (both planes) the lateral
        displacement under the wheels."""
        if self.history is None:
            return
        if F_w is not None:
            self.history.push(F_w)
        self._stale = True
        if now:
            self.gather_outputs()

    _stale = False

    def gather_outputs(self):
        """The twist ``phi`` and (both planes) the lateral displacement ``uy`` under the wheels at
        the end of the last step, summed from the force history (if not done since the step)."""
        if not self._stale:
            return
        k = self.conv.k - 1
        self.phi = self.gather_phi.value(self.history, k)
        if self.gather_uy is not None:
            self.uy = self.gather_uy.value(self.history, k)
        self._stale = False

    def initialize(self, F0):
        """Start in the quasi-static state of the forces F0 (N) acting for the whole memory (and
        of the lateral forces set before)."""
        F0 = self.check_forces(F0)
        self._free_after = None
        self.conv.preload(self._full(F0))
        self.observer.preload(F0)
        for ob, Fo in zip(self.lateral_observers, (self.Fy, F0)):
            ob.preload(Fo)
        if self.history is not None:
            self.history.preload(self._full(F0))
            self._gather()
        self.u = self._split(self.conv.u.copy())
        self.v = np.zeros(self.n)   # quasi-static start
        return self.u

    def check_forces(self, F, name: str = "F") -> np.ndarray:
        """F as an array (N), or a ParameterError naming the first non-finite one, name[i]."""
        if type(F) is list and math.isfinite(sum(F)):     # the FMU's inputs: checked without numpy
            return np.array(F, dtype=float)
        F = np.asarray(F, dtype=float)
        if math.isfinite(F.sum()):
            return F
        bad = ~np.isfinite(F)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise v.ParameterError(f"{name}[{i + 1}] = {float(F[i])!r} is invalid: must be a finite force in N")
        return F

    def substeps(self, h: float) -> int:
        """Number of internal steps in a communication step h (must be a multiple of dt)."""
        if h == getattr(self, "_last_substeps", (None,))[0]:
            return self._last_substeps[1]
        n = int(round(h / self.dt))
        if n < 1 or abs(n * self.dt - h) > 1e-9 * max(h, self.dt):
            raise v.ParameterError(f"step_size = {h!r} is invalid: must be a positive multiple of the rail's internal "
                                   f"time step {self.dt!r} s (spacing / (M speed), M = {self.table.M})")
        self._last_substeps = (h, n)
        return n

    def step(self, h: float, F, gather: bool = True) -> np.ndarray:
        """Advance by h with the forces F (N) held constant; displacement under the wheels (m).
        ``gather`` False: phi and uy are summed only when asked for (:meth:`gather_outputs`)."""
        F = self.check_forces(F)
        conv, observer = self.conv, self.observer
        Ff = self._full(F)
        K = self.substeps(h)
        for _ in range(K):
            u_old = conv.u
            u = conv.step(Ff)                     # a new array each step
            observer.step(F)
            if self.lateral:
                self._step_lateral_observers(F)
        self._gather(np.repeat(Ff[:, None], K, axis=1) if self.history is not None else None, gather)
        self.u = self._split(u)
        self.v = (u - u_old)[:self.n] / self.dt
        self.time += h
        return self.u

    def interface(self, h: float, F_last=None):
        """Affine model of the coming step of length h under each wheel: u_end ≈ u_free + C · F.

        u_free (m): the displacement at the end of the step due to the forces already applied,
        plus the other wheels' forces over the step taken equal to ``F_last`` (the last forces);
        C (m/N): the compliance under each wheel for its own force held over the step. What is
        left out is the effect of the other wheels' force *changes* within one step.
        """
        n = self.substeps(h)
        c, nw = self.conv, self.n
        if n > c.fine:
            return self.u.copy(), np.zeros(nw)
        if F_last is None and self.lateral:
            F_last = np.zeros(nw)
        if n == 1 and c.use_jit and (jit := kernels.load("rail")) is not None:
            u_free, C = np.empty(c.n), np.empty(c.n)
            F = np.zeros(c.n) if F_last is None else self._full(np.asarray(F_last, dtype=float))
            jit.interface_one_step(F, c._slot_src, c._rows[c.k % c.table.M], c.lag0, c._self_slot, c.buffer, c.head,
                                   c.Y, c.Y_out[c.k % c.mem], c._z, c._tail, u_free, C)
            return (u_free[:nw], C[:nw]) if self.lateral else (u_free, C)
        u_free = c.free_response(n)
        Cs = c.held_compliance(n)
        try:
            own = self._own_slot
        except AttributeError:
            own = self._own_slot = (np.arange(c.n), c._self_slot)
        C = Cs[own]
        if F_last is not None:
            F_last = self._full(np.asarray(F_last, dtype=float))
            Cs[own] = 0.0                       # the others' forces only (Cs is a fresh array)
            u_free += (Cs * F_last[c._slot_src]).sum(axis=1)
        return (u_free[:nw], C[:nw]) if self.lateral else (u_free, C)

    def published_interface(self, h: float, F_last=None) -> tuple[np.ndarray, np.ndarray]:
        """What the rail FMU publishes as u_free, C for a coming step of length h: :meth:`interface`,
        or (u, 0) where h is not a whole number of internal steps (a master then holds u)."""
        try:
            return self.interface(h, F_last)
        except v.ParameterError:
            return self.u.copy(), np.zeros_like(self.u)

    def published_interface_ahead(self, h: float, F_last) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the rail FMU publishes as u_free2, C2_lag1, C2: :meth:`interface_ahead` for steps of
        one internal step, else (u, 0, 0)."""
        if self.substeps(h) != 1:
            return self.u.copy(), np.zeros_like(self.u), np.zeros_like(self.u)
        return self.interface_ahead(F_last)

    def published_interface_lateral(self, h: float, F_last) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the rail FMU publishes as uy_free, C_yy, C_yz, C_zy (both planes) for a coming step
        of length h with the forces held: :meth:`interface_lateral` over its internal steps, C_yz
        summed over them and C_zy at the step's end; (uy, 0, 0, 0) where it does not apply."""
        try:
            uy_free, C_yy, C_yz, C_zy = self.interface_lateral(self.substeps(h), F_last)
        except v.ParameterError:   # not a multiple of the internal step, or longer than the exact kernels
            z = np.zeros_like(self.uy)
            return self.uy.copy(), z, z.copy(), z.copy()
        return uy_free, C_yy, C_yz.sum(axis=1), C_zy[:, -1]

    def check_substeps(self, h: float, K: int) -> None:
        """A communication step h of the substep interface must be K internal steps (ParameterError)."""
        if self.substeps(h) != K:
            raise v.ParameterError(f"step_size = {h!r} is invalid: with coupling.substeps = {K} it must be "
                                   f"{K} internal steps ({K * self.dt!r} s)")

    def interface_lateral(self, steps: int, F_last) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The lateral rows and columns of the interface model at each wheel (both planes): over
        the next ``steps`` internal steps, with every other wheel's forces held at their last
        values (``F_last`` and the lateral forces now set, ``self.Fy``),

            u after step m  = u_free_sub[m] + Σ_{j ≤ m} C_sub[m, j] F_j + C_zy_sub[m] (Fy − Fy_last)
            uy at the end   = uy_free + C_yy Fy + Σ_j C_yz_sub[j] (F_j − F_last)

        per wheel, F_j its vertical force over step j, Fy its lateral force over the steps
        (:meth:`interface` and :meth:`interface_substeps` give the vertical rows u_free, C, with
        the wheel's own lateral force held at Fy_last). Each plane's free response holds the
        wheel's force of the other plane at its last value, so either plane's model serves alone.

        Returns uy_free (m, (n,)): uy at the end with the wheel's own lateral force zero and its
        vertical force held at F_last; C_yy (m/N, (n,)); C_yz_sub (m/N, (n, steps)): uy at the end
        per unit vertical force over step j; C_zy_sub (m/N, (n, steps)): u after step m per unit
        lateral force over the steps up to m. For forces held over the whole step the one-step
        model is C_zy = C_zy_sub[:, -1], C_yz = C_yz_sub.sum(axis=1)."""
        if not self.lateral:
            raise v.ParameterError("the lateral interface model needs the rail in both planes (lateral = 1)")
        c, n, L = self.conv, self.n, int(steps)
        if not 1 <= L <= c.fine:
            raise v.ParameterError(f"coupling.substeps = {L!r} is invalid: must be in [1, {c.fine}] "
                                   f"(the exact part of the rail's kernels)")
        M, k = self.table.M, c.k
        F_full = self._full(np.asarray(F_last, dtype=float))
        # C_zy_sub: the vertical receivers' kernels of their own lateral source (exact first lags)
        wheels = np.arange(n)
        lat_slot = c._slot_src[:n] == (wheels + n)[:, None]
        slot = np.argmax(lat_slot, axis=1)
        rows = c._rows[(k + np.arange(L)) % M][:, wheels, slot]                     # (j, n): source at step j
        lag = np.arange(L)[:, None] - np.arange(L)[None, :]                          # [m, j] = m − j
        Kzy = np.where(lag[:, :, None] >= 0, c._Kfine[rows[None, :, :], np.maximum(lag, 0)[:, :, None]], 0.0)
        C_zy_sub = (Kzy.sum(axis=1) * lat_slot.any(axis=1)).T                       # (n, m)
        # uy: the gather's kernels at the end of the steps (step k_end), the own sources' columns
        g, H = self.gather_uy, self.history
        k_end = k - 1 + L
        q = (g.offset[g.slot_src] + k_end) % M                                       # (n, S)
        own_y, own_z = g.slot_src == (wheels + n)[:, None], g.slot_src == wheels[:, None]
        own_y &= g.slot_cls >= 0
        own_z &= g.slot_cls >= 0

        def own_kernel(mask):       # D[cls, q, 0 .. L−1] of the own source in mask (zero if pruned)
            s = np.argmax(mask, axis=1)
            D = g.D[g.slot_cls[wheels, s], q[wheels, s], :L]
            return D * mask.any(axis=1)[:, None]

        C_yy = own_kernel(own_y).sum(axis=1)
        C_yz_sub = own_kernel(own_z)[:, ::-1].copy()         # lag L − 1 − j for the force over step j
        # uy_held: every force (the wheel's own too) held at its last value over the L steps,
        # through the gather on the history with those steps pushed (and taken back)
        p, cols = H.p, (H.p - 1 - np.arange(L)) % H.mem
        saved = H.H[:, cols].copy()
        H.push(np.repeat(F_full[:, None], L, axis=1))
        uy_held = g.value(H, k_end)
        H.H[:, cols] = H.H[:, cols + H.mem] = saved
        H.p = p
        uy_free = uy_held - C_yy * self.Fy
        return uy_free, C_yy, C_yz_sub, C_zy_sub

    def interface_ahead(self, F_last) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Affine model of the step after next (steps of one internal step), for a master that runs
        the vehicle one step ahead of the rail: u at its end ≈ u_free2 + C_lag1 · F_next + C2 · F_after
        per wheel, F_next and F_after the wheel's own forces over the next step and the one after.

        u_free2 (m): the displacement due to the forces already applied, plus the other wheels'
        forces over both steps taken equal to ``F_last``; C_lag1 (m/N): the lag-1 kernel of the
        wheel's own force; C2 (m/N): its lag-0 kernel over the step after next. Requires an exact
        part of at least 2 lags (always: at least 8)."""
        c, nw = self.conv, self.n
        k, M = c.k, c.table.M
        F_last = self._full(np.asarray(F_last, dtype=float))
        if c.use_jit and (jit := kernels.load("rail")) is not None:
            u, C_lag1, C2 = np.empty(c.n), np.empty(c.n), np.empty(c.n)
            jit.interface_two_steps(F_last, c._slot_src, c._rows[k % M], c._rows[(k + 1) % M], c.lags01, c._self_slot,
                                    c.buffer, c.head, c.Y, c.Y_out[k % c.mem], c.Y_out[(k + 1) % c.mem], c._z,
                                    c._tail, u, C_lag1, C2)
            return u[:nw], C_lag1[:nw], C2[:nw]
        u = c.buffer[:, c.head + 1].copy()
        if c._tail:
            Y = (c.Y * c._z + c.Y_out[k % c.mem]) * c._z + c.Y_out[(k + 1) % c.mem]
            u += Y.real.sum(axis=1)
        K1 = c._Kfine[c._rows[k % M], 1]                 # (n, S): force over the next step, lag 1
        K0 = c.lag0[c._rows[(k + 1) % M]]               # force over the step after next, lag 0
        own = (np.arange(c.n), c._self_slot)
        C_lag1, C2 = K1[own], K0[own]
        others = K1 + K0
        others[own] = 0.0
        u += (others * F_last[c._slot_src]).sum(axis=1)
        return u[:nw], C_lag1[:nw], C2[:nw]

    def step_sequence(self, F_seq, fused: bool = True, wheel_major: bool = False) -> np.ndarray:
        """Advance by len(F_seq) internal steps, the forces F_seq[k] (N, shape (K, n)) held over
        step k; returns u at the end of every step (m, (K, n)) and obs_seq (u, v, a at the
        observation point after every step, (K, 3)) in ``self.obs_seq`` (both planes: the lateral
        ones in ``obs_lateral_seq``). ``fused``: the steps through the compiled kernels in a few
        calls, else one at a time. ``wheel_major``: F_seq given as F_w[i, k] (n, K), the rail
        FMU's layout."""
        F_seq = np.asarray(F_seq, dtype=float)
        conv, observer = self.conv, self.observer
        F_w = F_seq if wheel_major else F_seq.T
        if self.lateral:                # the lateral forces held
            F_w = np.concatenate([F_w, np.repeat(self.Fy[:, None], F_w.shape[1], axis=1)])
        F_w = np.ascontiguousarray(F_w)
        if (fused and conv.use_jit and observer.use_jit and math.isfinite(F_seq.sum())
                and (jit := kernels.load("rail")) is not None):
            return self._step_sequence_jit(jit, F_w)
        K = F_w.shape[1]
        u_seq, obs_seq, lat_seq = np.empty((K, self.n)), np.empty((K, 3)), np.empty((K, 3))
        for k in range(K):
            Ff = self.check_forces(F_w[:, k])
            F = Ff[:self.n]
            u_old = conv.u
            u = conv.step(Ff)
            u_seq[k] = u[:self.n]
            observer.step(F)
            obs_seq[k] = observer.y
            if self.lateral:
                lat_seq[k] = self._step_lateral_observers(F)
        self.obs_lateral_seq = lat_seq if self.lateral else self.obs_lateral_seq
        self._gather(F_w)
        self.u = self._split(u)
        self.v = (u - u_old)[:self.n] / self.dt
        self.time += K * self.dt
        self.obs_seq = obs_seq
        return u_seq

    def _step_sequence_jit(self, jit, F_w) -> np.ndarray:
        """:meth:`step_sequence` through the compiled kernels (_jit_rail: the same steps of the
        convolution and the observers as one at a time); F_w (channels, K), contiguous."""
        c, o = self.conv, self.observer
        K = F_w.shape[1]
        u_seq, obs_u, heads = np.zeros((K, c.n)), np.empty(K), np.zeros(2, np.int64)
        u_prev = c.u
        jit.step_sequence(F_w, c._slot_src, c._rows, c.k, c._hot, c.fine, len(c._hot) - 1,
                          c.buffer, c.head, c.Y, c.Y_out, c._z, c._tail, 0, c.active, o._x0_arr, o._order, o._dxdk,
                          o.k, float(o.table.K.shape[0] - 3), o._K, o.buffer, o.head, u_seq, obs_u, heads, o._xk,
                          o._Jk, o._bk)
        c.head, c.k = int(heads[0]), c.k + K
        o.head = int(heads[1])
        c.u = u_seq[-1].copy()
        self.u = self._split(c.u)
        self.obs_seq = self._observer_values(o, obs_u)
        if self.lateral:
            n, seq = self.n, None
            for ob, F_ob in zip(self.lateral_observers, (F_w[n:], F_w[:n])):     # from Fy, from F
                ob_u = np.empty(K)
                ob.head = jit.observer_sequence(F_ob, ob._x0_arr, ob._order, ob._dxdk, ob.k,
                                                float(ob.table.K.shape[0] - 3), ob._K, ob.buffer, ob.head, ob_u,
                                                ob._xk, ob._Jk, ob._bk)
                vals = self._observer_values(ob, ob_u)
                seq = vals if seq is None else seq + vals
            self.obs_lateral_seq = seq
        self._gather(F_w)
        self.v = (c.u - (u_seq[-2] if K > 1 else u_prev))[:self.n] / self.dt
        self.time += K * self.dt
        return u_seq[:, :self.n] if self.lateral else u_seq

    def _observer_values(self, o, obs_u) -> np.ndarray:
        """(u, v, a) after each of the steps whose displacements obs_u the observer o has just
        taken (Observer.values' differences, from its history); advances o.k and o.hist."""
        K = len(obs_u)
        hist = np.empty(K + 3)
        hist[:3] = o.hist[2], o.hist[1], o.hist[0]
        hist[3:] = obs_u
        o.hist = (float(hist[-1]), float(hist[-2]), float(hist[-3]))
        o.k += K
        dt = self.dt
        u0, u1, u2 = hist[3:], hist[2:-1], hist[1:-2]
        obs = np.empty((K, 3))
        obs[:, 0] = u0
        obs[:, 1] = (u0 - u1) / dt
        obs[:, 2] = (u0 - 2.0 * u1 + u2) / dt ** 2
        return obs

    def interface_substeps(self, steps: int, F_last) -> tuple[np.ndarray, np.ndarray]:
        """Affine model of the next ``steps`` internal steps under each wheel, exact for the
        wheel's own force history: with F_j the wheel's force over step j (j = 0 .. steps − 1)
        and the other wheels' forces held at ``F_last``,

            u after step m = u_free[m] + Σ_{j ≤ m} G[m, j] F_j          (per wheel)

        u_free (m, shape (steps, n)): the response to the forces already applied plus the others'
        held forces; G (m/N, shape (steps, steps, n), zero above the diagonal): the lag m − j
        kernel of the wheel's own force over step j, at the wheel's position at step j.
        For a master whose communication step is ``steps`` internal steps (``steps`` <= the
        exact part of the kernels, at least 8)."""
        c = self.conv
        L, k, M = int(steps), c.k, c.table.M
        if not 1 <= L <= c.fine:
            raise v.ParameterError(f"coupling.substeps = {L!r} is invalid: must be in [1, {c.fine}] "
                                   f"(the exact part of the rail's kernels)")
        F_last = self._full(np.asarray(F_last, dtype=float))
        nw = self.n
        if c.use_jit and (jit := kernels.load("rail")) is not None:
            u_free, G = np.empty((L, c.n)), np.zeros((L, L, c.n))
            jit.interface_substeps(F_last, c._slot_src, c._rows, k, c._Kfine, c._self_slot, c.buffer, c.head, c.Y,
                                   c.Y_out, c._z, c._tail, u_free, G)
            return (u_free[:, :nw].copy(), G[:, :, :nw].copy()) if self.lateral else (u_free, G)
        rows = c._rows[(k + np.arange(L)) % M]                          # (L, n, S): sources at step j
        lag = np.arange(L)[:, None] - np.arange(L)[None, :]             # [m, j] = m - j
        Kmj = c._Kfine[rows[None, :], np.maximum(lag, 0)[:, :, None, None]]   # (m, j, n, S)
        Kmj[lag < 0] = 0.0
        own = np.arange(c.n), c._self_slot
        G = Kmj[:, :, own[0], own[1]]                                    # (m, j, n)
        Kmj[:, :, own[0], own[1]] = 0.0                                  # the others only
        u_free = c.buffer[:, c.head:c.head + L].T.copy()                 # exact part, (m, n)
        if c._tail:
            Y = c.Y
            for m in range(L):
                Y = Y * c._z + c.Y_out[(k + m) % c.mem]
                u_free[m] += Y.real.sum(axis=1)
        u_free += np.einsum("mjis,is->mi", Kmj, F_last[c._slot_src])
        return (u_free[:, :nw].copy(), G[:, :, :nw].copy()) if self.lateral else (u_free, G)

    def interface_after(self, F_seq, packed: bool = False):
        """For a master that runs the vehicle one communication step of K internal steps ahead:
        given every wheel's forces F_seq (N, shape (K, n)) over the coming K steps, (u_end, u_free,
        G): the displacement after those steps (m, (n,)) and the substep model
        (:meth:`interface_substeps`) of the K steps after them, the other wheels' forces there held
        at F_seq[K − 1], without taking the steps. Requires 2 K <= the exact part (at least 8).
        ``packed``: F_seq given wheel by wheel (n, K), and u_free (n, K) and G packed by rows
        (n, K (K + 1) / 2: [i, m (m + 1) / 2 + j], j <= m), the rail FMU's list layouts."""
        c, nw = self.conv, self.n
        F_w = np.ascontiguousarray(F_seq if packed else np.asarray(F_seq, dtype=float).T, dtype=float)
        K = F_w.shape[1]
        if self.lateral:                 # the lateral forces held over the K steps
            F_w = np.ascontiguousarray(np.concatenate([F_w, np.repeat(self.Fy[:, None], K, axis=1)]))
        if not 1 <= 2 * K <= c.fine:
            raise v.ParameterError(f"coupling.substeps = {K!r} is invalid here: 2 K must be in [2, {c.fine}] "
                                   f"(the exact part of the rail's kernels)")
        if c.use_jit and (jit := kernels.load("rail")) is not None:
            u_end, u_free, Cp = np.empty(c.n), np.empty((c.n, K)), np.empty((c.n, K * (K + 1) // 2))
            pre = self._free_after
            if pre is not None and pre[0] == c.k and pre[1].shape[1] == 2 * K:     # see prepare_after
                jit.interface_after_from(F_w, pre[1], c._slot_src, c._rows, c.k, self._first_lags(2 * K),
                                         c._self_slot, u_end, u_free, Cp)
            else:
                jit.interface_after(F_w, c._slot_src, c._rows, c.k, c._Kfine, c._self_slot, c.buffer, c.head, c.Y,
                                    c.Y_out, c._z, c._tail, u_end, u_free, Cp)
            if self.lateral:
                u_end, u_free, Cp = u_end[:nw].copy(), u_free[:nw].copy(), Cp[:nw].copy()
            return (u_end, u_free, Cp) if packed else (u_end, u_free.T.copy(), unpack_rows(Cp, K))
        state = c.get_state()                      # numpy: take the steps and go back
        for F in F_w.T:
            u_end = c.step(np.ascontiguousarray(F))
        u_free, G = self.interface_substeps(K, F_w[:nw, -1])
        c.set_state(state)
        if packed:
            return u_end[:nw].copy(), u_free.T.copy(), pack_rows(G)
        return u_end[:nw].copy(), u_free, G

    def prepare_after(self, K: int):
        """Evaluate now the part of :meth:`interface_after` (K steps) that does not depend on the
        forces (the free response of the next 2 K steps), so that interface_after at this state
        only adds the forces' part: for a master waiting on it (compiled kernel only; dropped
        when the state changes)."""
        c = self.conv
        if c.use_jit and 1 <= 2 * K <= c.fine and (jit := kernels.load("rail")) is not None:
            free = np.empty((c.n, 2 * K))
            jit.free_after(2 * K, c.k, c.buffer, c.head, c.Y, c.Y_out, c._z, c._tail, free)
            self._free_after = (c.k, free)

    _free_after = None

    def _first_lags(self, L: int) -> np.ndarray:
        """The kernels' first L lags per table row, contiguous (made once): the kernels that read
        only these touch a fifth of the memory of the full exact part (fewer cache misses)."""
        got = getattr(self, "_lags_cache", None)
        if got is None or got.shape[1] != L:
            got = self._lags_cache = np.ascontiguousarray(self.conv._Kfine[:, :L])
        return got

    def own_kernels_after(self, K: int) -> np.ndarray:
        """The C_sub part of :meth:`interface_after`, which does not depend on the forces: the
        wheels' own kernels over the K steps after the coming K, packed by rows (m/N, shape
        (n, K (K + 1) / 2): [i, m (m + 1) / 2 + j] = G[m, j] for the wheel i, j <= m)."""
        c = self.conv
        ms, js = _tril(K)
        own_rows = c._rows[(c.k + K + np.arange(K)) % c.table.M][:, np.arange(self.n), c._self_slot[:self.n]]   # (K, n)
        return c._Kfine[own_rows[js], (ms - js)[:, None]].T

    def own_kernel_table(self, K: int):
        """The wheels' own kernels as one table, for a vehicle that builds C_sub itself (the rail
        is periodic, so a wheel's own kernel depends only on where it is in the bay):
        (phase0, T) with T[p, l] (m/N, shape (M, K)) the displacement under a wheel l internal
        steps after the end of one internal step it starts at lattice position p in the bay,
        per unit force held over that step, and phase0[i] wheel i's lattice position at step 0.
        Wheel i's G[m, j] over the internal steps k0 + j (see :meth:`interface_substeps`) is
        T[(phase0[i] + k0 + j) mod M, m − j]. None if the wheels' own kernels are not one table
        (different contact offsets) or K exceeds the exact part."""
        c, M = self.conv, self.table.M
        if not 1 <= K <= c.fine:
            return None
        own = c._rows[:, np.arange(self.n), c._self_slot[:self.n]]        # (M, n): own row by step mod M
        cls, phase0 = np.divmod(own[0], M)
        if np.any(cls != cls[0]) or np.any(own != cls[0] * M + (phase0[None, :] + np.arange(M)[:, None]) % M):
            return None
        return phase0.astype(np.int64), c._Kfine[cls[0] * M + np.arange(M), :K].copy()

    @property
    def obs(self) -> np.ndarray:
        """(u, v, a) at the observation point (m, m/s, m/s², positive down)."""
        return self.observer.y

    def _step_lateral_observers(self, F) -> np.ndarray:
        """One internal step of the lateral observers (the held Fy, the vertical forces F); their
        (u, v, a) after it."""
        a, b = self.lateral_observers
        a.step(self.Fy)
        b.step(F)
        return a.y + b.y

    @property
    def obs_lateral(self) -> np.ndarray:
        """(u, v, a) of the rail head's lateral motion at the observation point (m, m/s, m/s²,
        outward; both planes only), from the lateral and the vertical forces."""
        if not self.lateral_observers:
            return np.zeros(3)
        return self.lateral_observers[0].y + self.lateral_observers[1].y

    def get_state(self) -> dict:
        self.gather_outputs()
        return {"conv": self.conv.get_state(), "obs": self.observer.get_state(), "u": self.u.copy(),
                "v": self.v.copy(), "time": self.time, "phi": self.phi.copy(),
                "history": self.history.get_state() if self.history is not None else None,
                "Fy": self.Fy.copy(), "uy": self.uy.copy(),
                "lateral_obs": [ob.get_state() for ob in self.lateral_observers]}

    def set_state(self, s: dict):
        self._free_after = None
        self.conv.set_state(s["conv"])
        self.observer.set_state(s["obs"])
        self.u = np.array(s["u"], dtype=float, copy=True)
        self.v = np.array(s["v"], dtype=float, copy=True)
        self.time = float(s["time"])
        self.phi = np.array(s["phi"], dtype=float, copy=True)
        if "Fy" in s:
            self.Fy = np.array(s["Fy"], dtype=float, copy=True)
            self.uy = np.array(s["uy"], dtype=float, copy=True)
            for ob, st in zip(self.lateral_observers, s["lateral_obs"]):
                ob.set_state(st)
        if self.history is not None:
            self.history.set_state(s["history"])
        self._stale = False
