"""Coupling study (issue 6): every co-simulation algorithm against the monolithic reference.

The metro case (cosim/railcosim/case_files/metro_r400.toml) reduced to one trailer car 'T' at
50 km/h on the R = 400 m direct-fixation track with the EN ISO 3095 limit roughness (seed 1,
200 m periodic profile, dx 1 mm: the vehicle FMU's defaults). For each communication step h the
FMUs are built for that step (the rail's Green's function table has internal step h) and the
monolithic solver (curvedrail.models.monolithic) is built on the SAME table (the rail FMU's own
TrackUnderTrain table), the same vehicle (VehicleModel(train_from(case)), checked against the
vehicle FMU's flat parameters) and the SAME roughness profile (train_model.roughness_from_parameters
of the vehicle FMU's parameters). Both start in static equilibrium (rail preloaded with the static
wheel loads, vehicle in equilibrium on it and the roughness at t = 0), so the difference measures
the coupling error only.

Metric: end-of-step contact force F (vehicle output F[i], monolithic F_N), all wheels, over
t in [t_settle, T]: rms(F_cosim - F_mono) / rms(F_mono - F_static), in %.

    PYTHONPATH=fmu_src:cosim python bench/bench_coupling.py [--steps 2.5e-5,5e-5,...] [--duration 0.6]

Writes bench/coupling_table.md (the tables; a "## Reading the table" section already there is
kept), coupling_table.json (numbers) and coupling_table.npz (force histories) next to it.
Measured results and their reading: bench/coupling_table.md.
"""
from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

ALGOS = (("jacobi", "jacobi", False), ("gauss-seidel (explicit)", "gauss-seidel", False),
         ("gauss-seidel + interface", "gauss-seidel", True), ("iterative (rollback)", "iterative", False))


def make_case(step: float, cars: str = "T", roughness: str = "iso3095", seed: int = 1, duration: float = 0.6,
              front_position: float = -12.0) -> dict:
    """The metro case reduced: `cars`, roughness, communication/internal step `step`."""
    from railcosim import cases

    case = cases.load_case("metro_r400")
    case["name"] = f"coupling_{cars}_{step:g}"
    case["train"]["cars"] = cars
    case["train"]["front_position_m"] = front_position
    case["roughness"] = {"type": roughness, "seed": seed}
    case["simulation"].update({"dt_s": step, "duration_s": duration})
    return case


def fmu_dir_for(case: dict, root: Path) -> Path:
    from railcosim.fmus.build import stamp
    return Path(root) / f"fmus_{stamp(case)}"


def cosim(case: dict, algorithm: str, interface: bool, fmu_root: Path, duration: float | None = None,
          tol: float = 1e-6, max_iter: int = 10, h_max: float | None = None) -> dict:
    """One co-simulation through the project master; records F and F_mean of every wheel, u, obs.u."""
    from railcosim.fmi import Slave
    from railcosim.coupling.master import Master, Recorder
    from railcosim.jobs.simulate import _n_wheels, connections, ensure_fmus

    h = float(case["simulation"]["dt_s"])
    T = float(duration or case["simulation"]["duration_s"])
    paths = ensure_fmus(case, fmu_dir_for(case, fmu_root))
    rail, veh = Slave.load("rail", paths["rail"]), Slave.load("vehicle", paths["vehicle"])
    n = _n_wheels(rail)
    m = Master({"rail": rail, "vehicle": veh}, connections(rail, veh, n, interface), order=["vehicle", "rail"],
               init_order=["rail", "vehicle"], algorithm=algorithm, step=h, tol=tol, max_iter=max_iter,
               parameters={"vehicle": {"solver.h_max": h_max}} if h_max else None)
    rec = Recorder([("vehicle", f"F[{i}]") for i in range(1, n + 1)]
                   + [("vehicle", f"F_mean[{i}]") for i in range(1, n + 1)]
                   + [("rail", f"u[{i}]") for i in range(1, n + 1)] + [("rail", "obs.u")])
    t0 = time.perf_counter()
    rep = m.run(T, rec)
    wall = time.perf_counter() - t0
    r = rec.result()
    return {"t": r["time_s"], "F": np.array([r[f"vehicle.F[{i}]"] for i in range(1, n + 1)]).T,
            "F_mean": np.array([r[f"vehicle.F_mean[{i}]"] for i in range(1, n + 1)]).T,
            "u": np.array([r[f"rail.u[{i}]"] for i in range(1, n + 1)]).T, "obs_u": r["rail.obs.u"],
            "wall": wall, "error": rep.error, "sweeps": rep.iterations / max(rep.steps, 1), "steps": rep.steps}


