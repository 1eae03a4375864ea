"""curvedrail: dynamics of a curved rail on periodic discrete supports, and a train on it.

Subpackages by role: :mod:`.track` (the beam and the periodic track: field matrices, Floquet
receptances, finite beams, moving loads), :mod:`.greens` (moving Green's functions and the
convolution engines), :mod:`.vehicle` (cars, contact, roughness, curving), :mod:`.models` (what
the FMUs step, and the monolithic reference), :mod:`.kernels` (compiled numba twins). Shared:
:mod:`.params` (parameters and presets), :mod:`.errors`, :mod:`._validate`.

The names below are imported on first use (PEP 562), so that a module of one role does not load
the others (an FMU ships and imports only the modules it needs).
"""
from .errors import ConvergenceError, CurvedRailError, ParameterError
from .params import (CHN60, DirectFixation, DoubleLayer, Hysteretic, Kelvin, RailSection, Track,
                     Zener, ballasted_double_layer, metro_direct_fixation)

__version__ = "0.1.0"
__all__ = ["ConvergenceError", "CurvedRailError", "ParameterError", "CHN60", "DirectFixation", "DoubleLayer",
           "Hysteretic", "Kelvin", "RailSection", "Track", "Zener", "ballasted_double_layer",
           "metro_direct_fixation", "PeriodicTrack", "FiniteBeam"]

_LAZY = {"PeriodicTrack": "track.periodic", "FiniteBeam": "track.finite"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
