"""Figures of the comparison report, in the style of the thesis' figures (matplotlib ``Figure`` objects
drawn straight to PNG by the Agg canvas; no pyplot state, no backend selected here).

Per case: ``<id>_motion.png`` (positions, velocities, controls with bounds for ZNW and EMTC on the
same axes, and the work done on each link under ZNW, as Figs. 5.9, 6.10-6.11) and
``<id>_switching.png`` (the EMTC controls with their switching functions, as Figs. 4.13, 4.19);
``<id>_pd.png`` where the thesis gives a PD baseline (Figs. 6.6-6.9).

Layout: fixed margins per figure (``subplots_adjust``) instead of matplotlib's constrained layout,
which measured as about half of the drawing time of each figure (every tick label's extent is
computed several times); the figure sizes and fonts are the same as before. Axes titles sit at a fixed
height (``y=1.0``, where matplotlib's automatic placement puts them unless a y-axis offset text is in the
way, which none of these axes has): the automatic placement measures every y tick label of the axes
before each draw, 6 % of the figures' CPU time. PNG files are written by :func:`znw_app.png.write_png`.

Kept layouts: the motion and switching figures of every case have the same few layouts, so each thread
keeps one ``Figure`` per layout (:func:`_layout`) and clears it of the previous case's artists instead of
building its axes and ticks again (measured on the 27 figures of the thesis report: 7.08 -> 5.77 s of
CPU, every PNG the same pixels as from a new figure). :func:`release_figures` drops them; rcParams
changed after a layout was first built do not reach it until then.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rcParams
from matplotlib.figure import Figure

from ocp.plotting import draw_switching_functions

from ..png import write_png

__all__ = ["plot_case", "plot_switching", "plot_pd", "plot_summary", "release_figures", "DPI"]

#: Resolution of every PNG, dots per inch (figures are 10-12 in wide: 1000-1200 px).
DPI = 100
_VERDICT = {True: "satisfied", False: "VIOLATED", None: "not applicable"}


class _KeptLayouts(threading.local):
    """Per thread: layout key -> ``(figure, 2-D array of its axes)``."""

    def __init__(self) -> None:
        self.figures: dict[tuple[Any, ...], tuple[Figure, np.ndarray]] = {}


_KEPT = _KeptLayouts()


def release_figures() -> None:
    """Drop this thread's kept figures (see the module docstring)."""
    _KEPT.figures.clear()


def _clear(ax: Any) -> None:
    """Remove every artist and the legend of ``ax``; its limits are a new axes' (data: none; view: the unit
    square, autoscaled on the next data)."""
    for art in [*ax.lines, *ax.patches, *ax.texts, *ax.collections, *ax.images]:
        art.remove()
    if ax.get_legend() is not None:
        ax.get_legend().remove()
    ax.set_prop_cycle(None)
    ax.relim()
    ax.set_xlim(0.0, 1.0)  # a new axes' view limits, kept by an axes that gets no data
    ax.set_ylim(0.0, 1.0)
    ax.set_autoscale_on(True)  # (without requesting a rescale now, which an empty axes would not get)


def _layout(key: tuple[Any, ...], figsize: tuple[float, float], rows: int, cols: int,
            **margins: float) -> tuple[Figure, np.ndarray]:
    """The figure of layout ``key`` (``figsize`` in inches, ``rows`` x ``cols`` axes, ``subplots_adjust``
    margins; all of them part of the key): built on first use in this thread, afterwards the kept one
    cleared (:func:`_clear`). The caller sets every title, label and limit it needs on each use."""
    full_key = (key, tuple(figsize), rows, cols, tuple(sorted(margins.items())))
    kept = _KEPT.figures.get(full_key)
    if kept is None:
        fig = Figure(figsize=figsize)
        fig.subplots_adjust(**margins)
        kept = _KEPT.figures[full_key] = (fig, fig.subplots(rows, cols, squeeze=False))
    else:
        for ax in kept[1].flat:
            _clear(ax)
    return kept


def _colors() -> list[str]:
    return rcParams["axes.prop_cycle"].by_key()["color"]


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(fig, path, DPI)
    return path


