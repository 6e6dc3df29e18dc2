"""Warm re-planning of a ZNW motion from a moving state (the base of an online controller).

:func:`replan` solves the ZNW law from the current state (q, q̇) toward the same (or a new) target,
seeded with the previous answer: the switch fractions it had and the Jacobian of its last search
(chord steps: one rollout per iteration while that Jacobian still contracts). Joints already past
the previous answer's switching position are decelerating: their switch is not an unknown any
more, only the remaining joints' switches are (a decelerating joint that would now miss its
target makes the status ``cannot_arrive``, with its residual in ``details["violation"]``).

Typical loop::

    plan = solve_znw(arm, q0, qf)
    ...                                   # measure (q, v) at time t
    plan = replan(arm, q, v, plan)        # same target; plan.tf counts from now
"""

from __future__ import annotations

from collections.abc import Sequence

from .arm import Arm
from .result import ZnwResult

__all__ = ["replan"]


def replan(arm: Arm, q: Sequence[float], v: Sequence[float], previous: ZnwResult, qf: Sequence[float] | None = None,
           *, resimulate: bool = False, trajectory: bool = False, velocity_limits=None, **kwargs) -> ZnwResult:
    """Re-solve from the moving state (q, v) (rad, rad/s or m, m/s), warm-started by ``previous``.

    Args:
        arm: The arm of ``previous``.
        q, v: Current state.
        previous: The plan being executed (a :class:`ZnwResult` of :func:`znw_pin.solve_znw` or of
            an earlier :func:`replan`).
        qf: Target (default: ``previous.qf``).
        resimulate, trajectory: As in :func:`znw_pin.solve_znw`; off by default (online use).
        velocity_limits: Default: the limits ``previous`` was solved with.
        kwargs: Passed to :func:`znw_pin.solve_znw`.

    Returns:
        A :class:`ZnwResult` whose times count from the current state (t = 0 now).
    """
    from .solver import solve_znw  # noqa: PLC0415 - solver imports the engine lazily

    if velocity_limits is None:
        vl = previous.velocity_limit
        velocity_limits = [float("inf") if x is None else x for x in vl] if vl else True
    return solve_znw(arm, q, previous.qf if qf is None else qf, v0=v, warm=previous, resimulate=resimulate,
                     trajectory=trajectory, velocity_limits=velocity_limits, **kwargs)
