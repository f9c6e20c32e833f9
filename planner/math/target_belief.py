"""Target-location and presence belief (docs/model.md C.8), updated with the detector statistic.

Hypotheses: the target is absent (H0, probability 1 - p_present) or present at one of K points
c_k (probability p_present * w_k). A scan at p gives the statistic Lambda (C.1); its density is

    f_0(Lambda)   = chi2.pdf(Lambda, N_s)                                  (absent)
    f_k(Lambda)   = P_LOS,k ncx2.pdf(Lambda, N_s, lambda_k) + (1 - P_LOS,k) f_blocked(Lambda)
    f_blocked     = ncx2.pdf(Lambda, N_s, lambda_blocked,k) (= f_0 when lambda_blocked = 0)

with lambda_k = lambda(d(p, c_k)) of the link budget (C.4) and P_LOS,k the expected LOS of C.5.
Bayes in the log domain with the likelihood ratios l_k = ln f_k - ln f_0 (so a statistic far in a
tail cannot underflow both densities to 0):

    w_k'      = w_k e^{l_k} / sum_j w_j e^{l_j}
    p_present' = p e^{L} / (p e^{L} + 1 - p),   L = ln sum_k w_k e^{l_k}

P_e (eq. (pe) of the paper): P_e = P01 P1 + P10 P0 = (1 - P_D) p_present + P_FA (1 - p_present).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

#: numerical floors of ``update``: ln w_k >= LOG_WEIGHT_FLOOR, P_FLOOR <= p_present <= 1 - P_FLOOR
#: (a prior of exactly 0 or 1, the paper's P1 = 1, stays exact)
LOG_WEIGHT_FLOOR = -700.0
P_FLOOR = 1e-12


@dataclass(frozen=True)
class TargetBelief:
    """Location posterior given presence (``weights`` over ``points_m``) and the presence probability."""

    points_m: np.ndarray  # (K, 2) grid metres
    weights: np.ndarray  # (K,), sum 1
    p_present: float

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_m, dtype=float).reshape(-1, 2)
        w = np.asarray(self.weights, dtype=float).ravel()
        if len(pts) == 0:
            raise ValueError("points_m: a target belief needs at least one location hypothesis")
        if w.shape != (len(pts),):
            raise ValueError(f"weights has {w.size} entries, points_m {len(pts)}")
        if not (np.isfinite(pts).all() and np.isfinite(w).all()) or (w < 0).any() or w.sum() <= 0:
            raise ValueError("weights must be finite, >= 0 and not all 0; points_m finite")
        if not (0.0 <= self.p_present <= 1.0):
            raise ValueError(f"p_present = {self.p_present!r}: not in [0, 1]")
        object.__setattr__(self, "points_m", pts)
        object.__setattr__(self, "weights", w / w.sum())
        object.__setattr__(self, "p_present", float(self.p_present))

    @property
    def n_hypotheses(self) -> int:
        return len(self.weights)

    def map_location_m(self) -> tuple[float, float] | None:
        """The most probable location (first of equal weights); None when the target is surely absent."""
        if self.p_present <= 0.0:
            return None
        x, y = self.points_m[int(np.argmax(self.weights))]
        return float(x), float(y)

    def location_std_m(self) -> float:
        """RMS distance of the location posterior from the MAP location (0 for a known point)."""
        k = int(np.argmax(self.weights))
        d2 = ((self.points_m - self.points_m[k]) ** 2).sum(axis=1)
        return float(math.sqrt(float(self.weights @ d2)))

    def as_dict(self) -> dict[str, object]:
        """JSON-safe state (the agent's checkpoint)."""
        return {
            "points_m": self.points_m.tolist(),
            "weights": self.weights.tolist(),
            "p_present": self.p_present,
        }

    @staticmethod
    def from_dict(d: dict[str, object]) -> TargetBelief:
        return TargetBelief(
            np.asarray(d["points_m"], dtype=float),
            np.asarray(d["weights"], dtype=float),
            float(d["p_present"]),  # type: ignore[arg-type]
        )


def log_likelihood_ratio(stat: float, lam: np.ndarray, n_samples: int) -> np.ndarray:
    """ln ncx2.pdf(stat; N_s, lam) - ln chi2.pdf(stat; N_s) per entry of ``lam`` (0 where lam = 0).

    Closed form, finite for every stat >= 0: the ratio is e^{-lam/2} 0F1(; N_s/2; lam stat / 4) and
    0F1(; nu + 1; z^2/4) = Gamma(nu + 1) (z/2)^{-nu} I_nu(z) with nu = N_s/2 - 1, z = sqrt(lam stat),
    with I_nu from the exponentially scaled ``ive``; for z < 0.1 the series 1 + y/b + y^2/(2 b (b+1))
    (y = z^2/4, b = N_s/2, relative error below 1e-9)."""
    lam = np.asarray(lam, dtype=float)
    out = np.zeros(lam.shape)
    pos = lam > 0
    if not pos.any():
        return out
    lp = lam[pos]
    x = max(float(stat), 0.0)
    nu = n_samples / 2.0 - 1.0
    z = np.sqrt(lp * x)
    y = z * z / 4.0
    bb = nu + 1.0
    small = z < 0.1
    ln0f1 = np.empty(lp.shape)
    ln0f1[small] = np.log1p(y[small] / bb + y[small] ** 2 / (2.0 * bb * (bb + 1.0)))
    zb = z[~small]
    ln0f1[~small] = special.gammaln(bb) - nu * np.log(zb / 2.0) + np.log(special.ive(nu, zb)) + zb
    out[pos] = -lp / 2.0 + ln0f1
    return out


def update(
    belief: TargetBelief,
    stat: float,
    lam_per_point: np.ndarray,
    n_samples: int,
    p_clear: np.ndarray | None = None,
    lam_blocked: np.ndarray | None = None,
) -> TargetBelief:
    """Bayes update with one detector statistic (module docstring); pure.

    ``lam_per_point``: lambda of each hypothesis with a clear LOS; ``p_clear``: P_LOS per hypothesis
    (None: 1, LOS known clear); ``lam_blocked``: lambda with a blocked LOS (None: 0)."""
    if not math.isfinite(stat) or stat < 0:
        raise ValueError(f"detector statistic = {stat!r}: must be finite and >= 0")
    lam = np.asarray(lam_per_point, dtype=float).ravel()
    if lam.shape != belief.weights.shape:
        raise ValueError(f"lam_per_point has {lam.size} entries, the belief {belief.n_hypotheses}")
    l_clear = log_likelihood_ratio(stat, lam, n_samples)
    if p_clear is None:
        llr = l_clear
    else:
        pc = np.clip(np.asarray(p_clear, dtype=float).ravel(), 0.0, 1.0)
        l_blk = (
            np.zeros_like(lam)
            if lam_blocked is None
            else log_likelihood_ratio(stat, np.asarray(lam_blocked, dtype=float).ravel(), n_samples)
        )
        with np.errstate(divide="ignore"):
            llr = np.logaddexp(np.log(pc) + l_clear, np.log1p(-pc) + l_blk)
    with np.errstate(divide="ignore"):
        lw = np.log(belief.weights) + llr
    big_l = logsumexp(lw)  # ln sum_k w_k e^{l_k}
    # floors keep every hypothesis revivable (no weight or presence underflows to an exact 0 or 1)
    weights = np.exp(np.maximum(lw - big_l, LOG_WEIGHT_FLOOR))
    p = belief.p_present
    if p >= 1.0:
        p_new = 1.0
    elif p <= 0.0:
        p_new = 0.0
    else:
        # logit(p') = logit(p) + L
        z = math.log(p) - math.log1p(-p) + big_l
        p_new = min(max(float(special.expit(z)), P_FLOOR), 1.0 - P_FLOOR)
    return TargetBelief(belief.points_m, weights, p_new)


def logsumexp(a: np.ndarray) -> float:
    """ln sum_k e^{a_k} of a 1-D array, the float of ``scipy.special.logsumexp(a)`` to the last bit
    (the same steps: the maximum terms apart, ``log1p`` of the shifted rest, the direct form when that
    is not finite) without its array-API overhead (about 0.5 ms per call on small arrays)."""
    a = np.asarray(a, dtype=float).ravel()
    if a.size == 0:
        return -math.inf
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a_max = a.max(keepdims=True)
        top = a == a_max
        m = np.sum(top, keepdims=True, dtype=float)
        s = np.sum(np.exp(np.where(top, -np.inf, a) - a_max), keepdims=True)
        s = np.where(s == 0, s, s / m)
        out = np.log1p(s) + np.log(m) + a_max
        if not np.isfinite(out[0]):
            out = np.log(np.sum(np.exp(a), keepdims=True))
    return float(out[0])


def error_probability(p_detect: float, p_fa: float, p_present: float) -> float:
    """P_e = P01 P1 + P10 P0 = (1 - P_D) p_present + P_FA (1 - p_present) (paper eq. (pe))."""
    return float((1.0 - p_detect) * p_present + p_fa * (1.0 - p_present))


__all__ = ["TargetBelief", "error_probability", "log_likelihood_ratio", "logsumexp", "update"]
