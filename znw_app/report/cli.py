"""``znw report``: the thesis comparison report (see :mod:`znw_app.report.build`), or, with ``--arm ARM
--moves FILE`` or ``--sweep DIR``, the same kind of report for any arm (:mod:`znw_app.report.arm_build`).

``--moves`` first runs the sweep into ``OUT/sweep/`` (resumable: run the command again after an
interruption), then writes the report from its table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..exceptions import ArgumentError
from ..arguments import add_emtc_start_arguments, check_emtc_starts, parse_numbers
from .build import build_report
from .closed_loop import ClosedLoopOptions

__all__ = ["add_report_command", "DEFAULT_OUT"]

#: Default output folder, relative to the current directory.
DEFAULT_OUT = "znw-report"


def add_report_command(sub: Any) -> None:
    """Add ``report`` to the ``znw`` subparsers ``sub``."""
    p = sub.add_parser("report", help="comparison report (thesis cases, or any arm with --arm/--sweep): index.md, "
                                      "index.html, results.json, figures")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder (default ./{DEFAULT_OUT}/; the repository's copies: reports/thesis, reports/ur5)")
    p.add_argument("--fast", action="store_true", help="thesis report, CI mode: no mesh-independence study (same numbers otherwise)")
    p.add_argument("--cases", nargs="+", metavar="ID", help="thesis case ids to include (default: all; see urdf/cases.toml)")
    p.add_argument("--no-embed", action="store_false", dest="embed",
                   help="link the figures (figures/*.png) from index.html instead of embedding them as base64")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--no-closed-loop", action="store_false", dest="closed_loop",
                   help="thesis report: leave out the closed-loop section (2R case 1 under model mismatch, Monte Carlo)")
    p.add_argument("--closed-loop-runs", type=int, metavar="N", default=None,
                   help=f"thesis report: Monte Carlo runs of the closed-loop section (default "
                        f"{ClosedLoopOptions().runs}; benchmarks/closed_loop.py gives the 100-run table)")
    p.add_argument("--workers", type=int, metavar="K",
                   help="worker processes (default: one per CPU; thesis report: 1 runs every case in this process)")
    g = p.add_argument_group("arm report (instead of the thesis cases)")
    g.add_argument("--arm", help="arm to study (thesis name, URDF path or example-robot-data robot); needs --moves")
    g.add_argument("--moves", metavar="FILE", help="moves file (CSV or JSON lines of q0, qf; see `znw sweep --help`)")
    g.add_argument("--sweep", metavar="DIR", help="report on a finished `znw sweep --out DIR` instead, or on a folder "
                   "of such sweep folders (one study each, optional note.md; see znw_app.report.arm_studies)")
    g.add_argument("--methods", default="znw,toppra", metavar="M1,M2", help="with --moves: methods (default znw,toppra)")
    g.add_argument("--detail", nargs="+", default=[], metavar="MOVE",
                   help="moves given a section each (move id or label)")
    g.add_argument("--note", action="append", default=[], metavar="TEXT", help="a paragraph for the introduction")
    g.add_argument("--joints", nargs="+", metavar="NAME", help="moving joints; the others are locked")
    g.add_argument("--lock", nargs="+", metavar="NAME=VALUE", help="values of locked joints, rad or m")
    g.add_argument("--effort", nargs="+", metavar="T", help="torque/force bounds, N·m or N")
    g.add_argument("--velocity-limit", nargs="+", metavar="V", dest="velocity_limit", help="velocity limits, rad/s or m/s")
    g.add_argument("--gravity", metavar="G", help="gravity magnitude along world -z, m/s²")
    g.add_argument("--no-velocity-limits", action="store_false", dest="velocity_limits",
                   help="torque bounds only (default: also the velocity limits)")
    g.add_argument("--qf", nargs="+", metavar="Q", help="target of the moves that give none (default zeros)")
    add_emtc_start_arguments(g)
    p.set_defaults(handler=_run_report)


def _say(args: argparse.Namespace) -> Any:
    def progress(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)
    return progress


def _run_arm_report(args: argparse.Namespace) -> int:
    from .arm_build import build_arm_report  # noqa: PLC0415 - pyarrow only for arm reports

    if args.fast or args.cases or args.closed_loop_runs is not None:
        raise ArgumentError("--fast/--cases/--closed-loop-runs: thesis report options; drop them with --arm/--sweep")
    out = Path(args.out)
    sweep_dir = Path(args.sweep) if args.sweep else out / "sweep"
    if args.moves:
        if not args.arm:
            raise ArgumentError("--moves: give the arm too, e.g. --arm ur5 --moves moves.csv")
        from ..sweep.arm_spec import ArmSpec  # noqa: PLC0415
        from ..sweep.executor import make_executor  # noqa: PLC0415
        from ..sweep.methods import MethodOptions, check_methods  # noqa: PLC0415
        from ..sweep.moves import file_moves  # noqa: PLC0415
        from ..sweep.runner import run_sweep  # noqa: PLC0415

        methods = check_methods([m.strip() for m in args.methods.split(",") if m.strip()])
        check_emtc_starts(args.emtc_starts)
        spec = ArmSpec.from_args(argparse.Namespace(arm=args.arm, joints=args.joints, lock=args.lock, effort=args.effort,
                                                    velocity_limit=args.velocity_limit, gravity=args.gravity))
        arm = spec.load()
        for note in arm.notes:
            print(f"znw: note: {note}", file=sys.stderr)
        qf = parse_numbers(args.qf, "--qf")
        total = sum(1 for _ in file_moves(args.moves, qf))
        with make_executor(args.workers) as ex:
            run_sweep(sweep_dir, spec, methods, file_moves(args.moves, qf), executor=ex,
                      source={"kind": "file", "path": Path(args.moves).name, "qf": qf},
                      options=MethodOptions(velocity_limits=args.velocity_limits, emtc_starts=args.emtc_starts),
                      total=total,
                      chunk_size=1, progress=not args.quiet, say=_say(args))
    elif args.arm:
        raise ArgumentError("--arm: give the moves with --moves FILE (or report on a finished sweep with --sweep DIR)")
    build_arm_report(out, sweep_dir, detail=args.detail, embed=args.embed, notes=args.note, progress=_say(args))
    print(out / "index.html")
    return 0


def _run_report(args: argparse.Namespace) -> int:
    if args.arm or args.moves or args.sweep:
        return _run_arm_report(args)
    closed_loop: bool | ClosedLoopOptions = args.closed_loop
    if args.closed_loop_runs is not None:
        if not args.closed_loop:
            raise ArgumentError("--closed-loop-runs: drop it with --no-closed-loop")
        closed_loop = ClosedLoopOptions(runs=args.closed_loop_runs)
    results = build_report(Path(args.out), args.cases, fast=args.fast, progress=_say(args), embed=args.embed,
                           workers=args.workers, closed_loop=closed_loop)
    failed = [c["id"] for c in results["cases"] if not c["verification"]["passed"]]
    print(f"{Path(args.out) / 'index.html'}")
    if failed:
        print(f"znw report: verification failed for {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
