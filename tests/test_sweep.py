"""``znw sweep``: moves parsing, bad moves as rows, the table contract, resume after SIGKILL, executors."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pq = pytest.importorskip("pyarrow.parquet")

from znw_app.cli import main  # noqa: E402
from znw_app.exceptions import ArgumentError  # noqa: E402
from znw_app.sweep import ArmSpec, MethodOptions, SweepStore, run_sweep  # noqa: E402
from znw_app.sweep.executor import make_executor  # noqa: E402
from znw_app.sweep.moves import file_moves, grid_moves, parse_axis, random_moves  # noqa: E402
from znw_app.sweep.rows import PUBLIC_COLUMNS  # noqa: E402

ARM = "two_link_ibm7535"
FAST = MethodOptions(verify="engine")


def _table(d: Path) -> list[dict]:
    return pq.read_table(d / "results.parquet").to_pylist()


def test_grid_spec() -> None:
    assert parse_axis("-1:1:3", "--grid") == [-1.0, 0.0, 1.0]
    assert parse_axis("pi/2", "--grid") == [pytest.approx(math.pi / 2)]
    moves = list(grid_moves(["-1:1:3", "0:0.5:2"], 2, qf=[0.1, 0.2]))
    assert len(moves) == 6 and [m.move_id for m in moves] == list(range(6))
    assert moves[1].q0 == (-1.0, 0.5) and moves[0].qf == (0.1, 0.2)
    both = list(grid_moves(["0:1:2", "0"], 2, qf_spec=["0", "-1:1:3"]))
    assert len(both) == 6 and both[2].qf == (0.0, 1.0)
    for bad in (["1:2"], ["a:1:2"], ["0:1:0"]):
        with pytest.raises(ArgumentError, match="--grid"):
            list(grid_moves(bad + ["0"], 2))
    with pytest.raises(ArgumentError, match="one LO:HI:N or VALUE per moving joint"):
        list(grid_moves(["0:1:2"], 2))


def test_random_moves_reproducible_and_inside_limits() -> None:
    a = list(random_moves(50, 3, [-6.3, -1.0], [6.3, 1.0], ["rad", "rad"]))
    b = list(random_moves(50, 3, [-6.3, -1.0], [6.3, 1.0], ["rad", "rad"]))
    assert a == b
    assert all(-math.pi <= m.q0[0] <= math.pi and -1 <= m.q0[1] <= 1 and m.qf == (0.0, 0.0) for m in a)


def test_moves_file_csv_and_jsonl(tmp_path: Path) -> None:
    c = tmp_path / "m.csv"
    c.write_text("# comment\nq0,qf,label\n0.76 0.2618,0 0,case2\n\"pi/4, 0\",,\nnot a number,0 0,bad\n")
    ms = list(file_moves(c))
    assert [m.label for m in ms] == ["case2", "", "bad"]
    assert ms[0].q0 == (0.76, 0.2618) and ms[1].q0 == (pytest.approx(math.pi / 4), 0.0) and ms[1].qf == (0.0, 0.0)
    assert ms[2].error and "row 3" in ms[2].error and ms[0].methods is None
    c2 = tmp_path / "m2.csv"
    c2.write_text("q0,methods\n0.1 0.2,znw emtc\n0.3 0.4,\n")
    assert [m.methods for m in file_moves(c2)] == [("znw", "emtc"), None]
    j = tmp_path / "m.jsonl"
    j.write_text('{"q0": [0.76, 0.2618], "qf": [0, 0]}\n\n{"q0": "oops"}\n[1, 2]\n')
    ms = list(file_moves(j))
    assert ms[0].q0 == (0.76, 0.2618) and ms[1].error and ms[2].error and "line 4" in ms[2].error
    with pytest.raises(ArgumentError, match="--moves"):
        list(file_moves(tmp_path / "missing.csv"))


def test_bad_moves_are_rows_not_crashes(tmp_path: Path) -> None:
    moves = tmp_path / "moves.jsonl"
    moves.write_text("\n".join(json.dumps(x) for x in [
        {"q0": [0.76, 0.2618], "qf": [0, 0], "label": "ok"},
        {"q0": [0.5, 0.1], "qf": [100.0, 0], "label": "goal outside the limits"},
        {"q0": [0.5], "qf": [0, 0], "label": "wrong length"},
        {"q0": "x y"},
    ]) + "\n")
    out = tmp_path / "sw"
    assert main(["sweep", ARM, "--moves", str(moves), "--out", str(out), "--workers", "1", "--quiet", "--csv",
                 "--verify", "engine"]) == 0
    rows = _table(out)
    assert [r["move_id"] for r in rows] == [0, 1, 2, 3]
    assert rows[0]["status"] == "solved" and rows[0]["tf"] == pytest.approx(1.058552, abs=1e-5)
    assert [r["status"] for r in rows[1:]] == ["invalid_input"] * 3
    assert "outside the joint limits" in rows[1]["message"]
    assert rows[3]["message"]
    assert all(c in rows[0] for c in PUBLIC_COLUMNS)
    csv_text = (out / "results.csv").read_text().splitlines()
    assert csv_text[0].startswith("move_id,label,method") and len(csv_text) == 5


def test_cli_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", ARM, "--random", "3", "--methods", "nope", "--out", str(tmp_path / "a")]) == 2
    assert "--methods: unknown method 'nope'" in capsys.readouterr().err
    assert main(["sweep", ARM, "--grid", "0:1:2", "--out", str(tmp_path / "b")]) == 2
    assert "--grid" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # the moves give q0: sweep has no --q0 option
        main(["sweep", ARM, "--random", "3", "--q0", "1", "1", "--out", str(tmp_path / "c")])
    assert exit_info.value.code == 2
    assert "unrecognized arguments: --q0 1 1" in capsys.readouterr().err
    assert main(["sweep", ARM, "--grid=-1:1:3,-pi/4", "--out", str(tmp_path / "g"), "--quiet", "--workers", "1",
                 "--verify", "engine"]) == 0
    assert [r["q0"][0] for r in _table(tmp_path / "g")] == [-1.0, 0.0, 1.0]
    assert not (tmp_path / "c").exists()


def test_different_sweep_in_the_same_folder_is_refused(tmp_path: Path) -> None:
    spec = ArmSpec(ARM)
    with ThreadPoolExecutor(1) as ex:
        run_sweep(tmp_path, spec, ["znw"], random_moves(4, 0, [-1, -1], [1, 1], ["rad"] * 2), executor=ex,
                  source={"n": 4}, options=FAST, total=4, chunk_size=2, progress=False)
        with pytest.raises(ArgumentError, match="different sweep"):
            run_sweep(tmp_path, spec, ["znw"], random_moves(5, 0, [-1, -1], [1, 1], ["rad"] * 2), executor=ex,
                      source={"n": 5}, options=FAST, total=5, chunk_size=2, progress=False)
        refusal = r"differs in options: emtc_starts 'auto' there, 4 now\); give the same options"
        with pytest.raises(ArgumentError, match=refusal):
            run_sweep(tmp_path, spec, ["znw"], random_moves(4, 0, [-1, -1], [1, 1], ["rad"] * 2), executor=ex,
                      source={"n": 4}, options=MethodOptions(verify="engine", emtc_starts=4), total=4, chunk_size=2,
                      progress=False)
        again = run_sweep(tmp_path, spec, ["znw"], random_moves(4, 0, [-1, -1], [1, 1], ["rad"] * 2), executor=ex,
                          source={"n": 4}, options=FAST, total=4, chunk_size=2, progress=False)
    assert again.moves_computed == 0 and again.rows == 4


def _same_rows(a: list[dict], b: list[dict]) -> None:
    keys = ("move_id", "method", "q0", "qf", "status", "tf", "switch_positions", "patterns")
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        for k in keys:
            if k == "tf" and not (math.isnan(ra[k]) and math.isnan(rb[k])):
                assert ra[k] == pytest.approx(rb[k], rel=1e-9, abs=1e-12), (ra["move_id"], k)
            elif k != "tf":
                assert ra[k] == rb[k], (ra["move_id"], k)


def test_process_pool_gives_the_rows_of_a_plain_thread(tmp_path: Path) -> None:
    spec = ArmSpec(ARM)
    kw = dict(source={"n": 40}, options=FAST, total=40, chunk_size=7, progress=False)
    with ThreadPoolExecutor(1) as ex:
        run_sweep(tmp_path / "thread", spec, ["znw"], random_moves(40, 5, [-3, -3], [3, 3], ["rad"] * 2), executor=ex, **kw)
    with make_executor(2) as ex:
        s = run_sweep(tmp_path / "pool", spec, ["znw"], random_moves(40, 5, [-3, -3], [3, 3], ["rad"] * 2),
                      executor=ex, max_in_flight=2, **kw)
    assert s.rows == 40 and not list((tmp_path / "pool" / "parts").glob("*"))
    _same_rows(_table(tmp_path / "thread"), _table(tmp_path / "pool"))


def test_sigkill_mid_run_then_resume_no_loss_no_duplicates(tmp_path: Path) -> None:
    out = tmp_path / "sw"
    n = 300
    cmd = [sys.executable, "-m", "znw_app.cli", "sweep", ARM, "--random", str(n), "--seed", "7", "--workers", "2",
           "--chunk-size", "10", "--verify", "engine", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 60
    store = SweepStore(out)
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(store.done_chunks()) >= 5:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the sweep finished before it could be killed: " + proc.stderr.read().decode()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = len(store.done_chunks())
    assert 5 <= done_before < n // 10 and not (out / "results.parquet").exists()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "resumed:" in r.stderr and f"{n - 10 * done_before} of {n} moves solved in this run" in r.stdout
    ids = [row["move_id"] for row in _table(out)]
    assert sorted(ids) == list(range(n)) and ids == sorted(ids)
    rows = _table(out)
    assert [r["q0"] for r in rows[:3]] == [list(m.q0) for m in _first_moves(7, 3)]


def _first_moves(seed: int, k: int):
    from znw_pin import load_arm

    arm = load_arm(ARM)
    it = random_moves(10_000, seed, arm.q_lower, arm.q_upper, list(arm.units()))
    return [next(it) for _ in range(k)]


def test_toppra_method_rows_and_per_move_methods(tmp_path: Path) -> None:
    pytest.importorskip("toppra")
    moves = tmp_path / "m.jsonl"
    moves.write_text('{"q0": [0.76, 0.2618]}\n{"q0": [0.3, 0.1], "methods": ["toppra"]}\n')
    out = tmp_path / "sw"
    assert main(["sweep", ARM, "--moves", str(moves), "--methods", "znw,toppra", "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    rows = _table(out)
    assert [(r["move_id"], r["method"]) for r in rows] == [(0, "znw"), (0, "toppra"), (1, "toppra")]
    rows = rows[:2]
    z, t = rows
    assert t["status"] == "solved" and t["tf"] > z["tf"] * 0.9 and t["peak_torque_ratio"] == pytest.approx(1, abs=2e-3)
    assert t["regime"] == "torque" and z["regime"] == "torque"


@pytest.mark.slow
def test_emtc_method_row(tmp_path: Path) -> None:
    out = tmp_path / "sw"
    assert main(["sweep", ARM, "--grid", "0.76", "0.2618", "--methods", "znw,emtc", "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    z, e = _table(out)
    assert e["status"] == "solved" and e["tf"] == pytest.approx(1.005388, abs=1e-5)


def test_no_velocity_limits_flag_reaches_the_methods(tmp_path: Path) -> None:
    """`--no-velocity-limits` means what it means in `znw solve`: torque bounds only (recorded in the manifest);
    with a 1.5 rad/s limit the same move cruises (velocity regime) and takes longer, for ZNW and the planner
    (whose result does not say whether the limits were imposed: the sweep records its regime)."""
    runs = {}
    for name, flags in (("vel", []), ("torque", ["--no-velocity-limits"])):
        out = tmp_path / name
        assert main(["sweep", ARM, "--grid", "1.5", "0.5", "--velocity-limit", "1.5", "--methods", "znw,multi",
                     "--verify", "engine", "--out", str(out), "--workers", "1", "--quiet", *flags]) == 0
        manifest = json.loads((out / "sweep.json").read_text())
        assert manifest["options"]["velocity_limits"] is (name == "vel")
        runs[name] = _table(out)
    for v, t in zip(runs["vel"], runs["torque"], strict=True):
        assert v["method"] == t["method"] and v["status"] == t["status"] == "solved", (v["message"], t["message"])
        assert v["regime"] == "velocity" and t["regime"] == "torque"
        assert v["tf"] > t["tf"] * 1.01


def test_merged_table_is_one_row_group_not_one_per_part(tmp_path: Path) -> None:
    out = tmp_path / "sw"
    assert main(["sweep", ARM, "--grid=0.2:0.8:4,0.1", "--methods", "znw", "--verify", "engine", "--chunk-size", "1",
                 "--out", str(out), "--workers", "1", "--quiet"]) == 0
    f = pq.ParquetFile(out / "results.parquet")
    assert f.metadata.num_rows == 4 and f.metadata.num_row_groups == 1
    assert [r["move_id"] for r in _table(out)] == [0, 1, 2, 3]


def test_emtc_starts_auto_takes_the_velocity_path_where_the_limits_bind(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """The default ``emtc_starts="auto"``: solve_emtc's velocity-limited path on a move whose velocity
    limits bind (the multi-start has no boundary arcs there), the 4-start multi-start elsewhere; an
    explicit number or --emtc-fast is kept; bad values are refused before any output."""
    from znw_app.sweep.methods import AUTO_STARTS, emtc_starts_for
    from znw_pin import load_arm

    slow, thesis = load_arm(ARM, velocity_limit=1.5), load_arm(ARM)
    auto = MethodOptions()
    assert auto.emtc_starts == "auto"
    assert emtc_starts_for(slow, [1.5, 0.5], [0.0, 0.0], auto) is None  # binds: sqrt(alpha |dq|) > 1.5 rad/s
    assert emtc_starts_for(thesis, [1.5, 0.5], [0.0, 0.0], auto) == AUTO_STARTS == 4  # 100 rad/s: never reached
    assert emtc_starts_for(slow, [1.5, 0.5], [0.0, 0.0], MethodOptions(velocity_limits=False)) == 4
    assert emtc_starts_for(slow, [1.5, 0.5], [0.0, 0.0], MethodOptions(emtc_starts=2)) == 2
    assert emtc_starts_for(slow, [1.5, 0.5], [0.0, 0.0], MethodOptions(emtc_starts=None)) is None
    for bad in (0, "x", True, 1.5):
        with pytest.raises(ArgumentError, match="emtc_starts"):
            MethodOptions(emtc_starts=bad)
    assert main(["sweep", ARM, "--grid", "1.5", "0.5", "--methods", "emtc", "--emtc-starts", "0",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "--emtc-starts: need at least 1 start, got 0" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    out = tmp_path / "sw"
    assert main(["sweep", ARM, "--grid", "1.5", "0.5", "--velocity-limit", "1.5", "--methods", "emtc",
                 "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert json.loads((out / "sweep.json").read_text())["options"]["emtc_starts"] == "auto"
    (row,) = _table(out)
    assert row["status"] in ("solved", "direct_verified"), row["message"]
    assert "velocity-limited path (" in row["message"] and row["regime"] == "velocity"
