"""Figures of a sweep (matplotlib; the application selects the Agg backend before drawing).

* :func:`plot_maps` (2-joint arms; its values: :func:`map_values`): over the start configuration (q0_1, q0_2), the ZNW t_f, the
  EMTC t_f, the error 100·(t_f ZNW / t_f EMTC − 1) % and, where ZNW has no verified solution, why
  (categorical colours by status). A full grid is drawn as cells, other moves as dots.
* :func:`plot_ratio_histograms`: histograms of 100·(t_f A / t_f B − 1) % for method pairs.
* :func:`plot_tf_vs_distance`: t_f against the joint-space distance |qf − q0| per method.

Input rows are dicts with the sweep columns (:mod:`znw_app.sweep.rows`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

__all__ = ["plot_maps", "map_values", "save_png", "plot_ratio_histograms", "plot_tf_vs_distance", "paired_percent", "STATUS_COLOURS"]

_DPI = 90

#: Categorical colours of the statuses on the status map.
STATUS_COLOURS = {
    "solved": "#d9d9d9", "holding_torque_exceeded": "#e41a1c", "cannot_arrive": "#377eb8", "not_converged": "#984ea3",
    "resimulation_failed": "#ff7f00", "cruise_torque_exceeded": "#a65628", "position_limit_exceeded": "#f781bf",
    "velocity_limit_exceeded": "#4daf4a", "invalid_input": "#000000", "error": "#666666", "no_solution": "#ffff33", "search_budget_exhausted": "#f0e442",
}


def save_png(fig: Any, path: Path, dpi: int = _DPI) -> Path:
    """Save ``fig`` to ``path`` as a 256-colour palette PNG (line plots and colour maps lose nothing visible;
    about 3x smaller than matplotlib's RGBA PNG), creating the folder; closes the figure."""
    from PIL import Image  # noqa: PLC0415 - matplotlib's own dependency

    from ..png import figure_image  # noqa: PLC0415

    plt.close(fig)  # out of pyplot's registry; still drawn below on its own canvas
    path.parent.mkdir(parents=True, exist_ok=True)
    image = figure_image(fig, dpi).convert("RGB")
    image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, format="PNG", optimize=True)
    return path


def _by_method(rows: Sequence[dict[str, Any]], method: str) -> dict[int, dict[str, Any]]:
    return {r["move_id"]: r for r in rows if r["method"] == method}


def paired_percent(rows: Sequence[dict[str, Any]], a: str, b: str) -> dict[int, float]:
    """``{move_id: 100·(t_f a / t_f b − 1)}`` over the moves both methods solved (found) with t_f > 0."""
    ra, rb = _by_method(rows, a), _by_method(rows, b)
    out = {}
    for k, x in ra.items():
        y = rb.get(k)
        if y is not None and x["found"] and y["found"] and y["tf"] > 0 and math.isfinite(x["tf"]):
            out[k] = 100.0 * (x["tf"] / y["tf"] - 1.0)
    return out


def _grid_axes(q0s: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    xs, ys = np.unique(q0s[:, 0]), np.unique(q0s[:, 1])
    if xs.size * ys.size != len(q0s) or xs.size < 2 or ys.size < 2:
        return None
    return xs, ys


def _edges(v: np.ndarray) -> np.ndarray:
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _draw(ax: Any, q0s: np.ndarray, values: np.ndarray, title: str, label: str, cmap: Any = "viridis",
          norm: Any = None, categorical: bool = False) -> Any:
    g = _grid_axes(q0s)
    if g is not None:
        xs, ys = g
        z = np.full((ys.size, xs.size), np.nan)
        ix, iy = np.searchsorted(xs, q0s[:, 0]), np.searchsorted(ys, q0s[:, 1])
        z[iy, ix] = values
        m = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z), cmap=cmap, norm=norm, shading="flat")
    else:
        ok = np.isfinite(values)
        m = ax.scatter(q0s[ok, 0], q0s[ok, 1], c=values[ok], s=14, cmap=cmap, norm=norm, marker="s", linewidths=0)
    ax.set_title(title, fontsize=11)
    ax.set_aspect("equal", adjustable="box")
    if not categorical:
        plt.colorbar(m, ax=ax, label=label, shrink=0.85)
    return m