def monolithic_parts(case: dict):
    """(model, table, roughness) of the monolithic reference, identical to what the FMUs use."""
    from curvedrail.models import train_model as tm
    from curvedrail.models.track_model import TrackUnderTrain
    from curvedrail.vehicle import VehicleModel
    from railcosim.fmus import build
    from railcosim import cases

    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    rail = TrackUnderTrain(build.rail_parameters_from_case(case, s0), len(s0), cache_dirs=[None])
    pv, n_cars = build.vehicle_parameters_from_case(case)
    pv = tm.validate(pv)
    # same vehicle on both sides: the FMU's TrainModel from its flat parameters vs the case's train
    fmu_train = tm.TrainModel(pv, n_cars)
    for a, b in ((fmu_train.model.mass, model.mass), (fmu_train.model.K, model.K), (fmu_train.model.C, model.C),
                 (fmu_train.model.f_gravity, model.f_gravity), (fmu_train.model.G, model.G),
                 (fmu_train.model.wheel_offsets_m, model.wheel_offsets_m)):
        if not np.allclose(a, b, rtol=1e-12, atol=0):
            raise AssertionError("vehicle FMU parameters differ from the monolithic vehicle model")
    if not np.allclose(fmu_train.wheel_positions(0.0), s0, rtol=0, atol=1e-12):
        raise AssertionError("wheel positions differ")
    return model, rail.table, tm.roughness_from_parameters(pv)


def monolithic(case: dict, duration: float | None = None, h_max: float | None = None) -> dict:
    from curvedrail.models.monolithic import MonolithicSolver

    model, table, rough = monolithic_parts(case)
    T = float(duration or case["simulation"]["duration_s"])
    sol = MonolithicSolver(model, table, rough, h_max=h_max)
    n = int(round(T / table.dt))
    F0 = sol.F.copy()            # t = 0: static equilibrium on the preloaded rail and the roughness there
    t0 = time.perf_counter()
    out = sol.run(n)
    wall = time.perf_counter() - t0
    return {"t": np.concatenate([[0.0], out["t_s"]]), "F": np.vstack([F0, out["F_N"]]),
            "F_static": sol.F_static, "wall": wall, "dt": table.dt}


def error_pct(t, F, F_ref, F_static, t_settle: float) -> float:
    sel = t >= t_settle - 1e-12
    d = F[sel] - F_ref[sel]
    if not np.all(np.isfinite(d)):
        return math.inf
    return 100.0 * float(np.sqrt(np.mean(d ** 2)) / np.sqrt(np.mean((F_ref[sel] - F_static) ** 2)))


MATCHED = "gauss-seidel + interface, vehicle h_max = h"


