"""EMTC's velocity-limited extremals and the state-constrained minimum principle, on random moves.

For each arm and velocity limit, ``--n`` random rest-to-rest moves (uniform within ±1.5 rad or m and the
joint limits; seed ``--seed``) are solved by :func:`ocp.emtc.solve_emtc` with the velocity limits
imposed, in one run. Printed per (arm, limit): how many answers are refined extremals that pass the
Pontryagin check of the state-constrained problem (:mod:`ocp.pontryagin_boundary`), how many of those
have a boundary arc, touch a limit at a contact point, or needed the contact refinement
(:func:`ocp.velocity_emtc.contact_refinement`); the other statuses; the largest ``max |H|`` of a passing
check, and the median and largest EMTC time. Then every move, one line each.

Usage: python benchmarks/velocity_extremals.py [--arms 2r rp] [--limits 2 3 4] [--n 10] [--seed 5]
"""

from __future__ import annotations

import argparse
import collections
import statistics
import time

import numpy as np

from ocp.emtc import solve_emtc
from znw_pin import load_arm

ARMS = {"2r": "two_link_ibm7535", "rp": "rp_set1"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arms", nargs="+", default=["2r", "rp"], choices=sorted(ARMS))
    ap.add_argument("--limits", nargs="+", type=float, default=[0.6, 2.0, 3.0],
                    help="velocity limits, rad/s or m/s, one for every joint")
    ap.add_argument("--n", type=int, default=10, help="moves per arm and limit")
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for key in args.arms:
        for vl in args.limits:
            arm = load_arm(ARMS[key], velocity_limit=vl)
            rng = np.random.default_rng(args.seed)
            lo, hi = np.maximum(arm.q_lower, -1.5), np.minimum(arm.q_upper, 1.5)
            for k in range(args.n):
                q0, qf = rng.uniform(lo, hi), rng.uniform(lo, hi)
                t0 = time.perf_counter()
                r = solve_emtc(arm, q0, qf)
                wall = time.perf_counter() - t0
                pmp = r.pmp
                boundary = any(c in p for p in r.patterns for c in "ck")
                rows.append({"arm": key, "limit": vl, "move": k, "status": str(r.status), "tf": r.tf, "wall": wall,
                             "patterns": r.patterns, "pmp": r.pmp_ok, "boundary": boundary,
                             "contacts": len(pmp.contacts) if pmp is not None else 0,
                             "contact_refined": "with a boundary arc where the first one touched" in r.message,
                             "h": pmp.max_abs_hamiltonian if pmp is not None and r.pmp_ok else float("nan"),
                             "failed_check": "fails the Pontryagin check" in r.message})
    print("| arm | limit | moves | solved, check passed | with a boundary arc | with a contact | contact refinement "
          "| check failed (answer: the direct value) | other statuses (solved: not checked) | max \\|H\\| passed | EMTC s median / max |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (key, vl), group in _groups(rows).items():
        ok = [r for r in group if r["status"] == "solved" and r["pmp"] is True]
        others = collections.Counter(r["status"] for r in group if r not in ok)
        hs = [r["h"] for r in ok if r["boundary"]]
        cells = [key, f"{vl:g}", len(group), len(ok), sum(r["boundary"] for r in ok), sum(r["contacts"] > 0 for r in ok),
                 sum(r["contact_refined"] for r in ok), sum(r["failed_check"] for r in group),
                 ", ".join(f"{s} {c}" for s, c in sorted(others.items())) or "—",
                 f"{max(hs):.1e}" if hs else "—",
                 f"{statistics.median(r['wall'] for r in group):.2f} / {max(r['wall'] for r in group):.2f}"]
        print("| " + " | ".join(str(c) for c in cells) + " |")
    for r in rows:
        print(f"{r['arm']} {r['limit']:g} #{r['move']}: {r['status']} {r['tf']:.6f} {'/'.join(r['patterns'])} "
              f"pmp {r['pmp']} contacts {r['contacts']}{' (contact refinement)' if r['contact_refined'] else ''}"
              f"{' (the refined extremal failed the check)' if r['failed_check'] else ''} "
              f"{r['wall']:.2f} s")


def _groups(rows: list[dict]) -> dict[tuple[str, float], list[dict]]:
    out: dict[tuple[str, float], list[dict]] = {}
    for r in rows:
        out.setdefault((r["arm"], r["limit"]), []).append(r)
    return out


if __name__ == "__main__":
    main()
