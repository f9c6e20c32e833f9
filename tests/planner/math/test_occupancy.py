"""Occupancy update (docs/model.md B): convergence, untouched cells, bad scans leave the belief unchanged."""

import math

import numpy as np
import pytest
from scipy.stats import norm

from planner.math.grid import Grid
from planner.math.occupancy import (
    CLAMP_DEFAULT,
    OccupancyGrid,
    Scan,
    ScanError,
    cell_llr,
    cell_llr_explained,
    others_snr,
)
from planner.math.radar import Footprint, Pose, RadarConfig, footprint, mean_bin_snr, simulate_energy
from planner.mission import BeliefConfig
from planner.trajectory import load_trajectory
from sim.mapping import MapMetrics, map_along
from sim.world import load_world
from tests.paths import REPO_ROOT


def _scan(radar: RadarConfig, grid: Grid, truth: np.ndarray, pose: Pose, rng: np.random.Generator) -> Scan:
    fp = footprint(radar, grid, pose)
    return Scan(simulate_energy(radar, mean_bin_snr(radar, fp, truth.ravel()), rng), pose)


@pytest.mark.parametrize("array", ["4x4", "10x10"])
@pytest.mark.parametrize("beams", ["all", "nearest", "mainlobe"])
def test_boresight_cell_converges_to_truth(array: str, beams: str) -> None:
    radar, grid = RadarConfig(array=array, beams=beams), Grid()
    pose = Pose(5.0, 5.0)
    occ_cell, free_cell = grid.index(7.0, 5.0), grid.index(5.0, 7.5)  # both on beams, 2 m / 2.5 m away
    far_cell = grid.index(10.0, 10.0)  # 7.1 m > R_max
    truth = np.zeros(grid.shape, dtype=bool)
    truth[occ_cell] = True
    og = OccupancyGrid(grid, radar)
    rng = np.random.default_rng(7)
    for _ in range(10):
        og.update(_scan(radar, grid, truth, pose, rng))
    assert og.belief[occ_cell] > 0.99
    assert og.belief[free_cell] < 0.01
    assert og.logodds[far_cell] == 0.0 and not og.observed[far_cell]
    assert og.logodds[grid.index(5.0, 5.0)] == 0.0  # the UAV's own cell
    assert np.all(np.abs(og.logodds) <= CLAMP_DEFAULT)


def test_paper_form_is_about_twice_as_confident() -> None:
    radar, grid = RadarConfig(array="4x4"), Grid()
    truth = np.zeros(grid.shape, dtype=bool)
    truth[grid.index(7.0, 5.0)] = True
    scan = _scan(radar, grid, truth, Pose(5.0, 5.0), np.random.default_rng(3))
    fp = footprint(radar, grid, scan.pose)
    exact = cell_llr(radar, fp, scan.energy_j)
    paper = cell_llr(radar, fp, scan.energy_j, paper_form=True)
    k = int(np.flatnonzero(fp.cells == np.ravel_multi_index(grid.index(7.0, 5.0), grid.shape))[0])
    assert paper[k] / exact[k] == pytest.approx(2.0, rel=0.05)


def test_expected_llr_closed_forms_b3() -> None:
    """E[llr | m] per beam matches the closed forms of B.3 (Monte Carlo, 3 sigma)."""
    radar, grid = RadarConfig(array="4x4", beams="nearest"), Grid()
    pose = Pose(5.0, 5.0)
    fp = footprint(radar, grid, pose)
    k = int(np.argmax(fp.snr_update.max(axis=0) * (fp.snr_update.max(axis=0) < 0.3)))
    x = float(fp.snr_update.max(axis=0)[k])
    np_ = radar.n_pulses
    rng = np.random.default_rng(11)
    for occupied, expect in (
        (True, 0.5 * (2 * x - math.log1p(2 * x) + np_ * x * x)),
        (False, -0.5 * (math.log1p(2 * x) + (1 + np_ * x * x) / (1 + 2 * x) - 1)),
    ):
        truth = np.zeros(grid.n_cells, dtype=bool)
        truth[fp.cells[k]] = occupied
        xs = mean_bin_snr(radar, fp, truth)
        vals = np.array([cell_llr(radar, fp, simulate_energy(radar, xs, rng))[k] for _ in range(3000)])
        assert abs(vals.mean() - expect) < 3 * vals.std() / math.sqrt(vals.size)


