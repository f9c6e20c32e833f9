"""The mapping lattice (docs/model.md A.1/E.6): cells centred on lattice points, indexed ``[ix, iy]``.

Grid frame: ``x_m`` along NED north, ``y_m`` along NED east (docs/interfaces.md §1), so an angle
``atan2(dy, dx)`` in this frame is a NED yaw (0 = north, clockwise positive).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Grid:
    """Cells of side ``cell_m`` centred on ``x_min_m + i*cell_m``, ``y_min_m + j*cell_m``.

    The geofence is the rectangle of cell centres ``[x_min_m, x_max_m] x [y_min_m, y_max_m]``.
    """

    x_min_m: float = 0.0
    x_max_m: float = 10.0
    y_min_m: float = 0.0
    y_max_m: float = 10.0
    cell_m: float = 0.5
    nx: int = field(init=False)
    ny: int = field(init=False)

    def __post_init__(self) -> None:
        if not self.cell_m > 0:
            raise ValueError(f"grid.cell_m must be > 0, got {self.cell_m!r}")
        for lo, hi, name in ((self.x_min_m, self.x_max_m, "x"), (self.y_min_m, self.y_max_m, "y")):
            span = (hi - lo) / self.cell_m
            if hi <= lo or abs(span - round(span)) > 1e-9:
                raise ValueError(
                    f"grid.{name}_max_m - grid.{name}_min_m must be a positive multiple of cell_m "
                    f"({self.cell_m}), got {name} in [{lo}, {hi}]"
                )
        object.__setattr__(self, "nx", int(round((self.x_max_m - self.x_min_m) / self.cell_m)) + 1)
        object.__setattr__(self, "ny", int(round((self.y_max_m - self.y_min_m) / self.cell_m)) + 1)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.nx, self.ny)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @property
    def xs_m(self) -> np.ndarray:
        return self.x_min_m + self.cell_m * np.arange(self.nx)

    @property
    def ys_m(self) -> np.ndarray:
        return self.y_min_m + self.cell_m * np.arange(self.ny)

    def centres_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates as two ``(nx, ny)`` arrays."""
        return np.meshgrid(self.xs_m, self.ys_m, indexing="ij")

    def cells_in(self, x_m: tuple[float, float], y_m: tuple[float, float], tol_m: float = 1e-9) -> np.ndarray:
        """``(nx, ny)`` bool: the cells whose centres lie in the closed ranges ``x_m`` x ``y_m``."""
        cx, cy = self.centres_m()
        return (
            (cx >= x_m[0] - tol_m) & (cx <= x_m[1] + tol_m) & (cy >= y_m[0] - tol_m) & (cy <= y_m[1] + tol_m)
        )

    def contains(self, x_m: float, y_m: float, tol_m: float = 1e-9) -> bool:
        """Whether a point lies inside the geofence (the rectangle of cell centres)."""
        return bool(
            self.x_min_m - tol_m <= x_m <= self.x_max_m + tol_m
            and self.y_min_m - tol_m <= y_m <= self.y_max_m + tol_m
        )

    def index(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Index of the cell containing a point inside the geofence (nearest lattice point)."""
        if not self.contains(x_m, y_m):
            raise ValueError(
                f"point ({x_m}, {y_m}) m is outside the area "
                f"[{self.x_min_m}, {self.x_max_m}] x [{self.y_min_m}, {self.y_max_m}] m"
            )
        ix = int(np.clip(np.floor((x_m - self.x_min_m) / self.cell_m + 0.5), 0, self.nx - 1))
        iy = int(np.clip(np.floor((y_m - self.y_min_m) / self.cell_m + 0.5), 0, self.ny - 1))
        return ix, iy

    def centre_m(self, ix: int, iy: int) -> tuple[float, float]:
        return (self.x_min_m + ix * self.cell_m, self.y_min_m + iy * self.cell_m)
