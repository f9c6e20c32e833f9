"""MAVLink 2 link to a PX4 autopilot (asyncio + pymavlink codec) over UDP, TCP or a serial port.

The link is this module (frames in and out, discovery, telemetry, diagnostics) and four parts:
``planner.protocol.endpoints`` (the endpoint strings), ``mavlink_transport`` (sockets, streams,
reconnects), ``vehicle_state`` (what telemetry says) and ``mavlink_commands`` (commands with ACK and
retries, take-off, setpoints); ``tlog`` records every frame.

* Every frame in, whatever the transport, gets the same checks: CRC, then signature, then the replay
  window (``planner.protocol.mavlink_signing``); MAVLink 1 and undecodable frames are counted and
  ignored.
* Discovery like MAVSDK (``mavlink_systems``): with ``target_system=None`` the first autopilot heard
  (HEARTBEAT from component 1, autopilot not ``MAV_AUTOPILOT_INVALID``, a vehicle type) is adopted
  and logged; then only its frames are used, others are counted and ignored. ``silence_reason()``
  says what was heard when the target stays silent. With signing, only a signed HEARTBEAT can be
  adopted.
* Optional MAVLink 2 signing (32-byte key): outgoing frames are signed; with signing on, *every*
  frame the vehicle sends must be signed, HEARTBEAT included (a PX4 with signing on signs all it
  sends): an unsigned or badly signed frame is counted (``unsigned_rejected``) and never reaches the
  state, so an unsigned HEARTBEAT cannot change the mode or armed state the daemon decides on.
* Frames carrying the link's own system and component id are ignored (``own_frames``): the daemon's
  own signed frames reflected back to it are valid signatures, but never the vehicle speaking.
* The peer (UDP address or TCP client that commands and setpoints go to) is adopted only from a
  frame of the target system's autopilot component (``target_component``), signed when signing is
  on; other components of the vehicle (a camera, a payload) never move it.
* ``transmit=False`` opens the link silent: nothing at all is sent (no HEARTBEAT, no command) until
  ``start_transmitting()``; the daemon listens first and speaks only once it owns the vehicle.
* PX4 v1.16 reports to the user with EVENT (id 410), which pymavlink 2.4.50 cannot decode: those
  frames are checked (CRC, signature) and decoded by hand, and logged (``vehicle_state``) by id,
  level, time, sequence. No decision of the daemon depends on them (they are for the operator).
* ``attach_tlog`` may be called after ``open`` (so an output directory is only created once the
  endpoint works).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.protocol.endpoints import Endpoint
from planner.protocol.mavlink_signing import check_extra, parse_datagram, setup_signing
from planner.service.mavlink_commands import VehicleCommands
from planner.service.mavlink_systems import HeardSystem, autopilot_name, mav_type_name, note_heard
from planner.service.mavlink_transport import LinkError, Transport
from planner.service.tlog import Tlog
from planner.service.vehicle_state import VehicleState

log = logging.getLogger("radarnav.mavlink")

HEARTBEAT_FRESH_S = 2.0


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
    own_frames: int = 0  # frames with our own system and component id (a reflection), ignored

    def summary(self) -> dict[str, int]:
        """The counters as ``summary.json`` names them (``mavlink_<counter>``)."""
        return {f"mavlink_{name}": value for name, value in asdict(self).items()}


class MavlinkLink(VehicleCommands):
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
        transmit: bool = True,
    ) -> None:
        super().__init__()
        self.endpoint = Endpoint.parse(endpoint) if isinstance(endpoint, str) else endpoint
        self.target_system = target_system
        self.target_fixed = target_system is not None
        self.target_component = target_component
        self.source_system = source_system
        self.source_component = source_component
        self.source_type = source_type
        self.transmitting = transmit  # False: send nothing at all until start_transmitting()
        # a payload that only needs a pose may also follow the first system sending LOCAL_POSITION_NED
        self.discover_from_position = discover_from_position
        self.state = VehicleState()
        self.counters = LinkCounters()
        self.systems: OrderedDict[int, HeardSystem] = OrderedDict()
        self._mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._mav.robust_parsing = True
        if signing_key is not None:
            if len(signing_key) != 32:
                raise LinkError(f"signing key has {len(signing_key)} bytes, expected 32")
            setup_signing(self._mav, signing_key)
        self.transport = Transport(self.endpoint, self._mav, self)
        self.tlog = Tlog()
        if tlog_path is not None:
            self.attach_tlog(tlog_path)
        self._changed = asyncio.Event()
        self._heartbeat_task: asyncio.Task[None] | None = None
        self._listeners: list[Callable[[Any], None]] = []

    @property
    def peer(self) -> tuple[str, int] | None:
        """UDP: the address frames go to (udpin: the sender of the target's last valid frame)."""
        return self.transport.peer

    # --- set-up ----------------------------------------------------------------------------
    def attach_tlog(self, path: Path) -> None:
        """Append every frame in and out to ``path`` from now on (may be called after ``open``)."""
        self.tlog.attach(path)

    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for every accepted message of the target system."""
        self._listeners.append(callback)

    def start_transmitting(self) -> None:
        """From now on frames go out (HEARTBEAT, commands, setpoints); a no-op if they already do."""
        if not self.transmitting:
            self.transmitting = True
            log.info("mavlink link transmitting from now on")

    @property
    def signing(self) -> bool:
        """MAVLink 2 signing is on (a key was given)."""
        return self._mav.signing.secret_key is not None

    async def open(self) -> None:
        """Bind / connect / open the endpoint; ``LinkError`` (one line, naming it) if that fails."""
        await self.transport.open()
        self._heartbeat_task = asyncio.create_task(self._heartbeat_loop(), name="mavlink-heartbeat")
        target = "first autopilot heard" if self.target_system is None else f"system {self.target_system}"
        log.info("mavlink link open on %s (target: %s)", self.endpoint, target)

    async def close(self) -> None:
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
            await asyncio.gather(self._heartbeat_task, return_exceptions=True)
        await self.transport.close()
        self.tlog.close()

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

    # --- frames out ------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """Encode (and sign) one message and send it to the vehicle; dropped while no peer is known
        or the link is silent (``transmit=False``)."""
        if not self.transmitting:
            return
        ready = self.transport.ready()
        if ready is None:  # UDP without a peer yet
            return
        if not ready:
            self.counters.dropped_out += 1
            return
        frame = bytes(msg.pack(self._mav))
        if not self.transport.write(frame):
            self.counters.dropped_out += 1
            return
        self.counters.frames_out += 1
        self.tlog.record(frame)

    # --- frames in (the transport's FrameSink) ---------------------------------------------
    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            msgs = parse_datagram(self._mav, data)
        except Exception:  # a malformed datagram must never reach the state
            self.reject("bad_frames", f"undecodable datagram from {addr}")
            return
        self.on_messages(msgs, addr, f"{addr[0]}:{addr[1]}")

    def reconnected(self) -> None:
        self.counters.reconnects += 1

    def on_messages(self, msgs: list[Any], source: Any, where: str) -> None:
        for msg in msgs:
            checked = self._checked(msg, where)
            if checked is None:
                continue
            kind = checked.get_type()
            src, comp = checked.get_srcSystem(), checked.get_srcComponent()
            if (src, comp) == (self.source_system, self.source_component):
                self.reject("own_frames", f"{kind} from {where} carries our own id {src}/{comp} (reflected?)")
                continue
            note_heard(self.systems, checked, kind)
            if self.signing and not checked.get_signed():
                if self.target_system is not None and src != self.target_system:
                    self.reject("other_system", f"unsigned {kind} from system {src} ignored")
                    continue  # e.g. a telemetry radio's RADIO_STATUS: not the vehicle, not an attack
                # a vehicle with signing on signs everything it sends, HEARTBEAT included
                self.reject("unsigned_rejected", f"unsigned {kind} from system {src} on {where}")
                continue
            self._discover(checked, kind, where)
            if src != self.target_system:
                self.reject("other_system", f"{kind} from system {src} ignored")
                continue
            self.counters.frames_in += 1
            self.tlog.record(bytes(checked.get_msgbuf()))
            if comp == self.target_component:
                self.transport.set_peer(source)  # only the autopilot (signed, with signing) moves it
            self.state.note_frame()
            if kind == "LOCAL_POSITION_NED":
                self.state.note_position_source(where)
            self._handle(checked, kind)
            for callback in self._listeners:
                try:
                    callback(checked)
                except Exception:  # a listener bug must not break the link
                    log.exception("mavlink listener failed on %s", kind)
        self._changed.set()

    def _checked(self, msg: Any, where: str) -> Any | None:
        """``msg`` if it is a valid MAVLink 2 frame of a known message (CRC and signature checked),
        else None (counted)."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "signature" in reason.lower():
                self.reject("unsigned_rejected", f"unsigned or badly signed frame from {where}: {reason}")
            else:
                self.reject("bad_frames", f"bad frame from {where}: {reason}")
            return None
        if kind.startswith("UNKNOWN"):  # UDP path: pymavlink checked neither CRC nor signature
            checked = check_extra(self._mav, msg)
            if checked is None:
                self.reject("unknown_frames", f"{kind} from {where} (message id unknown) ignored")
                return None
            if isinstance(checked, str):
                counter = "unsigned_rejected" if "signature" in checked else "bad_frames"
                self.reject(counter, f"frame from {where}: {checked}")
                return None
            msg, kind = checked, checked.get_type()
        if msg.get_msgbuf()[:1] != b"\xfd":
            self.reject("bad_frames", f"MAVLink 1 {kind} from {where} ignored")
            return None
        return msg

    def _discover(self, msg: Any, kind: str, where: str) -> None:
        """Without a target yet: adopt the first autopilot heard (or the first position sender)."""
        if self.target_system is not None:
            return
        signed_ok = self._mav.signing.secret_key is None or msg.get_signed()
        if kind == "HEARTBEAT":
            self._maybe_adopt(msg, where)
        elif kind == "LOCAL_POSITION_NED" and self.discover_from_position and signed_ok:
            self.target_system = msg.get_srcSystem()
            log.info(
                "following system %d (LOCAL_POSITION_NED; no autopilot HEARTBEAT seen)", self.target_system
            )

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

    def reject(self, counter: str, detail: str) -> None:
        """Count a rejected input; log the first one of each kind and then every 100th."""
        n = getattr(self.counters, counter) + 1
        setattr(self.counters, counter, n)
        if n == 1 or n % 100 == 0:
            level = logging.INFO if counter in ("other_system", "unknown_frames") else logging.WARNING
            log.log(level, "mavlink input ignored (%s #%d): %s", counter, n, detail)

    def _handle(self, msg: Any, kind: str) -> None:
        if kind == "COMMAND_ACK":
            self.on_command_ack(msg)
        else:
            self.state.update(
                msg, kind, target_component=self.target_component, own_system=self.source_system
            )

    async def wait_for(self, predicate: Callable[[VehicleState], bool], timeout_s: float) -> bool:
        """Wait until ``predicate(state)`` is true (re-checked on every received frame batch)."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self.state):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._changed.clear()
            with contextlib.suppress(TimeoutError):  # asyncio.timeout: a cancel is never lost (not wait_for)
                async with asyncio.timeout(min(remaining, 0.25)):
                    await self._changed.wait()
        return True

    # --- diagnostics -----------------------------------------------------------------------
    def silence_reason(self) -> str:
        """Why the vehicle is not usable yet, naming what *was* heard, e.g. ``no HEARTBEAT from
        system 1 (heard system 4, autopilot PX4): pass --target-system 4``."""
        st, target = self.state, self.target_system
        heartbeat = st.heartbeat_age_s() < HEARTBEAT_FRESH_S
        if target is not None and heartbeat and not self.transport.down:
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
                return text + f" (heard {heard}): pass --target-system {autopilots[0].sysid}"
        elif target is not None:
            text = f"HEARTBEAT from system {target} stopped"
        else:
            text = "no autopilot HEARTBEAT (component 1, autopilot set, a vehicle type)"
        details = [s.describe() for s in others]
        rejected = self.counters.unsigned_rejected
        if rejected:
            details.append(f"{rejected} frame(s) rejected by MAVLink signing: check --signing-key")
        error = self.transport.stream_error
        if error:
            details.append(error)
        if not self.systems and not rejected and not error:
            details.append("nothing received")
        return f"{text} on {self.endpoint}" + (f" ({'; '.join(details)})" if details else "")
