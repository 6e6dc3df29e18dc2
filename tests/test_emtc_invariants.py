"""Invariants that catch a wrong EMTC optimum (ocp.invariants): EMTC t_f <= verified ZNW t_f,
<= the TOPP-RA straight-path time and <= the planner's verified t_f, >= the velocity bound
max_i |dq_i|/v_max,i, and the local_optimum status when an upper-bound invariant fails."""

from __future__ import annotations

import types

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from znw_pin import load_arm, solve_znw
from ocp import emtc as emtc_mod
from ocp.emtc import EmtcStatus, solve_emtc
from ocp.invariants import InvariantCheck, check_planner, check_toppra, check_znw
from ocp.toppra_bound import toppra_available

needs_toppra = pytest.mark.skipif(not toppra_available(), reason="toppra not installed (extra 'peers')")


def _assert_invariants(r, require_toppra: bool) -> None:
    assert r.status == EmtcStatus.SOLVED, (r.status, r.message)
    by_name = {c.name: c for c in r.invariants}
    assert set(by_name) == {"znw", "toppra", "planner", "velocity_bound"}  # the multi-start's answers
    for c in r.invariants:
        assert c.passed is not False, c.message
    assert by_name["planner"].passed is True and r.tf <= by_name["planner"].bound_tf * (1 + by_name["planner"].rtol)
    vb = by_name["velocity_bound"]  # the lower bound max_i |dq_i|/v_max,i: no motion within the limits beats it
    assert vb.passed is True and r.tf >= vb.bound_tf > 0.0
    if require_toppra:
        assert by_name["toppra"].passed is True, by_name["toppra"].message
        assert r.tf <= by_name["toppra"].bound_tf * (1 + by_name["toppra"].rtol)


@settings(max_examples=3, deadline=None, derandomize=True)
@given(q0=st.floats(-1.2, 1.2).filter(lambda x: abs(x) > 0.2))
def test_one_link_invariants_random_moves(q0: float) -> None:
    arm = load_arm("one_link_horizontal")
    r = solve_emtc(arm, [q0], starts=1)
    _assert_invariants(r, toppra_available())
    # a single joint: the straight path is the only path, so the two times agree (TOPP-RA grid)
    if toppra_available():
        t = {c.name: c for c in r.invariants}["toppra"]
        assert abs(t.bound_tf - r.tf) <= 5e-3 * r.tf


@settings(max_examples=2, deadline=None, derandomize=True)
@given(q1=st.floats(0.3, 1.0), q2=st.floats(-0.5, 0.5))
def test_two_link_invariants_random_moves(q1: float, q2: float) -> None:
    arm = load_arm("two_link_ibm7535")
    r = solve_emtc(arm, [q1, q2], starts=2)
    _assert_invariants(r, toppra_available())
    z = {c.name: c for c in r.invariants}["znw"]
    if z.passed is not None:
        assert r.tf <= z.bound_tf * (1 + z.rtol)


def test_check_znw_applicability() -> None:
    traj = types.SimpleNamespace(q=np.zeros((3, 1)), v=np.array([[0.0], [2.0], [0.0]]))
    z = types.SimpleNamespace(found=True, tf=1.0, trajectory=traj)
    assert check_znw(0.9, z, None).passed is True
    assert check_znw(1.1, z, None).passed is False
    assert check_znw(1.1, z, np.array([1.0])).passed is None  # ZNW breaks the EMTC velocity limit
    assert check_znw(0.9, types.SimpleNamespace(found=False, tf=1.0), None).passed is None


def test_check_planner_applicability() -> None:
    ok = types.SimpleNamespace(found=True, tf=1.0)
    assert check_planner(1.0 + 1e-7, ok).passed is True  # within PLANNER_RTOL (same extremal)
    c = check_planner(1.01, ok)
    assert c.passed is False and "local optimum" in c.message
    assert check_planner(1.01, types.SimpleNamespace(found=False, tf=0.9)).passed is None  # not verified
    assert check_planner(1.01, None).passed is None


