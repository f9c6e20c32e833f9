"""The mission's target prior (the ``target`` section of a mission file, docs/model.md C.8).

``prior``:
- ``point``: a known location ``at_m`` (the paper; ``presence_prior`` defaults to 1, P1 = 1);
- ``region``: uniform over the cells whose centres lie in ``x_m`` x ``y_m`` (closed ranges);
- ``points``: candidate locations ``points_m`` with ``weights`` (normalised; default equal);
- ``uniform``: uniform over every cell of the area.
``presence_prior`` (P1) defaults to 0.5 for every prior except ``point``.

``target_m: [x, y]`` stays the paper's shorthand for ``{prior: point, at_m: [x, y]}``; with neither
``target_m`` nor ``target`` the mission has no target hypothesis (as before: P_D = P_FA everywhere).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from planner.math.grid import Grid
from planner.math.target_belief import TargetBelief

_STRICT = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class TargetPrior(BaseModel):
    """Where the target may be and how likely it is present (module docstring)."""

    model_config = _STRICT

    prior: Literal["point", "region", "points", "uniform"] = Field(
        "uniform", description="point | region | points | uniform"
    )
    at_m: tuple[float, float] | None = Field(None, description="point: the known location (grid)")
    x_m: tuple[float, float] | None = Field(None, description="region: x range [lo, hi] m")
    y_m: tuple[float, float] | None = Field(None, description="region: y range [lo, hi] m")
    points_m: tuple[tuple[float, float], ...] | None = Field(None, description="points: candidates (grid)")
    weights: tuple[float, ...] | None = Field(None, description="points: prior weights (> 0; default equal)")
    presence_prior: float | None = Field(
        None, ge=0.0, le=1.0, description="P(target present): default 1 for point, 0.5 otherwise"
    )

    @model_validator(mode="after")
    def _fields_of_the_prior(self) -> TargetPrior:
        needs = {"point": ("at_m",), "region": ("x_m", "y_m"), "points": ("points_m",), "uniform": ()}
        own = needs[self.prior] + (("weights",) if self.prior == "points" else ())
        for name in ("at_m", "x_m", "y_m", "points_m", "weights"):
            v = getattr(self, name)
            if name in needs[self.prior] and v is None:
                raise ValueError(f"prior = {self.prior!r} needs {name}")
            if name not in own and v is not None:
                raise ValueError(f"{name} = {_short(v)} does not belong to prior = {self.prior!r}")
        for name in ("x_m", "y_m"):
            r = getattr(self, name)
            if r is not None and not r[0] <= r[1]:
                raise ValueError(f"{name} = {list(r)}: lo must be <= hi")
        if self.points_m is not None and len(self.points_m) == 0:
            raise ValueError("points_m = []: at least one candidate point")
        if self.weights is not None:
            assert self.points_m is not None
            if len(self.weights) != len(self.points_m):
                raise ValueError(f"weights has {len(self.weights)} entries, points_m {len(self.points_m)}")
            bad = [w for w in self.weights if not w > 0]
            if bad:
                raise ValueError(f"weights = {_short(self.weights)}: every weight must be > 0 (got {bad[0]})")
        return self

    @property
    def presence(self) -> float:
        if self.presence_prior is not None:
            return float(self.presence_prior)
        return 1.0 if self.prior == "point" else 0.5

    def check_area(self, grid: Grid) -> None:
        """Raise ValueError naming the field when a location is outside the area (or a region has no cell)."""
        pts: list[tuple[str, tuple[float, float]]] = []
        if self.at_m is not None:
            pts.append(("at_m", self.at_m))
        for i, p in enumerate(self.points_m or ()):
            pts.append((f"points_m[{i}]", p))
        for name, p in pts:
            if not grid.contains(*p):
                raise ValueError(
                    f"{name} = {list(p)} is outside the area [{grid.x_min_m}, {grid.x_max_m}] x "
                    f"[{grid.y_min_m}, {grid.y_max_m}] m"
                )
        if self.prior == "region" and len(self.hypotheses(grid)[0]) == 0:
            raise ValueError(
                f"x_m = {list(self.x_m or ())}, y_m = {list(self.y_m or ())}: no cell centre inside"
            )

    def hypotheses(self, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
        """(points (K, 2) grid metres, prior weights (K,)) of the location hypotheses."""
        if self.prior == "point":
            assert self.at_m is not None
            return np.array([self.at_m], dtype=float), np.ones(1)
        if self.prior == "points":
            assert self.points_m is not None
            w = np.ones(len(self.points_m)) if self.weights is None else np.asarray(self.weights, dtype=float)
            return np.asarray(self.points_m, dtype=float), w / w.sum()
        ii, jj = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
        pts = np.stack(
            [grid.x_min_m + ii.ravel() * grid.cell_m, grid.y_min_m + jj.ravel() * grid.cell_m], axis=1
        )
        if self.prior == "region":
            assert self.x_m is not None and self.y_m is not None
            pts = pts[grid.cells_in(self.x_m, self.y_m).ravel()]
        return pts, np.full(len(pts), 1.0 / max(len(pts), 1))

    def belief(self, grid: Grid) -> TargetBelief:
        pts, w = self.hypotheses(grid)
        return TargetBelief(pts, w, self.presence)


def point_prior(target_m: tuple[float, float]) -> TargetPrior:
    """``target_m: [x, y]``: the paper's known target, present with probability 1."""
    return TargetPrior(prior="point", at_m=target_m)


def _short(v: object) -> str:
    s = repr(list(v) if isinstance(v, tuple) else v)
    return s if len(s) <= 60 else s[:57] + "..."
