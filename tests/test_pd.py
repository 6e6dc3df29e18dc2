"""Saturated PD baseline (znw_pin.pd): closed forms, torque bounds, settling criteria, the thesis PD row.

Thesis Table 6.2 / Sec. 6.4.1 (two_link_ibm7535, q0 = (0.975, 0) -> (0, 0), KP = (25.6, 300), KD = (27, 100))
prints t_fPD = 3.8865 s for both links without stating how "settled" was decided. Measured here with
this model and these gains (never saturated: |u1(0)| = 25.6·0.975 = 24.96 < 25 N·m):

    criterion                                   q1 [s]    q2 [s]    t_f [s]
    first entry |q - qf| <= 1e-4 rad            3.89684   0         6.27687 (both inside at once)
    first entry |q - qf| <= 1e-3 rad            3.70464   0         3.70464
    first entry |q - qf| <= 2 % of 0.975 rad    2.80366   0         2.80366
    stay        |q - qf| <= 1e-4 rad            6.27687   4.24626   6.27687
    stay  1e-4 rad and |q̇| <= 1e-3 rad/s (default)  6.27687   4.24626   6.27687
    stay  1e-4 rad and |q̇| <= 1e-4 rad/s        6.62905   4.63760   6.62905
    stay        |q - qf| <= 1e-3 rad            3.70464   2.84260   3.70464
    stay  1e-3 rad and |q̇| <= 1e-3 rad/s        4.22013   3.10210   4.22013
    stay        |q - qf| <= 2 % of 0.975 rad    2.80366   0         2.80366
    stay        |q - qf| <= 5 % of 0.975 rad    2.37347   0         2.37347

No tested criterion gives 3.8865 s. The nearest is link 1's first entry into the thesis' own 1e-4 rad
arrival band (listing A.10 ``error=0.0001``), 3.89684 s, 0.0103 s (0.27 %) later than printed. The
thesis' literal test ``abs(Q<=error)`` (a signed Q <= 1e-4, because q2 < 0 then) also gives 3.8968 s.
A stay-in position band cannot give 3.8865 s for any tolerance: link 1 overshoots to −6.97e-4 rad at 4.51 s,
so its stay time jumps from 3.758 s (tol ≥ 6.97e-4) to ≥ 4.55 s (tol < 6.97e-4). First entry at
3.8865 s needs a band of 1.365e-4 rad (|q1(3.8865)|), which is not a round tolerance.
"""

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from znw_pin import ConfigurationError, load_arm
from znw_pin.pd import PdResult, PdStatus, evaluate_settling, simulate_pd
from znw_pin.result import SCHEMA_VERSION

THESIS_Q0 = (0.975, 0.0)
THESIS_KP = (25.6, 300.0)
THESIS_KD = (27.0, 100.0)
THESIS_TF_PD = 3.8865  # printed, Table 6.2


@pytest.fixture(scope="module")
def ibm():
    return load_arm("two_link_ibm7535")


@pytest.fixture(scope="module")
def thesis_pd(ibm):
    return simulate_pd(ibm, THESIS_Q0, None, THESIS_KP, THESIS_KD)


# --- closed forms on the 1-DoF horizontal arm (J = 10 kg m², |tau| <= 10 N·m) -------------------


def _oscillator(e0, v0, s, J, kp, kd):
    """Underdamped J ë + kd ė + kp e = 0 from (e0, v0): (e, ė) at times s after the start."""
    wn = math.sqrt(kp / J)
    zeta = kd / (2 * math.sqrt(kp * J))
    assert zeta < 1
    sig, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    A, B = e0, (v0 + sig * e0) / wd
    ex = np.exp(-sig * s)
    e = ex * (A * np.cos(wd * s) + B * np.sin(wd * s))
    v = ex * ((-sig * A + wd * B) * np.cos(wd * s) + (-sig * B - wd * A) * np.sin(wd * s))
    return e, v


def _last_exit(f, t0, t1, n=200001):
    """Last root of a band-violation function f (> 0 outside) on [t0, t1], by dense sampling + Brent."""
    t = np.linspace(t0, t1, n)
    g = f(t)
    assert g[-1] < 0
    k = np.flatnonzero(g > 0)[-1]
    return brentq(f, t[k], t[k + 1], xtol=1e-13)


