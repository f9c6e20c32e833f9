"""The move rule of planner/math/lattice.py (docs/model.md E.1) on hand-computed cases the
property tests do not pin: defaults without hover, grids whose origin is not 0, the exact geofence
edge, the start cell never counted as "passed", integer occupancy maps, malformed proximity."""

from __future__ import annotations

import numpy as np
import pytest

from planner.math import lattice as lt
from planner.math.grid import Grid


def test_the_defaults_are_the_four_moves_without_hover() -> None:
    assert lt.action_set() == lt.ACTIONS and len(lt.action_set()) == 4
    assert lt.action_offsets() == lt.MOVE_OFFSETS and len(lt.action_offsets()) == 4
    grid = Grid(0.0, 3.0, 0.0, 3.0, 0.5)
    occ = np.zeros(grid.shape, dtype=bool)
    assert lt.admissible(grid, occ, np.array([1.0]), np.array([1.0])).shape == (1, 4)
    assert lt.admissible_mask(grid, occ, 1.0, 1.0).shape == (4,)
    assert lt.admissible(grid, occ, np.array([1.0]), np.array([1.0]), True).shape == (1, 5)


def test_cells_on_a_grid_whose_origin_is_not_zero() -> None:
    grid = Grid(-3.0, 3.0, 2.0, 8.0, 0.5)
    xs, ys = np.array([-3.0, -2.5, 0.0, 3.0]), np.array([2.0, 8.0, 5.0, 2.5])
    want = [grid.index(x, y) for x, y in zip(xs, ys, strict=True)]
    flat = lt.cell_flat(grid, xs, ys)
    assert [divmod(int(f), grid.ny) for f in flat] == [tuple(w) for w in want]
    occ = np.zeros(grid.shape, dtype=bool)
    occ[grid.index(0.5, 5.0)] = True
    assert not lt.move_admissible(grid, occ, 0.0, 5.0, 1.0, 0.0)  # crosses (0.5, 5.0)
    assert lt.move_admissible(grid, occ, 0.0, 5.0, 0.0, 1.0)


def test_the_geofence_edge_is_inside_within_its_tolerance() -> None:
    grid = Grid(-3.0, 3.0, 2.0, 8.0, 0.5)
    tol = 1e-9
    edges = np.array([[-3.0 - tol, 5.0], [3.0 + tol, 5.0], [0.0, 2.0 - tol], [0.0, 8.0 + tol]])
    assert lt.inside(grid, edges[:, 0], edges[:, 1], tol).all()
    outside = np.array([[-3.0 - 1e-6, 5.0], [3.0 + 1e-6, 5.0], [0.0, 2.0 - 1e-6], [0.0, 8.0 + 1e-6]])
    assert not lt.inside(grid, outside[:, 0], outside[:, 1], tol).any()
    # the one-point rule (cell_free_at) has the same edge: the tolerance's own boundary is inside
    free = np.zeros(grid.n_cells, dtype=bool)
    assert all(lt.cell_free_at(grid, free, float(x), float(y)) for x, y in edges)
    assert not any(lt.cell_free_at(grid, free, float(x), float(y)) for x, y in outside)
    assert lt.cell_free(grid, free, edges[:, 0], edges[:, 1]).all()


def test_the_start_cell_is_not_a_passed_cell() -> None:
    """Leaving a cell the belief (wrongly) holds occupied is allowed: only cells ahead are checked."""
    for cell in (0.25, 0.5, 1.0):  # (with cells over 1 m a move can end in its own start cell)
        grid = Grid(0.0, 8.0, 0.0, 8.0, cell)
        occ = np.zeros(grid.shape, dtype=bool)
        occ[grid.index(4.0, 4.0)] = True
        assert lt.move_admissible(grid, occ, 4.0, 4.0, 1.0, 0.0), cell
        assert lt.admissible(grid, occ, np.array([4.0]), np.array([4.0]))[0].all(), cell
        f = lt.passed_fractions(cell, 1.0, 0.0)
        assert f[-1] == 1.0 and f[0] > 0.0 and len(f) == max(1, round(1.0 / cell)), (cell, f)


def test_an_integer_occupancy_map_means_the_same_as_a_boolean_one() -> None:
    grid = Grid(0.0, 3.0, 0.0, 3.0, 0.5)
    occ = np.zeros(grid.shape, dtype=np.int64)
    occ[grid.index(2.0, 1.0)] = 1
    got = lt.admissible(grid, occ, np.array([1.0]), np.array([1.0]))[0].tolist()
    assert got == lt.admissible(grid, occ.astype(bool), np.array([1.0]), np.array([1.0]))[0].tolist()
    assert got == [False, True, True, True]
    assert lt.cell_free(grid, occ, np.array([2.0, 1.0]), np.array([1.0, 1.0])).tolist() == [False, True]


@pytest.mark.parametrize("shape", [(3,), (6,), (4, 1), (2, 2)])
def test_first_moves_refuses_a_proximity_verdict_of_the_wrong_shape(shape: tuple[int, ...]) -> None:
    grid = Grid(0.0, 3.0, 0.0, 3.0, 0.5)
    occ = np.zeros(grid.shape, dtype=bool)
    with pytest.raises(ValueError, match=r"^proximity must have one entry per move \(4\), got shape"):
        lt.first_moves(grid, occ, 1.0, 1.0, False, np.ones(shape, dtype=bool))


def test_masks_are_boolean_and_far_outside_points_are_not_free() -> None:
    grid = Grid(0.0, 3.0, 0.0, 3.0, 0.5)
    occ = np.zeros(grid.shape, dtype=np.int64)
    free = lt.cell_free(grid, occ, np.array([1.0, -100.0, 1.0, 1.0]), np.array([1.0, 1.0, 250.0, -100.0]))
    assert free.dtype == bool and free.tolist() == [True, False, False, False]
    assert lt.admissible(grid, occ, np.array([1.0]), np.array([1.0])).dtype == bool
