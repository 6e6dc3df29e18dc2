"""ZNW fuzz: random moves within the joint limits; counts per status, share solved, median/max solve time.

    python benchmarks/znw_fuzz.py [--n 1000] [--arms two_link_ibm7535 rp_set1 ur5 panda ...] [--seed 0] [--verify]

Crashes and not_converged must both be 0.
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import traceback

import numpy as np

from znw_pin import load_arm, solve_znw
from znw_pin.exceptions import ConfigurationError

ARMS = {"two_link_ibm7535": ("two_link_ibm7535", None), "two_link_small": ("two_link_small", None),
        "two_link_large": ("two_link_large", None), "rp_set1": ("rp_set1", None), "rp_set2": ("rp_set2", None),
        "ur5": ("ur5", None), "panda": ("panda", [f"panda_joint{i}" for i in range(1, 8)])}


def _box(arm):
    lo = np.where(np.isfinite(arm.q_lower), arm.q_lower, -np.pi)
    hi = np.where(np.isfinite(arm.q_upper), arm.q_upper, np.pi)
    lo, hi = np.maximum(lo, -2 * np.pi), np.minimum(hi, 2 * np.pi)
    return lo, hi


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--arms", nargs="*", default=list(ARMS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--verify", action="store_true", help="also run the independent re-simulation")
    ap.add_argument("--dump", default=None, help="write one JSON line per move (q0, qf, status, times, rollouts) to this file")
    ap.add_argument("--slowest", type=int, default=3, help="print the slowest moves")
    a = ap.parse_args()
    dump = open(a.dump, "w") if a.dump else None  # noqa: SIM115
    rng = np.random.default_rng(a.seed)
    for key in a.arms:
        spec, joints = ARMS.get(key, (key, None))
        arm = load_arm(spec, joints=joints)
        lo, hi = _box(arm)
        counts: collections.Counter = collections.Counter()
        times = []
        vtimes = []
        multi = 0
        crashes = 0
        slow = []
        for _ in range(a.n):
            q0 = rng.uniform(lo, hi)
            qf = rng.uniform(lo, hi)
            try:
                r = solve_znw(arm, q0, qf, trajectory=False, resimulate=a.verify)
            except ConfigurationError:
                counts["refused (not holdable)"] += 1
                continue
            except Exception:  # noqa: BLE001 - counted
                crashes += 1
                traceback.print_exc()
                continue
            counts[str(r.status)] += 1
            times.append(r.solve_time_s)
            slow.append((r.solve_time_s, str(r.status), r.n_rollouts, q0.tolist(), qf.tolist()))
            if dump:
                dump.write(json.dumps({"arm": key, "q0": q0.tolist(), "qf": qf.tolist(), "status": str(r.status),
                                       "solve_time_s": r.solve_time_s, "verify_time_s": r.verify_time_s,
                                       "n_rollouts": r.n_rollouts, "n_roots": r.details.get("n_roots"),
                                       "search": r.details.get("root_search"), "polish": r.details.get("verifier_polish"),
                                       "message": r.message}) + "\n")
                dump.flush()
            if a.verify:
                vtimes.append(r.verify_time_s)
            if r.details.get("n_roots", 0) > 1:
                multi += 1
        total = sum(counts.values())
        print(f"{key}: n={a.n} crashes={crashes} not_converged={counts.get('not_converged', 0)}")
        for k, v in counts.most_common():
            print(f"   {k:28s} {v:6d}")
        if times:
            print(f"   solved share {counts.get('solved', 0) / max(total, 1):.3f}; solve time median {statistics.median(times) * 1e3:.2f} ms, "
                  f"max {max(times) * 1e3:.1f} ms; moves with several roots {multi}")
        if vtimes:
            print(f"   verify time median {statistics.median(vtimes) * 1e3:.2f} ms, max {max(vtimes) * 1e3:.1f} ms")
        for t, st, nr, q0_, qf_ in sorted(slow, reverse=True)[:a.slowest]:
            print(f"   slow: {t * 1e3:.1f} ms {st} {nr} rollouts q0={np.round(q0_, 6).tolist()} qf={np.round(qf_, 6).tolist()}")


if __name__ == "__main__":
    main()
