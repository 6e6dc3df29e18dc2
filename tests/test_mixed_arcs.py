"""Mixed arcs and the planner's ramp stage: the mixed solve against Pinocchio, glued arcs, and the
UR5-3 moves the ramp stage brings to EMTC."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from ocp import solve_multi
from ocp.near_min_time import BangBangPlan, MultiStatus
from ocp.near_min_time.mixed_step import _mixed_accel_function, mixed_dynamics, mixed_step
from ocp.near_min_time.nlp import StructureProblem
from ocp.near_min_time.planner import cruise_torque_ratio, simulate_plan
from ocp.near_min_time.ramps import RampError, ramp_plan, ramp_stage, ramps
from ocp.near_min_time.shooting import Shooter
from ocp.verification import velocity_limit
from znw_pin import load_arm
from znw_pin.compiled import compiled_dynamics
from znw_pin.mass_matrix import mass_matrix

#: UR5-3 move 2 of ``benchmarks/near_min_time.py --arms ur5-3 --n 20`` (seed 0): EMTC's verified mesh
#: value 1.075612 s; the planner without the ramp stage 1.113661 s (+3.54 %).
MOVE2 = ([1.4296171063502774, -1.8656576987781426, 0.9186217857197763],
         [-1.297377517589764, 1.4527156893995463, 0.16584488099636685])
MOVE2_EMTC_TF = 1.0756117


def _ur5_three():
    return load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])


def _problem(arm, q0, qf, tf: float = 1.0) -> StructureProblem:
    return StructureProblem(Shooter.for_model(arm.model, tf / 30), np.asarray(q0, float), np.asarray(qf, float),
                            np.asarray(arm.effort_limit, float), velocity_limit(arm), np.asarray(arm.q_lower, float),
                            np.asarray(arm.q_upper, float), tf)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), j=st.integers(0, 5), b=st.integers(0, 5))
def test_mixed_solve_holds_the_partner_at_its_target_and_agrees_with_the_casadi_function(seed, j, b) -> None:
    """UR5-6, random state and torques: with joint b locked and joint j mixed with partner b, Pinocchio's
    solve (CRBA, nle) gives q̈_b = 0, b's torque at its target, every driven joint its own torque, and the
    equations of motion M q̈ + h = τ; the planner's CasADi function (RNEA-built M) agrees to 1e-9."""
    assume(j != b)
    arm = load_arm("ur5")
    n = arm.n
    rng = np.random.default_rng(seed)
    q, v = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    tau = rng.uniform(-1, 1, n) * arm.effort_limit
    w = np.ones(n)
    w[b] = 0.0
    locked = [k for k in range(n) if k not in (j, b) and rng.random() < 0.3]
    w[locked] = 0.0
    mix = np.zeros(n)
    mix[j] = b + 1
    data = arm.new_data()
    accel, torque = mixed_dynamics(arm.model, w, mix)
    a, t = accel(q, v, tau), torque(q, v, tau)
    assert a[b] == 0.0 and np.all(a[locked] == 0.0)
    assert t[b] == pytest.approx(tau[b], rel=1e-9, abs=1e-9)
    driven = [k for k in range(n) if w[k] > 0.5 and k != j]
    assert np.allclose(t[driven], tau[driven], rtol=1e-9, atol=1e-9)
    M = mass_matrix(arm.model, data, q)
    import pinocchio as pin  # noqa: PLC0415

    assert np.allclose(M @ a + pin.nonLinearEffects(arm.model, data, q, v), t, rtol=1e-10, atol=1e-9)
    ms = mixed_step(compiled_dynamics(arm.model), arm.model)
    P = ms.parameters(tau, w, mix)[0][2 * n:2 * n + n * n]
    a2, t2 = _mixed_accel_function(arm.model)(q, v, tau, w, P, np.zeros(n))
    assert np.allclose(np.asarray(a2).ravel(), a, rtol=1e-9, atol=1e-9)
    assert np.allclose(np.asarray(t2).ravel(), t, rtol=1e-9, atol=1e-8)


