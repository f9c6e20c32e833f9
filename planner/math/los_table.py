"""Translation-invariant LOS rays between cell centres (docs/model.md C.5, D.5).

The cells a segment between two cell centres crosses (the rule of ``los.los_clear``) depend only on
the offset (di, dj) between the two cells: the crossed set of p -> c is the set of (0, 0) -> c - p
shifted by p, and it lies inside the bounding box of p and c, so inside the grid. One table over
every offset of the grid (computed once with ``los_crossings`` on a grid of (2 nx - 1) x (2 ny - 1)
cells) then gives the rays of any UAV position on a cell centre to every hypothesis on a cell centre
by a gather, instead of a traversal per ray.
"""

from __future__ import annotations

import numpy as np

from planner.math.grid import Grid
from planner.math.los import los_crossings


class OffsetRays:
    """Crossed-cell offsets per cell offset, as a CSR table (see the module docstring)."""

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        nx, ny, c = grid.nx, grid.ny, grid.cell_m
        self.wx, self.wy = 2 * nx - 1, 2 * ny - 1
        big = Grid(0.0, (self.wx - 1) * c, 0.0, (self.wy - 1) * c, c)
        ii, jj = np.meshgrid(np.arange(self.wx), np.arange(self.wy), indexing="ij")
        ends = np.stack([ii.ravel() * c, jj.ravel() * c], axis=1)
        centre = np.broadcast_to(np.array([(nx - 1) * c, (ny - 1) * c]), ends.shape)
        ray, cells = los_crossings(big, centre, ends)
        ci, cj = np.unravel_index(cells, (self.wx, self.wy))
        self.di = (ci - (nx - 1)).astype(np.int64)
        self.dj = (cj - (ny - 1)).astype(np.int64)
        counts = np.bincount(ray, minlength=self.wx * self.wy)
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def offsets(self, cell: tuple[int, int], targets: np.ndarray) -> np.ndarray:
        """Row of the table of each target cell (K, 2) seen from ``cell``."""
        pi, pj = cell
        out: np.ndarray = (targets[:, 0] - pi + self.grid.nx - 1) * self.wy + (
            targets[:, 1] - pj + self.grid.ny - 1
        )
        return out

    def distances_m(self) -> np.ndarray:
        """Distance of each table row's offset, in metres."""
        ii, jj = np.meshgrid(np.arange(self.wx), np.arange(self.wy), indexing="ij")
        di, dj = ii.ravel() - (self.grid.nx - 1), jj.ravel() - (self.grid.ny - 1)
        out: np.ndarray = np.hypot(di, dj) * self.grid.cell_m
        return out

    def rays(self, cell: tuple[int, int], targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(target index, flat cell) of the rays from ``cell`` to the target cells ``targets`` (K, 2)."""
        pi, pj = cell
        ny = self.grid.ny
        off = self.offsets(cell, targets)
        starts, lengths = self.indptr[off], self.indptr[off + 1] - self.indptr[off]
        total = int(lengths.sum())
        ray = np.repeat(np.arange(len(targets)), lengths)
        first = np.cumsum(lengths) - lengths
        idx = np.repeat(starts - first, lengths) + np.arange(total)
        return ray, (pi + self.di[idx]) * ny + (pj + self.dj[idx])
