"""Stage clocks of the report: wall and CPU time of each stage of a task.

:class:`StageClock` records, at each :meth:`~StageClock.lap`, the wall time (``time.perf_counter``)
and the CPU time of this process (``time.process_time``) since the previous lap. Under load on a
shared machine the wall time of a stage grows with the other jobs while its CPU time stays close
to what it costs on a quiet machine, so both are reported.

Units: s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["StageClock"]


@dataclass
class StageClock:
    """Laps of one task: ``wall[stage]`` and ``cpu[stage]``, s."""

    wall: dict[str, float] = field(default_factory=dict)
    cpu: dict[str, float] = field(default_factory=dict)
    _t: float = field(default_factory=time.perf_counter, repr=False)
    _c: float = field(default_factory=time.process_time, repr=False)

    def lap(self, stage: str) -> float:
        """Close ``stage`` (added to an earlier lap of the same name); returns its wall time, s."""
        t, c = time.perf_counter(), time.process_time()
        dt = t - self._t
        self.wall[stage] = self.wall.get(stage, 0.0) + dt
        self.cpu[stage] = self.cpu.get(stage, 0.0) + (c - self._c)
        self._t, self._c = t, c
        return dt

    def merge(self, other: "StageClock") -> None:
        """Add the laps of ``other`` to these."""
        for k, v in other.wall.items():
            self.wall[k] = self.wall.get(k, 0.0) + v
        for k, v in other.cpu.items():
            self.cpu[k] = self.cpu.get(k, 0.0) + v

    def to_dict(self) -> dict[str, dict[str, float]]:
        """``{stage: {"wall_s": …, "cpu_s": …}}`` plus ``total``."""
        out = {k: {"wall_s": self.wall[k], "cpu_s": self.cpu.get(k, 0.0)} for k in self.wall}
        out["total"] = {"wall_s": sum(self.wall.values()), "cpu_s": sum(self.cpu.values())}
        return out
