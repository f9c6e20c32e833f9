"""Binary entropy in nats and the map entropy H(b) of docs/model.md D.1 (the paper's eq. (36))."""

from __future__ import annotations

import numpy as np


def binary_entropy(p: np.ndarray | float) -> np.ndarray:
    """h(p) = -p ln p - (1-p) ln(1-p), with h(0) = h(1) = 0 (nats)."""
    p = np.asarray(p, dtype=float)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0, p * np.log(p), 0.0) + np.where(q > 0, q * np.log(q), 0.0))
    return h


def sigmoid(logodds: np.ndarray | float) -> np.ndarray:
    """sig(l) = 1/(1+e^-l)."""
    return 1.0 / (1.0 + np.exp(-np.asarray(logodds, dtype=float)))


def entropy_of_logodds(logodds: np.ndarray | float) -> np.ndarray:
    """h(sig(l)) computed stably from log-odds: ln(1+e^l) - l sig(l)."""
    lo = np.asarray(logodds, dtype=float)
    a = np.abs(lo)
    if a.ndim == 0:
        return np.log1p(np.exp(-a)) + a * sigmoid(-a)
    # the same operations in place (sigmoid(-a) = 1 / (1 + e^a)): fewer temporaries on the search's arrays
    s = np.exp(a)
    s += 1.0
    np.divide(1.0, s, out=s)
    s *= a
    out = np.negative(a)
    np.exp(out, out=out)
    np.log1p(out, out=out)
    out += s
    return out


def map_entropy(belief: np.ndarray) -> float:
    """H(b) = sum over all cells of h(b_i), nats (docs/model.md D.1)."""
    return float(binary_entropy(belief).sum())
