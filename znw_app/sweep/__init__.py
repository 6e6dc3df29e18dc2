"""``znw sweep``: studies at scale (moves x methods -> a resumable Parquet table), local or on Dask.

Modules: :mod:`.moves` (grid, random, file; lazy), :mod:`.methods` (the method registry),
:mod:`.toppra_path` (the TOPP-RA peer), :mod:`.arm_spec`, :mod:`.rows` (the table's columns),
:mod:`.worker` (one chunk), :mod:`.store` (parts, manifest, merge), :mod:`.executor` (process pool
or Dask), :mod:`.runner` (:func:`run_sweep`), :mod:`.figures` (maps, histograms), :mod:`.cli`.
The names below load their module on first use (pyarrow only when a table is touched).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["ArmSpec", "add_sweep_command", "make_executor", "MethodOptions", "method_names", "register_method", "Move",
           "file_moves", "grid_moves", "random_moves", "PUBLIC_COLUMNS", "SCHEMA", "SweepSummary", "run_sweep",
           "SweepStore"]

_WHERE = {"ArmSpec": "arm_spec", "add_sweep_command": "cli", "make_executor": "executor", "MethodOptions": "methods",
          "method_names": "methods", "register_method": "methods", "Move": "moves", "file_moves": "moves",
          "grid_moves": "moves", "random_moves": "moves", "PUBLIC_COLUMNS": "rows", "SCHEMA": "rows",
          "SweepSummary": "runner", "run_sweep": "runner", "SweepStore": "store"}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
