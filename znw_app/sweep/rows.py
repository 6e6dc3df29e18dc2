"""The sweep table: one row per move and method, its columns (a pyarrow schema) and how a result becomes a row.

Public columns (a contract): ``move_id``, ``method``, ``q0``, ``qf``, ``status``, ``tf``, ``solve_time_s``.
The others: ``label``, ``arm``, ``found``, ``message``, ``distance`` (Euclidean |qf − q0|, rad or m),
``max_distance`` (max_i |qf_i − q0_i|), ``wall_time_s`` (the whole call, verification included, s),
``switch_times`` (per joint, s), ``switch_positions`` (per joint, rad or m; NaN where not known),
``patterns`` (per joint, e.g. ``-+``), ``terminal_position_error`` (rad or m) and
``terminal_velocity_error`` (rad/s or m/s) of the verification, ``verification`` (what checked it),
``peak_torque_ratio`` (max |τ|/limit), ``peak_velocity_ratio`` (max |q̇|/limit; NaN where not known),
``regime`` (``torque``/``velocity``: whether a velocity limit is reached; empty where not known).

Bad moves are rows: status ``invalid_input`` (a move that cannot be read, outside the joint limits,
not holdable...) or ``error`` (an unexpected exception), with the message.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pyarrow as pa

from .moves import Move

__all__ = ["SCHEMA", "PUBLIC_COLUMNS", "row_from_result", "failure_row", "INVALID_INPUT", "ERROR", "csv_value"]

INVALID_INPUT = "invalid_input"
ERROR = "error"

PUBLIC_COLUMNS = ("move_id", "method", "q0", "qf", "status", "tf", "solve_time_s")

SCHEMA = pa.schema([
    ("move_id", pa.int64()),
    ("label", pa.string()),
    ("method", pa.string()),
    ("arm", pa.string()),
    ("q0", pa.list_(pa.float64())),
    ("qf", pa.list_(pa.float64())),
    ("distance", pa.float64()),
    ("max_distance", pa.float64()),
    ("status", pa.string()),
    ("found", pa.bool_()),
    ("message", pa.string()),
    ("tf", pa.float64()),
    ("solve_time_s", pa.float64()),
    ("wall_time_s", pa.float64()),
    ("switch_times", pa.list_(pa.list_(pa.float64()))),
    ("switch_positions", pa.list_(pa.list_(pa.float64()))),
    ("patterns", pa.list_(pa.string())),
    ("terminal_position_error", pa.float64()),
    ("terminal_velocity_error", pa.float64()),
    ("verification", pa.string()),
    ("peak_torque_ratio", pa.float64()),
    ("peak_velocity_ratio", pa.float64()),
    ("regime", pa.string()),
])


def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def _distances(move: Move) -> tuple[float, float]:
    if not move.q0 or len(move.q0) != len(move.qf):
        return math.nan, math.nan
    d = np.asarray(move.qf) - np.asarray(move.q0)
    return float(np.linalg.norm(d)), float(np.max(np.abs(d)))


def _base(move: Move, method: str, arm: str) -> dict[str, Any]:
    dist, dmax = _distances(move)
    return {"move_id": move.move_id, "label": move.label, "method": method, "arm": arm, "q0": list(move.q0),
            "qf": list(move.qf), "distance": dist, "max_distance": dmax}


def _regime(method: str, res: dict[str, Any], velocity_limits: bool | None) -> tuple[float, str]:
    if method == "toppra":
        t = res.get("toppra") or {}
        return _num(t.get("peak_velocity_ratio")), t.get("regime") or ""
    if "emtc" in res:
        e = res["emtc"] or {}
        pv = _num(e.get("peak_velocity_ratio"))
        if not e.get("velocity_limits"):
            return pv, "torque" if math.isfinite(pv) else ""
        return pv, ("velocity" if pv >= 0.995 else "torque") if math.isfinite(pv) else ""
    if "multi" in res:  # the planner's dict does not say whether the velocity limits were imposed: the sweep does
        pv = _num((res["multi"] or {}).get("peak_velocity_ratio"))
        if not res.get("found") or not math.isfinite(pv) or velocity_limits is None:
            return pv, ""
        return pv, "velocity" if velocity_limits and pv >= 0.995 else "torque"
    joints = res.get("joints") or []
    if joints and "cruise" in joints[0]:
        if not res.get("found"):
            return math.nan, ""
        return math.nan, "velocity" if any(j.get("cruise") for j in joints) else "torque"
    return math.nan, ""


def row_from_result(move: Move, method: str, arm: str, res: dict[str, Any], wall_time_s: float,
                    velocity_limits: bool | None = None) -> dict[str, Any]:
    """A table row from a result dict in the common shape (docs/results.md); ``velocity_limits``: whether the
    method was asked to impose them (for the regime of results that do not say; None: unknown)."""
    row = _base(move, method, arm)
    joints = res.get("joints") or []
    te = res.get("terminal_error") or {}
    if not te and "znw" in res:  # engine-only verification: the compiled rollout's own end state
        te = (res["znw"] or {}).get("rollout_terminal_error") or {}
    pv, regime = _regime(method, res, velocity_limits)
    if _num(res.get("tf")) == 0.0:
        regime = ""  # q0 = qf: no motion, no regime
    row.update({
        "status": str(res.get("status")),
        "found": bool(res.get("found")),
        "message": str(res.get("message") or ""),
        "tf": _num(res.get("tf")),
        "solve_time_s": _num(res.get("solve_time_s")),
        "wall_time_s": float(wall_time_s),
        "switch_times": [[_num(t) for t in (j.get("switch_times") or [])] for j in joints],
        "switch_positions": [[_num(t) for t in (j.get("switch_positions") or [])] for j in joints],
        "patterns": [str(j.get("pattern") or "") for j in joints],
        "terminal_position_error": _num(te.get("position")),
        "terminal_velocity_error": _num(te.get("velocity")),
        "verification": str(te.get("integrator") or ""),
        "peak_torque_ratio": _num(res.get("peak_torque_ratio")),
        "peak_velocity_ratio": pv,
        "regime": regime,
    })
    return row


def failure_row(move: Move, method: str, arm: str, status: str, message: str, wall_time_s: float = 0.0) -> dict[str, Any]:
    """A row for a move that could not be solved at all (bad input or an exception)."""
    row = _base(move, method, arm)
    row.update({"status": status, "found": False, "message": message, "tf": math.nan, "solve_time_s": math.nan,
                "wall_time_s": float(wall_time_s), "switch_times": [], "switch_positions": [], "patterns": [],
                "terminal_position_error": math.nan, "terminal_velocity_error": math.nan, "verification": "",
                "peak_torque_ratio": math.nan, "peak_velocity_ratio": math.nan, "regime": ""})
    return row


def csv_value(v: Any) -> Any:
    """A cell of the CSV copy: lists as JSON (NaN as null), NaN floats as empty."""
    if isinstance(v, (list, np.ndarray)):
        def clean(x: Any) -> Any:
            if isinstance(x, (list, np.ndarray)):
                return [clean(y) for y in x]
            if isinstance(x, float) and not math.isfinite(x):
                return None
            return x
        return json.dumps(clean(list(v)))
    if isinstance(v, float) and math.isnan(v):
        return ""
    return v
