"""Suite-wide configuration: the longest tests start first.

``make test`` runs the suite on parallel workers (pytest-xdist, ``--dist loadgroup``), which hand out
tests in collection order. A long test collected late would start near the end and run on alone; so
the slowest tests (``pytest --durations``, 2 cores) are moved to the front, longest first. The order
changes no result: no test depends on another's side effects.
"""

from __future__ import annotations

import pytest

#: Node-id prefixes of the slowest tests (or ``@name``: the tests of xdist group ``name``), longest
#: first; everything else keeps its collection order. The paper table's scenarios (CPU-bound, each on
#: its own process pool) alternate with long flights (waiting on the simulator), so that while one
#: worker computes a table the other flies.
SLOW_FIRST = (
    "@offline_paper_paper-10x10-t1",
    "tests/sim/faults/test_daemon_faults.py::test_sigkill_20_times_at_random_steps",
    "@offline_paper_paper-10x10-t2",
    "tests/planner/service/test_load.py",
    "@offline_paper_paper-10x10-t1-eps",
    "tests/sim/faults/test_daemon_faults.py::test_mavlink_silence",
    "@offline_paper_paper-10x10-t2-eps",
    "@offline_paper_paper-4x4-t2",
    "tests/properties/test_properties.py",
    "@offline_paper_paper-4x4-t2-eps",
    "tests/sim/faults/test_daemon_faults.py",
    "@offline_paper_paper-4x4-t1",
    "tests/planner/service/test_one_owner_cli.py",
    "@offline_paper_paper-4x4-t1-eps",
    "tests/planner/service/test_pilot_wins.py",
    "tests/planner/policy/test_policy_safety.py",
    "tests/project/test_example_rl.py",
    "tests/planner/service/test_daemon_slow_disk.py",
    "tests/sim/faults/test_run_directory_faults.py",
    "tests/planner/service/test_service_live.py",
    "tests/radarnav/test_packaging.py",
    "tests/radarnav/test_cli_evaluate_backends.py",
    "tests/radarnav/test_monitor_replay.py",
    "tests/planner/service/test_stop_signals.py",
    "tests/planner/service/test_mavlink_trust.py",
    "tests/planner/service/test_scan_attacks.py",
    "tests/planner/service/test_daemon_in_process.py",
    "tests/properties/test_fuzz_inputs.py",
)


def slow_rank(nodeid: str, group: str | None = None) -> int:
    """Position of ``nodeid`` (of xdist group ``group``) in ``SLOW_FIRST`` (``len(SLOW_FIRST)`` if it
    is not listed)."""
    tag = f"@{group}" if group else None
    return next(
        (i for i, key in enumerate(SLOW_FIRST) if key == tag or (key[0] != "@" and nodeid.startswith(key))),
        len(SLOW_FIRST),
    )


def _group(item: pytest.Item) -> str | None:
    mark = item.get_closest_marker("xdist_group")
    if mark is None:
        return None
    return str(mark.args[0] if mark.args else mark.kwargs.get("name"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=lambda item: slow_rank(item.nodeid, _group(item)))  # stable: the rest keeps its order