def test_one_dof_linear_matches_damped_oscillator():
    arm = load_arm("one_link_horizontal")
    J = float(pin.crba(arm.model, arm.new_data(), np.zeros(1))[0, 0])
    assert J == pytest.approx(10.0) and arm.effort_limit[0] == pytest.approx(10.0)
    kp, kd, q0, qf = 2.0, 3.0, 0.5, 0.1  # zeta = 0.335; |u| <= 0.8 N·m: never saturates
    r = simulate_pd(arm, [q0], [qf], kp, kd, settle_tol=1e-3, settle_vel_tol=None)
    assert r.status == "settled" and r.found
    assert not r.saturation_events and r.saturated_time[0] == 0.0
    assert r.peak_command_ratio[0] == pytest.approx(kp * (q0 - qf) / 10.0, rel=1e-12)  # the t = 0 command
    t = np.linspace(0.0, r.t_end, 500)
    q, v = r.state(t)
    e, ed = _oscillator(q0 - qf, 0.0, t, J, kp, kd)
    assert np.max(np.abs(q[:, 0] - qf - e)) < 1e-10
    assert np.max(np.abs(v[:, 0] - ed)) < 1e-10
    # settling time: last exit of |e| from the 1e-3 band, from the closed form
    tf = _last_exit(lambda s: np.abs(_oscillator(q0 - qf, 0.0, s, J, kp, kd)[0]) / 1e-3 - 1.0, 0.0, r.t_end)
    assert r.tf == pytest.approx(tf, abs=1e-8)
    assert r.arrival_time[0] == r.tf
    # and with a velocity band too
    s = evaluate_settling(r, 1e-3, 1e-3)
    g = lambda s_: np.maximum(*(np.abs(x) / 1e-3 for x in _oscillator(q0 - qf, 0.0, s_, J, kp, kd))) - 1.0  # noqa: E731
    assert s.tf == pytest.approx(_last_exit(g, 0.0, r.t_end), abs=1e-8)
    assert s.tf >= r.tf


def test_one_dof_saturated_piecewise_closed_form():
    """kp = 100, kd = 30 from q0 = 1: saturated (−10), linear, saturated (+10, braking the overshoot), linear."""
    arm = load_arm("one_link_horizontal")
    J, L, kp, kd = 10.0, 10.0, 100.0, 30.0
    r = simulate_pd(arm, [1.0], None, kp, kd, settle_tol=1e-4, settle_vel_tol=None)
    assert r.status == "settled"
    # phase 1: tau = −L, e = 1 − t²/2, ė = −t, until −kp e − kd ė = −L
    t1 = (-30.0 + math.sqrt(30.0**2 + 4 * 50.0 * 90.0)) / 100.0
    e1, v1 = 1.0 - t1**2 / 2, -t1
    # phase 2: linear, until the command reaches +L
    u2 = lambda s: -kp * _oscillator(e1, v1, s, J, kp, kd)[0] - kd * _oscillator(e1, v1, s, J, kp, kd)[1] - L  # noqa: E731
    s_grid = np.linspace(1e-9, 3.0, 30001)
    k = np.flatnonzero(u2(s_grid) > 0)[0]
    t2 = t1 + brentq(u2, s_grid[k - 1], s_grid[k], xtol=1e-14)
    e2, v2 = (float(x) for x in _oscillator(e1, v1, t2 - t1, J, kp, kd))
    # phase 3: tau = +L (ë = +1) until −kp e − kd ė falls back to L: s·(50 s + 100 v2 + 30) = 0
    t3 = t2 - (100.0 * v2 + 30.0) / 50.0
    e3, v3 = e2 + v2 * (t3 - t2) + (t3 - t2) ** 2 / 2, v2 + (t3 - t2)
    kinks = [(ev.t, ev.bound, ev.entering) for ev in r.saturation_events]
    assert len(kinks) == 3
    assert kinks[0][1:] == (-1, False) and kinks[1][1:] == (1, True) and kinks[2][1:] == (1, False)
    assert np.allclose([k_[0] for k_ in kinks], [t1, t2, t3], atol=1e-12, rtol=0)  # events on a smooth segment rhs
    assert r.saturated_time[0] == pytest.approx(t1 + (t3 - t2), abs=1e-12)
    assert r.saturated_fraction[0] == pytest.approx((t1 + t3 - t2) / r.tf, abs=1e-10)
    assert r.peak_torque_ratio <= 1.0 + 1e-12 and r.peak_command_ratio[0] == pytest.approx(10.0)
    # states in every phase
    for t in (0.5, t1 + 0.1, t2 + 0.5 * (t3 - t2), t3 + 1.0, t3 + 4.0):
        q, v = r.state(t)
        if t < t1:
            ref = (1.0 - t**2 / 2, -t)
        elif t < t2:
            ref = _oscillator(e1, v1, t - t1, J, kp, kd)
        elif t < t3:
            ref = (e2 + v2 * (t - t2) + (t - t2) ** 2 / 2, v2 + (t - t2))
        else:
            ref = _oscillator(e3, v3, t - t3, J, kp, kd)
        assert abs(q[0] - ref[0]) < 1e-10 and abs(v[0] - ref[1]) < 1e-10
    tf = _last_exit(lambda s: np.abs(_oscillator(e3, v3, s, J, kp, kd)[0]) / 1e-4 - 1.0, 0.0, r.t_end - t3) + t3
    assert r.tf == pytest.approx(tf, abs=1e-8)


