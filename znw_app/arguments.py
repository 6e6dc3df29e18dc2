"""Command-line arguments shared by the ``znw`` commands: numbers, arms and their options.

Every parse error is an :class:`~znw_app.exceptions.ArgumentError` (a :class:`znw_pin.exceptions.ZnwError`), which the
command line prints as one line naming the option and the fix.
"""

from __future__ import annotations

import argparse
import ast
import math
import operator
import sys
from collections.abc import Sequence
from typing import Any

from znw_pin import Arm, load_arm

from .exceptions import ArgumentError

__all__ = ["parse_number", "parse_numbers", "parse_locks", "add_arm_arguments", "arm_from_args", "add_rate_limit_argument",
           "rate_limits_from_args", "add_emtc_start_arguments", "check_emtc_starts"]


_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_UNARY = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_NAMES = {"pi": math.pi}


def _evaluate(node: ast.AST) -> float:
    if isinstance(node, ast.Expression):
        return _evaluate(node.body)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return _BINARY[type(node.op)](_evaluate(node.left), _evaluate(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_evaluate(node.operand))
    raise ValueError("not an arithmetic expression of numbers and pi")


def parse_number(text: str, option: str = "value") -> float:
    """A finite number from ``text``: a float literal or arithmetic of numbers and ``pi`` (``pi/4``,
    ``-3*pi/2``), parsed with :mod:`ast` (never ``eval``).

    Raises:
        ArgumentError: not a number, or not finite.
    """
    try:
        value = float(text)
    except ValueError:
        try:
            value = _evaluate(ast.parse(text.strip(), mode="eval"))
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, RecursionError) as exc:
            raise ArgumentError(f"{option}: expected a number (or arithmetic of numbers and pi, e.g. pi/4), "
                                f"got {text!r}") from exc
    if not math.isfinite(value):
        raise ArgumentError(f"{option}: expected a finite number, got {text!r}")
    return value


def parse_numbers(values: Sequence[str] | None, option: str) -> list[float] | None:
    """:func:`parse_number` of each value (None stays None)."""
    if values is None:
        return None
    return [parse_number(v, option) for v in values]


def parse_locks(values: Sequence[str] | None) -> dict[str, float] | None:
    """``--lock NAME=VALUE ...`` as {joint name: value in rad or m}."""
    if not values:
        return None
    out: dict[str, float] = {}
    for item in values:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ArgumentError(f"--lock: expected NAME=VALUE (e.g. --lock panda_finger_joint1=0.02), got {item!r}")
        out[name.strip()] = parse_number(value, f"--lock {name.strip()}")
    return out


def add_arm_arguments(p: argparse.ArgumentParser, *, q0: bool = True) -> None:
    """The arm, its motion and its options: ``arm --q0 --qf --joints --lock --effort --gravity``.

    ``q0=False`` leaves out ``--q0`` (``znw sweep``, whose moves give the start configurations)."""
    p.add_argument("arm", help="thesis arm name, URDF path or example-robot-data robot (see `znw arms`)")
    if q0:
        p.add_argument("--q0", nargs="+", required=True, metavar="Q", help="start configuration, rad or m (accepts pi/4)")
    p.add_argument("--qf", nargs="+", metavar="Q", help="target configuration, rad or m (default: zeros)")
    p.add_argument("--joints", nargs="+", metavar="NAME", help="moving joints; the others are locked (default: neutral)")
    p.add_argument("--lock", nargs="+", metavar="NAME=VALUE", help="values of locked joints, rad or m")
    p.add_argument("--effort", nargs="+", metavar="T", help="torque/force bounds, N·m or N: one for all or one per joint")
    p.add_argument("--velocity-limit", nargs="+", metavar="V", dest="velocity_limit",
                   help="velocity limits, rad/s or m/s: one for all or one per joint (default: the URDF's)")
    p.add_argument("--gravity", metavar="G", help="gravity magnitude along world -z, m/s² (thesis: 9.8)")
    p.add_argument("--no-velocity-limits", action="store_false", dest="velocity_limits",
                   help="torque bounds only, as in the thesis (default: also the velocity limits)")


def arm_from_args(args: argparse.Namespace) -> Arm:
    """Load the arm named by :func:`add_arm_arguments`' options; its notes (placeholder limits
    treated as absent, gripper joints locked...) go to stderr, one ``znw: note:`` line each."""
    gravity = parse_number(args.gravity, "--gravity") if args.gravity is not None else None
    vlim = parse_numbers(args.velocity_limit, "--velocity-limit")
    arm = load_arm(args.arm, joints=args.joints, effort=parse_numbers(args.effort, "--effort"), gravity=gravity,
                   locked_configuration=parse_locks(args.lock), velocity_limit=vlim)
    for note in arm.notes:
        print(f"znw: note: {note}", file=sys.stderr)
    return arm


def add_rate_limit_argument(p: argparse.ArgumentParser, what: str) -> None:
    """``--rate-limit R [R ...]``: slew-rate bounds of the actuators (:mod:`znw_pin.slew`)."""
    p.add_argument("--rate-limit", nargs="+", dest="rate_limit", metavar="R",
                   help=f"actuator slew-rate bounds |dτ/dt| <= R, N·m/s or N/s: one for all or one per joint ({what})")


def rate_limits_from_args(args: argparse.Namespace, arm: Arm) -> list[float] | None:
    """The ``--rate-limit`` values, one per joint (None when not given).

    Raises:
        ArgumentError: not numbers, not > 0, or neither one value nor one per joint.
    """
    if getattr(args, "rate_limit", None) is None:
        return None
    rates = parse_numbers(args.rate_limit, "--rate-limit") or []
    if len(rates) not in (1, arm.n) or any(r <= 0 for r in rates):
        raise ArgumentError(f"--rate-limit: expected 1 or {arm.n} slew-rate bounds > 0 (N·m/s or N/s), got "
                            f"{' '.join(args.rate_limit)}")
    return rates * arm.n if len(rates) == 1 else rates


def _parse_emtc_starts(text: str) -> int | str:
    """The value of ``--emtc-starts``: ``auto`` or a whole number (checked by :func:`check_emtc_starts`)."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of starts or auto") from None


def check_emtc_starts(value: int | str | None) -> None:
    """Refuse a ``--emtc-starts`` below 1 (:class:`ArgumentError` naming the flag)."""
    if isinstance(value, int) and value < 1:
        raise ArgumentError(f"--emtc-starts: need at least 1 start, got {value} (or --emtc-fast)")


def add_emtc_start_arguments(p: Any) -> None:
    """``--emtc-starts K|auto`` and ``--emtc-fast`` (mutually exclusive; ``dest="emtc_starts"``) on ``p``
    (a parser or an argument group): the EMTC start options of ``znw sweep`` and ``znw report --arm``."""
    em = p.add_mutually_exclusive_group()
    em.add_argument("--emtc-starts", type=_parse_emtc_starts, default="auto", dest="emtc_starts", metavar="K",
                    help="EMTC direct multi-start guesses, or auto (default: 4, and solve_emtc's velocity-limited "
                         "path on the moves whose velocity limits bind, where the multi-start has no boundary arcs "
                         "and takes minutes a move)")
    em.add_argument("--emtc-fast", action="store_const", const=None, dest="emtc_starts",
                    help="EMTC: the fast path first, as `znw ocp` (the planner's bang-bang plan refined; the "
                         "multi-start only if it fails); faster where it applies, but it may return a higher local "
                         "minimum")
