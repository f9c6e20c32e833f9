"""Radar measurement model (docs/model.md A): timing, URA gain, per-cell energy E_l(b), forward model A.7.

Every constant is derived from the primary parameters of ``RadarConfig``; energies are handled in
units of the noise energy E_n (``x = E/E_n``, eq. (OBS)/(stat_ebs)) so the numbers stay O(1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from planner.math.cache import LruCache, SharedCache
from planner.math.grid import Grid

C_M_S = 299_792_458.0
K_BOLTZMANN_J_K = 1.380649e-23
T0_K = 290.0

ArrayName = Literal["4x4", "10x10"]
_ROTATIONS = {"4x4": 8, "10x10": 20}


def db_to_linear(db: float) -> float:
    return float(10.0 ** (db / 10.0))


def dbm_to_w(dbm: float) -> float:
    return float(10.0 ** ((dbm - 30.0) / 10.0))


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """wrap(a) into (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


class RadarConfig(BaseModel):
    """Primary radar parameters (docs/model.md A.1) and the model options of A.4-A.7 and B.2."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    array: ArrayName = Field("4x4", description="antenna array: Np, N_rot and the beam pattern (A.1, A.4)")
    carrier_hz: float = Field(60e9, gt=0, description="f_c")
    bandwidth_hz: float = Field(1e9, gt=0, description="W; a range bin is T_ED = 1/W")
    eirp_dbm: float = Field(5.0, description="EIRP")
    noise_figure_db: float = Field(4.0, description="NF")
    scan_time_s: float = Field(80e-6, gt=0, description="T_scan")
    frame_s: float = Field(30e-9, gt=0, description="T_f; 30 ns (paper), 100e-9 = long-range option")
    rcs_m2: float = Field(0.1, gt=0, description="rho per occupied cell")
    n_rot: int | None = Field(None, ge=1, description="steering directions; default 8 (4x4) / 20 (10x10)")
    steering: Literal["full", "front"] = Field(
        "full", description="steering set: 360 deg, or a 180 deg sector about the heading (A.4)"
    )
    beams: Literal["all", "nearest", "mainlobe"] = Field(
        "all", description="beams used in the map update (B.2)"
    )
    occlusion: bool = Field(False, description="cells behind an occupied cell are not seen (A.7)")
    transmit: Literal["fixed_eirp", "fixed_power"] = Field(
        "fixed_eirp", description="fixed EIRP (paper) or fixed transmit power P_T = 5 dBm (A.5)"
    )
    band_points: int = Field(0, ge=0, le=8, description="0: evaluate G at f_c; n: n-point Gauss-Legendre")
    noise: Literal["gaussian", "ncx2"] = Field(
        "gaussian", description="simulated energy: Gaussian floored at 0, or exact noncentral chi^2 (A.3)"
    )

    @model_validator(mode="after")
    def _check_bins(self) -> RadarConfig:
        if math.floor(self.frame_s / (1.0 / self.bandwidth_hz) + 1e-9) < 1:
            raise ValueError(f"frame_s={self.frame_s} is shorter than one range bin T_ED=1/W")
        return self

    # --- derived constants (A.2, A.3) -------------------------------------------------
    @property
    def nx(self) -> int:
        return int(self.array.split("x")[0])

    @property
    def n_ant(self) -> int:
        return self.nx * self.nx

    @property
    def n_directions(self) -> int:
        return self.n_rot if self.n_rot is not None else _ROTATIONS[self.array]

    @property
    def wavelength_m(self) -> float:
        return C_M_S / self.carrier_hz

    @property
    def t_ed_s(self) -> float:
        return 1.0 / self.bandwidth_hz

    @property
    def t_obs_s(self) -> float:
        return self.scan_time_s / self.n_directions

    @property
    def n_pulses(self) -> int:
        """Np = ceil(T_obs / T_f) (a relative epsilon guards float round-off at exact ratios)."""
        return math.ceil(self.t_obs_s / self.frame_s - 1e-9)

    @property
    def n_bins(self) -> int:
        """N_bins = floor(T_f / T_ED)."""
        return math.floor(self.frame_s / self.t_ed_s + 1e-9)

    @property
    def bin_m(self) -> float:
        return C_M_S * self.t_ed_s / 2.0

    @property
    def r_max_m(self) -> float:
        return C_M_S * self.frame_s / 2.0

    @property
    def n0_w_hz(self) -> float:
        """One-sided noise PSD N0 = k T0 F."""
        return K_BOLTZMANN_J_K * T0_K * db_to_linear(self.noise_figure_db)

    @property
    def noise_energy_j(self) -> float:
        """E_n = N0 W T_ED Np."""
        return self.n0_w_hz * self.bandwidth_hz * self.t_ed_s * self.n_pulses

    @property
    def k_e_j_m2(self) -> float:
        """K_E = EIRP T_f lambda^2 / (4 pi)^3 (A.5)."""
        return dbm_to_w(self.eirp_dbm) * self.frame_s * self.wavelength_m**2 / (4 * math.pi) ** 3

    @property
    def first_null_rad(self) -> float:
        return math.asin(min(1.0, 2.0 / self.nx))

    def beam_angles_rad(self, yaw_rad: float = 0.0) -> np.ndarray:
        """theta_b: 2 pi b / N_rot over 360 deg (default) or a 180 deg sector about the heading."""
        b = np.arange(self.n_directions)
        if self.steering == "full":
            return 2 * np.pi * b / self.n_directions
        return yaw_rad - np.pi / 2 + (b + 0.5) * np.pi / self.n_directions

    # --- gain and per-cell SNR (A.4, A.5) -----------------------------------------------
    def gain(self, th_rad: np.ndarray, f_hz: float | None = None) -> np.ndarray:
        """G(th, f) = N_ant max(cos th, 0) |sin(Nx psi/2) / (Nx sin(psi/2))|^2, psi = pi (f/f_c) sin th."""
        th = np.asarray(th_rad, dtype=float)
        f = self.carrier_hz if f_hz is None else f_hz
        psi = np.pi * (f / self.carrier_hz) * np.sin(th)
        half = psi / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            af = np.where(
                np.abs(np.sin(half)) < 1e-12, 1.0, np.sin(self.nx * half) / (self.nx * np.sin(half))
            )
        return self.n_ant * np.maximum(np.cos(th), 0.0) * af**2

    def gain_squared_band(self, th_rad: np.ndarray) -> np.ndarray:
        """(1/W) int (f_c/f)^2 G^2(th, f) df, or G^2(th, f_c) when ``band_points == 0``."""
        if self.band_points == 0:
            return self.gain(th_rad) ** 2
        nodes, weights = np.polynomial.legendre.leggauss(self.band_points)
        total = np.zeros_like(np.asarray(th_rad, dtype=float))
        for u, w in zip(nodes, weights, strict=True):
            f = self.carrier_hz + u * self.bandwidth_hz / 2.0
            total = total + 0.5 * w * (self.carrier_hz / f) ** 2 * self.gain(th_rad, f) ** 2
        return total

    @cached_property
    def snr_scale_m4(self) -> float:
        """x = snr_scale * (G^2/N_ant) / d^4: E_l(b)/E_n with E_l from A.5 (118.67 rho for the defaults)."""
        pt_factor = 1.0 if self.transmit == "fixed_eirp" else float(self.n_ant)
        return self.n_pulses * self.rcs_m2 * self.k_e_j_m2 * pt_factor / self.noise_energy_j

    def cell_snr(self, d_m: np.ndarray, th_rad: np.ndarray) -> np.ndarray:
        """x = E_l(b) / E_n for cells at distance d and relative angle th = wrap(theta_l - theta_b)."""
        d = np.asarray(d_m, dtype=float)
        return self.snr_scale_m4 * self.gain_squared_band(th_rad) / self.n_ant / d**4

    def range_bin(self, d_m: np.ndarray) -> np.ndarray:
        """0-based bin s(d) = floor(2 d / (c T_ED)) (A.2)."""
        return np.floor(np.asarray(d_m, dtype=float) / self.bin_m).astype(np.int64)


@dataclass(frozen=True)
class Pose:
    """Pose in the grid frame (x = north, y = east), yaw in NED radians."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Footprint:
    """Geometry of one scan position: the cells it updates and their per-beam SNR.

    ``cells`` are flat indices into the grid (C order of ``(nx, ny)``), ``bins`` their range bin,
    ``snr[b, k]`` the physical x_{b,k} (all beams) and ``snr_update`` the same with the beams the
    update does not use (``beams`` option, B.2) set to exactly 0.
    """

    cells: np.ndarray
    bins: np.ndarray
    snr: np.ndarray
    snr_update: np.ndarray


def footprint(radar: RadarConfig, grid: Grid, pose: Pose) -> Footprint:
    """Cells with d > Delta/2 and s(d) < N_bins around ``pose``, and x_{b,i} (A.5, B.1)."""
    cx, cy = grid.centres_m()
    dx, dy = cx.ravel() - pose.x_m, cy.ravel() - pose.y_m
    d = np.hypot(dx, dy)
    bins_all = radar.range_bin(d)
    sel = np.flatnonzero((d > grid.cell_m / 2.0) & (bins_all < radar.n_bins))
    theta = np.arctan2(dy[sel], dx[sel])
    rel = wrap_angle(theta[None, :] - radar.beam_angles_rad(pose.yaw_rad)[:, None])
    snr = radar.cell_snr(d[sel][None, :], rel)
    return Footprint(sel, bins_all[sel], snr, snr * _beam_mask(radar, rel))


def _beam_mask(radar: RadarConfig, rel: np.ndarray) -> np.ndarray:
    if radar.beams == "all":
        return np.ones_like(rel)
    if radar.beams == "mainlobe":
        return (np.abs(rel) < radar.first_null_rad).astype(float)
    nearest = np.argmin(np.abs(rel), axis=0)  # argmin returns the lower b on ties
    mask = np.zeros_like(rel)
    mask[nearest, np.arange(rel.shape[1])] = 1.0
    return mask


def mean_bin_snr(radar: RadarConfig, fp: Footprint, occupied_flat: np.ndarray) -> np.ndarray:
    """X_bs = E_bs(m)/E_n: incoherent sum of the occupied footprint cells per (beam, bin) (A.7)."""
    occ = occupied_flat[fp.cells].astype(bool)
    out = np.zeros((radar.n_directions, radar.n_bins))
    if occ.any():
        bins = fp.bins[occ]
        for b in range(radar.n_directions):
            out[b] = np.bincount(bins, weights=fp.snr[b, occ], minlength=radar.n_bins)
    return out


def simulate_energy(radar: RadarConfig, x_bs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Draw e_bs in joules given the mean signal SNR per bin (A.3, A.7).

    Gaussian: e = E_n (1 + X + sqrt((1 + 2X)/Np) n); ``ncx2``: e = (N0/2) chi'^2(2 Np, 2 E/N0).
    """
    np_ = radar.n_pulses
    if radar.noise == "gaussian":
        z = 1.0 + x_bs + np.sqrt((1.0 + 2.0 * x_bs) / np_) * rng.standard_normal(x_bs.shape)
        z = np.maximum(z, 0.0)  # energy is non-negative; the Gaussian tail below 0 is ~1e-30 at Np >= 134
    else:
        z = rng.noncentral_chisquare(2 * np_, np.maximum(2.0 * np_ * x_bs, 1e-300)) / (2 * np_)
    return z * radar.noise_energy_j


#: Footprints of every ``FootprintCache`` and reward model of the process (a few tens of kB each).
SHARED_FOOTPRINT_ENTRIES = 256
SHARED_FOOTPRINTS: SharedCache[tuple[RadarConfig, Grid, float, float, float], Footprint] = SharedCache(
    SHARED_FOOTPRINT_ENTRIES
)


def shared_footprint(radar: RadarConfig, grid: Grid, pose: Pose) -> Footprint:
    """``footprint(radar, grid, pose)`` from the process-wide cache (keyed by the exact pose, so the
    same arrays as a fresh computation); the arrays are read-only, shared by every caller."""

    def compute() -> Footprint:
        fp = footprint(radar, grid, pose)
        for a in (fp.cells, fp.bins, fp.snr, fp.snr_update):
            a.setflags(write=False)
        return fp

    return SHARED_FOOTPRINTS.get_or_compute((radar, grid, pose.x_m, pose.y_m, pose.yaw_rad), compute)


class FootprintCache:
    """Footprints of recently used scan positions (bounded; yaw only matters with ``front`` steering);
    a miss is filled from the process-wide ``shared_footprint``."""

    MAX_ENTRIES = 64

    def __init__(self, radar: RadarConfig, grid: Grid) -> None:
        self.radar = radar
        self.grid = grid
        self._lru: LruCache[tuple[float, float, float], Footprint] = LruCache(self.MAX_ENTRIES)

    def get(self, pose: Pose) -> Footprint:
        yaw = pose.yaw_rad if self.radar.steering == "front" else 0.0
        key = (round(pose.x_m, 6), round(pose.y_m, 6), round(yaw, 6))
        fp = self._lru.get(key)
        if fp is None:
            fp = shared_footprint(self.radar, self.grid, Pose(pose.x_m, pose.y_m, yaw))
            self._lru.put(key, fp)
        return fp

    def as_dict(self) -> dict[tuple[float, float, float], Footprint]:
        return self._lru.as_dict()
