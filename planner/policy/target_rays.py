"""LOS rays of one UAV position to every target hypothesis, and their log-transmittance (docs/model.md
C.5, D.5), split at a radius so that the part far from the UAV is reused between decisions.

``sum over the ray's cells of ln(1 - b_i)`` is the sum of a *near* part (cells within ``split_m`` of
the position) and a *far* part. A scan changes the belief only in its footprint, within R_max of
the scan position; so when no cell whose ln(1 - b) changed since the far part was computed lies on
a far part (checked cell by cell), the far part is unchanged and only the near part is summed
again. This is exact: the far sums are of the same cells with the same values, in the same order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.math.cache import LruCache
from planner.math.grid import Grid

#: below this many far cells the far part is summed again rather than cached (the same result)
SMALL_RAYS = 4096


def centre_cells(grid: Grid, pts: np.ndarray) -> np.ndarray | None:
    """(i, j) of each point if every point is a cell centre (within 1e-9 m), else None."""
    u = (pts[:, 0] - grid.x_min_m) / grid.cell_m
    v = (pts[:, 1] - grid.y_min_m) / grid.cell_m
    iu, iv = np.round(u), np.round(v)
    if np.abs(u - iu).max() * grid.cell_m > 1e-9 or np.abs(v - iv).max() * grid.cell_m > 1e-9:
        return None
    return np.stack([iu, iv], axis=1).astype(np.int64)


def _segments(lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rays with at least one cell, their first entries): the arguments of ``reduceat``."""
    crossing = np.flatnonzero(lengths > 0)
    return crossing, (np.cumsum(lengths) - lengths)[crossing]


def _sum_rays(values: np.ndarray, n_rays: int, crossing: np.ndarray, starts: np.ndarray) -> np.ndarray:
    out = np.zeros(n_rays)
    if len(starts):
        out[crossing] = np.add.reduceat(values, starts)
    return out


@dataclass(frozen=True)
class TargetRays:
    """Geometry of one UAV position against every target hypothesis (D.5): the cells each LOS ray
    crosses (``los_crossings``) split into near / far cells, lambda with a clear LOS and
    P_D,clear - P_D,blocked."""

    x_m: float
    y_m: float
    split_m: float
    near_cells: np.ndarray  # flat cells within split_m of the position, ray by ray (intp)
    far_cells: np.ndarray  # the other crossed cells, ray by ray (intp)
    near_lengths: np.ndarray  # (K,)
    far_lengths: np.ndarray  # (K,)
    lam: np.ndarray  # (K,)
    contrast: np.ndarray  # (K,) P_D(lambda_k) - P_D(0)
    near_seg: tuple[np.ndarray, np.ndarray]  # ``_segments(near_lengths)``
    far_seg: tuple[np.ndarray, np.ndarray]
    far_touch: np.ndarray  # (N_cells,) bool: the cell lies on the far part of some ray

    @classmethod
    def build(
        cls,
        grid: Grid,
        position_m: tuple[float, float],
        split_m: float,
        ray: np.ndarray,
        cells: np.ndarray,
        lam: np.ndarray,
        contrast: np.ndarray,
    ) -> TargetRays:
        """From ``los_crossings``-style (ray, cell) pairs sorted by ray."""
        n_k = len(lam)
        near = _cell_distance_m(grid, cells, position_m) <= split_m
        near_lengths = np.bincount(ray[near], minlength=n_k)
        far_lengths = np.bincount(ray[~near], minlength=n_k)
        far_cells = cells[~near].astype(np.intp)
        far_touch = np.zeros(grid.n_cells, dtype=bool)
        far_touch[far_cells] = True
        return cls(
            position_m[0],
            position_m[1],
            split_m,
            cells[near].astype(np.intp),
            far_cells,
            near_lengths,
            far_lengths,
            lam,
            contrast,
            _segments(near_lengths),
            _segments(far_lengths),
            far_touch,
        )

    @property
    def n_cells(self) -> int:
        return len(self.near_cells) + len(self.far_cells)

    def near_sum(self, log_free: np.ndarray) -> np.ndarray:
        return _sum_rays(log_free[self.near_cells], len(self.lam), *self.near_seg)

    def far_sum(self, log_free: np.ndarray) -> np.ndarray:
        return _sum_rays(log_free[self.far_cells], len(self.lam), *self.far_seg)

    def log_transmittance(self, log_free: np.ndarray) -> np.ndarray:
        """sum over each ray's cells of ln(1 - b) (K,) = near part + far part."""
        out: np.ndarray = self.near_sum(log_free) + self.far_sum(log_free)
        return out


