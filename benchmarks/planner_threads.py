"""The planner with its batches of locked plans in one thread and over two, in turns, on the same moves.

For each arm, the ``--n`` random moves of ``benchmarks/near_min_time.py`` (its sampler and seed) are
solved by :func:`ocp.solve_multi` with ``ZNW_PIN_THREADS=1`` and ``=2`` alternately (``--repeats`` pairs a
move, the order flipped every pair, after one warm-up solve), in this one process. Printed per arm: the
median wall time of each (over all solves), their ratio, and whether every answer (t_f, patterns) is
the same to the bit; then one line per move. Threads only serve batches of plans with locked arcs
(:meth:`ocp.near_min_time.shooting.Shooter.locked_batch`; the arms with active velocity limits).

Usage::

    python benchmarks/planner_threads.py --arms ur5-6 panda --n 4

Units: s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from near_min_time import ARMS, random_moves  # noqa: E402  (the benchmark's arms and moves)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=["ur5-6", "panda"], choices=sorted(ARMS))
    ap.add_argument("--n", type=int, default=4, help="moves per arm")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--span", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=1, help="pairs (one thread, two threads) a move")
    args = ap.parse_args(argv)
    if args.n < 1 or args.repeats < 1:
        print("--n, --repeats: need at least 1", file=sys.stderr)
        return 2
    from ocp import solve_multi
    from znw_pin import load_arm

    saved = os.environ.get("ZNW_PIN_THREADS")

    def solve(arm, q0, qf, threads: int):
        os.environ["ZNW_PIN_THREADS"] = str(threads)
        t = time.perf_counter()
        m = solve_multi(arm, q0, qf)
        return time.perf_counter() - t, (repr(m.tf), tuple(m.patterns))

    try:
        for key in args.arms:
            name, kw = ARMS[key]
            arm = load_arm(name, **kw)
            moves = random_moves(arm, args.n, args.seed, args.span)
            solve(arm, *moves[0], 1)  # warm-up (compiled code loaded)
            times = {1: [], 2: []}
            same = True
            lines = []
            for k, (q0, qf) in enumerate(moves):
                answers = {}
                per = {1: [], 2: []}
                for r in range(args.repeats):
                    for threads in ((1, 2) if r % 2 == 0 else (2, 1)):
                        dt, ans = solve(arm, q0, qf, threads)
                        per[threads].append(dt)
                        if answers.setdefault(threads, ans) != ans:
                            same = False
                same &= answers[1] == answers[2]
                for threads in (1, 2):
                    times[threads] += per[threads]
                lines.append(f"  move {k}: t_f {float(answers[1][0]):.6f} s, one thread {statistics.median(per[1]):.3f} s, "
                             f"two {statistics.median(per[2]):.3f} s, same answer {answers[1] == answers[2]}")
            m1, m2 = statistics.median(times[1]), statistics.median(times[2])
            print(f"{key}: {len(moves)} moves x {args.repeats} pairs; median one thread {m1:.3f} s, two threads "
                  f"{m2:.3f} s, ratio {m1 / m2:.2f}; every answer the same to the bit: {same}")
            print("\n".join(lines), flush=True)
    finally:
        if saved is None:
            os.environ.pop("ZNW_PIN_THREADS", None)
        else:
            os.environ["ZNW_PIN_THREADS"] = saved
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
