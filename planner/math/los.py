"""Line-of-sight obstruction test (docs/model.md C.5): Liang-Barsky clipping against open cell squares.

A segment is blocked by an occupied cell iff it crosses the cell's open square with positive
length; the cells containing the two end points are excluded, and segments that only touch an
edge or a corner do not block.
"""

from __future__ import annotations

import math

import numpy as np

from planner.math.cache import SharedCache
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
    """LOS from each origin ``(P, 2)`` to the target over the occupancy map ``(nx, ny)`` -> bool ``(P,)``.

    The same test as ``los_clear_direct``, through ``blocking_cells`` (the cells that would block each
    segment, cached per segment): the belief changes every step, the geometry does not."""
    origins = np.atleast_2d(np.asarray(origins_m, dtype=float))
    tx, ty = float(target_m[0]), float(target_m[1])
    if not (np.isfinite(origins).all() and math.isfinite(tx) and math.isfinite(ty)):
        return los_clear_direct(grid, occupied, origins, target_m)
    occ = np.asarray(occupied, dtype=bool).reshape(-1)
    out = np.empty(origins.shape[0], dtype=bool)
    for k, (ox, oy) in enumerate(origins.tolist()):
        out[k] = not occ[blocking_cells(grid, (ox, oy), (tx, ty))].any()
    return out


#: blocking cells per segment (grid, origin, target), keyed exactly: a few hundred bytes each
SHARED_BLOCKING: SharedCache[tuple[Grid, float, float, float, float], np.ndarray] = SharedCache(4096)


def blocking_cells(grid: Grid, origin_m: tuple[float, float], target_m: tuple[float, float]) -> np.ndarray:
    """Flat cells whose occupancy blocks the segment origin -> target under the rule of ``los_clear``
    (its open square crossed, not an end cell): the Liang-Barsky test of every cell within one cell of
    the segment's bounding box (a cell farther away is at least half a cell from the segment)."""

    def compute() -> np.ndarray:
        (ox, oy), (tx, ty), c = origin_m, target_m, grid.cell_m
        i0 = max(0, math.floor((min(ox, tx) - grid.x_min_m) / c) - 1)
        i1 = min(grid.nx - 1, math.ceil((max(ox, tx) - grid.x_min_m) / c) + 1)
        j0 = max(0, math.floor((min(oy, ty) - grid.y_min_m) / c) - 1)
        j1 = min(grid.ny - 1, math.ceil((max(oy, ty) - grid.y_min_m) / c) + 1)
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        cand = (ii * grid.ny + jj).ravel()
        lo, hi = _boxes(grid, cand)
        o, t = np.array([[ox, oy]]), np.array([tx, ty])
        hit = _crossing(o[:, None, :], t[None, None, :], lo[None], hi[None])[0]
        ends = (cand == _end_cells(grid, o)[0]) | (cand == _end_cells(grid, t[None])[0])
        cells: np.ndarray = cand[hit & ~ends]
        cells.setflags(write=False)
        return cells

    return SHARED_BLOCKING.get_or_compute((grid, *origin_m, *target_m), compute)


def los_clear_direct(
    grid: Grid, occupied: np.ndarray, origins_m: np.ndarray, target_m: tuple[float, float]
) -> np.ndarray:
    """``los_clear`` tested against the occupied cells directly (the reference; non-finite input)."""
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


_SHORT_T = 1e-9  # a ray interval shorter than this (in the ray parameter) is checked exactly


def _on_line(u: np.ndarray) -> np.ndarray:
    return np.abs(u - np.round(u)) <= 1e-12


