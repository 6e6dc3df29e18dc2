"""WIP probe (branch level-arcs only): seed the level plan from the transfer probe's solved transfer, then restore and NLP.

    BENCH=bench_ur56 PSTEP=0.03 NIT=20 python benchmarks/wip_level_seeds.py 5:0.25   # UR5-6 move 5, seed level 0.25

Measured 2026-12-25: the probe on the coarse grid (step 0.03 s) solves #5's transfer in 0.4-1.6 s; restored, the level plan is
2e-5 outside a bound; SLSQP (20 iterations) and the tightening rounds then reach +0.35 % of EMTC, not yet feasible to 1e-9
(at the fine step 5e-4 s the same route is feasible at +0.36 % in 0.9 s after a 30 s probe).
"""
# seed the level plan from the probe's solved transfer (per-helper levels and durations), then restore + NLP
import json, sys, time
import numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from transfer_levels import Probe
from znw_pin import load_arm
from ocp.emtc import velocity_limit
from ocp.near_min_time.nlp import StructureProblem, restore_terminal, solve_structure
from ocp.near_min_time.shooting import Shooter
from ocp.near_min_time import ramps as R
from ocp.near_min_time.plan import BangBangPlan
import os
NIT = int(os.environ.get("NIT", "60"))
arm = load_arm("ur5")
rows = [json.loads(l) for l in open(os.path.join(os.environ.get("BENCH", "bench_ur56"), "moves.jsonl"))]
for i, level in [(int(a.split(":")[0]), float(a.split(":")[1])) for a in sys.argv[1:]]:
    r = rows[i]; q0, qf = np.array(r["q0"]), np.array(r["qf"]); vm = velocity_limit(arm); e = r["emtc"]["tf"]; ts = e
    pr = Probe(arm, q0, qf, [], 0.75, float(os.environ.get("PSTEP", "5e-4")))
    t0 = time.perf_counter(); tr, res, secs = pr.solve(level, 150); t1 = time.perf_counter()
    chk = pr.transfer(tr)
    print(i, "probe transfer", res.success, f"{secs:.1f}s", "torque", round(float(chk.torque.max()),3), "v", round(float(chk.speed.max()),4))
    mk = lambda dm=0.0: StructureProblem(Shooter.for_model(arm.model, ts / 30), q0, qf, np.asarray(arm.effort_limit, float), vm - dm,
                            np.asarray(arm.q_lower, float) + dm, np.asarray(arm.q_upper, float) - dm, ts, np.isfinite(vm), torque_backoff=dm)
    prob = mk()
    rp = pr.r
    n, b = 6, rp.b
    fs, inst, evs = np.zeros(n), [None]*n, [""]*n
    fs[b], inst[b], evs[b] = rp.sb, [rp.ta, rp.ta + rp.tc], "c"
    for j, k in enumerate(pr.helpers):
        a1, b1 = rp.ta, rp.ta + min(tr.d1[j], 0.45*rp.tc)
        a2, b2 = rp.ta + rp.tc - min(tr.d2[j], 0.45*rp.tc), rp.ta + rp.tc
        up, down = [list(a) for a in rp.la[k]], [list(a) for a in rp.ld[k]]
        up[-1][2], down[0][1] = a1, b2
        arcs = [tuple(a) for a in up] + [("v", a1, b1, float(tr.a1[j])), ("l", b1, a2), ("v", a2, b2, float(tr.a2[j]))] + [tuple(a) for a in down]
        fs[k], inst[k], evs[k], _ = R._events_from_arcs(arcs)
    pl = BangBangPlan(fs, [np.array(x, float) for x in inst], rp.tf, events=evs)
    t2 = time.perf_counter()
    rs = restore_terminal(prob, pl, iterations=60, free_tf=True)
    # restore-only settle: tightened limits, restored again (no t_f minimization: the ramp estimate is near-minimal)
    cur2, dm2 = rs, 0.0
    for _ in range(4):
        if cur2.feasible or not (cur2.residual < 1e-6 and cur2.path_margin > -5e-2):
            break
        dm2 += max(2 * -cur2.path_margin, 1e-6)
        o2 = restore_terminal(mk(dm2), cur2.plan, iterations=60, free_tf=True)
        cur2 = restore_terminal(prob, o2.plan, iterations=20, free_tf=True)
    tq = time.perf_counter()
    print(i, level, "restore-only", cur2.feasible, f"{cur2.plan.tf:.6f} gap {(cur2.plan.tf/e-1)*100:+.2f}% {cur2.residual:.1e} {cur2.path_margin:.1e} {tq-t2:.2f}s", flush=True)
    out = solve_structure(prob, rs.plan, max_iterations=NIT)
    cur, dm = out, 0.0
    for _ in range(3):
        if cur.feasible or not (cur.residual < 1e-3 and cur.path_margin > -5e-2):
            break
        dm += max(2 * -cur.path_margin, 1e-6)
        o2 = solve_structure(mk(dm), cur.plan, max_iterations=NIT)
        cur = solve_structure(prob, o2.plan, max_iterations=0, polish=0)
    t3 = time.perf_counter()
    print(i, level, "restore", f"{rs.residual:.1e} {rs.path_margin:.1e}", "nlp", f"{out.plan.tf:.6f} {out.residual:.1e} {out.path_margin:.1e}", "final", cur.feasible, f"res {cur.residual:.1e}", f"{cur.plan.tf:.6f} gap {(cur.plan.tf/e-1)*100:+.2f}% {cur.path_margin:.1e} {t3-t2:.1f}s", out.message[:40], flush=True)
