"""The ``znw`` console script: the ZNW commands of :mod:`znw_pin.cli` plus ``ocp``, ``compare``
and ``report`` (the report/CLI layer, above :mod:`ocp` and :mod:`znw_pin`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

from znw_pin import load_arm, solve_znw
from znw_pin import cli as znw_cli
from znw_pin.cli import _add_arm_args, _floats

from .emtc import EmtcResult, solve_emtc
from .exceptions import OcpError

__all__ = ["add_subcommands", "build_parser", "format_emtc", "main"]


def _add_ocp_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--nodes", type=int, default=100, metavar="N", help="mesh intervals of the direct solves (default 100)")
    p.add_argument("--starts", type=int, default=4, metavar="K", help="initial guesses: ZNW, straight line, K-2 random (default 4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random guesses")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of a summary")
    p.add_argument("--velocity-limits", action="store_true", dest="velocity_limits",
                   help="also impose the URDF velocity limits (default: torque bounds only, as in the thesis)")
    p.add_argument("--no-znw-start", action="store_false", dest="znw_start",
                   help="skip the ZNW warm start (slow where ZNW does not converge, e.g. all six UR5 joints)")


def add_subcommands(sub: Any, add_arm_args: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add ``ocp`` and ``compare`` to the ``znw`` subparsers ``sub``."""
    p = sub.add_parser("ocp", help="exact minimum-time (EMTC) motion by direct transcription + switching-time refinement")
    add_arm_args(p)
    _add_ocp_args(p)
    p.add_argument("--switch-times", nargs="+", metavar="T1,T2", dest="switch_times",
                   help="also refine the extremal seeded with these switching instants, s: one comma-separated "
                        "list per joint ('-' for none), e.g. --switch-times 0.5417 0.0875,0.5872")
    p.add_argument("--switch-tf", type=float, metavar="TF", dest="switch_tf",
                   help="final time of the --switch-times seed, s (required with it)")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure of q, q̇, τ and the switching functions")
    p.set_defaults(handler=_run_ocp)

    p = sub.add_parser("compare", help="ZNW vs exact minimum time: both t_f and the error 100*(tf_znw/tf_emtc - 1) %%")
    add_arm_args(p)
    _add_ocp_args(p)
    p.set_defaults(handler=_run_compare)


def _solve(args: argparse.Namespace) -> tuple[Any, EmtcResult, Any, Any]:
    if args.nodes < 4:
        raise OcpError(f"--nodes: need at least 4, got {args.nodes}")
    if args.starts < 1:
        raise OcpError(f"--starts: need at least 1, got {args.starts}")
    arm = load_arm(args.arm, joints=args.joints, effort=_floats(args.effort), gravity=args.gravity)
    q0 = _floats(args.q0)
    qf = _floats(args.qf)
    r = solve_emtc(arm, q0, qf, nodes=args.nodes, starts=args.starts, seed=args.seed,
                   velocity_limits=args.velocity_limits, znw_warm_start=args.znw_start)
    return arm, r, q0, qf


def format_emtc(r: EmtcResult, arm_name: str) -> str:
    """Readable multi-line summary of an :class:`EmtcResult`."""
    lines = [f"EMTC on {arm_name}: {r.status}"]
    lines.append(f"  t_f = {r.tf:.6f} s   (ZNW warm start {r.znw_tf:.6f} s)   peak |tau|/limit = {r.peak_torque_ratio:.4f}"
                 f"   solve {r.solve_time_s:.2f} s")
    if r.peak_velocity_ratio > 1.0 + 1e-9:
        lines.append(f"  note: peak |qdot| is {r.peak_velocity_ratio:.2f}x the URDF velocity limit "
                     "(torque bounds only; --velocity-limits imposes them)")
    for i, name in enumerate(r.joint_names):
        pat = r.patterns[i] if i < len(r.patterns) else "?"
        sw = ", ".join(f"{t:.6f}" for t in (r.switch_times[i] if i < len(r.switch_times) else []))
        lines.append(f"  {name:<20} pattern {pat:<6} switches [s]: {sw or '—'}")
    if r.terminal_error is not None:
        te = r.terminal_error
        lines.append(f"  re-simulation ({te.integrator}): |q - qf| = {te.position:.2e}, |qdot| = {te.velocity:.2e}")
    if r.local_optima:
        lines.append("  local optima (direct t_f): " + ", ".join(f"{o['tf']:.6f} {'/'.join(o['patterns'])}" for o in r.local_optima))
    lines.append("  Pontryagin check: " + (r.pmp.message if r.pmp is not None else "not performed"))
    return "\n".join(lines)


