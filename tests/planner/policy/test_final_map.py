"""The final map of docs/model.md E.12: the settled step and the hand-over to frontier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.math.occupancy import OccupancyGrid
from planner.mission_policy import build_policy, reward_model
from planner.policy.base import PolicyInput
from planner.policy.baselines import Frontier
from planner.policy.config import DEFAULT_FINAL_MAP_TOLERANCE, lookahead_preset
from planner.policy.final_map import FinalMap, detection_left, settled_step
from planner.policy.lookahead import Lookahead
from sim.offline import load_sim_mission, run_episode
from tests.paths import REPO_ROOT
from tests.policy_helpers import random_case

SCENARIOS = REPO_ROOT / "missions" / "scenarios"


@pytest.mark.parametrize("steps", [1, 13, 40, 75, 200])
@pytest.mark.parametrize("gamma", [0.5, 0.89, 0.99, 1.0])
@pytest.mark.parametrize("w_d", [0.1, 1.0, 3.0])
@pytest.mark.parametrize("tolerance", [1e-3, 0.01, 0.5])
def test_settled_step_is_the_first_step_within_the_tolerance(
    steps: int, gamma: float, w_d: float, tolerance: float
) -> None:
    k = settled_step(steps, gamma, w_d, tolerance)
    assert 0 <= k <= steps
    assert detection_left(k, steps, gamma, w_d) <= tolerance
    assert k == 0 or detection_left(k - 1, steps, gamma, w_d) > tolerance
    closed = w_d * (steps - k if gamma == 1.0 else (gamma**k - gamma**steps) / (1.0 - gamma))
    assert math.isclose(detection_left(k, steps, gamma, w_d), closed, rel_tol=1e-9, abs_tol=1e-12)


def test_the_short_missions_never_settle() -> None:
    """T_M <= 21 (the paper's 13 steps, the small held-out worlds): the default never hands over."""
    for steps in (13, 19, 21):
        assert settled_step(steps, 0.89, 1.0, DEFAULT_FINAL_MAP_TOLERANCE) == steps
    assert settled_step(75, 0.89, 1.0, DEFAULT_FINAL_MAP_TOLERANCE) == 58


def _input(seed: int, step: int, steps: int) -> tuple[PolicyInput, Lookahead, Frontier]:
    case = random_case(seed)
    belief = OccupancyGrid(case.model.grid, case.model.radar, clamp=case.model.clamp)
    belief.logodds = case.logodds.copy()
    inp = PolicyInput(
        belief, case.position_m, case.mask(False), step, steps, (case.position_m,), np.random.default_rng(0)
    )
    return inp, Lookahead(case.model, horizon=3), Frontier(case.model, case.position_m)


def test_final_map_decides_with_the_lookahead_then_with_frontier() -> None:
    steps, differ = 40, 0
    for seed in range(12):
        inp, look, frontier = _input(seed, 0, steps)
        k_star = settled_step(steps, 0.89, look.model.reward_cfg.w_d, 0.01)
        policy = FinalMap(look, frontier, 0.89, 0.01)
        assert [policy.settled(k, steps) for k in range(steps)] == [k >= k_star for k in range(steps)]
        for k in {max(k_star - 1, 0), k_star}:
            at_k = PolicyInput(**{**inp.__dict__, "step": k})
            assert policy.choose(at_k) == (frontier if k >= k_star else look).choose(at_k)
        differ += look.choose(inp).action != frontier.choose(inp).action
    assert differ > 0  # the hand-over changes some decisions (else the test shows nothing)


def test_the_default_preset_hands_over_and_the_paper_does_not() -> None:
    mission, _ = load_sim_mission(SCENARIOS / "occluded-target.yaml")
    for cfg, kind in (
        (lookahead_preset("default", epsilon=False), FinalMap),
        (lookahead_preset("paper", epsilon=False), Lookahead),
    ):
        m = mission.model_copy(update={"policy": cfg})
        assert type(build_policy(m, reward_model(m))) is kind
    assert lookahead_preset("paper", epsilon=False).final_map_tolerance is None


def test_an_episode_is_the_lookahead_until_the_settled_step() -> None:
    """occluded-target flown for 60 steps: the look-ahead's decisions (a tree of nodes) up to the settled
    step, on the positions of the look-ahead without the hand-over; frontier's from it on (no Q, or
    its one-step greedy fallback once no frontier is left in the 10 x 10 m room)."""
    mission, world = load_sim_mission(SCENARIOS / "occluded-target.yaml")
    mission = mission.model_copy(update={"steps": 60})
    cfg = lookahead_preset("default", epsilon=False)
    k_star = settled_step(60, cfg.gamma, cfg.reward.w_d, DEFAULT_FINAL_MAP_TOLERANCE)
    assert 0 < k_star < 60
    handed = run_episode(mission, world, 3, cfg)
    alone = run_episode(mission, world, 3, cfg.model_copy(update={"final_map_tolerance": None}))
    steps = [r for r in handed.records if r["step"] >= 0]
    assert all(r["q"] is not None and r["n_evaluated"] > 4 for r in steps[:k_star])
    assert all(r["q"] is None or r["n_evaluated"] <= 4 for r in steps[k_star:])
    assert handed.positions_m[:k_star] == alone.positions_m[:k_star]
    assert handed.positions_m != alone.positions_m
