"""The order the workers get the tests in (tests/schedule.py): computing and waiting units mixed."""

from __future__ import annotations

import json
from pathlib import Path

from tests.schedule import Unit, load_timings, plan, record_rows


def _units() -> list[Unit]:
    computing = [Unit(f"c{i}", 20.0 + i, 20.0 + i) for i in range(4)]  # a core each
    waiting = [Unit(f"w{i}", 30.0 + i, 3.0) for i in range(4)]  # a tenth of a core each
    short = [Unit(f"s{i}", 0.2, 0.2) for i in range(3)]
    return [*waiting, *short, *computing]  # collected: all waiting first, as a file order might


def test_the_first_four_units_keep_two_cores_busy_not_four_or_none() -> None:
    order = [u.key for u in plan(_units(), workers=4, cores=2.0)]
    first = order[:4]
    assert sum(k.startswith("c") for k in first) == 2, order  # two computing units fill the two cores
    assert sum(k.startswith("w") for k in first) == 2, order  # the other two workers wait on flights
    assert order[-3:] == ["s0", "s1", "s2"], order  # the short ones last, in their collection order
    assert sorted(order) == sorted(u.key for u in _units())  # nothing lost or repeated


def test_longest_first_within_each_kind() -> None:
    order = [u.key for u in plan(_units(), workers=4, cores=2.0)]
    assert [k for k in order if k.startswith("c")] == ["c3", "c2", "c1", "c0"]
    assert [k for k in order if k.startswith("w")] == ["w3", "w2", "w1", "w0"]


def test_timings_round_trip_and_a_missing_file_is_no_timings(tmp_path: Path) -> None:
    rows = tmp_path / "rows.gw0"
    rows.write_text("10.0\t2.5\t20.0\ttests/a.py::test_x\n0.1\t0.0\t0.2\ttests/a.py::test_short\n")
    assert record_rows([rows]) == {"tests/a.py::test_x": (20.0, 12.5)}  # the short test is left out
    path = tmp_path / "timings.json"
    path.write_text(json.dumps({"tests": {"tests/a.py::test_x": [20.0, 12.5]}}))
    assert load_timings(path) == {"tests/a.py::test_x": (20.0, 12.5)}
    assert load_timings(tmp_path / "missing.json") == {}
    (tmp_path / "bad.json").write_text("{not json")
    assert load_timings(tmp_path / "bad.json") == {}
