"""ZNW fast-engine timings: median solve and verify times against the issue-9 targets (table and --json).

Solve times are wall (``solve_time_s``, the targets' measure) and CPU (``time.process_time`` around
the solve: on a shared machine the wall time includes waiting for a processor). ``default``: wall
time of ``solve_znw`` with its defaults (the answer re-simulated, then the trajectory sampled with its
torques and per-link work, :func:`znw_pin.motion.sample_trajectory`), what ``znw solve`` runs.

    python benchmarks/znw_speed.py [--repeat 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from znw_pin import load_arm, solve_znw
from znw_pin.compiled import compiled_dynamics
from znw_pin.replan import replan

PANDA = [f"panda_joint{i}" for i in range(1, 8)]
CASES = [
    ("2R cold", "two_link_ibm7535", None, [0.76, 0.2618], [0.0, 0.0], 5e-3, 50e-3),
    ("UR5-6 gravity URDF limits", "ur5", None, [0, -1, 1, 0, 0, 0], [1, -0.5, 0.3, 0.5, 0.5, 0.5], 100e-3, 500e-3),
    ("Panda-7 gravity URDF limits", "panda", PANDA, [0, 0, 0, -1.5, 0, 1.5, 0.5], [0.3, 0.2, -0.2, -1.2, 0.2, 1.8, 0.8], 200e-3, None),
]
REPLANS = [("2R warm re-plan", "two_link_ibm7535", [0.76, 0.2618], [0.0, 0.0], 1e-3),
           ("UR5-6 warm re-plan", "ur5", [0, -1, 1, 0, 0, 0], [1, -0.5, 0.3, 0.5, 0.5, 0.5], 10e-3)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for label, spec, joints, q0, qf, target, vtarget in CASES:
        arm = load_arm(spec, joints=joints)
        t0 = time.perf_counter()
        eng = compiled_dynamics(arm.model)
        first = time.perf_counter() - t0
        ts, vs, cs, fs, r = [], [], [], [], None
        for _ in range(a.repeat):
            r = solve_znw(arm, q0, qf, trajectory=False, resimulate=False)
            c0 = time.process_time()
            r = solve_znw(arm, q0, qf, trajectory=False, resimulate=False)
            cs.append(time.process_time() - c0)  # CPU of the solve alone (the machine may be shared)
            ts.append(r.solve_time_s)
            rv = solve_znw(arm, q0, qf, trajectory=False)
            vs.append(rv.verify_time_s)
            f0 = time.perf_counter()
            solve_znw(arm, q0, qf)  # the library default: re-simulated, trajectory and per-link work sampled
            fs.append(time.perf_counter() - f0)
        rows.append({"case": label, "status": str(r.status), "tf": r.tf, "solve_time_s": statistics.median(ts),
                     "solve_cpu_s": statistics.median(cs),
                     "target_s": target, "verify_time_s": statistics.median(vs), "verify_target_s": vtarget,
                     "default_time_s": statistics.median(fs),
                     "n_rollouts": r.n_rollouts, "compile_time_s": eng.compile_time_s, "engine_load_s": first,
                     "backend": eng.backend, "terminal_error": rv.terminal_error.position if rv.terminal_error else None,
                     "message": r.message})
    for label, spec, q0, qf, target in REPLANS:
        arm = load_arm(spec)
        r = solve_znw(arm, q0, qf, trajectory=True)
        tr = r.trajectory
        tmid = 0.5 * float(np.nanmin(r.switch_time[np.isfinite(r.switch_time)]))
        k = int(np.searchsorted(tr.t, tmid))
        q, v = tr.q[k] + 1e-3, tr.v[k]
        ts, cs = [], []
        rp = None
        for _ in range(a.repeat * 3):
            c0 = time.process_time()
            rp = replan(arm, q, v, r)
            cs.append(time.process_time() - c0)
            ts.append(rp.solve_time_s)
        rv = replan(arm, q, v, r, resimulate=True)
        rows.append({"case": label, "status": str(rp.status), "tf": rp.tf, "solve_time_s": statistics.median(ts),
                     "solve_cpu_s": statistics.median(cs),
                     "target_s": target, "verify_time_s": rv.verify_time_s, "verify_target_s": None, "default_time_s": None,
                     "n_rollouts": rp.n_rollouts, "compile_time_s": 0.0, "backend": "c",
                     "terminal_error": rv.terminal_error.position, "message": f"from t={tr.t[k]:.4f} s, |v|max={np.abs(v).max():.3f}; base plan {r.status}"})
    if a.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'case':30s} {'status':26s} {'t_f [s]':>10s} {'solve [ms]':>11s} {'cpu [ms]':>9s} {'target':>7s} {'verify [ms]':>11s} {'target':>7s} {'rollouts':>8s} {'compile [s]':>11s} {'|q-qf|':>9s} {'default [ms]':>12s}")
    for r in rows:
        vt = f"{r['verify_target_s'] * 1e3:.0f}" if r["verify_target_s"] else "-"
        te = f"{r['terminal_error']:.1e}" if r["terminal_error"] is not None else "-"
        dt = f"{r['default_time_s'] * 1e3:.1f}" if r["default_time_s"] is not None else "-"
        print(f"{r['case']:30s} {r['status']:26s} {r['tf']:10.6f} {r['solve_time_s'] * 1e3:11.2f} {r['solve_cpu_s'] * 1e3:9.2f} {r['target_s'] * 1e3:7.0f} "
              f"{r['verify_time_s'] * 1e3:11.1f} {vt:>7s} {r['n_rollouts']:8d} {r['compile_time_s']:11.2f} {te:>9s} {dt:>12s}")


if __name__ == "__main__":
    main()
