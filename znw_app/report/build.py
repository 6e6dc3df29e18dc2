"""``znw report``: the thesis comparison, case by case, as index.md, index.html and results.json.

:func:`build_report` studies every selected case (:func:`znw_app.report.study.study_case`) and draws
its figures, one task per case over a process pool (``workers``, default one per CPU; the cases are
independent, and the results are assembled in case order, so the report does not depend on the
pool). The mesh study's direct solves of a case are tasks of their own, submitted when the case's
task returns its refined optimum: they fill the pool's tail (the longest, a 2R solve on N = 400, takes
about 0.4 s), so the two workers finish together. It then writes ``index.md`` (figures linked), ``index.html`` (figures embedded, or linked with
``embed=False``) and ``results.json`` (every number, plus the wall time of every stage under
``timings``) into the output folder. With ``closed_loop`` (the default) it adds the closed-loop
section (:mod:`znw_app.report.closed_loop`: the thesis scheme under model mismatch on 2R case 1 and
its Monte Carlo table), whose run blocks are tasks of the same pool. Progress goes to the
``progress`` callback (the CLI prints it to stderr), one line per finished task with the elapsed time.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from znw_pin import __version__
from znw_pin.cases import ThesisCase, load_cases

from ocp.emtc import DEFAULT_STARTS

from ..backend import use_headless_backend
from ..exceptions import ReportError
from .document import Block, Heading, Image, Paragraph, Table, to_html, to_markdown
from .figures import plot_case, plot_pd, plot_summary, plot_switching
from .closed_loop import ClosedLoopOptions, assemble_closed_loop, closed_loop_blocks, run_closed_loop_block
from .study import EMTC_ABS_TOL_S, CaseStudy, MeshJob, StudyOptions, joint_values, mesh_numbers, run_mesh_job, study_case
from .timing import StageClock

__all__ = ["build_report", "select_cases", "default_workers", "RESULTS_SCHEMA", "CaseOutput"]

#: Version of the layout of results.json (2: every solver result in the common shape, schema_version 2).
RESULTS_SCHEMA = 2


def default_workers() -> int:
    """One worker process per CPU this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class CaseOutput:
    """What a case task returns: the case's ``results.json`` entry, its figures (paths relative to the
    report folder) and the wall and CPU time of each stage (:data:`STAGES`)."""

    numbers: dict[str, Any]
    figures: list[str] = field(default_factory=list)
    clock: StageClock = field(default_factory=StageClock)
    #: Mesh-study solves left to the caller (``run_case(..., defer_mesh=True)``).
    mesh_jobs: list[MeshJob] = field(default_factory=list)

    @property
    def wall_s(self) -> float:
        """Wall time of the task, s."""
        return sum(self.clock.wall.values())


@dataclass
class MeshOutput:
    """What a mesh task returns: direct t_f per mesh [s] and the task's ``mesh`` stage time."""

    case_id: str
    direct_tf: dict[int, float]
    clock: StageClock

    @property
    def wall_s(self) -> float:
        """Wall time of the task, s."""
        return sum(self.clock.wall.values())


def _case_figures(s: CaseStudy, out: Path) -> list[str]:
    fig_dir = out / "figures"
    cid = s.case.id
    paths = [plot_case(s, fig_dir / f"{cid}_motion.png"), plot_switching(s, fig_dir / f"{cid}_switching.png"),
             plot_pd(s, fig_dir / f"{cid}_pd.png")]
    if s.seeded is not None and s.seeded.pmp is not None and s.seeded.pmp.passed is False:
        # the evidence that the printed structure is not an extremal
        paths.append(plot_switching(s, fig_dir / f"{cid}_seeded_switching.png", which="seeded"))
    return [str(p.relative_to(out)) for p in paths if p is not None]


def run_case(case: ThesisCase, options: StudyOptions, out: Path, figures: bool, defer_mesh: bool = False) -> CaseOutput:
    """One case task: study it and draw its figures into ``out/figures`` (runs in a worker process);
    ``defer_mesh``: return the mesh study's solves as jobs (:func:`run_mesh`) instead of running them."""
    s = study_case(case, options, defer_mesh=defer_mesh)
    clock = StageClock()
    figs = _case_figures(s, out) if figures else []
    clock.lap("figures")
    s.clock.merge(clock)
    return CaseOutput(s.numbers, figs, s.clock, s.mesh_jobs)


