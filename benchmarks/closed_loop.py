"""Closed-loop benchmark (issue 11): cost of the re-planning loop and the Monte Carlo tables, in one run.

* cost: wall time of one simulated second at 1 kHz (4 RK4 substeps) with re-planning at 100 Hz, on the
  nominal plant (no early stop), median of ``--repeats``, on 2R (two_link_ibm7535) and UR5-3;
* nominal: the thesis scheme on the nominal model without noise (PD never on, ZNW t_f unchanged);
* Monte Carlo: ``--runs`` (default 100) runs, ±20 % link mass/COM/inertia, noise 1e-4 rad and 1e-4 rad/s,
  every controller, on both arms.

* slew (``--slew [R ...]``): step-switch ZNW vs slew-rate ZNW on 2R case 1 at 1000, 250, 100 N·m/s.

Usage: python benchmarks/closed_loop.py [--runs 100] [--repeats 5] [--arms 2r ur5] [--workers 2] [--slew]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from ocp.playback import emtc_playback_spec
from znw_pin import load_arm, solve_znw
from znw_pin.closed_loop import (
    LoopSettings,
    MonteCarloResult,
    ReplanZnwController,
    ThesisZnwController,
    default_gains,
    engine_replanner,
    library_controllers,
    nominal_plant,
    run_monte_carlo,
    simulate_loop,
)
from znw_pin.closed_loop.monte_carlo import summarize

ARMS = {
    "2r": (lambda: load_arm("two_link_ibm7535"), [0.975, 0.0], [0.0, 0.0]),
    "ur5": (lambda: load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]),
            [0.8, -0.6, 0.7], [0.0, 0.0, 0.0]),
}


def slew_table(rates: list[float]) -> list[dict]:
    """Step-switch ZNW vs slew-rate ZNW on 2R case 1 (q0 = (0.975, 0), qf = 0), each rate solved by continuation."""
    from znw_pin.slew import solve_slew_znw  # noqa: PLC0415

    arm = load_arm("two_link_ibm7535")
    rows = []
    print(f"{'rate N·m/s':>12}{'ZNW step t_f':>14}{'slew ZNW t_f':>14}{'increase':>10}{'q_sw':>12}{'q_r':>12}"
          f"{'verify err':>12}{'verifier':>9}{'solve s':>9}{'rollouts':>9}")
    for R in rates:
        r = solve_slew_znw(arm, [0.975, 0.0], [0.0, 0.0], [R, 10 * R])
        print(f"{R:>12g}{r.tf_step:>14.6f}{r.tf:>14.6f}{100 * (r.tf / r.tf_step - 1):>9.2f}%{r.switch_position[0]:>12.6f}"
              f"{r.final_ramp_position[0]:>12.6f}{max(r.verify_error, r.verify_velocity):>12.1e}{str(r.verifier):>9}"
              f"{r.solve_time_s:>9.2f}{r.rollouts:>9d}")
        rows.append(r.to_dict())
    return rows


def _targets(rep, cost: float | None, key: str) -> dict:
    """The issue's targets (section 3) beside the measured figures of the re-planning controller."""
    rows = [
        {"target": "replan lands (1e-3 rad, at rest, held 0.2 s)", "goal": ">= 95 %",
         "measured": 100 * rep.landed_fraction, "met": rep.landed_fraction >= 0.95},
        {"target": "replan lands with motion time <= 1.05 x true-plant ZNW t_f", "goal": ">= 95 %",
         "measured": 100 * rep.on_time_fraction, "met": rep.on_time_fraction >= 0.95},
        {"target": "replan motion time / true-plant ZNW t_f (median, max over landed runs)", "goal": "<= 1.05",
         "measured": [rep.motion_time_ratio_median, rep.motion_time_ratio_max], "met": rep.motion_time_ratio_max <= 1.05},
    ]
    if cost is not None:
        rows.append({"target": "wall s per simulated s (1 kHz, re-plan 100 Hz, nominal, no early stop)",
                     "goal": "<= 1 s" if key == "2r" else "stated", "measured": cost,
                     "met": (cost <= 1.0) if key == "2r" else None})
    lines = ["targets (issue 11, section 3):"]
    for r in rows:
        m = r["measured"]
        shown = (f"{m[0]:.4f} / {m[1]:.4f}" if isinstance(m, list) else
                 f"{m:.0f} %" if r["goal"].endswith("%") else f"{m:.3f}")
        verdict = "" if r["met"] is None else ("  met" if r["met"] else "  NOT met")
        lines.append(f"  {r['target']:<76} target {r['goal']:<9} measured {shown}{verdict}")
    return {"rows": rows, "lines": lines}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--arms", nargs="+", default=list(ARMS))
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--workers", type=int, default=2, help="processes of the Monte Carlo (default 2)")
    ap.add_argument("--skip-cost", action="store_true", help="only the Monte Carlo tables")
    ap.add_argument("--rows", metavar="PREFIX", help="save per-run rows to PREFIX.<arm>.jsonl as they come and resume "
                                                       "from the runs already there")
    ap.add_argument("--skip-mc", action="store_true", help="only the cost and nominal figures")
    ap.add_argument("--slew", nargs="*", type=float, metavar="R",
                    help="also the slew-rate ZNW on 2R case 1 at these rates of joint 1 (N·m/s; joint 2: 10 R); "
                         "default 1000 250 100 when given without values")
    args = ap.parse_args()
    out = {}
    for key in args.arms:
        make, q0, qf = ARMS[key]
        arm = make()
        plan = solve_znw(arm, q0, qf, velocity_limits=False)
        gains = default_gains(arm, np.asarray(qf))
        st = LoopSettings(t_end=1.0, stop_when_settled=False)
        walls, cpus, replan_s, n_replans = [], [], [], []
        for _ in range(0 if args.skip_cost else args.repeats):
            c = ReplanZnwController(arm, plan, gains, st.dt, engine_replanner())
            cpu0 = time.process_time()
            r = simulate_loop(nominal_plant(arm), c, np.asarray(q0), np.asarray(qf), st, np.random.default_rng(0))
            cpus.append(time.process_time() - cpu0)
            walls.append(r.wall_time_s)
            replan_s.append(r.info["replan_time_s"])
            n_replans.append(r.info["replans"])
        if walls:
            cost_target = "target <= 1 s wall" if key == "2r" else "no target: stated"
            print(f"[{arm.name}] cost {np.median(walls):.3f} s wall ({np.median(cpus):.3f} s CPU) per simulated second "
                  f"[{cost_target}]")
            print(f"[{arm.name}] one simulated second, 1 kHz, re-plan 100 Hz (while a joint accelerates): median wall "
                  f"{np.median(walls):.3f} s, CPU {np.median(cpus):.3f} s of {args.repeats} (re-planning "
                  f"{np.median(replan_s):.3f} s wall in {int(np.median(n_replans))} re-plans; load average "
                  f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
        c = ThesisZnwController(arm, plan, gains, st.dt)
        r = simulate_loop(nominal_plant(arm), c, np.asarray(q0), np.asarray(qf),
                          LoopSettings(t_end=2 * plan.tf + 0.5), np.random.default_rng(0))
        print(f"[{arm.name}] thesis scheme, nominal model, no noise: PD on at {r.takeover_time} (nan = never); "
              f"ZNW law holds every joint at {r.znw_end_time:.6f} s vs offline t_f {plan.tf:.6f} s; "
              f"final error {r.landing.final_error:.2e}")
        out[key] = {"cost_wall_s_per_simulated_s": float(np.median(walls)) if walls else None,
                    "cost_cpu_s_per_simulated_s": float(np.median(cpus)) if cpus else None}
        if args.skip_mc:
            continue
        lib = library_controllers()
        t0 = time.perf_counter()
        specs = [lib["thesis"], lib["replan"], lib["pd"], emtc_playback_spec(arm, q0, qf), lib["open-loop-znw"]]
        done: list[dict] = []
        path = f"{args.rows}.{key}.jsonl" if args.rows else None
        if path and os.path.exists(path):
            with open(path) as fh:
                done = [json.loads(line) for line in fh if line.strip()]
            done = done[: args.runs]
        fh = open(path, "a") if path else None  # noqa: SIM115

        def save(rows: dict) -> None:
            if fh is not None:
                fh.write(json.dumps(rows, default=float) + "\n")
                fh.flush()

        mc = None
        if len(done) < args.runs:
            mc = run_monte_carlo(arm, q0, qf, specs, runs=args.runs - len(done), first_run=len(done), seed=0, mismatch=0.2,
                                 plan=plan, workers=args.workers, on_run=save,
                                 settings=LoopSettings(t_end=5 * plan.tf + 1, position_noise=1e-4, velocity_noise=1e-4))
        if fh is not None:
            fh.close()
        if done:  # the saved runs and the new ones together
            per = {s.name: [d[s.name] for d in done] + (next(c for c in mc.controllers if c.name == s.name).per_run
                                                        if mc is not None else []) for s in specs}
            settings = mc.settings if mc is not None else {"reference": "ZNW t_f solved on each true plant"}
            mc = MonteCarloResult(summarize(per), {**settings, "runs": args.runs}, plan)
        print(f"[{arm.name}] Monte Carlo: {args.runs} runs, ±20 % link mass/COM/inertia, noise 1e-4 rad, 1e-4 rad/s "
              f"({time.perf_counter() - t0:.0f} s wall, {args.workers} processes, {len(done)} runs resumed); "
              f"nominal ZNW t_f = {plan.tf:.6f} s; reference: {mc.settings['reference']}")
        print(mc.table())
        rep = next(c for c in mc.controllers if c.name == "replan")
        ok = [x for x in rep.per_run if x["landed"] and x["final_error"] <= 1e-3
              and x["motion_time"] <= 1.05 * x["reference_tf"]]
        print(f"[{arm.name}] replan: landed within 1e-3 rad at rest AND motion time <= 1.05 x true-plant ZNW t_f in "
              f"{len(ok)}/{rep.runs} runs")
        targets = _targets(rep, out[key]["cost_wall_s_per_simulated_s"], key)
        for line in targets["lines"]:
            print(f"[{arm.name}] {line}")
        out[key].update({"monte_carlo": mc.to_dict(), "replan_target_runs": len(ok), "targets": targets["rows"]})
    if args.slew is not None:
        out["slew"] = slew_table(args.slew or [1000.0, 250.0, 100.0])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
