"""The unit of work sent to an executor: a chunk of moves, solved by every method, returned as rows.

:func:`solve_chunk` is a module-level function of picklable arguments, so the same task runs in a
local process pool and on a Dask cluster. A failing move never fails the chunk: bad input (a
:class:`znw_pin.exceptions.ZnwError`, e.g. a goal outside the joint limits or one that cannot be
held against gravity) is an ``invalid_input`` row, any other exception an ``error`` row.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from znw_pin.exceptions import ZnwError

from .arm_spec import ArmSpec, load_cached
from .methods import MethodOptions, get_method
from .moves import Move
from .rows import ERROR, INVALID_INPUT, failure_row, row_from_result

__all__ = ["ChunkTask", "solve_chunk"]


@dataclass(frozen=True)
class ChunkTask:
    """Moves ``moves`` (chunk ``index``) of the arm ``arm``, to solve with ``methods``."""

    index: int
    arm: ArmSpec
    methods: tuple[str, ...]
    options: MethodOptions
    moves: tuple[Move, ...]


def _solve_one(move: Move, method: str, task: ChunkTask, arm_name: str) -> dict[str, Any]:
    if move.error:
        return failure_row(move, method, arm_name, INVALID_INPUT, move.error)
    t0 = time.perf_counter()
    try:
        arm = load_cached(task.arm)
        res = get_method(method)(arm, list(move.q0), list(move.qf), task.options)
    except ZnwError as exc:
        return failure_row(move, method, arm_name, INVALID_INPUT, str(exc), time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a bad move is a row, never a crashed sweep
        return failure_row(move, method, arm_name, ERROR, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)
    return row_from_result(move, method, arm_name, res, time.perf_counter() - t0, task.options.velocity_limits)


def solve_chunk(task: ChunkTask) -> tuple[int, list[dict[str, Any]]]:
    """``(task.index, rows)``: one row per move and method (the move's own ``methods`` only, when it names
    some), in move order then method order."""
    rows = []
    for move in task.moves:
        for method in task.methods:
            if move.methods is not None and method not in move.methods:
                continue
            rows.append(_solve_one(move, method, task, task.arm.name))
    return task.index, rows
