"""``benchmarks/transfer_levels.py`` and the ramp stage's ``own`` helpers: closed forms, constraints, bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from znw_pin import load_arm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from transfer_levels import Probe, Transfer, main  # noqa: E402

from ocp.near_min_time.ramps import RampError, ramps  # noqa: E402

UR5_3 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
#: Move 1 of ``benchmarks/near_min_time.py --arms ur5-3`` (seed 0): the elbow is the bottleneck.
Q0 = np.array([0.4265431, 0.91798624, 0.17449997])
QF = np.array([1.7402897, 1.26341422, -1.989046])
_UR5_3_ARM = load_arm("ur5", joints=UR5_3)
_UR5_6_ARM = load_arm("ur5")


@pytest.fixture(scope="module")
def probe() -> Probe:
    return Probe(_UR5_3_ARM, Q0, QF, [], 0.75, 5e-4)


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


#: Moves 1, 4, 5 and 3 of ``benchmarks/near_min_time.py --arms ur5-6 --n 10`` (seed 0) and their ``--own auto``
#: helpers. On 1, 4 and 5 a wrist rides its limit in a ramp where the others' motion drags it past the limit
#: under every torque within its bound (its holding torque 1.3–2.2× the bound on the side that pushes it
#: over), so it must reach its limit later.
UR5_6_MOVES = {
    1: ([1.4296171063502774, -1.8656576987781426, 0.9186217857197763, -1.297377517589764, 1.4527156893995463,
         0.16584488099636685],
        [-0.8011524378504609, -0.3092511152093662, -1.8867213154181481, -1.5028668940017442, 0.6824976587745213,
         0.5887580462970003], [0]),
    4: ([-1.6639386256704607, 1.3305765906135911, 1.1483932299547335, -1.0425222280281914, 1.5059369232428153,
         -1.7657278607792226],
        [-0.6555317578173585, -1.3988821324206437, -0.1986425334028521, 1.185297081149177, -1.0774311640250103,
         -1.7919147957423616], [3, 4]),
    5: ([-0.3817926407138872, -1.2059478219629787, -1.6369878175235124, 0.32132954394740265, -0.8052154687243096,
         0.6879795118254375],
        [-1.2019382241271468, 1.7684524420259913, -0.5395593270206858, -1.578018881719082, 0.5164326061588369,
         1.7086182122714697], []),
}


@pytest.mark.parametrize("move", sorted(UR5_6_MOVES))
def test_ramps_hold_every_locked_helper_within_its_bound(move) -> None:
    """UR5-6: both ramps, their arcs simulated forward again, keep every locked joint's torque within its
    bound and every speed within its limit (a helper dragged past its limit turns earlier and reaches it
    later); the down-ramp ends at rest at qf (to its linear cuts), the up-ramp's end state is the stage's."""
    q0, qf, own = UR5_6_MOVES[move]
    probe = Probe(_UR5_6_ARM, np.array(q0), np.array(qf), own, 0.75, 5e-4)
    n = 6
    for which in ("up", "down"):
        chk = probe.ramp(which)
        assert chk.torque.max() <= 1.0 + 1e-3, (which, chk.torque)
        assert chk.speed.max() <= 1.0 + 1e-3, (which, chk.speed)
        end = probe.r.xa if which == "up" else np.concatenate([np.asarray(qf), np.zeros(n)])
        assert np.max(np.abs(chk.x - end)) < 1e-3


def test_a_helper_that_no_turn_keeps_on_its_limit_is_a_named_failure() -> None:
    """UR5-6 move 3 with its ``--own auto`` helpers (2, 3): wrist 1 is dragged past its limit in the up-ramp
    even when it turns at the start of its bang, so the stage does not apply, and says which joint."""
    q0 = [-0.05665856467284369, 1.557951337396001, 1.7361740638249987, -0.5688192131637191, 0.28611932291904374,
          -0.7125224356962314]
    qf = [0.3772001207987872, -0.648355097971467, -0.4335239978873551, 1.5610974080191693, -1.0913696258664811,
          0.49274857874416966]
    with pytest.raises(RampError, match="joint 3 cannot be held on its velocity limit"):
        Probe(_UR5_6_ARM, np.array(q0), np.array(qf), [2, 3], 0.75, 5e-4)


@settings(max_examples=12, deadline=None)
@given(q0=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6), qf=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6))
def test_ramps_either_hold_their_locks_within_bounds_or_say_why(q0, qf) -> None:
    """UR5-6, random moves: the ramps raise RampError (a reason) or, simulated again from their arcs, keep
    every locked joint's torque within its bound and every speed within its limit, the down-ramp ending at
    rest at qf."""
    try:
        probe = Probe(_UR5_6_ARM, np.array(q0), np.array(qf), [], 0.75, 5e-4)
    except RampError as exc:
        assert str(exc)
        assume(False)
    for which in ("up", "down"):
        chk = probe.ramp(which)
        assert chk.torque.max() <= 1.0 + 1e-3 and chk.speed.max() <= 1.0 + 1e-3, (which, chk.torque, chk.speed)
    assert np.max(np.abs(probe.ramp("down").x - np.concatenate([qf, np.zeros(6)]))) < 1e-3
