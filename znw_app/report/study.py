"""One thesis case, computed and compared: ZNW, EMTC (best and thesis-seeded), PD, evidence.

:func:`study_case` runs every method on a :class:`znw_pin.cases.ThesisCase` and returns a
:class:`CaseStudy`: ``numbers`` (a JSON-ready dict, the case's entry of ``results.json``) and the
solver results the figures need. The comparison rows put every printed number beside ours with
its difference and the tolerance it is judged by; :func:`explanations` turns the evidence into the
sentences printed under the case.

Units: rad or m, s, N·m or N; "rel" differences are (ours − thesis)/|thesis|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from znw_pin import load_arm, simulate_policy, solve_znw
from znw_pin.arrival_band import band_entry_time
from znw_pin.cases import ThesisCase
from znw_pin.pd import evaluate_settling, simulate_pd
from znw_pin.result import ZnwResult, json_float

from ocp.emtc import EmtcResult, build_problem, solve_emtc
from ocp.seeded import SeededExtremal, seeded_extremal
from ocp.transcription import Guess, default_guess, mesh_study, solve_direct

from .timing import StageClock

__all__ = ["CaseStudy", "StudyOptions", "study_case", "MeshJob", "mesh_jobs", "run_mesh_job", "mesh_numbers",
           "explanations", "EMTC_ABS_TOL_S", "ERROR_PERCENT_ABS_TOL"]

#: Tolerance on printed EMTC times, s: the thesis prints 4 decimals (half a unit is 5e-5 s) and its
#: MUSN runs stop at a finite accuracy, so 1e-4 s.
EMTC_ABS_TOL_S = 1e-4
#: Tolerance on printed error percentages (2 decimals printed), %.
ERROR_PERCENT_ABS_TOL = 0.01


@dataclass(frozen=True)
class StudyOptions:
    """How hard the report works.

    Attributes:
        nodes: Mesh intervals of the direct OCP solves.
        starts: Multi-start guesses (ZNW, straight line, random); None (the default) lets
            :func:`ocp.emtc.solve_emtc` take its fast path — the bang-bang plans of the
            near-minimum-time planner refined by sensitivities, returned only when re-simulated,
            Pontryagin-checked and consistent with the invariants — and fall back to 4 starts
            otherwise.
        mesh: Meshes of the mesh-independence study (empty: skipped).
        seed: Seed of the random starts.
    """

    nodes: int = 100
    starts: int | None = None
    mesh: tuple[int, ...] = (100, 200, 400)
    seed: int = 0

    @classmethod
    def fast(cls) -> "StudyOptions":
        """CI mode: no mesh study; the same EMTC solves (with only the ZNW and straight-line
        starts, two_link_case2 would land on the thesis' local extremal, t_f 1.023701 s, instead of
        the optimum 1.005388 s, so neither mode cuts the starts below what finds it)."""
        return cls(nodes=100, starts=None, mesh=())


@dataclass
class CaseStudy:
    """Everything computed for one case (``numbers`` is what ``results.json`` stores)."""

    case: ThesisCase
    numbers: dict[str, Any]
    znw: ZnwResult
    emtc: EmtcResult
    seeded: SeededExtremal | None
    pd: Any | None = None
    arm: Any = field(default=None, repr=False)
    #: Wall and CPU time of each stage, s: ``znw``, ``emtc``, ``seeded``, ``mesh``, ``pd`` (not in ``numbers``).
    clock: StageClock = field(default_factory=StageClock)
    #: The mesh study's solves, when :func:`study_case` was asked to leave them to the caller
    #: (``numbers["emtc"]["mesh"]`` is then None until :func:`mesh_numbers` fills it).
    mesh_jobs: list["MeshJob"] = field(default_factory=list)


def _rel(ours: float, thesis: float) -> float | None:
    if not (math.isfinite(ours) and math.isfinite(thesis)) or thesis == 0:
        return None
    return (ours - thesis) / abs(thesis)


def _row(quantity: str, joint: str | None, thesis: float, ours: float, tol: float, unit: str,
         method: str) -> dict[str, Any]:
    ok = (math.isfinite(ours) and math.isfinite(thesis) and abs(ours - thesis) <= tol) if math.isfinite(thesis) else None
    return {"method": method, "quantity": quantity, "joint": joint, "thesis": json_float(thesis),
            "ours": json_float(ours), "abs_diff": json_float(ours - thesis) if math.isfinite(thesis) else None,
            "rel_diff": json_float(_rel(ours, thesis)), "tol_abs": tol, "unit": unit, "within_tol": ok}


def _nan(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _pd_study(case: ThesisCase, arm: Any) -> Any | None:
    pd_spec = case.thesis.get("pd")
    if not pd_spec:
        return None
    return simulate_pd(arm, case.q0, case.qf, kp=pd_spec["kp"], kd=pd_spec["kd"])


#: Other settling criteria evaluated on the same PD simulation: (label, position band, velocity band, mode).
_PD_CRITERIA: tuple[tuple[str, Any, Any, str], ...] = (
    ("stay in 1e-4 rad and 1e-3 rad/s (default)", 1e-4, 1e-3, "stay"),
    ("stay in 1e-4 rad (positions only)", 1e-4, None, "stay"),
    ("stay in 1e-3 rad (positions only)", 1e-3, None, "stay"),
    ("first entry into 1e-4 rad", 1e-4, None, "first"),
    ("first entry into 1e-3 rad", 1e-3, None, "first"),
    ("first entry into 2 % of |q0 - qf|", "2%", None, "first"),
)


def _pd_alternatives(pd: Any, q0: np.ndarray, qf: np.ndarray) -> list[dict[str, Any]]:
    out = []
    span = np.abs(np.asarray(q0, float) - np.asarray(qf, float))
    for label, ptol, vtol, mode in _PD_CRITERIA:
        tol = np.maximum(0.02 * span, 1e-6) if ptol == "2%" else ptol
        st = evaluate_settling(pd, settle_tol=tol, settle_vel_tol=vtol, settle_mode=mode)
        out.append({"criterion": label, "tf": json_float(st.tf), "arrival_time": [json_float(x) for x in st.arrival_time]})
    return out


def study_case(case: ThesisCase, options: StudyOptions | None = None, *, defer_mesh: bool = False) -> CaseStudy:
    """Run ZNW, EMTC (multi-start best and thesis-seeded), PD (if printed) and the mesh study.

    ``defer_mesh``: leave the mesh study's solves to the caller (``CaseStudy.mesh_jobs``, run by
    :func:`run_mesh_job`, e.g. in other worker processes; :func:`mesh_numbers` gives the entry)."""
    opt = options or StudyOptions()
    arm = load_arm(case.arm, gravity=case.gravity)
    names = list(arm.joint_names)
    units = list(arm.units())
    clock = StageClock()

    # --- ZNW ---------------------------------------------------------------------------------
    z = solve_znw(arm, case.q0, case.qf)  # also the EMTC warm start (same sampling as solve_emtc's own)
    band = band_entry_time(arm, case.q0, case.qf, z.switch_position, 1e-4) if z.found else float("nan")
    th_z = case.znw
    printed_sw = np.asarray(th_z.get("switch_position", [math.nan] * arm.n), dtype=float)
    resim_printed: dict[str, Any] | None = None
    if np.any(np.isfinite(printed_sw)):
        sw = np.where(np.isfinite(printed_sw), printed_sw, case.qf)
        rp = simulate_policy(arm, case.q0, case.qf, sw)
        resim_printed = {
            "arrival": list(rp.arrival_kind),
            "final_position_error": [json_float(abs(a - b)) for a, b in zip(rp.final_q, case.qf)],
            "final_velocity": [json_float(abs(v)) for v in rp.final_v],
            "tf": json_float(rp.tf),
        }
    chk = case.check
    rows: list[dict[str, Any]] = []
    for i, nm in enumerate(names):
        for key, quantity, tol, unit in (
            ("switch_position", "switch position", chk.get("switch_position_abs", 1e-4), units[i]),
            ("switch_time", "switch time", chk.get("time_abs", 1e-2), "s"),
            ("arrival_time", "arrival time", chk.get("time_abs", 1e-2), "s"),
        ):
            printed = _nan(th_z.get(key, [math.nan] * arm.n)[i])
            if math.isfinite(printed):
                rows.append(_row(quantity, nm, printed, float(getattr(z, key)[i]), tol, unit, "ZNW"))
    rows.append(_row("t_f", None, _nan(th_z.get("tf")), z.tf, chk.get("tf_band_abs", 1e-4), "s", "ZNW"))
    znw_time = clock.lap("znw")

    # --- EMTC ----------------------------------------------------------------------------------
    e = solve_emtc(arm, case.q0, case.qf, nodes=opt.nodes, starts=opt.starts, seed=opt.seed, znw_result=z)
    clock.lap("emtc")
    th_e = case.emtc
    seeded: SeededExtremal | None = None
    if th_e.get("switch_times") and math.isfinite(_nan(th_e.get("tf"))):
        seeded = seeded_extremal(arm, case.q0, case.qf, th_e["switch_times"], float(th_e["tf"]))
    clock.lap("seeded")
    printed_tf_e = _nan(th_e.get("tf"))
    e_tol = float(chk.get("emtc_time_abs", EMTC_ABS_TOL_S))
    rows.append(_row("t_f (our best)", None, printed_tf_e, e.tf, e_tol, "s", "EMTC"))
    if seeded is not None:
        rows.append(_row("t_f (thesis-seeded extremal)", None, printed_tf_e, seeded.tf, e_tol, "s", "EMTC"))
        for i, nm in enumerate(names):
            pts = th_e["switch_times"][i]
            got = seeded.switch_times[i] if seeded.found and i < len(seeded.switch_times) else []
            for k, p in enumerate(pts):
                ours = got[k] if k < len(got) else math.nan
                rows.append(_row(f"switch time {k + 1} (thesis-seeded)", nm, float(p), float(ours), e_tol, "s",
                                 "EMTC"))
    mesh: dict[str, Any] | None = None
    jobs = mesh_jobs(case, e, opt.mesh) if opt.mesh else []
    if jobs and not defer_mesh:
        direct: dict[int, float] = {}
        for job in jobs:
            direct.update(run_mesh_job(job))
        mesh = mesh_numbers(direct, e.tf)

    # --- error % and PD -------------------------------------------------------------------------
    err_ours = 100.0 * (z.tf / e.tf - 1.0) if (z.found and e.found) else math.nan
    err_seeded = 100.0 * (z.tf / seeded.tf - 1.0) if (seeded is not None and seeded.found and z.found) else math.nan
    err_thesis = _nan(case.thesis.get("error_percent"))
    clock.lap("mesh")
    pd = _pd_study(case, arm)
    pd_numbers = None
    if pd is not None:
        pd_numbers = {"ours": pd.to_dict()}
        pd_numbers["thesis_tf"] = json_float(_nan(case.thesis["pd"].get("tf")))
        pd_numbers["thesis_error_percent"] = json_float(_nan(case.thesis["pd"].get("error_percent")))
        pd_numbers["error_percent_vs_emtc"] = json_float(100.0 * (pd.tf / e.tf - 1.0) if e.found else math.nan)
        pd_numbers["alternatives"] = _pd_alternatives(pd, case.q0, case.qf)
        rows.append(_row("t_f", None, _nan(case.thesis["pd"].get("tf")), float(pd.tf), 1e-3, "s", "PD"))

    numbers: dict[str, Any] = {
        "id": case.id,
        "title": case.title,
        "source": case.source,
        "arm": case.arm,
        "joints": names,
        "units": units,
        "effort_limit": [json_float(x) for x in arm.effort_limit],
        "q0": [json_float(x) for x in case.q0],
        "qf": [json_float(x) for x in case.qf],
        "gravity": case.gravity,
        "znw": {
            "ours": z.to_dict(),
            "thesis": _jsonable_thesis(th_z),
            "band_entry_time_1e4": json_float(band),
            "tf_in_arrival_band": _in_band(_nan(th_z.get("tf")), band, z.tf, chk.get("tf_band_abs", 1e-4)),
            "printed_switch_resimulated": resim_printed,
            "solve_time_s": znw_time,
        },
        "emtc": {
            "best": e.to_dict(),
            "seeded": seeded.to_dict() if seeded is not None else None,
            "thesis": _jsonable_thesis(th_e),
            "mesh": mesh,
        },
        "error_percent": {"thesis": json_float(err_thesis), "ours": json_float(err_ours),
                          "ours_vs_thesis_seeded_extremal": json_float(err_seeded)},
        "pd": pd_numbers,
        "rows": rows,
        "check": {k: v for k, v in case.check.items() if isinstance(v, (bool, int, float, str, list))},
        "thesis_notes": case.thesis.get("notes", ""),
    }
    numbers["verification"] = _verification(numbers)
    numbers["explanations"] = explanations(numbers)
    clock.lap("pd")
    return CaseStudy(case=case, numbers=numbers, znw=z, emtc=e, seeded=seeded, pd=pd, arm=arm, clock=clock,
                     mesh_jobs=jobs if defer_mesh else [])


@dataclass(frozen=True)
class MeshJob:
    """Direct solves of the mesh-independence study of one case (picklable: runs in any process).

    Attributes:
        case: The case (its arm is loaded where the job runs).
        meshes: Mesh intervals ``N`` solved by this job.
        guess: The refined optimum as a direct guess; None: :func:`ocp.transcription.mesh_study`
            from the default guess (every mesh in one job, each started from the previous one).
        warm: Start IPOPT with the warm-start options (every mesh but the coarsest).
    """

    case: ThesisCase
    meshes: tuple[int, ...]
    guess: Guess | None = None
    warm: bool = False


def mesh_jobs(case: ThesisCase, e: EmtcResult, meshes: tuple[int, ...]) -> list[MeshJob]:
    """The mesh study of ``case`` as independent jobs: one per mesh, every mesh started from the refined optimum.

    The coarsest mesh is solved from the refined optimum as :func:`ocp.transcription.mesh_study`
    solves its first mesh; each finer mesh is warm-started (IPOPT warm-start options) from the
    refined optimum itself rather than from the previous mesh's solution, so the meshes are
    independent solves of the same NLPs (run in parallel by the report). Measured on the thesis
    cases: the same t_f to 1e-9 s on every mesh, and 20-30 IPOPT iterations instead of up to 227 on
    2R cases 1 and 2 (whose N = 200 and 400 solves, started from the coarser mesh's optimum,
    crawled along the bang-bang switches). Without a refined optimum: one job,
    :func:`~ocp.transcription.mesh_study` from the default guess.
    """
    ns = tuple(sorted(int(m) for m in meshes))
    if e.refined is None:
        return [MeshJob(case, ns)]
    guess = _refined_guess(e.refined)
    return [MeshJob(case, (n_nodes,), guess, warm=k > 0) for k, n_nodes in enumerate(ns)]


def run_mesh_job(job: MeshJob) -> dict[int, float]:
    """Direct t_f [s] on each mesh of ``job`` (NaN where the solve fails). A failed warm solve is
    retried from the same guess without the warm-start options (as ``mesh_study`` retries)."""
    arm = load_arm(job.case.arm, gravity=job.case.gravity)
    problem = build_problem(arm, job.case.q0, job.case.qf)
    if job.guess is None:
        return dict(mesh_study(problem, job.meshes, guess=default_guess(problem, min(job.meshes))))
    out: dict[int, float] = {}
    for n_nodes in job.meshes:
        sol = solve_direct(problem, n_nodes, job.guess, warm=job.warm)
        if job.warm and not sol.found:
            sol = solve_direct(problem, n_nodes, job.guess)
        out[n_nodes] = sol.tf if sol.found else float("nan")
    return out


def mesh_numbers(direct: dict[int, float], refined_tf: float | None) -> dict[str, Any]:
    """The ``emtc.mesh`` entry of a case: direct t_f per mesh (ascending), the refined t_f and their relative gaps."""
    direct = dict(sorted(direct.items()))
    refined_tf = float("nan") if refined_tf is None else float(refined_tf)
    return {"direct_tf": {str(k): json_float(v) for k, v in direct.items()}, "refined_tf": json_float(refined_tf),
            "rel_gap": {str(k): json_float(_rel(v, refined_tf)) for k, v in direct.items()}}


def _refined_guess(ref: Any) -> Guess:
    """The refined optimum as a direct-transcription guess (zero-length substeps dropped)."""
    t = np.asarray(ref.t, dtype=float)
    keep = np.diff(t) > 1e-12
    nodes = np.concatenate([[0], np.flatnonzero(keep) + 1])
    return Guess(tf=float(ref.tf), t=t[nodes], q=np.asarray(ref.q)[nodes], v=np.asarray(ref.v)[nodes],
                 tau=np.asarray(ref.tau)[keep])


def _in_band(printed: float, band: float, tf: float, tol: float) -> bool | None:
    """Printed t_f within [1e-4-band entry − tol, exact t_f + tol] (the arrival test explains it)."""
    if not all(math.isfinite(x) for x in (printed, band, tf)):
        return None
    return bool(band - tol <= printed <= tf + tol)


def _jsonable_thesis(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, list):
            out[k] = [[json_float(x) for x in s] if isinstance(s, list) else json_float(s) for s in v]
        elif isinstance(v, (int, float)):
            out[k] = json_float(v)
    return out


def _terminal_max(te: dict[str, Any]) -> float:
    """max(position, velocity) error of a terminal-error dict; inf when missing (None = not finite)."""
    if not te:
        return math.inf
    vals = [te.get("position"), te.get("velocity")]
    return math.inf if any(v is None for v in vals) else float(max(vals))


def _verification(n: dict[str, Any]) -> dict[str, Any]:
    z = n["znw"]["ours"]
    e = n["emtc"]["best"]
    zt = z.get("terminal_error") or {}
    et = e.get("terminal_error") or {}
    z_err = _terminal_max(zt)
    e_err = _terminal_max(et)
    pmp_ok = e["emtc"]["pmp_ok"]
    ok = bool(z["found"] and z_err < 1e-6 and e["found"] and e_err < 1e-6 and pmp_ok is True)
    return {"znw_resim_error": json_float(z_err), "znw_peak_torque_ratio": z.get("peak_torque_ratio"),
            "emtc_resim_error": json_float(e_err), "emtc_peak_torque_ratio": e.get("peak_torque_ratio"),
            "pmp_ok": pmp_ok, "passed": ok}


def joint_values(result: dict[str, Any] | None, key: str) -> list[Any]:
    """Per joint, ``key`` of a result dict in the common shape (``[]`` for None)."""
    return [j.get(key) for j in result["joints"]] if result else []


def _fmt(x: float | None, nd: int = 6) -> str:
    return "—" if x is None else f"{x:.{nd}f}"


def explanations(n: dict[str, Any]) -> list[str]:
    """Sentences explaining each difference beyond tolerance, each naming the evidence in the report."""
    out: list[str] = []
    z = n["znw"]
    zt = z["thesis"].get("tf")
    ours_z = z["ours"]["tf"]
    band = z["band_entry_time_1e4"]
    tol = n["check"].get("tf_band_abs", 1e-4)
    if zt is not None and ours_z is not None and abs(ours_z - zt) > tol:
        if band is not None and band - tol <= zt <= ours_z + tol:
            out.append(
                f"ZNW t_f: the printed {zt:.4f} s lies between {band:.5f} s, the instant our exact motion enters the "
                f"thesis' 1e-4 rad arrival band for good (row 'ZNW 1e-4 band entry'), and our exact t_f "
                f"{ours_z:.6f} s. The thesis stops its clock at |q − qf| < 1e-4 rad (listing A.7); that test alone "
                f"accounts for the {ours_z - zt:+.4f} s difference.")
        else:
            mech = n["check"].get("mechanism", "")
            rp = z.get("printed_switch_resimulated")
            ev = ""
            if rp is not None:
                parts = [f"{j}: {a or 'never arrives'}, ends {e:.4g} from its target" for j, a, e in
                         zip(n["joints"], rp["arrival"], rp["final_position_error"], strict=True) if e is not None]
                ev = " Re-simulating the printed switch positions on the printed model: " + "; ".join(parts) + "."
            out.append(f"ZNW t_f: printed {zt:.4f} s vs our {ours_z:.6f} s ({ours_z - zt:+.4f} s), outside the 1e-4 "
                       f"arrival-test band [{_fmt(band, 5)}, {ours_z:.5f}] s. {mech}.{ev}")
    for r in n["rows"]:
        if r["method"] == "ZNW" and r["quantity"] == "switch position" and r["within_tol"] is False:
            out.append(f"ZNW switch position of {r['joint']}: printed {r['thesis']:.4f}, ours {r['ours']:.6f} "
                       f"({r['abs_diff']:+.2e} {r['unit']}, tolerance {r['tol_abs']:g}); see the re-simulation of the "
                       "printed switch positions above.")

    pd = n.get("pd")
    pd_tf = pd["ours"]["tf"] if pd else None
    if pd and pd.get("thesis_tf") is not None and pd_tf is not None and abs(pd_tf - pd["thesis_tf"]) > 1e-3:
        alts = pd.get("alternatives") or []
        cands = [(abs(t - pd["thesis_tf"]), a["criterion"], j, t) for a in alts
                 for j, t in zip(n["joints"], a["arrival_time"], strict=True) if t is not None]
        near = min(cands) if cands else None
        txt = (f"PD t_f: printed {pd['thesis_tf']:.4f} s, ours {pd_tf:.4f} s under the stated criterion. The thesis "
               "does not state its settling criterion and none of those evaluated on the same simulation (table "
               "'PD settling criteria') gives the printed value")
        if near is not None:
            txt += (f"; the nearest is {near[2]} under '{near[1]}' at {near[3]:.4f} s ({near[3] - pd['thesis_tf']:+.4f} s), "
                    "a first entry after which the joint leaves the band again, so not a settled state")
        out.append(txt + ".")

    e = n["emtc"]
    et = e["thesis"].get("tf")
    best = e["best"]["tf"]
    sd = e["seeded"]
    if et is None or best is None:
        return out
    if abs(best - et) <= float(n["check"].get("emtc_time_abs", EMTC_ABS_TOL_S)):
        return out
    seeded_ok = sd is not None and sd["found"]
    best_patterns = joint_values(e["best"], "pattern")
    sd_patterns = joint_values(sd, "pattern")
    sdx = sd["seeded"] if sd is not None else {}
    same_as_best = seeded_ok and sd_patterns == best_patterns and abs(sd["tf"] - best) < 1e-6 * best
    miss = sdx["printed_terminal_error"] if sd is not None else None
    miss_txt = (f"the printed control itself (printed switch times, printed t_f {et:.4f} s) re-simulated ends "
                f"{miss['position']:.2g} rad or m and {miss['velocity']:.2g} rad/s or m/s from rest at the target"
                if miss and miss.get("position") is not None else "")
    if seeded_ok and sdx["pmp_ok"] and abs(sd["tf"] - et) <= EMTC_ABS_TOL_S and best < sd["tf"] - EMTC_ABS_TOL_S:
        out.append(
            f"EMTC: the thesis found a local extremal, not the minimum. Its printed switch times seed the extremal "
            f"{'/'.join(sd_patterns)} (switches within {sdx['max_switch_shift']:.1e} s of the printed ones, "
            f"t_f {sd['tf']:.6f} s vs printed {et:.4f} s, minimum principle satisfied); our multi-start best is the "
            f"extremal {'/'.join(best_patterns)} with t_f {best:.6f} s, {sd['tf'] - best:.4f} s faster "
            "(minimum principle satisfied, re-simulated).")
    elif seeded_ok and sdx["pmp_ok"] is False and e["best"]["emtc"]["pmp_ok"] and et < best:
        sing = [f"{j} ({p})" for j, p in zip(n["joints"], best_patterns, strict=True) if "s" in p]
        out.append(
            f"EMTC: the printed value {et:.4f} s is below our minimum {best:.6f} s and is not reachable on the printed "
            f"model: {miss_txt}. Refined on the printed model, the printed bang-bang structure "
            f"{'/'.join(sd_patterns)} reaches the target at {sd['tf']:.6f} s but violates the minimum principle "
            f"(its switching function changes sign inside a saturated arc: sign violation "
            f"{sdx['pmp']['sign_violation']:.2g}). The optimum that satisfies it has an unsaturated (singular) arc on "
            f"{', '.join(sing) or 'a joint'}, which a bang-bang shooting code cannot represent.")
    elif same_as_best:
        txt = (f"EMTC: the printed switch times seed the same extremal as our best ({'/'.join(sd_patterns)}, switches "
               f"within {sdx['max_switch_shift']:.2g} s), whose exact t_f is {best:.6f} s vs the printed {et:.4f} s; "
               f"{miss_txt}, so the printed numbers are an inexact solution of this extremal (the thesis' MUSN runs stop "
               "at a finite accuracy).")
        if zt is not None and abs(et - zt) < 1e-9 and z.get("tf_in_arrival_band") and ours_z is not None:
            txt += (f" The printed EMTC t_f equals the printed ZNW t_f, which the 1e-4 rad arrival test explains (above); "
                    f"our EMTC and ZNW t_f agree to {abs(best - ours_z):.1e} s, as the thesis states they should here.")
        out.append(txt)
    elif seeded_ok:
        out.append(
            f"EMTC: printed t_f {et:.4f} s; the printed switch times seed the extremal {'/'.join(sd_patterns)} with "
            f"t_f {sd['tf']:.6f} s (minimum principle {'satisfied' if sdx['pmp_ok'] else 'not satisfied'}); our best "
            f"is {'/'.join(best_patterns)} with t_f {best:.6f} s; {miss_txt}.")
    else:
        out.append(f"EMTC: printed t_f {et:.4f} s vs our best {best:.6f} s; no extremal could be seeded with the printed "
                   "switch times.")
    return out
