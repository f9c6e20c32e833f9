"""Estimator and forward-model benchmarks (issue: foundation): median times, ratio vs a naive loop."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from planner.math.grid import Grid
from planner.math.occupancy import OccupancyGrid, Scan
from planner.math.radar import Pose, RadarConfig, footprint, mean_bin_snr, simulate_energy


def _median_s(fn: Callable[[], object], reps: int) -> float:
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def naive_update(og: OccupancyGrid, scan: Scan) -> None:
    """Reference: per-cell, per-beam Python loop of eq. B.2 (no numpy vectorisation)."""
    r, g = og.radar, og.grid
    np_, en = r.n_pulses, r.noise_energy_j
    thetas = r.beam_angles_rad()
    for ix in range(g.nx):
        for iy in range(g.ny):
            cx, cy = g.centre_m(ix, iy)
            d = math.hypot(cx - scan.pose.x_m, cy - scan.pose.y_m)
            s = int(d / r.bin_m)
            if d <= g.cell_m / 2 or s >= r.n_bins:
                continue
            th = math.atan2(cy - scan.pose.y_m, cx - scan.pose.x_m)
            llr = 0.0
            for b in range(r.n_directions):
                rel = (th - thetas[b] + math.pi) % (2 * math.pi) - math.pi
                x = float(r.cell_snr(d, rel))
                z = scan.energy_j[b, s] / en
                llr += 0.5 * ((z - 1) ** 2 * np_ - (z - 1 - x) ** 2 * np_ / (1 + 2 * x)) - 0.5 * math.log1p(
                    2 * x
                )
            og.logodds[ix, iy] = min(max(og.logodds[ix, iy] + llr, -og.clamp), og.clamp)


def _case(grid: Grid, reps: int, naive_reps: int) -> dict[str, float]:
    radar = RadarConfig(array="10x10")
    rng = np.random.default_rng(0)
    pose = Pose((grid.x_min_m + grid.x_max_m) / 2, (grid.y_min_m + grid.y_max_m) / 2)
    truth = rng.random(grid.n_cells) < 0.1
    fp = footprint(radar, grid, pose)
    scan = Scan(simulate_energy(radar, mean_bin_snr(radar, fp, truth), rng), pose)
    og = OccupancyGrid(grid, radar)
    og.update(scan)  # warm the footprint cache
    upd = _median_s(lambda: og.update(scan), reps)
    cold = _median_s(lambda: OccupancyGrid(grid, radar).update(scan), max(3, reps // 10))
    fwd = _median_s(lambda: simulate_energy(radar, mean_bin_snr(radar, fp, truth), rng), reps)
    naive = _median_s(lambda: naive_update(OccupancyGrid(grid, radar), scan), naive_reps)
    return {
        "n_cells": grid.n_cells,
        "n_footprint": int(fp.cells.size),
        "update_ms_median": upd * 1e3,
        "update_cold_ms_median": cold * 1e3,
        "forward_scan_ms_median": fwd * 1e3,
        "naive_loop_update_ms_median": naive * 1e3,
        "speedup_vs_naive": naive / upd,
    }


def run() -> dict[str, object]:
    return {
        "paper_grid_21x21": _case(Grid(), reps=300, naive_reps=3),
        "grid_200x200_5cm": _case(Grid(0.0, 9.95, 0.0, 9.95, 0.05), reps=30, naive_reps=1),
        "target_update_ms_paper_grid": 1.0,
    }
