"""Offline mission simulator (docs/model.md E.4): the planner's ``Agent`` against the true world, no I/O.

Step k (k = 0 .. T_M - 1): ``decide`` on the proximity verdict at the current point, ``apply``, then
measure at the point reached by move k: ``WorldSensors.measure(Pose(x, y), measurement_rngs(seed, k))``
(scan, detector statistic, and the proximity verdict of the next decision). With ``initial_scan`` the
start point is measured first, as step -1 (``measurement_rngs(seed, -1)``). The live radar plugin
measures with the same function and generators (``planner.random_streams``), so a live flight
reproduces these episodes.

Scoring (docs/policy-evaluation.md): every policy flown in a mission is scored with the mission's own
gamma and reward settings (its ``policy`` section), whatever the flown policy's preset plans with, so
the policies of one mission are compared on one metric. The detection term of step k is P_D with the
true LOS at p_k (C.3) when the world has a target; in a target-absent world it is the probability of
the correct decision "no target", 1 - P_FA at the step's threshold xi(P_FA*) (C.6).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.agent import Agent, epsilon
from planner.math.detector import detection_probability, threshold
from planner.math.lattice import move_admissible
from planner.math.occupancy import OccupancyGrid
from planner.math.radar import Pose, RadarConfig
from planner.mission import Mission, load_mission, resolve_trajectory
from planner.policy.config import POLICY_NAMES, PolicyConfig
from planner.random_streams import measurement_rngs
from planner.validation import ConfigError
from sim.mapping import MapMetrics
from sim.sensors import Detection, Measurement, WorldSensors
from sim.world import World, check_world, load_world

__all__ = [
    "EpisodeResult",
    "check_world",
    "epsilon",
    "load_sim_mission",
    "policy_config",
    "run_episode",
    "world_sensors",
]


@dataclass
class EpisodeResult:
    """One simulated mission: per-step records (agent record + truth), final belief and metrics."""

    mission: str
    policy: str
    seed: int
    start_m: tuple[float, float]
    records: list[dict[str, Any]]  # the initial scan (step -1) first, if any
    belief: OccupancyGrid
    truth: np.ndarray
    target_m: tuple[float, float] | None
    gamma: float
    metrics: dict[str, Any] = field(default_factory=dict)
    #: P_D with the true LOS at the start point (C.3): the k = 0 point of the run report's curves
    initial_true_pd: float | None = None
    #: the agent's target belief at the end (``planner.math.target_belief.TargetBelief``), if it keeps one
    target_belief: Any = None

    @property
    def steps(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r["step"] >= 0]

    @property
    def positions_m(self) -> list[tuple[float, float]]:
        return [tuple(r["position_m"]) for r in self.steps]  # type: ignore[misc]

    def summary(self) -> dict[str, Any]:
        return {"mission": self.mission, "policy": self.policy, "seed": self.seed, **self.metrics}


def policy_config(
    mission: Mission, spec: str | PolicyConfig | None, base_dir: Path | str = "."
) -> PolicyConfig:
    """The mission's policy, or ``spec``: a name (same parameters), ``fixed:T1`` or a config."""
    if spec is None:
        return mission.policy
    if isinstance(spec, PolicyConfig):
        return spec
    name, _, arg = spec.partition(":")
    if name == "lookahead" and arg:
        return lookahead_spec(mission, spec, arg)
    if name not in POLICY_NAMES:
        raise ConfigError(
            f"policy = {spec!r}: not one of {list(POLICY_NAMES)} (fixed takes fixed:TRAJECTORY)"
        )
    update: dict[str, Any] = {"name": name}
    if name == "fixed":
        traj = arg or mission.policy.trajectory
        if not traj:
            raise ConfigError(f"policy = {spec!r}: fixed needs a trajectory, e.g. fixed:T1")
        update["trajectory"] = resolve_trajectory(traj, Path(base_dir))
    elif arg:
        raise ConfigError(f"policy = {spec!r}: only fixed takes an argument")
    return mission.policy.model_copy(update=update)


#: ``lookahead:PRESET``: the presets of ``planner.policy.config.lookahead_preset``.
LOOKAHEAD_PRESETS = ("default", "paper")


def lookahead_spec(mission: Mission, spec: str, preset: str) -> PolicyConfig:
    """``lookahead:default`` (the new planner) or ``lookahead:paper`` (the paper-literal look-ahead),
    with the mission's epsilon schedule and hover action kept."""
    if preset not in LOOKAHEAD_PRESETS:
        raise ConfigError(f"policy = {spec!r}: lookahead takes one of {list(LOOKAHEAD_PRESETS)}")
    from planner.policy import config

    make = getattr(config, "lookahead_preset", None)
    if make is None:
        raise ConfigError(f"policy = {spec!r}: this planner has no look-ahead presets")
    cfg: PolicyConfig = make(preset, epsilon=mission.policy.epsilon, hover=mission.policy.hover)
    return cfg


