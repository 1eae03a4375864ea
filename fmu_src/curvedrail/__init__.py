"""curvedrail: out-of-plane dynamics of a curved rail on periodic discrete supports.

The numerical core (numpy/scipy only): parameters (:mod:`.params`), the curved Timoshenko field
matrix (:mod:`.field`), the infinite periodic track (:mod:`.periodic`) and finite beams
(:mod:`.finite`).
"""
from .errors import ConvergenceError, CurvedRailError, ParameterError
from .params import (CHN60, DirectFixation, DoubleLayer, Hysteretic, Kelvin, RailSection, Track,
                     Zener, ballasted_double_layer, metro_direct_fixation)
from .periodic import PeriodicTrack
from .finite import FiniteBeam

__version__ = "0.1.0"
