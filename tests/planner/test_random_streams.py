"""The reproducibility contract (planner/random_streams.py): stream ids, the step -1 and on-demand
streams, and the radar plugin measuring with the very generators of the offline simulator."""

from __future__ import annotations

import numpy as np
import pytest

from planner.agent import Agent
from planner.math.occupancy import Scan
from planner.math.radar import Pose
from planner.protocol.frames import MissionFrame
from planner.random_streams import (
    INITIAL_STREAM_OFFSET,
    ON_DEMAND_STREAM_OFFSET,
    STREAM_DETECTOR,
    STREAM_EPSILON,
    STREAM_POLICY,
    STREAM_RADAR,
    STREAM_WORLD_TARGET,
    measurement_rngs,
    on_demand_rngs,
    step_rng,
    world_target_rng,
)
from sim.offline import load_sim_mission, run_episode
from sim.radar_outbox import ZenohOutbox
from sim.radar_plugin import RadarPlugin
from sim.settle import VehiclePose
from tests.paths import REPO_ROOT
from tests.zenoh_helpers import zenoh_client, zenoh_router

MISSIONS = REPO_ROOT / "missions"


def draws(rng: np.random.Generator) -> list[float]:
    return rng.random(4).tolist()


def test_stream_ids_are_fixed() -> None:
    """Every seed reproduces the numbers of earlier releases: the ids never change."""
    assert (STREAM_RADAR, STREAM_DETECTOR, STREAM_EPSILON, STREAM_POLICY) == (1, 2, 3, 4)
    assert STREAM_WORLD_TARGET == 5 and draws(world_target_rng(9)) == draws(step_rng(9, 5, 0))
    assert (INITIAL_STREAM_OFFSET, ON_DEMAND_STREAM_OFFSET) == (1000, 2000)
    assert draws(step_rng(7, 1, 3)) == draws(np.random.default_rng([7, 1, 3]))


def test_measurement_rngs_per_step() -> None:
    for seed, k in ((0, 0), (5, 12), (2**32 - 1, 3)):
        r, d = measurement_rngs(seed, k)
        assert draws(r) == draws(step_rng(seed, STREAM_RADAR, k))
        assert draws(d) == draws(step_rng(seed, STREAM_DETECTOR, k))
    r, d = measurement_rngs(5, -1)
    assert draws(r) == draws(step_rng(5, STREAM_RADAR + 1000, 0))
    assert draws(d) == draws(step_rng(5, STREAM_DETECTOR + 1000, 0))
    r, d = on_demand_rngs(5, 2)
    assert draws(r) == draws(step_rng(5, STREAM_RADAR + 2000, 2))
    assert draws(d) == draws(step_rng(5, STREAM_DETECTOR + 2000, 2))
    assert draws(measurement_rngs(5, 0).radar) != draws(measurement_rngs(5, -1).radar)
    with pytest.raises(ValueError, match="step"):
        measurement_rngs(5, -2)


def test_plugin_measures_what_the_offline_simulator_measures() -> None:
    """The plugin's scan of (seed, step) at a lattice point is the offline measurement there, bit for bit:
    an agent fed with the plugin's scans (initial scan included) ends with the offline episode's belief."""
    mission, world = load_sim_mission(MISSIONS / "paper-10x10-t1-eps.yaml")
    mission = mission.model_copy(update={"policy": mission.policy.model_copy(update={"initial_scan": True})})
    seed = 5
    res = run_episode(mission, world, seed)
    frame = MissionFrame(origin_n_m=10.0, origin_e_m=-5.0, altitude_m=mission.altitude_m)
    with zenoh_router() as endpoint, zenoh_client(endpoint) as session:
        plugin = RadarPlugin(
            ZenohOutbox(session, "uav1"),
            world=world,
            radar=mission.radar,
            seed=seed,
            frame=frame,
            start_xy=mission.start_m,
        )
        agent = Agent(mission, seed)
        proximity: np.ndarray | None = None
        for rec in res.records:
            if rec["step"] >= 0:
                assert proximity is not None
                agent.apply(agent.decide(proximity))
            x, y = agent.position_m
            assert [x, y] == rec["position_m"]
            msg = plugin.make_scan(rec["step"], VehiclePose(1.0 + rec["step"], frame.grid_to_ned(x, y)))
            assert msg.detector.statistic == rec["detector_statistic"]
            proximity = np.array(msg.proximity_free)
            scan = Scan(msg.energy_j, Pose(x, y))
            out = (
                agent.observe_initial(scan, msg.detector.statistic)
                if rec["step"] < 0
                else agent.observe(scan, msg.detector.statistic)
            )
            assert out.entropy_nats == rec["entropy_nats"]
    assert np.array_equal(agent.belief.logodds, res.belief.logodds)
    assert [r["step"] for r in res.records] == list(range(-1, mission.steps))


def test_plugin_of_a_world_that_draws_its_target_measures_the_episodes_target() -> None:
    """A world with ``target_draw``: the plugin of seed S detects the target drawn for S, as the offline
    episode of S does (the detector statistic of every step is the episode's)."""
    mission, world = load_sim_mission(MISSIONS / "scenarios" / "warehouse-drawn-target.yaml")
    mission = mission.model_copy(update={"steps": 12})
    seed = 3  # the target drawn for seed 3 is (0, 16): in view of the west aisle the look-ahead flies
    res = run_episode(mission, world, seed)
    assert res.target_m == (0.0, 16.0) and max(r["true_pd"] for r in res.records) > 0.5
    frame = MissionFrame(altitude_m=mission.altitude_m)
    with zenoh_router() as endpoint, zenoh_client(endpoint) as session:
        plugin = RadarPlugin(
            ZenohOutbox(session, "uav1"), world=world, radar=mission.radar, seed=seed, frame=frame
        )
        assert plugin.world.target == world.for_seed(seed).target
        for rec in res.records:
            x, y = rec["position_m"]
            msg = plugin.make_scan(rec["step"], VehiclePose(1.0 + rec["step"], frame.grid_to_ned(x, y)))
            assert msg.detector.statistic == rec["detector_statistic"], rec["step"]
