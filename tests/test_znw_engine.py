"""The fast ZNW engine: locked-joint ABA against Pinocchio, closed forms, re-simulation, re-planning."""

import numpy as np
import pinocchio as pin
import pytest

from znw_pin import holding_torque, load_arm, solve_znw
from znw_pin.compiled import INLINE_MAX_INSTRUCTIONS, compiled_dynamics, masked_aba
from znw_pin.replan import replan

UR5_3 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]


@pytest.mark.parametrize("spec", ["two_link_ibm7535", "ur5"])
def test_masked_aba_matches_pinocchio_holding(spec):
    arm = load_arm(spec)
    f = masked_aba(arm.model)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, v, tau = rng.normal(size=(3, arm.n))
        w = (rng.random(arm.n) > 0.4).astype(float)
        held = w == 0
        a = np.array(f(q, v, tau, w)).ravel()
        full = holding_torque(arm.model, arm.new_data(), q, v, held, tau)
        ref = pin.aba(arm.model, arm.new_data(), q, v, full)
        assert np.allclose(a, np.where(held, 0.0, ref), atol=1e-10)


@pytest.mark.parametrize("spec,calls", [("two_link_ibm7535", False), ("ur5-3", True)])
def test_compiled_step_equals_the_vm_step_to_the_bit(spec, calls):
    """The compiled engine of a larger arm calls the masked ABA and RNEA from an MX graph (one copy of
    each in the C), a thesis arm's inlines them; the VM inlines them in SX: the same operations in the
    same order, so the same bits."""
    arm = load_arm("ur5", joints=UR5_3) if spec == "ur5-3" else load_arm(spec)
    assert (masked_aba(arm.model).n_instructions() > INLINE_MAX_INSTRUCTIONS) == calls
    c = compiled_dynamics(arm.model)
    if c.backend != "c":
        pytest.skip("no C compiler")
    vm = compiled_dynamics(arm.model, compile=False)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.normal(size=2 * arm.n)
        p = np.concatenate([5.0 * rng.normal(size=arm.n), (rng.random(arm.n) > 0.4).astype(float)])
        h = 1e-2 * rng.random()
        for got, want in zip(c.step(x, h, p), vm.step(x, h, p)):
            assert np.array_equal(got, want)
        assert np.array_equal(c.dyn(x, p)[0], vm.dyn(x, p)[0])


def test_one_link_closed_form():
    arm = load_arm("one_link_horizontal") if False else None  # noqa: F841 - placeholder name guard
    from znw_pin.cases import load_cases

    case = next(c for c in load_cases() if c.id == "one_link_horizontal_sim1")
    arm = load_arm(case.arm, gravity=case.gravity)
    r = solve_znw(arm, case.q0, case.qf, trajectory=False)
    M = pin.crba(arm.model, arm.new_data(), case.q0)[0, 0]
    tf = 2 * np.sqrt(M * abs(case.qf[0] - case.q0[0]) / arm.effort_limit[0])
    assert r.status == "solved"
    assert r.tf == pytest.approx(tf, rel=1e-8)
    assert r.terminal_error.position < 1e-9


def test_fast_equals_scipy_engine_2r():
    arm = load_arm("two_link_ibm7535")
    a = solve_znw(arm, [0.76, 0.2618], trajectory=False)
    b = solve_znw(arm, [0.76, 0.2618], trajectory=False, engine="scipy")
    assert a.status == b.status == "solved"
    assert np.allclose(a.switch_position, b.switch_position, atol=1e-9)
    assert a.tf == pytest.approx(b.tf, abs=1e-9)
    assert a.velocity_limit == [100.0, 100.0] or all(x is not None for x in a.velocity_limit)
    assert a.cruise == [None, None]


def test_replan_from_moving_state_reaches_rest():
    arm = load_arm("two_link_ibm7535")
    r = solve_znw(arm, [0.76, 0.2618], trajectory=True)
    k = np.searchsorted(r.trajectory.t, 0.1)
    q, v = r.trajectory.q[k] + 1e-3, r.trajectory.v[k]
    rp = replan(arm, q, v, r, resimulate=True)
    assert rp.status == "solved", rp.message
    assert rp.terminal_error.position < 1e-8 and rp.terminal_error.velocity < 1e-6


def test_ur5_velocity_limits_reported():
    arm = load_arm("ur5")
    r = solve_znw(arm, [0, -1, 1, 0, 0, 0], [1, -0.5, 0.3, 0.5, 0.5, 0.5], trajectory=False)
    assert r.status in ("solved", "holding_torque_exceeded", "cruise_torque_exceeded")
    assert any(c is not None for c in r.cruise)  # the wrists cruise at their URDF limits
    if r.status != "solved":
        v = r.details["violation"]
        assert v["ratio"] > 1.0 and v["joint"] in arm.joint_names
    d = r.to_dict()
    assert "velocity_limit" in d["joints"][0] and "cruise" in d["joints"][0]


def test_ur5_root_census_is_opt_in_and_keeps_the_answer():
    """Six unknowns: the default search stops at the first root and says uniqueness was not searched;
    ``all_roots=True`` spends more rollouts on a Halton multi-start, returns the fastest admissible root
    (here the same one: no other set was found) and says the census ran."""
    arm = load_arm("ur5")
    q0, qf = [0, -1, 1, 0, 0, 0], [1, -0.5, 0.3, 0.5, 0.5, 0.5]
    a = solve_znw(arm, q0, qf, trajectory=False, resimulate=False)
    b = solve_znw(arm, q0, qf, trajectory=False, resimulate=False, all_roots=True)
    assert a.details["root_search"]["uniqueness"] == "not searched"
    assert b.details["root_search"]["uniqueness"] == "sampled census"
    assert b.details["root_search"]["local_starts"] > a.details["root_search"]["local_starts"]
    assert b.details["n_roots"] >= 1 and b.status == a.status
    if b.details["n_roots"] == 1:
        assert b.tf == pytest.approx(a.tf, abs=1e-9)
    else:
        assert b.tf <= a.tf + 1e-9 or b.status != "solved"
    # three unknowns are always scanned
    arm3 = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    c = solve_znw(arm3, [0.8, -0.6, 0.7], [0, 0, 0], trajectory=False, resimulate=False)
    assert c.details["root_search"]["uniqueness"] == "grid scan"
