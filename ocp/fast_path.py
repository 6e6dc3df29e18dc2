"""The EMTC fast path: a bang-bang plan of :func:`ocp.near_min_time.solve_multi`, refined directly.

:func:`ocp.emtc.solve_emtc` (with ``starts=None``, its default) tries this first:

1. :func:`ocp.near_min_time.solve_multi` plans a bang-bang motion (compiled rollouts, SLSQP on
   the switching instants; its own ZNW seed);
2. when the plan is purely bang-bang (no cruise arcs), its switching structure goes straight to
   the switching-time refinement :func:`ocp.core.bang_refine.refine_bang_bang` (exact
   sensitivities, reduced-space Newton) -- no direct multiple-shooting solve;
3. :func:`ocp.emtc.solve_emtc` then re-simulates the refined control independently, checks the
   minimum principle and both invariants (:mod:`ocp.invariants`); only when all of them pass is
   the answer returned (the multi-start is skipped, and the result message says so). Otherwise
   the full multi-start runs.

Units: s, rad or m, N·m or N.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass

from znw_pin import Arm

from .core.bang_refine import refine_bang_bang
from .core.multistart import LocalOptimum, OcpResult
from .core.problem import TimeOptimalProblem
from .core.structure import Arc

__all__ = ["FastPlan", "bang_bang_plan_structure", "fast_refined", "plan_summary"]

logger = logging.getLogger(__name__)


@dataclass
class FastPlan:
    """Outcome of :func:`fast_refined`: ``result`` (an :class:`OcpResult` with the refined plan, or
    None) and ``reason`` (why not, or what was done), with the wall times of both stages (s)."""

    result: OcpResult | None
    reason: str
    plan_patterns: list[str]
    plan_tf: float
    plan_time_s: float
    refine_time_s: float


def bang_bang_plan_structure(switch_times: Sequence[Sequence[float]], patterns: Sequence[str],
                             tf: float) -> list[list[Arc]]:
    """Per joint, the arcs of a bang-bang plan (pattern chars ``+``/``-``, switches in s)."""
    out: list[list[Arc]] = []
    for sw, pat in zip(switch_times, patterns):
        edges = [0.0, *[float(t) for t in sw], float(tf)]
        if len(pat) != len(edges) - 1:
            raise ValueError(f"pattern {pat!r} does not match {len(sw)} switches")
        out.append([Arc(k, a, b) for k, a, b in zip(pat, edges[:-1], edges[1:])])  # type: ignore[arg-type]
    return out


def fast_refined(arm: Arm, problem: TimeOptimalProblem, *, velocity_limits: bool) -> FastPlan:
    """Plan with :func:`solve_multi` and refine its bang-bang structure (see the module docstring)."""
    from .near_min_time import solve_multi

    nan = float("nan")
    t0 = time.perf_counter()
    try:
        plan = solve_multi(arm, problem.q0, problem.qf, velocity_limits=velocity_limits, pmp_check=False)
    except Exception as exc:  # noqa: BLE001 - the fast path is optional
        return FastPlan(None, f"near-minimum-time planner failed: {exc}", [], nan, time.perf_counter() - t0, 0.0)
    t_plan = time.perf_counter() - t0
    pats = list(plan.patterns)
    if not plan.found:
        return FastPlan(None, f"near-minimum-time plan not verified ({plan.status})", pats, float(plan.tf), t_plan, 0.0)
    if any(set(p) - set("+-") for p in pats):
        return FastPlan(None, f"plan {'/'.join(pats)} has non-bang arcs (cruise arcs are not refined on the fast "
                        "path)", pats, float(plan.tf), t_plan, 0.0)
    t1 = time.perf_counter()
    structure = bang_bang_plan_structure(plan.switch_times, pats, float(plan.tf))
    ref = refine_bang_bang(arm.model, problem, structure)
    t_ref = time.perf_counter() - t1
    if not ref.found:
        return FastPlan(None, f"bang-bang refinement failed ({ref.status})", pats, float(plan.tf), t_plan, t_ref)
    if ref.path_violation > 1e-6:
        return FastPlan(None, f"refined plan violates the state bounds by {ref.path_violation:.2g}", pats,
                        float(plan.tf), t_plan, t_ref)
    res = OcpResult(True, float(ref.tf), ref, None, ref.structure, list(ref.patterns),
                    [LocalOptimum(float(ref.tf), tuple(ref.patterns))], [ref], [], exact=True)
    logger.info("emtc fast path: plan %s tf=%.9g (%.2f s) refined to tf=%.12g (%.2f s)", "/".join(pats), plan.tf,
                t_plan, ref.tf, t_ref)
    return FastPlan(res, "ok", pats, float(plan.tf), t_plan, t_ref)


def plan_summary(fp: FastPlan) -> str:
    """One sentence on the fast path, for the result message."""
    return (f"bang-bang plan {'/'.join(fp.plan_patterns)} (t_f {fp.plan_tf:.9g} s, {fp.plan_time_s:.2f} s) "
            f"refined by sensitivities ({fp.refine_time_s:.2f} s)")
