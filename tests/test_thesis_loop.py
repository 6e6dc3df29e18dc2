"""Listing A.7's sampled decision loop (znw_pin.thesis_loop)."""
import numpy as np
import pytest

from znw_pin import load_arm
from znw_pin.thesis_loop import thesis_sampled_rollout, thesis_sampled_search


@pytest.fixture(scope="module")
def arm():
    return load_arm("one_link_horizontal")


def test_one_link_lands_on_exact_switch_within_resolution(arm):
    # I = 10 kg m^2: the one-sided 1e-4 rad arrival test fires ~14 ms before t = 2 s, where the
    # residual KE is ~1e-3 J, so A.7's Werror = 1e-4 only passes on a much finer grid; with
    # Werror = 1e-3 the first pass (step 0.01) accepts.
    r = thesis_sampled_search(arm, [1.0], [0.0], w_error=1e-3, max_halvings=0)
    assert r.accepted, r.message
    assert abs(r.switch_position[0] - 0.5) <= 0.01 + 1e-12
    assert abs(r.tf - 2.0) <= 0.02  # one-sided arrival band + Tstep
    assert r.tf % 1e-3 == pytest.approx(0.0, abs=1e-9) or r.tf % 1e-3 == pytest.approx(1e-3, abs=1e-9)
    assert np.all(r.kinetic_energy < 1e-3)


def test_one_sided_arrival_accepts_overshoot(arm):
    # never switching (qsw = qf): the link overshoots the target by far more than Xerror,
    # yet the one-sided test X - Xf < Xerror declares it arrived
    r = thesis_sampled_rollout(arm, [1.0], [0.0], [0.0])
    assert r.status == "arrived"
    assert r.final_q[0] < -1e-4
    assert np.isfinite(r.tf)


def test_switching_is_not_latched_and_times_out(arm):
    # switching too early: the link stops short, comes back above Xsw, re-accelerates...
    # never passes the arrival test and runs to Tstop
    r = thesis_sampled_rollout(arm, [1.0], [0.0], [0.6])
    assert r.status == "timeout"
    assert np.isnan(r.tf)
    assert r.final_q[0] > 1e-4
