"""Green's function tables on disk: the cache folder, the key, save/load, compute on a miss."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from ..params import Track
from .tables import GreensTable, SUPPORT_WINDOW_S, compute_greens


CACHE_VERSION = 7      # 4-6: kernels with the shear-wave tail and refined at the support, observation kernels with their kinks; 7: the wheel kernels to 10 kHz (issue 16)
def cache_dir() -> Path:
    """Directory of cached Green's function tables (env CURVEDRAIL_CACHE, else ~/.cache/curvedrail)."""
    return Path(os.environ.get("CURVEDRAIL_CACHE", Path.home() / ".cache" / "curvedrail"))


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
    """The moving Green's functions of a train's wheels: from a cache folder if there (the file
    named by :func:`table_key`), else computed (:func:`compute_greens`) and cached.

    Parameters
    ----------
    track : Track
        The periodic track.
    speed : float
        Train speed (m/s).
    wheel_positions : array_like
        Arc lengths of the wheels at t = 0 (m, front first).
    dt_target : float
        Wanted time step (s); the table's is the lattice step d/(M V) nearest to it (:func:`lattice`).
    tol : float
        Truncation and pruning tolerance (relative to the peak kernel).
    memory_s : float
        Longest memory (s).
    n_xi : int
        Load positions per bay at which the kernels are tabulated.
    cache : bool, path or list of paths
        True (the user cache, :func:`cache_dir`), a folder, folders to search (the first is
        written), or False.
    f_max : float, optional
        Upper limit of the frequency integral (Hz; default the Nyquist frequency of the step;
        above it the first-order truncation error shrinks).
    offsets, response, support_window_s, track3d, kinds
        As :func:`compute_greens` (contact offsets, 'contact' or the shear centre, the refined
        window at the supports, default :data:`SUPPORT_WINDOW_S`; both planes).

    Returns
    -------
    GreensTable
    """
    sw = SUPPORT_WINDOW_S if support_window_s is None else float(support_window_s)
    key = table_key(track, speed, wheel_positions, dt_target, tol, memory_s, n_xi, f_max, offsets, response, sw,
                    track3d, kinds)
    return _from_cache(f"greens-{key}.npz", _cache_dirs(cache),
                       lambda: compute_greens(track, speed, wheel_positions, dt_target, tol, memory_s, n_xi, f_max,
                                              offsets=offsets, response=response, support_window_s=sw,
                                              track3d=track3d, kinds=kinds),
                       save_table, load_table)


