"""Benchmark of the parameter sweep on Dask distributed: 8 short points on 1 and on 2 workers.

The sweep: 4 speeds x 2 roughness seeds (ISO 3095 roughness), a 1-car train, 0.25 s at a 5e-4 s
step, so 4 distinct Green's function tables (one per speed) and one observation table.

Printed:
* cold (2 workers, a fresh Green's function cache: the tables are computed in the sweep, one task
  per distinct table), then warm on 1 and on 2 workers (the tables are in the cache);
* speed-up = wall(1 worker) / wall(2 workers), warm, without the cluster start-up and with it;
* per-point overhead of the engine = (warm sweep on 1 worker, cluster start excluded, minus the
  same 8 points run one after the other in this process without Dask) / 8;
* the machine's own ceiling: the speed-up of a trivially parallel job (a pure-Python loop, about
  2.5 s, in 1 process and then in 2 processes at once). On this sandbox's 2 vCPUs it was 1.5-1.9,
  not 2: two busy processes each ran 4-33 % slower than one alone (the vCPUs share the host).

Run: PYTHONPATH=fmu_src:cosim python bench/bench_sweep.py   (about 2 min on 2 idle cores)
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from railcosim import cases
from railcosim.jobs import sweep as sw

STEP, DURATION = 5e-4, 0.25
SPEEDS = [0.625 / (m * STEP) for m in (80, 90, 100, 125)]   # 15.6, 13.9, 12.5, 10 m/s: the lattice fits STEP
SWEEP = {"mode": "grid", "seeds": 2, "parameters": {"train.speed_m_per_s": SPEEDS}}


def base_case() -> dict:
    case = cases.load_case("metro_r400")
    case["train"].update({"cars": "T", "front_position_m": -1.0})
    case["roughness"] = {"type": "iso3095", "seed": 1}
    return case


def run(workers: int, cache: Path, out: Path) -> sw.SweepResult:
    os.environ["CURVEDRAIL_CACHE"] = str(cache)
    res = sw.run_sweep(base_case(), out, sweep=SWEEP, workers=workers, step=STEP, duration=DURATION, progress=False)
    assert not res.failed, res.summary_text()
    return res


def serial(cache: Path, out: Path) -> float:
    """The same points one after the other in this process, no Dask (tables in the cache)."""
    os.environ["CURVEDRAIL_CACHE"] = str(cache)
    case = base_case()
    spec = sw.parse_sweep(SWEEP, case)
    settings = {"dt_s": STEP, "duration_s": DURATION}
    t0 = time.perf_counter()
    for i, params in enumerate(spec.points()):
        pc = sw.point_case(case, params, settings)
        key = sw.point_key(pc)
        rec = sw.run_point({"index": i, "key": key, "params": params, "case": pc, "dir": str(out / key),
                            "tables": sorted(sw.table_specs(pc))})
        assert rec["status"] == "ok", rec
    return time.perf_counter() - t0


SPIN = "import time; t = time.perf_counter(); s = 0\nfor i in range(15_000_000): s += i\nprint(time.perf_counter() - t)"


def machine_ceiling(n: int = 2) -> tuple[float, float]:
    """(seconds of the spin loop alone, speed-up of n copies at once over n copies in a row)."""
    def spin(k):
        procs = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.PIPE, text=True) for _ in range(k)]
        return [float(p.communicate()[0]) for p in procs]
    one = min(spin(1)[0] for _ in range(2))
    par = max(spin(n))
    return one, n * one / par


def main():
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        n = len(sw.parse_sweep(SWEEP, base_case()).points())
        print(f"{n} points: speeds {', '.join(f'{v:.2f}' for v in SPEEDS)} m/s x 2 seeds, 1 car, "
              f"{DURATION} s at {STEP:g} s; {os.cpu_count()} CPUs")
        res = {}
        for label, w in (("cold", 2), ("warm", 1), ("warm", 2)):
            r = run(w, tmp / "cache", tmp / f"{label}{w}")   # cold: a fresh cache; then the tables are in it
            res[label, w] = r
            tasks = sum(x["wall_s"] for x in r.records) + sum(t["wall_s"] for t in r.tables)
            print(f"{label} {w} worker(s): wall {r.wall_s:6.2f} s (cluster start {r.cluster_start_s:4.2f} s), "
                  f"{sum(t['computed'] for t in r.tables)} of {r.n_tables} tables computed, "
                  f"sum of task walls {tasks:6.2f} s", flush=True)
        a, b = res["warm", 1], res["warm", 2]
        speedup = (a.wall_s - a.cluster_start_s) / (b.wall_s - b.cluster_start_s)
        print(f"warm: speed-up 1 -> 2 workers {speedup:.2f} "
              f"(cluster start excluded), {a.wall_s / b.wall_s:.2f} (included); target >= 1.7")
        t_spin, ceiling = machine_ceiling(2)
        print(f"machine ceiling: a {t_spin:.2f} s pure-Python loop in 2 processes at once: speed-up {ceiling:.2f}; "
              f"the sweep reaches {speedup / ceiling:.0%} of it")
        t_ser = serial(tmp / "cache", tmp / "serial")
        w1 = res["warm", 1]
        print(f"serial in-process (no Dask, warm cache): {t_ser:.2f} s = {t_ser / n:.2f} s per point")
        print(f"engine overhead per point (warm, 1 worker, cluster start excluded): "
              f"{(w1.wall_s - w1.cluster_start_s - t_ser) / n * 1e3:.0f} ms; cluster start {w1.cluster_start_s:.2f} s per sweep")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
