"""The near-minimum-time planner (``solve_multi``, ``method: "multi"``): real properties on the thesis arms."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings, strategies as st

from ocp import solve_multi
from ocp.near_min_time import BangBangPlan, MultiStatus
from ocp.near_min_time.nlp import StructureProblem
from ocp.near_min_time.planner import (cruise_switching_functions, cruise_torque_ratio, locked_dynamics,
                                      simulate_plan)
from ocp.near_min_time.shooting import Shooter
from znw_pin import load_arm, solve_znw
from znw_pin.mass_matrix import mass_matrix
from znw_pin.cases import get_case
from znw_app.cli import main

#: two_link_case1 (q0 = [0.975, 0] -> 0): EMTC and ZNW t_f, s (README / reports/thesis).
EMTC_TF_2R1 = 1.082149
ZNW_TF_2R1 = 1.149822


def _assert_verified(r, arm) -> None:
    assert r.found and r.status == MultiStatus.SOLVED, r.message
    te = r.terminal_error
    assert te is not None and te.position <= 1e-6 and te.velocity <= 1e-6
    # bang-bang: every joint at its bound, never above
    assert r.peak_torque_ratio == pytest.approx(1.0)
    plan = r.plan()
    _bounds, tau = plan.phases(arm.effort_limit)
    assert np.all(np.abs(tau) <= arm.effort_limit * (1 + 1e-12))
    assert plan.patterns() == r.patterns
    # the independent re-simulation of the reported plan: at rest at the target, locked torques in bounds
    m = simulate_plan(arm, plan, np.asarray(r.q0, float))
    assert np.max(np.abs(m.end_state - np.concatenate([r.qf, np.zeros(arm.n)]))) < 1e-6
    assert cruise_torque_ratio(arm, plan, m) <= 1.0 + 1e-6


def test_one_link_horizontal_closed_form() -> None:
    arm = load_arm("one_link_horizontal")
    r = solve_multi(arm, [1.0], [0.0])
    inertia = pin.crba(arm.model, arm.new_data(), np.array([1.0]))[0, 0]
    tf = 2.0 * math.sqrt(1.0 * inertia / arm.effort_limit[0])
    _assert_verified(r, arm)
    assert r.tf == pytest.approx(tf, rel=1e-8)
    assert r.patterns == ["-+"] and r.switch_times[0] == pytest.approx([tf / 2], rel=1e-7)


@pytest.mark.parametrize("case_id", ["one_link_vertical_case1", "one_link_vertical_case2"])
def test_one_link_vertical_equals_closed_form(case_id: str) -> None:
    """With gravity the one-switch law is exact (the thesis' closed form); the planner finds it."""
    case = get_case(case_id)
    arm = load_arm(case.arm, gravity=case.gravity)
    z = solve_znw(arm, case.q0, case.qf)
    r = solve_multi(arm, case.q0, case.qf)
    _assert_verified(r, arm)
    assert r.tf == pytest.approx(z.tf, rel=1e-7)
    assert r.patterns == ["-+"]
    assert r.switch_times[0] == pytest.approx([z.switch_time[0]], abs=1e-6)


def test_two_link_case1_reaches_emtc() -> None:
    arm = load_arm("two_link_ibm7535")
    r = solve_multi(arm, [0.975, 0.0], [0.0, 0.0])
    _assert_verified(r, arm)
    assert r.tf <= ZNW_TF_2R1
    assert r.tf <= 1.01 * EMTC_TF_2R1
    assert r.tf == pytest.approx(EMTC_TF_2R1, abs=2e-6)  # the EMTC optimum itself
    assert r.patterns == ["+-+", "-+-"]
    assert r.pmp is not None and r.pmp["passed"] is True
    # the independent re-simulation, from the reported instants, ends at rest at the target
    plan = BangBangPlan(np.array([1.0, -1.0]), [np.asarray(s) for s in r.switch_times], r.tf)
    m = simulate_plan(arm, plan, np.array([0.975, 0.0]))
    assert np.max(np.abs(m.end_state)) < 1e-6


def test_holding_torque_exceeded_move_gets_verified_answer() -> None:
    """ZNW needs a holding torque above the bound here; EMTC: 1.326017 s (+-+/-+-)."""
    arm = load_arm("two_link_ibm7535")
    q0 = [0.5478467492858172, -0.9208531449445188]
    qf = [-1.8361059042552212, -1.9338894578858836]
    z = solve_znw(arm, q0, qf, trajectory=False)
    assert z.status == "holding_torque_exceeded"
    r = solve_multi(arm, q0, qf)
    _assert_verified(r, arm)
    assert r.tf <= 1.01 * 1.3260170
    assert r.znw_status == "holding_torque_exceeded"


def test_result_envelope_and_cli(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["solve", "two_link_ibm7535", "--q0", "0.76", "0.2618", "--method", "multi", "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "multi" and d["status"] == "solved" and d["found"] is True
    assert d["schema_version"] == 2 and d["peak_torque_ratio"] == pytest.approx(1.0)
    assert d["tf"] == pytest.approx(1.005388, abs=2e-6)  # EMTC of two_link_case2
    for j in d["joints"]:
        assert len(j["switch_times"]) == len(j["switch_positions"]) == len(j["pattern"]) - 1
    assert {"znw_status", "znw_tf", "n_rollouts", "structures", "pmp"} <= set(d["multi"])
    rc = main(["solve", "two_link_ibm7535", "--q0", "0.76", "0.2618", "--method", "multi"])
    assert rc == 0 and "multi" in capsys.readouterr().out


def test_rest_move_is_trivial() -> None:
    arm = load_arm("rp_set1")
    r = solve_multi(arm, [0.2, 0.3], [0.2, 0.3])
    assert r.found and r.tf == 0.0


# -- cruise arcs (velocity-limit boundary arcs) ------------------------------------------------------

def test_one_link_cruise_closed_form() -> None:
    """Accelerate, cruise at v_max, brake: t_f = d/v + v/a (a = τ_max/I), entry v/a, exit t_f − v/a."""
    v = 0.5
    arm = load_arm("one_link_horizontal", velocity_limit=[v])
    inertia = pin.crba(arm.model, arm.new_data(), np.array([1.0]))[0, 0]
    a = arm.effort_limit[0] / inertia
    d = 1.0
    assert math.sqrt(a * d) > v  # the bang-bang motion would exceed the limit
    r = solve_multi(arm, [1.0], [0.0])
    _assert_verified(r, arm)
    tf = d / v + v / a
    assert r.tf == pytest.approx(tf, rel=1e-9)
    assert r.patterns == ["-c+"]
    assert r.switch_times[0] == pytest.approx([v / a, tf - v / a], rel=1e-8)
    assert r.peak_velocity_ratio == pytest.approx(1.0, abs=1e-6)
    # the minimum principle with the velocity limit's multiplier (the cruise arc a boundary arc, its torque
    # from the dynamics): the double integrator's extremal, the multiplier's jump at the entry only,
    # (t2 - t1)/v (as tests/test_ocp_boundary.py::test_one_link_closed_form derives)
    assert r.pmp is not None and r.pmp["passed"] is True, r.pmp
    (_j, t_in, eta_in), (_j2, t_out, eta_out) = r.pmp["junction_jumps"]
    assert eta_in == pytest.approx((t_out - t_in) / v, rel=1e-9) and abs(eta_out) <= 1e-9 * eta_in


@settings(max_examples=12, deadline=None)
@given(v=st.floats(0.2, 0.9), d=st.floats(-2.0, 2.0).filter(lambda x: abs(x) > 0.3))
def test_one_link_cruise_multiplier_closed_form(v: float, d: float) -> None:
    """Any move of the horizontal link long enough to reach its limit: the planner's '±c∓' answer is the
    double integrator's extremal, and the check's costate is its closed form: one jump η = (t2 - t1)/v at
    the cruise's entry (where the multiplier μ(t) = (t2 - t)/v starts), none at its exit, the junctions
    at t1 = v/a and t2 = t_f - v/a."""
    arm = load_arm("one_link_horizontal", velocity_limit=[v])
    inertia = pin.crba(arm.model, arm.new_data(), np.zeros(1))[0, 0]
    a = arm.effort_limit[0] / inertia
    if math.sqrt(a * abs(d)) <= v * (1 + 1e-3):
        return  # too short to reach the limit: no cruise arc
    r = solve_multi(arm, [0.0], [d])
    _assert_verified(r, arm)
    assert "c" in r.patterns[0]
    t1, t2 = v / a, r.tf - v / a
    assert r.pmp is not None and r.pmp["passed"] is True, r.pmp
    (_j, t_in, eta_in), (_j2, t_out, eta_out) = r.pmp["junction_jumps"]
    assert (t_in, t_out) == (pytest.approx(t1, rel=1e-8), pytest.approx(t2, rel=1e-8))
    assert eta_in == pytest.approx((t2 - t1) / v, rel=1e-8) and abs(eta_out) <= 1e-8 * eta_in


def _two_link_cruise_extremal():
    """The thesis 2R arm at 4 rad/s, case 1 (q0 = (0.975, 0) -> 0): EMTC's extremal as a plan (its structure
    and instants, the elbow cruising at +4 rad/s; 1.0845691 s), with the arm, q0 and qf."""
    arm = load_arm("two_link_ibm7535", velocity_limit=4.0)
    tf = 1.0845691403010733
    best = BangBangPlan(np.array([-1.0, 1.0]), [np.array([0.5422845701880072]),
                                                np.array([0.06888563902465313, 0.161097776069663, 0.5901434681940757])],
                        tf, events=["s", "cs"])
    return arm, best, np.array([0.975, 0.0]), np.zeros(2)


def test_the_minimum_principle_on_cruise_plans_tells_the_extremal_from_a_slower_motion() -> None:
    """The thesis 2R arm at 4 rad/s, case 1 (q0 = (0.975, 0) -> 0): EMTC's extremal (its structure and
    instants, the elbow cruising at +4 rad/s; 1.0845691 s) as a plan passes the minimum principle with
    the velocity limit's multiplier; another structure that reaches the same target, 0.085 % slower (an
    earlier answer of the planner), fails it (H is not constant); a plan with a hold is not checked."""
    arm, best, q0, qf = _two_link_cruise_extremal()
    tf = best.tf
    slower = BangBangPlan(np.array([1.0, -1.0]), [np.array([0.006892738912679834, 0.5496366492015599]),
                                                  np.array([0.48507659110182455, 0.8978750554803738, 1.0166021817486945])],
                          1.0854878205934926, events=["ss", "sc"])
    prob = StructureProblem(Shooter.for_model(arm.model, tf / 30), q0, qf, arm.effort_limit, arm.velocity_limit,
                            arm.q_lower, arm.q_upper, tf)
    chk = cruise_switching_functions(arm, best, prob, simulate_plan(arm, best, q0))
    assert chk is not None and chk.passed is True, chk.message
    assert chk.max_abs_hamiltonian < 1e-5 and len(chk.junction_jumps) == 2
    m = simulate_plan(arm, slower, q0)
    assert np.max(np.abs(m.end_state - np.concatenate([qf, qf]))) < 1e-6  # it reaches the target
    chk = cruise_switching_functions(arm, slower, prob, m)
    assert chk is not None and chk.passed is False and chk.max_abs_hamiltonian > 1e-2, chk.message
    held = BangBangPlan(np.array([1.0, -1.0]), [np.array([0.3]), np.array([0.4])], 1.0, events=["h", "s"])
    assert cruise_switching_functions(arm, held, prob, simulate_plan(arm, held, q0)) is None


def test_a_late_cruise_entry_is_moved_to_where_the_joint_first_reaches_its_limit() -> None:
    """The 2R cruise extremal enters its elbow's cruise arc where the elbow reaches 4 rad/s: no entry moves.
    With the entry 10 ms later, the elbow passes its limit up to it (on the rollout). _early_entries moves the
    entry back to the first crossing of the limit, the extremal's own entry to 1e-3 s (the crossing is
    interpolated within a step of t_f/30). The restoration from there (_enter_earlier) is the extremal again:
    within the limits, with the instants and t_f of the extremal restored on the same rollouts (to 1e-8 s;
    those are within 5e-6 s of EMTC's)."""
    from ocp.near_min_time.nlp import restore_terminal
    from ocp.near_min_time.planner import _early_entries, _enter_earlier

    arm, best, q0, qf = _two_link_cruise_extremal()
    prob = StructureProblem(Shooter.for_model(arm.model, best.tf / 30), q0, qf, arm.effort_limit,
                            arm.velocity_limit, arm.q_lower, arm.q_upper, best.tf)
    assert _early_entries(prob, best) is None
    (_j, iz, entry, _exit, _sign), = best.cruise_arcs()
    z = best.to_vector()
    z[iz] = entry + 0.01
    late = best.with_vector(z)
    r = prob.rollout(late)
    before = (r.t > 0.0) & (r.t <= entry + 0.01)
    assert np.max(np.abs(r.x[before, arm.n + 1])) > 4.0 * (1 + 1e-3)
    moved = _early_entries(prob, late)
    assert moved is not None
    assert moved.to_vector()[iz] == pytest.approx(entry, abs=1e-3)
    assert np.array_equal(np.delete(moved.to_vector(), iz), np.delete(z, iz))
    rs, spent = _enter_earlier(prob, late)
    assert rs is not None and rs.feasible and spent == rs.n_rollouts > 0
    own = restore_terminal(prob, best, tol=1e-9, iterations=60, free_tf=True)  # the extremal on these rollouts
    assert own.feasible and np.max(np.abs(own.plan.to_vector() - best.to_vector())) <= 5e-6
    assert rs.plan.tf == pytest.approx(own.plan.tf, abs=1e-9)
    assert np.max(np.abs(rs.plan.to_vector() - own.plan.to_vector())) <= 1e-8


def test_an_infeasible_plan_names_the_joint_and_the_limit_it_leaves() -> None:
    """limit_violations, the reason of an infeasible answer: the 2R cruise extremal is within the limits;
    with the elbow's torque bound below its cruise torque it names the elbow, its locked arc and the ratio
    (the independent re-simulation's, cruise_torque_ratio, to 1 %); with the shoulder's velocity limit at
    half its peak it names the shoulder and the excess (the re-simulation's peak minus the limit, to 1 %)."""
    from ocp.near_min_time.planner import _nearest_miss, limit_violations
    from ocp.near_min_time.nlp import NlpOutcome

    arm, best, q0, qf = _two_link_cruise_extremal()
    tf = best.tf

    def prob_of(a):
        return StructureProblem(Shooter.for_model(a.model, tf / 30), q0, qf, a.effort_limit, a.velocity_limit,
                                a.q_lower, a.q_upper, tf)

    assert limit_violations(arm, prob_of(arm), best) == "within the limits"
    m = simulate_plan(arm, best, q0)
    hold = cruise_torque_ratio(arm, best, m) * arm.effort_limit[1]
    weak = load_arm("two_link_ibm7535", velocity_limit=4.0, effort=[arm.effort_limit[0], 0.5 * hold])
    msg = limit_violations(weak, prob_of(weak), best)
    ratio = cruise_torque_ratio(weak, best, simulate_plan(weak, best, q0))
    assert msg.startswith(f"{arm.joint_names[1]} needs ") and "its locked arc 0.0689-0.1611 s" in msg, msg
    assert float(msg.split(" needs ")[1].split("x")[0]) == pytest.approx(ratio, rel=1e-2) and ratio > 1.0
    peak0 = max(float(np.max(np.abs(sol(np.linspace(m.bounds[p], m.bounds[p + 1], 200))[2])))
                for p, sol in m.dense.items())
    slow = load_arm("two_link_ibm7535", velocity_limit=[0.5 * peak0, 4.0])
    msg = limit_violations(slow, prob_of(slow), best)
    assert msg.startswith(f"{arm.joint_names[0]} passes its velocity limit by ") and msg.endswith(" rad/s"), msg
    assert float(msg.split(" by ")[1].split(" ")[0]) == pytest.approx(0.5 * peak0, rel=1e-2)
    # the nearest of several outcomes: at the terminal equations, the largest path margin; else the least residual
    outs = [("a", NlpOutcome(best, False, 1e-3, 0.5, 0, "")), ("b", NlpOutcome(best, False, 1e-9, -0.3, 0, "")),
            ("c", NlpOutcome(best, False, 1e-10, -0.1, 0, ""))]
    assert _nearest_miss(outs)[0] == "c" and _nearest_miss(outs[:1])[0] == "a" and _nearest_miss([]) is None


def test_vertical_link_cruise_torque_is_gravity_within_bound() -> None:
    """With gravity the cruise torque is the gravity torque (from the dynamics, not clipped); the
    re-simulation on the locked dynamics ends at rest at the target and the torque stays in bounds."""
    case = get_case("one_link_vertical_case1")
    arm0 = load_arm(case.arm, gravity=case.gravity)
    r0 = solve_multi(arm0, case.q0, case.qf)
    plan0 = BangBangPlan(np.array([1.0 if r0.patterns[0][0] == "+" else -1.0]), [np.asarray(r0.switch_times[0])], r0.tf)
    m0 = simulate_plan(arm0, plan0, np.asarray(case.q0, float))
    peak = max(float(np.max(np.abs(sol(np.linspace(m0.bounds[p], m0.bounds[p + 1], 50))[1]))) for p, sol in m0.dense.items())
    arm = load_arm(case.arm, gravity=case.gravity, velocity_limit=[0.6 * peak])
    r = solve_multi(arm, case.q0, case.qf)
    _assert_verified(r, arm)
    assert "c" in r.patterns[0] and r.tf > r0.tf
    assert r.peak_velocity_ratio <= 1.0 + 1e-6
    # the locked joint's torque is the gravity (holding) torque at its re-simulated positions
    plan = r.plan()
    assert plan.patterns() == r.patterns and "c" in plan.events[0]
    m = simulate_plan(arm, plan, np.asarray(case.q0, float))
    ratio = cruise_torque_ratio(arm, plan, m)
    assert 0.0 < ratio <= 1.0
    entry = plan.locked_arcs()[0][1]
    p = next(p for p in m.dense if m.bounds[p] >= entry - 1e-12)
    x = m.dense[p](0.5 * (m.bounds[p] + m.bounds[p + 1]))
    tau_hold = pin.rnea(arm.model, arm.new_data(), x[:1], x[1:], np.zeros(1))
    _acc, torque = locked_dynamics(arm.model, np.array([False]))
    assert torque(x[:1], x[1:], np.zeros(1)) == pytest.approx(tau_hold, rel=1e-9, abs=1e-12)


def test_locked_dynamics_match_the_engine() -> None:
    """The verification's locked dynamics (CRBA + NLE) equal the compiled engine's masked step (RNEA)."""
    arm = load_arm("two_link_ibm7535")
    plan = BangBangPlan(np.array([-1.0, 1.0]), [np.array([0.2, 0.6, 0.9]), np.array([0.3, 0.7])], 1.2,
                        events=["cs", "ss"])
    shooter = Shooter.for_model(arm.model, 0.01)
    prob = StructureProblem(shooter, np.array([0.975, 0.0]), np.zeros(2), arm.effort_limit, np.array([1.3, 100.0]),
                            arm.q_lower, arm.q_upper, 1.2)
    r = prob.rollout(plan)
    k0, k1 = int(r.first_step[1]), int(r.first_step[3])
    assert np.allclose(r.x[k0:k1 + 1, 2], r.x[k0, 2], rtol=0, atol=1e-14)  # locked: constant velocity
    _b, tau, _w = plan.phases_masked(arm.effort_limit)
    _acc, torque = locked_dynamics(arm.model, np.array([False, True]))
    for k in range(k0 + 1, k1 + 1):
        p = int(np.searchsorted(r.bounds, r.t[k] - 1e-12) - 1)
        assert torque(r.x[k, :2], r.x[k, 2:], tau[p])[0] == pytest.approx(r.tau_steps[k - 1, 0], rel=1e-9)
    m = simulate_plan(arm, plan, np.array([0.975, 0.0]))
    assert np.allclose(m.end_state, r.end_state, atol=1e-6)
    assert cruise_torque_ratio(arm, plan, m) == pytest.approx(float(prob.cruise_torque(r, plan)[0]), rel=1e-2)


def test_cruise_torque_above_the_bound_is_reported_not_clipped() -> None:
    """The locked joint of a cruise arc gets the torque the dynamics need; above the bound it is reported."""
    arm = load_arm("two_link_ibm7535")
    plan = BangBangPlan(np.array([-1.0, 1.0]), [np.array([0.0723, 0.6685]), np.array([0.1270, 0.6780])], 1.1815,
                        events=["c", "ss"])
    m = simulate_plan(arm, plan, np.array([0.975, 0.0]))
    assert cruise_torque_ratio(arm, plan, m) > 1.3


def test_plan_events_round_trip() -> None:
    plan = BangBangPlan(np.array([1.0, -1.0]), [np.array([0.3, 0.7]), np.array([0.2, 0.5])], 1.0)
    c = plan.with_cruise(0, 0.35, 0.1)
    assert c.events == ["cs", "ss"] and c.patterns() == ["+c-+", "-+-"]
    assert c.with_vector(c.to_vector()).events == c.events
    assert c.cleaned(0.2).patterns() == ["+-+", "+-"]  # a short cruise becomes a switch
    k = BangBangPlan(np.array([-1.0]), [np.array([0.1, 0.7])], 1.2, events=["c"]).with_split(0, 0.3, 0.4, -1.0)
    assert k.events == ["kc"] and k.patterns() == ["-c-c+"]
    _b, tau, w = k.phases_masked(np.array([2.0]))
    assert tau[:, 0].tolist() == [-2, -2, -2, -2, 2] and w[:, 0].tolist() == [1, 0, 1, 0, 1]
    # the last arc's sign, as the phases give it ("k" keeps the sign, "c" flips it)
    assert k.last_sign(0) == np.sign(tau[-1, 0]) == 1.0
    _b, tau_c, _w = c.phases_masked(np.array([1.0, 1.0]))
    assert [c.last_sign(i) for i in range(2)] == np.sign(tau_c[-1]).tolist() == [1.0, -1.0]
    # a rest keeps the sign, locks the joint and has an entry equation (at rest); it is an "s" arc
    rr = BangBangPlan(np.array([-1.0]), [np.array([0.3, 0.5, 0.55, 0.9])], 1.0, events=["srs"])
    assert rr.patterns() == ["-+s+-"] and rr.last_sign(0) == -1.0 and rr.has_cruise
    assert rr.locked_arcs() == [(0, 0.5, 0.55)] and rr.entry_arcs() == [(0, 1, 0.5, 0.55, "r")] and rr.cruise_arcs() == []
    _b, tau_r, w_r = rr.phases_masked(np.array([2.0]))
    assert tau_r[:, 0].tolist() == [-2, 2, 2, 2, -2] and w_r[:, 0].tolist() == [1, 1, 0, 1, 1]
    assert rr.cleaned(0.06).events == ["ss"]  # a short rest goes (the sign is kept across it)
    h = BangBangPlan(np.array([1.0]), [np.array([0.4, 0.8])], 1.0, events=["sh"])
    assert h.patterns() == ["+-h"] and h.locked_arcs() == [(0, 0.8, 1.0)]


def test_znw_structure_seed_never_worse_than_znw() -> None:
    """rp_set1 move whose bang-bang optima are slower than ZNW: the ZNW structure (switch, arrive,
    hold) is a seed of the plan, so the answer is at least as fast as ZNW (EMTC: 1.986719 s)."""
    arm = load_arm("rp_set1")
    q0 = [0.5478467492858172, -0.15150713218002682]
    qf = [-1.8361059042552212, -0.5162002048389182]
    z = solve_znw(arm, q0, qf, trajectory=False)
    r = solve_multi(arm, q0, qf)
    _assert_verified(r, arm)
    assert r.tf <= z.tf * (1 + 1e-7)


def test_joint_at_rest_all_along_meets_the_closed_form_with_its_equations_dropped() -> None:
    """A plan that holds the 2R elbow at rest from t = 0 (Δq_2 = 0, a hold as its only event) while the
    shoulder bangs: the elbow is locked, so the shoulder is a double integrator with the inertia
    M_11(q_2), and t_f = 2√(d M_11/τ_1) (the horizontal 2R has no gravity). The NLP pins the hold's
    instant at 0 and drops the elbow's two terminal equations, which hold identically (else four
    equations on three unknowns); the elbow's locked torque stays within its bound."""
    from ocp.near_min_time.nlp import _Evaluator, solve_structure

    arm = load_arm("two_link_ibm7535")
    q2, d = 0.4, 0.3
    q0, qf = np.array([d, q2]), np.array([0.0, q2])
    inertia = pin.crba(arm.model, arm.new_data(), q0)[0, 0]
    tf = 2.0 * math.sqrt(d * inertia / arm.effort_limit[0])
    prob = StructureProblem(Shooter.for_model(arm.model, 1.2 * tf / 30), q0, qf, np.asarray(arm.effort_limit, float),
                            np.full(2, np.inf), np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float),
                            1.2 * tf, None)
    seed = BangBangPlan(np.array([-1.0, 1.0]), [np.array([0.5 * tf]), np.array([0.0])], 1.2 * tf, events=["s", "h"])
    assert seed.rest_joints(q0, qf) == [1]
    assert seed.rest_joints(q0, qf + [0.0, 1e-3]) == []  # a joint that moves is never at rest
    ev = _Evaluator(prob, seed)
    g, p = ev.values(seed.to_vector())
    assert g.size == 2  # the shoulder's two equations
    assert p.size == 4 + 1  # the position limits' margins, the elbow's locked torque
    Jg, _Jp = ev.jac(seed.to_vector())
    assert np.all(Jg[:, ev.pinned] == 0.0) and np.all(Jg[:, [0, 2]] != 0.0)
    out = solve_structure(prob, seed)
    assert out.feasible, out.message
    assert out.plan.switches[1][0] == 0.0  # pinned
    assert out.plan.tf == pytest.approx(tf, rel=1e-9)
    assert out.plan.switches[0][0] == pytest.approx(0.5 * tf, rel=1e-9)
    assert out.plan.patterns() == ["-+", "h"]
    # the independent re-simulation (locked dynamics from CRBA and the non-linear effects)
    m = simulate_plan(arm, out.plan, q0)
    assert np.max(np.abs(m.end_state - np.concatenate([qf, np.zeros(2)]))) < 1e-9
    assert 0.0 < cruise_torque_ratio(arm, out.plan, m) <= 1.0


def test_joints_that_do_not_move_are_held_as_znw_holds_them() -> None:
    """UR5-3 (1.5, 0, 0) -> 0 with the URDF velocity limits (reports/ur5 ``pan_only``): every structure
    that gives the still shoulder-lift and elbow bang-bang arcs fails, and the coast fallback took
    0.646225 s against ZNW's verified 0.568099 s (pan: accelerate, cruise, brake; the others held).
    The ZNW structures with those joints at rest all along are candidates too, so the answer is
    never slower than that ZNW motion. (The ramp stage's answer, in which the still joints ride their
    limits to help the pan, is faster still: 0.567190 s, against EMTC's verified mesh value 0.566231 s.)"""
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0, qf = [1.5, 0.0, 0.0], [0.0, 0.0, 0.0]
    z = solve_znw(arm, q0, qf, trajectory=False)
    assert z.status == "solved"
    r = solve_multi(arm, q0, qf)
    _assert_verified(r, arm)
    assert r.tf <= z.tf * (1 + 1e-9)
    held = [t for t in r.structures if "joints that do not move at rest" in t["how"] and t["feasible"]]
    assert held and all(t["patterns"][1:] == ["h", "h"] for t in held)
    assert min(t["tf"] for t in held) <= z.tf * (1 + 1e-9)
    assert r.peak_velocity_ratio <= 1.0 + 1e-6


def test_the_leaner_screening_reaches_emtcs_optimum_where_the_full_one_stops_at_an_extremal(monkeypatch) -> None:
    """On a 2-joint arm (every first-sign combination among the seeds) the main screening leaves out the
    combination in which both joints overshoot first and, with no velocity limit active, the ZNW structure
    (SCREEN_ALL_OVERSHOOT, SCREEN_ZNW_HOLD); the longer horizon of the globalisation keeps every combination.
    Move 12 of the 2R grid of reports/two_link, (−π, 5π/7) → 0: the full screening continues a seed that ends
    at a local extremal 28.4 % above EMTC's verified 1.2430639 s (1.5966246 s, +-+/-+-, which passes the
    Pontryagin check too); the leaner one continues another seed and reaches EMTC's optimum (+-/+-+)."""
    from ocp.near_min_time import planner as planner_mod

    arm = load_arm("two_link_ibm7535")
    q0, qf = np.array([-math.pi, 5 * math.pi / 7]), np.zeros(2)
    znw = solve_znw(arm, q0, qf, resimulate=False, trajectory=False)
    s = np.sign(qf - q0)  # overshoot first: the first arc toward the target
    every = planner_mod.seed_plans(arm, q0, qf, znw, which="signs")
    lean = planner_mod.seed_plans(arm, q0, qf, znw, which="signs", all_overshoot=False)
    assert len(every) == 4 and len(lean) == 3
    assert sum(bool(np.all(p.first_sign == s)) for p in every) == 1
    assert not any(np.all(p.first_sign == s) for p in lean)
    r = solve_multi(arm, q0, qf)
    _assert_verified(r, arm)
    assert r.tf == pytest.approx(1.2430638787633872, rel=1e-8) and r.patterns == ["+-", "+-+"]
    monkeypatch.setattr(planner_mod, "SCREEN_ALL_OVERSHOOT", True)
    monkeypatch.setattr(planner_mod, "SCREEN_ZNW_HOLD", True)
    full = solve_multi(arm, q0, qf)
    _assert_verified(full, arm)
    assert full.tf == pytest.approx(1.5966246, abs=1e-6) and r.tf < 0.8 * full.tf


def test_seeds_at_a_shorter_horizon_reach_the_optimum_far_below_znw() -> None:
    """UR5-3 torque only, reports/ur5 ``large``: EMTC's optimum 0.2531 s (+-/-+-/+-+, verified) is 45 %
    below ZNW's 0.458 s, the seeds' horizon t_f⁰. From there alone the multi-start ends at a local
    extremal (0.297340 s, +-/+-+/-+-, which passes the Pontryagin check too); the first-sign seeds at
    0.6 t_f⁰ (SEED_HORIZONS) reach the optimum."""
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0, qf = [-1.5, -1.0, 1.5], [0.5, 0.3, -0.5]
    r = solve_multi(arm, q0, qf, velocity_limits=False)
    _assert_verified(r, arm)
    assert r.tf == pytest.approx(0.253141, abs=2e-6) and r.tf < 0.6 * r.znw_tf
    assert r.patterns == ["+-", "-+-", "+-+"]
    assert r.pmp is not None and r.pmp["passed"] is True


@pytest.mark.slow
def test_ur5_three_joints_urdf_limits_cruise_and_toppra_bound() -> None:
    """UR5 pan/lift/elbow with gravity and URDF limits (3.15 rad/s, 150 N·m): the move needs cruise
    arcs; the verified answer beats the TOPP-RA straight-path motion (a feasible motion: 0.5106 s)
    and the ZNW time whose holding torque is above the bound (0.4994 s). Slow: the UR5 engine's C
    compile takes about a minute on a fresh machine."""
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0 = [0.4615404459250154, -0.46528978295246626, 1.988839743156844]
    qf = [1.9233413551049203, 0.7421679379227788, 0.6018371050712652]
    r = solve_multi(arm, q0, qf)
    _assert_verified(r, arm)
    assert any("c" in p for p in r.patterns)
    assert r.peak_velocity_ratio == pytest.approx(1.0, abs=1e-6)
    assert r.tf < 0.5106 and r.tf < 0.4994


def _two_link_structure_problem() -> StructureProblem:
    """The 2R arm's move (0.5, -0.9) -> (-1.8, -1.9), velocity limits (3, 4) rad/s, t_s = 1.3 s, steps of
    t_s/30: the problem of the evaluator-equivalence tests."""
    arm = load_arm("two_link_ibm7535")
    sh = Shooter.for_model(arm.model, 1.3 / 30)
    return StructureProblem(sh, np.array([0.5, -0.9]), np.array([-1.8, -1.9]), np.asarray(arm.effort_limit, float),
                            np.array([3.0, 4.0]), np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float),
                            1.3, None)


def test_fast_evaluator_equals_the_reference_rollout() -> None:
    """The NLP's cached, batched plain-switch evaluation (C phases) returns bit for bit what the
    reference path (plan -> phases -> Shooter.rollout -> terminal/path) gives, on random plans with
    unsorted, shared and out-of-range instants; a cached point costs no rollout."""
    from ocp.near_min_time.nlp import _Evaluator

    prob = _two_link_structure_problem()
    rng = np.random.default_rng(1)
    for trial in range(60):
        sizes = [int(rng.integers(0, 5)), int(rng.integers(0, 5))]
        tf = float(rng.uniform(0.5, 2.0))
        sw = [rng.uniform(-0.1, 1.1 * tf, s) for s in sizes]
        if trial % 3 and sizes[0] and sizes[1]:
            sw[1][0] = sw[0][0]  # an instant shared by both joints
        plan = BangBangPlan(rng.choice([-1.0, 1.0], 2), [np.sort(s) for s in sw], tf)
        z = np.concatenate(sw + [[tf]])  # unsorted within a joint, as SLSQP iterates may be
        pl = plan.with_vector(z)
        r = prob.rollout(pl)
        assert r.ok
        ref = (prob.terminal(r, pl), prob.path(r, pl))
        ev = _Evaluator(prob, plan)
        got = [ev._plain_values(z), ev.values(z)]
        if prob.shooter.has_plain_batch:
            got.append(ev._plain_batch([z])[0])
        for g, p in got:
            assert np.array_equal(g, ref[0]) and np.array_equal(p, ref[1])
        n0 = ev.n_rollouts
        ev.values(z.copy())
        assert ev.n_rollouts == n0  # cached by the bytes of z
        if prob.shooter.has_plain_batch:  # in a batch (one C call), beside points that fail: each as alone
            far = z.copy()
            far[-1] = 1e9  # a runaway iterate: no rollout
            batch = ev._plain_batch([far, z, z + 1e-3])
            assert batch[0] is None
            for (g, p), zz in zip(batch[1:], (z, z + 1e-3)):
                one = ev._plain_values(zz)
                assert np.array_equal(g, one[0]) and np.array_equal(p, one[1])
                assert not g.flags.writeable  # (rows shared by the cached values)


def test_jacobian_is_the_one_sided_difference_that_keeps_each_joints_order() -> None:
    """The NLP's finite-difference Jacobian, column by column: the value at ``z + d e_j`` minus the
    value at ``z``, over ``d``, with ``d = -δ`` where ``+δ`` would pass the instant's upper neighbour
    in its joint's sequence (t_f for the last; for t_f, the latest last instant) and ``-δ`` would not
    pass the lower one (0 for the first); a pinned instant's column (a joint at rest) stays 0."""
    from ocp.near_min_time.nlp import _Evaluator

    prob = _two_link_structure_problem()
    rng = np.random.default_rng(7)
    for trial in range(40):
        sizes = [int(rng.integers(0, 4)), int(rng.integers(1, 4))]
        tf = float(rng.uniform(0.8, 1.6))
        sw = [np.sort(rng.uniform(0.0, tf, s)) for s in sizes]
        if trial % 4 == 0 and sizes[0] >= 2:
            sw[0][1] = sw[0][0] + 1e-8  # neighbours closer than δ: a backward step
        if trial % 5 == 0:
            sw[1][-1] = tf - 1e-8  # a last instant just before t_f
        plan = BangBangPlan(rng.choice([-1.0, 1.0], 2), sw, tf)
        ev = _Evaluator(prob, plan)
        z = plan.to_vector()
        Jg, Jp = ev.jac(z)
        g0, p0 = ev.values(z)
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        lasts = [z[b - 1] for b in bounds[1:] if b > 0]
        for j in range(z.size):
            if j in ev.pinned:
                assert not Jg[:, j].any() and not Jp[:, j].any()
                continue
            if j == z.size - 1:
                lo, hi = max(lasts + [0.0]), math.inf
            else:
                i = int(np.searchsorted(bounds, j, side="right")) - 1
                k = j - bounds[i]
                lo = z[j - 1] if k > 0 else 0.0
                hi = z[j + 1] if k < sizes[i] - 1 else z[-1]
            d = ev.delta
            if z[j] + d > hi and z[j] - d >= lo:
                d = -d
            zp = z.copy()
            zp[j] += d
            g1, p1 = ev.values(zp)
            assert np.array_equal(Jg[:, j], (g1 - g0) / d) and np.array_equal(Jp[:, j], (p1 - p0) / d)


def test_shooter_addresses_are_the_arrays_own() -> None:
    """The C driver gets each array's own address, read-only and empty arrays included."""
    from ocp.near_min_time.shooting import _addr

    a = np.arange(12.0).reshape(3, 4)
    ro = np.arange(3.0)
    ro.flags.writeable = False
    for arr in (a, a[1], np.zeros(3, dtype=np.int32), ro, np.empty(0)):
        assert _addr(arr) == arr.ctypes.data


# -- coast arcs (locked below the velocity limit) -----------------------------------------------------

def test_coast_events_phases_patterns_and_splits() -> None:
    """A coast (``"l"``) locks the joint at whatever speed it has and flips the torque sign after it;
    ``"m"`` keeps the sign; both are locked arcs without an entry equation; a coast whose speed cannot
    be held is driven where it exceeds (split, entered later or left earlier)."""
    u = np.array([2.0])
    p = BangBangPlan(np.array([1.0]), [np.array([0.1, 0.9])], 1.0, events=["l"])
    assert p.patterns() == ["+s-"] and p.has_cruise and p.cruise_arcs() == [] and p.locked_arcs() == [(0, 0.1, 0.9)]
    _b, tau, w = p.phases_masked(u)
    assert tau[:, 0].tolist() == [2, 2, -2] and w[:, 0].tolist() == [1, 0, 1]
    cases = {  # (t_lo, t_hi, sign) -> (events, switches, torques, masks)
        (0.0, 0.3, -1.0): ("sm", [0.1, 0.3, 0.9], [2, -2, -2, -2], [1, 1, 0, 1]),
        (0.0, 0.3, 1.0): ("l", [0.3, 0.9], [2, 2, -2], [1, 0, 1]),
        (0.7, 1.0, 1.0): ("ms", [0.1, 0.7, 0.9], [2, 2, 2, -2], [1, 0, 1, 1]),
        (0.7, 1.0, -1.0): ("l", [0.1, 0.7], [2, 2, -2], [1, 0, 1]),
        (0.4, 0.5, 1.0): ("ml", [0.1, 0.4, 0.5, 0.9], [2, 2, 2, 2, -2], [1, 0, 1, 0, 1]),
        (0.4, 0.5, -1.0): ("lm", [0.1, 0.4, 0.5, 0.9], [2, 2, -2, -2, -2], [1, 0, 1, 0, 1]),
    }
    for (lo, hi, sg), (ev, sw, tq, wm) in cases.items():
        s = p.with_coast_split(0, lo, hi, sg)
        _b, tau, w = s.phases_masked(u)
        assert (s.events[0], s.switches[0].tolist(), tau[:, 0].tolist(), w[:, 0].tolist()) == (ev, sw, tq, wm), (lo, hi, sg)
        assert s.with_vector(s.to_vector()).events == s.events
    assert BangBangPlan(np.array([1.0]), [np.array([0.3, 0.3])], 1.0, events=["l"]).cleaned(1e-6).events == ["s"]
    assert BangBangPlan(np.array([1.0]), [np.array([0.3, 0.3])], 1.0, events=["m"]).cleaned(1e-6).events == [""]


def test_locked_evaluator_equals_the_reference_rollout() -> None:
    """The NLP's evaluation of plans with locked arcs (cruise, coast, hold: phases built from z, the
    leading phases of a Jacobian's base point reused), in Python and in C, returns bit for bit what
    the reference path (plan -> phases -> Shooter.rollout -> terminal/path) gives, on random plans
    with unsorted and out-of-range instants."""
    from ocp.near_min_time.nlp import _Evaluator

    prob = _two_link_structure_problem()
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 60:
        evs = ["".join(rng.choice(list("scklmr")) for _ in range(rng.integers(0, 4))) + ("h" if rng.random() < 0.3 else "")
               for _ in range(2)]
        if not any(k in "".join(evs) for k in "cklmrh"):
            continue
        sizes = [e.count("s") + e.count("h") + 2 * sum(e.count(k) for k in "cklmr") for e in evs]
        tf = float(rng.uniform(0.5, 2.0))
        sw = [np.sort(rng.uniform(-0.1, 1.1 * tf, m)) for m in sizes]
        plan = BangBangPlan(rng.choice([-1.0, 1.0], 2), sw, tf, events=evs)
        z = np.concatenate([rng.permutation(s) for s in sw] + [[tf]])
        pl = plan.with_vector(z)
        r = prob.rollout(pl)
        if not r.ok:
            continue
        ev = _Evaluator(prob, plan)
        got, base = ev._locked_values(z, None)
        ref = (prob.terminal(r, pl), prob.path(r, pl))
        assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
        if prob.shooter.has_locked_batch:  # the same in C, alone and with its rollout kept for a base
            (got_c,), kept = ev._locked_batch([z], None, keep=True)
            assert np.array_equal(got_c[0], ref[0]) and np.array_equal(got_c[1], ref[1])
            assert np.array_equal(kept.x, base.x) and np.array_equal(kept.tau_start, base.tau_start)
        zp = z.copy()
        zp[rng.integers(0, z.size)] += float(rng.choice([1e-7, -1e-7, 1e-2]))
        pl2 = plan.with_vector(zp)
        r2 = prob.rollout(pl2)
        if r2.ok:
            ref2 = (prob.terminal(r2, pl2), prob.path(r2, pl2))
            got2, _ = ev._locked_values(zp, base)
            assert np.array_equal(got2[0], ref2[0]) and np.array_equal(got2[1], ref2[1])
            if prob.shooter.has_locked_batch:  # a Jacobian's batch: the base point and a perturbed one from its rollout
                (g0, g1), _ = ev._locked_batch([z, zp], kept)
                assert np.array_equal(g0[0], ref[0]) and np.array_equal(g0[1], ref[1])
                assert np.array_equal(g1[0], ref2[0]) and np.array_equal(g1[1], ref2[1])
        checked += 1


def test_a_locked_batch_over_threads_is_the_one_thread_batch_to_the_bit() -> None:
    """A Jacobian-sized batch of plans with locked arcs (a base point and perturbed ones, reusing its rollout,
    some failing) shot over 2 and 3 threads gives the one-thread values, failures and kept rollout exactly."""
    from ocp.near_min_time import shooting
    from ocp.near_min_time.nlp import _Evaluator

    prob = _two_link_structure_problem()
    if not prob.shooter.has_locked_batch:
        pytest.skip("no C compiler: no compiled batches")
    rng = np.random.default_rng(5)
    checked = failed = 0
    while checked < 10:
        evs = ["".join(rng.choice(list("scklm")) for _ in range(rng.integers(1, 4))) for _ in range(2)]
        if not any(k in "".join(evs) for k in "cklm"):
            continue
        sizes = [e.count("s") + 2 * sum(e.count(k) for k in "cklm") for e in evs]
        tf = float(rng.uniform(0.5, 2.0))
        plan = BangBangPlan(rng.choice([-1.0, 1.0], 2), [np.sort(rng.uniform(0.0, tf, m)) for m in sizes], tf,
                            events=evs)
        z = plan.to_vector()
        ev = _Evaluator(prob, plan)
        (first,), kept = ev._locked_batch([z], None, keep=True)
        if first is None:
            continue
        zs = [z] + [z + np.eye(z.size)[rng.integers(0, z.size)] * float(rng.choice([1e-7, -1e-7, 5e-2, 3.0]))
                    for _ in range(3 * shooting.BATCH_PER_THREAD)]
        runs = {}
        for threads in (1, 2, 3):
            prob.shooter.threads = threads
            runs[threads] = ev._locked_batch(zs, kept, keep=True)
        prob.shooter.threads = None
        (one, k1) = runs[1]
        failed += sum(v is None for v in one)
        for threads in (2, 3):
            vals, kt = runs[threads]
            assert [v is None for v in vals] == [v is None for v in one]
            for a, b in zip(vals, one):
                if a is not None:
                    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
            assert np.array_equal(kt.x, k1.x) and np.array_equal(kt.tau_steps, k1.tau_steps)
        checked += 1
    assert failed > 0  # (the failures' positions were compared too)


def _pool_threads() -> int:
    from ocp.near_min_time.shooting import _default_threads

    return _default_threads()


def test_the_batches_threads_follow_the_environment_and_stay_one_in_a_pool_worker(monkeypatch) -> None:
    import multiprocessing as mp
    import os

    from ocp.near_min_time.shooting import _default_threads

    monkeypatch.setenv("ZNW_PIN_THREADS", "3")
    assert _default_threads() == 3
    monkeypatch.setenv("ZNW_PIN_THREADS", "0")
    assert _default_threads() == 1
    monkeypatch.setenv("ZNW_PIN_THREADS", "two")
    assert _default_threads() == 1
    monkeypatch.delenv("ZNW_PIN_THREADS")
    assert _default_threads() == max(1, min(2, len(os.sched_getaffinity(0))))
    if "fork" in mp.get_all_start_methods():
        with mp.get_context("fork").Pool(1) as pool:
            assert pool.apply(_pool_threads) == 1


def test_coast_structure_answers_where_cruise_and_hold_cannot() -> None:
    """2R with a 1 rad/s limit on the shoulder: its cruise at the limit needs more than its bound while
    the elbow bangs, and every bang-bang/cruise/hold structure fails (``coast=False``: no plan). The
    coast structure (the shoulder locked at its limit, the elbow locked below it, every joint braking
    into t_f) gives a verified plan: at rest at the target, torques and velocities within the bounds,
    within 0.1 % of EMTC (1.570665 s, direct_only) and below TOPP-RA on the straight path (1.5796 s)."""
    arm = load_arm("two_link_ibm7535", velocity_limit=[1.0, 100.0])
    q0 = [-1.3573919648994925, 1.8797016528645303]
    qf = [0.06427434219151484, -1.5365375501169187]
    # (the kinematic motion off: it answers this move too)
    r0 = solve_multi(arm, q0, qf, coast=False, ramp=False, pmp_check=False, kinematic=False)
    assert not r0.found
    r = solve_multi(arm, q0, qf, pmp_check=False, kinematic=False)
    _assert_verified(r, arm)
    assert r.peak_velocity_ratio <= 1.0 + 1e-6
    assert any("s" in p for p in r.patterns) and r.patterns[0] == "+c-"
    assert r.tf <= 1.001 * 1.570665 and r.tf < 1.5796
    assert any("l" in e or "m" in e for e in r.events)
    from znw_app.formatting import format_multi  # noqa: PLC0415 - the CLI's text names the coast arc

    assert "s coast (locked at the speed it has reached, below the limit)" in format_multi(r)


@pytest.mark.slow
@pytest.mark.parametrize("name, q0, qf, emtc_tf, toppra_tf", [
    ("ur5", [0.8, -0.6, 0.7, 0.5, 0.6, 0.9], [0.0] * 6, 0.323927, 0.354839),
    ("panda", [0, 0, 0, -1.5, 0, 1.5, 0.5], [0.3, 0.2, -0.2, -1.2, 0.2, 1.8, 0.8], 0.146109, 0.163354),
])
def test_six_and_seven_joints_velocity_limited_get_verified_coast_plans(name, q0, qf, emtc_tf, toppra_tf) -> None:
    """UR5-6 and Panda-7 with gravity and the URDF velocity limits (benchmarks/emtc_speed.py ur5_vel,
    panda_vel): the wrists' cruise and hold arcs need 1.5-4x their bounds, so the bang-bang/cruise/hold
    structures give no plan; the coast structure does, verified, within 3 % of EMTC's (direct_only)
    t_f and below TOPP-RA on the straight path. Slow: the engines' C compile on a fresh machine."""
    arm = load_arm(name)
    r = solve_multi(arm, q0, qf, kinematic=False)  # (the coast structure's answer)
    _assert_verified(r, arm)
    assert r.peak_velocity_ratio <= 1.0 + 1e-6
    assert r.tf < toppra_tf and r.tf <= 1.03 * emtc_tf


#: Panda-7, move 1 of ``benchmarks/near_min_time.py --arms panda --n 4 --seed 1``: every coast seed locks a
#: joint against more than its bound (the nearest 1.02-1.2x), and EMTC verifies 1.562279 s.
PANDA_LOCKED = ([-0.7872206828334201, -0.16394784084701497, -1.463833211011341, -1.2219113135597512,
                 -1.1861790372954015, 0.5117171643414314, 1.0014586905202103],
                [-0.8783649680558403, -0.05221070054382748, 1.9229487992049545, -0.14380928479015886,
                 0.8991597630941346, 1.0744251810669485, -0.8924351838185167])

#: Panda-7, move 0 of ``benchmarks/near_min_time.py --arms panda --n 8 --seed 2``: the coast seeds at 1.15x and
#: 1.4x the slowest joint's own time lock joints against more than their bounds; EMTC verifies 0.739735 s.
PANDA_SLOW_COAST = ([-0.9535514630027344, -0.7104396247791669, 1.2569029623771213, -1.8225838484908359,
                     0.400402103862616, 1.4523708628427956, -1.2483957065335862],
                    [-1.7794134906677272, -0.7933679965104721, 0.6297320595023703, -0.9147148177012179,
                     -1.3997509467786555, 0.8553326204486582, 0.677189194298081])

#: UR5-6, move 2 of ``benchmarks/near_min_time.py --arms ur5-6 --n 8 --seed 2``: the ramp stage's plan with
#: mixed arcs enters wrist 2's cruise late (1.3e-3 over its velocity limit before the entry); EMTC's verified
#: motion takes 0.680013 s.
UR56_LATE_ENTRY = ([-0.7274135975385025, 1.6968675860272966, -0.11636045833696995, 0.7750353688089202,
                    -1.5711707661856478, -1.581825766268234],
                   [-1.1923702098821987, 1.537798694753174, 0.7192458459383344, 1.3969452944577383,
                    0.5777450768220702, -0.37383040929785416])


@pytest.mark.slow
@pytest.mark.parametrize("name, move, rule, without, emtc_tf, within", [
    ("panda", PANDA_LOCKED, "COAST_SPLIT_ROUNDS", 4, 1.562279, 1.01),
    ("panda", PANDA_SLOW_COAST, "COAST_SCALES", (1.15, 1.4), 0.739735, 1.15),
    ("ur5", UR56_LATE_ENTRY, "_enter_earlier", lambda prob, plan: (None, 0), 0.680013, 1.0),
], ids=["coast-split-rounds", "third-coast-horizon", "late-cruise-entry"])
def test_the_planner_rules_give_verified_plans_where_emtc_has_one(name, move, rule, without, emtc_tf, within,
                                                                   monkeypatch) -> None:
    """Three moves where EMTC verifies a motion (``emtc_tf``) and the planner had no plan. Without its rule
    (``without``: 4 coast-split rounds, the coast horizons 1.15x and 1.4x only, no earlier cruise entries)
    and without the level stage it still has none, and its message names the nearest plan. With it, with and
    without the level stage, the plan is verified, above the
    velocity bound max|dq_i|/v_max,i and at most ``within`` x EMTC's t_f (the UR5-6 one below it). Slow:
    Panda-7's and UR5-6's engines compile on a fresh machine."""
    import ocp.near_min_time.planner as planner

    arm = load_arm(name)
    q0, qf = (np.asarray(x) for x in move)
    monkeypatch.setattr(planner, rule, without)
    # (without the level stage, which since the thirteenth stop answers the two Panda-7 moves on its own)
    r0 = solve_multi(arm, q0, qf, pmp_check=False, levels=False, kinematic=False)  # (each rule's own answer)
    assert not r0.found and "the nearest:" in r0.message
    monkeypatch.undo()
    bound = float(np.max(np.abs(qf - q0) / np.asarray(arm.velocity_limit, float)))
    for levels in (False, True):
        r = solve_multi(arm, q0, qf, pmp_check=False, levels=levels, kinematic=False)
        _assert_verified(r, arm)
        assert r.peak_velocity_ratio <= 1.0 + 1e-6
        assert bound < r.tf <= within * emtc_tf


#: A UR5-6 move (benchmarks/near_min_time.py's sampler, seed 2, span 1, move 3) on which ZNW is verified
#: with every joint cruising on its URDF velocity limit for part of its leg (t_f 0.285214 s).
UR56_ZNW_CRUISE = ([0.03315638824999345, 0.1868870355118124, 0.7242359698152563, -0.12362766768175004,
                    0.7844802199332859, 0.22743387680517446],
                   [0.6587122516131629, -0.003887890165504171, 0.3850362636599469, -0.3219492507013799,
                    0.0456570078475278, -0.5675532179619711])


def test_znw_structure_is_znws_own_motion_on_the_planners_rollouts() -> None:
    """``znw_structure`` turns a verified ZNW answer into a plan (bang toward the target, cruise where ZNW
    cruises, switch, arrive, hold): on the UR5-6 move where every joint cruises, at ZNW's t_f, that plan
    meets the terminal equations on the planner's rollouts (another engine, the NLP's) to 1e-8 within
    the limits; without the cruise arcs (the multistart's crude seed) it runs away. The planner's answer
    is no slower than ZNW's."""
    from ocp.emtc import velocity_limit
    from ocp.near_min_time.nlp import _Evaluator
    from ocp.near_min_time.planner import znw_structure

    arm = load_arm("ur5")
    q0, qf = (np.asarray(x, float) for x in UR56_ZNW_CRUISE)
    z = solve_znw(arm, q0, qf, resimulate=False, trajectory=False)
    assert z.found and all(c is not None for c in z.cruise)
    vmax = velocity_limit(arm)
    prob = StructureProblem(Shooter.for_model(arm.model, z.tf / 60), q0, qf, np.asarray(arm.effort_limit, float), vmax,
                            np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), z.tf, np.isfinite(vmax))
    s = np.sign(qf - q0)
    plan = znw_structure(z, s)
    assert plan.tf == z.tf and all(p.startswith(("+c-", "-c+")) for p in plan.patterns())
    g, p = _Evaluator(prob, plan).values(plan.to_vector())
    assert np.max(np.abs(g)) < 1e-8 and np.min(p) > -1e-8
    crude = znw_structure(z, s, cruise=False)
    assert np.max(np.abs(_Evaluator(prob, crude).values(crude.to_vector())[0])) > 1.0
    r = solve_multi(arm, q0, qf, pmp_check=False, kinematic=False)  # (the bang-bang stages' answer)
    _assert_verified(r, arm)
    assert r.tf <= z.tf * (1 + 1e-9)


