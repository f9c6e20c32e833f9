"""The expected line of sight (docs/model.md C.5): ``los_clear_probability`` crosses exactly the cells of
``los_clear`` (random 0/1 maps, lattice and arbitrary end points, and the hard cases: rays along cell
boundaries and through cell corners), and multiplies (1 - b_i) over them."""

from __future__ import annotations

import numpy as np
import pytest

from planner.math.grid import Grid
from planner.math.los import los_clear, los_clear_probability, los_crossings
from planner.math.los_table import OffsetRays

G = Grid(0.0, 5.0, 0.0, 4.0, 0.5)


def _agree(occ: np.ndarray, origins: np.ndarray, target: tuple[float, float]) -> None:
    want = los_clear(G, occ, origins, target)
    got = los_clear_probability(G, occ.astype(float), origins, np.array([target]))[:, 0]
    assert set(np.unique(got)) <= {0.0, 1.0}
    assert np.array_equal(want, got == 1.0), (origins, target, want, got)


@pytest.mark.parametrize("seed", range(40))
def test_a_01_map_gives_exactly_los_clear(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random(G.shape) < 0.25
    lattice = np.array([[x, y] for x in np.arange(0.0, 5.01, 0.5) for y in np.arange(0.0, 4.01, 0.5)])
    origins = lattice[rng.choice(len(lattice), 8, replace=False)]
    targets = [tuple(lattice[rng.integers(len(lattice))]), (rng.uniform(0, 5), rng.uniform(0, 4))]
    # on cell boundaries (x or y = 0.25 + k 0.5) and through corners
    bx, by = 0.25 + 0.5 * rng.integers(0, 10), 0.25 + 0.5 * rng.integers(0, 8)
    targets += [(bx, float(rng.uniform(0, 4))), (bx, by)]
    edge_origins = np.array([[bx, 0.5], [bx, 3.5], [0.0, by], [bx - 1.0, by - 1.0], [bx + 0.5, by + 1.5]])
    for t in targets:
        _agree(occ, origins, (float(t[0]), float(t[1])))
        _agree(occ, edge_origins, (float(t[0]), float(t[1])))


def test_probability_is_the_product_over_crossed_cells() -> None:
    rng = np.random.default_rng(7)
    b = rng.random(G.shape)
    o, t = np.array([[0.0, 0.5]]), np.array([[5.0, 3.5], [0.0, 3.5], [0.0, 0.5]])
    p = los_clear_probability(G, b, o, t)[0]
    ray, cells = los_crossings(G, np.repeat(o, 3, axis=0), t)
    for k in range(3):
        assert p[k] == pytest.approx(float(np.prod(1.0 - b.ravel()[cells[ray == k]])), rel=1e-12)
    assert p[2] == 1.0  # same cell: nothing in between
    # a straight ray along y at x = 0 crosses exactly the cells strictly between the end cells
    assert sorted(cells[ray == 1].tolist()) == [
        int(np.ravel_multi_index(G.index(0.0, y), G.shape)) for y in (1.0, 1.5, 2.0, 2.5, 3.0)
    ]


@pytest.mark.parametrize("shape", [(5.0, 4.0), (3.0, 6.5)])
def test_the_offset_table_gives_the_rays_of_the_traversal(shape: tuple[float, float]) -> None:
    """Between cell centres the crossed cells depend only on the offset: the table equals
    ``los_crossings`` from every cell to every cell."""
    g = Grid(0.0, shape[0], 0.0, shape[1], 0.5)
    table = OffsetRays(g)
    ii, jj = np.meshgrid(np.arange(g.nx), np.arange(g.ny), indexing="ij")
    cells = np.stack([ii.ravel(), jj.ravel()], axis=1)
    pts = cells * 0.5
    for i, j in cells:
        r1, c1 = table.rays((int(i), int(j)), cells)
        r2, c2 = los_crossings(g, np.broadcast_to(np.array([i, j]) * 0.5, pts.shape), pts)
        assert np.array_equal(np.sort(r1 * g.n_cells + c1), r2 * g.n_cells + c2), (i, j)
