"""The moving Green's functions of the periodic track: the lattice, the kernels' table and
how it is computed (Floquet receptances on the lattice, truncation and pruning).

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
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _validate as v
from ..track.field import expm_fast
from ..params import Track
from ..track.periodic import PeriodicTrack
from .shear import _wheel_shear_tail, shear_tail_applies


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
    from ..track.periodic3d import PeriodicTrack3D

    return PeriodicTrack3D(track3d, f)


def _channel_layout(track: Track, track3d):
    """(state layout, lateral section or None) of the out-of-plane or the 3D model."""
    if track3d is None:
        from ..track.field import layout_for

        return layout_for(track.rail), None
    from ..track.field3d import layout3d_for

    return layout3d_for(track.rail), track3d.section


def _channel_row(lay, sec, kind: str, y: float, response: str = "contact") -> np.ndarray:
    """The unscaled response row of a channel: vertical w + y φ (up), lateral v + z_h φ (the head,
    outward); with response 'phi' the twist φ for either."""
    c = np.zeros(lay.n)
    if response == "phi":
        c[lay.phi] = 1.0
    elif kind == "lateral":
        from ..track.field3d import response_row

        return response_row(lay, sec, "lateral")
    else:
        c[lay.w], c[lay.phi] = 1.0, y
    return c


def _channel_amplitudes(pt, sec, xi: float, y: float, kind: str):
    """Wave amplitudes (a, b), each (nf, h), of a channel's unit load at ξ: vertical, an upward
    force with the torque y (the downward force at offset y, negated); lateral, outward at the head."""
    lay = pt.layout
    if kind == "lateral":
        from ..track.field3d import load_jump3d

        dS = load_jump3d(lay, sec, "lateral")
    else:
        dS = np.zeros(lay.n, dtype=complex)
        dS[lay.Q], dS[lay.Mx] = -1.0, -y
    _, xl = pt._local(xi)
    c = np.linalg.solve(pt._E1(xl) @ pt._W, np.broadcast_to(dS / pt.D, (len(pt.omega), lay.n))[..., None])[..., 0]
    return c[:, :lay.half], c[:, lay.half:]


def _prune_length(track, tol: float) -> float:
    """Distance beyond which the static transfer receptance is below tol × the point receptance
    (a lateral.Track3D: the longer of the vertical and the lateral one)."""
    from ..track.lateral import Track3D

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


