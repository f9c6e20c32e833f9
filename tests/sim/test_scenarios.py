"""The held-out scenarios (missions/scenarios, missions/worlds; docs/policy-evaluation.md) and the
evaluation's scoring rules (sim/offline.py: the mission's gamma and reward for every policy, the
detection term of a target-absent world)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from planner.catalog import bundled_dir, names
from planner.math.detector import detection_probability, threshold
from planner.mission_policy import reward_model
from planner.policy.config import RewardConfig
from sim.offline import load_sim_mission, policy_config, run_episode
from sim.world import load_world
from tests.paths import REPO_ROOT

SCENARIOS = sorted((REPO_ROOT / "missions" / "scenarios").glob("*.yaml"))
NEW_WORLDS = (
    "corridor",
    "two-rooms",
    "cluttered-room",
    "occluded-target",
    "empty-office",
    "warehouse",
    "warehouse-drawn-target",
    "office-floor",
    "hall",
    "hall-drawn-target",
)


def test_there_are_the_issues_held_out_worlds() -> None:
    assert {p.stem for p in SCENARIOS} >= set(NEW_WORLDS)
    assert set(NEW_WORLDS) <= set(names("world"))
    sizes = {w: load_world(w).grid for w in NEW_WORLDS}
    big = [w for w, g in sizes.items() if g.x_max_m - g.x_min_m > 20 and g.y_max_m - g.y_min_m > 20]
    assert big == ["warehouse", "warehouse-drawn-target", "office-floor", "hall", "hall-drawn-target"]
    assert load_world("empty-office").target is None  # the target-absent world
    assert all(load_world(w).objects for w in NEW_WORLDS)
    assert (bundled_dir("world") / "corridor.yaml").is_file()


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_loads_and_one_short_episode_runs(path: Path) -> None:
    """Each scenario loads with its world (start checks of sim.world.check_world) and flies 3 steps of
    the look-ahead and of sweep without a collision; T_M is the paper's 13 steps per 100 m^2."""
    mission, world = load_sim_mission(path)
    g = mission.grid
    area = (g.x_max_m - g.x_min_m) * (g.y_max_m - g.y_min_m)
    assert mission.steps == round(13 * area / 100.0)
    short = mission.model_copy(update={"steps": 3})
    for policy in ("lookahead", "sweep"):
        res = run_episode(short, world, 0, policy)
        m = res.metrics
        assert m["steps"] == 3 and m["collisions"] == 0, (policy, m)
        assert math.isfinite(m["discounted_reward"]) and m["final_entropy_nats"] > 0.0
        assert m["target_present"] == (world.for_seed(0).target is not None)


def test_target_absent_detection_term_is_the_probability_of_the_correct_decision() -> None:
    """No target: every step's detection term is 1 - P_FA at xi(P_FA*), the probability that the
    detector correctly says "no target"; the joint reward is the map term plus that constant."""
    mission, world = load_sim_mission(REPO_ROOT / "missions" / "scenarios" / "empty-office.yaml")
    short = mission.model_copy(update={"steps": 4})
    res = run_episode(short, world, 1, "greedy")
    xi = float(threshold(mission.detector.pfa_target, world.link_budget.n_samples))
    pfa = float(detection_probability(0.0, xi, world.link_budget.n_samples))
    assert pfa == pytest.approx(mission.detector.pfa_target, rel=1e-9)
    g, w = mission.policy.gamma, mission.policy.reward
    expect = sum(g**k * (w.w_map * r["reward_map"] + w.w_d * (1.0 - pfa)) for k, r in enumerate(res.steps))
    assert res.metrics["discounted_reward"] == pytest.approx(expect, rel=1e-12)
    assert res.metrics["final_detection_correct"] == (not res.steps[-1]["detected"])


