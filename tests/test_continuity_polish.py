"""The continuity polish of a direct solution (ocp.continuity_polish) and the closed-loop re-simulation
(ocp.tracking_check).

The cases are closed-form motions of the one-link arms:

* The horizontal link's bang-bang rest-to-rest motion (constant inertia, no gravity).
* The vertical link held upright, the unstable equilibrium of ``q'' = (g_c·cos q + τ)/I``. There
  ``g_c = m·g·l/2 = 7.36 N·m`` and ``I = 0.15 kg·m²``, so a state error grows like ``e^{7 t}``. Over 6 s
  that is ``e^{42}`` (1.7e18): no open-loop replay of the hold stays upright, while a tracking law faster
  than 7 rad/s holds it.

The last test is the EMTC verification that uses both (ocp.emtc._continuity_verified).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from znw_pin import load_arm

from ocp.continuity_polish import MAX_DEFECT, polish_continuity
from ocp.core.direct import DirectSolution
from ocp.direct_polish import IntervalFlow
from ocp.exceptions import OcpError
from ocp.tracking_check import track_motion
from test_direct_polish import _one_link_bang_bang  # the closed-form bang-bang motion


def _upright_hold(T: float = 6.0, N: int = 30):
    """The vertical link at rest upright (q = π/2) for T s, with the torque that holds it there."""
    arm = load_arm("one_link_vertical")
    q_up = np.array([0.5 * math.pi])
    g = pin.computeGeneralizedGravity(arm.model, arm.new_data(), q_up)
    t = np.linspace(0.0, T, N + 1)
    return arm, t, np.tile(g, (N, 1)), np.tile(q_up, (N + 1, 1)), np.zeros((N + 1, 1)), q_up


def _replay(arm, t, tau, q0):
    return IntervalFlow(arm.model, np.concatenate([q0, np.zeros(arm.n)])).run(t, tau)[0]


def test_perturbed_nodes_and_torques_are_polished_back_to_one_motion():
    """The closed-form motion with its node states moved by 1e-5 and its torques by 1e-4: the polish joins
    the intervals to 1e-11. Replayed from rest, the polished torques then pass through the polished nodes
    and end at rest at the target. The changes are of the perturbation's order: a correction, not a new
    motion."""
    arm, t, tau, q0, qf = _one_link_bang_bang()
    xs = _replay(arm, t, tau, q0)
    rng = np.random.default_rng(1)
    q = xs[:, :1] + 1e-5 * rng.standard_normal((t.size, 1))
    v = xs[:, 1:] + 1e-5 * rng.standard_normal((t.size, 1))
    bad = tau * (1.0 + 1e-4 * rng.standard_normal(tau.shape))
    r = polish_continuity(arm.model, t, bad, q, v, q0, qf, arm.effort_limit)
    assert r.converged and r.defect_before > 1e-6 and r.defect_after <= 1e-11, r.message
    assert 1 <= r.iterations <= 3 and "Gauss-Newton" in r.message
    assert r.q[0, 0] == q0[0] and r.q[-1, 0] == qf[0] and r.v[0, 0] == 0.0 and r.v[-1, 0] == 0.0
    again = _replay(arm, t, r.tau, q0)
    assert np.max(np.abs(again - np.concatenate([r.q, r.v], axis=1))) <= 1e-9
    assert r.max_change < 1e-3 and r.max_state_change < 1e-4
    assert r.max_change == pytest.approx(float(np.max(np.abs(r.tau - bad))) / arm.effort_limit[0])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(4, 12), st.floats(0.3, 0.95), st.floats(1e-7, 1e-4), st.integers(0, 2**31 - 1))
def test_the_polish_joins_any_slightly_perturbed_bang_bang_motion(N, level, size, seed):
    """Property: the closed-form motion (any even mesh, any torque level) with nodes and torques perturbed by
    up to ``size`` is polished to one motion (defects <= 1e-10, the replay through the polished nodes), with
    changes of the perturbation's order."""
    N = 2 * (N // 2)
    arm, t, tau, q0, qf = _one_link_bang_bang(N=N, level=level)
    xs = _replay(arm, t, tau, q0)
    rng = np.random.default_rng(seed)
    q = xs[:, :1] + size * rng.standard_normal((t.size, 1))
    v = xs[:, 1:] + size * rng.standard_normal((t.size, 1))
    bad = tau * (1.0 + size * rng.standard_normal(tau.shape))
    r = polish_continuity(arm.model, t, bad, q, v, q0, qf, arm.effort_limit)
    assert r.converged and r.defect_after <= 1e-10, r.message
    again = _replay(arm, t, r.tau, q0)
    assert np.max(np.abs(again - np.concatenate([r.q, r.v], axis=1))) <= 1e-8
    assert r.max_change <= 100.0 * size and np.all(np.abs(r.tau) <= arm.effort_limit)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(3, 8), st.floats(0.2, 0.9), st.integers(0, 2**31 - 1))
