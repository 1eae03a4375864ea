"""The fixed observation point (the accelerometer): its kernels' table, how it is computed, the
observer that steps it, its cache."""
from __future__ import annotations

import bisect
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import kernels
from .. import _validate as v
from ..track.field import shear_wave_constants
from ..params import Track
from ..track.periodic import PeriodicTrack
from .cache import CACHE_VERSION, _cache_dirs, _from_cache
from .shear import BLEND_FROM, BLEND_TO, _blend_into_shear_waves, _shear_wave_lags, shear_tail_applies
from .tables import _periodic3d, _prune_length


OBSERVATION_VERSION = 3   # the observation tables' (raise it when compute_observation's result changes): 3, blended into the shear waves
# ----------------------------------------------------------------------------------------------
# Fixed observation point (the accelerometer)
# ----------------------------------------------------------------------------------------------
@dataclass
class ObservationTable:
    """Kernels of a fixed receiver at x_obs for a source at x_obs − r (r > 0: source before it).

    ``K[p, m]``: displacement (m/N, positive down for a downward force) at the end of step n + m
    due to a unit force held over step n at relative position r_p = r_min + p·δr.

    ``kink_r`` (m, sorted) and ``kink_J[k, m]`` (m/N per m): where the kernels have a kink in r
    and the jump of their slope ∂K/∂r there (right minus left). A Timoshenko rail's deflection
    has a kink under a point load (r = 0, shear) and at every support (the reaction); the
    interpolation in r adds these kinks exactly (see :meth:`rows`). Empty: none.
    """

    x_obs: float
    dt: float
    r_min: float
    dr: float
    K: np.ndarray
    info: dict = field(default_factory=dict)
    kink_r: np.ndarray | None = None
    kink_J: np.ndarray | None = None

    def __post_init__(self):
        if self.kink_r is None or self.kink_J is None:
            self.kink_r, self.kink_J = np.zeros(0), np.zeros((0, self.K.shape[-1]))
        self.kink_r = np.ascontiguousarray(self.kink_r, dtype=float)
        self.kink_J = np.ascontiguousarray(self.kink_J, dtype=float)

    @property
    def kink_x(self) -> np.ndarray:
        """The kinks' table coordinates (r − r_min)/δr."""
        return (self.kink_r - self.r_min) / self.dr

    def rows(self, r: np.ndarray) -> np.ndarray:
        """Kernels (len(r), memory) at relative positions r; 0 outside the table.

        Catmull–Rom cubic in r (a piecewise-linear interpolant would put a kink in the response
        each time a wheel crosses a table point, a spurious tone at V/δr), plus the kinks: for a
        kernel K = smooth + Σ_k (J_k/2)|r − r_k| the Catmull–Rom interpolant of the table misses
        (J_k/2)(|r − r_k| − CR[|· − r_k|](r)), nonzero only within two table intervals of r_k;
        that term is added (:func:`kink_weights`), so the kinks are reproduced exactly and only
        the smooth part is interpolated.
        """
        idx, w = self.stencil(r)
        out = np.einsum("ja,jam->jm", w, self.K[idx])
        x = (np.asarray(r, dtype=float) - self.r_min) / self.dr
        inside = np.abs(w).sum(axis=1) > 0
        for k, xk in enumerate(self.kink_x):
            out += (kink_weights(x, xk, self.dr) * inside)[:, None] * self.kink_J[k]
        return out

    def stencil(self, r: np.ndarray):
        """Catmull–Rom stencil of :meth:`rows`: table rows idx (len(r), 4) and weights w (0 outside)."""
        x = (np.asarray(r, dtype=float) - self.r_min) / self.dr
        i1 = np.floor(x).astype(int)
        t = x - i1
        n = self.K.shape[0]
        inside = (i1 >= 1) & (i1 + 2 < n)
        i1 = np.clip(i1, 1, n - 3)
        t2, t3 = t * t, t * t * t
        w = np.stack([-t3 + 2 * t2 - t, 3 * t3 - 5 * t2 + 2, -3 * t3 + 4 * t2 + t, t3 - t2], axis=1)
        return i1[:, None] + np.arange(-1, 3), w * (0.5 * inside)[:, None]


