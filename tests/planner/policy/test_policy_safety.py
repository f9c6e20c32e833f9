"""No policy ever enters an occupied cell or leaves the area, over >= 500 seeded random worlds."""

from __future__ import annotations

import numpy as np
import pytest

from planner.math.lattice import move_admissible
from sim.offline import run_episode
from tests.policy_helpers import random_world, world_mission

N_WORLDS = 500
CHUNKS = 8  # parallel workers share the chunks out; fine enough that none runs on alone at the end
POLICIES = ("lookahead", "greedy", "sweep", "random", "frontier", "fixed:T2")


def _chunk(chunk: int) -> list[str]:
    """Fly every policy in the worlds of this chunk; return the violations found."""
    problems = []
    for seed in range(chunk, N_WORLDS, CHUNKS):
        world, start = random_world(seed)
        rng = np.random.default_rng(seed)
        policy = {
            "horizon": int(rng.integers(1, 4)),
            "hover": bool(rng.random() < 0.3),
            "epsilon": bool(rng.random() < 0.3),
        }
        mission = world_mission(world, start, policy, steps=8)
        truth = world.occupancy()
        grid = world.grid
        for name in POLICIES:
            res = run_episode(mission, world, seed, name)
            prev = mission.start_m
            for r in res.steps:
                x, y = r["position_m"]
                moved = (x, y) != tuple(prev)
                if not grid.contains(x, y):
                    problems.append(f"world {seed} {name} step {r['step']}: left the area at {(x, y)}")
                elif world.is_blocked(x, y) or (
                    moved and not move_admissible(grid, truth, *prev, x - prev[0], y - prev[1])
                ):
                    problems.append(
                        f"world {seed} {name} step {r['step']}: entered an occupied cell {prev}->{(x, y)}"
                    )
                if r["collision"]:
                    problems.append(f"world {seed} {name} step {r['step']}: collision flagged")
                prev = (x, y)
    return problems


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_no_collision_and_geofence(chunk: int) -> None:
    """One chunk per test: the parallel workers of ``make test`` share the chunks out."""
    assert _chunk(chunk) == []
