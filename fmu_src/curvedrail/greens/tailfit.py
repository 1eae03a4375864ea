"""The kernels' tails as damped exponentials (matrix pencil, least squares) and their cache
beside the table."""
from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

from .tables import GreensTable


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