def spread_abs(y, b: float) -> np.ndarray:
    """∫ p(ξ) |y + ξ| dξ for the normalised semi-ellipse p of half-width b (|y| where |y| >= b or
    b = 0): the kink |y| under a load spread over a contact patch (_jit_rail.spread_abs)."""
    y = np.asarray(y, dtype=float)
    if b <= 0.0:
        return np.abs(y)
    s = np.clip(y / b, -1.0, 1.0)
    q = np.sqrt(1.0 - s * s)
    inner = y - (4.0 / np.pi) * (y * 0.5 * (0.5 * np.pi - s * q - np.arcsin(s)) - b * q**3 / 3.0)
    return np.where(np.abs(y) < b, inner, np.abs(y))


def kink_weights(x, xk: float, dr: float, b: float = 0.0) -> np.ndarray:
    """(1/2)(|r − r_k| − CR[|· − r_k|](r)) (m) at table coordinates x for a kink at table
    coordinate xk: times the slope jump, the part of the kink that the Catmull–Rom interpolant
    of the table misses. Zero unless xk lies inside the stencil (⌊x⌋ − 1, ⌊x⌋ + 2). With a
    contact patch of half-length b (table units, at most 1) |r − r_k| is spread over it
    (:func:`spread_abs`): the kernel averaged over the patch's pressure, its kinks exactly."""
    x = np.asarray(x, dtype=float)
    i = np.floor(x)
    t = x - i
    t2, t3 = t * t, t * t * t
    w = 0.5 * np.stack([-t3 + 2 * t2 - t, 3 * t3 - 5 * t2 + 2, -3 * t3 + 4 * t2 + t, t3 - t2], axis=-1)
    nodes = np.abs(i[..., None] + np.arange(-1, 3) - xk)
    return 0.5 * dr * (spread_abs(x - xk, b) - (w * nodes).sum(axis=-1))


def _kink_positions(d: float, x_obs: float, L: float) -> np.ndarray:
    """Relative source positions r (m, |r| < L, sorted) of the observation kernels' kinks: the
    observation point itself (r = 0) and every support (s = n d, r = x_obs − n d)."""
    n = np.arange(math.ceil((x_obs - L) / d), math.floor((x_obs + L) / d) + 1)
    r = np.concatenate([[0.0], x_obs - n * d])
    return np.unique(r[np.abs(r) < L])


