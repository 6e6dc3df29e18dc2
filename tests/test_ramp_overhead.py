"""``benchmarks/ramp_overhead.py`` and the ramp stage's helping signs, against closed forms."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

import pinocchio as pin
from znw_pin import load_arm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from ramp_overhead import main, ramp_terms, ramp_time  # noqa: E402

from ocp.near_min_time.ramps import helping_signs  # noqa: E402

from znw_pin.mass_matrix import mass_matrix  # noqa: E402


@pytest.mark.parametrize("name, kw", [("two_link_ibm7535", {}),
                                      ("ur5", {"joints": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]})])
def test_the_helping_signs_give_the_bottleneck_its_largest_acceleration_at_rest(name, kw) -> None:
    """q̈_b = (M⁻¹(τ − g))_b is linear in τ: over every sign choice within the bounds, none beats them."""
    arm = load_arm(name, **kw)
    model, data = arm.model, arm.model.createData()
    u = np.asarray(arm.effort_limit, float)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(np.maximum(arm.q_lower, -2.0), np.minimum(arm.q_upper, 2.0))
        b, sb = int(rng.integers(arm.n)), float(rng.choice([-1.0, 1.0]))
        m_inv = np.linalg.inv(mass_matrix(model, data, q))
        g = pin.rnea(model, data, q, np.zeros(arm.n), np.zeros(arm.n))

        def acc(signs):
            return sb * float((m_inv @ (np.asarray(signs) * u - g))[b])

        best = max(acc(s) for s in itertools.product((-1.0, 1.0), repeat=arm.n))
        assert acc(helping_signs(model, data, q, b, sb)) == pytest.approx(best, rel=1e-12, abs=1e-12)


def test_a_ramp_with_the_other_joint_locked_is_the_closed_form() -> None:
    """Horizontal 2R, the elbow held still: the shoulder turns as one rigid body, q̈_1 = τ_1/M_11(q_2), so it
    reaches v_max after v_max·M_11/τ_1, forward and backward in time alike."""
    arm = load_arm("two_link_ibm7535", velocity_limit=2.0)
    model, data = arm.model, arm.model.createData()
    u = np.asarray(arm.effort_limit, float)
    v_max = np.full(2, 2.0)
    q = np.array([0.3, 0.9])
    m11 = mass_matrix(model, data, q)[0, 0]
    exact = v_max[0] * m11 / u[0]
    for direction in (1.0, -1.0):
        t = ramp_time(model, data, q, 0, np.array([direction, 0.0]), u, v_max, True, direction, 1e-4)
        assert t == pytest.approx(exact, rel=1e-9)
    # free, the elbow's own bang changes the shoulder's acceleration: not the rigid-body time
    t_free = ramp_time(model, data, q, 0, np.array([1.0, 1.0]), u, v_max, False, 1.0, 1e-4)
    assert abs(t_free - exact) > 1e-3 * exact


def test_the_helping_ramps_are_the_shortest_of_the_three_on_a_coupled_arm() -> None:
    """UR5-3 with its URDF limits, a move whose elbow's own sign hinders the lift: the helping signs give the
    lift the shortest ramps, and every term is positive and finite."""
    from ocp.emtc import velocity_limit

    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    v_max = velocity_limit(arm)
    q0, qf = np.array([0.0, -1.0, 0.5]), np.array([0.2, 1.2, 0.9])
    b, t_v, terms = ramp_terms(arm, q0, qf, v_max, 1e-4)
    assert b == 1 and t_v == pytest.approx(2.2 / v_max[1])
    assert all(0.0 < x < 1.0 for x in terms.values())
    assert terms["help"] <= min(terms["locked"], terms["own"])


def test_bad_input_is_one_line_and_a_nonzero_exit(tmp_path, capsys) -> None:
    assert main(["--arm", "2r", "--bench", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("--bench:")
