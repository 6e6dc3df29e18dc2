"""The committed thesis report (reports/thesis/results.json) is rebuilt and must not drift.

The rebuild uses ``--fast`` (no mesh-independence study, no figures; the same 4 seeded starts):
the numbers it compares do not depend on the mesh study, so fast and full mode agree on them to
the tolerances below. A drift
beyond them, a changed verdict (Pontryagin, verification, within-tolerance flags), or a broken
agreement with a printed value that ``cases.toml`` marks reproducible fails the test.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from znw_app.cli import main
from znw_app.report import build_report
from znw_app.exceptions import ReportError
from znw_app.report.build import RESULTS_SCHEMA
from znw_app.report.closed_loop import ClosedLoopOptions
from znw_pin.result import SCHEMA_VERSION
from znw_pin.cases import load_cases

COMMITTED = Path(__file__).resolve().parents[1] / "reports" / "thesis" / "results.json"

#: Drift tolerances: times/positions from the ZNW root finder (stops 1e-10 short, Radau 1e-12) and
#: the EMTC refinement (RK4 arcs, CVODES defect <= 1e-8) are reproducible to ~1e-8; 1e-6 leaves
#: room for platform BLAS differences without hiding a real change.
TF_REL = 1e-6
TIME_ABS = 1e-6
PCT_ABS = 1e-3


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("report")
    return build_report(out, fast=True, figures=False)


@pytest.fixture(scope="module")
def committed() -> dict:
    if not COMMITTED.exists():
        pytest.fail(f"{COMMITTED} is missing: regenerate with `znw report --out reports/thesis`")
    return json.loads(COMMITTED.read_text())


def _close(a: float | None, b: float | None, rel: float = 0.0, abs_: float = 0.0) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def test_every_case_is_in_both(rebuilt: dict, committed: dict) -> None:
    ids = [c.id for c in load_cases()]
    assert [c["id"] for c in rebuilt["cases"]] == ids
    assert [c["id"] for c in committed["cases"]] == ids


def _per_joint(result: dict, key: str) -> list:
    return [j[key] for j in result["joints"]]


def test_committed_report_has_the_current_schema(committed: dict) -> None:
    assert committed["schema"] == RESULTS_SCHEMA
    for c in committed["cases"]:
        assert c["znw"]["ours"]["schema_version"] == SCHEMA_VERSION
        assert c["emtc"]["best"]["schema_version"] == SCHEMA_VERSION


def test_numbers_do_not_drift(rebuilt: dict, committed: dict) -> None:
    old = {c["id"]: c for c in committed["cases"]}
    for new in rebuilt["cases"]:
        ref = old[new["id"]]
        cid = new["id"]
        zn, zo = new["znw"]["ours"], ref["znw"]["ours"]
        assert _close(zn["tf"], zo["tf"], rel=TF_REL), (cid, "ZNW tf", zn["tf"], zo["tf"])
        for jn, jo in zip(zn["joints"], zo["joints"], strict=True):
            for key in ("switch_positions", "switch_times"):
                assert len(jn[key]) == len(jo[key]), (cid, key)
                assert all(_close(a, b, abs_=TIME_ABS) for a, b in zip(jn[key], jo[key], strict=True)), (cid, key)
            assert _close(jn["arrival_time"], jo["arrival_time"], abs_=TIME_ABS), (cid, "arrival_time")
        en, eo = new["emtc"], ref["emtc"]
        assert _close(en["best"]["tf"], eo["best"]["tf"], rel=TF_REL), (cid, "EMTC tf", en["best"]["tf"], eo["best"]["tf"])
        assert _per_joint(en["best"], "pattern") == _per_joint(eo["best"], "pattern"), cid
        for sn, so in zip(_per_joint(en["best"], "switch_times"), _per_joint(eo["best"], "switch_times"), strict=True):
            assert len(sn) == len(so) and all(_close(a, b, abs_=1e-5) for a, b in zip(sn, so, strict=True)), (cid, sn, so)
        if eo["seeded"] is not None:
            assert _close(en["seeded"]["tf"], eo["seeded"]["tf"], rel=TF_REL), (cid, "seeded tf")
            assert _per_joint(en["seeded"], "pattern") == _per_joint(eo["seeded"], "pattern"), cid
            assert en["seeded"]["seeded"]["pmp_ok"] == eo["seeded"]["seeded"]["pmp_ok"], cid
        assert en["best"]["emtc"]["pmp_ok"] == eo["best"]["emtc"]["pmp_ok"] is True, cid
        assert _close(new["error_percent"]["ours"], ref["error_percent"]["ours"], abs_=PCT_ABS), cid
        assert new["verification"]["passed"] is True, (cid, new["verification"])
        assert [r["within_tol"] for r in new["rows"]] == [r["within_tol"] for r in ref["rows"]], cid
        if ref.get("pd"):
            assert _close(new["pd"]["ours"]["tf"], ref["pd"]["ours"]["tf"], abs_=1e-6), (cid, "PD tf")


def test_reproducible_thesis_values_stay_reproduced(rebuilt: dict) -> None:
    cases = {c.id: c for c in load_cases()}
    for n in rebuilt["cases"]:
        chk = cases[n["id"]].check
        expected = chk.get("reproduced_tf", chk.get("reproduced"))
        assert n["znw"]["tf_in_arrival_band"] == expected, (n["id"], n["znw"]["band_entry_time_1e4"])
    # the analytic one-link cases: every printed number within tolerance
    for n in rebuilt["cases"]:
        if n["id"].startswith("one_link_horizontal"):
            assert all(r["within_tol"] is not False for r in n["rows"]), n["id"]


def test_report_command_writes_md_html_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rep"
    rc = main(["report", "--out", str(out), "--fast", "--cases", "one_link_horizontal_sim1", "--quiet", "--no-closed-loop"])
    assert rc == 0
    md = (out / "index.md").read_text()
    html = (out / "index.html").read_text()
    data = json.loads((out / "results.json").read_text())
    assert data["mode"] == "fast" and [c["id"] for c in data["cases"]] == ["one_link_horizontal_sim1"]
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["one_link_horizontal_sim1_motion.png", "one_link_horizontal_sim1_switching.png",
                    "summary_error_percent.png"]
    for f in figs:
        assert f"figures/{f}" in md
    assert html.count("data:image/png;base64,") == 3 and "<table>" in html
    assert "| one_link_horizontal_sim1" in md or "[one_link_horizontal_sim1]" in md
    assert str(out / "index.html") in capsys.readouterr().out


def test_report_rejects_unknown_case(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", "--out", str(tmp_path), "--cases", "no_such_case"]) == 2
    err = capsys.readouterr().err
    assert "no_such_case" in err and "known:" in err


def test_report_refuses_an_output_folder_it_cannot_create(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", "--out", "/proc/znw-report", "--cases", "one_link_horizontal_sim1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "/proc/znw-report" in err[0]


def _without_timings(results: dict) -> dict:
    """results.json without the wall/CPU times (which differ between any two builds)."""
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k != "timings" and not k.endswith("_time_s")}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    out = strip(results)
    for c in out["cases"]:  # result messages quote the planner's wall times ("plans 0.12 s")
        c["emtc"]["best"].pop("message", None)
        c["emtc"]["best"].get("emtc", {}).pop("message", None)
    return out


def test_worker_pool_gives_the_numbers_of_one_process(tmp_path: Path) -> None:
    ids = ["one_link_vertical_case1", "one_link_horizontal_sim1", "one_link_vertical_case2"]
    # full mode: with two workers the mesh study's solves are tasks of their own (submitted when the
    # case's task returns); in one process they run inside the case
    one = build_report(tmp_path / "one", ids, fast=False, figures=False, workers=1)
    two = build_report(tmp_path / "two", ids, fast=False, figures=False, workers=2)
    assert [c["id"] for c in two["cases"]] == ids  # case order, whatever order the tasks finished in
    assert two["timings"]["workers"] == 2 and one["timings"]["workers"] == 1
    assert _without_timings(one) == _without_timings(two)
    for c in two["cases"]:
        mesh = c["emtc"]["mesh"]
        assert list(mesh["direct_tf"]) == ["100", "200", "400"], c["id"]
        # the direct t_f of a bang-bang optimum approaches the refined one from above as the mesh grows
        assert all(g is not None and g > -5e-9 for g in mesh["rel_gap"].values()), (c["id"], mesh)
    for stage in ("znw", "emtc", "seeded", "mesh", "pd"):
        assert two["timings"]["stage_sums"][stage]["wall_s"] > 0.0, stage


def test_report_rejects_bad_workers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", "--out", str(tmp_path), "--cases", "one_link_horizontal_sim1", "--workers", "0",
                 "--quiet", "--no-closed-loop"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0]


# --- the closed-loop section (issue 11 section 4) ----------------------------------------------------

#: The cheapest controller (open-loop ZNW playback, 2·t_f + 0.5 s per run): the section's code path
#: with 2 runs in a few seconds; the slow test below runs all five controllers.
_CHEAP = ClosedLoopOptions(runs=2, block=1, controllers=("open-loop-znw",))


def test_closed_loop_section_in_md_html_json(tmp_path: Path) -> None:
    out = tmp_path / "rep"
    res = build_report(out, ["one_link_horizontal_sim1"], fast=True, embed=False, workers=2, closed_loop=_CHEAP)
    cl = res["closed_loop"]
    assert json.loads((out / "results.json").read_text())["closed_loop"] == cl
    assert cl["runs"] == 2 and cl["settings"]["runs"] == 2 and cl["settings"]["seed"] == 0
    assert cl["settings"]["mismatch"] == 0.2 and cl["settings"]["position_noise"] == 1e-4
    assert cl["settings"]["rate_hz"] == 1000.0 and "at target" in cl["settings"]["criterion"]["text"]
    (row,) = cl["controllers"]
    assert row["name"] == "open-loop-znw" and row["runs"] == 2
    for key in ("landed_fraction", "final_error_max", "settling_time_median", "motion_time_median",
                "peak_torque_ratio_max"):
        assert key in row, key
    # open-loop playback of the model's ZNW torques on a ±20 % plant misses (issue 11: "show by how much")
    assert row["landed_fraction"] == 0.0 and row["final_error_max"] > 1e-2
    assert 0.99 <= row["peak_torque_ratio_max"] <= 1.0 + 1e-9
    md = (out / "index.md").read_text()
    html = (out / "index.html").read_text()
    assert "## Closed loop: the thesis scheme under model mismatch (2R, case 1)" in md
    assert "| open-loop-znw | 2 | 0 % |" in md and "benchmarks/closed_loop.py" in md and "2 runs" in md
    assert f"figures/{Path(cl['figure']).name}" in md and (out / cl["figure"]).stat().st_size > 10_000
    assert "<h2 id='closed-loop'>" in html and "<td class='l'>open-loop-znw</td>" in html
    assert res["timings"]["closed_loop"]["blocks_cpu_s"] > 0.0


def test_closed_loop_blocks_give_the_table_of_one_block(tmp_path: Path) -> None:
    from znw_app.report.closed_loop import assemble_closed_loop, run_closed_loop_block  # noqa: PLC0415

    opt = ClosedLoopOptions(runs=2, block=2, controllers=("open-loop-znw",))
    one = assemble_closed_loop(opt, [run_closed_loop_block(b, None) for b in opt.blocks()])
    two = assemble_closed_loop(_CHEAP, [run_closed_loop_block(b, None) for b in _CHEAP.blocks()])
    assert len(opt.blocks()) == 1 and len(_CHEAP.blocks()) == 2

    def table(sec: Any) -> list[dict]:  # without the wall time per simulated second
        return [{k: v for k, v in c.to_dict().items() if not k.startswith("wall_time")} for c in sec.controllers]

    assert table(one) == table(two)


def test_closed_loop_options_reject_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ReportError, match="closed loop controllers: nope"):
        ClosedLoopOptions(controllers=("nope",))
    with pytest.raises(ReportError, match="--closed-loop-runs"):
        ClosedLoopOptions(runs=0)
    assert main(["report", "--no-closed-loop", "--closed-loop-runs", "3", "--quiet"]) == 2
    assert "--closed-loop-runs" in capsys.readouterr().err


@pytest.mark.slow
def test_closed_loop_section_every_controller(tmp_path: Path) -> None:
    """All five controllers, 2 runs: the thesis scheme's PD takes over under mismatch, the re-planning
    controller lands, and the thesis/replan/pd/open-loop-znw rows are those of the library's
    two_link_case1_mismatch_study with the same runs and seed."""
    from znw_pin.closed_loop.figures import two_link_case1_mismatch_study  # noqa: PLC0415

    res = build_report(tmp_path / "rep", ["one_link_horizontal_sim1"], fast=True, figures=False,
                       closed_loop=ClosedLoopOptions(runs=2, block=1))
    rows = {r["name"]: r for r in res["closed_loop"]["controllers"]}
    assert list(rows) == ["thesis", "replan", "pd", "open-loop-emtc", "open-loop-znw"]
    assert rows["thesis"]["pd_takeover_fraction"] == 1.0
    assert rows["replan"]["landed_fraction"] == 1.0 and rows["replan"]["final_error_max"] <= 1e-3
    assert rows["open-loop-emtc"]["landed_fraction"] == 0.0
    _, lib_rows = two_link_case1_mismatch_study(runs=2, seed=0, mismatch=0.2, noise=1e-4)
    for lib in lib_rows:
        ours = rows[lib["name"]]
        for key in ("landed_fraction", "final_error_max", "settling_time_median", "motion_time_median",
                    "peak_torque_ratio_max"):
            assert ours[key] == lib[key], (lib["name"], key, ours[key], lib[key])


def test_a_failing_case_task_stops_the_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import znw_app.report.build as build  # noqa: PLC0415

    def broken(case, options, **_kw):  # inherited by the forked workers
        raise ValueError(f"broken study of {case.id}")

    monkeypatch.setattr(build, "study_case", broken)
    with pytest.raises(ValueError, match="broken study of one_link_"):
        build_report(tmp_path, ["one_link_horizontal_sim1", "one_link_vertical_case1"], fast=True, figures=False,
                     workers=2)
    assert not (tmp_path / "results.json").exists()
