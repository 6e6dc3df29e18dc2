"""``benchmarks/bottleneck_ramps.py``: its ramp times in closed form, its planner samples, bad input (the kinematic
transfer it reports: ``tests/test_kinematic_transfer.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from bottleneck_ramps import ON_LIMIT, _planner_samples, _ramp_times, main  # noqa: E402

from ocp import solve_multi  # noqa: E402
from ocp.emtc import velocity_limit  # noqa: E402
from znw_pin import load_arm  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(up=st.floats(0.01, 1.0), cruise=st.floats(0.0, 2.0), down=st.floats(0.01, 1.0), vmax=st.floats(0.1, 10.0),
       sign=st.sampled_from([-1.0, 1.0]))
def test_ramp_times_of_a_trapezoid_are_its_closed_form(up, cruise, down, vmax, sign) -> None:
    """A trapezoidal speed (linear to ``vmax`` in ``up``, held for ``cruise``, linear to 0 in ``down``): it first
    reaches ON_LIMIT·vmax at ON_LIMIT·up, last leaves it ON_LIMIT·down before the end, and is on it for
    ``cruise + (1 − ON_LIMIT)(up + down)``; each to the sampling step (a sample at either side of a crossing)."""
    tf = up + cruise + down
    t = np.linspace(0.0, tf, 20001)
    v = sign * vmax * np.clip(np.minimum(t / up, (tf - t) / down), 0.0, 1.0)
    a, b, on = _ramp_times(t, v, vmax)
    dt = t[1] - t[0]
    assert a == pytest.approx(ON_LIMIT * up, abs=1.5 * dt)
    assert b == pytest.approx(ON_LIMIT * down, abs=1.5 * dt)
    assert on == pytest.approx(cruise + (1.0 - ON_LIMIT) * (up + down), abs=3 * dt)


def test_ramp_times_of_a_motion_below_the_limit_are_nan_with_no_time_on_it() -> None:
    t = np.linspace(0.0, 1.0, 101)
    a, b, on = _ramp_times(t, 0.5 * np.sin(np.pi * t), 1.0)
    assert np.isnan(a) and np.isnan(b) and on == 0.0


def test_planner_samples_are_its_motion_at_rest_at_both_ends_within_the_limits() -> None:
    """Move 1 of the UR5-3 benchmark (the elbow on its velocity limit): the sampled re-simulation starts and ends at
    rest (to 1e-6 rad/s), stays within every velocity limit, and spends time on the elbow's."""
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0, qf = np.array([0.4265431, 0.91798624, 0.17449997]), np.array([1.7402897, 1.26341422, -1.989046])
    m = solve_multi(arm, q0, qf)
    assert m.found
    t, v = _planner_samples(arm, m, q0, samples=801)
    vmax = velocity_limit(arm)
    assert t[0] == 0.0 and t[-1] == pytest.approx(m.tf, rel=1e-12)
    assert np.max(np.abs(v[0])) < 1e-6 and np.max(np.abs(v[-1])) < 1e-6
    assert np.all(np.abs(v) <= vmax * (1.0 + 1e-6))
    assert _ramp_times(t, v[:, 2], float(vmax[2]))[2] > 0.25 * m.tf


def test_missing_moves_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    assert main(["--moves", str(tmp_path)]) == 2
    err = capsys.readouterr()
    assert err.out == "" and err.err.count("\n") == 1 and "--moves" in err.err


def test_transfers_print_the_kinematic_transfer_of_every_set_of_ramps(tmp_path, capsys) -> None:
    """``--transfers`` on one UR5-6 move (move 9 of the benchmark, where the transfer fits with every helper
    helping): one table row per set of own helpers whose ramps exist, each with its fit, exit 0."""
    import json

    q0 = [-1.8379571552462615, 0.9280247826262431, 0.45749298779598657, -1.8865385395459158, 0.8768790913069613,
          -1.936033081905712]
    qf = [1.0318040094257124, 0.05103489304831221, 1.7164168831880247, -1.735670013103701, 1.365269118449533,
          -1.7332399649315944]
    (tmp_path / "moves.jsonl").write_text(json.dumps({"q0": q0, "qf": qf}) + "\n")
    assert main(["--arm", "ur5-6", "--moves", str(tmp_path), "--transfers"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith("| 0 |")]
    assert rows and all(r.rstrip().endswith(("| yes |", "| no |", "| - |")) for r in rows)
    assert any(r.rstrip().endswith("| yes |") for r in rows)
