"""Benchmark of the near-minimum-time planner (``solve_multi``) against EMTC and ZNW on random moves.

For each arm, ``--n`` random rest-to-rest moves (seeded; start and target uniform in the joint
limits, clipped to ±``--span`` rad or m, rejected when holding still at either end needs ≥ 95 % of a
bound), solved by ZNW (:func:`znw_pin.solve_znw`), EMTC (:func:`ocp.emtc.solve_emtc`) and the
planner (:func:`ocp.solve_multi`), with gravity and the URDF limits. One JSON line per move goes to
``--out``/moves.jsonl as soon as it is done (re-running with the same ``--out`` skips the moves
already there); at the end a table per arm (moves, share of multi within 1 % of the EMTC t_f,
median time ratio multi/EMTC, failures) is printed and the distribution of
``t_f(multi)/t_f(EMTC) − 1`` is drawn as a histogram (``--out``/near_min_time_hist.png).
With velocity limits every move also gets the bound ``max_i |Δq_i|/v_max,i`` (no motion within the
limits is faster), and the planner's and EMTC's t_f are printed over it (on the moves where it is at
least half the planner's t_f, i.e. where the limits shape the motion); EMTC values reported as
``resimulation_failed`` (their mesh does not resolve the arm's dynamics) are no reference; an EMTC
reference whose own
re-simulated motion is not at rest at the target or leaves the velocity limit (a ``direct_only``
mesh value: its piecewise-constant torques bulge past the limit between nodes) is listed, since its
t_f is then no feasible time and the 1 % comparison against it is indicative only.

Arms: ``2r`` (two_link_ibm7535), ``rp`` (rp_set1), ``ur5-3`` (UR5 pan/lift/elbow), ``ur5-6``,
``panda`` (the issue's arms), and the other example-robot-data arms of 5-7 joints by their names
(:data:`ZOO`: ``ur3``, ``ur10``, ``kinova``, ``z1``, ``xarm7``, ``so100``, ``so101``, ``talos_left_arm``;
not among the issue's targets: a survey of arms users load, e.g. ``--arms z1 xarm7 --n 2
--emtc-starts 0``). ``--reference`` adds, as move ``-1``, the arm's velocity-limited reference move of
``benchmarks/emtc_speed.py`` (``ur5_vel``, ``panda_vel``; UR5-6 and Panda only). Example::

    python benchmarks/near_min_time.py --arms 2r rp --n 20
    python benchmarks/near_min_time.py --arms ur5-3 --n 3 --emtc-starts 2
    python benchmarks/near_min_time.py --arms ur5-6 panda --n 3 --emtc-starts 0 --reference

Units: s, rad or m.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

ARMS = {
    "2r": ("two_link_ibm7535", {}),
    "rp": ("rp_set1", {}),
    "ur5-3": ("ur5", {"joints": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]}),
    "ur5-6": ("ur5", {}),
    "panda": ("panda", {}),
}
#: Further example-robot-data arms (the URDFs' own limits), loaded by name.
ZOO = ("ur3", "ur10", "kinova", "z1", "xarm7", "so100", "so101", "talos_left_arm")
ARMS.update({name: (name, {}) for name in ZOO})

#: The velocity-limited reference moves of ``benchmarks/emtc_speed.py`` (``--reference``): (q0, qf).
REFERENCE = {
    "ur5-6": ([0.8, -0.6, 0.7, 0.5, 0.6, 0.9], [0.0] * 6),
    "panda": ([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.5], [0.3, 0.2, -0.2, -1.2, 0.2, 1.8, 0.8]),
}


def random_moves(arm, n: int, seed: int, span: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random (q0, qf) pairs within the limits (±span), each holdable at rest."""
    from znw_pin import holding_torque

    rng = np.random.default_rng(seed)
    lo = np.maximum(arm.q_lower, -span)
    hi = np.minimum(arm.q_upper, span)
    data = arm.new_data()
    out = []
    while len(out) < n:
        q0, qf = rng.uniform(lo, hi), rng.uniform(lo, hi)
        ok = True
        for q in (q0, qf):
            tau = holding_torque(arm.model, data, q, np.zeros(arm.n), np.ones(arm.n, dtype=bool), np.zeros(arm.n))
            ok &= bool(np.all(np.abs(tau) < 0.95 * arm.effort_limit))
        if ok:
            out.append((q0, qf))
    return out


