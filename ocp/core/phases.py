"""The phases of a switching-time refinement: where the horizon is cut, and what is free in each.

The horizon is cut at the union of all joints' switching times (ties broken by
joint index; the order of the switches is fixed by the structure).  In each
phase every joint is on one arc.  :func:`phase_layout` fixes the phases, their
guessed durations, their RK4 step counts and their control pieces;
:func:`free_controls` sets up the free control nodes of the unsaturated
(``'s'``) arcs, initialized from the direct solution.

Units: times in s, torques in N*m or N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .direct import DirectSolution
from .problem import FloatArray, TimeOptimalProblem
from .structure import Arc, structure_events

__all__ = ["FreeControls", "PhaseLayout", "free_controls", "phase_layout"]


@dataclass
class PhaseLayout:
    """The phases of a structure on the direct solution's horizon.

    Attributes:
        times: Guessed phase boundaries [s], shape ``(P+1,)``.
        durations: Guessed phase durations [s], shape ``(P,)`` (``>= 0``).
        arc_index: ``arc_index[p, j]`` = index of joint ``j``'s arc during phase ``p``.
        kinds: ``kinds[p][j]`` = that arc's kind (``'+'``, ``'-'`` or ``'s'``).
        steps: RK4 steps of each phase.
        pieces: Control pieces of each phase (1 unless some joint is unsaturated).
    """

    times: FloatArray
    durations: FloatArray
    arc_index: NDArray[np.int_]
    kinds: list[list[str]]
    steps: list[int]
    pieces: list[int]

    @property
    def n_phases(self) -> int:
        """Number of phases ``P``."""
        return len(self.kinds)

    def phases_of(self, j: int, a: int) -> list[int]:
        """The phases during which joint ``j`` is on its arc ``a`` (consecutive, maybe empty)."""
        return [p for p in range(self.n_phases) if self.arc_index[p, j] == a]


def phase_layout(
    structure: Sequence[Sequence[Arc]],
    direct_solution: DirectSolution,
    substeps_per_phase: int,
    controls_per_phase: int | None,
) -> PhaseLayout:
    """Cut ``[0, direct_solution.tf]`` at every switch of ``structure``.

    RK4 steps per phase: ``substeps_per_phase`` on average, in proportion to the
    guessed durations (uniform step size), at least ``max(4, substeps_per_phase // 8)``.
    Control pieces on phases with an unsaturated joint: ``controls_per_phase``, or
    (``None``) the number of direct mesh intervals in the phase, clipped to ``[8, 64]``.
    """
    n = len(structure)
    tf_d = float(direct_solution.tf)
    events = structure_events(structure, tf_d)
    n_phases = len(events) + 1
    times = np.array([0.0] + [e[0] for e in events] + [tf_d])
    arc_idx = np.zeros((n_phases, n), dtype=int)
    cur = np.zeros(n, dtype=int)
    for p in range(n_phases):
        arc_idx[p] = cur
        if p < n_phases - 1:
            cur[events[p][1]] += 1
    kinds = [[structure[j][arc_idx[p, j]].kind for j in range(n)] for p in range(n_phases)]
    d0 = np.maximum(np.diff(times), 0.0)
    h_direct = tf_d / max(direct_solution.nodes, 1)
    min_steps = max(4, substeps_per_phase // 8)
    steps_of = [
        max(min_steps, round(substeps_per_phase * n_phases * d0[p] / max(tf_d, 1e-300))) for p in range(n_phases)
    ]
    pieces_of: list[int] = []
    for p in range(n_phases):
        if not any(k == "s" for k in kinds[p]):
            pieces_of.append(1)
        elif controls_per_phase is not None:
            pieces_of.append(max(1, int(controls_per_phase)))
        else:
            pieces_of.append(int(np.clip(math.ceil(d0[p] / h_direct - 1e-9), 8, 64)))
    return PhaseLayout(times, d0, arc_idx, kinds, steps_of, pieces_of)


@dataclass
class FreeControls:
    """The free control nodes of the unsaturated arcs, one symbol per arc.

    A joint's control on an ``'s'`` arc is piecewise linear and continuous along
    the arc, with one node per control piece boundary of the arc's phases.

    Attributes:
        symbols: One CasADi vector of node values per ``'s'`` arc [N*m or N].
        lower, upper: Their bounds ``-+u_max``.
        guess: Their initial values, from the direct controls inside the arc.
        node_of: ``(p, j) -> (symbol, offset)``: the node of joint ``j`` at the start of phase ``p``.
    """

    symbols: list[ca.MX] = field(default_factory=list)
    lower: list[FloatArray] = field(default_factory=list)
    upper: list[FloatArray] = field(default_factory=list)
    guess: list[FloatArray] = field(default_factory=list)
    node_of: dict[tuple[int, int], tuple[ca.MX, int]] = field(default_factory=dict)


def free_controls(
    problem: TimeOptimalProblem,
    structure: Sequence[Sequence[Arc]],
    layout: PhaseLayout,
    direct_solution: DirectSolution,
) -> FreeControls:
    """Symbols, bounds and initial values of the control nodes on every ``'s'`` arc."""
    out = FreeControls()
    times, pieces_of = layout.times, layout.pieces
    t_mid = 0.5 * (direct_solution.t[:-1] + direct_solution.t[1:])
    for j in range(problem.n):
        for a, arc in enumerate(structure[j]):
            if arc.kind != "s":
                continue
            phases = layout.phases_of(j, a)
            n_nodes = sum(pieces_of[p] for p in phases) + 1
            sym = ca.MX.sym(f"c_{j}_{a}", n_nodes)
            out.symbols.append(sym)
            out.lower.append(np.full(n_nodes, -problem.u_max[j]))
            out.upper.append(np.full(n_nodes, problem.u_max[j]))
            t_nodes = np.concatenate(
                [np.linspace(times[p], times[p + 1], pieces_of[p] + 1)[:-1] for p in phases]
                + [[times[phases[-1] + 1]]]
            )
            # sample the direct controls from inside the arc only, so that the
            # junction nodes do not average the neighbouring bang value in
            inside = (t_mid >= arc.t_start) & (t_mid <= arc.t_end)
            if np.any(inside):
                guess_u = np.interp(t_nodes, t_mid[inside], direct_solution.tau[inside, j])
            else:
                guess_u = np.interp(t_nodes, t_mid, direct_solution.tau[:, j])
            out.guess.append(np.clip(guess_u, -problem.u_max[j], problem.u_max[j]))
            offset = 0
            for p in phases:
                out.node_of[(p, j)] = (sym, offset)
                offset += pieces_of[p]
    return out
