"""The sweeps an arm report is built on: one sweep folder, or a folder of sweep folders (one study each).

``znw report --sweep DIR``: when ``DIR`` holds a finished sweep (``sweep.json`` + ``results.parquet``)
the report has one study; otherwise every sub-folder of ``DIR`` that holds one is a study, in the
order of their names (e.g. ``ur5_3_torque/``, ``ur5_3_velocity/``, ``ur5_6_torque/``). A study folder
may hold a ``note.md``: a first line ``# Title`` names the study (default: the arm, its moving joints
and its limits), the other paragraphs (separated by blank lines) are printed at the top of the study's
section. In a folder of sweeps, its own ``note.md`` gives the report's title and introduction notes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from znw_pin import Arm

from ..exceptions import ReportError
from ..sweep.arm_spec import ArmSpec
from ..sweep.store import MANIFEST, RESULTS, SweepStore

__all__ = ["Study", "find_study_dirs", "load_study", "read_note", "NOTE_FILE"]

#: Optional title and notes of a study, in its sweep folder.
NOTE_FILE = "note.md"


@dataclass
class Study:
    """One finished sweep, loaded.

    Attributes:
        name: The sweep folder's name.
        root: The sweep folder.
        title: Section title (``note.md``'s ``# Title`` or from the arm and the limits).
        short: Short name of its limits ("torque only" or "velocity limits"), for side-by-side tables.
        notes: Paragraphs of ``note.md`` after its title.
        manifest: ``sweep.json``.
        rows: Every row of ``results.parquet``.
        methods: The sweep's methods, in its order.
        spec: How the arm was loaded.
        arm: The arm.
        velocity_limits: Whether the sweep imposed the velocity limits.
        titled: Whether ``note.md`` gave the title.
    """

    name: str
    root: Path
    title: str
    short: str
    manifest: dict[str, Any]
    rows: list[dict[str, Any]]
    methods: list[str]
    spec: ArmSpec
    arm: Arm
    velocity_limits: bool
    notes: list[str] = field(default_factory=list)
    titled: bool = False

    @property
    def arm_key(self) -> tuple[str, tuple[str, ...]]:
        """Arm name and moving joints (studies with the same key have comparable moves)."""
        return self.arm.name, tuple(self.arm.joint_names)


def _finished(p: Path) -> bool:
    return (p / MANIFEST).is_file() and (p / RESULTS).is_file()


def find_study_dirs(sweep: str | Path) -> list[Path]:
    """``[sweep]`` if it is a finished sweep, else its finished sub-folders by name.

    Raises:
        ReportError: neither.
    """
    p = Path(sweep)
    if _finished(p):
        return [p]
    subs = sorted(d for d in p.iterdir() if d.is_dir() and _finished(d)) if p.is_dir() else []
    if not subs:
        raise ReportError(f"--sweep: {sweep} holds no finished sweep (no sweep.json + results.parquet, nor sub-folders "
                          "with them); run `znw sweep ... --out DIR` first")
    return subs


def read_note(root: Path) -> tuple[str | None, list[str]]:
    """``(title or None, paragraphs)`` of ``root/note.md`` (``(None, [])`` without one)."""
    f = root / NOTE_FILE
    if not f.is_file():
        return None, []
    text = f.read_text()
    lines = text.splitlines()
    title = None
    if lines and lines[0].startswith("# "):
        title, text = lines[0][2:].strip(), "\n".join(lines[1:])
    paras = [" ".join(line.strip() for line in block.splitlines()).strip() for block in text.split("\n\n")]
    paras = [p for p in paras if p]
    return title, paras


def load_study(root: Path) -> Study:
    """Read the finished sweep in ``root`` and load its arm."""
    store = SweepStore(root)
    manifest = store.read_manifest()
    if manifest is None:
        raise ReportError(f"--sweep: {root} holds no sweep.json; run `znw sweep ... --out {root}` first")
    rows = list(store.iter_rows())
    spec = ArmSpec.from_dict(manifest["arm"])
    arm = spec.load()
    vel = bool(manifest["options"].get("velocity_limits", True))
    short = "velocity limits" if vel else "torque only"
    title, notes = read_note(root)
    titled = title is not None
    if title is None:
        title = (f"`{arm.name}`, {arm.n} moving joints: "
                 + ("torque bounds and velocity limits" if vel else "torque bounds only"))
    return Study(name=root.name, root=root, title=title, short=short, manifest=manifest, rows=rows,
                 methods=list(manifest["methods"]), spec=spec, arm=arm, velocity_limits=vel, notes=notes,
                 titled=titled)
