"""planner/math/tails.py equals scipy.stats bit for bit over the detector's and the plausibility
check's ranges (docs/model.md C.2, C.3): the same ufuncs, called without scipy.stats."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from planner.math import tails

#: Sample counts: the 4x4 and 10x10 arrays' 2 N_p (2 x 38 ... 2 x 134), the default link's N_s = 200,
#: small and odd ones.
DFS = [1, 2, 3, 7, 76, 200, 268, 1001]
#: Probabilities from the plausibility tail (1e-12) to the detector's P_FA* range and beyond.
PS = np.array([1e-300, 1e-12, 1e-9, 1e-6, 1e-3, 0.01, 0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1 - 1e-9])
#: Noncentralities from a far target (lambda << 1) to the plausibility bound (lambda_max 10^2 ~ 1e6).
NCS = np.array([1e-6, 1e-2, 0.5, 3.0, 20.0, 150.0, 1e3, 5e4, 8e5])


def _xs(df: int, tiny: bool = True) -> np.ndarray:
    """Statistic values around the law's bulk and far into both tails (``tiny``: 1e-8 too)."""
    return np.concatenate(
        [[0.0, 1e-8, 1e-3][:: 1 if tiny else 2], df * np.geomspace(0.01, 40.0, 60), [1e4 * df, 1e7]]
    )


@pytest.mark.parametrize("df", DFS)
def test_central_tails_equal_scipy_stats(df: int) -> None:
    x = _xs(df)
    np.testing.assert_array_equal(tails.chi2_sf(x, df), stats.chi2.sf(x, df))
    np.testing.assert_array_equal(tails.chi2_isf(PS, df), stats.chi2.isf(PS, df))
    np.testing.assert_array_equal(tails.chi2_ppf(PS, df), stats.chi2.ppf(PS, df))
    assert float(tails.chi2_sf(3.5, df)) == float(stats.chi2.sf(3.5, df))  # scalars too


@pytest.mark.parametrize("df", DFS)
def test_noncentral_tails_equal_scipy_stats(df: int) -> None:
    x, nc = np.meshgrid(_xs(df, tiny=False), NCS)
    np.testing.assert_array_equal(tails.ncx2_sf(x, df, nc), stats.ncx2.sf(x, df, nc))
    p, nc_p = np.meshgrid(PS, NCS)
    np.testing.assert_array_equal(tails.ncx2_isf(p, df, nc_p), stats.ncx2.isf(p, df, nc_p))


def test_an_overflow_of_the_noncentral_tail_is_raised_as_by_scipy_stats() -> None:
    """Far below the bulk of a strong echo (x = 1e-8, lambda = 1e3) Boost overflows: both raise."""
    for f in (lambda: tails.ncx2_sf(1e-8, 1, 1e3), lambda: stats.ncx2.sf(1e-8, 1, 1e3)):
        with pytest.raises(OverflowError):
            f()


def test_below_the_support_and_nan_as_scipy_stats() -> None:
    """x < 0: P(chi^2 > x) = 1; NaN stays NaN (the raw ufuncs give NaN and -0 there)."""
    x = np.array([-1e9, -1.0, -0.0, 0.0, np.nan, np.inf])
    np.testing.assert_array_equal(tails.chi2_sf(x, 200), stats.chi2.sf(x, 200))
    np.testing.assert_array_equal(tails.ncx2_sf(x, 200, 30.0), stats.ncx2.sf(x, 200, 30.0))


def test_normal_tail_equals_scipy_stats() -> None:
    np.testing.assert_array_equal(tails.norm_isf(PS), stats.norm.isf(PS))
    assert float(tails.norm_isf(1e-12)) == pytest.approx(7.034484, abs=1e-6)  # a table value


def test_the_tails_match_hand_values() -> None:
    """Independent of scipy.stats: chi^2_2 has sf exp(-x/2); chi^2_1 at the normal's 1.96: 0.05."""
    for x in (0.5, 2.0, 9.0):
        assert float(tails.chi2_sf(x, 2)) == pytest.approx(np.exp(-x / 2), rel=1e-14)
    assert float(tails.chi2_sf(1.959963984540054**2, 1)) == pytest.approx(0.05, rel=1e-12)
    assert float(tails.chi2_isf(np.exp(-3.0), 2)) == pytest.approx(6.0, rel=1e-12)


def test_importing_the_tails_does_not_import_scipy_stats() -> None:
    """The point of the module: the daemon's and simulator's start-up pays for scipy.special only."""
    code = "import sys, planner.math.tails; print('scipy.stats' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
