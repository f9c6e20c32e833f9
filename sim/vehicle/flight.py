"""Flight logic of the simulated vehicle: PX4-like modes, arming, takeoff/land/RTL, offboard rules,
landing detection, collisions and the point-mass physics step.

Pure logic (no sockets, no clocks): every method takes the simulation time ``now`` in seconds.
The I/O layer (:mod:`sim.vehicle.vehicle`) turns MAVLink into calls of this class and its state into
telemetry. Outgoing notices (STATUSTEXT) go through the ``notify`` callback.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import IntEnum

from planner.protocol import px4_modes
from planner.protocol.px4_modes import Px4Mode
from sim.vehicle import dynamics
from sim.vehicle.noise import PositionNoise, WanderSample
from sim.vehicle.params import (
    OBL_ALTITUDE,
    OBL_DISARM,
    OBL_HOLD,
    OBL_LAND,
    OBL_POSITION,
    OBL_RETURN,
    OBL_STABILIZED,
    OBL_TERMINATE,
    ParamStore,
)

log = logging.getLogger("radarnav.sim")

BlockedFn = Callable[[float, float], bool]
NotifyFn = Callable[[int, str], None]

SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6

LIFTOFF_M = 0.05
"""Height above ground at which the vehicle counts as in the air."""
GROUND_EPS_M = 0.01
"""A vertical target this close to the ground (or below) means "stay on / go to the ground"."""
TAKEOFF_ACCEPT_M = 0.1
"""Vertical distance to the takeoff altitude at which AUTO.TAKEOFF hands over to AUTO.LOITER."""
RTL_ACCEPT_M = 0.1
"""Distance at which an RTL phase (climb, return) is complete."""
TARGET_CHANGE_M = 0.001
"""A position target moving more than this starts a new settle cycle."""

HOLD_MODES = frozenset(
    {"AUTO.LOITER", "POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "ACRO", "AUTO.READY", "AUTO.FOLLOW_TARGET"}
)

MANUAL_MODES = frozenset({"POSCTL", "ALTCTL", "STABILIZED", "MANUAL", "ACRO"})
"""Stick-controlled modes: without an RC (no stick input) PX4 v1.16 sinks in them (see ``_guidance``)."""

OBL_ACTION_MODE = {
    OBL_POSITION: "POSCTL",
    OBL_ALTITUDE: "ALTCTL",
    OBL_STABILIZED: "STABILIZED",
    OBL_RETURN: "AUTO.RTL",
    OBL_LAND: "AUTO.LAND",
    OBL_HOLD: "AUTO.LOITER",
}


class LandedState(IntEnum):
    """MAV_LANDED_STATE values."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MavResult(IntEnum):
    """MAV_RESULT values."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


class RtlPhase(IntEnum):
    """Phases of AUTO.RTL."""

    CLIMB = 0
    RETURN = 1
    LAND = 2


@dataclass
class OffboardSetpoint:
    """Latest SET_POSITION_TARGET_* content in local NED; NaN = not used."""

    north: float = math.nan
    east: float = math.nan
    down: float = math.nan
    vn: float = math.nan
    ve: float = math.nan
    vd: float = math.nan
    yaw: float = math.nan
    yaw_rate: float = math.nan


@dataclass(frozen=True)
class SettledPose:
    """The pose at which the vehicle came to rest on its position target.

    ``north_m``/``east_m``/``down_m`` are the nominal (undisturbed) state, which is what settles;
    with position noise the true and the reported position wander around it (``true_ned_m``,
    ``estimate_ned_m``: their values at that moment; all three equal without noise).
    """

    seq: int
    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float
    sim_time_s: float
    true_ned_m: tuple[float, float, float] | None = None
    estimate_ned_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Collision:
    """A blocked move: where the vehicle stopped and where it tried to go."""

    count: int
    stopped_ned_m: tuple[float, float, float]
    blocked_ne_m: tuple[float, float]
    sim_time_s: float


@dataclass
class Guidance:
    """What the controller tracks this step (position or velocity per axis group, and yaw)."""

    h_pos: tuple[float, float] | None = None
    h_vel: tuple[float, float] | None = None
    v_pos: float | None = None
    v_vel: float | None = None
    max_up: float = 1.0
    yaw: float | None = None
    yaw_rate: float | None = None
    direct: bool = False
    """Offboard position setpoint: PX4's position controller acts on it directly (no smoothing)."""


@dataclass(frozen=True)
class OffboardFailsafe:
    """An active offboard-loss failsafe: COM_OBL_RC_ACT at the time, the mode it switched to, when."""

    action: int
    mode: str
    since_s: float


@dataclass
class _Offboard:
    setpoint: OffboardSetpoint | None = None
    times: deque[float] = field(default_factory=lambda: deque(maxlen=64))
    last_time: float = -math.inf