def test_on_an_exact_chain_the_tracking_law_is_idle(N, level, seed):
    """Property: on the 2R arm with gravity, any piecewise-constant torques (within level x the bounds) and
    the nodes of their own exact motion: the tracked arm follows the open loop to 1e-8 with a feedback
    below 1e-8 of a bound (the law only acts on a departure from the motion)."""
    arm = load_arm("two_link_ibm7535")
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 0.4, N + 1)
    tau = rng.uniform(-level, level, (N, arm.n)) * arm.effort_limit
    q0 = rng.uniform(-1.0, 1.0, arm.n)
    xs = _replay(arm, t, tau, q0)
    tr = track_motion(arm.model, t, tau, xs[:, :arm.n], xs[:, arm.n:], q0, xs[-1, :arm.n], arm.effort_limit)
    assert tr.peak_feedback_ratio <= 1e-8 and not tr.clipped
    assert tr.terminal_error.position <= 1e-8
    assert np.max(np.abs(tr.terminal_error.per_joint_velocity - np.abs(xs[-1, arm.n:]))) <= 1e-8


def test_torques_at_their_bound_stay_and_the_node_states_take_the_defects():
    """Every torque at its bound (the minimum-time motion): the polish moves the node states only, back onto
    the exact motion."""
    arm, t, tau, q0, qf = _one_link_bang_bang(level=1.0)
    xs = _replay(arm, t, tau, q0)
    q = xs[:, :1].copy()
    q[3:6, 0] += 2e-5
    r = polish_continuity(arm.model, t, tau, q, xs[:, 1:], q0, qf, arm.effort_limit)
    assert r.converged, r.message
    assert np.array_equal(r.tau, tau) and r.max_change == 0.0
    assert np.max(np.abs(r.q - xs[:, :1])) <= 1e-9 and r.max_state_change == pytest.approx(2e-5, rel=1e-3)


def test_a_mesh_that_is_no_motion_is_refused():
    """Torques reversed over the first quarter: the nodes no longer follow from them (defects far above
    MAX_DEFECT), and the polish says so instead of solving a new motion."""
    arm, t, tau, q0, qf = _one_link_bang_bang()
    xs = _replay(arm, t, tau, q0)
    bad = tau.copy()
    bad[:2] *= -1.0
    r = polish_continuity(arm.model, t, bad, xs[:, :1], xs[:, 1:], q0, qf, arm.effort_limit)
    assert not r.converged and r.iterations == 0 and r.defect_before > MAX_DEFECT
    assert "do not describe one motion" in r.message and np.array_equal(r.tau, bad)
    with pytest.raises(OcpError, match="nodes and states"):
        polish_continuity(arm.model, t[:-1], tau, xs[:, :1], xs[:, 1:], q0, qf, arm.effort_limit)


def test_the_upright_hold_needs_feedback_faster_than_its_instability():
    """The upright hold with a feedforward 1e-8 of a bound off its holding torque. Replayed open loop, the
    link falls. Under the tracking law at 30 rad/s it stays upright, with a feedback below 1e-6 of the bound,
    and ends within 1e-6 rad of the top. At 3 rad/s, below the hold's 7 /s, the law cannot hold it."""
    arm, t, tau, q, v, q_up = _upright_hold()
    off = tau + 1e-8 * arm.effort_limit
    open_end = _replay(arm, t, off, q_up)[-1]
    assert abs(open_end[0] - q_up[0]) > 0.1  # fallen
    held = track_motion(arm.model, t, off, q, v, q_up, q_up, arm.effort_limit)
    assert held.terminal_error.position <= 1e-6 and held.terminal_error.velocity <= 1e-6
    # (the feedback answers the reference's drift within each interval, 1e-8 rad, where it restarts)
    assert 1e-9 < held.peak_feedback_ratio < 1e-6 and not held.clipped
    assert held.peak_torque_ratio <= 1.0 and held.bandwidth == 30.0 and "closed loop" in held.integrator
    slow = track_motion(arm.model, t, off, q, v, q_up, q_up, arm.effort_limit, bandwidth=3.0)
    assert slow.terminal_error.position > 1e-3 and slow.peak_feedback_ratio > 1e-3
    # on the exact hold the feedback only absorbs the integration's own errors
    exact = track_motion(arm.model, t, tau, q, v, q_up, q_up, arm.effort_limit, v_max=np.array([2.0]))
    assert exact.peak_feedback_ratio <= 1e-9 and exact.terminal_error.position <= 1e-9
    assert exact.peak_velocity_ratio <= 1e-9 and exact.position_excess == -math.inf
    with pytest.raises(OcpError, match="bandwidth"):
        track_motion(arm.model, t, tau, q, v, q_up, q_up, arm.effort_limit, bandwidth=0.0)


