"""A world whose target is drawn per episode (``target_draw``, sim/world.py): the draw is a free cell
of the region, uniform, fixed by the seed alone, and every consumer of the true world flies the drawn
world of its seed (the offline episode, the Gymnasium environment, the radar's sensors)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.math.radar import RadarConfig
from planner.validation import ConfigError
from sim.gym_env import MissionEnv
from sim.offline import load_sim_mission, run_episode
from sim.sensors import WorldSensors
from sim.world import World, load_world
from tests.paths import REPO_ROOT

SCENARIO = REPO_ROOT / "missions" / "scenarios" / "warehouse-drawn-target.yaml"


def test_each_seed_draws_a_free_cell_of_the_region_and_the_same_one_every_time() -> None:
    world = load_world("warehouse-drawn-target")
    d = world.target_draw
    assert d is not None and world.target is None
    occ = world.occupancy()
    seen = set()
    for seed in range(200):
        t = world.for_seed(seed).target
        assert t is not None and world.for_seed(seed).target == t  # the seed alone fixes it
        assert d.x_m[0] <= t.x_m <= d.x_m[1] and d.y_m[0] <= t.y_m <= d.y_m[1]
        assert not world.is_blocked(t.x_m, t.y_m) and not occ[world._cell(t.x_m, t.y_m)]
        seen.add((t.x_m, t.y_m))
    assert len(seen) > 100  # 200 draws over 230 cells: far from one point
    assert world.for_seed(0).target_draw is None and world.for_seed(0).objects == world.objects


def test_the_draw_is_uniform_over_the_free_cells() -> None:
    """Pearson's chi-square of 23,000 draws (seeds 0..22,999) over the 230 free cells of the back half,
    229 degrees of freedom: below mean + 3 sigma = 229 + 3 sqrt(458) = 293."""
    world = load_world("warehouse-drawn-target")
    cells = world.target_draw_cells()
    assert len(cells) == 230  # 23 x 12 cells of y >= 11 minus the shelving and pallet cells there
    index = {(float(x), float(y)): i for i, (x, y) in enumerate(cells)}
    counts = np.zeros(len(cells))
    for seed in range(23_000):
        t = world.for_seed(seed).target
        assert t is not None
        counts[index[(t.x_m, t.y_m)]] += 1
    expected = counts.sum() / len(cells)
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 229 + 3 * np.sqrt(2 * 229), chi2


def test_a_world_gives_a_point_or_a_region_and_the_region_must_hold_a_free_cell() -> None:
    base = load_world("warehouse").model_dump()
    with pytest.raises(ValueError, match="target and target_draw: give one"):
        World.model_validate({**base, "target_draw": {"x_m": [0.0, 22.0], "y_m": [11.0, 22.0]}})
    inside_shelving = {"x_m": [5.0, 6.0], "y_m": [4.0, 16.0]}
    no_free = r"target_draw x_m=\[5.0, 6.0\] y_m=\[4.0, 16.0\] holds no free cell"
    with pytest.raises(ValueError, match=no_free):
        World.model_validate({**base, "target": None, "target_draw": inside_shelving})


def test_a_world_file_with_both_is_refused_naming_the_fields(tmp_path: Path) -> None:
    src = (REPO_ROOT / "missions" / "worlds" / "warehouse.yaml").read_text()
    bad = tmp_path / "both.yaml"
    bad.write_text(src + "target_draw: {x_m: [0.0, 22.0], y_m: [11.0, 22.0]}\n")
    with pytest.raises(ConfigError, match="target and target_draw"):
        load_world(bad)


def test_the_sensors_refuse_a_world_whose_target_is_not_drawn_yet() -> None:
    world = load_world("warehouse-drawn-target")
    with pytest.raises(ValueError, match="draws its target per episode: pass world.for_seed"):
        WorldSensors(world, RadarConfig(array="10x10"))


def test_an_episode_flies_the_drawn_world_of_its_seed() -> None:
    """run_episode(seed) equals the episode in the world resolved for that seed, and it is scored
    against that seed's target; the Gymnasium environment's reset(seed) flies the same world."""
    mission, world = load_sim_mission(SCENARIO)
    short = mission.model_copy(update={"steps": 4})
    for seed in (3, 8):
        drawn = world.for_seed(seed)
        assert drawn.target is not None
        res = run_episode(short, world, seed, "greedy")
        same = run_episode(short, drawn, seed, "greedy")
        assert res.target_m == (drawn.target.x_m, drawn.target.y_m) == same.target_m
        timing = ("mean_decision_time_s", "max_decision_time_s")  # wall clock: not part of the episode
        assert {k: v for k, v in res.metrics.items() if k not in timing} == {
            k: v for k, v in same.metrics.items() if k not in timing
        }
        env = MissionEnv(mission, world, steps=4)
        env.reset(seed=seed)
        assert env.world.target == drawn.target and env.sensors.world.target == drawn.target
    assert world.for_seed(3).target != world.for_seed(8).target
