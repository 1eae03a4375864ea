"""Command line: ``curvedrail <subcommand> ...`` (``--help`` on each). Exit code 0 only on success."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from curvedrail._validate import ParameterError

from . import cases


def _receptance(args) -> int:
    from .receptance import run_receptance

    out = run_receptance(args.case, args.out, plot=args.plot, f_min=args.f_min, f_max=args.f_max,
                         n=args.n, load_position=args.load_position, response_offsets=args.response_offsets,
                         load=args.load, response=args.response)
    print(out.summary())
    return 0


def _add_receptance(sub):
    p = sub.add_parser("receptance", help="point and transfer receptances of a case's track",
                       description="Receptance H(x, xi, f) of the case's track: periodic (Floquet) or finite beam.")
    p.add_argument("case", help=f"shipped case name ({', '.join(cases.shipped_cases())}) or a TOML file")
    p.add_argument("--out", required=True, type=Path, help="CSV file to write (a .json with the settings is written beside it)")
    p.add_argument("--plot", type=Path, help="PNG file: log-log magnitude and phase")
    p.add_argument("--f-min", type=float, help="lowest frequency, Hz")
    p.add_argument("--f-max", type=float, help="highest frequency, Hz")
    p.add_argument("--n", type=int, help="number of frequencies")
    p.add_argument("--load-position", help="'support', 'midspan' or a distance in m (periodic: from a support; finite: from the left end)")
    p.add_argument("--response-offsets", type=float, nargs="+", metavar="DX",
                   help="response positions relative to the load, m (0 = point receptance)")
    p.add_argument("--load", choices=("force", "torque"), default="force", help="unit vertical force or unit torque")
    p.add_argument("--response", choices=("w", "phi"), default="w", help="vertical displacement or twist")
    p.set_defaults(func=_receptance)


def _build_fmus(args) -> int:
    from .fmus import build_fmus

    paths = build_fmus(args.case, args.out, ship_greens=not args.no_greens)
    for kind, path in paths.items():
        print(f"wrote {path}")
    return 0


def _add_build_fmus(sub):
    p = sub.add_parser("build-fmus", help="build the rail FMU (and the vehicle FMU) of a case",
                       description="Writes DIR/CurvedRailTrack.fmu and DIR/MetroTrain.fmu for the case's track and train.")
    p.add_argument("case", help="shipped case name or a TOML file")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--no-greens", action="store_true",
                   help="do not compute and ship the Green's function tables (the FMU computes them at initialisation)")
    p.set_defaults(func=_build_fmus)


def _moving_load(args) -> int:
    from .moving_job import run_moving_load

    res = run_moving_load(args.case, args.out, args.plot, args.speed, args.load, args.receiver, args.train, args.f_max)
    print(res.summary())
    return 0


def _add_moving_load(sub):
    p = sub.add_parser("moving-load", help="response to constant loads moving over the track (no vehicle)",
                       description="Periodic track: fixed-receiver response to moving wheel loads (closed-form cell sum). "
                                   "Finite beam: the Yang et al. (2001) moving-load problem.")
    p.add_argument("case", help="shipped case name or a TOML file")
    p.add_argument("--out", required=True, type=Path, help="CSV file (a .json is written beside it)")
    p.add_argument("--plot", type=Path, help="PNG: displacement and twist against time and load position")
    p.add_argument("--speed", type=float, help="speed, m/s (default: the case's)")
    p.add_argument("--load", type=float, help="load per wheel, N, downward (default: the case's static wheel load)")
    p.add_argument("--receiver", type=float, help="receiver position, m (default: the case's observation point)")
    p.add_argument("--train", action="store_true", help="periodic track: every wheel of the case's train")
    p.add_argument("--f-max", type=float, help="periodic track: highest frequency, Hz")
    p.set_defaults(func=_moving_load)


def _simulate(args) -> int:
    from .simulate import run_simulation

    res = run_simulation(args.case, args.out, algorithm=args.algorithm, step=args.step, duration=args.duration,
                         record_every=args.record_every, progress=not args.no_progress, substeps=args.substeps)
    print(res.summary_text())
    return 0 if res.report.error is None else 3


def _demo(args) -> int:
    args.case = "metro_r400"
    return _simulate(args)


def _add_simulate(sub, name, help_text, with_case=True):
    p = sub.add_parser(name, help=help_text, description=help_text)
    if with_case:
        p.add_argument("case", help="shipped case name or a TOML file")
    p.add_argument("--out", type=Path, required=with_case, default=None if with_case else Path("curvedrail-demo"),
                   help="result folder" + ("" if with_case else " (default: ./curvedrail-demo)"))
    p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel", "iterative", "pipelined"), help="coupling algorithm (default: the case's)")
    p.add_argument("--step", type=float, help="the rail's internal step, s, and the communication step unless "
                                              "--substeps > 0 (default: the case's)")
    p.add_argument("--substeps", type=int, help="communication step in internal steps of the rail, coupled through the "
                                                "substep interface model (gauss-seidel); 0: one (default: the case's)")
    p.add_argument("--duration", type=float, help="simulated time, s (default: the whole train past the observation point)")
    p.add_argument("--record-every", type=int, help="record every N-th internal step (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_simulate if with_case else _demo)


def _sweep(args) -> int:
    from .sweep import run_sweep

    res = run_sweep(args.case, args.out, sweep=args.sweep, workers=args.workers, scheduler=args.scheduler,
                    step=args.step, duration=args.duration, algorithm=args.algorithm,
                    record_every=args.record_every, progress=not args.no_progress)
    print(res.summary_text())
    return 0 if not res.failed else 3


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="parameter study: every point of a [sweep] an independent co-simulation on Dask",
                       description="Runs every point of the case's [sweep] table (or --sweep FILE) as a co-simulation "
                                   "on Dask distributed; DIR/points/<key>/ per point, DIR/summary.csv, DIR/sweep_*.png. "
                                   "Points already done in DIR are skipped; exit code 3 if a point failed.")
    p.add_argument("case", help="shipped case name or a TOML file")
    p.add_argument("--out", required=True, type=Path, help="result folder")
    p.add_argument("--sweep", type=Path, help="TOML file with the [sweep] table (default: the case's own)")
    p.add_argument("--workers", type=int, help="local worker processes, 1 thread each (default: the CPUs, at most the points)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (e.g. tcp://host:8786) instead of a local cluster")
    p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel", "iterative", "pipelined"), help="coupling algorithm (default: the case's)")
    p.add_argument("--step", type=float, help="communication step, s (default: the case's)")
    p.add_argument("--duration", type=float, help="simulated time, s (default: the whole train past the observation point)")
    p.add_argument("--record-every", type=int, help="record every N-th step (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="curvedrail", description="Curved-rail dynamics for co-simulation.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_receptance(sub)
    _add_moving_load(sub)
    _add_build_fmus(sub)
    _add_simulate(sub, "simulate", "co-simulation of a case: rail FMU + vehicle FMU on fmpy; results, spectra, plots")
    _add_sweep(sub)
    _add_simulate(sub, "demo", "the main job: the paper's metro pass-by (metro_r400), FMUs built if needed", with_case=False)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    try:
        code = args.func(args)
    except ParameterError as exc:
        print(f"curvedrail {args.command}: error: {exc}", file=sys.stderr)
        return 2
    print(f"done in {time.perf_counter() - t0:.2f} s")
    return code


def console() -> None:  # pragma: no cover - the console script
    """``curvedrail``: :func:`main`, then leave without the interpreter's finalisation. Results,
    logs and plots are written and closed by then; tearing down a process that hosted pythonfmu
    FMUs has aborted now and then at exit (glibc: "corrupted double-linked list"; see README,
    "Known issues"), which would turn a finished run into exit code 134."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
