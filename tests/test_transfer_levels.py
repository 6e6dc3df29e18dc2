"""``benchmarks/transfer_levels.py`` and the ramp stage's ``own`` helpers: closed forms, constraints, bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from znw_pin import load_arm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from transfer_levels import Probe, Transfer, main  # noqa: E402

from ocp.near_min_time.ramps import RampError, ramps  # noqa: E402

UR5_3 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
#: Move 1 of ``benchmarks/near_min_time.py --arms ur5-3`` (seed 0): the elbow is the bottleneck.
Q0 = np.array([0.4265431, 0.91798624, 0.17449997])
QF = np.array([1.7402897, 1.26341422, -1.989046])


@pytest.fixture(scope="module")
def probe() -> Probe:
    return Probe(load_arm("ur5", joints=UR5_3), Q0, QF, [], 0.75, 5e-4)


def test_own_helpers_bang_toward_their_targets_and_none_changes_nothing(probe) -> None:
    """``own=()`` is the stage's ramps to the bit; an own helper's first up-ramp arc has the sign of its
    move and its last down-ramp arc the opposite one; a joint that is not one is refused."""
    default = ramps(probe.prob, probe.arm.model)
    assert default.tf == probe.r.tf and np.array_equal(default.xa, probe.r.xa)
    helpers = [j for j in range(3) if j != default.b]
    d = QF - Q0
    for j in helpers:
        r = ramps(probe.prob, probe.arm.model, own=[j])
        assert r.la[j][0][0] == np.sign(d[j])
        assert r.ld[j][-1][0] == -np.sign(d[j])
    with pytest.raises(RampError, match="not joints"):
        ramps(probe.prob, probe.arm.model, own=[7])


def test_a_transfer_with_every_helper_locked_moves_every_joint_at_constant_speed(probe) -> None:
    """No transitions (d1 = d2 = 0): every joint is locked for T_c, so q(t_a + T_c) = q(t_a) + v(t_a)·T_c and
    the speeds stay those at the up-ramp's end."""
    r, n = probe.r, 3
    zero = np.zeros(2)
    chk = probe.transfer(Transfer(zero, zero, zero, zero))
    np.testing.assert_allclose(chk.x[:n], r.xa[:n] + r.xa[n:] * r.tc, rtol=0, atol=1e-12)
    np.testing.assert_allclose(chk.x[n:], r.xa[n:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(chk.speed, np.abs(r.xa[n:]) / probe.vm, rtol=1e-12)
    assert np.all(chk.torque > 0.0)  # every joint locked: its holding torque is counted


def test_the_solved_transfer_meets_its_equations_and_bounds_and_the_whole_motion_arrives(probe) -> None:
    """SLSQP's transfer: the helpers at the down-ramp's start state, every locked torque within its bound,
    every speed within its limit, levels within ±1; the whole motion from rest at q0 ends at qf at rest to
    the ramps' linear cuts (within 1e-3 rad, rad/s), b on its limit in between."""
    tr, res, _ = probe.solve(0.4, 100)
    assert res.success, res.message
    chk = probe.transfer(tr)
    hs, n, r = probe.helpers, 3, probe.r
    np.testing.assert_allclose(chk.x[hs], r.xd[hs], atol=1e-9)
    np.testing.assert_allclose(chk.x[[n + j for j in hs]], r.xd[[n + j for j in hs]], atol=1e-8)
    assert chk.torque.max() <= 1.0 + 1e-6 and chk.speed.max() <= 1.0 + 1e-6
    assert np.all(np.abs(np.concatenate([tr.a1, tr.a2])) <= 1.0) and np.all(np.concatenate([tr.d1, tr.d2]) >= 0.0)
    whole = probe.whole(tr)
    assert np.max(np.abs(whole.x[:n] - QF)) < 1e-3 and np.max(np.abs(whole.x[n:])) < 1e-3
    assert whole.speed[probe.b] == pytest.approx(1.0, abs=1e-4)  # reached at the up-ramp's cut


def test_bad_input_is_one_line_and_a_nonzero_exit(tmp_path, capsys) -> None:
    assert main(["--arm", "ur5-3", "--bench", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bench" in err[0] and "moves.jsonl" in err[0]
    (tmp_path / "moves.jsonl").write_text(json.dumps({"q0": Q0.tolist(), "qf": QF.tolist()}) + "\n")
    for arm, bad, field in (("ur5-3", ["--own", "x,y"], "--own"), ("ur5-3", ["--moves", "3"], "--moves"),
                            ("ur5-3", ["--level", "0"], "--level"), ("ur5-6", [], "--arm ur5-6")):
        assert main(["--arm", arm, "--bench", str(tmp_path), *bad]) == 2
        out = capsys.readouterr()
        err = out.err.strip().splitlines()
        assert len(err) == 1 and field in err[0] and out.out == ""  # no partial output
