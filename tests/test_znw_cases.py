"""Every thesis ZNW case: closed forms, re-simulation, and the printed values within the stated tolerances.

Tolerances and the reproduced/not-reproduced verdicts are stated and justified per case in
``urdf/cases.toml`` ([case.check]); this file only applies them.
"""

import numpy as np
import pinocchio as pin
import pytest

from znw_pin import ThesisSearchOptions, load_arm, simulate_policy, solve_znw
from znw_pin.arrival_band import band_entry_time
from znw_pin.cases import load_cases

CASES = load_cases()
IDS = [c.id for c in CASES]
_RESULTS: dict = {}


def _solve(case):
    if case.id not in _RESULTS:
        arm = load_arm(case.arm, gravity=case.gravity)
        _RESULTS[case.id] = (arm, solve_znw(arm, case.q0, case.qf, samples=200))
    return _RESULTS[case.id]


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_solves_and_resimulates(case):
    arm, r = _solve(case)
    assert r.status == "solved", r.message
    # at rest at the target, confirmed by the independent (Radau) re-simulation
    assert r.terminal_error.position < 1e-9 and r.terminal_error.velocity < 1e-9
    assert r.rollout_terminal_error.position < 1e-9 and r.rollout_terminal_error.velocity < 1e-9
    assert r.peak_torque_ratio <= 1.0 + 1e-9
    assert abs(r.details["resim_tf"] - r.tf) < 1e-8


@pytest.mark.parametrize("case", [c for c in CASES if c.check.get("double_integrator")], ids=lambda c: c.id)
def test_double_integrator_closed_form(case):
    arm, r = _solve(case)
    moving = np.abs(case.qf - case.q0) > 0
    assert moving.sum() == 1
    i = int(np.flatnonzero(moving)[0])
    # effective inertia of the moving joint with the others held (exact for these arms at the held configuration)
    M = pin.crba(arm.model, arm.new_data(), case.qf)
    J = M[i, i]  # held joints have q̈ = 0, so the moving joint sees M_ii (and h = 0 at rest of the others)
    tf = 2 * np.sqrt(abs(case.q0[i] - case.qf[i]) * J / arm.effort_limit[i])
    assert r.tf == pytest.approx(tf, rel=1e-6)
    assert r.switch_time[i] == pytest.approx(tf / 2, rel=1e-6)
    assert r.switch_position[i] == pytest.approx((case.q0[i] + case.qf[i]) / 2, abs=1e-9)


def test_vertical_switch_position_eq_4_48():
    for cid in ("one_link_vertical_case1", "one_link_vertical_case2"):
        case = next(c for c in CASES if c.id == cid)
        _, r = _solve(case)
        q0 = case.q0[0]
        assert r.switch_position[0] == pytest.approx(q0 / 2 + 5 * 9.8 * 0.3 * np.sin(q0) / (4 * 8.0), abs=1e-9)


def _band_entry_time(arm, case, switch_position, tol=1e-4):
    """Time at which our exact ZNW motion enters, for good, the thesis' 1e-4 arrival band of every joint."""
    return band_entry_time(arm, case.q0, case.qf, switch_position, tol)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_against_thesis(case):
    """Printed switch positions/times and t_f, within the tolerances stated in cases.toml."""
    arm, r = _solve(case)
    chk, th = case.check, case.znw
    # t_f band: [time our exact motion enters the thesis' 1e-4 arrival band, exact t_f] ± tf_band_abs
    lo = _band_entry_time(arm, case, r.switch_position) - chk["tf_band_abs"]
    hi = r.tf + chk["tf_band_abs"]
    in_band = lo <= th["tf"] <= hi
    assert in_band == chk.get("reproduced_tf", chk["reproduced"]), (case.id, th["tf"], lo, hi)
    repro_sw = chk.get("reproduced_switch_position", [True] * arm.n)
    for i in range(arm.n):
        p = th["switch_position"][i]
        if np.isfinite(p):
            ok = abs(r.switch_position[i] - p) <= chk["switch_position_abs"]
            assert ok == repro_sw[i], (case.id, i, r.switch_position[i], p)
            if repro_sw[i]:
                ts = th["switch_time"][i]
                if np.isfinite(ts):
                    assert abs(r.switch_time[i] - ts) <= chk["time_abs"], (case.id, i, r.switch_time[i], ts)


def test_two_link_case4_printed_switch_does_not_arrive():
    """The mechanism behind the one large disagreement: the printed link-1 switch stops link 1 short."""
    case = next(c for c in CASES if c.id == "two_link_case4")
    arm, r = _solve(case)
    rp = simulate_policy(arm, case.q0, case.qf, np.array(case.znw["switch_position"]))
    assert rp.arrival_kind[0] == "stopped"
    assert 0.02 < abs(rp.final_q[0]) < 0.03
    # lower bound on any ZNW t_f once link 2 is held at 0: link 1 alone as a double integrator
    M = pin.crba(arm.model, arm.new_data(), np.zeros(2))
    assert 2 * np.sqrt(0.8 * M[0, 0] / 3.9) > case.znw["tf"] + 0.1


def test_thesis_search_1e4_arrival_shortens_tf():
    """The thesis' search (listing A.7) on a grid-aligned case: with a work test loose enough to admit
    the kinetic energy left at the 1e-4 arrival, it accepts the exact switch 0.5 rad and reports the
    1e-4-arrival time 2 - sqrt(2e-4) s instead of 2 s: the 1e-4 test alone shortens t_f by 14 ms."""
    arm = load_arm("one_link_horizontal")
    r = solve_znw(arm, [1.0], [0.0], method="thesis", trajectory=False,
                  thesis=ThesisSearchOptions(work_tol=2e-3, max_rollouts=80))
    assert r.status == "solved" and r.switch_position[0] == pytest.approx(0.5, abs=1e-12)
    assert r.tf == pytest.approx(2.0 - np.sqrt(2e-4), abs=1e-9)  # 1 rad/s² deceleration
    assert r.details["thesis_passes"][0]["step"] == 0.01


def test_thesis_search_with_printed_tolerances_fails_within_budget():
    """With the printed work tolerance (1e-4 J) the 1e-4 arrival leaves 1e-3 J on the 10 kg·m² link:
    the accepted window of switching positions is ~5e-6 rad wide, and the search reports failure."""
    arm = load_arm("one_link_horizontal")
    r = solve_znw(arm, [1.0], [0.0], method="thesis", trajectory=False,
                  thesis=ThesisSearchOptions(work_tol=1e-4, max_rollouts=60))
    assert r.status == "no_solution" and not r.found
    assert "60 rollouts" in r.message and r.n_rollouts == 60
