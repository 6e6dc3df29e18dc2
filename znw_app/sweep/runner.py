"""Run a sweep: moves in chunks through an executor, each finished chunk written as a part, resumable.

:func:`run_sweep` keeps at most ``max_in_flight`` chunks submitted (bounded memory whatever the
number of moves: the moves are generated lazily, rows are written as chunks finish and never kept),
skips the chunks a previous run finished, shows a progress bar on stderr (tqdm: rate and ETA), and
merges the parts into ``results.parquet`` at the end.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .arm_spec import ArmSpec
from .methods import MethodOptions
from .moves import Move, chunked
from .store import MANIFEST_VERSION, RESULTS, SweepStore
from .worker import ChunkTask, solve_chunk

__all__ = ["SweepSummary", "run_sweep", "build_manifest"]


@dataclass
class SweepSummary:
    """What a run did.

    Attributes:
        out: The sweep folder.
        rows: Rows of ``results.parquet``.
        moves_total: Moves of the sweep.
        moves_computed: Moves solved by this run (the rest were done before it).
        status_counts: ``{method: {status: rows}}`` of the whole table.
        wall_time_s: This run's wall time, s.
    """

    out: Path
    rows: int
    moves_total: int
    moves_computed: int
    status_counts: dict[str, dict[str, int]]
    wall_time_s: float


def build_manifest(arm: ArmSpec, methods: list[str], options: MethodOptions, source: dict[str, Any],
                   chunk_size: int, total: int | None) -> dict[str, Any]:
    """The ``sweep.json`` content that identifies a sweep (a resume must match it)."""
    return {"version": MANIFEST_VERSION, "arm": arm.to_dict(), "methods": list(methods), "options": asdict(options),
            "source": source, "chunk_size": chunk_size, "moves": total}


def _counts(store: SweepStore) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for r in store.iter_rows(["method", "status"]):
        m = out.setdefault(r["method"], {})
        m[r["status"]] = m.get(r["status"], 0) + 1
    return out


def run_sweep(
    out: str | Path,
    arm: ArmSpec,
    methods: list[str],
    moves: Iterable[Move],
    *,
    executor: Executor,
    source: dict[str, Any],
    options: MethodOptions | None = None,
    total: int | None = None,
    chunk_size: int = 25,
    max_in_flight: int | None = None,
    restart: bool = False,
    csv_copy: bool = False,
    progress: bool = True,
    say: Callable[[str], None] | None = None,
) -> SweepSummary:
    """Solve every move with every method into ``out`` (see :mod:`znw_app.sweep.store`).

    Args:
        out: Sweep folder; a previous run of the same sweep there is resumed.
        arm: The arm (loaded in each worker).
        methods: Method names (:mod:`znw_app.sweep.methods`).
        moves: The moves, in ``move_id`` order (an iterator is fine; it is read lazily).
        executor: Where the chunks run (:func:`znw_app.sweep.executor.make_executor`).
        source: How the moves were made (stored in the manifest; a resume must give the same).
        options: Method options.
        total: Number of moves, for the progress bar and the manifest (None: unknown).
        chunk_size: Moves per task and per part file.
        max_in_flight: Chunks submitted at once (default 2 per worker, at least 4).
        restart: Discard a previous sweep in ``out``.
        csv_copy: Also write ``results.csv``.
        progress: Show the progress bar on stderr.
        say: Called with one-line notes (resuming, merged...).
    """
    from tqdm import tqdm  # noqa: PLC0415

    t0 = time.perf_counter()
    note = say or (lambda _m: None)
    opt = options or MethodOptions()
    store = SweepStore(out)
    manifest = store.open(build_manifest(arm, methods, opt, source, chunk_size, total), restart=restart)
    if manifest.get("complete") and (store.root / RESULTS).exists():
        if csv_copy and not (store.root / "results.csv").exists():
            store.write_csv()
        note(f"{store.root}: sweep already complete ({manifest.get('rows')} rows); nothing to do")
        return SweepSummary(store.root, int(manifest.get("rows") or 0), int(total or 0), 0, _counts(store),
                            time.perf_counter() - t0)
    done = store.done_chunks()
    parallel = getattr(executor, "_max_workers", None) or getattr(executor, "znw_parallelism", None) or 2
    limit = max_in_flight or max(4, 2 * int(parallel))
    bar = tqdm(total=total, unit="move", file=sys.stderr, disable=not progress, dynamic_ncols=True, smoothing=0.05,
               desc=f"sweep {arm.name}")
    in_flight: dict[Future, int] = {}
    n_total = n_computed = 0

    def collect(block: bool) -> None:
        nonlocal n_computed
        if not in_flight:
            return
        finished, _ = wait(list(in_flight), timeout=None if block else 0, return_when=FIRST_COMPLETED)
        for f in finished:
            size = in_flight.pop(f)
            index, rows = f.result()
            store.write_part(index, rows)
            n_computed += size
            bar.update(size)

    try:
        resumed = 0
        for index, block in chunked(moves, chunk_size):
            n_total += len(block)
            if index in done:
                resumed += len(block)
                bar.update(len(block))
                continue
            while len(in_flight) >= limit:
                collect(block=True)
            task = ChunkTask(index, arm, tuple(methods), opt, tuple(block))
            in_flight[executor.submit(solve_chunk, task)] = len(block)
            collect(block=False)
        if resumed:
            note(f"resumed: {resumed} of {n_total} moves were already done")
        while in_flight:
            collect(block=True)
    finally:
        bar.close()
    n_rows = store.finish(dict(manifest, moves=n_total), csv_copy=csv_copy)
    note(f"{store.root / RESULTS}: {n_rows} rows ({n_total} moves x {len(methods)} methods)")
    return SweepSummary(store.root, n_rows, n_total, n_computed, _counts(store), time.perf_counter() - t0)
