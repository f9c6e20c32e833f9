"""The UAV lattice (start + whole metres) as integer offsets, vectorised admissibility, BFS paths.

``admissible`` is a vectorised copy of ``planner.math.moves.move_admissible`` (same geofence
tolerance, same cell rounding); tests check the two agree.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.math.grid import Grid
from planner.math.moves import STEP_M, action_set, passed_fractions

#: Index of the "stay" action (hover, or the fallback when no move is admissible).
HOVER_INDEX = 4


def offset_of(anchor_m: tuple[float, float], p_m: tuple[float, float]) -> tuple[int, int]:
    """Integer lattice offset of point ``p_m`` from ``anchor_m`` (both on the UAV lattice)."""
    return (round((p_m[0] - anchor_m[0]) / STEP_M), round((p_m[1] - anchor_m[1]) / STEP_M))


@dataclass(frozen=True)
class Ball:
    """Lattice offsets within L1 distance ``radius`` of the origin (index 0 is the origin)."""

    offsets: np.ndarray  # (P, 2) int
    neighbours: np.ndarray  # (P, A) index of offset + action, -1 outside the ball
    dist: np.ndarray  # (P,) L1 distance from the origin


@lru_cache(maxsize=32)
def ball(radius: int, hover: bool) -> Ball:
    offs = [(0, 0)]
    for d in range(1, radius + 1):
        for i in range(-d, d + 1):
            j = d - abs(i)
            offs.append((i, j))
            if j:
                offs.append((i, -j))
    index = {o: k for k, o in enumerate(offs)}
    steps = [(int(round(dx / STEP_M)), int(round(dy / STEP_M))) for dx, dy in action_set(hover)]
    nb = np.array([[index.get((i + a, j + b), -1) for a, b in steps] for i, j in offs], dtype=np.int64)
    arr = np.array(offs, dtype=np.int64)
    arr.setflags(write=False)
    nb.setflags(write=False)
    dist = np.abs(arr).sum(axis=1)
    dist.setflags(write=False)
    return Ball(arr, nb, dist)


def inside(grid: Grid, xs: np.ndarray, ys: np.ndarray, tol_m: float = 1e-9) -> np.ndarray:
    """Vectorised ``Grid.contains``."""
    return (
        (xs >= grid.x_min_m - tol_m)
        & (xs <= grid.x_max_m + tol_m)
        & (ys >= grid.y_min_m - tol_m)
        & (ys <= grid.y_max_m + tol_m)
    )


def cell_flat(grid: Grid, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Vectorised ``Grid.index`` as flat indices (callers mask points outside the area)."""
    ix = np.clip(np.floor((xs - grid.x_min_m) / grid.cell_m + 0.5), 0, grid.nx - 1).astype(np.int64)
    iy = np.clip(np.floor((ys - grid.y_min_m) / grid.cell_m + 0.5), 0, grid.ny - 1).astype(np.int64)
    return ix * grid.ny + iy


def cell_free(grid: Grid, occupied_flat: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    return inside(grid, xs, ys) & ~occupied_flat[cell_flat(grid, xs, ys)]


def admissible(
    grid: Grid, occupied: np.ndarray, xs: np.ndarray, ys: np.ndarray, hover: bool = False
) -> np.ndarray:
    """(P, A) mask: move a from (xs[p], ys[p]) keeps the destination and every cell passed free and
    inside (vectorised ``planner.math.moves.move_admissible``)."""
    occ = np.asarray(occupied, dtype=bool).ravel()
    d = np.array(action_set(hover), dtype=float)
    dx, dy = d[:, 0][None, :], d[:, 1][None, :]
    x, y = np.asarray(xs, dtype=float)[:, None], np.asarray(ys, dtype=float)[:, None]
    out: np.ndarray = np.ones(np.broadcast_shapes(x.shape, dx.shape), dtype=bool)
    for f in passed_fractions(grid.cell_m, 1.0, 0.0):
        out &= cell_free(grid, occ, x + f * dx, y + f * dy)
    return out


@dataclass(frozen=True)
class LatticeMap:
    """All UAV lattice points of the area around an anchor point, with MAP-map admissibility."""

    xs: np.ndarray
    ys: np.ndarray
    ij: np.ndarray  # (N, 2) integer offsets from the anchor
    neighbours: np.ndarray  # (N, 4) index of the neighbour, -1 if the move is not admissible
    index: dict[tuple[int, int], int]


def lattice_map(grid: Grid, occupied: np.ndarray, anchor_m: tuple[float, float]) -> LatticeMap:
    x0, y0 = anchor_m
    i_lo = int(np.ceil((grid.x_min_m - x0) / STEP_M - 1e-9))
    i_hi = int(np.floor((grid.x_max_m - x0) / STEP_M + 1e-9))
    j_lo = int(np.ceil((grid.y_min_m - y0) / STEP_M - 1e-9))
    j_hi = int(np.floor((grid.y_max_m - y0) / STEP_M + 1e-9))
    ii, jj = np.meshgrid(np.arange(i_lo, i_hi + 1), np.arange(j_lo, j_hi + 1), indexing="ij")
    ij = np.stack([ii.ravel(), jj.ravel()], axis=1)
    xs, ys = x0 + ij[:, 0] * STEP_M, y0 + ij[:, 1] * STEP_M
    index = {(int(i), int(j)): k for k, (i, j) in enumerate(ij)}
    adm = admissible(grid, occupied, xs, ys, hover=False)
    nb = np.full(adm.shape, -1, dtype=np.int64)
    for a, (dx, dy) in enumerate(action_set(False)):
        di, dj = int(round(dx / STEP_M)), int(round(dy / STEP_M))
        for k in np.flatnonzero(adm[:, a]):
            nb[k, a] = index.get((int(ij[k, 0]) + di, int(ij[k, 1]) + dj), -1)
    return LatticeMap(xs, ys, ij, nb, index)


def bfs_first_move(
    lat: LatticeMap, start: int, root_mask: np.ndarray, is_goal: Callable[[int], bool]
) -> tuple[int, int] | None:
    """(first action, goal index) of a shortest path to the nearest goal at distance >= 1, or None.

    The first move obeys ``root_mask`` (the proximity verdict), later ones the MAP map. Ties go to
    the lexicographically first action sequence (+x, -x, +y, -y): BFS in that order discovers
    every node first through the lexicographically smallest shortest path.
    """
    first = {start: -1}
    queue: deque[int] = deque()
    for a in range(4):
        if not root_mask[a]:
            continue
        nb = lat.neighbours[start, a]
        if nb < 0:
            # the proximity sensor may allow a move the MAP map forbids: follow the sensor
            i, j = lat.ij[start]
            di, dj = ((1, 0), (-1, 0), (0, 1), (0, -1))[a]
            nb = lat.index.get((int(i) + di, int(j) + dj), -1)
            if nb < 0:
                continue
        if nb not in first:
            first[nb] = a
            queue.append(nb)
    while queue:
        node = queue.popleft()
        if is_goal(node):
            return first[node], node
        for a in range(4):
            nb = int(lat.neighbours[node, a])
            if nb >= 0 and nb not in first:
                first[nb] = first[node]
                queue.append(nb)
    return None
