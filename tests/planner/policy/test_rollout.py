"""The look-ahead's best plan (``SearchResult.plan_m``) and the rollout over base heuristics (E.11)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.math.lattice import action_set, admissible_mask, destination
from planner.math.occupancy import OccupancyGrid
from planner.policy.base import PolicyInput
from planner.policy.baselines import Greedy, Sweep
from planner.policy.config import RewardConfig
from planner.policy.lookahead import Lookahead, brute_force, search
from planner.policy.rewards import RewardModel
from planner.policy.rollout import PathModel, RolloutContext, first_action, rollout_choice
from tests.policy_helpers import Case, random_case

SEEDS = range(30)
TOL = 1e-8  # absolute, on Q values of about 1-100: the two sums differ only in their order


def _input(case: Case, history: tuple[tuple[float, float], ...] | None = None) -> PolicyInput:
    belief = OccupancyGrid(case.model.grid, case.model.radar, clamp=case.model.clamp)
    belief.logodds = case.logodds.copy()
    return PolicyInput(
        belief=belief,
        position_m=case.position_m,
        mask=_agent_mask(case),
        step=0,
        steps=13,
        history_m=history or (case.position_m,),
        rng=np.random.default_rng(0),
    )


def _agent_mask(case: Case) -> np.ndarray:
    """The agent's first-move mask: the proximity verdict (the truth) AND the MAP map (E.1)."""
    return case.mask(False) & admissible_mask(case.model.grid, case.logodds > 0.0, *case.position_m, False)


def _option_a_cases() -> list[Case]:
    """The cases of ``SEEDS`` with option A and an admissible first move: at least 15 of them."""
    cases = [c for c in map(random_case, SEEDS) if c.model.predicted != "B" and _agent_mask(c).any()]
    assert len(cases) >= 15
    return cases


@pytest.mark.parametrize("horizon", [1, 3, 4])
def test_plan_is_a_best_sequence_of_the_chosen_move(horizon: int) -> None:
    """The plan starts with the chosen move, has T_H points one move apart, and its value under
    ``PathModel`` (the option-A reward of that sequence) is the search's and brute force's Q."""
    for case in _option_a_cases():
        mask = _agent_mask(case)
        args = (case.model, case.logodds, case.position_m, mask, horizon, 0.89, False)
        res = search(*args, prune=True)
        ref = brute_force(*args)
        pm = PathModel(case.model, case.logodds, None, 0.89)
        for r in (res, ref):
            assert len(r.plan_m) == horizon, case.label
            assert r.plan_m[0] == destination(case.position_m, r.action), case.label
            steps = np.abs(np.diff(np.array([case.position_m, *r.plan_m]), axis=0)).sum(axis=1)
            assert np.all((steps == 1.0) | (steps == 0.0)), case.label  # moves of 1 m, or a stay
            assert r.q is not None and abs(pm.value(r.plan_m) - r.q) <= TOL, case.label


def test_greedy_candidate_starts_with_the_greedy_baselines_move() -> None:
    for case in _option_a_cases():
        inp = _input(case)
        pm = PathModel(case.model, case.logodds, None, 0.89)
        ctx = RolloutContext(pm, case.position_m, inp.mask)
        path = pm.start()
        ctx.greedy(path, case.position_m, 3, True)
        want = Greedy(case.model).choose(inp).action
        assert first_action(case.position_m, path.positions[0], action_set(False)) == want, case.label
        assert abs(pm.value(path.positions) - path.value) <= TOL, case.label


def test_sweep_candidate_follows_the_sweep_baseline() -> None:
    """Flown step by step on a belief that does not change, the sweep baseline takes the moves of
    the virtual sweep (the same lanes, detours and progress rule on the MAP map)."""
    for case in _option_a_cases():
        pm = PathModel(case.model, case.logodds, None, 0.89)
        occ = case.logodds > 0.0
        start = case.position_m
        ctx = RolloutContext(pm, start, _agent_mask(case))
        virtual = ctx.sweep((start,), 6).positions
        base = Sweep(case.model, start)
        hist, flown = [start], []
        for k in range(6):
            mask = _agent_mask(case) if k == 0 else admissible_mask(case.model.grid, occ, *hist[-1], False)
            inp = PolicyInput(_belief(case), hist[-1], mask, k, 13, tuple(hist), np.random.default_rng(0))
            a = base.choose(inp).action
            nxt = hist[-1] if a >= 4 else destination(hist[-1], a)
            hist.append(nxt)
            flown.append(nxt)
        assert flown == virtual, case.label


def _belief(case: Case) -> OccupancyGrid:
    b = OccupancyGrid(case.model.grid, case.model.radar, clamp=case.model.clamp)
    b.logodds = case.logodds.copy()
    return b


def test_rollout_takes_the_best_candidate_and_an_admissible_move() -> None:
    for case in _option_a_cases():
        inp = _input(case)
        res = search(case.model, case.logodds, case.position_m, inp.mask, 3, 0.89, False)
        pm = PathModel(case.model, case.logodds, None, 0.89)
        best, traj, values = rollout_choice(pm, case.position_m, inp.history_m, inp.mask, res.plan_m, 8)
        assert len(traj) == 8 and values[best] == max(values.values()), case.label
        assert abs(pm.value(traj) - values[best]) <= TOL, case.label
        model = RewardModel(
            case.model.grid,
            case.model.radar,
            clamp=case.model.clamp,
            paper_form=case.model.paper_form,
            reward=case.model.reward_cfg.model_copy(update={"continuation": "rollout"}),
            link=case.model.link,
            pfa=case.model.pfa,
            target_m=case.model.target_m,
        )
        choice = Lookahead(model, horizon=3).choose(inp)
        assert inp.mask[choice.action], case.label


def test_rollout_is_off_by_default_and_named_in_the_reward_config() -> None:
    assert RewardConfig().continuation == "none"
    with pytest.raises(ValueError, match="continuation"):
        RewardConfig(continuation="hold")  # type: ignore[arg-type]
