"""The thesis' own ZNW switching-position search, run as its sampled decision loop (listing A.7).

Listing A.7 decides the torques once per ``Tstep`` = 1 ms and integrates the dynamics in
between with DDASSL, the torque held constant over the sample. Per sample, per link i:

* switching law (state feedback, not latched): accelerate towards ``qf`` while the link has
  not passed ``Xsw(i)`` (``X >= Xsw`` for the thesis' downward motions), decelerate otherwise;
* arrival test, one-sided: ``X − Xf < Xerror`` in the direction of motion (an overshoot of any
  size passes); latched (``Nfinal``): from then on the link gets a *holding* torque that
  zeroes its acceleration, so it keeps whatever velocity it arrived with (it is not clamped);
* once both links pass the (instantaneous) arrival test the torques are 0 and both move
  freely; the loop integrates that one sample, then stops (``|Tau| < 1e-8``) — or at
  ``T > Tstop``;
* acceptance: ``|X − Xf| < Xerror`` (two-sided, after that last free sample) and every
  link's kinetic energy (the listing's "Work") ``< Werror``.

Here the integration is fixed-step RK4 on ``pin.aba`` (``substeps`` per 1 ms sample), and the
holding torque is the exact one that gives ``q̈_held = 0`` for the arm's full dynamics (A.7's
closed forms are that torque for the 2R arm, the link-1 one approximately). The grid over the
switching positions (start at the target, step 0.01, joint 1 fastest, step halved when a
whole grid fails) is :func:`znw_pin.solver._thesis_search`, reused with this rollout passed in place
of the exact event-located one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Sequence

import numpy as np
import pinocchio as pin

from . import solver as _solver
from .arm import Arm
from .mass_matrix import mass_matrix

__all__ = ["ThesisLoopResult", "thesis_sampled_rollout", "thesis_sampled_search"]


@dataclass
class ThesisLoopResult:
    """Outcome of :func:`thesis_sampled_search`.

    Attributes:
        switch_position: Switching positions of the last grid point tried (the accepted one
            when ``accepted``), rad or m.
        tf: The loop's arrival time: the sample time at which every link had passed the
            one-sided arrival test (A.7's stop time minus one ``Tstep``), s; nan if none.
        arrival_times: Per-link first arrival sample time (A.7's ``Tfinal``), s.
        rollouts: Number of sampled rollouts run.
        accepted: Whether a grid point passed the position and kinetic-energy tests.
        message: Why not, when not accepted.
        step: Grid step at which the search ended.
        halvings: Number of step halvings.
        final_q, final_v: State after the last free sample of the returned rollout.
        kinetic_energy: Per-link kinetic energy there, J.
        passes: Rollouts per grid pass, as in ``_thesis_search``.
    """

    switch_position: np.ndarray
    tf: float
    arrival_times: np.ndarray
    rollouts: int
    accepted: bool
    message: str
    step: float
    halvings: int
    final_q: np.ndarray
    final_v: np.ndarray
    kinetic_energy: np.ndarray
    passes: list = field(default_factory=list)


def thesis_sampled_rollout(arm: Arm, q0, qf, qsw, *, t_step: float = 1e-3, x_error: float = 1e-4,
                           t_stop: float = 2.0, substeps: int = 1, v0=None) -> SimpleNamespace:
    """One run of A.7's decision loop for the switching positions ``qsw``.

    Returns a namespace with ``status`` ("arrived" when it stopped because every link passed
    the arrival test, "timeout" at ``T > t_stop``), ``final_q``, ``final_v`` (after the last
    integrated sample), ``tf`` (the arrival sample time, nan on timeout), ``arrival_times``.
    """
    model = arm.model
    data = model.createData()
    q = np.array(q0, dtype=float).copy()
    qf = np.asarray(qf, dtype=float)
    qsw = np.asarray(qsw, dtype=float)
    v = np.zeros(arm.n) if v0 is None else np.array(v0, dtype=float)
    s = np.sign(qf - q)
    tmax = np.asarray(arm.effort_limit, dtype=float)
    n = arm.n
    nfinal = np.zeros(n, dtype=bool)
    tfinal = np.full(n, np.nan)
    h = t_step / substeps
    aba = pin.aba
    nsteps_max = int(np.floor(t_stop / t_step + 1e-9)) + 1  # T > Tstop check after each step
    t = 0.0
    status = "timeout"
    tf = float("nan")
    zero = np.zeros(n)
    for k in range(nsteps_max + 1):
        t = k * t_step
        # switching law (A.7 label 90): X >= Xsw -> accelerate towards qf; else decelerate
        tau = np.where(s * (q - qsw) <= 0.0, s * tmax, -s * tmax)
        arr = s * (qf - q) < x_error  # one-sided arrival test
        newly = arr & ~nfinal
        tfinal[newly] = t
        nfinal |= arr
        if np.all(arr):
            tau = zero.copy()
            free = True
        else:
            free = False
            if nfinal.any():
                H = nfinal
                F = ~H
                M = mass_matrix(model, data, q)
                b = pin.rnea(model, data, q, v, zero)
                qddF = np.linalg.solve(M[np.ix_(F, F)], tau[F] - b[F])
                tau[H] = M[np.ix_(H, F)] @ qddF + b[H]
        # integrate one sample, torque held (zero-order hold), RK4
        for _ in range(substeps):
            a1 = aba(model, data, q, v, tau)
            q2 = q + 0.5 * h * v; v2 = v + 0.5 * h * a1
            a2 = aba(model, data, q2, v2, tau)
            q3 = q + 0.5 * h * v2; v3 = v + 0.5 * h * a2
            a3 = aba(model, data, q3, v3, tau)
            q4 = q + h * v3; v4 = v + h * a3
            a4 = aba(model, data, q4, v4, tau)
            q = q + (h / 6.0) * (v + 2 * v2 + 2 * v3 + v4)
            v = v + (h / 6.0) * (a1 + 2 * a2 + 2 * a3 + a4)
        if free:
            status = "arrived"
            tf = t
            break
        if t + t_step > t_stop:
            break
    return SimpleNamespace(status=status, final_q=q, final_v=v, tf=tf, arrival_times=tfinal,
                           t_end=t + t_step, qsw=qsw.copy())


def thesis_sampled_search(arm: Arm, q0: Sequence[float], qf: Sequence[float], *, t_step: float = 1e-3,
                          x_error: float = 1e-4, w_error: float = 1e-4, t_stop: float = 2.0, step: float = 0.01,
                          max_halvings: int = 12, max_rollouts: int = 10**7, substeps: int = 1) -> ThesisLoopResult:
    """A.7's search: ``_thesis_search``'s grid with :func:`thesis_sampled_rollout` as the rollout.

    Defaults are A.7's (Tstep 1 ms, Xerror 1e-4, Werror 1e-4 J, Tstop 2 s, Xsw0step 0.01).
    ``max_rollouts`` defaults to "unbounded" so the search runs to completion (acceptance or
    ``max_halvings`` exhausted).
    """
    q0 = np.asarray(q0, dtype=float)
    qf = np.asarray(qf, dtype=float)
    moving = np.abs(qf - q0) > 0.0
    opts = _solver.ThesisSearchOptions(arrival_tol=x_error, work_tol=w_error, step=step,
                                       max_halvings=max_halvings, max_rollouts=max_rollouts)

    def _rollout(arm_, q0_, qf_, qsw, t_max=None, arrival_tol=None, dense=False, **_):
        return thesis_sampled_rollout(arm_, q0_, qf_, qsw, t_step=t_step, x_error=x_error, t_stop=t_stop,
                                      substeps=substeps)

    counter = {"n": 0}
    qsw, r, ok, msg, det = _solver._thesis_search(arm, q0, qf, moving, t_stop, opts, counter, False, simulate=_rollout)
    ke = _solver._link_kinetic_energy(arm, r.final_q, r.final_v)
    return ThesisLoopResult(switch_position=np.asarray(qsw, dtype=float), tf=float(r.tf),
                            arrival_times=np.asarray(r.arrival_times), rollouts=counter["n"], accepted=bool(ok),
                            message=msg, step=float(det.get("thesis_step", np.nan)),
                            halvings=int(det.get("thesis_halvings", 0)), final_q=r.final_q, final_v=r.final_v,
                            kinetic_energy=ke, passes=list(det.get("thesis_passes", [])))