# --- the thesis arm ---------------------------------------------------------------------------


def test_thesis_case_within_torque_bounds(thesis_pd, ibm):
    r = thesis_pd
    assert r.status == "settled", r.message
    assert r.peak_torque_ratio <= 1.0 + 1e-12
    # the thesis gains keep the command inside the bounds: the peak is link 1 at t = 0, 25.6·0.975/25
    assert r.peak_command_ratio[0] == pytest.approx(25.6 * 0.975 / 25.0, rel=1e-12)
    assert r.peak_command_ratio[1] < 1.0
    assert not r.saturation_events and np.all(r.saturated_fraction == 0.0)
    assert np.all(np.abs(r.trajectory.tau) <= ibm.effort_limit * (1 + 1e-12))


def test_saturating_two_link_respects_bounds_and_matches_reference(ibm):
    """Thesis Case 2 start (0.76, 0.2618) with the Case 1 gains: link 2's command starts at 8.7 x its bound."""
    q0 = np.array([0.76, 0.2618])
    kp, kd = np.array(THESIS_KP), np.array(THESIS_KD)
    r = simulate_pd(ibm, q0, None, kp, kd, t_max=8.0)
    assert r.status == "settled", r.message
    assert r.peak_command_ratio[1] == pytest.approx(300 * 0.2618 / 9.0, rel=1e-12)
    assert r.peak_torque_ratio <= 1.0 + 1e-12
    assert np.all(np.abs(r.trajectory.tau) <= ibm.effort_limit * (1 + 1e-12))
    assert r.saturated_time[1] > 0.04 and r.saturated_time[0] == 0.0
    leave = r.saturation_events[0]
    assert (leave.joint, leave.bound, leave.entering) == (1, -1, False)
    # at the kink the command is exactly on the bound
    q, v = r.state(leave.t)
    assert -kp[1] * q[1] - kd[1] * v[1] == pytest.approx(-9.0, abs=1e-9)
    # independent reference: implicit Radau on the clipped law, small steps, no events
    m, d, lim = ibm.model, ibm.model.createData(), ibm.effort_limit

    def rhs(_t, y):
        return np.concatenate([y[2:], pin.aba(m, d, y[:2], y[2:], np.clip(-kp * y[:2] - kd * y[2:], -lim, lim))])

    ref = solve_ivp(rhs, (0, 0.6), np.r_[q0, 0, 0], method="Radau", rtol=1e-10, atol=1e-12, max_step=2e-3, dense_output=True)
    for t in (0.02, leave.t, 0.1, 0.6):
        q, v = r.state(t)
        assert np.max(np.abs(np.r_[q, v] - ref.sol(t))) < 1e-8


