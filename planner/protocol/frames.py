"""Grid frame <-> PX4 local NED (docs/interfaces.md §1) and the 1 m UAV lattice.

Grid coordinates ``(x_m, y_m)`` map to local NED as ``north = origin_n + x_m``,
``east = origin_e + y_m``, ``down = -altitude_m``. Yaw is NED radians (0 = north) in both frames,
because the grid's x axis is north and its y axis is east.

The UAV lattice is ``start + integer metres`` in the grid frame (docs/model.md E.1). A live vehicle never
sits exactly on a lattice point; ``Lattice.snap`` returns the exact lattice point when the position is
within ``SNAP_TOL_M`` (0.10 m) of it. Both the radar plugin (forward model) and the planner (belief
update) use the snapped point, which is what makes a live run reproduce the offline simulation
bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.math.radar import Pose

#: Snap radius: a position within this distance of a lattice point is treated as that point.
SNAP_TOL_M = 0.10
#: Lattice pitch (one move).
LATTICE_STEP_M = 1.0


@dataclass(frozen=True)
class NedPose:
    """A vehicle pose in PX4 local NED (m) with NED yaw (rad, 0 = north, clockwise positive)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class MissionFrame:
    """Mission origin in local NED and the flight altitude (docs/interfaces.md §1)."""

    origin_n_m: float = 0.0
    origin_e_m: float = 0.0
    altitude_m: float = 1.5

    def __post_init__(self) -> None:
        for name in ("origin_n_m", "origin_e_m", "altitude_m"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"mission frame {name} = {v!r} is not finite")

    def grid_to_ned(self, x_m: float, y_m: float, yaw_rad: float = 0.0) -> NedPose:
        return NedPose(self.origin_n_m + x_m, self.origin_e_m + y_m, -self.altitude_m, yaw_rad)

    def ned_to_grid(self, pose: NedPose) -> Pose:
        """Grid pose of a NED pose (the altitude is dropped: the model is planar)."""
        return Pose(pose.north_m - self.origin_n_m, pose.east_m - self.origin_e_m, pose.yaw_rad)

    def ned_to_grid_xy(self, north_m: float, east_m: float) -> tuple[float, float]:
        return (north_m - self.origin_n_m, east_m - self.origin_e_m)

    def altitude_error_m(self, pose: NedPose) -> float:
        """Signed height error: positive when the vehicle is above the mission altitude."""
        return -pose.down_m - self.altitude_m


@dataclass(frozen=True)
class Lattice:
    """The UAV lattice ``(start_x + i * step, start_y + j * step)`` in the grid frame."""

    start_x_m: float
    start_y_m: float
    step_m: float = LATTICE_STEP_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_x_m) and math.isfinite(self.start_y_m)):
            raise ValueError(f"lattice start ({self.start_x_m}, {self.start_y_m}) is not finite")
        if not (math.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"lattice step_m must be > 0, got {self.step_m!r}")

    def index(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Integer coordinates of the nearest lattice point."""
        return (
            int(round((x_m - self.start_x_m) / self.step_m)),
            int(round((y_m - self.start_y_m) / self.step_m)),
        )

    def point(self, i: int, j: int) -> tuple[float, float]:
        return (self.start_x_m + i * self.step_m, self.start_y_m + j * self.step_m)

    def nearest(self, x_m: float, y_m: float) -> tuple[float, float]:
        return self.point(*self.index(x_m, y_m))

    def distance_m(self, x_m: float, y_m: float) -> float:
        """Horizontal distance to the nearest lattice point."""
        px, py = self.nearest(x_m, y_m)
        return math.hypot(x_m - px, y_m - py)

    def snap(self, x_m: float, y_m: float, tol_m: float = SNAP_TOL_M) -> tuple[float, float, bool]:
        """``(x, y, snapped)``: the nearest lattice point if within ``tol_m``, else the input."""
        px, py = self.nearest(x_m, y_m)
        if math.hypot(x_m - px, y_m - py) <= tol_m:
            return px, py, True
        return x_m, y_m, False

    def snap_pose(self, pose: Pose, tol_m: float = SNAP_TOL_M) -> Pose:
        x, y, _ = self.snap(pose.x_m, pose.y_m, tol_m)
        return Pose(x, y, pose.yaw_rad)
