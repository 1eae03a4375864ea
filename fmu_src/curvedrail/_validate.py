"""Parameter checks shared by every parameter object.

Each check raises :class:`ParameterError` whose message names the parameter, its value and the
valid range, e.g. ``spacing_m = -0.6 is invalid: must be > 0 (finite)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError  # noqa: F401  (raised by the checks; imported from here by callers)


@dataclass(frozen=True)
class ParamSpec:
    """An FMU parameter: its FMI name, unit, description, the rule its value is checked by
    (curvedrail.models.train_model's checks: ("pos",), ("nonneg",), ("finite",), ("choice", lo, hi);
    () where the model it goes to checks it) and its kind ('real', 'int', 'str')."""

    name: str
    unit: str
    description: str
    check: tuple = ("pos",)
    kind: str = "real"

    @property
    def integer(self) -> bool:
        return self.kind == "int"


def _fail(name: str, value, rule: str):
    raise ParameterError(f"{name} = {value!r} is invalid: must be {rule}")


def finite(name: str, value) -> float:
    """Return ``value`` as float if it is a finite real number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        _fail(name, value, "a finite real number")
    if not math.isfinite(v):
        _fail(name, value, "a finite real number")
    return v


def positive(name: str, value) -> float:
    """Finite and > 0."""
    v = finite(name, value)
    if not v > 0:
        _fail(name, value, "> 0 (finite)")
    return v


def nonnegative(name: str, value) -> float:
    """Finite and >= 0."""
    v = finite(name, value)
    if not v >= 0:
        _fail(name, value, ">= 0 (finite)")
    return v


def in_range(name: str, value, lo: float, hi: float, lo_open=False, hi_open=False) -> float:
    """Finite and within [lo, hi] (open ends where asked)."""
    v = finite(name, value)
    ok_lo = v > lo if lo_open else v >= lo
    ok_hi = v < hi if hi_open else v <= hi
    if not (ok_lo and ok_hi):
        rule = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        _fail(name, value, rule)
    return v


def finite_array(name: str, values, positive_values: bool = False) -> np.ndarray:
    """1-D float array with only finite entries (and > 0 if asked)."""
    a = np.atleast_1d(np.asarray(values, dtype=float))
    bad = ~np.isfinite(a) | ((a <= 0) if positive_values else False)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        _fail(f"{name}[{i}]", a[i], "> 0 (finite)" if positive_values else "a finite real number")
    return a
