"""The sweep's folder: a manifest, one Parquet part file per finished chunk, and the merged table.

Layout of ``DIR``::

    sweep.json                 what the sweep is (arm, methods, options, moves source, chunk size)
                               and whether it is complete
    parts/part-000042.parquet  the rows of chunk 42, written to a temporary file and renamed, so a
                               part is either whole or absent (a killed run loses only chunks in flight)
    results.parquet            every row, merged from the parts in chunk order when all are done
    results.csv                the same table as CSV (``--csv``; list cells as JSON)

Resuming skips the chunks whose part exists. The merge streams part by part (bounded memory: at
most :data:`ROW_GROUP_ROWS` rows held), writing one row group per ``ROW_GROUP_ROWS`` rows (one per
part would put a schema's worth of statistics per chunk in the footer: 0.6 MB for 225 one-move
chunks).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ..exceptions import ArgumentError
from .rows import SCHEMA, csv_value

__all__ = ["SweepStore", "MANIFEST", "RESULTS", "MANIFEST_VERSION", "ROW_GROUP_ROWS"]

MANIFEST = "sweep.json"
RESULTS = "results.parquet"
MANIFEST_VERSION = 1
#: Rows per row group of results.parquet (the merge holds at most about this many rows).
ROW_GROUP_ROWS = 20_000


def _atomic_write_bytes(path: Path, write: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    write(tmp)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class SweepStore:
    """The files of one sweep in ``root`` (see the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.parts = self.root / "parts"

    # -- manifest ---------------------------------------------------------------------------
    def read_manifest(self) -> dict[str, Any] | None:
        """The manifest, or None when the folder holds no sweep yet."""
        p = self.root / MANIFEST
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text())
        except (OSError, ValueError) as exc:
            raise ArgumentError(f"--out: {p} is not a sweep manifest ({exc}); choose another --out or --restart") from exc

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        """Write ``sweep.json`` atomically."""
        text = json.dumps(manifest, indent=1, allow_nan=False) + "\n"
        _atomic_write_bytes(self.root / MANIFEST, lambda tmp: Path(tmp).write_text(text))

    def open(self, manifest: dict[str, Any], restart: bool = False) -> dict[str, Any]:
        """Create the folder, or check that it holds this same sweep (to resume it).

        Returns the manifest in force (its ``complete`` flag tells whether there is anything to do).

        Raises:
            ArgumentError: the folder holds a different sweep (and ``restart`` is False), or is not writable.
        """
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ArgumentError(f"--out: cannot create {str(self.root)!r} ({exc.strerror or exc}); choose a writable "
                                "folder") from exc
        old = self.read_manifest()
        if old is not None and not restart:
            keys = ("version", "arm", "methods", "options", "source", "chunk_size")
            diff = [k for k in keys if old.get(k) != manifest.get(k)]
            if diff:
                o_old, o_new = old.get("options") or {}, manifest.get("options") or {}
                opts = [f"{k} {o_old.get(k)!r} there, {o_new.get(k)!r} now" for k in sorted(set(o_old) | set(o_new))
                        if o_old.get(k) != o_new.get(k)] if "options" in diff else []
                what = ", ".join(diff) + (f": {'; '.join(opts)}" if opts else "")
                raise ArgumentError(f"--out: {self.root} holds a different sweep (differs in {what}); give the same "
                                    "options to resume it, choose another --out, or --restart to discard it")
            for tmp in self.parts.glob(".*.tmp-*"):
                tmp.unlink(missing_ok=True)
            return old
        if restart:
            for p in list(self.parts.glob("part-*.parquet")) + list(self.parts.glob(".*.tmp-*")):
                p.unlink()
            for name in (RESULTS, "results.csv"):
                (self.root / name).unlink(missing_ok=True)
        fresh = dict(manifest, complete=False)
        self.write_manifest(fresh)
        return fresh

    # -- parts ------------------------------------------------------------------------------
    def part_path(self, index: int) -> Path:
        """Part file of chunk ``index``."""
        return self.parts / f"part-{index:06d}.parquet"

    def done_chunks(self) -> set[int]:
        """Indices of the chunks whose part file exists."""
        return {int(p.stem.split("-")[1]) for p in self.parts.glob("part-*.parquet")}

    def write_part(self, index: int, rows: list[dict[str, Any]]) -> None:
        """Write the rows of chunk ``index`` (temp file + fsync + rename)."""
        table = pa.Table.from_pylist(rows, schema=SCHEMA)
        _atomic_write_bytes(self.part_path(index), lambda tmp: pq.write_table(table, tmp))

    def _sorted_parts(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"))

    # -- results ----------------------------------------------------------------------------
    def merge(self, csv_copy: bool = False) -> int:
        """Merge the parts into ``results.parquet`` (chunk order), optionally ``results.csv``; returns the rows."""
        out = self.root / RESULTS
        n = 0

        def write(tmp: Path) -> None:
            nonlocal n
            buf: list[pa.Table] = []
            held = 0
            with pq.ParquetWriter(tmp, SCHEMA) as w:
                for part in self._sorted_parts():
                    t = pq.read_table(part, schema=SCHEMA)
                    n += t.num_rows
                    buf.append(t)
                    held += t.num_rows
                    if held >= ROW_GROUP_ROWS:  # one row group per ~ROW_GROUP_ROWS rows, not one per part
                        w.write_table(pa.concat_tables(buf), row_group_size=held)
                        buf, held = [], 0
                if buf:
                    w.write_table(pa.concat_tables(buf), row_group_size=held)

        _atomic_write_bytes(out, write)
        if csv_copy:
            self.write_csv()
        return n

    def finish(self, manifest: dict[str, Any], csv_copy: bool = False) -> int:
        """Merge, mark the manifest complete, then remove the parts; returns the number of rows."""
        n = self.merge(csv_copy)
        self.write_manifest(dict(manifest, complete=True, rows=n))
        for p in self._sorted_parts():
            p.unlink()
        return n

    def iter_rows(self, columns: list[str] | None = None) -> Iterator[dict[str, Any]]:
        """Rows of ``results.parquet`` (or of the parts, while incomplete), streamed batch by batch."""
        files = [self.root / RESULTS] if (self.root / RESULTS).exists() else self._sorted_parts()
        for f in files:
            for batch in pq.ParquetFile(f).iter_batches(columns=columns, batch_size=4096):
                yield from batch.to_pylist()

    def write_csv(self) -> Path:
        """``results.csv`` from the merged table (list cells as JSON, NaN empty)."""
        path = self.root / "results.csv"

        def write(tmp: Path) -> None:
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(SCHEMA.names)
                for row in self.iter_rows():
                    w.writerow([csv_value(row[c]) for c in SCHEMA.names])

        _atomic_write_bytes(path, write)
        return path
