"""The closed-loop section of the thesis report: the thesis scheme (Sec. 6.3.2) under model mismatch on
the 2R arm, thesis case 1 (q0 = (0.975, 0) rad -> 0), and the Monte Carlo table of every controller.

The settings are those of :func:`znw_pin.closed_loop.figures.two_link_case1_mismatch_study` (the
offline ZNW plan on the model with torque bounds only, horizon 5·t_f + 1 s, ±``mismatch`` link mass,
centre of mass and inertia, ``noise`` rad and rad/s Gaussian sensor noise, 1 kHz zero-order hold),
with the EMTC open-loop playback (:func:`ocp.playback.emtc_playback_spec`) added as the fifth
controller. The runs are split into blocks (:meth:`ClosedLoopOptions.blocks`) that run as tasks of
the report's process pool (:func:`run_closed_loop_block`, through the Monte Carlo API's ``first_run``);
run r draws its plant, noise and disturbance from ``default_rng([seed, r])`` whichever block runs it,
so :func:`assemble_closed_loop` gives the table of one ``run_monte_carlo`` call over all the runs.
The figure is run 0 of every controller (:func:`znw_pin.closed_loop.figures.plot_runs`).

Units: positions rad, velocities rad/s, torques N·m, times s.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from znw_pin import load_arm, solve_znw
from znw_pin.closed_loop import CONTROLLER_NAMES, LoopSettings, library_controllers, run_monte_carlo
from znw_pin.closed_loop.figures import plot_runs
from znw_pin.closed_loop.monte_carlo import summarize
from znw_pin.result import json_float

from ocp.playback import emtc_playback_spec

from ..exceptions import ReportError
from ..png import write_png
from .document import Block, Heading, Image, Paragraph, Table
from .figures import DPI

__all__ = ["ClosedLoopOptions", "ClosedLoopBlock", "BlockOutput", "ClosedLoopSection", "run_closed_loop_block",
           "assemble_closed_loop", "closed_loop_blocks", "ARM", "Q0", "QF", "FIGURE", "FIGURE_CONTROLLERS", "FULL_RUNS"]

#: The arm and motion of the section: the 2R IBM 7535 arm, thesis case 1 (no gravity).
ARM = "two_link_ibm7535"
Q0 = (0.975, 0.0)
QF = (0.0, 0.0)
#: The section's figure, relative to the report folder.
FIGURE = "figures/closed_loop_two_link_case1.png"
#: Controllers drawn in the figure (all but PD alone, which the table covers).
FIGURE_CONTROLLERS = ("thesis", "replan", "open-loop-emtc", "open-loop-znw")
#: Runs of the issue's table, given by ``benchmarks/closed_loop.py``.
FULL_RUNS = 100


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Settings of the section.

    Attributes:
        runs: Monte Carlo runs (the report's default is smaller than the 100 of
            ``benchmarks/closed_loop.py``, to keep the report's cost down; the section says so).
        seed: Seed: run r uses ``default_rng([seed, r])``.
        mismatch: Link mass, centre-of-mass and inertia scale range (0.2: each in [0.8, 1.2]).
        noise: Sensor noise σ, rad (positions) and rad/s (velocities).
        block: Runs per pool task.
        controllers: The controllers, a subset of :data:`~znw_pin.closed_loop.CONTROLLER_NAMES` (the
            report uses all five; the tests use the cheap ones).
    """

    runs: int = 4
    seed: int = 0
    mismatch: float = 0.2
    noise: float = 1e-4
    block: int = 2
    controllers: tuple[str, ...] = CONTROLLER_NAMES

    def __post_init__(self) -> None:
        if int(self.runs) != self.runs or self.runs < 1:
            raise ReportError(f"--closed-loop-runs: {self.runs!r} must be a whole number >= 1")
        if int(self.block) != self.block or self.block < 1:
            raise ReportError(f"closed loop block: {self.block!r} must be a whole number >= 1")
        if not (math.isfinite(self.mismatch) and 0.0 <= self.mismatch < 1.0):
            raise ReportError(f"closed loop mismatch: {self.mismatch!r} must be in [0, 1)")
        if not (math.isfinite(self.noise) and self.noise >= 0.0):
            raise ReportError(f"closed loop noise: {self.noise!r} must be >= 0 rad")
        bad = [c for c in self.controllers if c not in CONTROLLER_NAMES]
        if bad or not self.controllers:
            raise ReportError(f"closed loop controllers: {', '.join(bad) or 'none given'}; choose from "
                              f"{', '.join(CONTROLLER_NAMES)}")

    def blocks(self) -> list["ClosedLoopBlock"]:
        """The runs 0 … runs − 1 in blocks of ``block`` runs (the last may be shorter)."""
        return [ClosedLoopBlock(self, r, min(self.block, self.runs - r)) for r in range(0, int(self.runs), int(self.block))]


