"""Multi-start driver (:func:`solve`), local optima and the mesh study (:func:`mesh_study`).

:func:`solve` chains the three stages -- :func:`ocp.core.direct.solve_direct`
from several guesses, :func:`ocp.core.structure.detect_structure` and
:func:`ocp.core.refine.refine` -- groups the converged direct solutions into
distinct local optima and accepts a refinement only if it does not lose to its
direct seed.  :func:`mesh_study` reports the direct ``t_f`` for several mesh
sizes.

Units: times in s.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from .direct import DirectSolution, solve_direct
from .guess import Guess
from .problem import TimeOptimalProblem
from .refine import RefinedSolution, refine
from .structure import Arc, detect_structure, pattern, structure_events

__all__ = ["LocalOptimum", "OcpResult", "mesh_study", "refine_with_reordering", "solve"]

logger = logging.getLogger(__name__)


class LocalOptimum(NamedTuple):
    """A distinct local optimum of the direct problem: ``(tf [s], patterns per joint)``."""

    tf: float
    patterns: tuple[str, ...]


@dataclass
class OcpResult:
    """Result of :func:`solve`.

    Attributes:
        found: ``True`` if at least one direct solve converged.
        tf: Best final time [s] (refined if refinement succeeded, else direct).
        refined: Best refined solution (``None`` if not refined or failed).
        direct: Direct solution of the best local optimum (``None`` if none converged).
        structure: Switching structure of the best solution (refined if available).
        patterns: Per joint, the pattern of the best solution.
        local_optima: Distinct converged direct optima ``(tf, patterns)``,
            sorted by ``tf``; grouped by pattern and ``tf`` within ``tf_rtol``.
        refined_optima: Refined solutions of the optima that were refined
            (same order as the refined entries of ``local_optima``).
        direct_solutions: Every direct solution, one per guess (including failures).
        exact: ``True`` if ``tf`` comes from an accepted refinement (converged,
            not worse than its direct seed by more than ``accept_rtol``, path
            violation below ``1e-6``); ``False`` if it is a mesh-limited direct
            value.
    """

    found: bool
    tf: float
    refined: RefinedSolution | None
    direct: DirectSolution | None
    structure: list[list[Arc]]
    patterns: list[str]
    local_optima: list[LocalOptimum]
    refined_optima: list[RefinedSolution]
    direct_solutions: list[DirectSolution]
    exact: bool = False


def _swap_collapsed_switches(
    structure: Sequence[Sequence[Arc]], tf: float, collapsed: Sequence[int]
) -> list[list[Arc]] | None:
    """The structure with the order of the two switches around each collapsed phase swapped.

    :func:`refine` keeps the order of all switches.  When the direct mesh puts two
    near-simultaneous switches of *different* joints in the wrong order, the refinement
    drives the interior phase between them to zero length (a constrained optimum on
    ``d_p >= 0``, not an extremal).  Phase ``p`` lies between switch events ``p - 1`` and
    ``p`` (:func:`structure_events`); if they belong to different joints, their switching
    times are exchanged around their midpoint.  Returns ``None`` when no collapsed interior
    phase separates two different joints.
    """
    events = structure_events(structure, tf)
    new = [list(arcs) for arcs in structure]
    used: set[int] = set()
    changed = False
    for p in sorted(set(int(c) for c in collapsed)):
        if p < 1 or p > len(events) - 1 or (p - 1) in used or p in used:
            continue
        (ta, ja, aa), (tb, jb, ab) = events[p - 1], events[p]
        if ja == jb:
            continue  # a spurious arc of one joint, not an ordering problem
        mid = 0.5 * (ta + tb)
        eps = max(0.25 * (tb - ta), 1e-9 * tf)
        for j, a, t_new in ((ja, aa, mid + eps), (jb, ab, mid - eps)):
            lo = new[j][a].t_start
            hi = new[j][a + 1].t_end
            t_new = float(np.clip(t_new, lo, hi))
            new[j][a] = Arc(new[j][a].kind, lo, t_new)
            new[j][a + 1] = Arc(new[j][a + 1].kind, t_new, hi)
        used.update((p - 1, p))
        changed = True
    return new if changed else None


def refine_with_reordering(
    problem: TimeOptimalProblem,
    structure: list[list[Arc]],
    direct_solution: DirectSolution,
    refine_options: dict[str, Any] | None,
    max_reorders: int,
) -> RefinedSolution:
    """:func:`refine`, repeated with swapped switch orders while that lowers ``t_f``.

    See :func:`_swap_collapsed_switches`; a swap is kept only if the refinement converges to a
    smaller ``t_f`` (by more than 1e-12 relative).
    """
    opts = refine_options or {}
    ref = refine(problem, structure, direct_solution, **opts)
    for _ in range(max(0, int(max_reorders))):
        if not ref.found or not ref.collapsed_phases:
            break
        swapped = _swap_collapsed_switches(structure, float(direct_solution.tf), ref.collapsed_phases)
        if swapped is None:
            break
        cand = refine(problem, swapped, direct_solution, **opts)
        if not cand.found or not cand.tf < ref.tf * (1.0 - 1e-12):
            logger.info("solve: swapping the switches around collapsed phases %s did not lower tf (%.12g vs %.12g)",
                        ref.collapsed_phases, cand.tf, ref.tf)
            break
        logger.info("solve: swapped the switches around collapsed phases %s: tf %.12g -> %.12g",
                    ref.collapsed_phases, ref.tf, cand.tf)
        structure, ref = swapped, cand
    return ref


def _distinct_optima(
    problem: TimeOptimalProblem, directs: Sequence[DirectSolution], detect_tol: float, tf_rtol: float
) -> list[tuple[LocalOptimum, DirectSolution, list[list[Arc]]]]:
    """The converged direct solutions, best ``t_f`` first, one per ``(patterns, t_f within tf_rtol)``.

    Each entry is ``(optimum, its best direct solution, its detected structure)``.
    """
    groups: list[tuple[LocalOptimum, DirectSolution, list[list[Arc]]]] = []
    for sol in sorted((s for s in directs if s.found), key=lambda s: s.tf):
        struct = detect_structure(sol, problem.u_max, tol=detect_tol)
        pats = tuple(pattern(a) for a in struct)
        if any(g[0].patterns == pats and abs(sol.tf - g[0].tf) <= tf_rtol * g[0].tf for g in groups):
            continue
        groups.append((LocalOptimum(sol.tf, pats), sol, struct))
    return groups


def solve(
    problem: TimeOptimalProblem,
    nodes: int = 100,
    guesses: Sequence[Guess | None] | None = None,
    refine: bool = True,
    refine_all: bool = False,
    tf_rtol: float = 1e-3,
    substeps: int = 1,
    detect_tol: float = 1e-3,
    ipopt_options: dict[str, Any] | None = None,
    refine_options: dict[str, Any] | None = None,
    accept_rtol: float = 1e-6,
    max_reorders: int = 3,
) -> OcpResult:
    """Multi-start direct solve, local-optimum grouping and refinement.

    Args:
        problem: The problem.
        nodes: Mesh intervals of the direct solves.
        guesses: Initial guesses (``None`` entries -> :func:`default_guess`);
            ``None`` -> a single default guess.
        refine: Refine the best optimum with :func:`refine` (via
            :func:`refine_with_reordering`; the flag keeps its public name, callers pass
            ``refine=``).
        refine_all: Refine every distinct optimum (the best is then the lowest
            refined ``t_f``).
        tf_rtol: Relative ``t_f`` tolerance under which two direct optima with
            equal patterns are considered the same.
        substeps: RK4 steps per interval of the direct solves.
        detect_tol: ``tol`` of :func:`detect_structure`.
        ipopt_options: Extra IPOPT options for the direct solves.
        refine_options: Keyword arguments passed to :func:`refine`.
        accept_rtol: A refinement whose ``t_f`` exceeds its direct seed's by
            more than this relative amount is rejected (its structure was
            wrong; the refined solution is still listed in ``refined_optima``).
        max_reorders: When a refinement collapses the phase between switches of
            two different joints (the direct mesh ordered them wrongly), swap
            them and refine again, at most this many times, keeping a swap only
            if it lowers ``t_f`` (0: never).

    Returns:
        An :class:`OcpResult`.
    """
    starts: list[Guess | None] = list(guesses) if guesses is not None else [None]
    if not starts:
        starts = [None]
    directs = [solve_direct(problem, nodes, g, ipopt_options, substeps) for g in starts]

    groups = _distinct_optima(problem, directs, detect_tol, tf_rtol)
    logger.info("solve: %d/%d starts converged, %d distinct optima", sum(s.found for s in directs),
                len(directs), len(groups))
    if not groups:
        return OcpResult(False, float("nan"), None, None, [], [], [], [], directs)

    refined_list: list[RefinedSolution] = []
    best_ref: RefinedSolution | None = None
    best_direct = groups[0][1]
    if refine:
        targets = groups if refine_all else groups[:1]
        for _, sol, struct in targets:
            ref = refine_with_reordering(problem, struct, sol, refine_options, max_reorders)
            refined_list.append(ref)
            if not ref.found:
                continue
            if ref.tf > sol.tf * (1.0 + accept_rtol) or ref.path_violation > 1e-6:
                logger.warning(
                    "solve: refinement rejected (refined tf %.10g vs direct %.10g, path violation %.2g); "
                    "the detected structure %s is probably wrong", ref.tf, sol.tf, ref.path_violation,
                    ref.input_patterns,
                )
                continue
            if best_ref is None or ref.tf < best_ref.tf:
                best_ref = ref
                best_direct = sol
        if best_ref is None:
            logger.warning("solve: no refinement accepted; returning the direct (mesh-limited) optimum")
    if best_ref is not None:
        return OcpResult(True, best_ref.tf, best_ref, best_direct, best_ref.structure, list(best_ref.patterns),
                         [g[0] for g in groups], refined_list, directs, exact=True)
    struct0 = groups[0][2]
    return OcpResult(True, groups[0][1].tf, None, groups[0][1], struct0, [pattern(a) for a in struct0],
                     [g[0] for g in groups], refined_list, directs)


def mesh_study(
    problem: TimeOptimalProblem,
    nodes: Sequence[int] = (100, 200, 400),
    guess: Guess | None = None,
    warm_start: bool = True,
    ipopt_options: dict[str, Any] | None = None,
) -> dict[int, float]:
    """Direct ``t_f`` [s] for each mesh size (NaN where the solve failed).

    With ``warm_start`` each mesh is initialized from the previous converged
    solution with IPOPT's warm-start settings (meshes are solved in increasing
    order; a failed warm solve is retried from ``guess``).
    """
    out: dict[int, float] = {}
    current = guess
    warm = False
    for n_nodes in sorted(int(k) for k in nodes):
        sol = solve_direct(problem, n_nodes, current, ipopt_options, warm=warm)
        if warm and not sol.found:
            sol = solve_direct(problem, n_nodes, guess, ipopt_options)
        out[n_nodes] = sol.tf if sol.found else float("nan")
        if warm_start and sol.found:
            current = sol.as_guess()
            warm = True
    return out
