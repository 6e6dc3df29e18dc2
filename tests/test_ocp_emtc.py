"""EMTC (exact minimum time) on the thesis arms and the ``znw ocp``/``compare`` CLI."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from ocp.emtc import solve_emtc
from znw_pin import load_arm, solve_znw
from znw_app.cli import main


def test_one_link_horizontal_bang_bang() -> None:
    r = solve_emtc(load_arm("one_link_horizontal"), [1.0], starts=2)
    assert r.found and r.status == "solved"
    assert r.tf == pytest.approx(2.0, rel=1e-6)
    assert r.switch_times[0] == [pytest.approx(1.0, rel=1e-6)]
    assert r.patterns == ["-+"]
    assert r.pmp_ok is True
    d = r.to_dict()
    assert d["joints"][0]["switch_times"] == [pytest.approx(1.0, rel=1e-6)]
    # the switching position of the refined control: halfway, at rest-to-rest symmetry
    assert d["joints"][0]["switch_positions"] == [pytest.approx(0.5, abs=1e-6)]
    assert d["emtc"]["pmp_ok"] is True and d["emtc"]["pmp"]["passed"] is True
    json.dumps(d)


def test_q0_equal_qf_is_solved_with_zero_time() -> None:
    arm = load_arm("one_link_vertical", gravity=9.8)
    r = solve_emtc(arm, [0.3], [0.3])
    z = solve_znw(arm, [0.3], [0.3])
    assert r.found and r.status == "solved" and r.tf == 0.0
    assert z.found and z.tf == 0.0
    # holding still against gravity takes the generalized gravity torque
    g = pin.computeGeneralizedGravity(arm.model, arm.new_data(), np.array([0.3]))
    assert r.peak_torque_ratio == pytest.approx(abs(g[0]) / arm.effort_limit[0], rel=1e-12)
    assert 0.0 < r.peak_torque_ratio < 1.0


def test_one_link_vertical_equals_znw() -> None:
    arm = load_arm("one_link_vertical", gravity=9.8)
    r = solve_emtc(arm, [1.0], starts=2)
    z = solve_znw(arm, [1.0], trajectory=False)
    assert r.found and z.found
    assert r.tf == pytest.approx(z.tf, rel=1e-6)


def test_two_link_ibm7535_beats_znw() -> None:
    arm = load_arm("two_link_ibm7535")
    r = solve_emtc(arm, [0.975, 0.0], starts=2)
    assert r.found and r.status == "solved"
    assert r.znw_tf == pytest.approx(1.149822, rel=1e-5)
    assert r.tf < r.znw_tf
    assert r.terminal_error is not None
    assert max(r.terminal_error.position, r.terminal_error.velocity) < 1e-6
    assert r.peak_torque_ratio <= 1.0 + 1e-9


def test_cli_compare_json(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["compare", "two_link_small", "--q0", "0.376", "0", "--starts", "2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"znw", "emtc", "error_percent"}
    assert out["error_percent"] > 0


def test_cli_ocp_summary_and_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ocp", "one_link_horizontal", "--q0", "1", "--starts", "1"]) == 0
    assert "t_f = 2.000000" in capsys.readouterr().out
    assert main(["ocp", "one_link_horizontal", "--q0", "1", "--nodes", "2"]) == 2
    assert "error" in capsys.readouterr().err


def test_cli_ocp_seeded_with_printed_switch_times(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["ocp", "one_link_horizontal", "--q0", "1", "--starts", "1", "--switch-times", "0.9",
               "--switch-tf", "1.9", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["seeded"]["status"] == "solved"
    assert out["seeded"]["tf"] == pytest.approx(2.0, rel=1e-8)
    assert [j["switch_times"] for j in out["seeded"]["joints"]] == [[pytest.approx(1.0, rel=1e-8)]]
    assert out["seeded"]["seeded"]["printed_tf"] == pytest.approx(1.9)
    assert main(["ocp", "one_link_horizontal", "--q0", "1", "--switch-times", "0.9"]) == 2
    assert "--switch-tf" in capsys.readouterr().err


def test_velocity_limits_are_reported_and_optionally_imposed() -> None:
    # thesis one-link arm: |qdot| peaks at u/J * t_sw = 1 rad/s; URDF limit is generous
    arm = load_arm("one_link_horizontal")
    free = solve_emtc(arm, [1.0], starts=1, velocity_limits=False)
    vmax = float(arm.velocity_limit[0])
    assert vmax == 100.0 and not free.velocity_limits
    assert free.peak_velocity_ratio == pytest.approx(1.0 / vmax, rel=1e-6)
    # a 0.8 rad/s limit makes the motion accelerate, coast at the limit and brake: the classic
    # trapezoid, t_f = d/v + v/a = 1/0.8 + 0.8/1 = 2.05 s; the unconstrained PMP check does not apply
    arm = load_arm("one_link_horizontal", velocity_limit=0.8)
    lim = solve_emtc(arm, [1.0], starts=1)
    assert lim.tf == pytest.approx(2.05, rel=1e-4)
    assert lim.peak_velocity_ratio == pytest.approx(1.0, abs=1e-4)
    assert lim.pmp_ok is None and "velocity limit" in lim.pmp.message


def test_cli_ocp_plot(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    fig = tmp_path / "emtc.png"
    assert main(["ocp", "one_link_horizontal", "--q0", "1", "--starts", "1", "--plot", str(fig)]) == 0
    assert f"figure: {fig}" in capsys.readouterr().out
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 20_000


def test_direct_only_names_the_joint_at_its_position_limit() -> None:
    """A direct value the refinement cannot turn into an extremal says why, by joint and limit: on the
    RP move whose optimum holds the prismatic joint at its lower limit (-0.54 m), the multi-start's value
    is mesh-limited, and the message names the joint, the limit and where (the answer is then the direct
    path's verified motion); a synthetic solution away from every limit says it has none."""
    from types import SimpleNamespace

    from ocp.emtc import _limit_contacts

    arm = load_arm("rp_set1")
    e = solve_emtc(arm, [-1.6639386256704607, 0.6590075726208928], [1.1483932299547335, -0.19530800209014892])
    assert e.found and e.status in ("solved", "direct_verified"), e.message
    assert "multi-start, whose best value" in e.message and "mesh-limited direct value only" in e.message
    contacts = e.message.split("which it does not handle: ")[1].split(";")[0]
    assert contacts.startswith("r at its lower position limit (-0.54 m)") and "velocity limit" not in contacts
    t = np.linspace(0.0, 1.0, 5)
    q = np.column_stack([np.zeros(5), np.array([0.0, 0.2, 0.9, 0.9, 0.5])])
    v = np.column_stack([np.array([0.0, 100.0, 3.0, 0.0, 0.0]), np.zeros(5)])
    d = SimpleNamespace(t=t, q=q, v=v)
    assert _limit_contacts(arm, d, np.array([100.0, 100.0])) == [
        "r at its upper position limit (0.9 m) at 2 nodes, t = 0.500-0.750 s",
        "theta1 at its velocity limit (100 rad/s) at 1 node, t = 0.250 s"]
    assert _limit_contacts(arm, SimpleNamespace(t=t, q=np.zeros((5, 2)), v=np.zeros((5, 2))), None) == []


#: rp_set1, the move whose optimum holds the prismatic joint at its lower limit (test_near_min_time).
RP_HOLD = ([-1.6639386256704607, 0.6590075726208928], [1.1483932299547335, -0.19530800209014892])


def test_direct_path_replaces_the_multistart_where_no_bang_bang_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the planner has no bang-bang plan for the fast path (here a rest at the position limit) on an
    arm of ``DIRECT_PATH_JOINTS`` joints or more (lowered to 2 for the test), EMTC takes the direct path
    and returns its verified answer, within the position limits, saying so; below that many joints the
    multi-start runs first, and the direct path only after its value is mesh-limited."""
    import ocp.emtc as emtc
    from ocp.phase_simulation import simulate_phases
    from ocp.verification import VERIFY_POSITION_EXCESS_TOL

    arm = load_arm("rp_set1")
    monkeypatch.setattr(emtc, "DIRECT_PATH_JOINTS", 2)
    e = solve_emtc(arm, *RP_HOLD, velocity_limits=False)
    assert e.found and e.status in ("solved", "direct_verified"), e.message
    assert "the direct path instead of the 4-start direct multi-start" in e.message and e.message.startswith("direct path")
    assert e.tf == pytest.approx(2.352379, abs=2e-6)  # the planner's rest: 2.3523786 s
    motion = simulate_phases(arm.model, e.refined, np.asarray(RP_HOLD[0]))
    assert emtc._motion_peaks(arm, e.refined, motion)[2] <= VERIFY_POSITION_EXCESS_TOL
    assert e.terminal_error.position <= 1e-6 and e.peak_torque_ratio <= 1.0 + 1e-9
    monkeypatch.setattr(emtc, "DIRECT_PATH_JOINTS", 4)
    m = solve_emtc(arm, *RP_HOLD, velocity_limits=False)
    assert "direct path instead" not in m.message and m.found
    assert "the direct path after the 4-start direct multi-start, whose best value" in m.message
    assert m.tf == pytest.approx(e.tf, rel=1e-9)


@pytest.mark.slow
def test_six_joint_torque_only_move_without_a_bang_bang_plan_takes_the_direct_path() -> None:
    """UR5-6 torque only, random_3 of reports/ur5: the planner's answer is a coast plan, so the fast path
    does not apply; the direct path gives a verified motion within 0.02 % of the 4-start multi-start's
    0.239523 s (333-337 s, local_optimum; the direct path about 10 s, benchmarks/emtc_speed.py)."""
    arm = load_arm("ur5")
    e = solve_emtc(arm, [-1.046, 1.048, 0.358, 0.892, -0.221, -0.673], [0.703, 0.388, 0.669, -0.717, -0.878, 0.633],
                   velocity_limits=False)
    assert e.found and e.status in ("solved", "direct_verified"), e.message
    assert 0.2395 < e.tf < 0.239523 * 1.0002 and e.terminal_error.position <= 1e-6
    assert "the direct path instead of the 4-start direct multi-start" in e.message