@pytest.mark.slow
def test_planner_is_never_slower_than_a_verified_znw_motion_on_a_coast_first_arm(monkeypatch) -> None:
    """Panda-7 move 4 of ``benchmarks/near_min_time.py --arms panda``: ZNW is verified (0.858962 s, every
    joint cruising), the coast structure, the stage that answers on the coast-first arms, gives 0.877152
    s; ZNW's own motion, a candidate of its own, is the answer. Without that candidate the planner is
    slower than ZNW. Slow: the Panda's kernels compile on a fresh machine."""
    import ocp.near_min_time.planner as planner

    arm = load_arm("panda")
    q0 = [-0.1986425334028521, 1.0447208473248843, -1.0774311640250103, -1.8995884846854765, -0.3817926407138872,
          0.38300006729742264, -1.6369878175235124]
    qf = [0.32132954394740265, -0.7097169141336064, 0.6879795118254375, -1.6148952900525546, 1.7684524420259913,
          0.7191097644339417, -1.578018881719082]
    z = solve_znw(arm, q0, qf, resimulate=False, trajectory=False)
    assert z.found
    # (the kinematic motion off: it beats ZNW there on its own; the rule is for the other stages)
    r = solve_multi(arm, q0, qf, pmp_check=False, kinematic=False)
    _assert_verified(r, arm)
    assert r.tf <= z.tf * (1 + 1e-9)
    plain = planner.znw_structure
    monkeypatch.setattr(planner, "znw_structure", lambda znw, s, tf_scale=1.0, cruise=True:
                        plain(znw, s, tf_scale, cruise) if not cruise else None)
    assert solve_multi(arm, q0, qf, pmp_check=False, kinematic=False).tf > 1.01 * z.tf