def saved_moves(folder) -> list[dict] | None:
    """The moves a run saved in ``folder`` (its ``--out``: ``moves.jsonl``, one JSON object a line), None
    when it has none."""
    path = Path(folder) / "moves.jsonl"
    if not path.is_file():
        return None
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def multi_record(m, wall: float, cpu: float) -> dict:
    """The JSON record of one planner answer (``wall``/``cpu``: its wall and process CPU time, s)."""
    return {"status": str(m.status), "found": m.found, "tf": m.tf if math.isfinite(m.tf) else None,
            "time_s": wall, "cpu_s": cpu, "solve_time_s": m.solve_time_s, "patterns": m.patterns,
            "terminal_position": m.terminal_error.position if m.terminal_error else None,
            "terminal_velocity": m.terminal_error.velocity if m.terminal_error else None,
            "peak_velocity_ratio": m.peak_velocity_ratio, "peak_torque_ratio": m.peak_torque_ratio,
            "message": m.message, "pmp_passed": (m.pmp or {}).get("passed"), "n_rollouts": m.n_rollouts}


def solve_multi_timed(arm, q0, qf) -> dict:
    from ocp import solve_multi

    t, c = time.perf_counter(), time.process_time()
    m = solve_multi(arm, q0, qf)
    return multi_record(m, time.perf_counter() - t, time.process_time() - c)


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


def velocity_bound(arm, q0, qf) -> float | None:
    """``max_i |qf_i − q0_i| / v_max,i``, s (:func:`ocp.invariants.velocity_bound`): no motion within
    the velocity limits is faster (a rigorous lower bound on every t_f here, EMTC's included; None
    without velocity limits)."""
    from ocp.emtc import velocity_limit
    from ocp.invariants import velocity_bound as bound

    b = bound(q0, qf, velocity_limit(arm))
    return b if math.isfinite(b) else None


def emtc_within_limits(e: dict) -> bool | None:
    """Whether EMTC's re-simulated motion ends at rest at the target and stays within the velocity
    limit, by the planner's acceptance (:data:`ocp.verification.VERIFY_POSITION_TOL` and
    ``VERIFY_VELOCITY_TOL``, velocity ratio 1 + 1e-3); None when not recorded."""
    from ocp.verification import VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL

    if e.get("terminal_position") is None:
        return None
    pv = e.get("peak_velocity_ratio")
    return bool(e["terminal_position"] <= VERIFY_POSITION_TOL and e["terminal_velocity"] <= VERIFY_VELOCITY_TOL
                and (pv is None or pv <= 1.0 + 1e-3))


def solve_emtc_timed(arm, q0, qf, emtc_starts: int) -> dict:
    """EMTC's record; ``planner_s``: the wall time of its own calls of the planner (its fast path's two
    plans, the planner invariant's), measured by a timing wrapper around ``ocp.near_min_time.solve_multi``
    for the duration of the solve."""
    import ocp.near_min_time as nmt
    from ocp.emtc import solve_emtc

    inner = [0.0]
    plain = nmt.solve_multi

    def timed_multi(*a, **k):
        t0 = time.perf_counter()
        try:
            return plain(*a, **k)
        finally:
            inner[0] += time.perf_counter() - t0

    t, c = time.perf_counter(), time.process_time()
    nmt.solve_multi = timed_multi
    try:
        e = solve_emtc(arm, q0, qf, starts=emtc_starts or None)
        te = e.terminal_error
        return {"status": str(e.status), "found": e.found, "tf": e.tf if math.isfinite(e.tf) else None,
                "time_s": time.perf_counter() - t, "cpu_s": time.process_time() - c, "planner_s": inner[0],
                "patterns": e.patterns,
                "message": getattr(e, "message", ""),
                # the independent re-simulation of the returned control (on direct_only: of the mesh's
                # piecewise-constant torques), so that a reference outside the limits is seen as such
                "terminal_position": te.position if te else None, "terminal_velocity": te.velocity if te else None,
                "peak_velocity_ratio": _finite(getattr(e, "peak_velocity_ratio", None)),
                "peak_torque_ratio": _finite(e.peak_torque_ratio)}
    except Exception as exc:  # noqa: BLE001 - a benchmark records failures
        return {"status": f"error: {exc}", "found": False, "tf": None, "time_s": time.perf_counter() - t,
                "cpu_s": time.process_time() - c, "planner_s": inner[0]}
    finally:
        nmt.solve_multi = plain