def run_mesh(job: MeshJob) -> MeshOutput:
    """One mesh task: the direct solves of ``job`` (runs in a worker process)."""
    clock = StageClock()
    direct = run_mesh_job(job)
    clock.lap("mesh")
    return MeshOutput(job.case.id, direct, clock)


def _pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes forked from this one (the modules are already imported: no start-up cost);
    spawned where fork is not available."""
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                               initializer=use_headless_backend)


def select_cases(ids: Sequence[str] | None) -> list[ThesisCase]:
    """The cases with these ids (all when None/empty); unknown ids raise ReportError listing the known ones."""
    cases = load_cases()
    if not ids:
        return cases
    known = {c.id: c for c in cases}
    bad = [i for i in ids if i not in known]
    if bad:
        raise ReportError(f"--cases: unknown case id(s) {', '.join(bad)}; known: {', '.join(known)}")
    return [known[i] for i in ids]


def _f(x: Any, nd: int = 6) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if abs(x) < 0.5 * 10.0 ** (-nd):
        x = 0.0  # no "-0.00"
    return f"{x:.{nd}f}"


def _pct(x: Any) -> str:
    if x is None:
        return "—"
    return "0.000 %" if abs(100 * x) < 5e-4 else f"{100 * x:+.3f} %"


def _summary(numbers: list[dict[str, Any]]) -> Table:
    rows = []
    for n in numbers:
        z, e = n["znw"], n["emtc"]
        sd = e["seeded"]
        v = n["verification"]
        ver = (f"{'pass' if v['passed'] else 'FAIL'} (re-sim {v['znw_resim_error']:.0e} / {v['emtc_resim_error']:.0e}, "
               f"PMP {'ok' if v['pmp_ok'] else v['pmp_ok']})" if v["znw_resim_error"] is not None and
               v["emtc_resim_error"] is not None else "FAIL")
        rows.append([
            f"[{n['id']}](#{n['id']})",
            f"{_f(z['thesis'].get('tf'), 4)} / {_f(z['ours']['tf'], 4)}",
            f"{_f(e['thesis'].get('tf'), 4)} / {_f(e['best']['tf'], 4)}",
            _f(sd["tf"], 4) if sd else "—",
            f"{_f(n['error_percent']['thesis'], 2)} / {_f(n['error_percent']['ours'], 2)}",
            f"{z['ours']['solve_time_s']:.2f}",
            f"{e['best']['solve_time_s']:.2f}",
            ver,
        ])
    return Table(
        header=["case", "ZNW t_f [s] thesis / ours", "EMTC t_f [s] thesis / our best", "thesis-seeded extremal t_f [s]",
                "error % thesis / ours", "ZNW solve [s]", "OCP solve [s] (warm-started from that ZNW)", "verification (ZNW / EMTC re-sim, Pontryagin)"],
        rows=rows, align=["l", "r", "r", "r", "r", "r", "r", "l"])


def _rows_table(n: dict[str, Any]) -> Table:
    rows = []
    for r in n["rows"]:
        ok = {True: "yes", False: "**no**", None: "—"}[r["within_tol"]]
        rows.append([r["method"], r["quantity"], r["joint"] or "—", _f(r["thesis"], 4), _f(r["ours"], 6),
                     "—" if r["abs_diff"] is None else f"{r['abs_diff']:+.2e}", _pct(r["rel_diff"]),
                     f"{r['tol_abs']:g} {r['unit']}", ok])
    return Table(["method", "quantity", "joint", "thesis", "ours", "ours − thesis", "relative", "tolerance", "within"],
                 rows, caption="Every printed number beside ours", align=["l", "l", "l", "r", "r", "r", "r", "r", "l"])


def _znw_table(n: dict[str, Any]) -> Table:
    z = n["znw"]["ours"]
    th = n["znw"]["thesis"]
    rows = []
    for i, j in enumerate(z["joints"]):
        def pair(key: str, ours: float | None) -> str:
            t = th.get(key, [None] * len(z["joints"]))
            t = t[i] if isinstance(t, list) and i < len(t) else None
            return f"{_f(t, 4)} / {_f(ours, 6)}"
        sw_q = (j["switch_positions"] or [None])[0]
        sw_t = (j["switch_times"] or [None])[0]
        rows.append([f"{j['name']} [{n['units'][i]}]", _f(j["q0"], 4), pair("switch_position", sw_q),
                     pair("switch_time", sw_t), pair("arrival_time", j["arrival_time"]), j["arrival"] or "—"])
    rows.append(["t_f", "", "", "", f"{_f(th.get('tf'), 4)} / {_f(z['tf'], 6)}", ""])
    return Table(["joint", "q0", "switch position thesis / ours", "switch time [s] thesis / ours",
                  "arrival time [s] thesis / ours", "how it arrives"], rows,
                 caption="ZNW (thesis layout)", align=["l", "r", "r", "r", "r", "l"])


def _emtc_table(n: dict[str, Any]) -> Table:
    e = n["emtc"]
    sd = e["seeded"] or {}
    th = e["thesis"]
    rows = []
    for i, name in enumerate(n["joints"]):
        ths = th.get("switch_times", [])
        ths = ths[i] if i < len(ths) else []
        sds = joint_values(sd, "switch_times")
        sds = sds[i] if i < len(sds) else []
        bst = joint_values(e["best"], "switch_times")[i]
        spat = joint_values(sd, "pattern") or [""] * len(n["joints"])
        rows.append([name, ", ".join(_f(t, 4) for t in ths) or "—",
                     (", ".join(_f(t, 6) for t in sds) or "—") + (f" ({spat[i]})" if i < len(spat) and spat[i] else ""),
                     (", ".join(_f(t, 6) for t in bst) or "—") + f" ({joint_values(e['best'], 'pattern')[i]})"])
    sd_pmp = sd["seeded"]["pmp_ok"] if sd else None
    rows.append(["t_f [s]", _f(th.get("tf"), 4), _f(sd.get("tf"), 6), _f(e["best"]["tf"], 6)])
    rows.append(["minimum principle", "—", {True: "satisfied", False: "violated", None: "—"}[sd_pmp],
                 {True: "satisfied", False: "violated", None: "n/a"}[e["best"]["emtc"]["pmp_ok"]]])
    return Table(["joint", "thesis switch times [s]", "thesis-seeded extremal [s] (pattern)", "our best [s] (pattern)"],
                 rows, caption="EMTC (thesis layout; pattern: + / − saturated arcs, s unsaturated)",
                 align=["l", "r", "r", "r"])


def _evidence(n: dict[str, Any]) -> list[str]:
    z, e = n["znw"], n["emtc"]
    lines = []
    if z["band_entry_time_1e4"] is not None:
        lines.append(f"ZNW 1e-4 band entry: our exact ZNW motion is within 1e-4 rad/m of the target for good from "
                     f"{z['band_entry_time_1e4']:.5f} s (exact t_f {_f(z['ours']['tf'])} s).")
    rp = z["printed_switch_resimulated"]
    if rp is not None:
        parts = [f"{j} {a or 'never arrives'} ({_f(d, 4) if d is not None else '—'} from target)"
                 for j, a, d in zip(n["joints"], rp["arrival"], rp["final_position_error"], strict=True)]
        lines.append("Printed ZNW switch positions re-simulated: " + "; ".join(parts) + ".")
    pm = (e["best"]["emtc"].get("pmp") or {})
    if pm:
        lines.append(f"Pontryagin check of our best: {pm['message']}.")
    sd = e["seeded"]
    if sd is not None:
        sdx = sd["seeded"]
        pte = sdx["printed_terminal_error"]
        if pte.get("position") is not None:
            lines.append(f"Printed EMTC control re-simulated ({'/'.join(joint_values(sd, 'printed_pattern'))}, printed "
                         f"switch times, t_f {_f(sdx['printed_tf'], 4)} s): ends {pte['position']:.2e} from the target and "
                         f"{pte['velocity']:.2e} from rest.")
        lines.append(f"Thesis-seeded extremal: {sd['message']}" + (f"; Pontryagin: {sdx['pmp']['message']}" if sdx.get("pmp") else "")
                     + ".")
    if e["mesh"]:
        m = e["mesh"]
        parts = [f"N = {k}: {_f(v, 6)} ({_pct(m['rel_gap'][k])})" for k, v in m["direct_tf"].items()]
        lines.append("Mesh independence: direct transcription t_f " + ", ".join(parts) + f"; switching-time refinement "
                     f"{_f(m['refined_tf'], 8)} s (mesh-free: arcs integrated to 1e-8).")
    lo = e["best"]["emtc"].get("local_optima") or []
    if len(lo) > 1:
        lines.append("Distinct local optima found by the multi-start (direct t_f): "
                     + ", ".join(f"{_f(o['tf'], 5)} ({'/'.join(o['patterns'])})" for o in lo) + ".")
    te = e["best"].get("terminal_error") or {}
    if te:
        lines.append(f"EMTC re-simulation ({te['integrator']}): |q − qf| = {te['position']:.1e}, |q̇| = {te['velocity']:.1e}; "
                     f"peak |τ|/limit = {_f(e['best']['peak_torque_ratio'], 4)}.")
    zt = z["ours"].get("terminal_error") or {}
    if zt:
        lines.append(f"ZNW re-simulation ({zt['integrator']}): |q − qf| = {zt['position']:.1e}, |q̇| = {zt['velocity']:.1e}; "
                     f"peak |τ|/limit = {_f(z['ours']['peak_torque_ratio'], 4)}.")
    return lines


def _pd_blocks(n: dict[str, Any]) -> list[Block]:
    pd = n.get("pd")
    if not pd:
        return []
    ours = pd["ours"]
    kp = ", ".join(f"{j['kp']:g}" for j in ours["joints"])
    kd = ", ".join(f"{j['kd']:g}" for j in ours["joints"])
    rows = [[f"PD (K_P = {kp}; K_D = {kd})", _f(pd.get("thesis_tf"), 4), _f(ours["tf"], 4), _f(pd.get("thesis_error_percent"), 2),
             _f(pd.get("error_percent_vs_emtc"), 2)],
            ["ZNW", _f(n["znw"]["thesis"].get("tf"), 4), _f(n["znw"]["ours"]["tf"], 4), _f(n["error_percent"]["thesis"], 2),
             _f(n["error_percent"]["ours"], 2)],
            ["EMTC", _f(n["emtc"]["thesis"].get("tf"), 4), _f(n["emtc"]["best"]["tf"], 4), "0", "0"]]
    blocks: list[Block] = [Table(["method", "thesis t_f [s]", "our t_f [s]", "thesis error %", "our error %"], rows,
                                 caption="PD baseline (Table 6.2), torques saturated at the bounds",
                                 align=["l", "r", "r", "r", "r"])]
    crit = ours["pd"].get("criterion")
    if crit:
        blocks.append(Paragraph(f"PD settling criterion (ours): {crit}. Peak |τ|/limit "
                                f"{_f(ours['peak_torque_ratio'], 4)}."))
    alts = pd.get("alternatives") or []
    if alts:
        blocks.append(Table(["criterion", "t_f [s]"] + [f"{j} [s]" for j in n["joints"]],
                            [[a["criterion"], _f(a["tf"], 4)] + [_f(t, 4) for t in a["arrival_time"]] for a in alts],
                            caption="PD settling criteria evaluated on the same simulation (thesis: "
                                    f"{_f(pd.get('thesis_tf'), 4)} s)", align=["l"] + ["r"] * (1 + len(n["joints"]))))
    return blocks


def _case_blocks(n: dict[str, Any], figs: dict[str, list[str]]) -> list[Block]:
    q0 = ", ".join(_f(x, 4) for x in n["q0"])
    qf = ", ".join(_f(x, 4) for x in n["qf"])
    bounds = ", ".join(f"{b:g}" for b in n["effort_limit"])
    blocks: list[Block] = [
        Heading(f"{n['id']}: {n['title']}", 3, anchor=n["id"]),
        Paragraph(f"{n['source']}. Arm `{n['arm']}`, joints {', '.join(n['joints'])}; q0 = ({q0}) → qf = ({qf}); "
                  f"bounds ({bounds}) N·m or N; gravity {n['gravity']:g} m/s²."),
        _znw_table(n),
        _emtc_table(n),
        Table(["error % (ZNW over EMTC − 1)", "thesis", "ours (best)", "ours vs the thesis-seeded extremal"],
              [["", _f(n["error_percent"]["thesis"], 2), _f(n["error_percent"]["ours"], 3),
                _f(n["error_percent"]["ours_vs_thesis_seeded_extremal"], 3)]], align=["l", "r", "r", "r"]),
        _rows_table(n),
    ]
    blocks += _pd_blocks(n)
    blocks.append(Paragraph("Evidence computed for this case:", "p"))
    blocks.append(Paragraph("\n".join(_evidence(n)), "list"))
    if n["explanations"]:
        blocks.append(Paragraph("Where our numbers differ from the printed ones beyond tolerance:", "p"))
        blocks.append(Paragraph("\n".join(n["explanations"]), "list"))
    else:
        blocks.append(Paragraph("Every printed t_f is reproduced within its tolerance.", "p"))
    for f in figs.get(n["id"], []):
        blocks.append(Image(f, f"{n['id']} figure"))
    return blocks


def _intro(options: StudyOptions, mode: str, elapsed: float, n_cases: int, workers: int,
           closed_loop: ClosedLoopOptions | None) -> list[Block]:
    starts = (f"the EMTC fast path, else {DEFAULT_STARTS} starts" if options.starts is None else f"{options.starts} starts")
    cl = (f", and the closed-loop section ({closed_loop.runs} Monte Carlo runs)" if closed_loop is not None else "")
    return [
        Heading("ZNW vs exact minimum time on the thesis' cases", 1),
        Paragraph(
            f"Generated by `znw report` (znw-pin {__version__}, {mode} mode: {starts}, {options.nodes} "
            f"mesh intervals, mesh study {list(options.mesh) or 'skipped'}) for {n_cases} cases{cl} in {elapsed:.0f} s "
            f"on {workers} worker process{'es' if workers != 1 else ''}. "
            "Every number below is recomputed from the URDFs in `urdf/` and the printed values in `urdf/cases.toml`; "
            "`results.json` holds them all."),
        Paragraph(
            "ZNW: bang-bang torque with one switch per joint at a switching position; a joint that arrives is held; the "
            "switching positions are found by a root finder so that every link arrives at rest (zero net work), then "
            "re-simulated with Radau (rtol 1e-12). EMTC: multiple-shooting direct transcription (CasADi + IPOPT) from "
            "several starts (ZNW, straight line, seeded random), switching-time refinement of the best structure, "
            "re-simulation with DOP853 on `pinocchio.aba`, and a Pontryagin check (costates integrated backwards on "
            "Pinocchio's ABA derivatives: H ≡ 0, τ = −τ_max·sign(S), S ≈ 0 on unsaturated arcs). The thesis-seeded "
            "extremal starts the same refinement from the thesis' printed EMTC switch times, to show which extremal "
            "the thesis found. Error % = 100·(t_f ZNW / t_f EMTC − 1), as in the thesis."),
        Paragraph(
            f"Tolerances: ZNW t_f 1e-4 s (the thesis' arrival test stops its clock at |q − qf| < 1e-4 rad, so a printed "
            f"t_f may lie below ours by up to the time spent in that band), switch positions and times as stated per case "
            f"in `cases.toml`; EMTC times {EMTC_ABS_TOL_S:g} s (4 printed decimals; `emtc_time_abs` in `cases.toml` where fewer are printed)."),
    ]


def build_report(
    out: str | Path,
    case_ids: Sequence[str] | None = None,
    *,
    fast: bool = False,
    options: StudyOptions | None = None,
    progress: Callable[[str], None] | None = None,
    figures: bool = True,
    embed: bool = True,
    workers: int | None = None,
    closed_loop: bool | ClosedLoopOptions = False,
) -> dict[str, Any]:
    """Write the report into ``out`` and return the ``results.json`` content.

    Args:
        out: Output folder (created).
        case_ids: Case ids to include (default all).
        fast: CI mode (:meth:`StudyOptions.fast`) unless ``options`` is given.
        options: Explicit study options.
        progress: Called with one line per finished task (case id, its time, elapsed s).
        figures: Draw the figures (the drift test skips them).
        embed: Embed the figures in index.html as base64 (self-contained); False (``--no-embed``):
            link them as figures/*.png, so the report stores each PNG once.
        workers: Worker processes (default :func:`default_workers`, at most one per task); 1: every
            task in this process. The numbers do not depend on it.
        closed_loop: Add the closed-loop section (True: :class:`ClosedLoopOptions` defaults; or the
            options). The command line adds it unless ``--no-closed-loop``.

    Raises:
        ReportError: unknown case id, an output folder that cannot be created, bad workers.
    """
    t_start = time.perf_counter()
    opt = options or (StudyOptions.fast() if fast else StudyOptions())
    mode = "fast" if fast else "full"
    cases = select_cases(case_ids)
    cl_opt = ClosedLoopOptions() if closed_loop is True else (closed_loop or None)
    if workers is not None and (int(workers) != workers or workers < 1):
        raise ReportError(f"--workers: {workers!r} must be a whole number >= 1")
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "figures").mkdir(exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out: cannot create the report folder {str(out)!r} ({exc.strerror or exc}); "
                          "choose a writable folder") from exc
    use_headless_backend()
    say = progress or (lambda _msg: None)

    # tasks, the longest first (2-joint cases, then 1-joint; closed-loop blocks before the cases)
    tasks: list[tuple[str, Callable[..., Any], tuple[Any, ...]]] = []
    if cl_opt is not None:
        tasks += [(f"closed loop runs {b.first_run}-{b.first_run + b.runs - 1}", run_closed_loop_block,
                   (b, out if figures else None)) for b in cl_opt.blocks()]
    order = sorted(range(len(cases)), key=lambda k: (-len(cases[k].q0), k))
    tasks += [(cases[k].id, run_case, (cases[k], opt, out, figures)) for k in order]
    n_work = min(int(workers) if workers is not None else default_workers(), len(tasks))
    done: dict[str, Any] = {}

    def report_done(name: str, res: Any) -> None:
        done[name] = res
        if isinstance(res, CaseOutput):
            n = res.numbers
            say(f"[{len(done)}/{len(tasks)}] {name}: ZNW t_f {_f(n['znw']['ours']['tf'], 4)} s, EMTC t_f "
                f"{_f(n['emtc']['best']['tf'], 4)} s, verification {'pass' if n['verification']['passed'] else 'FAIL'} "
                f"({res.wall_s:.1f} s; {time.perf_counter() - t_start:.1f} s elapsed)")
        else:
            say(f"[{len(done)}/{len(tasks)}] {name} ({res.wall_s:.1f} s; {time.perf_counter() - t_start:.1f} s elapsed)")

    if n_work <= 1:
        for name, fn, args in tasks:
            report_done(name, fn(*args))
    else:
        say(f"{len(tasks)} tasks over {n_work} worker processes (and the mesh study's solves as tasks of their own)"
            if opt.mesh else f"{len(tasks)} tasks over {n_work} worker processes")
        mesh_left: dict[str, int] = {}
        mesh_tf: dict[str, dict[int, float]] = {}

        def mesh_done(res: MeshOutput) -> None:
            mesh_tf[res.case_id].update(res.direct_tf)
            case_out = done[res.case_id]
            case_out.clock.merge(res.clock)
            mesh_left[res.case_id] -= 1
            if mesh_left[res.case_id] == 0:
                case_out.numbers["emtc"]["mesh"] = mesh_numbers(mesh_tf[res.case_id],
                                                                case_out.numbers["emtc"]["best"]["tf"])
                say(f"  {res.case_id}: mesh study N = {'/'.join(str(k) for k in sorted(mesh_tf[res.case_id]))} done "
                    f"({time.perf_counter() - t_start:.1f} s elapsed)")

        with _pool(n_work) as pool:
            # case tasks in the pool defer their mesh study (run_case's defer_mesh): its solves come back as jobs
            futures: dict[Future[Any], int] = {
                pool.submit(fn, *args, **({"defer_mesh": True} if fn is run_case else {})): k
                for k, (_, fn, args) in enumerate(tasks)}
            pending = set(futures)
            try:
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in sorted(finished, key=lambda f: futures.get(f, len(tasks))):
                        res = fut.result()
                        if isinstance(res, MeshOutput):
                            mesh_done(res)
                            continue
                        report_done(tasks[futures[fut]][0], res)
                        if isinstance(res, CaseOutput) and res.mesh_jobs:
                            cid = res.numbers["id"]
                            mesh_left[cid], mesh_tf[cid] = len(res.mesh_jobs), {}
                            pending |= {pool.submit(run_mesh, job) for job in res.mesh_jobs}
                            res.mesh_jobs = []
            except BrokenProcessPool as exc:
                pool.shutdown(cancel_futures=True)
                raise ReportError(f"--workers: a worker process of the report died ({exc}); rerun with --workers 1 "
                                  "to run every case in this process") from exc
            except BaseException:
                pool.shutdown(cancel_futures=True)  # a failed task: do not wait for the others
                raise
    outputs: list[CaseOutput] = [done[c.id] for c in cases]
    t_cases = time.perf_counter()
    numbers = [o.numbers for o in outputs]
    figs = {o.numbers["id"]: o.figures for o in outputs}
    cl_section = None
    if cl_opt is not None:
        cl_section = assemble_closed_loop(cl_opt, [done[name] for name, fn, _ in tasks if fn is run_closed_loop_block])
    elapsed = time.perf_counter() - t_start
    blocks: list[Block] = _intro(opt, mode, elapsed, len(numbers), n_work, cl_opt)
    blocks += [Heading("Summary", 2), _summary(numbers)]
    t_fig = time.perf_counter()
    if figures:
        summary_fig = plot_summary(numbers, out / "figures" / "summary_error_percent.png")
        blocks.append(Image(str(summary_fig.relative_to(out)), "error % per case, thesis vs ours"))
    t_fig = time.perf_counter() - t_fig
    blocks += [Heading("Cases", 2)]
    for n in numbers:
        blocks += _case_blocks(n, figs)
    if cl_section is not None:
        blocks += closed_loop_blocks(cl_section)
    results = {
        "schema": RESULTS_SCHEMA,
        "generator": f"znw-pin {__version__}",
        "mode": mode,
        "options": {"nodes": opt.nodes, "starts": opt.starts, "mesh": list(opt.mesh), "seed": opt.seed},
        "run_time_s": elapsed,
        "cases": numbers,
    }
    if cl_section is not None:
        results["closed_loop"] = cl_section.to_json()
    results["timings"] = _timings(outputs, cl_section, n_work, t_cases - t_start, t_fig, elapsed)
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    (out / "index.md").write_text(to_markdown(blocks))
    if figures:
        (out / "index.html").write_text(to_html(blocks, "ZNW vs exact minimum time: thesis cases", out, embed=embed))
    elapsed = time.perf_counter() - t_start
    results["timings"]["wall_s"] = elapsed  # with the files written (results.json holds build_s)
    say(f"report written to {out}/ (index.md, index.html, results.json) in {elapsed:.1f} s")
    return results


#: Stages of a case task, in the order of ``timings``.
STAGES = ("znw", "emtc", "seeded", "mesh", "pd", "figures")


def _timings(outputs: list[CaseOutput], cl: Any, workers: int, tasks_s: float, summary_fig_s: float,
             elapsed: float) -> dict[str, Any]:
    """Wall and CPU times, s: per case and stage, their sums over the cases (spread over the workers),
    the closed-loop blocks, the task phase and the whole build (timings: not compared between builds)."""
    per_case = {o.numbers["id"]: o.clock.to_dict() for o in outputs}
    sums = {k: {u: sum(c.get(k, {}).get(u, 0.0) for c in per_case.values()) for u in ("wall_s", "cpu_s")}
            for k in (*STAGES, "total")}
    return {"workers": workers, "tasks_s": tasks_s, "summary_figure_s": summary_fig_s, "build_s": elapsed,
            "stage_sums": sums, "cases": per_case,
            "closed_loop": ({"blocks_wall_s": sum(cl.block_wall_s), "blocks_cpu_s": sum(cl.block_cpu_s)}
                            if cl is not None else None)}
