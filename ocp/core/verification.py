"""Independent check of a refined control: re-simulation with CasADi CVODES.

The refinement integrates with fixed RK4 steps; :func:`cvodes_terminal_defect`
re-simulates its phase-wise control law (:func:`ocp.core.resimulation.integrate_phases`)
with an adaptive, high-accuracy integrator and reports how far from the target
state it ends: an estimate of the RK4 discretization error.

Units: times in s, states in rad or m and rad/s or m/s, torques in N*m or N.
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np

from ..exceptions import OcpError
from .problem import FloatArray, TimeOptimalProblem
from .resimulation import PhaseFlow, integrate_phases
from .rk4 import call_dynamics

__all__ = ["cvodes_terminal_defect"]

#: CVODES settings tried in turn: Adams/functional iteration at 1e-14 (non-stiff rigid bodies),
#: then BDF/Newton at 1e-12.
_CVODES_ATTEMPTS: tuple[dict[str, Any], ...] = (
    {"abstol": 1e-14, "reltol": 1e-14, "max_num_steps": 500000,
     "linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
    {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 500000},
)


def cvodes_terminal_defect(
    problem: TimeOptimalProblem,
    durations: FloatArray,
    kinds: Sequence[Sequence[str]],
    phase_controls: Sequence[Sequence[FloatArray]],
    pieces: Sequence[int],
) -> float:
    """``max |x(t_f) - x_f|`` of the phase-wise control law re-simulated with CVODES [state units].

    Args:
        problem: The problem.
        durations: Phase durations [s], shape ``(P,)``.
        kinds: ``kinds[p][j]``: arc kind of joint ``j`` in phase ``p``.
        phase_controls: ``phase_controls[p][j]``: control nodes [N*m or N] (piecewise linear on
            ``'s'`` arcs, ``pieces[p] + 1`` of them; constant ``[value, value]`` on bangs).
        pieces: Control pieces of each phase.

    Raises:
        OcpError: If every CVODES setting fails.
    """
    n = problem.n
    x = ca.MX.sym("x", 2 * n)
    s = ca.MX.sym("s")
    p = ca.MX.sym("p", 1 + 2 * n)
    h, ua, ub = p[0], p[1 : 1 + n], p[1 + n :]
    u = ua + s * (ub - ua)
    ode = h * ca.vertcat(x[n:], call_dynamics(problem.dynamics, x[:n], x[n:], u))
    dae = {"x": x, "t": s, "p": p, "ode": ode}
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    last_exc: Exception | None = None
    for opts in _CVODES_ATTEMPTS:
        sim = ca.integrator("znw_verify", "cvodes", dae, 0.0, 1.0, opts)
        flow = _cvodes_flow(sim, durations, kinds, phase_controls, pieces)
        try:
            end = integrate_phases(flow, problem.x0, bounds).end_state
        except Exception as exc:  # noqa: BLE001 - retry with the stiff settings
            last_exc = exc
            continue
        return float(np.max(np.abs(end - problem.xf)))
    raise OcpError(f"CVODES verification failed: {last_exc}")


def _cvodes_flow(
    sim: ca.Function,
    durations: FloatArray,
    kinds: Sequence[Sequence[str]],
    phase_controls: Sequence[Sequence[FloatArray]],
    pieces: Sequence[int],
) -> PhaseFlow:
    """Phase ``p`` as ``pieces[p]`` CVODES runs of ``sim`` (normalized time, control linear in it)."""

    def flow(ph: int, t_start: float, t_end: float, xk: FloatArray) -> tuple[FloatArray, Any]:
        n = xk.shape[0] // 2
        dur = durations[ph]
        for m in range(pieces[ph]):
            ua_v = np.empty(n)
            ub_v = np.empty(n)
            for j in range(n):
                nodes = phase_controls[ph][j]
                if kinds[ph][j] == "s":
                    ua_v[j], ub_v[j] = nodes[m], nodes[m + 1]
                else:
                    ua_v[j] = ub_v[j] = nodes[0]
            out = sim(x0=xk, p=np.concatenate([[dur / pieces[ph]], ua_v, ub_v]))
            xk = np.asarray(out["xf"], dtype=float).reshape(-1)
        return xk, None

    return flow
