"""The mission's reward model and policy, built from its mission file (docs/model.md D, E.2, E.8).

The composition of ``planner.policy`` with ``planner.mission``: which policy a mission names, with
which parameters, and one shared ``RewardModel`` (geometry caches) per distinct configuration.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from planner.math.detector import LinkBudget
from planner.math.grid import Grid
from planner.math.radar import RadarConfig
from planner.mission import Mission
from planner.policy.base import Policy
from planner.policy.baselines import Fixed, Frontier, Greedy, RandomPolicy, Sweep
from planner.policy.config import PolicyConfig, RewardConfig
from planner.policy.final_map import FinalMap
from planner.policy.lookahead import Lookahead
from planner.policy.rewards import RewardModel
from planner.trajectory import load_trajectory


@lru_cache(maxsize=16)
def _shared_model(
    grid: Grid,
    radar: RadarConfig,
    clamp: float,
    paper_form: bool,
    reward: RewardConfig,
    link: LinkBudget,
    pfa: float,
    target_m: tuple[float, float] | None,
    predicted: str,
    plugin: str,
    detection: str,
    target_points_m: tuple[tuple[float, float], ...] | None,
    los_prior: float | None,
) -> RewardModel:
    return RewardModel(
        grid,
        radar,
        clamp=clamp,
        paper_form=paper_form,
        reward=reward,
        link=link,
        pfa=pfa,
        target_m=target_m,
        predicted=predicted,
        plugin=plugin,
        detection=detection,
        target_points_m=None if target_points_m is None else np.asarray(target_points_m, dtype=float),
        los_prior=los_prior,
    )


def reward_model(mission: Mission) -> RewardModel:
    """The mission's reward model; its geometry caches are shared by the agents of one process."""
    p = mission.policy
    prior = mission.target_prior
    points = None if prior is None else tuple(map(tuple, prior.hypotheses(mission.grid)[0].tolist()))
    known = prior.at_m if prior is not None and prior.prior == "point" else None
    return _shared_model(
        mission.grid,
        mission.radar,
        mission.belief.clamp,
        mission.belief.paper_form,
        p.reward,
        mission.detector.link,
        mission.detector.pfa_target,
        known,
        p.predicted,
        p.plugin,
        p.detection,
        points,
        p.los_prior,
    )


def build_policy(mission: Mission, model: RewardModel, cfg: PolicyConfig | None = None) -> Policy:
    p = cfg or mission.policy
    if p.name == "lookahead":
        look = Lookahead(model, p.hover, p.horizon, p.gamma, p.truncate_horizon, p.search, p.prune)
        if p.final_map_tolerance is None:
            return look
        mapper = Frontier(model, mission.start_m, p.frontier_unknown, p.hover)
        return FinalMap(look, mapper, p.gamma, p.final_map_tolerance)
    if p.name == "greedy":
        return Greedy(model, p.hover)
    if p.name == "random":
        return RandomPolicy(model, p.hover)
    if p.name == "sweep":
        return Sweep(model, mission.start_m, p.sweep_lane_steps, p.hover)
    if p.name == "frontier":
        return Frontier(model, mission.start_m, p.frontier_unknown, p.hover)
    if p.trajectory is None:  # pragma: no cover - rejected by PolicyConfig
        raise ValueError("policy 'fixed' needs a trajectory")
    return Fixed(model, load_trajectory(p.trajectory), p.hover)
