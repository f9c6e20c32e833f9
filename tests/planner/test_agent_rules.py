"""The rules of the mission core (planner/agent.py) stated one by one, each against an expectation
computed independently of the agent:

- eq. (eps) at every boundary: 0.8 for 4k < T_M, 0.4 for 2k < T_M, else 0 (integer arithmetic, every
  T_M from 1 to 40, so an off-by-one at T_M/4 or T_M/2 cannot hide behind T_M = 13);
- the epsilon draw is ``u < eps(k)`` with u the first uniform of ``step_rng(seed, STREAM_EPSILON, k)``
  (docs/model.md E.4);
- the policy never chooses a move the setpoint guard must refuse: a believed-occupied neighbour is
  excluded from the first-move mask even when the proximity sensor (the true map) reports it free
  (docs/model.md E.1), for every policy and with exploration on;
- ``apply`` refuses a move the mask excluded; checkpoint / restore continues bit-identically.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planner.agent import Agent, Decision, epsilon
from planner.math.lattice import ACTION_NAMES, HOVER_INDEX, action_set
from planner.math.occupancy import Scan
from planner.math.radar import Pose
from planner.mission import load_mission, mission_from_data
from planner.random_streams import STREAM_EPSILON, step_rng
from planner.safety import UnsafeSetpoint, guard_setpoint
from tests.paths import REPO_ROOT

DEFAULT = REPO_ROOT / "missions" / "default.yaml"


def _expected_eps(k: int, steps: int) -> float:
    if 4 * k < steps:
        return 0.8
    if 2 * k < steps:
        return 0.4
    return 0.0


@pytest.mark.parametrize("steps", range(1, 41))
def test_epsilon_schedule_at_every_boundary(steps: int) -> None:
    got = [epsilon(k, steps) for k in range(steps)]
    assert got == [_expected_eps(k, steps) for k in range(steps)]


def test_epsilon_boundaries_where_the_quarter_and_half_are_whole_steps() -> None:
    # T_M = 8: k = 2 is exactly T_M/4 (already 0.4), k = 4 exactly T_M/2 (already 0)
    assert [epsilon(k, 8) for k in range(8)] == [0.8, 0.8, 0.4, 0.4, 0.0, 0.0, 0.0, 0.0]
    # T_M = 13 (the paper): 0..3 -> 0.8, 4..6 -> 0.4
    assert [epsilon(k, 13) for k in range(13)] == [0.8] * 4 + [0.4] * 3 + [0.0] * 6


def _mission(steps: int = 13, **policy: object):  # type: ignore[no-untyped-def]
    base = load_mission(DEFAULT)
    data = base.model_dump(mode="json")
    data["steps"] = steps
    data["policy"] = {**data["policy"], **policy}
    data.pop("world", None)
    return mission_from_data(data, "test.yaml")


@pytest.mark.parametrize("seed", range(6))
def test_the_epsilon_draw_is_u_below_eps_of_the_step_stream(seed: int) -> None:
    mission = _mission(steps=8, epsilon=True, horizon=1)
    agent = Agent(mission, seed)
    free = np.ones(4, dtype=bool)
    seen = []
    while not agent.done:
        k = agent.step
        d = agent.decide(free)
        u = float(step_rng(seed, STREAM_EPSILON, k).random())
        assert d.explored == (u < _expected_eps(k, mission.steps)), (seed, k, u)
        seen.append(d.explored)
        agent.apply(d)
        agent.observe(_empty_scan(agent), 0.0)
    assert len(seen) == mission.steps


def _empty_scan(agent: Agent) -> Scan:
    """A scan with no echo at the agent's position (tests that need a belief set it again after)."""
    radar = agent.mission.radar
    return Scan(np.zeros((radar.n_directions, radar.n_bins)), Pose(*agent.position_m))


def _believe_occupied(agent: Agent, x_m: float, y_m: float) -> None:
    agent.belief.logodds[agent.mission.grid.index(x_m, y_m)] = 5.0


