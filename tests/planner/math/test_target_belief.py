"""The target belief of planner/math/target_belief.py (docs/model.md C.8) against hand computations:
a 2-hypothesis Bayes update with the noncentral chi2 density evaluated independently as its Poisson
mixture of central chi2 densities, the expected-LOS mixture, presence rising with a strong statistic
and falling with a null one (statistics drawn from the real-sample detector, fixed seeds), P_e."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from planner.math.detector import simulate_statistic, threshold
from planner.math.target_belief import TargetBelief, error_probability, log_likelihood_ratio, update

N_S = 200


def _ncx2_pdf_poisson(x: float, k: int, lam: float, terms: int = 600) -> float:
    """sum_j Pois(j; lam/2) chi2.pdf(x; k + 2j): independent of scipy's ncx2."""
    j = np.arange(terms)
    return float((stats.poisson.pmf(j, lam / 2.0) * stats.chi2.pdf(x, k + 2 * j)).sum())


def test_two_hypotheses_and_absent_by_hand() -> None:
    pts = np.array([[1.0, 1.0], [4.0, 2.0]])
    b = TargetBelief(pts, np.array([0.3, 0.7]), 0.6)
    stat, lam = 260.0, np.array([80.0, 10.0])
    f0 = stats.chi2.pdf(stat, N_S)
    f = np.array([_ncx2_pdf_poisson(stat, N_S, float(v)) for v in lam])
    joint = np.array([0.6 * 0.3 * f[0], 0.6 * 0.7 * f[1], 0.4 * f0])
    post = joint / joint.sum()
    out = update(b, stat, lam, N_S)
    assert out.p_present == pytest.approx(post[0] + post[1], rel=1e-9)
    assert out.weights == pytest.approx(post[:2] / (post[0] + post[1]), rel=1e-9)
    # the expected-LOS mixture: f_k = P_LOS f(lam_k) + (1 - P_LOS) f0
    pc = np.array([0.25, 0.9])
    fm = pc * f + (1 - pc) * f0
    joint = np.array([0.6 * 0.3 * fm[0], 0.6 * 0.7 * fm[1], 0.4 * f0])
    post = joint / joint.sum()
    out = update(b, stat, lam, N_S, p_clear=pc)
    assert out.p_present == pytest.approx(post[0] + post[1], rel=1e-9)
    assert out.weights == pytest.approx(post[:2] / (post[0] + post[1]), rel=1e-9)


def test_log_likelihood_ratio_is_safe_far_in_the_tails() -> None:
    """Statistics where both densities underflow to 0 still give finite log ratios of the right sign."""
    lam = np.array([0.0, 50.0, 2000.0])
    hi = log_likelihood_ratio(20_000.0, lam, N_S)
    lo = log_likelihood_ratio(1.0, lam, N_S)
    assert np.isfinite(hi).all() and np.isfinite(lo).all()
    assert hi[0] == 0.0 and hi[2] > hi[1] > 0.0
    assert lo[0] == 0.0 and lo[2] < lo[1] < 0.0
    b = update(TargetBelief(np.zeros((3, 2)) + [[0, 0], [1, 0], [2, 0]], np.ones(3), 0.5), 20_000.0, lam, N_S)
    assert b.weights[2] == pytest.approx(1.0) and b.p_present < 1.0 and np.isfinite(b.weights).all()


@pytest.mark.parametrize("seed", range(4))
def test_presence_rises_with_a_strong_statistic_and_falls_with_a_null_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lam = np.array([150.0, 60.0, 20.0])
    b0 = TargetBelief(np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]]), np.ones(3), 0.5)
    strong = simulate_statistic(150.0, N_S, 1, rng)[0]
    null = simulate_statistic(0.0, N_S, 1, rng)[0]
    up, down = update(b0, float(strong), lam, N_S), update(b0, float(null), lam, N_S)
    assert up.p_present > 0.99 and up.weights[2] < up.weights[0]
    assert down.p_present < 0.5
    b = b0
    for s in simulate_statistic(150.0, N_S, 5, rng):
        b = update(b, float(s), lam, N_S)
    assert int(np.argmax(b.weights)) == 0 and b.weights[0] > 0.9  # five scans: the location too
    b = b0
    for s in simulate_statistic(0.0, N_S, 10, rng):
        b = update(b, float(s), lam, N_S)
    # ten null scans: most likely absent, and what presence is left sits on the weak (far) hypothesis
    assert b.p_present < 0.15 and b.weights[2] > 0.99


def test_a_known_point_stays_known_and_present() -> None:
    b = TargetBelief(np.array([[10.0, 0.0]]), np.ones(1), 1.0)
    for s in (0.0, 150.0, 5000.0):
        out = update(b, s, np.array([100.0]), N_S)
        assert out.p_present == 1.0 and out.weights.tolist() == [1.0]
    assert b.map_location_m() == (10.0, 0.0) and b.location_std_m() == 0.0


def test_map_location_std_and_round_trip() -> None:
    b = TargetBelief(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([3.0, 1.0]), 0.8)
    assert b.map_location_m() == (0.0, 0.0)
    assert b.location_std_m() == pytest.approx(math.sqrt(0.25 * 25.0))
    assert TargetBelief.from_dict(b.as_dict()).as_dict() == b.as_dict()
    assert TargetBelief(b.points_m, b.weights, 0.0).map_location_m() is None


def test_error_probability_is_the_papers_pe() -> None:
    assert error_probability(0.9, 1e-3, 1.0) == pytest.approx(0.1)
    assert error_probability(0.9, 1e-3, 0.0) == pytest.approx(1e-3)
    assert error_probability(0.5, 0.1, 0.5) == pytest.approx(0.5 * 0.5 + 0.1 * 0.5)
    assert float(threshold(1e-3, N_S)) > N_S  # the statistic scale these tests use


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points_m": np.zeros((0, 2)), "weights": np.ones(0), "p_present": 0.5}, "points_m"),
        ({"points_m": np.zeros((2, 2)), "weights": np.ones(3), "p_present": 0.5}, "weights has 3"),
        ({"points_m": np.zeros((1, 2)), "weights": np.ones(1), "p_present": 1.5}, "p_present = 1.5"),
    ],
)
def test_bad_beliefs_are_refused_naming_the_field(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TargetBelief(**kwargs)  # type: ignore[arg-type]


def test_a_bad_statistic_is_refused() -> None:
    b = TargetBelief(np.zeros((1, 2)), np.ones(1), 0.5)
    with pytest.raises(ValueError, match="detector statistic = nan"):
        update(b, float("nan"), np.ones(1), N_S)
