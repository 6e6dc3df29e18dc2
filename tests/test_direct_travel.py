"""The travel rows of the direct solves (``travel_limits`` of ocp.core.direct.solve_direct).

No motion with ``|v| <= V`` travels farther than ``h V`` in an interval of ``h`` seconds, so none reaches
a target ``D`` away in less than ``D / V``. The direct NLP imposes the velocity limit at the nodes only,
and its RK4 steps move the position with the velocities of their stages, which are not bounded. On a
strongly damped joint, ``q'' = u - c v (1 + v^2)`` with ``|u| <= 100``, ``V = 1``, ``c = 2`` and 20
intervals (``h c`` near 0.5), the optimizer uses those stages: its t_f is below ``D / V``, a time no
motion of the model has. With the rows it is not, and every interval keeps to ``h V``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import ocp.core.direct as direct
from ocp.core.direct import solve_direct
from ocp.core.problem import TimeOptimalProblem

D, V = 5.0, 1.0


def _damped(c: float = 2.0) -> TimeOptimalProblem:
    q, v, u = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("u")
    f = ca.Function("damped", [q, v, u], [u - c * v * (1 + v * v)])
    return TimeOptimalProblem(f, q0=[D], qf=[0.0], u_max=[100.0], v_max=[V], tf_bounds=(0.1, 100.0))


@pytest.mark.parametrize("path", ["lifted", "shooting", "vm"])
def test_travel_rows_keep_the_direct_value_above_the_velocity_bound(path, monkeypatch):
    if path == "vm":
        monkeypatch.setattr(direct, "_shooting_nlp", lambda *_a, **_k: None)
    opts = {"lifted": path == "lifted"}
    problem = _damped()
    free = solve_direct(problem, 20, ipopt_options=dict(opts))
    assert free.found, free.status
    assert free.tf < 0.95 * D / V  # the stages' velocities used: faster than any motion within the limit
    rows = solve_direct(problem, 20, ipopt_options=dict(opts), travel_limits=True)
    assert rows.found, rows.status
    assert rows.tf >= D / V * (1 - 2 * direct.TRAVEL_MARGIN)
    travel = np.abs(np.diff(rows.q[:, 0])) / np.diff(rows.t)
    assert float(np.max(travel)) <= V * (1 + 2 * direct.TRAVEL_MARGIN)
    assert float(np.max(np.abs(rows.v[:, 0]))) <= V * (1 + 1e-6)  # (IPOPT relaxes bounds by 1e-8)


def test_travel_rows_leave_an_undamped_cruise_as_it_is():
    """A double integrator's RK4 steps are exact (constant acceleration within an interval): its node
    velocities bound every stage, the rows are redundant, and the value stays the one without them."""
    q, v, u = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("u")
    f = ca.Function("di", [q, v, u], [u])
    problem = TimeOptimalProblem(f, q0=[D], qf=[0.0], u_max=[10.0], v_max=[V], tf_bounds=(0.1, 100.0))
    a = solve_direct(problem, 40, ipopt_options={"lifted": True})
    b = solve_direct(problem, 40, ipopt_options={"lifted": True}, travel_limits=True)
    assert a.found and b.found
    assert b.tf == pytest.approx(a.tf, rel=1e-6)
    assert D / V + V / 10.0 <= b.tf * (1 + 1e-9)  # the closed form bang-cruise-bang, approached from above


def test_without_velocity_limits_there_are_no_travel_rows():
    q, v, u = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("u")
    problem = TimeOptimalProblem(ca.Function("di", [q, v, u], [u]), q0=[1.0], qf=[0.0], u_max=[1.0],
                                 tf_bounds=(0.1, 10.0))
    assert direct._travel_rows(problem, 10, 50, None).shape == (0, 50)
    a = solve_direct(problem, 10, ipopt_options={"lifted": True})
    b = solve_direct(problem, 10, ipopt_options={"lifted": True}, travel_limits=True)
    assert a.found and b.found and b.tf == a.tf
