"""Benchmark: the main job (the metro pass-by demo, `curvedrail demo`) as a real-time factor,
with the wall time split into the rail FMU's doStep, the vehicle FMU's doStep, the FMI exchange
(getReal/setReal of each FMU: the master's coupling and recording traffic) and the master
itself (initialisation, bookkeeping: the rest). The split is the one results.json records as
summary.wall_split_s for every run.

Run: PYTHONPATH=fmu_src:cosim python bench/bench_demo.py [duration_s] [--step S] [--algorithm A]
(default: the whole demo, 9.51 s simulated, about 1 min; FMUs built into a temporary folder,
Green's functions cached). With the pipelined algorithm (the default) the rail FMU runs in a
worker process beside the master: its doStep and getReal/setReal are listed apart, and the
master's rest includes waiting for it.
Target (issue 6): real-time factor <= 1.
``--end-to-end``: the demo command from its start to its last file, into a new folder and into the
same folder again, with the split of the job (FMUs, co-simulation, results, spectra, plots).
"""
import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from railcosim import cases
from railcosim.jobs.simulate import run_simulation


def machine_reference() -> float:
    """Wall time (s) of a fixed small-array numpy loop: the speed of this machine right now (shared
    virtual machines drift by 50 % over an hour), to compare real-time factors between runs."""
    a, b = np.random.default_rng(0).random(24), np.random.default_rng(1).random((24, 24))
    t = time.perf_counter()
    for _ in range(200_000):
        a = b @ a
        a /= a.sum()
    return time.perf_counter() - t


def main(duration=None, step=None, algorithm=None, substeps=None):
    ref0 = machine_reference()
    case = cases.load_case("metro_r400")
    with tempfile.TemporaryDirectory(prefix="bench_demo_") as tmp:
        t0 = time.perf_counter()
        res = run_simulation(case, Path(tmp) / "demo", duration=duration, progress=False, step=step,
                             algorithm=algorithm, substeps=substeps)
        total = time.perf_counter() - t0
        log = (Path(tmp) / "demo" / "fmu_log.txt").read_text()
    s = res.summary
    T, wall, steps = s["t_end_s"], s["wall_s"], res.report.steps
    sub = f", {s['substeps']} internal steps of the rail per step" if s.get("substeps") else ""
    print(f"metro pass-by: {T:.3f} s simulated, {steps} steps of {s['step_s']:g} s, {s['algorithm']}"
          f"{' + interface model' if s['interface_model'] else ''}{sub}")
    print(f"co-simulation wall {wall:.1f} s: real-time factor {wall / T:.2f} (target <= 1); "
          f"with FMU builds, results and plots {total:.1f} s")
    for k, v in s["wall_split_s"].items():
        print(f"  {k:28s} {v:7.2f} s  {v / T:5.2f} x real time  {1e6 * v / max(steps, 1):7.1f} us per step")
    for line in log.splitlines():
        if "engine:" in line or "contact substeps" in line:
            print("  " + line.split("] ", 1)[-1][:160])
    ref1 = machine_reference()
    print(f"  machine reference (a fixed numpy loop) before/after: {ref0:.2f} / {ref1:.2f} s "
          f"(0.78 s on this 2-core machine when quiet: scale the real-time factor by 0.78 / reference "
          f"to compare runs)")


def end_to_end(runs: int = 2):
    """``curvedrail demo --out DIR`` as a user runs it, from the command's start to its last file
    (the newest modification time in DIR) and to its exit: into a new folder, then into the same
    folder again (warm caches: the first call of this function warms them). Prints the wall time
    of each and its split from results.json (summary.job_split_s); 'start-up, imports and checks'
    is the rest before the last file (the interpreter, the imports, the input checks)."""
    import json
    import os
    import shutil
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("curvedrail")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "railcosim.cli"]
    tmp = Path(tempfile.mkdtemp(prefix="bench_demo_e2e_"))
    subprocess.run(cmd + ["demo", "--out", str(tmp / "warm"), "--no-progress"], check=True, capture_output=True,
                   env=os.environ)
    ref = machine_reference()
    rows = []
    for label, folder in [("new folder", tmp / "new")] + [("same folder again", tmp / "new")] * (runs - 1):
        t0, wall0 = time.perf_counter(), time.time()
        subprocess.run(cmd + ["demo", "--out", str(folder), "--no-progress"], check=True, capture_output=True)
        total = time.perf_counter() - t0
        last = max(p.stat().st_mtime for p in folder.iterdir() if p.is_file()) - wall0
        meta = json.loads((folder / "results.json").read_text())["summary"]
        split = dict(meta["job_split_s"])
        split = {"start-up, imports and checks": last - sum(split.values()), **split,
                 "interpreter exit (after the last file)": total - last}
        rows.append((label, total, last, split, meta["t_end_s"], meta.get("plots_wall_s")))
    for label, total, last, split, T, plots in rows:
        print(f"curvedrail demo --out DIR ({label}): {last:.1f} s from the command to its last file, {total:.1f} s "
              f"to its exit, for {T:.2f} s simulated (ratios {last / T:.2f}, {total / T:.2f})")
        for k, v in split.items():
            print(f"  {k:40s} {v:6.2f} s")
        if plots is not None:
            print(f"  (the plots took {plots:.2f} s in their own process, beside the results)")
    size = (tmp / "new" / "results.h5").stat().st_size
    print(f"  results.h5: {size / 1e6:.1f} MB; machine reference {ref:.2f} s (0.78 s when quiet)")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("duration", type=float, nargs="?", default=None, help="simulated time (s); default: the demo's")
    ap.add_argument("--step", type=float, default=None, help="the rail's internal step (s); default: the case's 1e-4")
    ap.add_argument("--algorithm", default=None, help="coupling algorithm; default: the case's")
    ap.add_argument("--substeps", type=int, default=None, help="communication step in internal steps; default: the case's")
    ap.add_argument("--end-to-end", action="store_true",
                    help="time `curvedrail demo --out DIR` from the command to its last file, with its split")
    a = ap.parse_args()
    if a.end_to_end:
        end_to_end()
    else:
        main(a.duration, a.step, a.algorithm, a.substeps)
