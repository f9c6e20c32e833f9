"""The lattice (docs/model.md E.1): one step, one list of moves, indices <-> metres, the settle and
snap rule, and the agent's position kept as lattice indices."""

from __future__ import annotations

import numpy as np

from planner.agent import Agent
from planner.math import lattice as lt
from planner.math.grid import Grid
from planner.mission import load_mission
from tests.paths import REPO_ROOT

DEFAULT_MISSION = REPO_ROOT / "missions" / "default.yaml"


def test_one_list_of_moves() -> None:
    assert (*lt.MOVE_NAMES, "hover") == lt.ACTION_NAMES and lt.ACTION_NAMES[lt.HOVER_INDEX] == "hover"
    assert lt.ACTIONS == ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))
    assert lt.action_set(True) == (*lt.ACTIONS, (0.0, 0.0))
    for (i, j), (dx, dy) in zip(lt.action_offsets(True), lt.action_set(True), strict=True):
        assert (i * lt.STEP_M, j * lt.STEP_M) == (dx, dy)


def test_settle_and_snap_rule_is_one_chain() -> None:
    """The tolerances relate as the module docstring states."""
    chain = [
        lt.VEHICLE_SETTLE_TOL_M,
        lt.DETECTOR_SETTLE_TOL_M,
        lt.SNAP_TOL_M,
        lt.SETTLE_TOL_M,
        lt.SCAN_POSE_TOL_M,
    ]
    assert chain == sorted(chain) and len(set(chain)) == len(chain)
    assert lt.SETTLE_TOL_M <= lt.SETTLE_TOL_MAX_M < lt.SCAN_POSE_TOL_M
    assert lt.SNAP_TOL_M < lt.STEP_M / 2  # the snapped lattice point is unique
    assert (lt.SNAP_TOL_M, lt.SETTLE_TOL_M, lt.SETTLE_TOL_MAX_M, lt.SCAN_POSE_TOL_M) == (0.10, 0.75, 0.8, 0.9)


def test_indices_and_metres_round_trip() -> None:
    lat = lt.Lattice(1.0, 4.5)
    for i in range(-3, 4):
        for j in range(-3, 4):
            assert lat.index(*lat.point(i, j)) == (i, j)
    assert lat.index_bounds(Grid(0.0, 10.0, 0.0, 10.0, 0.5)) == (-1, 9, -4, 5)


def test_scalar_and_vectorised_move_rule_agree_on_random_maps() -> None:
    rng = np.random.default_rng(11)
    for k in range(40):
        cell = (0.5, 0.25, 1.0)[k % 3]
        grid = Grid(0.0, 4.0, 0.0, 3.0, cell)
        occ = rng.random(grid.shape) < 0.3
        xs = rng.integers(-1, 6, size=12).astype(float)
        ys = rng.integers(-1, 5, size=12).astype(float)
        vec = lt.admissible(grid, occ, xs, ys, hover=True)
        for p in range(len(xs)):
            want = [lt.move_admissible(grid, occ, xs[p], ys[p], dx, dy) for dx, dy in lt.action_set(True)]
            assert vec[p].tolist() == want
            assert lt.admissible_mask(grid, occ, xs[p], ys[p], hover=True).tolist() == want
        free = lt.cell_free(grid, occ, xs, ys)
        for p in range(len(xs)):
            scalar = grid.contains(xs[p], ys[p]) and not occ[grid.index(xs[p], ys[p])]
            assert bool(free[p]) == scalar


def test_first_moves_is_proximity_and_map_and_geofence() -> None:
    grid = Grid(0.0, 3.0, 0.0, 3.0, 0.5)
    occ = np.zeros(grid.shape, dtype=bool)
    occ[grid.index(2.0, 1.0)] = True  # blocks +x from (1, 1)
    prox = np.array([True, True, False, True])
    got = lt.first_moves(grid, occ, 1.0, 1.0, False, prox)
    assert got.tolist() == [False, True, False, True]
    got_h = lt.first_moves(grid, occ, 1.0, 1.0, True, prox)
    assert got_h.tolist() == [False, True, False, True, True]  # a 4-move verdict lets hover through
    assert lt.first_moves(grid, occ, 0.0, 0.0, False, np.ones(4, bool)).tolist() == [True, False, True, False]


def test_agent_keeps_its_position_as_lattice_indices() -> None:
    mission = load_mission(DEFAULT_MISSION)
    agent = Agent(mission, 0)
    assert agent.cell == (0, 0) and agent.position_m == tuple(mission.start_m)
    d = agent.decide(np.ones(4, dtype=bool))
    agent.apply(d)
    assert all(isinstance(v, int) for v in agent.cell)
    assert agent.position_m == agent.lattice.point(*agent.cell) == d.position_m
    assert agent.checkpoint()["offset"] == list(agent.cell)


def test_cells_in_closed_ranges_includes_both_ends_and_nothing_else() -> None:
    """``Grid.cells_in``, the one rule for objects, a region prior and a world's target draw: the cells
    whose centres lie in the closed ranges, ends included (to 1e-9 m)."""
    g = Grid(0.0, 10.0, 0.0, 10.0, 0.5)
    sel = g.cells_in((1.0, 2.0), (3.0, 3.0 - 1e-12))
    cx, cy = g.centres_m()
    assert sorted(zip(cx[sel].tolist(), cy[sel].tolist(), strict=True)) == [
        (1.0, 3.0),
        (1.5, 3.0),
        (2.0, 3.0),
    ]
    assert not g.cells_in((1.1, 1.4), (0.0, 10.0)).any()  # between two centres: no cell
    assert g.cells_in((-5.0, 50.0), (-5.0, 50.0)).all()
