"""Invariants that catch a wrong EMTC "optimum" (a local optimum returned as the minimum).

Both compare the EMTC t_f with the duration of another motion that is *feasible for the same
problem* (same torque bounds; same velocity and position limits when the EMTC imposes them):

* ``znw``: the verified ZNW motion (its trajectory must satisfy the EMTC problem's velocity and
  position limits, else the check does not apply): ``t_f(EMTC) <= t_f(ZNW)``.
* ``toppra``: the TOPP-RA time-optimal parametrization of the straight joint-space path
  (:mod:`ocp.toppra_bound`, optional ``toppra``): ``t_f(EMTC) <= T_straight``. TOPP-RA works on a
  grid (collocation, constant acceleration between nodes: torque peaks ~0.3 % over the bound on
  400 nodes), so the comparison allows ``TOPPRA_RTOL``.
* ``planner``: the verified motion of the near-minimum-time planner
  (:func:`ocp.near_min_time.solve_multi`, status ``solved``: re-simulated independently to rest at
  the target within the limits): ``t_f(EMTC) <= t_f(planner)`` to ``PLANNER_RTOL``. Checked where
  EMTC's direct multi-start gives the answer (its fast path refines the planner's own plans), and on
  the velocity-limited path (there, for a direct value, to the mesh refinement's resolution
  :data:`ocp.velocity_emtc.MESH_TOL` instead: a mesh value is resolved to no better).
  Measured: on a random 2R move of ``benchmarks/near_min_time.py`` the 4-start multi-start returned a
  verified extremal at 1.383600 s, where the planner's verified plan takes 1.324868 s; on 3 of 10
  random UR5-6 moves with the velocity limits the direct value's verified motion was 0.27-1.13 %
  slower than the planner's.

A failed invariant means the EMTC answer is not the minimum; :func:`ocp.emtc.solve_emtc` then
adds starts (seeded with the faster motion) and, if the failure remains, returns the status
``local_optimum``.

One more, a *lower* bound, catches an answer that is no motion of the arm at all:

* ``velocity_bound``: ``t_f(EMTC) >= max_i |qf_i − q0_i| / v_max,i`` when the velocity limits are
  imposed (no motion within them is faster), to ``VELOCITY_BOUND_RTOL`` (the verification lets a
  motion exceed a limit by that much). Measured: on two of three random Panda-7 moves of
  ``benchmarks/near_min_time.py`` the 80-interval direct value lies below it (1.577646 s against
  1.644320 s; 1.459288 against 1.459794 s): the mesh does not resolve the arm's dynamics there and
  the optimizer exploits it. A failure makes the answer ``resimulation_failed`` (``found`` false).

Units: s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["InvariantCheck", "ZNW_RTOL", "TOPPRA_RTOL", "PLANNER_RTOL", "VELOCITY_BOUND_RTOL", "check_znw",
           "check_toppra", "check_planner", "velocity_bound", "check_velocity_bound"]

#: Relative slack of the ZNW comparison (both are verified to 1e-6 rad at rest; 1e-7 relative).
ZNW_RTOL = 1e-7
#: Relative slack of the TOPP-RA comparison (its grid discretization).
TOPPRA_RTOL = 5e-3
#: Relative slack of the planner comparison: where both reach the same extremal, their t_f agree to
#: about 3e-9 relative (the 40 random 2R/RP moves of ``benchmarks/near_min_time.py``).
PLANNER_RTOL = 1e-6
#: Relative slack of the velocity bound (:data:`ocp.emtc.VELOCITY_EXCESS_TOL`: a verified motion may
#: exceed a velocity limit by this much).
VELOCITY_BOUND_RTOL = 1e-3


@dataclass
class InvariantCheck:
    """One invariant: ``passed`` True/False, or None when it does not apply (``message`` says why)."""

    name: str
    passed: bool | None
    emtc_tf: float
    bound_tf: float
    rtol: float
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        def f(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {"name": self.name, "passed": self.passed, "emtc_tf": f(self.emtc_tf), "bound_tf": f(self.bound_tf),
                "rtol": self.rtol, "message": self.message}


def _compare(name: str, tf: float, bound: float, rtol: float, what: str) -> InvariantCheck:
    ok = tf <= bound * (1.0 + rtol)
    msg = (f"t_f = {tf:.9g} s <= {what} {bound:.9g} s" if ok
           else f"t_f = {tf:.9g} s exceeds {what} {bound:.9g} s: not the minimum (a local optimum)")
    return InvariantCheck(name, ok, tf, bound, rtol, msg)


def check_znw(tf: float, znw: Any, v_max: np.ndarray | None, q_lower: np.ndarray | None = None,
              q_upper: np.ndarray | None = None, rtol: float = ZNW_RTOL) -> InvariantCheck:
    """EMTC ``tf`` vs a ZNW result (``found``, ``tf``, ``trajectory`` with ``q``/``v``)."""
    nan = float("nan")
    if znw is None or not getattr(znw, "found", False) or not math.isfinite(getattr(znw, "tf", nan)):
        return InvariantCheck("znw", None, tf, nan, rtol, "no verified ZNW motion")
    traj = getattr(znw, "trajectory", None)
    if traj is not None:
        v = np.asarray(traj.v, float)
        q = np.asarray(traj.q, float)
        if v_max is not None and np.any(np.abs(v) > np.asarray(v_max, float) * (1 + 1e-9) + 1e-12):
            return InvariantCheck("znw", None, tf, float(znw.tf), rtol,
                                  "the ZNW motion exceeds the EMTC velocity limits: a different problem")
        if q_lower is not None and np.any(q < np.asarray(q_lower, float) - 1e-9):
            return InvariantCheck("znw", None, tf, float(znw.tf), rtol, "the ZNW motion leaves the joint limits")
        if q_upper is not None and np.any(q > np.asarray(q_upper, float) + 1e-9):
            return InvariantCheck("znw", None, tf, float(znw.tf), rtol, "the ZNW motion leaves the joint limits")
    elif v_max is not None:
        return InvariantCheck("znw", None, tf, float(znw.tf), rtol, "no ZNW trajectory to check its velocities")
    return _compare("znw", tf, float(znw.tf), rtol, "the verified ZNW time")


def check_toppra(tf: float, model: Any, q0: np.ndarray, qf: np.ndarray, u_max: np.ndarray,
                 v_max: np.ndarray | None, rtol: float = TOPPRA_RTOL,
                 bound: float | None = None) -> InvariantCheck:
    """EMTC ``tf`` vs the TOPP-RA straight-path time (computed unless ``bound`` is given)."""
    nan = float("nan")
    if bound is None:
        from .toppra_bound import straight_path_time, toppra_available

        if not toppra_available():
            return InvariantCheck("toppra", None, tf, nan, rtol, "toppra is not installed (extra 'peers')")
        bound = straight_path_time(model, q0, qf, u_max, v_max)
    if bound is None or not math.isfinite(bound):
        return InvariantCheck("toppra", None, tf, nan, rtol, "TOPP-RA found no straight-path motion")
    return _compare("toppra", tf, float(bound), rtol, "the TOPP-RA straight-path time")


def check_planner(tf: float, planner: Any, rtol: float = PLANNER_RTOL) -> InvariantCheck:
    """EMTC ``tf`` vs a planner result (:class:`ocp.near_min_time.MultiResult`; applies when ``solved``)."""
    nan = float("nan")
    if planner is None or not getattr(planner, "found", False) or not math.isfinite(getattr(planner, "tf", nan)):
        why = "" if planner is None else f" (status {getattr(planner, 'status', '?')})"
        return InvariantCheck("planner", None, tf, nan, rtol, f"no verified planner motion{why}")
    return _compare("planner", tf, float(planner.tf), rtol, "the verified planner time")


def velocity_bound(q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray | None) -> float:
    """``max_i |qf_i − q0_i| / v_max,i`` over the finite limits, s (nan without any): no motion from
    ``q0`` to ``qf`` within the velocity limits takes less."""
    if v_max is None:
        return float("nan")
    vm = np.asarray(v_max, float)
    fin = np.isfinite(vm) & (vm > 0)
    if not fin.any():
        return float("nan")
    d = np.abs(np.asarray(qf, float) - np.asarray(q0, float))
    return float(np.max(d[fin] / vm[fin]))


def check_velocity_bound(tf: float, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray | None,
                         rtol: float = VELOCITY_BOUND_RTOL) -> InvariantCheck:
    """EMTC ``tf`` vs the velocity bound (:func:`velocity_bound`): passed when ``tf >= bound (1 − rtol)``."""
    b = velocity_bound(q0, qf, v_max)
    if not math.isfinite(b):
        return InvariantCheck("velocity_bound", None, tf, b, rtol, "no velocity limit imposed")
    ok = tf >= b * (1.0 - rtol)
    msg = (f"t_f = {tf:.9g} s >= the velocity bound max_i |dq_i|/v_max,i {b:.9g} s" if ok else
           f"t_f = {tf:.9g} s is below the velocity bound max_i |dq_i|/v_max,i {b:.9g} s: no motion within the "
           f"velocity limits is that fast")
    return InvariantCheck("velocity_bound", ok, tf, b, rtol, msg)
