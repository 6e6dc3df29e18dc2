"""Moves of a sweep, generated lazily: a grid, seeded random draws, or a moves file.

A move is a rest-to-rest motion ``q0 -> qf`` (rad or m) with a sequential ``move_id`` (0, 1, ...).
Every source is an iterator, so a sweep of any size holds only the moves in flight.

``--grid`` SPEC (one item per moving joint, for q0)::

    LO:HI:N   N values evenly spaced from LO to HI inclusive (LO, HI accept pi arithmetic: -pi/2:pi/2:21)
    VALUE     that joint fixed

Items are separated by spaces or commas; on the command line write ``--grid=-1:1:21,-pi/2:pi/2:21``
when the first item starts with ``-`` (argparse would read it as an option).
``--grid-goal`` takes the same syntax for qf (otherwise qf is ``--qf``, default zeros); the moves are
the Cartesian product, q0 outer (last joint fastest), qf inner.

``--random N --seed S`` draws q0 uniformly inside the joint limits, clipped to [-pi, pi] (rad) or
[-1, 1] (m) where a limit is wider or absent; ``--random-goal`` draws qf the same way.

``--moves FILE``: CSV with a header naming the columns ``q0`` and (optional) ``qf``, ``label`` and
``methods`` (a subset of the sweep's methods for that move, separated by spaces or ``;``, e.g. to run
the slow EMTC on a few moves only),
each configuration a list of numbers separated by spaces (``"0.76 0.2618","0 0",case1``), or JSON
lines (``.jsonl``/``.ndjson``/``.json``), one object per line: ``{"q0": [0.76, 0.2618], "qf": [0, 0],
"label": "case1", "methods": ["znw", "emtc"]}``. Blank lines and lines starting with ``#`` are skipped. A line that cannot be read
becomes a move with ``error`` set: the sweep writes it as an ``invalid_input`` row instead of failing.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..arguments import parse_number
from ..exceptions import ArgumentError

__all__ = ["Move", "parse_axis", "grid_moves", "random_moves", "file_moves", "chunked", "grid_size"]


@dataclass(frozen=True)
class Move:
    """One rest-to-rest motion: ``q0 -> qf`` (rad or m); ``error`` set when the input could not be read;
    ``methods``: the only methods to run on it (None: all the sweep's)."""

    move_id: int
    q0: tuple[float, ...]
    qf: tuple[float, ...]
    label: str = ""
    error: str = ""
    methods: tuple[str, ...] | None = None


def parse_axis(item: str, option: str) -> list[float]:
    """One grid axis: ``LO:HI:N`` (N >= 1 values, inclusive) or a single ``VALUE``."""
    parts = item.split(":")
    if len(parts) == 1:
        return [parse_number(parts[0], option)]
    if len(parts) != 3:
        raise ArgumentError(f"{option}: expected LO:HI:N or VALUE per joint (e.g. -1:1:21), got {item!r}")
    lo, hi = parse_number(parts[0], option), parse_number(parts[1], option)
    try:
        n = int(parts[2])
    except ValueError as exc:
        raise ArgumentError(f"{option}: N in LO:HI:N must be a whole number >= 1, got {parts[2]!r}") from exc
    if n < 1:
        raise ArgumentError(f"{option}: N in LO:HI:N must be >= 1, got {n}")
    return [lo] if n == 1 else [float(x) for x in np.linspace(lo, hi, n)]


def _axes(spec: Sequence[str], n_joints: int, option: str) -> list[list[float]]:
    if len(spec) != n_joints:
        raise ArgumentError(f"{option}: expected one LO:HI:N or VALUE per moving joint ({n_joints}), got {len(spec)}")
    return [parse_axis(s, option) for s in spec]


def grid_size(q0_spec: Sequence[str], n_joints: int, qf_spec: Sequence[str] | None = None) -> int:
    """Number of moves of :func:`grid_moves` (validates the specs)."""
    size = math.prod(len(a) for a in _axes(q0_spec, n_joints, "--grid"))
    if qf_spec:
        size *= math.prod(len(a) for a in _axes(qf_spec, n_joints, "--grid-goal"))
    return size


def grid_moves(q0_spec: Sequence[str], n_joints: int, qf: Sequence[float] | None = None,
               qf_spec: Sequence[str] | None = None) -> Iterator[Move]:
    """The Cartesian grid of :mod:`the module docstring <znw_app.sweep.moves>`, lazily."""
    q0_axes = _axes(q0_spec, n_joints, "--grid")
    goals: Iterable[tuple[float, ...]]
    fixed = tuple(float(x) for x in (qf if qf is not None else [0.0] * n_joints))
    k = 0
    for q0 in itertools.product(*q0_axes):
        goals = itertools.product(*_axes(qf_spec, n_joints, "--grid-goal")) if qf_spec else (fixed,)
        for g in goals:
            yield Move(k, tuple(q0), tuple(g))
            k += 1


def _random_box(lower: np.ndarray, upper: np.ndarray, units: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    cap = np.array([math.pi if u == "rad" else 1.0 for u in units])
    lo = np.where(np.isfinite(lower), np.maximum(lower, -cap), -cap)
    hi = np.where(np.isfinite(upper), np.minimum(upper, cap), cap)
    return lo, hi


def random_moves(n: int, seed: int, lower: Sequence[float], upper: Sequence[float], units: Sequence[str],
                 qf: Sequence[float] | None = None, random_goal: bool = False) -> Iterator[Move]:
    """``n`` moves with q0 (and qf with ``random_goal``) uniform in the joint limits clipped to
    [-pi, pi] rad / [-1, 1] m; reproducible from ``seed``, drawn one at a time."""
    if n < 1:
        raise ArgumentError(f"--random: need at least 1 move, got {n}")
    lo, hi = _random_box(np.asarray(lower, float), np.asarray(upper, float), units)
    rng = np.random.default_rng(seed)
    fixed = tuple(float(x) for x in (qf if qf is not None else np.zeros(len(lo))))
    for k in range(n):
        q0 = tuple(float(x) for x in rng.uniform(lo, hi))
        g = tuple(float(x) for x in rng.uniform(lo, hi)) if random_goal else fixed
        yield Move(k, q0, g)


def _numbers(value: object, what: str) -> tuple[float, ...]:
    if isinstance(value, str):
        items: list[object] = [v for v in value.replace(",", " ").split()]
    elif isinstance(value, list):
        items = value
    else:
        raise ValueError(f"{what}: expected a list of numbers, got {value!r}")
    out = []
    for v in items:
        x = parse_number(v, what) if isinstance(v, str) else float(v)  # type: ignore[arg-type]
        if not math.isfinite(x):
            raise ValueError(f"{what}: {v!r} is not finite")
        out.append(x)
    if not out:
        raise ValueError(f"{what}: empty")
    return tuple(out)


def _record_move(k: int, rec: dict[str, object], default_qf: tuple[float, ...] | None, where: str) -> Move:
    label = str(rec.get("label") or "")
    ms = rec.get("methods")
    methods = None
    if isinstance(ms, str) and ms.strip():
        methods = tuple(m for m in ms.replace(";", " ").replace(",", " ").split() if m)
    elif isinstance(ms, list) and ms:
        methods = tuple(str(m) for m in ms)
    try:
        if "q0" not in rec or rec["q0"] in (None, ""):
            raise ValueError("q0: missing")
        q0 = _numbers(rec["q0"], "q0")
        qf = _numbers(rec["qf"], "qf") if rec.get("qf") not in (None, "") else (default_qf or tuple([0.0] * len(q0)))
    except (ValueError, TypeError, ArgumentError) as exc:
        return Move(k, (), (), label, f"{where}: {exc}; fix the line (q0 and qf: lists of numbers, rad or m)")
    return Move(k, q0, qf, label, methods=methods)


def file_moves(path: str | Path, qf: Sequence[float] | None = None) -> Iterator[Move]:
    """Moves read line by line from a CSV or JSON-lines file (format by extension: ``.csv``, else JSON lines)."""
    p = Path(path)
    if not p.is_file():
        raise ArgumentError(f"--moves: no such file {str(p)!r}; give a CSV or JSON-lines file of q0, qf")
    default_qf = tuple(float(x) for x in qf) if qf is not None else None
    k = 0
    with p.open(newline="") as fh:
        if p.suffix.lower() == ".csv":
            lines = (ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#"))
            reader = csv.DictReader(lines)
            if reader.fieldnames is None or "q0" not in [f.strip() for f in reader.fieldnames]:
                raise ArgumentError(f"--moves: {p.name} needs a header row with a q0 column (and qf, label), "
                                    f"got {reader.fieldnames}")
            for rec in reader:
                clean = {(kk or "").strip(): (vv.strip() if isinstance(vv, str) else vv) for kk, vv in rec.items()}
                yield _record_move(k, clean, default_qf, f"{p.name} row {k + 1}")
                k += 1
        else:
            for n_line, line in enumerate(fh, 1):
                s = line.strip()
                if not s or s.startswith("#"):
                    continue
                try:
                    rec = json.loads(s)
                    if not isinstance(rec, dict):
                        raise ValueError("not a JSON object")
                except ValueError as exc:
                    yield Move(k, (), (), "", f"{p.name} line {n_line}: not a JSON object with q0, qf ({exc})")
                else:
                    yield _record_move(k, rec, default_qf, f"{p.name} line {n_line}")
                k += 1


def chunked(moves: Iterable[Move], size: int) -> Iterator[tuple[int, list[Move]]]:
    """``(chunk index, moves)`` in order, ``size`` moves per chunk (the last may be shorter)."""
    it = iter(moves)
    for index in itertools.count():
        block = list(itertools.islice(it, size))
        if not block:
            return
        yield index, block