def test_tf_descent_reaches_the_closed_form_from_a_slack_coast_plan() -> None:
    """One horizontal link, velocity limit v: the coast plan ``+ coast -`` over a t_f 30 % too long has
    every limit inactive; the descent by restoration (``descend_tf``) lowers t_f through feasible plans
    only, to the closed-form minimum d/v + v/a of the structure (the coast at the limit) within its
    step resolution, and the answer re-simulated independently is at rest at the target."""
    from ocp.near_min_time.nlp import descend_tf, restore_terminal
    from ocp.near_min_time.planner import coast_seed, verify_plan

    v = 0.5
    arm = load_arm("one_link_horizontal", velocity_limit=[v])
    inertia = pin.crba(arm.model, arm.new_data(), np.array([1.0]))[0, 0]
    a = arm.effort_limit[0] / inertia
    d = 1.0
    t_star = d / v + v / a
    q0, qf, vm = np.array([1.0]), np.array([0.0]), np.array([v])
    sh = Shooter.for_model(arm.model, 1.3 * t_star / 30)
    prob = StructureProblem(sh, q0, qf, np.asarray(arm.effort_limit, float), vm, np.asarray(arm.q_lower, float),
                            np.asarray(arm.q_upper, float), 1.3 * t_star, np.array([True]))
    start = restore_terminal(prob, coast_seed(arm, q0, qf, vm, 1.3 * t_star))
    assert start.feasible and start.path_margin > 1e-2  # a slack plan
    out = descend_tf(prob, start.plan)
    assert out.feasible and out.residual <= 1e-9 and out.path_margin >= -1e-9
    assert t_star * (1 - 1e-9) <= out.plan.tf <= t_star * (1 + 5e-4)
    te, peak_v, _excess, _pos, msg = verify_plan(arm, out.plan, q0, qf, vm)
    assert msg == "" and te.position < 1e-8 and te.velocity < 1e-8 and peak_v <= 1.0 + 1e-6
    not_feasible = descend_tf(prob, out.plan.with_vector(out.plan.to_vector() * 0.9))
    assert not not_feasible.feasible and not_feasible.plan.tf == pytest.approx(0.9 * out.plan.tf)


