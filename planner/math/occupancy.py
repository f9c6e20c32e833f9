"""Occupancy-grid belief and its per-cell log-odds update (docs/model.md B.2, the paper's eq. (21)).

Per beam, with z = e/E_n and x = E_i(b)/E_n (so v0 = 1/Np, v1 = (1 + 2x)/Np in units of E_n^2):

    llr_b = -(z - 1 - x)^2 Np / (2 (1 + 2x)) + (z - 1)^2 Np / 2 - 0.5 ln(1 + 2x)         (exact, default)
    llr_b = -(z - 1 - x)^2 Np / (1 + 2x) + (z - 1)^2 Np                               (paper_form)

With ``explain_away`` (docs/model.md B.8) the other footprint cells of the cell's bin are in both
hypotheses with their expected echo under the current belief, mu = sum_{j != i} b_j x_j(b):
z - 1 is replaced by z - 1 - mu and the variances by (1 + 2 mu)/Np and (1 + 2 mu + 2x)/Np.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.math.entropy import binary_entropy, sigmoid
from planner.math.grid import Grid
from planner.math.lattice import SCAN_POSE_TOL_M
from planner.math.los import visible_cells
from planner.math.radar import Footprint, FootprintCache, Pose, RadarConfig

CLAMP_DEFAULT = math.log(0.999 / 0.001)
#: Upper bound of a plausible bin energy (the radar transmits ~1e-7 J per scan); far above it the
#: quadratic terms of the LLR overflow, so larger values are rejected as corrupt.
MAX_ENERGY_J = 1.0


class ScanError(ValueError):
    """A scan that cannot be used for an update; the belief is left unchanged."""


@dataclass(frozen=True)
class Scan:
    """One radar scan: energies ``e[b, s]`` in joules and the pose it was taken at (grid frame)."""

    energy_j: np.ndarray
    pose: Pose


def validate_scan(scan: Scan, radar: RadarConfig, grid: Grid) -> np.ndarray:
    """Return the energy matrix as float64, or raise ``ScanError`` naming the problem."""
    e = np.asarray(scan.energy_j)
    want = (radar.n_directions, radar.n_bins)
    if e.shape != want:
        raise ScanError(f"scan energy has shape {e.shape}, expected (N_rot, N_bins) = {want}")
    if not np.issubdtype(e.dtype, np.number) or np.iscomplexobj(e):
        raise ScanError(f"scan energy has dtype {e.dtype}, expected real numbers")
    e = e.astype(float)
    bad = ~np.isfinite(e)
    if bad.any():
        b, s = np.argwhere(bad)[0]
        raise ScanError(f"scan energy e[{b}, {s}] = {e[b, s]} is not finite")
    if (e < 0).any():
        b, s = np.argwhere(e < 0)[0]
        raise ScanError(f"scan energy e[{b}, {s}] = {e[b, s]} J is negative")
    if (e > MAX_ENERGY_J).any():
        b, s = np.argwhere(e > MAX_ENERGY_J)[0]
        raise ScanError(f"scan energy e[{b}, {s}] = {e[b, s]} J exceeds {MAX_ENERGY_J} J: not a radar echo")
    p = scan.pose
    if not (math.isfinite(p.x_m) and math.isfinite(p.y_m) and math.isfinite(p.yaw_rad)):
        raise ScanError(f"scan pose {p} is not finite")
    # the vehicle wanders around a lattice point on the fence (planner.math.lattice, settle and snap
    # rule); the footprint (eq. A.5) is defined for any pose
    if not grid.contains(p.x_m, p.y_m, tol_m=SCAN_POSE_TOL_M):
        raise ScanError(
            f"scan pose ({p.x_m}, {p.y_m}) m is more than {SCAN_POSE_TOL_M} m outside the area "
            f"[{grid.x_min_m}, {grid.x_max_m}] x [{grid.y_min_m}, {grid.y_max_m}] m"
        )
    return e


def cell_llr(radar: RadarConfig, fp: Footprint, energy_j: np.ndarray, paper_form: bool = False) -> np.ndarray:
    """LLR_i of every footprint cell from one scan (B.2), vectorized over cells and beams."""
    z = energy_j[:, fp.bins] / radar.noise_energy_j  # (N_rot, N_fp): bin s_i of every beam
    x = fp.snr_update
    np_ = radar.n_pulses
    r0 = (z - 1.0) ** 2 * np_
    r1 = (z - 1.0 - x) ** 2 * np_ / (1.0 + 2.0 * x)
    per_beam = r0 - r1 if paper_form else 0.5 * (r0 - r1) - 0.5 * np.log1p(2.0 * x)
    return per_beam.sum(axis=0)


def others_snr(radar: RadarConfig, fp: Footprint, belief_fp: np.ndarray) -> np.ndarray:
    """mu[b, k]: the expected SNR of the other footprint cells in cell k's range bin, beam b (B.8)."""
    w = fp.snr * belief_fp[None, :]  # (N_rot, N_fp): physical echo of every cell, weighted by b_j
    n_rot, n_bins = w.shape[0], radar.n_bins
    flat = (np.arange(n_rot)[:, None] * n_bins + fp.bins[None, :]).ravel()
    per_bin = np.bincount(flat, weights=w.ravel(), minlength=n_rot * n_bins).reshape(n_rot, n_bins)
    return np.maximum(per_bin[:, fp.bins] - w, 0.0)  # >= 0: the subtraction can leave -1e-16


