"""Baseline policies with the look-ahead's interface: greedy, sweep, random, frontier, fixed.

All obey the same first-move mask (proximity verdict AND geofence) and return ``HOVER_INDEX`` only
when they must stay (nothing admissible, or a fixed move that is blocked).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from planner.math.grid import Grid
from planner.math.lattice import (
    HOVER_INDEX,
    STEP_M,
    Lattice,
    LatticeMap,
    bfs_first_move,
    cell_flat,
    destination,
    lattice_map,
)
from planner.policy.base import Choice, Policy, PolicyInput, hover_choice, q_moves_of
from planner.policy.rewards import RewardModel, choose_first_within
from planner.trajectory import Trajectory


class Greedy(Policy):
    """One-step reward (= look-ahead with T_H = 1), computed with the dense reference model."""

    name = "greedy"

    def choose(self, inp: PolicyInput) -> Choice:
        if not inp.mask.any():
            return hover_choice()
        lo = inp.belief.logodds
        h0 = self.model.entropy(lo)
        q = np.full(len(inp.mask), -math.inf)
        for i in np.flatnonzero(inp.mask):
            p = self.model.position(*destination(inp.position_m, int(i)))
            h = self.model.predicted_entropy(lo, [p])
            q[i] = float(self.model.reward(h, h0, self.model.planned_detection([p], lo, inp.target)[0]))
        best = choose_first_within(q)
        return Choice(best, float(q[best]), int(inp.mask.sum()), q_moves_of(q.tolist()))


class RandomPolicy(Policy):
    """Uniform over the admissible first moves (the agent's seeded per-step generator)."""

    name = "random"

    def choose(self, inp: PolicyInput) -> Choice:
        ok = np.flatnonzero(inp.mask)
        if len(ok) == 0:
            return hover_choice()
        return Choice(int(ok[inp.rng.integers(len(ok))]), None, 0)


class Fixed(Policy):
    """Move k of a trajectory file at step k; stays when that move is blocked or the list has ended."""

    name = "fixed"

    def __init__(self, model: RewardModel, trajectory: Trajectory, hover: bool = False) -> None:
        super().__init__(model, hover)
        self.moves = trajectory.action_indices()

    def choose(self, inp: PolicyInput) -> Choice:
        if inp.step >= len(self.moves):
            return hover_choice()
        a = self.moves[inp.step]
        if a == HOVER_INDEX or a >= len(inp.mask) or not inp.mask[a]:
            return hover_choice()
        return Choice(a, None, 0)


def _first_move_to(lat: LatticeMap, here: int, mask: np.ndarray, goal: int) -> int | None:
    found = bfs_first_move(lat, here, mask, lambda n: n == goal)
    return None if found is None else found[0]


@lru_cache(maxsize=64)
def sweep_waypoints(grid: Grid, start_m: tuple[float, float], lane_steps: int) -> tuple[tuple[int, int], ...]:
    """Boustrophedon lane corners over the UAV lattice, as integer offsets from the start.

    Lanes run along x, ``lane_steps`` moves apart: first the start lane and the lanes towards +y,
    then those towards -y; each lane is flown to the far x end and back, starting towards the
    farther x boundary.
    """
    i_lo, i_hi, j_lo, j_hi = Lattice(*start_m).index_bounds(grid)
    lanes = list(range(0, j_hi + 1, lane_steps)) + list(range(-lane_steps, j_lo - 1, -lane_steps))
    far, near = (i_hi, i_lo) if i_hi >= -i_lo else (i_lo, i_hi)
    out = [(far, 0)]
    end = far
    for j in lanes[1:]:
        out.append((end, j))
        end = near if end == far else far
        out.append((end, j))
    return tuple(out)


def sweep_path(grid: Grid, start_m: tuple[float, float], lane_steps: int) -> tuple[tuple[int, int], ...]:
    """The boustrophedon as consecutive lattice points (offsets from the start, the start first)."""
    pts = [(0, 0)]
    for wx, wy in sweep_waypoints(grid, start_m, lane_steps):
        x, y = pts[-1]
        while (x, y) != (wx, wy):
            if x != wx:
                x += 1 if wx > x else -1
            else:
                y += 1 if wy > y else -1
            pts.append((x, y))
    return tuple(pts)


class Sweep(Policy):
    """Boustrophedon over the UAV lattice, flown point by point with shortest-path detours.

    The target is the first point of the sweep path after the progress point that is not occupied
    on the MAP map and can be reached (BFS on the MAP map, first move on the proximity verdict);
    progress is the furthest path point visited, found from the position history (looking at most
    ``WINDOW`` points ahead), so the policy is stateless and a restored agent continues the same
    sweep. At the end the path is flown backwards, and so on.
    """

    name = "sweep"
    WINDOW = 6

    def __init__(
        self, model: RewardModel, start_m: tuple[float, float], lane_steps: int = 3, hover: bool = False
    ):
        super().__init__(model, hover)
        self.start_m = start_m
        self.lattice = Lattice(*start_m)
        self.path = sweep_path(model.grid, start_m, lane_steps)

    def point(self, i: int) -> tuple[int, int]:
        """Point ``i`` of the path flown forwards, backwards, forwards ..."""
        n = len(self.path)
        if n == 1:
            return self.path[0]
        r = i % (2 * n - 2)
        return self.path[r] if r < n else self.path[2 * n - 2 - r]

    def progress(self, history_m: tuple[tuple[float, float], ...]) -> int:
        ptr = 0
        for p in history_m[1:]:
            off = self.lattice.index(*p)
            for i in range(ptr + 1, ptr + 1 + self.WINDOW):
                if self.point(i) == off:
                    ptr = i
                    break
        return ptr

    def choose(self, inp: PolicyInput) -> Choice:
        if not inp.mask.any():
            return hover_choice()
        occ = inp.belief.map_hat()
        lat = lattice_map(self.model.grid, occ, self.start_m)
        here = lat.index[self.lattice.index(*inp.position_m)]
        ptr = self.progress(inp.history_m)
        for i in range(ptr + 1, ptr + 2 * len(self.path)):
            goal = lat.index.get(self.point(i))
            if goal is None or goal == here:
                continue
            if occ[self.model.grid.index(float(lat.xs[goal]), float(lat.ys[goal]))]:
                continue
            a = _first_move_to(lat, here, inp.mask[:4], goal)
            if a is not None:
                return Choice(a, None, 0)
        return Choice(int(np.flatnonzero(inp.mask)[0]), None, 0)


class Frontier(Policy):
    """Go to the nearest lattice point bordering unknown space (explore_lite style).

    Unknown cell: b in (u, 1 - u). Frontier cell: known, free on the MAP map, 4-adjacent to an
    unknown cell. A lattice point is a frontier point when a frontier cell lies within half a move
    of it (its own 1 m square). Nearest = fewest moves (BFS on the MAP map, first move on the
    proximity verdict, lexicographic ties); without any reachable frontier it moves greedily.
    """

    name = "frontier"

    def __init__(
        self, model: RewardModel, start_m: tuple[float, float], unknown: float = 0.2, hover: bool = False
    ):
        super().__init__(model, hover)
        self.start_m = start_m
        self.lattice = Lattice(*start_m)
        self.unknown_logodds = math.log((1.0 - unknown) / unknown)
        self.greedy = Greedy(model, hover)

    def frontier_cells(self, logodds: np.ndarray) -> np.ndarray:
        unknown = np.abs(logodds) < self.unknown_logodds
        free_known = ~unknown & (logodds <= 0.0)
        pad = np.pad(unknown, 1, constant_values=False)
        touch = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
        out: np.ndarray = free_known & touch
        return out

    def choose(self, inp: PolicyInput) -> Choice:
        if not inp.mask.any():
            return hover_choice()
        grid = self.model.grid
        fr = self.frontier_cells(inp.belief.logodds)
        half = int(round(STEP_M / grid.cell_m / 2))
        pad = np.pad(fr, half, constant_values=False)
        near = np.zeros_like(fr)
        for di in range(-half, half + 1):
            for dj in range(-half, half + 1):
                near |= pad[half + di : half + di + grid.nx, half + dj : half + dj + grid.ny]
        lat = lattice_map(grid, inp.belief.map_hat(), self.start_m)
        is_frontier = near.reshape(-1)[cell_flat(grid, lat.xs, lat.ys)]
        here = lat.index[self.lattice.index(*inp.position_m)]
        found = bfs_first_move(lat, here, inp.mask[:4], lambda n: bool(is_frontier[n]))
        if found is None:
            return self.greedy.choose(inp)
        return Choice(found[0], None, 0)


__all__ = ["Fixed", "Frontier", "Greedy", "RandomPolicy", "Sweep", "sweep_path", "sweep_waypoints"]
