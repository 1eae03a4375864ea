"""Moving Green's functions of the periodic track and the convolution engine of the rail FMU.

Wheels move together at speed V: s_i(t) = s_i0 + V t. Time is discretised with a step
δt = δx/V where δx = d/M (M an integer): in one step every wheel moves one lattice spacing, and
after M steps it has crossed one bay, so a wheel's position in the bay repeats exactly.

Kernel. A unit force on wheel j held constant over step k (load position ξ at the start of the
step, fixed during it) displaces the rail under wheel i at the end of step k + m by::

    h_ij[m](ξ) = S(x, t'_{m+1}) − S(x, t'_m),   t'_m = m δt,   x = ξ + (s_i0 − s_j0) + (m + 1) δx

with S(x, t') = (1/π) Re ∫_0^∞ H(x, ξ; ω) (e^{iωt'} − 1)/(iω) dω the step response at the fixed
point x (H: periodic-track receptance, causal damping required). Hence
h[m] = (1/π) Re ∫ H(x_m, ξ; ω) Z(ω) e^{iωmδt} dω with Z = (e^{iωδt} − 1)/(iω). With the Floquet
form H = Σ_r G_r(x_loc) λ_r^n c_r(ξ) on the lattice the ω-sum is a matrix product (fast).

The integral is a midpoint sum on ω_k = (k + ½)Δω up to the Nyquist frequency of δt; Δf is
chosen so that the (anti-)periodic time aliasing 1/Δf is three memory lengths. The memory is
truncated where the kernel has decayed below ``tol`` of its peak; pairs whose kernel stays below
``tol`` of the self-kernel are pruned. Both are reported (``info``). Kernels are tabulated at
``n_xi`` load positions per bay and interpolated (periodic cubic spline) to every lattice
position.

Convolution engine. A ring buffer holds the future displacement under every wheel due to the
forces already applied; applying the forces of one step adds their kernels (a table row per pair)
to it. The response at the end of the step is exact for piecewise-constant forces, up to the
stated truncation and pruning. Its state (buffer, step count) can be saved and restored exactly.
"""
from __future__ import annotations

import bisect
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _jit
from . import _validate as v
from .field import expm_fast, shear_wave_constants, shear_waves as _shear_waves
from .params import Track
from .periodic import PeriodicTrack

CACHE_VERSION = 7      # 4-6: kernels with the shear-wave tail and refined at the support, observation kernels with their kinks; 7: the wheel kernels to 10 kHz (issue 16)
OBSERVATION_VERSION = 3   # the observation tables' (raise it when compute_observation's result changes): 3, blended into the shear waves


def cache_dir() -> Path:
    """Directory of cached Green's function tables (env CURVEDRAIL_CACHE, else ~/.cache/curvedrail)."""
    return Path(os.environ.get("CURVEDRAIL_CACHE", Path.home() / ".cache" / "curvedrail"))


#: Default of compute_greens' support_window_s (s): kernels at every lattice position within this
#: travel time of the support (48 positions each side at the metro case's 1e-4 s; docs/verification.md)
SUPPORT_WINDOW_S = 0.0048


def lattice(spacing: float, speed: float, dt_target: float) -> tuple[int, float, float]:
    """(M, δx, δt): M = round(d/(V δt_target)) ≥ 1 steps per bay, δx = d/M, δt = δx/V."""
    M = max(1, int(round(spacing / (speed * dt_target))))
    dx = spacing / M
    return M, dx, dx / speed


@dataclass
class GreensTable:
    """Tabulated kernels: ``K[c, q, m]`` for pair class c, source lattice position q (0..M-1) and
    lag m (m/N); ``pair_class[i, j]`` the class of receiver i, source j (−1: pruned)."""

    M: int
    dx: float
    dt: float
    speed: float
    wheel_positions: np.ndarray
    K: np.ndarray
    pair_class: np.ndarray
    source_offset: np.ndarray      # lattice index of each wheel at t = 0 (ℓ_j)
    info: dict = field(default_factory=dict)

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_positions)

    @property
    def memory(self) -> int:
        return self.K.shape[-1]


def _row_vectors(pt: PeriodicTrack, M: int, dx: float, phi: float, which: str, weights=None):
    """Rows c·e^{A~ x} V at x_loc = j δx + φ, j = 0..M-1: shape (nf, M, h). ``weights``: the
    unscaled state components c to combine, by name (a dict) or as the row itself (an array of
    the layout's length; default: w alone).

    Blocked: E(b δx) V for b < B by marching, then r_{kB} = e_wᵀ E(kB δx + φ) by marching in
    steps of B δx, so that only O(√M) batched products are needed. No chaining beyond one bay.
    """
    lay = pt.layout
    n = lay.n
    nf = len(pt.omega)
    B = max(1, int(math.isqrt(M)))
    V = pt.V_R if which == "R" else pt.V_L
    E_dx = expm_fast(pt.A * dx)
    EV = np.empty((nf, B, n, V.shape[-1]), dtype=complex)   # E(b δx) V
    cur = V
    for b in range(B):
        EV[:, b] = cur
        cur = E_dx @ cur
    E_B = expm_fast(pt.A * (B * dx))
    r = np.zeros((nf, 1, n), dtype=complex)
    c = np.zeros(n)
    if weights is None:
        c[lay.w] = 1.0
    elif isinstance(weights, np.ndarray):
        c[:] = weights
    else:
        for name, value in weights.items():
            c[getattr(lay, name)] = value
    r[:, 0, :] = c * pt.D
    if phi > 0.0:
        r = r @ expm_fast(pt.A * phi)
    out = np.empty((nf, M, V.shape[-1]), dtype=complex)
    for k in range(0, M, B):
        nb = min(B, M - k)
        out[:, k:k + nb] = np.einsum("fi,fbir->fbr", r[:, 0], EV[:, :nb])
        r = r @ E_B
    return out


def _safe_power(lam: np.ndarray, n: np.ndarray) -> np.ndarray:
    """λ**n, with 0 where |λ|**n underflows (n integer array broadcasting against λ)."""
    logmag = n * np.log(np.abs(lam))
    tiny = logmag < -690.0
    return np.where(tiny, 0.0, lam ** np.where(tiny, 0, n))


#: Highest default upper frequency (Hz) of the wheel kernels' quadrature (default_f_max): where
#: the periodic-track solution is still trusted (it loses accuracy above about 12 kHz).
WHEEL_F_MAX_HZ = 10_000.0