def _emtc_arrays(study: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    ref = study.emtc.refined
    if ref is None:
        return None
    t = np.asarray(ref.t)
    tau = np.asarray(ref.tau)
    # controls act on [t_k, t_k+1): draw them as steps
    return t, np.asarray(ref.q), np.asarray(ref.v), np.vstack([tau, tau[-1:]])


def plot_case(study: Any, path: Path) -> Path:
    """2x2 figure: q, q̇, τ (ZNW solid, EMTC dashed, bounds dotted) and the ZNW work per link."""
    arm, z = study.arm, study.znw
    tr = z.trajectory
    em = _emtc_arrays(study)
    units, eunits = arm.units(), arm.effort_units()
    c = _colors()
    fig, ax = _layout(("motion",), (12, 8), 2, 2, left=0.065, right=0.985, bottom=0.065, top=0.875, wspace=0.2,
                      hspace=0.3)
    for i, name in enumerate(arm.joint_names):
        col = c[i % len(c)]
        if tr is not None:
            ax[0, 0].plot(tr.t, tr.q[:, i], color=col, label=f"{name} ZNW")
            ax[0, 1].plot(tr.t, tr.v[:, i], color=col, label=f"{name} ZNW")
            ax[1, 0].plot(tr.t, tr.tau[:, i], color=col, label=f"{name} ZNW")
        if em is not None:
            t, q, v, tau = em
            ax[0, 0].plot(t, q[:, i], color=col, ls="--", label=f"{name} EMTC")
            ax[0, 1].plot(t, v[:, i], color=col, ls="--", label=f"{name} EMTC")
            ax[1, 0].step(t, tau[:, i], where="post", color=col, ls="--", lw=1.2, label=f"{name} EMTC")
        for sgn in (1, -1):
            ax[1, 0].axhline(sgn * arm.effort_limit[i], color=col, ls=":", lw=1)
    if tr is not None and tr.work is not None:
        w = tr.work
        links = arm.link_names()
        for j in range(w.net.shape[1]):
            col = c[j % len(c)]
            ax[1, 1].plot(w.t, w.actuator[:, j], color=col, label=f"{links[j]}: actuators")
            ax[1, 1].plot(w.t, w.reaction[:, j], color=col, ls="--", label=f"{links[j]}: reactions")
            if np.max(np.abs(w.gravity[:, j])) > 1e-9:
                ax[1, 1].plot(w.t, w.gravity[:, j], color=col, ls="-.", label=f"{links[j]}: gravity")
            ax[1, 1].plot(w.t, w.net[:, j], color=col, ls=":", lw=2.2, label=f"{links[j]}: net")
    unit_q = " / ".join(sorted(set(units)))
    unit_e = " / ".join(sorted(set(eunits)))
    spec = [
        (ax[0, 0], "joint positions (solid ZNW, dashed EMTC)", f"position [{unit_q}]"),
        (ax[0, 1], "joint velocities", f"velocity [{unit_q}/s]"),
        (ax[1, 0], "controls (dotted: bounds)", f"torque/force [{unit_e}]"),
        (ax[1, 1], "ZNW: work done on each link", "work [J]"),
    ]
    for a, title, yl in spec:
        a.set_title(title, fontsize=12, y=1.0)
        a.set_xlabel("time [s]", fontsize=11)
        a.set_ylabel(yl, fontsize=11)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=9, loc="best")
    tf_e = study.emtc.tf
    fig.suptitle(f"{study.case.id}: {study.case.title}\nZNW t_f = {z.tf:.4f} s, EMTC t_f = {tf_e:.4f} s",
                 fontsize=13)
    return _save(fig, path)


def plot_switching(study: Any, path: Path, which: str = "best") -> Path | None:
    """Per joint: EMTC control τ/τ_max and the normalized switching function −S/max|S| (Pontryagin),
    as :func:`ocp.plotting.plot_switching_functions` draws them (Figs. 4.13, 4.19).

    ``which``: ``"best"`` (our optimum) or ``"seeded"`` (the thesis-seeded extremal).
    """
    if which == "seeded":
        sd = study.seeded
        chk = sd.pmp if sd is not None else None
        patterns = sd.patterns if sd is not None else []
        label = "thesis-seeded extremal"
    else:
        chk = study.emtc.pmp
        patterns = study.emtc.patterns
        label = "EMTC"
    if chk is None or chk.t.size == 0:
        return None
    arm = study.arm
    n = arm.n
    height = 3.2 * n + 0.8
    # fixed margins in inches: 1.0 in for the two-line title, 0.55 in for the x label
    fig, grid = _layout(("switching", n), (10, height), n, 1, left=0.085, right=0.985, bottom=0.55 / height,
                        top=1.0 - 1.0 / height, hspace=0.34)
    axes = grid[:, 0]
    draw_switching_functions(list(axes), chk, arm, patterns, label)
    fig.suptitle(f"{study.case.id}: {label} controls and switching functions (τ = −τ_max·sign S on saturated arcs)\n"
                 f"minimum principle {_VERDICT[chk.passed]}: max|H| = {chk.max_abs_hamiltonian:.1e}, sign violation "
                 f"{chk.sign_violation:.1e}", fontsize=12)
    return _save(fig, path)


