"""95 % intervals of a mean over Monte-Carlo episodes (``sim.evaluation``, docs/policy-evaluation.md).

Two kinds, chosen by what the quantity can be:
- unbounded (discounted joint reward, entropy, path length, ...): the Student-t interval of the mean,
  mean ± t_{0.975, n-1} s / sqrt(n);
- bounded to [0, 1] (P_D, map error rates, the detector decision rate: per-episode values in [0, 1],
  not counts of Bernoulli trials, so Wilson's score interval does not apply): the bias-corrected and
  accelerated (BCa) bootstrap of the mean (``scipy.stats.bootstrap``, ``BOOTSTRAP_RESAMPLES``
  resamples, generator seeded with ``BOOTSTRAP_SEED``, so the same values give the same interval;
  the plain percentile bootstrap where BCa is undefined). Both ends are quantiles of bootstrap means
  of values in [0, 1], so the interval never leaves the range, where a t interval would.

With fewer than two values, or values that are all equal, the interval is the mean itself.

Comparisons of two policies on the same seeds (``paired_difference``, ``ratio_of_means``): episode s
of both policies shares the seed s, so their difference is paired. The interval of the mean paired
difference d_s = a_s - b_s is Student-t on the differences, mean(d) ± t_{0.975, n-1} sd(d) / sqrt(n);
the interval of the ratio of means mean(a) / mean(b) is the BCa bootstrap over seeds (a seed's pair is
resampled as one). A per-episode Bernoulli outcome (a final decision correct or not) has Wilson's
score interval of its rate (``wilson_interval``), which lies in [0, 1] for every k and n.
Pure numerics: no I/O.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Literal

import numpy as np
from scipy import stats

Method = Literal["t", "bootstrap"]

BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 20050505  # fixed: the paper's arXiv number, 2005.05057
CONFIDENCE = 0.95


def summarise(values: Sequence[float], method: Method = "t") -> dict[str, float | int | str]:
    """mean, std (ddof 1), the 95 % interval of the mean by ``method``, n and the method's name."""
    v = np.asarray(values, dtype=float)
    n = len(v)
    mean = float(v.mean()) if n else math.nan
    std = float(v.std(ddof=1)) if n > 1 else 0.0
    if method == "t":
        low, high = t_interval(v)
    elif method == "bootstrap":
        low, high = bootstrap_interval(v)
    else:
        raise ValueError(f"method = {method!r}: not 't' or 'bootstrap'")
    return {"mean": mean, "std": std, "ci95_low": low, "ci95_high": high, "n": n, "ci95_method": method}


def t_interval(values: np.ndarray) -> tuple[float, float]:
    """Student-t 95 % interval of the mean (the mean itself for n < 2)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    mean = float(values.mean())
    if n < 2:
        return mean, mean
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1) * values.std(ddof=1) / math.sqrt(n))
    return mean - half, mean + half


def bootstrap_interval(values: np.ndarray) -> tuple[float, float]:
    """BCa-bootstrap 95 % interval of the mean (percentile where BCa is undefined; the mean itself
    for n < 2 or constant values)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    mean = float(values.mean())
    if n < 2 or np.all(values == values[0]):
        return mean, mean
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa on near-degenerate data: NaN, then the percentile
            res = stats.bootstrap(
                (values,),
                np.mean,
                n_resamples=BOOTSTRAP_RESAMPLES,
                confidence_level=CONFIDENCE,
                method=method,
                random_state=np.random.default_rng(BOOTSTRAP_SEED),
                vectorized=True,
            )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(low) and math.isfinite(high):
            break
    return min(low, mean), max(high, mean)


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """Wilson's 95 % score interval of a rate k / n of Bernoulli trials; inside [0, 1] (also for k = 0,
    k = n and n = 1). ``n = 0`` gives NaN."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"successes = {successes}, n = {n}: expected 0 <= successes <= n")
    if n == 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + CONFIDENCE / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends (round-off gives 1 - 1e-16)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def summarise_bernoulli(outcomes: Sequence[bool | float]) -> dict[str, float | int | str]:
    """``summarise`` of per-episode 0/1 outcomes with Wilson's interval of the rate."""
    v = np.asarray(outcomes, dtype=float)
    if not np.all((v == 0.0) | (v == 1.0)):
        raise ValueError(f"outcomes = {v.tolist()[:8]}...: a Bernoulli outcome is 0 or 1")
    n = len(v)
    low, high = wilson_interval(int(v.sum()), n)
    return {
        "mean": float(v.mean()) if n else math.nan,
        "std": float(v.std(ddof=1)) if n > 1 else 0.0,
        "ci95_low": low,
        "ci95_high": high,
        "n": n,
        "ci95_method": "wilson",
    }


def _paired(a: Sequence[float], b: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    va, vb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if va.shape != vb.shape or va.ndim != 1:
        raise ValueError(f"paired values: a has shape {va.shape}, b {vb.shape}; expected equal 1-d")
    return va, vb


def paired_difference(a: Sequence[float], b: Sequence[float]) -> dict[str, float | int | str]:
    """Mean of the per-seed differences a_s - b_s with its Student-t 95 % interval (``a[s]`` and
    ``b[s]`` from the same seed), the standard deviation of the differences and n."""
    va, vb = _paired(a, b)
    return {**summarise(va - vb, "t"), "ci95_method": "paired-t"}


def ratio_of_means(a: Sequence[float], b: Sequence[float]) -> dict[str, float | int | str]:
    """mean(a) / mean(b) with the BCa-bootstrap 95 % interval over seeds (the pair of a seed is resampled
    together; percentile where BCa is undefined; the ratio itself for n < 2 or constant pairs)."""
    va, vb = _paired(a, b)
    n = len(va)
    if n == 0 or float(vb.mean()) == 0.0:
        raise ValueError(f"ratio of means: mean(b) = {float(vb.mean()) if n else math.nan} (n = {n})")
    ratio = float(va.mean() / vb.mean())
    low = high = ratio
    if n >= 2 and not (np.all(va == va[0]) and np.all(vb == vb[0])):

        def stat(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
            return np.asarray(np.mean(x, axis=axis) / np.mean(y, axis=axis))

        for method in ("BCa", "percentile"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = stats.bootstrap(
                    (va, vb),
                    stat,
                    paired=True,
                    n_resamples=BOOTSTRAP_RESAMPLES,
                    confidence_level=CONFIDENCE,
                    method=method,
                    random_state=np.random.default_rng(BOOTSTRAP_SEED),
                    vectorized=True,
                )
            low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
            if math.isfinite(low) and math.isfinite(high):
                break
        low, high = min(low, ratio), max(high, ratio)
    return {"mean": ratio, "ci95_low": low, "ci95_high": high, "n": n, "ci95_method": "bootstrap-paired"}
