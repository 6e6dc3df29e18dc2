"""The kinematic motion (:mod:`ocp.near_min_time.kinematic_motion`): its knot maps against the exact integral, its
straight-path seed, its answer against Pinocchio on a fine grid and against the velocity bound, its plan on the
rollouts and the re-simulation, and the planner's answers on the moves it brings within 1 % of EMTC."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ocp import solve_multi
from ocp.emtc import velocity_limit
from ocp.invariants import velocity_bound
from ocp.near_min_time.kinematic_motion import (MOTION_MARGIN, kinematic_motion, knot_maps, motion_answer,
                                                motion_plan, straight_seed)
from ocp.near_min_time.nlp import StructureProblem
from ocp.near_min_time.planner import MOTION_ALONE, cruise_torque_ratio, simulate_plan
from ocp.near_min_time.shooting import Shooter
from znw_pin import load_arm

_UR5_3 = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
_PANDA = load_arm("panda")

#: Panda-7 move 6 of ``benchmarks/near_min_time.py --arms panda --n 8`` (seed 0) and EMTC's verified t_f there
#: (``direct_verified``, s); the planner before the kinematic motion: 1.356089 s (+4.48 %).
PANDA_MOVE6 = ([-0.34137660257731683, 0.8266952806983441, 0.8445715119589994, -0.2009383928988575,
                -1.5402694668763792, 1.4532879987014542, 1.7096957144982396],
               [1.8717047596985856, -1.710951451214094, 1.454560360982303, -0.10609733366394236, 1.8288407184438542,
                0.2826313946790645, 1.8905152552918199], 1.2979731283717386)
#: UR5-6 move 3 of ``--arms ur5-6 --n 10`` (seed 0), EMTC's verified t_f; the planner before: 0.783917 s (+4.14 %).
UR5_MOVE3 = ([-0.05665856467284369, 1.557951337396001, 1.7361740638249987, -0.5688192131637191, 0.28611932291904374,
              -0.7125224356962314],
             [0.3772001207987872, -0.648355097971467, -0.4335239978873551, 1.5610974080191693, -1.0913696258664811,
              0.49274857874416966], 0.7527598854110127)


def _problem(arm, q0, qf) -> StructureProblem:
    vm = velocity_limit(arm)
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    tf = velocity_bound(q0, qf, vm)
    return StructureProblem(Shooter.for_model(arm.model, tf / 30), q0, qf, np.asarray(arm.effort_limit, float), vm,
                            np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), tf, np.isfinite(vm))


def _fine_check(arm, q0, km, per_piece: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Independently of the module's maps: positions, speeds, accelerations and RNEA torques of ``km`` on
    ``per_piece`` instants of every piece, integrated piece by piece in closed form."""
    data = arm.model.createData()
    q, v = np.asarray(q0, float).copy(), np.zeros(arm.n)
    Q, V, A, T = [], [], [], []
    for p, d in enumerate(km.durations):
        a = km.acc[:, p]
        for s in np.linspace(0.0, d, per_piece):
            qs, vs = q + v * s + 0.5 * a * s ** 2, v + a * s
            Q.append(qs)
            V.append(vs)
            A.append(a)
            T.append(pin.rnea(arm.model, data, qs, vs, a))
        q, v = q + v * d + 0.5 * a * d ** 2, v + a * d
    return np.array(Q), np.array(V), np.array(A), np.array(T)


