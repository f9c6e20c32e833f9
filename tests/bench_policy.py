"""Benchmarks of the look-ahead policy and the offline simulator (issue 3); ``run()`` returns JSON-able dict.

Decision latency is measured on the decision states of real episodes (beliefs, positions and proximity
verdicts met along look-ahead missions), after one warm-up pass that fills the per-position caches
(footprints and mu are cached for the whole episode, so a mission pays that cost once per new
position). The process-wide geometry caches (footprints, position data, rays, LOS blocking cells:
``planner.math.cache.SharedCache``) are emptied before the cold pass too. The brute-force ratio uses
the same states in the same run. Run alone with ``python -m tests.bench_policy``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.agent import Agent
from planner.math import lattice, los, radar
from planner.math.radar import Pose
from planner.mission import Mission, mission_from_data
from planner.mission_policy import reward_model
from planner.policy import rewards
from planner.policy.config import DEFAULT_HORIZON, lookahead_preset
from planner.policy.lookahead import brute_force, search
from planner.random_streams import STREAM_DETECTOR, STREAM_RADAR, step_rng
from sim.evaluation import jobs_for, run_jobs
from sim.offline import load_sim_mission
from sim.sensors import WorldSensors
from sim.world import World

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"

State = tuple[np.ndarray, tuple[float, float], np.ndarray]


def _states(mission: Mission, world: World, seeds: range) -> list[State]:
    """(log-odds, position, first-move mask) before every decision of look-ahead episodes."""
    sensors = WorldSensors(world, mission.radar)
    out: list[State] = []
    for seed in seeds:
        agent = Agent(mission, seed)
        for k in range(mission.steps):
            prox = sensors.proximity(*agent.position_m)
            out.append((agent.belief.logodds.copy(), agent.position_m, agent.first_move_mask(prox)))
            agent.apply(agent.decide(prox))
            x, y = agent.position_m
            agent.observe(
                sensors.scan(Pose(x, y), step_rng(seed, STREAM_RADAR, k)),
                sensors.detection(x, y, step_rng(seed, STREAM_DETECTOR, k)).statistic,
            )
    return out


def _clear_shared() -> None:
    """Empty the process-wide geometry caches (a cold pass starts from nothing)."""
    for cache in (
        radar.SHARED_FOOTPRINTS,
        rewards.SHARED_POSITIONS,
        rewards.SHARED_RAYS,
        los.SHARED_BLOCKING,
        lattice._LATTICE_GEOMETRY,
    ):
        cache.clear()


def _latency(mission: Mission, states: list[State], horizon: int, engine: str = "levels") -> dict[str, Any]:
    model = reward_model(mission)
    p = mission.policy

    def once(s: State) -> float:
        t0 = time.perf_counter()
        if engine == "brute":
            brute_force(model, s[0], s[1], s[2], horizon, p.gamma, p.hover)
        else:
            search(model, s[0], s[1], s[2], horizon, p.gamma, p.hover, p.prune)
        return time.perf_counter() - t0

    model._cache.clear()
    model.geometry_cache.clear()
    _clear_shared()
    cold = np.array([once(s) for s in states]) * 1e3  # first pass fills the per-position caches
    t = np.array([once(s) for s in states]) * 1e3
    return {
        "cold_first_ms": float(cold[0]),
        "cold_median_ms": float(np.median(cold)),
        "horizon": horizon,
        "engine": engine,
        "decisions": len(states),
        "median_ms": float(np.median(t)),
        "p95_ms": float(np.percentile(t, 95)),
        "max_ms": float(t.max()),
    }


BeliefState = tuple[np.ndarray, tuple[float, float], np.ndarray, Any]


def _belief_states(mission: Mission, world: World, seeds: range) -> list[BeliefState]:
    """(log-odds, position, first-move mask, target belief) before every decision of episodes flown by
    the mission's own policy (the belief-aware default preset in ``_preset``)."""
    sensors = WorldSensors(world, mission.radar)
    out: list[BeliefState] = []
    for seed in seeds:
        agent = Agent(mission, seed)
        for k in range(mission.steps):
            prox = sensors.proximity(*agent.position_m)
            out.append(
                (
                    agent.belief.logodds.copy(),
                    agent.position_m,
                    agent.first_move_mask(prox),
                    agent.target_belief,
                )
            )
            agent.apply(agent.decide(prox))
            x, y = agent.position_m
            agent.observe(
                sensors.scan(Pose(x, y), step_rng(seed, STREAM_RADAR, k)),
                sensors.detection(x, y, step_rng(seed, STREAM_DETECTOR, k)).statistic,
            )
    return out


