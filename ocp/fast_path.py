"""The EMTC fast path: a bang-bang plan of :func:`ocp.near_min_time.solve_multi`, refined directly.

:func:`ocp.emtc.solve_emtc` (with ``starts=None``, its default) tries this first:

1. :func:`ocp.near_min_time.solve_multi` plans a bang-bang motion (compiled rollouts, SLSQP on
   the switching instants), once from its ZNW seed and once from its double-integrator seed;
2. when the plan is purely bang-bang (no cruise arcs), its switching structure goes straight to
   the switching-time refinement :func:`ocp.bang_refine.refine_bang_bang` (exact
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
from dataclasses import dataclass, field

from znw_pin import Arm

from .bang_refine import refine_bang_bang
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
    #: Some verified plan cruised at a velocity limit (arcs ``'c'``/``'k'``): the limits bind.
    cruise: bool = False
    #: The planner's verified answers (:class:`ocp.near_min_time.MultiResult`, ``found``), one per seed
    #: that gave one (for the ``planner`` invariant of :mod:`ocp.invariants`).
    plans: list = field(default_factory=list)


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
    """Plan with :func:`solve_multi` from two seeds (its ZNW seed and its decoupled double-integrator
    seed: like the multi-start's ZNW and straight-line starts, they can reach different extremals,
    e.g. thesis 2R case 4) and refine every distinct bang-bang plan (see the module docstring);
    the refined extremal with the least t_f is returned, the others are its local optima."""
    from .near_min_time import solve_multi

    nan = float("nan")
    t_plan = t_ref = 0.0
    reasons: list[str] = []
    refined = []
    seen: list[tuple[tuple[str, ...], float]] = []
    plan_pats: list[str] = []
    plan_tf = nan
    cruise = False
    verified: list = []
    for znw_seed in (True, False):
        t0 = time.perf_counter()
        try:
            # (no level stage and no kinematic motion: their plans have level or acceleration arcs, which the fast
            # path does not refine)
            plan = solve_multi(arm, problem.q0, problem.qf, velocity_limits=velocity_limits, pmp_check=False,
                               znw_seed=znw_seed, levels=False, kinematic=False)
        except Exception as exc:  # noqa: BLE001 - the fast path is optional
            reasons.append(f"near-minimum-time planner failed: {exc}")
            t_plan += time.perf_counter() - t0
            continue
        t_plan += time.perf_counter() - t0
        pats = list(plan.patterns)
        if not plan.found:
            reasons.append(f"near-minimum-time plan not verified ({plan.status})")
            continue
        verified.append(plan)
        if any(set(p) & set("ck") for p in pats):
            cruise = True
        if any(set(p) - set("+-") for p in pats):
            reasons.append(f"plan {'/'.join(pats)} has non-bang arcs (cruise arcs, coasts, rests and holds are not refined on the fast path)")
            continue
        key = (tuple(pats), float(plan.tf))
        if any(k[0] == key[0] and abs(k[1] - key[1]) <= 1e-6 * key[1] for k in seen):
            continue
        seen.append(key)
        t1 = time.perf_counter()
        structure = bang_bang_plan_structure(plan.switch_times, pats, float(plan.tf))
        ref = refine_bang_bang(arm.model, problem, structure)
        t_ref += time.perf_counter() - t1
        if not ref.found:
            reasons.append(f"bang-bang refinement of {'/'.join(pats)} failed ({ref.status})")
            continue
        if ref.path_violation > 1e-6:
            reasons.append(f"refined plan {'/'.join(pats)} violates the state bounds by {ref.path_violation:.2g}")
            continue
        refined.append((ref, pats, float(plan.tf)))
    if not refined:
        return FastPlan(None, "; ".join(reasons) or "no plan", plan_pats, plan_tf, t_plan, t_ref, cruise, verified)
    refined.sort(key=lambda e: e[0].tf)
    ref, plan_pats, plan_tf = refined[0]
    optima = sorted({(round(r.tf, 12), tuple(r.patterns)): LocalOptimum(float(r.tf), tuple(r.patterns))
                     for r, _, _ in refined}.values(), key=lambda o: o.tf)
    res = OcpResult(True, float(ref.tf), ref, None, ref.structure, list(ref.patterns), optima,
                    [r for r, _, _ in refined], [], exact=True)
    logger.info("emtc fast path: plan %s tf=%.9g refined to tf=%.12g (plans %.2f s, refinements %.2f s)",
                "/".join(plan_pats), plan_tf, ref.tf, t_plan, t_ref)
    return FastPlan(res, "ok", plan_pats, plan_tf, t_plan, t_ref, cruise, verified)


def plan_summary(fp: FastPlan) -> str:
    """One sentence on the fast path, for the result message."""
    n_opt = len(fp.result.local_optima) if fp.result is not None else 0
    return (f"best of the bang-bang plans of solve_multi from its ZNW and double-integrator seeds: "
            f"{'/'.join(fp.plan_patterns)} (t_f {fp.plan_tf:.9g} s; plans {fp.plan_time_s:.2f} s), refined by "
            f"sensitivities ({fp.refine_time_s:.2f} s; {n_opt} distinct extremal{'s' if n_opt != 1 else ''})")