def compute_observation(track: Track, x_obs: float, dt: float, tol: float = 1e-3, memory_s: float = 0.25,
                        n_per_bay: int = 32, chunk: int = 512, kinks: bool = True,
                        shear_kink: bool = True, speed: float | None = None,
                        f_max: float | None = None, track3d=None, load: str = "force",
                        response: str = "w") -> ObservationTable:
    """Fixed-receiver kernels at x_obs for sources within the static influence length.

    Both planes (``track3d``, a lateral.Track3D on ``track``): the ``response`` ('w' down or
    'lateral', the head outward) to a unit ``load`` ('force' down or 'lateral', outward at the
    head), from the 3D Bloch waves (by reciprocity, the conjugate load at x_obs). Kernels with a
    lateral channel have no shear-wave part (the lateral beam's second branch cuts on at 13.9 kHz
    for CHN60, above the quadrature): of their lateral shear kink at r = 0 they keep half
    (docs/physics-lateral.md §12).

    h[m](r) = (1/π) Re ∫ H(x_obs, x_obs − r; ω) Z(ω) e^{iωmδt} dω, Z = (e^{iωδt} − 1)/(iω): the
    exact response to a unit force held over one step. By reciprocity H(x_obs, s) = H(s, x_obs):
    one load at x_obs, responses at every source position, on a grid d/n_per_bay apart.

    ``kinks``: also the jumps J of ∂h/∂r at r = 0 and at the supports (:class:`ObservationTable`),
    from the same integral at r_k, r_k ± ε, r_k ± 2ε (ε = 1e-5 m): D(ε) = (h(r_k + ε) − 2 h(r_k)
    + h(r_k − ε))/ε = J + ε h″ + O(ε³), so J = 2 D(ε) − D(2ε) + O(ε³).

    ``shear_kink``: the kernels' part above the quadrature's upper frequency f_top (the Nyquist
    frequency, or ``f_max``) too: the quadrature goes on to BLEND_TO f_top, the receptance blended
    over [BLEND_FROM, BLEND_TO] f_top into the free rail's shear waves
    (:func:`_blend_into_shear_waves`), and the shear waves above (:func:`_shear_wave_lags`,
    per lag for the first SHEAR_LAGS lags, the later lags summed). Without it the shear kink at r = 0 is half its size (the static
    slope jump 1/(2 k_s G A) instead of 1/(k_s G A)); with it the slope jump is within 1e-3 of
    1/(k_s G A), and no ripple of wavelength c/f_top is left in r (docs/kinks.md).

    ``speed`` (m/s, optional): the wheels' speed. The kernels' source position is the load's
    position at the middle of the step. The lag-0 kernel (the end of the step in which the force
    acts) is the near field the shear waves have spread over within the step, a tent of half-width
    c δt about the load with the shear kink at its top; for a moving load that kink sits where the
    load is at the end of the step, V δt/2 further (to within V/c). With the speed given the lag-0
    kernel is taken there (a kink at r = V δt/2), so that obs.u sees the kink's passage when it
    happens instead of half a step late.
    """
    dt = v.positive("dt_s", dt)
    memory_s = v.positive("memory_s", memory_s)
    x_obs = v.finite("x_obs_m", x_obs)
    if not track.support.causal:
        raise v.ParameterError("track.support = non-causal (hysteretic) element is invalid for time-domain "
                               "Green's functions: use a Kelvin or Zener pad")
    d = track.spacing
    conj = {"force": "w", "lateral": "lateral", "w": "force"}
    kink_rail = track.rail                 # whose shear waves carry the kernels' part above the quadrature
    if track3d is not None:
        if load not in ("force", "lateral") or response not in ("w", "lateral"):
            raise v.ParameterError(f"load, response = {load!r}, {response!r} is invalid: must be 'force' or 'lateral', "
                                   f"'w' or 'lateral'")
        if (load, response) == ("lateral", "lateral"):
            kink_rail = lateral_shear_rail(track3d)
        elif (load, response) != ("force", "w"):
            shear_kink = False
    L = _prune_length(track if track3d is None else track3d, tol)
    dr = d / n_per_bay
    r = np.arange(-L, L + 0.5 * dr, dr)
    shift = 0.5 * v.positive("speed_m_per_s", speed) * dt if speed is not None and shear_kink else 0.0
    rk = _kink_positions(d, x_obs, L) if kinks else np.zeros(0)
    if kinks and shift:
        rk = np.unique(np.r_[rk, shift])
    eps = 1e-5
    r_all = np.concatenate([r, (rk[:, None] + eps * np.arange(-2, 3)[None, :]).ravel()])
    n_mem = int(math.ceil(memory_s / dt))
    df = 1.0 / (3.0 * n_mem * dt)
    nw = int(math.ceil((0.5 / dt if f_max is None else v.positive("f_max_Hz", f_max)) / df))
    f_top = nw * df
    shear_kink = shear_kink and (shear_tail_applies(track, f_top, dt) if kink_rail is track.rail else
                                 lateral_kink_applies(track3d, f_top))
    if shear_kink:                   # the quadrature goes on over the blend band above f_top
        nw = int(math.ceil(f_top * BLEND_TO / df))
    f = (np.arange(nw) + 0.5) * df
    m = np.arange(n_mem)
    K = np.zeros((len(r_all), n_mem))
    K0 = np.zeros(len(r_all))                                   # lag 0 with the load at the step's end
    w_q = 2.0 * np.pi * f_top * BLEND_FROM                      # where the blend starts
    w_b = 2.0 * np.pi * nw * df                                 # where it ends
    # the sign: per downward force, down, is the same number as per upward, up; with one vertical
    # and one lateral quantity (outward both ways) it changes
    sign = -1.0 if track3d is not None and (load == "force") != (response == "w") else 1.0
    for start in range(0, nw, chunk):
        if track3d is None:
            pt = PeriodicTrack(track, f[start:start + chunk])
            H = pt.receptance(x_obs - r_all, x_obs)                 # (nf, nr)
        else:
            pt = _periodic3d(track3d, f[start:start + chunk])
            H = sign * pt.receptance(x_obs - r_all, x_obs, conj[response], conj[load])
        w = pt.omega
        Z = (np.exp(1j * w * dt) - 1.0) / (1j * w) * (2.0 * np.pi * df) / np.pi
        H0 = (pt.receptance(x_obs - r_all + shift, x_obs) if track3d is None else
              sign * pt.receptance(x_obs - r_all + shift, x_obs, conj[response], conj[load])) if shift else None
        if shear_kink:
            H = _blend_into_shear_waves(kink_rail, H, w, r_all, w_q, w_b)
            if shift:
                H0 = _blend_into_shear_waves(kink_rail, H0, w, r_all - shift, w_q, w_b)
        K += np.real(H.T @ (np.exp(1j * np.outer(w, m * dt)) * Z[:, None]))
        if shift:
            K0 += np.real(H0.T @ Z)
    if shear_kink:            # the shear waves alone above w_b (_shear_wave_lags)
        sw = _shear_wave_lags(kink_rail, r_all, dt, w_b)
        K[:, :sw.shape[1]] += sw
        if shift:
            K0 += _shear_wave_lags(kink_rail, r_all - shift, dt, w_b, lag0_only=True)
    if shift:
        K[:, 0] = K0
    # Taper over the outer metre of the influence range, so that a wheel entering or leaving it
    # switches on smoothly (an abrupt switch starts a transient near the pinned–pinned frequency).
    taper_len = min(1.0, 0.25 * L)
    edge = np.clip((L - np.abs(r_all)) / taper_len, 0.0, 1.0)
    K *= (np.sin(0.5 * np.pi * edge) ** 2)[:, None]
    Kk, K = K[len(r):].reshape(len(rk), 5, n_mem), K[:len(r)]
    D1 = (Kk[:, 3] - 2.0 * Kk[:, 2] + Kk[:, 1]) / eps
    D2 = (Kk[:, 4] - 2.0 * Kk[:, 2] + Kk[:, 0]) / (2.0 * eps)
    J = 2.0 * D1 - D2
    tail = np.abs(np.cumsum(K[:, ::-1], axis=-1)[:, ::-1])
    ref = np.abs(K.sum(axis=-1)).max()
    bad = np.flatnonzero(~np.all(tail <= tol * ref, axis=0))
    n_keep = min(int(bad[-1] + 1) if bad.size else 1, n_mem)
    info = {"dt_s": dt, "memory_steps": n_keep, "memory_s": n_keep * dt, "influence_m": L, "dr_m": dr,
            "df_Hz": df, "f_max_Hz": nw * df, "capped": n_keep >= n_mem, "kinks": int(len(rk))}
    return ObservationTable(x_obs, dt, float(r[0]), dr, K[:, :n_keep], info, rk, J[:, :n_keep])


