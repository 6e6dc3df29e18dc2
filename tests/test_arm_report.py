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
    assert res["schema"] == 1 and [s["method"] for s in res["summary"]][0] == "znw"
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


def test_to_html_embed_switch(tmp_path: Path) -> None:
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "a.png").write_bytes(b"\x89PNG\r\n\x1a\nxx")
    blocks = [Heading("t", 1), Table(["a"], [["1"]]), Image("f/a.png", "alt")]
    assert "base64" in to_html(blocks, "t", tmp_path)
    linked = to_html(blocks, "t", tmp_path, embed=False)
    assert "src='f/a.png'" in linked and "base64" not in linked
