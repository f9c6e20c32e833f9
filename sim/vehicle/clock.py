"""Simulation clock: monotonic wall time scaled by a speedup factor."""

from __future__ import annotations

import time


class SimClock:
    """Sim time in seconds since construction, running ``speedup`` times faster than wall time."""

    def __init__(self, speedup: float = 1.0) -> None:
        if speedup <= 0.0:
            raise ValueError("speedup must be > 0")
        self.speedup = speedup
        self._wall0 = time.monotonic()

    def now(self) -> float:
        """Current sim time (s)."""
        return (time.monotonic() - self._wall0) * self.speedup

    def to_wall(self, sim_seconds: float) -> float:
        """Wall-clock duration of ``sim_seconds`` of sim time."""
        return sim_seconds / self.speedup

    def to_sim(self, wall_seconds: float) -> float:
        """Sim duration of ``wall_seconds`` of wall time."""
        return wall_seconds * self.speedup
