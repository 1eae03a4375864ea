"""The packed layout of the substep interface's lists (the rail FMU's C_sub[i, k], the vehicle FMU's
own-kernel table): lower-triangular K x K blocks per wheel packed by rows. Shared by both FMUs, so
that the vehicle FMU needs none of the rail's modules."""
from __future__ import annotations

import functools

import numpy as np


@functools.lru_cache(maxsize=8)
def _tril(K: int):
    """np.tril_indices(K), made once per K (it costs some 25 µs)."""
    return np.tril_indices(K)


def pack_rows(G) -> np.ndarray:
    """G[m, j, i] (K, K, n; j <= m) packed wheel by wheel by rows: Cp[i, m (m + 1) / 2 + j], shape
    (n, K (K + 1) / 2) (the layout of the rail FMU's C_sub lists)."""
    return G[_tril(G.shape[0])].T.copy()


def unpack_rows(Cp, K: int) -> np.ndarray:
    """The inverse of :func:`pack_rows`: G[m, j, i] (K, K, n), zero above the diagonal."""
    Cp = np.asarray(Cp, dtype=float)
    G = np.zeros((K, K, Cp.shape[0]))
    G[_tril(K)] = Cp.T
    return G


def own_compliance_lookup(T, phase0):
    """k0 -> C_sub of the K internal steps k0 .. k0 + K − 1 from the own-kernel table
    (:meth:`TrackUnderTrain.own_kernel_table`: T (M, K), phase0 (n,)), packed by rows as
    :func:`pack_rows`: Cp[i, m (m + 1) / 2 + j] = T[(phase0[i] + k0 + j) mod M, m − j] (m/N).
    One gather per call from the table laid out twice over (no modulo per element)."""
    T = np.asarray(T, dtype=float)
    M, K = T.shape
    ms, js = _tril(K)
    flat = np.concatenate([T, T, T[:K]]).ravel()                        # rows 0 .. 2M + K − 1
    base = (np.asarray(phase0, dtype=np.int64)[:, None] + js[None, :]) * K + (ms - js)[None, :]

    def lookup(k0: int) -> np.ndarray:
        return flat.take(base + (int(k0) % M) * K)
    return lookup


def own_compliances(T, phase0, k0: int) -> np.ndarray:
    """:func:`own_compliance_lookup` (T, phase0) at k0."""
    return own_compliance_lookup(T, phase0)(k0)
