"""Switching structures: :class:`Arc`, :func:`pattern` and :func:`detect_structure`.

A joint's control is a sequence of arcs ``'+'`` (``tau = +u_max``), ``'-'``
(``tau = -u_max``) and ``'s'`` (unsaturated); :func:`detect_structure` reads
them off a direct solution.  Times in s, torques in N*m or N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import OcpError
from .direct import DirectSolution
from .problem import FloatArray, as_vector

__all__ = ["Arc", "ArcKind", "StructureError", "arc_sign", "bang_labels", "detect_structure", "label_runs", "merge_equal_runs",
           "pattern", "place_smeared_switch", "runs_as_arcs", "shortest_mergeable_run", "structure_events"]

ArcKind = Literal["+", "-", "s"]


class StructureError(OcpError, ValueError):
    """A switching structure is inconsistent with the problem or solution."""


@dataclass(frozen=True)
class Arc:
    """One arc of a joint's control: ``kind`` on ``[t_start, t_end]`` [s].

    ``kind`` is ``'+'`` (``tau = +u_max``), ``'-'`` (``tau = -u_max``) or
    ``'s'`` (unsaturated: interior of the bounds, e.g. singular or non-unique).
    """

    kind: ArcKind
    t_start: float
    t_end: float

    @property
    def duration(self) -> float:
        """``t_end - t_start`` [s]."""
        return self.t_end - self.t_start


def pattern(arcs: Sequence[Arc]) -> str:
    """The arc kinds of one joint as a string, e.g. ``"-+-"`` or ``"+s-"``."""
    return "".join(a.kind for a in arcs)


def arc_sign(kind: str) -> float:
    """``+1.0`` for a ``'+'`` arc, ``-1.0`` otherwise (the sign of its torque bound)."""
    return 1.0 if kind == "+" else -1.0


def bang_labels(r: FloatArray, tol: float) -> np.ndarray:
    """Per interval ``'+'``/``'-'`` where ``|r| >= 1 - tol`` (``r = tau / u_max``), else ``'s'``."""
    return np.where(r >= 1.0 - tol, "+", np.where(r <= -(1.0 - tol), "-", "s"))


def label_runs(labels: Sequence[str], t: FloatArray) -> list[list[Any]]:
    """Runs of equal per-interval ``labels`` on the node times ``t``: ``[kind, k0, k1 (exclusive),
    t_start, t_end]`` each (the working form of the run merging here and in
    :mod:`ocp.boundary_refine`)."""
    runs: list[list[Any]] = []
    for k, lab in enumerate(labels):
        if runs and runs[-1][0] == lab:
            runs[-1][2] = k + 1
            runs[-1][4] = t[k + 1]
        else:
            runs.append([str(lab), k, k + 1, t[k], t[k + 1]])
    return runs


def merge_equal_runs(runs: list[list[Any]]) -> None:
    """Join neighbouring runs of the same kind, in place."""
    i = 0
    while i < len(runs) - 1:
        if runs[i][0] == runs[i + 1][0]:
            runs[i][2] = runs[i + 1][2]
            runs[i][4] = runs[i + 1][4]
            del runs[i + 1]
        else:
            i += 1


def place_smeared_switch(runs: list[list[Any]], i: int, r: FloatArray) -> None:
    """Run ``i`` lies between opposite bangs: a switch smeared over the mesh. Remove it and put the
    switch where the impulse of the ideal switch equals that of the discrete controls ``r``."""
    run, left_run, right_run = runs[i], runs[i - 1], runs[i + 1]
    r_mean = float(np.mean(r[run[1] : run[2]]))
    s_l, s_r = arc_sign(left_run[0]), arc_sign(right_run[0])
    alpha = float(np.clip((r_mean - s_r) / (s_l - s_r), 0.0, 1.0))
    t_switch = run[3] + alpha * (run[4] - run[3])
    left_run[4] = t_switch
    left_run[2] = run[2]
    right_run[3] = t_switch
    del runs[i]


def runs_as_arcs(runs: list[list[Any]]) -> list[Arc]:
    """The :class:`Arc` list of merged runs."""
    return [Arc(kind=run[0], t_start=float(run[3]), t_end=float(run[4])) for run in runs]


def shortest_mergeable_run(runs: Sequence[Sequence[Any]], min_nodes: int) -> int | None:
    """Index of the shortest run of at most ``min_nodes`` intervals that the run merging may absorb
    (first of equal length), None when there is none. A short bang (``'+'``/``'-'``) qualifies only
    between unsaturated runs (``'s'``) or the ends: next to another bang (or a boundary arc of
    :mod:`ocp.boundary_refine`) it may be genuine and is kept."""
    best: int | None = None
    for i, run in enumerate(runs):
        length = run[2] - run[1]
        if length > min_nodes:
            continue
        left = runs[i - 1][0] if i > 0 else None
        right = runs[i + 1][0] if i < len(runs) - 1 else None
        if run[0] in "+-" and not (left in ("s", None) and right in ("s", None)):
            continue
        if best is None or length < runs[best][2] - runs[best][1]:
            best = i
    return best


def _joint_arcs(r: FloatArray, t: FloatArray, tol: float, min_nodes: int) -> list[Arc]:
    """Arcs of one joint from its normalized controls ``r = tau / u_max`` (per interval)."""
    runs = label_runs(bang_labels(r, tol), t)
    while len(runs) > 1:
        best = shortest_mergeable_run(runs, min_nodes)
        if best is None:
            break
        i = best
        run = runs[i]
        left_run = runs[i - 1] if i > 0 else None
        right_run = runs[i + 1] if i < len(runs) - 1 else None
        if run[0] != "s":
            run[0] = "s"  # absorbed into the neighbouring unsaturated arc(s)
        elif left_run is None or right_run is None:
            other = right_run if left_run is None else left_run
            assert other is not None
            run[0] = other[0]
        elif left_run[0] == right_run[0]:
            run[0] = left_run[0]
        else:
            place_smeared_switch(runs, i, r)
        merge_equal_runs(runs)
    return runs_as_arcs(runs)


def detect_structure(
    sol: DirectSolution,
    u_max: ArrayLike,
    tol: float = 1e-3,
    min_nodes: int = 2,
) -> list[list[Arc]]:
    """Switching structure of a direct solution: per joint, its sequence of arcs.

    Each control interval is labelled ``'+'`` if ``tau >= (1 - tol) u_max``,
    ``'-'`` if ``tau <= -(1 - tol) u_max`` and ``'s'`` otherwise.  Runs of at
    most ``min_nodes`` intervals are then merged, shortest first:

    * a short ``'s'`` run between opposite bangs is a switch smeared over the
      mesh: it is removed and the switching time placed where the impulse of
      the ideal switch equals that of the discrete controls;
    * a short ``'s'`` run between equal bangs, or at either end, is absorbed by
      its neighbour(s);
    * a short bang touching only unsaturated runs (or the ends) is absorbed into
      the unsaturated arc (ringing of a singular arc);
    * a short bang between two bangs is kept (it may be genuine; if it is
      spurious, :func:`refine` collapses it to zero length).

    Args:
        sol: Direct solution.
        u_max: Torque bounds [N*m or N], shape ``(n,)`` or scalar.
        tol: Relative distance to the bound still counted as saturated.
        min_nodes: Longest run (in intervals) considered a transition artifact.

    Returns:
        ``structure[j]`` = list of :class:`Arc` covering ``[0, sol.tf]`` for joint ``j``.
    """
    tau = np.asarray(sol.tau, dtype=float)
    n = tau.shape[1]
    umax = as_vector(u_max, n, "u_max")
    if not (0.0 <= tol < 1.0):
        raise StructureError(f"tol: must be in [0, 1), got {tol}")
    if not math.isfinite(sol.tf):
        raise StructureError("sol.tf: not finite (failed direct solve?)")
    t = np.asarray(sol.t, dtype=float)
    return [_joint_arcs(tau[:, j] / umax[j], t, tol, int(min_nodes)) for j in range(n)]



def structure_events(structure: Sequence[Sequence[Arc]], tf: float) -> list[tuple[float, int, int]]:
    """Every switch as ``(time [s], joint, index of the arc it ends)``, in time order (ties by joint)."""
    events: list[tuple[float, int, int]] = []
    for j, arcs in enumerate(structure):
        last = 0.0
        for a, arc in enumerate(arcs[:-1]):
            te = float(np.clip(arc.t_end, last, tf))
            events.append((te, j, a))
            last = te
    events.sort(key=lambda e: (e[0], e[1]))
    return events
