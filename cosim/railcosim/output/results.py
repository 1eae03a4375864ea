"""Writing results: HDF5 (or CSV) with units in the column names, and JSON metadata beside them.

``results.h5`` (HDF5 through h5py): one 1-D float64 dataset per column, named as the CSV column
(``time_s``, ``F_contact_1_N``, ``obs_a_m_per_s2``, ...), gzip-compressed with the shuffle filter,
the column order in the root attribute ``columns``; the run's metadata stays in results.json beside
it. Reading it back::

    import h5py
    with h5py.File("out/demo/results.h5") as f: t, a = f["time_s"][:], f["obs_a_m_per_s2"][:]

or ``railcosim.output.results.read_results(folder)`` for all columns (either format).
"""
from __future__ import annotations

import csv
import json
import math
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

DEPENDENCIES = ("curvedrail", "numpy", "scipy", "numba", "matplotlib", "fmpy", "pythonfmu", "h5py")


def versions() -> dict:
    """Versions of Python, this project and its dependencies (None where not installed)."""
    out = {"python": platform.python_version()}
    for name in DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Write equal-length columns (name -> 1-D array) with one header row."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    data = [np.asarray(columns[n]).ravel() for n in names]
    n = {len(d) for d in data}
    if len(n) != 1:
        raise ValueError(f"columns have different lengths: { {k: len(d) for k, d in zip(names, data)} }")
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*data):
            w.writerow([f"{x:.10g}" if isinstance(x, (float, np.floating)) else x for x in row])
    return path


def write_hdf5(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Write equal-length columns (name -> 1-D array) as results.h5 (see the module docstring),
    atomically (a reader never sees half a file)."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    data = [np.asarray(columns[n], dtype=float).ravel() for n in names]
    if len({len(d) for d in data}) > 1:
        raise ValueError(f"columns have different lengths: { {k: len(d) for k, d in zip(names, data)} }")
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for name, d in zip(names, data):
            f.create_dataset(name, data=d, compression="gzip" if d.size > 1024 else None,
                             compression_opts=1 if d.size > 1024 else None, shuffle=d.size > 1024,
                             chunks=(min(d.size, 65536),) if d.size > 1024 else None)
        f.attrs["columns"] = json.dumps(names)
    tmp.replace(path)
    return path


def read_hdf5(path: Path) -> dict[str, np.ndarray]:
    """The columns of a file written by :func:`write_hdf5`, in their order."""
    import h5py

    with h5py.File(path, "r") as f:
        names = json.loads(f.attrs["columns"]) if "columns" in f.attrs else list(f)
        return {n: f[n][:] for n in names}


def read_results(folder: Path) -> dict[str, np.ndarray]:
    """The result columns of a run folder: results.h5, else results.csv."""
    folder = Path(folder)
    return read_hdf5(folder / "results.h5") if (folder / "results.h5").exists() else read_csv(folder / "results.csv")


def write_results(folder: Path, columns: dict[str, np.ndarray], csv: bool = False) -> list[Path]:
    """results.h5, and results.csv too if ``csv``; returns the files written."""
    out = [write_hdf5(Path(folder) / "results.h5", columns)]
    if csv:
        out.append(write_csv(Path(folder) / "results.csv", columns))
    return out


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_csv` into float columns."""
    with Path(path).open() as fh:
        r = csv.reader(fh)
        names = next(r)
        rows = [list(map(float, row)) for row in r]
    arr = np.array(rows).reshape(-1, len(names))
    return {n: arr[:, i] for i, n in enumerate(names)}


def write_metadata(path: Path, case: dict, settings: dict, **extra) -> Path:
    """JSON with the case, the versions, the settings and anything else that produced a result."""
    meta = {
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": sys.argv,
        "versions": versions(),
        "case": case,
        "settings": settings,
        **extra,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_finite(json.loads(json.dumps(meta, default=_jsonable))), indent=2, allow_nan=False))
    return path


def _finite(x):
    """JSON has no NaN or infinity: a value that is not finite (e.g. the level of a zero signal)
    is written as null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, complex):
        return [x.real, x.imag]
    return str(x)