class Observer:
    """Displacement at the fixed observation point, stepped with the same piecewise-constant wheel
    forces as :class:`Convolution`; velocity and acceleration by backward differences of the
    exact displacement samples (v at t_n is the mean over the last step; a at t_n is the central
    second difference at t_{n−1}, one step late: the acceleration seen through the filter
    sinc²(f δt), −0.3 dB at 1 kHz and −1.8 dB at 2.5 kHz for δt = 1e-4 s). The kernels are
    interpolated in the source position with their kinks (:meth:`ObservationTable.rows`)."""

    #: step through the compiled kernel (curvedrail.kernels.rail) when numba is there
    use_jit = True

    def __init__(self, table: ObservationTable, speed: float, wheel_positions, patch_m: float = 0.0):
        if not 0.0 <= patch_m <= 2.0 * table.dr:
            raise ValueError(f"patch_m = {patch_m!r} is invalid: must be in [0, {2.0 * table.dr:.6g}] "
                             f"(twice the observation table's spacing)")
        self.table = table
        self.patch_m = patch_m
        self._bk = 0.5 * patch_m / table.dr                           # the patch's half-length, table units
        self.speed = speed
        self.s0 = np.asarray(wheel_positions, dtype=float)
        self.mem = table.K.shape[-1]
        self.buffer = np.zeros(2 * self.mem)           # future displacement: columns head .. head + mem − 1
        self.head = 0
        self.k = 0
        self.hist = (0.0, 0.0, 0.0)                    # u_n, u_{n-1}, u_{n-2}
        x0 = (table.x_obs - table.r_min - self.s0) / table.dr           # wheels' table coordinates at t = 0
        self._order = np.argsort(x0, kind="stable")                      # the wheels by x
        self._x0 = x0[self._order].tolist()
        self._x0_arr = np.ascontiguousarray(x0[self._order])
        self._K = np.ascontiguousarray(table.K)                        # for the kernel (one layout)
        self._xk = np.ascontiguousarray(table.kink_x)                  # kinks: table coordinates, slope jumps
        self._Jk = np.ascontiguousarray(table.kink_J * table.dr)       # ... per table unit (the kernel's scale)
        self._dxdk = speed * table.dt / table.dr                       # ... and their change per step

    @property
    def y(self) -> np.ndarray:
        """(u, v, a) at the end of the last step."""
        return np.array(self.values())

    def values(self) -> list:
        """``y`` as a list of floats."""
        u0, u1, u2 = self.hist
        dt = self.table.dt
        return [u0, (u0 - u1) / dt, (u0 - 2.0 * u1 + u2) / dt**2]

    def step(self, F):
        """Apply the forces over step k (loads at the middle of the step); (u, v, a) at its end: ``y``."""
        tab = self.table
        # table coordinate x = (r − r_min)/δr of every wheel (load at mid-step); the wheels well
        # inside the table, 2 ≤ x ≤ n − 3 (a contiguous range: the wheels are in order), contribute
        # through their Catmull–Rom stencil (ObservationTable.stencil, written out per wheel)
        c = self._dxdk * (self.k + 0.5)
        lo = bisect.bisect_left(self._x0, 2.0 + c)
        hi = bisect.bisect_right(self._x0, tab.K.shape[0] - 3 + c)
        h, n = self.head, self.mem
        if self.use_jit and (jit := kernels.load("rail")) is not None:
            u = jit.observer_step(self._x0_arr, self._order, np.asarray(F, dtype=float), c, lo, hi, self._K,
                                  self.buffer, h, self._xk, self._Jk, self._bk) if hi > lo else self.buffer[h]
        else:
            u = self._blend_numpy(F, c, lo, hi)
        self.hist = (float(u), self.hist[0], self.hist[1])
        self.head = h + 1
        if self.head == n:                  # shift the future back to column 0
            self.buffer[:n] = self.buffer[n:]
            self.buffer[n:] = 0.0
            self.head = 0
        self.k += 1

    def _blend_numpy(self, F, c, lo, hi) -> float:
        """The wheels' contributions of :meth:`step` in numpy (the reference of the compiled kernel);
        the displacement at the end of the step."""
        tab, h, n = self.table, self.head, self.mem
        if hi > lo:
            idx, w = [], []
            for xj, Fj in zip(self._x0[lo:hi], np.asarray(F, dtype=float)[self._order[lo:hi]].tolist()):
                xj -= c
                i = int(xj)
                t, f = xj - i, 0.5 * Fj
                idx += (i - 1, i, i + 1, i + 2)
                w += (f * ((2.0 - t) * t - 1.0) * t, f * ((3.0 * t - 5.0) * t * t + 2.0),
                      f * ((4.0 - 3.0 * t) * t + 1.0) * t, f * (t - 1.0) * t * t)
                for k in range(np.searchsorted(self._xk, i - 1, "right"), np.searchsorted(self._xk, i + 2, "left")):
                    self.buffer[h:h + n] += (Fj * float(kink_weights(xj, self._xk[k], tab.dr, self._bk))) * tab.kink_J[k]
            self.buffer[h:h + n] += np.dot(w, tab.K[idx])
        return self.buffer[h]

    def preload(self, F):
        """Start as if the forces F had acted, at their moving positions, over the whole memory."""
        k0 = self.k
        n = self.mem + 3            # u_n, u_{n-1}, u_{n-2} all see the whole memory
        self.k -= n
        for _ in range(n):
            self.step(F)
        self.k = k0

    def get_state(self) -> dict:
        return {"buffer": self.buffer.copy(), "head": self.head, "k": self.k, "hist": tuple(self.hist)}

    def set_state(self, state: dict):
        self.buffer = np.array(state["buffer"], dtype=float, copy=True)
        self.head = int(state["head"])
        self.k = int(state["k"])
        self.hist = tuple(float(x) for x in state["hist"])