def map_values(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The values of :func:`plot_maps`, one entry per move ZNW ran on (None when no ZNW rows or not 2 joints).

    Returns:
        ``move_id`` (ids), ``q0`` (n x 2, rad), ``tf_znw`` and ``tf_emtc`` (s; NaN where that method has no
        verified answer or did not run), ``error_percent`` (100·(t_f ZNW / t_f EMTC − 1) where both are
        verified and t_f EMTC > 0, else NaN), ``znw_status`` and ``emtc_status`` (str per move; "" where
        EMTC did not run).
    """
    z = _by_method(rows, "znw")
    if not z or any(len(r["q0"]) != 2 for r in z.values()):
        return None
    e = _by_method(rows, "emtc")
    ids = sorted(z)
    pct = paired_percent(rows, "znw", "emtc")
    return {"move_id": ids, "q0": np.array([z[k]["q0"] for k in ids], float),
            "tf_znw": np.array([z[k]["tf"] if z[k]["found"] else np.nan for k in ids]),
            "tf_emtc": np.array([e[k]["tf"] if k in e and e[k]["found"] else np.nan for k in ids]),
            "error_percent": np.array([pct.get(k, np.nan) for k in ids]),
            "znw_status": [z[k]["status"] for k in ids],
            "emtc_status": [e[k]["status"] if k in e else "" for k in ids]}


def plot_maps(rows: Sequence[dict[str, Any]], path: Path, joint_labels: Sequence[str] = ("q1", "q2"),
              goal: Sequence[float] | None = None) -> Path | None:
    """The four maps over q0 (2-joint arms; None when no ZNW rows). EMTC panels are empty without EMTC rows."""
    v = map_values(rows)
    if v is None:
        return None
    ids, q0s, tf_z, tf_e, err, statuses = (v["move_id"], v["q0"], v["tf_znw"], v["tf_emtc"], v["error_percent"],
                                           v["znw_status"])
    cats = [s for s in STATUS_COLOURS if s in set(statuses)] + sorted(set(statuses) - set(STATUS_COLOURS))
    code = np.array([cats.index(s) for s in statuses], float)
    cmap = ListedColormap([STATUS_COLOURS.get(c, "#999999") for c in cats])

    fig, ax = plt.subplots(2, 2, figsize=(12, 10.5), constrained_layout=True, sharex=True, sharey=True)
    _draw(ax[0, 0], q0s, tf_z, "ZNW t_f [s]", "t_f [s]")
    if np.isfinite(tf_e).any():
        _draw(ax[0, 1], q0s, tf_e, "EMTC t_f [s]", "t_f [s]")
        bad = np.array([bool(st) and not np.isfinite(t) for st, t in zip(v["emtc_status"], tf_e, strict=True)])
        if bad.any():
            kinds = sorted({st for st, b in zip(v["emtc_status"], bad, strict=True) if b})
            ax[0, 1].scatter(q0s[bad, 0], q0s[bad, 1], marker="x", color="k", s=30,
                             label=f"not verified ({int(bad.sum())}: {', '.join(kinds)})")
            ax[0, 1].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.11))
        _draw(ax[1, 0], q0s, err, "error % = 100·(t_f ZNW / t_f EMTC − 1)", "%", cmap="magma")
    else:
        for a, t in ((ax[0, 1], "EMTC t_f: not in this sweep"), (ax[1, 0], "error %: needs EMTC rows")):
            a.set_title(t, fontsize=11)
            a.set_axis_off()
    from matplotlib.colors import BoundaryNorm  # noqa: PLC0415

    norm = BoundaryNorm(np.arange(len(cats) + 1) - 0.5, len(cats))
    _draw(ax[1, 1], q0s, code, "ZNW status (grey: solved)", "", cmap=cmap, norm=norm, categorical=True)
    counts = {c: statuses.count(c) for c in cats}
    handles = [plt.Rectangle((0, 0), 1, 1, color=STATUS_COLOURS.get(c, "#999999")) for c in cats]
    ax[1, 1].legend(handles, [f"{c} ({counts[c]})" for c in cats], fontsize=8, loc="upper center",
                    bbox_to_anchor=(0.5, -0.11), ncol=2)
    for a in ax.flat:
        if a.axison:
            a.set_xlabel(f"q0 {joint_labels[0]} [rad]")
            a.set_ylabel(f"q0 {joint_labels[1]} [rad]")
            if goal is not None:
                a.plot([goal[0]], [goal[1]], marker="*", color="w", mec="k", ms=12)
    fig.suptitle(f"maps over the start configuration ({len(ids)} moves" +
                 (f"; goal ★ ({goal[0]:g}, {goal[1]:g})" if goal is not None else "") + ")", fontsize=12)
    return save_png(fig, path)


def plot_ratio_histograms(rows: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]], path: Path) -> Path | None:
    """One histogram per pair (a, b) of 100·(t_f a / t_f b − 1) %; None when no pair has data."""
    data = [(a, b, np.array(list(paired_percent(rows, a, b).values()))) for a, b in pairs]
    data = [d for d in data if d[2].size]
    if not data:
        return None
    fig, axes = plt.subplots(1, len(data), figsize=(5.5 * len(data), 4.2), constrained_layout=True, squeeze=False)
    for ax, (a, b, v) in zip(axes[0], data, strict=True):
        ax.hist(v, bins=min(60, max(8, int(np.sqrt(v.size)) * 2)), color="C0", alpha=0.85)
        ax.axvline(float(np.median(v)), color="k", ls="--", lw=1, label=f"median {np.median(v):.2f} %")
        ax.set_xlabel(f"100·(t_f {a} / t_f {b} − 1) [%]")
        ax.set_ylabel("moves")
        ax.set_title(f"{a} vs {b} ({v.size} moves)", fontsize=11)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=9)
    return save_png(fig, path)


def plot_tf_vs_distance(rows: Sequence[dict[str, Any]], methods: Sequence[str], path: Path) -> Path | None:
    """Scatter of t_f against |qf − q0| (Euclidean, rad or m), one colour per method (found answers only)."""
    fig, ax = plt.subplots(figsize=(7.5, 5), constrained_layout=True)
    any_point = False
    markers = "os^Dv"
    for i, m in enumerate(methods):
        pts = [(r["distance"], r["tf"]) for r in rows if r["method"] == m and r["found"] and math.isfinite(r["tf"])]
        if pts:
            any_point = True
            x, y = np.array(pts).T
            ax.scatter(x, y, s=16 if len(pts) < 500 else 4, alpha=0.7, marker=markers[i % len(markers)],
                       label=f"{m} ({len(pts)})")
    if not any_point:
        plt.close(fig)
        return None
    ax.set_xlabel("joint-space distance |qf − q0| [rad]")
    ax.set_ylabel("t_f [s]")
    ax.set_title("motion time against the distance", fontsize=11)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=9)
    return save_png(fig, path)
