"""Ground-truth worlds (YAML, pydantic-validated). Only ``sim`` reads them; the planner never does."""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from planner.catalog import resolve
from planner.math.detector import LinkBudget
from planner.math.grid import Grid
from planner.math.lattice import ACTION_NAMES, admissible_mask
from planner.mission import Mission
from planner.mission import MissionArea as Area
from planner.random_streams import world_target_rng
from planner.validation import ConfigError, load_model


class Ranges(BaseModel):
    """The cells whose centres lie in the closed ranges ``x_m`` x ``y_m`` (grid frame, m)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    x_m: tuple[float, float] = Field(description="[low, high] m, grid x (NED north), inclusive")
    y_m: tuple[float, float] = Field(description="[low, high] m, grid y (NED east), inclusive")

    @field_validator("x_m", "y_m")
    @classmethod
    def _ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[1] < v[0]:
            raise ValueError(f"range must be [low, high], got {list(v)}")
        return v


class Box(Ranges):
    """Rectangular object: every cell whose centre lies in the inclusive ranges is occupied."""

    name: str = Field("", description="a label for messages and figures")


class Point(BaseModel):
    """The target's location (grid frame)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    x_m: float = Field(description="grid x (NED north), m")
    y_m: float = Field(description="grid y (NED east), m")


class TargetDraw(Ranges):
    """A target drawn per episode: uniform over the free cells whose centres lie in the closed ranges
    ``x_m`` x ``y_m``, from the episode seed's world stream (``planner.random_streams.world_target_rng``).
    A world with it stands for the distribution of worlds a region prior describes
    (docs/policy-evaluation.md, the warehouse with its target drawn)."""


class World(BaseModel):
    """Area, objects, and the (cooperative) target with its link budget. The target is a point, drawn
    per episode (``target_draw``, resolved by ``for_seed``), or absent."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: str = Field("world", description="the world's name in messages, reports and figures")
    area: Area = Field(Area(), description="the mapped area; must equal the mission's `area`")
    objects: list[Box] = Field([], description="occupied boxes (below: `objects[]`)")
    target: Point | None = Field(None, description="the target's location; null: no target")
    target_draw: TargetDraw | None = Field(None, description="or: a target drawn per episode (below)")
    link_budget: LinkBudget = Field(LinkBudget(), description="the beacon's link budget")

    @model_validator(mode="after")
    def _inside(self) -> World:
        g = self.area.grid()
        for i, o in enumerate(self.objects):
            if not (g.contains(o.x_m[0], o.y_m[0]) and g.contains(o.x_m[1], o.y_m[1])):
                raise ValueError(
                    f"objects[{i}] ({o.name or 'unnamed'}) x_m={list(o.x_m)} y_m={list(o.y_m)} "
                    "is not inside the area"
                )
        if self.target is not None and self.target_draw is not None:
            raise ValueError("target and target_draw: give one (a point, or a region to draw it from)")
        if self.target_draw is not None and not len(self.target_draw_cells()):
            d = self.target_draw
            raise ValueError(f"target_draw x_m={list(d.x_m)} y_m={list(d.y_m)} holds no free cell")
        return self

    def target_draw_cells(self) -> np.ndarray:
        """The cell centres ``(n, 2)`` m a target is drawn from, ``[ix, iy]`` order (none without a draw)."""
        d = self.target_draw
        if d is None:
            return np.zeros((0, 2))
        cx, cy = self.grid.centres_m()
        keep = self.grid.cells_in(d.x_m, d.y_m) & ~self._occupancy
        return np.stack([cx[keep], cy[keep]], axis=1)

    def for_seed(self, seed: int) -> World:
        """The world of episode ``seed``: itself, or with ``target_draw`` resolved to one drawn point."""
        if self.target_draw is None:
            return self
        cells = self.target_draw_cells()
        x, y = cells[int(world_target_rng(seed).integers(len(cells)))]
        return self.model_copy(update={"target": Point(x_m=float(x), y_m=float(y)), "target_draw": None})

    @property
    def grid(self) -> Grid:
        return self.area.grid()

    def occupancy(self) -> np.ndarray:
        """True occupancy ``(nx, ny)`` bool (a copy)."""
        return self._occupancy.copy()

    @cached_property
    def _occupancy(self) -> np.ndarray:
        g = self.grid
        occ = np.zeros(g.shape, dtype=bool)
        for o in self.objects:
            occ |= g.cells_in(o.x_m, o.y_m)
        return occ

    def is_blocked(self, x_m: float, y_m: float) -> bool:
        """Physics hook: inside an occupied cell (outside the mapped area is open space)."""
        g = self.grid
        return g.contains(x_m, y_m, tol_m=g.cell_m / 2) and bool(self._occupancy[self._cell(x_m, y_m)])

    def _cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        g = self.grid
        ix = min(max(int(round((x_m - g.x_min_m) / g.cell_m)), 0), g.nx - 1)
        iy = min(max(int(round((y_m - g.y_min_m) / g.cell_m)), 0), g.ny - 1)
        return ix, iy


def load_world(path: Path | str) -> World:
    """Read and validate a world file (a path or a bundled name, ``planner.catalog``); raises
    ``ConfigError`` naming the field and value."""
    return load_model(World, resolve("world", path), "world")


def check_world(mission: Mission, world: World, source: str = "mission") -> None:
    """The one start-point check of every command that has the world (``simulate``, ``evaluate``,
    ``replay``, ``run`` with a mission world): the world has the mission's area, the start is not
    inside an object, and at least one 1 m move out of the start is admissible in the true map
    (otherwise the vehicle could only hover, the admissible-move rule). Raises ``ConfigError`` (one line)."""
    if world.grid != mission.grid:
        raise ConfigError(
            f"{source}: area = {mission.area.model_dump()} does not match the world's area "
            f"{world.area.model_dump()}"
        )
    start = list(mission.start_m)
    if world.is_blocked(*mission.start_m):
        raise ConfigError(f"{source}: start_m = {start} is inside an object of the world {world.name!r}")
    if not admissible_mask(world.grid, world.occupancy(), *mission.start_m, hover=False).any():
        raise ConfigError(
            f"{source}: start_m = {start}: no admissible first move in the world {world.name!r} "
            f"(every move {', '.join(ACTION_NAMES[:4])} leaves the area or enters or crosses an object)"
        )
