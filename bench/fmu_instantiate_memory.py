"""Memory of repeated instantiate/free cycles of one FMU in one process (issue 17; docs/fmus.md).

    python bench/fmu_instantiate_memory.py X.fmu [N=1000] [--state]

fmpy's FMU2Slave, the library kept loaded (fmi2FreeInstance, not freeInstance); 100 warm-up
cycles, then N cycles of instantiate/free: RSS growth, the reference count of the entry module's
dict (pythonfmu's findClass releases it once per instantiation), len(sys.path) and the time per
cycle, printed 4 times. With --state: one initialised instance, N getFMUstate/setFMUstate/
freeFMUstate cycles: Python memory (tracemalloc) and the references to None (pythonfmu's
SetFMUstate keeps one per call). CURVEDRAIL_FINDCLASS_FIX=0 shows pythonfmu's behaviour as shipped.
"""
import gc
import os
import sys
import time
import tracemalloc

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def main(path, n, state=False):
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="m")
    if state:
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        for _ in range(20):
            st = f.getFMUstate(); f.setFMUstate(st); f.freeFMUstate(st)
        gc.collect()
        tracemalloc.start()
        m0, r0, t = tracemalloc.get_traced_memory()[0], sys.getrefcount(None), time.time()
        for _ in range(n):
            st = f.getFMUstate(); f.setFMUstate(st); f.freeFMUstate(st)
        gc.collect()
        print(f"{n} get/set/free state: Python memory {(tracemalloc.get_traced_memory()[0] - m0) / 1e3:+.1f} kB, "
              f"None refs {sys.getrefcount(None) - r0:+d}, {time.time() - t:.1f} s")
        return

    def cycle():
        f.instantiate()
        f.terminate()
        f.fmi2FreeInstance(f.component)

    for _ in range(100):
        cycle()
    gc.collect()
    mod = sys.modules[md.coSimulation.modelIdentifier]
    base, t0 = rss(), time.time()
    print(f"start: rss {base / 1e6:.1f} MB, dict refs {sys.getrefcount(vars(mod))}, sys.path {len(sys.path)}")
    for k in range(1, n + 1):
        cycle()
        if k % max(1, n // 4) == 0:
            gc.collect()
            print(f"{k}: rss {(rss() - base) / 1e6:+.2f} MB, dict refs {sys.getrefcount(vars(mod))}, "
                  f"sys.path {len(sys.path)}, {(time.time() - t0) / k * 1e3:.1f} ms/cycle", flush=True)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0], int(args[1]) if len(args) > 1 else 1000, "--state" in sys.argv)
