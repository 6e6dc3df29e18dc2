"""Where a sweep runs: a :class:`concurrent.futures.Executor`, either local processes or a Dask cluster.

Both are driven by the same code (:func:`znw_app.sweep.runner.run_sweep`): on Dask through the
client's executor (``client.get_executor()``), which returns ``concurrent.futures`` futures.
Dask is the optional extra ``.[dask]``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor

from ..exceptions import ArgumentError

__all__ = ["make_executor", "default_workers"]


def default_workers() -> int:
    """One worker per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def make_executor(workers: int | None = None, dask_address: str | None = None) -> Iterator[Executor]:
    """A process pool of ``workers`` processes (default: one per CPU), or the executor of the Dask
    scheduler at ``dask_address`` (``tcp://HOST:PORT``); closed on exit.

    Raises:
        ArgumentError: bad ``workers``, Dask not installed, or the scheduler unreachable.
    """
    if dask_address:
        try:
            from distributed import Client  # noqa: PLC0415 - optional extra
        except ImportError as exc:
            raise ArgumentError("--dask: dask.distributed is not installed; `pip install '.[dask]'`") from exc
        try:
            client = Client(dask_address, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise ArgumentError(f"--dask: cannot reach the scheduler at {dask_address} ({exc}); start it with "
                                "`dask scheduler` and workers with `dask worker ADDRESS`") from exc
        try:
            ex = client.get_executor()
            # the runner keeps 2 chunks in flight per worker thread of the cluster
            ex.znw_parallelism = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
            yield ex
        finally:
            client.close()
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise ArgumentError(f"--workers: need at least 1, got {n}")
    # fork: the workers start in milliseconds and inherit the loaded modules; the arm is loaded in each
    # worker on first use (its compiled engine is cached on disk).
    ctx = multiprocessing.get_context("fork") if "fork" in multiprocessing.get_all_start_methods() else None
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx) as ex:
        yield ex