class _DelayLine:
    """Values pushed once per physics step, read back ``latency`` seconds later."""

    def __init__(self) -> None:
        self._items: deque[tuple[float, tuple[float, ...]]] = deque()

    def clear(self) -> None:
        self._items.clear()

    def push(self, t: float, value: tuple[float, ...]) -> None:
        self._items.append((t, value))

    def at(self, t: float) -> tuple[float, ...] | None:
        """The newest value pushed at or before ``t`` (the oldest one if all are newer)."""
        items = self._items
        while len(items) >= 2 and items[1][0] <= t + 1e-9:
            items.popleft()
        return items[0][1] if items else None


class Flight:
    """State machine and physics of one simulated multicopter."""

    def __init__(
        self,
        params: ParamStore,
        home_ned_m: tuple[float, float, float],
        home_yaw_rad: float,
        boot_mode: str,
        notify: NotifyFn,
        is_blocked: BlockedFn | None = None,
        settle_tolerance_m: float = 0.02,
        settle_speed_m_s: float = 0.02,
        settle_yaw_tolerance_rad: float = math.radians(2.0),
        link_time_scale: float = 1.0,
        noise: PositionNoise | None = None,
    ) -> None:
        self.params = params
        # Offboard link health (COM_OF_LOSS_T) is judged on the companion's wall clock: with speedup
        # X, one wall second is X sim seconds. A companion streaming at real-time rates is then
        # judged as PX4 would judge it, whatever the speedup.
        self.link_time_scale = link_time_scale
        self.noise = noise if noise is not None and noise.enabled else None
        self.notify = notify
        self.is_blocked = is_blocked
        self.settle_tolerance_m = settle_tolerance_m
        self.settle_speed_m_s = settle_speed_m_s
        self.settle_yaw_tolerance_rad = settle_yaw_tolerance_rad
        self.ground_down_m = home_ned_m[2]
        self.boot_mode = px4_modes.mode_by_name(boot_mode)
        self.refuse_arm = False
        self.refuse_offboard = False
        self.rc_connected = False
        """No RC by default (as in SITL); a pilot takeover (:meth:`set_mode_external`) connects one."""
        self.collisions = 0
        self.settle_seq = 0
        self.settled_listeners: list[Callable[[SettledPose], None]] = []
        self.collision_listeners: list[Callable[[Collision], None]] = []
        self.state_listeners: list[Callable[[], None]] = []
        self.home_ned_m = home_ned_m
        self.home_yaw_rad = home_yaw_rad
        self._reset(home_ned_m, home_yaw_rad)

    # ------------------------------------------------------------------ state

    def _reset(self, pos: tuple[float, float, float], yaw: float) -> None:
        """Power-on state: landed and disarmed at ``pos``, boot mode."""
        # ``nom_pos``/``nom_vel``: the undisturbed (nominal) state that every decision of the state
        # machine uses; ``pos``/``vel``: the true state, the nominal one plus the noise model's wander
        # (identical without noise). What the vehicle reports is ``estimate_pos``/``estimate_vel``.
        self.nom_pos: tuple[float, float, float] = (pos[0], pos[1], self.ground_down_m)
        self.nom_vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.pos: tuple[float, float, float] = self.nom_pos
        self.vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.accel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.yaw = dynamics.wrap_pi(yaw)
        self.yaw_rate = 0.0
        self.armed = False
        self.in_air = False
        self.has_flown = False
        self.landed_timer_s = 0.0
        self.mode: Px4Mode = self.boot_mode
        self.offboard = _Offboard()
        self.failsafe: OffboardFailsafe | None = None
        self.settled = False
        self._hold = self.pos
        self._hold_yaw = self.yaw
        self._takeoff_down = self.pos[2]
        self._rtl_phase = RtlPhase.LAND
        self._rtl_down = self.pos[2]
        self._collision_latch: tuple[object, ...] | None = None
        self._now = 0.0
        self._last_target: tuple[float, float, float] | None = None
        self._delay = _DelayLine()
        if self.noise is not None:
            self.noise.wander.reset()

    @property
    def now_s(self) -> float:
        """Sim time of the last physics step."""
        return self._now

    @property
    def mode_name(self) -> str:
        """PX4 name of the current mode."""
        return self.mode.name

    @property
    def altitude_m(self) -> float:
        """Height of the nominal (undisturbed) state above the ground (home) level."""
        return self.ground_down_m - self.nom_pos[2]

    @property
    def estimate_pos(self) -> tuple[float, float, float]:
        """The position the vehicle reports (its estimate): the truth plus the estimation error."""
        if self.noise is None:
            return self.pos
        e = self.noise.estimate.position_m
        return (self.pos[0] + e[0], self.pos[1] + e[1], self.pos[2] + e[2])

    @property
    def estimate_vel(self) -> tuple[float, float, float]:
        """The velocity the vehicle reports: the true velocity plus the estimation error."""
        if self.noise is None:
            return self.vel
        e = self.noise.estimate.velocity_m_s
        return (self.vel[0] + e[0], self.vel[1] + e[1], self.vel[2] + e[2])

    @property
    def landed_state(self) -> LandedState:
        """MAV_LANDED_STATE as PX4's land detector would report it."""
        if not self.in_air:
            return LandedState.ON_GROUND
        if self.mode.name == "AUTO.TAKEOFF":
            return LandedState.TAKEOFF
        if self._landing():
            return LandedState.LANDING
        return LandedState.IN_AIR

    def _landing(self) -> bool:
        name = self.mode.name
        return name == "AUTO.LAND" or (name == "AUTO.RTL" and self._rtl_phase == RtlPhase.LAND)

    def _changed(self) -> None:
        for listener in list(self.state_listeners):
            listener()

    # ------------------------------------------------------------------ modes

    def _enter(self, mode: Px4Mode | str, reason: str, failsafe: bool = False) -> None:
        """Switch to ``mode`` (no checks) and set up its targets. Any switch but the failsafe's own is
        a change of the user's mode, which ends an active failsafe (PX4: user takeover)."""
        new = mode if isinstance(mode, Px4Mode) else px4_modes.mode_by_name(mode)
        if not failsafe:
            self._drop_failsafe(reason)
        if new.name == self.mode.name:
            return
        log.info("mode %s -> %s (%s)", self.mode.name, new.name, reason)
        self.mode = new
        self._collision_latch = None
        self._delay.clear()
        stop = self._stopping_point()
        if new.name in HOLD_MODES or new.name in ("AUTO.LAND", "AUTO.MISSION"):
            self._hold = stop
            self._hold_yaw = self.yaw
        elif new.name == "AUTO.RTL":
            self._start_rtl(stop)
        self._changed()

    def _stopping_point(self) -> tuple[float, float, float]:
        pos, vel = self.nom_pos, self.nom_vel
        if not self.in_air:
            return pos
        n, e = dynamics.stopping_point(pos[:2], vel[:2], self.params.value("MPC_ACC_HOR"))
        (d,) = dynamics.stopping_point(pos[2:], vel[2:], self.params.value("MPC_ACC_UP_MAX"))
        return n, e, min(d, self.ground_down_m)

    def _start_rtl(self, stop: tuple[float, float, float]) -> None:
        self._hold = stop
        self._hold_yaw = self.yaw
        if not self.in_air:
            self._rtl_phase = RtlPhase.LAND
            return
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_down = min(stop[2], self.ground_down_m - self.params.value("RTL_RETURN_ALT"))

    def offboard_signal_ok(self, now: float) -> bool:
        """PX4's rule (``offboardCheck.cpp``): the newest setpoint is younger than COM_OF_LOSS_T.

        There is no rate requirement: one single setpoint makes OFFBOARD available for COM_OF_LOSS_T
        (observed on a PX4 v1.16 SIH SITL: MAVSDK's ``set_position_ned`` then ``start()`` at once is
        accepted, a 1.5 Hz stream keeps OFFBOARD). Judged on the companion's wall clock.
        """
        if self.offboard.setpoint is None:
            return False
        return now - self.offboard.last_time < self.params.value("COM_OF_LOSS_T") * self.link_time_scale

    def set_mode(self, mode: Px4Mode, now: float) -> MavResult:
        """Handle a mode-change request (DO_SET_MODE); returns the MAV_RESULT."""
        if mode.name == self.mode.name:
            self._drop_failsafe("commanded")  # the user now wants the failsafe's mode: it stays
            return MavResult.ACCEPTED
        if mode.name == "OFFBOARD":
            return self._request_offboard(now)
        if mode.name == "AUTO.TAKEOFF":
            return self.takeoff(None)
        if mode.name == "AUTO.MISSION":
            self.notify(SEVERITY_CRITICAL, "Mode switch rejected: no valid mission")
            return MavResult.DENIED
        self._enter(mode, "commanded")
        return MavResult.ACCEPTED

    def _request_offboard(self, now: float) -> MavResult:
        """PX4 (``UserModeIntention::change``) always allows a mode change while disarmed; armed,
        OFFBOARD needs a fresh setpoint. Disarmed in OFFBOARD without one, arming is refused."""
        if self.refuse_offboard:
            self.notify(SEVERITY_CRITICAL, "Switching to Offboard is refused")
            return MavResult.TEMPORARILY_REJECTED
        if self.armed and not self.offboard_signal_ok(now):
            self.notify(SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return MavResult.TEMPORARILY_REJECTED
        self._enter("OFFBOARD", "commanded")
        return MavResult.ACCEPTED

    def set_mode_external(self, name: str) -> None:
        """Mode change by a pilot on RC (no checks, no ACK); from then on an RC is connected, so the
        stick-controlled modes hold position."""
        mode = px4_modes.mode_by_name(name)
        self.rc_connected = True
        if mode.name == "AUTO.TAKEOFF":
            self.takeoff(None)
        else:
            self._enter(mode, "external")

    # ------------------------------------------------------------------ commands

    def arm(self, force: bool = False) -> MavResult:
        """Arm (MAV_CMD_COMPONENT_ARM_DISARM p1=1)."""
        if self.armed:
            return MavResult.ACCEPTED
        if self.refuse_arm and not force:
            self.notify(SEVERITY_CRITICAL, "Arming denied: pre-flight checks failed")
            return MavResult.TEMPORARILY_REJECTED
        if not force and not self.can_arm(self._now):
            self.notify(SEVERITY_CRITICAL, "Arming denied: offboard control signal lost")
            return MavResult.TEMPORARILY_REJECTED
        self.armed = True
        self.has_flown = self.in_air
        self.landed_timer_s = 0.0
        if not self.in_air:
            self.home_ned_m = self.nom_pos
            self.home_yaw_rad = self.yaw
        log.info("armed (mode %s)", self.mode.name)
        self.notify(SEVERITY_INFO, "Armed by external command")
        self._changed()
        return MavResult.ACCEPTED

    def can_arm(self, now: float) -> bool:
        """PX4's arming check of the current mode (SYS_STATUS PREARM_CHECK): no fault switch, and in
        OFFBOARD a fresh setpoint."""
        if self.refuse_arm:
            return False
        return self.mode.name != "OFFBOARD" or self.offboard_signal_ok(now)

    def disarm(self, force: bool = False, reason: str = "external command") -> MavResult:
        """Disarm; refused in the air unless forced (PX4 magic 21196)."""
        if not self.armed:
            return MavResult.ACCEPTED
        if self.in_air and not force:
            self.notify(SEVERITY_CRITICAL, "Disarming denied: not landed")
            return MavResult.TEMPORARILY_REJECTED
        self.armed = False
        log.info("disarmed (%s)", reason)
        self.notify(SEVERITY_INFO, f"Disarmed by {reason}"[:50])
        if self.in_air:
            self._fall_to_ground()
        if self.failsafe is not None:
            # PX4 (failsafe ``framework.cpp``): disarmed, no action is selected, the user's mode
            # (OFFBOARD) is shown again
            self._enter("OFFBOARD", "disarmed: failsafe cleared")
        self._changed()
        return MavResult.ACCEPTED

    def _fall_to_ground(self) -> None:
        log.warning("vehicle fell to the ground at N=%.2f E=%.2f", self.pos[0], self.pos[1])
        self.pos = (self.pos[0], self.pos[1], self.ground_down_m)
        self.nom_pos, self.nom_vel = self.pos, (0.0, 0.0, 0.0)
        self.vel = (0.0, 0.0, 0.0)
        self.in_air = False
        if self.noise is not None:
            self.noise.wander.reset()

    def takeoff(self, altitude_m: float | None) -> MavResult:
        """AUTO.TAKEOFF to ``altitude_m`` above the ground (home) level, as PX4's navigator does it.

        ``None`` (NaN param7): the current altitude + MIS_TAKEOFF_ALT. A target below the current
        altitude (below the ground, e.g. a relative height sent as param7, which PX4 reads as AMSL) is
        accepted and replaced by the current altitude, with "Already higher than takeoff altitude"
        (``takeoff.cpp``): on the ground the vehicle then stays there in AUTO.TAKEOFF, armed, until
        COM_DISARM_PRFLT disarms it (observed on a PX4 v1.16 SIH SITL).
        """
        current_m = self.altitude_m
        if altitude_m is None or not math.isfinite(altitude_m):
            altitude_m = current_m + self.params.value("MIS_TAKEOFF_ALT")
            self.notify(SEVERITY_INFO, f"Using default takeoff altitude: {altitude_m - current_m:.1f} m")
        self._drop_failsafe("takeoff")
        if altitude_m < current_m:
            log.info("takeoff to %.2f m below the current %.2f m: not descending", altitude_m, current_m)
            self.notify(SEVERITY_CRITICAL, "Already higher than takeoff altitude")
            altitude_m = current_m
        stop = self._stopping_point()
        self._hold = (stop[0], stop[1], self.ground_down_m - altitude_m)
        self._hold_yaw = self.yaw
        self._takeoff_down = self._hold[2]
        if self.mode.name != "AUTO.TAKEOFF":
            log.info("mode %s -> AUTO.TAKEOFF (takeoff to %.2f m)", self.mode.name, altitude_m)
            self.mode = px4_modes.mode_by_name("AUTO.TAKEOFF")
            self._collision_latch = None
            self._changed()
        return MavResult.ACCEPTED

    def land(self) -> MavResult:
        """AUTO.LAND at the current position."""
        self._enter("AUTO.LAND", "land command")
        return MavResult.ACCEPTED

    def return_to_launch(self) -> MavResult:
        """AUTO.RTL: climb to RTL_RETURN_ALT, fly home, land."""
        self._enter("AUTO.RTL", "RTL command")
        return MavResult.ACCEPTED

    def reposition(self, north: float, east: float, down: float | None, yaw: float | None) -> MavResult:
        """Fly to a local NED point and hold there (DO_REPOSITION); only in the air."""
        if not (self.armed and self.in_air):
            return MavResult.TEMPORARILY_REJECTED
        self._enter("AUTO.LOITER", "reposition")
        target_down = self.nom_pos[2] if down is None else min(down, self.ground_down_m)
        self._hold = (north, east, target_down)
        if yaw is not None:
            self._hold_yaw = dynamics.wrap_pi(yaw)
        return MavResult.ACCEPTED

    def on_setpoint(self, setpoint: OffboardSetpoint, now: float) -> None:
        """A SET_POSITION_TARGET_* arrived (proof of life for OFFBOARD)."""
        self.offboard.setpoint = setpoint
        self.offboard.times.append(now)
        self.offboard.last_time = max(self.offboard.last_time, now)

    def reboot(self) -> None:
        """Reboot: disarmed, landed below the current position, boot mode, setpoints forgotten."""
        log.info("reboot (was %s, %s)", self.mode.name, "armed" if self.armed else "disarmed")
        pos, yaw = self.nom_pos, self.yaw
        self._reset(pos, yaw)
        self._changed()

    # ------------------------------------------------------------------ physics step

    def step(self, dt: float, now: float) -> None:
        """Advance the vehicle by ``dt`` seconds of sim time ending at ``now``."""
        self._now = now
        if self.noise is not None:
            self.noise.step(dt)
            if not self.in_air:
                self.noise.wander.reset()
        self._check_offboard_loss(now)
        if not self.armed:
            self.vel = self.nom_vel = (0.0, 0.0, 0.0)
            self.accel = (0.0, 0.0, 0.0)
            self.yaw_rate = 0.0
            self._update_settled(None, None, now)
            return
        guidance = self._guidance()
        if guidance.direct:
            h = guidance.h_pos or (math.nan, math.nan)
            self._delay.push(now, (h[0], h[1], math.nan if guidance.v_pos is None else guidance.v_pos))
        if not self.in_air and not self._wants_liftoff(guidance):
            self.vel, self.accel, self.yaw_rate = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
            self.nom_vel = self.vel
        else:
            self._integrate(guidance, dt)
            self._detect_ground(guidance)
        self._update_mode_progress()
        self._auto_disarm(dt)
        target = self._position_target(guidance)
        self._update_settled(target, guidance.yaw, now)

    def _check_offboard_loss(self, now: float) -> None:
        """PX4's offboard-loss failsafe (``failsafe.cpp`` ``checkModeFallback``, ``framework.cpp``).

        The action is a *mode fallback* whose clear condition is PX4's default, WhenConditionClears:
        while armed, a fresh setpoint (the signal is back) ends it and the vehicle returns to OFFBOARD
        by itself, for every COM_OBL_RC_ACT that keeps it armed (Position, Altitude, Stabilized, RTL,
        Land, Hold) — unless the user changed the mode meanwhile (``_enter``). Disarm (7) keeps
        OFFBOARD as the mode and disarms; Terminate (6) never clears.
        """
        if not self.armed:
            return  # PX4 runs no failsafe action while disarmed
        fs = self.failsafe
        if fs is not None:
            if self.offboard_signal_ok(now):
                self._drop_failsafe("offboard signal regained")
                self._enter("OFFBOARD", "offboard signal regained: failsafe cleared")
            return
        if self.mode.name != "OFFBOARD":
            return
        if now - self.offboard.last_time <= self.params.value("COM_OF_LOSS_T") * self.link_time_scale:
            return
        action = self.params.int_value("COM_OBL_RC_ACT")
        if action == OBL_DISARM:
            log.warning("offboard lost: failsafe action Disarm")
            self.notify(SEVERITY_CRITICAL, "Failsafe: offboard lost, disarming")
            self.disarm(force=True, reason="offboard loss failsafe")
            return
        if action == OBL_TERMINATE:
            self.notify(SEVERITY_CRITICAL, "Failsafe: offboard lost, disarming")
            self._enter("AUTO.LOITER", "offboard loss")
            self.disarm(force=True, reason="offboard loss failsafe")
            return
        target = OBL_ACTION_MODE.get(action, "POSCTL")
        self.failsafe = OffboardFailsafe(action, target, now)
        log.warning("offboard lost: failsafe %s (COM_OBL_RC_ACT %d)", target, action)
        self.notify(SEVERITY_CRITICAL, f"Failsafe: offboard lost, activating {target}")
        self._enter(target, "offboard loss failsafe", failsafe=True)

    def _drop_failsafe(self, reason: str) -> None:
        if self.failsafe is not None:
            log.info("failsafe %s ended (%s)", self.failsafe.mode, reason)
            self.failsafe = None

    def _guidance(self) -> Guidance:
        p = self.params
        g = Guidance(max_up=p.value("MPC_Z_VEL_MAX_UP"), yaw=self._hold_yaw)
        name = self.mode.name
        if name == "OFFBOARD":
            self._offboard_guidance(g)
        elif name == "AUTO.TAKEOFF":
            g.h_pos, g.v_pos = self._hold[:2], self._takeoff_down
            g.max_up = min(p.value("MPC_TKO_SPEED"), p.value("MPC_Z_VEL_MAX_UP"))
        elif name == "AUTO.LAND":
            g.h_pos, g.v_vel = self._hold[:2], p.value("MPC_LAND_SPEED")
        elif name == "AUTO.RTL":
            self._rtl_guidance(g)
        elif name in MANUAL_MODES and not self.rc_connected:
            # No stick input (no RC, as in SITL): PX4 v1.16 keeps the mode (HEARTBEAT POSCTL) and sinks
            # to the ground, holding its horizontal position; descent at MPC_LAND_SPEED (observed on a
            # PX4 v1.16 SIH SITL; the speed is this model's choice, PX4's source does not settle it)
            g.h_pos, g.v_vel = self._hold[:2], p.value("MPC_LAND_SPEED")
        else:
            g.h_pos, g.v_pos = self._hold[:2], self._hold[2]
        return g

    def _offboard_guidance(self, g: Guidance) -> None:
        sp = self.offboard.setpoint or OffboardSetpoint()
        g.direct = True
        if math.isfinite(sp.north) and math.isfinite(sp.east):
            g.h_pos = (sp.north, sp.east)
        elif math.isfinite(sp.vn) and math.isfinite(sp.ve):
            g.h_vel = (sp.vn, sp.ve)
        else:
            g.h_vel = (0.0, 0.0)
        if math.isfinite(sp.down):
            g.v_pos = min(sp.down, self.ground_down_m)
        elif math.isfinite(sp.vd):
            g.v_vel = sp.vd
        else:
            g.v_vel = 0.0
        if math.isfinite(sp.yaw):
            g.yaw = dynamics.wrap_pi(sp.yaw)
        elif math.isfinite(sp.yaw_rate):
            g.yaw, g.yaw_rate = None, sp.yaw_rate
        else:
            g.yaw = self.yaw

    def _rtl_guidance(self, g: Guidance) -> None:
        home = self.home_ned_m
        if self._rtl_phase == RtlPhase.CLIMB:
            g.h_pos, g.v_pos = self._hold[:2], self._rtl_down
        elif self._rtl_phase == RtlPhase.RETURN:
            g.h_pos, g.v_pos = (home[0], home[1]), self._rtl_down
        else:
            g.h_pos, g.v_vel = (home[0], home[1]), self.params.value("MPC_LAND_SPEED")
            if not self.in_air:
                g.h_pos = self.nom_pos[:2]

    def _wants_liftoff(self, g: Guidance) -> bool:
        if g.v_pos is not None:
            return g.v_pos < self.ground_down_m - GROUND_EPS_M
        return g.v_vel is not None and g.v_vel < 0.0

    def _integrate(self, g: Guidance, dt: float) -> None:
        """One physics step of the nominal state, then of the true one (nominal + wander)."""
        old_vel = self.vel
        ctl = self._delayed(g)
        n_e, v_ne, d, vd = self._advance(ctl, dt, self.nom_pos, self.nom_vel, None)
        n_e, v_ne, collided = self._collide(ctl, n_e, v_ne, d)
        self.nom_pos = (n_e[0], n_e[1], d)
        self.nom_vel = (v_ne[0], v_ne[1], vd)
        if self.noise is None or not self.in_air:
            self.pos, self.vel = self.nom_pos, self.nom_vel
        else:
            self._integrate_truth(ctl, dt, collided)
        v = self.vel
        self.accel = ((v[0] - old_vel[0]) / dt, (v[1] - old_vel[1]) / dt, (v[2] - old_vel[2]) / dt)
        self._turn(g, dt)

    def _integrate_truth(self, ctl: Guidance, dt: float, collided: bool) -> None:
        """The true state follows the wander-disturbed target; the wander never causes a collision:
        where the disturbed step would enter a blocked point the wander is dropped (reset) and the
        undisturbed step is taken; if that is blocked too (the wander left the vehicle beside a corner
        that the straight way back clips) the true state rejoins the nominal one, which the commanded,
        guarded lattice moves keep free. Not counted: collisions stay command-driven, decided on the
        nominal state. (Stopping there instead left the vehicle stuck beside the corner for good.)"""
        assert self.noise is not None
        old = self.pos
        n_e, v_ne, d, vd = self._advance(ctl, dt, self.pos, self.vel, self.noise.wander.sample())
        blocked = self.is_blocked
        if collided:
            n_e, v_ne = old[:2], (0.0, 0.0)
        elif blocked is not None and blocked(n_e[0], n_e[1]) and not blocked(old[0], old[1]):
            self.noise.wander.reset()
            n_e, v_ne, d, vd = self._advance(ctl, dt, self.pos, self.vel, None)
            if blocked(n_e[0], n_e[1]):
                self.pos, self.vel = self.nom_pos, self.nom_vel
                return
        self.pos = (n_e[0], n_e[1], d)
        self.vel = (v_ne[0], v_ne[1], vd)

    def _delayed(self, g: Guidance) -> Guidance:
        """The guidance the controller acts on: an offboard position setpoint takes effect
        ``dynamics.RESPONSE_LATENCY_S`` after its arrival (PX4's control chain, lumped)."""
        if not g.direct:
            return g
        value = self._delay.at(self._now - dynamics.RESPONSE_LATENCY_S)
        if value is None:
            return g
        h_pos, v_pos = g.h_pos, g.v_pos
        if h_pos is not None and math.isfinite(value[0]):
            h_pos = (value[0], value[1])
        if v_pos is not None and math.isfinite(value[2]):
            v_pos = value[2]
        return replace(g, h_pos=h_pos, v_pos=v_pos)

    def _advance(
        self,
        g: Guidance,
        dt: float,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        wander: WanderSample | None,
    ) -> tuple[tuple[float, ...], tuple[float, ...], float, float]:
        n_e, v_ne = self._horizontal(g, dt, pos, vel, wander)
        d, vd = self._vertical(g, dt, pos, vel, wander)
        return n_e, v_ne, d, vd

    def _horizontal(
        self,
        g: Guidance,
        dt: float,
        pos3: tuple[float, float, float],
        vel3: tuple[float, float, float],
        wander: WanderSample | None,
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        p = self.params
        vmax, amax = p.value("MPC_XY_VEL_MAX"), p.value("MPC_ACC_HOR")
        pos, vel = pos3[:2], vel3[:2]
        off, rate = (0.0, 0.0), (0.0, 0.0)
        if wander is not None:
            off, rate = wander.offset_m[:2], wander.rate_m_s[:2]
        if g.h_pos is not None:
            target = (g.h_pos[0] + off[0], g.h_pos[1] + off[1])
            if g.direct:
                return dynamics.position_control(pos, vel, target, rate, p.value("MPC_XY_P"), vmax, amax, dt)
            return dynamics.approach(pos, vel, target, vmax, amax, dt)
        h_vel = g.h_vel or (0.0, 0.0)
        target_vel = dynamics.limit_norm((h_vel[0] + rate[0], h_vel[1] + rate[1]), vmax)
        return dynamics.track_velocity(pos, vel, target_vel, amax, dt)

    def _vertical(
        self,
        g: Guidance,
        dt: float,
        pos3: tuple[float, float, float],
        vel3: tuple[float, float, float],
        wander: WanderSample | None,
    ) -> tuple[float, float]:
        p = self.params
        max_dn = p.value("MPC_Z_VEL_MAX_DN")
        down, vd = pos3[2], vel3[2]
        off, rate = (wander.offset_m[2], wander.rate_m_s[2]) if wander is not None else (0.0, 0.0)
        if g.v_pos is not None:
            target_down = g.v_pos + off
            up = target_down < down
            amax = p.value("MPC_ACC_UP_MAX") if up else p.value("MPC_ACC_DOWN_MAX")
            if g.direct:
                limit = g.max_up if up else max_dn
                (down,), (vd,) = dynamics.position_control(
                    (down,), (vd,), (target_down,), (rate,), p.value("MPC_Z_P"), limit, amax, dt
                )
            else:
                down, vd = dynamics.approach_vertical(down, vd, target_down, g.max_up, max_dn, amax, dt)
        else:
            target = max(-g.max_up, min(max_dn, (g.v_vel or 0.0) + rate))
            (down,), (vd,) = dynamics.track_velocity(
                (down,), (vd,), (target,), p.value("MPC_ACC_DOWN_MAX"), dt
            )
        if down >= self.ground_down_m:
            down, vd = self.ground_down_m, 0.0
        return down, vd

    def _turn(self, g: Guidance, dt: float) -> None:
        rate = math.radians(self.params.value("MPC_YAWRAUTO_MAX"))
        if g.yaw is not None:
            self.yaw, self.yaw_rate = dynamics.approach_yaw(self.yaw, g.yaw, rate, dt)
        elif g.yaw_rate is not None:
            self.yaw_rate = max(-rate, min(rate, g.yaw_rate))
            self.yaw = dynamics.wrap_pi(self.yaw + self.yaw_rate * dt)

    def _command_key(self, g: Guidance) -> tuple[object, ...]:
        if g.h_pos is not None:
            return (self.mode.name, "pos", round(g.h_pos[0], 4), round(g.h_pos[1], 4))
        vel = g.h_vel or (0.0, 0.0)
        return (self.mode.name, "vel", round(vel[0], 4), round(vel[1], 4))

    def _collide(
        self, g: Guidance, n_e: tuple[float, ...], v_ne: tuple[float, ...], down: float
    ) -> tuple[tuple[float, ...], tuple[float, ...], bool]:
        """Apply the world to the nominal step: a move into a blocked point stops the vehicle at its
        last free position. Returns (position, velocity, stopped by a collision)."""
        old = self.nom_pos[:2]
        key = self._command_key(g)
        if self._collision_latch is not None:
            if self._collision_latch == key:
                return old, (0.0, 0.0), True
            self._collision_latch = None
        if self.is_blocked is None or tuple(n_e) == old:
            return n_e, v_ne, False
        if not self.is_blocked(n_e[0], n_e[1]) or self.is_blocked(old[0], old[1]):
            return n_e, v_ne, False
        self._collision_latch = key
        self.collisions += 1
        self._report_collision((old[0], old[1], down), (n_e[0], n_e[1]))
        return old, (0.0, 0.0), True

    def _report_collision(self, stopped: tuple[float, float, float], blocked: tuple[float, float]) -> None:
        log.warning(
            "collision #%d: stopped at N=%.2f E=%.2f, blocked at N=%.2f E=%.2f",
            self.collisions,
            stopped[0],
            stopped[1],
            blocked[0],
            blocked[1],
        )
        self.notify(SEVERITY_WARNING, f"collision at N{blocked[0]:.2f} E{blocked[1]:.2f}: stopped")
        event = Collision(self.collisions, stopped, blocked, self._now)
        for listener in list(self.collision_listeners):
            listener(event)

    def _detect_ground(self, g: Guidance) -> None:
        at_ground = self.nom_pos[2] >= self.ground_down_m - 1e-4
        if not self.in_air:
            if self.altitude_m > LIFTOFF_M:
                self.in_air = True
                self.has_flown = True
                log.info("in air (mode %s)", self.mode.name)
                self._changed()
            return
        if at_ground and not self._wants_liftoff(g):
            self.nom_pos = (self.nom_pos[0], self.nom_pos[1], self.ground_down_m)
            self.nom_vel = (0.0, 0.0, 0.0)
            self.pos, self.vel = self.nom_pos, self.nom_vel  # the wander ends on the ground
            self.in_air = False
            self.landed_timer_s = 0.0
            log.info("landed at N=%.2f E=%.2f (mode %s)", self.nom_pos[0], self.nom_pos[1], self.mode.name)
            self.notify(SEVERITY_INFO, "Landing detected")
            self._changed()

    def _update_mode_progress(self) -> None:
        name = self.mode.name
        if (
            name == "AUTO.TAKEOFF"
            and self.in_air
            and abs(self.nom_pos[2] - self._takeoff_down) < TAKEOFF_ACCEPT_M
        ):
            self.notify(SEVERITY_INFO, "Takeoff complete")
            self._hold_yaw = self.yaw
            log.info("mode AUTO.TAKEOFF -> AUTO.LOITER (takeoff altitude reached)")
            self.mode = px4_modes.mode_by_name("AUTO.LOITER")
            self._changed()
        elif name == "AUTO.RTL":
            self._rtl_progress()

    def _rtl_progress(self) -> None:
        if self._rtl_phase == RtlPhase.CLIMB and abs(self.nom_pos[2] - self._rtl_down) < RTL_ACCEPT_M:
            self._rtl_phase = RtlPhase.RETURN
            log.info("RTL: return altitude reached, returning home")
        elif self._rtl_phase == RtlPhase.RETURN:
            home = self.home_ned_m
            dist = math.hypot(self.nom_pos[0] - home[0], self.nom_pos[1] - home[1])
            if dist < RTL_ACCEPT_M and dynamics.norm(self.nom_vel[:2]) < 0.2:
                self._rtl_phase = RtlPhase.LAND
                log.info("RTL: home reached, landing")
                self._changed()

    def _auto_disarm(self, dt: float) -> None:
        if self.in_air or not self.armed:
            self.landed_timer_s = 0.0
            return
        self.landed_timer_s += dt
        limit = self.params.value("COM_DISARM_LAND" if self.has_flown else "COM_DISARM_PRFLT")
        if limit >= 0.0 and self.landed_timer_s >= max(limit, dt):
            reason = "auto disarm after landing" if self.has_flown else "auto disarm preflight"
            self.disarm(force=True, reason=reason)

    # ------------------------------------------------------------------ settling

    def _position_target(self, g: Guidance) -> tuple[float, float, float] | None:
        if g.h_pos is None or g.v_pos is None:
            return None
        return (g.h_pos[0], g.h_pos[1], g.v_pos)

    def _update_settled(
        self, target: tuple[float, float, float] | None, yaw_target: float | None, now: float
    ) -> None:
        if target is not None and self._last_target is not None:
            moved = dynamics.norm([a - b for a, b in zip(target, self._last_target, strict=True)])
            if moved > TARGET_CHANGE_M:
                self.settled = False
        self._last_target = target
        ok = self._is_at(target, yaw_target)
        if ok and not self.settled:
            self.settled = True
            self.settle_seq += 1
            pose = SettledPose(self.settle_seq, *self.nom_pos, self.yaw, now, self.pos, self.estimate_pos)
            log.debug("settled #%d at %s", pose.seq, pose)
            for listener in list(self.settled_listeners):
                listener(pose)
        elif not ok:
            self.settled = False

    def _is_at(self, target: tuple[float, float, float] | None, yaw_target: float | None) -> bool:
        if target is None or not (self.armed and self.in_air):
            return False
        err = dynamics.norm([a - b for a, b in zip(self.nom_pos, target, strict=True)])
        if err > self.settle_tolerance_m or dynamics.norm(self.nom_vel) > self.settle_speed_m_s:
            return False
        if yaw_target is None:
            return True
        return abs(dynamics.wrap_pi(yaw_target - self.yaw)) <= self.settle_yaw_tolerance_rad
