"""Paired comparison of the look-ahead with the best baseline (docs/policy-evaluation.md, ``sim.intervals``).

Per mission and look-ahead policy (a spec ``lookahead`` or ``lookahead:PRESET``), against the other
policies of the mission (the baselines; another look-ahead is not a baseline):

- discounted joint reward: the best baseline is the one with the highest mean; the paired per-seed
  difference look-ahead - baseline with its Student-t 95 % interval (``intervals.paired_difference``).
  The claim "at least every baseline's mean" holds when the mean difference is >= 0; the interval
  says whether the data exclude the opposite;
- final map entropy H: the best baseline is the one with the lowest mean; the paired difference, and
  the ratio of means H_look-ahead / H_baseline with its paired BCa-bootstrap interval
  (``intervals.ratio_of_means``). "Within 5 % of the best baseline's entropy": ratio <= 1.05.

Episodes are paired by seed: episode s of every policy of a mission uses the seed s (E.4), so the
pairs share the measurement noise draws of every step they share. Pure numerics: no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sim import intervals

#: "within 5 %": the look-ahead's mean final entropy at most this times the best baseline's.
ENTROPY_RATIO_MAX = 1.05
REWARD_KEY = "discounted_reward"
ENTROPY_KEY = "final_entropy_nats"


def is_lookahead(policy: str) -> bool:
    """A look-ahead spec: ``lookahead`` or ``lookahead:PRESET``."""
    return policy == "lookahead" or policy.startswith("lookahead:")


def _by_seed(rows: Sequence[dict[str, Any]], key: str) -> dict[int, float]:
    return {int(r["seed"]): float(r[key]) for r in rows}


def _paired(a: dict[int, float], b: dict[int, float]) -> tuple[list[float], list[float]]:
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
        reward = {p: _by_seed(rs, REWARD_KEY) for p, rs in baselines.items()}
        entropy = {p: _by_seed(rs, ENTROPY_KEY) for p, rs in baselines.items()}
        best_r = max(reward, key=lambda p: _mean(reward[p]))
        best_h = min(entropy, key=lambda p: _mean(entropy[p]))
        for policy, rs in policies.items():
            if not is_lookahead(policy):
                continue
            la_r, base_r = _paired(_by_seed(rs, REWARD_KEY), reward[best_r])
            la_h, base_h = _paired(_by_seed(rs, ENTROPY_KEY), entropy[best_h])
            d_r = intervals.paired_difference(la_r, base_r)
            d_h = intervals.paired_difference(la_h, base_h)
            ratio = intervals.ratio_of_means(la_h, base_h)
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


def markdown(comparisons: Sequence[dict[str, Any]]) -> str:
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
