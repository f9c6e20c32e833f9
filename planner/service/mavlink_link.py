"""MAVLink 2 link to a PX4 autopilot over UDP (asyncio datagram endpoint + pymavlink codec).

* Endpoints as in PX4/MAVSDK: ``udpin:HOST:PORT`` listens there and replies to whoever sent the
  last valid frame of the target system; ``udpout:HOST:PORT`` (or ``udp:``) sends there.
* Only frames from the configured target system are used; others are counted and ignored.
* Optional MAVLink 2 signing (32-byte key): outgoing frames are signed, unsigned or badly signed
  incoming frames are rejected (pymavlink raises, we count), except HEARTBEAT like PX4 does.
* Every frame in and out is appended to a ``.tlog`` (``[uint64 big-endian µs][frame]``), because
  pymavlink's own logfile hook does not cover UDP reads.
* Commands: an ACK timeout means "state unknown", never "not done"; callers re-read telemetry.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import struct
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.protocol import px4_modes
from planner.protocol.mavlink_signing import parse_datagram, setup_signing

log = logging.getLogger("radarnav.mavlink")

MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
POSITION_YAW_TYPE_MASK = 0x9F8  # position + yaw (INTERFACES.md §2)
TELEMETRY_GAP_S = 1.5  # no HEARTBEAT for this long (PX4 sends 1 Hz) counts as a link gap


class LinkError(RuntimeError):
    """The link could not be opened or an endpoint string is invalid."""


@dataclass(frozen=True)
class Endpoint:
    mode: str  # "udpin" | "udpout"
    host: str
    port: int

    @staticmethod
    def parse(text: str) -> Endpoint:
        parts = text.split(":")
        if len(parts) != 3 or parts[0] not in ("udpin", "udpout", "udp"):
            raise LinkError(f"--mavlink {text!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
        try:
            port = int(parts[2])
        except ValueError:
            raise LinkError(f"--mavlink {text!r}: port {parts[2]!r} is not an integer") from None
        if not 0 < port < 65536:
            raise LinkError(f"--mavlink {text!r}: port {port} outside 1..65535")
        return Endpoint("udpout" if parts[0] == "udp" else parts[0], parts[1], port)


@dataclass
class VehicleState:
    """What the planner knows of the vehicle, from its telemetry only."""

    heartbeat_monotonic: float = -math.inf
    armed: bool = False
    mode_name: str = "UNKNOWN"
    custom_mode: int = 0
    landed_state: int = 0  # MAV_LANDED_STATE
    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    position_monotonic: float = -math.inf
    time_boot_ms: int = 0
    reboots: int = 0  # time_boot_ms went backwards: the autopilot restarted
    gap_end_monotonic: float = -math.inf  # when telemetry resumed after a silence > TELEMETRY_GAP_S
    gap_s: float = 0.0
    statustext: deque[str] = field(default_factory=lambda: deque(maxlen=50))

    def heartbeat_age_s(self) -> float:
        return time.monotonic() - self.heartbeat_monotonic

    @property
    def in_air(self) -> bool:
        return self.landed_state in (2, 3, 4)  # IN_AIR, TAKEOFF, LANDING


@dataclass
class LinkCounters:
    frames_in: int = 0
    frames_out: int = 0
    bad_frames: int = 0
    other_system: int = 0
    unsigned_rejected: int = 0


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable while the peer is down
        log.debug("udp error: %s", exc)


class MavlinkLink:
    """One MAVLink 2 link to one target system."""

    def __init__(
        self,
        endpoint: Endpoint | str,
        target_system: int = 1,
        target_component: int = 1,
        source_system: int = 1,
        source_component: int = 191,  # MAV_COMP_ID_ONBOARD_COMPUTER
        signing_key: bytes | None = None,
        tlog_path: Path | None = None,
    ) -> None:
        self.endpoint = Endpoint.parse(endpoint) if isinstance(endpoint, str) else endpoint
        self.target_system = target_system
        self.target_component = target_component
        self.state = VehicleState()
        self.counters = LinkCounters()
        self._mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._mav.robust_parsing = True
        if signing_key is not None:
            self._setup_signing(signing_key)
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = None
        self._tlog: IO[bytes] | None = tlog_path.open("ab") if tlog_path else None
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._changed = asyncio.Event()
        self._heartbeat_task: asyncio.Task[None] | None = None

    # --- set-up ----------------------------------------------------------------------------
    def _setup_signing(self, key: bytes) -> None:
        if len(key) != 32:
            raise LinkError(f"signing key has {len(key)} bytes, expected 32")
        setup_signing(self._mav, key)

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        ep = self.endpoint
        try:
            if ep.mode == "udpin":
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _Protocol(self), local_addr=(ep.host, ep.port)
                )
            else:
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _Protocol(self), local_addr=("0.0.0.0", 0)
                )
                self._peer = (ep.host, ep.port)
        except OSError as exc:
            raise LinkError(f"cannot open MAVLink endpoint {ep.mode}:{ep.host}:{ep.port}: {exc}") from exc
        self._transport = transport  # type: ignore[assignment]
        self._heartbeat_task = asyncio.create_task(self._heartbeat_loop(), name="mavlink-heartbeat")
        log.info(
            "mavlink link open on %s:%s:%d (target system %d)", ep.mode, ep.host, ep.port, self.target_system
        )

    async def close(self) -> None:
        if self._heartbeat_task:
            self._heartbeat_task.cancel()
            await asyncio.gather(self._heartbeat_task, return_exceptions=True)
        if self._transport:
            self._transport.close()
        if self._tlog:
            self._tlog.close()
            self._tlog = None

    # --- frames ----------------------------------------------------------------------------
    def _record(self, frame: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + frame)

    def send(self, msg: Any) -> None:
        """Encode (and sign) one message and send it to the vehicle; dropped while no peer is known."""
        if self._transport is None or self._peer is None:
            return
        frame = bytes(msg.pack(self._mav))
        self._transport.sendto(frame, self._peer)
        self.counters.frames_out += 1
        self._record(frame)

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            msgs = parse_datagram(self._mav, data)
        except Exception:  # a malformed datagram must never reach the state
            self._reject("bad_frames", f"undecodable datagram from {addr}")
            return
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                reason = str(getattr(msg, "reason", ""))
                if "signature" in reason.lower():
                    self._reject("unsigned_rejected", f"unsigned or badly signed frame from {addr}: {reason}")
                else:
                    self._reject("bad_frames", f"bad frame from {addr}: {reason}")
                continue
            if msg.get_srcSystem() != self.target_system:
                self._reject("other_system", f"{kind} from system {msg.get_srcSystem()} ignored")
                continue
            if msg.get_msgbuf()[:1] != b"\xfd":
                self._reject("bad_frames", f"MAVLink 1 {kind} from {addr} ignored")
                continue
            self.counters.frames_in += 1
            self._record(bytes(msg.get_msgbuf()))
            if self.endpoint.mode == "udpin" and (self._mav.signing.secret_key is None or msg.get_signed()):
                self._peer = addr  # with signing, only a signed frame may move where setpoints go
            self._handle(msg)
        self._changed.set()

    def _reject(self, counter: str, detail: str) -> None:
        """Count a rejected input; log the first one of each kind and then every 100th."""
        n = getattr(self.counters, counter) + 1
        setattr(self.counters, counter, n)
        if n == 1 or n % 100 == 0:
            log.warning("mavlink input rejected (%s #%d): %s", counter, n, detail)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        st = self.state
        if kind == "HEARTBEAT" and msg.get_srcComponent() == self.target_component:
            now = time.monotonic()
            if now - st.heartbeat_monotonic > TELEMETRY_GAP_S and math.isfinite(st.heartbeat_monotonic):
                st.gap_s, st.gap_end_monotonic = now - st.heartbeat_monotonic, now
                log.warning("telemetry back after %.1f s of silence", st.gap_s)
            st.heartbeat_monotonic = now
            st.armed = bool(msg.base_mode & px4_modes.MAV_MODE_FLAG_SAFETY_ARMED)
            if st.custom_mode != msg.custom_mode or st.mode_name == "UNKNOWN":
                st.custom_mode = msg.custom_mode
                st.mode_name = px4_modes.mode_name(msg.custom_mode)
        elif kind == "LOCAL_POSITION_NED":
            st.position_ned_m = (msg.x, msg.y, msg.z)
            st.velocity_ned_m_s = (msg.vx, msg.vy, msg.vz)
            st.position_monotonic = time.monotonic()
            if msg.time_boot_ms + 1000 < st.time_boot_ms:
                st.reboots += 1
                log.warning("vehicle rebooted (time_boot_ms %d -> %d)", st.time_boot_ms, msg.time_boot_ms)
            st.time_boot_ms = msg.time_boot_ms
        elif kind == "ATTITUDE":
            st.yaw_rad = msg.yaw
        elif kind == "EXTENDED_SYS_STATE":
            st.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
            st.statustext.append(text)
            log.info("vehicle: %s", text.rstrip("\x00"))
        elif kind == "COMMAND_ACK" and msg.target_system in (0, self._mav.srcSystem):
            fut = self._acks.get(msg.command)
            if fut is not None and not fut.done():
                fut.set_result(int(msg.result))

    async def wait_for(self, predicate: Any, timeout_s: float) -> bool:
        """Wait until ``predicate(state)`` is true (re-checked on every received datagram)."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self.state):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), min(remaining, 0.25))
        return True

    async def _heartbeat_loop(self) -> None:
        while True:
            self.send(
                mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink2.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink2.MAV_STATE_ACTIVE,
                    3,
                )
            )
            await asyncio.sleep(1.0)

    # --- commands --------------------------------------------------------------------------
    async def command(
        self, command: int, *params: float, timeout_s: float = 1.0, retries: int = 3
    ) -> int | None:
        """COMMAND_LONG with retries (confirmation counter); the MAV_RESULT, or None if no ACK came."""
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
                return await asyncio.wait_for(fut, timeout_s)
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

    async def takeoff(self, altitude_m: float, timeout_s: float = 30.0) -> bool:
        result = await self.command(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude_m)
        if result not in (None, mavlink2.MAV_RESULT_ACCEPTED):
            log.warning("takeoff refused (MAV_RESULT %s)", result)
            return False

        def reached(s: VehicleState) -> bool:
            return s.position_ned_m is not None and -s.position_ned_m[2] >= altitude_m - 0.2

        return await self.wait_for(reached, timeout_s)

    def send_position_target(self, north_m: float, east_m: float, down_m: float, yaw_rad: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED, position + yaw (type_mask 0x9F8)."""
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