BAD = {
    "shape": lambda e: e[:, :-1],
    "nan": lambda e: np.where(np.arange(e.size).reshape(e.shape) == 5, np.nan, e),
    "inf": lambda e: np.where(np.arange(e.size).reshape(e.shape) == 7, np.inf, e),
    "negative": lambda e: e - 1.0,
    "complex": lambda e: e.astype(complex),
    "text": lambda e: e.astype(str),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_scan_raises_and_leaves_belief_unchanged(kind: str) -> None:
    radar, grid = RadarConfig(array="4x4"), Grid()
    truth = np.zeros(grid.shape, dtype=bool)
    truth[grid.index(6.0, 5.0)] = True
    og = OccupancyGrid(grid, radar)
    rng = np.random.default_rng(0)
    og.update(_scan(radar, grid, truth, Pose(5.0, 5.0), rng))
    before, observed = og.logodds.copy(), og.observed.copy()
    good = _scan(radar, grid, truth, Pose(4.0, 5.0), rng)
    with pytest.raises(ScanError) as err:
        og.update(Scan(BAD[kind](good.energy_j), good.pose))
    assert str(err.value)
    assert np.array_equal(og.logodds, before) and np.array_equal(og.observed, observed)


@pytest.mark.parametrize("pose", [Pose(11.0, 5.0), Pose(5.0, -0.91), Pose(float("nan"), 1.0)])
def test_pose_outside_area_raises(pose: Pose) -> None:
    radar, grid = RadarConfig(array="4x4"), Grid()
    og = OccupancyGrid(grid, radar)
    energy = np.full((8, 30), radar.noise_energy_j)
    with pytest.raises(ScanError, match="pose"):
        og.update(Scan(energy, pose))
    assert not og.logodds.any()


def test_occlusion_option_skips_cells_behind_believed_objects() -> None:
    radar, grid = RadarConfig(array="10x10", occlusion=True), Grid()
    og = OccupancyGrid(grid, radar)
    wall = grid.index(6.0, 5.0)
    og.logodds[wall] = 5.0
    behind = grid.index(7.5, 5.0)
    og.update(Scan(np.full((20, 30), radar.noise_energy_j), Pose(5.0, 5.0)))
    assert og.logodds[behind] == 0.0
    assert og.logodds[grid.index(4.0, 5.0)] != 0.0


def test_pose_just_outside_the_geofence_is_a_valid_scan() -> None:
    """A vehicle hovering on a lattice point of the fence wanders outside it (PX4 at stock noise:
    0.70 m p95); its scan is used (regression: replay at stock noise, scan at x = 10.37 m)."""
    radar, grid = RadarConfig(array="4x4"), Grid()
    og = OccupancyGrid(grid, radar)
    energy = np.full((8, 30), radar.noise_energy_j)
    og.update(Scan(energy, Pose(10.37, 5.12)))
    assert og.observed.any()


# --- explain_away (docs/model.md B.8) -------------------------------------------------------------


def _random_footprint_case(seed: int) -> tuple[RadarConfig, Grid, Footprint, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    radar, grid = RadarConfig(array=("4x4", "10x10")[seed % 2]), Grid()
    truth = rng.random(grid.shape) < 0.15
    pose = Pose(float(rng.uniform(1, 9)), float(rng.uniform(1, 9)))
    fp = footprint(radar, grid, pose)
    energy = simulate_energy(radar, mean_bin_snr(radar, fp, truth.ravel()), rng)
    return radar, grid, fp, energy, rng.random(fp.cells.size)


@pytest.mark.parametrize("seed", range(4))
def test_others_snr_is_the_belief_weighted_echo_of_the_other_cells_of_the_bin(seed: int) -> None:
    radar, _, fp, _, b = _random_footprint_case(seed)
    mu = others_snr(radar, fp, b)
    want = np.zeros_like(mu)
    for k in range(fp.cells.size):  # the definition, one cell at a time
        same = (fp.bins == fp.bins[k]) & (np.arange(fp.cells.size) != k)
        want[:, k] = (fp.snr[:, same] * b[same]).sum(axis=1)
    np.testing.assert_allclose(mu, want, rtol=1e-12, atol=1e-12)
    assert (mu >= 0).all()


@pytest.mark.parametrize("seed", range(4))
def test_explained_llr_is_the_gaussian_log_ratio_and_the_per_cell_one_without_others(seed: int) -> None:
    radar, _, fp, energy, b = _random_footprint_case(seed)
    z = energy[:, fp.bins] / radar.noise_energy_j
    x, n = fp.snr_update, radar.n_pulses
    mu = others_snr(radar, fp, b)
    h1 = norm.logpdf(z, 1 + mu + x, np.sqrt((1 + 2 * mu + 2 * x) / n))
    h0 = norm.logpdf(z, 1 + mu, np.sqrt((1 + 2 * mu) / n))
    np.testing.assert_allclose(
        cell_llr_explained(radar, fp, energy, mu), (h1 - h0).sum(axis=0), rtol=1e-9, atol=1e-6
    )
    np.testing.assert_allclose(
        cell_llr_explained(radar, fp, energy, np.zeros_like(mu)),
        cell_llr(radar, fp, energy),
        rtol=1e-12,
        atol=1e-9,
    )


def test_explain_away_removes_the_ghosts_of_the_reference_scene() -> None:
    """Paper room along T1-T3, 2 seeds each: the per-cell update's MAP map errs on 3-10 % of the
    observed cells (B.6: range-bin ghosts of the walls); with the other cells explained away well
    under 2 %, and the map no less certain (measured: docs/model.md B.8)."""
    world = load_world(REPO_ROOT / "missions" / "worlds" / "paper-room.yaml")
    for array in ("4x4", "10x10"):
        radar = RadarConfig(array=array)
        err = {False: [], True: []}
        ent = {False: [], True: []}
        for name in ("T1", "T2", "T3"):
            positions = load_trajectory(name).positions_m()
            for seed in range(2):
                for ea in (False, True):
                    m = MapMetrics.of(
                        map_along(world, radar, positions, seed, explain_away=ea), world.occupancy()
                    )
                    err[ea].append(m.error_rate_observed)
                    ent[ea].append(m.entropy_nats)
        assert np.mean(err[False]) > 0.02, (array, err)
        assert np.mean(err[True]) < 0.02 and np.mean(err[True]) < np.mean(err[False]) / 3, (array, err)
        assert np.mean(ent[True]) <= np.mean(ent[False]), (array, ent)


def test_explain_away_and_paper_form_exclude_each_other() -> None:
    with pytest.raises(ValueError, match="explain_away"):
        OccupancyGrid(Grid(), RadarConfig(), paper_form=True, explain_away=True)
    with pytest.raises(ValueError, match="explain_away"):
        BeliefConfig(paper_form=True, explain_away=True)
    assert BeliefConfig().explain_away and not BeliefConfig(paper_form=True).explain_away
