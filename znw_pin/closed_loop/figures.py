"""Figures and table data of closed-loop runs (matplotlib ``Figure`` objects; no backend selected).

* :func:`plot_runs`: q, q̇ and τ (applied) per joint of one run per controller, the nominal ZNW motion
  dashed, a dotted vertical line where the PD/PID took over.
* :func:`two_link_case1_mismatch_study`: the report section's figure and table for the 2R arm, thesis
  case 1 (q0 = [0.975, 0]), under ±20 % link mismatch and 1e-4 rad noise.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..arm import Arm
from ..result import ZnwResult
from .loop import LoopRun

__all__ = ["plot_runs", "two_link_case1_mismatch_study"]


def plot_runs(arm: Arm, plan: ZnwResult, runs: Mapping[str, LoopRun], path: str | None = None):
    """Figure of q, q̇, τ per joint (rows) for each run (colours) and the nominal motion (black dashed)."""
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib only when drawing

    n = arm.n
    fig = Figure(figsize=(4.2 * n, 8.0), constrained_layout=True)
    axes = fig.subplots(3, n, squeeze=False, sharex=True)
    tr = plan.trajectory
    labels = ("q", "q̇", "τ")
    for j in range(n):
        u = arm.units()[j]
        for row, (lab, unit) in enumerate(zip(labels, (u, u + "/s", "N·m" if u == "rad" else "N"), strict=True)):
            ax = axes[row][j]
            if tr is not None:
                y = (tr.q, tr.v, tr.tau)[row][:, j]
                ax.plot(tr.t, y, "k--", lw=1.0, label="nominal ZNW")
            for name, run in runs.items():
                if row < 2:
                    ax.plot(run.t, (run.q, run.v)[row][:, j], lw=1.0, label=name)
                else:
                    ax.step(run.t[:-1], run.tau_applied[:, j], where="post", lw=0.8, label=name)
                if np.isfinite(run.takeover_time):
                    ax.axvline(run.takeover_time, ls=":", lw=0.8, color="r")
            ax.set_ylabel(f"{lab}_{j + 1} [{unit}]")
            if row == 2:
                ax.set_xlabel("t [s]")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{arm.name}: closed loop vs nominal ZNW (dotted red: PD/PID takes over)")
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def two_link_case1_mismatch_study(runs: int = 20, seed: int = 0, mismatch: float = 0.2, noise: float = 1e-4,
                                  path: str | None = None) -> tuple[Any, list[dict[str, Any]]]:
    """Figure (run 0 of every controller) and table rows (:meth:`ControllerSummary.to_dict`) of the 2R arm,
    thesis case 1, under ±``mismatch`` link parameters and ``noise`` rad (and rad/s) sensor noise.

    Controllers: thesis, replan, pd, open-loop-znw (the EMTC playback needs :mod:`ocp`:
    add :func:`ocp.playback.emtc_playback_spec` through :func:`run_monte_carlo` for it).

    Cost: the runs go over a fork process pool of min(2, CPUs) workers (the numbers do not depend on
    it), and each run ends once landed and at rest for the criterion's hold (0.2 s;
    :attr:`LoopSettings.stop_when_settled`); about 2 s of CPU per run (the thesis scheme and PD alone
    simulate ~4.4 s each).
    """
    from ..arm import load_arm  # noqa: PLC0415
    from .loop import LoopSettings  # noqa: PLC0415
    from .monte_carlo import library_controllers, run_monte_carlo  # noqa: PLC0415

    arm = load_arm("two_link_ibm7535")
    lib = library_controllers()
    specs = [lib[k] for k in ("thesis", "replan", "pd", "open-loop-znw")]
    from ..solver import solve_znw  # noqa: PLC0415

    plan = solve_znw(arm, [0.975, 0.0], [0.0, 0.0], velocity_limits=False)
    st = LoopSettings(t_end=5.0 * plan.tf + 1.0, position_noise=noise, velocity_noise=noise)
    res = run_monte_carlo(arm, [0.975, 0.0], [0.0, 0.0], specs, settings=st, runs=runs, seed=seed, mismatch=mismatch,
                          keep_runs=True, plan=plan, workers=max(1, min(2, os.cpu_count() or 1)))
    fig = plot_runs(arm, plan, {k: v[0] for k, v in res.runs.items()}, path=path)
    return fig, [c.to_dict() for c in res.controllers]
