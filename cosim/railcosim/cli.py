"""Command line: ``curvedrail <subcommand> ...`` (``--help`` on each).

Exit codes: 0 success; 2 invalid input (one line on stderr naming the parameter, its value and
what is valid; nothing computed, no output folder made); 3 the job ran and failed (a
co-simulation stopped early, a sweep point failed, an unexpected error). Every sub-command
checks all of its input (flags, every key of the case file, the sweep table, the files named)
before it computes anything: see docs/cli.md.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from curvedrail._validate import ParameterError

from . import cases


class _UsageError(Exception):
    """A command line that argparse cannot parse (the message is the one line to print)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) raised instead of exiting."""

    def error(self, message):
        m = re.fullmatch(r"argument ([^:]+): ('.*)", message, re.S)
        if m:                                            # from _number/_integer: "--step = 'x' is invalid: ..."
            message = f"{m.group(1).split('/')[-1]} = {m.group(2)}"
        raise _UsageError(f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: must be a number") from None


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: must be an integer") from None


def _out_file(flag: str, path: Path, suffixes) -> None:
    """An output file: the wanted suffix, not a folder, in a folder that exists or can be made."""
    if path.suffix.lower() not in suffixes:
        raise ParameterError(f"{flag} = {str(path)!r} is invalid: must be a file ending in {' or '.join(suffixes)}")
    if path.is_dir():
        raise ParameterError(f"{flag} = {str(path)!r} is invalid: is a folder, must be a file")
    _makeable(flag, path, path.parent)


def _out_dir(flag: str, path: Path) -> None:
    """An output folder: a folder or nothing yet, somewhere a folder can be made."""
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{flag} = {str(path)!r} is invalid: is a file, must be a folder")
    _makeable(flag, path, path)


def _makeable(flag: str, path: Path, folder: Path) -> None:
    for up in [folder, *folder.absolute().parents]:
        if up.exists():
            if not up.is_dir() or not os.access(up, os.W_OK | os.X_OK):
                raise ParameterError(f"{flag} = {str(path)!r} is invalid: {str(up)!r} is not a writable folder")
            return


def _image_suffixes() -> tuple[str, ...]:
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(f".{k}" for k in FigureCanvasBase.get_supported_filetypes())


def _load(args) -> dict:
    return args.case if isinstance(args.case, dict) else cases.load_case(args.case)


def _check_receptance(args) -> None:
    case = _load(args)
    cases.check_keys(case)
    cases.check_track(case)
    s = cases.receptance_settings(case, args.f_min, args.f_max, args.n, args.load_position, args.response_offsets)
    f_max = max(float(s.frequency_Hz.max()), 100.0)
    if "lateral" in (args.load, args.response):
        cases.check_track3d(case, f_max)
    if cases.track_kind(case) == "finite":      # the mesh of the beam the job builds (receptance.compute)
        cases.check_beam_elements(cases.beam_from(case, f_max_Hz=f_max))
    _out_file("--out", args.out, (".csv",))
    if args.plot is not None:
        _out_file("--plot", args.plot, _image_suffixes())
    args.case = case


def _check_moving_load(args) -> None:
    from .jobs.moving_job import check_moving_load

    case = _load(args)
    check_moving_load(case, args.speed, args.load, args.receiver, args.train, args.f_max, args.lateral_load)
    _out_file("--out", args.out, (".csv",))
    if args.plot is not None:
        _out_file("--plot", args.plot, _image_suffixes())
    args.case = case


def _check_build_fmus(args) -> None:
    from .jobs.simulate import check_simulation

    case = _load(args)
    form = getattr(args, "form", None)
    for f in ((None,) if form is None else ("force", "contact") if form == "both" else (form,)):
        check_simulation(case, form=f, flags={"algorithm": "[simulation] algorithm"})
    _out_dir("--out", args.out)
    args.case = case


def _check_simulate(args) -> None:
    from .jobs.simulate import check_simulation

    if args.case is None:                     # demo
        if getattr(args, "lateral", False) and getattr(args, "two_rails", False):
            raise cases.ParameterError("--lateral and --two-rails are invalid together: the demo runs one of them "
                                       "(both rails in both planes: [fmu] lateral = true in a copy of "
                                       "metro_r400_two_rails, docs/two-rails.md)")
        args.case = ("metro_r400_lateral" if getattr(args, "lateral", False) else
                     "metro_r400_two_rails" if getattr(args, "two_rails", False) else "metro_r400")
    case = _load(args)
    check_simulation(case, args.algorithm, args.step, args.duration, args.substeps, args.record_every,
                     form=getattr(args, "form", None))
    _out_dir("--out", args.out)
    args.case = case


def _check_sweep(args) -> None:
    from .jobs.sweep import check_sweep

    case = _load(args)
    check_sweep(case, args.sweep, args.workers, args.step, args.duration, args.algorithm, args.record_every)
    _out_dir("--out", args.out)
    args.case = case


def _receptance(args) -> int:
    from .jobs.receptance import run_receptance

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
    p.add_argument("--f-min", type=_number, help="lowest frequency, Hz")
    p.add_argument("--f-max", type=_number, help="highest frequency, Hz")
    p.add_argument("--n", type=_integer, help="number of frequencies")
    p.add_argument("--load-position", help="'support', 'midspan' or a distance in m (periodic: from a support; finite: from the left end)")
    p.add_argument("--response-offsets", type=_number, nargs="+", metavar="DX",
                   help="response positions relative to the load, m (0 = point receptance)")
    p.add_argument("--load", choices=("force", "lateral", "torque"), default="force",
                   help="unit vertical force, lateral force at the head (outward) or torque")
    p.add_argument("--response", choices=("w", "lateral", "phi"), default="w",
                   help="vertical displacement, lateral displacement of the head (outward) or twist")
    p.set_defaults(func=_receptance, check=_check_receptance)


def _build_fmus(args) -> int:
    from .jobs.build_fmus import build_fmus

    forms = None if args.form is None else (["force", "contact"] if args.form == "both" else [args.form])
    paths = build_fmus(args.case, args.out, ship_greens=not args.no_greens, forms=forms)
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
    p.add_argument("--form", choices=("force", "contact", "both"),
                   help="coupling form: 'force' (CurvedRailTrack, MetroTrain), 'contact' (CurvedRailTrackContact, "
                        "MetroTrainContact: the contact in the rail FMU, for any fixed-step master) or both "
                        "(default: the case's coupling.form)")
    p.set_defaults(func=_build_fmus, check=_check_build_fmus)


def _moving_load(args) -> int:
    from .jobs.moving_job import run_moving_load

    res = run_moving_load(args.case, args.out, args.plot, args.speed, args.load, args.receiver, args.train, args.f_max,
                          args.lateral_load)
    print(res.summary())
    return 0


def _add_moving_load(sub):
    p = sub.add_parser("moving-load", help="response to constant loads moving over the track (no vehicle)",
                       description="Periodic track: fixed-receiver response to moving wheel loads (closed-form cell sum). "
                                   "Finite beam: the Yang et al. (2001) moving-load problem.")
    p.add_argument("case", help="shipped case name or a TOML file")
    p.add_argument("--out", required=True, type=Path, help="CSV file (a .json is written beside it)")
    p.add_argument("--plot", type=Path, help="PNG: displacement and twist against time and load position")
    p.add_argument("--speed", type=_number, help="speed, m/s (default: the case's)")
    p.add_argument("--load", type=_number, help="load per wheel, N, downward (default: the case's static wheel load)")
    p.add_argument("--receiver", type=_number, help="receiver position, m (default: the case's observation point)")
    p.add_argument("--train", action="store_true", help="periodic track: every wheel of the case's train")
    p.add_argument("--f-max", type=_number, help="periodic track: highest frequency, Hz")
    p.add_argument("--lateral-load", type=_number,
                   help="periodic track: also a lateral force per wheel at the top of the head, N, outward; "
                        "the rail in both planes, with a lateral_receiver_m column")
    p.set_defaults(func=_moving_load, check=_check_moving_load)


def _simulate(args) -> int:
    from .jobs.simulate import run_simulation

    res = run_simulation(args.case, args.out, algorithm=args.algorithm, step=args.step, duration=args.duration,
                         record_every=args.record_every, progress=not args.no_progress, substeps=args.substeps,
                         form=args.form, csv=args.csv)
    print(res.summary_text())
    return 0 if res.report.error is None else 3


def _demo(args) -> int:
    if not getattr(args, "two_rails", False):
        return _simulate(args)      # args.case: the metro_r400 case (set by _check_simulate)
    # both rails: the case's design cant (75 mm) and no cant (cant deficiency), side by side
    import copy
    rc, out = 0, args.out
    for sub, cant in (("cant_75mm", None), ("cant_0mm", 0.0)):
        case = copy.deepcopy(args.case)
        if cant is not None:
            case["track"]["cant_m"] = cant
        args.case, args.out = case, out / sub
        print(f"-- {sub}")
        rc = max(rc, _simulate(args))
    return rc


def _add_simulate(sub, name, help_text, with_case=True):
    p = sub.add_parser(name, help=help_text, description=help_text)
    if with_case:
        p.add_argument("case", help="shipped case name or a TOML file")
    p.add_argument("--out", type=Path, required=with_case, default=None if with_case else Path("curvedrail-demo"),
                   help="result folder" + ("" if with_case else " (default: ./curvedrail-demo)"))
    p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel", "iterative", "pipelined"), help="coupling algorithm (default: the case's)")
    p.add_argument("--step", type=_number, help="the rail's internal step, s, and the communication step unless "
                                              "--substeps > 0 (default: the case's)")
    p.add_argument("--substeps", type=_integer, help="communication step in internal steps of the rail, coupled through the "
                                                "substep interface model (gauss-seidel); 0: one (default: the case's)")
    p.add_argument("--duration", type=_number, help="simulated time, s (default: the whole train past the observation point)")
    p.add_argument("--record-every", type=_integer, help="record every N-th internal step (default 1)")
    p.add_argument("--form", choices=("force", "contact"),
                   help="coupling form (default: the case's coupling.form): 'contact' runs the rail FMU with the contact "
                        "inside (plain jacobi or gauss-seidel; --step is then the communication step)")
    p.add_argument("--csv", action="store_true", help="also write results.csv (text; results.h5 is always written)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    if not with_case:
        p.add_argument("--lateral", action="store_true",
                       help="the rail in both planes (metro_r400_lateral: lateral curving forces, the rail head's "
                            "lateral motion; the first run computes its tables, some 9 minutes)")
        p.add_argument("--two-rails", action="store_true",
                       help="both rails of the curve (metro_r400_two_rails: the whole car rolling on the inner and "
                            "the outer rail, with the design cant of 75 mm and without cant, in DIR/cant_75mm and "
                            "DIR/cant_0mm)")
    p.set_defaults(func=_simulate if with_case else _demo, check=_check_simulate, case=None)


def _sweep(args) -> int:
    from .jobs.sweep import run_sweep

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
    p.add_argument("--workers", type=_integer, help="local worker processes, 1 thread each (default: the CPUs, at most the points)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (e.g. tcp://host:8786) instead of a local cluster")
    p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel", "iterative", "pipelined"), help="coupling algorithm (default: the case's)")
    p.add_argument("--step", type=_number, help="communication step, s (default: the case's)")
    p.add_argument("--duration", type=_number, help="simulated time, s (default: the whole train past the observation point)")
    p.add_argument("--record-every", type=_integer, help="record every N-th step (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep, check=_check_sweep)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="curvedrail", description="Curved-rail dynamics for co-simulation.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_receptance(sub)
    _add_moving_load(sub)
    _add_build_fmus(sub)
    _add_simulate(sub, "simulate", "co-simulation of a case: rail FMU + vehicle FMU on fmpy; results, spectra, plots")
    _add_sweep(sub)
    _add_simulate(sub, "demo", "the main job: the paper's metro pass-by (metro_r400), FMUs built if needed", with_case=False)
    return parser


def main(argv=None) -> int:
    """Parse, check every input (exit 2 with one line if one is invalid), run the job. An
    unexpected error while it runs is one line too, exit code 3 (CURVEDRAIL_TRACEBACK=1: raised)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    except SystemExit as exc:                   # --help
        return exc.code if isinstance(exc.code, int) else 0
    t0 = time.perf_counter()
    try:
        args.check(args)
        code = args.func(args)
    except ParameterError as exc:
        print(f"curvedrail {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception as exc:
        if os.environ.get("CURVEDRAIL_TRACEBACK"):
            raise
        print(f"curvedrail {args.command}: failed: {type(exc).__name__}: {' '.join(str(exc).split())} "
              f"(CURVEDRAIL_TRACEBACK=1 shows where)", file=sys.stderr)
        return 3
    print(f"done in {time.perf_counter() - t0:.2f} s")
    return code


def console() -> None:  # pragma: no cover - the console script
    """``curvedrail``: :func:`main`, then a normal exit with its code."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    console()
