"""The methods a sweep can run, by name: a registry of ``solve(arm, q0, qf, options) -> result dict``.

Every entry returns a dict in the common result shape (docs/results.md). Built in: ``znw``
(:func:`znw_pin.solve_znw`), ``emtc`` (:func:`ocp.emtc.solve_emtc`), ``toppra`` (straight path,
:func:`znw_app.sweep.toppra_path.solve_toppra`) and ``multi`` (the near-minimum-time planner,
:func:`ocp.near_min_time.solve_multi`). Adding a method is one line::

    register_method("mine", lambda arm, q0, qf, opt: my_solver(arm, q0, qf).to_dict())
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import znw_pin
from znw_pin import Arm

from ..exceptions import ArgumentError

__all__ = ["MethodOptions", "AUTO_STARTS", "emtc_starts_for", "SolveFn", "register_method", "method_names",
           "get_method", "check_methods"]


@dataclass(frozen=True)
class MethodOptions:
    """Options every method receives.

    Attributes:
        velocity_limits: Impose the arm's velocity limits (False: torque bounds only, as in the thesis).
        verify: ZNW verification: ``"independent"`` (re-simulated by the scipy DOP853 rollout, ~50 ms a
            move on the 2R arm) or ``"engine"`` (the compiled engine's own end state; ~10x faster).
        emtc_nodes: Mesh intervals of the EMTC direct solves.
        emtc_starts: EMTC direct multi-start guesses, an integer (the multi-start with that many), None
            (the fast path first, as ``znw ocp`` does: :func:`ocp.emtc.solve_emtc`'s default, a verified,
            Pontryagin-checked bang-bang plan of the planner refined directly, the multi-start only when
            it fails; where the velocity limits bind, its velocity-limited path first), or ``"auto"``
            (default): None on a move whose velocity limits bind
            (:func:`ocp.velocity_emtc.velocity_binds`), else :data:`AUTO_STARTS`. The multi-start has no
            boundary arcs at the velocity limits and takes minutes a move on 6-7 joints there (the UR5-3
            sweeps of ``reports/ur5``: more than 28 min a move; the UR5-6 reference move of
            ``benchmarks/emtc_speed.py``: no answer within 15 min on 2026-12-24, against 2.8 s by the
            velocity-limited path). The fast path is not the default elsewhere: on the 2R IBM arm's grid
            of starts it returned verified but higher t_f than the 4-start multi-start on 5 of 23 moves
            (up to +25 %), never lower, and was not faster under load.
        seed: Seed of the EMTC random guesses.
    """

    velocity_limits: bool = True
    verify: str = "independent"
    emtc_nodes: int = 100
    emtc_starts: int | str | None = "auto"
    seed: int = 0

    def __post_init__(self) -> None:
        s = self.emtc_starts
        if not (s is None or s == "auto" or (isinstance(s, int) and not isinstance(s, bool) and s >= 1)):
            raise ArgumentError(f"emtc_starts: {s!r} is not a number of starts >= 1, None (the fast path) or 'auto'")


#: Multi-start guesses of ``emtc_starts="auto"`` where the velocity limits do not bind.
AUTO_STARTS = 4


def emtc_starts_for(arm: Arm, q0: Sequence[float], qf: Sequence[float], opt: MethodOptions) -> int | None:
    """The ``starts`` of :func:`ocp.emtc.solve_emtc` for this move under ``opt`` (``"auto"`` resolved:
    None where the velocity limits bind, else :data:`AUTO_STARTS`)."""
    if opt.emtc_starts != "auto":
        return opt.emtc_starts  # type: ignore[return-value]
    if not opt.velocity_limits:
        return AUTO_STARTS
    from ocp.emtc import build_problem  # noqa: PLC0415 - CasADi/IPOPT only when asked
    from ocp.velocity_emtc import velocity_binds  # noqa: PLC0415

    return None if velocity_binds(build_problem(arm, q0, qf, velocity_limits=True)) else AUTO_STARTS


SolveFn = Callable[[Arm, Sequence[float], Sequence[float], MethodOptions], dict[str, Any]]


def _znw(arm: Arm, q0: Sequence[float], qf: Sequence[float], opt: MethodOptions) -> dict[str, Any]:
    r = znw_pin.solve_znw(arm, q0, qf, velocity_limits=opt.velocity_limits, trajectory=False,
                          resimulate=opt.verify == "independent")
    return r.to_dict()


def _emtc(arm: Arm, q0: Sequence[float], qf: Sequence[float], opt: MethodOptions) -> dict[str, Any]:
    from ocp.emtc import solve_emtc  # noqa: PLC0415 - CasADi/IPOPT only when asked

    return solve_emtc(arm, q0, qf, nodes=opt.emtc_nodes, starts=emtc_starts_for(arm, q0, qf, opt), seed=opt.seed,
                      velocity_limits=opt.velocity_limits).to_dict()


def _toppra(arm: Arm, q0: Sequence[float], qf: Sequence[float], opt: MethodOptions) -> dict[str, Any]:
    from .toppra_path import solve_toppra  # noqa: PLC0415 - optional extra

    return solve_toppra(arm, q0, qf, velocity_limits=opt.velocity_limits)


def _multi(arm: Arm, q0: Sequence[float], qf: Sequence[float], opt: MethodOptions) -> dict[str, Any]:
    from ocp.near_min_time import solve_multi  # noqa: PLC0415 - importing ocp loads CasADi: only when asked

    return solve_multi(arm, q0, qf, velocity_limits=opt.velocity_limits).to_dict()


_REGISTRY: dict[str, SolveFn] = {"znw": _znw, "emtc": _emtc, "toppra": _toppra, "multi": _multi}


def register_method(name: str, solve: SolveFn) -> None:
    """Add (or replace) a method of the sweep; ``solve`` must be picklable for the process pool
    (a module-level function) and return a dict in the common result shape."""
    _REGISTRY[name] = solve


def method_names() -> list[str]:
    """The registered method names."""
    return list(_REGISTRY)


def get_method(name: str) -> SolveFn:
    """The solve function of ``name``; ArgumentError naming the known ones otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ArgumentError(f"--methods: unknown method {name!r}; known: {', '.join(_REGISTRY)}") from None


def check_methods(names: Sequence[str]) -> list[str]:
    """Validate a method list before a sweep starts (unknown names, a missing optional package)."""
    if not names:
        raise ArgumentError("--methods: give at least one method, e.g. --methods znw,toppra")
    out = []
    for n in names:
        get_method(n)
        if n in out:
            raise ArgumentError(f"--methods: {n!r} is listed twice")
        out.append(n)
    if "toppra" in out:
        from .toppra_path import _import_toppra  # noqa: PLC0415

        _import_toppra()
    return out
