"""Time of the fastest motion along the straight joint-space path (TOPP-RA): an upper bound on EMTC.

The straight path ``q(s) = q0 + s (qf - q0)``, ``s in [0, 1]``, time-parametrized optimally by
TOPP-RA (``toppra``, optional extra ``peers``) under the same torque bounds (a
``JointTorqueConstraint`` on ``pinocchio.rnea``) and, when imposed, the same joint velocity
limits, is a feasible rest-to-rest motion of the EMTC problem (the straight segment stays inside
the joint-limit box). Its duration is therefore an upper bound on the minimum time, up to
TOPP-RA's grid discretization (collocation on ``gridpoints`` nodes; the reported margin in
:mod:`ocp.invariants` allows for it).

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

__all__ = ["toppra_available", "straight_path_motion", "straight_path_time"]

logger = logging.getLogger(__name__)


def toppra_available() -> bool:
    """Whether ``toppra`` imports."""
    try:
        import toppra  # noqa: F401
    except Exception:  # noqa: BLE001
        return False
    return True


def straight_path_motion(model, q0: Sequence[float], qf: Sequence[float], u_max: Sequence[float],
                         v_max: Sequence[float] | None = None, gridpoints: int = 400):
    """The TOPP-RA trajectory on the straight path (a ``toppra`` joint trajectory), or None.

    Args:
        model: Pinocchio model (nq = nv), gravity as in the OCP.
        q0, qf: Rest configurations, rad or m.
        u_max: Torque/force bounds, N·m or N.
        v_max: Joint velocity limits (inf = none), rad/s or m/s; None: none.
        gridpoints: TOPP-RA grid nodes on ``s``.
    """
    import pinocchio as pin
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("WARNING") if hasattr(ta, "setup_logging") else None
    logging.getLogger("toppra").setLevel(logging.WARNING)
    q0 = np.asarray(q0, float)
    qf = np.asarray(qf, float)
    n = q0.size
    data = model.createData()
    s = np.linspace(0.0, 1.0, 5)
    path = ta.SplineInterpolator(s, q0[None, :] + s[:, None] * (qf - q0)[None, :])
    u = np.asarray(u_max, float).reshape(-1)

    def inv_dyn(q, qd, qdd):
        return np.asarray(pin.rnea(model, data, np.asarray(q, float), np.asarray(qd, float),
                                   np.asarray(qdd, float)))

    cons = [constraint.JointTorqueConstraint(inv_dyn, np.column_stack([-u, u]), np.zeros(n))]
    if v_max is not None:
        vm = np.asarray(v_max, float).reshape(-1)
        vm = np.where(np.isfinite(vm), vm, 1e6)
        cons.append(constraint.JointVelocityConstraint(np.column_stack([-vm, vm])))
    inst = algo.TOPPRA(cons, path, gridpoints=np.linspace(0.0, 1.0, int(gridpoints) + 1),
                       parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    return traj


def straight_path_time(model, q0: Sequence[float], qf: Sequence[float], u_max: Sequence[float],
                       v_max: Sequence[float] | None = None, gridpoints: int = 400) -> float | None:
    """Duration of :func:`straight_path_motion` [s]; None when toppra is missing or fails."""
    if not toppra_available():
        return None
    try:
        traj = straight_path_motion(model, q0, qf, u_max, v_max, gridpoints)
    except Exception as exc:  # noqa: BLE001 - a bound is optional
        logger.info("toppra failed: %s", exc)
        return None
    if traj is None:
        return None
    return float(traj.duration)