def toppra_timed(arm, q0, qf) -> dict:
    """TOPP-RA on the straight joint-space path (same torque and velocity limits): a feasible motion,
    so an upper bound on EMTC (:mod:`ocp.toppra_bound`; None without toppra)."""
    from ocp.emtc import velocity_limit
    from ocp.toppra_bound import straight_path_time

    t = time.perf_counter()
    vm = velocity_limit(arm)
    tf = straight_path_time(arm.model, q0, qf, arm.effort_limit, np.where(np.isfinite(vm), vm, 1e6))
    return {"tf": tf, "time_s": time.perf_counter() - t}


def run_move(arm, q0, qf, emtc_starts: int, emtc: bool = True) -> dict:
    from znw_pin import solve_znw

    rec: dict = {"q0": q0.tolist(), "qf": qf.tolist(), "velocity_bound": velocity_bound(arm, q0, qf)}
    t = time.perf_counter()
    z = solve_znw(arm, q0, qf, trajectory=False)
    rec["znw"] = {"status": str(z.status), "found": z.found, "tf": z.tf if math.isfinite(z.tf) else None,
                  "time_s": time.perf_counter() - t}
    rec["multi"] = solve_multi_timed(arm, q0, qf)
    rec["toppra"] = toppra_timed(arm, q0, qf)
    rec["emtc"] = (solve_emtc_timed(arm, q0, qf, emtc_starts) if emtc else
                   {"status": "not run (--no-emtc)", "found": False, "tf": None, "time_s": 0.0, "cpu_s": 0.0})
    return rec


