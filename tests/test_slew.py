"""Slew-rate ZNW (znw_pin.slew): the compiled RK4 rollout against the event-located DOP853 one, solves verified
by the independent Radau re-simulation at three rates (against the closed form of the rate-limited double
integrator), from a nearby start, by the continuation fallback; the motion within the actuator's bounds; bad
inputs."""

from __future__ import annotations

import numpy as np
import pytest

from znw_pin import load_arm
from znw_pin.exceptions import ZnwError
from znw_pin import slew
from znw_pin.slew import (SlewZnwResult, _fast_rollout, rate_limited_double_integrator, simulate_slew_policy,
                          slew_znw_trajectory, solve_slew_znw)

Q0, QF = np.array([0.975, 0.0]), np.zeros(2)
#: 2R case 1, rates (R, 10 R) N·m/s: switching and final-ramp positions of joint 1 and t_f (solved, Radau 1e-15)
SOLVED = {1000.0: (0.52867878, 0.00030728, 1.17509368), 250.0: (0.63806582, 0.00491646, 1.25416224),
          100.0: (0.79847307, 0.03072785, 1.42668623)}


@pytest.fixture(scope="module")
def arm():
    return load_arm("two_link_ibm7535")


@pytest.mark.parametrize("calls", [False, True])
def test_compiled_slew_step_equals_the_vm_step_to_the_bit(arm, calls):
    """Compiled for a larger arm (UR5-3): an MX graph calling the masked ABA and one hold function per
    joint (its mask entry a constant 0, folded as in the VM's SX); for a thesis arm, inlined; the VM:
    everything inlined in SX. The same bits."""
    if calls:
        arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    assert slew._calls(arm.model) == calls
    eng = slew._engine(arm.model)
    if eng.backend != "c":
        pytest.skip("no C compiler")
    vm_step, vm_hold = slew._SlewEngine._functions(arm.model)
    rng = np.random.default_rng(4)
    for _ in range(50):
        y = rng.normal(size=3 * arm.n)
        p = np.concatenate([(rng.random(arm.n) > 0.4).astype(float), rng.choice([-1.0, 0.0, 1.0], arm.n),
                            100.0 * rng.random(arm.n)])
        h = 1e-2 * rng.random()
        yn, hn = eng.step(y, h, p)
        want_y, want_h = (np.array(r).ravel() for r in vm_step(y, h, p))
        assert np.array_equal(yn, want_y) and np.array_equal(hn, want_h)
        assert np.array_equal(eng.hold(y, p), np.array(vm_hold(y, p)).ravel())


def test_bad_rate_is_a_clear_error(arm):
    with pytest.raises(ZnwError, match="rate"):
        solve_slew_znw(arm, Q0, QF, [0.0, 1.0])
    with pytest.raises(ZnwError, match="steps"):
        solve_slew_znw(arm, Q0, QF, 250.0, steps=3)
    with pytest.raises(ZnwError, match="continuation"):
        solve_slew_znw(arm, Q0, QF, 250.0, continuation=1.0)


def test_rollout_ramps_respect_the_rate(arm):
    r = simulate_slew_policy(arm, Q0, QF, np.array([0.6380658197108593, 0.0]), np.array([0.004916456232506994, 0.0]),
                             np.array([250.0, 2500.0]), 6.0)
    assert r.status == "arrived"
    # the switch is a ramp: 2·25 N·m at 250 N·m/s after the switch, then the final ramp of 0.1 s
    assert r.final_ramp_time[0] - r.switch_time[0] > 0.2
    assert np.max(np.abs(r.q - QF)) < 1e-6 and np.max(np.abs(r.v)) < 1e-5


@pytest.mark.parametrize("rate", [1000.0, 100.0])
def test_fast_rollout_matches_dop853(arm, rate):
    qsw, qr, tf = SOLVED[rate]
    args = (arm, Q0, QF, np.array([qsw, 0.0]), np.array([qr, 0.0]), np.array([rate, 10 * rate]), 8.0)
    ref = simulate_slew_policy(*args)
    fast = _fast_rollout(*args, 1.15 / 40)
    assert ref.status == fast.status == "arrived"
    assert abs(fast.tf - ref.tf) < 1e-9 and abs(fast.tf - tf) < 1e-6
    assert np.allclose(fast.q, ref.q, atol=1e-9) and np.allclose(fast.v, ref.v, atol=1e-8)
    assert np.allclose(fast.switch_time, ref.switch_time, atol=1e-9, equal_nan=True)


def test_stop_before_final_ramp_position_starts_the_final_ramp(arm):
    # qr behind the point where the joint stops: the final ramp starts at the stop (no reversal, no timeout)
    args = (arm, Q0, QF, np.array([0.6, 0.0]), np.array([-0.05, 0.0]), np.array([250.0, 2500.0]), 8.0)
    for r in (simulate_slew_policy(*args), _fast_rollout(*args, 1.15 / 40)):
        assert r.status == "arrived" and np.isfinite(r.final_ramp_time[0])


