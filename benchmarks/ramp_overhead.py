"""Where the planner's velocity-limited t_f exceeds EMTC's: the bottleneck joint's ramps, by what the other joints do.

On a velocity-limited move the bottleneck joint ``b`` (the largest ``|Δq_i|/v_max,i``) cannot arrive
before the velocity bound ``t_v = |Δq_b|/v_max,b``. It loses about half of each ramp on top of it: a
ramp of ``t_up`` from rest to ``v_max,b`` at a roughly constant acceleration covers the distance
of ``t_up/2`` at the limit, so ``t_f ≈ t_v + (t_up + t_down)/2``. How long the ramps take depends on the
other joints' torques through the coupling ``M(q)⁻¹``, and this script measures it, on the moves of
``benchmarks/near_min_time.py`` (its ``moves.jsonl``: q0, qf, the planner's and EMTC's t_f).

Each ramp is simulated from rest with ``b`` at its full torque toward its target (the down-ramp
backward in time from rest at qf), under three choices for the other joints:

* **locked:** held still (``q̈_i = 0``, the torque that holds them);
* **own:** full torque toward their own targets (the first arcs of the planner's coast plans), each
  locked when it reaches its velocity limit;
* **help:** full torque with the sign ``σ_b·sign((M⁻¹)_ib)`` at the ramp's rest end, each locked at
  its velocity limit. At that instant (rest), these signs give ``b`` the largest acceleration any
  torques within the bounds give it (``q̈_b`` is linear in ``τ``); later, the coupling changes.

Printed per move: ``t_v``, the estimate ``t_v + (t_up + t_down)/2`` under each choice, and the planner's
and EMTC's ``t_f − t_v`` beside the ramp term of each choice; then, over the moves where the planner
is more than 1 % above EMTC, the medians of both against the ramp terms. Where the planner's excess
follows *locked*/*own* and EMTC's *help*, the gap comes from the helpers: EMTC's joints push the
bottleneck up to speed (and then move on interior torques, which the planner's bang-bang arcs do
not have), the planner's coasts do not.

The simulation is semi-implicit Euler on Pinocchio's CRBA and RNEA (``--step``, s), each limit crossing
cut linearly within its step; gravity included. EMTC values that are no reference (status
``resimulation_failed``, or none) are skipped.

Usage::

    python benchmarks/near_min_time.py --arms ur5-6 --n 10 --out bench_ur56 --emtc-starts 0
    python benchmarks/ramp_overhead.py --arm ur5-6 --bench bench_ur56

Units: s, rad.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))

from near_min_time import ARMS  # noqa: E402  (the benchmark's arms, by the same keys)

from ocp.near_min_time.ramps import helping_signs  # noqa: E402  (the ramp stage's helping signs)
from znw_pin.mass_matrix import mass_matrix  # noqa: E402

CHOICES = ("locked", "own", "help")


def ramp_time(model, data, q: np.ndarray, b: int, signs: np.ndarray, u: np.ndarray, v_max: np.ndarray,
              locked: bool, direction: float, h: float, t_max: float = 2.0) -> float:
    """Time for ``b`` to reach ``v_max[b]`` from rest at ``q`` (``direction`` −1: backward in time) with
    ``signs·u`` on the free joints; the others held still (``locked``) or locked when they reach their
    own limits. ``inf`` when it does not within ``t_max``."""
    n = len(q)
    q, v, t = q.copy(), np.zeros(n), 0.0
    free = np.zeros(n, bool) if locked else np.ones(n, bool)
    free[b] = True
    tau = signs * u
    while t < t_max:
        f = np.flatnonzero(free)
        m = mass_matrix(model, data, q)
        rhs = tau - pin.rnea(model, data, q, v, np.zeros(n))
        a = np.zeros(n)
        a[f] = np.linalg.solve(m[np.ix_(f, f)], rhs[f])
        vn = v + direction * h * a
        if abs(vn[b]) >= v_max[b]:
            return t + h * (v_max[b] - abs(v[b])) / max(abs(vn[b]) - abs(v[b]), 1e-300)
        for j in f:
            if j != b and abs(vn[j]) >= v_max[j]:
                vn[j] = np.sign(vn[j]) * v_max[j]
                free[j] = False
        q = q + direction * h * vn
        v, t = vn, t + h
    return float("inf")


def ramp_terms(arm, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray, h: float) -> tuple[int, float, dict]:
    """``(b, t_v, {choice: (t_up + t_down)/2})`` of one move (module docstring)."""
    model, data = arm.model, arm.model.createData()
    u = np.asarray(arm.effort_limit, float)
    d = qf - q0
    b = int(np.argmax(np.abs(d) / v_max))
    sb = float(np.sign(d[b]))
    t_v = float(abs(d[b]) / v_max[b])
    out = {}
    for choice in CHOICES:
        total = 0.0
        for q, direction in ((q0, 1.0), (qf, -1.0)):
            # backward in time from rest at qf, b's torque has the opposite sign (it brakes in forward time)
            sgn = direction
            if choice == "help":
                signs = sgn * helping_signs(model, data, q, b, sb)
            else:
                signs = sgn * np.where(d != 0, np.sign(d), sb)
                signs[b] = sgn * sb
            total += ramp_time(model, data, q, b, signs, u, v_max, choice == "locked", direction, h)
        out[choice] = 0.5 * total
    return b, t_v, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", required=True, choices=sorted(ARMS), help="the arm key of near_min_time.py")
    ap.add_argument("--bench", required=True, help="an --out directory of near_min_time.py (its moves.jsonl)")
    ap.add_argument("--step", type=float, default=1e-4, help="simulation step, s")
    args = ap.parse_args(argv)
    from ocp.emtc import velocity_limit
    from znw_pin import load_arm

    path = Path(args.bench) / "moves.jsonl"
    if not path.is_file():
        print(f"--bench: no moves.jsonl in {args.bench}; give an --out directory of benchmarks/near_min_time.py",
              file=sys.stderr)
        return 2
    if not args.step > 0:
        print(f"--step: must be positive (s), got {args.step}", file=sys.stderr)
        return 2
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    name, kw = ARMS[args.arm]
    arm = load_arm(name, **kw)
    v_max = velocity_limit(arm)
    if not np.isfinite(v_max).all():
        print(f"--arm: {args.arm} has joints without a velocity limit; the ramps need one on every joint",
              file=sys.stderr)
        return 2
    wrong = [k for k, r in enumerate(rows) if len(r["q0"]) != arm.n]
    if wrong:
        print(f"--bench: moves {wrong} of {args.bench} do not have the {arm.n} joints of --arm {args.arm}", file=sys.stderr)
        return 2
    print(f"{args.arm}: t_f over the velocity bound t_v, and the ramp terms (t_up + t_down)/2 by the other joints' "
          f"torques (step {args.step:g} s)")
    print(f"{'move':>4} {'b':>22} {'t_v':>8} | {'estimate locked':>15} {'own':>8} {'help':>8} | "
          f"{'planner−t_v':>11} {'EMTC−t_v':>9} | {'ramps locked':>12} {'own':>7} {'help':>7} | gap")
    big = []
    for k, r in enumerate(rows):
        q0, qf = np.asarray(r["q0"], float), np.asarray(r["qf"], float)
        b, t_v, terms = ramp_terms(arm, q0, qf, v_max, args.step)
        mu = r["multi"]["tf"] if r["multi"].get("found") else None
        em = r["emtc"]["tf"] if r["emtc"].get("tf") is not None and r["emtc"]["status"] != "resimulation_failed" else None
        gap = (mu / em - 1.0) * 100.0 if mu is not None and em is not None else None
        fmt = (lambda x: f"{x:.4f}" if x is not None else "   -  ")
        print(f"{k:>4} {arm.joint_names[b]:>22} {t_v:8.4f} | {t_v + terms['locked']:15.4f} {t_v + terms['own']:8.4f} "
              f"{t_v + terms['help']:8.4f} | {fmt(mu - t_v if mu else None):>11} {fmt(em - t_v if em else None):>9} | "
              f"{terms['locked']:12.4f} {terms['own']:7.4f} {terms['help']:7.4f} | "
              + (f"{gap:+.2f} %" if gap is not None else "-"))
        if gap is not None and gap > 1.0:
            big.append((mu - t_v, em - t_v, terms))
    if big:
        med = statistics.median
        print(f"moves with the planner > 1 % above EMTC: {len(big)}; medians: planner t_f − t_v {med(e[0] for e in big):.4f}, "
              f"EMTC t_f − t_v {med(e[1] for e in big):.4f}; ramp terms locked "
              f"{med(e[2]['locked'] for e in big):.4f}, own {med(e[2]['own'] for e in big):.4f}, "
              f"help {med(e[2]['help'] for e in big):.4f}")
    else:
        print("no move with the planner more than 1 % above EMTC")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
