"""Figures of ZNW motions (matplotlib; the library never selects a backend, the application does)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from .arm import Arm
from .result import ZnwResult

__all__ = ["plot_znw"]


def plot_znw(r: ZnwResult, arm: Arm, path: str | Path, title: str | None = None) -> Path:
    """Write a 2x2 figure: positions, velocities, torques with bounds, work per link. Returns the path."""
    tr = r.trajectory
    if tr is None:
        raise ValueError("plot_znw: the result has no trajectory (solve with trajectory=True)")
    units, eunits = arm.units(), arm.effort_units()
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, name in enumerate(r.joint_names):
        c = colors[i % len(colors)]
        ax[0, 0].plot(tr.t, tr.q[:, i], color=c, label=f"{name} [{units[i]}]")
        ax[0, 1].plot(tr.t, tr.v[:, i], color=c, label=f"{name} [{units[i]}/s]")
        ax[1, 0].plot(tr.t, tr.tau[:, i], color=c, label=f"{name} [{eunits[i]}]")
        ax[1, 0].axhline(arm.effort_limit[i], color=c, ls=":", lw=1)
        ax[1, 0].axhline(-arm.effort_limit[i], color=c, ls=":", lw=1)
        if np.isfinite(r.switch_time[i]):
            for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
                a.axvline(r.switch_time[i], color=c, ls="--", lw=0.8)
    if tr.work is not None:
        links = arm.link_names()
        for j in range(tr.work.net.shape[1]):
            c = colors[j % len(colors)]
            ax[1, 1].plot(tr.t, tr.work.actuator[:, j], color=c, ls="-", label=f"{links[j]}: actuator")
            ax[1, 1].plot(tr.t, tr.work.reaction[:, j], color=c, ls="--", label=f"{links[j]}: reaction")
            if np.max(np.abs(tr.work.gravity[:, j])) > 1e-9:
                ax[1, 1].plot(tr.t, tr.work.gravity[:, j], color=c, ls="-.", label=f"{links[j]}: gravity")
            ax[1, 1].plot(tr.t, tr.work.net[:, j], color=c, ls=":", lw=2, label=f"{links[j]}: net")
    titles = ["joint positions", "joint velocities", "joint torques/forces (dotted: bounds, dashed: switches)", "work done on each link [J]"]
    ylabels = ["position [rad or m]", "velocity [rad/s or m/s]", "torque [N·m] / force [N]", "work [J]"]
    for a, t, yl in zip(ax.flat, titles, ylabels):
        a.set_title(t)
        a.set_xlabel("time [s]")
        a.set_ylabel(yl)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title or f"ZNW on {r.arm}: t_f = {r.tf:.4f} s ({r.status})")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
