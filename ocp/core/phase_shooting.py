"""The switching-time NLP: multiple shooting over the phases of a fixed structure.

Decision variables ``w = [d, c, x]``: the phase durations ``d_p >= 0`` [s]
(``t_f = sum d_p``), the free control nodes ``c`` of the unsaturated arcs
(:class:`ocp.core.phases.FreeControls`) and the states ``x`` at the start of
every control piece except ``t = 0`` (continuity constraints between pieces).
Every phase is integrated with fixed-size RK4 steps; on ``'+'``/``'-'`` arcs
the control is ``+-u_max``.  The terminal state and ``tf_bounds`` are
constraints, the ``q``/``v`` boxes are imposed on the shooting nodes and,
optionally, on every RK4 substep.

Units: times in s, states in rad or m and rad/s or m/s, torques in N*m or N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np

from .direct import DirectSolution
from .phases import FreeControls, PhaseLayout
from .problem import FloatArray, TimeOptimalProblem
from .rk4 import make_rk4_step
from .structure import arc_sign

__all__ = ["PhaseNlp", "phase_nlp"]


@dataclass
class PhaseNlp:
    """The NLP of :func:`phase_nlp`, with its initial point and bounds.

    Attributes:
        nlp: CasADi NLP ``{"x": w, "f": t_f, "g": g}``.
        w0: Initial point (guessed durations, direct controls, interpolated direct states).
        bounds: ``lbx``, ``ubx``, ``lbg``, ``ubg`` of the CasADi solver.
        trajectory: ``w -> (x on every substep (2n, M+1), step sizes (M,), controls (n, M))``.
        box_lo, box_hi: State boxes ``[q, v]`` (``-+inf`` where unbounded).
    """

    nlp: dict[str, ca.MX]
    w0: FloatArray
    bounds: dict[str, FloatArray]
    trajectory: ca.Function
    box_lo: FloatArray
    box_hi: FloatArray


def phase_nlp(
    problem: TimeOptimalProblem,
    layout: PhaseLayout,
    controls: FreeControls,
    direct_solution: DirectSolution,
    path_constraints: Literal["nodes", "substeps"],
) -> PhaseNlp:
    """Build the switching-time NLP of ``layout`` (see the module docstring)."""
    n = problem.n
    n_phases = layout.n_phases
    d = ca.MX.sym("d", n_phases)
    lo, hi = problem.q_bounds
    vb = problem.v_bound
    box_lo = np.concatenate([lo, -vb])
    box_hi = np.concatenate([hi, vb])
    shots = _shoot(problem, layout, controls, direct_solution, d, box_lo, box_hi)
    x_all = ca.horzcat(*shots.states)
    w = ca.vertcat(d, *controls.symbols, *shots.node_syms)
    tf_expr = ca.sum1(d)
    n_def = 2 * n * len(shots.defects)
    g_parts: list[ca.MX] = [shots.x_end - problem.xf, *shots.defects, tf_expr]
    lbg_parts: list[FloatArray] = [np.zeros(2 * n), np.zeros(n_def), np.array([problem.tf_bounds[0]])]
    ubg_parts: list[FloatArray] = [np.zeros(2 * n), np.zeros(n_def), np.array([problem.tf_bounds[1]])]
    n_cols = x_all.shape[1]
    for r in range(2 * n if path_constraints == "substeps" else 0):
        if math.isfinite(box_lo[r]) or math.isfinite(box_hi[r]):
            g_parts.append(x_all[r, 1:-1].T)
            lbg_parts.append(np.full(n_cols - 2, box_lo[r]))
            ubg_parts.append(np.full(n_cols - 2, box_hi[r]))
    n_nodes = len(shots.node_syms)
    w0 = np.concatenate([layout.durations, *controls.guess, *shots.node_guess])
    bounds = {
        "lbx": np.concatenate([np.zeros(n_phases), *controls.lower, np.tile(box_lo, n_nodes)]),
        "ubx": np.concatenate([np.full(n_phases, problem.tf_bounds[1]), *controls.upper, np.tile(box_hi, n_nodes)]),
        "lbg": np.concatenate(lbg_parts),
        "ubg": np.concatenate(ubg_parts),
    }
    trajectory = ca.Function("traj", [w], [x_all, ca.vertcat(*shots.steps_h), ca.horzcat(*shots.ctrl_cols)])
    return PhaseNlp({"x": w, "f": tf_expr, "g": ca.vertcat(*g_parts)}, w0, bounds, trajectory, box_lo, box_hi)


@dataclass
class _Shots:
    """The multiple-shooting pieces of :func:`_shoot`."""

    states: list[Any]  # the substep states, piece by piece (first: x0)
    x_end: Any  # the state at t_f
    node_syms: list[ca.MX]  # shooting-node states
    node_guess: list[FloatArray]
    defects: list[Any]  # continuity constraints
    steps_h: list[Any]  # step sizes, piece by piece
    ctrl_cols: list[Any]  # controls at the start of every substep, piece by piece


def _shoot(
    problem: TimeOptimalProblem,
    layout: PhaseLayout,
    controls: FreeControls,
    direct_solution: DirectSolution,
    d: ca.MX,
    box_lo: FloatArray,
    box_hi: FloatArray,
) -> _Shots:
    """Integrate every control piece from its own shooting node.

    A state variable starts every control piece (except at ``t = 0``); its
    initial guess interpolates the direct solution's states, so the refinement
    starts close to feasibility even when the open-loop dynamics are sensitive
    (single shooting over the whole horizon is not robust).
    """
    n = problem.n
    step = make_rk4_step(problem)
    acc_cache: dict[int, ca.Function] = {}
    x_dir = np.hstack([direct_solution.q, direct_solution.v])
    x = ca.MX(problem.x0)
    shots = _Shots([x], x, [], [], [], [], [])
    for p in range(layout.n_phases):
        pieces = layout.pieces[p]
        k_steps = max(2 if pieces > 1 else 1, math.ceil(layout.steps[p] / pieces))
        if k_steps not in acc_cache:
            acc_cache[k_steps] = step.mapaccum("phase_acc", k_steps)
        acc = acc_cache[k_steps]
        h = d[p] / (pieces * k_steps)
        for m in range(pieces):
            if p > 0 or m > 0:
                xn = ca.MX.sym(f"x_{p}_{m}", 2 * n)
                t_node = layout.times[p] + layout.durations[p] * m / pieces
                shots.node_guess.append(
                    np.clip([np.interp(t_node, direct_solution.t, x_dir[:, r]) for r in range(2 * n)], box_lo, box_hi)
                )
                shots.node_syms.append(xn)
                shots.defects.append(x - xn)
                x = xn
            ua, ub = _piece_controls(problem, layout, controls, p, m, k_steps)
            xs = acc(x, ua, ub, ca.repmat(h, 1, k_steps))
            shots.states.append(xs)
            shots.ctrl_cols.append(ua)
            shots.steps_h.append(ca.repmat(h, k_steps, 1))
            x = xs[:, -1]
    shots.x_end = x
    return shots


def _piece_controls(
    problem: TimeOptimalProblem, layout: PhaseLayout, controls: FreeControls, p: int, m: int, k_steps: int
) -> tuple[ca.MX, ca.MX]:
    """Controls at the start and end of each of the ``k_steps`` RK4 steps of piece ``m`` of phase ``p``.

    Linear in time between the piece's two nodes on ``'s'`` arcs, ``+-u_max`` on bangs.
    """
    frac_a = ca.DM(np.arange(k_steps).reshape(1, -1) / k_steps)
    frac_b = ca.DM(np.arange(1, k_steps + 1).reshape(1, -1) / k_steps)
    rows_a: list[ca.MX] = []
    rows_b: list[ca.MX] = []
    for j, kind in enumerate(layout.kinds[p]):
        if kind == "s":
            sym, off = controls.node_of[(p, j)]
            c0, c1 = sym[off + m], sym[off + m + 1]
            rows_a.append(c0 + (c1 - c0) * frac_a)
            rows_b.append(c0 + (c1 - c0) * frac_b)
        else:
            val = arc_sign(kind) * problem.u_max[j]
            rows_a.append(ca.MX(ca.DM.ones(1, k_steps) * val))
            rows_b.append(ca.MX(ca.DM.ones(1, k_steps) * val))
    return ca.vertcat(*rows_a), ca.vertcat(*rows_b)
