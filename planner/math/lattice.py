"""The UAV lattice and the move rule (docs/model.md E.1): one step, one list of moves, one rule.

The UAV flies on the lattice ``start + (i, j) * STEP_M`` of the grid frame; ``Lattice`` converts
between integer indices ``(i, j)`` and metres. The moves are ``MOVE_NAMES`` = ``+x -x +y -y`` (the
lexicographic tie-break order), one ``STEP_M`` each, index offsets ``MOVE_OFFSETS``; with hover
enabled the fifth action ``HOVER_INDEX`` stays in place. ``ACTION_NAMES`` names all five.

Move rule (E.1): a move is admissible iff its destination lies inside the geofence and the
destination cell and every cell centre it passes on the way (half-way, for 0.5 m cells) are free in
the given map. ``move_admissible`` is the scalar form (one move, ``cell_free_at`` per cell passed),
``admissible`` the vectorised one (every point x every action, ``cell_free``); the two cell tests
are the same arithmetic side by side (the scalar one avoids numpy on one point, ~30 us a call), and
tests hold them equal. The first move of a step also obeys
the proximity verdict (``first_moves``). The planner's setpoint guard, the policy, the offline
simulator and the simulated proximity sensor all use this module.

Settle and snap rule
--------------------
A live vehicle never sits exactly on a lattice point. The tolerances below say when it counts as
there, who applies each one, and how they relate (all horizontal distances to the lattice point,
except the altitude one)::

    VEHICLE_SETTLE_TOL_M 0.02 < DETECTOR_SETTLE_TOL_M 0.05 < SNAP_TOL_M 0.10
        < SETTLE_TOL_M 0.75 <= SETTLE_TOL_MAX_M 0.8 < SCAN_POSE_TOL_M 0.9

* ``VEHICLE_SETTLE_TOL_M`` (0.02 m): the bundled simulated vehicle reports "settled" when its
  undisturbed (nominal) position is this close to its position target (``sim.vehicle`` config
  ``settle_tolerance_m``); its radar plugin scans on that event.
* ``DETECTOR_SETTLE_TOL_M`` (0.05 m) and ``SETTLE_ALT_TOL_M`` (0.10 m): the radar plugin's own settle
  detector, for a vehicle that reports no settle events (``radarnav radar`` beside PX4): within
  0.05 m of a lattice point and within 0.10 m of the mission altitude, slow, for a hold time.
* ``SNAP_TOL_M`` (0.10 m): a scan pose within this distance of a lattice point is taken to be that
  point, by the radar plugin (forward model) and the daemon (belief update) alike; this is what makes
  a live run reproduce the offline simulation bit for bit. Both settle rules above fire inside it,
  so a noise-free bundled vehicle always scans at the exact lattice point; it is below half a step,
  so the snapped point is unique.
* ``SETTLE_TOL_M`` (0.75 m, at most ``SETTLE_TOL_MAX_M`` = 0.8 m): the daemon's step rule, the
  default and the bound of the mission's ``flight.settle_tolerance_m``: PX4 at stock sensor noise
  hovers 0.70 m (p95) off its setpoint, so the step completes although the pose is not snapped and
  the scan is used at the pose it was taken at.
* ``SCAN_POSE_TOL_M`` (0.9 m): the agent rejects a scan whose pose is farther than this from its
  lattice point, and the belief update rejects one farther than this outside the geofence. It lies
  above the daemon's step rule because the vehicle keeps wandering while the scan is taken.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.math.cache import SharedCache
from planner.math.grid import Grid
from planner.math.radar import Pose

#: One move (the lattice pitch).
STEP_M = 1.0
#: The moves in the lexicographic tie-break order, and their lattice index offsets.
MOVE_NAMES = ("+x", "-x", "+y", "-y")
MOVE_OFFSETS: tuple[tuple[int, int], ...] = ((1, 0), (-1, 0), (0, 1), (0, -1))
#: Index of the "stay" action (hover, or the fallback when no move is admissible).
HOVER_INDEX = 4
ACTION_NAMES = (*MOVE_NAMES, "hover")
#: The moves in metres (grid frame).
ACTIONS: tuple[tuple[float, float], ...] = tuple((i * STEP_M, j * STEP_M) for i, j in MOVE_OFFSETS)
HOVER: tuple[float, float] = (0.0, 0.0)

#: Settle and snap rule (see the module docstring).
VEHICLE_SETTLE_TOL_M = 0.02
DETECTOR_SETTLE_TOL_M = 0.05
SETTLE_ALT_TOL_M = 0.10
SNAP_TOL_M = 0.10
SETTLE_TOL_M = 0.75
SETTLE_TOL_MAX_M = 0.8
SCAN_POSE_TOL_M = 0.9


def action_set(hover: bool = False) -> tuple[tuple[float, float], ...]:
    """The actions in metres: the four moves, then hover if enabled."""
    return (*ACTIONS, HOVER) if hover else ACTIONS


def action_offsets(hover: bool = False) -> tuple[tuple[int, int], ...]:
    """The actions as lattice index offsets, in the order of ``action_set``."""
    return (*MOVE_OFFSETS, (0, 0)) if hover else MOVE_OFFSETS


def destination(position_m: tuple[float, float], action: int) -> tuple[float, float]:
    """Where ``action`` (an index into ``action_set(True)``) leads from ``position_m``."""
    dx, dy = action_set(True)[action]
    return (position_m[0] + dx, position_m[1] + dy)


# --- the lattice: indices <-> metres -----------------------------------------------------------
@dataclass(frozen=True)
class Lattice:
    """The lattice ``(start_x + i * step, start_y + j * step)`` in the grid frame."""

    start_x_m: float
    start_y_m: float
    step_m: float = STEP_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_x_m) and math.isfinite(self.start_y_m)):
            raise ValueError(f"lattice start ({self.start_x_m}, {self.start_y_m}) is not finite")
        if not (math.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"lattice step_m must be > 0, got {self.step_m!r}")

    def index(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Integer coordinates of the nearest lattice point."""
        return (
            int(round((x_m - self.start_x_m) / self.step_m)),
            int(round((y_m - self.start_y_m) / self.step_m)),
        )

    def point(self, i: int, j: int) -> tuple[float, float]:
        return (self.start_x_m + i * self.step_m, self.start_y_m + j * self.step_m)

    def nearest(self, x_m: float, y_m: float) -> tuple[float, float]:
        return self.point(*self.index(x_m, y_m))

    def distance_m(self, x_m: float, y_m: float) -> float:
        """Horizontal distance to the nearest lattice point."""
        px, py = self.nearest(x_m, y_m)
        return math.hypot(x_m - px, y_m - py)

    def snap(self, x_m: float, y_m: float, tol_m: float = SNAP_TOL_M) -> tuple[float, float, bool]:
        """``(x, y, snapped)``: the nearest lattice point if within ``tol_m``, else the input."""
        px, py = self.nearest(x_m, y_m)
        if math.hypot(x_m - px, y_m - py) <= tol_m:
            return px, py, True
        return x_m, y_m, False

    def snap_pose(self, pose: Pose, tol_m: float = SNAP_TOL_M) -> Pose:
        x, y, _ = self.snap(pose.x_m, pose.y_m, tol_m)
        return Pose(x, y, pose.yaw_rad)

    def index_bounds(self, grid: Grid) -> tuple[int, int, int, int]:
        """``(i_lo, i_hi, j_lo, j_hi)``: the index range of the lattice points inside the geofence."""
        x0, y0, s = self.start_x_m, self.start_y_m, self.step_m
        return (
            math.ceil((grid.x_min_m - x0) / s - 1e-9),
            math.floor((grid.x_max_m - x0) / s + 1e-9),
            math.ceil((grid.y_min_m - y0) / s - 1e-9),
            math.floor((grid.y_max_m - y0) / s + 1e-9),
        )


