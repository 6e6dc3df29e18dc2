"""Listing A.7's sampled ZNW search (znw_pin.thesis_loop) on the 12 thesis cases, run to completion.

Compares where it lands with the printed switching positions / t_f and with our exact ZNW
(solve_znw). Usage: python benchmarks/thesis_search_complete.py [case_id ...] [--budget SECONDS]
(--budget caps rollouts per case by time: the search is given max_rollouts from a timing probe).

``--printed``: no search; one run of the A.7 loop at the printed switching positions and one at our
exact ZNW ones, per case (where does the listing's own loop take the printed answer?).
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from znw_pin import load_arm, solve_znw
from znw_pin.cases import load_cases
from znw_pin.thesis_loop import thesis_sampled_rollout, thesis_sampled_search


def _fmt(a):
    return "[" + ", ".join("   nan" if not np.isfinite(x) else f"{x:.4f}" for x in np.atleast_1d(a)) + "]"


def run_case(c, budget):
    arm = load_arm(c.arm, gravity=c.gravity)
    ex = solve_znw(arm, c.q0, c.qf, trajectory=False, resimulate=False)
    t = time.perf_counter()
    thesis_sampled_rollout(arm, c.q0, c.qf, c.qf)
    per = max(time.perf_counter() - t, 1e-3) * 1.5  # timeouts cost the full Tstop
    max_r = int(budget / per) if budget else 10**7
    t0 = time.perf_counter()
    r = thesis_sampled_search(arm, c.q0, c.qf, max_rollouts=max_r)
    dt = time.perf_counter() - t0
    p = c.znw
    return (f"{c.id:24s} {_fmt(p['switch_position']):>18s} {p['tf']:7.4f} | {_fmt(ex.switch_position):>18s} {ex.tf:7.4f} | "
            f"{_fmt(r.switch_position):>18s} {r.tf:7.4f} {'yes' if r.accepted else 'no ':3s} step={r.step:.5f} "
            f"n={r.rollouts:6d} KE={_fmt(r.kinetic_energy)} {dt:6.1f}s {r.message}")


def printed_case(c):
    """The A.7 loop at the printed and at the exact switching positions (a joint without a printed
    switch: its target, i.e. accelerate all the way, as the listing's grid starts)."""
    arm = load_arm(c.arm, gravity=c.gravity)
    ex = solve_znw(arm, c.q0, c.qf, trajectory=False, resimulate=False)
    p = c.znw
    printed = np.array([c.qf[i] if x is None else x for i, x in enumerate(p["switch_position"])], float)
    out = []
    for label, sw in (("printed", printed), ("exact", np.asarray(ex.switch_position, float))):
        r = thesis_sampled_rollout(arm, c.q0, c.qf, sw, substeps=4)
        out.append(f"{c.id:24s} {label:7s} qsw={_fmt(sw):>18s} A.7: {r.status:8s} t_f={r.tf:7.4f} arrivals={_fmt(r.arrival_times)} "
                   f"q-qf={_fmt(np.asarray(r.final_q) - c.qf)} v={_fmt(r.final_v)}")
    out.append(f"{'':24s} printed t_f {p['tf']:.4f}, arrivals {p['arrival_time']}; exact ZNW t_f {ex.tf:.4f}")
    return "\n".join(out)


def main(argv):
    if "--printed" in argv:
        argv = [a for a in argv if a != "--printed"]
        cases = [c for c in load_cases() if not argv or c.id in argv]
        with ProcessPoolExecutor(2) as ex:
            for block in ex.map(printed_case, cases):
                print(block, flush=True)
        return
    budget = 0.0
    if "--budget" in argv:
        i = argv.index("--budget"); budget = float(argv[i + 1]); argv = argv[:i] + argv[i + 2:]
    cases = [c for c in load_cases() if not argv or c.id in argv]
    print(f"{'case':24s} {'printed qsw':>18s} {'tf':>7s} | {'exact ZNW qsw':>18s} {'tf':>7s} | "
          f"{'A.7 sampled qsw':>18s} {'tf':>7s} acc", flush=True)
    with ProcessPoolExecutor(2) as ex:
        for line in ex.map(run_case, cases, [budget] * len(cases)):
            print(line, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