def test_emtc_verifies_a_hold_whose_open_loop_falls_in_closed_loop(monkeypatch):
    """A direct value of the upright hold whose node velocities carry 1e-7 defects: the continuity polish
    joins its intervals. Its replay still falls (the open loop amplifies the replay's own errors by 1e18),
    so the motion is verified under the tracking feedback. With the polish switched off, nothing verifies
    it."""
    import ocp.emtc as emtc

    arm, t, tau, q, v, q_up = _upright_hold()
    v = v.copy()
    v[1:-1, 0] += 1e-7 * np.sin(np.arange(1, t.size - 1))
    direct = DirectSolution(True, "test", float(t[-1]), t, q, v, tau, np.zeros((t.size - 1, 2)), 0, 0.0, t.size - 1)
    vl = np.array([2.0])
    ver = emtc._continuity_verified(arm, direct, q_up, q_up, vl)
    assert isinstance(ver, tuple), ver
    ref, te, pt, pv, how = ver
    assert "joins the next" in how and "tracking feedback" in how and "open loop amplifies errors" in how
    assert te.position <= emtc.VERIFY_POSITION_TOL and te.velocity <= emtc.VERIFY_VELOCITY_TOL
    assert pt <= 1.0 and pv <= 1.0 and ref.tf == pytest.approx(6.0)
    assert "closed loop" in te.integrator
    real = emtc.polish_continuity
    monkeypatch.setattr(emtc, "polish_continuity", lambda *a, **k: real(*a, **{**k, "max_iterations": 0}))
    why = emtc._continuity_verified(arm, direct, q_up, q_up, vl)
    assert isinstance(why, str) and "did not converge" in why


#: Panda-7 move 6 of ``benchmarks/near_min_time.py --arms panda --n 8`` (seed 0), URDF velocity limits.
PANDA_Q0 = [-0.34137660257731683, 0.8266952806983441, 0.8445715119589994, -0.2009383928988575, -1.5402694668763792,
            1.4532879987014542, 1.7096957144982396]
PANDA_QF = [1.8717047596985856, -1.710951451214094, 1.454560360982303, -0.10609733366394236, 1.8288407184438542,
            0.2826313946790645, 1.8905152552918199]


@pytest.mark.slow
def test_a_random_panda_move_is_verified_in_closed_loop():
    """Panda-7 move 6 (about 16 s): its mesh's torques, replayed open loop, end about 2 rad off the target
    (``resimulation_failed`` before the continuity polish). Polished, its replay still misses 1e-6 by the
    open loop's amplification, and under the tracking feedback it ends at rest at the target with
    corrections below 1e-9 of a bound, at the mesh value's t_f (no velocity bulge above 1e-3). Since the planner's
    kinematic motion (1.291918 s) the answer is ``local_optimum``: the mesh value, 0.47 % above it, fails the planner
    invariant, and the direct solve seeded from the planner's motion gets no lower; that motion is verified the
    same way."""
    from ocp.emtc import EmtcStatus, solve_emtc

    arm = load_arm("panda")
    r = solve_emtc(arm, PANDA_Q0, PANDA_QF, velocity_limits=True)
    assert r.status == EmtcStatus.LOCAL_OPTIMUM and r.found, r.message
    assert "exceeds the verified planner time" in r.message
    assert "its mesh torques, replayed open loop, end" in r.message and "tracking feedback" in r.message
    assert "closed loop" in r.terminal_error.integrator
    assert r.terminal_error.position <= 1e-6 and r.terminal_error.velocity <= 1e-6
    assert r.peak_torque_ratio <= 1.0 and r.peak_velocity_ratio <= 1.001
    fb = float(r.message.split("corrections at most ")[1].split(" ")[0])
    assert fb <= 1e-9
    assert r.tf == pytest.approx(r.direct_mesh[-1]["tf"], rel=1e-12)