@settings(max_examples=40, deadline=None)
@given(P=st.integers(1, 9), per=st.integers(2, 7), seed=st.integers(0, 10_000))
def test_knot_maps_are_the_motion_of_piecewise_linear_speeds(P, per, seed) -> None:
    """Speeds linear between the knots: ``Lv w`` is the speed, ``La w`` the piece's constant acceleration and
    ``Lq w`` the displacement, against the trapezoid rule on a grid through every boundary (exact for piecewise
    linear speeds); ``dLq`` against central differences in the durations."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.01, 0.5, P)
    w = np.concatenate([[rng.uniform(-2, 2)], rng.uniform(-2, 2, P)])
    Lq, Lv, La, dLq, piece, frac = knot_maps(d, per)
    starts = np.concatenate([[0.0], np.cumsum(d)[:-1]])
    t = starts[piece] + frac * d[piece]
    v_exact = w[piece] + frac * (w[piece + 1] - w[piece])
    np.testing.assert_allclose(Lv @ w, v_exact, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(La @ w, (w[piece + 1] - w[piece]) / d[piece], rtol=1e-12, atol=1e-9)
    q_exact = np.array([sum(0.5 * (w[k] + w[k + 1]) * d[k] for k in range(piece[s]))
                        + (w[piece[s]] * frac[s] + 0.5 * (w[piece[s] + 1] - w[piece[s]]) * frac[s] ** 2) * d[piece[s]]
                        for s in range(len(t))])
    np.testing.assert_allclose(Lq @ w, q_exact, rtol=1e-12, atol=1e-12)
    h = 1e-6
    for m in range(P):
        e = np.zeros(P)
        e[m] = h
        fd = (knot_maps(d + e, per)[0] - knot_maps(d - e, per)[0]) / (2 * h)
        np.testing.assert_allclose(dLq[:, :, m], fd, rtol=1e-6, atol=1e-8)


def test_the_straight_seed_is_on_the_straight_path_within_its_margin_or_none() -> None:
    """UR5-3: every sample of the seed lies on ``q0 + s Δq`` with ``s`` from 0 to 1 and ``ṡ ≥ 0``, arrives at
    rest, keeps its torques within the margin; with a tenth of the torque bounds gravity alone exceeds them, and
    there is no seed."""
    arm = _UR5_3
    q0, qf = np.array([0.3, -1.2, 0.9]), np.array([-0.8, -0.4, -0.6])
    u = np.asarray(arm.effort_limit, float)
    vm = velocity_limit(arm)
    d, W = straight_seed(arm.model, q0, qf, u, vm)
    assert W[:, 0] == pytest.approx(0.0) and W[:, -1] == pytest.approx(0.0, abs=1e-15)
    dq = qf - q0
    Lq, Lv, La, _dLq, _p, _f = knot_maps(d, 9)
    Q = q0[None, :] + Lq @ W.T
    s = (Q - q0[None, :]) / dq[None, :]
    np.testing.assert_allclose(s, s[:, :1] * np.ones((1, 3)), rtol=0, atol=1e-12)
    assert s[-1, 0] == pytest.approx(1.0, abs=1e-12) and np.all(np.diff(s[:, 0]) >= -1e-15)
    assert np.max(np.abs(Lv @ W.T) / vm) <= 1.0
    data = arm.model.createData()
    Lq3, Lv3, La3, _d, piece, _f = knot_maps(d, 3)
    Q3, V3, A3 = q0[None, :] + Lq3 @ W.T, Lv3 @ W.T, La3 @ W.T
    tau = [pin.rnea(arm.model, data, Q3[k], V3[k], A3[k]) for k in range(len(piece))]
    assert np.max(np.abs(tau) / u) <= MOTION_MARGIN
    assert straight_seed(arm.model, q0, qf, 0.1 * u, vm) is None


def test_the_kinematic_motion_is_within_its_bounds_on_a_fine_grid_and_above_the_velocity_bound() -> None:
    """Panda-7 move 6: the answer, integrated piece by piece in closed form and checked with RNEA on 60 instants
    per piece (5x the module's own check), arrives at rest at the target within every torque, speed and position
    bound; no motion within the speed limits is faster than the velocity bound, and this one is within 0.5 % of it
    (and below EMTC's verified t_f)."""
    q0, qf, t_emtc = PANDA_MOVE6
    arm = _PANDA
    prob = _problem(arm, q0, qf)
    km = kinematic_motion(prob, arm.model)
    assert km is not None and km.fits
    Q, V, _A, T = _fine_check(arm, q0, km)
    np.testing.assert_allclose(Q[-1], qf, rtol=0, atol=1e-9)
    assert np.max(np.abs(V[-1])) < 1e-9
    assert np.max(np.abs(T) / arm.effort_limit) <= 1.0
    assert np.max(np.abs(V) / velocity_limit(arm)) <= 1.0
    assert np.all(Q >= arm.q_lower - 1e-12) and np.all(Q <= arm.q_upper + 1e-12)
    vb = velocity_bound(np.asarray(q0), np.asarray(qf), velocity_limit(arm))
    assert vb <= km.tf <= (1.0 + MOTION_ALONE) * vb
    assert km.tf < t_emtc


def test_its_plan_follows_it_on_the_rollouts_and_the_resimulation() -> None:
    """UR5-3: the plan of glued acceleration arcs ends where the motion does, on the planner's rollouts (1e-10)
    and in the independent re-simulation (1e-8), with the re-simulation's torques those of RNEA along it."""
    arm = _UR5_3
    q0, qf = np.array([0.3, -1.2, 0.9]), np.array([-0.8, -0.4, -0.6])
    prob = _problem(arm, q0, qf)
    out, km = motion_answer(prob, arm.model)
    assert out is not None and out.feasible and km.fits
    plan = motion_plan(km)
    assert plan.tf == pytest.approx(km.tf, rel=1e-14) and all(set(p) == {"a"} for p in plan.patterns())
    r = prob.rollout(plan)
    np.testing.assert_allclose(r.end_state, np.concatenate([qf, np.zeros(3)]), rtol=0, atol=1e-10)
    motion = simulate_plan(arm, plan, q0)
    np.testing.assert_allclose(motion.end_state, np.concatenate([qf, np.zeros(3)]), rtol=0, atol=1e-8)
    _Q, _V, _A, T = _fine_check(arm, q0, km, per_piece=25)
    assert cruise_torque_ratio(arm, plan, motion, samples=101) == pytest.approx(
        float(np.max(np.abs(T) / arm.effort_limit)), rel=2e-3)


def test_random_ur5_3_kinematic_motions_are_feasible_and_never_beat_the_velocity_bound() -> None:
    """Ten random UR5-3 moves within the limits (seeded): the motion fits on every one, its t_f is at least the
    velocity bound and at most its straight-path seed's, and the fine check agrees that it is within every bound."""
    arm = _UR5_3
    rng = np.random.default_rng(7)
    lo, hi = np.maximum(arm.q_lower, -2.0), np.minimum(arm.q_upper, 2.0)
    for _move in range(10):
        q0, qf = rng.uniform(lo, hi), rng.uniform(lo, hi)
        km = kinematic_motion(_problem(arm, q0, qf), arm.model)
        assert km is not None and km.fits
        vb = velocity_bound(q0, qf, velocity_limit(arm))
        assert vb * (1.0 - 1e-9) <= km.tf <= km.seed_tf * (1.0 + 1e-9)
        Q, V, _A, T = _fine_check(arm, q0, km, per_piece=30)
        assert np.max(np.abs(T) / arm.effort_limit) <= 1.0 + 1e-3  # (between the module's 12 check instants)
        assert np.max(np.abs(V) / velocity_limit(arm)) <= 1.0
        np.testing.assert_allclose(Q[-1], qf, atol=1e-9)


@pytest.mark.parametrize("arm, move", [(_PANDA, PANDA_MOVE6), (load_arm("ur5"), UR5_MOVE3)], ids=["panda6", "ur5_3"])
def test_the_planner_brings_the_moves_it_missed_within_one_percent_of_emtc(arm, move) -> None:
    """Panda-7 move 6 (+4.48 % before) and UR5-6 move 3 (+4.14 %): the planner's answer, re-simulated to rest at
    the target within every bound, within 1 % of EMTC's verified t_f; on the Panda it is the kinematic motion on
    its own (within MOTION_ALONE of the velocity bound: no other stage ran)."""
    q0, qf, t_emtc = move
    r = solve_multi(arm, q0, qf)
    assert r.found and r.status == "solved"
    assert r.tf <= 1.01 * t_emtc
    assert r.terminal_error.position < 1e-6 and r.terminal_error.velocity < 1e-6
    assert r.peak_torque_ratio <= 1.0 + 1e-9 and r.peak_velocity_ratio <= 1.0 + 1e-6
    if arm is _PANDA:
        assert [s["how"].startswith("kinematic motion") for s in r.structures] == [True]
        assert r.pmp["passed"] is None and "acceleration arcs" in r.pmp["message"]
