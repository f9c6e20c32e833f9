"""The Gymnasium environment of the belief MDP (sim/gym_env.py, docs/gym.md): API conformance, the
look-ahead's own actions reproduce ``radarnav simulate`` step for step, seeding, the guard, masks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from planner.math.lattice import HOVER_INDEX
from planner.mission import Mission
from planner.validation import ConfigError
from sim.gym_env import ENV_ID, ActionMasking, MissionEnv, discounted_return, mission_file
from sim.offline import load_sim_mission, run_episode
from sim.world import World
from tests.paths import REPO_ROOT

TINY = REPO_ROOT / "tests" / "missions" / "gym-tiny.yaml"
MISSIONS = REPO_ROOT / "missions"


def with_policy(name: str, **policy: Any) -> tuple[Mission, World]:
    """A bundled mission with some policy fields changed (hover, initial_scan, epsilon)."""
    mission, world = load_sim_mission(mission_file(name))
    return mission.model_copy(update={"policy": mission.policy.model_copy(update=policy)}), world


def lookahead_episode(env: MissionEnv, seed: int) -> list[float]:
    """Drive ``env`` with the mission policy's own actions; the rewards of the steps."""
    env.reset(seed=seed)
    rewards, terminated = [], False
    while not terminated:
        _, r, terminated, truncated, info = env.step(env.lookahead_action())
        assert not truncated and info["refused"] is None and not info["collision"]
        rewards.append(float(r))
    return rewards


def without_timing(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "decision_time_s"} for r in records]


# --- conformance -----------------------------------------------------------------------------
@pytest.mark.parametrize("mission", ["default", str(TINY)])
def test_passes_the_gymnasium_env_checker(mission: str) -> None:
    env = MissionEnv(mission)
    check_env(env, skip_render_check=True)
    check_env(ActionMasking(MissionEnv(mission), in_observation=True), skip_render_check=True)


def test_registered_id_makes_the_env_from_a_name_or_a_file() -> None:
    env = gym.make(ENV_ID, mission="paper-4x4-t1")
    assert env.unwrapped.mission.name == "paper-4x4-t1"
    assert isinstance(env.unwrapped, MissionEnv)
    env = gym.make(f"sim.gym_env:{ENV_ID}", mission=str(TINY), steps=3)
    assert env.unwrapped.mission.steps == 3 and env.spec is not None and env.spec.id == ENV_ID


def test_spaces_are_the_documented_ones() -> None:
    env = MissionEnv("default")
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict) and set(space.spaces) == {"belief", "position", "step"}
    assert space["belief"].shape == (21, 21) and space["belief"].dtype == np.float32
    assert list(space["position"].nvec) == [11, 10]  # x in {0..10}, y in {0.5..9.5} (E.1)
    assert space["step"].n == 14 and env.action_space.n == 4
    obs, info = env.reset(seed=0)
    assert obs["step"] == 0 and np.all(obs["belief"] == 0.5)
    assert list(obs["position"]) == [1, 4] and info["position_m"] == (1.0, 4.5)
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (4,)
    hover_env = MissionEnv(*with_policy("default", hover=True))
    assert hover_env.action_space.n == 5


# --- the look-ahead reproduces the simulator -----------------------------------------------------
@pytest.mark.parametrize(
    ("name", "policy", "seed"),
    [
        ("default", {}, 3),
        ("paper-4x4-t2-eps", {}, 5),  # the epsilon schedule's draws
        ("paper-10x10-t2", {"initial_scan": True}, 1),  # the step -1 scan in reset
        ("paper-4x4-t1", {"hover": True}, 2),  # five actions
        pytest.param(str(MISSIONS / "scenarios" / "empty-office.yaml"), {}, 0, id="no-target"),  # 1 - P_FA
    ],
)
def test_lookahead_actions_reproduce_the_offline_episode(
    name: str, policy: dict[str, Any], seed: int
) -> None:
    mission, world = with_policy(name, **policy)
    env = MissionEnv(mission, world)
    rewards = lookahead_episode(env, seed)
    ref = run_episode(mission, world, seed)
    got = env.episode_result("lookahead")
    assert without_timing(got.records) == without_timing(ref.records)
    assert len(rewards) == mission.steps
    timing = ("mean_decision_time_s", "max_decision_time_s")
    assert {k: v for k, v in got.metrics.items() if k not in timing} == {
        k: v for k, v in ref.metrics.items() if k not in timing
    }
    # the reward of a step is the summand of the episode's discounted joint reward (D.1, D.3)
    assert discounted_return(rewards, mission.policy.gamma) == pytest.approx(
        ref.metrics["discounted_reward"], rel=1e-12
    )
    np.testing.assert_array_equal(got.belief.logodds, ref.belief.logodds)


def test_lookahead_actions_reproduce_radarnav_simulate(tmp_path: Path) -> None:
    """The command's own steps.jsonl, line for line (decision times aside)."""
    from radarnav.cli import main

    out = tmp_path / "sim"
    assert main(["simulate", str(MISSIONS / "default.yaml"), "--seed", "7", "--out", str(out)]) == 0
    steps = [json.loads(line) for line in (out / "steps.jsonl").read_text().splitlines()]
    env = MissionEnv("default")
    lookahead_episode(env, 7)
    assert without_timing(json.loads(json.dumps(env.records))) == without_timing(steps)