def default_f_max(track: Track, dt: float, response: str = "contact") -> float:
    """The wheel kernels' default quadrature limit (Hz) for the step dt (s): where the closed-form
    shear-wave tail applies (:func:`shear_tail_applies`, δt <= 2e-4 s on the metro track), twice
    the Nyquist frequency, at most WHEEL_F_MAX_HZ, at least the Nyquist frequency (10 kHz at 1e-4 s
    and 5e-5 s); else, and for the roll kernels, the Nyquist frequency. Ended at the Nyquist
    frequency, where the tail took over, the smooth-rail contact force's 125 Hz octave at 1e-4 s
    came out 20 % low against 5e-5 s and against the same 1e-4 s kernels integrated to 10 kHz
    (docs/verification.md): the tail's approximate damping, not the step."""
    nyquist = 0.5 / dt
    if response != "contact" or not shear_tail_applies(track, nyquist, dt):
        return nyquist
    return max(nyquist, min(2.0 * nyquist, WHEEL_F_MAX_HZ))


def compute_greens(track: Track, speed: float, wheel_positions, dt_target: float, tol: float = 1e-4,
                   memory_s: float = 0.25, n_xi: int = 16, f_max: float | None = None,
                   chunk: int = 256, offsets=None, response: str = "contact", shear_tail: bool = True,
                   support_window_s: float = SUPPORT_WINDOW_S, track3d=None, kinds=None) -> GreensTable:
    """Moving Green's function table for wheels at ``wheel_positions`` (m, at t = 0) moving at
    ``speed`` (m/s) with time step close to ``dt_target`` (s). See the module docstring.

    Eccentric contact: ``offsets`` y_i (m, lateral offset of wheel i's contact point from the
    shear centre, positive towards the centre of curvature). A downward force F at y is an upward
    force −F and a torque −y F on the rail; the contact point moves down by u − y φ. Hence, per
    unit downward force: ``response='contact'`` tabulates the contact-point displacement (down)
    H_wF + y_j H_wT + y_i (H_φF + y_j H_φT), ``response='phi'`` the twist −(H_φF + y_j H_φT) at
    the shear centre (rad/N). Without offsets 'contact' is the vertical displacement.

    ``support_window_s`` (s): besides the ``n_xi`` equally spaced load positions, the kernels are
    tabulated at every lattice position within V·support_window_s of the support (the loads cross
    it within that time of a lattice point at the support): the kernels have kinks in ξ where the
    load, and where the receiver, crosses a support, and for the lags that carry the dynamic
    contact force (the first few ms) both sit near it. The periodic spline through the uniform
    positions alone rounds them off (docs/kinks.md; the smooth-rail contact force's octaves above
    250 Hz converge with it, docs/verification.md). 0: the uniform positions only.

    ``shear_tail``: the kernels' part above the quadrature's upper frequency added from the rail's
    high-frequency receptance (:func:`_wheel_shear_tail`; response 'contact' only, the vertical
    force's own part), where that form holds (:func:`shear_tail_applies`). Without it the
    quadrature leaves out a first-order error in δt (−0.17 % of the static deflection under a
    wheel at δt = 1e-4 s on the metro track, −0.08 % with it; see docs/kinks.md).

    Both planes (issue 18): with ``track3d`` (a lateral.Track3D whose ``track`` is ``track``) the
    kernels come from the rail in both planes (periodic3d), and ``kinds`` gives each entry of
    wheel_positions a channel: 'vertical' (as above: a downward force at the offset y in, the
    contact point's downward displacement out) or 'lateral' (an outward force at the top of the
    head in, the head's outward displacement out). A wheel with both is two entries at the same
    position. Memory truncation and pruning are relative to √(S_i S_j), S the largest self-kernel
    sum of the receiver's and of the source's kind. The shear-wave tail is added to the
    vertical–vertical kernels only: the lateral beam's second branch cuts on at
    √(k_y G A/(ρ I_lat))/2π = 13.9 kHz for CHN60, above the quadrature. With ``response`` 'phi'
    only the vertical channels receive (the twist at a wheel is one number; the lateral channel
    would repeat it).
    """
    if response not in ("contact", "phi"):
        raise v.ParameterError(f"response = {response!r} is invalid: must be 'contact' or 'phi'")
    V = v.positive("speed_m_per_s", speed)
    dt_target = v.positive("dt_s", dt_target)
    tol = v.in_range("tol", tol, 0.0, 0.1, lo_open=True)
    memory_s = v.positive("memory_s", memory_s)
    s0 = v.finite_array("wheel_positions_m", wheel_positions)
    y = np.zeros(len(s0)) if offsets is None else v.finite_array("wheel_offsets_m", offsets)
    if len(y) != len(s0):
        raise v.ParameterError(f"wheel_offsets_m has {len(y)} values: must have one per wheel ({len(s0)})")
    kinds = ["vertical"] * len(s0) if kinds is None else [str(k) for k in kinds]
    if len(kinds) != len(s0) or not set(kinds) <= {"vertical", "lateral"}:
        raise v.ParameterError(f"kinds = {kinds!r} is invalid: must be 'vertical' or 'lateral', one per wheel ({len(s0)})")
    if track3d is None and "lateral" in kinds:
        raise v.ParameterError("kinds: a 'lateral' channel needs the rail in both planes (track3d)")
    if track3d is not None:
        if track3d.track != track:
            raise v.ParameterError("track3d.track is invalid: must be the track given")

    if not track.support.causal:
        raise v.ParameterError("track.support = non-causal (hysteretic) element is invalid for time-domain "
                               "Green's functions: use a Kelvin or Zener pad")
    d = track.spacing
    M, dx, dt = lattice(d, V, dt_target)
    n_mem = int(math.ceil(memory_s / dt))
    df = 1.0 / (3.0 * n_mem * dt)
    fN = default_f_max(track, dt, response) if f_max is None else float(f_max)
    nw = int(math.ceil(fN / df))
    f = (np.arange(nw) + 0.5) * df
    # lattice decomposition of the wheel positions
    ell = np.floor(s0 / dx + 1e-9).astype(np.int64)
    phi = np.clip(s0 - ell * dx, 0.0, None)
    phi[phi < 1e-12 * dx] = 0.0
    # pair classes (Δℓ, φ_j, φ_i); candidate pairs within a distance bound
    L_cut = _prune_length(track if track3d is None else track3d, tol) + V * memory_s
    nwh = len(s0)
    keys, pair_class = {}, -np.ones((nwh, nwh), dtype=int)
    for i in range(nwh):
        for j in range(nwh):
            if response == "phi" and kinds[i] == "lateral":
                continue                  # a twist receiver repeats the vertical channel's at the same wheel
            if abs(s0[i] - s0[j]) <= L_cut or (s0[i] < s0[j] and s0[j] - s0[i] <= L_cut + V * memory_s):
                key = (int(ell[i] - ell[j]), round(float(phi[j]), 12), round(float(phi[i]), 12),
                       round(float(y[j]), 12), round(float(y[i]), 12), kinds[j], kinds[i])
                pair_class[i, j] = keys.setdefault(key, len(keys))
    classes = list(keys)
    q_xi = np.unique(np.round(np.arange(n_xi) * M / n_xi).astype(int)) if n_xi < M else np.arange(M)
    w_sup = min(M // 2, int(math.ceil(v.nonnegative("support_window_s", support_window_s) / dt - 1e-9)))
    if len(q_xi) < M and w_sup > 0:      # the lattice positions next to the support (q = 0: the load at +δx/2)
        q_xi = np.unique(np.r_[q_xi, np.arange(-w_sup, w_sup + 1) % M])
    H = np.zeros((len(classes), len(q_xi), n_mem))
    m = np.arange(n_mem)
    # Geometry of every (class, source position): receiver lattice index g (relative to the start of
    # the load's cell), its cell n and local index j, and the wave branch (right of the load or not).
    # The load sits at the middle of its step (second-order in δt for a moving load).
    plan = []
    rows_keys = sorted({(ph_i, (y_i, k_i)) for (_, _, ph_i, _, y_i, _, k_i) in classes})
    lay, sec = _channel_layout(track, track3d)

    def weights(channel):
        y_i, k_i = channel
        return _channel_row(lay, sec, k_i, y_i, response)

    for c, (dl, ph_j, ph_i, y_j, y_i, k_j, k_i) in enumerate(classes):
        for p, q in enumerate(q_xi):
            xi = q * dx + ph_j + 0.5 * dx
            shift = int(xi // d)                       # the load may sit in the next cell
            xi -= shift * d
            g = q + dl + m + 1 - shift * M             # receiver index relative to the load's cell
            n_cell = np.floor_divide(g, M)
            x_rel = (dl + m + 1) * dx + ph_i - ph_j - 0.5 * dx
            right = x_rel >= 0.0
            plan.append((c, p, (y_j, k_j), (ph_i, (y_i, k_i)), xi, g - n_cell * M, n_cell, right))
    # The classes with a lateral channel end their quadrature at the Nyquist frequency: there is no
    # shear tail to meet for them (the vertical ones go on to default_f_max's twice Nyquist). Where
    # only vertical classes remain, only their rows are made.
    f_lat = 0.5 / dt if "lateral" in kinds else math.inf
    vertical_only = np.array([k_j == "vertical" and k_i == "vertical" for (*_, k_j, k_i) in classes], dtype=bool)
    n_lat = int(np.searchsorted(f, f_lat, side="right"))          # frequencies up to f_lat
    bounds = [(a, min(a + chunk, n_lat)) for a in range(0, n_lat, chunk)]
    if vertical_only.any():
        bounds += [(a, min(a + chunk, nw)) for a in range(n_lat, nw, chunk)]
    for start, stop in bounds:
        fc = f[start:stop]
        high = start >= n_lat                         # above f_lat: the vertical classes only
        pt = PeriodicTrack(track, fc) if track3d is None else _periodic3d(track3d, fc)
        w = pt.omega
        dw = 2.0 * np.pi * df
        Z = (np.exp(1j * w * dt) - 1.0) / (1j * w) * dw / np.pi
        amp_cache, pow_cache = {}, {}
        P = {}
        for rk in rows_keys:
            if high and rk[1][1] != "vertical":
                continue
            for which in "RL":
                G = _row_vectors(pt, M, dx, rk[0], which, weights(rk[1]))   # (nf, M, h)
                Pc = np.transpose(G * np.exp(1j * w[:, None, None] * (np.arange(M) * dt)[None, :, None]), (2, 1, 0))
                P[(rk, which)] = (np.ascontiguousarray(Pc.real), np.ascontiguousarray(Pc.imag))   # Re(P Y) only
        # Columns of the matrix product, grouped by (receiver lattice, branch).
        cols = {key: [] for key in P}
        where = {key: [] for key in P}
        for (c, p, y_j, rk, xi, jloc, n_cell, right) in plan:
            if high and not vertical_only[c]:
                continue
            if (xi, y_j) not in amp_cache:
                amp_cache[(xi, y_j)] = _channel_amplitudes(pt, sec, xi, *y_j)
            a_R, a_L = amp_cache[(xi, y_j)]
            q = q_xi[p]
            for which, sel, lam, amp in (("R", right, pt.lam_R, a_R), ("L", ~right, pt.lam_L, a_L)):
                if not sel.any():
                    continue
                for n in np.unique(n_cell[sel]):
                    msel = np.flatnonzero(sel & (n_cell == n))
                    # e^{iω m δt} = e^{iω j δt} e^{iω (g − j) δt} e^{−iω (g − m) δt}, g − m fixed per column
                    g_minus_m = (jloc[msel[0]] + n * M) - msel[0]
                    if (which, n) not in pow_cache:
                        pow_cache[(which, n)] = _safe_power(lam, np.int64(n))
                    col = pow_cache[(which, n)] * amp * (Z * np.exp(1j * w * (n * M - g_minus_m) * dt))[:, None]
                    cols[(rk, which)].append(col)                       # (nf, h)
                    where[(rk, which)].append((c, p, msel, jloc[msel]))
        for key, lst in cols.items():
            if not lst:
                continue
            Y = np.stack(lst, axis=-1)                                  # (nf, h, ncol)
            Yr, Yi = np.ascontiguousarray(Y.real), np.ascontiguousarray(Y.imag)
            Pr, Pi = P[key]
            out = np.zeros((M, Y.shape[-1]))
            for r in range(Y.shape[1]):
                out += Pr[r] @ Yr[:, r, :]
                out -= Pi[r] @ Yi[:, r, :]
            for k, (c, p, msel, jl) in enumerate(where[key]):
                H[c, p, msel] += out[jl, k]
    if response == "contact" and shear_tail and shear_tail_applies(track, nw * df, dt) and vertical_only.any():
        vv_classes = [c for c, keep in zip(classes, vertical_only) if keep]
        H[vertical_only] += _wheel_shear_tail(track.rail, vv_classes, dx, dt, n_mem, 2.0 * np.pi * nw * df)[:, None, :]
    # Signs: a vertical channel's load is computed as an upward force and its response as w up, a
    # lateral channel's both outward, the twist as it is. Per downward force, down: the same number
    # (K is "m of downward deflection per N of downward force"); so the kernel's sign is
    # (−1 for a vertical source) × (−1 for a vertical receiver's w, +1 for lateral or the twist).
    src = np.array([-1.0 if k_j == "vertical" else 1.0 for (*_, k_j, _) in classes])
    rec = np.array([-1.0 if (k_i == "vertical" and response != "phi") else 1.0 for (*_, k_i) in classes])
    H *= (src * rec)[:, None, None]
    info = {"M": M, "dx_m": dx, "dt_s": dt, "df_Hz": df, "f_max_Hz": float(f[-1] + 0.5 * df),
            "n_frequencies": nw, "n_xi": len(q_xi), "n_xi_uniform": int(min(n_xi, M)), "support_window_steps": w_sup,
            "tol": tol}
    if track3d is not None:
        info["kinds"], info["response"] = list(kinds), response
    # the twist is one output: its kernels relative to the largest; the two planes' own responses
    # each relative to its kind's
    K, pair_class, info = _truncate_and_prune(H, pair_class, tol, info, None if response == "phi" else
                                              [(k_j, k_i) for (*_, k_j, k_i) in classes])
    K = _interpolate_xi(K, q_xi, M)
    return GreensTable(M, dx, dt, V, s0, K, pair_class, ell, info)


def _periodic3d(track3d, f):
    from .periodic3d import PeriodicTrack3D

    return PeriodicTrack3D(track3d, f)


def _channel_layout(track: Track, track3d):
    """(state layout, lateral section or None) of the out-of-plane or the 3D model."""
    if track3d is None:
        from .field import layout_for

        return layout_for(track.rail), None
    from .field3d import layout3d_for

    return layout3d_for(track.rail), track3d.section


def _channel_row(lay, sec, kind: str, y: float, response: str = "contact") -> np.ndarray:
    """The unscaled response row of a channel: vertical w + y φ (up), lateral v + z_h φ (the head,
    outward); with response 'phi' the twist φ for either."""
    c = np.zeros(lay.n)
    if response == "phi":
        c[lay.phi] = 1.0
    elif kind == "lateral":
        from .field3d import response_row

        return response_row(lay, sec, "lateral")
    else:
        c[lay.w], c[lay.phi] = 1.0, y
    return c


def _channel_amplitudes(pt, sec, xi: float, y: float, kind: str):
    """Wave amplitudes (a, b), each (nf, h), of a channel's unit load at ξ: vertical, an upward
    force with the torque y (the downward force at offset y, negated); lateral, outward at the head."""
    lay = pt.layout
    if kind == "lateral":
        from .field3d import load_jump3d

        dS = load_jump3d(lay, sec, "lateral")
    else:
        dS = np.zeros(lay.n, dtype=complex)
        dS[lay.Q], dS[lay.Mx] = -1.0, -y
    _, xl = pt._local(xi)
    c = np.linalg.solve(pt._E1(xl) @ pt._W, np.broadcast_to(dS / pt.D, (len(pt.omega), lay.n))[..., None])[..., 0]
    return c[:, :lay.half], c[:, lay.half:]


def _shear_wave_tail(rail, r, dt: float, n_mem: int, w_top: float, n_gauss: int = 16) -> np.ndarray:
    """The part of the kernels h[m](r) (m/N, shape (len(r), n_mem); r (m): distances from the
    source, one per row, or one per row and lag, shape (rows, n_mem)) above the quadrature's upper
    limit w_top (rad/s), from the high-frequency form of the rail's receptance: a point force
    sends shear waves both ways, H ≈ e^{−iω|r|/c*}/(iωZ), c* = c √(1 + iωτ), c = √(k_s G/ρ),
    Z = 2√(ρA k_s G A) (supports left out up there). For ωτ ≪ 1 the rail's damping τ is a Gaussian
    e^{−ω²σ²/2}, σ² = τ|r|/c, i.e. τ t at the wave front r = c t; taken as σ_m² = τ mδt (smooth in r:
    the front of lag m is where it matters), so that with T_m = mδt − |r|/c

        h_top[m](r) = −(1/(πZ)) [F_σ(T_{m+1}) − F_σ(T_m)],  σ = σ_{m+1}, σ_m,  F_σ(T) = ∫_{w_top}^∞ cos(ωT) e^{−ω²σ²/2}/ω² dω
                    = E_ξ F_0(T + σξ) (ξ standard normal; Gauss–Hermite, ``n_gauss`` nodes),
        F_0(T) = cos(w_top T)/w_top − |T| (π/2 − Si(w_top |T|)).

    This is what a quadrature up to the Nyquist frequency leaves out, and near the load it is not
    small: the shear kink (the jump 1/(k_s G A) of the slope of the deflection under a point load,
    at every frequency) is a response that does not decay with frequency, of which the quadrature
    keeps half (see docs/kinks.md). The damping rounds the shear wave fronts (r = c mδt); its
    amplitude factor 1/(1 + iωτ) is taken as the scale 1 − (2/π) arctan(w_top τ), exact for the
    static kink. Lags ≥ 1 are lumped into lag 1 (their sum, the tail's quasi-static part and the
    rest of the kink, kept): the fronts of this idealised non-dispersive shear wave are sharper than
    the rail's above 5 kHz, and with them the observation point's 1/3-octave levels from 200 Hz to
    2.5 kHz came out 0.2–1.6 dB above the exact moving-load solution, without them within 0.5 dB
    up to 2 kHz (docs/kinks.md).
    Used only where the quadrature reaches the shear-wave range (:func:`shear_tail_applies`)."""
    import scipy.special

    c, Z = shear_wave_constants(rail)
    r = np.abs(np.asarray(r, dtype=float))
    r = np.broadcast_to(r[:, None], (len(r), n_mem)) if r.ndim == 1 else r        # (rows, lags)
    t = np.arange(n_mem + 1) * dt
    sigma = np.sqrt(rail.damping_time * t)
    xi, wt = np.polynomial.hermite_e.hermegauss(n_gauss)
    wt = wt / wt.sum()
    out = np.zeros(r.shape)
    for lo, sign in ((0, 1.0), (1, -1.0)):        # −[F(T_{m+1}) − F(T_m)]
        T = t[None, lo:lo + n_mem] - r / c
        for x, g in zip(xi, wt):
            Ts = np.abs(T + sigma[None, lo:lo + n_mem] * x)
            out += (sign * g) * (np.cos(w_top * Ts) / w_top - Ts * (0.5 * np.pi - scipy.special.sici(w_top * Ts)[0]))
    # the rail's damping in the amplitude, 1/(k_s G* A) = 1/(k_s G A (1 + iωτ)): of the static kink
    # the part above w_top is 1/2 − arctan(w_top τ)/π instead of 1/2
    out *= (1.0 - 2.0 / np.pi * math.atan(w_top * rail.damping_time)) / (np.pi * Z)
    if n_mem > 2:                 # lags >= 1 lumped into lag 1 (see the docstring)
        out[:, 1] = out[:, 1:].sum(axis=1)
        out[:, 2:] = 0.0
    return out


#: The blend band (multiples of the quadrature's upper frequency f_top, the Nyquist frequency by
#: default) over which the rail's receptance goes over into the shear waves' form
#: (_blend_into_shear_waves): 9-12 kHz at the metro case's 1e-4 s, where the periodic-track
#: solution still holds (it loses accuracy above about 12 kHz).
BLEND_FROM, BLEND_TO = 1.8, 2.4


def _blend_into_shear_waves(rail, H: np.ndarray, w: np.ndarray, r: np.ndarray, w_a: float, w_b: float):
    """The receptance H (nf, nr) at ω = w (rad/s) and distances r (m) from the source, blended over
    [w_a, w_b] into the free rail's shear waves, which :func:`_shear_wave_lags` continues above
    w_b: σ H + (1 − σ) H_s, σ a raised cosine from 1 at w_a to 0 at w_b, H_s = :func:`_shear_waves`
    (H itself below the blend). Why: a quadrature of H that stops where a tail of another form
    starts leaves the jump between the two in the kernels as a ripple in r of wavelength c/f at
    that frequency, which a wheel passing the observation point reads at V f/c. With the former
    closed-form tail (_shear_wave_tail, its damping approximate) at 5 kHz that was 35 Hz at
    50 km/h, +1.3 dB in the 40 Hz band (docs/kinks.md)."""
    if w.max() <= w_a:
        return H
    sig = np.where(w <= w_a, 1.0, 0.5 * (1.0 + np.cos(np.pi * np.clip((w - w_a) / (w_b - w_a), 0.0, 1.0))))[:, None]
    return sig * H + (1.0 - sig) * _shear_waves(rail, w, r)


#: Upper limit (Hz) and points of the log-spaced quadrature of _shear_wave_lags.
SHEAR_F_MAX_HZ = 2e7
SHEAR_POINTS = 40_000
#: Lags of the shear waves' part kept apart (the rest summed into the last), and the upper limit
#: (Hz) and spacing (Hz) of their uniform quadrature; above it lag 0 and the rest in lag 1. In 12
#: lags of 1e-4 s the front travels c 12 δt = 2.4 m, by which the waves above 12 kHz have decayed
#: to 2e-5 (e^{−ω²τ r/(2c)}): what is summed into the last lag is nearly nothing.
SHEAR_LAGS = 12
SHEAR_LAG_F_HZ = 2e5
SHEAR_LAG_DF_HZ = 50.0


def _shear_wave_lags(rail, r: np.ndarray, dt: float, w_b: float, chunk: int = 2000,
                     lag0_only: bool = False) -> np.ndarray:
    """The shear waves' part of the kernels above w_b (rad/s), (len(r), SHEAR_LAGS + 1), or its
    lag 0 alone (len(r),) with ``lag0_only``: lags
    m < SHEAR_LAGS, (1/π) Re ∫ H_s Z e^{iωmδt} dω, and the later lags' sum in the last column,
    (1/π) Re ∫ H_s (−1/(iω) − Σ_{m<SHEAR_LAGS} Z e^{iωmδt}) dω (the sum of Z e^{iωmδt} over the
    later lags, its e^{iωMδt} part left out: the step response's change after the memory, zero
    for the shear waves' fronts that have passed), Z = (e^{iωδt} − 1)/(iω), H_s =
    :func:`_shear_waves`. Up to SHEAR_LAG_F_HZ on a uniform grid, above it by the trapezoid rule
    in ln ω up to SHEAR_F_MAX_HZ with lag 0 apart and the rest summed (the rail's damping makes
    the waves at |r| > c/(ω √(ωτ)) vanish, so the grid need not resolve them). The static shear
    kink's share above the limit is left out: 1e-3 of 1/(k_s G A) for the metro rail."""
    nl = SHEAR_LAGS
    out = np.zeros((len(r), 1 if lag0_only else nl + 1))
    w1 = max(w_b, 2.0 * np.pi * SHEAR_LAG_F_HZ) if nl > 1 else w_b
    if w1 > w_b:
        dw = 2.0 * np.pi * SHEAR_LAG_DF_HZ
        w = w_b + (np.arange(int(math.ceil((w1 - w_b) / dw))) + 0.5) * dw
        w1 = w_b + len(w) * dw
        for k in range(0, len(w), chunk):
            ww = w[k:k + chunk]
            Z = (np.exp(1j * ww * dt) - 1.0) / (1j * ww) * dw / np.pi
            Hs = _shear_waves(rail, ww, r)
            if lag0_only:
                out[:, 0] += np.real(Hs.T @ Z)
                continue
            E = Z[:, None] * np.exp(1j * np.outer(ww, np.arange(nl) * dt))          # (nf, nl)
            out[:, :nl] += np.real(Hs.T @ E)
            out[:, nl] += np.real(Hs.T @ (-dw / np.pi / (1j * ww) - E.sum(axis=1)))
    w = np.geomspace(w1, 2.0 * np.pi * SHEAR_F_MAX_HZ, SHEAR_POINTS)
    wt = np.full(len(w), math.log(w[1] / w[0])) * w / np.pi           # trapezoid in ln ω, dω = ω d ln ω
    wt[[0, -1]] *= 0.5
    for k in range(0, len(w), chunk):
        ww, g = w[k:k + chunk], wt[k:k + chunk]
        Z = (np.exp(1j * ww * dt) - 1.0) / (1j * ww)
        Hs = _shear_waves(rail, ww, r)                              # (nf, nr)
        out[:, 0] += np.real(Hs.T @ (Z * g))
        if not lag0_only:
            out[:, 1] += np.real(Hs.T @ ((-1.0 / (1j * ww) - Z) * g))   # damped within a step's travel: lag 1
    return out[:, 0] if lag0_only else out


def shear_tail_applies(track: Track, f_top: float, dt: float | None = None) -> bool:
    """Whether :func:`_shear_wave_tail` (a free rail's shear waves) holds above the quadrature's
    upper frequency f_top (Hz): f_top and the step's Nyquist frequency 1/(2δt) ≥ f_s/2,
    f_s = √(k_s G A/(ρ I))/(2π) the cut-on of the rail's second wave branch (4.9 kHz for CHN60:
    δt ≤ 2e-4 s; below, the receptance above f_top is bending's, not yet the shear waves', and a
    step longer than the tail's fast part lumps it too coarsely), and the supports softer there than the rail's shear
    impedance, |k_v(ω_top)|/ω_top < Z (0.21 Z for the metro pads; stiffer supports reflect the
    waves within a bay, and the free-rail form does not hold). Otherwise the tail is left out."""
    rail = track.rail
    f_s = math.sqrt(rail.shear_coef * rail.G * rail.A / (rail.rho * rail.I)) / (2.0 * math.pi)
    w = 2.0 * math.pi * f_top
    Z = shear_wave_constants(rail)[1]
    k_v = complex(np.atleast_1d(track.support.vertical_stiffness(np.array([w])))[0])
    return f_top >= 0.5 * f_s and (dt is None or 0.5 / dt >= 0.5 * f_s) and abs(k_v) / w < Z


def _wheel_shear_tail(rail, classes, dx: float, dt: float, n_mem: int, w_top: float) -> np.ndarray:
    """:func:`_shear_wave_tail` of every pair class (rows) of :func:`compute_greens`: the receiver at
    the end of step k + m, the load at the middle of step k, at x = (Δℓ + m + 1) δx + φ_i − φ_j − δx/2
    from it. Lag 0 with the load where it is at the end of the step, δx/2 further: the lag-0 kernel
    is the near field the shear waves have spread over within the step, a tent (δt − |x|/c)/Z about
    the load (Z, c of :func:`_shear_wave_tail`) whose top follows the load; that tent is moved by δx/2."""
    m = np.arange(n_mem)
    x = np.array([(dl + m + 1) * dx + ph_i - ph_j - 0.5 * dx for (dl, ph_j, ph_i, *_) in classes]).reshape(-1, n_mem)
    out = _shear_wave_tail(rail, x, dt, n_mem, w_top)
    c, Z = shear_wave_constants(rail)

    def tent(r):
        return np.maximum(dt - np.abs(r) / c, 0.0) / Z
    out[:, 0] += tent(x[:, 0] - 0.5 * dx) - tent(x[:, 0])
    return out


def _prune_length(track, tol: float) -> float:
    """Distance beyond which the static transfer receptance is below tol × the point receptance
    (a lateral.Track3D: the longer of the vertical and the lateral one)."""
    from .lateral import Track3D

    if isinstance(track, Track3D):
        pt, d, pairs = _periodic3d(track, [0.5]), track.track.spacing, (("force", "w"), ("lateral", "lateral"))
    else:
        pt, d, pairs = PeriodicTrack(track, [0.5]), track.spacing, (("force", "w"),)
    n = np.arange(0, 801)
    out = 0.0
    for load, resp in pairs:
        Hs = np.abs(pt.receptance(n * d, 0.0, load, resp)[0])
        below = np.flatnonzero(Hs < tol * Hs[0])
        out = max(out, float((n[below[0]] if below.size else n[-1]) * d))
    return out


def _truncate_and_prune(H, pair_class, tol, info, kinds=None):
    """Memory truncation and pruning by the quasi-static deflection the kernels add up to.

    Memory: the smallest N with |Σ_{m≥N} h[m]| ≤ tol · |Σ_m h[m]| for every kernel (the error of a
    constant force). Pruning: a class whose |Σ h| is below tol times the largest (the self-kernel)
    is dropped. Reported as well: the largest |h| beyond the memory relative to the peak (the
    slowly decaying ringing near the pinned–pinned frequency of a point-supported rail).
    ``kinds`` ((source, receiver) kind per class): each class relative to √(S_j S_i), S the largest
    sum of a self-kernel (same kinds) of that kind (compute_greens' two planes).
    """
    total = np.abs(H.sum(axis=-1))                             # (classes, n_xi)
    ref = total.max()
    scale = np.full(len(total), ref)
    if kinds is not None and len({k for pair in kinds for k in pair}) > 1:
        S = {k: max(t for t, (kj, ki) in zip(total.max(axis=1), kinds) if kj == ki == k) for k in {kk for pair in kinds for kk in pair}}
        scale = np.array([math.sqrt(S[kj] * S[ki]) for kj, ki in kinds])
    keep = total.max(axis=1) >= tol * scale
    newidx = -np.ones(len(keep), dtype=int)
    newidx[keep] = np.arange(keep.sum())
    pair_class = np.where(pair_class >= 0, newidx[np.maximum(pair_class, 0)], -1)
    dropped = (total.max(axis=1) / scale * ref)[~keep]
    H, total, scale = H[keep], total[keep], scale[keep]
    tail = np.abs(np.cumsum(H[..., ::-1], axis=-1)[..., ::-1])  # |Σ_{m' ≥ m} h|
    ok = np.all(tail <= tol * scale[:, None, None], axis=(0, 1))
    # first N from which the criterion holds for all later N too
    bad = np.flatnonzero(~ok)
    n_keep = int(bad[-1] + 1) if bad.size else 1
    n_keep = min(max(n_keep, 1), H.shape[-1])
    peak = np.abs(H).max()
    info.update({
        "memory_steps": n_keep,
        "memory_s": n_keep * info["dt_s"],
        "memory_tail_rel": float((tail[..., n_keep] / scale[:, None]).max()) if n_keep < H.shape[-1] else float("nan"),
        "memory_capped": n_keep >= H.shape[-1],
        "ringing_beyond_memory_rel": float(np.abs(H[..., n_keep:]).max() / peak) if n_keep < H.shape[-1] else 0.0,
        "pairs_kept": int((pair_class >= 0).sum()),
        "classes_kept": int(keep.sum()),
        "pruned_sum_rel": float(dropped.max() / ref) if dropped.size else 0.0,
        "kernel_sum_m_per_N": float(ref),
    })
    return H[..., :n_keep], pair_class, info


def _interpolate_xi(K, q_xi, M):
    """Periodic cubic spline in the source position, from the tabulated q_xi to all q = 0..M-1."""
    if len(q_xi) == M:
        return K
    import scipy.interpolate     # here: an FMU that loads its tables from a cache never needs it

    qq = np.concatenate([q_xi, [M]])
    y = np.concatenate([K, K[:, :1]], axis=1)
    spl = scipy.interpolate.CubicSpline(qq, y, axis=1, bc_type="periodic")
    return spl(np.arange(M))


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


def _matrix_pencil(y: np.ndarray, n_poles: int) -> np.ndarray:
    """Poles z shared by the signals y[s, m] ≈ Σ_p a_sp z_p^m (Hua & Sarkar's matrix pencil, the
    Hankel matrices of the signals stacked); the decaying ones (|z| < 1)."""
    y = np.atleast_2d(y)
    L = y.shape[1] // 2
    Y = np.concatenate([np.lib.stride_tricks.sliding_window_view(row, L + 1) for row in y])
    _, _, Vh = np.linalg.svd(Y, full_matrices=False)
    Vp = Vh[:n_poles].conj().T
    z = np.linalg.eigvals(np.linalg.pinv(Vp[:-1]) @ Vp[1:])
    return z[np.abs(z) < 1.0]


def _fit_tails(K: np.ndarray, m1: int, n_poles: int, n_signals: int = 8, groups=None):
    """Shared poles z and coefficients α (rows of K flattened, P) of K[..., m1:] ≈ Re Σ α z^(m − m1).

    Poles from ``n_signals`` kernels spread over the strongest quarter of the tails (each scaled to
    unit peak; poles that decay by more than 1e-6 over the first m1 lags are left out, since the
    engine extends the exponentials back to lag 0), α by least squares per kernel. ``groups`` (a
    label per row): the signals shared out among the groups, each's from its own strongest
    quarter (kernels of different kinds and sizes, compute_greens' two planes). Returns z, α
    and the fitted tails."""
    mem = K.shape[-1]
    tail = K[..., m1:].reshape(-1, mem - m1)
    strength = np.abs(tail).sum(axis=-1)
    if groups is None:
        order = np.argsort(strength)[::-1]
        pick = order[:: max(1, len(order) // (4 * n_signals))][:n_signals]
    else:
        labels = list(dict.fromkeys(groups))
        per = max(1, n_signals // len(labels))
        pick = []
        for g in labels:
            idx = np.flatnonzero(np.asarray(groups) == g)
            order = idx[np.argsort(strength[idx])[::-1]]
            pick += list(order[:: max(1, len(order) // (4 * per))][:per])
        pick = np.array(pick)
    rep = tail[pick] / np.abs(tail[pick]).max(axis=1, keepdims=True)
    z = _matrix_pencil(rep, n_poles)
    z = z[np.abs(z) ** m1 >= 1e-6]      # extended back to lag 0 (β = α z^−m1): no fast poles
    Phi = z[None, :] ** np.arange(mem - m1)[:, None]
    basis = np.concatenate([Phi.real, Phi.imag], axis=1)
    coef, *_ = np.linalg.lstsq(basis, tail.T, rcond=None)
    P = len(z)
    return z, (coef[:P] - 1j * coef[P:]).T, tail, (basis @ coef).T


def exp_tail_tables(K: np.ndarray, dt: float, fine_s=(0.008, 0.02, 0.05), n_poles: int = 16,
                    max_fit_error: float = 2e-3, groups=None, group_errors: bool = True):
    """Kernels K[..., m] (m < mem) as an exact first part and damped exponentials (see
    :class:`ExpTailConvolution`). Returns ``fine`` (exact lags), poles z (P), the rows of
    [r (fine) | β (2P reals) | −β z^mem (2P reals)] per kernel (flattened leading axes, plus a zero
    row at the end) and the fit report. ``fine`` = mem and P = 0 (the plain convolution) if no
    candidate of ``fine_s`` (s) fits within ``max_fit_error`` of the peak kernel. ``groups`` (a
    label per class, K's first axis, "source>receiver" kinds): kernels of different kinds
    (compute_greens' two planes), each group's error relative to √(P_j P_i), P the peak of the
    self-kernels of its source's and of its receiver's kind (the truncation's scale), and the
    poles drawn from every group; with ``group_errors`` False the poles so, the error relative to
    the peak kernel."""
    mem = K.shape[-1]
    rows = K.reshape(-1, mem)
    row_groups = None if groups is None else np.repeat(np.asarray(groups, dtype=object), rows.shape[0] // K.shape[0])
    fit = {"used": False}
    fine, z, beta = mem, np.zeros(0, dtype=complex), np.zeros((len(rows), 0), dtype=complex)
    for f_s in np.atleast_1d(fine_s):          # the shortest exact part whose tail fits
        m1 = max(8, int(round(f_s / dt)))
        if mem < m1 + 4 * n_poles:
            break
        # a third as many signals as poles (the matrix pencil's rank), at least 8 (the one-kind default)
        z_, alpha, tail, fitted = _fit_tails(rows, m1, n_poles, n_signals=max(8, n_poles // 3), groups=row_groups)
        beta_ = alpha * z_ ** (-m1)
        if row_groups is None or not group_errors:
            err = float(np.abs(fitted - tail).max() / np.abs(K).max())
            err_sum = float(np.abs((fitted - tail).sum(-1)).max() / np.abs(K.sum(-1)).max())
        else:                            # per group, relative to √(peak_jj peak_ii) of its kinds
            peak = {g: np.abs(rows[row_groups == g]).max() for g in set(row_groups)}
            psum = {g: np.abs(rows[row_groups == g].sum(-1)).max() for g in set(row_groups)}
            err = err_sum = 0.0
            for g in set(row_groups):
                sel = row_groups == g
                kj, ki = g.split(">")
                ref = math.sqrt(peak[f"{kj}>{kj}"] * peak[f"{ki}>{ki}"])
                ref_sum = math.sqrt(psum[f"{kj}>{kj}"] * psum[f"{ki}>{ki}"])
                err = max(err, float(np.abs(fitted[sel] - tail[sel]).max() / ref))
                err_sum = max(err_sum, float(np.abs((fitted[sel] - tail[sel]).sum(-1)).max() / ref_sum))
        growth = float(np.abs(beta_).max() / np.abs(K).max())      # cancellation in the residual
        fit = {"used": err <= max_fit_error and growth < 1e6, "fine_steps": m1, "poles": int(len(z_)),
               "max_error_rel": err, "sum_error_rel": err_sum}
        if fit["used"]:
            fine, z, beta = m1, z_, beta_
            break
    P = len(z)
    resid = rows[:, :fine] - (beta[:, None, :] * z[None, None, :] ** np.arange(fine)[None, :, None]).real.sum(-1)

    def interleaved(c):                          # complex (rows, P) -> reals (rows, 2P): re, im, re, ...
        return np.ascontiguousarray(c).view(float).reshape(len(rows), 2 * P)

    hot = np.concatenate([resid, interleaved(beta), interleaved(-beta * z ** mem)], axis=1)
    return fine, z, np.concatenate([hot, np.zeros((1, hot.shape[1]))]), fit


#: ExpTailConvolution's defaults: candidate exact parts (s), poles, largest fit error
TAIL_FIT = ((0.008, 0.02, 0.05), 16, 2e-3)
#: Poles for a table with both planes (compute_greens' kinds): four groups of kernels share them;
#: with 16 the vertical deflection under a wheel came out 2.4e-4 low, with 24 4.9e-5 (the plain
#: convolution 4.3e-5; metro track, 1e-4 s, tol 1e-4).
TAIL_POLES_TWO_PLANES = 24


def tail_cache_path(table_path, fine_s, n_poles: int, max_fit_error: float, tag: str = "") -> Path:
    """File of :func:`exp_tail_tables` for the table cached at ``table_path`` (beside it); ``tag``:
    a variant of the fit (the two planes')."""
    spec = json.dumps([[float(x) for x in np.atleast_1d(fine_s)], int(n_poles), float(max_fit_error)]
                      + ([tag] if tag else []))
    p = Path(table_path)
    return p.with_name(f"{p.stem}.tail-{hashlib.sha256(spec.encode()).hexdigest()[:12]}.npz")


def class_kinds(table: GreensTable):
    """The (source, receiver) kinds of every kept class of a table with two planes
    (compute_greens' ``kinds``), or None for a table of one kind."""
    kinds = table.info.get("kinds")
    if not kinds or len(set(kinds)) < 2:
        return None
    out = [None] * table.K.shape[0]
    for i, j in zip(*np.nonzero(table.pair_class >= 0)):
        out[table.pair_class[i, j]] = f"{kinds[j]}>{kinds[i]}"
    return out


def tail_file(table: GreensTable, fine_s=TAIL_FIT[0], n_poles: int = TAIL_FIT[1], max_fit_error: float = TAIL_FIT[2]):
    """The file that keeps :func:`exp_tail_tables` of the table (beside its cache file; a table
    with both planes has its own variant of the fit), or None for a table without a cache file."""
    src = table.info.get("cache")
    if not src:
        return None
    tag = "" if class_kinds(table) is None else "kinds-v2-groups"
    return tail_cache_path(src, fine_s, n_poles, max_fit_error, tag)


def exp_tail_tables_cached(table: GreensTable, fine_s=TAIL_FIT[0], n_poles: int = TAIL_FIT[1],
                           max_fit_error: float = TAIL_FIT[2]):
    """:func:`exp_tail_tables` of the table's kernels, kept beside the table's cache file (the
    fit takes a third of a second; loading it some milliseconds). Without a cache file, or if the
    folder is read-only, it is computed (and not saved)."""
    groups = class_kinds(table)
    path = tail_file(table, fine_s, n_poles, max_fit_error)
    if path is not None and path.exists():
        z = np.load(path)
        return int(z["fine"]), z["z"], z["hot"], json.loads(str(z["fit"]))
    out = exp_tail_tables(table.K, table.dt, fine_s, n_poles, max_fit_error, groups)
    if path is not None:
        tmp = path.with_name(path.stem + ".tmp.npz")
        try:
            np.savez(tmp, fine=out[0], z=out[1], hot=out[2], fit=json.dumps(out[3]))
            os.replace(tmp, path)
        except OSError:
            pass
    return out


class ExpTailConvolution(Convolution):
    """:class:`Convolution` with each kernel's tail represented by damped exponentials.

    The first ``fine`` lags are convolved exactly (8 ms by default, else 20 or 50 ms: the first of
    ``fine_s`` whose tail fit is within ``max_fit_error``); beyond, every kernel is fitted as
    h[m] ≈ Re Σ_p α_p(class, q) z_p^{m − fine} with poles z_p shared by all kernels (matrix pencil
    on a few strong tails, least squares for the α; ``_fit_tails``). The fit error is reported in
    ``fit`` (largest pointwise error over the peak kernel value, and of the kernel sums over the
    largest sum; per kind of kernel for a table with both planes, which gets
    TAIL_POLES_TWO_PLANES poles by default) and checked against :class:`Convolution` in tests/test_greens.py; if it exceeds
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

    #: step through the compiled kernel (curvedrail._jit_rail) when numba is there
    use_jit = True

    def step(self, F) -> np.ndarray:
        F = np.asarray(F, dtype=float)
        if self.use_jit and (jit := _jit.kernels("_jit_rail")) is not None:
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
        if (jit := _jit.kernels("_jit_rail")) is not None:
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
        if (jit := _jit.kernels("_jit_rail")) is not None:
            jit.gather(H, p, self.D, self.slot_src, self.slot_cls, self.offset, k, out)
            return out
        M = self.D.shape[1]
        rows = self.D[np.maximum(self.slot_cls, 0), (self.offset[self.slot_src] + k) % M]   # (r, S, mem)
        hist = H[self.slot_src, p:p + self.mem]
        return np.where(self.slot_cls >= 0, (rows * hist).sum(axis=2), 0.0).sum(axis=1)


def table_key(track: Track, speed, wheel_positions, dt_target, tol, memory_s, n_xi, f_max=None,
              offsets=None, response="contact", support_window_s=None, track3d=None, kinds=None) -> str:
    """Cache key: a hash of everything that determines the table."""
    spec = {"v": CACHE_VERSION, "track": repr(track), "speed": float(speed),
            "wheels": [round(float(x), 12) for x in np.atleast_1d(wheel_positions)],
            "dt": float(dt_target), "tol": float(tol), "memory_s": float(memory_s), "n_xi": int(n_xi),
            "f_max": None if f_max is None else float(f_max),
            "support_window_s": float(SUPPORT_WINDOW_S if support_window_s is None else support_window_s)}
    if offsets is not None and np.any(np.asarray(offsets) != 0.0) or response != "contact":
        spec["offsets"] = [round(float(x), 12) for x in np.atleast_1d(offsets if offsets is not None else 0.0)]
        spec["response"] = response
    if track3d is not None:       # v3d: the two planes' tables (2: the twist received by the vertical channels only;
        # 3: the 3D Bloch solution reached from the nearer support, periodic3d.PeriodicTrack3D._waves_at)
        spec["track3d"], spec["kinds"], spec["v3d"] = repr(track3d), list(kinds) if kinds is not None else None, 3
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:20]


def save_table(table: GreensTable, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, M=table.M, dx=table.dx, dt=table.dt, speed=table.speed, wheel_positions=table.wheel_positions,
             K=table.K, pair_class=table.pair_class, source_offset=table.source_offset,
             info=json.dumps(table.info))
    os.replace(tmp, path)
    return path


def load_table(path: Path) -> GreensTable:
    z = np.load(path)
    return GreensTable(int(z["M"]), float(z["dx"]), float(z["dt"]), float(z["speed"]), z["wheel_positions"],
                       z["K"], z["pair_class"], z["source_offset"], json.loads(str(z["info"])))


def _cache_dirs(cache) -> list[Path]:
    """Folders to search: True -> [cache_dir()], a path -> [path], a list -> those, False -> []."""
    if cache is True:
        return [cache_dir()]
    if not cache:
        return []
    if isinstance(cache, (list, tuple)):
        return [Path(c) for c in cache if c]
    return [Path(cache)]


def _from_cache(name: str, folders, compute, save, load):
    """Load ``name`` from the first folder holding it, else compute and save it into the first
    folder that accepts it (a read-only folder, e.g. an FMU's resources, is skipped)."""
    for folder in folders:
        path = folder / name
        if path.exists():
            obj = load(path)
            obj.info["cache"] = str(path)
            return obj
    obj = compute()
    obj.info["computed"] = True
    for folder in folders:
        try:
            save(obj, folder / name)
            obj.info["cache"] = str(folder / name)
            break
        except OSError as exc:
            obj.info["cache_error"] = str(exc)
    return obj


def greens_table(track: Track, speed, wheel_positions, dt_target, tol=1e-4, memory_s=0.25, n_xi=16,
                 cache=True, f_max=None, offsets=None, response="contact", support_window_s=None,
                 track3d=None, kinds=None) -> GreensTable:
    """The table from a cache folder if present (file named by :func:`table_key`), else computed
    and cached. ``cache``: True (the user cache), a folder, a list of folders, or False.
    ``f_max`` (Hz, default the Nyquist frequency of the step): upper limit of the frequency
    integral; above Nyquist it reduces the first-order truncation error (see compute_greens).
    ``support_window_s`` (s, default :data:`SUPPORT_WINDOW_S`), ``track3d``, ``kinds``: see compute_greens."""
    sw = SUPPORT_WINDOW_S if support_window_s is None else float(support_window_s)
    key = table_key(track, speed, wheel_positions, dt_target, tol, memory_s, n_xi, f_max, offsets, response, sw,
                    track3d, kinds)
    return _from_cache(f"greens-{key}.npz", _cache_dirs(cache),
                       lambda: compute_greens(track, speed, wheel_positions, dt_target, tol, memory_s, n_xi, f_max,
                                              offsets=offsets, response=response, support_window_s=sw,
                                              track3d=track3d, kinds=kinds),
                       save_table, load_table)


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

    #: step through the compiled kernel (curvedrail._jit_rail) when numba is there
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
        if self.use_jit and (jit := _jit.kernels("_jit_rail")) is not None:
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
