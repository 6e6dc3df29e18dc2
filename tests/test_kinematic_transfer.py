"""Acceleration arcs and the kinematic transfer of the ramp stage: closed forms, the mixed solve with prescribed
accelerations against Pinocchio, a fully kinematic plan on the rollouts and the re-simulation, and the moves the
transfer brings to EMTC."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ocp import solve_multi
from ocp.emtc import velocity_limit
from ocp.near_min_time.kinematic import kinematic_answer, kinematic_plan, kinematic_transfer, piece_maps
from ocp.near_min_time.mixed_step import _mixed_accel_function, mixed_dynamics
from ocp.near_min_time.nlp import StructureProblem
from ocp.near_min_time.plan import BangBangPlan
from ocp.near_min_time.planner import cruise_torque_ratio, simulate_plan, verify_plan
from ocp.near_min_time.ramps import Ramps, ramps
from ocp.near_min_time.shooting import Shooter
from znw_pin import load_arm

_UR5 = load_arm("ur5")

#: UR5-6 move 9 of ``benchmarks/near_min_time.py --arms ur5-6 --n 10`` (seed 0) and EMTC's verified t_f there
#: (``direct_verified``, s); the planner without the kinematic transfer: 0.943738 s (+0.75 %).
UR5_MOVE9 = ([-1.8379571552462615, 0.9280247826262431, 0.45749298779598657, -1.8865385395459158, 0.8768790913069613,
              -1.936033081905712],
             [1.0318040094257124, 0.05103489304831221, 1.7164168831880247, -1.735670013103701, 1.365269118449533,
              -1.7332399649315944], 0.9366893746740651)
#: Panda-7 move 2 of ``--arms panda --n 8`` (seed 0), EMTC's verified t_f; the planner without it: 0.710523 s (+2.47 %).
PANDA_MOVE2 = ([0.7421679379227788, 0.530459224409813, 0.7537869222837603, -1.249303867435534, -1.4596139799103551,
                1.4381027263415598, 0.10141728990290355],
               [-0.7590324977641774, -0.04993885890264438, 1.557951337396001, -0.1971092055012469, -0.5688192131637191,
                1.1355614334972925, -0.7125224356962314], 0.6933709969735986)


def _problem(arm, q0, qf, tf: float = 0.9) -> StructureProblem:
    vm = velocity_limit(arm)
    return StructureProblem(Shooter.for_model(arm.model, tf / 30), np.asarray(q0, float), np.asarray(qf, float),
                            np.asarray(arm.effort_limit, float), vm, np.asarray(arm.q_lower, float),
                            np.asarray(arm.q_upper, float), tf, np.isfinite(vm))


@settings(max_examples=50, deadline=None)
@given(T=st.floats(0.1, 3.0), K=st.integers(1, 8), seed=st.integers(0, 10_000))
def test_piece_maps_are_the_motion_of_piecewise_constant_accelerations(T, K, seed) -> None:
    """With accelerations ``a_p`` on K equal pieces, ``C^v a`` is the speed gained and ``C^q a`` the displacement
    beyond ``v(0) t``: against the exact integral on a grid through every boundary (speeds piecewise linear, so the
    trapezoid rule is exact there), and ``C^a a`` the piece's own acceleration; all-equal accelerations give
    ``a t`` and ``a t²/2``."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-5.0, 5.0, K)
    t = np.linspace(0.0, T, 40 * K + 1)
    Cq, Cv, Ca = piece_maps(T, K, t)
    p = np.minimum((t / (T / K)).astype(int), K - 1)
    acc = a[p]
    v = np.concatenate([[0.0], np.cumsum(np.diff(t) * a[np.minimum((t[:-1] / (T / K) + 1e-9).astype(int), K - 1)])])
    q = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    np.testing.assert_allclose(Cv @ a, v, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(Cq @ a, q, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(Ca @ a, acc)
    c = np.full(K, 1.7)
    np.testing.assert_allclose(Cv @ c, 1.7 * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Cq @ c, 0.85 * t ** 2, rtol=1e-12, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_prescribed_accelerations_in_the_mixed_solve_agree_with_pinocchio(seed) -> None:
    """UR5-6, random state, torques and locked joints with random prescribed accelerations: the locked joints
    accelerate as prescribed, the driven ones apply their own torques, and every torque is Pinocchio's RNEA of
    the accelerations (the equations of motion); the planner's CasADi function agrees to 1e-9; zero prescribed
    accelerations give the plain locked solve to the bit."""
    arm = _UR5
    n = arm.n
    rng = np.random.default_rng(seed)
    q, v = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    tau = rng.uniform(-0.8, 0.8, n) * arm.effort_limit
    w = (rng.random(n) < 0.5).astype(float)
    c = np.where(w < 0.5, rng.uniform(-5, 5, n), 0.0)
    accel, torque = mixed_dynamics(arm.model, w, None, c)
    a, t = accel(q, v, tau), torque(q, v, tau)
    locked, driven = w < 0.5, w > 0.5
    np.testing.assert_array_equal(a[locked], c[locked])
    np.testing.assert_allclose(t[driven], tau[driven], rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(pin.rnea(arm.model, arm.model.createData(), q, v, a), t, rtol=1e-9, atol=1e-8)
    a2, t2 = _mixed_accel_function(arm.model)(q, v, tau, w, np.zeros(n * n), c)
    np.testing.assert_allclose(np.asarray(a2).ravel(), a, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.asarray(t2).ravel(), t, rtol=1e-9, atol=1e-8)
    plain, zero = mixed_dynamics(arm.model, w)[0], mixed_dynamics(arm.model, w, None, np.zeros(n))[0]
    assert np.array_equal(plain(q, v, tau), zero(q, v, tau))


def test_a_fully_kinematic_plan_moves_in_closed_form_on_the_rollouts_and_the_resimulation() -> None:
    """UR5-3, every joint on two glued acceleration arcs (accelerate at α₁A, then at α₂A, each for T/2): the
    planner's rollout and the independent re-simulation both end at the closed-form state, and the torque the
    re-simulation reports on the arcs is Pinocchio's RNEA along the closed-form motion."""
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    n, T = 3, 0.6
    A = np.array([2.0, 1.0, 3.0])
    levels = np.array([[0.5, -0.3], [0.2, 0.4], [-0.6, 0.1]])
    q0 = np.array([0.2, -1.2, 0.8])
    inst = [[0.0, 0.25 * T * (1 + l1), 0.5 * T, 0.5 * T + 0.25 * T * (1 + l2), T] for l1, l2 in levels]
    plan = BangBangPlan(np.ones(n), inst, T, events=["aA"] * n, accel_scale=A)
    assert plan.patterns() == ["aa"] * n and plan.has_accel and plan.has_cruise
    acc = levels * A[:, None]
    h = 0.5 * T
    v_end = acc[:, 0] * h + acc[:, 1] * h
    q_end = q0 + 0.5 * acc[:, 0] * h ** 2 + acc[:, 0] * h * h + 0.5 * acc[:, 1] * h ** 2
    prob = _problem(arm, q0, q_end, T)
    r = prob.rollout(plan)
    np.testing.assert_allclose(r.end_state, np.concatenate([q_end, v_end]), rtol=0, atol=1e-12)
    motion = simulate_plan(arm, plan, q0)
    np.testing.assert_allclose(motion.end_state, np.concatenate([q_end, v_end]), rtol=0, atol=1e-9)
    data = arm.model.createData()
    ts = np.linspace(0.0, T, 201)
    peak = 0.0
    for t in ts:
        first = t <= h
        a = acc[:, 0] if first else acc[:, 1]
        vq = acc[:, 0] * min(t, h) + (acc[:, 1] * (t - h) if not first else 0.0)
        qq = q0 + 0.5 * acc[:, 0] * min(t, h) ** 2 + (acc[:, 0] * h * (t - h) + 0.5 * acc[:, 1] * (t - h) ** 2
                                                      if not first else 0.0)
        peak = max(peak, float(np.max(np.abs(pin.rnea(arm.model, data, qq, vq, a)) / arm.effort_limit)))
    assert cruise_torque_ratio(arm, plan, motion, samples=101) == pytest.approx(peak, rel=2e-3)


def test_acceleration_arcs_need_their_scale_and_a_transfer_needs_time() -> None:
    """A plan with acceleration arcs and no ``accel_scale`` (or a wrong one) is refused, naming the field; so is
    a transfer between ramps that leave it no time."""
    with pytest.raises(ValueError, match="accel_scale"):
        BangBangPlan(np.ones(1), [[0.0, 0.2, 0.5]], 0.5, events=["a"])
    with pytest.raises(ValueError, match="accel_scale"):
        BangBangPlan(np.ones(1), [[0.0, 0.2, 0.5]], 0.5, events=["a"], accel_scale=[1.0, 2.0])
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    prob = _problem(arm, [0.2, -1.2, 0.8], [0.0, 0.0, 0.0])
    x = np.zeros(6)
    rp = Ramps(0, 1.0, 0.1, x, [[(1.0, 0.0, 0.1)]] * 3, 0.1, x, [[(-1.0, 0.1, 0.2)]] * 3, 0.0)
    with pytest.raises(ValueError, match="T_c"):
        kinematic_transfer(prob, arm.model, rp)


@pytest.fixture(scope="module")
def move9():
    q0, qf, _emtc = UR5_MOVE9
    prob = _problem(_UR5, q0, qf)
    return prob, ramps(prob, _UR5.model)


def test_the_kinematic_transfer_fits_and_its_plan_follows_it(move9) -> None:
    """UR5-6 move 9's ramps (every helper helping): the transfer meets the down-ramp's start state exactly
    (linear equations) within every bound on its check; its plan, on the planner's rollouts, is at that state
    at the transfer's end to the ramps' own accuracy (their limit crossings are cut within a step), and the
    restoration makes it a feasible plan within 1e-9 of the terminal equations, near the ramp estimate."""
    prob, rp = move9
    kt = kinematic_transfer(prob, _UR5.model, rp)
    assert kt.fits and kt.miss < 1e-12
    assert np.max(kt.torque_ratio) <= 1.0 and kt.position_excess == 0.0
    assert np.all(kt.acc[rp.b] == 0.0)
    plan = kinematic_plan(prob, rp, kt)
    assert plan.has_accel and plan.accel_scale is not None
    r = prob.rollout(plan)
    k = r.step_at(rp.ta + rp.tc)
    np.testing.assert_allclose(r.x[k], rp.xd, rtol=0, atol=1e-3)
    out = kinematic_answer(prob, _UR5.model, rp)
    assert out is not None and out.feasible and out.residual <= 1e-9
    assert out.plan.tf == pytest.approx(rp.tf, rel=1e-3)


def _verified_within_one_percent(arm, q0, qf, emtc: float):
    # (the kinematic motion off: it answers these moves on its own, tests/test_kinematic_motion.py)
    res = solve_multi(arm, q0, qf, kinematic=False)
    assert res.found and str(res.status) == "solved"
    assert any("a" in p for p in res.patterns) and res.accel_scale is not None
    assert res.tf <= 1.01 * emtc
    plan = res.plan()
    motion = simulate_plan(arm, plan, np.asarray(q0, float))
    te, peak_v, _excess, _pos, msg = verify_plan(arm, plan, np.asarray(q0, float), np.asarray(qf, float),
                                                 velocity_limit(arm), motion)
    assert msg == "" and te.position <= 1e-6 and te.velocity <= 1e-6 and peak_v <= 1.0 + 1e-6
    assert cruise_torque_ratio(arm, plan, motion) <= 1.0 + 1e-6
    assert res.pmp is not None and res.pmp["passed"] is None and "acceleration arcs" in res.pmp["message"]
    assert res.to_dict()["multi"]["accel_scale"] == res.accel_scale
    from znw_app.formatting import format_multi

    assert "a acceleration arc (locked to a prescribed constant acceleration)" in format_multi(res)
    return res


def test_the_kinematic_transfer_brings_ur5_6_move_9_within_one_percent_of_emtc() -> None:
    """UR5-6 move 9 (+0.75 % without it): the answer has acceleration arcs, is within 1 % of EMTC's verified
    t_f, and its independent re-simulation ends at rest at qf within every torque bound and velocity limit."""
    q0, qf, emtc = UR5_MOVE9
    _verified_within_one_percent(_UR5, q0, qf, emtc)


@pytest.mark.slow
def test_the_kinematic_transfer_brings_panda_move_2_within_one_percent_of_emtc() -> None:
    """Panda-7 move 2 (+2.47 % without it; the level transfers fit nowhere there): the same, on the Panda."""
    q0, qf, emtc = PANDA_MOVE2
    _verified_within_one_percent(load_arm("panda"), q0, qf, emtc)


#: SO-101 move 0 of ``benchmarks/near_min_time.py --arms so101 --n 2`` (seed 0).
SO101_MOVE0 = ([0.5258945300419344, -0.8035963097330084, -1.551509489095662, -1.6032523772711342, 1.2530809568010897],
               [1.5848658451848134, 0.372229237039464, 0.7756983761259146, 0.14466570669831813, 1.740289695151073])
#: EMTC's verified t_f there (s; the README's survey of the other arms).
SO101_MOVE0_EMTC = 0.234305


def test_the_level_transfers_still_run_where_the_kinematic_answer_is_far_above_the_ramp_estimate() -> None:
    """SO-101 move 0: the kinematic stage's only feasible answer (0.243947 s) comes from ramps 5 % slower than
    the fastest set's, so the level transfers run too; their answer (level arcs, 0.235301 s, 0.43 % above EMTC's
    0.234305 s) is the planner's, re-simulated at rest within every bound. Without that rule the planner returned
    the kinematic answer. (With the kinematic motion on it beats both: 0.233651 s, tests/test_kinematic_motion.py.)"""
    arm = load_arm("so101")
    q0, qf = SO101_MOVE0
    res = solve_multi(arm, q0, qf, kinematic=False)
    assert res.found and any("v" in p for p in res.patterns)
    kinematic = [s["tf"] for s in res.structures if "kinematic transfer" in s["how"] and s["feasible"]]
    assert kinematic and res.tf < min(kinematic)
    assert res.tf <= 1.01 * SO101_MOVE0_EMTC
    plan = res.plan()
    motion = simulate_plan(arm, plan, np.asarray(q0, float))
    te, peak_v, _excess, _pos, msg = verify_plan(arm, plan, np.asarray(q0, float), np.asarray(qf, float),
                                                 velocity_limit(arm), motion)
    assert msg == "" and peak_v <= 1.0 + 1e-6 and cruise_torque_ratio(arm, plan, motion) <= 1.0 + 1e-6
