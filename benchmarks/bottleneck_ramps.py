"""Where the planner loses time on velocity-limited moves: how long the bottleneck joint takes to reach its limit.

On the Panda-7 benchmark moves the planner (:func:`ocp.solve_multi`) is 1.5-15 % above EMTC on six of
eight. Both motions have the same shape there: the *bottleneck* ``b`` (the joint with the largest
``|Δq_b|/v_max,b``, the velocity bound) cruises on its velocity limit for most of the move. What the
planner loses is in the two ramps, up to that limit and down from it. This probe measures them on both
motions, per move:

* ``bound``: the velocity bound ``max |Δq_j|/v_max,j``, s (no motion is faster);
* ``coast``: the decoupled coast estimate, the largest of
  :func:`ocp.near_min_time.planner.coast_times` (each joint alone, full torque at q0, its velocity
  limit, no coupling), s;
* ``ramps``: the ramp estimate of :func:`ocp.near_min_time.ramps.ramps` (``t_a + T_c + t_d``: ``b``
  pushed up to speed and down again by every other joint, the helpers), s, or why it has none;
* per motion (EMTC, planner): its t_f; ``up``, the time until ``|q̇_b|`` first reaches ``0.99 v_max,b``;
  ``down``, the time from when it last leaves it to t_f; ``on``, the time ``|q̇_b|`` spends at
  ``0.99 v_max,b`` or above. A motion whose bottleneck holds its limit from ``up`` to ``t_f − down``
  loses about half of ``up + down`` against the velocity bound; one whose ``on`` is shorter than
  that interval leaves the limit in between (or never reaches it: ``never``).

EMTC's motion is its verified answer's (the refined extremal, else the direct mesh's nodes); the
planner's is its plan re-simulated (:func:`ocp.near_min_time.planner.simulate_plan`). It reads the moves
of ``benchmarks/near_min_time.py`` (``moves.jsonl`` in its ``--out`` folder: q0, qf) and solves EMTC
again (about 15-90 s a move on the Panda)::

    python benchmarks/near_min_time.py --arms panda --n 8 --emtc-starts 0 --out /tmp/nmt_panda
    python benchmarks/bottleneck_ramps.py --arm panda --moves /tmp/nmt_panda

``--transfers`` (seconds, no EMTC) prints instead, per move and per set of the level stage's own helpers
(:func:`ocp.near_min_time.ramps.level_stage`), the ramps' transfer as a kinematic motion
(:func:`ocp.near_min_time.ramps.kinematic_transfer`, which the level stage tries first): its peak torque and
speed ratios, its end-state miss (integrated forward: where a helper's distance is out of reach within its
speed bound, the miss shows it) and how far it passes a position limit, and whether it fits. The ramps here are built on a problem whose time scale is the decoupled coast estimate (the
planner's is its first seed's t_f, so its ramps may differ a little).

A probe, for the planner's limits (the README's issue-10 notes): it measures motions, not speed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from near_min_time import ARMS, saved_moves  # noqa: E402

#: A joint is on its limit at this share of it or above.
ON_LIMIT = 0.99


def _ramp_times(t: np.ndarray, v: np.ndarray, vmax: float) -> tuple[float, float, float]:
    """(time to first reach ON_LIMIT·vmax, time from last leaving it to the end, time on it: the intervals
    of ``t`` with both ends at ON_LIMIT·vmax or above), s; the first two NaN when never."""
    at = np.abs(v) >= ON_LIMIT * vmax
    on = np.flatnonzero(at)
    held = float(np.sum(np.diff(t)[at[:-1] & at[1:]]))
    if on.size == 0:
        return float("nan"), float("nan"), held
    return float(t[on[0]] - t[0]), float(t[-1] - t[on[-1]]), held


def _planner_samples(arm, m, q0: np.ndarray, samples: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """The planner's answer re-simulated, sampled: (t, q̇) with shape (S,), (S, n)."""
    from ocp.near_min_time.planner import simulate_plan

    motion = simulate_plan(arm, m.plan(), q0)
    t = np.linspace(0.0, float(motion.bounds[-1]), samples)
    v = np.full((samples, arm.n), np.nan)
    for p in range(len(motion.bounds) - 1):
        a, b = float(motion.bounds[p]), float(motion.bounds[p + 1])
        sel = (t >= a) & (t <= b)
        if p in motion.dense and sel.any():
            v[sel] = np.array([np.asarray(motion.dense[p](ti), float).reshape(-1)[arm.n:] for ti in t[sel]])
    keep = np.all(np.isfinite(v), axis=1)
    return t[keep], v[keep]


