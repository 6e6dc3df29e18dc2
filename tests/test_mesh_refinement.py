"""Direct solutions on non-uniform meshes and the velocity path's mesh refinement
(ocp.core.direct ``mesh``, ocp.core.mesh_refinement, ocp.velocity_emtc), against closed forms.

* Rest-to-rest double integrator ``q'' = u``, ``|u| <= 1``, 1 -> 0: ``t_f = 2`` s with the switch at
  1 s. RK4 integrates piecewise-constant accelerations exactly, so a mesh with a node at the switch
  gives ``t_f = 2`` to the NLP's tolerance, and one without gives more.
* With ``|v| <= V`` and ``|u| <= a`` over a distance ``D > V^2/a``: bang, cruise at ``V``, bang,
  ``t_f = D/V + V/a``.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import ocp.core.direct as direct
from ocp.core.direct import solve_direct
from ocp.core.mesh_refinement import junction_nodes, mesh_errors, refine_mesh
from ocp.core.problem import ProblemDefinitionError, TimeOptimalProblem
from ocp.velocity_emtc import solve_velocity_limited

#: A mesh of 5 intervals with a node at half of t_f (after the second interval).
SWITCH_MESH = np.array([0.2, 0.3, 0.15, 0.2, 0.15])


def _double_integrator(n: int = 1) -> ca.Function:
    q, v, u = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("u", n)
    return ca.Function("di", [q, v, u], [u])


@pytest.fixture(scope="module")
def bang_bang() -> TimeOptimalProblem:
    return TimeOptimalProblem(_double_integrator(), q0=[1.0], qf=[0.0], u_max=[1.0], tf_bounds=(0.1, 10.0))


def _cruise(D: float = 10.0, V: float = 1.0, a: float = 10.0) -> TimeOptimalProblem:
    return TimeOptimalProblem(_double_integrator(), q0=[D], qf=[0.0], u_max=[a], v_max=[V], tf_bounds=(0.1, 1e4))


@pytest.mark.parametrize("path", ["lifted", "shooting", "vm"])
def test_a_node_at_the_switch_makes_the_direct_value_exact(bang_bang, path, monkeypatch):
    """Every NLP of ``solve_direct`` (lifted, compiled shooting, CasADi's VM) takes the mesh: with a node at
    the switch ``t_f = 2`` s, the switch at that node and the node times those of the mesh; the uniform mesh
    of as many intervals (no node at the switch) is slower."""
    opts = {"lifted": path == "lifted", "tol": 1e-12}
    if path == "vm":
        monkeypatch.setattr(direct, "_shooting_nlp", lambda *_a, **_k: None)
    sol = solve_direct(bang_bang, 5, ipopt_options=dict(opts), mesh=SWITCH_MESH)
    assert sol.found, sol.status
    assert sol.tf == pytest.approx(2.0, abs=1e-7)
    assert np.allclose(sol.t, 2.0 * np.concatenate([[0.0], np.cumsum(SWITCH_MESH)]), atol=1e-7)
    assert np.allclose(sol.tau[:, 0], [-1, -1, 1, 1, 1], atol=1e-6)
    assert np.array_equal(sol.fractions, SWITCH_MESH / SWITCH_MESH.sum())
    uniform = solve_direct(bang_bang, 5, ipopt_options=dict(opts))
    assert uniform.found and uniform.mesh is None
    assert uniform.tf > 2.0 + 1e-3


def test_the_uniform_mesh_given_explicitly_is_the_default(bang_bang):
    a = solve_direct(bang_bang, 8)
    b = solve_direct(bang_bang, 8, mesh=np.full(8, 0.125))
    assert a.found and b.found
    assert b.tf == pytest.approx(a.tf, rel=1e-12)
    assert np.allclose(a.t, b.t, rtol=0, atol=1e-12)


@pytest.mark.parametrize("mesh, field", [(np.ones(4), "expected 5"), (np.array([1, 1, 0, 1, 1.0]), "> 0"),
                                         (np.array([1, 1, np.nan, 1, 1.0]), "finite")])
def test_a_bad_mesh_is_refused(bang_bang, mesh, field):
    with pytest.raises(ProblemDefinitionError, match=f"mesh: .*{field}"):
        solve_direct(bang_bang, 5, mesh=mesh)


def test_the_entry_into_the_velocity_limit_is_placed_where_the_bang_reaches_it():
    """On the uniform mesh the first interval ramps to ``V`` with the constant torque ``V/h``: read as a
    bang and the cruise's torque, it reaches ``V`` at ``V/a`` (0.1 s) exactly, and a node there gains
    ``(h - V/a)/2``; the exit into the last interval mirrors it."""
    problem = _cruise()
    sol = solve_direct(problem, 40, ipopt_options={"tol": 1e-12})
    assert sol.found, sol.status
    h = sol.tf / 40
    found = {k: (theta, gain) for k, theta, gain in junction_nodes(sol, problem.v_bound, problem.u_max)}
    assert sorted(found) == [0, 39]
    theta, gain = found[0]
    assert theta * h == pytest.approx(0.1, rel=1e-6)
    assert gain == pytest.approx((h - 0.1) / 2, rel=1e-6)
    theta, gain = found[39]
    assert (1 - theta) * h == pytest.approx(0.1, rel=1e-6)  # the braking piece at the end
    frac, n_junctions = refine_mesh(problem, sol)
    assert n_junctions == 2 and frac.size == 2 * 40 + 2  # every interval bisected, two nodes added
    nodes = sol.tf * np.concatenate([[0.0], np.cumsum(frac)])
    assert np.min(np.abs(nodes - 0.1)) < 1e-6 * sol.tf and np.min(np.abs(nodes - (sol.tf - 0.1))) < 1e-6 * sol.tf


def test_mesh_errors_see_an_interval_the_rk4_step_does_not_resolve():
    """The direct solution's own steps are exact for the double integrator (no defect); a node state moved
    by ``eps`` shows up as that interval's defect, and a speed above the limit between nodes as excess."""
    problem = _cruise()
    sol = solve_direct(problem, 20)
    errs = mesh_errors(problem, sol)
    assert float(np.max(errs.defect_v)) < 1e-9 and float(np.max(errs.excess)) < 1e-6
    v = sol.v.copy()
    v[8, 0] += 1e-3
    errs2 = mesh_errors(problem, dataclasses.replace(sol, v=v))
    assert errs2.defect_v[7, 0] == pytest.approx(1e-3, rel=1e-6)
    assert errs2.relative_defect[7] == pytest.approx(1e-3, rel=1e-6)  # V = 1
    k = 10  # a cruise interval (at -V) driven at full torque the same way: it leaves the limit by a h / V
    assert abs(sol.v[k, 0] + 1.0) < 1e-6 and abs(sol.v[k + 1, 0] + 1.0) < 1e-6
    tau = sol.tau.copy()
    tau[k, 0] = -10.0
    errs3 = mesh_errors(problem, dataclasses.replace(sol, tau=tau))
    h = sol.t[k + 1] - sol.t[k]
    assert errs3.excess[k] == pytest.approx(10.0 * h / 1.0, rel=1e-6)
    assert float(np.max(np.delete(errs3.excess, k))) < 1e-6


def test_the_refined_direct_value_reaches_the_closed_form():
    """Bang, cruise, bang: the 40/80-interval direct values are above ``D/V + V/a`` by about half an
    interval at each end; the refined meshes reach it within 1e-5 (relative) and say so; without
    refinement the value stays above it. (The boundary-arc refinement, which solves this move exactly,
    is kept off: ``slack_skip=0``. What remains, 3.7e-6, is junction nodes below ``min_gain``: the node
    placed at 0.1 s on the 80-interval mesh is a fraction of t_f and moves with it, to 0.0997 s.)"""
    problem = _cruise()
    exact = 10.0 / 1.0 + 1.0 / 10.0
    assert solve_velocity_limited(problem).refined.tf == pytest.approx(exact, rel=1e-9)
    plan = solve_velocity_limited(problem, slack_skip=0.0)
    assert plan.refined is None and "not run" in plan.reason
    assert plan.direct is not None and plan.direct.mesh is not None, plan.reason
    assert plan.direct.tf == pytest.approx(exact, rel=1e-5)
    assert "mesh refinement of the direct value" in plan.reason
    sizes = [m[0] for m in plan.mesh]
    assert sizes[:2] == [40, 80] and len(sizes) >= 3 and plan.mesh[-1][1] == plan.direct.tf
    coarse = solve_velocity_limited(problem, slack_skip=0.0, mesh_rounds=0)
    assert coarse.direct.mesh is None and coarse.direct.tf > exact * (1 + 1e-3)


def test_the_mesh_budget_is_intervals_times_coordinates():
    """A refinement whose next mesh exceeds ``mesh_max_size / n`` intervals is not solved: the 80-interval
    value stays, and the reason gives the last mesh step and the budget; with room for one round, one."""
    problem = _cruise()
    plan = solve_velocity_limited(problem, slack_skip=0.0, mesh_max_size=160)
    assert [m[0] for m in plan.mesh] == [40, 80] and plan.direct.mesh is None
    assert "0 rounds" in plan.reason and "exceeds the budget of 160 intervals for 1 coordinate" in plan.reason
    plan = solve_velocity_limited(problem, slack_skip=0.0, mesh_max_size=200)
    assert [m[0] for m in plan.mesh] == [40, 80, 162] and plan.direct.nodes == 162
    assert "1 round " in plan.reason


def test_no_refinement_from_a_fine_solve_that_did_not_converge():
    """Where the fine solve stops at its iteration limit (the coarse value is used), no finer mesh is tried."""
    plan = solve_velocity_limited(_cruise(), slack_skip=0.0, fine_max_iter=1)
    assert [m[3] for m in plan.mesh] == [True, False] and plan.direct.nodes == 40 and plan.direct.mesh is None
    assert plan.reason.endswith("no mesh refinement: the fine direct solve did not converge")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(D=st.floats(0.5, 20.0), V=st.floats(0.05, 2.0), a=st.floats(1.0, 50.0))
def test_refined_direct_values_approach_bang_cruise_bang(D, V, a):
    """Random double-integrator moves that cruise (``D > V^2/a``): the direct value is at least the closed
    form (up to the NLP's tolerance) and above it by at most twice what its last mesh step moved it (the
    spread the result reports as the mesh error's order: the error of a sequence that halves it at every
    step equals the last step) or 1e-5 of it; where the mesh was refined, within 1e-4 of it and nearer
    than the 80-interval value (or within 1e-5 of it); the motion within the velocity limit between nodes.
    (On 14 random moves: at most 3.7e-5 with the junction nodes, up to 1.3e-3 and above 1e-4 on 10 of
    them with the bisection alone.) The 1e-5 floor: the junction nodes, placed where the previous mesh's
    solution reaches the limit, resolve t_f to a few 1e-6 and no better (D = 1, V = 1, a = 29: 5.8e-6 then
    5.0e-6 after 160 and 320 intervals; a = 15: 6.9e-7 on 80 intervals, 1.4e-6 on 160; with or without
    the velocity path's travel rows, which are redundant for a double integrator and move IPOPT's answers
    by 1e-7 to 1e-6 of t_f)."""
    if D <= 1.5 * V * V / a:
        return
    exact = D / V + V / a
    problem = _cruise(D, V, a)
    plan = solve_velocity_limited(problem, slack_skip=0.0)
    tf = plan.direct.tf
    values = [m[1] for m in plan.mesh]
    assert values[-1] == tf and exact * (1 - 1e-7) <= tf, plan.mesh
    assert tf - exact <= 2.0 * abs(values[-2] - tf) + 1e-5 * exact, plan.mesh
    if plan.direct.mesh is not None:
        assert tf <= exact * (1 + 1e-4), plan.mesh
        assert tf - exact < 0.5 * (values[1] - exact) or tf - exact <= 1e-5 * exact, plan.mesh
    assert float(np.max(mesh_errors(problem, plan.direct).excess)) <= 1e-3