def study(steps, duration: float = 0.6, t_settle: float = 0.1, fmu_root: Path | None = None, algos=ALGOS,
          verbose: bool = True, save: Path | None = None) -> dict:
    """Run everything. For h > 1e-4 s (the vehicle's default largest substep) the vehicle FMU
    splits the step into substeps and passes the rail their trapezoidal mean, while the
    monolithic rail carries the mean of the step-end forces: a different (equally second-order)
    quadrature, not a coupling error. The MATCHED row removes it: vehicle FMU and monolithic
    both with h_max = h (one vehicle substep per step), so the two schemes differ only in the
    coupling. Every co-simulation is also compared with the finest-step monolithic run (total
    error: coupling + rail table + vehicle discretisation)."""
    fmu_root = Path(fmu_root or tempfile.mkdtemp(prefix="coupling_fmus_"))
    steps = sorted(steps)
    res = {"steps": list(steps), "duration_s": duration, "t_settle_s": t_settle, "cosim": {}, "mono": {}}
    mono, runs = {}, {}
    for h in steps:
        case = make_case(h, duration=duration)
        mo = monolithic(case, duration)
        mono[h] = mo
        dyn = float(np.sqrt(np.mean((mo["F"][mo["t"] >= t_settle] - mo["F_static"]) ** 2)))
        res["mono"][h] = {"wall_s": mo["wall"], "dyn_rms_N": dyn}
        if verbose:
            print(f"h = {h:g}: monolithic {mo['wall']:.1f} s, dynamic rms {dyn:.0f} N", flush=True)
        todo = [(label, alg, iface, None, mo) for label, alg, iface in algos]
        if h > 1.0001e-4 and any(iface for _, _, iface in algos):
            mo_m = monolithic(case, duration, h_max=h)
            todo.append((MATCHED, "gauss-seidel", True, h, mo_m))
        for label, alg, iface, hm, ref in todo:
            c = cosim(case, alg, iface, fmu_root, duration, h_max=hm)
            runs[(label, h)] = c
            k = min(len(c["t"]), len(ref["t"]))
            err = error_pct(ref["t"][:k], c["F"][:k], ref["F"][:k], ref["F_static"], t_settle)
            if c["error"] or len(c["t"]) < len(ref["t"]):
                err = math.inf
            res["cosim"].setdefault(label, {})[h] = {"err_pct": err, "wall_s": c["wall"], "sweeps": c["sweeps"],
                                                     "error": c["error"]}
            if verbose:
                print(f"   {label:44s} err {err:9.4g} %  wall {c['wall']:6.1f} s  sweeps/step {c['sweeps']:.2f}"
                      + (f"  STOPPED: {c['error'][:150]}" if c["error"] else ""), flush=True)
    # against the finest monolithic run, at the coarse step's times
    hf = steps[0]
    ref = mono[hf]

    def vs_finest(h, F, t):
        stride = int(round(h / hf))
        Fr = ref["F"][::stride][:len(t)]
        return error_pct(t, F[:len(Fr)], Fr[:len(t)], ref["F_static"], t_settle)

    for h in steps:
        res["mono"][h]["err_vs_finest_pct"] = vs_finest(h, mono[h]["F"], mono[h]["t"])
        res["mono"][h]["dyn_rms_rel_finest"] = res["mono"][h]["dyn_rms_N"] / res["mono"][hf]["dyn_rms_N"] - 1
    for (label, h), c in runs.items():
        e = vs_finest(h, c["F"], c["t"]) if not c["error"] and len(c["t"]) == len(mono[h]["t"]) else math.inf
        res["cosim"][label][h]["err_vs_finest_pct"] = e
    if save:
        np.savez_compressed(save, **{f"mono_{h:g}_F": m["F"] for h, m in mono.items()},
                            **{f"{label}|{h:g}|F": c["F"] for (label, h), c in runs.items()})
    return res


