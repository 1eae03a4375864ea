"""Benchmark: the rail FMU's doStep + setReal/getReal through fmpy's FMU2Slave, 24 wheels at a
1e-4 s communication step (metro_r400), against the same loop on an empty pythonfmu FMU with
the same variables and the same FMI plumbing (curvedrail_fmi.ModelSlave: list-backed variables,
get_real/set_real by precomputed plans),
i.e. the FMI + pythonfmu overhead alone. Also the initialisation time of the
rail FMU with its shipped Green's function cache (target < 2 s).

Run: PYTHONPATH=fmu_src:cosim python bench/bench_rail_fmu.py [n_steps]   (default 20000: 2 s of
the metro pass-by, over which the first car's wheels pass the observation point; the rail's
blocks follow the train, so the observer's cost as wheels come into its range is included)
Target: physics time (rail - empty) no larger than the FMI overhead (empty), ratio <= 2.
"""
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

EMPTY = '''
from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial

from curvedrail_fmi import ModelSlave

N = {n}


class EmptyRailBench(ModelSlave):
    """Same variables as CurvedRailTrack's F, u, v, obs and the same FMI plumbing; no physics."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._F = [0.0] * N
        self._u = [0.0] * N
        self._v = [0.0] * N
        self._obs = [0.0] * 3
        for i in range(N):
            self.register_variable(Real(f"F[{{i + 1}}]", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        getter=self._get(self._F, i), setter=self._set(self._F, i)))
        for name, lst in (("u", self._u), ("v", self._v)):
            for i in range(N):
                self.register_variable(Real(f"{{name}}[{{i + 1}}]", causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact,
                                            getter=self._get(lst, i)))
        for k, name in enumerate(("obs.u", "obs.v", "obs.a")):
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact, getter=self._get(self._obs, k)))

    def do_step(self, current_time, step_size):
        return True
'''


def build_empty(n, out_dir: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    out_dir.mkdir(parents=True, exist_ok=True)
    script = out_dir / "EmptyRailBench.py"
    script.write_text(textwrap.dedent(EMPTY.format(n=n)))
    plumbing = Path(__file__).resolve().parent.parent / "fmu_src" / "curvedrail_fmi.py"
    return Path(FmuBuilder.build_FMU(script, dest=out_dir, project_files=[plumbing]))


def open_slave(fmu: Path, name: str):
    md = read_model_description(fmu)
    d = extract(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return s, vr


def init(s):
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    t = time.perf_counter()
    s.exitInitializationMode()
    return time.perf_counter() - t


def loop(s, vr, n, h, n_steps, F0):
    vin = [vr[f"F[{i + 1}]"] for i in range(n)]
    vout = [vr[f"{q}[{i + 1}]"] for q in "uv" for i in range(n)] + [vr["obs.u"], vr["obs.v"], vr["obs.a"]]
    rng = np.random.default_rng(0)
    F = (F0[None, :] * (1.0 + 0.01 * rng.standard_normal((n_steps, n)))).tolist()
    t0 = time.perf_counter()
    t = 0.0
    for k in range(n_steps):
        s.setReal(vin, F[k])
        s.doStep(t, h)
        s.getReal(vout)
        t += h
    return (time.perf_counter() - t0) / n_steps


def main(n_steps=20000):
    from railcosim.jobs.build_fmus import build_fmus

    h = 1e-4
    with tempfile.TemporaryDirectory(prefix="bench_rail_fmu_") as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        rail_fmu = build_fmus("metro_r400", tmp / "fmus")["rail"]
        print(f"build_fmus('metro_r400'): {time.perf_counter() - t:.1f} s (Green's functions cached after the first run)")
        md = read_model_description(rail_fmu)
        n = sum(1 for v in md.modelVariables if v.name.startswith("F["))
        F0 = np.array([float(v.start) for v in md.modelVariables if v.name.startswith("F[")])
        empty_fmu = build_empty(n, tmp / "empty")
        rail, vr_r = open_slave(rail_fmu, "rail")
        t_init = init(rail)
        print(f"rail FMU: {n} wheels, exitInitializationMode with the shipped cache: {t_init:.3f} s (target < 2 s)")
        empty, vr_e = open_slave(empty_fmu, "empty")
        init(empty)
        loop(rail, vr_r, n, h, 200, F0)          # warm up
        loop(empty, vr_e, n, h, 200, F0)
        # alternate blocks of the two loops (the machine's speed drifts): median per block
        blocks = 5
        r, e = [], []
        for _ in range(blocks):
            r.append(1e6 * loop(rail, vr_r, n, h, n_steps // blocks, F0))
            e.append(1e6 * loop(empty, vr_e, n, h, n_steps // blocks, F0))
        us_rail, us_empty = float(np.median(r)), float(np.median(e))
        ratios = sorted(a / b - 1.0 for a, b in zip(r, e))
        for s in (rail, empty):
            s.terminate()
            s.freeInstance()
    print(f"per 1e-4 s step (setReal {n} + doStep + getReal {2 * n + 3}), {n_steps} steps in {blocks} alternating blocks "
          f"(medians):")
    print(f"  rail FMU   {us_rail:8.1f} us")
    print(f"  empty FMU  {us_empty:8.1f} us   (FMI + pythonfmu overhead)")
    print(f"  ratio rail/empty {us_rail / us_empty:.2f}; physics {us_rail - us_empty:.1f} us = "
          f"{(us_rail - us_empty) / us_empty:.2f} x the overhead (target <= 1); real-time factor {us_rail * 1e-6 / h:.2f}")
    print(f"  physics / overhead per block: {', '.join(f'{x:.2f}' for x in ratios)}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20000)
