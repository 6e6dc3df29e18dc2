"""EMTC speed benchmark (issue 10 §1): the full pipeline (starts, refinement, re-simulation,
Pontryagin check, invariants) on the target problems, medians over ``--repeats`` runs.

    python benchmarks/emtc_speed.py                  # every problem, table
    python benchmarks/emtc_speed.py --only 2r report --repeats 3 --json

Problems (targets of the issue, seconds, on a 2-core machine); the table gives per row the status,
t_f, the Pontryagin verdict, the path that answered (``fast``: bang-bang fast path; ``velocity``: the
velocity-limited path of ``ocp.velocity_emtc``; ``multi-start``), and the independent re-simulation
(terminal position/velocity error, peak |tau|/limit and |v|/limit):

* ``ur5``: UR5-6 torque only, q0 = [0.8,-0.6,0.7,0.5,0.6,0.9] -> 0 (target 10 s)
* ``ur5_vel``: the same with the URDF velocity limits (target 20 s)
* ``panda_vel``: Panda-7 with the URDF velocity limits, q0=[0,0,0,-1.5,0,1.5,0.5] ->
  [0.3,0.2,-0.2,-1.2,0.2,1.8,0.8] (target 20 s)
* ``2r``: two_link_ibm7535 q0 = [0.975, 0] (thesis 2R case 1, target 1 s)
* ``report``: ``znw report --no-closed-loop`` in full mode (the twelve thesis cases, which the
  target was set on), in a temporary directory (target 10 s)
* ``report_cl``: the default ``znw report``, with the closed-loop section that came later (issue 11:
  4 Monte Carlo runs of 5 controllers on a ±20 % plant), for information (no target)

One-time costs (code generation and compilation of the cached kernels, per arm) are measured
before the timed runs and reported separately (``one_time`` in the JSON); so is the per-process
import of ``toppra`` (it imports ``matplotlib.pyplot``; ``toppra_import_s`` of each run), done
before the timed solve. Each run is a fresh process (first solve of the process, ``wall_s``);
``--warm`` also times a second solve in it (``warm_wall_s``). ``--timeout`` bounds
each run (a run past it is reported as ``timeout``).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import tempfile
import time

#: Also time a second solve in the same process (``--warm``).
WARM = bool(os.environ.get("EMTC_SPEED_WARM"))

TARGETS: dict[str, float | None] = {"ur5": 10.0, "ur5_vel": 20.0, "panda_vel": 20.0, "2r": 1.0, "report": 10.0,
                                    "report_cl": None}

PROBLEMS = {
    "ur5": ("ur5", [0.8, -0.6, 0.7, 0.5, 0.6, 0.9], None, False),
    "ur5_vel": ("ur5", [0.8, -0.6, 0.7, 0.5, 0.6, 0.9], None, True),
    "panda_vel": ("panda", [0, 0, 0, -1.5, 0, 1.5, 0.5], [0.3, 0.2, -0.2, -1.2, 0.2, 1.8, 0.8], True),
    "2r": ("two_link_ibm7535", [0.975, 0.0], None, False),
}


def _run_emtc(name: str, queue: mp.Queue) -> None:
    from znw_pin import load_arm
    from ocp.emtc import solve_emtc

    arm_name, q0, qf, vel = PROBLEMS[name]
    arm = load_arm(arm_name)
    t_imp = time.perf_counter()
    from ocp.toppra_bound import toppra_available
    toppra_available()  # one-time per process: toppra imports matplotlib.pyplot (~1-4 s)
    t_imp = time.perf_counter() - t_imp
    t0 = time.perf_counter()
    r = solve_emtc(arm, q0, qf, velocity_limits=vel)
    wall = time.perf_counter() - t0
    warm = None
    if WARM:
        t1 = time.perf_counter()
        solve_emtc(arm, q0, qf, velocity_limits=vel)
        warm = time.perf_counter() - t1
    te = r.terminal_error
    path = ("fast" if r.message.startswith("fast path") else
            "velocity" if "velocity-limited path (" in r.message else "multi-start")
    queue.put({"wall_s": wall, "warm_wall_s": warm, "toppra_import_s": t_imp, "status": str(r.status), "tf": r.tf, "pmp_ok": r.pmp_ok,
               "patterns": list(r.patterns), "fast_path": r.message.startswith("fast path"), "path": path,
               "message": r.message, "peak_velocity_ratio": r.peak_velocity_ratio,
               "peak_torque_ratio": r.peak_torque_ratio,
               "terminal_error": None if te is None else {"position": te.position, "velocity": te.velocity},
               "invariants": [c.to_dict() for c in r.invariants]})


def _one_time(name: str, queue: mp.Queue) -> None:
    """Kernel build/compile costs of the arm (a fresh process; 0 when already cached on disk)."""
    from znw_pin import load_arm
    from znw_pin.compiled import compiled_dynamics
    from ocp.compiled_nlp import compiled_enabled, kernel_stats, step_kernel
    from ocp.emtc import build_problem
    from znw_pin.casadi_dynamics import inverse_dynamics

    arm_name, q0, qf, vel = PROBLEMS[name]
    arm = load_arm(arm_name)
    t0 = time.perf_counter()
    cd = compiled_dynamics(arm.model)
    out = {"znw_engine_s": time.perf_counter() - t0, "znw_engine_compile_s": cd.compile_time_s}
    if compiled_enabled() or vel:  # the velocity-limited path always uses the lifted kernels
        pr = build_problem(arm, q0, qf, velocity_limits=vel)
        pr.inverse_dynamics = inverse_dynamics(arm.model)
        t1 = time.perf_counter()
        step_kernel(pr)
        out["ocp_step_kernel_s"] = time.perf_counter() - t1
        out["ocp_step_kernel"] = list(kernel_stats().values())
    queue.put(out)


def _in_process(target, name: str, timeout: float) -> dict:
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=target, args=(name, q))
    t0 = time.perf_counter()
    p.start()
    p.join(timeout)
    if p.is_alive():
        p.terminate()
        p.join()
        return {"wall_s": time.perf_counter() - t0, "status": "timeout"}
    try:
        return q.get(timeout=5)
    except Exception:  # noqa: BLE001
        return {"wall_s": time.perf_counter() - t0, "status": f"crashed (exit {p.exitcode})"}


def _run_report(timeout: float, closed_loop: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-m", "znw_app.cli", "report", "--out", tmp]
                                  + ([] if closed_loop else ["--no-closed-loop"]),
                                  capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"wall_s": time.perf_counter() - t0, "status": "timeout"}
        wall = time.perf_counter() - t0
        return {"wall_s": wall, "status": "ok" if proc.returncode == 0 else f"exit {proc.returncode}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", choices=list(TARGETS), default=list(TARGETS))
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--warm", action="store_true", help="also time a second solve in the same process")
    args = ap.parse_args(argv)
    if args.warm:
        os.environ["EMTC_SPEED_WARM"] = "1"  # read by the spawned worker processes
    rows = []
    one_time = {}
    for name in args.only:
        if name in PROBLEMS:
            one_time[name] = _in_process(_one_time, name, args.timeout)
        runs = [(_run_report(args.timeout, name == "report_cl") if name.startswith("report")
                 else _in_process(_run_emtc, name, args.timeout))
                for _ in range(max(1, args.repeats))]
        walls = [r["wall_s"] for r in runs]
        rows.append({"problem": name, "target_s": TARGETS[name], "median_s": statistics.median(walls),
                     "runs": runs})
        if not args.json:
            last = runs[-1]
            tf = last.get("tf")
            med = statistics.median(walls)
            te = last.get("terminal_error") or {}
            extra = ""
            if te:
                extra = (f"   resim {te.get('position', float('nan')):.1e}/{te.get('velocity', float('nan')):.1e}"
                         f"   peak tau {last.get('peak_torque_ratio', float('nan')):.4f}"
                         f" v {last.get('peak_velocity_ratio', float('nan')):.4f}")
            target = TARGETS[name]
            verdict = "" if target is None else "(met)" if med <= target else "(MISSED)"
            print(f"{name:10s} target {'—' if target is None else f'{target:.1f}':>6} s   median {med:8.2f} s "
                  f"{verdict:8s}  status {last.get('status')}   "
                  f"tf {tf if tf is None or not math.isfinite(tf) else round(tf, 6)}   pmp {last.get('pmp_ok')}   "
                  f"path {last.get('path')}{extra}", flush=True)
    if args.json:
        print(json.dumps({"rows": rows, "one_time": one_time, "cpu_count": os.cpu_count(),
                          "compiled_nlp": os.environ.get("OCP_COMPILED_NLP", "")}, indent=2, default=str))
    else:
        for k, v in one_time.items():
            print(f"one-time {k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
