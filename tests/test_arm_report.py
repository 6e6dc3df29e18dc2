"""``znw report --arm ARM --moves FILE`` / ``--sweep DIR`` and ``--no-embed``: the files and their content."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("pyarrow")

from znw_app.cli import main  # noqa: E402
from znw_app.report.document import Heading, Image, Table, to_html  # noqa: E402

ARM = "two_link_ibm7535"


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("arm")
    moves = d / "moves.csv"
    moves.write_text("q0,qf,label\n0.76 0.2618,0 0,case2\n0.975 0,,case1\n1.5 -1,0 0,\n0.5 0.1,100 0,outside\n")
    methods = "znw,toppra" if _has_toppra() else "znw"
    assert main(["report", "--arm", ARM, "--moves", str(moves), "--methods", methods, "--detail", "case2", "2",
                 "--out", str(d / "rep"), "--no-embed", "--quiet", "--workers", "1",
                 "--note", "A test report."]) == 0
    return d / "rep"


def _has_toppra() -> bool:
    try:
        import toppra  # noqa: F401, PLC0415
    except ImportError:
        return False
    return True


def test_files_and_sections(report: Path) -> None:
    for name in ("index.md", "index.html", "results.json", "figures/maps.png", "figures/tf_vs_distance.png",
                 "figures/move_0.png", "figures/move_2.png", "sweep/results.parquet"):
        assert (report / name).is_file(), name
    md = (report / "index.md").read_text()
    assert "## Summary" in md and "## Moves" in md and "### move 0 (case2)" in md and "A test report." in md
    assert "invalid_input" in md and "torque-limited" in md
    res = json.loads((report / "results.json").read_text())
    assert res["schema"] == 2 and len(res["studies"]) == 1 and res["comparisons"] == []
    res = res["studies"][0]
    assert [s["method"] for s in res["summary"]][0] == "znw"
    z = res["summary"][0]
    assert z["moves"] == 4 and z["found"] == 3 and z["statuses"]["invalid_input"] == 1
    assert [d["move_id"] for d in res["details"]] == [0, 2]
    assert len(res["rows"]) == 4 * len(res["sweep"]["methods"])
    assert res["rows"][0]["tf"] == pytest.approx(1.058552, abs=1e-5)


def test_no_embed_links_the_pngs(report: Path) -> None:
    html = (report / "index.html").read_text()
    assert "base64" not in html and "src='figures/maps.png'" in html and "<table>" in html
    assert (report / "index.html").stat().st_size < 40_000


def test_report_from_a_finished_sweep_and_embedded(report: Path, tmp_path: Path) -> None:
    assert main(["report", "--sweep", str(report / "sweep"), "--out", str(tmp_path / "again"), "--quiet"]) == 0
    html = (tmp_path / "again" / "index.html").read_text()
    assert "data:image/png;base64," in html


def test_report_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", "--sweep", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    assert "--sweep" in capsys.readouterr().err
    assert main(["report", "--arm", ARM, "--out", str(tmp_path / "o")]) == 2
    assert "--moves" in capsys.readouterr().err
    moves = tmp_path / "m.csv"
    moves.write_text("q0,qf\n0.5 0.1,0 0\n")
    assert main(["report", "--arm", ARM, "--moves", str(moves), "--methods", "znw", "--emtc-starts", "0",
                 "--out", str(tmp_path / "z")]) == 2
    assert "--emtc-starts: need at least 1 start, got 0" in capsys.readouterr().err
    assert not (tmp_path / "z").exists()


def test_arm_report_takes_the_sweeps_emtc_start_options(report: Path, tmp_path: Path) -> None:
    """`znw report --arm --moves` runs its sweep with --emtc-starts/--emtc-fast as `znw sweep` does
    (default auto), recorded in the sweep's manifest."""
    assert json.loads((report / "sweep" / "sweep.json").read_text())["options"]["emtc_starts"] == "auto"
    moves = tmp_path / "m.csv"
    moves.write_text("q0,qf\n0.5 0.1,0 0\n")
    for flags, want in ((["--emtc-starts", "3"], 3), (["--emtc-fast"], None)):
        out = tmp_path / str(want)
        assert main(["report", "--arm", ARM, "--moves", str(moves), "--methods", "znw", *flags, "--out", str(out),
                     "--no-embed", "--quiet", "--workers", "1"]) == 0
        assert json.loads((out / "sweep" / "sweep.json").read_text())["options"]["emtc_starts"] == want


def test_to_html_embed_switch(tmp_path: Path) -> None:
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "a.png").write_bytes(b"\x89PNG\r\n\x1a\nxx")
    blocks = [Heading("t", 1), Table(["a"], [["1"]]), Image("f/a.png", "alt")]
    assert "base64" in to_html(blocks, "t", tmp_path)
    linked = to_html(blocks, "t", tmp_path, embed=False)
    assert "src='f/a.png'" in linked and "base64" not in linked