def policy_label(spec: str | PolicyConfig | None, cfg: PolicyConfig) -> str:
    """The policy's name in results: the spec for a preset (``lookahead:paper``), else ``cfg.label``."""
    if isinstance(spec, str) and spec.startswith("lookahead:"):
        return spec
    return cfg.label


_SENSORS: OrderedDict[tuple[str, str], WorldSensors] = OrderedDict()


def _sensors(world: World, radar: RadarConfig) -> WorldSensors:
    """WorldSensors (with their footprint cache) shared by the episodes of one process."""
    key = (world.model_dump_json(), radar.model_dump_json())
    s = _SENSORS.get(key)
    if s is None:
        s = WorldSensors(world, radar)
        _SENSORS[key] = s
        while len(_SENSORS) > 8:
            _SENSORS.popitem(last=False)
    return s


#: The shared ``WorldSensors`` of a world and radar (one per process): the Gymnasium environment's too.
world_sensors = _sensors


def load_sim_mission(path: Path | str) -> tuple[Mission, World]:
    """Mission and its world (``world:`` key), checked against each other."""
    mission = load_mission(path)
    if mission.world is None:
        raise ConfigError(f"{path}: world = None: a simulation needs a world file")
    world = load_world(mission.world)
    check_world(mission, world, str(path))
    return mission, world


def run_episode(
    mission: Mission,
    world: World,
    seed: int,
    policy_override: str | PolicyConfig | None = None,
) -> EpisodeResult:
    """Fly ``mission`` in ``world`` with ``seed`` (and optionally another policy)."""
    check_world(mission, world, mission.name)
    world = world.for_seed(seed)
    cfg = policy_config(mission, policy_override)
    scoring = mission.policy  # the scenario's gamma and reward: the metric of every policy
    if cfg != mission.policy:
        mission = mission.model_copy(update={"policy": cfg})
    sensors = _sensors(world, mission.radar)
    truth = sensors.truth
    lb = world.link_budget
    xi = float(threshold(mission.detector.pfa_target, lb.n_samples))
    agent = Agent(mission, seed)
    grid = mission.grid
    hover = mission.policy.hover
    records: list[dict[str, Any]] = []

    def measure(step: int) -> Measurement:
        x, y = agent.position_m
        return sensors.measure(Pose(x, y), measurement_rngs(seed, step), hover)

    def truth_fields(det: Detection) -> dict[str, Any]:
        return {
            "true_pd": float(detection_probability(det.noncentrality, xi, det.n_samples)),
            "true_los": bool(det.los),
            "noncentrality": float(det.noncentrality),
        }

    proximity = sensors.proximity(*agent.position_m, hover)
    if agent.awaiting_initial_scan:
        m = measure(-1)
        rec = agent.observe_initial(m.scan, m.detection.statistic)
        records.append({**rec.as_dict(), **truth_fields(m.detection), "collision": False})
    for k in range(mission.steps):
        x, y = agent.position_m
        agent.apply(agent.decide(proximity))
        nx, ny = agent.position_m
        moved = (nx, ny) != (x, y)
        collision = moved and not move_admissible(grid, truth, x, y, nx - x, ny - y)
        collision = collision or world.is_blocked(nx, ny)
        m = measure(k)
        proximity = m.proximity  # the verdict of the next decision, measured with the scan (as live)
        rec = agent.observe(m.scan, m.detection.statistic)
        records.append({**rec.as_dict(), **truth_fields(m.detection), "collision": bool(collision)})
    result = EpisodeResult(
        mission=mission.name,
        policy=policy_label(policy_override, cfg),
        seed=int(seed),
        start_m=mission.start_m,
        records=records,
        belief=agent.belief,
        truth=truth,
        target_m=None if world.target is None else (world.target.x_m, world.target.y_m),
        gamma=scoring.gamma,
        initial_true_pd=float(
            detection_probability(sensors.noncentrality(*mission.start_m)[0], xi, lb.n_samples)
        ),
    )
    result.target_belief = getattr(agent, "target_belief", None)
    result.metrics = episode_metrics(result, agent, scoring)
    return result