def summarize(rows: list[dict]) -> dict:
    """Per-arm statistics (see module docstring)."""
    n = len(rows)
    # an EMTC value whose own motion misses the target by more than a mesh error (resimulation_failed:
    # the discretized model's optimum, not a time of the arm) is no reference
    with_emtc = [r for r in rows if r["emtc"]["tf"] is not None and r["emtc"]["status"] != "resimulation_failed"]
    verified_emtc = [r for r in rows if r["emtc"]["found"]]
    ratios = [r["multi"]["tf"] / r["emtc"]["tf"] - 1.0 for r in with_emtc if r["multi"]["found"] and r["emtc"]["tf"]]
    within = [r for r in with_emtc if r["multi"]["found"] and r["multi"]["tf"] <= 1.01 * r["emtc"]["tf"]]
    within_v = [r for r in verified_emtc if r["multi"]["found"] and r["multi"]["tf"] <= 1.01 * r["emtc"]["tf"]]
    tratio = [r["multi"]["time_s"] / r["emtc"]["time_s"] for r in rows if r["emtc"]["time_s"] > 0]
    # EMTC's own planner runs (records from before this field have none)
    share = [r["emtc"]["planner_s"] / r["emtc"]["time_s"] for r in rows
             if r["emtc"].get("planner_s") is not None and r["emtc"]["time_s"] > 0]
    cratio = [r["multi"]["cpu_s"] / r["emtc"]["cpu_s"] for r in rows
              if r["emtc"].get("cpu_s") and r["multi"].get("cpu_s")]
    missed = [r for r in verified_emtc if not r["multi"]["found"]]
    topp = [r for r in rows if (r.get("toppra") or {}).get("tf") and r["multi"]["found"]]
    topp_le = [r for r in topp if r["multi"]["tf"] <= r["toppra"]["tf"] * (1 + 1e-9)]
    outside = [r for r in with_emtc if not r["emtc"]["found"] and emtc_within_limits(r["emtc"]) is False]
    # the velocity bound is informative where the limits shape the motion: moves whose bound is at least
    # half the planner's t_f
    vb_rows = [r for r in rows if r["multi"]["found"] and r.get("velocity_bound")
               and r["velocity_bound"] >= 0.5 * r["multi"]["tf"]]
    over_vb = [r["multi"]["tf"] / r["velocity_bound"] - 1.0 for r in vb_rows]
    emtc_vb = [r["emtc"]["tf"] / r["velocity_bound"] - 1.0 for r in vb_rows if r in with_emtc]
    znw_bad = [r for r in rows if not r["znw"]["found"]]
    znw_bad_served = [r for r in znw_bad if r["multi"]["found"]]
    # EMTC references verified after the continuity polish (ocp.continuity_polish), and of those in closed loop
    # (ocp.tracking_check): their messages say so
    polished = [r for r in verified_emtc if "every interval's exact motion joins the next" in r["emtc"].get("message", "")]
    tracked = [r for r in polished if "under a tracking feedback" in r["emtc"].get("message", "")]
    return {
        "moves": n,
        "emtc_tf": len(with_emtc),
        "emtc_verified": len(verified_emtc),
        "emtc_continuity_polished": len(polished),
        "emtc_closed_loop": len(tracked),
        "multi_verified": sum(r["multi"]["found"] for r in rows),
        "within_1pct": len(within) / len(with_emtc) if with_emtc else float("nan"),
        "within_1pct_of_verified": f"{len(within_v)}/{len(verified_emtc)}",
        "median_gap_pct": 100 * float(np.median(ratios)) if ratios else float("nan"),
        "max_gap_pct": 100 * float(np.max(ratios)) if ratios else float("nan"),
        "median_time_ratio": float(np.median(tratio)) if tratio else float("nan"),
        "median_cpu_ratio": float(np.median(cratio)) if cratio else float("nan"),
        "median_emtc_planner_share": float(np.median(share)) if share else float("nan"),
        "emtc_planner_share_moves": len(share),
        "multi_failures": [f"#{r.get('index')}: {r['multi']['status']}" for r in rows if not r["multi"]["found"]],
        "emtc_failures": [f"#{r.get('index')}: {r['emtc']['status']}" for r in rows if not r["emtc"]["found"]],
        "median_multi_time_s": float(np.median([r["multi"]["time_s"] for r in rows])) if rows else float("nan"),
        "median_emtc_time_s": float(np.median([r["emtc"]["time_s"] for r in rows])) if rows else float("nan"),
        "multi_missed_verified_emtc": len(missed),
        "znw_not_found": len(znw_bad),
        "znw_not_found_multi_found": len(znw_bad_served),
        "multi_le_toppra": f"{len(topp_le)}/{len(topp)}",
        "median_multi_over_toppra": float(np.median([r["multi"]["tf"] / r["toppra"]["tf"] for r in topp]))
        if topp else float("nan"),
        "multi_over_znw": [r["multi"]["tf"] / r["znw"]["tf"] for r in rows if r["multi"]["found"] and r["znw"]["tf"]],
        "ratios": ratios,
        "emtc_outside_limits": [f"#{r.get('index')}: {r['emtc']['status']} re-simulated "
                                f"{r['emtc']['terminal_position']:.1e} / {r['emtc']['terminal_velocity']:.1e} "
                                f"from rest at the target, peak |v|/limit {r['emtc']['peak_velocity_ratio'] or float('nan'):.4f}"
                                for r in outside],
        "multi_over_velocity_bound_pct": [100 * x for x in over_vb],
        "emtc_over_velocity_bound_pct": [100 * x for x in emtc_vb],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=["2r", "rp"], choices=sorted(ARMS))
    ap.add_argument("--n", type=int, default=20, help="moves per arm")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--span", type=float, default=2.0, help="sample within ±span of zero (and the limits)")
    ap.add_argument("--emtc-starts", type=int, default=4,
                    help="EMTC multi-start count; 0 = solve_emtc's default (starts=None: its fast path, which "
                         "refines a bang-bang plan of solve_multi, then the multi-start if that fails)")
    ap.add_argument("--out", default="near_min_time_bench")
    ap.add_argument("--rerun-multi", action="store_true",
                    help="re-solve only the planner on the moves already in --out (EMTC kept), e.g. after a change")
    ap.add_argument("--rerun-emtc", action="store_true",
                    help="with --rerun-multi: re-solve EMTC too (both timed under the same load)")
    ap.add_argument("--no-emtc", action="store_true", help="ZNW, multi and TOPP-RA only (EMTC not run)")
    ap.add_argument("--reference", action="store_true",
                    help="also the arm's velocity-limited reference move of emtc_speed.py (move -1; ur5-6, panda)")
    ap.add_argument("--summary-only", action="store_true",
                    help="no solving: the table and histogram of the moves already in --out (any number per arm)")
    args = ap.parse_args(argv)
    from znw_pin import load_arm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "moves.jsonl"
    done: dict = {}
    if path.exists():
        for line in path.read_text().splitlines():
            r = json.loads(line)
            done[(r["arm"], r["index"])] = r
    if args.rerun_multi:
        from znw_pin import load_arm as _load

        arms = {}
        for k_, rec in sorted(done.items()):
            if rec["arm"] not in args.arms:
                continue
            if rec["arm"] not in arms:
                arms[rec["arm"]] = _load(ARMS[rec["arm"]][0], **ARMS[rec["arm"]][1])
            if args.rerun_emtc:
                rec["emtc"] = solve_emtc_timed(arms[rec["arm"]], np.asarray(rec["q0"]), np.asarray(rec["qf"]),
                                               args.emtc_starts)
            rec["multi"] = m = solve_multi_timed(arms[rec["arm"]], np.asarray(rec["q0"]), np.asarray(rec["qf"]))
            print(f"{k_}: multi {m['status']} {m['tf']} {m['patterns']} vs emtc {rec['emtc']['status']} {rec['emtc']['tf']} "
                  f"({m['time_s']:.3f} s)", flush=True)
        path.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    for key in [] if args.summary_only else args.arms:
        name, kw = ARMS[key]
        arm = load_arm(name, **kw)
        moves = list(enumerate(random_moves(arm, args.n, args.seed, args.span)))
        if args.reference and key in REFERENCE:
            moves.insert(0, (-1, tuple(np.asarray(x, float) for x in REFERENCE[key])))
        for k, (q0, qf) in moves:
            if (key, k) in done:
                continue
            rec = run_move(arm, q0, qf, args.emtc_starts, emtc=not args.no_emtc)
            rec.update(arm=key, index=k)
            done[(key, k)] = rec
            with path.open("a") as fh:
                fh.write(json.dumps(rec) + "\n")
            e, m = rec["emtc"], rec["multi"]
            print(f"{key} #{k}: multi {m['status']} {m['tf']} ({m['time_s']:.3f} s), emtc {e['status']} {e['tf']} "
                  f"({e['time_s']:.2f} s), znw {rec['znw']['status']} {rec['znw']['tf']}", flush=True)
    stats = {}
    print("\n| arm | moves | EMTC t_f (verified) | multi verified | within 1 % of EMTC | median gap % | max gap % | "
          "median time multi/EMTC (wall; CPU) | median multi s | median EMTC s | verified EMTC missed | "
          "ZNW not found (multi found) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key in args.arms:
        rows = [r for (a, _k), r in sorted(done.items()) if a == key and (args.summary_only or _k < args.n)]
        st = summarize(rows)
        stats[key] = st
        print(f"| {key} | {st['moves']} | {st['emtc_tf']} ({st['emtc_verified']}) | {st['multi_verified']} | "
              f"{100 * st['within_1pct']:.0f} % | {st['median_gap_pct']:.3f} | {st['max_gap_pct']:.3f} | "
              f"{st['median_time_ratio']:.3f}; {st['median_cpu_ratio']:.3f} | {st['median_multi_time_s']:.3f} | "
              f"{st['median_emtc_time_s']:.2f} | "
              f"{st['multi_missed_verified_emtc']} | {st['znw_not_found']} ({st['znw_not_found_multi_found']}) |")
    for key, st in stats.items():
        # the issue's three targets beside the measured figures
        w, tr, miss = st["within_1pct"], st["median_time_ratio"], st["multi_missed_verified_emtc"]
        verdict = (lambda ok: "met" if ok else "missed")
        print(f"{key}: targets — within 1 % of EMTC on >= 90 % of moves: {100 * w:.0f} % of {st['emtc_tf']} with an "
              f"EMTC reference ({verdict(w >= 0.9) if st['emtc_tf'] else 'no reference'}); time multi/EMTC <= 0.1: "
              f"median {tr:.3f} ({verdict(tr <= 0.1)}); a verified plan wherever EMTC has one: {miss} missed of "
              f"{st['emtc_verified']} ({verdict(miss == 0) if st['emtc_verified'] else 'no verified EMTC'})")
        if st["emtc_planner_share_moves"]:
            # EMTC builds on the planner: its fast path plans twice (from the ZNW and the double-integrator
            # seeds), so where it answers, a share s of EMTC's time in those runs puts multi/EMTC near s/2
            # (0.1 needs s <= 0.2); the velocity path runs the planner once, for its invariant
            print(f"{key}: EMTC's own planner runs (the fast path's two plans, the planner invariant's run) take a "
                  f"median {100 * st['median_emtc_planner_share']:.0f} % of its time "
                  f"({st['emtc_planner_share_moves']} moves)")
        oz = st["multi_over_znw"]
        print(f"{key}: within 1 % of a verified EMTC t_f: {st['within_1pct_of_verified']}")
        if st["emtc_continuity_polished"]:
            print(f"{key}: EMTC references verified after the continuity polish (their mesh's replay missed): "
                  f"{st['emtc_continuity_polished']} of {st['emtc_verified']}, {st['emtc_closed_loop']} of them under "
                  "a tracking feedback (the polished replay still missed)")
        print(f"{key}: multi <= TOPP-RA straight path on {st['multi_le_toppra']} (median multi/TOPP-RA "
              f"{st['median_multi_over_toppra']:.3f}); median multi/ZNW t_f {np.median(oz) if oz else float('nan'):.3f}")
        if st["multi_over_velocity_bound_pct"]:
            mv, ev = st["multi_over_velocity_bound_pct"], st["emtc_over_velocity_bound_pct"]
            print(f"{key}: over the velocity bound max|dq_i|/v_max,i (no motion is faster; the {len(mv)} moves "
                  f"where it is at least half the planner's t_f): multi median {np.median(mv):.2f} % (max "
                  f"{np.max(mv):.2f} %), EMTC median {np.median(ev) if ev else float('nan'):.2f} % "
                  f"({len(ev)} references)")
        if st["emtc_outside_limits"]:
            print(f"{key}: EMTC references whose own motion is not within the limits (their t_f is no "
                  f"feasible time; the 1 % comparison against them is indicative only): {st['emtc_outside_limits']}")
        if st["multi_failures"] or st["emtc_failures"]:
            print(f"{key}: multi not verified {st['multi_failures']}; EMTC not verified {st['emtc_failures']}")
    (out / "summary.json").write_text(json.dumps({k: {kk: vv for kk, vv in v.items()} for k, v in stats.items()}, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    topp = {key: [r["multi"]["tf"] / r["toppra"]["tf"] - 1.0 for (a, _k), r in sorted(done.items())
                  if a == key and r["multi"]["found"] and (r.get("toppra") or {}).get("tf")] for key in args.arms}
    two = any(topp.values())
    fig, axes = plt.subplots(1, 2 if two else 1, figsize=(12 if two else 7, 4))
    ax = axes[0] if two else axes
    for key, st in stats.items():
        if st["ratios"]:
            ax.hist(100 * np.asarray(st["ratios"]), bins=30, alpha=0.6, label=f"{key} ({len(st['ratios'])})")
    ax.axvline(1.0, color="k", ls="--", lw=1, label="1 %")
    ax.set_xlabel("t_f(multi) / t_f(EMTC) − 1  [%]")
    ax.set_ylabel("moves")
    ax.legend()
    if two:
        ax2 = axes[1]
        for key, v in topp.items():
            if v:
                ax2.hist(100 * np.asarray(v), bins=20, alpha=0.6, label=f"{key} ({len(v)})")
        ax2.axvline(0.0, color="k", ls="--", lw=1)
        ax2.set_xlabel("t_f(multi) / t_f(TOPP-RA straight path) − 1  [%]  (TOPP-RA ≥ EMTC)")
        ax2.legend()
    fig.tight_layout()
    fig.savefig(out / "near_min_time_hist.png", dpi=120)
    print(f"histogram: {out / 'near_min_time_hist.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