@pytest.mark.parametrize("name", ["lookahead", "greedy", "sweep", "random", "frontier"])
@pytest.mark.parametrize("eps", [False, True])
def test_the_policy_never_chooses_a_move_the_guard_must_refuse(name: str, eps: bool) -> None:
    """Believed-occupied cells around the start, truth free (proximity all True): every decision of
    every step passes the guard with the agent's own belief, and no decision enters such a cell."""
    refused = []
    for seed in range(8):
        mission = _mission(steps=6, name=name, epsilon=eps, horizon=2)
        agent = Agent(mission, seed)
        x0, y0 = agent.position_m
        rng = np.random.default_rng(seed)
        believed = [
            (x0 + dx + ex, y0 + dy + ey)
            for dx, dy in action_set(hover=False)
            for ex, ey in ((0.0, 0.0), (dx, dy))
            if rng.random() < 0.6 and agent.mission.grid.contains(x0 + dx + ex, y0 + dy + ey)
        ]
        proximity = np.ones(4, dtype=bool)
        while not agent.done:
            for x, y in believed:  # the belief the test sets, whatever the scans did to it
                _believe_occupied(agent, x, y)
            mask = agent.first_move_mask(proximity)
            occ = agent.belief.map_hat()
            for a, (dx, dy) in enumerate(action_set(agent.hover)):
                x, y = agent.position_m[0] + dx, agent.position_m[1] + dy
                if (dx, dy) != (0, 0) and (
                    not agent.mission.grid.contains(x, y) or occ[agent.mission.grid.index(x, y)]
                ):
                    assert not mask[a], (name, seed, ACTION_NAMES[a], agent.position_m)
            d = agent.decide(proximity)
            try:
                guard_setpoint(agent.mission.grid, occ, agent.position_m, d.position_m, mission.altitude_m)
            except UnsafeSetpoint as exc:
                refused.append(f"{name} seed {seed} step {d.step}: {exc}")
            agent.apply(d)
            agent.observe(_empty_scan(agent), 0.0)
    assert refused == []


def test_boxed_in_by_belief_the_agent_hovers() -> None:
    agent = Agent(_mission(steps=3), 0)
    x0, y0 = agent.position_m
    for dx, dy in action_set(hover=False):
        if agent.mission.grid.contains(x0 + dx, y0 + dy):
            _believe_occupied(agent, x0 + dx, y0 + dy)
    assert not agent.first_move_mask(np.ones(4, dtype=bool)).any()
    d = agent.decide(np.ones(4, dtype=bool))
    assert d.action == HOVER_INDEX and d.position_m == (x0, y0)


def test_apply_refuses_a_move_the_mask_excluded() -> None:
    agent = Agent(_mission(steps=3), 0)
    x0, y0 = agent.position_m
    _believe_occupied(agent, x0 + 1.0, y0)
    d = agent.decide(np.ones(4, dtype=bool))
    plus_x = action_set(hover=False).index((1, 0))
    forged = type(d)(
        **{**d.as_dict(), "action": plus_x, "action_name": ACTION_NAMES[plus_x], "position_m": (x0 + 1.0, y0)}
    )
    with pytest.raises(ValueError, match="not admissible"):
        agent.apply(forged)
    assert agent.position_m == (x0, y0) and agent.phase == "move"


def test_checkpoint_and_restore_continue_bit_identically() -> None:
    mission = _mission(steps=6, epsilon=True, horizon=2)
    a = Agent(mission, 3)
    _believe_occupied(a, a.position_m[0] + 1.0, a.position_m[1])
    free = np.ones(4, dtype=bool)
    for _ in range(2):
        a.apply(a.decide(free))
        a.observe(_empty_scan(a), 0.0)
    saved = a.checkpoint()
    b = Agent.restore(mission, 3, saved)
    assert b.checkpoint() == saved
    while not a.done:
        da, db = a.decide(free), b.decide(free)
        assert (da.action, da.position_m, da.explored, da.q) == (db.action, db.position_m, db.explored, db.q)
        a.apply(da)
        b.apply(db)
        a.observe(_empty_scan(a), 0.0)
        b.observe(_empty_scan(b), 0.0)
    assert math.isclose(a.belief.entropy(), b.belief.entropy(), rel_tol=0, abs_tol=0)
    with pytest.raises(ValueError, match="checkpoint version"):
        Agent.restore(mission, 3, {**saved, "version": 99})