def test_brief_saturation_inside_one_step_is_found():
    """Link 2's bound set 1.7e-5 N·m under its peak command (6.06932 N·m): a 0.29 ms saturation episode,
    far shorter than an integrator step, so the event finder can miss it and the grid check must find it."""
    arm = load_arm("two_link_ibm7535", effort=[25.0, 6.0693])
    kp, kd, lim = np.array(THESIS_KP), np.array(THESIS_KD), arm.effort_limit
    r = simulate_pd(arm, THESIS_Q0, None, kp, kd, t_max=1.0, max_step=1.0, trajectory=False)
    assert r.peak_torque_ratio <= 1.0 + 1e-12
    assert r.details["missed_switch_repairs"] >= 1  # the episode fell inside one step: found by the grid check
    ev = [(e.joint, e.bound, e.entering) for e in r.saturation_events]
    assert ev == [(1, -1, True), (1, -1, False)]
    # reference episode: clipped rhs, 1e-5 s steps, crossings of u2 = −limit on its dense output
    m, d = arm.model, arm.model.createData()

    def rhs(_t, y):
        return np.concatenate([y[2:], pin.aba(m, d, y[:2], y[2:], np.clip(-kp * y[:2] - kd * y[2:], -lim, lim))])

    ref = solve_ivp(rhs, (0, 0.02), np.r_[THESIS_Q0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12, max_step=1e-5,
                    dense_output=True)
    g = lambda t: -kp[1] * ref.sol(t)[1] - kd[1] * ref.sol(t)[3] + lim[1]  # noqa: E731
    t_in, t_out = brentq(g, 0.010, 0.0125, xtol=1e-15), brentq(g, 0.0126, 0.015, xtol=1e-15)
    assert r.saturation_events[0].t == pytest.approx(t_in, abs=1e-8)
    assert r.saturation_events[1].t == pytest.approx(t_out, abs=1e-8)
    assert r.saturated_time[1] == pytest.approx(t_out - t_in, abs=1e-8)


def test_settling_time_monotone_in_tolerance(thesis_pd):
    tols = [1e-5, 3e-5, 1e-4, 3e-4, 6.9e-4, 7e-4, 1e-3, 3e-3, 1e-2, 0.0195, 0.05]
    for mode in ("stay", "first"):
        for vtol in (None, 1e-3):
            tf = [evaluate_settling(thesis_pd, p, vtol, mode).tf for p in tols]
            assert np.all(np.isfinite(tf)), (mode, vtol, tf)
            assert np.all(np.diff(tf) <= 1e-12), (mode, vtol, tf)
    # the velocity band can only delay settling
    for p in (1e-4, 1e-3):
        assert evaluate_settling(thesis_pd, p, 1e-4).tf >= evaluate_settling(thesis_pd, p, None).tf


# Measured values (see the module docstring). Tolerance 1e-4 s: these are this model's numbers,
# integrated at rtol = 1e-12 with crossings refined to 1e-12 s; 1e-4 s is the thesis' print precision.
MEASURED = [
    # mode, position tol (rad), velocity tol (rad/s), (q1, q2, t_f) in s
    ("first", 1e-4, None, (3.89684, 0.0, 6.27687)),
    ("first", 1e-3, None, (3.70464, 0.0, 3.70464)),
    ("first", 0.02 * 0.975, None, (2.80366, 0.0, 2.80366)),
    ("stay", 1e-4, None, (6.27687, 4.24626, 6.27687)),
    ("stay", 1e-4, 1e-3, (6.27687, 4.24626, 6.27687)),
    ("stay", 1e-4, 1e-4, (6.62905, 4.63760, 6.62905)),
    ("stay", 1e-3, None, (3.70464, 2.84260, 3.70464)),
    ("stay", 1e-3, 1e-3, (4.22013, 3.10210, 4.22013)),
    ("stay", 0.02 * 0.975, None, (2.80366, 0.0, 2.80366)),
    ("stay", 0.05 * 0.975, None, (2.37347, 0.0, 2.37347)),
]


@pytest.mark.parametrize("mode,ptol,vtol,expected", MEASURED)
def test_thesis_case_settling_table(thesis_pd, mode, ptol, vtol, expected):
    s = evaluate_settling(thesis_pd, ptol, vtol, mode)
    assert s.settled
    assert np.allclose([*s.arrival_time, s.tf], expected, atol=1e-4, rtol=0)
    assert abs(s.tf - THESIS_TF_PD) > 5e-3  # none of them is the printed 3.8865 s


def test_default_criterion_is_the_stated_one(thesis_pd):
    """The default criterion is the documented one: stay within 1e-4 rad and 1e-3 rad/s to the end."""
    r = thesis_pd
    stated = evaluate_settling(r, 1e-4, 1e-3, "stay")
    assert r.tf == stated.tf and np.array_equal(r.arrival_time, stated.arrival_time)
    assert evaluate_settling(r).tf == r.tf  # evaluate_settling's defaults are the same criterion
    # after t_f every joint stays inside both bands; just before it, one is outside
    q, v = r.state(np.linspace(r.tf, r.t_end, 20001))
    assert np.all(np.abs(q - r.qf) <= 1e-4 * (1 + 1e-9)) and np.all(np.abs(v) <= 1e-3 * (1 + 1e-9))
    q, v = r.state(r.tf - 1e-6)
    assert np.any(np.abs(q - r.qf) > 1e-4) or np.any(np.abs(v) > 1e-3)


def test_thesis_case_default_criterion(thesis_pd):
    r = thesis_pd
    assert r.settling.mode == "stay"
    assert "|q_i - qf_i| <= 0.0001 rad and |qdot_i| <= 0.001 rad/s" in r.criterion
    # Default criterion (stay in 1e-4 rad and 1e-3 rad/s): 6.2769 s, not the printed 3.8865 s.
    assert r.tf == pytest.approx(6.27687, abs=1e-4)
    assert np.allclose(r.arrival_time, [6.27687, 4.24626], atol=1e-4)
    # It is set by link 1's overshoot (to −6.97e-4 rad at 4.51 s) returning into the band ...
    t = np.linspace(4.0, 5.0, 10001)
    q, _ = r.state(t)
    assert q[:, 0].min() == pytest.approx(-6.9727e-4, abs=1e-7)
    # ... while its first entry into the 1e-4 band is 3.8968 s, the closest of all tested criteria
    # to the printed 3.8865 s (0.0103 s later). First entry at 3.8865 s would need a 1.365e-4 rad band.
    first_q1 = evaluate_settling(r, 1e-4, None, "first").arrival_time[0]
    assert first_q1 == pytest.approx(3.89684, abs=1e-4)
    assert first_q1 - THESIS_TF_PD == pytest.approx(0.0103, abs=1e-4)
    assert abs(r.state(THESIS_TF_PD)[0][0]) == pytest.approx(1.365e-4, abs=1e-6)
    # the band holds long enough at the end of the simulation and the arm ends near rest at the target
    assert r.t_end - r.tf >= r.settling.min_hold
    assert r.terminal_error.position < 1e-4 and r.terminal_error.velocity < 1e-3


def test_result_dict_has_the_common_envelope(thesis_pd):
    r = thesis_pd
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert {"schema_version", "method", "arm", "status", "found", "message", "tf", "solve_time_s", "terminal_error",
            "peak_torque_ratio", "joints", "pd"} <= set(d)
    assert d["schema_version"] == SCHEMA_VERSION and d["method"] == "pd" and d["arm"] == "two_link_ibm7535"
    assert d["status"] == "settled" and d["found"] is True and d["message"] == r.message
    assert d["tf"] == r.tf and d["solve_time_s"] == r.solve_time_s and d["peak_torque_ratio"] == r.peak_torque_ratio
    assert d["terminal_error"] == r.terminal_error.to_dict() and d["terminal_error"]["tf"] == r.t_end
    assert [j["name"] for j in d["joints"]] == ["q1", "q2"]
    for i, j in enumerate(d["joints"]):
        assert j["unit"] == "rad" and j["q0"] == THESIS_Q0[i] and j["qf"] == 0.0
        assert j["effort_limit"] == r.effort_limit[i]
        assert j["switch_times"] == [] and j["switch_positions"] is None and j["pattern"] is None  # a PD law never switches
        assert j["kp"] == THESIS_KP[i] and j["kd"] == THESIS_KD[i] and j["arrival_time"] == r.arrival_time[i]
        assert j["peak_torque_ratio"] == r.peak_torque_ratio_per_joint[i]
    pd_block = d["pd"]
    assert pd_block["criterion"] == r.criterion and pd_block["settling"] == r.settling.to_dict()
    assert pd_block["gravity_compensation"] is False and pd_block["t_end"] == r.t_end
    assert pd_block["n_saturation_events"] == 0 and pd_block["saturation_events"] == []
    assert pd_block["details"]["min_hold"] == r.settling.min_hold


def test_result_status_is_a_documented_enum(thesis_pd):
    assert thesis_pd.status is PdStatus.SETTLED and str(thesis_pd.status) == "settled"
    assert {s.value for s in PdStatus} == {"settled", "not_settled", "integration_failed"}
    assert all(s.value in PdStatus.__doc__ for s in PdStatus)


def test_saturation_events_in_the_pd_block(ibm):
    r = simulate_pd(ibm, [0.76, 0.2618], None, THESIS_KP, THESIS_KD, t_max=8.0, trajectory=False)
    d = r.to_dict()["pd"]
    assert d["n_saturation_events"] == len(r.saturation_events) >= 1
    assert d["saturation_events"][0] == {"t": r.saturation_events[0].t, "joint": "q2", "bound": "-limit", "entering": False}


def test_result_dict_is_json_and_not_settled_reports_nan(ibm, thesis_pd):
    r = simulate_pd(ibm, THESIS_Q0, None, THESIS_KP, THESIS_KD, t_max=2.0, trajectory=False)
    assert r.status == "not_settled" and not r.found and math.isnan(r.tf)
    assert "raise t_max" in r.message or "outside the band" in r.message
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["tf"] is None and d["joints"][0]["arrival_time"] is None
    assert r.t_end == pytest.approx(2.0) and r.trajectory is None


def test_gravity_compensation_option():
    arm = load_arm("one_link_vertical", gravity=9.8)  # g(q) = 5·9.8·0.15·cos q, |tau| <= 8 N·m
    plain = simulate_pd(arm, [1.0], [0.5], 20.0, 3.0, t_max=8.0)
    assert plain.status == "not_settled"
    assert "gravity_compensation=True" in plain.message
    # PD alone settles where kp·(qf − q) = g(q)
    q_end = plain.state(8.0)[0][0]
    assert 20.0 * (0.5 - q_end) == pytest.approx(5 * 9.8 * 0.15 * math.cos(q_end), abs=1e-6)
    comp = simulate_pd(arm, [1.0], [0.5], 20.0, 3.0, gravity_compensation=True)
    assert comp.status == "settled", comp.message
    assert comp.terminal_error.position < 1e-4 and comp.peak_torque_ratio <= 1.0 + 1e-12


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"q0": [0.975]}, "q0"),
        ({"q0": [0.975, 0.0, 0.0]}, "q0"),
        ({"q0": [7.0, 0.0]}, "q0[q1]"),
        ({"qf": [0.0, float("nan")]}, "qf"),
        ({"kp": [25.6]}, None),  # scalar-like length 1 is broadcast: accepted
        ({"kp": [25.6, 300.0, 1.0]}, "kp"),
        ({"kp": [25.6, -300.0]}, "kp[q2]"),
        ({"kd": [0.0, 100.0]}, "kd[q1]"),
        ({"kd": None}, "kd"),
        ({"settle_tol": 0.0}, "settle_tol[q1]"),
        ({"settle_vel_tol": -1.0}, "settle_vel_tol[q1]"),
        ({"settle_mode": "last"}, "settle_mode"),
        ({"t_max": -1.0}, "t_max"),
    ],
)
def test_bad_inputs(ibm, kwargs, field):
    args = {"q0": THESIS_Q0, "qf": None, "kp": THESIS_KP, "kd": THESIS_KD, "t_max": 0.05, "trajectory": False}
    args.update(kwargs)
    if field is None:
        simulate_pd(ibm, **args)
        return
    with pytest.raises(ConfigurationError) as exc:
        simulate_pd(ibm, **args)
    assert str(exc.value).startswith(field)


