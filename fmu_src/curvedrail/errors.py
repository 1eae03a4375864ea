"""The errors the curvedrail core raises on purpose: bad input, and an iteration that did not converge.

A host turns these into its own statuses (the FMUs' entry scripts: fmi2Fatal at initialisation,
fmi2Discard in a step; the CLI: exit code 2 for bad input, 3 for a run that failed). They are the
model's verdicts; any other exception is a programming error and surfaces as one.
"""
from __future__ import annotations


class CurvedRailError(Exception):
    """Base class of the model's own errors."""


class ParameterError(CurvedRailError, ValueError):
    """An input (case key, flag, FMU parameter or input) outside its valid range: the message names
    it, gives its value and the valid range."""


class ConvergenceError(CurvedRailError, RuntimeError):
    """An iteration (contact, static equilibrium, the interface coupling) that did not converge: the
    message says which, and by how much where that is known."""