def test_multi_start_local_optimum_caught_by_the_planner() -> None:
    """A random 2R move of benchmarks/near_min_time.py (seed 0, #12): the 4-start direct multi-start's
    best verified extremal is 1.383600 s (+-+/-+-), above the planner's verified 1.324868 s (-+-/+-+;
    ZNW has no admissible motion, TOPP-RA's straight path takes 1.68 s, so neither invariant caught
    it). The planner invariant fails, the planner's plans are refined, and the answer is that
    extremal, verified; the multi-start's optimum is kept among the local optima."""
    arm = load_arm("two_link_ibm7535")
    q0 = [-1.6639386256704607, 1.3305765906135911]
    qf = [1.1483932299547335, -1.0425222280281914]
    r = solve_emtc(arm, q0, qf, starts=4)
    assert r.status == EmtcStatus.SOLVED and r.found and r.pmp_ok is True, r.message
    assert r.tf == pytest.approx(1.324868, abs=2e-6) and r.patterns == ["-+-", "+-+"]
    assert "slower than the planner's verified motion" in r.message
    assert any(abs(o.tf - 1.3836) < 1e-3 for o in r.local_optima)
    by_name = {c.name: c for c in r.invariants}
    assert by_name["planner"].passed is True and by_name["znw"].passed is None


def test_planner_motion_as_a_direct_start() -> None:
    """The extra start of a failed planner invariant: the planner's motion re-simulated and sampled
    (rest at q0 and at qf, the planner's t_f); a direct solve from it reaches that extremal (the mesh
    error of 60 intervals apart) where the multi-start's best was 4.4 % slower."""
    from ocp.core.direct import solve_direct

    arm = load_arm("two_link_ibm7535")
    q0 = np.array([-1.6639386256704607, 1.3305765906135911])
    qf = np.array([1.1483932299547335, -1.0425222280281914])
    planner = emtc_mod._planner_motion(arm, q0, qf, True)
    g = emtc_mod._planner_guess(arm, planner)
    assert g is not None and g.tf == planner.tf
    assert np.allclose(g.q[0], q0, atol=1e-12) and np.allclose(g.q[-1], qf, atol=1e-6)
    assert np.allclose(g.v[[0, -1]], 0.0, atol=1e-6) and np.max(np.abs(g.v)) > 1.0
    d = solve_direct(emtc_mod.build_problem(arm, q0, qf), 60, g)
    assert d.found and abs(d.tf - planner.tf) < 1e-3 * planner.tf  # measured: 2.2e-4


def test_check_toppra_given_bound() -> None:
    assert check_toppra(1.0, None, None, None, None, None, bound=1.002).passed is True
    c = check_toppra(1.1, None, None, None, None, None, bound=1.0)
    assert c.passed is False and "local optimum" in c.message


def test_failed_invariant_adds_starts_then_reports_local_optimum(monkeypatch) -> None:
    arm = load_arm("one_link_horizontal")
    calls = {"solve": 0}
    real_solve = emtc_mod.solve

    def counting_solve(*a, **k):
        calls["solve"] += 1
        return real_solve(*a, **k)

    def failing(arm, problem, result, znw, q0, qf, traj, planner=None):
        return [InvariantCheck("znw", False, result.tf, 0.5 * result.tf, 0.0,
                               f"t_f = {result.tf} s exceeds the verified ZNW time: not the minimum"),
                InvariantCheck("toppra", None, result.tf, float("nan"), 0.0, "skipped")]

    monkeypatch.setattr(emtc_mod, "solve", counting_solve)
    monkeypatch.setattr(emtc_mod, "_invariants", failing)
    r = solve_emtc(arm, [1.0], starts=1)
    assert calls["solve"] == 2  # the extra starts
    assert r.status == EmtcStatus.LOCAL_OPTIMUM
    assert r.found  # still a verified (re-simulated) extremal
    assert "not the minimum" in r.message
    d = r.to_dict()
    assert d["status"] == "local_optimum"
    assert [c["passed"] for c in d["emtc"]["invariants"]] == [False, None, True]  # + the velocity bound


