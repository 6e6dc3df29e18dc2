"""``znw sweep``: many moves of one arm, solved by several methods, into a resumable Parquet table.

Examples::

    znw sweep two_link_ibm7535 --random 10000 --seed 1 --methods znw --verify engine --out sweep-2r
    znw sweep two_link_ibm7535 --grid=-1.5:1.5:31,-1.5:1.5:31 --methods znw,emtc --out map-2r
    znw sweep ur5 --moves moves.jsonl --methods znw,toppra --csv --out ur5-sweep
    znw sweep ur5 --moves moves.csv --dask tcp://10.0.0.5:8786

Interrupt and run the same command again: finished chunks are kept, the rest is solved.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..arguments import add_arm_arguments, add_emtc_start_arguments, check_emtc_starts, parse_numbers
from ..exceptions import ArgumentError
from .arm_spec import ArmSpec
from .methods import MethodOptions, check_methods, method_names
from .moves import file_moves, grid_moves, grid_size, random_moves

__all__ = ["add_sweep_command", "DEFAULT_OUT", "moves_from_args"]

#: Default output folder, relative to the current directory.
DEFAULT_OUT = "znw-sweep"

_GRID_HELP = ("q0 grid, one item per moving joint: LO:HI:N (N values from LO to HI inclusive; pi arithmetic allowed) "
              "or a fixed VALUE, separated by spaces or commas; write --grid=... when it starts with '-', e.g. "
              "--grid=-pi/2:pi/2:21,-1:1:21")


def add_sweep_command(sub: Any) -> None:
    """Add ``sweep`` to the ``znw`` subparsers ``sub``."""
    p = sub.add_parser("sweep", help="many moves x methods -> a resumable Parquet table (process pool or Dask)",
                       description="Solve many rest-to-rest moves of one arm with several methods; one row per move "
                                   "and method in DIR/results.parquet. Re-running the same command resumes.")
    add_arm_arguments(p, q0=False)  # the moves give q0
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--grid", nargs="+", metavar="SPEC", help=_GRID_HELP)
    src.add_argument("--random", type=int, metavar="N",
                     help="N random q0, uniform in the joint limits clipped to [-pi, pi] rad / [-1, 1] m")
    src.add_argument("--moves", metavar="FILE", help="CSV (header q0,qf[,label]; numbers separated by spaces) or JSON "
                                                     "lines ({\"q0\": [...], \"qf\": [...]}) of moves")
    p.add_argument("--grid-goal", nargs="+", metavar="SPEC", dest="grid_goal",
                   help="with --grid: a qf grid too (same syntax; Cartesian product with the q0 grid)")
    p.add_argument("--random-goal", action="store_true", dest="random_goal", help="with --random: random qf too")
    p.add_argument("--seed", type=int, default=0, help="seed of --random (and of the EMTC random starts)")
    p.add_argument("--methods", default="znw", metavar="M1,M2",
                   help=f"comma-separated methods (default znw; known: {', '.join(method_names())})")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"sweep folder (default ./{DEFAULT_OUT}/)")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, metavar="K", help="local worker processes (default: one per CPU)")
    ex.add_argument("--dask", metavar="ADDRESS", help="run on the dask.distributed scheduler at tcp://HOST:PORT")
    p.add_argument("--csv", action="store_true", help="also write DIR/results.csv")
    p.add_argument("--chunk-size", type=int, dest="chunk_size", metavar="M",
                   help="moves per task and per part file (default 25; 1 with emtc)")
    p.add_argument("--verify", choices=("independent", "engine"), default="independent",
                   help="ZNW check: independent re-simulation (default, ~50 ms a 2R move) or the compiled engine's "
                        "own end state (~5 ms)")
    p.add_argument("--emtc-nodes", type=int, default=100, dest="emtc_nodes", metavar="N", help="EMTC mesh intervals")
    add_emtc_start_arguments(p)
    p.add_argument("--restart", action="store_true", help="discard a previous sweep in DIR instead of resuming it")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_run_sweep)


def moves_from_args(args: argparse.Namespace, n_joints: int, lower: Any, upper: Any,
                    units: list[str]) -> tuple[Any, dict[str, Any], int | None]:
    """``(moves iterator, source description for the manifest, number of moves or None)``."""
    qf = parse_numbers(args.qf, "--qf")
    if qf is not None and len(qf) != n_joints:
        raise ArgumentError(f"--qf: expected {n_joints} values (one per moving joint), got {len(qf)}")
    for name in ("grid", "grid_goal"):
        if getattr(args, name):
            setattr(args, name, [item for tok in getattr(args, name) for item in tok.split(",") if item.strip()])
    if args.grid_goal and not args.grid:
        raise ArgumentError("--grid-goal: goes with --grid")
    if args.random_goal and args.random is None:
        raise ArgumentError("--random-goal: goes with --random")
    if args.grid:
        total = grid_size(args.grid, n_joints, args.grid_goal)
        src = {"kind": "grid", "q0": list(args.grid), "qf": qf, "qf_grid": args.grid_goal}
        return grid_moves(args.grid, n_joints, qf, args.grid_goal), src, total
    if args.random is not None:
        if args.random < 1:
            raise ArgumentError(f"--random: need at least 1 move, got {args.random}")
        src = {"kind": "random", "n": args.random, "seed": args.seed, "qf": qf, "random_goal": bool(args.random_goal)}
        return random_moves(args.random, args.seed, lower, upper, units, qf, args.random_goal), src, args.random
    # a file: count its moves first (one streaming pass) for the bar
    total = sum(1 for _ in file_moves(args.moves, qf))
    src = {"kind": "file", "path": str(args.moves), "qf": qf}
    return file_moves(args.moves, qf), src, total


def _run_sweep(args: argparse.Namespace) -> int:
    methods = check_methods([m.strip() for m in args.methods.split(",") if m.strip()])
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ArgumentError(f"--chunk-size: need at least 1, got {args.chunk_size}")
    check_emtc_starts(args.emtc_starts)
    spec = ArmSpec.from_args(args)
    arm = spec.load()
    for note in arm.notes:
        print(f"znw: note: {note}", file=sys.stderr)
    moves, source, total = moves_from_args(args, arm.n, arm.q_lower, arm.q_upper, list(arm.units()))
    chunk = args.chunk_size or (1 if "emtc" in methods else 25)
    opt = MethodOptions(velocity_limits=args.velocity_limits, verify=args.verify, emtc_nodes=args.emtc_nodes,
                        emtc_starts=args.emtc_starts, seed=args.seed)
    from .executor import make_executor  # noqa: PLC0415 - pyarrow/tqdm only when sweeping
    from .runner import run_sweep  # noqa: PLC0415

    with make_executor(args.workers, args.dask) as ex:
        summary = run_sweep(args.out, spec, methods, moves, executor=ex, source=source, options=opt, total=total,
                            chunk_size=chunk, restart=args.restart, csv_copy=args.csv, progress=not args.quiet,
                            say=lambda m: print(m, file=sys.stderr, flush=True))
    print(f"{summary.out / 'results.parquet'}: {summary.rows} rows, {summary.moves_computed} of {summary.moves_total} "
          f"moves solved in this run, {summary.wall_time_s:.1f} s")
    for method, counts in summary.status_counts.items():
        print(f"  {method}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])))
    return 0
