"""Run time of `znw report` in full and in --fast mode, measured in one run (no figures written).

Usage: python benchmarks/report_modes.py [CASE_ID ...]
Prints the wall time of each mode, their ratio, and whether both gave the same refined t_f.
"""

import sys
import tempfile
import time

from znw_app.report import build_report

ids = sys.argv[1:] or None
times, results = {}, {}
for mode in ("full", "fast"):
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        results[mode] = build_report(out, ids, fast=(mode == "fast"), figures=False)
        times[mode] = time.perf_counter() - t
    print(f"{mode}: {times[mode]:.1f} s", flush=True)
same = all(abs(a["emtc"]["best"]["tf"] - b["emtc"]["best"]["tf"]) <= 1e-9 * a["emtc"]["best"]["tf"]
           for a, b in zip(results["full"]["cases"], results["fast"]["cases"]))
print(f"fast / full = {times['fast'] / times['full']:.2f}; same EMTC t_f in both modes: {same}")
