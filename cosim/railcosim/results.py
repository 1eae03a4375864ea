"""Writing results: CSV with units in the column names, and JSON metadata beside them."""
from __future__ import annotations

import csv
import json
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

DEPENDENCIES = ("curvedrail", "numpy", "scipy", "numba", "matplotlib", "fmpy", "pythonfmu")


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
    path.write_text(json.dumps(meta, indent=2, default=_jsonable))
    return path


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, complex):
        return [x.real, x.imag]
    return str(x)