def test_every_policy_is_scored_with_the_missions_gamma_and_reward() -> None:
    """A policy flown with another gamma and reward mode is scored with the mission's: the same
    episode gives the same discounted reward as when the mission's own settings are recomputed from
    the realised entropies H_k (D.3), not the flown policy's."""
    mission, world = load_sim_mission(REPO_ROOT / "missions" / "paper-4x4-t1.yaml")
    flown = policy_config(mission, "greedy").model_copy(
        update={"gamma": 0.5, "reward": RewardConfig(mode="linear", w_map=3.0, w_d=0.2)}
    )
    res = run_episode(mission, world, 2, flown)
    assert res.gamma == mission.policy.gamma == 0.89
    model = reward_model(mission)
    w = mission.policy.reward
    h_prev, expect = model.h_ref, 0.0
    for k, r in enumerate(res.steps):
        r_map = float(model.r_map(r["entropy_nats"], h_prev))
        expect += 0.89**k * (w.w_map * r_map + w.w_d * r["true_pd"])
        h_prev = r["entropy_nats"]
    assert res.metrics["discounted_reward"] == pytest.approx(expect, rel=1e-12)
    own = sum(0.5**k * (3.0 * r["reward_map"] + 0.2 * r["true_pd"]) for k, r in enumerate(res.steps))
    assert abs(res.metrics["discounted_reward"] - own) > 1.0  # the flown policy's own view differs


def test_lookahead_preset_specs_are_refused_when_unknown() -> None:
    mission, _ = load_sim_mission(REPO_ROOT / "missions" / "paper-4x4-t1.yaml")
    from planner.validation import ConfigError

    with pytest.raises(ConfigError, match="lookahead:fast.*'default', 'paper'"):
        policy_config(mission, "lookahead:fast")


def test_scenario_priors_cover_the_true_target() -> None:
    """Known points where the world's target is, location priors (uniform, region) whose support holds
    the true target, and the target-absent world with an unknown-location prior (P(present) = 0.5)."""
    priors = {}
    for path in SCENARIOS:
        mission, world = load_sim_mission(path)
        prior = mission.target_prior
        assert prior is not None, path.stem
        priors[path.stem] = prior.prior
        if world.target_draw is not None:  # drawn per seed from the prior's own region
            d = world.target_draw
            assert prior.prior == "region" and (prior.x_m, prior.y_m) == (d.x_m, d.y_m), path.stem
            continue
        if world.target is None:
            assert prior.prior == "uniform" and prior.presence == 0.5, path.stem
            continue
        tx, ty = world.target.x_m, world.target.y_m
        if prior.prior == "point":
            assert prior.at_m == (tx, ty) and prior.presence == 1.0, path.stem
        elif prior.prior == "region":
            assert prior.x_m is not None and prior.y_m is not None
            assert prior.x_m[0] <= tx <= prior.x_m[1] and prior.y_m[0] <= ty <= prior.y_m[1], path.stem
    assert list(priors.values()).count("uniform") >= 2 and "region" in priors.values()
    assert "point" in priors.values()


def test_time_to_locate_is_the_first_scan_past_the_presence_threshold() -> None:
    """``steps_to_locate``: the scans until the planner's P(present) first exceeds 0.99; ``located``:
    whether it did. The two-room world's target is found after some scans, the target-absent office
    never claims one, and a known target (P1 = 1) has nothing to locate, so neither key is there."""
    from sim.offline import LOCATED_P_PRESENT

    scenarios = REPO_ROOT / "missions" / "scenarios"
    mission, world = load_sim_mission(scenarios / "two-rooms.yaml")
    res = run_episode(mission, world, 0, "greedy")
    p = [r["p_present"] for r in res.steps]
    k = res.metrics["steps_to_locate"]
    assert res.metrics["located"] is True and k > 1
    assert p[k - 1] > LOCATED_P_PRESENT >= max(p[: k - 1])

    mission, world = load_sim_mission(scenarios / "empty-office.yaml")
    res = run_episode(mission, world, 0, "greedy")
    assert res.metrics["located"] is False and res.metrics["steps_to_locate"] is None
    assert max(r["p_present"] for r in res.steps) <= LOCATED_P_PRESENT

    mission, world = load_sim_mission(REPO_ROOT / "missions" / "paper-4x4-t1.yaml")
    short = mission.model_copy(update={"steps": 2})
    assert not {"located", "steps_to_locate"} & set(run_episode(short, world, 0, "greedy").metrics)
