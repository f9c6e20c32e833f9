"""Load test (issue 6 part 5): a 500-step mission on a 100 x 100-cell world (``tests/bench_load.py``).

Offline (the ``run_episode`` loop with ``tracemalloc`` probes at step 100 and step 500): no collision,
never outside the area, and the memory growth from step 100 to 500 is the step log plus the per-position
geometry caches, within ``TOL_MB``. The caches are bounded (least recently used positions go first), so
past their bound the growth is the step log only (issue 6: growth bounded by belief + log); the measured
figure is in ``load_results.json``.

Live (``radarnav replay --speedup 20`` as a subprocess, ~1.5 min): the mission completes, the setpoint
stream recorded in the daemon's ``mission.tlog`` keeps its rate (>= 90 % of ``setpoint_rate_hz``, no gap
of 0.5 s or more: PX4 needs > 2 Hz), no collision in the sim, and the daemon's RSS growth from step 100
to 500 stays within the offline growth (same agent, same caches) plus ``LIVE_TOL_MB``.

Figures are printed (``pytest -s``) and written to ``<basetemp>/load_results.json``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest

from tests.bench_load import MARK, SPEEDUP, STEPS, run_live, run_offline

#: One xdist group: the three tests share the module's offline and live runs (one worker runs them).
pytestmark = [pytest.mark.slow, pytest.mark.timeout(420), pytest.mark.xdist_group("load")]

#: Allocator noise, numpy temporaries, lru caches of the search (ball, lattice), interned floats.
TOL_MB = 8.0
#: RSS is not tracemalloc: arenas that are not returned to the OS, the Zenoh and MAVLink buffers.
LIVE_TOL_MB = 40.0
RESULTS: dict[str, Any] = {}


@pytest.fixture(scope="module", autouse=True)
def write_results(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    yield
    path = tmp_path_factory.getbasetemp() / "load_results.json"
    path.write_text(json.dumps(RESULTS, indent=2, default=str) + "\n")
    off, live = RESULTS.get("offline", {}), RESULTS.get("live", {})
    stream = live.get("stream", {})
    print(
        f"\nload: offline growth {MARK}->{STEPS} steps {off.get('growth_mb', 0):.1f} MB "
        f"(caches {off.get('cache_growth_mb', 0):.1f}, log {off.get('log_growth_mb', 0):.2f}, "
        f"rest {off.get('growth_without_caches_mb', 0):.2f}), "
        f"peak traced {off.get('peak_traced_mb', 0):.1f} MB; live {stream.get('rate_hz', 0):.1f} Hz, "
        f"max gap {stream.get('max_gap_s', 0):.3f} s, "
        f"daemon RSS growth {live.get('rss_growth_mb', 0):.1f} MB, "
        f"peak {live.get('peak_rss_mb', 0):.1f} MB -> {path}"
    )


@pytest.fixture(scope="module")
def offline(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    RESULTS["offline"] = r = run_offline(tmp_path_factory.mktemp("load-offline"))
    return r


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    RESULTS["live"] = r = run_live(tmp_path_factory.mktemp("load-live"), speedup=SPEEDUP)
    return r


def test_offline_500_steps_safe_and_memory_is_log_plus_geometry_caches(offline: dict[str, Any]) -> None:
    assert offline["cells"] == 100 * 100 and offline["steps"] == STEPS
    assert offline["collisions"] == 0 and offline["inside"]
    a, b = offline["probes"][MARK], offline["probes"][STEPS]
    assert a["belief_mb"] == b["belief_mb"]  # fixed size
    assert 0 < offline["log_growth_mb"] < 2.0  # ~2 kB per step record
    # everything but the geometry caches: the log and noise
    assert offline["growth_without_caches_mb"] <= offline["log_growth_mb"] + TOL_MB, offline
    # the caches grow with the positions evaluated, never beyond one entry per lattice point
    per_entry_mb = b["caches_mb"]["reward_model_positions"] / b["positions_cached"]
    assert b["positions_cached"] <= offline["cells"]
    assert per_entry_mb < 0.1
    # the step's CPU time (its wall time on a shared machine is the bench's, tests/bench_load.py)
    assert offline["mean_step_cpu_s"] < 0.2


def test_regression_memory_growth_bounded_by_belief_and_log(offline: dict[str, Any]) -> None:
    assert offline["growth_mb"] <= offline["log_growth_mb"] + TOL_MB, offline


def test_live_500_steps_at_speedup_20(live: dict[str, Any], offline: dict[str, Any]) -> None:
    assert live["returncode"] == 0, live
    assert live["steps_done"] == STEPS
    assert live["summary"].get("status") == "completed"
    assert live["sim_collisions"] == 0
    stream = live["stream"]
    assert stream["rate_hz"] >= 0.9 * 20.0, stream
    assert stream["max_gap_s"] < 0.5, stream
    assert live["rss_growth_mb"] <= offline["growth_mb"] + LIVE_TOL_MB, live["rss_mb"]
