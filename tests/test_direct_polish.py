"""The shooting polish of a direct solution (ocp.direct_polish): exact sensitivities, a closed-form
rest-to-rest motion restored after a perturbation, torques at a bound kept, failures reported."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from znw_pin import load_arm

from ocp.direct_polish import (IntervalFlow, open_loop_gain, polish_direct, row_sensitivities, terminal_sensitivities,
                               time_scaled)


def test_sensitivities_match_finite_differences_on_the_2r_arm_with_gravity():
    """∂x(t_f)/∂u_k from the state-transition matrices equals central differences of the exact motion."""
    arm = load_arm("two_link_ibm7535")
    rng = np.random.default_rng(3)
    N = 7
    t = np.linspace(0.0, 0.6, N + 1)
    tau = rng.uniform(-0.8, 0.8, (N, arm.n)) * arm.effort_limit
    flow = IntervalFlow(arm.model, np.array([0.3, -0.4, 0.0, 0.0]))
    xs, phis, zs, dense = flow.run(t, tau, samples=3)
    J = terminal_sensitivities(phis, zs)
    assert J.shape == (2 * arm.n, N * arm.n)
    for k, i in [(0, 0), (2, 1), (6, 0), (6, 1)]:
        h = 1e-4 * arm.effort_limit[i]
        up, dn = tau.copy(), tau.copy()
        up[k, i] += h
        dn[k, i] -= h
        fd = (flow.run(t, up)[0][-1] - flow.run(t, dn)[0][-1]) / (2 * h)
        assert np.allclose(J[:, k * arm.n + i], fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(fd)))
    # a velocity inside interval 4 (its second sample, joint 1): its gradient, against central differences
    rows = (np.array([4]), dense[4][1][1:2, 1], dense[4][2][1:2, 1])
    G = row_sensitivities(phis, zs, *rows)
    assert np.all(G[0, 5 * arm.n:] == 0.0)  # later torques do not act on it
    for k, i in [(0, 1), (3, 0), (4, 1)]:
        h = 1e-4 * arm.effort_limit[i]
        up, dn = tau.copy(), tau.copy()
        up[k, i] += h
        dn[k, i] -= h
        fd = (flow.run(t, up, samples=3)[3][4][0][1, 1] - flow.run(t, dn, samples=3)[3][4][0][1, 1]) / (2 * h)
        assert G[0, k * arm.n + i] == pytest.approx(fd, rel=1e-6)


def _one_link_bang_bang(N: int = 8, level: float = 0.9):
    """One horizontal link (constant inertia I, no gravity): ±level·u_max, half the time each, from rest
    at 0 ends at rest at level·u_max·T²/(4I) (closed form)."""
    arm = load_arm("one_link_horizontal")
    inertia = float(pin.crba(arm.model, arm.new_data(), np.zeros(1))[0, 0])
    T = 0.5
    u = level * float(arm.effort_limit[0])
    t = np.linspace(0.0, T, N + 1)
    tau = np.where(np.arange(N) < N // 2, u, -u)[:, None]
    return arm, t, tau, np.zeros(1), np.array([u * T * T / (4 * inertia)])


def test_the_closed_form_motion_is_restored_after_a_perturbation():
    arm, t, tau, q0, qf = _one_link_bang_bang()
    flow = IntervalFlow(arm.model, np.concatenate([q0, [0.0]]))
    assert np.max(np.abs(flow.run(t, tau)[0][-1] - np.concatenate([qf, [0.0]]))) < 1e-10  # the closed form
    bad = tau.copy()
    bad[1, 0] *= 1.0 - 1e-3
    bad[6, 0] *= 1.0 + 2e-3
    r = polish_direct(arm.model, t, bad, q0, qf, arm.effort_limit)
    assert r.residual_before > 1e-5
    assert r.converged and r.residual_after <= 1e-10, r.message
    assert 1 <= r.iterations <= 3 and "Gauss-Newton" in r.message
    end = flow.run(t, r.tau)[0][-1]
    assert np.max(np.abs(end - np.concatenate([qf, [0.0]]))) <= 1e-10
    assert np.all(np.abs(r.tau) <= arm.effort_limit)
    # a minimum-norm correction: of the order of the perturbation, not a new motion
    assert r.max_change < 5e-3 and r.max_change == pytest.approx(float(np.max(np.abs(r.tau - bad))) / arm.effort_limit[0])
    assert r.q.shape == (t.size, 1) and r.q[0, 0] == 0.0 and abs(r.v[-1, 0]) <= 1e-10


def test_torques_at_their_bound_stay_there():
    arm, t, tau, q0, qf = _one_link_bang_bang()
    tau = tau.copy()
    tau[0, 0] = arm.effort_limit[0]  # the first interval saturated: the target moves, the others restore it
    r = polish_direct(arm.model, t, tau, q0, qf, arm.effort_limit)
    assert r.converged, r.message
    assert r.tau[0, 0] == arm.effort_limit[0]
    assert np.all(np.abs(r.tau) <= arm.effort_limit)


def test_a_motion_with_every_torque_at_its_bound_is_reported_not_converged():
    arm, t, tau, q0, qf = _one_link_bang_bang(level=1.0)
    r = polish_direct(arm.model, t, tau, q0, 1.01 * qf, arm.effort_limit)
    assert not r.converged and "every torque is at its bound" in r.message
    assert np.array_equal(r.tau, tau) and r.residual_after == r.residual_before > 1e-4


def test_time_scaling_divides_the_velocities_on_the_horizontal_link():
    """Without gravity the slower motion's torques are τ/s² (exact): the same positions at s·t, the
    velocities divided by s, and the rest-to-rest motion still ends at rest at its target."""
    arm, t, tau, q0, qf = _one_link_bang_bang()
    flow = IntervalFlow(arm.model, np.concatenate([q0, [0.0]]))
    xs = flow.run(t, tau)[0]
    ts, taus = time_scaled(arm.model, t, tau, xs[:, :1], 1.25, arm.effort_limit)
    assert np.allclose(ts, 1.25 * t) and np.allclose(taus, tau / 1.25 ** 2)
    xs2 = IntervalFlow(arm.model, np.concatenate([q0, [0.0]])).run(ts, taus)[0]
    assert np.allclose(xs2[:, 0], xs[:, 0], atol=1e-12) and np.allclose(xs2[:, 1], xs[:, 1] / 1.25, atol=1e-12)


def test_the_velocity_limit_is_kept_between_the_nodes():
    """The horizontal link's minimum-time motion (full torque, one switch) peaks at mid-time; with a
    limit 0.2 % below that peak no motion reaches the target in its t_f (every torque is at its bound:
    the polish says so), and with the time scaled by 1.003 the polished motion ends at rest at the target
    with every node and sample within the limit."""
    arm, t, tau, q0, qf = _one_link_bang_bang(N=16, level=1.0)
    flow = IntervalFlow(arm.model, np.concatenate([q0, [0.0]]))
    xs, _p, _z, dense = flow.run(t, tau, samples=6)
    peak = max(float(np.max(np.abs(xs[:, 1]))), max(float(np.max(np.abs(d[0]))) for d in dense))
    vmax = np.array([peak / 1.002])
    stuck = polish_direct(arm.model, t, tau, q0, qf, arm.effort_limit, v_max=vmax)
    assert not stuck.converged and stuck.peak_velocity_ratio > 1.0 and "every torque is at its bound" in stuck.message
    ts, taus = time_scaled(arm.model, t, tau, xs[:, :1], 1.003, arm.effort_limit)
    r = polish_direct(arm.model, ts, taus, q0, qf, arm.effort_limit, v_max=vmax)
    assert r.converged and r.residual_after <= 1e-10 and r.peak_velocity_ratio <= 1.0, r.message
    xs2, _p, _z, dense2 = IntervalFlow(arm.model, np.concatenate([q0, [0.0]])).run(ts, r.tau, samples=20)
    assert max(float(np.max(np.abs(d[0]))) for d in dense2) <= vmax[0] * (1 + 1e-6)
    assert np.max(np.abs(xs2[-1] - np.concatenate([qf, [0.0]]))) <= 1e-10


def test_open_loop_gain_of_a_free_link_is_that_of_a_double_integrator():
    """A horizontal link has q'' = τ/I: Φ(T, 0) = [[1, T], [0, 1]] whatever the torques and node states,
    whose largest singular value is (T + sqrt(T² + 4))/2; on the 2R arm with gravity the product through
    the nodes is that of the replayed motion's own state-transition matrix when the nodes are on it."""
    arm, t, tau, q0, _qf = _one_link_bang_bang()
    T = float(t[-1])
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (t.size, 1))  # node states off any motion: Φ does not depend on them here
    v = rng.uniform(-1, 1, (t.size, 1))
    assert open_loop_gain(arm.model, t, tau, q, v) == pytest.approx((T + np.sqrt(T * T + 4)) / 2, rel=1e-9)
    two = load_arm("two_link_ibm7535")
    N = 6
    t2 = np.linspace(0.0, 0.5, N + 1)
    tau2 = rng.uniform(-0.8, 0.8, (N, two.n)) * two.effort_limit
    xs, phis, _zs, _d = IntervalFlow(two.model, np.array([0.3, -0.4, 0.0, 0.0])).run(t2, tau2)
    whole = np.eye(4)
    for p in phis:
        whole = p @ whole
    gain = open_loop_gain(two.model, t2, tau2, xs[:, :2], xs[:, 2:])
    assert gain == pytest.approx(float(np.linalg.norm(whole, 2)), rel=1e-7) and gain > 1.0
