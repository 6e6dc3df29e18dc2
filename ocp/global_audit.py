"""A cheap global check of an EMTC extremal: coarse direct solves from random starts.

The fast path (:mod:`ocp.fast_path`) refines the near-minimum-time planner's bang-bang plans from
two seeds (ZNW and a decoupled double integrator). Both seeds can lead to the same local extremal
while a lower one exists, and a local extremal passes the independent re-simulation, the
Pontryagin check and both invariants (EMTC <= ZNW, EMTC <= TOPP-RA straight path). Measured on
the committed 2R grid (``reports/two_link``, torque bounds only): on two samples of its moves (23
and 30) the fast path's t_f was 3-25 % above the 4-start direct multi-start's on 5 and 3 moves.

The audit solves the direct transcription on a coarse mesh (:data:`AUDIT_NODES` intervals) from
the multi-start's straight line and from random starts (its perturbed straight lines). The straight
line was added when the fast path, with SciPy 1.15.3's SLSQP, returned the local extremal 1.620396 s
of the thesis 2R case 4 (the minimum is 1.600571 s): both random starts reached 1.622039 s there,
the straight line 1.603583 s (SciPy 1.17's SLSQP leads the planner to the minimum directly). A
coarse t_f below the extremal's by more than :data:`AUDIT_MARGIN` shows that the extremal is not
the minimum. On 16 of those moves the coarse t_f lay 0.00-0.11 % *above* the fast path's on the 8
where that was the minimum (mesh error), and 2.8-20 % below it on the 8 where it was not; 2 starts
took 0.1-0.3 s on the 2R arm.
With the audit, ``solve_emtc`` gave the multi-start's t_f on all 30 moves of the second sample.
It is a check, not a proof: passing it means no start found a lower basin.

Units: s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .core.direct import solve_direct
from .core.guess import Guess
from .core.problem import TimeOptimalProblem

__all__ = ["AUDIT_MARGIN", "AUDIT_NODES", "AUDIT_STARTS", "AUDIT_MAX_JOINTS", "AuditResult", "audit_extremal"]

#: Mesh intervals of the audit's direct solves.
AUDIT_NODES = 30
#: Random starts of the audit (after the straight line).
AUDIT_STARTS = 2
#: A coarse t_f below the extremal's by more than this fraction fails the audit (the coarse mesh's
#: own error is upward, 0.00-0.11 % on the 2R grid).
AUDIT_MARGIN = 5e-3
#: Arms with more moving joints are not audited by default: a 30-interval direct solve of the UR5-6
#: took 15-25 s (interpreted CasADi Hessians), several times the fast path itself.
AUDIT_MAX_JOINTS = 3


@dataclass
class AuditResult:
    """Outcome of :func:`audit_extremal`.

    Attributes:
        passed: True: no coarse start reached below ``tf * (1 - margin)``; False: one did (the
            extremal is a local one); None: inconclusive (no coarse solve converged).
        tf: The audited extremal's t_f, s.
        best_tf: The lowest converged coarse t_f, s (nan if none).
        tfs: Each start's coarse t_f, s (nan where it did not converge).
        nodes: Mesh intervals of the coarse solves.
        margin: Relative margin of the test.
        time_s: Wall time of the audit, s.
        message: One sentence for the result message.
        best: The best coarse direct solution (a seed for the multi-start), or None.
    """

    passed: bool | None
    tf: float
    best_tf: float
    tfs: list[float]
    nodes: int
    margin: float
    time_s: float
    message: str
    best: Any = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no solution arrays)."""
        return {"passed": self.passed, "tf": self.tf, "best_tf": self.best_tf, "tfs": list(self.tfs),
                "nodes": self.nodes, "margin": self.margin, "solve_time_s": self.time_s, "message": self.message}


def audit_extremal(problem: TimeOptimalProblem, tf: float, guesses: Sequence[Guess], *, nodes: int = AUDIT_NODES,
                   margin: float = AUDIT_MARGIN, ipopt_options: dict[str, Any] | None = None) -> AuditResult:
    """Coarse direct solves of ``problem`` from ``guesses``; does any reach below ``tf * (1 - margin)``?

    Args:
        problem: The minimum-time problem the extremal solves.
        tf: The extremal's final time, s.
        guesses: Initial guesses of the coarse solves (any grid; e.g. random perturbations of the
            straight line).
        nodes: Mesh intervals of the coarse solves.
        margin: Relative margin (see :data:`AUDIT_MARGIN`).
        ipopt_options: Extra IPOPT options (e.g. ``{"max_cpu_time": 5.0}``).

    Returns:
        An :class:`AuditResult`.
    """
    t0 = time.perf_counter()
    tfs: list[float] = []
    best = None
    for g in guesses:
        d = solve_direct(problem, int(nodes), g, ipopt_options)
        tfs.append(float(d.tf) if d.found else math.nan)
        if d.found and (best is None or d.tf < best.tf):
            best = d
    best_tf = float(best.tf) if best is not None else math.nan
    dt = time.perf_counter() - t0
    if best is None:
        return AuditResult(None, float(tf), best_tf, tfs, int(nodes), float(margin), dt,
                           f"global audit inconclusive: none of {len(tfs)} coarse direct solves ({nodes} intervals) "
                           "converged", None)
    if best_tf < float(tf) * (1.0 - margin):
        return AuditResult(False, float(tf), best_tf, tfs, int(nodes), float(margin), dt,
                           f"global audit failed: a coarse direct solve ({nodes} intervals) from start "
                           f"{tfs.index(best_tf) + 1} of {len(tfs)} reached "
                           f"t_f = {best_tf:.6f} s, {100 * (1 - best_tf / tf):.2f} % below the extremal's {tf:.6f} s",
                           best)
    return AuditResult(True, float(tf), best_tf, tfs, int(nodes), float(margin), dt,
                       f"global audit passed: {sum(math.isfinite(x) for x in tfs)} coarse direct solves ({nodes} "
                       f"intervals) from the given starts reached no lower t_f (best {best_tf:.6f} s)", best)
