"""The numbers of an arm comparison report, computed from a sweep table (:mod:`znw_app.sweep`).

Per method: how many moves it solved (verified), its statuses, its motion times, solve times,
verification (worst terminal error and peak torque ratio of the verified answers) and regimes.
Per pair of methods: the distribution of 100·(t_f A / t_f B − 1) % over the moves both solved.
Per named move: every method's row, and the regime — *velocity-limited* when a joint reaches its
velocity limit (ZNW cruises; TOPP-RA's or EMTC's max |q̇|/limit ≥ 0.995), *torque-limited* otherwise.

Units: s, rad or m; percentages in %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..sweep.figures import paired_percent

__all__ = ["method_summary", "pair_summary", "default_pairs", "select_moves", "move_regime", "jsonable_row"]


def _finite(xs: Sequence[float]) -> np.ndarray:
    a = np.array([x for x in xs if x is not None and math.isfinite(x)], float)
    return a


def _stat(a: np.ndarray, fn: Any) -> float | None:
    return float(fn(a)) if a.size else None


def method_summary(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> list[dict[str, Any]]:
    """One dict per method: ``moves``, ``found``, ``statuses``, ``tf_median``/``tf_min``/``tf_max`` (s, found),
    ``solve_time_mean``/``solve_time_median``/``solve_time_max`` (s, all rows), ``terminal_error_max``
    (rad or m, found), ``peak_torque_ratio_max`` (found), ``regimes`` (found)."""
    out = []
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        ok = [r for r in rs if r["found"]]
        st: dict[str, int] = {}
        for r in rs:
            st[r["status"]] = st.get(r["status"], 0) + 1
        reg: dict[str, int] = {}
        for r in ok:
            if r["regime"] and r["tf"] > 0:
                reg[r["regime"]] = reg.get(r["regime"], 0) + 1
        tf = _finite([r["tf"] for r in ok])
        sv = _finite([r["solve_time_s"] for r in rs])
        te = _finite([r["terminal_position_error"] for r in ok])
        pk = _finite([r["peak_torque_ratio"] for r in ok])
        out.append({"method": m, "moves": len(rs), "found": len(ok),
                    "statuses": dict(sorted(st.items(), key=lambda kv: -kv[1])),
                    "tf_median": _stat(tf, np.median), "tf_min": _stat(tf, np.min), "tf_max": _stat(tf, np.max),
                    "solve_time_mean": _stat(sv, np.mean), "solve_time_median": _stat(sv, np.median),
                    "solve_time_max": _stat(sv, np.max), "terminal_error_max": _stat(te, np.max),
                    "peak_torque_ratio_max": _stat(pk, np.max), "regimes": reg})
    return out


def default_pairs(methods: Sequence[str]) -> list[tuple[str, str]]:
    """The comparisons worth a histogram: ZNW (and multi) against EMTC, and every method against TOPP-RA."""
    ms = list(methods)
    pairs = [(a, "emtc") for a in ("znw", "multi") if a in ms and "emtc" in ms]
    pairs += [(a, "toppra") for a in ms if a != "toppra" and "toppra" in ms]
    return pairs


def pair_summary(rows: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]]) -> list[dict[str, Any]]:
    """Per pair (a, b): ``n`` moves both solved and the ``median``/``mean``/``min``/``max`` of 100·(t_f a/t_f b − 1) %."""
    out = []
    for a, b in pairs:
        v = np.array(list(paired_percent(rows, a, b).values()))
        out.append({"a": a, "b": b, "n": int(v.size), "median": _stat(v, np.median), "mean": _stat(v, np.mean),
                    "min": _stat(v, np.min), "max": _stat(v, np.max)})
    return out


def select_moves(rows: Sequence[dict[str, Any]], names: Sequence[str]) -> list[int]:
    """Move ids for ``names``: a move id, or a label of the moves file (ReportError-free: unknown names dropped
    by the caller's check)."""
    by_label: dict[str, int] = {}
    ids = set()
    for r in rows:
        ids.add(r["move_id"])
        if r["label"]:
            by_label.setdefault(r["label"], r["move_id"])
    out = []
    for n in names:
        if n in by_label:
            out.append(by_label[n])
        elif n.isdigit() and int(n) in ids:
            out.append(int(n))
        else:
            raise KeyError(n)
    return out


def move_regime(rows_of_move: Sequence[dict[str, Any]]) -> str:
    """"velocity-limited", "torque-limited", "no motion" (q0 = qf) or "unknown" from the verified rows of one move."""
    moving = [r for r in rows_of_move if r["found"]]
    if moving and all(r["tf"] == 0 for r in moving):
        return "no motion"
    regs = {r["regime"] for r in moving if r["regime"] and r["tf"] > 0}
    if "velocity" in regs:
        return "velocity-limited"
    if "torque" in regs:
        return "torque-limited"
    return "unknown"


def jsonable_row(r: dict[str, Any]) -> dict[str, Any]:
    """A sweep row with NaN/inf as None (strict JSON)."""
    def clean(x: Any) -> Any:
        if isinstance(x, float):
            return x if math.isfinite(x) else None
        if isinstance(x, list):
            return [clean(y) for y in x]
        return x
    return {k: clean(v) for k, v in r.items()}