def _cell_distance_m(grid: Grid, cells: np.ndarray, position_m: tuple[float, float]) -> np.ndarray:
    ix, iy = np.divmod(np.asarray(cells, dtype=np.int64), grid.ny)
    cx, cy = grid.x_min_m + ix * grid.cell_m, grid.y_min_m + iy * grid.cell_m
    out: np.ndarray = np.hypot(cx - position_m[0], cy - position_m[1])
    return out


class FarSums:
    """The far parts of the log-transmittance per position, with the ln(1 - b) they were summed on
    (bounded LRU: memory does not grow with the ground covered)."""

    def __init__(self, grid: Grid, max_entries: int = 64, min_far_cells: int = SMALL_RAYS) -> None:
        self.grid = grid
        self.min_far_cells = min_far_cells
        self._store: LruCache[tuple[float, float], tuple[np.ndarray, np.ndarray]] = LruCache(max_entries)

    def log_transmittance(self, tr: TargetRays, log_free: np.ndarray) -> np.ndarray:
        """``tr.log_transmittance(log_free)``, reusing the far part when it is unchanged (exact).
        ``log_free`` is kept by reference: the caller must not modify it afterwards."""
        if len(tr.far_cells) < self.min_far_cells:  # nothing worth caching
            return tr.log_transmittance(log_free)
        key = (round(tr.x_m, 6), round(tr.y_m, 6))
        hit = self._store.get(key)
        far = None
        if hit is not None and (hit[0] is log_free or not tr.far_touch[hit[0] != log_free].any()):
            far = hit[1]  # no far cell changed: the far sums are of the same values
        if far is None:
            far = tr.far_sum(log_free)
        self._store.put(key, (log_free, far))
        out: np.ndarray = tr.near_sum(log_free) + far
        return out


#: a batch of positions whose rays total at most this many cells is summed in one gather (paper grid)
BATCH_CELLS = 2_000_000


class RayBatch:
    """The rays of several positions concatenated ray by ray (near then far cells of each ray, the
    cells of ``TargetRays.log_transmittance``), summed with one gather and one ``reduceat``."""

    def __init__(self, rays: list[TargetRays]) -> None:
        n_k = len(rays[0].lam)
        parts, lengths = [], []
        for tr in rays:
            parts.append(_merge(tr))
            lengths.append(tr.near_lengths + tr.far_lengths)
        self.shape = (len(rays), n_k)
        self.cells = np.concatenate(parts).astype(np.intp)
        self.seg = _segments(np.concatenate(lengths))
        self.contrast = np.stack([tr.contrast for tr in rays])

    def log_transmittance(self, log_free: np.ndarray) -> np.ndarray:
        """(positions, K) sums of ln(1 - b) over each ray's cells."""
        out: np.ndarray = _sum_rays(log_free[self.cells], self.shape[0] * self.shape[1], *self.seg)
        return out.reshape(self.shape)


def _merge(tr: TargetRays) -> np.ndarray:
    """The cells of every ray, ray by ray, each ray's near cells before its far cells (no sort)."""
    nl, fl = tr.near_lengths, tr.far_lengths
    start = np.cumsum(nl + fl) - (nl + fl)
    out = np.empty(tr.n_cells, dtype=np.intp)
    for cells, lengths, offset in ((tr.near_cells, nl, start), (tr.far_cells, fl, start + nl)):
        first = np.cumsum(lengths) - lengths
        out[np.repeat(offset - first, lengths) + np.arange(len(cells))] = cells
    return out
