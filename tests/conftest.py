"""Test-session settings shared by all test files."""
import importlib
import os

import pytest

if os.environ.get("CI"):
    # In CI every package of the project and its test extra is installed: a test that would skip
    # because one of them does not import must fail instead (a missing dependency is a defect).
    def _import_or_fail(modname, minversion=None, reason=None, **kwargs):
        return importlib.import_module(modname)

    pytest.importorskip = _import_or_fail


@pytest.fixture(autouse=True, scope="session")
def _keep_fmu_libraries_loaded():
    """fmpy's FMU2Slave.freeInstance also unloads the FMU's shared library, whose Python objects
    live on in this interpreter (pythonfmu runs the slave in its host's interpreter). Keep the
    libraries loaded, as our master does (railcosim.fmi.Slave.terminate)."""
    try:
        from fmpy.fmi2 import _FMU2
    except ImportError:      # pragma: no cover
        yield
        return
    original = _FMU2.freeInstance

    def free_instance_keep_library(self):
        self.fmi2FreeInstance(self.component)

    _FMU2.freeInstance = free_instance_keep_library
    yield
    _FMU2.freeInstance = original


#: Test files that drive pythonfmu FMUs inside this process. They run last, so that a defect of
#: the kind found in pythonfmu 0.7.0 (references released twice after a failed call, see
#: fmu_src/curvedrail_fmi.py and test_rail_fmu.py::test_failed_calls_leave_the_host_intact)
#: shows up in the FMU tests themselves rather than at random in the unrelated tests after them.
FMU_MODULES = ("test_contact_form.py", "test_coupling.py", "test_rail_fmu.py", "test_ssp.py", "test_vehicle_fmu.py")


def pytest_collection_modifyitems(session, config, items):
    items.sort(key=lambda item: item.fspath.basename in FMU_MODULES)   # stable: order kept otherwise