# --- the move rule (E.1): scalar and vectorised -------------------------------------------------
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


def cell_free(grid: Grid, occupied: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Per point: inside the geofence and its cell free in ``occupied`` (the grid's shape, or flat)."""
    occ = np.asarray(occupied, dtype=bool).reshape(-1)
    out: np.ndarray = inside(grid, xs, ys) & ~occ[cell_flat(grid, xs, ys)]
    return out


def cell_free_at(grid: Grid, occupied_flat: np.ndarray, x_m: float, y_m: float) -> bool:
    """Scalar ``cell_free`` of one point (``occupied_flat``: the map as flat bools): the same
    geofence test with ``tol_m`` = 1e-9 and the same cell index (``cell_flat``)."""
    tol_m = 1e-9
    if not (
        grid.x_min_m - tol_m <= x_m <= grid.x_max_m + tol_m
        and grid.y_min_m - tol_m <= y_m <= grid.y_max_m + tol_m
    ):
        return False
    ix = min(max(math.floor((x_m - grid.x_min_m) / grid.cell_m + 0.5), 0), grid.nx - 1)
    iy = min(max(math.floor((y_m - grid.y_min_m) / grid.cell_m + 0.5), 0), grid.ny - 1)
    return not occupied_flat[ix * grid.ny + iy]


def passed_fractions(cell_m: float, dx_m: float, dy_m: float) -> np.ndarray:
    """Fractions of a move at which it passes a cell centre, ending with 1 (the destination)."""
    n = max(1, int(round(max(abs(dx_m), abs(dy_m)) / cell_m)))
    return np.arange(1, n + 1) / n


def move_admissible(
    grid: Grid, occupied: np.ndarray, x_m: float, y_m: float, dx_m: float, dy_m: float
) -> bool:
    """One move: destination and every cell passed on the way free and inside the area (E.1).

    With 0.5 m cells that is the destination and the intermediate cell half-way (the paper's rule);
    with finer cells every cell centre along the move is checked. Hover needs a free cell.
    """
    occ = np.asarray(occupied, dtype=bool).reshape(-1)
    n = max(1, int(round(max(abs(dx_m), abs(dy_m)) / grid.cell_m)))  # as passed_fractions
    return all(cell_free_at(grid, occ, x_m + (k / n) * dx_m, y_m + (k / n) * dy_m) for k in range(1, n + 1))


def admissible_mask(
    grid: Grid, occupied: np.ndarray, x_m: float, y_m: float, hover: bool = False
) -> np.ndarray:
    """Boolean mask over ``action_set(hover)`` at one point (scalar rule, move by move)."""
    occ = np.asarray(occupied, dtype=bool).reshape(-1)
    return np.array(
        [move_admissible(grid, occ, x_m, y_m, dx, dy) for dx, dy in action_set(hover)], dtype=bool
    )


def admissible(
    grid: Grid, occupied: np.ndarray, xs: np.ndarray, ys: np.ndarray, hover: bool = False
) -> np.ndarray:
    """(P, A) mask: move a from (xs[p], ys[p]) is admissible (vectorised ``move_admissible``)."""
    occ = np.asarray(occupied, dtype=bool).reshape(-1)
    d = np.array(action_set(hover), dtype=float)
    dx, dy = d[:, 0][None, :], d[:, 1][None, :]
    x, y = np.asarray(xs, dtype=float)[:, None], np.asarray(ys, dtype=float)[:, None]
    out: np.ndarray = np.ones(np.broadcast_shapes(x.shape, dx.shape), dtype=bool)
    for f in passed_fractions(grid.cell_m, STEP_M, 0.0):
        out &= cell_free(grid, occ, x + f * dx, y + f * dy)
    return out


def first_moves(
    grid: Grid, occupied: np.ndarray, x_m: float, y_m: float, hover: bool, proximity: np.ndarray
) -> np.ndarray:
    """Admissible first moves over ``action_set(hover)``: the proximity verdict (the true map) AND the
    map ``occupied`` AND the geofence. ``proximity`` has one entry per move (4) or per action; with
    four and hover enabled, hovering in the current cell is free as far as the sensor is concerned."""
    prox = np.asarray(proximity)
    n = len(action_set(hover))
    if prox.ndim != 1 or len(prox) not in (len(ACTIONS), n):
        raise ValueError(f"proximity must have one entry per move ({n}), got shape {prox.shape}")
    prox = prox.astype(bool)
    if len(prox) < n:
        prox = np.append(prox, True)
    out: np.ndarray = prox & admissible_mask(grid, occupied, x_m, y_m, hover)  # the scalar rule, one point
    return out


# --- the lattice as a graph (policies) ------------------------------------------------------------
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
    steps = action_offsets(hover)
    nb = np.array([[index.get((i + a, j + b), -1) for a, b in steps] for i, j in offs], dtype=np.int64)
    arr = np.array(offs, dtype=np.int64)
    arr.setflags(write=False)
    nb.setflags(write=False)
    dist = np.abs(arr).sum(axis=1)
    dist.setflags(write=False)
    return Ball(arr, nb, dist)


@dataclass(frozen=True)
class LatticeMap:
    """All UAV lattice points of the area around an anchor point, with MAP-map admissibility."""

    xs: np.ndarray
    ys: np.ndarray
    ij: np.ndarray  # (N, 2) integer offsets from the anchor
    neighbours: np.ndarray  # (N, 4) index of the neighbour, -1 if the move is not admissible
    index: dict[tuple[int, int], int]


def lattice_map(grid: Grid, occupied: np.ndarray, anchor_m: tuple[float, float]) -> LatticeMap:
    xs, ys, ij, index, nb_all = _lattice_geometry(grid, anchor_m)
    adm = admissible(grid, occupied, xs, ys, hover=False)
    nb: np.ndarray = np.where(adm, nb_all, -1)
    return LatticeMap(xs, ys, ij, nb, index)


_LatticeGeometry = tuple[np.ndarray, np.ndarray, np.ndarray, dict[tuple[int, int], int], np.ndarray]
#: the belief-free part of ``lattice_map`` per (grid, exact anchor), shared by every policy of the process
_LATTICE_GEOMETRY: SharedCache[tuple[Grid, float, float], _LatticeGeometry] = SharedCache(32)


def _lattice_geometry(grid: Grid, anchor_m: tuple[float, float]) -> _LatticeGeometry:
    """(xs, ys, ij, index, neighbour of each point by each move or -1): read-only, cached."""

    def compute() -> _LatticeGeometry:
        i_lo, i_hi, j_lo, j_hi = Lattice(*anchor_m).index_bounds(grid)
        x0, y0 = anchor_m
        ii, jj = np.meshgrid(np.arange(i_lo, i_hi + 1), np.arange(j_lo, j_hi + 1), indexing="ij")
        ij = np.stack([ii.ravel(), jj.ravel()], axis=1)
        xs, ys = x0 + ij[:, 0] * STEP_M, y0 + ij[:, 1] * STEP_M
        index = {(int(i), int(j)): k for k, (i, j) in enumerate(ij)}
        nb_all = np.array(
            [[index.get((int(i) + di, int(j) + dj), -1) for di, dj in MOVE_OFFSETS] for i, j in ij],
            dtype=np.int64,
        ).reshape(len(ij), len(MOVE_OFFSETS))
        for a in (xs, ys, ij, nb_all):
            a.setflags(write=False)
        return xs, ys, ij, index, nb_all

    return _LATTICE_GEOMETRY.get_or_compute((grid, float(anchor_m[0]), float(anchor_m[1])), compute)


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
    for a, (di, dj) in enumerate(MOVE_OFFSETS):
        if not root_mask[a]:
            continue
        nb = lat.neighbours[start, a]
        if nb < 0:
            # the proximity sensor may allow a move the MAP map forbids: follow the sensor
            i, j = lat.ij[start]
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
        for a in range(len(MOVE_OFFSETS)):
            nb = int(lat.neighbours[node, a])
            if nb >= 0 and nb not in first:
                first[nb] = first[node]
                queue.append(nb)
    return None
