"""The belief-aware detection reward (docs/model.md D.5): the optimised search still returns exactly
the brute-force choice and Q values (branch-and-bound included), with random target beliefs (uniform,
candidate points, a known point, partial presence) over the random cases of the exactness test; and
the expected P_D equals its definition sum_k w_k [P_D,bl + (P_D,clear,k - P_D,bl) P_LOS,k]."""

from __future__ import annotations

import numpy as np
import pytest

from planner.math.detector import detection_probability
from planner.math.entropy import sigmoid
from planner.math.los import los_clear_probability
from planner.math.target_belief import TargetBelief
from planner.policy.lookahead import brute_force, search
from planner.policy.rewards import Q_TOL, RewardModel
from tests.policy_helpers import Case, random_case

N_CASES = 60
CHUNKS = 4


def _belief_case(seed: int) -> tuple[Case, RewardModel, TargetBelief]:
    case = random_case(seed)
    m, g = case.model, case.model.grid
    rng = np.random.default_rng(1000 + seed)
    kind = seed % 3
    if kind == 0:  # uniform over the cells
        ii, jj = np.meshgrid(np.arange(g.nx), np.arange(g.ny), indexing="ij")
        pts = np.stack([g.x_min_m + ii.ravel() * g.cell_m, g.y_min_m + jj.ravel() * g.cell_m], axis=1)
    elif kind == 1:  # candidate points anywhere
        pts = np.stack([rng.uniform(g.x_min_m, g.x_max_m, 5), rng.uniform(g.y_min_m, g.y_max_m, 5)], axis=1)
    else:  # a known point
        pts = np.array([[g.x_max_m, g.y_max_m]])
    w = rng.random(len(pts)) + 0.05
    model = RewardModel(
        g,
        m.radar,
        clamp=m.clamp,
        paper_form=m.paper_form,
        reward=m.reward_cfg,
        link=m.link,
        pfa=m.pfa,
        target_m=None,
        predicted=m.predicted,
        plugin=m.plugin,
        detection="belief",
        target_points_m=pts,
    )
    p1 = 1.0 if kind == 2 else float(rng.choice([0.5, 0.9, 0.2]))
    return case, model, TargetBelief(pts, w, p1)


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_belief_search_equals_brute_force(chunk: int) -> None:
    for seed in range(chunk, N_CASES, CHUNKS):
        case, model, tb = _belief_case(seed)
        for hover in (False, True):
            mask = case.mask(hover)
            for horizon in (1, 2, 3, 4):
                ref = brute_force(model, case.logodds, case.position_m, mask, horizon, 0.89, hover, tb)
                for prune in (False, True):
                    got = search(model, case.logodds, case.position_m, mask, horizon, 0.89, hover, prune, tb)
                    where = f"{case.label} T_H={horizon} hover={hover} prune={prune}"
                    assert got.action == ref.action, where
                    if ref.q is not None:
                        assert got.q is not None and abs(got.q - ref.q) <= Q_TOL, where
                    if not prune:
                        x, y = np.array(got.q_actions), np.array(ref.q_actions)
                        assert np.array_equal(np.isinf(x), np.isinf(y)), where
                        fin = np.isfinite(x)
                        assert np.allclose(x[fin], y[fin], rtol=0.0, atol=Q_TOL), where


def test_expected_pd_is_its_definition() -> None:
    case, model, tb = _belief_case(3)
    g = model.grid
    b = sigmoid(case.logodds)
    pos = [model.position(*case.position_m)]
    pts = tb.points_m
    d = np.hypot(pts[:, 0] - case.position_m[0], pts[:, 1] - case.position_m[1])
    lam = model.link.noncentrality(d, True)
    pdc = detection_probability(lam, model.xi, model.link.n_samples)
    pl = los_clear_probability(g, b, np.array([case.position_m]), pts)[0]
    want = float(tb.weights @ (pdc * pl + model.pd_blocked * (1 - pl)))
    got = model.expected_pd(pos, b.ravel(), tb)[0]
    assert got == pytest.approx(want, rel=1e-12, abs=1e-15)
    r_d = model.planned_detection(pos, case.logodds, tb)[0]
    assert r_d == pytest.approx(tb.p_present * want + (1 - tb.p_present) * (1 - model.pfa), rel=1e-12)


def test_unknown_cells_between_uav_and_target_lower_the_planned_pd() -> None:
    """The issue's cause: on the MAP map an unknown cell is free (P_D = 1 behind it); under the belief
    an unknown cell halves P_LOS and a believed-free one keeps it."""
    case, model, _ = _belief_case(2)  # a known point at the far corner
    g = model.grid
    tb = TargetBelief(np.array([[g.x_max_m, g.y_max_m]]), np.ones(1), 1.0)
    pos = [model.position(*case.position_m)]
    free = np.full(g.shape, -model.clamp)
    unknown = np.zeros(g.shape)
    pd_free = model.planned_detection(pos, free, tb)[0]
    pd_unknown = model.planned_detection(pos, unknown, tb)[0]
    assert pd_unknown < pd_free
    assert pd_unknown < model.pd_blocked + 0.5 * (pd_free - model.pd_blocked) + 1e-12