# --- apply: only the decision of this step, as decided ----------------------------------------------


def test_apply_needs_the_decision_of_this_step() -> None:
    agent = Agent(_mission(steps=3), 0)
    free = np.ones(4, dtype=bool)
    with pytest.raises(ValueError, match=r"^apply\(\) needs a decide\(\) of this step first$"):
        agent.apply(Decision(0, 0, "+x", (2.0, 4.5), None, 0, 0.0, False))
    d = agent.decide(free)
    agent.apply(d)
    assert agent.phase == "observe"
    with pytest.raises(ValueError, match=r"needs a decide\(\) of this step first"):
        agent.apply(d)  # the same decision again, before observing: phase observe, mask still set
    agent.observe(_empty_scan(agent), 0.0)
    d1 = agent.decide(free)
    stale = Decision(**{**d.as_dict(), "step": 0})
    with pytest.raises(ValueError, match=r"^decision is for step 0, the agent is at step 1$"):
        agent.apply(stale)
    with pytest.raises(
        ValueError, match=r"^move 7 from .* is not admissible \(proximity verdict / geofence\)$"
    ):
        agent.apply(Decision(**{**d1.as_dict(), "action": 7}))
    off = Decision(**{**d1.as_dict(), "position_m": (d1.position_m[0] + 0.5, d1.position_m[1])})
    with pytest.raises(ValueError, match=r"^decision position .* does not match move"):
        agent.apply(off)
    assert agent.apply(d1) == d1.position_m


def test_apply_refuses_an_action_index_just_past_the_mask() -> None:
    agent = Agent(_mission(steps=3), 0)  # no hover: a mask of 4 moves, index 4 is HOVER_INDEX
    d = agent.decide(np.ones(4, dtype=bool))
    assert len(agent._mask) == 4 and HOVER_INDEX == 4
    with pytest.raises(ValueError, match=r"^move 5 from"):
        agent.apply(Decision(**{**d.as_dict(), "action": 5}))
    with pytest.raises(ValueError, match=r"^move '\+x'|^move \+x"):
        x0, y0 = agent.position_m
        _believe_occupied(agent, x0 + 1.0, y0)
        agent._mask = agent.first_move_mask(np.ones(4, dtype=bool))
        plus_x = action_set(hover=False).index((1, 0))
        agent.apply(
            Decision(**{**d.as_dict(), "action": plus_x, "action_name": "+x", "position_m": (x0 + 1.0, y0)})
        )


def test_a_hover_decision_applies_in_place() -> None:
    agent = Agent(_mission(steps=3, hover=True), 0)
    x0, y0 = agent.position_m
    for dx, dy in action_set(hover=False):
        if agent.mission.grid.contains(x0 + dx, y0 + dy):
            _believe_occupied(agent, x0 + dx, y0 + dy)
    d = agent.decide(np.ones(4, dtype=bool))
    assert d.action == HOVER_INDEX
    assert agent.apply(d) == (x0, y0) and agent.cell == (0, 0) and agent.history_m[-1] == (x0, y0)


# --- checkpoint / restore: every phase, every field ---------------------------------------------------


