"""Slew-rate ZNW (znw_pin.slew): a solved answer re-simulated by an independent integrator, and bad rates."""

from __future__ import annotations

import numpy as np
import pytest

from znw_pin import load_arm
from znw_pin.exceptions import ZnwError
from znw_pin.slew import simulate_slew_policy, solve_slew_znw


def test_bad_rate_is_a_clear_error():
    arm = load_arm("two_link_ibm7535")
    with pytest.raises(ZnwError, match="rate"):
        solve_slew_znw(arm, [0.975, 0], [0, 0], [0.0, 1.0])


def test_rollout_ramps_respect_the_rate():
    arm = load_arm("two_link_ibm7535")
    q0, qf = np.array([0.975, 0.0]), np.zeros(2)
    r = simulate_slew_policy(arm, q0, qf, np.array([0.6380658197108593, 0.0]), np.array([0.004916456232506994, 0.0]),
                             np.array([250.0, 2500.0]), 6.0)
    assert r.status == "arrived"
    # the switch is a ramp: 2·25 N·m at 250 N·m/s after the switch, then the final ramp of 0.1 s
    assert r.final_ramp_time[0] - r.switch_time[0] > 0.2
    assert np.max(np.abs(r.q - qf)) < 1e-6 and np.max(np.abs(r.v)) < 1e-5


@pytest.mark.slow
def test_slew_znw_solved_and_verified_by_radau():
    arm = load_arm("two_link_ibm7535")
    r = solve_slew_znw(arm, [0.975, 0], [0, 0], [250.0, 2500.0])
    assert r.found and r.verify_error < 1e-8 and r.verify_velocity < 1e-8
    assert r.tf > r.tf_step  # ramps cost time