@pytest.mark.parametrize("check_invariants", [True, False])
def test_multi_start_answer_failing_the_pontryagin_check_is_not_solved(monkeypatch, check_invariants) -> None:
    """A multi-start answer whose refined motion fails the minimum principle (here the real check of the
    one-link optimum, its verdict turned to failed) is verified but no extremal: ``local_optimum``,
    ``found``, ``pmp_ok`` False, the reason first in the message; never ``solved``. (Measured: UR5-6 torque
    only, reports/ur5 random_3, whose 4-start multi-start's best fails it with a sign violation of 0.011.)"""
    import dataclasses

    real = emtc_mod.check_pontryagin

    def failing(*a, **k):
        chk = real(*a, **k)
        return dataclasses.replace(chk, passed=False, message="minimum principle violated: sign_violation = 0.5 > 0.001")

    monkeypatch.setattr(emtc_mod, "check_pontryagin", failing)
    arm = load_arm("one_link_horizontal")
    r = solve_emtc(arm, [1.0], starts=1, check_invariants=check_invariants)
    assert r.status == EmtcStatus.LOCAL_OPTIMUM and r.found and r.pmp_ok is False
    assert r.message.startswith("not an extremal") and "sign_violation = 0.5" in r.message
    assert r.terminal_error.position <= 1e-8  # still the verified motion
    monkeypatch.setattr(emtc_mod, "check_pontryagin", real)
    assert solve_emtc(arm, [1.0], starts=1, check_invariants=check_invariants).status == EmtcStatus.SOLVED


@needs_toppra
def test_toppra_bound_is_feasible_two_link() -> None:
    import pinocchio as pin

    from ocp.toppra_bound import straight_path_motion

    arm = load_arm("two_link_ibm7535")
    tr = straight_path_motion(arm.model, [0.975, 0.0], [0.0, 0.0], arm.effort_limit)
    ts = np.linspace(0.0, tr.duration, 801)
    q, v, a = tr(ts), tr(ts, 1), tr(ts, 2)
    d = arm.model.createData()
    tau = np.array([pin.rnea(arm.model, d, q[i], v[i], a[i]) for i in range(ts.size)])
    assert np.max(np.abs(tau) / arm.effort_limit) <= 1.01  # grid discretization only
    assert np.allclose(q[-1], 0.0, atol=1e-9) and np.allclose(v[-1], 0.0, atol=1e-9)
    z = solve_znw(arm, [0.975, 0.0])
    assert z.found


def test_text_output_says_whether_an_exceeded_velocity_limit_was_imposed() -> None:
    """The CLI's EMTC summary: a re-simulated motion above a velocity limit is reported as such, and the
    note says whether the limit was imposed (then the motion broke it) or not (--no-velocity-limits)."""
    import dataclasses

    from znw_app.formatting import format_emtc

    r = solve_emtc(load_arm("one_link_horizontal"), [1.0], starts=1)
    assert "peak |qdot|" not in format_emtc(r)  # within its limit
    over = dataclasses.replace(r, peak_velocity_ratio=1.17)
    note = "1.17x the velocity limit (imposed, but the independently re-simulated motion exceeds it)"
    assert note in format_emtc(over)
    free = dataclasses.replace(over, velocity_limits=False)
    assert "1.17x the velocity limit (not imposed)" in format_emtc(free)
    assert "ZNW warm start —" in format_emtc(dataclasses.replace(r, znw_tf=float("nan")))
    within = dataclasses.replace(r, peak_velocity_ratio=1.0008)
    assert "less than the 0.001 the verification accepts" in format_emtc(within)


def test_an_overconstrained_nlp_is_reported_not_run() -> None:
    """ocp.core.ipopt.solve_nlp: more equality constraints than free variables (here 3 equations on 2
    free variables, a third fixed by its bounds) is refused with that count, without IPOPT; one
    equation fewer and it runs and converges."""
    import casadi as ca

    from ocp.core.ipopt import solve_nlp, solver_options

    x = ca.MX.sym("x", 3)
    g = ca.vertcat(x[0] + x[1] - 1.0, x[0] - x[1], x[0] - 0.5 + 0.0 * x[2])
    nlp = {"x": x, "f": ca.sumsqr(x), "g": g}
    opts = solver_options({}, None)
    out = solve_nlp("t", nlp, opts, np.zeros(3), lbx=[-1.0, -1.0, 0.0], ubx=[1.0, 1.0, 0.0], lbg=0.0, ubg=0.0)
    assert not out.found and out.status.startswith("overconstrained: 3 equality constraints, 2 free variables")
    ok = solve_nlp("t", {"x": x, "f": ca.sumsqr(x), "g": g[:2]}, opts, np.zeros(3), lbx=[-1.0, -1.0, 0.0],
                   ubx=[1.0, 1.0, 0.0], lbg=0.0, ubg=0.0)
    assert ok.found and np.allclose(ok.x, [0.5, 0.5, 0.0], atol=1e-8)