def _seed_lists(values: Sequence[str], n: int) -> list[list[float]]:
    if len(values) != n:
        raise OcpError(f"--switch-times: expected one list per joint ({n}), got {len(values)}")
    out = []
    for v in values:
        try:
            out.append([] if v.strip() in ("-", "") else [float(x) for x in v.split(",")])
        except ValueError as exc:
            raise OcpError(f"--switch-times: expected comma-separated times in s, got {v!r}") from exc
    return out


def _run_ocp(args: argparse.Namespace) -> int:
    if (args.switch_times is None) != (args.switch_tf is None):
        raise OcpError("--switch-times and --switch-tf go together: give the seed's switching instants and its final time")
    arm, r, q0, qf = _solve(args)
    seeded = None
    if args.switch_times is not None:
        from .seeded import seeded_extremal  # noqa: PLC0415

        seeded = seeded_extremal(arm, q0, qf, _seed_lists(args.switch_times, arm.n), args.switch_tf)
    if args.plot and r.refined is not None:
        from .plotting import plot_emtc  # noqa: PLC0415

        plot_emtc(r, arm, args.plot)
    if args.json:
        out = r.to_dict()
        if seeded is not None:
            out["seeded"] = seeded.to_dict()
        print(json.dumps(out, indent=2))
    else:
        print(format_emtc(r, arm.name))
        if seeded is not None:
            print(f"  seeded extremal: {seeded.status}: {seeded.message}")
            if seeded.pmp is not None:
                print(f"    Pontryagin: {seeded.pmp.message}")
        if args.plot:
            print(f"  figure: {args.plot}" if r.refined is not None else "  no figure: no refined solution")
    return 0 if r.found else 1


def _run_compare(args: argparse.Namespace) -> int:
    arm, r, q0, qf = _solve(args)
    z = solve_znw(arm, q0, qf, trajectory=False)
    err = 100.0 * (z.tf / r.tf - 1.0) if (z.found and r.found and r.tf > 0) else float("nan")
    if args.json:
        out = {"znw": z.to_dict(), "emtc": r.to_dict(), "error_percent": err if math.isfinite(err) else None}
        print(json.dumps(out, indent=2))
    else:
        print(f"{arm.name}: ZNW t_f = {z.tf:.6f} s ({z.status}), EMTC t_f = {r.tf:.6f} s ({r.status}), "
              f"error = {err:.3f} %  [100*(tf_znw/tf_emtc - 1)]")
        print("  EMTC patterns: " + ", ".join(f"{n} {p}" for n, p in zip(r.joint_names, r.patterns)))
    return 0 if (z.found and r.found) else 1


def build_parser() -> argparse.ArgumentParser:
    """The full ``znw`` parser: ``solve``, ``arms``, ``ocp``, ``compare``, ``report``."""
    parser = znw_cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))  # noqa: SLF001
    add_subcommands(sub, _add_arm_args)
    try:
        from .report.cli import add_report_command  # noqa: PLC0415 - the report layer

        add_report_command(sub)
    except ImportError:  # pragma: no cover - report layer not installed
        pass
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``znw`` console script; returns the exit status."""
    znw_cli.ERROR_PACKAGES.add("ocp")
    return znw_cli.main(argv, build_parser())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
