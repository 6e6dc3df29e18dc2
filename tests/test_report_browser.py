"""The reports render in a real browser (Debian's ``chromium``, headless): tables present, every image
loaded (embedded base64, or --no-embed relative links that resolve). Skipped without chromium."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install -y chromium)")

REPO = Path(__file__).resolve().parents[1]

#: Appended to a copy of the page: after load, report how many images decoded (naturalWidth > 0).
_PROBE = ("<script>window.addEventListener('load',function(){var im=document.images,ok=0;"
          "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;}"
          "var d=document.createElement('div');d.id='probe';d.textContent='images '+ok+'/'+im.length+' tables '+"
          "document.getElementsByTagName('table').length;document.body.appendChild(d);});</script>")


def _render(html_file: Path) -> str:
    probe = html_file.with_name("_probe_" + html_file.name)
    probe.write_text(html_file.read_text().replace("</body>", _PROBE + "</body>"))
    try:
        with tempfile.TemporaryDirectory() as profile:
            r = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                                f"--user-data-dir={profile}", "--virtual-time-budget=10000", "--dump-dom",
                                probe.as_uri()], capture_output=True, text=True, timeout=120)
    finally:
        probe.unlink()
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def _check(dom: str, min_images: int, min_tables: int) -> None:
    m = re.search(r'id="probe">images (\d+)/(\d+) tables (\d+)<', dom)
    assert m, dom[-2000:]
    ok, total, tables = map(int, m.groups())
    assert total >= min_images and ok == total, f"{ok} of {total} images loaded"
    assert tables >= min_tables


def test_arm_report_no_embed_renders(tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    from znw_app.cli import main  # noqa: PLC0415

    moves = tmp_path / "m.jsonl"
    moves.write_text('{"q0": [0.76, 0.2618]}\n{"q0": [1.0, -0.5]}\n')
    out = tmp_path / "rep"
    assert main(["report", "--arm", "two_link_ibm7535", "--moves", str(moves), "--methods", "znw", "--detail", "0",
                 "--out", str(out), "--no-embed", "--quiet", "--workers", "1"]) == 0
    _check(_render(out / "index.html"), min_images=3, min_tables=2)


@pytest.mark.parametrize("folder", ["ur5", "thesis"])
def test_committed_reports_render(folder: str) -> None:
    page = REPO / "reports" / folder / "index.html"
    if not page.exists():
        pytest.skip(f"reports/{folder} not committed")
    _check(_render(page), min_images=3, min_tables=3)
