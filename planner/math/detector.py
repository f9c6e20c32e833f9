"""Target energy detector (docs/model.md C): threshold, P_FA, P_D (consistent real-sample pair), link budget.

P_FA(xi) = Q(N_s/2, xi/2) = chi2.sf(xi, N_s)            (eq. (pfa), shape N_s/2)
xi       = chi2.isf(P_FA*, N_s)                          (eq. (threshold))
P_D      = Q_{N_s/2}(sqrt(lambda), sqrt(xi)) = ncx2.sf(xi, N_s, lambda)   (eq. (pd))
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from planner.math import tails
from planner.math.radar import C_M_S, K_BOLTZMANN_J_K, T0_K, db_to_linear, dbm_to_w


class LinkBudget(BaseModel):
    """Target beacon link budget (docs/model.md C.4)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    carrier_hz: float = Field(6.5e9, gt=0, description="f_t, the target beacon's carrier")
    bandwidth_hz: float = Field(500e6, gt=0, description="W_t")
    eirp_dbm: float = Field(-14.3, description="EIRP_t")
    rx_gain_dbi: float = Field(0.0, description="G_r, the UAV detection antenna")
    noise_figure_db: float = Field(4.0, description="NF of the detection receiver")
    observation_s: float = Field(200e-9, gt=0, description="T; N_s = 2 T W_t samples")
    min_distance_m: float = Field(0.5, gt=0, description="distances below it count as it (near field)")
    obstruction: float | None = Field(
        None, ge=0, description="None: blocked LOS gives lambda = 0; A_c dB per crossed cell otherwise"
    )

    @property
    def n_samples(self) -> int:
        """N_s = 2 T W_t real samples."""
        return int(round(2 * self.observation_s * self.bandwidth_hz))

    @property
    def noise_power_w(self) -> float:
        return K_BOLTZMANN_J_K * T0_K * db_to_linear(self.noise_figure_db) * self.bandwidth_hz

    def snr(self, d_m: np.ndarray | float) -> np.ndarray:
        """SNR(d) = EIRP G_r (lambda_t / (4 pi d))^2 / (k T0 F W_t), d floored at ``min_distance_m``."""
        d = np.maximum(np.asarray(d_m, dtype=float), self.min_distance_m)
        lam_t = C_M_S / self.carrier_hz
        p_rx = dbm_to_w(self.eirp_dbm) * db_to_linear(self.rx_gain_dbi) * (lam_t / (4 * math.pi * d)) ** 2
        return p_rx / self.noise_power_w

    def noncentrality(
        self, d_m: np.ndarray | float, los: np.ndarray | bool = True, crossed_cells: np.ndarray | int = 0
    ) -> np.ndarray:
        """lambda(d) = N_s SNR(d) A_obs; A_obs = 1 with LOS, else 0 (or 10^(-n A_c / 10))."""
        lam = self.n_samples * self.snr(d_m)
        if self.obstruction is None:
            return np.where(np.asarray(los, dtype=bool), lam, 0.0)
        return lam * 10.0 ** (-np.asarray(crossed_cells) * self.obstruction / 10.0)


def threshold(pfa: np.ndarray | float, n_samples: int) -> np.ndarray:
    """xi(P_FA*) = 2 gammainccinv(N_s/2, P_FA*) = chi2.isf(P_FA*, N_s)."""
    return np.asarray(tails.chi2_isf(pfa, n_samples))


def false_alarm_probability(xi: np.ndarray | float, n_samples: int) -> np.ndarray:
    return np.asarray(tails.chi2_sf(xi, n_samples))


def detection_probability(lam: np.ndarray | float, xi: np.ndarray | float, n_samples: int) -> np.ndarray:
    """P_D = ncx2.sf(xi, N_s, lambda); lambda = 0 gives exactly P_FA."""
    lam = np.asarray(lam, dtype=float)
    xi = np.asarray(xi, dtype=float)
    lam_b, xi_b = np.broadcast_arrays(lam, xi)
    out = np.asarray(tails.chi2_sf(xi_b, n_samples), dtype=float).copy()
    pos = lam_b > 0
    if pos.any():
        out[pos] = tails.ncx2_sf(xi_b[pos], n_samples, lam_b[pos])
    return out


def simulate_statistic(
    lam: float, n_samples: int, n_trials: int, rng: np.random.Generator, block: int = 20_000
) -> np.ndarray:
    """Lambda = (1/sigma^2) sum_n (x[n] + nu[n])^2 from real Gaussian samples, amplitude sqrt(lambda/N_s)."""
    a = math.sqrt(max(lam, 0.0) / n_samples)
    out = np.empty(n_trials)
    for start in range(0, n_trials, block):
        m = min(block, n_trials - start)
        y = a + rng.standard_normal((m, n_samples))
        out[start : start + m] = np.einsum("ij,ij->i", y, y)
    return out