def table_md(res: dict) -> str:
    steps = sorted(res["steps"])
    fmt = lambda e: "unstable/failed" if not math.isfinite(e) else (f"{e:.3g}" if e < 1e4 else f"{e:.2e}")  # noqa
    row = lambda label, key: (f"| {label} | " + " | ".join(  # noqa
        fmt(res["cosim"][label][h][key]) if h in res["cosim"][label] else "=" for h in steps) + " |")
    head = ["| algorithm | " + " | ".join(f"h = {h:g} s" for h in steps) + " |", "|---|" + "---|" * len(steps)]
    lines = [f"Setup: one car 'T', 50 km/h, EN ISO 3095 limit roughness (seed 1), {res['duration_s']} s from static "
             f"equilibrium, errors over t >= {res['t_settle_s']} s, all wheels, end-of-step contact force. "
             f"Dynamic force rms (monolithic, finest step): {res['mono'][steps[0]]['dyn_rms_N']:.0f} N.", "",
             "**Coupling error** rms(F_cosim - F_mono) / rms(F_mono - F_static), %, against the monolithic solver on "
             "the same Green's function table (rail internal step = h). '=': same as the row above it (h <= h_max).",
             ""] + head
    for label in res["cosim"]:
        lines.append(row(label, "err_pct"))
    lines += ["", f"**Total error** against the finest monolithic run (h = {steps[0]:g} s), % of the dynamic rms:", ""]
    lines += head + [row(label, "err_vs_finest_pct") for label in res["cosim"]]
    lines.append("| monolithic | " + " | ".join(fmt(res["mono"][h]["err_vs_finest_pct"]) for h in steps) + " |")
    lines += ["", "Wall time (s), 0.6 s simulated, 2 shared cores:", ""] + head
    for label in res["cosim"]:
        lines.append(f"| {label} | " + " | ".join(f"{res['cosim'][label][h]['wall_s']:.1f}" if h in res["cosim"][label]
                                                  else "" for h in steps) + " |")
    lines.append("| monolithic | " + " | ".join(f"{res['mono'][h]['wall_s']:.1f}" for h in steps) + " |")
    lines += ["", f"**Monolithic self-convergence** against h = {steps[0]:g} s:", "", head[0], head[1],
              "| rms difference, % of dyn. rms | " + " | ".join(f"{res['mono'][h]['err_vs_finest_pct']:.3g}"
                                                             for h in steps) + " |",
              "| dynamic rms (N) | " + " | ".join(f"{res['mono'][h]['dyn_rms_N']:.0f}" for h in steps) + " |",
              "| dynamic rms vs finest, % | " + " | ".join(f"{100 * res['mono'][h]['dyn_rms_rel_finest']:+.2f}"
                                                        for h in steps) + " |"]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# The contact-in-track form (railcosim.jobs.contact_form): plain Jacobi and Gauss-Seidel, no interface
# variables. The rail keeps its internal step dt = min(h, 1e-4 s) whatever the communication step
# h (a whole number of internal steps), so the reference is the monolithic solver at dt on the
# same table, sampled at the communication points.
# ----------------------------------------------------------------------------------------------
CONTACT_ALGOS = ("jacobi", "gauss-seidel")


def contact_cosim(case: dict, algorithm: str, h: float, fmu_root: Path, duration: float) -> dict:
    """One co-simulation of the contact form through the project master; records F_end, F, u, obs.u."""
    from railcosim.fmus.build import contact_steps, stamp
    from railcosim.jobs.contact_form import ensure_contact_fmus, master_for
    from railcosim.fmi import Slave
    from railcosim.coupling.master import Recorder

    case = dict(case, coupling={"form": "contact", "step_s": h})
    dt, h = contact_steps(case)
    paths = ensure_contact_fmus(case, Path(fmu_root) / f"contact_{stamp(case, ('CurvedRailTrackContact',))}")
    rail, veh = Slave.load("rail", paths["rail"]), Slave.load("vehicle", paths["vehicle"])
    n = sum(1 for name in rail.vrs if name.startswith("z_wheel["))
    m = master_for(rail, veh, algorithm, h)
    rec = Recorder([("rail", f"F_end[{i}]") for i in range(1, n + 1)] + [("rail", f"F[{i}]") for i in range(1, n + 1)]
                   + [("rail", f"u[{i}]") for i in range(1, n + 1)] + [("rail", "obs.u")])
    t0 = time.perf_counter()
    rep = m.run(duration, rec)
    wall = time.perf_counter() - t0
    r = rec.result()
    return {"t": r["time_s"], "F": np.array([r[f"rail.F_end[{i}]"] for i in range(1, n + 1)]).T,
            "F_mean": np.array([r[f"rail.F[{i}]"] for i in range(1, n + 1)]).T, "wall": wall, "error": rep.error,
            "steps": rep.steps, "dt": dt}


