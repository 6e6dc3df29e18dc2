"""The tables of an arm comparison report (:mod:`znw_app.report.arm_build`), as document blocks.

* :func:`summary_table`: per method, moves, verified answers, statuses, t_f, solve times, verification, regimes.
* :func:`pair_table`: per pair of methods, the distribution of 100·(t_f A / t_f B − 1) %.
* :func:`moves_table`: per move, each method's t_f and solve time (or its status), 100·(t_f ZNW / t_f EMTC − 1)
  where both are verified, and the regime.
* :func:`detail_blocks`: the section of one named move (every method's row in full).
* :func:`comparison_table`: the same moves in several studies of one arm (e.g. torque bounds only and with
  the velocity limits), side by side.

Units: s, rad or m; percentages in %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from .arm_study import move_regime
from .document import Block, Heading, Image, Paragraph, Table

__all__ = ["summary_table", "pair_table", "moves_table", "detail_blocks", "comparison_table", "fmt", "vec",
           "move_name", "move_key"]


def fmt(x: Any, nd: int = 4) -> str:
    """``x`` with ``nd`` decimals; an em dash for None or a non-finite number."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    s = f"{x:.{nd}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s  # no "-0.00"


def vec(v: Sequence[float]) -> str:
    """A configuration, 3 significant digits per component."""
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")" if v else "—"


def _secs(x: Any) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:.3f} s" if x < 10 else f"{x:.1f} s"


def move_name(k: int, label: str) -> str:
    """``move 3 (label)``."""
    return f"move {k}" + (f" ({label})" if label else "")