def _preset(mission: Mission, target: dict[str, Any] | None) -> Mission:
    """``mission`` flown by ``lookahead_preset("default")``, with the target prior ``target`` if given."""
    data = mission.model_dump(mode="json")
    data["policy"] = lookahead_preset("default", epsilon=False).model_dump(mode="json")
    if target is not None:
        data["target_m"], data["target"] = None, target
    return mission_from_data(data, "bench")


def _belief_latency(mission: Mission, states: list[BeliefState], horizon: int) -> dict[str, Any]:
    """Decision time of the belief-aware search (D.5), warm caches after a first pass."""
    model = reward_model(mission)
    p = mission.policy

    def once(s: BeliefState) -> float:
        t0 = time.perf_counter()
        search(model, s[0], s[1], s[2], horizon, p.gamma, p.hover, p.prune, s[3])
        return time.perf_counter() - t0

    _clear_shared()
    cold = np.array([once(s) for s in states]) * 1e3
    t = np.array([once(s) for s in states]) * 1e3
    return {
        "cold_first_ms": float(cold[0]),
        "cold_median_ms": float(np.median(cold)),
        "horizon": horizon,
        "detection": p.detection,
        "hypotheses": 0 if s_target(states) is None else int(s_target(states).n_hypotheses),
        "decisions": len(states),
        "median_ms": float(np.median(t)),
        "p95_ms": float(np.percentile(t, 95)),
        "max_ms": float(t.max()),
    }


def s_target(states: list[BeliefState]) -> Any:
    return states[0][3] if states else None


def _big_world() -> tuple[Mission, World]:
    """100 x 100 cells of 1 m with scattered boxes; start in the middle."""
    rng = np.random.default_rng(0)
    boxes = []
    for k in range(60):
        x0, y0 = float(rng.integers(0, 95)), float(rng.integers(0, 95))
        boxes.append(
            {
                "name": f"b{k}",
                "x_m": [x0, x0 + float(rng.integers(0, 5))],
                "y_m": [y0, y0 + float(rng.integers(0, 5))],
            }
        )
    area = {"x_min_m": 0.0, "x_max_m": 99.0, "y_min_m": 0.0, "y_max_m": 99.0, "cell_m": 1.0}
    world = World.model_validate(
        {"name": "big", "area": area, "objects": boxes, "target": {"x_m": 99.0, "y_m": 0.0}}
    )
    start = next((float(x), 50.0) for x in range(50, 99) if not world.is_blocked(float(x), 50.0))
    mission = mission_from_data(
        {
            "name": "big",
            "area": area,
            "start_m": list(start),
            "radar": {"array": "10x10"},
            "target_m": [99.0, 0.0],
        },
        "bench",
    )
    return mission, world


#: the same sections measured at the commit before the ray and geometry caches (median / p95 ms, run
#: back to back with ``python -m tests.bench_policy --decision`` of the new code at load average 7 on
#: 2 cores, docs/model.md E.10): the times grow with the load, so compare them only at a similar load
BEFORE_MS = {
    "belief_T4_paper_known": (8.8, 18.4),
    f"belief_T{DEFAULT_HORIZON}_paper_known": (28.9, 45.6),
    "belief_T4_paper_uniform": (13.9, 22.6),
    f"belief_T{DEFAULT_HORIZON}_paper_uniform": (48.9, 70.2),
    "belief_T4_100x100_1m_uniform": (365.5, 441.4),
}


