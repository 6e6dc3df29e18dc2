"""``benchmarks/bottleneck_ramps.py``: its ramp times in closed form, its planner samples, bad input."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from bottleneck_ramps import ON_LIMIT, _planner_samples, _ramp_times, gentle_profile, kinematic_transfer, main  # noqa: E402

from ocp import solve_multi  # noqa: E402
from ocp.emtc import velocity_limit  # noqa: E402
from znw_pin import load_arm  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(up=st.floats(0.01, 1.0), cruise=st.floats(0.0, 2.0), down=st.floats(0.01, 1.0), vmax=st.floats(0.1, 10.0),
       sign=st.sampled_from([-1.0, 1.0]))
def test_ramp_times_of_a_trapezoid_are_its_closed_form(up, cruise, down, vmax, sign) -> None:
    """A trapezoidal speed (linear to ``vmax`` in ``up``, held for ``cruise``, linear to 0 in ``down``): it first
    reaches ON_LIMIT·vmax at ON_LIMIT·up, last leaves it ON_LIMIT·down before the end, and is on it for
    ``cruise + (1 − ON_LIMIT)(up + down)``; each to the sampling step (a sample at either side of a crossing)."""
    tf = up + cruise + down
    t = np.linspace(0.0, tf, 20001)
    v = sign * vmax * np.clip(np.minimum(t / up, (tf - t) / down), 0.0, 1.0)
    a, b, on = _ramp_times(t, v, vmax)
    dt = t[1] - t[0]
    assert a == pytest.approx(ON_LIMIT * up, abs=1.5 * dt)
    assert b == pytest.approx(ON_LIMIT * down, abs=1.5 * dt)
    assert on == pytest.approx(cruise + (1.0 - ON_LIMIT) * (up + down), abs=3 * dt)


def test_ramp_times_of_a_motion_below_the_limit_are_nan_with_no_time_on_it() -> None:
    t = np.linspace(0.0, 1.0, 101)
    a, b, on = _ramp_times(t, 0.5 * np.sin(np.pi * t), 1.0)
    assert np.isnan(a) and np.isnan(b) and on == 0.0


def test_planner_samples_are_its_motion_at_rest_at_both_ends_within_the_limits() -> None:
    """Move 1 of the UR5-3 benchmark (the elbow on its velocity limit): the sampled re-simulation starts and ends at
    rest (to 1e-6 rad/s), stays within every velocity limit, and spends time on the elbow's."""
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0, qf = np.array([0.4265431, 0.91798624, 0.17449997]), np.array([1.7402897, 1.26341422, -1.989046])
    m = solve_multi(arm, q0, qf)
    assert m.found
    t, v = _planner_samples(arm, m, q0, samples=801)
    vmax = velocity_limit(arm)
    assert t[0] == 0.0 and t[-1] == pytest.approx(m.tf, rel=1e-12)
    assert np.max(np.abs(v[0])) < 1e-6 and np.max(np.abs(v[-1])) < 1e-6
    assert np.all(np.abs(v) <= vmax * (1.0 + 1e-6))
    assert _ramp_times(t, v[:, 2], float(vmax[2]))[2] > 0.25 * m.tf


def test_missing_moves_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    assert main(["--moves", str(tmp_path)]) == 2
    err = capsys.readouterr()
    assert err.out == "" and err.err.count("\n") == 1 and "--moves" in err.err


@settings(max_examples=80, deadline=None)
@given(d=st.floats(-2.0, 2.0), T=st.floats(0.1, 2.0), vmax=st.floats(0.5, 5.0))
def test_gentle_profile_from_rest_to_rest_is_the_triangle(d, T, vmax) -> None:
    """From rest to rest the smallest constant acceleration covering d in T is the triangle: peak speed 2d/T,
    acceleration 4|d|/T², each transition T/2 (where 2|d|/T is within 0.999 vmax)."""
    assume(abs(d) > 1e-3 and 2.0 * abs(d) / T <= 0.99 * vmax)
    vc, acc, t1, t2 = gentle_profile(0.0, 0.0, d, T, vmax)
    assert vc == pytest.approx(2.0 * d / T, rel=1e-9)
    assert acc == pytest.approx(4.0 * abs(d) / T ** 2, rel=1e-9)
    assert t1 == pytest.approx(T / 2, rel=1e-9) and t2 == pytest.approx(T / 2, rel=1e-9)


@settings(max_examples=80, deadline=None)
@given(va=st.floats(-1.0, 1.0), vd=st.floats(-1.0, 1.0), d=st.floats(-1.5, 1.5), T=st.floats(0.2, 2.0))
@example(va=1.0, vd=1.0, d=0.0, T=1.0)  # (found by hypothesis: out of reach on the lower bound's side)
def test_gentle_profile_covers_its_distance_within_the_speed_bound(va, vd, d, T) -> None:
    """Its transitions span T, its middle speed is within 0.999 vmax, and the distance it covers (the two
    trapezoids' areas) is d wherever d is in reach; otherwise its middle speed is at the bound on d's side and it
    falls short of d on that side (e.g. from and to the limit with d = 0: it cannot turn back far enough)."""
    vc, acc, t1, t2 = gentle_profile(va, vd, d, T, 1.0)
    assert t1 + t2 == pytest.approx(T, rel=1e-9, abs=1e-12) and abs(vc) <= 0.999 + 1e-12
    covered = 0.5 * (va + vc) * t1 + 0.5 * (vc + vd) * t2
    if abs(abs(vc) - 0.999) > 1e-9:
        assert covered == pytest.approx(d, abs=1e-9)
    elif vc > 0.0:
        assert covered <= d + 1e-9
    else:
        assert covered >= d - 1e-9


def test_kinematic_transfer_ends_at_the_down_ramp_within_the_limits() -> None:
    """UR5-3 move 1's ramps: the kinematic transfer ends at the down-ramp's start (to 1e-12), within every speed and
    position limit, its peak torques finite and positive (gravity acts on the lift)."""
    from ocp.near_min_time.nlp import StructureProblem
    from ocp.near_min_time.ramps import ramps
    from ocp.near_min_time.shooting import Shooter

    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0, qf = np.array([0.4265431, 0.91798624, 0.17449997]), np.array([1.7402897, 1.26341422, -1.989046])
    vm = velocity_limit(arm)
    prob = StructureProblem(Shooter.for_model(arm.model, 0.9 / 30), q0, qf, np.asarray(arm.effort_limit, float), vm,
                            np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), 0.9, np.isfinite(vm))
    rp = ramps(prob, arm.model)
    tq, sp, miss, over = kinematic_transfer(arm, rp, vm, samples=201)
    assert miss < 1e-12 and over == 0.0
    assert np.all(sp <= 1.0 + 1e-12) and np.all(np.isfinite(tq)) and np.all(tq > 0.0)