def test_checkpoint_names_its_mission_and_seed_and_restores_mid_step() -> None:
    mission = _mission(steps=5, epsilon=True, horizon=2)
    a = Agent(mission, 7)
    free = np.ones(4, dtype=bool)
    plus_x = action_set(hover=False).index((1, 0))
    for _ in range(2):  # two moves in +x: the lattice offset (2, 0) is not symmetric
        a.apply(a.decide_external(free, plus_x))
        a.observe(_empty_scan(a), 0.0)
    d = a.decide(free)  # phase "move": the decision is pending
    saved = a.checkpoint()
    assert saved["mission"] == mission.name and saved["seed"] == 7 and saved["phase"] == "move"
    assert saved["offset"] == [2, 0] and saved["mask"] == a._mask.tolist()
    b = Agent.restore(mission, 7, json.loads(json.dumps(saved)))
    assert b.cell == (2, 0) and b.position_m == a.position_m and b.phase == "move"
    assert b._mask is not None and b._mask.dtype == bool and b._mask.tolist() == a._mask.tolist()
    assert b._pending == d
    assert b.apply(d) == a.apply(d)
    assert b.checkpoint() == a.checkpoint()


@pytest.mark.parametrize("phase", ["initial", "decide", "move", "observe"])
def test_every_phase_restores(phase: str) -> None:
    mission = _mission(steps=3, initial_scan=True)
    a = Agent(mission, 1)
    if phase != "initial":
        a.observe_initial(_empty_scan(a), 0.0)
    if phase in ("move", "observe"):
        d = a.decide(np.ones(4, dtype=bool))
        if phase == "observe":
            a.apply(d)
    assert a.phase == phase
    b = Agent.restore(mission, 1, a.checkpoint())
    assert b.phase == phase and b.checkpoint() == a.checkpoint()


def test_restore_refuses_a_foreign_belief_or_phase() -> None:
    mission = _mission(steps=3)
    saved = Agent(mission, 0).checkpoint()
    with pytest.raises(ValueError, match=r"^checkpoint version 2, expected 1$"):
        Agent.restore(mission, 0, {**saved, "version": 2})
    small = np.zeros((3, 3)).tolist()
    with pytest.raises(
        ValueError, match=r"^checkpoint belief has shape \(3, 3\), the mission grid \(21, 21\)$"
    ):
        Agent.restore(mission, 0, {**saved, "logodds": small})
    with pytest.raises(ValueError, match=r"checkpoint belief has shape \(21, 21\)"):
        Agent.restore(mission, 0, {**saved, "observed": [[True] * 3] * 3})
    with pytest.raises(ValueError, match=r"^checkpoint phase 'flying' is unknown$"):
        Agent.restore(mission, 0, {**saved, "phase": "flying"})


# --- decide: phases, what a decision reports ---------------------------------------------------------


def test_decide_only_in_the_decide_phase() -> None:
    agent = Agent(_mission(steps=1, initial_scan=True), 0)
    free = np.ones(4, dtype=bool)
    with pytest.raises(
        RuntimeError, match=r"^the mission has initial_scan set: call observe_initial\(\) first$"
    ):
        agent.decide(free)
    agent.observe_initial(_empty_scan(agent), 0.0)
    agent.apply(agent.decide(free))
    with pytest.raises(RuntimeError, match=r"^the last move has not been observed yet: call observe\(\)$"):
        agent.decide(free)
    agent.observe(_empty_scan(agent), 0.0)
    with pytest.raises(RuntimeError, match=r"^the mission is complete \(1 of 1 steps\)$"):
        agent.decide(free)


def test_a_planned_decision_reports_its_q_and_search_an_explored_or_forced_one_does_not() -> None:
    free = np.ones(4, dtype=bool)
    planned = Agent(_mission(steps=4, horizon=2), 0).decide(free)
    assert not planned.explored and isinstance(planned.q, float) and planned.n_evaluated > 0
    assert 0.0 <= planned.decision_time_s < 60.0
    explored = [
        d for seed in range(20) if (d := Agent(_mission(steps=8, epsilon=True), seed).decide(free)).explored
    ]
    assert explored and all(d.q is None and d.n_evaluated == 0 for d in explored)


def test_one_admissible_move_is_taken_not_hovered() -> None:
    agent = Agent(_mission(steps=3), 0)
    x0, y0 = agent.position_m
    moves = action_set(hover=False)
    keep = moves.index((0, 1))  # only +y stays free
    for a, (dx, dy) in enumerate(moves):
        if a != keep and agent.mission.grid.contains(x0 + dx, y0 + dy):
            _believe_occupied(agent, x0 + dx, y0 + dy)
    assert agent.first_move_mask(np.ones(4, dtype=bool)).tolist() == [a == keep for a in range(4)]
    d = agent.decide(np.ones(4, dtype=bool))
    assert d.action == keep and d.position_m == (x0, y0 + 1.0)