def contact_study(steps, duration: float = 0.6, t_settle: float = 0.1, fmu_root: Path | None = None,
                  verbose: bool = True) -> dict:
    """Coupling error of the contact form (Jacobi, Gauss-Seidel) at each communication step."""
    fmu_root = Path(fmu_root or tempfile.mkdtemp(prefix="contact_fmus_"))
    res = {"steps": sorted(steps), "duration_s": duration, "t_settle_s": t_settle, "cosim": {}, "mono": {}}
    mono = {}
    for h in sorted(steps):
        dt = min(h, 1e-4)
        if dt not in mono:
            mono[dt] = monolithic(make_case(dt, duration=duration), duration)
            if verbose:
                print(f"monolithic dt = {dt:g}: {mono[dt]['wall']:.1f} s", flush=True)
        ref = mono[dt]
        case = make_case(dt, duration=duration)
        for alg in CONTACT_ALGOS:
            c = contact_cosim(case, alg, h, fmu_root, duration)
            stride = int(round(h / ref["dt"]))
            Fr = ref["F"][::stride]
            k = min(len(c["t"]), len(Fr))
            err = error_pct(c["t"][:k], c["F"][:k], Fr[:k], ref["F_static"], t_settle)
            if c["error"] or len(c["t"]) < len(Fr):
                err = math.inf
            res["cosim"].setdefault(alg, {})[h] = {"err_pct": err, "wall_s": c["wall"], "error": c["error"]}
            if verbose:
                print(f"   h = {h:g} {alg:14s} err {err:9.4g} %  wall {c['wall']:6.2f} s"
                      + (f"  STOPPED: {c['error'][:150]}" if c["error"] else ""), flush=True)
    return res


def contact_table_md(res: dict) -> str:
    steps = res["steps"]
    fmt = lambda e: "unstable/failed" if not math.isfinite(e) else f"{e:.3g}"  # noqa
    head = ["| algorithm | " + " | ".join(f"h = {h:g} s" for h in steps) + " |", "|---|" + "---|" * len(steps)]
    lines = [f"Contact-in-track form, one car 'T', 50 km/h, EN ISO 3095 limit roughness (seed 1), {res['duration_s']} s "
             f"from static equilibrium, errors over t >= {res['t_settle_s']} s, all wheels, end-of-step contact force "
             f"(rail F_end) against the monolithic solver at the rail's internal step min(h, 1e-4 s); % of the "
             f"dynamic rms.", ""] + head
    for alg, row in res["cosim"].items():
        lines.append(f"| {alg} | " + " | ".join(fmt(row[h]["err_pct"]) for h in steps) + " |")
    lines += ["", "Wall time (s):", ""] + head
    for alg, row in res["cosim"].items():
        lines.append(f"| {alg} | " + " | ".join(f"{row[h]['wall_s']:.2f}" for h in steps) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="2.5e-5,5e-5,1e-4,2e-4,5e-4,1e-3")
    ap.add_argument("--duration", type=float, default=0.6)
    ap.add_argument("--settle", type=float, default=0.1)
    ap.add_argument("--fmu-root", default=None)
    ap.add_argument("--out", default=None, help="table file (default bench/coupling_table.md, "
                                                "bench/coupling_table_contact.md with --form contact)")
    ap.add_argument("--form", choices=("force", "contact"), default="force", help="coupling form")
    ap.add_argument("--plain", action="store_true", help="force form: only plain jacobi and gauss-seidel (no "
                                                         "interface variables, no rollback)")
    ap.add_argument("--interface", action="store_true", help="force form: only gauss-seidel with the interface "
                                                             "model (and its matched row above 1e-4 s)")
    a = ap.parse_args(argv)
    steps = [float(x) for x in a.steps.split(",")]
    if a.form == "contact":
        res = contact_study(steps, a.duration, a.settle, a.fmu_root)
        md = contact_table_md(res)
        print(md)
        out = Path(a.out or Path(__file__).with_name("coupling_table_contact.md"))
        out.write_text("# Coupling study: the contact-in-track form\n\n" + md)
        out.with_suffix(".json").write_text(json.dumps(res, indent=1, default=str))
        return
    a.out = a.out or str(Path(__file__).with_name("coupling_table.md"))
    algos = ALGOS[:2] if a.plain else ALGOS[2:3] if a.interface else ALGOS
    res = study(steps, a.duration, a.settle, a.fmu_root, algos=algos,
                save=Path(a.out).with_suffix(".npz"))
    md = table_md(res)
    print(md)
    out = Path(a.out)
    notes = ""
    if out.exists() and "\n## Reading the table" in out.read_text():   # keep the hand-written analysis
        notes = "\n## Reading the table" + out.read_text().split("\n## Reading the table", 1)[1]
    out.write_text("# Coupling study (issue 6)\n\n" + md + notes)
    Path(a.out).with_suffix(".json").write_text(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
