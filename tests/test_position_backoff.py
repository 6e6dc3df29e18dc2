"""A direct value whose motion bulges past a position limit between the nodes (ocp.emtc._position_backoff).

The direct solve bounds the positions at its nodes only. Where a joint rides a position limit, the
piecewise-constant torques of the mesh carry the motion past it between the nodes. On three random RP moves
of ``benchmarks/near_min_time.py`` (seed 0, moves 5, 12 and 13) this is 0.07-0.17 mm, so the direct value
was ``direct_only``. The EMTC path now solves again with that limit moved inward by a multiple of the bulge.
Its verified motion keeps the arm's own limits, at a t_f a few 1e-5 above the mesh value.

The first test measures the bulge itself on a closed-form motion (the horizontal link, constant inertia).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from znw_pin import load_arm

import ocp.emtc as emtc
from ocp.core.direct import DirectSolution
from ocp.emtc import VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL, solve_emtc
from ocp.phase_simulation import simulate_phases
from ocp.velocity_emtc import direct_as_refined
from ocp.verification import VERIFY_POSITION_EXCESS_TOL
from test_direct_polish import _one_link_bang_bang  # the closed-form bang-bang motion

#: RP move 5 of ``benchmarks/near_min_time.py --arms rp`` (seed 0): the prismatic joint rides its lower
#: limit (-0.54 m) from about 0.59 s to 0.87 s.
RP_Q0 = [-1.8867213154181481, -0.36103208184062796]
RP_QF = [0.6824976587745213, 0.39195289666692]
RP_MESH_TF = 2.174093  # s, the 4-start multi-start's direct value (80 intervals), direct_only before


def test_limit_passes_measure_the_closed_form_motion():
    """The bang-bang rest-to-rest motion of the horizontal link rises monotonically from 0 to qf. With the upper
    limit moved to 0.9 qf it passes that limit by exactly 0.1 qf (at t_f, a sample), and it keeps clear of a
    lower limit at -0.3 by 0.3 (at t = 0). A joint without a limit gives nan."""
    arm, t, tau, q0, qf = _one_link_bang_bang()
    n_int = t.size - 1
    direct = DirectSolution(True, "test", float(t[-1]), t, np.zeros((t.size, 1)), np.zeros((t.size, 1)), tau,
                            np.zeros((n_int, 2)), 0, 0.0, n_int)
    motion = simulate_phases(arm.model, direct_as_refined(direct), q0)
    hi = 0.9 * float(qf[0])
    tight = dataclasses.replace(arm, q_lower=np.array([-0.3]), q_upper=np.array([hi]))
    below, above = emtc._limit_passes(tight, motion)
    assert above[0] == pytest.approx(0.1 * float(qf[0]), abs=1e-9)
    assert below[0] == pytest.approx(-0.3, abs=1e-12)
    free = dataclasses.replace(arm, q_lower=np.array([-np.inf]), q_upper=np.array([np.inf]))
    assert np.isnan(emtc._limit_passes(free, motion)).all()


@pytest.fixture(scope="module")
def rp():
    return load_arm("rp_set1")


def _solve(rp):
    return solve_emtc(rp, RP_Q0, RP_QF)


def test_a_bulge_past_a_position_limit_is_solved_again_inside_it(rp):
    """RP move 5: the answer is a verified motion (``direct_verified``). Its independent re-simulation ends at
    rest at the target and keeps the prismatic joint's lower limit, which it rides to within 1 mm. Its t_f is
    at most 1e-4 above the mesh value that bulged past the limit."""
    r = _solve(rp)
    assert r.status == "direct_verified" and r.found, r.message
    assert "passes r's lower limit by" in r.message and "moved inward by 2 x the excess" in r.message
    te = r.terminal_error
    assert te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
    motion = simulate_phases(rp.model, r.refined, np.asarray(RP_Q0))
    below, above = emtc._limit_passes(rp, motion)
    assert below[1] <= VERIFY_POSITION_EXCESS_TOL and np.nanmax(above) <= VERIFY_POSITION_EXCESS_TOL
    assert below[1] > -1e-3  # it rides the limit
    assert RP_MESH_TF <= r.tf <= RP_MESH_TF * (1.0 + 1e-4)
    assert r.peak_torque_ratio <= 1.0 + 1e-9


def test_without_the_backoff_the_bulging_value_stays_mesh_limited(rp, monkeypatch):
    """The same move with no back-off: the value is ``direct_only`` again (not a motion that keeps the
    limits), and the message says how far it passes the limit."""
    monkeypatch.setattr(emtc, "POSITION_BACKOFFS", ())
    r = _solve(rp)
    assert r.status == "direct_only" and not r.found, r.message
    assert "passes r's lower limit by" in r.message and "gave no verified motion" in r.message