def test_the_mask_covers_hover_when_the_mission_hovers() -> None:
    agent = Agent(_mission(steps=3, hover=True), 0)
    mask = agent.first_move_mask(np.ones(4, dtype=bool))
    assert len(mask) == 5 and bool(mask[HOVER_INDEX])


def test_a_fixed_path_policy_follows_its_moves_step_by_step() -> None:
    """fixed:T2 (missions/trajectories/T2.yaml) reads the step counter: +y four times first."""
    agent = Agent(_mission(steps=4, name="fixed", trajectory="T2"), 0)
    x0, y0 = agent.position_m
    for k in range(4):
        d = agent.decide(np.ones(4, dtype=bool))
        assert d.position_m == (x0, y0 + k + 1.0), (k, d)
        agent.apply(d)
        agent.observe(_empty_scan(agent), 0.0)


def test_an_index_past_a_hover_mask_is_refused_cleanly() -> None:
    agent = Agent(_mission(steps=3, hover=True), 0)
    d = agent.decide(np.ones(4, dtype=bool))
    assert len(agent._mask) == 5
    with pytest.raises(ValueError, match=r"^move 5 from .* is not admissible"):
        agent.apply(Decision(**{**d.as_dict(), "action": 5}))


def test_a_truncated_horizon_plans_to_the_last_step() -> None:
    """policy.truncate_horizon: the look-ahead horizon is min(T_H, T_M - k), so it needs T_M."""
    agent = Agent(_mission(steps=3, horizon=4, truncate_horizon=True), 0)
    free = np.ones(4, dtype=bool)
    evaluated = []
    while not agent.done:
        d = agent.decide(free)
        evaluated.append(d.n_evaluated)
        agent.apply(d)
        agent.observe(_empty_scan(agent), 0.0)
    assert len(evaluated) == 3 and evaluated[-1] <= evaluated[0]


def test_a_planned_decision_carries_its_q_per_move_and_round_trips() -> None:
    """q_moves: the best Q of each first move in action_set order, None where the mask excludes the
    move; the chosen move's entry is its q; as_dict/from_dict (JSON) round-trips, and a decision
    saved before the field existed restores with an empty tuple."""
    agent = Agent(_mission(steps=4, horizon=2), 0)
    x0, y0 = agent.position_m
    blocked = action_set(hover=False).index((1, 0))
    _believe_occupied(agent, x0 + 1.0, y0)
    d = agent.decide(np.ones(4, dtype=bool))
    assert len(d.q_moves) == 4 and d.q_moves[blocked] is None
    mask = agent.first_move_mask(np.ones(4, dtype=bool))
    assert [v is not None for v in d.q_moves] == mask.tolist()
    assert d.q is not None and d.q_moves[d.action] == d.q
    assert max(v for v in d.q_moves if v is not None) <= d.q + 1e-9
    back = Decision.from_dict(json.loads(json.dumps(d.as_dict())))
    assert back == d
    old = {k: v for k, v in d.as_dict().items() if k != "q_moves"}
    assert Decision.from_dict(old).q_moves == ()
    saved = agent.checkpoint()
    assert Agent.restore(agent.mission, 0, saved)._pending == d
    del saved["pending"]["q_moves"]
    assert Agent.restore(agent.mission, 0, saved)._pending == Decision(**{**old, "position_m": d.position_m})
    greedy = Agent(_mission(steps=4, name="greedy"), 0).decide(np.ones(4, dtype=bool))
    assert greedy.q_moves[greedy.action] == greedy.q
    sweep = Agent(_mission(steps=4, name="sweep"), 0).decide(np.ones(4, dtype=bool))
    assert sweep.q_moves == ()