def _s(x: float) -> str:
    return "never" if np.isnan(x) else f"{x:.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arm", default="panda", choices=sorted(ARMS))
    ap.add_argument("--moves", required=True, help="the --out folder of benchmarks/near_min_time.py (moves.jsonl)")
    ap.add_argument("--only", type=int, nargs="*", help="these move indices only")
    ap.add_argument("--transfers", action="store_true",
                    help="instead: per move and per set of the level stage's own helpers, the kinematic transfer "
                         "between the ramps (ocp.near_min_time.ramps.kinematic_transfer; no EMTC, seconds)")
    args = ap.parse_args(argv)

    from ocp import solve_multi
    from ocp.emtc import solve_emtc, velocity_limit
    from ocp.near_min_time.nlp import StructureProblem
    from ocp.near_min_time.planner import coast_times
    from ocp.near_min_time.ramps import RampError, ramps
    from ocp.near_min_time.shooting import Shooter
    from znw_pin import load_arm

    rows = saved_moves(args.moves)
    if rows is None:
        print(f"--moves: no moves.jsonl in {args.moves!r}; run benchmarks/near_min_time.py --out there first",
              file=sys.stderr)
        return 2
    name, kw = ARMS[args.arm]
    arm = load_arm(name, **kw)
    vmax = velocity_limit(arm)
    if args.transfers:
        from ocp.near_min_time.kinematic import kinematic_transfer
        from ocp.near_min_time.ramps import _own_sets

        print("| move | b | own helpers | ramps s | kinematic transfer: peak \\|τ\\|/τ_max (joint) | peak \\|q̇\\|/v_max "
              "| end miss | past a position limit | fits |")
        print("|---|---|---|---|---|---|---|---|---|")
    else:
        print("| move | b | bound s | coast s | ramps s | EMTC t_f | EMTC up / down / on s | planner t_f "
              "| planner up / down / on s | planner vs EMTC |")
        print("|---|---|---|---|---|---|---|---|---|---|")
    for k, row in enumerate(rows):
        if args.only and k not in args.only:
            continue
        q0, qf = np.asarray(row["q0"], float), np.asarray(row["qf"], float)
        own = np.abs(qf - q0) / vmax
        b = int(np.argmax(own))
        coast = float(np.max(coast_times(arm, q0, qf, vmax)))
        prob = StructureProblem(Shooter.for_model(arm.model, coast / 30), q0, qf, np.asarray(arm.effort_limit, float),
                                vmax, np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), coast,
                                np.isfinite(vmax))
        if args.transfers:
            for own_set in _own_sets(prob, b):
                try:
                    r = ramps(prob, arm.model, own=own_set)
                except (RampError, np.linalg.LinAlgError) as exc:
                    print(f"| {k} | {b} | {own_set or 'none'} | none ({exc}) | - | - | - | - | - |", flush=True)
                    continue
                kt = kinematic_transfer(prob, arm.model, r)
                j = int(np.argmax(kt.torque_ratio))
                print(f"| {k} | {b} | {own_set or 'none'} | {r.tf:.4f} | {kt.torque_ratio[j]:.2f} ({j}) | "
                      f"{np.max(kt.speed_ratio):.3f} | {kt.miss:.1e} | {kt.position_excess:.3g} | "
                      f"{'yes' if kt.fits else 'no'} |", flush=True)
            continue
        try:
            rp = f"{ramps(prob, arm.model).tf:.4f}"
        except (RampError, np.linalg.LinAlgError) as exc:
            rp = f"none ({exc})"
        e = solve_emtc(arm, q0, qf)
        ref = e.refined if e.refined is not None else e.direct_mesh
        if e.found and ref is not None:
            eu, ed, eo = _ramp_times(np.asarray(ref.t, float), np.asarray(ref.v, float)[:, b], float(vmax[b]))
            e_txt = f"{e.tf:.4f} | {_s(eu)} / {_s(ed)} / {eo:.3f}"
        else:
            e_txt = f"{e.status} | -"
        m = solve_multi(arm, q0, qf)
        if m.found:
            t, v = _planner_samples(arm, m, q0)
            pu, pd, po = _ramp_times(t, v[:, b], float(vmax[b]))
            m_txt = f"{m.tf:.4f} | {_s(pu)} / {_s(pd)} / {po:.3f}"
        else:
            m_txt = f"{m.status} | -"
        gap = f"{100.0 * (m.tf / e.tf - 1.0):+.2f} %" if e.found and m.found else "-"
        print(f"| {k} | {b} | {own[b]:.4f} | {coast:.4f} | {rp} | {e_txt} | {m_txt} | {gap} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
