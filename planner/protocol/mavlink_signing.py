"""MAVLink 2 codec on top of pymavlink, shared by the planner's link and the simulated vehicle:
signing that checks the signature before the replay window, a parser reset per UDP datagram, a
stream framer for TCP and serial links, and messages newer than pymavlink's dialect (EVENT).

pymavlink's own ``check_signature`` stores a stream's timestamp *before* it verifies the hash, so one
forged frame with a far-future timestamp would lock the genuine sender out; and its parser keeps a
partial frame across calls, so a truncated datagram would swallow the start of the next one. On a
byte stream (TCP, serial) a partial frame *must* be kept across reads; ``StreamParser`` does that and
resynchronises one byte at a time after garbage, so a corrupt frame never swallows the next one.

pymavlink returns a message id it does not know (``MAVLink_unknown``) *without* checking its CRC or
its signature; ``check_extra`` does both for the ids in ``EXTRA_CRCS`` (EVENT, id 410, which PX4
v1.16 uses for its user messages), so such a frame is as trustworthy as any other.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

#: Message ids PX4 accepts without a valid signature when signing is enabled.
UNSIGNED_ALLOWED = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink2.MAVLINK_MSG_ID_RADIO_STATUS,
        mavlink2.MAVLINK_MSG_ID_ADSB_VEHICLE,
        mavlink2.MAVLINK_MSG_ID_COLLISION,
    }
)
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01, the MAVLink signing timestamp epoch
NEW_STREAM_MAX_AGE = 60 * 100_000  # a new stream may start at most one minute in the past


def signing_timestamp_now() -> int:
    """Current MAVLink signing timestamp (10 microsecond units since 2015-01-01)."""
    return int(max(0.0, time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def setup_signing(mav: Any, key: bytes, link_id: int = 0) -> None:
    """Sign outgoing frames; accept incoming ones only with a valid signature (replays rejected),
    except ``UNSIGNED_ALLOWED`` message types."""
    if len(key) != 32:
        raise ValueError(f"MAVLink 2 signing key has {len(key)} bytes, expected 32")
    s = mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.link_id = link_id
    s.timestamp = signing_timestamp_now()
    s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED

    def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        stream = (msgbuf[-13], src_system, src_component)
        last = s.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # replayed or reordered
        if last is None and timestamp + NEW_STREAM_MAX_AGE < s.timestamp:
            return False
        s.stream_timestamps[stream] = timestamp
        s.timestamp = max(s.timestamp, timestamp)
        return True

    mav.check_signature = check_signature


def reset_parser(mav: Any) -> None:
    """Forget any partial frame: a UDP datagram holds whole frames, never half of one."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False


def parse_datagram(mav: Any, data: bytes) -> list[Any]:
    """Every message pymavlink finds in one datagram (``BAD_DATA`` entries included), parser reset
    before and after. Raises whatever pymavlink raises on hostile input; callers count it."""
    reset_parser(mav)
    out: list[Any] = []
    try:
        msg = mav.parse_char(data)
        for _ in range(len(data) + 1):
            if msg is None:
                break
            out.append(msg)
            msg = mav.parse_char(b"")
    finally:
        reset_parser(mav)
    return out


# --- messages newer than pymavlink's common dialect -----------------------------------------------

MAVLINK_MSG_ID_EVENT = 410
#: CRC_EXTRA of messages pymavlink 2.4.50 cannot decode, computed from common.xml (the seed is the
#: message name and its fields in wire order: EVENT = u32 id, u32 event_time_boot_ms, u16 sequence,
#: u8 destination_component, u8 destination_system, u8 log_levels, u8[40] arguments).
EXTRA_CRCS = {MAVLINK_MSG_ID_EVENT: 160}
EXTRA_LENGTHS = {MAVLINK_MSG_ID_EVENT: 53}
_V2_HEADER = struct.Struct("<BBBBBBBHB")  # magic len incompat compat seq sys comp msgid(24 bit)
MAVLINK_IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13


