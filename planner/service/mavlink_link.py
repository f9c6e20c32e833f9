"""MAVLink 2 link to a PX4 autopilot (asyncio + pymavlink codec) over UDP, TCP or a serial port.

* Endpoints as pymavlink spells them (``Endpoint.parse``): ``udpin:HOST:PORT`` listens there and
  replies to whoever sent the target system's last valid frame; ``udpout:HOST:PORT`` (or ``udp:``)
  sends there; ``tcp:HOST:PORT`` connects to a TCP server (mavlink-router, a SITL) and reconnects
  with back-off when it drops; ``tcpin:HOST:PORT`` listens for TCP clients; ``serial:DEVICE[:BAUD]``
  opens a UART (raw 8N1, default 57600 baud) and reopens it if it disappears.
* UDP: one datagram is parsed on its own (``parse_datagram``). TCP and serial are byte streams: a
  ``StreamParser`` keeps a partial frame across reads and resynchronises after garbage. Both apply
  the same checks (CRC, then signature, then the replay window).
* Discovery like MAVSDK: with ``target_system=None`` the first autopilot heard (HEARTBEAT from
  component 1, autopilot not ``MAV_AUTOPILOT_INVALID``, a vehicle type) is adopted and logged; then
  only its frames are used, others are counted and ignored. ``silence_reason()`` says what was heard
  when the target stays silent. With signing, only a signed HEARTBEAT can be adopted.
* Optional MAVLink 2 signing (32-byte key): outgoing frames are signed, unsigned or badly signed
  incoming frames are rejected (counted), except HEARTBEAT / RADIO_STATUS like PX4; with signing only
  a signed frame may move the peer (UDP address or TCP client) that commands go to.
* PX4 v1.16 reports to the user with EVENT (id 410), which pymavlink 2.4.50 cannot decode: those
  frames are checked (CRC, signature) and decoded by hand, and logged by id, level, time, sequence.
  STATUSTEXT is logged too. No decision of the daemon depends on either (they are for the operator).
* Every frame in and out is appended to a ``.tlog`` (``[uint64 big-endian µs][frame]``), because
  pymavlink's own logfile hook does not cover asyncio reads; ``attach_tlog`` may be called after
  ``open`` (so an output directory is only created once the endpoint works).
* Commands: an ACK timeout means "state unknown", never "not done"; callers re-read telemetry.
* Take-off: ``MAV_CMD_NAV_TAKEOFF`` param7 is an AMSL altitude on PX4, so the link tracks the home
  altitude (HOME_POSITION, GLOBAL_POSITION_INT ``alt - relative_alt``), requests HOME_POSITION if it
  is unknown, and commands home AMSL + the wanted height; no home altitude → no take-off.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import struct
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.protocol import px4_modes
from planner.protocol.mavlink_signing import (
    EVENT_LEVELS,
    Event,
    StreamParser,
    check_extra,
    decode_event,
    parse_datagram,
    setup_signing,
)
from planner.service.serial_port import DEFAULT_BAUD, FdStream, baud_constant, open_serial

log = logging.getLogger("radarnav.mavlink")

MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_REQUEST_MESSAGE = 512
MAVLINK_MSG_ID_HOME_POSITION = 242
POSITION_YAW_TYPE_MASK = 0x9F8  # position + yaw (docs/interfaces.md §2)
TELEMETRY_GAP_S = 1.5  # no HEARTBEAT for this long (PX4 sends 1 Hz) counts as a link gap
HEARTBEAT_FRESH_S = 2.0
MAX_SYSTEMS_HEARD = 16
RECONNECT_MIN_S, RECONNECT_MAX_S = 0.5, 5.0
TCP_CONNECT_TIMEOUT_S = 5.0
STREAM_MAX_BUFFER = 64 * 1024

#: HEARTBEAT types that are not vehicles (a GCS, this companion, payloads, peripherals).
NON_VEHICLE_TYPES = frozenset(
    {
        mavlink2.MAV_TYPE_GENERIC,
        mavlink2.MAV_TYPE_ANTENNA_TRACKER,
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
        mavlink2.MAV_TYPE_CAMERA,
        mavlink2.MAV_TYPE_CHARGING_STATION,
        mavlink2.MAV_TYPE_FLARM,
        mavlink2.MAV_TYPE_SERVO,
        mavlink2.MAV_TYPE_ODID,
        mavlink2.MAV_TYPE_BATTERY,
        mavlink2.MAV_TYPE_PARACHUTE,
        mavlink2.MAV_TYPE_LOG,
        mavlink2.MAV_TYPE_OSD,
        mavlink2.MAV_TYPE_IMU,
        mavlink2.MAV_TYPE_GPS,
        mavlink2.MAV_TYPE_WINCH,
        mavlink2.MAV_TYPE_ILLUMINATOR,
        mavlink2.MAV_TYPE_GRIPPER,
    }
)

ENDPOINT_FORMS = "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or serial:DEVICE[:BAUD]"


class LinkError(RuntimeError):
    """The link could not be opened or an endpoint string is invalid (the message names both)."""


def _enum_name(enum: str, value: int, prefix: str) -> str:
    entry = mavlink2.enums.get(enum, {}).get(value)
    return entry.name.removeprefix(prefix) if entry is not None else str(value)


def autopilot_name(value: int) -> str:
    """``MAV_AUTOPILOT`` value as a short name (``PX4``, ``ARDUPILOTMEGA``, ...)."""
    return _enum_name("MAV_AUTOPILOT", value, "MAV_AUTOPILOT_")


def mav_type_name(value: int) -> str:
    """``MAV_TYPE`` value as a short name (``QUADROTOR``, ``GCS``, ...)."""
    return _enum_name("MAV_TYPE", value, "MAV_TYPE_")


@dataclass(frozen=True)
class Endpoint:
    """Where the link talks: ``mode`` is udpin, udpout, tcp, tcpin or serial."""

    mode: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    option: str = field(default="--mavlink", compare=False)

    def __str__(self) -> str:
        if self.mode == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.mode}:{self.host}:{self.port}"

    @property
    def is_stream(self) -> bool:
        return self.mode in ("tcp", "tcpin", "serial")

    @staticmethod
    def parse(text: str, option: str = "--mavlink") -> Endpoint:
        """Parse an endpoint; ``LinkError`` naming ``option`` and ``text`` if it is not one."""
        raw = text.strip()
        if raw.startswith("serial:"):
            return Endpoint._parse_serial(text, raw[len("serial:") :], option)
        parts = raw.split(":")
        if len(parts) != 3 or parts[0] not in ("udpin", "udpout", "udp", "tcp", "tcpin"):
            raise LinkError(f"{option} {text!r}: expected {ENDPOINT_FORMS}")
        scheme, host, port_text = parts
        if not host:
            raise LinkError(f"{option} {text!r}: the host is empty (e.g. 127.0.0.1 or 0.0.0.0)")
        try:
            port = int(port_text)
        except ValueError:
            raise LinkError(f"{option} {text!r}: port {port_text!r} is not an integer") from None
        if not 0 < port < 65536:
            raise LinkError(f"{option} {text!r}: port {port} is outside 1..65535")
        return Endpoint("udpout" if scheme == "udp" else scheme, host, port, option=option)

    @staticmethod
    def _parse_serial(text: str, rest: str, option: str) -> Endpoint:
        if rest.startswith("//"):  # MAVSDK's serial:///dev/ttyS1:57600
            rest = rest[2:]
        device, sep, baud_text = rest.rpartition(":")
        if not sep or not baud_text.isdigit():
            device, baud = rest, DEFAULT_BAUD
        else:
            baud = int(baud_text)
        if not device:
            raise LinkError(
                f"{option} {text!r}: expected serial:DEVICE[:BAUD], e.g. serial:/dev/ttyS1:921600"
            )
        try:
            baud_constant(baud)
        except ValueError as exc:
            raise LinkError(f"{option} {text!r}: {exc}") from None
        return Endpoint("serial", device=device, baud=baud, option=option)


@dataclass
class HeardSystem:
    """One MAVLink system seen on the link (for discovery and for the silence diagnostics)."""

    sysid: int
    frames: int = 0
    last_monotonic: float = -math.inf
    autopilot: int | None = None  # from its component-1 HEARTBEAT
    mav_type: int | None = None

    @property
    def is_autopilot(self) -> bool:
        return (
            self.autopilot is not None
            and self.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
            and self.mav_type not in NON_VEHICLE_TYPES
        )

    def describe(self) -> str:
        if self.is_autopilot and self.autopilot is not None:
            return f"system {self.sysid}, autopilot {autopilot_name(self.autopilot)}"
        if self.mav_type is not None:
            return f"system {self.sysid} ({mav_type_name(self.mav_type)}, not an autopilot)"
        return f"system {self.sysid} (no HEARTBEAT from its component 1)"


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
    home_amsl_m: float | None = None  # HOME_POSITION.altitude or GLOBAL_POSITION_INT alt - relative_alt
    home_source: str = ""
    statustext: deque[str] = field(default_factory=lambda: deque(maxlen=50))
    events: deque[Event] = field(default_factory=lambda: deque(maxlen=50))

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
    unknown_frames: int = 0  # valid-looking frames of message ids nobody here can decode
    dropped_out: int = 0  # frames not sent: no peer / stream down / serial port too far behind
    reconnects: int = 0


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable while the peer is down
        log.debug("udp error: %s", exc)


class _Stream:
    """One byte stream of the link (a TCP connection or the serial port), with its own parser."""

    def __init__(self, link: MavlinkLink, name: str) -> None:
        self.link = link
        self.name = name
        self.parser = StreamParser(link._mav)
        self.closed = False

    def write(self, frame: bytes) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        self.closed = True

    def feed(self, data: bytes) -> None:
        bad0 = self.parser.bad_frames
        msgs = self.parser.feed(data)
        for _ in range(self.parser.bad_frames - bad0):
            self.link._reject("bad_frames", f"corrupt bytes on {self.name} (resynchronised)")
        self.link._on_messages(msgs, self, self.name)


class _TcpStream(_Stream, asyncio.Protocol):
    def __init__(self, link: MavlinkLink, name: str) -> None:
        _Stream.__init__(self, link, name)
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        peer = transport.get_extra_info("peername")
        if self.link.endpoint.mode == "tcpin" and peer:
            self.name = f"tcp client {peer[0]}:{peer[1]}"
        self.link._stream_up(self)

    def data_received(self, data: bytes) -> None:
        self.feed(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed = True
        self.link._stream_down(self, exc)

    def write(self, frame: bytes) -> bool:
        t = self.transport
        if t is None or self.closed or t.is_closing() or t.get_write_buffer_size() > STREAM_MAX_BUFFER:
            return False
        t.write(frame)
        return True

    def close(self) -> None:
        self.closed = True
        if self.transport is not None:
            self.transport.close()


class _SerialStream(_Stream):
    def __init__(self, link: MavlinkLink, name: str, fd: int) -> None:
        super().__init__(link, name)
        self.port = FdStream(fd, self.feed, self._lost, STREAM_MAX_BUFFER)

    def _lost(self, exc: Exception | None) -> None:
        self.closed = True
        self.link._stream_down(self, exc)

    def write(self, frame: bytes) -> bool:
        return not self.closed and self.port.write(frame)

    def close(self) -> None:
        self.closed = True
        self.port.close()


class MavlinkLink:
    """One MAVLink 2 link to one target system (given, or discovered with ``target_system=None``)."""

    def __init__(
        self,
        endpoint: Endpoint | str,
        target_system: int | None = None,
        target_component: int = 1,
        source_system: int = 1,
        source_component: int = 191,  # MAV_COMP_ID_ONBOARD_COMPUTER
        signing_key: bytes | None = None,
        tlog_path: Path | None = None,
        source_type: int = mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        discover_from_position: bool = False,
    ) -> None:
        self.endpoint = Endpoint.parse(endpoint) if isinstance(endpoint, str) else endpoint
        self.target_system = target_system
        self.target_fixed = target_system is not None
        self.target_component = target_component
        self.source_type = source_type
        # a payload that only needs a pose may also follow the first system sending LOCAL_POSITION_NED
        self.discover_from_position = discover_from_position
        self.state = VehicleState()
        self.counters = LinkCounters()
        self.systems: OrderedDict[int, HeardSystem] = OrderedDict()
        self.last_failure: str | None = None  # why the last take-off (or similar) did not start
        self._mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._mav.robust_parsing = True
        if signing_key is not None:
            self._setup_signing(signing_key)
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = None
        self._server: asyncio.AbstractServer | None = None
        self._streams: list[_Stream] = []
        self._stream_peer: _Stream | None = None
        self._stream_error: str | None = None
        self._reconnect_task: asyncio.Task[None] | None = None
        self._closing = False
        self._tlog: IO[bytes] | None = None
        if tlog_path is not None:
            self.attach_tlog(tlog_path)
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._changed = asyncio.Event()
        self._heartbeat_task: asyncio.Task[None] | None = None
        self._listeners: list[Any] = []
        self._last_event_seq: int | None = None

    # --- set-up ----------------------------------------------------------------------------
    def _setup_signing(self, key: bytes) -> None:
        if len(key) != 32:
            raise LinkError(f"signing key has {len(key)} bytes, expected 32")
        setup_signing(self._mav, key)

    def attach_tlog(self, path: Path) -> None:
        """Append every frame in and out to ``path`` from now on (may be called after ``open``)."""
        if self._tlog is not None:
            self._tlog.close()
        self._tlog = path.open("ab")

    def add_listener(self, callback: Any) -> None:
        """Call ``callback(msg)`` for every accepted message of the target system."""
        self._listeners.append(callback)

    async def open(self) -> None:
        """Bind / connect / open the endpoint; ``LinkError`` (one line, naming it) if that fails."""
        loop = asyncio.get_running_loop()
        ep = self.endpoint
        what = f"{ep.option} {str(ep)!r}"
        try:
            if ep.mode == "udpin":
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(ep.host, ep.port)
                )
                self._transport = transport
            elif ep.mode == "udpout":
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=("0.0.0.0", 0)
                )
                self._transport = transport
                self._peer = (ep.host, ep.port)
            elif ep.mode == "tcpin":
                self._server = await loop.create_server(
                    lambda: _TcpStream(self, "tcp client"), ep.host, ep.port
                )
            elif ep.mode == "tcp":
                await self._connect_tcp()
            else:
                self._open_serial()
        except OSError as exc:
            verb = {"udpin": "cannot listen", "tcpin": "cannot listen", "tcp": "cannot connect"}.get(
                ep.mode, "cannot open"
            )
            raise LinkError(f"{what}: {verb}: {exc.strerror or exc}") from None
        except TimeoutError:
            raise LinkError(f"{what}: cannot connect: no answer within {TCP_CONNECT_TIMEOUT_S:g} s") from None
        self._heartbeat_task = asyncio.create_task(self._heartbeat_loop(), name="mavlink-heartbeat")
        target = "first autopilot heard" if self.target_system is None else f"system {self.target_system}"
        log.info("mavlink link open on %s (target: %s)", ep, target)

    async def _connect_tcp(self) -> None:
        ep = self.endpoint
        loop = asyncio.get_running_loop()
        await asyncio.wait_for(
            loop.create_connection(lambda: _TcpStream(self, f"tcp:{ep.host}:{ep.port}"), ep.host, ep.port),
            TCP_CONNECT_TIMEOUT_S,
        )

    def _open_serial(self) -> None:
        ep = self.endpoint
        try:
            fd = open_serial(ep.device, ep.baud)
        except FileNotFoundError:
            raise OSError(2, f"serial device {ep.device} does not exist") from None
        except PermissionError:
            raise OSError(13, f"no permission to open {ep.device} (is the user in group dialout?)") from None
        self._stream_up(_SerialStream(self, str(ep), fd))

    async def close(self) -> None:
        self._closing = True
        for task in (self._heartbeat_task, self._reconnect_task):
            if task is not None:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
        if self._transport:
            self._transport.close()
        for s in list(self._streams):
            s.close()
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 2.0)
        if self._tlog:
            self._tlog.close()
            self._tlog = None

    # --- streams (TCP, serial) -------------------------------------------------------------
    def _stream_up(self, stream: _Stream) -> None:
        self._streams.append(stream)
        if self._stream_peer is None or self._stream_peer.closed:
            self._stream_peer = stream
        self._stream_error = None
        log.info("mavlink %s connected", stream.name)

    def _stream_down(self, stream: _Stream, exc: Exception | None) -> None:
        if stream in self._streams:
            self._streams.remove(stream)
        if self._stream_peer is stream:
            self._stream_peer = self._streams[-1] if self._streams else None
        if self._closing:
            return
        reason = (getattr(exc, "strerror", None) or str(exc)) if exc else "closed by the other end"
        self._stream_error = f"{stream.name} lost ({reason})"
        log.warning("mavlink %s lost: %s", stream.name, reason)
        if self.endpoint.mode in ("tcp", "serial") and self._reconnect_task is None:
            self._reconnect_task = asyncio.get_running_loop().create_task(
                self._reconnect_loop(), name="mavlink-reconnect"
            )

    async def _reconnect_loop(self) -> None:
        """Reconnect a ``tcp:`` / reopen a ``serial:`` endpoint with exponential back-off."""
        delay, tries = RECONNECT_MIN_S, 0
        try:
            while not self._closing:
                await asyncio.sleep(delay)
                tries += 1
                try:
                    if self.endpoint.mode == "tcp":
                        await self._connect_tcp()
                    else:
                        self._open_serial()
                except (OSError, TimeoutError) as exc:
                    reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
                    self._stream_error = f"{self.endpoint} down ({reason}; retrying every {delay:g} s)"
                    if tries == 1 or tries % 10 == 0:
                        log.warning(
                            "mavlink %s: reconnect attempt %d failed: %s", self.endpoint, tries, reason
                        )
                    delay = min(delay * 2, RECONNECT_MAX_S)
                    continue
                self.counters.reconnects += 1
                log.info("mavlink %s: reconnected after %d attempt(s)", self.endpoint, tries)
                return
        finally:
            self._reconnect_task = None

    # --- frames ----------------------------------------------------------------------------
    def _record(self, frame: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + frame)

    def send(self, msg: Any) -> None:
        """Encode (and sign) one message and send it to the vehicle; dropped while no peer is known."""
        if self.endpoint.is_stream:
            stream = self._stream_peer
            if stream is None or stream.closed:
                self.counters.dropped_out += 1
                return
            frame = bytes(msg.pack(self._mav))
            if not stream.write(frame):
                self.counters.dropped_out += 1
                return
        else:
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
        self._on_messages(msgs, addr, f"{addr[0]}:{addr[1]}")

    def _on_messages(self, msgs: list[Any], source: Any, where: str) -> None:
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                reason = str(getattr(msg, "reason", ""))
                if "signature" in reason.lower():
                    self._reject(
                        "unsigned_rejected", f"unsigned or badly signed frame from {where}: {reason}"
                    )
                else:
                    self._reject("bad_frames", f"bad frame from {where}: {reason}")
                continue
            if kind.startswith("UNKNOWN"):  # UDP path: pymavlink checked neither CRC nor signature
                checked = check_extra(self._mav, msg)
                if checked is None:
                    self._reject("unknown_frames", f"{kind} from {where} (message id unknown) ignored")
                    continue
                if isinstance(checked, str):
                    counter = "unsigned_rejected" if "signature" in checked else "bad_frames"
                    self._reject(counter, f"frame from {where}: {checked}")
                    continue
                msg, kind = checked, checked.get_type()
            if msg.get_msgbuf()[:1] != b"\xfd":
                self._reject("bad_frames", f"MAVLink 1 {kind} from {where} ignored")
                continue
            src = msg.get_srcSystem()
            self._heard(msg, kind)
            if self.target_system is None and kind == "HEARTBEAT":
                self._maybe_adopt(msg, where)
            elif (
                self.target_system is None
                and kind == "LOCAL_POSITION_NED"
                and self.discover_from_position
                and (self._mav.signing.secret_key is None or msg.get_signed())
            ):
                self.target_system = src
                log.info("following system %d (LOCAL_POSITION_NED; no autopilot HEARTBEAT seen)", src)
            if src != self.target_system:
                self._reject("other_system", f"{kind} from system {src} ignored")
                continue
            self.counters.frames_in += 1
            self._record(bytes(msg.get_msgbuf()))
            if self._mav.signing.secret_key is None or msg.get_signed():
                # with signing, only a signed frame may move where setpoints go
                if self.endpoint.mode == "udpin":
                    self._peer = source
                elif self.endpoint.mode == "tcpin" and isinstance(source, _Stream):
                    self._stream_peer = source
            self._handle(msg, kind)
            for callback in self._listeners:
                try:
                    callback(msg)
                except Exception:  # a listener bug must not break the link
                    log.exception("mavlink listener failed on %s", kind)
        self._changed.set()

    def _heard(self, msg: Any, kind: str) -> None:
        sysid = msg.get_srcSystem()
        sys_ = self.systems.get(sysid)
        if sys_ is None:
            sys_ = self.systems[sysid] = HeardSystem(sysid, last_monotonic=time.monotonic())
            while len(self.systems) > MAX_SYSTEMS_HEARD:
                oldest = min(self.systems.values(), key=lambda s: s.last_monotonic)
                del self.systems[oldest.sysid]
        sys_.frames += 1
        sys_.last_monotonic = time.monotonic()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            sys_.autopilot, sys_.mav_type = int(msg.autopilot), int(msg.type)

    def _maybe_adopt(self, msg: Any, where: str) -> None:
        sys_ = self.systems.get(msg.get_srcSystem())
        if msg.get_srcComponent() != self.target_component or sys_ is None or not sys_.is_autopilot:
            return
        if self._mav.signing.secret_key is not None and not msg.get_signed():
            return  # with signing, an unsigned HEARTBEAT cannot choose the vehicle
        self.target_system = sys_.sysid
        log.info(
            "vehicle discovered: system %d, autopilot %s, type %s, on %s (%s)",
            sys_.sysid,
            autopilot_name(int(msg.autopilot)),
            mav_type_name(int(msg.type)),
            self.endpoint,
            where,
        )

    def _reject(self, counter: str, detail: str) -> None:
        """Count a rejected input; log the first one of each kind and then every 100th."""
        n = getattr(self.counters, counter) + 1
        setattr(self.counters, counter, n)
        if n == 1 or n % 100 == 0:
            level = logging.INFO if counter in ("other_system", "unknown_frames") else logging.WARNING
            log.log(level, "mavlink input ignored (%s #%d): %s", counter, n, detail)

    def _handle(self, msg: Any, kind: str) -> None:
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
        elif kind == "HOME_POSITION":
            self._set_home(msg.altitude / 1000.0, "HOME_POSITION")
        elif kind == "GLOBAL_POSITION_INT":
            self._set_home((msg.alt - msg.relative_alt) / 1000.0, "GLOBAL_POSITION_INT")
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
            st.statustext.append(text)
            log.info("vehicle: %s", text.rstrip("\x00"))
        elif kind == "EVENT":
            self._on_event(decode_event(msg))
        elif kind == "COMMAND_ACK" and msg.target_system in (0, self._mav.srcSystem):
            fut = self._acks.get(msg.command)
            if fut is not None and not fut.done():
                fut.set_result(int(msg.result))

    def _set_home(self, amsl_m: float, source: str) -> None:
        if not math.isfinite(amsl_m) or abs(amsl_m) > 20_000:  # not a plausible altitude
            return
        st = self.state
        if st.home_amsl_m is None:
            log.info("home altitude %.2f m AMSL (from %s)", amsl_m, source)
        st.home_amsl_m, st.home_source = amsl_m, source

    def _on_event(self, ev: Event) -> None:
        if ev.destination_system not in (0, self._mav.srcSystem):
            return
        if ev.sequence == self._last_event_seq:
            return  # re-sent (PX4 repeats an event when it is requested again)
        self._last_event_seq = ev.sequence
        self.state.events.append(ev)
        level = ev.external_level
        name = EVENT_LEVELS[level] if level < len(EVENT_LEVELS) else str(level)
        py_level = (
            logging.ERROR
            if level <= 3
            else logging.WARNING
            if level == 4
            else logging.INFO
            if level <= 6
            else logging.DEBUG
        )
        log.log(
            py_level,
            "vehicle event id %d (0x%08x), %s, at %d ms, sequence %d, arguments %s",
            ev.event_id,
            ev.event_id,
            name,
            ev.time_boot_ms,
            ev.sequence,
            ev.arguments.rstrip(b"\0").hex() or "-",
        )

    async def wait_for(self, predicate: Any, timeout_s: float) -> bool:
        """Wait until ``predicate(state)`` is true (re-checked on every received frame batch)."""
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
                    self.source_type,
                    mavlink2.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink2.MAV_STATE_ACTIVE,
                    3,
                )
            )
            await asyncio.sleep(1.0)

    # --- diagnostics -----------------------------------------------------------------------
    def silence_reason(self) -> str:
        """Why the vehicle is not usable yet, naming what *was* heard, e.g. ``no HEARTBEAT from
        system 1 (heard system 4, autopilot PX4): pass --target-system 4``."""
        st, target = self.state, self.target_system
        heartbeat = st.heartbeat_age_s() < HEARTBEAT_FRESH_S
        stream_down = self.endpoint.is_stream and not any(not x.closed for x in self._streams)
        if target is not None and heartbeat and not stream_down:
            if st.position_ned_m is None:
                return (
                    f"HEARTBEAT from system {target} but no LOCAL_POSITION_NED "
                    "(no local position estimate yet, or the stream is off)"
                )
            return f"system {target} is sending HEARTBEAT and LOCAL_POSITION_NED"
        others = [s for s in self.systems.values() if s.sysid != target]
        autopilots = [s for s in others if s.is_autopilot]
        if target is not None and self.target_fixed:
            text = f"no HEARTBEAT from system {target}"
            if autopilots:
                heard = "; ".join(s.describe() for s in autopilots)
                text += f" (heard {heard}): pass --target-system {autopilots[0].sysid}"
                return text
        elif target is not None:
            text = f"HEARTBEAT from system {target} stopped"
        else:
            text = "no autopilot HEARTBEAT (component 1, autopilot set, a vehicle type)"
        details = [s.describe() for s in others]
        if self.counters.unsigned_rejected:
            details.append(
                f"{self.counters.unsigned_rejected} frame(s) rejected by MAVLink signing: check --signing-key"
            )
        if self._stream_error:
            details.append(self._stream_error)
        if not self.systems and not self.counters.unsigned_rejected and not self._stream_error:
            details.append("nothing received")
        return f"{text} on {self.endpoint}" + (f" ({'; '.join(details)})" if details else "")

    # --- commands --------------------------------------------------------------------------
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
            return s.position_ned_m is not None and -s.position_ned_m[2] >= altitude_m - 0.2

        if not await self.wait_for(reached, timeout_s):
            z = self.state.position_ned_m[2] if self.state.position_ned_m else math.nan
            self.last_failure = (
                f"takeoff to {target_amsl:.2f} m AMSL accepted but height {-z:.2f} m after {timeout_s:g} s "
                f"(wanted {altitude_m:.2f} m)"
            )
            log.warning("%s", self.last_failure)
            return False
        return True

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