def scored_map_rewards(records: list[dict[str, Any]], agent: Agent, scoring: PolicyConfig) -> list[float]:
    """r_map(H_k) of every step (k >= 0) under the scoring reward mode (the mission's): the records'
    own values when the flown policy used the same reward, else recomputed from the realised H_k."""
    if scoring.reward == agent.mission.policy.reward:
        return [float(r["reward_map"]) for r in records if r["step"] >= 0]
    from planner.mission_policy import reward_model

    model = reward_model(agent.mission.model_copy(update={"policy": scoring}))
    out, h_prev = [], model.h_ref  # the prior b = 0.5: H = N ln 2 (D.2)
    for r in records:
        h = float(r["entropy_nats"])
        if r["step"] >= 0:
            out.append(float(model.r_map(h, h_prev)))
        h_prev = h
    return out


def belief_metrics(steps: list[dict[str, Any]], target_m: tuple[float, float] | None) -> dict[str, Any]:
    """The planner's presence/location belief at the end, when its records carry it: posterior
    P(present), the error probability P_e, the MAP location error against the truth (None without a
    target or a MAP location) and whether the presence decision P(present) > 0.5 is right."""
    last = steps[-1] if steps else {}
    if last.get("p_present") is None:
        return {}
    p = float(last["p_present"])
    loc = last.get("target_map_m")
    err = None if target_m is None or loc is None else math.dist(target_m, (float(loc[0]), float(loc[1])))
    std = last.get("target_std_m")
    return {
        "final_p_present": p,
        "final_p_error": None if last.get("p_error") is None else float(last["p_error"]),
        "map_location_error_m": err,
        "target_std_m": None if std is None else float(std),
        "presence_correct": bool((p > 0.5) == (target_m is not None)),
    }


#: The planner has located the target once its posterior P(target present) exceeds this (C.8).
LOCATED_P_PRESENT = 0.99


def locate_metrics(steps: list[dict[str, Any]], presence_prior: float | None) -> dict[str, Any]:
    """Time to locate: ``steps_to_locate``, the number of scans until the planner's P(present) first
    exceeds ``LOCATED_P_PRESENT`` (None if it never does), and ``located``, whether it did. Nothing
    when there is nothing to find out: no target hypothesis, or a prior that already says present (a
    known target, P1 = 1). In a target-absent world ``located`` is a false claim of presence."""
    if presence_prior is None or presence_prior > LOCATED_P_PRESENT:
        return {}
    first = next((i for i, r in enumerate(steps) if (r.get("p_present") or 0.0) > LOCATED_P_PRESENT), None)
    return {"located": first is not None, "steps_to_locate": None if first is None else first + 1}


def episode_metrics(
    result: EpisodeResult, agent: Agent, scoring: PolicyConfig | None = None
) -> dict[str, Any]:
    """The episode's metrics; the joint reward with ``scoring``'s gamma and reward (default: the
    agent's mission policy; ``run_episode`` passes the scenario's, see the module docstring)."""
    scoring = scoring or agent.mission.policy
    steps = result.steps
    w = scoring.reward
    m = MapMetrics.of(result.belief, result.truth)
    pts = [result.start_m, *result.positions_m]
    path = sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True))
    present = result.target_m is not None
    detect = [r["true_pd"] if present else 1.0 - r["true_pd"] for r in steps]
    r_map = scored_map_rewards(result.records, agent, scoring)
    joint = [w.w_map * rm + w.w_d * d for rm, d in zip(r_map, detect, strict=True)]
    disc = sum(scoring.gamma**k * v for k, v in enumerate(joint))
    times = [r["decision_time_s"] for r in steps]
    last_detected = bool(steps[-1]["detected"]) if steps else False
    prior = agent.mission.target_prior
    return {
        "steps": len(steps),
        "final_position_m": list(pts[-1]),
        "final_entropy_nats": m.entropy_nats,
        "error_rate_observed": m.error_rate_observed,
        "error_rate_all": m.error_rate_all,
        "n_observed": m.n_observed,
        "n_cells": int(result.truth.size),
        "final_pd": steps[-1]["true_pd"] if steps else float("nan"),
        "mean_pd": float(np.mean([r["true_pd"] for r in steps])) if steps else float("nan"),
        "final_planned_pd": steps[-1]["planned_pd"] if steps else float("nan"),
        "detection_rate": float(np.mean([bool(r["detected"]) for r in steps])) if steps else float("nan"),
        "collisions": int(sum(r["collision"] for r in steps)),
        "path_length_m": path,
        "explored_moves": int(sum(r["explored"] for r in steps)),
        "mean_decision_time_s": float(np.mean(times)) if times else 0.0,
        "max_decision_time_s": float(np.max(times)) if times else 0.0,
        "discounted_reward": float(disc),
        "mean_reward": float(np.mean(joint)) if joint else float("nan"),
        "target_present": present,
        "final_detection_correct": bool(last_detected == present),
        **belief_metrics(steps, result.target_m),
        **locate_metrics(steps, None if prior is None else prior.presence),
    }