#: Source positions per bay of the lateral force's observation kernels (compute_observation's
#: n_per_bay): the lateral waves are shorter than the vertical ones, and at d/32 the Catmull–Rom
#: interpolation between the tabulated positions put +4.2 dB into the 631 Hz band and +2.3 dB into
#: the 1.25 kHz one of the lateral acceleration (d/64: −0.2 and +2.2; d/128: every band from
#: 400 Hz to 1.6 kHz within 0.3 dB of the moving-load solution; docs/physics-lateral.md §12).
LATERAL_OBS_PER_BAY = 128

#: The lateral observation kernels' part above the quadrature (compute_observation, load and
#: response 'lateral'): the lateral beam's shear waves (lateral_shear_rail), keyed by this version.
LATERAL_KINK_VERSION = 2


def lateral_shear_rail(track3d):
    """The rail whose shear waves (field.shear_waves) are the lateral beam's: shear coefficient
    k_y and I_lat in place of k_s and I (the head's lateral kink under a lateral force,
    1/(k_y G A); the twist of the force's height is smooth there, warping)."""
    from dataclasses import replace
    r = track3d.track.rail
    return replace(r, shear_coef=track3d.section.shear_coef, I=r.I_lat)


def lateral_kink_applies(track3d, f_top: float) -> bool:
    """Whether the lateral shear waves may carry the lateral kernels above f_top (Hz): the
    fasteners' lateral element softer there than their impedance, |k_y(ω)|/ω < Z_y."""
    w = 2.0 * np.pi * f_top
    Z = shear_wave_constants(lateral_shear_rail(track3d))[1]
    ky = complex(np.atleast_1d(track3d.support.lateral.stiffness(np.array([w])))[0])
    return abs(ky) / w < Z


