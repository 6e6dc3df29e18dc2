"""The global audit of an EMTC extremal (ocp.global_audit): coarse direct solves from the straight
line and random starts catch a local extremal of the fast path, and pass the minimum (2R grid moves
of reports/two_link, the thesis 2R case 4)."""

import math

import numpy as np
import pytest

from ocp.emtc import _perturbed_guess, build_problem
from ocp.global_audit import AUDIT_NODES, AUDIT_STARTS, audit_extremal
from znw_pin import load_arm

#: reports/two_link move 222: the 4-start multi-start's minimum 1.536745 s; the fast path's
#: bang-bang extremal (verified, Pontryagin-checked) 1.631656 s.
Q0_LOCAL = [math.pi, 2.243994752564138]
TF_LOCAL_EXTREMAL = 1.6316558720061192
TF_MINIMUM = 1.5367453957594333
#: move 153: the fast path's extremal is the minimum, 0.894764 s.
Q0_GOOD = [1.3463968515384828, -1.7951958020513104]
TF_GOOD = 0.8947639256569329


def _audit(q0, tf):
    arm = load_arm("two_link_ibm7535")
    problem = build_problem(arm, np.array(q0), np.zeros(2), velocity_limits=False)
    rng = np.random.default_rng(0)
    guesses = [_perturbed_guess(problem, AUDIT_NODES, rng) for _ in range(AUDIT_STARTS)]
    return audit_extremal(problem, tf, guesses)


def test_audit_catches_a_local_extremal():
    a = _audit(Q0_LOCAL, TF_LOCAL_EXTREMAL)
    assert a.passed is False, a.message
    # the coarse mesh lands in the minimum's basin, slightly above it (mesh error)
    assert TF_MINIMUM <= a.best_tf <= TF_MINIMUM * 1.005
    assert "below the extremal" in a.message and a.to_dict()["passed"] is False


def test_audit_passes_the_minimum():
    a = _audit(Q0_GOOD, TF_GOOD)
    assert a.passed is True, a.message
    assert TF_GOOD * (1 - 1e-9) <= a.best_tf <= TF_GOOD * 1.005


def test_solve_emtc_does_not_return_the_fast_paths_local_extremal(monkeypatch):
    """End to end: the fast path finds the 1.6317 s extremal, the audit rejects it, the multi-start
    returns the minimum (and says why it ran). The planner's seeds are those at t_f0 alone: with its
    shorter seed horizon (SEED_HORIZONS) it plans near the minimum itself here (1.536843 s; its
    refinement then fails the Pontryagin check and the multi-start runs for that reason)."""
    from ocp.emtc import solve_emtc
    from ocp.near_min_time import planner as planner_mod

    monkeypatch.setattr(planner_mod, "SEED_HORIZONS", ())
    arm = load_arm("two_link_ibm7535")
    r = solve_emtc(arm, Q0_LOCAL, None, velocity_limits=False)
    assert r.status == "solved" and r.found
    assert r.tf == pytest.approx(TF_MINIMUM, rel=1e-7)
    assert "global audit failed" in r.message
    g = solve_emtc(arm, Q0_GOOD, None, velocity_limits=False)
    assert g.tf == pytest.approx(TF_GOOD, rel=1e-7)
    d = g.to_dict()["emtc"]["audit"]
    # the straight line, then the random starts
    assert d["passed"] is True and d["nodes"] == AUDIT_NODES and len(d["tfs"]) == AUDIT_STARTS + 1


def test_the_straight_line_start_catches_the_thesis_2r_case4_local_extremal():
    """Thesis 2R case 4: its local extremal 1.620396 s (the thesis' own value, which the fast path
    returned with SciPy 1.15.3's SLSQP) is caught by the audit's first, deterministic start, the
    multi-start's straight line: at 30 intervals it reaches 1.603583 s, 1.04 % below, in the basin of
    the minimum 1.600571 s (where both random starts of the seed reached 1.622039 s)."""
    from ocp.core.guess import default_guess
    from znw_pin.cases import get_case

    c = get_case("two_link_case4")
    arm = load_arm(c.arm, gravity=c.gravity)
    problem = build_problem(arm, c.q0, c.qf)
    a = audit_extremal(problem, 1.6203958938653704, [default_guess(problem, AUDIT_NODES)])
    assert a.passed is False, a.message
    assert 1.600570786 <= a.best_tf <= 1.600570786 * 1.005 and "from start 1 of 1" in a.message
