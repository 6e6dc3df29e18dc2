"""Tests of :mod:`ocp.transcription` (library-independent minimum-time solver core)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from ocp.exceptions import OcpError
from ocp.transcription import (
    Arc,
    DirectSolution,
    Guess,
    ProblemDefinitionError,
    TimeOptimalProblem,
    default_guess,
    detect_structure,
    mesh_study,
    pattern,
    refine,
    solve,
    solve_direct,
)

# COPS 3.0 (Dolan, More & Munson), problem "robot"; also Betts' book.
BETTS_TF_REFERENCE = 9.14093620
# Continuous optimum of the bang-bang structure (-+-, +-, -+-) found by this
# module; validated independently (DOP853 at rtol 1e-13 leaves a terminal
# defect ~1e-11, RK4 substep study converges like h^4).  The COPS value above
# is a fine-mesh *discretized* optimum and lies 2.7e-6 (relative) above it.
BETTS_TF_CONTINUOUS = 9.1409117459


def double_integrators(inertias: list[float]) -> ca.Function:
    """``a = tau / J`` for decoupled joints."""
    n = len(inertias)
    q, v, tau = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("tau", n)
    return ca.Function("double_integrators", [q, v, tau], [tau / ca.DM(inertias)])


def betts_robot_dynamics(length: float = 5.0) -> ca.Function:
    """COPS robot arm: ``L rho'' = u1, I_theta theta'' = u2, I_phi phi'' = u3``."""
    q, v, u = ca.SX.sym("q", 3), ca.SX.sym("v", 3), ca.SX.sym("u", 3)
    rho, phi = q[0], q[2]
    i_phi = ((length - rho) ** 3 + rho**3) / 3.0
    i_theta = i_phi * ca.sin(phi) ** 2
    return ca.Function("betts_robot", [q, v, u], [ca.vertcat(u[0] / length, u[1] / i_theta, u[2] / i_phi)])


@pytest.fixture(scope="module")
def di_problem() -> TimeOptimalProblem:
    return TimeOptimalProblem(double_integrators([10.0]), q0=[1.0], qf=[0.0], u_max=[10.0], tf_bounds=(0.1, 10.0))


@pytest.fixture(scope="module")
def betts_problem() -> TimeOptimalProblem:
    return TimeOptimalProblem(
        betts_robot_dynamics(),
        q0=[4.5, 0.0, math.pi / 4],
        qf=[4.5, 2 * math.pi / 3, math.pi / 4],
        u_max=1.0,
        q_lower=[0.0, -math.pi, 0.0],
        q_upper=[5.0, math.pi, math.pi],
        tf_bounds=(0.1, 20.0),
    )


@pytest.fixture(scope="module")
def betts_direct(betts_problem: TimeOptimalProblem) -> dict[int, DirectSolution]:
    out: dict[int, DirectSolution] = {}
    guess = None
    for n_nodes in (50, 100, 200):
        sol = solve_direct(betts_problem, n_nodes, guess, warm=guess is not None)
        assert sol.found, sol.status
        out[n_nodes] = sol
        guess = sol.as_guess()
    return out


# --------------------------------------------------------------------------- #
# Double integrator
# --------------------------------------------------------------------------- #


def test_double_integrator_exact(di_problem: TimeOptimalProblem) -> None:
    tf_exact = 2.0 * math.sqrt(1.0 * 10.0 / 10.0)
    sol = solve_direct(di_problem, nodes=50)
    assert sol.found and sol.status == "Solve_Succeeded"
    assert sol.t.shape == (51,) and sol.q.shape == (51, 1) and sol.tau.shape == (50, 1)
    assert sol.multipliers.shape == (50, 2)
    structure = detect_structure(sol, di_problem.u_max)
    assert [pattern(a) for a in structure] == ["-+"]
    ref = refine(di_problem, structure, sol)
    assert ref.found
    assert ref.patterns == ["-+"]
    assert ref.tf == pytest.approx(tf_exact, rel=1e-8)
    assert ref.switching_times[0] == [pytest.approx(tf_exact / 2, rel=1e-8)]
    assert not ref.spurious_arcs and not ref.collapsed_phases
    assert ref.terminal_defect < 1e-9
    assert ref.q[-1, 0] == pytest.approx(0.0, abs=1e-9) and ref.v[-1, 0] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(ref.control(0.5), [-10.0]) and np.allclose(ref.control(1.5), [10.0])


def test_double_integrator_costates(di_problem: TimeOptimalProblem) -> None:
    """-multipliers are costates: H = 1 + lambda^T f = 0 and tau = -u_max sign(lambda_v / J)."""
    sol = solve_direct(di_problem, nodes=40)
    lam = sol.costates
    f = np.column_stack([sol.v[1:, 0], sol.tau[:, 0] / 10.0])
    hamiltonian = 1.0 + np.sum(lam * f, axis=1)
    assert np.max(np.abs(hamiltonian)) < 1e-5
    # switching function sigma = lambda_v / J; skip the node where it crosses zero
    away = (np.abs(np.abs(sol.tau[:, 0]) - 10.0) < 1e-6) & (np.abs(lam[:, 1]) > 1e-3 * np.max(np.abs(lam[:, 1])))
    assert np.count_nonzero(away) >= 35
    assert np.all(np.sign(sol.tau[away, 0]) == -np.sign(lam[away, 1]))


def test_velocity_bound_gives_unsaturated_arc() -> None:
    """|v| <= 0.5 on the double integrator: '-s+' with tf = 2.5 s (cruise at u = 0)."""
    problem = TimeOptimalProblem(double_integrators([10.0]), [1.0], [0.0], [10.0], v_max=[0.5], tf_bounds=(0.1, 10))
    res = solve(problem, nodes=60)
    assert res.exact and res.patterns == ["-s+"]
    assert res.tf == pytest.approx(2.5, rel=1e-8)
    assert res.refined is not None
    assert res.refined.switching_times[0] == pytest.approx([0.5, 2.0], rel=1e-7)
    assert np.max(np.abs(res.refined.v)) <= 0.5 + 1e-8 and res.refined.path_violation < 1e-8
    assert res.direct is not None
    # boxes only at shooting nodes: slightly optimistic t_f, small violation in between
    nodes_only = refine(problem, detect_structure(res.direct, problem.u_max), res.direct, path_constraints="nodes")
    assert nodes_only.found
    assert nodes_only.tf <= 2.5 + 1e-9 and nodes_only.tf == pytest.approx(2.5, rel=1e-3)
    assert nodes_only.path_violation < 1e-2


def test_decoupled_double_integrators_non_unique_joint() -> None:
    inertias, u_max = [10.0, 1.0], [10.0, 4.0]
    q0, qf = [1.0, -0.5], [0.0, 0.5]
    own_times = [2 * math.sqrt(abs(b - a) * j / u) for a, b, j, u in zip(q0, qf, inertias, u_max)]
    assert own_times == pytest.approx([2.0, 1.0])
    problem = TimeOptimalProblem(double_integrators(inertias), q0, qf, u_max, tf_bounds=(0.1, 10.0))
    res = solve(problem, nodes=80)
    assert res.found and res.refined is not None and res.refined.found
    assert res.tf == pytest.approx(max(own_times), rel=1e-6)
    assert res.patterns[0] == "-+"
    assert res.refined.switching_times[0] == [pytest.approx(1.0, rel=1e-6)]
    # the faster joint is not unique: it is not forced to a bang-bang "+-"
    assert res.patterns[1] != "+-"
    assert "s" in res.patterns[1]
    assert res.refined.q[-1] == pytest.approx(qf, abs=1e-8)
    assert np.all(np.abs(res.refined.tau) <= np.asarray(u_max) + 1e-9)


def test_spurious_arc_collapses(di_problem: TimeOptimalProblem) -> None:
    sol = solve_direct(di_problem, nodes=30)
    wrong = [[Arc("-", 0.0, 0.9), Arc("+", 0.9, 1.8), Arc("-", 1.8, sol.tf)]]
    ref = refine(di_problem, wrong, sol)
    assert ref.found
    assert ref.tf == pytest.approx(2.0, rel=1e-8)
    assert ref.input_patterns == ["-+-"] and ref.patterns == ["-+"]
    assert ref.spurious_arcs == [(0, 2)] and ref.collapsed_phases == [2]
    assert ref.switching_times[0] == [pytest.approx(1.0, rel=1e-7)]


# --------------------------------------------------------------------------- #
# Structure detection
# --------------------------------------------------------------------------- #


def _fake_solution(tau: list[float], dt: float = 0.1) -> DirectSolution:
    n_int = len(tau)
    t = np.arange(n_int + 1) * dt
    zeros = np.zeros((n_int + 1, 1))
    return DirectSolution(
        found=True, status="Solve_Succeeded", tf=float(t[-1]), t=t, q=zeros, v=zeros,
        tau=np.asarray(tau, dtype=float).reshape(-1, 1), multipliers=np.zeros((n_int, 2)),
        iterations=0, solve_time_s=0.0, nodes=n_int,
    )


def test_detect_structure_merges_switch_node() -> None:
    arcs = detect_structure(_fake_solution([-1, -1, -1, -0.2, 1, 1, 1, 1]), 1.0)[0]
    assert pattern(arcs) == "-+"
    # impulse-equivalent switch: 60 % of interval 3 at -1, 40 % at +1
    assert arcs[0].t_end == pytest.approx(0.3 + 0.6 * 0.1)
    assert arcs[0].t_start == 0.0 and arcs[-1].t_end == pytest.approx(0.8)


def test_detect_structure_blips_and_ringing() -> None:
    # unsaturated first node (end effect) is absorbed
    assert pattern(detect_structure(_fake_solution([0.3, 1, 1, 1, -1, -1, -1]), 1.0)[0]) == "+-"
    # a saturated node inside a long unsaturated arc is ringing
    assert pattern(detect_structure(_fake_solution([1, 1, 1, 0.2, 0.1, 1.0, 0.0, -0.1, -1, -1, -1]), 1.0)[0]) == "+s-"
    # a dip between equal bangs is absorbed
    assert pattern(detect_structure(_fake_solution([1, 1, 1, 0.5, 1, 1, -1, -1]), 1.0)[0]) == "+-"
    # a short bang between bangs is kept (refine decides whether it is spurious)
    assert pattern(detect_structure(_fake_solution([1, 1, 1, -1, 1, 1, 1]), 1.0)[0]) == "+-+"
    # a long unsaturated arc is kept
    arcs = detect_structure(_fake_solution([-1, -1, -1, 0, 0, 0, 0, 1, 1, 1]), 1.0)[0]
    assert pattern(arcs) == "-s+"
    assert [a.t_end for a in arcs] == pytest.approx([0.3, 0.7, 1.0])


# --------------------------------------------------------------------------- #
# Betts / COPS robot arm
# --------------------------------------------------------------------------- #


def test_betts_robot_arm(betts_problem: TimeOptimalProblem) -> None:
    res = solve(betts_problem, nodes=100, guesses=[None, default_guess(betts_problem, 37, tf=9.0)])
    assert res.found and res.exact and res.refined is not None and res.refined.found
    assert res.patterns == ["-+-", "+-", "-+-"]
    assert len(res.local_optima) == 1 and res.local_optima[0].patterns == ("-+-", "+-", "-+-")
    rel_err = abs(res.tf - BETTS_TF_REFERENCE) / BETTS_TF_REFERENCE
    assert rel_err < 1e-5
    assert res.direct is not None
    assert abs(res.direct.tf - BETTS_TF_REFERENCE) > 10 * abs(res.tf - BETTS_TF_REFERENCE)
    assert res.tf == pytest.approx(BETTS_TF_CONTINUOUS, rel=1e-9)
    assert res.refined.terminal_defect < 1e-8
    # symmetric maneuver: theta switches at tf/2, rho and phi symmetric about tf/2
    sw = res.refined.switching_times
    assert sw[1][0] == pytest.approx(res.tf / 2, rel=1e-8)
    assert sw[0][0] + sw[0][1] == pytest.approx(res.tf, rel=1e-8)
    assert sw[2][0] + sw[2][1] == pytest.approx(res.tf, rel=1e-8)


def test_betts_mesh_independence(betts_problem: TimeOptimalProblem, betts_direct: dict[int, DirectSolution]) -> None:
    refined = {}
    for n_nodes, sol in betts_direct.items():
        structure = detect_structure(sol, betts_problem.u_max)
        ref = refine(betts_problem, structure, sol)
        assert ref.found and ref.patterns == ["-+-", "+-", "-+-"]
        refined[n_nodes] = ref.tf
    values = list(refined.values())
    assert max(values) - min(values) <= 1e-7 * values[0]
    errors = [betts_direct[k].tf - refined[k] for k in (50, 100, 200)]
    assert all(e > 0 for e in errors)  # the mesh restricts the switching times
    assert errors[0] > errors[1] > errors[2]
    study = mesh_study(betts_problem, (50, 100))
    assert study[50] == pytest.approx(betts_direct[50].tf, rel=1e-7)
    assert study[100] == pytest.approx(betts_direct[100].tf, rel=1e-7)


# --------------------------------------------------------------------------- #
# Guesses, failures, validation
# --------------------------------------------------------------------------- #


def test_guess_on_other_grid_and_multistart(di_problem: TimeOptimalProblem) -> None:
    t = np.linspace(0.0, 3.0, 7)
    guess = Guess(tf=3.0, t=t, q=np.linspace(1.0, 0.0, 7)[:, None])
    res = solve(di_problem, nodes=40, guesses=[None, guess])
    assert len(res.direct_solutions) == 2 and all(s.found for s in res.direct_solutions)
    assert len(res.local_optima) == 1
    tf, patterns = res.local_optima[0]
    assert tf == pytest.approx(2.0, rel=1e-3) and patterns == ("-+",)
    assert res.tf == pytest.approx(2.0, rel=1e-8)


def test_rejected_refinement_falls_back_to_direct(di_problem: TimeOptimalProblem) -> None:
    res = solve(di_problem, nodes=30, accept_rtol=-1.0)  # reject every refinement
    assert res.found and not res.exact and res.refined is None
    assert res.direct is not None and res.tf == res.direct.tf
    assert len(res.refined_optima) == 1 and res.refined_optima[0].found
    assert res.patterns == ["-+"]


def test_failed_solve_is_reported(di_problem: TimeOptimalProblem) -> None:
    problem = TimeOptimalProblem(di_problem.dynamics, [1.0], [0.0], [10.0], tf_bounds=(0.1, 1.0))
    sol = solve_direct(problem, nodes=30, ipopt_options={"max_iter": 200})
    assert not sol.found
    assert sol.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    res = solve(problem, nodes=30, ipopt_options={"max_iter": 200})
    assert not res.found and math.isnan(res.tf) and res.refined is None


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"u_max": [1.0, 2.0]}, "u_max"),
        ({"u_max": [-1.0]}, "u_max"),
        ({"qf": [1.0]}, "qf"),
        ({"qf": [0.0, 1.0]}, "qf"),
        ({"tf_bounds": (0.0, 1.0)}, "tf_bounds"),
        ({"tf_bounds": (2.0, 1.0)}, "tf_bounds"),
        ({"q_upper": [0.5]}, "q0"),
        ({"q_lower": [0.5]}, "qf"),
        ({"v_max": [0.0]}, "v_max"),
        ({"dynamics": "not a function"}, "dynamics"),
        ({"dynamics": double_integrators([1.0, 1.0])}, "dynamics"),
    ],
)
def test_problem_validation(kwargs: dict, field: str) -> None:
    args = {"dynamics": double_integrators([10.0]), "q0": [1.0], "qf": [0.0], "u_max": [10.0]}
    args.update(kwargs)
    with pytest.raises(ProblemDefinitionError, match=field) as info:
        TimeOptimalProblem(**args)
    assert isinstance(info.value, OcpError) and isinstance(info.value, ValueError)


def test_transcription_is_a_facade_of_core() -> None:
    import ocp.core
    import ocp.transcription

    for name in ocp.transcription.__all__:
        assert getattr(ocp.transcription, name) is getattr(ocp.core, name)
    assert set(ocp.transcription.__all__) <= set(ocp.core.__all__)


def test_core_imports_no_arm_level_module() -> None:
    import ast
    from pathlib import Path

    import ocp.core

    allowed = {"__future__", "bisect", "collections", "dataclasses", "logging", "math", "time", "typing",
               "casadi", "numpy", "scipy", "hashlib", "os", "pathlib", "threading", "weakref"}  # stdlib of core.lifted
    for path in Path(ocp.core.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                roots = {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                roots = {str(node.module).split(".")[0]}
            elif isinstance(node, ast.ImportFrom):  # relative: ocp.core siblings or ocp.exceptions
                assert node.level == 1 or node.module == "exceptions", (path.name, node.module)
                continue
            else:
                continue
            assert roots <= allowed, (path.name, roots)


def test_integrate_phases_double_integrator() -> None:
    """Bang-bang rest-to-rest on ``a = tau``: x(1) = 1/4 from the two phases [0, 1/2], [1/2, 1]."""
    from ocp.core import dop853_flow, integrate_phases

    flow = dop853_flow(lambda q, v, tau: tau, lambda p, t: np.array([1.0 if p == 0 else -1.0]))
    motion = integrate_phases(flow, np.zeros(2), np.array([0.0, 0.5, 0.5, 1.0]))
    assert sorted(motion.dense) == [0, 2]  # the empty phase is skipped
    assert motion.end_state == pytest.approx([0.25, 0.0], abs=1e-12)
    assert motion.dense[0](0.5) == pytest.approx([0.125, 0.5], abs=1e-12)


def test_rk4_step_and_affine_split_are_shared_per_dynamics() -> None:
    """Problems of one arm share their RK4 step (ocp.core.dynamics_memo); the default guess's torques
    equal the per-sample inverse dynamics they replace (tau = (df/dtau)^-1 (a - f(q, v, 0)))."""
    import casadi as ca

    from ocp.core.guess import default_guess
    from ocp.core.rk4 import make_rk4_step
    from ocp.emtc import build_problem
    from znw_pin import load_arm

    arm = load_arm("two_link_ibm7535")
    p1, p2 = build_problem(arm, [0.5, 0.2]), build_problem(load_arm("two_link_ibm7535"), [-0.3, 0.1])
    assert p1.dynamics is p2.dynamics
    assert make_rk4_step(p1) is make_rk4_step(p2)
    g = default_guess(p1, 20)
    s = np.linspace(0.0, 1.0, 21)
    acc = np.outer(6 - 12 * s, p1.qf - p1.q0) / g.tf**2
    qs, vs, ts = (ca.MX.sym(k, 2) for k in "qvt")
    a = p1.dynamics(qs, vs, ts)
    fun = ca.Function("f", [qs, vs, ts], [a, ca.jacobian(a, ts)])
    for k in range(21):
        a0, jac = fun(g.q[k], g.v[k], np.zeros(2))
        tau = np.linalg.solve(np.asarray(jac, float), acc[k] - np.asarray(a0).ravel())
        np.testing.assert_array_equal(g.tau[k], np.clip(tau, -p1.u_max, p1.u_max))
