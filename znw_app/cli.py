"""The ``znw`` console script: ``solve`` (ZNW), ``ocp`` (EMTC), ``compare``, ``report``, ``arms``.

Bad input exits with status 2 and one line on stderr (every library error is a
:class:`znw_pin.exceptions.ZnwError`); an unverified answer exits with status 1.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Sequence

from ocp.emtc import EmtcResult, solve_emtc
from ocp.seeded import seeded_extremal
from znw_pin import Arm, available_arms, load_arm, solve_znw
from znw_pin.exceptions import ZnwError

from .arguments import (add_arm_arguments, add_rate_limit_argument, arm_from_args, parse_number, parse_numbers,
                        rate_limits_from_args)
from .backend import use_headless_backend
from .exceptions import ArgumentError
from .formatting import format_emtc, format_multi, format_znw
from .report.cli import add_report_command
from .sweep.cli import add_sweep_command
from .simulate import add_simulate_command

__all__ = ["build_parser", "main"]


def _add_ocp_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--nodes", type=int, default=100, metavar="N", help="mesh intervals of the direct solves (default 100)")
    p.add_argument("--starts", type=int, default=None, metavar="K",
                   help="force the direct multi-start with K guesses (ZNW, straight line, K-2 random); default: the "
                        "fast path (bang-bang plans refined and verified), falling back to 4 starts")
    p.add_argument("--seed", type=int, default=0, help="seed of the random guesses")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of a summary")
    p.add_argument("--velocity-limits", action="store_true", dest="velocity_limits", default=True,
                   help="impose the velocity limits (the default; kept for older scripts)")
    p.add_argument("--no-znw-start", action="store_false", dest="znw_start",
                   help="skip the ZNW warm start (slow where ZNW does not converge, e.g. all six UR5 joints)")


def build_parser() -> argparse.ArgumentParser:
    """The ``znw`` parser with every command."""
    parser = argparse.ArgumentParser(prog="znw", description="Zero-net-work near-minimum-time and exact minimum-time "
                                     "motions of robot arms on Pinocchio.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("solve", help="ZNW switching positions for a rest-to-rest motion")
    add_arm_arguments(p)
    p.add_argument("--method", choices=("root", "thesis", "multi"), default="root",
                   help="root finder (default), the thesis' grid search, or the near-minimum-time multi-switch planner")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of a summary")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure of q, q̇, τ and the work per link")
    p.add_argument("--all-roots", action="store_true", dest="all_roots",
                   help="root finder on more than three moving joints: also a sampled census of other switching-"
                        "position sets (Halton multi-start; ~0.2-0.5 s more); up to three joints the box is always scanned")
    add_rate_limit_argument(p, "slew-rate ZNW: each switch a ramp; torque and rate bounds only")
    p.set_defaults(handler=_run_solve)

    p = sub.add_parser("ocp", help="exact minimum-time (EMTC) motion by direct transcription + switching-time refinement")
    add_arm_arguments(p)
    _add_ocp_options(p)
    p.add_argument("--switch-times", nargs="+", metavar="T1,T2", dest="switch_times",
                   help="also refine the extremal seeded with these switching instants, s: one comma-separated "
                        "list per joint ('-' for none), e.g. --switch-times 0.5417 0.0875,0.5872")
    p.add_argument("--switch-tf", metavar="TF", dest="switch_tf", help="final time of the --switch-times seed, s (required with it)")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure of q, q̇, τ and the switching functions")
    add_rate_limit_argument(p, "slew-rate EMTC: τ a state, dτ/dt the control; torque and rate bounds only")
    p.set_defaults(handler=_run_ocp)

    p = sub.add_parser("compare", help="ZNW vs exact minimum time: both t_f and the error 100*(tf_znw/tf_emtc - 1) %%")
    add_arm_arguments(p)
    _add_ocp_options(p)
    p.set_defaults(handler=_run_compare)

    add_report_command(sub)
    add_sweep_command(sub)
    add_simulate_command(sub)

    p = sub.add_parser("arms", help="list the arms that can be loaded by name")
    p.set_defaults(handler=_run_arms)
    return parser


def _run_arms(_args: argparse.Namespace) -> int:
    avail = available_arms()
    print("thesis arms (urdf/):")
    for name in avail["thesis"]:
        a = load_arm(name)
        bounds = ", ".join(f"{e:g} {u}" for e, u in zip(a.effort_limit, a.effort_units(), strict=True))
        print(f"  {name:<22} joints {', '.join(a.joint_names)}; bounds {bounds}")
    print("example-robot-data robots:")
    print("  " + (", ".join(avail["example-robot-data"]) or "(example-robot-data not installed)"))
    print("or any path to a .urdf file")
    return 0


def _run_slew_znw(args: argparse.Namespace, arm: Arm, rates: list[float]) -> int:
    from znw_pin.slew import solve_slew_znw  # noqa: PLC0415

    if args.method != "root" or args.plot:
        raise ArgumentError("--rate-limit: goes with the default --method root and without --plot")
    q0, qf = parse_numbers(args.q0, "--q0"), parse_numbers(args.qf, "--qf")
    r = solve_slew_znw(arm, q0, qf, rates)
    if args.json:
        out = {"method": "slew_znw", "arm": arm.name, "joints": list(arm.joint_names), "velocity_limits": False,
               **r.to_dict()}
        print(json.dumps(out, indent=2))
    else:
        names = arm.joint_names
        print(f"{arm.name}: slew-rate ZNW {r.status}: t_f = {r.tf:.6f} s (step-switch {r.tf_step:.6f} s, "
              f"+{100 * (r.tf / r.tf_step - 1):.2f} %); torque and rate bounds only" + (f" ({r.message})" if r.message else ""))
        for i, name in enumerate(names):
            if math.isfinite(r.switch_position[i]):
                print(f"  {name}: rate {r.rate[i]:g}, switch at {r.switch_position[i]:.8f}, final ramp at "
                      f"{r.final_ramp_position[i]:.8f}")
            else:
                print(f"  {name}: rate {r.rate[i]:g}, held")
        print(f"  re-simulation ({r.verifier}): |q - qf| {r.verify_error:.1e}, |v| {r.verify_velocity:.1e}; "
              f"solve {r.solve_time_s:.3f} s, verify {r.verify_time_s:.3f} s")
    return 0 if r.found else 1


def _run_slew_emtc(args: argparse.Namespace, arm: Arm, rates: list[float]) -> int:
    from ocp.slew_emtc import solve_slew_emtc  # noqa: PLC0415

    if args.switch_times is not None or args.starts is not None or args.plot:
        raise ArgumentError("--rate-limit: goes without --switch-times, --starts and --plot")
    r = solve_slew_emtc(arm, parse_numbers(args.q0, "--q0"), parse_numbers(args.qf, "--qf"), rates, nodes=args.nodes)
    if args.json:
        print(json.dumps(r.to_dict(), indent=2))
    else:
        te = r.terminal_error
        print(f"{arm.name}: slew-rate EMTC {r.status}: t_f = {r.tf:.6f} s; torque and rate bounds only"
              + (f" ({r.message})" if r.message else ""))
        print("  mesh: " + ", ".join(f"{n} intervals {t:.6f} s" for n, t in zip(r.mesh["nodes"], r.mesh["tf"]))
              + (f", refined {r.mesh['refined_tf']:.6f} s" if math.isfinite(r.mesh.get("refined_tf", math.nan)) else ""))
        if te is not None:
            print(f"  re-simulation ({te.integrator}): |q - qf| {te.position:.1e}, |v| {te.velocity:.1e}; peak |τ|/τmax "
                  f"{r.peak_torque_ratio:.6f}, |dτ/dt|/R {r.peak_rate_ratio:.6f}; {r.solve_time_s:.2f} s")
            pats, _ = r.rate_patterns()
            print("  dτ/dt patterns: " + ", ".join(f"{n} {p}" for n, p in zip(r.joint_names, pats, strict=True)))
    return 0 if r.found else 1


def _run_solve(args: argparse.Namespace) -> int:
    arm = arm_from_args(args)
    rates = rate_limits_from_args(args, arm)
    if rates is not None:
        return _run_slew_znw(args, arm, rates)
    if args.method == "multi":
        from ocp.near_min_time import solve_multi  # noqa: PLC0415

        if args.plot:
            raise ArgumentError("--plot: not drawn for --method multi; leave it out, or plot with --method root or "
                                "`znw ocp --plot`")

        m = solve_multi(arm, parse_numbers(args.q0, "--q0"), parse_numbers(args.qf, "--qf"),
                        velocity_limits=args.velocity_limits)
        print(json.dumps(m.to_dict(), indent=2) if args.json else format_multi(m))
        return 0 if m.found else 1
    if args.all_roots and args.method != "root":
        raise ArgumentError(f"--all-roots: applies to --method root, not {args.method}")
    r = solve_znw(arm, parse_numbers(args.q0, "--q0"), parse_numbers(args.qf, "--qf"), method=args.method,
                  trajectory=bool(args.plot) or not args.json, velocity_limits=args.velocity_limits,
                  all_roots=args.all_roots)
    if args.plot:
        use_headless_backend()
        from znw_pin.plotting import plot_znw  # noqa: PLC0415 - matplotlib only when drawing

        plot_znw(r, arm, args.plot)
    if args.json:
        print(json.dumps(r.to_dict(), indent=2))
    else:
        print(format_znw(r, arm.units()))
        if args.plot:
            print(f"  figure: {args.plot}")
    return 0 if r.found else 1


def _check_ocp_options(args: argparse.Namespace) -> None:
    if args.nodes < 4:
        raise ArgumentError(f"--nodes: need at least 4, got {args.nodes}")
    if args.starts is not None and args.starts < 1:
        raise ArgumentError(f"--starts: need at least 1, got {args.starts}")


def _solve_emtc(args: argparse.Namespace, arm: Arm) -> tuple[EmtcResult, list[float], list[float] | None]:
    q0 = parse_numbers(args.q0, "--q0")
    qf = parse_numbers(args.qf, "--qf")
    r = solve_emtc(arm, q0, qf, nodes=args.nodes, starts=args.starts, seed=args.seed,
                   velocity_limits=args.velocity_limits, znw_warm_start=args.znw_start)
    return r, q0, qf


def _seed_lists(values: Sequence[str], n: int) -> list[list[float]]:
    if len(values) != n:
        raise ArgumentError(f"--switch-times: expected one list per joint ({n}), got {len(values)}")
    return [[] if v.strip() in ("-", "") else [parse_number(x, "--switch-times") for x in v.split(",")] for v in values]


def _run_ocp(args: argparse.Namespace) -> int:
    if (args.switch_times is None) != (args.switch_tf is None):
        raise ArgumentError("--switch-times and --switch-tf go together: give the seed's switching instants and its final time")
    _check_ocp_options(args)
    arm = arm_from_args(args)
    rates = rate_limits_from_args(args, arm)
    if rates is not None:
        return _run_slew_emtc(args, arm, rates)
    seed_lists = _seed_lists(args.switch_times, arm.n) if args.switch_times is not None else None
    seed_tf = parse_number(args.switch_tf, "--switch-tf") if args.switch_tf is not None else None
    r, q0, qf = _solve_emtc(args, arm)
    seeded = seeded_extremal(arm, q0, qf, seed_lists, seed_tf) if seed_lists is not None else None
    if args.plot and r.refined is not None:
        use_headless_backend()
        from ocp.plotting import plot_emtc  # noqa: PLC0415 - matplotlib only when drawing

        plot_emtc(r, arm, args.plot)
    if args.json:
        out = r.to_dict()
        if seeded is not None:
            out["seeded"] = seeded.to_dict()
        print(json.dumps(out, indent=2))
    else:
        print(format_emtc(r))
        if seeded is not None:
            print(f"  seeded extremal: {seeded.status}: {seeded.message}")
            if seeded.pmp is not None:
                print(f"    Pontryagin: {seeded.pmp.message}")
        if args.plot:
            print(f"  figure: {args.plot}" if r.refined is not None else "  no figure: no refined solution")
    return 0 if r.found else 1


def _run_compare(args: argparse.Namespace) -> int:
    _check_ocp_options(args)
    arm = arm_from_args(args)
    r, q0, qf = _solve_emtc(args, arm)
    z = solve_znw(arm, q0, qf, trajectory=False, velocity_limits=args.velocity_limits)
    err = 100.0 * (z.tf / r.tf - 1.0) if (z.found and r.found and r.tf > 0) else float("nan")
    if args.json:
        out = {"znw": z.to_dict(), "emtc": r.to_dict(), "error_percent": err if math.isfinite(err) else None}
        print(json.dumps(out, indent=2))
    else:
        print(f"{arm.name}: ZNW t_f = {z.tf:.6f} s ({z.status}), EMTC t_f = {r.tf:.6f} s ({r.status}), "
              f"error = {err:.3f} %  [100*(tf_znw/tf_emtc - 1)]")
        print("  EMTC patterns: " + ", ".join(f"{n} {p}" for n, p in zip(r.joint_names, r.patterns, strict=True)))
    return 0 if (z.found and r.found) else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``znw`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        return int(args.handler(args))
    except ZnwError as exc:
        print(f"znw: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `znw ... | head`: the reader has gone, nothing left to say
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