def decision_times(seeds: int = 4) -> dict[str, Any]:
    """Decision time of the belief-aware look-ahead (docs/model.md D.5, E.10): known target and
    uniform prior on the paper grid, uniform prior on the 100 x 100 grid."""
    mission, world = load_sim_mission(MISSIONS / "paper-10x10-t1.yaml")
    out: dict[str, Any] = {}
    for label, target in (("known", None), ("uniform", {"prior": "uniform"})):
        m = _preset(mission, target)
        states = _belief_states(m, world, range(seeds))
        for h in sorted({4, DEFAULT_HORIZON}):
            out[f"belief_T{h}_paper_{label}"] = _belief_latency(m, states, h)
    big_mission, big_world = _big_world()
    big_u = _preset(big_mission, {"prior": "uniform"})
    big_states = _belief_states(big_u.model_copy(update={"steps": 4}), big_world, range(1))
    out["belief_T4_100x100_1m_uniform"] = _belief_latency(big_u, big_states, 4)
    out["belief_before_ms"] = {k: {"median_ms": v[0], "p95_ms": v[1]} for k, v in BEFORE_MS.items()}
    out["load_average_1min"] = os.getloadavg()[0]
    return out


def run(seeds: int = 4, eval_seeds: int = 5) -> dict[str, Any]:
    mission, world = load_sim_mission(MISSIONS / "paper-10x10-t1.yaml")
    paper_states = _states(mission, world, range(seeds))
    out: dict[str, Any] = {"paper_grid": "21 x 21 cells of 0.5 m, 10x10 array, T_M = 13 (paper-10x10-t1)"}
    for h in (4, 6, 8):
        out[f"lookahead_T{h}_paper"] = _latency(mission, paper_states, h)
    brute = _latency(mission, paper_states[: max(13, len(paper_states) // 2)], 4, "brute")
    fast = _latency(mission, paper_states[: max(13, len(paper_states) // 2)], 4)
    out["brute_T4_paper"] = brute
    out["speedup_T4_vs_brute"] = brute["median_ms"] / fast["median_ms"]
    big_mission, big_world = _big_world()
    out["lookahead_T4_100x100_1m"] = _latency(big_mission, _states(big_mission, big_world, range(2)), 4)
    out.update(decision_times(seeds))

    paths = [str(p) for p in sorted(MISSIONS.glob("paper-*.yaml"))]
    policies = ["lookahead", "greedy", "sweep", "random", "frontier", "fixed:T1"]
    jobs = jobs_for(paths, policies, range(eval_seeds))
    workers = os.cpu_count() or 1
    t0 = time.perf_counter()
    run_jobs(jobs, workers)
    dt = time.perf_counter() - t0
    out["evaluate"] = {
        "episodes": len(jobs),
        "workers": workers,
        "elapsed_s": dt,
        "missions_per_minute": 60.0 * len(jobs) / dt,
        "policies": policies,
    }
    t0 = time.perf_counter()
    la_jobs = jobs_for(paths[:2], ["lookahead"], range(eval_seeds))
    run_jobs(la_jobs, 1)
    out["evaluate"]["lookahead_missions_per_minute_1_process"] = (
        60.0 * len(la_jobs) / (time.perf_counter() - t0)
    )
    out["targets"] = {
        "lookahead_T4_paper_ms": 5.0,
        "lookahead_T4_100x100_1m_ms": 50.0,
        "lookahead_T8_paper_ms": 100.0,
        f"belief_T{DEFAULT_HORIZON}_paper_median_ms": 5.0,
        f"belief_T{DEFAULT_HORIZON}_paper_p95_ms": 20.0,
        "belief_T4_100x100_1m_uniform_median_ms": 50.0,
    }
    return out


if __name__ == "__main__":
    import sys

    print(json.dumps(decision_times() if "--decision" in sys.argv[1:] else run(), indent=2))
