"""Near-minimum-time planner (``method: "multi"``): bang-bang torques with few switches per joint.

One concept per module:

* :mod:`~ocp.near_min_time.plan` -- :class:`BangBangPlan` (first signs, switching instants, t_f);
* :mod:`~ocp.near_min_time.shooting` -- compiled rollouts of constant-torque phases (:class:`Shooter`);
* :mod:`~ocp.near_min_time.mixed_step` -- the mixed-arc dynamics (a helper's row replaced by its partner's);
* :mod:`~ocp.near_min_time.ramps` -- the ramp stage (bottleneck on its limit, helpers riding theirs);
* :mod:`~ocp.near_min_time.nlp` -- the SLSQP of one structure, :func:`solve_structure`;
* :mod:`~ocp.near_min_time.secant` -- Levenberg–Marquardt with Broyden's updates (the restorations);
* :mod:`~ocp.near_min_time.planner` -- seeds, the switching-function structure rule, verification,
  :func:`solve_multi`;
* :mod:`~ocp.near_min_time.result` -- :class:`MultiStatus`, :class:`MultiResult`.
"""

from .plan import BangBangPlan
from .planner import solve_multi
from .result import MultiResult, MultiStatus

__all__ = ["BangBangPlan", "MultiResult", "MultiStatus", "solve_multi"]