def test_unholdable_target_is_rejected():
    arm = load_arm("one_link_vertical", gravity=9.8, effort=5.0)  # g(0) = 7.35 N·m > 5 N·m
    with pytest.raises(ConfigurationError, match="qf: joint"):
        simulate_pd(arm, [0.5], [0.0], 20.0, 3.0, gravity_compensation=True)


def test_start_at_target_is_settled_at_zero(ibm):
    r = simulate_pd(ibm, (0.0, 0.0), (0.0, 0.0), THESIS_KP, THESIS_KD, trajectory=False)
    assert r.status == "settled" and r.tf == 0.0 and np.all(r.arrival_time == 0.0)
    assert r.peak_torque_ratio == 0.0 and r.terminal_error.position == 0.0


def test_integrator_failure_is_reported_not_raised(ibm, monkeypatch):
    def broken_aba(*_args):
        raise RuntimeError("aba failed")

    monkeypatch.setattr(pin, "aba", broken_aba)
    r = simulate_pd(ibm, THESIS_Q0, None, THESIS_KP, THESIS_KD)
    assert r.status == "integration_failed" and not r.found and "aba failed" in r.message
    assert math.isnan(r.tf) and r.trajectory is None and r.motion is None
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["status"] == "integration_failed" and d["found"] is False and d["tf"] is None
    with pytest.raises(ConfigurationError, match="no simulated motion"):
        evaluate_settling(r)
    with pytest.raises(ValueError):
        r.state(0.0)


def test_top_level_exports():
    import znw_pin

    assert znw_pin.simulate_pd is simulate_pd and znw_pin.PdResult is PdResult
