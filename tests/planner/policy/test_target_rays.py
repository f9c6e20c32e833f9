"""The split LOS rays of the belief-aware detection reward (docs/model.md C.5, D.5): near + far sums give
the product over the crossed cells of ``los_clear_probability``, and the cached far part is reused only
when it is exact (a change far from the position forces a new sum)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.math.detector import detection_probability
from planner.math.grid import Grid
from planner.math.los import los_clear_probability, los_crossings
from planner.policy import rewards
from planner.policy.target_rays import FarSums, RayBatch, TargetRays

G = Grid(0.0, 19.5, 0.0, 14.5, 0.5)
POS = (3.0, 4.0)


def _rays(split_m: float) -> tuple[TargetRays, np.ndarray]:
    pts = np.array([[x, y] for x in np.arange(0.0, 19.6, 1.5) for y in np.arange(0.0, 14.6, 1.25)])
    ray, cells = los_crossings(G, np.broadcast_to(np.array(POS), pts.shape), pts)
    k = len(pts)
    return TargetRays.build(G, POS, split_m, ray, cells, np.zeros(k), np.zeros(k)), pts


def _log_free(b: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.log1p(-b.ravel())
    out.setflags(write=False)
    return out


def test_near_plus_far_is_the_expected_los() -> None:
    rng = np.random.default_rng(3)
    b = rng.uniform(0.0, 0.9, G.shape)
    tr, pts = _rays(4.0)
    assert len(tr.near_cells) > 0 and len(tr.far_cells) > 0  # the split is not trivial here
    want = los_clear_probability(G, b, np.array([POS]), pts)[0]
    np.testing.assert_allclose(np.exp(tr.log_transmittance(_log_free(b))), want, rtol=1e-12, atol=0.0)


def test_far_part_reused_only_when_every_change_is_near() -> None:
    rng = np.random.default_rng(4)
    b = rng.uniform(0.0, 0.9, G.shape)
    tr, _ = _rays(4.0)
    cache = FarSums(G, min_far_cells=0)  # cache even these short rays
    first = cache.log_transmittance(tr, _log_free(b))
    np.testing.assert_allclose(first, tr.log_transmittance(_log_free(b)), rtol=0, atol=1e-12)
    for changed_cell, label in (((7, 9), "near"), ((35, 25), "far")):  # (3.5, 4.5) m / (17.5, 12.5) m
        old = _log_free(b)
        b = b.copy()
        b[changed_cell] = 0.95
        got = cache.log_transmittance(tr, _log_free(b))
        fresh = tr.log_transmittance(_log_free(b))
        np.testing.assert_array_equal(got, fresh, err_msg=label)  # bit-identical either way
        stale = tr.near_sum(_log_free(b)) + tr.far_sum(old)
        if label == "near":  # the far part was reusable: it is the same
            np.testing.assert_allclose(stale, fresh, rtol=0, atol=1e-12)
        else:  # the changed cell lies on far parts: reusing them would be wrong
            assert np.abs(stale - fresh).max() > 1e-3
    assert first.shape == got.shape


def test_a_batch_of_positions_sums_the_same_rays() -> None:
    rng = np.random.default_rng(5)
    lf = _log_free(rng.uniform(0.0, 0.9, G.shape))
    pts = np.array([[x, y] for x in np.arange(0.0, 19.6, 2.5) for y in np.arange(0.0, 14.6, 2.5)])
    rays = []
    for pos in ((3.0, 4.0), (10.0, 7.5), (0.0, 14.5)):
        ray, cells = los_crossings(G, np.broadcast_to(np.array(pos), pts.shape), pts)
        rays.append(TargetRays.build(G, pos, 4.0, ray, cells, np.zeros(len(pts)), np.zeros(len(pts))))
    want = np.stack([tr.log_transmittance(lf) for tr in rays])
    assert (want < -1e-3).any()  # rays cross cells
    np.testing.assert_allclose(RayBatch(rays).log_transmittance(lf), want, rtol=1e-12, atol=1e-12)


def test_reward_model_far_cache_gives_the_definition_over_changing_beliefs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The reward model's per-position path with the far-sum cache on (short split radius, no size
    floor, no batching): expected P_D equals its definition after near and far belief changes."""
    from tests.planner.policy.test_belief_search import _belief_case

    monkeypatch.setattr(rewards, "BATCH_CELLS", 0)
    case, model, tb = _belief_case(0)  # uniform over the cells
    model.split_m = 1.0
    model._far = FarSums(model.grid, min_far_cells=0)
    g = model.grid
    rng = np.random.default_rng(6)
    b = rng.uniform(0.0, 0.9, g.shape)
    pos = [model.position(*case.position_m), model.position(case.position_m[0] + 1.0, case.position_m[1])]
    for step in range(4):
        if step:
            b = b.copy()
            b[int(rng.integers(0, g.nx)), int(rng.integers(0, g.ny))] = rng.uniform(0.0, 0.9)
        got = model.expected_pd(pos, b.ravel(), tb)
        origins = np.array([[p.x_m, p.y_m] for p in pos])
        pl = los_clear_probability(g, b, origins, tb.points_m)
        dx = tb.points_m[None, :, 0] - origins[:, None, 0]
        d = np.hypot(dx, tb.points_m[None, :, 1] - origins[:, None, 1])
        pdc = detection_probability(model.link.noncentrality(d, True), model.xi, model.link.n_samples)
        want = (tb.weights[None, :] * (pdc * pl + model.pd_blocked * (1 - pl))).sum(axis=1)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15, err_msg=f"step {step}")
