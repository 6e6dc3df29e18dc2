"""Switching-time refinement of a detected structure (:func:`refine`, :class:`RefinedSolution`).

The direct method ties the switching times to its mesh.  :func:`refine` keeps
the switching *structure* of a direct solution and optimizes the phase
durations instead (plus free controls on unsaturated arcs), integrating every
phase with many RK4 substeps, which recovers ``t_f`` and the switching times
to high accuracy; the result is re-simulated with CVODES
(:mod:`ocp.core.verification`) and the substeps are doubled while that check
fails.

Caveats:

* The refinement keeps the *order* of all switches (across joints) found by
  the direct solution.  A spurious arc shows up as a phase of zero length
  (reported in :attr:`RefinedSolution.spurious_arcs`); a missing arc or a
  wrongly ordered pair of near-simultaneous switches of different joints
  cannot be repaired here and gives a larger (or infeasible) refined ``t_f``
  (:func:`ocp.core.multistart.solve` tries swapping such pairs).
* Unsaturated (``'s'``) arcs are parametrized by a piecewise-linear control,
  so on genuinely singular or state-constrained arcs the refined ``t_f`` is
  only as accurate as that parametrization (and a bang-bang arc mislabelled
  ``'s'`` is approximated by ramps).  Exactness (1e-10 relative) is reached
  on bang-bang structures; on non-unique (slack) joints the control is
  arbitrary but ``t_f`` is exact.

Units: times in s, states in rad or m and rad/s or m/s, torques in N*m or N.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np

from .direct import DirectSolution, node_arrays
from .ipopt import WARM_START_OPTIONS, NlpOutcome, solve_nlp, solver_options
from .phase_shooting import PhaseNlp, phase_nlp
from .phases import FreeControls, PhaseLayout, free_controls, phase_layout
from .problem import FloatArray, TimeOptimalProblem
from .structure import Arc, StructureError, arc_sign, pattern
from .verification import cvodes_terminal_defect

__all__ = ["RefinedSolution", "refine"]

logger = logging.getLogger(__name__)

#: IPOPT settings of the refinement (tight: the NLP is small and the optimum sharp).
_REFINE_IPOPT: dict[str, Any] = {
    "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-9, "ipopt.max_iter": 500, "ipopt.constr_viol_tol": 1e-11,
}


@dataclass
class RefinedSolution:
    """Result of :func:`refine`.

    Attributes:
        found: ``True`` if IPOPT converged.
        status: IPOPT return status (or ``"exception: ..."``).
        tf: Final time [s].
        switching_times: Per joint, the times [s] between consecutive arcs of
            the refined structure (collapsed arcs removed).
        patterns: Per joint, the refined arc pattern (e.g. ``"-+"``).
        structure: Per joint, the refined :class:`Arc` list.
        input_patterns: Per joint, the patterns of the structure that was refined.
        phase_durations: Optimal phase durations [s], shape ``(P,)``.
        phase_kinds: Per phase, one kind character per joint (e.g. ``"+-s"``).
        collapsed_phases: Indices of phases whose duration went to ~0.
        spurious_arcs: ``(joint, arc index in the input structure)`` of the arcs
            whose total duration collapsed to ~0 (the detected structure had a
            spurious arc).
        t: Fine time grid [s] (every RK4 substep), shape ``(M+1,)``.
        q: Positions on ``t``, shape ``(M+1, n)``.
        v: Velocities on ``t``, shape ``(M+1, n)``.
        tau: Controls at the start of each substep, shape ``(M, n)``.
        terminal_defect: ``max |x(t_f) - x_f|`` when the optimal control is
            re-simulated with CVODES (rtol = atol = 1e-14, or 1e-12 BDF fallback): an estimate of the
            RK4 discretization error (NaN if the check was skipped or failed).
        iterations: IPOPT iteration count.
        solve_time_s: Wall time of the NLP solve [s].
        path_violation: Largest excess of ``q``/``v`` over their boxes on the
            fine grid [rad, m, rad/s or m/s] (0 when feasible).
    """

    found: bool
    status: str
    tf: float
    switching_times: list[list[float]]
    patterns: list[str]
    structure: list[list[Arc]]
    input_patterns: list[str]
    phase_durations: FloatArray
    phase_kinds: list[str]
    collapsed_phases: list[int]
    spurious_arcs: list[tuple[int, int]]
    t: FloatArray
    q: FloatArray
    v: FloatArray
    tau: FloatArray
    terminal_defect: float
    iterations: int
    solve_time_s: float
    path_violation: float = 0.0
    _phase_controls: list[list[FloatArray]] = field(default_factory=list, repr=False)

    def _phase_table(self, p: int) -> Any:
        cache = self.__dict__.setdefault("_phase_tables", {})
        if p not in cache:  # per phase: its constant controls (bang arcs), or each joint's nodes and grid
            rows = [np.asarray(nodes, dtype=float).reshape(-1) for nodes in self._phase_controls[p]]
            if all(np.all(r == r[0]) for r in rows):
                cache[p] = np.array([r[0] for r in rows])
            else:
                cache[p] = [(r, None if r.size == 1 else np.linspace(0.0, 1.0, r.size)) for r in rows]
        return cache[p]

    def phase_constant(self, p: int) -> FloatArray | None:
        """The control [N*m or N] of phase ``p`` when it is constant over the phase (every joint on one
        value: bang arcs), else None (:meth:`phase_control` gives the same values)."""
        table = self._phase_table(p)
        return table.copy() if isinstance(table, np.ndarray) else None

    def phase_control(self, p: int, s: float) -> FloatArray:
        """Control [N*m or N] of phase ``p`` at normalized phase time ``s`` in [0, 1]."""
        table = self._phase_table(p)
        if isinstance(table, np.ndarray):
            return table.copy()
        out = np.empty(len(table))
        for j, (nodes, grid) in enumerate(table):
            out[j] = nodes[0] if grid is None else float(np.interp(s, grid, nodes))
        return out

    def control(self, t: float) -> FloatArray:
        """Optimal control ``tau(t)`` [N*m or N] of the refined solution (right-continuous)."""
        bounds = np.concatenate([[0.0], np.cumsum(self.phase_durations)])
        p = int(np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(self.phase_durations) - 1))
        d = self.phase_durations[p]
        return self.phase_control(p, 0.0 if d <= 0 else float(np.clip((t - bounds[p]) / d, 0.0, 1.0)))


def refine(
    problem: TimeOptimalProblem,
    structure: Sequence[Sequence[Arc]],
    direct_solution: DirectSolution,
    substeps_per_phase: int = 80,
    controls_per_phase: int | None = None,
    ipopt_options: dict[str, Any] | None = None,
    collapse_tol: float = 1e-6,
    verify: bool = True,
    path_constraints: Literal["nodes", "substeps"] = "substeps",
    defect_tol: float | None = 1e-8,
    max_doublings: int = 2,
) -> RefinedSolution:
    """Switching-time refinement of a detected structure.

    The horizon is cut into phases at the union of all joints' switching times
    (ties broken by joint index; the order of the switches is fixed by the
    structure; :mod:`ocp.core.phases`).  The decision variables are

    * the phase durations ``d_p >= 0`` [s] (``t_f = sum d_p``);
    * only where a joint is on an ``'s'`` arc: its control values on the nodes
      of a piecewise-linear (in time), continuous-along-the-arc control,
      bounded by ``u_max``; on ``'+'``/``'-'`` arcs the control is fixed at
      ``+-u_max``;
    * the states at the start of every control piece (multiple shooting, with
      continuity constraints), initialized from the direct solution
      (:mod:`ocp.core.phase_shooting`).

    Each phase is integrated with fixed-size RK4 steps: ``substeps_per_phase``
    per phase on average, allocated in proportion to the guessed phase
    durations (at least ``max(4, substeps_per_phase // 8)`` per phase and 2 per
    control piece).  On bang-bang structures the integration
    is the only approximation (RK4 error ~ (d_p/substeps)^4; ``t_f`` typically
    to 1e-10 relative with the default).  Terminal state and ``tf_bounds`` are
    enforced; ``t_f`` is minimized.  IPOPT starts warm
    (:data:`ocp.core.ipopt.WARM_START_OPTIONS`, which keeps active
    state-constrained arcs from being pushed into a worse local optimum), then
    cold if that fails.

    Args:
        problem: The problem.
        structure: Per joint, arcs covering ``[0, direct_solution.tf]`` (from
            :func:`ocp.core.structure.detect_structure`).
        direct_solution: Provides the initial guess (durations, free controls,
            states).
        substeps_per_phase: Average number of RK4 steps per phase.
        controls_per_phase: Control pieces per phase on phases where some joint
            is unsaturated; ``None``: as many as direct mesh intervals in the
            phase, clipped to ``[8, 64]``.
        ipopt_options: Extra IPOPT options (see :func:`ocp.core.direct.solve_direct`).
        collapse_tol: A phase (or arc) shorter than ``collapse_tol * t_f`` is
            reported as collapsed (spurious).
        verify: Re-simulate the optimal control with CVODES and report
            :attr:`RefinedSolution.terminal_defect`.
        path_constraints: Where the ``q``/``v`` boxes are imposed:
            ``"substeps"`` (every RK4 substep: the reported trajectory is
            feasible, but on state-constrained arcs the finite control
            parametrization makes ``t_f`` slightly conservative and the NLP
            degenerate/slower) or ``"nodes"`` (shooting nodes only, like the
            direct method: faster, ``t_f`` slightly optimistic; see
            :attr:`RefinedSolution.path_violation`).
        defect_tol: If the CVODES terminal defect (max-abs, state units)
            exceeds this, the refinement is repeated with twice the substeps,
            at most ``max_doublings`` times (``None``: never).
        max_doublings: See ``defect_tol``.

    Returns:
        A :class:`RefinedSolution`; never raises for a non-converged solve.
    """
    _check_inputs(problem, structure, direct_solution, path_constraints)
    substeps = max(1, int(substeps_per_phase))
    doublings_left = max_doublings
    while True:
        ref = _refine_once(problem, structure, direct_solution, substeps, controls_per_phase, ipopt_options,
                           collapse_tol, verify, path_constraints)
        defect = ref.terminal_defect
        too_large = ref.found and defect_tol is not None and math.isfinite(defect) and defect > defect_tol
        if not (too_large and doublings_left > 0):
            break
        logger.info("refine: terminal defect %.2g > %.2g with %d substeps per phase; doubling",
                    defect, defect_tol, substeps)
        substeps *= 2
        doublings_left -= 1
    if ref.spurious_arcs:
        logger.info("refine: spurious arcs collapsed to zero length: %s", ref.spurious_arcs)
    if too_large:
        logger.warning("refine: terminal defect %.3g under CVODES; increase substeps_per_phase", defect)
    logger.info(
        "refine: status=%s tf=%.12g phases=%d collapsed=%s iter=%d time=%.3fs defect=%.2g",
        ref.status, ref.tf, len(ref.phase_durations), ref.collapsed_phases, ref.iterations, ref.solve_time_s,
        defect,
    )
    return ref


def _check_inputs(
    problem: TimeOptimalProblem,
    structure: Sequence[Sequence[Arc]],
    direct_solution: DirectSolution,
    path_constraints: str,
) -> None:
    """Raise :class:`StructureError` unless ``structure`` fits the problem and the direct solution."""
    n = problem.n
    if len(structure) != n:
        raise StructureError(f"structure: expected {n} joints, got {len(structure)}")
    for j, arcs in enumerate(structure):
        if len(arcs) == 0:
            raise StructureError(f"structure[{j}]: empty arc list")
        for arc in arcs:
            if arc.kind not in ("+", "-", "s"):
                raise StructureError(f"structure[{j}]: unknown arc kind {arc.kind!r}")
    if not math.isfinite(direct_solution.tf):
        raise StructureError("direct_solution.tf: not finite (failed direct solve?)")
    if path_constraints not in ("nodes", "substeps"):
        raise StructureError(f"path_constraints: expected 'nodes' or 'substeps', got {path_constraints!r}")


def _refine_once(
    problem: TimeOptimalProblem,
    structure: Sequence[Sequence[Arc]],
    direct_solution: DirectSolution,
    substeps_per_phase: int,
    controls_per_phase: int | None,
    ipopt_options: dict[str, Any] | None,
    collapse_tol: float,
    verify: bool,
    path_constraints: Literal["nodes", "substeps"],
) -> RefinedSolution:
    """One refinement with ``substeps_per_phase`` RK4 steps per phase (no doubling)."""
    n = problem.n
    layout = phase_layout(structure, direct_solution, substeps_per_phase, controls_per_phase)
    controls = free_controls(problem, structure, layout, direct_solution)
    nlp = phase_nlp(problem, layout, controls, direct_solution, path_constraints)
    out, iterations, elapsed = _solve_warm_then_cold(nlp, ipopt_options)
    wopt = out.x

    durations = np.maximum(wopt[: layout.n_phases], 0.0)
    tf = float(np.sum(durations))
    phase_controls = _phase_controls(problem, layout, controls, wopt)
    x_num, h_num, u_num = (np.asarray(o, dtype=float) for o in nlp.trajectory(wopt))
    t_fine = np.concatenate([[0.0], np.cumsum(h_num.reshape(-1))])
    with np.errstate(invalid="ignore"):
        excess = np.maximum(x_num - nlp.box_hi[:, None], nlp.box_lo[:, None] - x_num)
    path_violation = float(max(0.0, np.nanmax(excess))) if excess.size else 0.0
    refined_structure, collapsed, spurious = _refined_structure(structure, layout, durations, collapse_tol)

    defect = float("nan")
    if verify and out.found:
        try:
            defect = cvodes_terminal_defect(problem, durations, layout.kinds, phase_controls, layout.pieces)
        except Exception as exc:  # noqa: BLE001 - the check is diagnostic only
            logger.warning("refine: CVODES verification failed: %s", exc)
    return RefinedSolution(
        found=out.found,
        status=out.status,
        tf=tf,
        switching_times=[[a.t_end for a in arcs[:-1]] for arcs in refined_structure],
        patterns=[pattern(arcs) for arcs in refined_structure],
        structure=refined_structure,
        input_patterns=[pattern(arcs) for arcs in structure],
        phase_durations=durations,
        phase_kinds=["".join(k) for k in layout.kinds],
        collapsed_phases=collapsed,
        spurious_arcs=spurious,
        t=t_fine,
        **node_arrays(x_num, u_num, n),
        terminal_defect=defect,
        iterations=iterations,
        solve_time_s=elapsed,
        path_violation=path_violation,
        _phase_controls=phase_controls,
    )


def _solve_warm_then_cold(nlp: PhaseNlp, ipopt_options: dict[str, Any] | None) -> tuple[NlpOutcome, int, float]:
    """Solve from a warm interior-point start, then from IPOPT's default one if that fails.

    Returns the last outcome, the total iteration count and the total solve time [s].
    """
    attempts = (("warm", {**_REFINE_IPOPT, **WARM_START_OPTIONS}), ("cold", _REFINE_IPOPT))
    iterations, elapsed = 0, 0.0
    out: NlpOutcome | None = None
    for label, defaults in attempts:
        out = solve_nlp("znw_refine", nlp.nlp, solver_options(defaults, ipopt_options), nlp.w0, **nlp.bounds)
        iterations += max(0, out.iterations)
        elapsed += out.solve_time_s
        if out.found:
            break
        logger.info("refine: %s start failed (%s)", label, out.status)
    assert out is not None
    return out, iterations, elapsed


def _phase_controls(
    problem: TimeOptimalProblem, layout: PhaseLayout, controls: FreeControls, wopt: FloatArray
) -> list[list[FloatArray]]:
    """Per phase and joint, the numeric control nodes: the optimal ones on ``'s'`` arcs, ``[u, u]`` on bangs."""
    values: dict[int, FloatArray] = {}
    offset = layout.n_phases
    for sym in controls.symbols:
        values[id(sym)] = wopt[offset : offset + sym.numel()]
        offset += sym.numel()
    phase_controls: list[list[FloatArray]] = []
    for p in range(layout.n_phases):
        row: list[FloatArray] = []
        for j in range(problem.n):
            kind = layout.kinds[p][j]
            if kind == "s":
                sym, off = controls.node_of[(p, j)]
                row.append(values[id(sym)][off : off + layout.pieces[p] + 1].copy())
            else:
                row.append(np.full(2, arc_sign(kind) * problem.u_max[j]))
        phase_controls.append(row)
    return phase_controls


def _refined_structure(
    structure: Sequence[Sequence[Arc]], layout: PhaseLayout, durations: FloatArray, collapse_tol: float
) -> tuple[list[list[Arc]], list[int], list[tuple[int, int]]]:
    """The structure on the optimal durations, without collapsed arcs.

    Returns ``(structure, collapsed phases, spurious (joint, arc) pairs)``; a phase
    or arc shorter than ``collapse_tol * t_f`` is collapsed, and the gap it leaves
    is closed by a switch at its midpoint.
    """
    tf = float(np.sum(durations))
    thr = collapse_tol * max(tf, 1e-300)
    collapsed = [p for p in range(layout.n_phases) if durations[p] < thr]
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    refined: list[list[Arc]] = []
    spurious: list[tuple[int, int]] = []
    for j, arcs in enumerate(structure):
        arcs_j: list[Arc] = []
        for a, arc in enumerate(arcs):
            phases = layout.phases_of(j, a)
            dur = float(sum(durations[p] for p in phases)) if phases else 0.0
            if dur < thr:
                if len(arcs) > 1:
                    spurious.append((j, a))
                continue
            t0 = float(bounds[phases[0]])
            t1 = float(bounds[phases[-1] + 1])
            if arcs_j and arcs_j[-1].kind == arc.kind:
                arcs_j[-1] = Arc(arc.kind, arcs_j[-1].t_start, t1)
            else:
                arcs_j.append(Arc(arc.kind, t0, t1))
        if not arcs_j:
            arcs_j = [Arc(arcs[0].kind, 0.0, tf)]
        edges = [0.0] + [0.5 * (a.t_end + b.t_start) for a, b in zip(arcs_j[:-1], arcs_j[1:])] + [tf]
        refined.append([Arc(a.kind, edges[i], edges[i + 1]) for i, a in enumerate(arcs_j)])
    return refined, collapsed, spurious
