"""The ZNW layer of the command line: ``znw solve`` and ``znw arms``.

The ``znw`` console script is :func:`ocp.cli.main`, which extends :func:`build_parser` with the
upper-layer commands (``ocp``, ``compare``, ``report``); this module never imports :mod:`ocp`.
:func:`main` here runs the ZNW commands alone.

Bad input exits with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence

import numpy as np

from .arm import available_arms, load_arm
from .exceptions import ZnwError
from .result import ZnwResult
from .solver import solve_znw

__all__ = ["main", "build_parser", "format_result", "ERROR_PACKAGES"]

#: Packages whose ``*Error`` exceptions are bad input: reported in one line, exit status 2.
ERROR_PACKAGES: set[str] = {"znw_pin"}


def _floats(values: Sequence[str] | None) -> list[float] | None:
    if values is None:
        return None
    out = []
    for v in values:
        try:
            out.append(float(eval(v, {"__builtins__": {}}, {"pi": np.pi})) if "pi" in v else float(v))
        except Exception as exc:  # noqa: BLE001
            raise ZnwError(f"expected a number (or an expression of pi), got {v!r}") from exc
    return out


def _add_arm_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("arm", help="thesis arm name, URDF path or example-robot-data robot (see `znw arms`)")
    p.add_argument("--q0", nargs="+", required=True, metavar="Q", help="start configuration, rad or m (accepts pi/4)")
    p.add_argument("--qf", nargs="+", metavar="Q", help="target configuration, rad or m (default: zeros)")
    p.add_argument("--joints", nargs="+", metavar="NAME", help="moving joints; the others are locked at neutral")
    p.add_argument("--effort", nargs="+", metavar="T", help="torque/force bounds, N·m or N: one for all or one per joint")
    p.add_argument("--gravity", type=float, metavar="G", help="gravity magnitude along world -z, m/s² (thesis: 9.8)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="znw", description="Zero-net-work near-minimum-time motions on Pinocchio.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("solve", help="ZNW switching positions for a rest-to-rest motion")
    _add_arm_args(p)
    p.add_argument("--method", choices=("root", "thesis"), default="root", help="root finder (default) or the thesis' grid search")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of a summary")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure of q, q̇, τ and the work per link")

    sub.add_parser("arms", help="list the arms that can be loaded by name")

    return parser


def format_result(r: ZnwResult, units: Sequence[str]) -> str:
    lines = [f"ZNW ({r.method}) on {r.arm}: {r.status}" + (f" — {r.message}" if r.message else "")]
    lines.append(f"  t_f = {r.tf:.6f} s   peak |tau|/limit = {r.peak_torque_ratio:.4f}   solve {r.solve_time_s:.3f} s ({r.n_rollouts} rollouts)")
    lines.append(f"  {'joint':<22}{'q0':>10}{'qf':>10}{'q_sw':>12}{'t_sw [s]':>11}{'t_arr [s]':>11}  arrival")
    for i, name in enumerate(r.joint_names):
        sw = "—" if not np.isfinite(r.switch_position[i]) else f"{r.switch_position[i]:.6f}"
        ts = "—" if not np.isfinite(r.switch_time[i]) else f"{r.switch_time[i]:.6f}"
        ta = "—" if not np.isfinite(r.arrival_time[i]) else f"{r.arrival_time[i]:.6f}"
        lines.append(f"  {name + ' [' + units[i] + ']':<22}{r.q0[i]:>10.4f}{r.qf[i]:>10.4f}{sw:>12}{ts:>11}{ta:>11}  {r.arrival_kind[i] or '-'}")
    te = r.terminal_error
    if te is not None:
        lines.append(f"  re-simulation ({te.integrator}): |q - qf| = {te.position:.2e}, |qdot| = {te.velocity:.2e} at t_f = {te.tf:.6f} s")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """Run the command line ``argv``; ``parser`` (default :func:`build_parser`) may add commands
    whose ``handler`` is called with the parsed arguments. Returns the exit status."""
    parser = parser or build_parser()
    args = parser.parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        if args.command == "arms":
            avail = available_arms()
            print("thesis arms (urdf/):")
            for name in avail["thesis"]:
                a = load_arm(name)
                print(f"  {name:<22} joints {', '.join(a.joint_names)}; bounds {', '.join(f'{e:g} {u}' for e, u in zip(a.effort_limit, a.effort_units()))}")
            print("example-robot-data robots:")
            print("  " + (", ".join(avail["example-robot-data"]) or "(example-robot-data not installed)"))
            print("or any path to a .urdf file")
            return 0
        if args.command == "solve":
            arm = load_arm(args.arm, joints=args.joints, effort=_floats(args.effort), gravity=args.gravity)
            r = solve_znw(arm, _floats(args.q0), _floats(args.qf), method=args.method, trajectory=bool(args.plot) or not args.json)
            if args.plot:
                from .plotting import plot_znw  # noqa: PLC0415

                plot_znw(r, arm, args.plot)
            if args.json:
                print(json.dumps(r.to_dict(), indent=2))
            else:
                print(format_result(r, arm.units()))
                if args.plot:
                    print(f"  figure: {args.plot}")
            return 0 if r.found else 1
        return getattr(args, "handler")(args)
    except ZnwError as exc:
        print(f"znw: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - errors of the upper layers: one line
        if type(exc).__name__.endswith("Error") and type(exc).__module__.split(".")[0] in ERROR_PACKAGES:
            print(f"znw: error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