# --- seeding ---------------------------------------------------------------------------------
def rollout(env: MissionEnv, seed: int | None, actions: list[int]) -> list[tuple[Any, ...]]:
    obs, info = env.reset(seed=seed)
    out: list[tuple[Any, ...]] = [(obs["belief"].tobytes(), tuple(obs["position"]), info["seed"])]
    for a in actions:
        obs, r, term, _, info = env.step(a)
        out.append((obs["belief"].tobytes(), tuple(obs["position"]), r, term, info["refused"]))
        if term:
            break
    return out


def test_reset_with_a_seed_is_fully_reproducible() -> None:
    actions = list(np.random.default_rng(11).integers(0, 4, size=6))
    a, b = MissionEnv(TINY), MissionEnv(TINY)
    first = rollout(a, 42, actions)
    assert rollout(b, 42, actions) == first
    assert rollout(a, 42, actions) == first  # the same env again, after another episode
    assert rollout(a, 43, actions) != first
    # without a seed the episode seed comes from np_random: reproducible after a seeded reset
    a.reset(seed=5)
    b.reset(seed=5)
    assert rollout(a, None, actions) == rollout(b, None, actions)
    assert a.seed_value != 5


# --- the guard: collisions impossible, refusals reported -------------------------------------------
def test_random_actions_never_collide_and_refusals_are_reported() -> None:
    """200 episodes of uniformly random actions (seeded) in the paper room, whose objects block moves."""
    env = MissionEnv("default")
    rng = np.random.default_rng(2024)
    refused = hovered = steps = 0
    for episode in range(200):
        obs, info = env.reset(seed=episode)
        terminated = False
        while not terminated:
            a = int(rng.integers(0, 4))
            mask = info["action_mask"].copy()
            before = tuple(obs["position"])
            obs, _, terminated, _, info = env.step(a)
            steps += 1
            assert info["collision"] is False
            if mask[a]:
                assert info["refused"] is None and info["action_flown"] == a
            else:
                refused += 1
                assert info["refused"] and info["action_flown"] == HOVER_INDEX
                hovered += tuple(obs["position"]) == before
        assert not any(r["collision"] for r in env.records)
        assert env.episode_result("random").metrics["collisions"] == 0
    assert steps == 200 * 13
    assert refused > 100 and hovered == refused  # the geofence and the objects refuse many moves


def test_the_guard_names_the_rule() -> None:
    env = MissionEnv(TINY)  # start (0.5, 0.5): -x and -y leave the geofence
    _, info = env.reset(seed=0)
    assert list(info["action_mask"]) == [1, 0, 1, 0]
    _, _, _, _, info = env.step(1)
    assert "outside the geofence" in info["refused"] and info["position_m"] == (0.5, 0.5)


# --- termination, masks, bad input --------------------------------------------------------------
def test_terminates_at_t_m_and_refuses_to_step_on() -> None:
    env = MissionEnv(TINY, steps=4)
    env.reset(seed=0)
    flags = [env.step(0)[2] for _ in range(4)]
    assert flags == [False, False, False, True]
    assert not env.action_mask().any()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_masking_wrapper_gives_the_mask_and_all_ones_when_nothing_is_admissible() -> None:
    env = ActionMasking(MissionEnv(TINY), in_observation=True)
    obs, info = env.reset(seed=0)
    assert list(env.action_masks()) == [True, False, True, False]
    assert list(obs["action_mask"]) == [1, 0, 1, 0] and env.observation_space.contains(obs)
    terminated = False
    while not terminated:
        obs, _, terminated, _, info = env.step(int(np.flatnonzero(env.action_masks())[0]))
    assert not info["action_mask"].any() and env.action_masks().all()  # terminal: every action hovers


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mission": "no-such-mission"}, "mission = 'no-such-mission': not a file and not one of"),
        ({"mission": "default", "steps": 0}, "steps = 0"),
    ],
)
def test_bad_arguments_name_the_field(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        MissionEnv(**kwargs)


@pytest.mark.parametrize("action", [4, -1, 1.5, "x"])
def test_an_action_outside_the_space_is_an_error(action: Any) -> None:
    env = MissionEnv(TINY)
    env.reset(seed=0)
    with pytest.raises((ValueError, TypeError)):
        env.step(action)
    assert env.agent.step == 0 and env.records == []  # nothing recorded, the episode goes on
    env.step(0)


def test_another_action_than_the_lookaheads_is_flown_as_given() -> None:
    env = MissionEnv("default")
    _, info = env.reset(seed=0)
    expert = env.lookahead_action()
    other = next(a for a in map(int, info["action_mask"].nonzero()[0]) if a != expert)
    _, _, _, _, info = env.step(other)
    assert info["action_flown"] == other and info["refused"] is None
    record = env.records[-1]
    assert record["action_index"] == other and record["q"] is None and record["explored"] is False
