"""Slew-rate EMTC (ocp.slew_emtc): the rate-limited double integrator's closed form on one link (saturated and
not), the re-simulation of that closed form, slew EMTC <= slew ZNW (one link; 2R case 1, a few seconds), the
result envelope, failures as statuses, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from ocp.exceptions import OcpError
from ocp.slew_emtc import SlewEmtcStatus, resimulate_slew, slew_comparison, solve_slew_emtc
from znw_pin import load_arm
from znw_pin.slew import rate_limited_double_integrator, solve_slew_znw

# one_link_horizontal: J = 10 kg·m², τmax = 10 N·m, no gravity torque: A = 1 rad/s²; q0 = 1 -> 0 (D = 1 rad)
Q0, QF = [1.0], [0.0]


@pytest.fixture(scope="module")
def link():
    return load_arm("one_link_horizontal")


def _profile(D, A, T, U):
    """The closed-form torque (N·m, s = −1: towards q < q0) as node times and values, piecewise linear."""
    c = rate_limited_double_integrator(D, A, T)
    Tr, t1, Ap = (T, c["hold"], A) if c["hold"] > 0 else ((c["tf"] / 4), 0.0, c["peak_accel"])
    peak = U * Ap / A
    t = np.cumsum([0.0, Tr, t1, 2 * Tr, t1, Tr])
    tau = -np.array([0.0, peak, peak, -peak, -peak, 0.0])
    keep = np.append(True, np.diff(t) > 0)  # no hold arcs when it never saturates
    return c, t[keep], tau[keep]


def test_closed_form_limits_and_continuity():
    # T -> 0: bang-bang 2 sqrt(D/A); at D = 2AT² both branches give t_f = 4T
    assert rate_limited_double_integrator(1.0, 1.0, 0.0)["tf"] == pytest.approx(2.0)
    T = 0.5
    sat = rate_limited_double_integrator(2 * T * T * (1 + 1e-12), 1.0, T)
    tri = rate_limited_double_integrator(2 * T * T * (1 - 1e-12), 1.0, T)
    assert sat["tf"] == pytest.approx(4 * T) and tri["tf"] == pytest.approx(4 * T)


@pytest.mark.parametrize("R", [20.0, 2.0])  # T = 0.5 s (saturated), T = 5 s (never saturates)
def test_closed_form_resimulates_to_rest(link, R):
    c, t, tau = _profile(1.0, 1.0, 10.0 / R, 10.0)
    u = np.diff(tau) / np.diff(t)
    assert np.max(np.abs(u)) <= R * (1 + 1e-12)
    q, v = resimulate_slew(link, t, np.array(Q0), tau[:, None], u[:, None])
    assert abs(q[0]) < 1e-9 and abs(v[0]) < 1e-9


@pytest.mark.parametrize("R,pattern", [(20.0, "-0+0-"), (2.0, "-+-")])
def test_slew_emtc_one_link_is_the_closed_form(link, R, pattern):
    c = rate_limited_double_integrator(1.0, 1.0, 10.0 / R)
    z = solve_slew_znw(link, Q0, QF, R)
    e = solve_slew_emtc(link, Q0, QF, R, nodes=40, znw=z)
    assert z.found and e.found and e.status == SlewEmtcStatus.SOLVED
    assert abs(z.tf - c["tf"]) < 1e-8  # one link: the ZNW law has the optimal structure
    assert abs(e.tf - c["tf"]) < 1e-7
    # the uniform meshes are upper bounds converging to it, the refined answer on it
    tN, t2N = e.mesh["tf"]
    assert tN >= t2N - 1e-9 >= c["tf"] - 1e-7 and e.mesh["refined_tf"] == e.tf
    assert e.rate_patterns()[0] == [pattern]
    # independent re-simulation within the bounds
    assert e.terminal_error.position < 1e-8 and e.terminal_error.velocity < 1e-8
    assert e.peak_torque_ratio <= 1 + 1e-6 and e.peak_rate_ratio <= 1 + 1e-6
    assert e.tf <= z.tf * (1 + 1e-7)  # the invariant (equality up to the RK4 error here)


def test_to_dict_envelope(link):
    e = solve_slew_emtc(link, Q0, QF, 20.0, nodes=20, mesh_check=False)
    d = e.to_dict()
    assert d["method"] == "slew_emtc" and d["status"] == "solved" and d["found"] is True
    assert d["terminal_error"]["integrator"] == "DOP853" and d["slew_emtc"]["mesh"]["nodes"] == [20]
    assert d["joints"][0]["rate_limit"] == 20.0 and d["joints"][0]["rate_pattern"] == "-0+0-"


def test_ipopt_failure_is_a_status_with_a_reason(link):
    e = solve_slew_emtc(link, Q0, QF, 20.0, nodes=20, ipopt_options={"max_iter": 1})
    assert e.status == SlewEmtcStatus.NOT_CONVERGED and not e.found and "IPOPT" in e.message


def test_holding_torque_over_the_bound_is_a_status():
    arm = load_arm("one_link_vertical", gravity=9.8, effort=5.0)  # needs 7.35 N·m to hold at q = 0
    e = solve_slew_emtc(arm, [0.0], [0.5], 50.0)
    assert e.status == SlewEmtcStatus.HOLDING_TORQUE_EXCEEDED and not e.found and arm.joint_names[0] in e.message


@pytest.mark.parametrize("kwargs,field", [({"rate": 0.0}, "rate"), ({"rate": [1.0, 2.0]}, "rate"),
                                          ({"rate": float("nan")}, "rate"), ({"nodes": 3}, "nodes"),
                                          ({"substeps": 0}, "substeps")])
def test_bad_inputs_are_one_clear_error(link, kwargs, field):
    args = {"rate": 20.0, **kwargs}
    rate = args.pop("rate")
    with pytest.raises(OcpError, match=field):
        solve_slew_emtc(link, Q0, QF, rate, **args)


def test_no_motion_is_a_clear_error(link):
    with pytest.raises(OcpError, match="qf"):
        solve_slew_emtc(link, Q0, Q0, 20.0)


def test_comparison_rows_one_link(link):
    rows = slew_comparison([20.0], arm=link, q0=Q0, qf=QF, rate_factors=None, nodes=20)
    r = rows[0]
    assert r["slew_znw_found"] and r["slew_emtc_found"] and r["emtc_le_znw"]
    assert r["emtc_step_tf"] <= r["slew_emtc_tf"] and abs(r["gap_percent"]) < 1e-5


def test_slew_emtc_below_slew_znw_on_2r_case_1():
    arm = load_arm("two_link_ibm7535")
    z = solve_slew_znw(arm, [0.975, 0.0], [0.0, 0.0], [250.0, 2500.0])
    e = solve_slew_emtc(arm, [0.975, 0.0], [0.0, 0.0], [250.0, 2500.0], znw=z)
    assert z.found and e.found
    assert e.tf < z.tf  # EMTC also moves joint 2: ~10 % faster
    assert e.terminal_error.position < 1e-6 and e.peak_torque_ratio <= 1 + 1e-6 and e.peak_rate_ratio <= 1 + 1e-6
    tN, t2N = e.mesh["tf"]
    assert tN >= t2N >= e.tf  # the uniform meshes are upper bounds of the refined answer


def test_cli_rate_limit_json_and_bad_rates(capsys):
    import json

    from znw_app.cli import main

    assert main(["ocp", "one_link_horizontal", "--q0", "1", "--rate-limit", "20", "--nodes", "20", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "slew_emtc" and d["found"] and abs(d["tf"] - rate_limited_double_integrator(1, 1, 0.5)["tf"]) < 1e-7
    assert main(["solve", "one_link_horizontal", "--q0", "1", "--rate-limit", "20", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "slew_znw" and d["found"] and d["rate"] == [20.0]
    for cmd in ("solve", "ocp"):
        assert main([cmd, "two_link_ibm7535", "--q0", "0.975", "0", "--rate-limit", "0", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--rate-limit" in err[0] and "> 0" in err[0]
    assert main(["solve", "two_link_ibm7535", "--q0", "0.975", "0", "--rate-limit", "1", "2", "3"]) == 2
    assert "--rate-limit" in capsys.readouterr().err


def test_slew_emtc_where_the_slew_znw_breaks_a_rate_bound():
    # joint 2 moves at 250 N·m/s, joint 1 (also 250) would have to follow its holding torque at ~2.7 x that:
    # the ZNW answer is refused, but seeds the EMTC, which moves joint 1 within its bounds (and takes longer)
    arm = load_arm("two_link_ibm7535")
    z = solve_slew_znw(arm, [0.0, 0.3], [0.0, 0.0], 250.0)
    e = solve_slew_emtc(arm, [0.0, 0.3], [0.0, 0.0], 250.0, nodes=50, znw=z)
    assert z.status == "rate_limit_exceeded" and e.found and e.seed_tf == z.tf
    assert e.peak_rate_ratio <= 1 + 1e-6 and e.peak_torque_ratio <= 1 + 1e-6 and e.terminal_error.position < 1e-6
    assert e.tf > z.tf
