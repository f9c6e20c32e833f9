"""95 % intervals of a mean over Monte-Carlo episodes (``sim.evaluation``, docs/policy-evaluation.md).

Two kinds, chosen by what the quantity can be:
- unbounded (discounted joint reward, entropy, path length, ...): the Student-t interval of the mean,
  mean ± t_{0.975, n-1} s / sqrt(n);
- bounded (P_D, map error rates, the detector decision rate: per-episode values in [0, 1], not counts
  of Bernoulli trials, so Wilson's score interval does not apply; the MAP location error, >= 0, mostly
  0 with a few far misses): the bias-corrected and
  accelerated (BCa) bootstrap of the mean (``scipy.stats.bootstrap``, ``BOOTSTRAP_RESAMPLES``
  resamples, generator seeded with ``BOOTSTRAP_SEED``, so the same values give the same interval;
  the plain percentile bootstrap where BCa is undefined). Both ends are quantiles of bootstrap means
  of the values, so the interval never leaves their range, where a t interval would.

With fewer than two values, or values that are all equal, the interval is the mean itself.

Comparisons of two policies on the same seeds (``paired_difference``, ``ratio_of_means``): episode s
of both policies shares the seed s, so their difference is paired. The interval of the mean paired
difference d_s = a_s - b_s is Student-t on the differences, mean(d) ± t_{0.975, n-1} sd(d) / sqrt(n);
the interval of the ratio of means mean(a) / mean(b) is the BCa bootstrap over seeds (a seed's pair is
resampled as one). A per-episode Bernoulli outcome (a final decision correct or not) has Wilson's
score interval of its rate (``wilson_interval``), which lies in [0, 1] for every k and n.

The look-ahead against the best baseline (``compare``, docs/policy-evaluation.md), per mission and
look-ahead policy (a spec ``lookahead`` or ``lookahead:PRESET``) against the other policies of the
mission (the baselines; another look-ahead is not a baseline):
- discounted joint reward: the best baseline is the one with the highest mean; the paired per-seed
  difference look-ahead - baseline with its Student-t 95 % interval. The claim "at least every
  baseline's mean" holds when the mean difference is >= 0; the interval says whether the data
  exclude the opposite;
- final map entropy H: the best baseline is the one with the lowest mean; the paired difference and
  the ratio of means H_look-ahead / H_baseline with its paired BCa-bootstrap interval; "within 5 % of
  the best baseline's entropy": ratio <= 1.05.
Pure numerics: no I/O.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any, Literal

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
    low, high = _bootstrap((values,), np.mean, paired=False)
    return min(low, mean), max(high, mean)


def _bootstrap(samples: tuple[np.ndarray, ...], statistic: Any, paired: bool) -> tuple[float, float]:
    """The 95 % BCa bootstrap interval of ``statistic`` (the percentile one where BCa is undefined),
    ``BOOTSTRAP_RESAMPLES`` resamples from a generator seeded with ``BOOTSTRAP_SEED``."""
    low = high = math.nan
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa on near-degenerate data: NaN, then the percentile
            res = stats.bootstrap(
                samples,
                statistic,
                paired=paired,
                n_resamples=BOOTSTRAP_RESAMPLES,
                confidence_level=CONFIDENCE,
                method=method,
                random_state=np.random.default_rng(BOOTSTRAP_SEED),
                vectorized=True,
            )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(low) and math.isfinite(high):
            break
    return low, high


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

        low, high = _bootstrap((va, vb), stat, paired=True)
        low, high = min(low, ratio), max(high, ratio)
    return {"mean": ratio, "ci95_low": low, "ci95_high": high, "n": n, "ci95_method": "bootstrap-paired"}


#: "within 5 %": the look-ahead's mean final entropy at most this times the best baseline's.
ENTROPY_RATIO_MAX = 1.05
REWARD_KEY = "discounted_reward"
ENTROPY_KEY = "final_entropy_nats"


def is_lookahead(policy: str) -> bool:
    """A look-ahead spec: ``lookahead`` or ``lookahead:PRESET``."""
    return policy == "lookahead" or policy.startswith("lookahead:")


def _rows_by_seed(rows: Sequence[dict[str, Any]], key: str) -> dict[int, float]:
    return {int(r["seed"]): float(r[key]) for r in rows}


def _common_seeds(a: dict[int, float], b: dict[int, float]) -> tuple[list[float], list[float]]:
    seeds = sorted(set(a) & set(b))
    return [a[s] for s in seeds], [b[s] for s in seeds]


def _mean(v: dict[int, float]) -> float:
    return sum(v.values()) / len(v)


def compare(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per (mission, look-ahead policy) with a baseline in the mission, in first-seen order
    (see the module docstring for the keys' meaning)."""
    groups: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault(r["mission"], {}).setdefault(r["policy"], []).append(r)
    out = []
    for mission, policies in groups.items():
        baselines = {p: rs for p, rs in policies.items() if not is_lookahead(p)}
        if not baselines:
            continue
        reward = {p: _rows_by_seed(rs, REWARD_KEY) for p, rs in baselines.items()}
        entropy = {p: _rows_by_seed(rs, ENTROPY_KEY) for p, rs in baselines.items()}
        best_r = max(reward, key=lambda p: _mean(reward[p]))
        best_h = min(entropy, key=lambda p: _mean(entropy[p]))
        for policy, rs in policies.items():
            if not is_lookahead(policy):
                continue
            la_r, base_r = _common_seeds(_rows_by_seed(rs, REWARD_KEY), reward[best_r])
            la_h, base_h = _common_seeds(_rows_by_seed(rs, ENTROPY_KEY), entropy[best_h])
            d_r = paired_difference(la_r, base_r)
            d_h = paired_difference(la_h, base_h)
            ratio = ratio_of_means(la_h, base_h)
            out.append(
                {
                    "mission": mission,
                    "policy": policy,
                    "seeds": len(la_r),
                    "reward_baseline": best_r,
                    "reward_difference": d_r,
                    "reward_holds": float(d_r["mean"]) >= 0.0,
                    "reward_interval_above_0": float(d_r["ci95_low"]) > 0.0,
                    "entropy_baseline": best_h,
                    "entropy_difference_nats": d_h,
                    "entropy_ratio": ratio,
                    "entropy_within_5pct": float(ratio["mean"]) <= ENTROPY_RATIO_MAX,
                }
            )
    return out


