"""The global audit of an EMTC extremal (ocp.global_audit): coarse direct solves from random starts
catch a local extremal of the fast path, and pass the minimum (2R grid moves of reports/two_link)."""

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


def test_solve_emtc_does_not_return_the_fast_paths_local_extremal():
    """End to end: the fast path finds the 1.6317 s extremal, the audit rejects it, the multi-start
    returns the minimum (and says why it ran)."""
    from ocp.emtc import solve_emtc

    arm = load_arm("two_link_ibm7535")
    r = solve_emtc(arm, Q0_LOCAL, None, velocity_limits=False)
    assert r.status == "solved" and r.found
    assert r.tf == pytest.approx(TF_MINIMUM, rel=1e-7)
    assert "global audit failed" in r.message
    g = solve_emtc(arm, Q0_GOOD, None, velocity_limits=False)
    assert g.tf == pytest.approx(TF_GOOD, rel=1e-7)
    d = g.to_dict()["emtc"]["audit"]
    assert d["passed"] is True and d["nodes"] == AUDIT_NODES and len(d["tfs"]) == AUDIT_STARTS
