"""ROS map_server export (docs/interfaces.md §4): trinary PGM + YAML, ENU, row 0 at the top.

The grid frame is x = north, y = east; ROS maps are ENU (x = east, y = north), so the image's
columns run along grid y (east) and its rows along grid x (north), top row = northmost.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner import atomic_files
from planner.math.grid import Grid

OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196
PIXEL_OCCUPIED, PIXEL_FREE, PIXEL_UNKNOWN = 0, 254, 205


def trinary_image(belief: np.ndarray) -> np.ndarray:
    """``(rows, cols)`` uint8 image: rows = north from the top, cols = east."""
    px = np.full(belief.shape, PIXEL_UNKNOWN, dtype=np.uint8)
    px[belief > OCCUPIED_THRESH] = PIXEL_OCCUPIED
    px[belief < FREE_THRESH] = PIXEL_FREE
    return px[::-1, :]  # grid [ix, iy] = [north, east]; flip so the northmost row is row 0


def export_map(
    directory: Path, name: str, grid: Grid, belief: np.ndarray, origin_ned_m: tuple[float, float] = (0.0, 0.0)
) -> tuple[Path, Path]:
    """Write ``name.pgm`` and ``name.yaml`` (each atomically: ``planner.atomic_files``); origin = ENU
    position of the lower-left pixel's corner."""
    img = trinary_image(belief)
    pgm = directory / f"{name}.pgm"
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode()
    atomic_files.write_bytes(pgm, header + img.tobytes())
    h = grid.cell_m / 2.0
    east0 = origin_ned_m[1] + grid.y_min_m - h
    north0 = origin_ned_m[0] + grid.x_min_m - h
    yml = directory / f"{name}.yaml"
    atomic_files.write_text(
        yml,
        f"image: {pgm.name}\nmode: trinary\nresolution: {grid.cell_m}\norigin: [{east0}, {north0}, 0.0]\n"
        f"negate: 0\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n",
    )
    return pgm, yml
