"""Mapping along a fixed trajectory with the true world (the paper's Fig. 4 experiment, docs/model.md B)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.math.occupancy import OccupancyGrid
from planner.math.radar import Pose, RadarConfig
from planner.random_streams import STREAM_RADAR, step_rng
from sim.sensors import WorldSensors
from sim.world import World


@dataclass(frozen=True)
class MapMetrics:
    """Map quality against the truth; errors use the MAP map (b > 0.5 occupied)."""

    error_rate_observed: float
    error_rate_all: float
    entropy_nats: float
    n_observed: int

    @staticmethod
    def of(belief: OccupancyGrid, truth: np.ndarray) -> MapMetrics:
        wrong = belief.map_hat() != truth
        obs = belief.observed
        return MapMetrics(
            error_rate_observed=float(wrong[obs].mean()) if obs.any() else 0.0,
            error_rate_all=float(wrong.mean()),
            entropy_nats=belief.entropy(),
            n_observed=int(obs.sum()),
        )


def map_along(
    world: World,
    radar: RadarConfig,
    positions_m: list[tuple[float, float]],
    seed: int,
    paper_form: bool = False,
    explain_away: bool = False,
) -> OccupancyGrid:
    """Scan at every position in turn (step k uses the radar stream of (seed, k)) and return the belief."""
    sensors = WorldSensors(world.for_seed(seed), radar)
    belief = OccupancyGrid(world.grid, radar, paper_form=paper_form, explain_away=explain_away)
    for k, (x, y) in enumerate(positions_m):
        belief.update(sensors.scan(Pose(x, y), step_rng(seed, STREAM_RADAR, k)))
    return belief