def test_mixed_step_without_mixed_joints_is_the_engine_step() -> None:
    """With no mixed joint the mixed step integrates the engine's masked dynamics (UR5-3, a locked joint):
    the same state and torque to 1e-12."""
    arm = _ur5_three()
    eng = compiled_dynamics(arm.model)
    ms = mixed_step(eng, arm.model)
    x = np.array([0.3, -0.7, 1.1, 0.5, -1.0, 2.0])
    tau, w = np.array([50.0, -80.0, 20.0]), np.array([1.0, 0.0, 1.0])
    r_eng = eng.step(x, 0.01, np.concatenate([tau, w]))
    r_mix = ms.step(x, 0.01, ms.parameters(tau, w, np.zeros(3))[0])
    assert np.allclose(np.ravel(r_eng[0]), np.ravel(r_mix[0]), rtol=0, atol=1e-12)
    assert np.allclose(np.ravel(r_eng[2]), np.ravel(r_mix[2]), rtol=1e-12, atol=1e-10)


def test_glued_arcs_share_their_start_with_the_previous_end() -> None:
    """A glued arc (upper case) has one instant of its own; its start is the previous event's end. The
    plan round-trips through its vector, and malformed events or partners raise."""
    plan = BangBangPlan(np.array([1.0, -1.0]), [[0.2, 0.9], [0.1, 0.3, 0.5, 0.7, 0.8, 0.95]], 1.0,
                        events=["c", "kXMXC"], partners=[[], [(0, 1.0), (0, -1.0)]])
    assert plan.event_list(1) == [("k", 0.1, 0.3), ("x", 0.3, 0.5), ("m", 0.5, 0.7), ("x", 0.7, 0.8),
                                  ("c", 0.8, 0.95)]
    assert plan.patterns() == ["+c-", "-cxsxc+"]
    assert plan.mixed_arcs() == [(1, 0.3, 0.5, 0, 1.0), (1, 0.7, 0.8, 0, -1.0)]
    assert [e[1] for e in plan.entry_arcs()] == [0, 2, 6]  # the glued C enters at the glued X's end instant
    back = plan.with_vector(plan.to_vector())
    assert back.events == plan.events and back.partners == plan.partners
    assert plan.cleaned(0.05).events == plan.events  # a joint with mixed arcs is kept as it is
    # where the partner is not locked, the mixed arc does nothing
    bounds, tau, w, mix = plan.phases_mixed(np.array([10.0, 5.0]))
    mids = 0.5 * (bounds[:-1] + bounds[1:])
    assert np.all(mix[(mids > 0.3) & (mids < 0.5), 1] == 1) and np.all(mix[(mids > 0.3) & (mids < 0.5), 0] == 0)
    assert np.all(tau[(mids > 0.3) & (mids < 0.5), 0] == 10.0)
    assert np.all(tau[(mids > 0.7) & (mids < 0.8), 0] == -10.0)
    late = BangBangPlan(np.array([1.0, -1.0]), [[0.2, 0.4], [0.1, 0.3, 0.5, 0.7, 0.8, 0.95]], 1.0,
                        events=["c", "kXMXC"], partners=[[], [(0, 1.0), (0, -1.0)]])
    _b, _t, _w, mix2 = late.phases_mixed(np.array([10.0, 5.0]))
    mids2 = 0.5 * (_b[:-1] + _b[1:])
    assert np.all(mix2[mids2 > 0.4, 1] == 0)  # joint 0 no longer locked after 0.4 s
    with pytest.raises(ValueError):
        BangBangPlan(np.array([1.0]), [[0.3]], 1.0, events=["C"])  # glued to nothing
    with pytest.raises(ValueError):
        BangBangPlan(np.array([1.0, 1.0]), [[0.2, 0.9], [0.3, 0.5]], 1.0, events=["c", "x"])  # no partner
    with pytest.raises(ValueError):
        BangBangPlan(np.array([1.0, 1.0]), [[0.2, 0.9], [0.3, 0.5]], 1.0, events=["c", "x"], partners=[[], [(1, 1.0)]])


@settings(max_examples=10, deadline=None)
@given(q0=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3), qf=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3))
def test_ramp_estimate_is_never_below_the_velocity_bound(q0, qf) -> None:
    """The ramp estimate t_a + T_c + t_d: the bottleneck starts and ends at rest and never exceeds its
    limit, so it covers |Δq_b| no faster than at v_max,b all the way (when the stage applies)."""
    arm = _ur5_three()
    prob = _problem(arm, q0, qf)
    try:
        rp = ramps(prob, arm.model)
    except RampError:
        assume(False)  # the stage does not apply (hypothesis draws another move)
    vmax = velocity_limit(arm)
    assert rp.tf >= abs(prob.qf[rp.b] - prob.q0[rp.b]) / vmax[rp.b]
    assert rp.ta > 0 and rp.td > 0 and rp.tc > 0
    assert abs(rp.xa[arm.n + rp.b]) == pytest.approx(vmax[rp.b]) and abs(rp.xd[arm.n + rp.b]) == pytest.approx(vmax[rp.b])