def move_key(row: dict[str, Any]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The move of a row as ``(q0, qf)`` rounded to 1e-9 (to match moves across sweeps)."""
    return tuple(round(x, 9) for x in row["q0"]), tuple(round(x, 9) for x in row["qf"])


def summary_table(summ: list[dict[str, Any]]) -> Table:
    """The per-method summary of :func:`znw_app.report.arm_study.method_summary`."""
    rows = []
    for s in summ:
        st = ", ".join(f"{k} {v}" for k, v in s["statuses"].items())
        reg = ", ".join(f"{k} {v}" for k, v in s["regimes"].items()) or "—"
        rows.append([s["method"], str(s["moves"]), str(s["found"]), st, fmt(s["tf_median"]),
                     f"{fmt(s['tf_min'])} – {fmt(s['tf_max'])}",
                     f"{fmt(s['solve_time_median'], 3)} / {fmt(s['solve_time_max'], 3)}",
                     "—" if s["terminal_error_max"] is None else f"{s['terminal_error_max']:.1e}",
                     fmt(s["peak_torque_ratio_max"]), reg])
    return Table(["method", "moves", "verified", "statuses", "median t_f [s]", "t_f range [s]",
                  "solve time median / max [s]", "worst terminal error [rad]", "max peak τ/limit", "regime (verified)"],
                 rows, caption="Summary per method", align=["l", "r", "r", "l", "r", "r", "r", "r", "r", "l"])


def pair_table(pairs: list[dict[str, Any]]) -> Table:
    """The pairwise ratios of :func:`znw_app.report.arm_study.pair_summary`."""
    rows = [[f"{p['a']} vs {p['b']}", str(p["n"]), fmt(p["median"], 2), fmt(p["mean"], 2),
             f"{fmt(p['min'], 2)} – {fmt(p['max'], 2)}"] for p in pairs]
    return Table(["100·(t_f A / t_f B − 1)", "moves (both verified)", "median %", "mean %", "range %"], rows,
                 caption="Motion times, pairwise", align=["l", "r", "r", "r", "r"])


def _cell(r: dict[str, Any] | None) -> str:
    if r is None:
        return "not run"
    if r["found"]:
        return f"{r['tf']:.4f} ({_secs(r['solve_time_s'])})"
    return f"— ({r['status']}, {_secs(r['solve_time_s'])})"


def moves_table(rows: list[dict[str, Any]], methods: Sequence[str], ids: Sequence[int]) -> Table:
    """One line per move of ``ids``: q0, qf, per method ``t_f (solve time)`` or ``— (status)``, the ZNW/EMTC
    (and multi/EMTC) percentage when EMTC ran, and the regime."""
    by = {(r["move_id"], r["method"]): r for r in rows}
    ratios = [a for a in ("znw", "multi") if a in methods and "emtc" in methods]
    out = []
    for k in ids:
        first = next(by[(k, m)] for m in methods if (k, m) in by)
        cells = [move_name(k, first["label"])[5:], vec(first["q0"]), vec(first["qf"])]
        cells += [_cell(by.get((k, m))) for m in methods]
        for a in ratios:
            x, y = by.get((k, a)), by.get((k, "emtc"))
            ok = x is not None and y is not None and x["found"] and y["found"] and y["tf"] > 0
            cells.append(fmt(100.0 * (x["tf"] / y["tf"] - 1.0), 2) if ok else "—")  # type: ignore[index]
        cells.append(move_regime([by[(k, m)] for m in methods if (k, m) in by]))
        out.append(cells)
    return Table(["move", "q0", "qf"] + [f"{m} t_f [s] (solve)" for m in methods]
                 + [f"{a}/emtc − 1 [%]" for a in ratios] + ["regime"], out,
                 caption="Moves: t_f of the verified answers with the solve time in parentheses; otherwise the status",
                 align=["l", "l", "l"] + ["r"] * (len(methods) + len(ratios)) + ["l"])


def detail_blocks(k: int, rows_k: list[dict[str, Any]], fig: str | None, level: int = 3,
                  anchor: str | None = None, fig_alt: str = "ZNW and TOPP-RA motions") -> list[Block]:
    """Heading (``level``), q0 → qf and regime, every method's row in full, and the figure ``fig`` if any."""
    r0 = rows_k[0]
    name = move_name(k, r0["label"])
    out: list[Block] = [Heading(name, level, anchor=anchor or f"move-{k}"),
                        Paragraph(f"q0 = {vec(r0['q0'])} → qf = {vec(r0['qf'])}; distance {fmt(r0['distance'], 3)} rad; "
                                  f"**{move_regime(rows_k)}**.")]
    table = []
    for r in rows_k:
        sw = "; ".join(", ".join(f"{t:.4f}" for t in ts) or "—" for ts in r["switch_times"]) or "—"
        pats = " / ".join(p or "·" for p in r["patterns"]) or "—"
        table.append([r["method"], r["status"], fmt(r["tf"]), fmt(r["solve_time_s"], 3), pats, sw,
                      "—" if not math.isfinite(r["terminal_position_error"]) else f"{r['terminal_position_error']:.1e}",
                      fmt(r["peak_torque_ratio"]), fmt(r["peak_velocity_ratio"], 3), r["regime"] or "—",
                      r["message"][:160] or ""])
    out.append(Table(["method", "status", "t_f [s]", "solve [s]", "patterns", "switch times per joint [s]",
                      "terminal error", "peak τ/limit", "peak q̇/limit", "regime", "message"], table,
                     align=["l", "l", "r", "r", "l", "l", "r", "r", "r", "l", "l"]))
    if fig:
        out.append(Image(fig, f"{name}: {fig_alt}"))
    return out


def comparison_table(studies: Sequence[tuple[str, Sequence[str], list[dict[str, Any]]]], caption: str) -> Table | None:
    """The moves common to several studies of one arm: per move, each study's t_f per method and its regime.

    Args:
        studies: ``(short name, methods, rows)`` per study; moves are matched by (q0, qf).
        caption: The table caption.

    Returns:
        None when the studies share no move.
    """
    per = []
    for short, methods, rows in studies:
        by: dict[Any, dict[str, dict[str, Any]]] = {}
        for r in rows:
            if r["q0"]:
                by.setdefault(move_key(r), {})[r["method"]] = r
        per.append((short, methods, by))
    common = [k for k in per[0][2] if all(k in p[2] for p in per[1:])]
    if not common:
        return None
    header = ["move"]
    for short, methods, _by in per:
        header += [f"{m} t_f [s], {short}" for m in methods] + [f"regime, {short}"]
    out = []
    for key in common:
        r0 = next(iter(per[0][2][key].values()))
        cells = [move_name(r0["move_id"], r0["label"])[5:]]
        for _short, methods, by in per:
            rs = by[key]
            cells += [fmt(rs[m]["tf"]) if m in rs and rs[m]["found"] else (f"— ({rs[m]['status']})" if m in rs
                                                                           else "not run") for m in methods]
            cells.append(move_regime(list(rs.values())))
        out.append(cells)
    return Table(header, out, caption=caption, align=["l"] + ["r"] * (len(header) - 1))
