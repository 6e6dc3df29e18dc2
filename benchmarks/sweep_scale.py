"""Scale of ``znw sweep``: wall time and peak memory (RSS of the whole process tree) of a large sweep.

Target (issue 12): 10 000 random moves of the 2R IBM arm (``two_link_ibm7535``), ZNW only, 2 workers:
<= 2 min and < 1 GiB. The sweep runs as a subprocess (``znw sweep``) in a fresh folder; the parent
samples the RSS of the process and all its children every 0.1 s (from /proc) and prints the peak of
their sum.

Measured (2 cores shared with other jobs, load average ~6-11; peak RSS is the sum over the 3
processes, so shared pages count three times):

    --verify engine       10 000 moves  54.2 s  586 MiB  (9584 solved, 386 holding_torque_exceeded, 30 not_converged)
    --verify independent  10 000 moves 256.1 s  576 MiB  (mean 49.6 ms a move per worker under that load)

    python benchmarks/sweep_scale.py                       # 10 000 moves, --verify engine, 2 workers
    python benchmarks/sweep_scale.py --verify independent  # every move re-simulated by the scipy rollout
    python benchmarks/sweep_scale.py --moves 2000 --json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["tree_rss_bytes", "measure"]


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                out += [int(c) for c in fh.read().split()]
    except OSError:
        pass
    return out


def tree_rss_bytes(pid: int) -> int:
    """Resident memory of ``pid`` and all its descendants, bytes (Linux /proc)."""
    total, stack, seen = 0, [pid], set()
    while stack:
        p = stack.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            with open(f"/proc/{p}/statm") as fh:
                total += int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except OSError:
            continue
        stack += _children(p)
    return total


def measure(moves: int, workers: int, verify: str, seed: int = 1, arm: str = "two_link_ibm7535") -> dict:
    """Run the sweep once in a temporary folder; wall time (s), peak tree RSS (bytes), the status counts."""
    out = Path(tempfile.mkdtemp(prefix="znw-sweep-scale-"))
    cmd = [sys.executable, "-m", "znw_app.cli", "sweep", arm, "--random", str(moves), "--seed", str(seed),
           "--methods", "znw", "--verify", verify, "--workers", str(workers), "--out", str(out / "sweep"), "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, tree_rss_bytes(proc.pid))
        time.sleep(0.1)
    wall = time.perf_counter() - t0
    stdout, stderr = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"sweep failed ({proc.returncode}): {stderr.strip()}")
    import pyarrow.parquet as pq  # noqa: PLC0415

    t = pq.read_table(out / "sweep" / "results.parquet", columns=["move_id", "status", "wall_time_s"])
    statuses: dict[str, int] = {}
    for s in t.column("status").to_pylist():
        statuses[s] = statuses.get(s, 0) + 1
    ids = t.column("move_id").to_pylist()
    shutil.rmtree(out, ignore_errors=True)
    return {"arm": arm, "moves": moves, "workers": workers, "verify": verify, "wall_time_s": wall,
            "peak_rss_bytes": peak, "peak_rss_mib": peak / 2**20, "rows": t.num_rows,
            "unique_moves": len(set(ids)), "statuses": statuses,
            "mean_move_wall_ms": 1e3 * sum(t.column("wall_time_s").to_pylist()) / max(1, t.num_rows),
            "cpus": os.cpu_count(), "stdout": stdout.strip().splitlines()[:1]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--verify", choices=("engine", "independent"), default="engine")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = measure(a.moves, a.workers, a.verify)
    if a.json:
        print(json.dumps(r, indent=1))
    else:
        print(f"{r['moves']} moves of {r['arm']}, ZNW, --verify {r['verify']}, {r['workers']} workers: "
              f"wall {r['wall_time_s']:.1f} s, peak RSS (process tree) {r['peak_rss_mib']:.0f} MiB, "
              f"{r['rows']} rows ({r['unique_moves']} unique moves), mean {r['mean_move_wall_ms']:.1f} ms/move/worker")
        print("  statuses: " + ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items(), key=lambda kv: -kv[1])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