def plot_pd(study: Any, path: Path) -> Path | None:
    """PD baseline beside ZNW and EMTC: positions and controls."""
    pd = study.pd
    if pd is None or getattr(pd, "trajectory", None) is None:
        return None
    ptr = pd.trajectory
    arm, z = study.arm, study.znw
    tr = z.trajectory
    em = _emtc_arrays(study)
    c = _colors()
    fig = Figure(figsize=(12, 4.5))
    fig.subplots_adjust(left=0.065, right=0.985, bottom=0.12, top=0.86, wspace=0.2)
    ax = fig.subplots(1, 2)
    for i, name in enumerate(arm.joint_names):
        col = c[i % len(c)]
        ax[0].plot(ptr.t, ptr.q[:, i], color=col, ls="-.", label=f"{name} PD")
        ax[1].plot(ptr.t, ptr.tau[:, i], color=col, ls="-.", label=f"{name} PD")
        if tr is not None:
            ax[0].plot(tr.t, tr.q[:, i], color=col, label=f"{name} ZNW")
        if em is not None:
            ax[0].plot(em[0], em[1][:, i], color=col, ls="--", label=f"{name} EMTC")
        for sgn in (1, -1):
            ax[1].axhline(sgn * arm.effort_limit[i], color=col, ls=":", lw=1)
    thesis_tf = (study.case.thesis.get("pd") or {}).get("tf")
    for a in ax:
        a.axvline(pd.tf, color="k", ls="--", lw=1, label=f"PD settled ({pd.tf:.3f} s)")
        if thesis_tf is not None:
            a.axvline(thesis_tf, color="0.5", ls=":", lw=1.5, label=f"thesis t_fPD ({thesis_tf:.4f} s)")
        if np.isfinite(pd.tf):
            a.set_xlim(0, 1.25 * pd.tf)
    for a, title, yl in ((ax[0], "joint positions", "position [rad]"), (ax[1], "PD controls (dotted: bounds)",
                                                                         "torque [N·m]")):
        a.set_title(title, fontsize=12, y=1.0)
        a.set_xlabel("time [s]", fontsize=11)
        a.set_ylabel(yl, fontsize=11)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=9)
    fig.suptitle(f"{study.case.id}: saturated PD (settles at {pd.tf:.4f} s) vs ZNW ({z.tf:.4f} s) and EMTC "
                 f"({study.emtc.tf:.4f} s)", fontsize=12)
    return _save(fig, path)


def plot_summary(numbers: list[dict[str, Any]], path: Path) -> Path:
    """Error % (ZNW over EMTC − 1) per case: the thesis' and ours, side by side."""
    ids = [n["id"] for n in numbers]
    th = [n["error_percent"]["thesis"] for n in numbers]
    ours = [n["error_percent"]["ours"] for n in numbers]
    x = np.arange(len(ids))
    fig = Figure(figsize=(12, 4.8))
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.27, top=0.93)
    ax = fig.subplots()
    w = 0.38
    ax.bar(x - w / 2, [np.nan if v is None else v for v in th], w, label="thesis", color="0.6")
    ax.bar(x + w / 2, [np.nan if v is None else v for v in ours], w, label="ours", color="C0")
    for xi, v in zip(x + w / 2, ours):
        if v is not None:
            ax.annotate(f"{0.0 if abs(v) < 5e-3 else v:.2f}", (xi, max(v, 0.0)), ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, ids, rotation=30, ha="right", fontsize=10)
    ax.set_ylabel("error % = 100·(t_f ZNW / t_f EMTC − 1)", fontsize=11)
    ax.set_title("How far ZNW is from the minimum time, per thesis case", fontsize=12, y=1.0)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=10)
    return _save(fig, path)
