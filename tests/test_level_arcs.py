"""Level arcs (constant interior torques) and the planner's level stage: closed forms, the compiled batch
against the plan objects' path, re-simulated answers on the UR5-6 moves that need them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from znw_pin import load_arm

from ocp import solve_multi
from ocp.emtc import velocity_limit
from ocp.near_min_time.nlp import StructureProblem, _Evaluator
from ocp.near_min_time.plan import BangBangPlan
from ocp.near_min_time.planner import _late_exits, cruise_torque_ratio, simulate_plan, verify_plan
from ocp.near_min_time.ramps import _transfer_rollout, level_stage, level_transfer, own_helpers, ramps
from ocp.near_min_time.shooting import Shooter

_UR5 = load_arm("ur5")

#: Moves 4, 5 and 6 of ``benchmarks/near_min_time.py --arms ur5-6 --n 10`` (seed 0), EMTC's verified t_f there
#: (``direct_verified``, s) and the planner's without level arcs: 0.957352 s (+8.07 %), 1.019971 s (+5.99 %) and
#: 0.686519 s (+1.12 %).
MOVES = {
    4: ([-1.6639386256704607, 1.3305765906135911, 1.1483932299547335, -1.0425222280281914, 1.5059369232428153,
         -1.7657278607792226],
        [-0.6555317578173585, -1.3988821324206437, -0.1986425334028521, 1.185297081149177, -1.0774311640250103,
         -1.7919147957423616], 0.8858270195744433, 0.9573521123247223),
    5: ([-0.3817926407138872, -1.2059478219629787, -1.6369878175235124, 0.32132954394740265, -0.8052154687243096,
         0.6879795118254375],
        [-1.2019382241271468, 1.7684524420259913, -0.5395593270206858, -1.578018881719082, 0.5164326061588369,
         1.7086182122714697], 0.9622862672325116, 1.0199711339646196),
    6: ([-0.23849138113686408, 1.818361974762949, -0.0004167452494119317, -0.2990855006036979, 0.48085380806151123, 1.9803860209412965],
        [1.7957746997510613, -0.1598194427636157, 1.0309153812331657, -0.010309218049524116, 0.11724864078708164, 1.14314280285523], 0.6789316359402828, 0.6865186782036571),
}


def _problem(q0, qf, tf: float = 0.9, steps: int = 30) -> StructureProblem:
    arm = _UR5
    vm = velocity_limit(arm)
    return StructureProblem(Shooter.for_model(arm.model, tf / steps), np.asarray(q0, float), np.asarray(qf, float),
                            np.asarray(arm.effort_limit, float), vm, np.asarray(arm.q_lower, float),
                            np.asarray(arm.q_upper, float), tf, np.isfinite(vm))


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 0.4), st.floats(0.01, 0.5), st.floats(0.0, 1.0), st.floats(0.5, 2.0))
def test_a_level_arc_applies_its_level_from_its_instants(a, width, frac, u) -> None:
    """On ``[a, b]`` the torque is ``α·τ_max`` with ``α = 2(m − a)/(b − a) − 1``, in [−1, 1] whenever the plan's
    order constraints hold (``a ≤ m ≤ b``); outside it the bang's sign as without the arc."""
    b = a + width
    m = a + frac * width
    tf = b + 0.3
    plan = BangBangPlan(np.array([1.0]), [np.array([a, m, b, b + 0.1])], tf, events=["vs"])
    (i, a1, b1, alpha), = plan.level_arcs()
    assert (i, a1, b1) == (0, a, b)
    assert alpha == pytest.approx(2.0 * frac - 1.0, abs=1e-9)
    assert -1.0 <= alpha <= 1.0
    assert np.all(plan.order_constraints() @ plan.to_vector() >= -1e-15)
    bounds, tau, w = plan.phases_masked(np.array([u]))
    mids = 0.5 * (bounds[:-1] + bounds[1:])
    on = (mids > a) & (mids < b)
    np.testing.assert_allclose(tau[on, 0], alpha * u, rtol=0, atol=1e-12)
    assert np.all(tau[mids < a, 0] == u)  # the first bang, its sign kept after the level arc
    assert np.all(tau[(mids > b) & (mids < b + 0.1), 0] == u) and np.all(tau[mids > b + 0.1, 0] == -u)
    assert np.all(w == 1.0)  # not locked
    assert plan.patterns() == ["+v+-"]


#: The planner's time scale on move 5 (its first seed's t_f, s; its rollouts take 30 steps of it).
T_SCALE_5 = 1.0362364926119737


@pytest.fixture(scope="module")
def move5():
    q0, qf, _emtc, _old = MOVES[5]
    prob = _problem(q0, qf, T_SCALE_5)
    rp = ramps(prob, _UR5.model)
    return prob, rp