def los_crossings(grid: Grid, origins_m: np.ndarray, targets_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells each segment ``origins_m[r] -> targets_m[r]`` (both ``(R, 2)``) crosses under the rule of
    ``los_clear`` (open squares, end cells excluded) -> (ray index, flat cell), sorted by ray.

    The grid traversal: the ray parameters at the cell boundaries split each segment into intervals,
    one cell each. An interval longer than ``_SHORT_T`` lies in its cell's open square (the rule agrees
    far beyond round-off); the cells around a shorter one (a corner pass) and the cells beside a segment
    lying on a boundary line are tested exactly with the Liang-Barsky test of ``los_clear``."""
    o = np.atleast_2d(np.asarray(origins_m, dtype=float))
    t = np.atleast_2d(np.asarray(targets_m, dtype=float))
    n_r = len(o)
    if n_r == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    c = grid.cell_m
    u0, u1 = (o[:, 0] - grid.x_min_m) / c + 0.5, (t[:, 0] - grid.x_min_m) / c + 0.5
    v0, v1 = (o[:, 1] - grid.y_min_m) / c + 0.5, (t[:, 1] - grid.y_min_m) / c + 0.5
    ts = [np.zeros((n_r, 1)), np.ones((n_r, 1))]
    for a0, a1 in ((u0, u1), (v0, v1)):
        lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
        first = np.floor(lo) + 1.0
        count = np.maximum(np.ceil(hi) - first, 0.0).astype(np.int64)
        count[a0 == a1] = 0
        width = int(count.max()) if n_r else 0
        k = first[:, None] + np.arange(width)[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            tk = (k - a0[:, None]) / (a1 - a0)[:, None]
        ts.append(np.where(np.arange(width)[None, :] < count[:, None], tk, 2.0))
    all_t = np.sort(np.concatenate(ts, axis=1), axis=1)
    a, b = all_t[:, :-1], all_t[:, 1:]
    valid = b <= 1.0
    mid = 0.5 * (a + b)
    um = u0[:, None] + mid * (u1 - u0)[:, None]
    vm = v0[:, None] + mid * (v1 - v0)[:, None]
    edge = ((u0 == u1) & _on_line(u0)) | ((v0 == v1) & _on_line(v0))
    long_ = valid & (b - a > _SHORT_T) & ~edge[:, None]
    rr, jj = np.nonzero(long_)
    sure_i, sure_j = np.floor(um[rr, jj]).astype(np.int64), np.floor(vm[rr, jj]).astype(np.int64)
    # candidates: corner passes (4 cells around the corner) and boundary-line rays (both sides)
    cand: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    sr, sj = np.nonzero(valid & (b - a <= _SHORT_T) & (a > 0.0) & (b < 1.0) & ~edge[:, None])
    ki, kj = np.round(um[sr, sj]).astype(np.int64), np.round(vm[sr, sj]).astype(np.int64)
    for di in (-1, 0):
        for dj in (-1, 0):
            cand.append((sr, ki + di, kj + dj))
    er, ej = np.nonzero(valid & (b - a > _SHORT_T) & edge[:, None])
    if len(er):
        ei, ejj = um[er, ej], vm[er, ej]
        for fi in (-1.0, -0.5, 0.0):
            for fj in (-1.0, -0.5, 0.0):
                cand.append(
                    (
                        er,
                        np.floor(ei + fi + 0.25).astype(np.int64),
                        np.floor(ejj + fj + 0.25).astype(np.int64),
                    )
                )
    rays, ci, cj = [rr], [sure_i], [sure_j]
    if cand:
        cr = np.concatenate([x[0] for x in cand])
        cii = np.concatenate([x[1] for x in cand])
        cjj = np.concatenate([x[2] for x in cand])
        ok = (cii >= 0) & (cii < grid.nx) & (cjj >= 0) & (cjj < grid.ny)
        cr, cii, cjj = cr[ok], cii[ok], cjj[ok]
        if len(cr):
            lo_b, hi_b = _boxes(grid, cii * grid.ny + cjj)
            hit = _crossing(o[cr], t[cr], lo_b, hi_b)
            rays.append(cr[hit])
            ci.append(cii[hit])
            cj.append(cjj[hit])
    ray = np.concatenate(rays)
    ii, jj2 = np.concatenate(ci), np.concatenate(cj)
    inside = (ii >= 0) & (ii < grid.nx) & (jj2 >= 0) & (jj2 < grid.ny)
    ray, flat = ray[inside], ii[inside] * grid.ny + jj2[inside]
    keep = (flat != _end_cells(grid, o)[ray]) & (flat != _end_cells(grid, t)[ray])
    key = np.sort(ray[keep] * grid.n_cells + flat[keep])
    key = key[np.concatenate([[True], key[1:] != key[:-1]])] if len(key) else key
    return key // grid.n_cells, key % grid.n_cells


def los_clear_probability(
    grid: Grid, occupancy: np.ndarray, origins_m: np.ndarray, targets_m: np.ndarray
) -> np.ndarray:
    """Expected LOS P_LOS = prod over the crossed cells of (1 - b_i) (docs/model.md C.5), for every
    origin ``(P, 2)`` and target ``(K, 2)`` -> ``(P, K)``; the cells are those of ``los_clear``, so a
    0/1 map gives exactly ``los_clear``."""
    o = np.atleast_2d(np.asarray(origins_m, dtype=float))
    t = np.atleast_2d(np.asarray(targets_m, dtype=float))
    n_p, n_k = len(o), len(t)
    ray, cells = los_crossings(grid, np.repeat(o, n_k, axis=0), np.tile(t, (n_p, 1)))
    return transmittance(np.asarray(occupancy, dtype=float).ravel(), ray, cells, n_p * n_k).reshape(n_p, n_k)


def transmittance(b_flat: np.ndarray, ray: np.ndarray, cells: np.ndarray, n_rays: int) -> np.ndarray:
    """prod over each ray's cells of (1 - b) from ``los_crossings`` output (1 for a ray crossing none)."""
    with np.errstate(divide="ignore"):
        log_free = np.log1p(-np.clip(b_flat, 0.0, 1.0))
    s = np.bincount(ray, weights=log_free[cells], minlength=n_rays) if len(ray) else np.zeros(n_rays)
    out: np.ndarray = np.exp(s)
    return out
