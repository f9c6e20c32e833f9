"""The paper's scenarios over 50 seeds: look-ahead vs every baseline (docs/model.md E.6, issue 3).

Claim under test: look-ahead's mean discounted joint reward beats every baseline, and its final-step
P_D is not lower than sweep's and random's. Measured (seeds 0-49, see docs/policy-evaluation.md) it
holds in most scenario x baseline pairs; the pairs listed in ``KNOWN_SHORTFALLS`` do not hold with
the spec's defaults. They are reported in docs/policy-evaluation.md ("What holds and what does not")
and tested as the documented deviation: the claim test skips them by construction (they are not
parametrised there), and ``test_known_shortfall_is_as_documented`` asserts the shortfall is still there
with the documented means (seeded, so exactly reproducible: a change of either side fails). The cause is the
planning model, not the search (which equals brute force): LOS is planned on the MAP map, so before
an obstacle has been mapped every unmapped line of sight looks clear (P_D ~ 1 everywhere at the
start), and a 4-step horizon sees neither that sweep's straight run along y = 4.5 m reaches real LOS
to both targets by step 5-6, nor that the last moves trade P_D for map entropy (H_ref / H grows to
~8 at the end of the mission while P_D is at most 1).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import pytest

from sim.evaluation import aggregate, jobs_for, run_job
from tests.paths import REPO_ROOT

MISSIONS = REPO_ROOT / "missions"
SCENARIOS = [f"paper-{a}-t{t}{e}" for a in ("4x4", "10x10") for t in (1, 2) for e in ("", "-eps")]
BASELINES = ["greedy", "sweep", "random", "frontier", "fixed:T1"]
SEEDS = range(50)

#: (scenario, baseline, metric) -> measured means (look-ahead, baseline), seeds 0-49.
KNOWN_SHORTFALLS: dict[tuple[str, str, str], tuple[float, float]] = {
    ("paper-4x4-t2", "greedy", "discounted_reward"): (23.575, 23.986),
    ("paper-4x4-t2", "sweep", "discounted_reward"): (23.575, 26.583),
    ("paper-4x4-t2", "fixed:T1", "discounted_reward"): (23.575, 26.530),
    ("paper-4x4-t2-eps", "sweep", "discounted_reward"): (16.409, 16.787),
    ("paper-4x4-t1", "sweep", "final_pd"): (0.700, 1.000),
    ("paper-4x4-t2", "sweep", "final_pd"): (0.920, 1.000),
    ("paper-4x4-t2-eps", "sweep", "final_pd"): (0.580, 0.620),
    ("paper-10x10-t2-eps", "sweep", "final_pd"): (0.540, 0.600),
}


#: Episode processes per test worker: the table is CPU-bound, most of the suite waits on flights.
POOL_WORKERS = 2
#: scenario -> policy -> aggregate entry (``sim.evaluation.aggregate``), computed once per worker.
_TABLES: dict[str, dict[str, dict[str, Any]]] = {}


@pytest.fixture(scope="session")
def pool() -> Iterator[Executor]:
    """One pool per test worker, kept for all its scenarios (spawned: the worker may hold Zenoh
    sessions' threads by then, which a forked child must not inherit)."""
    with ProcessPoolExecutor(POOL_WORKERS, mp_context=multiprocessing.get_context("spawn")) as ex:
        yield ex


def table(scenario: str, pool: Executor) -> dict[str, dict[str, Any]]:
    """Look-ahead and every baseline on ``scenario`` over ``SEEDS``, per policy (computed on first use:
    the tests of one scenario are one xdist group, so the eight scenarios spread over the workers and
    each is computed once)."""
    if scenario not in _TABLES:
        jobs = jobs_for([str(MISSIONS / f"{scenario}.yaml")], ["lookahead", *BASELINES], SEEDS)
        rows = list(pool.map(run_job, jobs, chunksize=10))
        assert all(r["collisions"] == 0 for r in rows), scenario
        agg = aggregate(rows)
        assert {e["mission"] for e in agg} == {scenario}, scenario
        for e in agg:
            print(
                f"{e['mission']:20s} {e['policy']:10s} R = {e['discounted_reward']['mean']:7.3f} "
                f"± {e['discounted_reward']['std']:.3f}  final P_D = {e['final_pd']['mean']:.3f}"
            )
        _TABLES[scenario] = {e["policy"]: e for e in agg}
    return _TABLES[scenario]


def _group(scenario: str) -> pytest.MarkDecorator:
    """One xdist group per scenario: its tests run on one worker, which computes its table once."""
    return pytest.mark.xdist_group(f"offline_paper_{scenario}")


def _claims(metric: str, baselines: list[str]) -> list[Any]:
    """The (scenario, baseline) pairs where the claim on ``metric`` is made (not a known shortfall)."""
    return [
        pytest.param(s, b, id=f"{s}-{b}", marks=_group(s))
        for s in SCENARIOS
        for b in baselines
        if (s, b, metric) not in KNOWN_SHORTFALLS
    ]


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "baseline"), _claims("discounted_reward", BASELINES))
def test_lookahead_reward_beats_baseline(pool: Executor, scenario: str, baseline: str) -> None:
    la = table(scenario, pool)["lookahead"]["discounted_reward"]["mean"]
    other = table(scenario, pool)[baseline]["discounted_reward"]["mean"]
    assert la > other, f"{scenario}: look-ahead {la:.3f} <= {baseline} {other:.3f}"


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "baseline"), _claims("final_pd", ["sweep", "random"]))
def test_lookahead_final_pd_not_below(pool: Executor, scenario: str, baseline: str) -> None:
    la = table(scenario, pool)["lookahead"]["final_pd"]["mean"]
    other = table(scenario, pool)[baseline]["final_pd"]["mean"]
    assert la >= other - 1e-12, f"{scenario}: look-ahead final P_D {la:.3f} < {baseline} {other:.3f}"


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [pytest.param(s, id=s, marks=_group(s)) for s in SCENARIOS])
def test_lookahead_beats_random_everywhere_by_a_margin(pool: Executor, scenario: str) -> None:
    la = table(scenario, pool)["lookahead"]["discounted_reward"]
    rnd = table(scenario, pool)["random"]["discounted_reward"]
    assert la["ci95_low"] > rnd["ci95_high"], scenario


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "baseline", "metric"),
    [pytest.param(*k, id="-".join(k), marks=_group(k[0])) for k in KNOWN_SHORTFALLS],
)
def test_known_shortfall_is_as_documented(pool: Executor, scenario: str, baseline: str, metric: str) -> None:
    """A documented deviation from the claim: still a shortfall, with the documented means (rounded
    to 3 decimals there, hence the 5e-4 tolerance), and named in docs/policy-evaluation.md."""
    la_doc, other_doc = KNOWN_SHORTFALLS[(scenario, baseline, metric)]
    la = table(scenario, pool)["lookahead"][metric]["mean"]
    other = table(scenario, pool)[baseline][metric]["mean"]
    assert la < other, f"{scenario}: the shortfall against {baseline} is gone ({la:.3f} vs {other:.3f})"
    assert la == pytest.approx(la_doc, abs=5e-4) and other == pytest.approx(other_doc, abs=5e-4), (la, other)
    doc = (REPO_ROOT / "docs" / "policy-evaluation.md").read_text(encoding="utf-8")
    rows = [line for line in doc.splitlines() if line.startswith(f"| {scenario} |")]
    assert any(f"{la_doc:.3f}" in r and f"{other_doc:.3f}" in r for r in rows), (scenario, la_doc, other_doc)
