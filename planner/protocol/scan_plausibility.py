"""Physical plausibility of a decoded scan (docs/scan-format.md, "Plausibility"): energies below the
radar's noise floor and detector statistics outside their physical range are refused.

* **Energies (docs/model.md A.3).** Every bin carries the noise energy E_n = N0 Np: with no echo
  (E_bs = 0, the lowest case) e_bs ~ N(E_n, N0 E_n) in the Gaussian model and (N0/2) chi^2(2 Np)
  in the exact one. A bin is implausible below ``floor_fraction * E_n`` where ``floor_fraction`` is
  the smaller of the two models' lower quantiles at ``TAIL_P`` = 1e-12 per bin,
  ``min(1 - z/sqrt(Np), chi2.ppf(TAIL_P, 2 Np) / (2 Np))`` with ``z = norm.isf(TAIL_P)``: 0.392 E_n
  for the 10x10 array (Np = 134), 0.615 E_n for 4x4. An echo only raises the lower quantile (its
  derivative in E_bs is ``1 - z/sqrt(Np) > 0``), so this is the floor of every bin. A genuine
  mission of 10^4 scans of 600 bins is falsely refused with probability below 1e-5.
* **Detector statistic (docs/model.md C.1-C.4).** Lambda ~ chi'^2(N_s, lambda) with
  0 <= lambda <= lambda_max = N_s SNR(d_min) (LOS clear, the link budget at its minimum distance).
  Implausible: ``Lambda < chi2.ppf(TAIL_P, N_s)`` (below the noise-only lower tail, which a target
  can only raise) or ``Lambda > ncx2.isf(TAIL_P, N_s, lambda_max * 10^(LINK_MARGIN_DB / 10))``: a
  20 dB margin over the link budget the planner assumes (the real beacon may be stronger than
  assumed). Default link (N_s = 200): 89.8 <= Lambda <= 8.0e6; ``1e300`` and ``0`` are refused.

Pure: numpy and the tails of planner.math.tails (scipy.special), no I/O.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from planner.math import tails
from planner.math.detector import LinkBudget
from planner.math.radar import RadarConfig
from planner.protocol.scan import ScanMessage
from planner.protocol.scan_rejections import IMPLAUSIBLE_ENERGY, IMPLAUSIBLE_STATISTIC, ScanRejected

#: Per-bin (per-statistic) probability that a genuine value falls outside the stated range.
TAIL_P = 1e-12
#: Margin of the statistic's upper bound over the assumed link budget at its minimum distance (dB).
LINK_MARGIN_DB = 20.0


def energy_floor_fraction(n_pulses: int, tail_p: float = TAIL_P) -> float:
    """The noise-floor tolerance as a fraction of E_n: min of the Gaussian and chi^2 lower quantiles."""
    z = float(tails.norm_isf(tail_p))
    gauss = 1.0 - z / math.sqrt(n_pulses)
    exact = float(tails.chi2_ppf(tail_p, 2 * n_pulses)) / (2 * n_pulses)
    return max(0.0, min(gauss, exact))


@functools.lru_cache(maxsize=32)
def statistic_range(n_samples: int, lambda_max: float, tail_p: float = TAIL_P) -> tuple[float, float]:
    """[lo, hi] of a plausible Lambda with N_s = ``n_samples`` and noncentrality at most ``lambda_max``."""
    lo = float(tails.chi2_ppf(tail_p, n_samples))
    hi = float(tails.ncx2_isf(tail_p, n_samples, lambda_max * 10.0 ** (LINK_MARGIN_DB / 10.0)))
    return lo, hi


@dataclass(frozen=True)
class ScanLimits:
    """The plausible range of a scan's energies and detector statistic for one radar and link budget."""

    noise_energy_j: float
    energy_floor_j: float
    lambda_max: float

    @staticmethod
    def of(radar: RadarConfig, link: LinkBudget | None = None, tail_p: float = TAIL_P) -> ScanLimits:
        link = link or LinkBudget()
        e_n = radar.noise_energy_j
        lam = float(np.asarray(link.noncentrality(link.min_distance_m)))
        return ScanLimits(e_n, energy_floor_fraction(radar.n_pulses, tail_p) * e_n, lam)

    def statistic_range(self, n_samples: int) -> tuple[float, float]:
        return statistic_range(n_samples, self.lambda_max)

    def check(self, msg: ScanMessage) -> None:
        """Raises ``ScanRejected`` (``implausible_energy`` / ``implausible_statistic``) naming the value."""
        e = np.asarray(msg.energy_j)
        low = e < self.energy_floor_j
        if low.any():
            b, s = np.argwhere(low)[0]
            raise ScanRejected(
                IMPLAUSIBLE_ENERGY,
                f"energy e[{b}, {s}] = {float(e[b, s])!r} J is below the noise floor "
                f"{self.energy_floor_j:.4g} J ({self.energy_floor_j / self.noise_energy_j:.3f} E_n, "
                f"{int(low.sum())} bin(s))",
            )
        lam = msg.detector.statistic
        lo, hi = self.statistic_range(msg.detector.n_samples)
        if not lo <= lam <= hi:
            raise ScanRejected(
                IMPLAUSIBLE_STATISTIC,
                f"detector.statistic = {lam!r} is outside [{lo:.4g}, {hi:.4g}] "
                f"(N_s = {msg.detector.n_samples})",
            )
