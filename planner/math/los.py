"""Line-of-sight obstruction test (docs/model.md C.5): Liang-Barsky clipping against open cell squares.

A segment is blocked by an occupied cell iff it crosses the cell's open square with positive
length; the cells containing the two end points are excluded, and segments that only touch an
edge or a corner do not block.
"""

from __future__ import annotations

import numpy as np

from planner.math.grid import Grid


def _crossing(p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether segments p0->p1 (``(..., 2)``) cross open boxes [lo, hi] (``(..., 2)``), broadcast."""
    d = p1 - p0
    t0 = np.zeros(np.broadcast_shapes(p0.shape[:-1], p1.shape[:-1], lo.shape[:-1]))
    t1 = np.ones_like(t0)
    inside = np.ones(t0.shape, dtype=bool)
    for k in range(2):
        dk = d[..., k]
        a = np.broadcast_to(lo[..., k] - p0[..., k], t0.shape)
        b = np.broadcast_to(hi[..., k] - p0[..., k], t0.shape)
        dk = np.broadcast_to(dk, t0.shape)
        par = dk == 0
        # parallel to this axis: must lie strictly between the two open faces
        inside &= ~par | ((a < 0) & (b > 0))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf is the right limit
            ta, tb = a / dk, b / dk
        lo_t = np.where(par, -np.inf, np.minimum(ta, tb))
        hi_t = np.where(par, np.inf, np.maximum(ta, tb))
        t0 = np.maximum(t0, lo_t)
        t1 = np.minimum(t1, hi_t)
    return inside & (t0 < t1)


def _boxes(grid: Grid, cells_flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ix, iy = np.unravel_index(cells_flat, grid.shape)
    c = np.stack([grid.x_min_m + ix * grid.cell_m, grid.y_min_m + iy * grid.cell_m], axis=-1)
    h = grid.cell_m / 2.0
    return c - h, c + h


def _end_cells(grid: Grid, pts: np.ndarray) -> np.ndarray:
    """Flat index of the cell containing each point (clipped to the grid)."""
    ix = np.clip(np.floor((pts[..., 0] - grid.x_min_m) / grid.cell_m + 0.5), 0, grid.nx - 1).astype(int)
    iy = np.clip(np.floor((pts[..., 1] - grid.y_min_m) / grid.cell_m + 0.5), 0, grid.ny - 1).astype(int)
    return ix * grid.ny + iy


def los_clear(
    grid: Grid, occupied: np.ndarray, origins_m: np.ndarray, target_m: tuple[float, float]
) -> np.ndarray:
    """LOS from each origin ``(P, 2)`` to the target over the occupancy map ``(nx, ny)`` -> bool ``(P,)``."""
    origins = np.atleast_2d(np.asarray(origins_m, dtype=float))
    occ = np.flatnonzero(np.asarray(occupied, dtype=bool).ravel())
    if occ.size == 0:
        return np.ones(origins.shape[0], dtype=bool)
    tgt = np.asarray(target_m, dtype=float)
    lo, hi = _boxes(grid, occ)
    hit = _crossing(origins[:, None, :], tgt[None, None, :], lo[None], hi[None])
    excluded = (occ[None, :] == _end_cells(grid, origins)[:, None]) | (
        occ[None, :] == _end_cells(grid, tgt[None])[0]
    )
    return ~(hit & ~excluded).any(axis=1)


def visible_cells(
    grid: Grid, occupied: np.ndarray, origin_m: tuple[float, float], cells_flat: np.ndarray
) -> np.ndarray:
    """For the occlusion option: which ``cells_flat`` see ``origin_m`` past the occupied cells -> bool."""
    occ = np.flatnonzero(np.asarray(occupied, dtype=bool).ravel())
    if occ.size == 0 or cells_flat.size == 0:
        return np.ones(cells_flat.shape, dtype=bool)
    lo_c, hi_c = _boxes(grid, cells_flat)
    centres = (lo_c + hi_c) / 2.0
    lo, hi = _boxes(grid, occ)
    o = np.asarray(origin_m, dtype=float)
    hit = _crossing(o[None, None, :], centres[:, None, :], lo[None], hi[None])
    excluded = (occ[None, :] == cells_flat[:, None]) | (occ[None, :] == _end_cells(grid, o[None])[0])
    return ~(hit & ~excluded).any(axis=1)
