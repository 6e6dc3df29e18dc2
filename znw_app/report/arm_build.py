"""``znw report --arm ARM --moves FILE`` / ``--sweep DIR``: the comparison report for any arm.

The same kind of report as the thesis one (:mod:`znw_app.report.build`), built on sweep tables:
``index.md``, ``index.html`` (self-contained, or figures linked with ``--no-embed``),
``results.json`` (per study: summary, pairs, every row, the named moves) and ``figures/``.
Sections: what was compared, then per study (one sweep; ``--sweep DIR`` may be a folder of sweep
folders, :mod:`znw_app.report.arm_studies`) the summary per method, the pairwise time ratios, the
maps (2-joint arms) and histograms/scatter plots, the table of moves with their t_f, solve times,
ZNW/EMTC ratio and regime, and one section per named move (its rows and a figure of the ZNW and
TOPP-RA motions, re-solved with trajectories); last, when several studies share an arm, its moves
side by side under each set of limits.

results.json (schema 2): ``{"schema", "generator", "studies": [{"name", "title", "arm", "joints",
"velocity_limits", "sweep", "summary", "pairs", "details", "rows" (up to MAX_JSON_ROWS, else null),
"rows_file" (the sweep's table, relative to the report folder)}], "comparisons", "report_time_s"}``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from znw_pin import Arm, __version__, arm_velocity_limit, solve_znw

from ..backend import use_headless_backend
from ..exceptions import ReportError
from ..sweep.store import RESULTS
from .arm_studies import Study, find_study_dirs, load_study, read_note
from .arm_study import default_pairs, jsonable_row, method_summary, move_regime, pair_summary, select_moves
from .arm_tables import comparison_table, detail_blocks, moves_table, pair_table, summary_table
from .document import Block, Heading, Image, Paragraph, to_html, to_markdown

__all__ = ["build_arm_report", "ARM_RESULTS_SCHEMA", "MAX_MOVE_ROWS", "MAX_JSON_ROWS"]

#: Layout version of the arm report's results.json.
ARM_RESULTS_SCHEMA = 2
#: Moves listed in the moves table.
MAX_MOVE_ROWS = 60
#: A study's rows are copied into results.json up to this many (beyond: None; every row is in ``rows_file``).
MAX_JSON_ROWS = 240

_METHOD_TEXT = {
    "znw": "ZNW (zero-net-work bang-bang, one switch per joint; cruises at a velocity limit when it reaches one)",
    "emtc": "EMTC (exact minimum time: direct transcription + switching-time refinement, IPOPT)",
    "toppra": "TOPP-RA (time-optimal parametrization of the straight joint-space path; torque constraint on "
              "`pin.rnea` inverse dynamics, joint velocity constraint)",
    "multi": "multi (the near-minimum-time planner)",
}


_NAMES = {"znw": "ZNW", "emtc": "EMTC", "toppra": "TOPP-RA", "multi": "multi"}


_VERIFIED = ("Verified: re-simulated to rest at the target with the torques within their bounds (ZNW: "
             "independent DOP853 re-simulation, or the compiled engine's own end state for sweeps run with "
             "`--verify engine`; EMTC: DOP853 on `pinocchio.aba` plus a Pontryagin check; TOPP-RA: the "
             "spline sampled and its torques recomputed with `pin.rnea`). TOPP-RA is optimal on the straight "
             "path only, so its t_f bounds the free-path minimum from above. Regime: **velocity-limited** when "
             "a joint reaches its velocity limit (ZNW cruises; TOPP-RA/EMTC max |q̇|/limit ≥ 0.995), else "
             "**torque-limited**.")


def _title(methods: Sequence[str]) -> str:
    names = [_NAMES.get(m, m) for m in methods]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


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
    pos_title = "positions (solid ZNW, dashed TOPP-RA)" if tp is not None else "positions (ZNW)"
    for a, t, yl in ((ax[0], pos_title, "q [rad]"),
                     (ax[1], "velocities (dotted: limits)", "q̇ [rad/s]"), (ax[2], "torques / bound", "τ / τ_max")):
        a.set_title(t, fontsize=11)
        a.set_xlabel("time [s]")
        a.set_ylabel(yl)
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"{title}: ZNW t_f {z.tf:.4f} s ({z.status})" +
                 (f", TOPP-RA t_f {_res['tf']:.4f} s" if tp is not None else ""), fontsize=12)
    from ..sweep.figures import save_png  # noqa: PLC0415

    return save_png(fig, path, dpi=80)


def _arm_sentence(st: Study) -> str:
    arm = st.arm
    vlim = ", ".join(f"{v:g}" for v in arm_velocity_limit(arm))
    return (f"Arm `{arm.name}`, moving joints {', '.join(arm.joint_names)} (the others locked); torque bounds "
            f"({', '.join(f'{e:g}' for e in arm.effort_limit)}) N·m; velocity limits ({vlim}) rad/s "
            f"{'imposed' if st.velocity_limits else 'not imposed (torque bounds only)'}; gravity "
            f"{np.linalg.norm(arm.model.gravity.linear):g} m/s².")


def _source_text(st: Study) -> str:
    src = st.manifest["source"]
    ids = {r["move_id"] for r in st.rows}
    text = f"{len(ids)} moves × {len(st.methods)} methods; moves: {src.get('kind')}"
    if src.get("path"):
        text += f" `{Path(src['path']).name}`"
    elif src.get("kind") == "grid":
        text += " q0 " + " × ".join(f"`{g}`" for g in src.get("q0") or [])
        if src.get("qf_grid"):
            text += ", qf " + " × ".join(f"`{g}`" for g in src["qf_grid"])
        else:
            text += ", qf " + ("(" + ", ".join(f"{x:g}" for x in src["qf"]) + ")" if src.get("qf") else "zeros")
    elif src.get("kind") == "random":
        text += f" {src.get('n')} (seed {src.get('seed')})"
    return text


def _study_figures(st: Study, out: Path, fig_dir: Path, pairs: list[tuple[str, str]]) -> list[tuple[str, str]]:
    from ..sweep.figures import plot_maps, plot_ratio_histograms, plot_tf_vs_distance  # noqa: PLC0415

    rows, figs = st.rows, []
    if st.arm.n == 2:
        goal = rows[0]["qf"] if len({tuple(r["qf"]) for r in rows}) == 1 and rows[0]["qf"] else None
        p = plot_maps(rows, fig_dir / "maps.png", st.arm.joint_names, goal)
        if p:
            figs.append((p.relative_to(out).as_posix(),
                         "maps over the start configuration: ZNW t_f, EMTC t_f, error %, ZNW status"))
    p = plot_ratio_histograms(rows, pairs, fig_dir / "ratio_histograms.png")
    if p:
        figs.append((p.relative_to(out).as_posix(), "histograms of the motion-time ratios"))
    p = plot_tf_vs_distance(rows, st.methods, fig_dir / "tf_vs_distance.png")
    if p:
        figs.append((p.relative_to(out).as_posix(), "t_f against the joint-space distance"))
    return figs


def _detail_ids(studies: list[Study], names: Sequence[str]) -> list[list[int]]:
    """Per study, the ids of the named moves it holds; ReportError for a name no study holds."""
    per: list[list[int]] = [[] for _ in studies]
    for n in names:
        hit = False
        for i, st in enumerate(studies):
            try:
                k = select_moves(st.rows, [n])[0]
            except KeyError:
                continue
            hit = True
            if k not in per[i]:
                per[i].append(k)
        if not hit:
            raise ReportError(f"--detail: no move {n!r} in the sweep; give a move id (0, 1, ...) or a label "
                              "of the moves file")
    return per


def _study_section(st: Study, out: Path, single: bool, ids_detail: list[int], say: Callable[[str], None],
                   t0: float) -> tuple[list[Block], dict[str, Any]]:
    lv = 2 if single else 3
    fig_dir = out / "figures" if single else out / "figures" / st.name
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out: cannot create {str(out)!r} ({exc.strerror or exc}); choose a writable folder") from exc
    rows, methods = st.rows, st.methods
    summ = method_summary(rows, methods)
    pairs = default_pairs(methods)
    psum = pair_summary(rows, pairs)
    ids = sorted({r["move_id"] for r in rows})
    figs = _study_figures(st, out, fig_dir, pairs)
    say(f"{st.name}: summary figures drawn ({time.perf_counter() - t0:.1f} s)")
    detail_figs: dict[int, str | None] = {}
    for k in ids_detail:
        r0 = next(r for r in rows if r["move_id"] == k)
        p = None
        if r0["q0"]:
            try:
                p = _detail_figure(st.arm, r0["q0"], r0["qf"], st.velocity_limits, fig_dir / f"move_{k}.png",
                                   f"move {k}", "toppra" in methods)
            except Exception as exc:  # noqa: BLE001 - a figure that cannot be drawn is noted, not fatal
                say(f"{st.name} move {k}: no figure ({type(exc).__name__}: {exc})")
        detail_figs[k] = p.relative_to(out).as_posix() if p else None
        say(f"{st.name} move {k}: figure drawn ({time.perf_counter() - t0:.1f} s)")
    blocks: list[Block] = []
    if not single:
        blocks += [Heading(st.title, 2, anchor=f"study-{st.name}"),
                   Paragraph(f"Sweep `{st.name}` ({_source_text(st)}). {_arm_sentence(st)}")]
        blocks += [Paragraph(n, "note") for n in st.notes]
    blocks += [Heading("Summary", lv), summary_table(summ)]
    if psum:
        blocks.append(pair_table(psum))
    blocks += [Image(p, alt) for p, alt in figs]
    shown = ids[:MAX_MOVE_ROWS]
    blocks += [Heading("Moves", lv), moves_table(rows, methods, shown)]
    if len(ids) > len(shown):
        blocks.append(Paragraph(f"The first {len(shown)} of {len(ids)} moves; every row is in the sweep's results.parquet."))
    if ids_detail:
        blocks.append(Heading("Selected moves", lv))
        for k in ids_detail:
            blocks += detail_blocks(k, [r for r in rows if r["move_id"] == k], detail_figs.get(k), lv + 1,
                                    f"move-{k}" if single else f"{st.name}-move-{k}",
                                    "ZNW and TOPP-RA motions" if "toppra" in methods else "ZNW motion")
    res = {"name": st.name, "title": st.title, "arm": st.spec.to_dict(), "joints": list(st.arm.joint_names),
           "velocity_limits": st.velocity_limits,
           "sweep": {k: st.manifest.get(k) for k in ("methods", "options", "source", "moves", "rows")},
           "summary": summ, "pairs": psum,
           "details": [{"move_id": k, "regime": move_regime([r for r in rows if r["move_id"] == k]),
                        "figure": detail_figs.get(k)} for k in ids_detail],
           "rows": [jsonable_row(r) for r in rows] if len(rows) <= MAX_JSON_ROWS else None,
           "rows_file": Path(os.path.relpath(st.root / RESULTS, out)).as_posix()}
    return blocks, res


def _comparisons(studies: list[Study]) -> tuple[list[Block], list[dict[str, Any]]]:
    """Side-by-side tables of the studies that share an arm and its moving joints."""
    groups: dict[tuple[str, tuple[str, ...]], list[Study]] = {}
    for st in studies:
        groups.setdefault(st.arm_key, []).append(st)
    blocks: list[Block] = []
    meta = []
    for (name, joints), sts in groups.items():
        if len(sts) < 2:
            continue
        t = comparison_table([(s.short, s.methods, s.rows) for s in sts],
                             f"`{name}`, {len(joints)} moving joints: t_f [s] of the verified answers per study")
        if t is None:
            continue
        if not blocks:
            blocks.append(Heading("The same moves under each set of limits", 2, anchor="side-by-side"))
        blocks.append(t)
        meta.append({"arm": name, "joints": list(joints), "studies": [s.name for s in sts], "moves": len(t.rows)})
    return blocks, meta


def build_arm_report(
    out: str | Path,
    sweep: str | Path,
    *,
    detail: Sequence[str] = (),
    embed: bool = True,
    notes: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Write the arm report of the finished sweep(s) in ``sweep`` into ``out``; returns the results.json content.

    Args:
        out: Output folder (created).
        sweep: A sweep folder (``znw sweep --out``) with ``results.parquet``, or a folder of such sweep
            folders, one study each (:mod:`znw_app.report.arm_studies`).
        detail: Moves to give a section each: move ids or labels of the moves file (in every study that
            holds them).
        embed: Embed the figures in index.html (False: link figures/*.png).
        notes: Extra paragraphs for the introduction (e.g. why a method ran on fewer moves).
        progress: Called with one-line progress notes.

    Raises:
        ReportError: no finished sweep there, an unknown move name, an unwritable folder.
    """
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    studies = [load_study(d) for d in find_study_dirs(sweep)]
    single = len(studies) == 1
    detail_ids = _detail_ids(studies, detail)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out: cannot create {str(out)!r} ({exc.strerror or exc}); choose a writable folder") from exc
    use_headless_backend()
    methods: list[str] = []
    for st in studies:
        methods += [m for m in st.methods if m not in methods]
    arm_names = sorted({st.arm.name for st in studies})
    title = f"{_title(methods)} on " + ", ".join(f"`{a}`" for a in arm_names)
    top_title, top_notes = (None, []) if single else read_note(Path(sweep))
    title = top_title or title
    if single:
        st = studies[0]
        intro = (f"Generated by `znw report` (znw-pin {__version__}) from the sweep `{Path(sweep).name}` "
                 f"({_source_text(st)}). {_arm_sentence(st)} ")
    else:
        listing = "; ".join(f"[{st.title}](#study-{st.name}) (`{st.name}`, {_source_text(st)})" for st in studies)
        intro = (f"Generated by `znw report` (znw-pin {__version__}) from the {len(studies)} sweeps in "
                 f"`{Path(sweep).name}`: {listing}. ")
    blocks: list[Block] = [
        Heading(title, 1),
        Paragraph(intro + "Every row of `results.json` (and of the " + ("sweep's" if single else "sweeps'")
                  + " `results.parquet`) is one move and method."),
        Paragraph("\n".join(_METHOD_TEXT.get(m, m) for m in methods), "list"),
        Paragraph(_VERIFIED),
    ]
    blocks += [Paragraph(n, "note") for n in [*top_notes, *notes]]
    if single:
        st = studies[0]
        blocks += [Paragraph(n, "note") for n in ([f"**{st.title}**"] if st.titled else []) + st.notes]
    parts = []
    for st, ids_d in zip(studies, detail_ids, strict=True):
        b, res = _study_section(st, out, single, ids_d, say, t0)
        blocks += b
        parts.append(res)
    cmp_blocks, cmp_meta = _comparisons(studies)
    blocks += cmp_blocks
    elapsed = time.perf_counter() - t0
    results = {"schema": ARM_RESULTS_SCHEMA, "generator": f"znw-pin {__version__}", "studies": parts,
               "comparisons": cmp_meta, "report_time_s": elapsed}
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    (out / "index.md").write_text(to_markdown(blocks))
    (out / "index.html").write_text(to_html(blocks, title.replace("`", ""), out, embed=embed))
    say(f"report written to {out}/ (index.md, index.html, results.json, figures/) in {elapsed:.1f} s")
    return results