def test_the_level_transfer_meets_the_down_ramp_within_every_bound(move5) -> None:
    """UR5-6 move 5: a level transfer fits (seed level 0.25); simulated again, it ends at the down-ramp's start
    state (every helper's position and speed) with every locked torque and speed within its bound."""
    prob, rp = move5
    tr = level_transfer(prob, _UR5.model, rp, 0.25)
    assert tr.fits
    n, b = 6, rp.b
    hs = [k for k in range(n) if k != b]
    _ro, x, torque, speed = _transfer_rollout(prob, rp, np.concatenate([tr.a1, tr.d1, tr.a2, tr.d2]))
    np.testing.assert_allclose(x[hs], rp.xd[hs], rtol=0, atol=1e-6)
    np.testing.assert_allclose(x[[n + k for k in hs]], rp.xd[[n + k for k in hs]], rtol=0, atol=1e-5)
    assert torque.max() <= 1.0 + 1e-6 and speed.max() <= 1.0 + 1e-6
    assert np.all(np.abs(np.concatenate([tr.a1, tr.a2])) <= 1.0)


def test_level_plans_shoot_the_same_in_the_compiled_batch_and_the_plan_objects_path(move5) -> None:
    """The NLP's values of a level plan (terminal equations, path margins) from the compiled locked batch are
    those of the plan objects' rollout path, to the bit, at the plan and at a perturbed point."""
    prob, rp = move5
    out, spent = level_stage(prob, _UR5.model, rp)
    assert out is not None and out.plan.has_levels and spent >= out.n_rollouts > 0
    batch = _Evaluator(prob, out.plan)
    if not batch._lbatch:
        pytest.skip("no compiled locked batch (no C compiler)")
    python = _Evaluator(prob, out.plan)
    python._lbatch = False
    z = out.plan.to_vector()
    for zz in (z, z + 1e-4 * np.sin(np.arange(z.size))):
        for (g1, p1), (g2, p2) in [(batch.values(zz), python.values(zz))]:
            assert np.array_equal(g1, g2) and np.array_equal(p1, p2)


@pytest.mark.parametrize("move", [4, 5, 6])
def test_the_level_stage_brings_the_missed_ur5_6_moves_within_one_percent_of_emtc(move) -> None:
    """UR5-6 moves 4, 5 and 6, where the planner without level arcs is 8.07, 5.99 and 1.12 % above EMTC: its
    answer has level arcs or, from the stage's kinematic transfer, acceleration arcs (move 5), is within 1 % of
    EMTC's verified t_f, and its independent re-simulation ends at rest at qf within every torque bound and
    velocity limit (1e-6); without the stage (and the kinematic motion) the old answer comes back. (Move 6 needs the lift and the elbow on
    their own, and the lift cruising between its level arcs.)"""
    q0, qf, emtc, old = MOVES[move]
    res = solve_multi(_UR5, q0, qf)
    assert res.found and str(res.status) == "solved"
    kind = "level arcs" if any("v" in p for p in res.patterns) else "acceleration arcs"
    assert kind == "level arcs" or any("a" in p for p in res.patterns)
    assert res.tf <= 1.01 * emtc
    plan = res.plan()
    vm = velocity_limit(_UR5)
    motion = simulate_plan(_UR5, plan, np.asarray(q0, float))
    te, peak_v, _excess, _pos, msg = verify_plan(_UR5, plan, np.asarray(q0, float), np.asarray(qf, float), vm, motion)
    assert msg == "" and te.position <= 1e-6 and te.velocity <= 1e-6 and peak_v <= 1.0 + 1e-6
    assert cruise_torque_ratio(_UR5, plan, motion) <= 1.0 + 1e-6
    assert res.pmp is not None and res.pmp["passed"] is None and kind in res.pmp["message"]
    without = solve_multi(_UR5, q0, qf, levels=False, kinematic=False)
    assert without.tf == pytest.approx(old, rel=1e-9)


def test_late_exits_leave_alone_plans_without_level_arcs(move5) -> None:
    """:func:`_late_exits` applies to exits into level arcs only: a plan without them comes back as None."""
    prob, _rp = move5
    plan = BangBangPlan(np.array([1.0] * 6), [np.array([0.4, 0.7])] * 6, 0.9, events=["c"] + ["ss"] * 5)
    assert _late_exits(prob, plan) is None


def test_own_helpers_are_those_with_little_time_to_spare(move5) -> None:
    """A helper is 'own' when its own time |Δq|/v_max is at least the share of the bottleneck's."""
    prob, rp = move5
    own_t = np.abs(prob.qf - prob.q0) / prob.v_max
    for share in (0.0, 0.5, 0.75, 1.0):
        got = own_helpers(prob, rp.b, share)
        assert got == [j for j in range(6) if j != rp.b and own_t[j] >= share * own_t[rp.b]]
    assert own_helpers(prob, rp.b, 0.0) == [j for j in range(6) if j != rp.b]