def test_one_stage_solve_from_a_nearby_start_is_verified(arm):
    qsw, qr, _ = SOLVED[250.0]
    start = SlewZnwResult("solved", True, np.nan, np.nan, np.array([250.0, 2500.0]), np.array([qsw + 2e-3, np.nan]),
                          np.array([qr - 1e-3, np.nan]), 0.0, 0.0, 0.0, 0.0, 0.0)
    r = solve_slew_znw(arm, Q0, QF, [250.0, 2500.0], start=start)
    assert r.found and r.stages == 1 and r.verify_error < 1e-8 and r.verify_velocity < 1e-8
    assert abs(r.switch_position[0] - qsw) < 1e-6 and r.tf > r.tf_step


@pytest.mark.parametrize("rate", [1000.0, 250.0, 100.0])
def test_slew_znw_three_rates_verified(arm, rate):
    r = solve_slew_znw(arm, Q0, QF, [rate, 10 * rate])
    qsw, qr, tf = SOLVED[rate]
    assert r.found and r.verify_error < 1e-8 and r.verify_velocity < 1e-8 and r.verifier == "Radau"
    assert abs(r.tf - tf) < 1e-6 and abs(r.switch_position[0] - qsw) < 1e-6 and abs(r.final_ramp_position[0] - qr) < 1e-6
    assert r.tf > r.tf_step  # ramps cost time
    # joint 1 alone against a held joint 2 is a constant inertia without gravity: the closed form
    D, A = 0.975, 4 * 0.975 / r.tf_step**2
    c = rate_limited_double_integrator(D, A, 25.0 / rate)
    assert abs(r.tf - c["tf"]) < 1e-8 and abs(r.final_ramp_position[0] - c["final_ramp_distance"]) < 1e-8
    assert r.stages == 1  # the shifted step answer is close enough for one hybr solve


def test_no_usable_guess_falls_back_to_continuation(arm, monkeypatch):
    good = slew._guess

    def poor_at_low_rates(step, q0, qf, moving, lim, rate):  # no usable guess at the target rate
        return np.full(2, np.nan) if rate[0] < 500 else good(step, q0, qf, moving, lim, rate)

    monkeypatch.setattr(slew, "_guess", poor_at_low_rates)
    r = solve_slew_znw(arm, Q0, QF, [100.0, 1000.0])
    qsw, qr, tf = SOLVED[100.0]
    assert r.stages > 1 and r.found and abs(r.tf - tf) < 1e-6 and abs(r.switch_position[0] - qsw) < 1e-6


@pytest.mark.parametrize("q0", [[0.975, -1.0], [1.5, 1.0]])
def test_two_moving_joints_verified(arm, q0):
    # an event crossing twice inside a step (joint 2 passing qr, stopping, coming back) is located
    r = solve_slew_znw(arm, q0, QF, [1000.0, 10000.0])
    assert r.found and r.verify_error < 1e-6 and r.verify_velocity < 1e-5 and r.tf > r.tf_step
    assert np.all(np.isfinite(r.switch_position)) and np.all(np.isfinite(r.final_ramp_position))


def test_trajectory_respects_the_actuator(arm):
    qsw, qr, tf = SOLVED[250.0]
    r = solve_slew_znw(arm, Q0, QF, [250.0, 2500.0])
    t, q, v, tau = slew_znw_trajectory(arm, Q0, QF, r)
    assert t[0] == 0.0 and abs(t[-1] - r.tf) < 1e-12 and np.all(np.diff(t) > 0)
    assert np.max(np.abs(q[-1] - QF)) < 1e-9 and np.max(np.abs(v[-1])) < 1e-9
    assert np.all(np.abs(tau) <= arm.effort_limit * (1 + 1e-12))
    assert np.all(np.abs(np.diff(tau, axis=0)) / np.diff(t)[:, None] <= np.array([250.0, 2500.0]) * (1 + 1e-6))


def test_held_joint_pushed_faster_than_its_rate_is_a_status(arm):
    # joint 2 moves, joint 1 held: its holding torque follows M12·q̈2, i.e. ~M12/M22 = 2.66 x joint 2's rate
    r = solve_slew_znw(arm, [0.0, 0.3], QF, [250.0, 250.0])
    assert r.status == "rate_limit_exceeded" and not r.found and "q1" in r.message
    assert 2.5 < r.peak_rate_ratio < 2.8 and r.peak_torque_ratio <= 1 + 1e-9
    ok = solve_slew_znw(arm, [0.0, 0.3], QF, [2500.0, 250.0])  # joint 1 rate 10x: within
    assert ok.found and ok.peak_rate_ratio <= 1 + 1e-6 and abs(ok.tf - r.tf) < 1e-12


def test_held_joint_over_its_torque_bound_is_a_status(arm):
    r = solve_slew_znw(arm, [0.0, 0.975], QF, [2500.0, 250.0])
    assert r.status == "holding_torque_exceeded" and not r.found and r.peak_torque_ratio > 1.05 and "q1" in r.message
