"""Action set and collision mask (MODEL.md E.1): moves of exactly 1 m along +-x, +-y (hover optional).

A move is admissible iff its destination lies inside the geofence and both the destination cell
and the intermediate cell it passes (half-way along the move) are free in the given map. This is
the single place where that rule lives; the planner's setpoint guard and the simulated proximity
sensor both call it.
"""

from __future__ import annotations

import numpy as np

from planner.math.grid import Grid

STEP_M = 1.0
#: Lexicographic action order used for tie-breaking: +x, -x, +y, -y (then hover).
ACTIONS: tuple[tuple[float, float], ...] = ((STEP_M, 0.0), (-STEP_M, 0.0), (0.0, STEP_M), (0.0, -STEP_M))
HOVER: tuple[float, float] = (0.0, 0.0)
ACTION_NAMES = ("+x", "-x", "+y", "-y", "hover")


def action_set(hover: bool = False) -> tuple[tuple[float, float], ...]:
    return (*ACTIONS, HOVER) if hover else ACTIONS


def cell_free(grid: Grid, occupied: np.ndarray, x_m: float, y_m: float) -> bool:
    """True iff (x, y) is inside the geofence and its cell is free in ``occupied``."""
    if not grid.contains(x_m, y_m):
        return False
    return not bool(occupied[grid.index(x_m, y_m)])


def move_admissible(
    grid: Grid, occupied: np.ndarray, x_m: float, y_m: float, dx_m: float, dy_m: float
) -> bool:
    """Destination and intermediate cell free and inside the area (E.1). Hover needs a free cell."""
    dest_ok = cell_free(grid, occupied, x_m + dx_m, y_m + dy_m)
    return dest_ok and cell_free(grid, occupied, x_m + dx_m / 2.0, y_m + dy_m / 2.0)


def admissible_mask(
    grid: Grid, occupied: np.ndarray, x_m: float, y_m: float, hover: bool = False
) -> np.ndarray:
    """Boolean mask over ``action_set(hover)``."""
    return np.array(
        [move_admissible(grid, occupied, x_m, y_m, dx, dy) for dx, dy in action_set(hover)], dtype=bool
    )
