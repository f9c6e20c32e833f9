"""The order in which the suite's tests reach the parallel workers: CPU-bound and waiting tests mixed.

``make test`` runs 4 pytest-xdist workers on 2 cores (``--dist loadgroup``): a worker that is
almost out of work gets the next unit (an xdist group, or one test) in collection order. About
half of the suite waits on simulated flights (a fault test uses a tenth of a core), the rest
computes (property, policy, paper-table tests use a whole core or two). Collected as they come,
four waiting tests run side by side while the cores idle, and later four computing tests share two
cores. ``plan`` orders the long units by a small simulation of the workers: a worker that frees
takes the longest computing unit if the cores have room for it, else the longest waiting unit;
the short tests follow in collection order. The durations are measured ones (``tests/timings.json``,
regenerated with ``python -m tests.schedule RECORD...`` from the rows that ``RADARNAV_TIMINGS=FILE``
makes ``tests/conftest.py`` write); a test missing from them counts as short. The order changes no
result: no test depends on another's side effects.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

TIMINGS_PATH = Path(__file__).with_name("timings.json")
#: Tests shorter than this (wall seconds) are not in the timings file and keep their collection order.
LONG_S = 1.5
WORKERS = 4
CORES = 2.0
#: A unit using at least this fraction of a core (CPU s / wall s) counts as computing.
COMPUTING = 0.5


@dataclass
class Unit:
    """One xdist work unit: its key (group name or node id), measured wall and CPU seconds."""

    key: str
    wall_s: float
    cpu_s: float

    @property
    def cores(self) -> float:
        return min(self.cpu_s / self.wall_s, CORES) if self.wall_s > 0 else 0.0


def load_timings(path: Path = TIMINGS_PATH) -> dict[str, tuple[float, float]]:
    """node id -> (wall s, CPU s); empty if the file is missing or unreadable (the order is then
    the collection order: nothing fails for want of timings)."""
    try:
        data = json.loads(path.read_text())
        return {k: (float(v[0]), float(v[1])) for k, v in data["tests"].items()}
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return {}


def plan(units: list[Unit], workers: int = WORKERS, cores: float = CORES) -> list[Unit]:
    """``units`` in the order to hand them out (see the module doc); short units last, as they came."""
    long = [u for u in units if u.wall_s >= LONG_S]
    short = [u for u in units if u.wall_s < LONG_S]
    computing = sorted((u for u in long if u.cores >= COMPUTING), key=lambda u: -u.wall_s)
    waiting = sorted((u for u in long if u.cores < COMPUTING), key=lambda u: -u.wall_s)
    free_at = [0.0] * workers
    running: list[tuple[float, float]] = []  # (end, cores) of the simulated units
    out: list[Unit] = []
    while computing or waiting:
        w = min(range(workers), key=free_at.__getitem__)
        now = free_at[w]
        load = sum(c for end, c in running if end > now)
        fits = bool(computing) and (not waiting or load + computing[0].cores <= cores + 0.25)
        unit = (computing if fits else waiting).pop(0)
        running.append((now + unit.wall_s, unit.cores))
        free_at[w] = now + unit.wall_s
        out.append(unit)
    return out + short


def record_rows(paths: list[Path]) -> dict[str, tuple[float, float]]:
    """The rows ``RADARNAV_TIMINGS`` wrote (``cpu_self  cpu_children  wall  node id``): the long
    tests' (wall, CPU), the last row of a test winning."""
    out: dict[str, tuple[float, float]] = {}
    for path in paths:
        for line in path.read_text().splitlines():
            cpu_self, cpu_children, wall, nodeid = line.split("\t", 3)
            if float(wall) >= LONG_S:
                out[nodeid] = (round(float(wall), 1), round(float(cpu_self) + float(cpu_children), 1))
    return out


def descendants_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of the live descendants of ``pid`` (Linux ``/proc``; 0 elsewhere):
    a process pool or a daemon a test keeps running is not in ``RUSAGE_CHILDREN`` until reaped."""
    tick = os.sysconf("SC_CLK_TCK")
    parent: dict[int, int] = {}
    cpu: dict[int, float] = {}
    for entry in Path("/proc").iterdir() if Path("/proc").is_dir() else ():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(entry.name)] = int(fields[1])
        cpu[int(entry.name)] = (int(fields[11]) + int(fields[12])) / tick
    children: dict[int, list[int]] = {}
    for p, pp in parent.items():
        children.setdefault(pp, []).append(p)
    total, todo = 0.0, list(children.get(pid, []))
    while todo:
        p = todo.pop()
        total += cpu.get(p, 0.0)
        todo += children.get(p, [])
    return total


if __name__ == "__main__":
    tests = record_rows([Path(p) for p in sys.argv[1:]])
    rows = ",\n".join(f"  {json.dumps(k)}: [{w}, {c}]" for k, (w, c) in sorted(tests.items()))
    TIMINGS_PATH.write_text('{"tests": {\n' + rows + "\n}}\n")
    print(f"{len(tests)} long tests -> {TIMINGS_PATH}")