def test_restoration_meets_the_terminal_equations_with_secant_jacobians_and_stops_when_stalled(monkeypatch) -> None:
    """The Levenberg–Marquardt restoration (``restore_terminal``): from the switches of a 2R plan (the
    planner's answer from its seeds at t_f⁰ alone, -+-+/+-+ at 1.543832 s; with the shorter seed
    horizons it answers 1.312782 s) moved by up to 3 % of t_f (t_f kept; 5 switches for 4 terminal
    equations), with Broyden's
    update between forward-difference Jacobians it meets the terminal equations to 1e-9 on every trial,
    as the forward-difference iteration does (it needs more steps, up to 60 against 30, but fewer
    shots: measured 359 against 520 over the five trials); the restored plan re-simulated
    independently (at the shooter's coarse t_f/30 steps) is at rest at the target. A structure that
    cannot meet them (one switch a joint at a t_f far too short) stops at a local minimum of the
    residual after LM_STALL iterations instead of spending its 200 Jacobians."""
    from ocp.near_min_time import planner as planner_mod
    from ocp.near_min_time.nlp import restore_terminal
    from ocp.near_min_time.secant import LM_STALL

    arm = load_arm("two_link_ibm7535")
    q0, qf = np.array([0.5, -0.9]), np.array([-1.8, -1.9])
    monkeypatch.setattr(planner_mod, "SEED_HORIZONS", ())
    plan = solve_multi(arm, q0, qf).plan()
    assert plan.patterns() == ["-+-+", "+-+"] and plan.tf == pytest.approx(1.543832, abs=1e-6)
    tf, z = plan.tf, plan.to_vector()
    m = z.size - 1
    none = np.full(2, np.inf)

    def problem():  # a fresh value cache each time, so that shots are counted afresh
        return StructureProblem(Shooter.for_model(arm.model, tf / 30), q0, qf, np.asarray(arm.effort_limit, float),
                                none, np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), tf, None)

    rng = np.random.default_rng(0)
    shots = {True: 0, False: 0}
    for _ in range(5):
        zp = z.copy()
        zp[:-1] += rng.uniform(-0.03, 0.03, m) * tf
        for secant in (True, False):
            out = restore_terminal(problem(), plan.with_vector(zp), iterations=60 if secant else 30, secant=secant)
            assert out.feasible and out.residual <= 1e-9 and out.plan.tf == tf
            shots[secant] += out.n_rollouts
            x = simulate_plan(arm, out.plan, q0).end_state
            assert np.max(np.abs(x[:2] - qf)) < 1e-5 and np.max(np.abs(x[2:])) < 1e-5  # the steps' RK4 error
    assert shots[True] < 0.8 * shots[False]
    bad = BangBangPlan(np.array([-1.0, 1.0]), [np.array([0.25]), np.array([0.25])], 0.5)
    out = restore_terminal(problem(), bad, iterations=200)
    assert not out.feasible and out.residual > 1e-2
    assert out.n_rollouts <= (LM_STALL + 1) * (bad.to_vector().size + 1)


