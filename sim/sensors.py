"""What the true world gives the UAV at a lattice point: radar scan (A.7), proximity verdict (E.1),
target-detector statistic (C.6).

``WorldSensors.measure`` is the one "measure at a point" of the project: the offline simulator and the
radar plugin both call it, with the generators of ``planner.random_streams.measurement_rngs``, so they
produce identical measurements for the same (seed, step) and point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.math.cache import LruCache
from planner.math.detector import simulate_statistic
from planner.math.grid import Grid
from planner.math.lattice import admissible_mask
from planner.math.los import los_clear, visible_cells
from planner.math.occupancy import Scan
from planner.math.radar import FootprintCache, Pose, RadarConfig, mean_bin_snr, simulate_energy
from planner.random_streams import MeasurementRngs
from sim.world import World


@dataclass(frozen=True)
class Detection:
    """Target-detector outcome at one position: the statistic and the truth behind it."""

    statistic: float
    n_samples: int
    noncentrality: float
    los: bool


@dataclass(frozen=True)
class Measurement:
    """Everything measured at one point: the scan, the detector outcome and the proximity verdict."""

    scan: Scan
    detection: Detection
    proximity: np.ndarray  # admissible-move mask over ``action_set(hover)``


class WorldSensors:
    """The true world as seen by the radar, the proximity sensor and the target detector."""

    def __init__(self, world: World, radar: RadarConfig) -> None:
        if world.target_draw is not None:
            raise ValueError(f"world {world.name!r} draws its target per episode: pass world.for_seed(seed)")
        self.world = world
        self.radar = radar
        self.grid: Grid = world.grid
        self.truth = world.occupancy()
        self._truth_flat = self.truth.ravel()
        self._fp = FootprintCache(radar, self.grid)
        # the true world's verdicts per exact point (pure): the episodes of every policy in this world
        # pass the same points (the start, the first moves); bounded like the footprints
        self._proximity: LruCache[tuple[float, float, bool], np.ndarray] = LruCache(self.POINT_ENTRIES)
        self._noncentrality: LruCache[tuple[float, float], tuple[float, bool]] = LruCache(self.POINT_ENTRIES)

    #: points whose proximity verdict and noncentrality are kept
    POINT_ENTRIES = 256

    def mean_snr(self, pose: Pose) -> np.ndarray:
        """X_bs of the true map at ``pose`` (with the occlusion option, only visible scatterers)."""
        fp = self._fp.get(pose)
        occupied = self._truth_flat
        if self.radar.occlusion:
            vis = visible_cells(self.grid, self.truth, (pose.x_m, pose.y_m), fp.cells)
            occupied = occupied.copy()
            occupied[fp.cells[~vis]] = False
        return mean_bin_snr(self.radar, fp, occupied)

    def scan(self, pose: Pose, rng: np.random.Generator) -> Scan:
        return Scan(simulate_energy(self.radar, self.mean_snr(pose), rng), pose)

    def proximity(self, x_m: float, y_m: float, hover: bool = False) -> np.ndarray:
        """Admissible-move mask from the true map (the proximity radar's verdict)."""
        mask = self._proximity.get_or_compute(
            (x_m, y_m, hover), lambda: admissible_mask(self.grid, self.truth, x_m, y_m, hover)
        )
        return mask.copy()

    def noncentrality(self, x_m: float, y_m: float) -> tuple[float, bool]:
        """lambda(true d, true LOS) at (x_m, y_m) and the true LOS (C.5); no target gives (0, False)."""
        tgt = self.world.target
        if tgt is None:
            return 0.0, False
        return self._noncentrality.get_or_compute((x_m, y_m), lambda: self._noncentrality_at(x_m, y_m))

    def _noncentrality_at(self, x_m: float, y_m: float) -> tuple[float, bool]:
        tgt = self.world.target
        assert tgt is not None
        los = bool(los_clear(self.grid, self.truth, np.array([[x_m, y_m]]), (tgt.x_m, tgt.y_m))[0])
        d = float(np.hypot(tgt.x_m - x_m, tgt.y_m - y_m))
        return float(self.world.link_budget.noncentrality(d, los)), los

    def detection(self, x_m: float, y_m: float, rng: np.random.Generator) -> Detection:
        """Draw the detector statistic with lambda(true d, true LOS); no target gives lambda = 0."""
        lb = self.world.link_budget
        lam, los = self.noncentrality(x_m, y_m)
        stat = float(simulate_statistic(lam, lb.n_samples, 1, rng)[0])
        return Detection(stat, lb.n_samples, lam, los)

    def measure(self, pose: Pose, rngs: MeasurementRngs, hover: bool = False) -> Measurement:
        """Measure at ``pose``: scan from ``rngs.radar``, detector statistic from ``rngs.detector``,
        proximity verdict (E.1) of the moves from there."""
        x, y = pose.x_m, pose.y_m
        return Measurement(
            self.scan(pose, rngs.radar), self.detection(x, y, rngs.detector), self.proximity(x, y, hover)
        )