def _x25(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@dataclass(frozen=True)
class RawMessage:
    """A checked MAVLink 2 frame of an id pymavlink does not decode (payload zero-padded)."""

    msg_id: int
    src_system: int
    src_component: int
    payload: bytes
    signed: bool
    msgbuf: bytes

    def get_type(self) -> str:
        return "EVENT" if self.msg_id == MAVLINK_MSG_ID_EVENT else f"RAW_{self.msg_id}"

    def get_srcSystem(self) -> int:  # noqa: N802 (pymavlink's spelling)
        return self.src_system

    def get_srcComponent(self) -> int:  # noqa: N802
        return self.src_component

    def get_msgId(self) -> int:  # noqa: N802
        return self.msg_id

    def get_msgbuf(self) -> bytes:
        return self.msgbuf

    def get_signed(self) -> bool:
        return self.signed


def header_v2(buf: bytes) -> tuple[int, int, int, int] | None:
    """``(msg_id, src_system, src_component, incompat_flags)`` of a MAVLink 2 frame, else None."""
    if len(buf) < 10 or buf[0] != 0xFD:
        return None
    _, _, incompat, _, _, sysid, compid, id_low, id_high = _V2_HEADER.unpack_from(buf)
    return id_low | (id_high << 16), sysid, compid, incompat


def check_extra(mav: Any, msg: Any) -> RawMessage | str | None:
    """Check a ``MAVLink_unknown`` whose id is in ``EXTRA_CRCS`` the way pymavlink checks known ones:
    CRC first, then (with signing) the signature through ``mav.check_signature`` (replay window
    included). Returns the message, a rejection reason (``"... signature ..."`` for signing), or None
    when the id is unknown here too (nothing can be checked)."""
    buf = bytes(msg.get_msgbuf())
    head = header_v2(buf)
    if head is None:
        return None
    msg_id, sysid, compid, incompat = head
    crc_extra = EXTRA_CRCS.get(msg_id)
    if crc_extra is None:
        return None
    signed = bool(incompat & MAVLINK_IFLAG_SIGNED)
    sig_len = SIGNATURE_LEN if signed else 0
    length = buf[1]
    if len(buf) != 10 + length + 2 + sig_len:
        return f"bad length of message {msg_id}"
    crc = int.from_bytes(buf[10 + length : 12 + length], "little")
    if crc != _x25(buf[1 : 10 + length] + bytes([crc_extra])):
        return f"invalid MAVLink CRC in message {msg_id}"
    s = mav.signing
    if s.secret_key is not None:
        ok = signed and mav.check_signature(bytearray(buf), sysid, compid)
        if not ok and not (s.allow_unsigned_callback and s.allow_unsigned_callback(mav, msg_id)):
            return f"invalid signature on message {msg_id}"
    payload = buf[10 : 10 + length].ljust(EXTRA_LENGTHS.get(msg_id, length), b"\0")
    return RawMessage(msg_id, sysid, compid, payload, signed, buf)


@dataclass(frozen=True)
class Event:
    """EVENT (410): PX4's user-facing messages since v1.13 (the text lives in the event metadata,
    keyed by ``event_id``; the log levels are external (low nibble) and internal (high nibble))."""

    event_id: int
    time_boot_ms: int
    sequence: int
    destination_component: int
    destination_system: int
    log_levels: int
    arguments: bytes

    @property
    def external_level(self) -> int:
        return self.log_levels & 0x0F

    @property
    def internal_level(self) -> int:
        return self.log_levels >> 4


EVENT_LEVELS = ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug", "protocol")
_EVENT = struct.Struct("<IIHBBB40s")


def decode_event(msg: Any) -> Event:
    """An EVENT from a ``RawMessage`` (hand decoded) or from a pymavlink ``MAVLink_event_message``."""
    if isinstance(msg, RawMessage):
        return Event(*_EVENT.unpack(msg.payload[: _EVENT.size]))
    return Event(
        int(msg.id),
        int(msg.event_time_boot_ms),
        int(msg.sequence),
        int(msg.destination_component),
        int(msg.destination_system),
        int(msg.log_levels),
        bytes(msg.arguments),
    )


def pack_event_frame(event: Event, seq: int, src_system: int, src_component: int) -> bytes:
    """An unsigned MAVLink 2 EVENT frame built by hand (pymavlink's dialect lacks the message);
    trailing zero bytes of the payload are truncated as MAVLink 2 requires."""
    payload = (
        _EVENT.pack(
            event.event_id,
            event.time_boot_ms,
            event.sequence,
            event.destination_component,
            event.destination_system,
            event.log_levels,
            event.arguments,
        ).rstrip(b"\0")
        or b"\0"
    )
    head = bytes([0xFD, len(payload), 0, 0, seq & 0xFF, src_system, src_component]) + (
        MAVLINK_MSG_ID_EVENT.to_bytes(3, "little")
    )
    crc = _x25(head[1:] + payload + bytes([EXTRA_CRCS[MAVLINK_MSG_ID_EVENT]]))
    return head + payload + crc.to_bytes(2, "little")


# --- byte streams (TCP, serial) -----------------------------------------------------------------

MAX_FRAME_LEN = 10 + 255 + 2 + SIGNATURE_LEN


class StreamParser:
    """MAVLink frames out of a byte stream: a partial frame is kept across reads, garbage is skipped
    and a frame that fails its CRC loses only its first byte (then the search for the next start
    byte goes on inside it), so corruption never hides the frame after it. Each candidate frame goes
    through ``parse_datagram`` once: the same CRC, signature and replay-window checks as UDP.

    ``feed`` returns decoded messages, ``RawMessage``s (ids of ``EXTRA_CRCS``) and ``BAD_DATA``
    entries for frames refused by the signing policy (those are whole, genuine-looking frames);
    ``bad_frames`` counts resynchronisations, ``garbage_bytes`` the bytes skipped."""

    def __init__(self, mav: Any) -> None:
        self.mav = mav
        self.buf = bytearray()
        self.bad_frames = 0
        self.garbage_bytes = 0
        self._in_sync = True

    def _skip(self, n: int) -> None:
        if self._in_sync:
            self.bad_frames += 1
            self._in_sync = False
        self.garbage_bytes += n
        del self.buf[:n]

    def feed(self, data: bytes) -> list[Any]:
        self.buf += data
        out: list[Any] = []
        buf = self.buf
        while buf:
            starts = [i for i in (buf.find(b"\xfd"), buf.find(b"\xfe")) if i >= 0]
            if not starts:
                self._skip(len(buf))
                break
            if min(starts) > 0:
                self._skip(min(starts))
            if len(buf) < 3:
                break
            if buf[0] == 0xFD:
                if buf[2] & ~MAVLINK_IFLAG_SIGNED:
                    self._skip(1)  # unknown incompatibility flag: not a frame we can read
                    continue
                total = 12 + buf[1] + (SIGNATURE_LEN if buf[2] & MAVLINK_IFLAG_SIGNED else 0)
            else:
                total = 8 + buf[1]
            if len(buf) < total:
                break
            frame = bytes(buf[:total])
            item, consume = self._check(frame, buf[total] if len(buf) > total else None)
            if consume is None:
                break  # an unverifiable frame at the end of the data: wait for the next byte
            if not consume:
                self._skip(1)
                continue
            del buf[:total]
            self._in_sync = True
            if item is not None:
                out.append(item)
        return out

    def _check(self, frame: bytes, next_byte: int | None) -> tuple[Any, bool | None]:
        try:
            msgs = parse_datagram(self.mav, frame)
        except Exception:  # hostile input; treat as a bad frame
            return None, False
        if len(msgs) != 1:
            return None, False
        msg = msgs[0]
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", "")).lower()
            return (msg, True) if "signature" in reason else (None, False)
        if kind.startswith("UNKNOWN"):
            checked = check_extra(self.mav, msg)
            if isinstance(checked, RawMessage):
                return checked, True
            if isinstance(checked, str):
                return (_Refused(checked), True) if "signature" in checked else (None, False)
            # an id nobody here knows: no CRC to check; keep it only if a frame start follows
            if next_byte is None:
                return None, None
            return None, next_byte in (0xFD, 0xFE)
        return msg, True


class _Refused:
    """A ``BAD_DATA``-like entry for a checked frame the signing policy refused."""

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def get_type(self) -> str:
        return "BAD_DATA"
