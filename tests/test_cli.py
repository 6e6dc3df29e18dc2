"""The ``znw`` command line: one-line errors with exit status 2, numbers parsed without eval."""

from __future__ import annotations

import json
import math

import pytest

from znw_app.arguments import parse_locks, parse_number
from znw_app.cli import main
from znw_app.exceptions import ArgumentError


@pytest.mark.parametrize(("text", "value"), [("1.5", 1.5), ("pi/4", math.pi / 4), ("-3*pi/2", -1.5 * math.pi),
                                             ("2**-1", 0.5), ("(pi - 1) / 2", (math.pi - 1) / 2), ("1e-3", 1e-3)])
def test_parse_number(text: str, value: float) -> None:
    assert parse_number(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text", ["__import__('os')", "pi/0", "nan", "inf", "1e999", "abc", "pi(1)", "[1]", "True"])
def test_parse_number_refuses(text: str) -> None:
    with pytest.raises(ArgumentError, match="--q0"):
        parse_number(text, "--q0")


def test_parse_locks() -> None:
    assert parse_locks(["a=0.5", "b = pi/2"]) == {"a": 0.5, "b": pytest.approx(math.pi / 2)}
    with pytest.raises(ArgumentError, match="NAME=VALUE"):
        parse_locks(["a0.5"])


def _one_line_error(capsys: pytest.CaptureFixture[str], *words: str) -> None:
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("znw: error: "), cap.err
    assert cap.out == ""  # no partial output
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize(("argv", "words"), [
    (["solve", "one_link_vertical", "--q0", "1", "--gravity", "nan"], ["--gravity", "finite"]),
    (["solve", "one_link_vertical", "--q0", "abc"], ["--q0", "abc"]),
    (["solve", "two_link_ibm7535", "--q0", "1"], ["q0", "2 values"]),
    (["solve", "no_such_arm", "--q0", "1"], ["no_such_arm"]),
    (["solve", "two_link_ibm7535", "--q0", "1", "0", "--joints", "nope"], ["nope"]),
    (["solve", "one_link_horizontal", "--q0", "1", "--effort", "-1"], ["effort"]),
    (["ocp", "one_link_horizontal", "--q0", "1", "--nodes", "2"], ["--nodes"]),
    (["ocp", "one_link_horizontal", "--q0", "1", "--switch-times", "0.9"], ["--switch-tf"]),
    (["ocp", "one_link_horizontal", "--q0", "1", "--switch-times", "x", "--switch-tf", "1.9"], ["--switch-times"]),
])
def test_bad_input_is_one_line_and_exit_2(argv: list[str], words: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    _one_line_error(capsys, *words)


def test_solve_json_and_pi_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "one_link_horizontal", "--q0", "pi/4", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["joints"][0]["q0"] == pytest.approx(math.pi / 4, rel=1e-15)
    assert d["method"] == "root" and d["found"] is True


def test_solve_and_ocp_agree_that_q0_equal_qf_is_zero_time(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "one_link_horizontal", "--q0", "0.2", "--qf", "0.2", "--json"]) == 0
    z = json.loads(capsys.readouterr().out)
    assert main(["ocp", "one_link_horizontal", "--q0", "0.2", "--qf", "0.2", "--json"]) == 0
    e = json.loads(capsys.readouterr().out)
    assert z["tf"] == e["tf"] == 0.0 and z["status"] == e["status"] == "solved"


def test_arms_lists_the_thesis_arms(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["arms"]) == 0
    out = capsys.readouterr().out
    assert "two_link_ibm7535" in out and "example-robot-data robots:" in out


def test_velocity_limit_options_reach_both_solvers(capsys: pytest.CaptureFixture[str]) -> None:
    # one link, 1 rad, 1 rad/s² at full torque: with a 0.8 rad/s limit it accelerates, cruises and
    # brakes, t_f = d/v + v/a = 2.05 s; without the limit it is the bang-bang 2 s
    base = ["one_link_horizontal", "--q0", "1", "--velocity-limit", "0.8", "--json"]
    assert main(["solve", *base]) == 0
    z = json.loads(capsys.readouterr().out)
    assert z["tf"] == pytest.approx(2.05, abs=1e-8)
    assert z["joints"][0]["velocity_limit"] == 0.8
    assert z["joints"][0]["cruise"][1] - z["joints"][0]["cruise"][0] == pytest.approx(1.0 / 0.8 - 0.8, abs=1e-8)
    assert main(["solve", *base, "--no-velocity-limits"]) == 0
    free = json.loads(capsys.readouterr().out)
    assert free["tf"] == pytest.approx(2.0, abs=1e-8) and free["joints"][0]["cruise"] is None
    assert main(["compare", *base, "--no-velocity-limits"]) == 0
    c = json.loads(capsys.readouterr().out)
    assert c["znw"]["tf"] == pytest.approx(2.0, abs=1e-8) and c["emtc"]["emtc"]["velocity_limits"] is False


@pytest.mark.parametrize("argv", [
    ["two_link_ibm7535", "--q0", "1", "1", "--effort", "1e-9"],  # t_f of 2e5 s: wider than its column
    ["ur5", "--q0", "0.3", "0.3", "0.3", "0.3", "0.3", "0.3", "--no-velocity-limits"],  # labels over 22 characters
])
def test_solve_table_columns_read_back(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """Every joint row of `znw solve`'s table splits into its label and the values of the JSON answer."""
    assert main(["solve", *argv, "--json"]) == 0
    joints = json.loads(capsys.readouterr().out)["joints"]
    assert main(["solve", *argv]) == 0
    lines = capsys.readouterr().out.splitlines()
    for j in joints:
        row = next(ln for ln in lines if ln.strip().startswith(f"{j['name']} ["))
        fields = row.split()
        assert fields[:2] == [j["name"], f"[{j['unit']}]"]
        values = [float(x) for x in fields[2:7]]
        want = [j["q0"], j["qf"], j["switch_positions"][0], j["switch_times"][0], j["arrival_time"]]
        assert values == pytest.approx(want, rel=1e-6, abs=1e-4)
