"""``znw report --arm ARM --moves FILE`` / ``--sweep DIR``: the comparison report for any arm.

The same kind of report as the thesis one (:mod:`znw_app.report.build`), built on a sweep table:
``index.md``, ``index.html`` (self-contained, or figures linked with ``--no-embed``),
``results.json`` (summary, pairs, every row, the named moves) and ``figures/``. Sections: what was
compared, the summary per method, the pairwise time ratios, the maps (2-joint arms) and
histograms/scatter plots, the table of moves with their regime, and one section per named move
(its rows and a figure of the ZNW and TOPP-RA motions, re-solved with trajectories).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from znw_pin import Arm, __version__, arm_velocity_limit, solve_znw

from ..backend import use_headless_backend
from ..exceptions import ReportError
from ..sweep.arm_spec import ArmSpec
from ..sweep.store import RESULTS, SweepStore
from .arm_study import default_pairs, jsonable_row, method_summary, move_regime, pair_summary, select_moves
from .document import Block, Heading, Image, Paragraph, Table, to_html, to_markdown

__all__ = ["build_arm_report", "ARM_RESULTS_SCHEMA", "MAX_MOVE_ROWS"]

#: Layout version of the arm report's results.json.
ARM_RESULTS_SCHEMA = 1
#: Moves listed in the moves table (and rows kept in results.json: every row up to 20x this).
MAX_MOVE_ROWS = 60

_METHOD_TEXT = {
    "znw": "ZNW (zero-net-work bang-bang, one switch per joint; cruises at a velocity limit when it reaches one)",
    "emtc": "EMTC (exact minimum time: direct transcription + switching-time refinement, IPOPT)",
    "toppra": "TOPP-RA (time-optimal parametrization of the straight joint-space path; torque constraint on "
              "`pin.rnea` inverse dynamics, joint velocity constraint)",
    "multi": "multi (the near-minimum-time planner)",
}


_NAMES = {"znw": "ZNW", "emtc": "EMTC", "toppra": "TOPP-RA", "multi": "multi"}


def _title(methods: Sequence[str]) -> str:
    names = [_NAMES.get(m, m) for m in methods]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _f(x: Any, nd: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{nd}f}"


def _vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")" if v else "—"


def _summary_table(summ: list[dict[str, Any]]) -> Table:
    rows = []
    for s in summ:
        st = ", ".join(f"{k} {v}" for k, v in s["statuses"].items())
        reg = ", ".join(f"{k} {v}" for k, v in s["regimes"].items()) or "—"
        rows.append([s["method"], str(s["moves"]), str(s["found"]), st, _f(s["tf_median"]),
                     f"{_f(s['tf_min'])} – {_f(s['tf_max'])}",
                     f"{_f(s['solve_time_median'], 3)} / {_f(s['solve_time_max'], 3)}",
                     "—" if s["terminal_error_max"] is None else f"{s['terminal_error_max']:.1e}",
                     _f(s["peak_torque_ratio_max"]), reg])
    return Table(["method", "moves", "verified", "statuses", "median t_f [s]", "t_f range [s]",
                  "solve time median / max [s]", "worst terminal error [rad]", "max peak τ/limit", "regime (verified)"],
                 rows, caption="Summary per method", align=["l", "r", "r", "l", "r", "r", "r", "r", "r", "l"])


def _pair_table(pairs: list[dict[str, Any]]) -> Table:
    rows = [[f"{p['a']} vs {p['b']}", str(p["n"]), _f(p["median"], 2), _f(p["mean"], 2),
             f"{_f(p['min'], 2)} – {_f(p['max'], 2)}"] for p in pairs]
    return Table(["100·(t_f A / t_f B − 1)", "moves (both verified)", "median %", "mean %", "range %"], rows,
                 caption="Motion times, pairwise", align=["l", "r", "r", "r", "r"])


def _moves_table(rows: list[dict[str, Any]], methods: Sequence[str], ids: Sequence[int]) -> Table:
    by = {(r["move_id"], r["method"]): r for r in rows}
    out = []
    for k in ids:
        first = next(by[(k, m)] for m in methods if (k, m) in by)
        cells = [f"{k}" + (f" ({first['label']})" if first["label"] else ""), _vec(first["q0"]), _vec(first["qf"])]
        for m in methods:
            r = by.get((k, m))
            if r is None:
                cells.append("not run")
            elif r["found"]:
                cells.append(f"{r['tf']:.4f}")
            else:
                cells.append(f"— ({r['status']})")
        cells.append(move_regime([by[(k, m)] for m in methods if (k, m) in by]))
        out.append(cells)
    return Table(["move", "q0", "qf"] + [f"{m} t_f [s]" for m in methods] + ["regime"], out,
                 caption="Moves (t_f of the verified answers; otherwise the status)",
                 align=["l", "l", "l"] + ["r"] * len(methods) + ["l"])


def _detail_figure(arm: Arm, q0: Sequence[float], qf: Sequence[float], velocity_limits: bool, path: Path,
                   title: str, with_toppra: bool) -> Path | None:
    import matplotlib.pyplot as plt  # noqa: PLC0415

    z = solve_znw(arm, q0, qf, velocity_limits=velocity_limits, trajectory=True)
    tr = z.trajectory
    tp = None
    if with_toppra:
        from ..sweep.toppra_path import solve_toppra  # noqa: PLC0415

        _res, tp = solve_toppra(arm, q0, qf, velocity_limits=velocity_limits, return_samples=True)
    if tr is None and tp is None:
        return None
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.3), constrained_layout=True)
    col = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    vmax = arm_velocity_limit(arm)
    for i, name in enumerate(arm.joint_names):
        c = col[i % len(col)]
        if tr is not None:
            ax[0].plot(tr.t, tr.q[:, i], color=c, label=f"{name} ZNW")
            ax[1].plot(tr.t, tr.v[:, i], color=c)
            ax[2].plot(tr.t, tr.tau[:, i] / arm.effort_limit[i], color=c)
        if tp is not None:
            ax[0].plot(tp[0], tp[1][:, i], color=c, ls="--", label=f"{name} TOPP-RA")
            ax[1].plot(tp[0], tp[2][:, i], color=c, ls="--")
            ax[2].plot(tp[0], tp[3][:, i] / arm.effort_limit[i], color=c, ls="--")
        if velocity_limits and np.isfinite(vmax[i]):
            for sg in (1, -1):
                ax[1].axhline(sg * vmax[i], color=c, ls=":", lw=0.8)
    for a, t, yl in ((ax[0], "positions (solid ZNW, dashed TOPP-RA)", "q [rad]"),
                     (ax[1], "velocities (dotted: limits)", "q̇ [rad/s]"), (ax[2], "torques / bound", "τ / τ_max")):
        a.set_title(t, fontsize=11)
        a.set_xlabel("time [s]")
        a.set_ylabel(yl)
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"{title}: ZNW t_f {z.tf:.4f} s ({z.status})" +
                 (f", TOPP-RA t_f {_res['tf']:.4f} s" if tp is not None else ""), fontsize=12)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _detail_blocks(k: int, rows_k: list[dict[str, Any]], fig: str | None) -> list[Block]:
    r0 = rows_k[0]
    name = f"move {k}" + (f" ({r0['label']})" if r0["label"] else "")
    out: list[Block] = [Heading(name, 3, anchor=f"move-{k}"),
                        Paragraph(f"q0 = {_vec(r0['q0'])} → qf = {_vec(r0['qf'])}; distance {_f(r0['distance'], 3)} rad; "
                                  f"**{move_regime(rows_k)}**.")]
    table = []
    for r in rows_k:
        sw = "; ".join(", ".join(f"{t:.4f}" for t in ts) or "—" for ts in r["switch_times"]) or "—"
        pats = " / ".join(p or "·" for p in r["patterns"]) or "—"
        table.append([r["method"], r["status"], _f(r["tf"]), _f(r["solve_time_s"], 3), pats, sw,
                      "—" if not math.isfinite(r["terminal_position_error"]) else f"{r['terminal_position_error']:.1e}",
                      _f(r["peak_torque_ratio"]), _f(r["peak_velocity_ratio"], 3), r["regime"] or "—",
                      r["message"][:160] or ""])
    out.append(Table(["method", "status", "t_f [s]", "solve [s]", "patterns", "switch times per joint [s]",
                      "terminal error", "peak τ/limit", "peak q̇/limit", "regime", "message"], table,
                     align=["l", "l", "r", "r", "l", "l", "r", "r", "r", "l", "l"]))
    if fig:
        out.append(Image(fig, f"{name}: ZNW and TOPP-RA motions"))
    return out


def build_arm_report(
    out: str | Path,
    sweep: str | Path,
    *,
    detail: Sequence[str] = (),
    embed: bool = True,
    notes: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Write the arm report of the finished sweep in ``sweep`` into ``out``; returns the results.json content.

    Args:
        out: Output folder (created).
        sweep: A sweep folder (``znw sweep --out``) with ``results.parquet``.
        detail: Moves to give a section each: move ids or labels of the moves file.
        embed: Embed the figures in index.html (False: link figures/*.png).
        notes: Extra paragraphs for the introduction (e.g. why a method ran on fewer moves).
        progress: Called with one-line progress notes.

    Raises:
        ReportError: no finished sweep there, an unknown move name, an unwritable folder.
    """
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    store = SweepStore(sweep)
    manifest = store.read_manifest()
    if manifest is None or not (store.root / RESULTS).exists():
        raise ReportError(f"--sweep: {sweep} holds no finished sweep (no sweep.json + results.parquet); run "
                          "`znw sweep ... --out DIR` first")
    rows = list(store.iter_rows())
    methods = list(manifest["methods"])
    spec = ArmSpec.from_dict(manifest["arm"])
    arm = spec.load()
    vel = bool(manifest["options"].get("velocity_limits", True))
    try:
        detail_ids = select_moves(rows, detail)
    except KeyError as exc:
        raise ReportError(f"--detail: no move {exc.args[0]!r} in the sweep; give a move id (0, 1, ...) or a label "
                          "of the moves file") from None
    out = Path(out)
    fig_dir = out / "figures"
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out: cannot create {str(out)!r} ({exc.strerror or exc}); choose a writable folder") from exc
    use_headless_backend()
    from ..sweep.figures import plot_maps, plot_ratio_histograms, plot_tf_vs_distance  # noqa: PLC0415

    summ = method_summary(rows, methods)
    pairs = default_pairs(methods)
    psum = pair_summary(rows, pairs)
    ids = sorted({r["move_id"] for r in rows})
    figs: list[tuple[str, str]] = []
    if arm.n == 2:
        goal = rows[0]["qf"] if len({tuple(r["qf"]) for r in rows}) == 1 and rows[0]["qf"] else None
        p = plot_maps(rows, fig_dir / "maps.png", arm.joint_names, goal)
        if p:
            figs.append((str(p.relative_to(out)), "maps over the start configuration: ZNW t_f, EMTC t_f, error %, ZNW status"))
    p = plot_ratio_histograms(rows, pairs, fig_dir / "ratio_histograms.png")
    if p:
        figs.append((str(p.relative_to(out)), "histograms of the motion-time ratios"))
    p = plot_tf_vs_distance(rows, methods, fig_dir / "tf_vs_distance.png")
    if p:
        figs.append((str(p.relative_to(out)), "t_f against the joint-space distance"))
    say(f"summary figures drawn ({time.perf_counter() - t0:.1f} s)")
    detail_figs: dict[int, str | None] = {}
    for k in detail_ids:
        r0 = next(r for r in rows if r["move_id"] == k)
        if not r0["q0"]:
            detail_figs[k] = None
            continue
        try:
            p = _detail_figure(arm, r0["q0"], r0["qf"], vel, fig_dir / f"move_{k}.png", f"move {k}",
                               "toppra" in methods)
        except Exception as exc:  # noqa: BLE001 - a figure that cannot be drawn is noted, not fatal
            say(f"move {k}: no figure ({type(exc).__name__}: {exc})")
            p = None
        detail_figs[k] = str(p.relative_to(out)) if p else None
        say(f"move {k}: figure drawn ({time.perf_counter() - t0:.1f} s)")

    src = manifest["source"]
    vlim = ", ".join(f"{v:g}" for v in arm_velocity_limit(arm))
    blocks: list[Block] = [
        Heading(f"{_title(methods)} on `{arm.name}`", 1),
        Paragraph(f"Generated by `znw report` (znw-pin {__version__}) from the sweep `{Path(sweep).name}` "
                  f"({len(ids)} moves × {len(methods)} methods; moves: {src.get('kind')}"
                  + (f" `{Path(src['path']).name}`" if src.get("path") else "") + "). "
                  f"Arm `{arm.name}`, moving joints {', '.join(arm.joint_names)} (the others locked); torque bounds "
                  f"({', '.join(f'{e:g}' for e in arm.effort_limit)}) N·m; velocity limits ({vlim}) rad/s "
                  f"{'imposed' if vel else 'not imposed (torque bounds only)'}; gravity {np.linalg.norm(arm.model.gravity.linear):g} m/s². "
                  "Every row of `results.json` (and of the sweep's `results.parquet`) is one move and method."),
        Paragraph("\n".join(_METHOD_TEXT.get(m, m) for m in methods), "list"),
        Paragraph("Verified: re-simulated to rest at the target with the torques within their bounds (ZNW: "
                  "independent DOP853 re-simulation, or the compiled engine's own end state for sweeps run with "
                  "`--verify engine`; EMTC: DOP853 on `pinocchio.aba` plus a Pontryagin check; TOPP-RA: the "
                  "spline sampled and its torques recomputed with `pin.rnea`). TOPP-RA is optimal on the straight "
                  "path only, so its t_f bounds the free-path minimum from above. Regime: **velocity-limited** when "
                  "a joint reaches its velocity limit (ZNW cruises; TOPP-RA/EMTC max |q̇|/limit ≥ 0.995), else "
                  "**torque-limited**."),
    ]
    for n in notes:
        blocks.append(Paragraph(n, "note"))
    blocks += [Heading("Summary", 2), _summary_table(summ)]
    if psum:
        blocks.append(_pair_table(psum))
    blocks += [Image(p, alt) for p, alt in figs]
    shown = ids[:MAX_MOVE_ROWS]
    blocks += [Heading("Moves", 2), _moves_table(rows, methods, shown)]
    if len(ids) > len(shown):
        blocks.append(Paragraph(f"The first {len(shown)} of {len(ids)} moves; every row is in the sweep's results.parquet."))
    if detail_ids:
        blocks.append(Heading("Selected moves", 2))
        for k in detail_ids:
            blocks += _detail_blocks(k, [r for r in rows if r["move_id"] == k], detail_figs.get(k))
    elapsed = time.perf_counter() - t0
    results = {
        "schema": ARM_RESULTS_SCHEMA,
        "generator": f"znw-pin {__version__}",
        "arm": spec.to_dict(),
        "joints": list(arm.joint_names),
        "sweep": {k: manifest.get(k) for k in ("methods", "options", "source", "moves", "rows")},
        "summary": summ,
        "pairs": psum,
        "details": [{"move_id": k, "regime": move_regime([r for r in rows if r["move_id"] == k]),
                     "figure": detail_figs.get(k)} for k in detail_ids],
        "rows": [jsonable_row(r) for r in rows] if len(rows) <= 20 * MAX_MOVE_ROWS else None,
        "report_time_s": elapsed,
    }
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    (out / "index.md").write_text(to_markdown(blocks))
    (out / "index.html").write_text(to_html(blocks, f"{_title(methods)} on {arm.name}", out, embed=embed))
    say(f"report written to {out}/ (index.md, index.html, results.json, figures/) in {elapsed:.1f} s")
    return results
