"""The contact-in-track form on the metro pass-by (6 cars, 9.5 s, 1e-4 s): real-time factors next to the
default demo, measured in one run, and libcosim's run of the SSP archive against our master's.

    PYTHONPATH=fmu_src:cosim python bench/bench_contact_form.py [--duration T] [--skip-demo]

Runs, one after the other on the same machine:
1. the default demo (force form, pipelined, 8 internal steps per communication step) through
   ``run_simulation`` (what ``curvedrail demo`` runs);
2. the contact form through our master (``railcosim.jobs.contact_form``, Jacobi, 1e-4 s);
3. libcosim (libcosimpy, in a subprocess) on CurvedRailCosimContact.ssp: its own SSP reader,
   initialisation and fixed-step Jacobi, 1e-4 s.
Prints the real-time factor of each (co-simulation wall time / simulated time; libcosim's from
its first step to its last, our master's from ``master.run``), the largest difference between
libcosim's contact forces and our master's (of the force range), and how far the forces stray from
the static loads over the first 0.1 s (the metro case's rail is smooth: a start in equilibrium
shows as sleeper passing only).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

LIBCOSIM = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
    log_output_level(CosimLogLevel.ERROR)
    path, step_ns, n, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(path, step_ns)
    dec = lambda s: s.decode() if isinstance(s, bytes) else s
    idx = {dec(s.name): s.index for s in ex.slave_infos()}
    vr = {dec(v.name): v.reference for v in ex.slave_variables(idx["rail"])}
    refs = [vr[f"F_end[{i}]"] for i in range(1, 10_000) if f"F_end[{i}]" in vr]
    obs = CosimObserver.create_time_series(buffer_size=n + 16)    # records these variables only, in C
    ex.add_observer(obs)
    for r in refs:
        obs.start_time_series(idx["rail"], r, CosimVariableType.REAL)
    t1 = time.perf_counter()
    if not ex.step(n):                                              # all steps in one call
        print("STEP FAILED", file=sys.stderr)
        sys.exit(3)
    t2 = time.perf_counter()
    cols = []
    for r in refs:
        _, steps, values = obs.time_series_real_samples(idx["rail"], r, 1, n)
        cols.append(values)
    np.save(out, np.array(cols).T)
    print("TIMES:" + json.dumps({"load_s": t1 - t0, "steps_s": t2 - t1}))
""")



def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the whole pass-by)")
    ap.add_argument("--skip-demo", action="store_true")
    a = ap.parse_args(argv)

    from railcosim import cases
    from railcosim.fmus.build import contact_steps
    from railcosim.jobs.contact_form import ensure_contact_fmus, master_for
    from railcosim.fmi import Slave
    from railcosim.coupling.master import Recorder
    from railcosim.cases import default_duration
    from railcosim.jobs.simulate import run_simulation
    from railcosim.fmus import ssp

    case = cases.load_case("metro_r400")
    T = a.duration or default_duration(case)
    tmp = Path(tempfile.mkdtemp(prefix="bench_contact_"))
    out = {}
    if not a.skip_demo:
        r = run_simulation(case, tmp / "demo", duration=T, progress=False)
        out["demo (force form, pipelined, 8e-4 s)"] = r.summary["real_time_factor"]
        print(f"demo: RTF {r.summary['real_time_factor']:.2f} ({r.summary['wall_s']:.1f} s for {T:.2f} s)", flush=True)

    ccase = json.loads(json.dumps(case))
    ccase["coupling"] = {"form": "contact", "step_s": 1e-4}
    ccase["simulation"]["substeps"] = 0
    dt, h = contact_steps(ccase)
    paths = ensure_contact_fmus(ccase, tmp / "fmus")
    arch = ssp.write_ssp(paths, tmp / "fmus" / ssp.ARCHIVE_CONTACT, ccase, stop_time=T)
    n_steps = int(round(T / h))

    rail, veh = Slave.load("rail", paths["rail"]), Slave.load("vehicle", paths["vehicle"])
    n = sum(1 for name in rail.vrs if name.startswith("z_wheel["))
    m = master_for(rail, veh, "jacobi", h)
    rec = Recorder([("rail", f"F_end[{i}]") for i in range(1, n + 1)])
    t0 = time.perf_counter()
    rep = m.run(n_steps * h, rec)
    wall = time.perf_counter() - t0
    assert rep.error is None, rep.error
    F_ours = np.array([rec.result()[f"rail.F_end[{i}]"] for i in range(1, n + 1)]).T[1:]
    out["contact form, our master (jacobi, 1e-4 s)"] = wall / T
    split = ", ".join(f"{k} {v:.1f} s" for k, v in rep.step_wall_s.items())
    print(f"contact form, our master: RTF {wall / T:.2f} ({wall:.1f} s; init {rep.init_wall_s:.1f} s; doStep: {split})",
          flush=True)

    npy = tmp / "libcosim.npy"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", LIBCOSIM, str(arch), str(int(round(h * 1e9))), str(n_steps), str(npy)],
                         capture_output=True, text=True, env=env)
    wall_lc = time.perf_counter() - t0
    if res.returncode != 0:
        print("libcosim failed:", res.stderr[-2000:])
        return 1
    times = json.loads(next(ln for ln in res.stdout.splitlines() if ln.startswith("TIMES:"))[6:])
    F_lc = np.load(npy)
    out["contact form, libcosim (jacobi, 1e-4 s)"] = (times["load_s"] + times["steps_s"]) / T
    diff = float(np.abs(F_lc - F_ours).max() / np.ptp(F_ours))
    first = F_lc[: int(round(0.1 / h))]
    from curvedrail.vehicle import VehicleModel
    F_static = VehicleModel(cases.train_from(case)).static_wheel_loads()
    dev = float(np.abs(first / F_static - 1).max())
    print(f"contact form, libcosim: RTF {out['contact form, libcosim (jacobi, 1e-4 s)']:.2f} (load and initialise "
          f"{times['load_s']:.1f} s, {n_steps} steps {times['steps_s']:.1f} s; process {wall_lc:.1f} s)")
    print(f"libcosim vs our master: largest difference of the contact forces {diff:.2e} of their range over "
          f"{n_steps} steps; forces over the first 0.1 s within {100 * dev:.3f} % of the static loads; "
          f"range {F_lc.min() / 1e3:.2f} .. {F_lc.max() / 1e3:.2f} kN")
    print("\n| run | real-time factor |\n|---|---|")
    for k, v in out.items():
        print(f"| {k} | {v:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