def test_structure_nlp_gives_up_when_its_iterates_stay_off_the_terminal_equations() -> None:
    """``solve_structure(give_up=(k, r))`` stops SLSQP once iterate k misses the terminal equations by
    more than r and reports that (not feasible, its residual the iterate's), on every SciPy the
    project admits (the stop is our own exception: SLSQP before SciPy 1.16 does not catch
    StopIteration from its callback); the same solve without it runs on."""
    from ocp.near_min_time.nlp import solve_structure

    prob = _two_link_structure_problem()
    plan = BangBangPlan(np.array([-1.0, 1.0]), [np.array([0.3, 0.9]), np.array([0.5])], 1.3)
    out = solve_structure(prob, plan, max_iterations=40, give_up=(1, 1e-12))
    assert not out.feasible and out.message.startswith("given up at iteration")
    assert out.residual > 1e-12
    full = solve_structure(prob, plan, max_iterations=40)
    assert not full.message.startswith("given up") and full.n_rollouts > out.n_rollouts


def test_structure_nlp_stops_where_slsqp_stalls_off_the_terminal_equations_and_nowhere_else() -> None:
    """``solve_structure`` stops SLSQP after ``STALL_STEPS`` still steps at an iterate that misses the
    terminal equations by more than ``STALL_RESIDUAL``, and says so. On 120 random 2R plans (1–2
    switches per joint, t_f 0.8–2 s, torque limits only), no stopped solve loses a plan the full run
    finds (feasible, at a t_f no longer than the full run's), and every solve it does not stop is the
    full run's, bit for bit; some solves stop, and some full runs reach a feasible plan. (Stopping
    after one still step at any residual loses one of them.)"""
    import dataclasses

    from ocp.near_min_time.nlp import STALL_STEPS, solve_structure

    prob = dataclasses.replace(_two_link_structure_problem(), v_max=np.array([np.inf, np.inf]))
    rng = np.random.default_rng(0)
    stopped = feasible = 0
    for _ in range(120):
        tf = rng.uniform(0.8, 2.0)
        sw = [np.sort(rng.uniform(0, tf, n)) for n in rng.integers(1, 3, 2)]
        plan = BangBangPlan(rng.choice([-1.0, 1.0], 2), sw, tf)
        out = solve_structure(prob, plan, max_iterations=30)
        full = solve_structure(prob, plan, max_iterations=30, stall=False)
        feasible += full.feasible
        if out.message.startswith("stalled at iteration"):
            stopped += 1
            assert f"{STALL_STEPS} steps below" in out.message
            assert not full.feasible or (out.feasible and out.plan.tf <= full.plan.tf * (1 + 1e-9)), plan
        else:
            assert np.array_equal(out.plan.to_vector(), full.plan.to_vector()) and out.message == full.message
    assert stopped >= 5 and feasible >= 10


