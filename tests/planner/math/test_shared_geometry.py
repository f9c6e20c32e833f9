"""The process-wide geometry caches (docs/model.md E.5 item 2): bounded, thread-safe, and a hit is the
fresh computation bit for bit (footprints, LOS blocking cells)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from planner.math.cache import SharedCache
from planner.math.grid import Grid
from planner.math.los import blocking_cells, los_clear, los_clear_direct
from planner.math.radar import SHARED_FOOTPRINTS, Pose, RadarConfig, footprint, shared_footprint


def test_shared_cache_is_bounded_and_least_recently_used_goes_first() -> None:
    cache: SharedCache[int, str] = SharedCache(3)
    calls: list[int] = []

    def value(k: int) -> str:
        calls.append(k)
        return f"v{k}"

    for k in (1, 2, 3, 1, 4):  # 1 is used again before 4 comes: 2 goes
        assert cache.get_or_compute(k, lambda k=k: value(k)) == f"v{k}"
    assert calls == [1, 2, 3, 4] and len(cache) == 3
    assert sorted(cache.as_dict()) == [1, 3, 4]
    assert cache.get_or_compute(2, lambda: value(2)) == "v2" and calls[-1] == 2


def test_shared_cache_under_threads_stays_bounded_and_consistent() -> None:
    """8 threads hammer one small cache: no exception, never above the bound, every value right."""
    cache: SharedCache[int, int] = SharedCache(16)
    errors: list[BaseException] = []

    def work(seed: int) -> None:
        rng = np.random.default_rng(seed)
        try:
            for k in rng.integers(0, 64, 3000).tolist():
                assert cache.get_or_compute(k, lambda k=k: k * k) == k * k
                assert len(cache) <= 16
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(s,)) for s in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(cache) <= 16


@pytest.mark.parametrize(
    "radar", [RadarConfig(), RadarConfig(array="10x10", steering="front", beams="nearest")]
)
def test_shared_footprint_is_the_fresh_footprint_and_read_only(radar: RadarConfig) -> None:
    grid = Grid(0.0, 6.0, 0.0, 5.0, 0.5)
    for pose in (Pose(1.0, 2.0, 0.3), Pose(1.0 + 1e-12, 2.0, 0.3), Pose(5.5, 0.0)):
        got = shared_footprint(radar, grid, pose)
        want = footprint(radar, grid, pose)
        for name in ("cells", "bins", "snr", "snr_update"):
            a, b = getattr(got, name), getattr(want, name)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
            assert not a.flags.writeable
        assert shared_footprint(radar, grid, pose) is got  # the hit
    assert len(SHARED_FOOTPRINTS) <= SHARED_FOOTPRINTS.max_entries


@pytest.mark.parametrize("seed", range(30))
def test_los_clear_through_blocking_cells_equals_the_direct_test(seed: int) -> None:
    """Random grids (offset origins, 0.25-1 m cells), maps and segments, origins on and off cell
    centres, corners and boundary lines included: the same verdict for every origin."""
    rng = np.random.default_rng(seed)
    c = float(rng.choice([0.25, 0.5, 1.0]))
    nx, ny = int(rng.integers(3, 14)), int(rng.integers(3, 14))
    x0, y0 = float(rng.choice([0.0, -2.0, 1.5])), float(rng.choice([0.0, 3.0]))
    grid = Grid(x0, x0 + (nx - 1) * c, y0, y0 + (ny - 1) * c, c)
    occ = rng.random(grid.shape) < float(rng.uniform(0.05, 0.5))
    k = 40
    snap = rng.random((k, 2)) < 0.5  # half on the half-cell lattice (corners, boundary lines)
    pts = np.stack(
        [rng.uniform(grid.x_min_m, grid.x_max_m, k), rng.uniform(grid.y_min_m, grid.y_max_m, k)], 1
    )
    pts = np.where(snap, np.round(pts / (c / 2)) * (c / 2), pts)
    for target in [tuple(p) for p in pts[:5]] + [(grid.x_min_m, grid.y_max_m)]:
        want = los_clear_direct(grid, occ, pts, target)
        assert los_clear(grid, occ, pts, target).tolist() == want.tolist()
    assert los_clear(grid, np.zeros(grid.shape, dtype=bool), pts, (0.0, 0.0)).all()


def test_blocking_cells_of_a_straight_segment() -> None:
    grid = Grid(0.0, 5.0, 0.0, 2.0, 1.0)
    cells = blocking_cells(grid, (0.0, 1.0), (4.0, 1.0))  # along y = 1: cells (1..3, 1)
    assert cells.tolist() == [1 * grid.ny + 1, 2 * grid.ny + 1, 3 * grid.ny + 1]
    assert not cells.flags.writeable
