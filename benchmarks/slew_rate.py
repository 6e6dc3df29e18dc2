"""Slew-rate-limited actuators (issue 11, section 2): ZNW vs EMTC on 2R case 1 at three slew rates.

Per rate R (N·m/s; joint 1: R, joint 2: 10 R, as ``benchmarks/closed_loop.py --slew``): the step-switch
ZNW t_f, the torque-only EMTC t_f (``solve_emtc(velocity_limits=False)``), the slew ZNW t_f and the slew
EMTC t_f (each verified by its own independent re-simulation), the ZNW/EMTC gap in %, the slew EMTC's
mesh check (t_f on N and 2N uniform intervals, then refined), the peak |τ|/τmax and |τ̇|/R of the
slew EMTC (and |τ̇|/R of the slew ZNW, whose held joint follows its holding torque) and the solve times; then the slew ZNW
solve time alone, median of ``--repeats`` (search and verification apart). Checks printed: slew EMTC
≤ slew ZNW at every rate, and the slew EMTC decreasing toward the step EMTC as R grows.

Usage: python benchmarks/slew_rate.py [--rates 1000 250 100] [--repeats 5] [--nodes 100] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from ocp.slew_emtc import CASE1_Q0, CASE1_QF, slew_comparison
from znw_pin import load_arm
from znw_pin.result import jsonable
from znw_pin.slew import solve_slew_znw


def znw_timing(arm, rates: list[float], repeats: int) -> list[dict]:
    """Median wall time of the slew ZNW search and of its Radau verification per rate, s."""
    solve_slew_znw(arm, CASE1_Q0, CASE1_QF, [rates[0], 10 * rates[0]])  # the compiled engine, once
    out = []
    for R in rates:
        ts, tv = [], []
        for _ in range(repeats):
            r = solve_slew_znw(arm, CASE1_Q0, CASE1_QF, [R, 10 * R])
            ts.append(r.solve_time_s)
            tv.append(r.verify_time_s)
        out.append({"rate": R, "solve_s_median": statistics.median(ts), "verify_s_median": statistics.median(tv),
                    "rollouts": r.rollouts, "stages": r.stages, "found": r.found})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", nargs="+", type=float, default=[1000.0, 250.0, 100.0], metavar="R",
                    help="slew-rate bound of joint 1, N·m/s (joint 2: 10 R)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of the slew ZNW timing (median)")
    ap.add_argument("--nodes", type=int, default=100, help="slew EMTC mesh intervals N (mesh check on 2N)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = ap.parse_args()
    arm = load_arm("two_link_ibm7535")
    t0 = time.perf_counter()
    rows = slew_comparison(args.rates, arm=arm, nodes=args.nodes)
    timing = znw_timing(arm, args.rates, args.repeats)
    wall = time.perf_counter() - t0
    ordered = sorted(rows, key=lambda r: -r["rate"])
    monotone = all(a["slew_emtc_tf"] <= b["slew_emtc_tf"] for a, b in zip(ordered, ordered[1:]))
    above_step = all(r["slew_emtc_tf"] >= r["emtc_step_tf"] for r in rows)
    checks = {"slew_emtc_le_slew_znw": all(r["emtc_le_znw"] for r in rows),
              "slew_emtc_decreases_with_rate": monotone, "slew_emtc_ge_step_emtc": above_step}
    if args.json:
        print(json.dumps(jsonable({"arm": arm.name, "q0": CASE1_Q0, "qf": CASE1_QF, "rows": rows,
                                   "znw_timing": timing, "checks": checks, "wall_s": wall}), indent=2))
        return
    r0 = rows[0]
    print(f"2R case 1 ({arm.name}, q0 = {CASE1_Q0} -> {CASE1_QF}); joint 2 rate 10 R")
    print(f"step-switch ZNW t_f = {r0['znw_step_tf']:.6f} s ({r0['time_s']['znw_step']:.3f} s); torque-only EMTC "
          f"t_f = {r0['emtc_step_tf']:.6f} s ({r0['time_s']['emtc_step']:.2f} s); step gap "
          f"{r0['step_gap_percent']:.2f} %")
    print(f"{'R N·m/s':>9}{'slew ZNW':>11}{'slew EMTC':>11}{'gap %':>8}{'EMTC N':>11}{'EMTC 2N':>11}"
          f"{'ZNW +%':>8}{'EMTC +%':>8}{'resim err':>11}{'tau pk':>9}{'rate pk':>9}{'ZNW rate pk':>12}{'t ZNW s':>9}"
          f"{'t EMTC s':>9}")
    for r in rows:
        m = r["slew_emtc_mesh"]["tf"]
        print(f"{r['rate']:>9.0f}{r['slew_znw_tf']:>11.6f}{r['slew_emtc_tf']:>11.6f}{r['gap_percent']:>8.2f}"
              f"{m[0]:>11.6f}{m[-1]:>11.6f}{100 * (r['slew_znw_tf'] / r['znw_step_tf'] - 1):>8.2f}"
              f"{100 * (r['slew_emtc_tf'] / r['emtc_step_tf'] - 1):>8.2f}{r['slew_emtc_terminal_error']:>11.1e}"
              f"{r['slew_emtc_peak_torque_ratio']:>9.6f}{r['slew_emtc_peak_rate_ratio']:>9.6f}"
              f"{r['slew_znw_peak_rate_ratio']:>12.6f}"
              f"{r['time_s']['slew_znw']:>9.3f}{r['time_s']['slew_emtc']:>9.2f}"
              + ("" if r["slew_znw_found"] and r["slew_emtc_found"]
                 else f"  NOT VERIFIED: {r['slew_znw_status']} / {r['slew_emtc_status']}"))
    print("slew ZNW solve alone (median of %d): " % args.repeats + "; ".join(
        f"R={t['rate']:.0f}: search {t['solve_s_median'] * 1e3:.1f} ms, verify {t['verify_s_median'] * 1e3:.0f} ms, "
        f"{t['rollouts']} rollouts" for t in timing))
    print("checks: " + ", ".join(f"{k} {'ok' if v else 'FAILED'}" for k, v in checks.items()) + f"; wall {wall:.1f} s")


if __name__ == "__main__":
    main()
