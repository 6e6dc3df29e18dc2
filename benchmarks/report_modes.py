"""Run time of `znw report`, measured in one run (issue 10: "the thesis report, full mode, same numbers: <= 10 s").

1. Full mode with figures, as a user runs it: `znw report --no-embed --no-closed-loop --out TMP` in a
   subprocess (interpreter start-up, imports, the worker pool, every figure, the files), wall time
   beside the 10 s target; then the wall and CPU time of each stage summed over the cases (from the
   report's results.json ``timings``), and whether every number of every case equals the committed
   reports/thesis/results.json (timings excepted; relative 1e-9; its closed-loop block is timed in 3.).
2. --fast mode without figures, in this process, and whether it gives the same EMTC t_f as full mode.
3. With --closed-loop: the closed-loop section alone (its Monte Carlo blocks, `--closed-loop-runs`),
   reported separately from the 10 s figure.

Usage: python benchmarks/report_modes.py [--workers K] [--closed-loop] [--closed-loop-runs N] [CASE_ID ...]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from znw_app.report import build_report
from znw_app.report.build import STAGES
from znw_app.report.closed_loop import ClosedLoopOptions

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "reports" / "thesis" / "results.json"
TARGET_S = 10.0


def _numbers_differ(old: object, new: object, path: str = "") -> list[str]:
    """Paths where a value of ``old`` differs in ``new`` (timings, run times, messages quoting them and the
    compiled engine's cache path excepted)."""
    key = path.rsplit("/", 1)[-1]
    if key in ("timings", "run_time_s", "generator", "message", "engine_library") or key.endswith("_time_s"):
        return []
    if isinstance(old, dict):
        if not isinstance(new, dict):
            return [path]
        return [p for k, v in old.items() for p in (_numbers_differ(v, new[k], f"{path}/{k}") if k in new else [f"{path}/{k}"])]
    if isinstance(old, list):
        if not isinstance(new, list) or len(old) != len(new):
            return [path]
        return [p for i, (a, b) in enumerate(zip(old, new)) for p in _numbers_differ(a, b, f"{path}[{i}]")]
    if isinstance(old, float) and isinstance(new, (int, float)) and not isinstance(new, bool):
        return [] if math.isclose(old, new, rel_tol=1e-9, abs_tol=5e-9) else [f"{path}: {old!r} -> {new!r}"]
    return [] if old == new else [f"{path}: {old!r} -> {new!r}"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="*", help="case ids (default all)")
    ap.add_argument("--workers", type=int, help="worker processes of the report (default one per CPU)")
    ap.add_argument("--closed-loop", action="store_true", help="also time the closed-loop section alone")
    ap.add_argument("--closed-loop-runs", type=int, default=ClosedLoopOptions().runs)
    args = ap.parse_args()
    ids = args.cases or None
    load = os.getloadavg()[0]
    print(f"load average at start: {load:.2f} on {os.cpu_count()} CPUs")

    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "znw_app.cli", "report", "--out", out, "--no-embed", "--no-closed-loop", "--quiet"]
        cmd += ["--workers", str(args.workers)] if args.workers else []
        cmd += ["--cases", *args.cases] if args.cases else []
        t = time.perf_counter()
        rc = subprocess.run(cmd, cwd=REPO, stdout=subprocess.DEVNULL).returncode
        full_s = time.perf_counter() - t
        full = json.loads((Path(out) / "results.json").read_text())
    tm = full["timings"]
    verdict = "met" if full_s <= TARGET_S else "MISSED"
    print(f"full mode with figures (`znw report --no-embed --no-closed-loop`, exit {rc}): {full_s:.1f} s "
          f"(target <= {TARGET_S:g} s: {verdict}); build {tm['build_s']:.1f} s of it, {tm['workers']} workers")
    print(f"  {'stage':<10}{'wall s':>9}{'CPU s':>9}   (summed over the {len(full['cases'])} cases)")
    for k in (*STAGES, "total"):
        v = tm["stage_sums"][k]
        print(f"  {k:<10}{v['wall_s']:>9.2f}{v['cpu_s']:>9.2f}")
    slow = sorted(tm["cases"].items(), key=lambda kv: -kv[1]["total"]["wall_s"])[:3]
    print("  longest cases: " + ", ".join(f"{cid} {c['total']['wall_s']:.1f} s" for cid, c in slow))
    if COMMITTED.exists() and ids is None:
        committed = json.loads(COMMITTED.read_text())
        diff = _numbers_differ({k: committed[k] for k in ("mode", "options", "cases")}, full)
        print(f"same numbers as reports/thesis/results.json (every case): {not diff}" + (f" ({len(diff)} differ: {diff[:5]})" if diff else ""))

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        fast = build_report(out, ids, fast=True, figures=False, workers=args.workers)
        fast_s = time.perf_counter() - t
    same = all(abs(a["emtc"]["best"]["tf"] - b["emtc"]["best"]["tf"]) <= 1e-9 * a["emtc"]["best"]["tf"]
               for a, b in zip(full["cases"], fast["cases"], strict=True))
    print(f"--fast without figures (in process): {fast_s:.1f} s; fast / full = {fast_s / full_s:.2f}; "
          f"same EMTC t_f in both modes: {same}")

    if args.closed_loop:
        with tempfile.TemporaryDirectory() as out:
            opt = ClosedLoopOptions(runs=args.closed_loop_runs)
            t = time.perf_counter()
            r = build_report(out, ["one_link_horizontal_sim1"], fast=True, workers=args.workers, closed_loop=opt)
            cl_s = time.perf_counter() - t
        c = r["timings"]["closed_loop"]
        case_s = r["timings"]["cases"]["one_link_horizontal_sim1"]["total"]["wall_s"]
        print(f"closed-loop section, {opt.runs} runs in {len(opt.blocks())} blocks: {c['blocks_wall_s']:.1f} s of worker "
              f"time ({c['blocks_cpu_s']:.1f} s CPU); the report with it and one case took {cl_s:.1f} s wall "
              f"(the case {case_s:.1f} s of it)")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