def cell_llr_explained(radar: RadarConfig, fp: Footprint, energy_j: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """LLR_i with the other cells' expected echo ``mu`` in both hypotheses (B.8, exact form)."""
    z = energy_j[:, fp.bins] / radar.noise_energy_j - 1.0 - mu
    x = fp.snr_update
    np_ = radar.n_pulses
    v0 = 1.0 + 2.0 * mu
    per_beam = 0.5 * (z**2 * np_ / v0 - (z - x) ** 2 * np_ / (v0 + 2.0 * x)) - 0.5 * np.log1p(2.0 * x / v0)
    return per_beam.sum(axis=0)


class OccupancyGrid:
    """Log-odds belief over the grid (prior l = 0, b = 0.5) updated scan by scan (B.2, B.4)."""

    def __init__(
        self,
        grid: Grid,
        radar: RadarConfig,
        clamp: float = CLAMP_DEFAULT,
        paper_form: bool = False,
        explain_away: bool = False,
    ) -> None:
        if not clamp > 0:
            raise ValueError(f"clamp must be > 0, got {clamp!r}")
        if paper_form and explain_away:
            raise ValueError("explain_away is defined for the exact form only, not with paper_form")
        self.grid = grid
        self.radar = radar
        self.clamp = clamp
        self.paper_form = paper_form
        self.explain_away = explain_away
        self.logodds = np.zeros(grid.shape)
        self.observed = np.zeros(grid.shape, dtype=bool)
        self._fp_cache = FootprintCache(radar, grid)

    def footprint(self, pose: Pose) -> Footprint:
        """Cached geometry of a scan position."""
        return self._fp_cache.get(pose)

    def update(self, scan: Scan) -> np.ndarray:
        """Apply one scan; returns the per-footprint-cell LLR. Invalid scans raise and change nothing.

        With the ``occlusion`` option, footprint cells whose line of sight crosses a believed
        occupied cell (b > 0.5) are skipped (docs/model.md A.7).
        """
        energy = validate_scan(scan, self.radar, self.grid)
        fp = self.footprint(scan.pose)
        if self.explain_away:
            mu = others_snr(self.radar, fp, self.belief.reshape(-1)[fp.cells])
            llr = cell_llr_explained(self.radar, fp, energy, mu)
        else:
            llr = cell_llr(self.radar, fp, energy, self.paper_form)
        cells = fp.cells
        if self.radar.occlusion:
            vis = visible_cells(self.grid, self.map_hat(), (scan.pose.x_m, scan.pose.y_m), cells)
            cells, llr = cells[vis], llr[vis]
        flat = self.logodds.reshape(-1)
        flat[cells] = np.clip(flat[cells] + llr, -self.clamp, self.clamp)
        self.observed.reshape(-1)[cells] = True
        return llr

    @property
    def belief(self) -> np.ndarray:
        return sigmoid(self.logodds)

    def map_hat(self) -> np.ndarray:
        """MAP map: occupied iff b > 0.5 (b = 0.5 counts as free)."""
        return self.logodds > 0.0

    def entropy(self) -> float:
        return float(binary_entropy(self.belief).sum())
