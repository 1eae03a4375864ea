"""Running an SSP archive in libcosim (C++, through libcosimpy) in a process of its own, for the
tests that compare a second FMI master with ours: a crash there must not take the test session.
libcosim reads the archive by itself (the .ssd, the .ssv parameter sets, the FMUs, the step from
the OSP annotation); libcosimpy takes step sizes in nanoseconds."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

SCRIPT = textwrap.dedent("""
    import json, sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
    log_output_level(CosimLogLevel.ERROR)
    path, step_ns, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    names = json.loads(sys.argv[4])
    ex = CosimExecution.from_ssp_file(path, step_ns)          # step size in nanoseconds
    dec = lambda s: s.decode() if isinstance(s, bytes) else s
    idx = {dec(s.name): s.index for s in ex.slave_infos()}
    vr = {c: {dec(v.name): v.reference for v in ex.slave_variables(idx[c])} for c in idx}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for k in range(n):
        if not ex.step(1):
            print("STEP FAILED", k, file=sys.stderr)
            sys.exit(3)
        row = []
        for comp, vars in names:
            row += list(obs.last_real_values(idx[comp], [vr[comp][x] for x in vars]))
        rows.append(row)
    print("SLAVES:" + json.dumps(sorted(idx)))
    print("ROWS:" + json.dumps(rows))
""")


def run_ssp(path, step: float, n_steps: int, names) -> tuple[np.ndarray, list[str]]:
    """(rows, component names): the values of ``names`` ([(component, [variables])]) after each
    of ``n_steps`` steps of libcosim's fixed-step algorithm on the archive ``path``. The host
    process must exit normally (code 0)."""
    pytest.importorskip("libcosimpy")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    res = subprocess.run([sys.executable, "-c", SCRIPT, str(path), str(int(round(step * 1e9))), str(n_steps),
                          json.dumps(names)], capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = {ln.split(":", 1)[0]: ln.split(":", 1)[1] for ln in res.stdout.splitlines() if ln.startswith(("ROWS:", "SLAVES:"))}
    return np.array(json.loads(lines["ROWS"])), json.loads(lines["SLAVES"])
