"""``planner.math.target_belief.logsumexp`` is scipy's ``logsumexp`` to the last bit (docs/model.md C.8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special

from planner.math.target_belief import LOG_WEIGHT_FLOOR, logsumexp


def _same(a: np.ndarray) -> None:
    want = float(special.logsumexp(a))
    got = logsumexp(a)
    assert (math.isnan(want) and math.isnan(got)) or got.hex() == want.hex(), (a, got, want)


@pytest.mark.parametrize("seed", range(40))
def test_equals_scipy_bit_for_bit_on_belief_like_inputs(seed: int) -> None:
    """Log-weights plus LLRs as ``update`` builds them: a few to hundreds of hypotheses, spreads from
    1e-3 to 1e3, floored entries, exact ties of the maximum."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    scale = 10.0 ** rng.uniform(-3, 3)
    a = np.log(rng.dirichlet(np.ones(n))) + rng.normal(0.0, scale, n)
    if n > 2 and seed % 3 == 0:
        a[rng.integers(n, size=2)] = a.max()  # ties of the maximum
    if n > 3 and seed % 4 == 1:
        a[rng.integers(n, size=3)] = LOG_WEIGHT_FLOOR
    _same(a)


@pytest.mark.parametrize(
    "a",
    [
        [0.0],
        [-math.inf],
        [-math.inf, -math.inf],
        [-math.inf, 1.0, -math.inf],
        [math.inf, 1.0],
        [800.0, 799.0],  # e^a overflows: the shifted form stays finite
        [-800.0, -801.0],
        [3.0, 3.0, 3.0],
        [math.nan, 1.0],
        [1e308, 1e308],
    ],
)
def test_equals_scipy_on_edge_cases(a: list[float]) -> None:
    _same(np.array(a))


def test_empty_is_minus_infinity() -> None:
    assert logsumexp(np.zeros(0)) == -math.inf == float(special.logsumexp(np.zeros(0)))
