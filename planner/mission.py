"""Mission files (YAML): area, start, altitude, T_M, radar, detector, target hypothesis, policy, flight.

``load_mission(path)`` validates with pydantic (unknown keys are errors) and raises
``planner.validation.ConfigError`` with one line per problem naming the field and the bad value.
Relative paths (``world``, ``policy.trajectory`` files) are resolved against the mission file's
directory; a bundled name (``world: paper-room``, ``trajectory: T1``, ``load_mission("default")``)
names a file of ``planner.catalog``. The planner never reads the world file: only ``sim`` does
(``sim.world.check_world`` checks the start against the world: not inside an object, at least one
admissible first move).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from planner.catalog import is_bundled_name, looks_like_name, resolve
from planner.math.detector import LinkBudget
from planner.math.grid import Grid
from planner.math.lattice import SETTLE_TOL_M, SETTLE_TOL_MAX_M, STEP_M
from planner.math.occupancy import CLAMP_DEFAULT
from planner.math.radar import RadarConfig
from planner.policy.config import PolicyConfig
from planner.policy.target_prior import TargetPrior, point_prior
from planner.protocol.vehicle_id import VEHICLE_ID_PATTERN
from planner.safety import DEFAULT_CEILING_M, HARD_CEILING_M
from planner.trajectory import load_trajectory
from planner.validation import ConfigError, load_mapping, validate_model

#: Flight-safety bounds of a mission (issue 9). Floats are finite everywhere (``allow_inf_nan=False``).
MAX_STEPS = 10_000  # T_M: ~10 h of 1 m hops; beyond it a mission is a configuration error
MAX_ORIGIN_M = 10_000.0  # |north|, |east| of the local NED origin: 10 km from the EKF origin
MAX_AREA_M = 10_000.0  # |coordinate| of the mapping area
MAX_CELLS = 1_000_000  # cells of the mapping lattice (1000 x 1000; memory of the belief and the policy)
SETPOINT_RATE_HZ = (10.0, 50.0)  # PX4 needs > 2 Hz offboard; 10-50 Hz is the usual companion range
MAX_STEP_TIMEOUT_S = 600.0  # a 1 m hop (or the takeoff) that takes 10 min is a failure
MAX_SCAN_TIMEOUT_S = 120.0
MAX_SCAN_RETRIES = 10

_STRICT = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class MissionArea(BaseModel):
    """The mapping lattice: cells of ``cell_m`` centred on ``x_min_m + i cell_m`` (docs/model.md E.6)."""

    model_config = _STRICT

    x_min_m: float = Field(0.0, ge=-MAX_AREA_M, le=MAX_AREA_M, description="south edge (grid x = NED north)")
    x_max_m: float = Field(10.0, ge=-MAX_AREA_M, le=MAX_AREA_M, description="north edge, > x_min_m")
    y_min_m: float = Field(0.0, ge=-MAX_AREA_M, le=MAX_AREA_M, description="west edge (grid y = NED east)")
    y_max_m: float = Field(10.0, ge=-MAX_AREA_M, le=MAX_AREA_M, description="east edge, > y_min_m")
    cell_m: float = Field(0.5, gt=0, le=1.0, description="cell size; 1 m / cell_m must be a whole number")

    @field_validator("cell_m")
    @classmethod
    def _divides_step(cls, v: float) -> float:
        ratio = STEP_M / v
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"the 1 m move must be a whole number of cells (1 m / cell_m = {ratio:g})")
        return v

    @field_validator("x_max_m", "y_max_m")
    @classmethod
    def _ordered(cls, v: float, info: ValidationInfo) -> float:
        lo = info.data.get("x_min_m" if info.field_name == "x_max_m" else "y_min_m")
        if lo is not None and not v > lo:
            raise ValueError(f"must be greater than the minimum {lo}")
        return v

    @model_validator(mode="after")
    def _bounded(self) -> MissionArea:
        n = (round((self.x_max_m - self.x_min_m) / self.cell_m) + 1) * (
            round((self.y_max_m - self.y_min_m) / self.cell_m) + 1
        )
        if n > MAX_CELLS:
            raise ValueError(
                f"x_min_m..x_max_m = {self.x_min_m:g}..{self.x_max_m:g}, y_min_m..y_max_m = "
                f"{self.y_min_m:g}..{self.y_max_m:g} with cell_m = {self.cell_m:g}: {n} cells, "
                f"more than {MAX_CELLS}"
            )
        return self

    def grid(self) -> Grid:
        try:
            return Grid(self.x_min_m, self.x_max_m, self.y_min_m, self.y_max_m, self.cell_m)
        except ValueError as exc:
            raise ConfigError(f"area: {exc}") from None


class BeliefConfig(BaseModel):
    """Occupancy estimator options (docs/model.md B.3/B.4)."""

    model_config = _STRICT

    clamp: float = Field(CLAMP_DEFAULT, gt=0, description="log-odds clamp L")
    paper_form: bool = Field(
        False, description="the paper's proportional form of eqs. (22)-(23) (reproduction only, B.3)"
    )
    explain_away: bool = Field(
        True,
        description="the other cells of a range bin in both hypotheses with their expected echo under "
        "the current belief (B.8); false: the paper's per-cell update (its missions pin it)",
    )

    @model_validator(mode="after")
    def _one_form(self) -> BeliefConfig:
        if self.paper_form and self.explain_away:
            if "explain_away" in self.model_fields_set:
                raise ValueError("explain_away is defined for the exact form: set paper_form: false")
            object.__setattr__(self, "explain_away", False)  # the paper's form is the paper's update
        return self


class DetectorConfig(BaseModel):
    """Target detector: P_FA* and the link budget the planner assumes (docs/model.md C)."""

    model_config = _STRICT

    pfa_target: float = Field(
        1e-3, gt=0.0, lt=1.0, description="P_FA*, the false-alarm rate the threshold is set for (C.2)"
    )
    link: LinkBudget = LinkBudget()


class FlightConfig(BaseModel):
    """Live flight parameters (used by the daemon only; the offline simulator ignores them)."""

    model_config = _STRICT

    origin_ned_m: tuple[float, float] = Field(
        (0.0, 0.0), description=f"local NED of the grid origin, |north|, |east| <= {MAX_ORIGIN_M:g} m"
    )
    ceiling_m: float = Field(
        DEFAULT_CEILING_M,
        gt=0,
        le=HARD_CEILING_M,
        description="highest altitude above the takeoff point the daemon may command (altitude_m <= it)",
    )
    settle_tolerance_m: float = Field(
        SETTLE_TOL_M,
        gt=0,
        le=SETTLE_TOL_MAX_M,
        description="a step is complete when the reported position is this close to the lattice point "
        "(PX4 at stock sensor noise hovers within 0.70 m, p95) ...",
    )
    min_hop_s: float = Field(
        1.5,
        ge=0,
        le=30.0,
        description="... and at least this long (vehicle clock) after the new setpoint was first sent: "
        "a 1 m hop on PX4 reaches 0.35 m of its target in about 1.6 s",
    )
    stop_action: Literal["hold", "land", "rtl"] = Field(
        "hold", description="what SIGINT/SIGTERM does to an airborne vehicle the daemon commands"
    )
    offboard_reengage: Literal["vehicle_failsafe", "never"] = Field(
        "vehicle_failsafe",
        description="after the vehicle leaves OFFBOARD: 'vehicle_failsafe' re-engages OFFBOARD only while "
        "the vehicle's own HEARTBEAT reports its failsafe in an offboard-loss fallback mode after a gap "
        "in the link or the setpoint stream (PX4's setpoint-loss failsafe); 'never' ends the mission at "
        "any mode change. A pilot's mode change always ends it (docs/interfaces.md section 2)",
    )
    step_timeout_s: float = Field(
        60.0,
        gt=0,
        le=MAX_STEP_TIMEOUT_S,
        description="a hop (or the take-off) not settled by then stops the mission",
    )
    scan_timeout_s: float = Field(
        5.0, gt=0, le=MAX_SCAN_TIMEOUT_S, description="wait for one radar scan reply"
    )
    scan_retries: int = Field(
        2, ge=0, le=MAX_SCAN_RETRIES, description="scan triggers re-sent before giving up"
    )
    end_action: Literal["hold", "land", "rtl"] = Field(
        "hold", description="what the vehicle does after the last step"
    )
    vehicle_id: str = Field(
        "uav1", pattern=VEHICLE_ID_PATTERN, description="the Zenoh key segment of this vehicle's radar"
    )
    setpoint_rate_hz: float = Field(
        20.0,
        ge=SETPOINT_RATE_HZ[0],
        le=SETPOINT_RATE_HZ[1],
        description="OFFBOARD position setpoint stream rate",
    )

    @field_validator("origin_ned_m")
    @classmethod
    def _finite(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not all(math.isfinite(c) for c in v):
            raise ValueError("must be finite")
        if not all(abs(c) <= MAX_ORIGIN_M for c in v):
            raise ValueError(f"must be within {MAX_ORIGIN_M:g} m of the local NED origin (|north|, |east|)")
        return v


def _area_of(info: ValidationInfo) -> Grid | None:
    area = info.data.get("area")
    if not isinstance(area, MissionArea):
        return None
    try:
        return area.grid()
    except ConfigError:
        return None


class Mission(BaseModel):
    """One mission: where, how long, with which sensors, and which policy (docs/model.md E.4)."""

    model_config = _STRICT

    name: str = Field(min_length=1, description="the mission's name in reports and figure titles")
    description: str = Field("", description="free text")
    area: MissionArea = MissionArea()
    start_m: tuple[float, float] = Field(
        (1.0, 4.5), description="p_0 in the grid, a cell centre inside the area"
    )
    altitude_m: float = Field(1.5, gt=0, description="above the takeoff point, <= flight.ceiling_m")
    steps: int = Field(13, ge=1, le=MAX_STEPS, description="T_M")
    radar: RadarConfig = RadarConfig()
    belief: BeliefConfig = BeliefConfig()
    detector: DetectorConfig = DetectorConfig()
    target_m: tuple[float, float] | None = Field(
        None, description="known target location (grid), the paper's P1 = 1; null: see target (C)"
    )
    target: TargetPrior | None = Field(
        None, description="target prior: point | region | points | uniform, presence_prior (C.8)"
    )
    policy: PolicyConfig = PolicyConfig()
    world: str | None = Field(
        None, description="world for simulation: a bundled name or a file relative to the mission file"
    )
    flight: FlightConfig = FlightConfig()

    @field_validator("start_m")
    @classmethod
    def _start_inside(cls, v: tuple[float, float], info: ValidationInfo) -> tuple[float, float]:
        g = _area_of(info)
        if g is None:
            return v
        if not g.contains(*v):
            raise ValueError(
                f"start is outside the area [{g.x_min_m}, {g.x_max_m}] x [{g.y_min_m}, {g.y_max_m}] m"
            )
        cx, cy = g.centre_m(*g.index(*v))
        if abs(cx - v[0]) > 1e-6 or abs(cy - v[1]) > 1e-6:
            raise ValueError(f"start is not a cell centre of the area (cell_m = {g.cell_m} m)")
        return v

    @field_validator("target_m")
    @classmethod
    def _target_inside(
        cls, v: tuple[float, float] | None, info: ValidationInfo
    ) -> tuple[float, float] | None:
        g = _area_of(info)
        if v is None or g is None:
            return v
        if not g.contains(*v):
            raise ValueError(
                f"target hypothesis is outside the area [{g.x_min_m}, {g.x_max_m}] x "
                f"[{g.y_min_m}, {g.y_max_m}] m"
            )
        return v

    @model_validator(mode="after")
    def _one_target_prior(self) -> Mission:
        if self.target_m is not None and self.target is not None:
            raise ValueError(
                f"target_m = {list(self.target_m)} and target (prior = {self.target.prior!r}) both given: "
                "use one (target_m is the shorthand for target: {prior: point, at_m: [x, y]})"
            )
        if self.target is not None:
            try:
                self.target.check_area(self.grid)
            except ValueError as exc:
                raise ValueError(f"target.{exc}") from None
        prior = self.target_prior
        if (
            self.policy.detection == "paper"
            and prior is not None
            and (prior.prior != "point" or prior.presence != 1.0)
        ):
            raise ValueError(
                "policy.detection = 'paper' plans for a known, present target (target_m); the mission's "
                f"target has prior = {prior.prior!r}, presence_prior = {prior.presence:g}: "
                "use detection: belief"
            )
        return self

    @property
    def target_prior(self) -> TargetPrior | None:
        """The target prior: ``target``, or ``target_m`` as a known point; None: no target hypothesis."""
        if self.target is not None:
            return self.target
        return None if self.target_m is None else point_prior(self.target_m)

    @model_validator(mode="after")
    def _below_ceiling(self) -> Mission:
        if self.altitude_m > self.flight.ceiling_m:
            raise ValueError(
                f"altitude_m = {self.altitude_m:g} m is above flight.ceiling_m = {self.flight.ceiling_m:g} m "
                f"(raise the ceiling, at most {HARD_CEILING_M:g} m, or fly lower)"
            )
        return self

    @property
    def grid(self) -> Grid:
        return self.area.grid()

    @property
    def world_path(self) -> Path | None:
        return None if self.world is None else Path(self.world)


def _resolve(base: Path, value: str, field: str = "path") -> str:
    """``value`` relative to ``base`` (``~`` expanded); unusable paths raise ``ConfigError``."""
    try:
        p = Path(value).expanduser()
        return str(p if p.is_absolute() else (base / p).resolve())
    except (RuntimeError, ValueError, OSError) as exc:
        raise ConfigError(f"{field} = {value[:80]!r}: not a usable path ({exc})") from None


def resolve_trajectory(value: str, base: Path) -> str:
    """A name (``T1``: no directory part, no suffix) stays as is, for the trajectory loader to find among
    the bundled ones (``planner.catalog``); anything else is a path relative to ``base``."""
    if looks_like_name(value):
        return value
    return _resolve(base, value, "policy.trajectory")


def _is_file(path: str) -> bool:
    try:
        return Path(path).is_file()
    except (ValueError, OSError):
        return False


def mission_from_data(data: object, source: str, base_dir: Path | str = ".") -> Mission:
    """Validate a mission mapping (as read from YAML) and resolve its relative paths against ``base_dir``."""
    m = validate_model(Mission, data, source)
    base = Path(base_dir)
    update: dict[str, object] = {}
    try:
        if m.world is not None:
            bundled = is_bundled_name("world", m.world)
            world = str(resolve("world", m.world)) if bundled else _resolve(base, m.world, "world")
            if not _is_file(world):
                raise ConfigError(f"world = {m.world[:80]!r}: no such file ({world[:200]})")
            update["world"] = world
        traj = None if m.policy.trajectory is None else resolve_trajectory(m.policy.trajectory, base)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    if traj is not None and m.policy.trajectory is not None:
        try:
            t = load_trajectory(traj)
        except (ConfigError, ValueError, OSError) as exc:
            raise ConfigError(f"{source}: policy.trajectory = {m.policy.trajectory!r}: {exc}") from None
        if tuple(t.start_m) != tuple(m.start_m) and m.policy.name == "fixed":
            raise ConfigError(
                f"{source}: policy.trajectory = {m.policy.trajectory!r}: starts at {list(t.start_m)}, "
                f"not at the mission start_m {list(m.start_m)}"
            )
        update["policy"] = m.policy.model_copy(update={"trajectory": traj})
    return m.model_copy(update=update) if update else m


def load_mission(path: Path | str) -> Mission:
    """Read, validate and resolve a mission file (a path or a bundled name, ``planner.catalog``);
    raises ``ConfigError`` naming the field and value."""
    p = resolve("mission", path)
    return mission_from_data(load_mapping(p, "mission"), str(p), p.parent)