def _ci(s: dict[str, Any], fmt: str) -> str:
    return f"{s['mean']:{fmt}} [{s['ci95_low']:{fmt}}, {s['ci95_high']:{fmt}}]"


def _verdict(holds: bool, strict: bool | None = None) -> str:
    if not holds:
        return "**no**"
    return "yes" if strict is None or strict else "yes (interval includes 0)"


def comparison_markdown(comparisons: Sequence[dict[str, Any]]) -> str:
    """The paired table of results.md (empty without a comparison)."""
    if not comparisons:
        return ""
    lines = [
        "## Look-ahead vs the best baseline (paired by seed)",
        "",
        "| mission | look-ahead | best baseline (reward) | Δ reward [95 % CI] | reward ≥ best | "
        "best baseline (H) | Δ H [nats] [95 % CI] | H ratio [95 % CI] | H within 5 % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in comparisons:
        lines.append(
            f"| {c['mission']} | {c['policy']} | {c['reward_baseline']} | "
            f"{_ci(c['reward_difference'], '+.3f')} | "
            f"{_verdict(c['reward_holds'], c['reward_interval_above_0'])} | {c['entropy_baseline']} | "
            f"{_ci(c['entropy_difference_nats'], '+.1f')} | {_ci(c['entropy_ratio'], '.3f')} | "
            f"{_verdict(c['entropy_within_5pct'])} |"
        )
    lines += [
        "",
        "Δ: mean over seeds of the per-seed difference look-ahead - best baseline (best by the mean of "
        "the metric among the non-look-ahead policies: highest reward, lowest final entropy H), with the "
        "Student-t 95 % interval of the paired differences. H ratio: mean H of the look-ahead / mean H "
        "of the best baseline, 95 % interval by the paired BCa bootstrap over seeds; within 5 %: ratio "
        f"≤ {ENTROPY_RATIO_MAX}.",
        "",
    ]
    return "\n".join(lines)