# -- coupling arcs (the other joints helping the bottleneck accelerate and brake) ---------------------

#: Move 10 of ``benchmarks/near_min_time.py --arms ur5-3 --n 20`` (seed 0): the elbow's 2.325 rad at its
#: 3.15 rad/s limit is the bottleneck (velocity bound 0.738085 s); EMTC's verified direct motion 0.745040 s
#: (``-s/-s/+c-``: pan and lift push *away* from their targets while the elbow accelerates).
UR53_MOVE10 = ([-0.3817926407138872, -1.2059478219629787, -1.6369878175235124],
               [0.32132954394740265, -0.8052154687243096, 0.6879795118254375])
UR53_MOVE10_EMTC_TF = 0.7450396


def _ur5_three() -> object:
    return load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])


def test_coupling_arcs_take_the_signs_that_speed_the_bottleneck_up() -> None:
    """On a coast plan of UR5-3 move 10, every joint but the elbow gets the first (last) torque sign
    ``σ·sign((M⁻¹)_ib)`` (``−σ·…``) at q0 (qf), σ the elbow's direction; with them the elbow's
    acceleration from rest, ``(M⁻¹(τ − g))_b`` by Pinocchio's CRBA and gravity, is larger than with
    the plan's own signs, and its coast entry (exit) moves by the ratio of the two; t_f and every
    joint's event order are kept."""
    from ocp.near_min_time.planner import coast_seed, coupling_arcs
    from ocp.verification import velocity_limit

    arm = _ur5_three()
    q0, qf = (np.asarray(x, float) for x in UR53_MOVE10)
    vm = velocity_limit(arm)
    plan = coast_seed(arm, q0, qf, vm, 0.76)
    out = coupling_arcs(arm, plan, q0, qf, vm)
    assert out is not None and out.tf == plan.tf
    b, sb = 2, 1.0  # the elbow, moving up
    assert int(np.argmax(np.abs(qf - q0) / vm)) == b
    d = arm.new_data()
    u = np.asarray(arm.effort_limit, float)

    def minv_g(q):
        m = pin.crba(arm.model, d, q)
        m = np.triu(m) + np.triu(m, 1).T
        return np.linalg.inv(m), pin.computeGeneralizedGravity(arm.model, d, q).copy()

    (m0, g0), (m1, g1) = minv_g(q0), minv_g(qf)
    for i in (0, 1):
        assert out.first_sign[i] == sb * np.sign(m0[b, i])
        assert out.last_sign(i) == -sb * np.sign(m1[b, i])
    assert out.first_sign[b] == plan.first_sign[b] and out.last_sign(b) == plan.last_sign(b)
    old0 = abs((m0 @ (plan.first_sign * u - g0))[b])
    new0 = abs((m0 @ (out.first_sign * u - g0))[b])
    assert new0 > 2.0 * old0  # pan and lift pushing away triple the elbow's start (117 -> 354 rad/s²)
    (_k, ta, _e), (_k2, ta2, _e2) = plan.event_list(b)[0], out.event_list(b)[0]
    assert ta2 == pytest.approx(ta * old0 / new0, rel=1e-12)
    old1 = abs((m1 @ (np.array([plan.last_sign(i) for i in range(3)]) * u - g1))[b])
    new1 = abs((m1 @ (np.array([out.last_sign(i) for i in range(3)]) * u - g1))[b])
    tb, tb2 = plan.event_list(b)[-1][2], out.event_list(b)[-1][2]
    assert plan.tf - tb2 == pytest.approx((plan.tf - tb) * min(1.0, old1 / new1), rel=1e-12)
    for i in range(3):
        sw = out.switches[i]
        assert np.all(np.diff(sw) >= 0.0) and sw[0] >= 0.0 and sw[-1] <= out.tf
    # the helping arcs span the elbow's helped acceleration and braking
    assert out.switches[0][0] == pytest.approx(ta2) and out.switches[0][-1] == pytest.approx(tb2)