@dataclass(frozen=True)
class ClosedLoopBlock:
    """Runs ``first_run`` … ``first_run + runs − 1`` of the section's Monte Carlo."""

    options: ClosedLoopOptions
    first_run: int
    runs: int


@dataclass
class BlockOutput:
    """Per controller, the per-run rows of a block (``ControllerSummary.per_run``), the Monte Carlo
    settings, the figure (block with run 0 only; path relative to the report folder) and the block's
    wall time, s."""

    rows: dict[str, list[dict[str, Any]]]
    settings: dict[str, Any]
    figure: str | None = None
    wall_s: float = 0.0
    cpu_s: float = 0.0


@dataclass
class ClosedLoopSection:
    """The assembled section: the summaries (``ControllerSummary``), settings, figure and cost."""

    options: ClosedLoopOptions
    controllers: list[Any]
    settings: dict[str, Any]
    figure: str | None
    block_wall_s: list[float] = field(default_factory=list)
    block_cpu_s: list[float] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The ``closed_loop`` block of ``results.json`` (the ``znw simulate --json`` contract:
        ``controllers`` and ``settings``)."""
        return {"case": "two_link_case1", "arm": ARM, "q0": list(Q0), "qf": list(QF), "runs": int(self.options.runs),
                "full_table": f"python benchmarks/closed_loop.py --arms 2r (the {FULL_RUNS}-run table)",
                "controllers": [c.to_dict() for c in self.controllers], "settings": _jsonable(self.settings),
                "figure": self.figure}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float):
        return json_float(x)
    if x is None or isinstance(x, (bool, int, str)):
        return x
    return str(x)


def _specs(arm: Any, names: tuple[str, ...]) -> list[Any]:
    """The controllers ``names`` in table order (EMTC solved on the model only if it is one of them)."""
    by_name = dict(library_controllers())
    if "open-loop-emtc" in names:
        by_name["open-loop-emtc"] = emtc_playback_spec(arm, list(Q0), list(QF))
    return [by_name[k] for k in CONTROLLER_NAMES if k in names]


def run_closed_loop_block(block: ClosedLoopBlock, out: Path | None) -> BlockOutput:
    """One block of runs (a pool task): the plan, the EMTC playback and the runs; with run 0 and
    ``out``, the figure ``out/FIGURE``."""
    t0, c0 = time.perf_counter(), time.process_time()
    o = block.options
    arm = load_arm(ARM)
    plan = solve_znw(arm, list(Q0), list(QF), velocity_limits=False)
    settings = LoopSettings(t_end=5.0 * plan.tf + 1.0, position_noise=o.noise, velocity_noise=o.noise)
    first = block.first_run == 0
    res = run_monte_carlo(arm, list(Q0), list(QF), _specs(arm, o.controllers), settings=settings, runs=block.runs, seed=o.seed,
                          mismatch=o.mismatch, keep_runs=first and out is not None, plan=plan,
                          first_run=block.first_run)
    figure = None
    if first and out is not None:
        # PD alone is left out of the figure: after the takeover it would hide the thesis scheme's curves
        fig = plot_runs(arm, plan, {k: v[0] for k, v in res.runs.items() if k in FIGURE_CONTROLLERS})
        fig.suptitle(f"2R arm, thesis case 1, run 0: ±{100 * o.mismatch:g} % link mismatch, {o.noise:g} rad noise\n"
                     "plant (colours) vs nominal ZNW (black dashed); dotted red: the thesis scheme's PD takes over",
                     fontsize=11)
        path = out / FIGURE
        path.parent.mkdir(parents=True, exist_ok=True)
        write_png(fig, path, DPI)
        figure = FIGURE
    rows = {c.name: c.per_run for c in res.controllers}
    return BlockOutput(rows, res.settings, figure, time.perf_counter() - t0, time.process_time() - c0)


def assemble_closed_loop(options: ClosedLoopOptions, blocks: list[BlockOutput]) -> ClosedLoopSection:
    """The section from its blocks (in run order): one summary per controller over all the runs."""
    per: dict[str, list[dict[str, Any]]] = {name: [] for name in blocks[0].rows}
    for b in blocks:
        for name, rows in b.rows.items():
            per[name].extend(rows)
    summaries = summarize(per, reference=True)
    settings = dict(blocks[0].settings)
    settings["runs"] = int(options.runs)
    settings.pop("workers", None)
    figure = next((b.figure for b in blocks if b.figure is not None), None)
    return ClosedLoopSection(options, summaries, settings, figure, [b.wall_s for b in blocks], [b.cpu_s for b in blocks])


def _runs(k: int) -> str:
    return f"{k} run{'s' if k != 1 else ''}"


def _g(x: float | None, fmt: str) -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, fmt)


def _findings(sec: ClosedLoopSection) -> list[str]:
    """Sentences read off the table (each names the controller and the figures it rests on)."""
    by = {c.name: c for c in sec.controllers}
    out = []
    th = by.get("thesis")
    if th is not None:
        takeovers = [r["takeover_time"] for r in th.per_run if math.isfinite(r.get("takeover_time", math.nan))]
        if takeovers:
            takeovers.sort()
            med = takeovers[len(takeovers) // 2] if len(takeovers) % 2 else 0.5 * sum(takeovers[len(takeovers) // 2 - 1:
                                                                                             len(takeovers) // 2 + 1])
            out.append(f"thesis: the PD took over in {len(takeovers)} of {th.runs} runs (median at {med:.3f} s, "
                       f"offline t_f {_g(sec.settings.get('nominal_tf'), '.4f')} s); it landed in "
                       f"{100 * th.landed_fraction:.0f} % of the runs, at a median motion time of "
                       f"{_g(th.motion_time_median, '.3f')} s.")
        else:
            out.append(f"thesis: the PD never took over; landed in {100 * th.landed_fraction:.0f} % of the runs.")
    rp = by.get("replan")
    if rp is not None:
        out.append(f"replan: landed in {100 * rp.landed_fraction:.0f} % of the runs, final error at most "
                   f"{_g(rp.final_error_max, '.1e')} rad, median motion time {_g(rp.motion_time_ratio_median, '.4f')} × "
                   f"the ZNW t_f of the true plant.")
    for name in ("open-loop-emtc", "open-loop-znw"):
        c = by.get(name)
        if c is not None:
            out.append(f"{name}: landed in {100 * c.landed_fraction:.0f} % of the runs; it misses the target by up to "
                       f"{_g(c.final_error_max, '.3f')} rad at the end of its horizon ({_g(c.error_at_tf_max, '.3f')} rad "
                       "at the nominal t_f).")
    return out


def closed_loop_blocks(sec: ClosedLoopSection) -> list[Block]:
    """The report blocks of the section: settings, table, figure."""
    o = sec.options
    st = sec.settings
    crit = (st.get("criterion") or {}).get("text", "")
    rows = []
    for c in sec.controllers:
        rows.append([c.name, str(c.runs), f"{100 * c.landed_fraction:.0f} %", _g(c.final_error_max, ".2e"),
                     _g(c.settling_time_median, ".3f"), _g(c.motion_time_median, ".3f"),
                     _g(c.motion_time_ratio_median, ".4f"), _g(c.peak_torque_ratio_max, ".3f"),
                     f"{100 * c.pd_takeover_fraction:.0f} %"])
    table = Table(["controller", "runs", "landed", "final error max [rad]", "settling time median [s]",
                   "motion time median [s]", "motion time / true-plant ZNW t_f (median)", "peak |τ|/limit max",
                   "PD took over"], rows,
                  caption=f"Monte Carlo, {_runs(o.runs)} (seed {o.seed}): ±{100 * o.mismatch:g} % link mismatch, "
                          f"{o.noise:g} rad noise", align=["l", "r", "r", "r", "r", "r", "r", "r", "r"])
    gains = st.get("gains") or {}
    blocks: list[Block] = [
        Heading("Closed loop: the thesis scheme under model mismatch (2R, case 1)", 2, anchor="closed-loop"),
        Paragraph(
            f"The online stage of Sec. 6.3.2 (Fig. 6.5) simulated on a plant that differs from the controller's model: "
            f"the 2R arm `{ARM}`, q0 = ({Q0[0]:g}, {Q0[1]:g}) rad → qf = (0, 0), offline ZNW t_f "
            f"{_g(st.get('nominal_tf'), '.4f')} s on the model. Each run draws a plant with every link's mass, centre "
            f"of mass and inertia scaled in [{1 - o.mismatch:g}, {1 + o.mismatch:g}], Gaussian sensor noise σ = "
            f"{st.get('position_noise', o.noise):g} rad and {st.get('velocity_noise', o.noise):g} rad/s, no "
            f"disturbance, delay {st.get('delay_samples', 0)} samples; the loop runs at {_g(st.get('rate_hz'), 'g')} Hz "
            f"(zero-order-hold torque, {st.get('substeps')} RK4 steps per sample on `pinocchio.aba`), horizon "
            f"{_g(st.get('t_end'), '.3f')} s (open-loop playback: 2·t_f + 0.5 s). Run r uses "
            f"`numpy.random.default_rng([{o.seed}, r])`; every controller meets the same plant and noise. "
            f"This report runs {_runs(o.runs)}; `python benchmarks/closed_loop.py --arms 2r` gives the "
            f"{FULL_RUNS}-run table of issue 11 (same settings and seed)."),
        Paragraph("\n".join([
            f"thesis: the offline switching positions applied to the measured state, with the PD/PID takeover: {st.get('thesis_switch_rule', '')}.",
            f"replan: {st.get('replan_rule', '')}.",
            f"pd: the saturated PD alone with the thesis gains (K_P = {gains.get('kp')}, K_D = {gains.get('kd')}).",
            "open-loop-emtc, open-loop-znw: playback of the EMTC and ZNW torques computed on the model "
            "(sample means over each period), then the holding torque.",
            f"Landing and settling: {crit}.",
            f"Motion time / true-plant ZNW t_f: {st.get('reference') or 'not computed'}.",
        ]), "list"),
        table,
    ]
    findings = _findings(sec)
    if findings:
        blocks.append(Paragraph("\n".join(findings), "list"))
    if sec.figure is not None:
        blocks.append(Image(sec.figure, "closed loop, 2R case 1 under mismatch: q, q̇, τ of the plant and the "
                                        "nominal ZNW motion; dotted red: the PD takes over"))
    blocks.append(Paragraph(f"Cost of this section: {sum(sec.block_wall_s):.1f} s of worker time "
                            f"({sum(sec.block_cpu_s):.1f} s CPU) in {len(sec.block_wall_s)} "
                            f"block{'s' if len(sec.block_wall_s) != 1 else ''} of at most {_runs(o.block)}, run beside the cases in the "
                            "report's process pool (`znw report --no-closed-loop` leaves the section out).", "p"))
    return blocks
