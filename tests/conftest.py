"""Suite-wide configuration: the order the parallel workers get the tests in (``tests.schedule``:
long computing tests mixed with long waiting ones, from measured durations), and the recording of
those durations (``RADARNAV_TIMINGS=FILE``).
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Iterator

import pytest

from tests.schedule import WORKERS, Unit, descendants_cpu_s, load_timings, plan


def _group(item: pytest.Item) -> str | None:
    mark = item.get_closest_marker("xdist_group")
    if mark is None:
        return None
    return str(mark.args[0] if mark.args else mark.kwargs.get("name"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Hand the long units out mixed, computing with waiting (``tests.schedule``)."""
    timings = load_timings()
    units: dict[str, Unit] = {}
    for item in items:
        wall, cpu = timings.get(item.nodeid, (0.0, 0.0))
        unit = units.setdefault(_group(item) or item.nodeid, Unit(_group(item) or item.nodeid, 0.0, 0.0))
        unit.wall_s += wall
        unit.cpu_s += cpu
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0")) or WORKERS  # set by xdist in a worker
    rank = {u.key: i for i, u in enumerate(plan(list(units.values()), workers))}
    items.sort(key=lambda item: rank[_group(item) or item.nodeid])  # stable: a group keeps its order


_TIMINGS_OUT = os.environ.get("RADARNAV_TIMINGS")


if _TIMINGS_OUT:

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
        """``RADARNAV_TIMINGS=FILE``: one row per test (CPU of the test process, CPU of its children
        and their live descendants, wall s, node id) appended to ``FILE.<worker>`` for ``tests.schedule``."""

        def cpu() -> tuple[float, float]:
            own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
            return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime + descendants_cpu_s(os.getpid())

        (s0, c0), t0 = cpu(), time.monotonic()
        yield
        (s1, c1), wall = cpu(), time.monotonic() - t0
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(f"{_TIMINGS_OUT}.{worker}", "a") as f:
            f.write(f"{s1 - s0:.2f}\t{c1 - c0:.2f}\t{wall:.2f}\t{item.nodeid}\n")