def test_ramp_stage_rides_the_helpers_limits_with_mixed_arcs() -> None:
    """UR5-3 move 2: the ramp stage's plan gives the elbow mixed arcs with the lift (the most coupled helper)
    and, restored, it is within 0.01 % of EMTC's verified mesh value (3.5 % faster than the planner
    without it). The planner's answer is that plan: verified by the independent re-simulation (at rest at
    the target, torques and speeds within their bounds), the lift's torque at its bound on the mixed arcs,
    its Pontryagin check stated as not run, and its JSON carries the partners. (The kinematic motion, 0.15 % above
    EMTC there, is slower; without it and the ramp stage the answer is 3 % slower.)"""
    arm = _ur5_three()
    q0, qf = MOVE2
    prob = _problem(arm, q0, qf)
    plan = ramp_plan(prob, arm.model)
    assert plan.has_mixed and all(b == 1 for _i, _a, _b, b, _s in plan.mixed_arcs())
    out = ramp_stage(prob, arm.model)
    assert out is not None and out.feasible
    assert abs(out.plan.tf / MOVE2_EMTC_TF - 1.0) < 1e-4
    r = solve_multi(arm, q0, qf)
    assert r.found and r.status == MultiStatus.SOLVED, r.message
    assert r.tf <= MOVE2_EMTC_TF * (1 + 1e-4)
    te = r.terminal_error
    assert te.position <= 1e-6 and te.velocity <= 1e-6 and r.peak_velocity_ratio <= 1.0 + 1e-6
    assert r.peak_torque_ratio <= 1.0 + 1e-6
    assert r.pmp is not None and r.pmp["passed"] is None and "mixed arcs" in r.pmp["message"]
    assert any("x" in p for p in r.patterns)
    back = r.plan()
    assert back.patterns() == r.patterns and back.partners == [[(int(b), s) for b, s in pj] or [] for pj in r.partners]
    m = simulate_plan(arm, back, np.asarray(q0, float))
    assert np.max(np.abs(m.end_state - np.concatenate([qf, np.zeros(3)]))) < 1e-6
    assert cruise_torque_ratio(arm, back, m) == pytest.approx(1.0, abs=1e-6)  # the lift on its bound
    d = json.loads(json.dumps(r.to_dict()))
    assert d["multi"]["partners"] == r.partners and any(d["multi"]["partners"])
    slow = solve_multi(arm, q0, qf, ramp=False, pmp_check=False, kinematic=False)
    assert slow.tf > 1.03 * r.tf


