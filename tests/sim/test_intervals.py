"""95 % intervals of Monte-Carlo means (sim/intervals.py) and the evaluation's choice between them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy import stats

from sim import intervals
from sim.evaluation import BERNOULLI_METRICS, BOUNDED_METRICS, METRICS, aggregate, markdown


def test_t_interval_is_scipys_student_t() -> None:
    v = np.array([3.1, 2.4, 5.0, 4.2, 3.3, 2.9])
    low, high = intervals.t_interval(v)
    ref = stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
    assert (low, high) == pytest.approx(ref, rel=1e-12)


def test_bootstrap_stays_inside_0_1_where_t_does_not() -> None:
    """A rare event (P_D near 0) and a near-certain one (near 1): the t interval leaves [0, 1]."""
    low_rate = np.array([0.0] * 18 + [0.9, 1.0])
    t_low, _ = intervals.t_interval(low_rate)
    b_low, b_high = intervals.bootstrap_interval(low_rate)
    assert t_low < 0.0 and 0.0 <= b_low < low_rate.mean() < b_high <= 1.0
    high_rate = 1.0 - low_rate
    _, t_high = intervals.t_interval(high_rate)
    b_low, b_high = intervals.bootstrap_interval(high_rate)
    assert t_high > 1.0 and 0.0 <= b_low < high_rate.mean() < b_high <= 1.0


def test_bootstrap_is_deterministic_and_degenerate_cases_are_the_mean() -> None:
    v = np.random.default_rng(3).beta(2.0, 5.0, 25)
    assert intervals.bootstrap_interval(v) == intervals.bootstrap_interval(v.copy())
    assert intervals.bootstrap_interval(np.array([0.4])) == (0.4, 0.4)
    assert intervals.bootstrap_interval(np.full(7, 0.25)) == (0.25, 0.25)
    assert intervals.t_interval(np.array([2.0])) == (2.0, 2.0)
    assert all(math.isnan(x) for x in intervals.bootstrap_interval(np.array([])))


@pytest.mark.parametrize(("a", "b", "n"), [(2.0, 2.0, 20), (1.0, 6.0, 40)])
def test_bootstrap_coverage_is_near_95_percent(a: float, b: float, n: int) -> None:
    """Coverage of the true mean over 200 samples of Beta(a, b) (seed 11): 95 % nominal; binomial
    sd at 200 repetitions is 1.5 %, the bootstrap undercovers a little at small n: [0.89, 0.99]."""
    rng = np.random.default_rng(11)
    mu = a / (a + b)
    hits = 0
    for _ in range(200):
        low, high = intervals.bootstrap_interval(rng.beta(a, b, n))
        assert 0.0 <= low <= high <= 1.0
        hits += low <= mu <= high
    assert 0.89 <= hits / 200 <= 0.99


def _rows(values: dict[str, list[float]]) -> list[dict[str, Any]]:
    n = len(next(iter(values.values())))
    base = {key: 1.0 for key, _, _ in METRICS}
    return [{"mission": "m", "policy": "p", **base, **{k: v[i] for k, v in values.items()}} for i in range(n)]


def test_aggregate_uses_the_bootstrap_for_bounded_quantities_and_t_otherwise() -> None:
    bounded = {"final_pd", "mean_pd", "detection_rate", "error_rate_observed", "error_rate_all",
               "final_p_present", "final_p_error", "map_location_error_m"}  # fmt: skip
    assert bounded == BOUNDED_METRICS
    pd = [0.0] * 9 + [0.8]
    miss_m = [0.0] * 9 + [12.0]  # the MAP location right in 9 episodes, 12 m off in one
    reward = [10.0, 12.0, 9.5, 11.0, 10.5, 13.0, 8.0, 10.0, 11.5, 12.5]
    (entry,) = aggregate(
        _rows({"mean_pd": pd, "final_pd": pd, "map_location_error_m": miss_m, "discounted_reward": reward})
    )
    for key in BOUNDED_METRICS:
        assert entry[key]["ci95_method"] == "bootstrap"
    for key in ("mean_pd", "final_pd"):
        s = entry[key]
        assert 0.0 <= s["ci95_low"] < s["mean"] < s["ci95_high"] <= 1.0
        assert stats.t.interval(0.95, 9, loc=np.mean(pd), scale=stats.sem(pd))[0] < 0.0  # t would leave
    s = entry["map_location_error_m"]
    assert s["mean"] == pytest.approx(1.2)
    assert 0.0 <= s["ci95_low"] < s["mean"] < s["ci95_high"] <= 12.0
    assert stats.t.interval(0.95, 9, loc=1.2, scale=stats.sem(miss_m))[0] < 0.0  # a negative distance
    r = entry["discounted_reward"]
    assert r["ci95_method"] == "t"
    assert (r["ci95_low"], r["ci95_high"]) == pytest.approx(
        stats.t.interval(0.95, 9, loc=np.mean(reward), scale=stats.sem(reward))
    )
    assert "BCa bootstrap" in markdown([entry])


def test_paired_difference_is_the_t_interval_of_the_differences_by_hand() -> None:
    """a - b = [0.5, 0.5, -0.5, 2.0]: mean 0.625, sd = sqrt(((-.125)^2 * 2 + 1.125^2 + 1.375^2) / 3)
    = 1.030776, t_{0.975, 3} = 3.182446, half-width = 3.182446 * 1.030776 / 2 = 1.640195."""
    d = intervals.paired_difference([1.0, 2.0, 3.0, 4.0], [0.5, 1.5, 3.5, 2.0])
    assert d["mean"] == pytest.approx(0.625, abs=1e-12)
    assert d["std"] == pytest.approx(1.030776406, abs=1e-8)
    assert (d["ci95_low"], d["ci95_high"]) == pytest.approx((0.625 - 1.640195, 0.625 + 1.640195), abs=1e-5)
    assert d["n"] == 4 and d["ci95_method"] == "paired-t"
    # pairing matters: the unpaired t interval of a shift of 0.1 with large spread includes 0, the
    # paired one (the same seeds) does not
    a = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    d = intervals.paired_difference(a + 0.1 + np.array([0.01, -0.01, 0.0, 0.02, -0.02]), a)
    assert 0.0 < d["ci95_low"] < 0.1 < d["ci95_high"] < 0.2
    with pytest.raises(ValueError, match="shape"):
        intervals.paired_difference([1.0, 2.0], [1.0])


@pytest.mark.parametrize(("k", "n"), [(0, 1), (1, 1), (0, 200), (200, 200), (0, 5), (5, 5), (3, 7)])
def test_wilson_stays_inside_0_1_at_the_extremes(k: int, n: int) -> None:
    low, high = intervals.wilson_interval(k, n)
    assert 0.0 <= low <= k / n <= high <= 1.0
    assert high - low > 0.0  # never a zero-width interval, not even at k = 0 or k = n


def test_wilson_matches_the_score_formula_and_refuses_bad_counts() -> None:
    """k = 5, n = 10: centre 0.5, half = 1.959964 / (1 + 0.384146) * sqrt(0.025 + 0.0096036) = 0.263407."""
    low, high = intervals.wilson_interval(5, 10)
    assert (low, high) == pytest.approx((0.5 - 0.263407, 0.5 + 0.263407), abs=1e-5)
    assert all(math.isnan(x) for x in intervals.wilson_interval(0, 0))
    with pytest.raises(ValueError, match="successes = 4, n = 3"):
        intervals.wilson_interval(4, 3)
    with pytest.raises(ValueError, match="0 or 1"):
        intervals.summarise_bernoulli([0.0, 0.5])


@pytest.mark.parametrize("values", [[0.0] * 30, [1.0] * 30, [0.0], [1.0], [0.0] * 29 + [1.0]])
def test_bootstrap_and_wilson_stay_inside_0_1_all_0_all_1_and_n_1(values: list[float]) -> None:
    v = np.array(values)
    for s in (intervals.summarise(v, "bootstrap"), intervals.summarise_bernoulli(values)):
        assert 0.0 <= s["ci95_low"] <= s["mean"] <= s["ci95_high"] <= 1.0


def test_ratio_of_means_bootstrap_covers_the_ratio_and_is_paired() -> None:
    rng = np.random.default_rng(5)
    b = rng.normal(100.0, 20.0, 60)
    a = 1.03 * b + rng.normal(0.0, 1.0, 60)  # 3 % above b, seed by seed
    r = intervals.ratio_of_means(a, b)
    assert r["mean"] == pytest.approx(a.mean() / b.mean(), rel=1e-12)
    assert r["ci95_low"] < r["mean"] < r["ci95_high"]
    assert r["ci95_low"] > 1.0 and r["ci95_high"] < 1.05  # paired: the seed-to-seed spread cancels
    assert intervals.ratio_of_means(a, b) == r  # fixed bootstrap seed
    same = intervals.ratio_of_means([2.0, 2.0], [4.0, 4.0])
    assert (same["mean"], same["ci95_low"], same["ci95_high"]) == (0.5, 0.5, 0.5)
    with pytest.raises(ValueError, match="mean\\(b\\) = 0"):
        intervals.ratio_of_means([1.0], [0.0])


def test_aggregate_keeps_seconds_in_s_keys_and_wilson_for_decisions() -> None:
    """results.json: ``mean_decision_time_s`` holds seconds (the mean of the episodes' values), the table's
    ``mean_decision_time_ms`` the same in milliseconds; a per-episode decision gets Wilson's interval."""
    times_s = [0.0021, 0.0025, 0.0019, 0.0030]
    rows = _rows({"mean_decision_time_s": times_s, "final_detection_correct": [1.0, 1.0, 1.0, 1.0]})
    (entry,) = aggregate(rows)
    assert entry["mean_decision_time_s"]["mean"] == pytest.approx(np.mean(times_s), rel=1e-12)
    assert entry["mean_decision_time_ms"]["mean"] == pytest.approx(1e3 * np.mean(times_s), rel=1e-12)
    for key in BERNOULLI_METRICS:
        assert entry[key]["ci95_method"] == "wilson"
    s = entry["final_detection_correct"]
    assert s["mean"] == 1.0 and s["ci95_high"] == 1.0 and 0.0 < s["ci95_low"] < 1.0
    assert "decision time [ms] | 2.38" in markdown([entry])


def test_aggregate_leaves_out_a_metric_no_episode_has() -> None:
    rows = _rows({"discounted_reward": [1.0, 2.0]})
    for r in rows:
        r["map_location_error_m"] = None  # a target-absent world
        del r["final_p_present"]
    (entry,) = aggregate(rows)
    assert "map_location_error_m" not in entry and "final_p_present" not in entry
    md = markdown([entry])
    assert "MAP target location error" not in md and "discounted joint reward" in md


def test_aggregate_averages_a_metric_over_the_episodes_that_have_it() -> None:
    """The time to locate is the mean over the episodes that located the target; the rate of those
    that did counts every episode."""
    rows = _rows({"located": [1.0, 1.0, 0.0]})
    for r, k in zip(rows, (4, 8, None), strict=True):
        r["steps_to_locate"] = k
    (entry,) = aggregate(rows)
    assert entry["steps_to_locate"]["mean"] == 6.0 and entry["steps_to_locate"]["n"] == 2
    assert entry["located"]["mean"] == pytest.approx(2 / 3) and entry["located"]["n"] == 3