@pytest.fixture(scope="module")
def emtc_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2x2 grid of starts of the 2R arm, goal (0, 0), solved by ZNW and EMTC (torque bounds only; --emtc-fast:
    the fast path first, 2 s here, instead of the default 4-start multi-start)."""
    out = tmp_path_factory.mktemp("emtc") / "sweep"
    assert main(["sweep", ARM, "--grid=0.3:0.6:2,-0.2:0.2:2", "--methods", "znw,emtc", "--no-velocity-limits",
                 "--emtc-fast", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert json.loads((out / "sweep.json").read_text())["options"]["emtc_starts"] is None
    return out


def test_maps_with_emtc_columns(emtc_grid: Path) -> None:
    from znw_app.sweep.figures import map_values  # noqa: PLC0415
    from znw_app.sweep.store import SweepStore  # noqa: PLC0415

    rows = list(SweepStore(emtc_grid).iter_rows())
    v = map_values(rows)
    assert v is not None and v["q0"].shape == (4, 2) and v["emtc_status"] == ["solved"] * 4
    assert all("fast path" in r["message"] for r in rows if r["method"] == "emtc")
    z, e, pct = v["tf_znw"], v["tf_emtc"], v["error_percent"]
    # EMTC is the minimum time: never above ZNW (to its mesh/refinement tolerance); the error map is their ratio
    assert (e > 0).all() and (e <= z * (1 + 1e-6)).all()
    assert pct == pytest.approx(100 * (z / e - 1), rel=1e-12)


def test_report_on_the_emtc_grid(emtc_grid: Path, tmp_path: Path) -> None:
    assert main(["report", "--sweep", str(emtc_grid), "--out", str(tmp_path / "r"), "--no-embed", "--quiet"]) == 0
    md = (tmp_path / "r" / "index.md").read_text()
    assert (tmp_path / "r" / "figures" / "maps.png").is_file() and "| znw vs emtc | 4 |" in md
    assert "znw/emtc − 1 [%]" in md and "ZNW, EMTC" not in md and "ZNW and EMTC on `two_link_ibm7535`" in md
    res = json.loads((tmp_path / "r" / "results.json").read_text())["studies"][0]
    (pair,) = res["pairs"]
    assert pair["a"] == "znw" and pair["b"] == "emtc" and pair["n"] == 4 and pair["min"] >= -1e-4


def test_report_of_several_studies(tmp_path: Path) -> None:
    """A folder of sweeps: one section per study (title from note.md), figures per study, the moves side by side."""
    root = tmp_path / "sweeps"
    grid = ["--grid=1.2:1.5:2,0.5"]
    for name, flags in (("a_torque", ["--no-velocity-limits"]), ("b_velocity", ["--velocity-limit", "1.5"])):
        assert main(["sweep", ARM, *grid, "--methods", "znw", "--verify", "engine", "--out", str(root / name),
                     "--workers", "1", "--quiet", *flags]) == 0
    (root / "b_velocity" / "note.md").write_text("# Slow joints\n\nAt 1.5 rad/s\nevery joint cruises.\n")
    (root / "note.md").write_text("# Two sets of limits\n\nThe introduction.\n")
    out = tmp_path / "rep"
    assert main(["report", "--sweep", str(root), "--out", str(out), "--no-embed", "--quiet", "--detail", "1"]) == 0
    md = (out / "index.md").read_text()
    assert "## `two_link_ibm7535`, 2 moving joints: torque bounds only" in md and "## Slow joints" in md
    assert "> At 1.5 rad/s every joint cruises." in md and "## The same moves under each set of limits" in md
    assert md.startswith("# Two sets of limits\n") and "> The introduction." in md
    assert '<a id="a_torque-move-1"></a>' in md and '<a id="b_velocity-move-1"></a>' in md
    assert "| znw t_f [s], torque only | regime, torque only | znw t_f [s], velocity limits | regime, velocity limits |" in md
    for name in ("a_torque", "b_velocity"):
        assert (out / "figures" / name / "maps.png").is_file() and (out / "figures" / name / "move_1.png").is_file()
    res = json.loads((out / "results.json").read_text())
    assert [s["name"] for s in res["studies"]] == ["a_torque", "b_velocity"]
    assert [s["velocity_limits"] for s in res["studies"]] == [False, True]
    assert res["comparisons"] == [{"arm": ARM, "joints": ["q1", "q2"], "studies": ["a_torque", "b_velocity"],
                                   "moves": 2}]
    tv = {s["name"]: {r["move_id"]: r for r in s["rows"]} for s in res["studies"]}
    for k in (0, 1):  # the same moves, slower and cruising under the velocity limit
        assert tv["b_velocity"][k]["tf"] > tv["a_torque"][k]["tf"]
        assert (tv["a_torque"][k]["regime"], tv["b_velocity"][k]["regime"]) == ("torque", "velocity")
    html = (out / "index.html").read_text()
    assert "base64" not in html and "src='figures/b_velocity/maps.png'" in html and "href='#study-b_velocity'" in html