def test_coupling_arcs_bring_a_velocity_limited_move_to_emtc() -> None:
    """UR5-3 move 10: the bang-bang/cruise structures end 1.91 % above EMTC's verified motion, the
    coast structure 1.37 % (the pan and lift push toward their targets while the elbow accelerates,
    which cuts its acceleration to a third). With the coupling arcs the answer, verified, is within
    0.01 % of EMTC and within 1 % of the velocity bound, so the coast answer stands alone (the ramp stage,
    which finds the same motion, left out)."""
    arm = _ur5_three()
    r = solve_multi(arm, *UR53_MOVE10, ramp=False, kinematic=False)
    _assert_verified(r, arm)
    assert r.peak_velocity_ratio <= 1.0 + 1e-6
    assert r.tf <= UR53_MOVE10_EMTC_TF * (1 + 1e-3)
    assert r.patterns[2] == "+c-" and r.patterns[0].startswith("-+") and r.patterns[1].startswith("-+")
    best = min((s for s in r.structures if s["feasible"]), key=lambda s: s["tf"])
    assert best["how"].startswith("coupling arcs")
    assert all(s["how"].startswith(("coast structure", "coupling arcs")) for s in r.structures)  # stands alone


def test_coast_answer_above_the_velocity_bound_runs_the_bang_bang_stages_too(monkeypatch) -> None:
    """UR5-3 move 10 with ``COAST_ALONE`` at 1e-3 (its coast answer is 0.93 % above the velocity bound):
    the bang-bang stages run as without the coast stage (ZNW seeds; their best is 1.91 % above EMTC),
    and the better answer, the coast structure's with its coupling arcs, is kept."""
    import ocp.near_min_time.planner as planner

    monkeypatch.setattr(planner, "COAST_ALONE", 1e-3)
    arm = _ur5_three()
    r = solve_multi(arm, *UR53_MOVE10)
    _assert_verified(r, arm)
    coast = [s for s in r.structures if s["how"].startswith(("coast structure", "coupling arcs"))]
    bang = [s for s in r.structures if s["feasible"] and s["how"].startswith("ZNW seed")]
    assert coast and bang and min(s["tf"] for s in bang) > 1.01 * UR53_MOVE10_EMTC_TF
    assert r.tf <= UR53_MOVE10_EMTC_TF * (1 + 1e-3)


def test_torque_shaped_move_keeps_the_bang_bang_stages_first() -> None:
    """UR5-3 move 2: ZNW's t_f is 6.2 % above the velocity bound (1.053452 s: the lift's 3.318 rad at
    its limit), beyond ``COAST_EARLY``, so the coast structure is not tried (a feasible bang-bang plan
    exists); the answer is the cruise plan of the bang-bang stages, 1.113661 s (EMTC's verified direct
    motion 1.075612 s: the pan runs the wrong way at its limit first, on singular arcs). (Without the
    ramp stage, which serves this move: :func:`test_ramp_stage_rides_the_helpers_limits_with_mixed_arcs`.)"""
    arm = _ur5_three()
    q0 = [1.4296171063502774, -1.8656576987781426, 0.9186217857197763]
    qf = [-1.297377517589764, 1.4527156893995463, 0.16584488099636685]
    r = solve_multi(arm, q0, qf, ramp=False, kinematic=False)
    _assert_verified(r, arm)
    assert r.znw_tf > 1.04 * 1.053452
    assert not any(s["how"].startswith(("coast structure", "coupling arcs")) for s in r.structures)
    assert r.tf == pytest.approx(1.113661, abs=2e-6)


@settings(max_examples=25, deadline=None)
@given(q0=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3), qf=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
       scale=st.floats(1.05, 1.6))
