"""``radarnav evaluate``: results.json keys hold their units, the paired comparison of the look-ahead
with the best baseline (sim/intervals.py) in results.json, results.md and the figure."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from radarnav.cli import main
from sim import intervals
from tests.paths import REPO_ROOT

TINY = str(REPO_ROOT / "tests" / "missions" / "gym-tiny.yaml")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("ev") / "out"
    argv = ["evaluate", TINY, "--policies", "lookahead,greedy,sweep,random", "--seeds", "4",
            "--jobs", "1", "--quiet", "--format", "svg", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    return out, json.loads((out / "results.json").read_text())


def test_results_json_decision_time_is_in_seconds(run: tuple[Path, dict]) -> None:
    """``mean_decision_time_s`` of the aggregate is the mean of the episodes' values (seconds), the
    table's ``mean_decision_time_ms`` the same times 1000."""
    _, res = run
    for e in res["aggregate"]:
        per_episode = [r["mean_decision_time_s"] for r in res["episodes"] if r["policy"] == e["policy"]]
        assert e["mean_decision_time_s"]["mean"] == pytest.approx(np.mean(per_episode), rel=1e-12)
        assert e["mean_decision_time_ms"]["mean"] == pytest.approx(1e3 * np.mean(per_episode), rel=1e-12)
    lookahead = next(e for e in res["aggregate"] if e["policy"] == "lookahead")
    assert 0.0 < lookahead["mean_decision_time_s"]["mean"] < 1.0  # a decision takes ms, not 1000 s


def test_paired_comparison_against_the_best_baseline(run: tuple[Path, dict]) -> None:
    out, res = run
    (c,) = res["comparisons"]
    assert c["policy"] == "lookahead" and c["seeds"] == 4
    rows = res["episodes"]
    means = {p: np.mean([r["discounted_reward"] for r in rows if r["policy"] == p])
             for p in ("greedy", "sweep", "random")}  # fmt: skip
    best = max(means, key=lambda p: means[p])
    assert c["reward_baseline"] == best

    def by_seed(policy: str, key: str) -> list[float]:
        return [r[key] for r in sorted(rows, key=lambda r: r["seed"]) if r["policy"] == policy]

    want = intervals.paired_difference(
        by_seed("lookahead", "discounted_reward"), by_seed(best, "discounted_reward")
    )
    assert c["reward_difference"] == pytest.approx(want)
    assert c["reward_holds"] == (want["mean"] >= 0.0)
    assert c["entropy_ratio"]["ci95_low"] <= c["entropy_ratio"]["mean"] <= c["entropy_ratio"]["ci95_high"]
    assert intervals.compare(rows) == json.loads(json.dumps(intervals.compare(rows))) == res["comparisons"]
    md = (out / "results.md").read_text()
    assert "## Look-ahead vs the best baseline (paired by seed)" in md
    assert re.search(rf"\| gym-tiny \| lookahead \| {best} \| [+-]\d+\.\d{{3}} \[", md)
    svg = (out / "evaluation.svg").read_text()
    assert "Δ reward vs best baseline (paired)" in svg and f"vs {best}" in svg


def test_no_comparison_without_a_lookahead_or_a_baseline() -> None:
    rows = [{"mission": "m", "policy": p, "seed": s, "discounted_reward": 1.0, "final_entropy_nats": 2.0}
            for p in ("greedy", "sweep") for s in range(3)]  # fmt: skip
    assert intervals.compare(rows) == []
    only = [{**r, "policy": "lookahead:paper"} for r in rows[:3]]
    assert intervals.compare(only) == []
