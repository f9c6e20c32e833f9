"""Action set and collision mask (docs/model.md E.1): moves of exactly 1 m along +-x, +-y (hover optional).

A move is admissible iff its destination lies inside the geofence and the destination cell and
every cell it passes on the way (half-way, for 0.5 m cells) are free in the given map. This is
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
    """Destination and every cell passed on the way free and inside the area (E.1).

    With 0.5 m cells that is the destination and the intermediate cell half-way (the paper's rule);
    with finer cells every cell centre along the move is checked. Hover needs a free cell.
    """
    for f in passed_fractions(grid.cell_m, dx_m, dy_m):
        if not cell_free(grid, occupied, x_m + f * dx_m, y_m + f * dy_m):
            return False
    return True


def passed_fractions(cell_m: float, dx_m: float, dy_m: float) -> np.ndarray:
    """Fractions of a move at which it passes a cell centre, ending with 1 (the destination)."""
    n = max(1, int(round(max(abs(dx_m), abs(dy_m)) / cell_m)))
    return np.arange(1, n + 1) / n


def admissible_mask(
    grid: Grid, occupied: np.ndarray, x_m: float, y_m: float, hover: bool = False
) -> np.ndarray:
    """Boolean mask over ``action_set(hover)``."""
    return np.array(
        [move_admissible(grid, occupied, x_m, y_m, dx, dy) for dx, dy in action_set(hover)], dtype=bool
    )
