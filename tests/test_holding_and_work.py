"""Holding torques reduce to the thesis' formulas; per-link work equals the change of kinetic energy."""

import numpy as np
import pytest

from znw_pin import holding_torque, load_arm, simulate_policy, solve_znw
from znw_pin.motion import sample_trajectory

RNG = np.random.default_rng(7)


def test_rp_holding_eq_5_68_5_70():
    arm = load_arm("rp_set1")
    m2, r1 = 1.0, 0.6
    d = arm.new_data()
    for _ in range(10):
        # link 2 held at r = 0 (eq. 5.70): F2 = -m2 r1 thetadot^2
        th, thd, tau1 = RNG.uniform(-1, 1), RNG.uniform(-2, 2), RNG.uniform(-2, 2)
        tau = holding_torque(arm.model, d, np.array([th, 0.0]), np.array([thd, 0.0]), np.array([False, True]), np.array([tau1, 0.0]))
        assert tau[1] == pytest.approx(-m2 * r1 * thd**2, rel=1e-10, abs=1e-12)
        # link 1 held at rest (eq. 5.68): tau1 = 0
        r, rd = RNG.uniform(-0.3, 0.3), RNG.uniform(-1, 1)
        tau = holding_torque(arm.model, d, np.array([0.0, r]), np.array([0.0, rd]), np.array([True, False]), np.array([0.0, 1.5]))
        assert tau[0] == pytest.approx(0.0, abs=1e-12)


def test_two_link_holding_eq_6_53_6_55():
    arm = load_arm("two_link_ibm7535")
    c1, c2, c3 = 0.416739 + 29.58 * 0.04 + 21 * 0.16, 0.205625 + 15 * 0.015625 + 6 * 0.0625, 15 * 0.4 * 0.125 + 6 * 0.4 * 0.25
    d = arm.new_data()
    for _ in range(10):
        q2, qd2, tau2 = RNG.uniform(-1, 1), RNG.uniform(-2, 2), RNG.uniform(-9, 9)
        tau = holding_torque(arm.model, d, np.array([0.0, q2]), np.array([0.0, qd2]), np.array([True, False]), np.array([0.0, tau2]))
        assert tau[0] == pytest.approx((c2 + c3 * np.cos(q2)) * tau2 / c2 - c3 * np.sin(q2) * qd2**2, rel=1e-9)
        q1, qd1, tau1 = RNG.uniform(-1, 1), RNG.uniform(-2, 2), RNG.uniform(-25, 25)
        tau = holding_torque(arm.model, d, np.array([q1, 0.0]), np.array([qd1, 0.0]), np.array([False, True]), np.array([tau1, 0.0]))
        assert tau[1] == pytest.approx((c2 + c3) * tau1 / (c1 + c2 + 2 * c3), rel=1e-9)


@pytest.mark.parametrize("arm_name,q0,qsw,g", [
    ("two_link_ibm7535", [0.76, 0.2618], [0.40, 0.05], None),   # not a ZNW solution: links end with KE
    ("rp_set1", [0.2, 0.3], [0.12, 0.15], None),
    ("one_link_vertical", [1.0], [0.85], 9.8),                    # gravity does work
    # gravity on links whose frames turn: the world g rotated into each frame along the motion
    ("ur5", [0.4, -1.2, 1.0, -0.8, 0.6, 0.3], [0.2, -1.1, 0.6, -0.5, 0.4, 0.2], 9.81),
])
def test_net_work_equals_kinetic_energy_change(arm_name, q0, qsw, g):
    arm = load_arm(arm_name, gravity=g)
    q0 = np.array(q0)
    qf = np.zeros_like(q0)
    r = simulate_policy(arm, q0, qf, np.array(qsw), dense=True)
    traj = sample_trajectory(arm, q0, qf, r, np.array(qsw), samples=4000)
    w = traj.work
    dke = w.kinetic_energy - w.kinetic_energy[0]
    scale = max(1e-3, float(np.max(np.abs(w.actuator))))
    np.testing.assert_allclose(w.net, dke, atol=2e-6 * scale)
    if g:
        assert np.max(np.abs(w.gravity)) > 0.1


def test_net_work_zero_at_end_of_znw_solution():
    arm = load_arm("two_link_ibm7535")
    res = solve_znw(arm, [0.76, 0.2618], samples=4000)
    w = res.trajectory.work
    assert np.max(np.abs(w.net[-1])) < 1e-6 * np.max(np.abs(w.actuator))
    assert np.max(np.abs(w.kinetic_energy[-1])) < 1e-12
    # the reaction forces do real work on each link (the coupling the ZNW balances)
    assert np.all(np.max(np.abs(w.reaction), axis=0) > 1e-3)
