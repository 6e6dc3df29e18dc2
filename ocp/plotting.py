"""Figures of exact minimum-time solutions (matplotlib; the backend is the application's choice).

:func:`plot_switching_functions` draws, per joint, the control τ/τ_max and the normalized switching
function −S/max|S| of a :class:`ocp.pontryagin.PontryaginCheck` (the thesis' Figs. 4.13, 4.19);
:func:`plot_emtc` adds the motion: positions, velocities and controls with the bounds.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from znw_pin import Arm

from .emtc import EmtcResult
from .pontryagin import PontryaginCheck

__all__ = ["draw_switching_functions", "plot_switching_functions", "plot_emtc"]

_DPI = 100
_VERDICT = {True: "satisfied", False: "VIOLATED", None: "not applicable"}


def draw_switching_functions(axes: Sequence[plt.Axes], chk: PontryaginCheck, arm: Arm, patterns: Sequence[str],
                             label: str) -> None:
    """On one axes per joint: τ/τ_max of the checked control and −S/max|S| (S = M⁻¹λ_v, the
    switching function of the Pontryagin check), with the joint's pattern as title."""
    for i, a in enumerate(axes):
        s = chk.switching_functions[:, i]
        scale = float(np.max(np.abs(s))) or 1.0
        a.plot(chk.t, chk.tau[:, i] / arm.effort_limit[i], color="C0", lw=2, label=f"τ / τ_max ({label})")
        a.plot(chk.t, -s / scale, color="C3", ls="--", label="−S / max|S|  (S = M⁻¹λ_v)")
        a.axhline(0, color="k", lw=0.6)
        a.set_ylim(-1.15, 1.15)
        a.set_ylabel(f"{arm.joint_names[i]} (normalized)", fontsize=11)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=9, loc="best", framealpha=0.9)
        a.set_title(f"{arm.joint_names[i]}: pattern {patterns[i] if i < len(patterns) else '?'}", fontsize=11,
                    y=1.0)  # fixed: the automatic placement measures every tick label, and y spans only ±1.15
    axes[-1].set_xlabel("time [s]", fontsize=11)


def plot_switching_functions(chk: PontryaginCheck, arm: Arm, patterns: Sequence[str], path: str | Path,
                             title: str, label: str = "EMTC") -> Path | None:
    """Per joint: τ/τ_max and −S/max|S|. Returns the path, or None if the check holds no samples."""
    if chk.t.size == 0:
        return None
    n = arm.n
    fig, axes = plt.subplots(n, 1, figsize=(10, 3.2 * n + 0.8), constrained_layout=True, squeeze=False)
    draw_switching_functions(list(axes[:, 0]), chk, arm, patterns, label)
    fig.suptitle(f"{title}: {label} controls and switching functions (τ = −τ_max·sign S on saturated arcs)\n"
                 f"minimum principle {_VERDICT[chk.passed]}: max|H| = {chk.max_abs_hamiltonian:.1e}, sign violation "
                 f"{chk.sign_violation:.1e}", fontsize=12)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def plot_emtc(r: EmtcResult, arm: Arm, path: str | Path, title: str | None = None) -> Path:
    """q, q̇ and τ (bounds dotted) of a refined EMTC solution, and its switching functions."""
    ref = r.refined
    if ref is None:
        raise ValueError("plot_emtc: the result has no refined solution (status "
                         f"{r.status!r}); nothing exact to draw")
    n = arm.n
    units, eunits = arm.units(), arm.effort_units()
    c = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rows = 1 + (n if r.pmp is not None and r.pmp.t.size else 0)
    fig = plt.figure(figsize=(13, 3.6 + 2.4 * (rows - 1)), constrained_layout=True)
    grid = fig.add_gridspec(rows, 3)
    ax_q, ax_v, ax_u = (fig.add_subplot(grid[0, k]) for k in range(3))
    tau = np.vstack([ref.tau, ref.tau[-1:]])
    for i, name in enumerate(arm.joint_names):
        col = c[i % len(c)]
        ax_q.plot(ref.t, ref.q[:, i], color=col, label=f"{name} [{units[i]}]")
        ax_v.plot(ref.t, ref.v[:, i], color=col, label=f"{name} [{units[i]}/s]")
        ax_u.step(ref.t, tau[:, i], where="post", color=col, label=f"{name} [{eunits[i]}]")
        for sgn in (1, -1):
            ax_u.axhline(sgn * arm.effort_limit[i], color=col, ls=":", lw=1)
    for a, t in ((ax_q, "joint positions"), (ax_v, "joint velocities"), (ax_u, "controls (dotted: bounds)")):
        a.set_title(t, fontsize=12)
        a.set_xlabel("time [s]", fontsize=11)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    if rows > 1 and r.pmp is not None:
        draw_switching_functions([fig.add_subplot(grid[1 + i, :]) for i in range(n)], r.pmp, arm, r.patterns, "EMTC")
    verdict = _VERDICT[r.pmp_ok]
    fig.suptitle(title or f"EMTC on {arm.name}: t_f = {r.tf:.6f} s ({r.status}); minimum principle {verdict}",
                 fontsize=13)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path
