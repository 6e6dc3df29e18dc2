"""The near-minimum-time planner (``solve_multi``, ``method: "multi"``): real properties on the thesis arms."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from ocp import solve_multi
from ocp.near_min_time import BangBangPlan, MultiStatus
from ocp.near_min_time.planner import simulate_plan
from znw_pin import load_arm, solve_znw
from znw_pin.cases import get_case
from znw_app.cli import main

#: two_link_case1 (q0 = [0.975, 0] -> 0): EMTC and ZNW t_f, s (README / reports/thesis).
EMTC_TF_2R1 = 1.082149
ZNW_TF_2R1 = 1.149822


def _assert_verified(r, arm) -> None:
    assert r.found and r.status == MultiStatus.SOLVED, r.message
    te = r.terminal_error
    assert te is not None and te.position <= 1e-6 and te.velocity <= 1e-6
    # bang-bang: every joint at its bound, never above
    assert r.peak_torque_ratio == pytest.approx(1.0)
    plan = BangBangPlan(np.array([1.0 if p[0] == "+" else -1.0 for p in r.patterns]),
                        [np.asarray(s) for s in r.switch_times], r.tf)
    _bounds, tau = plan.phases(arm.effort_limit)
    assert np.all(np.abs(tau) <= arm.effort_limit * (1 + 1e-12))
    assert plan.patterns() == r.patterns


def test_one_link_horizontal_closed_form() -> None:
    arm = load_arm("one_link_horizontal")
    r = solve_multi(arm, [1.0], [0.0])
    inertia = pin.crba(arm.model, arm.new_data(), np.array([1.0]))[0, 0]
    tf = 2.0 * math.sqrt(1.0 * inertia / arm.effort_limit[0])
    _assert_verified(r, arm)
    assert r.tf == pytest.approx(tf, rel=1e-8)
    assert r.patterns == ["-+"] and r.switch_times[0] == pytest.approx([tf / 2], rel=1e-7)


@pytest.mark.parametrize("case_id", ["one_link_vertical_case1", "one_link_vertical_case2"])
def test_one_link_vertical_equals_closed_form(case_id: str) -> None:
    """With gravity the one-switch law is exact (the thesis' closed form); the planner finds it."""
    case = get_case(case_id)
    arm = load_arm(case.arm, gravity=case.gravity)
    z = solve_znw(arm, case.q0, case.qf)
    r = solve_multi(arm, case.q0, case.qf)
    _assert_verified(r, arm)
    assert r.tf == pytest.approx(z.tf, rel=1e-7)
    assert r.patterns == ["-+"]
    assert r.switch_times[0] == pytest.approx([z.switch_time[0]], abs=1e-6)


def test_two_link_case1_reaches_emtc() -> None:
    arm = load_arm("two_link_ibm7535")
    r = solve_multi(arm, [0.975, 0.0], [0.0, 0.0])
    _assert_verified(r, arm)
    assert r.tf <= ZNW_TF_2R1
    assert r.tf <= 1.01 * EMTC_TF_2R1
    assert r.tf == pytest.approx(EMTC_TF_2R1, abs=2e-6)  # the EMTC optimum itself
    assert r.patterns == ["+-+", "-+-"]
    assert r.pmp is not None and r.pmp["passed"] is True
    # the independent re-simulation, from the reported instants, ends at rest at the target
    plan = BangBangPlan(np.array([1.0, -1.0]), [np.asarray(s) for s in r.switch_times], r.tf)
    m = simulate_plan(arm, plan, np.array([0.975, 0.0]))
    assert np.max(np.abs(m.end_state)) < 1e-6


def test_holding_torque_exceeded_move_gets_verified_answer() -> None:
    """ZNW needs a holding torque above the bound here; EMTC: 1.326017 s (+-+/-+-)."""
    arm = load_arm("two_link_ibm7535")
    q0 = [0.5478467492858172, -0.9208531449445188]
    qf = [-1.8361059042552212, -1.9338894578858836]
    z = solve_znw(arm, q0, qf, trajectory=False)
    assert z.status == "holding_torque_exceeded"
    r = solve_multi(arm, q0, qf)
    _assert_verified(r, arm)
    assert r.tf <= 1.01 * 1.3260170
    assert r.znw_status == "holding_torque_exceeded"


def test_result_envelope_and_cli(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["solve", "two_link_ibm7535", "--q0", "0.76", "0.2618", "--method", "multi", "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "multi" and d["status"] == "solved" and d["found"] is True
    assert d["schema_version"] == 2 and d["peak_torque_ratio"] == pytest.approx(1.0)
    assert d["tf"] == pytest.approx(1.005388, abs=2e-6)  # EMTC of two_link_case2
    for j in d["joints"]:
        assert len(j["switch_times"]) == len(j["switch_positions"]) == len(j["pattern"]) - 1
    assert {"znw_status", "znw_tf", "n_rollouts", "structures", "pmp"} <= set(d["multi"])
    rc = main(["solve", "two_link_ibm7535", "--q0", "0.76", "0.2618", "--method", "multi"])
    assert rc == 0 and "multi" in capsys.readouterr().out


def test_rest_move_is_trivial() -> None:
    arm = load_arm("rp_set1")
    r = solve_multi(arm, [0.2, 0.3], [0.2, 0.3])
    assert r.found and r.tf == 0.0
