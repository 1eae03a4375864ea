"""The model's own errors (curvedrail.errors, issue 21): one module, a base class, and the hosts
turn them into statuses while programming errors surface.

References: the class hierarchy itself; a real failure of an iteration (the static equilibrium
given one Newton step); the vehicle FMU's entry script (MetroTrain, instantiated in this process
as pythonfmu does) with its model made to fail: a ConvergenceError gives doStep's fmi2Discard (the
script returns False) with the message in the log, a TypeError (a bug) propagates."""
import sys
from pathlib import Path

import numpy as np
import pytest

from curvedrail import ConvergenceError, CurvedRailError, ParameterError
from curvedrail import _validate
from curvedrail.vehicle import VehicleModel

ROOT = Path(__file__).resolve().parents[2]


def test_one_hierarchy_everywhere():
    from railcosim import cases

    assert issubclass(ParameterError, CurvedRailError) and issubclass(ParameterError, ValueError)
    assert issubclass(ConvergenceError, CurvedRailError) and issubclass(ConvergenceError, RuntimeError)
    assert _validate.ParameterError is ParameterError and cases.ParameterError is ParameterError


def test_an_iteration_that_does_not_converge_raises_convergence_error():
    from railcosim import cases

    model = VehicleModel(cases.train_from(cases.load_case("metro_r400")))
    with pytest.raises(ConvergenceError, match="static_equilibrium did not converge"):
        model.static_equilibrium(maxiter=1)


def test_the_core_raises_its_own_errors():
    # no bare RuntimeError for a failed iteration left in the core (ValueError stays for internal
    # argument errors that are bugs, e.g. an unknown load name inside field3d)
    offenders = [p.name for p in (ROOT / "fmu_src" / "curvedrail").glob("*.py")
                 if "raise RuntimeError(" in p.read_text()]
    assert not offenders, offenders


def test_the_vehicle_fmu_discards_a_failed_iteration_and_lets_a_bug_surface(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "fmu_src"))
    from MetroTrain import MetroTrain

    s = MetroTrain(instance_name="errors", resources=None)
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    logged = []
    monkeypatch.setattr(s, "log_error", logged.append)

    def fails(*args, **kwargs):
        raise ConvergenceError("contact Newton iteration did not converge; reduce h_max")

    def bug(*args, **kwargs):
        raise TypeError("a bug")

    for name in ("step", "step_interface", "step_substeps"):
        monkeypatch.setattr(s.model, name, fails)
    assert s.do_step(0.0, 1e-4) is False
    assert logged and "did not converge" in logged[-1]
    for name in ("step", "step_interface", "step_substeps"):
        monkeypatch.setattr(s.model, name, bug)
    with pytest.raises(TypeError, match="a bug"):
        s.do_step(0.0, 1e-4)
    assert np.isfinite(s._F).all()
    sys.modules.pop("MetroTrain", None)
