"""Tail functions of the chi-square, noncentral chi-square and normal laws (docs/model.md C.2, C.3).

The detector's P_FA, threshold and P_D (eqs. (pfa), (threshold), (pd)) and the scan plausibility
bounds are tails of these laws. Each function here is the ``scipy.special`` ufunc that
``scipy.stats`` itself evaluates for that tail (``chi2.sf = chdtrc``, ``chi2.isf = chdtri``,
``chi2.ppf = 2 gammaincinv(df/2, p)``, ``ncx2.sf``/``isf`` = Boost's ``_ncx2_sf``/``_ncx2_isf``,
``norm.isf = -ndtri``), called directly: the same numbers bit for bit
(tests/planner/math/test_tails.py), without importing ``scipy.stats`` (about a second of start-up
of every daemon and simulator process) and without its per-call argument checking (arguments here
are in range by construction: N_s >= 1, probabilities in (0, 1), lambda > 0 for the noncentral law).
"""

from __future__ import annotations

import numpy as np
import scipy.special as sc
from scipy.special import _ufuncs  # the ncx2 tails scipy.stats.ncx2 calls (Boost); no public name


def chi2_sf(x: np.ndarray | float, df: float) -> np.ndarray:
    """P(chi^2_df > x) = ``scipy.stats.chi2.sf(x, df)`` (1 below x = 0, as there)."""
    return np.where(np.asarray(x) < 0, 1.0, sc.chdtrc(df, x))


def chi2_isf(p: np.ndarray | float, df: float) -> np.ndarray:
    """x with P(chi^2_df > x) = p = ``scipy.stats.chi2.isf(p, df)``."""
    return np.asarray(sc.chdtri(df, p))


def chi2_ppf(p: np.ndarray | float, df: float) -> np.ndarray:
    """x with P(chi^2_df <= x) = p = ``scipy.stats.chi2.ppf(p, df)``."""
    return np.asarray(2.0 * sc.gammaincinv(df / 2.0, p))


def ncx2_sf(x: np.ndarray | float, df: float, nc: np.ndarray | float) -> np.ndarray:
    """P(chi'^2_df(nc) > x) for nc > 0 = ``scipy.stats.ncx2.sf(x, df, nc)`` (1 at and below x = 0, 0 at
    x = inf: the edges of the support, as there)."""
    x = np.asarray(x)
    with np.errstate(over="ignore"):  # as scipy.stats.ncx2 (scipy gh-17432)
        return np.where(x <= 0, 1.0, np.where(x == np.inf, 0.0, _ufuncs._ncx2_sf(x, df, nc)))


def ncx2_isf(p: np.ndarray | float, df: float, nc: np.ndarray | float) -> np.ndarray:
    """x with P(chi'^2_df(nc) > x) = p for nc > 0 = ``scipy.stats.ncx2.isf(p, df, nc)``."""
    with np.errstate(over="ignore"):  # as scipy.stats.ncx2 (scipy gh-17432)
        return np.asarray(_ufuncs._ncx2_isf(p, df, nc))


def norm_isf(p: np.ndarray | float) -> np.ndarray:
    """z with P(N(0, 1) > z) = p = ``scipy.stats.norm.isf(p)``."""
    return np.asarray(-sc.ndtri(p))