def test_coupling_arcs_keep_a_plan_on_random_coast_seeds(q0, qf, scale) -> None:
    """For any UR5-3 move and coast seed: ``coupling_arcs`` gives None or a plan with the same t_f, every
    joint's instants ordered within [0, t_f], the bottleneck's events unchanged in kind and its coast
    entered no later (left no earlier) than before, and every other joint's first and last torque
    signs those that speed the bottleneck up (or its own, where it already does, or it holds)."""
    from ocp.near_min_time.planner import coast_seed, coast_times, coupling_arcs
    from ocp.verification import velocity_limit

    arm = _ur5_three()
    q0a, qfa = np.asarray(q0), np.asarray(qf)
    vm = velocity_limit(arm)
    plan = coast_seed(arm, q0a, qfa, vm, scale * float(np.max(coast_times(arm, q0a, qfa, vm))) + 1e-3)
    out = coupling_arcs(arm, plan, q0a, qfa, vm)
    if out is None:
        return
    assert out.tf == plan.tf
    for i in range(3):
        sw = np.asarray(out.switches[i])
        assert np.all(np.diff(sw) >= -1e-15) and (sw.size == 0 or (sw[0] >= 0.0 and sw[-1] <= out.tf))
    b = int(np.argmax(np.abs(qfa - q0a) / vm))
    assert out.events[b] == plan.events[b]
    lb, lo = plan.event_list(b), out.event_list(b)
    assert lo[0][1] <= lb[0][1] + 1e-15 and lo[-1][2] >= lb[-1][2] - 1e-15
    d = arm.new_data()
    m0 = np.linalg.inv(mass_matrix(arm.model, d, q0a))
    m1 = np.linalg.inv(mass_matrix(arm.model, d, qfa))
    sb = np.sign(qfa[b] - q0a[b])
    for i in range(3):
        if i == b or qfa[i] == q0a[i] or "h" in plan.events[i]:
            continue
        assert out.first_sign[i] == (sb * np.sign(m0[b, i]) if m0[b, i] != 0 else plan.first_sign[i])
        assert out.last_sign(i) == (-sb * np.sign(m1[b, i]) if m1[b, i] != 0 else plan.last_sign(i))


def test_torque_only_move_without_a_bang_bang_plan_gets_the_coast_structure() -> None:
    """UR5-6 torque bounds only, ``reports/ur5`` move random_3: none of the bang-bang seeds (8 of the 64
    first-sign combinations) meets the terminal conditions; the coast structure, the last resort there
    too, gives a verified plan (0.283438 s; EMTC's multi-start 0.239523 s after 337 s)."""
    arm = load_arm("ur5")
    q0 = [-1.046, 1.048, 0.358, 0.892, -0.221, -0.673]
    qf = [0.703, 0.388, 0.669, -0.717, -0.878, 0.633]
    r0 = solve_multi(arm, q0, qf, velocity_limits=False, coast=False, pmp_check=False)
    assert not r0.found and r0.status == MultiStatus.INFEASIBLE
    r = solve_multi(arm, q0, qf, velocity_limits=False, pmp_check=False)
    _assert_verified(r, arm)
    assert all("s" in p for p in r.patterns)  # every joint coasts
    assert 0.239523 < r.tf < 0.29


# -- position holds (a joint at rest at its position limit) -------------------------------------------

#: rp_set1, move 12 of ``benchmarks/near_min_time.py --arms rp`` (seed 0): the prismatic joint (limits
#: -0.54 .. 0.9 m) passes its lower limit on the bang-bang structures; EMTC's direct value (mesh-limited,
#: not verified) and TOPP-RA's straight path, s.
RP_HOLD_MOVE = ([-1.6639386256704607, 0.6590075726208928], [1.1483932299547335, -0.19530800209014892])
RP_HOLD_EMTC_DIRECT = 2.3523935948410504
RP_HOLD_TOPPRA = 3.0525959454986187


def test_position_hold_is_inserted_at_the_extreme_position_between_the_joints_events() -> None:
    """The position-hold rule puts a rest (``"r"``: locked at zero speed, sign kept) centred on the instant where the joint
    passes its limit furthest, within its neighbouring events, on that joint only; none on a plan within
    its limits."""
    from ocp.near_min_time.planner import HOLD_WIDTH, _position_holds

    arm = load_arm("rp_set1")
    q0, qf = (np.array(x) for x in RP_HOLD_MOVE)
    tf = 2.3576526694032207
    sh = Shooter.for_model(arm.model, tf / 30)
    prob = StructureProblem(sh, q0, qf, np.asarray(arm.effort_limit, float), np.full(2, np.inf),
                            np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), tf, None)
    # a bang-bang structure a seed converges to (+-, -+-; at the terminal equations): the prismatic joint
    # overshoots its target and passes -0.54 m by 2.2 cm
    plan = BangBangPlan(np.array([1.0, -1.0]), [np.array([1.175259030287702, 2.354085364986384]),
                                                np.array([0.9994160029681778, 1.905858043613813])], tf)
    r = prob.rollout(plan)
    k = int(np.argmin(r.x[:, 1]))
    assert r.x[k, 1] < arm.q_lower[1]
    held, joints = _position_holds(prob, plan)
    assert joints == [1] and held.events == ["ss", "srs"] and held.first_sign.tolist() == [1.0, -1.0]
    a, b = held.switches[1][1:3]
    assert a == pytest.approx(r.t[k] - HOLD_WIDTH * tf / 2) and b == pytest.approx(r.t[k] + HOLD_WIDTH * tf / 2)
    assert np.all(np.diff(held.switches[1]) > 0)
    inside = BangBangPlan(np.array([1.0, -1.0]), [np.arange(0.01, 0.2, 0.02)] * 2, 0.2)  # (a dither, 0.2 s)
    x = prob.rollout(inside).x
    assert np.all((x[:, :2] > arm.q_lower) & (x[:, :2] < arm.q_upper))
    assert _position_holds(prob, inside) is None


def test_position_hold_reaches_emtc_where_bang_bang_passes_the_limit() -> None:
    """On the move where every bang-bang structure passes the prismatic joint's lower limit, the planner
    holds the joint at rest at that limit while the revolute joint turns: verified, at the mesh-limited
    EMTC value (not above it by more than its mesh error) and 23 % below the straight path, where the
    coast structure took 3.000 s."""
    arm = load_arm("rp_set1")
    r = solve_multi(arm, *RP_HOLD_MOVE)
    assert r.found and r.status == MultiStatus.SOLVED, r.message
    assert r.events[1] == "srs" and r.patterns[1] == "-+s+-"
    assert r.tf <= RP_HOLD_EMTC_DIRECT * (1 + 1e-5) and r.tf < 0.78 * RP_HOLD_TOPPRA
    plan = r.plan()
    m = simulate_plan(arm, plan, np.asarray(r.q0, float))
    assert np.max(np.abs(m.end_state - np.concatenate([r.qf, np.zeros(2)]))) < 1e-6
    # during the hold the prismatic joint sits at its lower limit, at rest, within the limit
    a, b = plan.switches[1][1:3]
    for p, dense in m.dense.items():
        if m.bounds[p] >= a - 1e-12 and m.bounds[p + 1] <= b + 1e-12:
            x = np.asarray(dense(np.linspace(m.bounds[p], m.bounds[p + 1], 7)))
            assert np.all(x[1] >= arm.q_lower[1] - 1e-9) and np.all(x[1] <= arm.q_lower[1] + 1e-3)
            assert np.all(np.abs(x[3]) < 1e-3)
    assert cruise_torque_ratio(arm, plan, m) <= 1.0 + 1e-6


def test_position_hold_on_a_six_joint_arm_where_a_wrist_swings_past_its_limit() -> None:
    """UR5-6 torque only, random_1 of reports/ur5: the bang-bang structures swing wrist 3 past its
    -2π..2π limit (by up to 0.87 rad at 29x its URDF speed); with a rest there the planner's answer is
    20 % below the ZNW motion it returned before (0.321973 s), verified, and 4 % above EMTC's verified
    motion (0.245665 s)."""
    arm = load_arm("ur5")
    r = solve_multi(arm, [-0.598, 1.072, -0.746, -0.770, -0.360, -0.647], [0.409, -0.924, 0.951, 0.860, -1.193, 0.100],
                    velocity_limits=False)
    assert r.found and r.status == MultiStatus.SOLVED, r.message
    assert "r" in r.events[5] and r.tf < 0.8 * 0.321973 and r.tf > 0.245665
    m = simulate_plan(arm, r.plan(), np.asarray(r.q0, float))
    assert np.max(np.abs(m.end_state - np.concatenate([r.qf, np.zeros(6)]))) < 1e-6
    assert cruise_torque_ratio(arm, r.plan(), m) <= 1.0 + 1e-6


def test_cli_names_the_rest_arc() -> None:
    """The planner's summary explains the ``s`` letter of a rest (the RP move held at its limit)."""
    from znw_app.formatting import format_multi

    r = solve_multi(load_arm("rp_set1"), *RP_HOLD_MOVE)
    text = format_multi(r)
    assert "or rest (locked at rest, at a position limit)" in text and "r [m]" in text and "-+s+-" in text


def test_restoration_of_runaway_shots_neither_warns_nor_moves() -> None:
    """Levenberg–Marquardt on terminal equations whose residuals and Jacobian pass the floating-point
    range's square root (shots that ran away: ``J Jᵀ`` overflows) returns its start unchanged and
    finite, without a RuntimeWarning (the library stays silent); on a linear system it still restores."""
    import warnings  # noqa: PLC0415

    from ocp.near_min_time.nlp import _feasibility  # noqa: PLC0415

    plan = BangBangPlan(np.array([1.0, -1.0]), [np.array([0.3]), np.array([0.2, 0.6])], 1.0)
    z0 = plan.to_vector()
    target = np.array([0.35, 0.25, 0.55, 1.0])

    class Ev:
        def __init__(self, scale: float) -> None:
            self.scale = scale

        def values(self, z):
            return self.scale * (z[:3] - target[:3]), np.zeros(0)

        def jac(self, z):
            return self.scale * np.eye(3, 4), np.zeros((0, 4))

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        z = _feasibility(Ev(1e200), z0.copy(), plan, 1e-9, iterations=10)
        assert np.array_equal(z, z0)
        z = _feasibility(Ev(1.0), z0.copy(), plan, 1e-12, iterations=10)
    assert np.max(np.abs(z[:3] - target[:3])) < 1e-9 and z[3] == z0[3]
