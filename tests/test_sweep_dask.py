"""The same sweep on a local Dask cluster (``LocalCluster``, 2 workers, through ``--dask ADDRESS``'s code
path) gives the same rows as the process pool. Runs when the extra ``.[dask]`` is installed."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

pq = pytest.importorskip("pyarrow.parquet")
distributed = pytest.importorskip("distributed")

from znw_app.sweep import ArmSpec, MethodOptions, run_sweep  # noqa: E402
from znw_app.sweep.executor import make_executor  # noqa: E402
from znw_app.sweep.moves import random_moves  # noqa: E402

N = 200


def _moves():
    return random_moves(N, 11, [-6.3, -6.3], [6.3, 6.3], ["rad", "rad"])


def test_dask_rows_equal_process_pool_rows(tmp_path: Path) -> None:
    spec, opt = ArmSpec("two_link_ibm7535"), MethodOptions(verify="engine")
    kw = dict(source={"kind": "random", "n": N, "seed": 11}, options=opt, total=N, chunk_size=20, progress=False)
    with make_executor(2) as ex:
        run_sweep(tmp_path / "pool", spec, ["znw"], _moves(), executor=ex, **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with make_executor(dask_address=cluster.scheduler_address) as ex:
            s = run_sweep(tmp_path / "dask", spec, ["znw"], _moves(), executor=ex, **kw)
    assert s.rows == N
    a = pq.read_table(tmp_path / "pool" / "results.parquet").to_pylist()
    b = pq.read_table(tmp_path / "dask" / "results.parquet").to_pylist()
    assert [r["move_id"] for r in b] == list(range(N))
    for ra, rb in zip(a, b, strict=True):
        for k in ("move_id", "method", "q0", "qf", "status", "switch_positions", "patterns", "message"):
            assert ra[k] == rb[k], (ra["move_id"], k)
        assert (math.isnan(ra["tf"]) and math.isnan(rb["tf"])) or ra["tf"] == pytest.approx(rb["tf"], rel=1e-12)
