"""The EMTC fast path (:mod:`ocp.fast_path`) and the bang-bang sensitivity refinement
(:mod:`ocp.bang_refine`): same extremals as the direct multi-start, verified the same way."""

from __future__ import annotations

import numpy as np
import pytest

from ocp.bang_refine import bang_bang_phases, refine_bang_bang
from ocp.emtc import build_problem, solve_emtc
from ocp.fast_path import bang_bang_plan_structure
from ocp.phase_simulation import simulate_phases
from ocp.pontryagin import check_pontryagin
from znw_pin import load_arm
from znw_pin.cases import load_cases


def test_bang_refine_one_link_closed_form() -> None:
    """Double integrator-like one link: -+ with the switch at t_f/2; from a perturbed seed."""
    arm = load_arm("one_link_horizontal")
    pr = build_problem(arm, [1.0], velocity_limits=False)
    ref = refine_bang_bang(arm.model, pr, bang_bang_plan_structure([[0.93]], ["-+"], 2.1))
    assert ref.found
    assert ref.tf == pytest.approx(2.0, rel=1e-9)
    assert ref.switching_times[0] == [pytest.approx(1.0, rel=1e-9)]
    assert ref.terminal_defect < 1e-9


def test_bang_phases_order_ties_by_joint() -> None:
    st = bang_bang_plan_structure([[0.5], [0.5, 0.8]], ["+-", "-+-"], 1.0)
    kinds, d, idx = bang_bang_phases(st)
    assert kinds == ["+-", "--", "-+", "--"]
    assert np.allclose(d, [0.5, 0.0, 0.3, 0.2])
    assert idx.tolist() == [[0, 0], [1, 0], [1, 1], [1, 2]]


def test_bang_refine_2r_matches_pontryagin() -> None:
    arm = load_arm("two_link_ibm7535")
    pr = build_problem(arm, [0.975, 0.0], velocity_limits=False)
    seed = bang_bang_plan_structure([[0.0284, 0.5694], [0.4517, 0.9703]], ["+-+", "-+-"], 1.0821)
    ref = refine_bang_bang(arm.model, pr, seed)
    assert ref.found and ref.patterns == ["+-+", "-+-"]
    assert ref.tf == pytest.approx(1.082149, abs=1e-6)
    motion = simulate_phases(arm.model, ref, pr.q0)
    pmp = check_pontryagin(arm.model, ref, pr.q0, arm.effort_limit, motion=motion)
    assert pmp.passed is True


def test_fast_path_taken_and_said_and_starts_force_the_multistart() -> None:
    arm = load_arm("two_link_ibm7535")
    fast = solve_emtc(arm, [0.975, 0.0])
    assert fast.found and fast.status == "solved" and fast.pmp_ok is True
    assert fast.message.startswith("fast path:") and "multi-start was skipped" in fast.message
    assert all(c.passed is not False for c in fast.invariants)
    assert fast.local_optima and fast.local_optima[0].tf == pytest.approx(fast.tf)
    full = solve_emtc(arm, [0.975, 0.0], starts=2)
    assert "fast path" not in full.message
    # same minimum time (this move has two extremals with equal t_f: the multi-start with 2 starts
    # may return the other one)
    assert full.tf == pytest.approx(fast.tf, rel=1e-9)


def test_fast_path_finds_the_thesis_2r_case4_minimum() -> None:
    """solve_multi's ZNW seed reaches the local extremal 1.620396 s here; its double-integrator seed
    the minimum 1.600571 s (as the direct multi-start): the fast path must keep the better one."""
    c = next(c for c in load_cases() if c.id == "two_link_case4")
    arm = load_arm(c.arm, gravity=c.gravity)
    r = solve_emtc(arm, c.q0, c.qf)
    assert r.found and r.pmp_ok is True
    assert r.tf == pytest.approx(1.600570786, abs=1e-6)