def test_cli_names_the_mixed_arcs_and_rejects_a_plot(capsys: pytest.CaptureFixture[str]) -> None:
    """``znw solve --method multi`` on UR5-3 move 2 names the mixed arcs and their partner; ``--plot`` with
    ``--method multi`` is refused with one line that names the flag (exit 2, nothing on stdout)."""
    from znw_app.cli import main  # noqa: PLC0415

    args = ["solve", "ur5", "--joints", "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
            "--q0", *map(str, MOVE2[0]), "--qf", *map(str, MOVE2[1]), "--method", "multi"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "pattern -cxsxc+" in out and "x mixed arc" in out and "elbow_joint with shoulder_lift_joint" in out
    assert main(args + ["--plot", "m.png"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "--plot" in cap.err and len(cap.err.strip().splitlines()) == 1


def test_mixed_rollout_without_a_compiler_is_the_compiled_one() -> None:
    """UR5-3 move 2's ramp plan shot on the CasADi VM engine (the Python phase loop, the mixed step in the
    VM) ends where the compiled driver's rollout ends, to 1e-10, with the same torques on its mixed arcs."""
    arm = _ur5_three()
    prob = _problem(arm, *MOVE2)
    plan = ramp_plan(prob, arm.model)
    vm = Shooter(compiled_dynamics(arm.model, compile=False), prob.shooter.h, arm.model)
    assert vm.backend == "python" and vm.mixed.backend == "vm" and prob.shooter.backend == "c"
    prob_vm = StructureProblem(vm, prob.q0, prob.qf, prob.u_max, prob.v_max, prob.q_lower, prob.q_upper, prob.t_scale)
    r_c, r_vm = prob.rollout(plan), prob_vm.rollout(plan)
    assert r_c.ok and r_vm.ok
    assert np.allclose(r_c.x, r_vm.x, rtol=0, atol=1e-10)
    assert np.allclose(prob.cruise_torque(r_c, plan), prob_vm.cruise_torque(r_vm, plan), rtol=0, atol=1e-10)


@pytest.mark.parametrize("budget", [None, 50])
def test_compiled_transfer_is_the_python_loop_to_the_bit(monkeypatch: pytest.MonkeyPatch, budget) -> None:
    """The transfer's simulations in one C call (``nmt_transfer``) and in the Python loop give UR5-3 move 2's
    ramp plans (bang and mixed transitions) with the same instants to the bit; with a step budget too small
    for the transfer both stop on it, with the same message."""
    import ocp.near_min_time.ramps as ramps_mod  # noqa: PLC0415

    arm = _ur5_three()
    prob = _problem(arm, *MOVE2)
    assert prob.shooter.has_transfer
    if budget is not None:
        monkeypatch.setattr(ramps_mod, "TRANSFER_STEPS", budget)

    def plans():
        try:
            return [(p.to_vector().tobytes(), p.events, p.partners) for p in ramps_mod.ramp_plans(prob, arm.model)]
        except RampError as exc:
            return str(exc)

    fast = plans()
    monkeypatch.setattr(Shooter, "has_transfer", property(lambda self: False))
    slow = plans()
    assert fast == slow
    if budget is None:
        assert len(fast) == 2 and any(p[2] for p in fast)  # the plan with mixed arcs, and the bang plan
    else:
        assert isinstance(fast, str) and "within 50 simulation steps" in fast


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.integers(1, 6))
def test_secant_levenberg_marquardt_finds_roots_in_its_box_and_stays_in_it(seed, m) -> None:
    """The restorations' Levenberg–Marquardt with Broyden's updates (as the ramp stage's transfer calls it: a
    forward-difference Jacobian, the trial points clipped into a box): on ``A x + 0.1 sin(x) = b`` (A
    diagonally dominant) with a root inside the box it returns that root to 1e-10 within its step budget,
    counting the finite differences; with the root outside the box no evaluation leaves the box, and the
    answer's residual stays above 1e-6 (it reports the miss, it does not claim a root)."""
    from ocp.near_min_time.secant import secant_lm  # noqa: PLC0415

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(m, m)) * 0.3 + np.diag(rng.uniform(1.0, 3.0, m) * rng.choice([-1.0, 1.0], m))
    bound = rng.uniform(1.0, 3.0, m)
    root = rng.uniform(-0.8, 0.8, m) * bound
    b = a @ root + 0.1 * np.sin(root)
    calls = []

    def fun(x):
        calls.append(x.copy())
        assert np.all(np.abs(x) <= bound)
        return a @ x + 0.1 * np.sin(x) - b

    def solve(f, iterations=25):
        def jac(x):
            f0 = f(x)
            d = np.where(x + 1e-7 > bound, -1e-7, 1e-7)
            return np.column_stack([(f(x + d[j] * np.eye(m)[j]) - f0) / d[j] for j in range(m)])
        x = secant_lm(f, jac, np.zeros(m), 1e-11, iterations, project=lambda x: np.clip(x, -bound, bound))
        return x, f(x)

    x, f = solve(fun)
    assume(np.linalg.cond(a + 0.1 * np.diag(np.cos(root))) < 50)
    assert np.max(np.abs(x - root)) < 1e-10 and np.max(np.abs(f)) < 1e-10
    assert len(calls) <= 2 + 25 * (m + 2)
    out = root.copy()
    out[0] = 1.5 * bound[0] * np.sign(root[0] or 1.0)  # the root's first coordinate outside the box
    b2 = a @ out + 0.1 * np.sin(out)
    x2, f2 = solve(lambda x: fun(x) + b - b2)
    assert np.all(np.abs(x2) <= bound) and np.all(np.isfinite(f2))
    assert np.max(np.abs(f2)) > 1e-6
