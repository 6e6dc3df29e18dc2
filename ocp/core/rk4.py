"""RK4 integration steps of the dynamics as CasADi functions (the discretization of every NLP).

:func:`make_rk4_step` is memoised per dynamics function (:mod:`ocp.core.dynamics_memo`).

Units: ``h`` in seconds; states ``x = [q, v]`` in the units of the problem.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ..exceptions import OcpError
from .dynamics_memo import derived
from .problem import TimeOptimalProblem

__all__ = ["call_dynamics", "make_interval", "make_rk4_step"]


def call_dynamics(dyn: ca.Function, q: Any, v: Any, tau: Any) -> Any:
    """Acceleration ``a = dyn(q, v, tau)`` (first output) on symbols or numbers."""
    return dyn.call([q, v, tau])[0]


def make_rk4_step(problem: TimeOptimalProblem) -> ca.Function:
    """One RK4 step ``x+ = F(x, ua, ub, h)`` with the control linear from ``ua`` to ``ub``.

    With ``ua == ub`` this is the classical RK4 step for a constant control.
    SX symbols are used when the dynamics can be evaluated on them (faster),
    otherwise MX. The same function for every problem with the same dynamics function.
    """
    return derived(problem.dynamics, "rk4_step", lambda: _build_rk4_step(problem))


def _build_rk4_step(problem: TimeOptimalProblem) -> ca.Function:
    n = problem.n
    dyn = problem.dynamics
    last_exc: Exception | None = None
    for sym in (ca.SX, ca.MX):
        try:
            x = sym.sym("x", 2 * n)
            ua = sym.sym("ua", n)
            ub = sym.sym("ub", n)
            h = sym.sym("h")
            um = 0.5 * (ua + ub)

            def f(xx: Any, uu: Any) -> Any:
                return ca.vertcat(xx[n:], call_dynamics(dyn, xx[:n], xx[n:], uu))

            k1 = f(x, ua)
            k2 = f(x + 0.5 * h * k1, um)
            k3 = f(x + 0.5 * h * k2, um)
            k4 = f(x + h * k3, ub)
            x_next = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            return ca.Function("rk4_step", [x, ua, ub, h], [x_next], ["x", "ua", "ub", "h"], ["xn"])
        except Exception as exc:  # noqa: BLE001 - fall back to MX symbols
            last_exc = exc
    raise OcpError(f"cannot build an RK4 step from the dynamics: {last_exc}")


def make_interval(step: ca.Function, n: int, substeps: int) -> ca.Function:
    """``x+ = G(x, u, h)``: ``substeps`` RK4 steps of size ``h/substeps``, constant ``u``."""
    x = ca.MX.sym("x", 2 * n)
    u = ca.MX.sym("u", n)
    h = ca.MX.sym("h")
    xk = x
    for _ in range(substeps):
        xk = step(xk, u, u, h / substeps)
    return ca.Function("interval", [x, u, h], [xk])
