"""Commands to the vehicle with COMMAND_ACK and retries (docs/interfaces.md §2).

An ACK timeout means "state unknown", never "not done": callers re-read telemetry. A mode change and
arming are verified from HEARTBEAT, not only from the ACK. Take-off: ``MAV_CMD_NAV_TAKEOFF`` param7
is an AMSL altitude on PX4, so the home altitude is requested while unknown and the command asks for
home AMSL + the wanted height; no home altitude, no take-off.

``VehicleCommands`` is the command half of ``MavlinkLink``; it needs only ``send``, ``wait_for``,
the telemetry ``state`` and the target ids, and gets COMMAND_ACKs through ``on_command_ack``.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.protocol import px4_modes
from planner.service.vehicle_state import VehicleState

log = logging.getLogger("radarnav.mavlink")

MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_REQUEST_MESSAGE = 512
MAVLINK_MSG_ID_HOME_POSITION = 242
POSITION_YAW_TYPE_MASK = 0x9F8  # position + yaw (docs/interfaces.md §2)
TAKEOFF_REACHED_M = 0.2  # the take-off is reached this close below the wanted height


class VehicleCommands:
    """COMMAND_LONG with ACK and retries, and the commands the daemon sends on top of it."""

    state: VehicleState
    target_system: int | None
    target_component: int
    source_system: int

    def __init__(self) -> None:
        self.last_failure: str | None = None  # why the last take-off (or similar) did not start
        self._acks: dict[int, asyncio.Future[int]] = {}

    def send(self, msg: Any) -> None:
        raise NotImplementedError

    async def wait_for(self, predicate: Callable[[VehicleState], bool], timeout_s: float) -> bool:
        raise NotImplementedError

    def on_command_ack(self, msg: Any) -> None:
        """A COMMAND_ACK of the target system: completes the pending command it answers."""
        if msg.target_system not in (0, self.source_system):
            return
        fut = self._acks.get(msg.command)
        if fut is not None and not fut.done():
            fut.set_result(int(msg.result))

    async def command(
        self, command: int, *params: float, timeout_s: float = 1.0, retries: int = 3
    ) -> int | None:
        """COMMAND_LONG with retries (confirmation counter); the MAV_RESULT, or None if no ACK came
        (or no vehicle is known yet to send it to)."""
        if self.target_system is None:
            log.warning("command %d not sent: no vehicle discovered yet", command)
            return None
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        loop = asyncio.get_running_loop()
        for attempt in range(retries):
            fut: asyncio.Future[int] = loop.create_future()
            self._acks[command] = fut
            self.send(
                mavlink2.MAVLink_command_long_message(
                    self.target_system, self.target_component, command, attempt, *p
                )
            )
            try:
                async with asyncio.timeout(timeout_s):  # not wait_for: it can lose a cancel (3.11)
                    return await fut
            except TimeoutError:
                continue
            finally:
                self._acks.pop(command, None)
        log.warning("command %d: no COMMAND_ACK after %d tries (state unknown)", command, retries)
        return None

    async def set_mode(self, name: str, timeout_s: float = 3.0) -> bool:
        """DO_SET_MODE, verified from HEARTBEAT (not only from the ACK)."""
        want = px4_modes.mode_by_name(name).name
        result = await self.command(
            MAV_CMD_DO_SET_MODE, *px4_modes.do_set_mode_params(want, self.state.armed)
        )
        if result not in (None, mavlink2.MAV_RESULT_ACCEPTED):
            log.warning("mode %s refused (MAV_RESULT %s)", want, result)
            return False
        return await self.wait_for(lambda s: s.mode_name == want, timeout_s)

    async def arm(self, timeout_s: float = 3.0) -> bool:
        result = await self.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if result not in (None, mavlink2.MAV_RESULT_ACCEPTED):
            log.warning("arming refused (MAV_RESULT %s)", result)
            return False
        return await self.wait_for(lambda s: s.armed, timeout_s)

    async def home_amsl(self, timeout_s: float = 3.0) -> float | None:
        """The home altitude AMSL; requests HOME_POSITION (MAV_CMD_REQUEST_MESSAGE) while unknown.
        None if it is still unknown after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self.state.home_amsl_m is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            await self.command(
                MAV_CMD_REQUEST_MESSAGE,
                MAVLINK_MSG_ID_HOME_POSITION,
                timeout_s=min(0.5, remaining),
                retries=1,
            )
            await self.wait_for(
                lambda s: s.home_amsl_m is not None, min(1.0, max(0.0, deadline - time.monotonic()))
            )
        return self.state.home_amsl_m

    async def takeoff(self, altitude_m: float, timeout_s: float = 30.0, home_timeout_s: float = 3.0) -> bool:
        """NAV_TAKEOFF to ``altitude_m`` above home: PX4 reads param7 as AMSL, so it is home AMSL +
        ``altitude_m``. False (reason in ``last_failure``) if home is unknown, the command is
        refused, or the height is not reached within ``timeout_s``. Cancellable at every await."""
        self.last_failure = None
        home = await self.home_amsl(home_timeout_s)
        if home is None:
            self.last_failure = (
                f"home altitude unknown: no HOME_POSITION or GLOBAL_POSITION_INT from system "
                f"{self.target_system} within {home_timeout_s:g} s, and NAV_TAKEOFF needs an AMSL "
                "altitude (not guessed)"
            )
            log.error("takeoff not sent: %s", self.last_failure)
            return False
        target_amsl = home + altitude_m
        log.info("takeoff to %.2f m AMSL (home %.2f m AMSL + %.2f m)", target_amsl, home, altitude_m)
        result = await self.command(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, target_amsl)
        if result not in (None, mavlink2.MAV_RESULT_ACCEPTED):
            self.last_failure = f"takeoff refused (MAV_RESULT {result})"
            log.warning("%s", self.last_failure)
            return False

        def reached(s: VehicleState) -> bool:
            return s.position_ned_m is not None and -s.position_ned_m[2] >= altitude_m - TAKEOFF_REACHED_M

        # a landed vehicle may still disarm itself (PX4's COM_DISARM_LAND) just after accepting
        await self.wait_for(lambda s: reached(s) or not s.armed, timeout_s)
        if reached(self.state):
            return True
        if not self.state.armed:
            self.last_failure = f"takeoff to {target_amsl:.2f} m AMSL accepted, then the vehicle disarmed"
        else:
            z = self.state.position_ned_m[2] if self.state.position_ned_m else math.nan
            self.last_failure = (
                f"takeoff to {target_amsl:.2f} m AMSL accepted but height {-z:.2f} m after {timeout_s:g} s "
                f"(wanted {altitude_m:.2f} m)"
            )
        log.warning("%s", self.last_failure)
        return False

    def send_position_target(self, north_m: float, east_m: float, down_m: float, yaw_rad: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED, position + yaw (type_mask 0x9F8)."""
        if self.target_system is None:
            return
        self.send(
            mavlink2.MAVLink_set_position_target_local_ned_message(
                int(time.monotonic() * 1000) & 0xFFFFFFFF,
                self.target_system,
                self.target_component,
                mavlink2.MAV_FRAME_LOCAL_NED,
                POSITION_YAW_TYPE_MASK,
                north_m,
                east_m,
                down_m,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                yaw_rad,
                0.0,
            )
        )
