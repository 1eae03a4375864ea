"""Run the rail FMU and the vehicle FMU with plain fmpy: no railcosim, one page.

    python examples/plain_fmpy.py DIR [T_END] [STEP]
    (DIR from `curvedrail build-fmus CASE --out DIR --form contact`)

The contact-in-track form: CurvedRailTrackContact.fmu holds the rail, the Hertz contact and the
roughness; MetroTrainContact.fmu is the train without contact. Coupling: Jacobi, fixed step. At each
communication point t both FMUs get their inputs from the other's outputs at t, then both step to
t + h. Wiring by variable names: vehicle z_wheel[i], v_wheel[i] (wheel displacement and velocity,
positive down) -> rail z_wheel[i], v_wheel[i]; rail F_end[i] (the contact force at t) -> vehicle F[i].
Initialisation: both FMUs' start values are the static equilibrium (the rail is preloaded with the
static wheel loads and takes the wheels' positions at the first step as their static ones), so
the order does not matter; this script sets each FMU's inputs from the other's start values.
Stable at any step up to 1e-3 s (the exchange passes through the wheelset's mass, not the Hertz spring).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def _load(path, name):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def run(fmu_dir, t_end: float, step: float) -> dict[str, np.ndarray]:
    """Co-simulate DIR/CurvedRailTrackContact.fmu and DIR/MetroTrainContact.fmu from 0 to t_end with
    step h. Returns arrays: time (s), F (N, contact force at each wheel at the end of each step, one
    column per wheel), F_mean (N, mean over the step), u (m, rail displacement under the wheels),
    z_wheel (m), a_obs (m/s2, rail acceleration at the observation point), rows at t = 0, h, 2h, ..."""
    fmu_dir = Path(fmu_dir)
    rail, rv = _load(fmu_dir / "CurvedRailTrackContact.fmu", "rail")
    veh, vv = _load(fmu_dir / "MetroTrainContact.fmu", "vehicle")
    n = sum(1 for name in rv if name.startswith("z_wheel["))
    refs = lambda names, fmt: [names[fmt.format(i)] for i in range(1, n + 1)]  # noqa: E731
    z_out, v_out, z_in, v_in = refs(vv, "z_wheel[{}]"), refs(vv, "v_wheel[{}]"), refs(rv, "z_wheel[{}]"), refs(rv, "v_wheel[{}]")
    F_out, F_in, Fm_out, u_out = refs(rv, "F_end[{}]"), refs(vv, "F[{}]"), refs(rv, "F[{}]"), refs(rv, "u[{}]")
    for fmu in (rail, veh):
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0, stopTime=t_end)
        fmu.enterInitializationMode()
    rail.setReal(z_in, veh.getReal(z_out))
    rail.setReal(v_in, veh.getReal(v_out))
    veh.setReal(F_in, rail.getReal(F_out))
    for fmu in (rail, veh):
        fmu.exitInitializationMode()

    rows = {"F": [], "F_mean": [], "u": [], "z_wheel": [], "a_obs": []}

    def record():
        rows["F"].append(rail.getReal(F_out))
        rows["F_mean"].append(rail.getReal(Fm_out))
        rows["u"].append(rail.getReal(u_out))
        rows["z_wheel"].append(veh.getReal(z_out))
        rows["a_obs"].append(rail.getReal([rv["obs.a"]])[0])

    steps = int(round(t_end / step))
    record()
    t = 0.0
    for k in range(steps):
        z, v, F = veh.getReal(z_out), veh.getReal(v_out), rail.getReal(F_out)    # everything at t ...
        rail.setReal(z_in, z)
        rail.setReal(v_in, v)
        veh.setReal(F_in, F)
        for fmu in (rail, veh):                      # ... then both step (fmpy raises on a failed step)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
        t += step
        record()
    for fmu in (rail, veh):
        fmu.terminate()
        fmu.freeInstance()
    out = {k: np.array(v) for k, v in rows.items()}
    out["time"] = np.arange(steps + 1) * step
    return out


if __name__ == "__main__":
    d = sys.argv[1] if len(sys.argv) > 1 else "fmus"
    T = float(sys.argv[2]) if len(sys.argv) > 2 else 0.5
    h = float(sys.argv[3]) if len(sys.argv) > 3 else 1e-4
    res = run(d, T, h)
    F = res["F"]
    print(f"{len(res['time']) - 1} steps of {h:g} s: contact force {F.min() / 1e3:.2f} .. {F.max() / 1e3:.2f} kN, "
          f"rail acceleration at the observation point {np.abs(res['a_obs']).max():.3g} m/s2 peak")