def observation_key(track: Track, x_obs, dt, tol, memory_s, speed=None, track3d=None, load="force",
                    response="w", n_per_bay: int = 32) -> str:
    """Cache key of an observation table: it depends on x_obs only through its place in the bay."""
    x_loc = round(float(x_obs) % track.spacing, 12)
    spec = {"v": CACHE_VERSION, "obs_v": OBSERVATION_VERSION, "track": repr(track), "x_loc": x_loc, "dt": float(dt),
            "tol": float(tol), "memory_s": float(memory_s)}
    if speed is not None:
        spec["speed"] = float(speed)
    if track3d is not None:
        spec.update({"track3d": repr(track3d), "load": load, "response": response, "v3d": 3})
        if (load, response) == ("lateral", "lateral"):
            spec["lateral_kink"] = LATERAL_KINK_VERSION
    if n_per_bay != 32:
        spec["n_per_bay"] = int(n_per_bay)
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:20]


def _save_obs(t: ObservationTable, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, x_obs=t.x_obs, dt=t.dt, r_min=t.r_min, dr=t.dr, K=t.K, info=json.dumps(t.info), kink_r=t.kink_r,
             kink_J=t.kink_J)
    os.replace(tmp, path)


def _load_obs(path: Path) -> ObservationTable:
    z = np.load(path)
    return ObservationTable(float(z["x_obs"]), float(z["dt"]), float(z["r_min"]), float(z["dr"]), z["K"],
                            json.loads(str(z["info"])), z["kink_r"] if "kink_r" in z else None,
                            z["kink_J"] if "kink_J" in z else None)


def observation_table(track: Track, x_obs, dt, tol=1e-3, memory_s=0.25, cache=True, speed=None, track3d=None,
                      load="force", response="w", n_per_bay: int = 32) -> ObservationTable:
    """Cached :func:`compute_observation`; a table of the same place in the bay is reused (shifted)."""
    key = observation_key(track, x_obs, dt, tol, memory_s, speed, track3d, load, response, n_per_bay)
    t = _from_cache(f"obs-{key}.npz", _cache_dirs(cache),
                    lambda: compute_observation(track, x_obs, dt, tol, memory_s, n_per_bay=n_per_bay, speed=speed,
                                                track3d=track3d, load=load, response=response), _save_obs, _load_obs)
    t.x_obs = float(x_obs)   # the kernels depend on the relative position only (periodic track)
    return t
