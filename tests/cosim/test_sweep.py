"""Runs the sweep tests (tests/cosim/sweep_cases.py) in a pytest process of their own.

The sweep starts a Dask client, whose threads live in the test process. With pythonfmu FMUs
loaded in the same process by the other test files, that combination has crashed the process
(segmentation fault in a later garbage collection) although every assertion passed; a user's
`curvedrail sweep` process never runs an FMU itself (the workers do). Isolation keeps the tests
exactly as they are and their verdict exact.
"""
import subprocess
import sys
from pathlib import Path


def test_sweep_cases_in_their_own_process():
    here = Path(__file__).parent
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(here / "sweep_cases.py")], capture_output=True, text=True, timeout=1200,
                          cwd=str(here.parents[1]))
    tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-40:])
    assert proc.returncode == 0, tail
    assert " passed" in tail and " failed" not in tail, tail
