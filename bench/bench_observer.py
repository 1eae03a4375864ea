"""Benchmark: the rail FMU's fused internal steps (TrackUnderTrain.step_sequence: convolution and
observer, compiled) on the demo train, K = 8 internal steps per call as the demo's communication
step, in microseconds per internal step.

    PYTHONPATH=fmu_src:cosim python bench/bench_observer.py [steps]

Compare two source trees in one run by running it alternately with PYTHONPATH set to each
(docs/kinks.md gives the numbers of issue 16: old and new observer kernels).
"""
import sys
import time

import numpy as np

from railcosim import cases
from railcosim.fmus.build import rail_parameters_from_case
from curvedrail.models.track_model import TrackUnderTrain
from curvedrail.vehicle import VehicleModel


def main(steps=40000, K=8):
    case = cases.load_case("metro_r400")
    model = VehicleModel(cases.train_from(case))
    P, offs = model.static_wheel_loads(), np.asarray(model.wheel_offsets_m)
    p = rail_parameters_from_case(case, cases.front_position(case) - offs)
    tr = TrackUnderTrain(p, len(P))
    tr.initialize(P)
    F = np.ascontiguousarray(np.tile(P[:, None], (1, K)))
    tr.step_sequence(F, wheel_major=True)                     # compile / load the kernels
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(steps // K):
            tr.step_sequence(F, wheel_major=True)
        best = min(best, (time.perf_counter() - t) / steps)
    print(f"{best * 1e6:.1f} us per internal step (best of 3, {steps} steps, K = {K}), "
          f"observer kinks: {getattr(tr.obs_table, 'kink_r', np.zeros(0)).size}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
