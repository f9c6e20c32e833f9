"""MAVLink 2 over UDP datagrams with pymavlink: signing that checks the signature before the replay
window, and a parser reset per datagram. Shared by the planner's link and the simulated vehicle.

pymavlink's own ``check_signature`` stores a stream's timestamp *before* it verifies the hash, so one
forged frame with a far-future timestamp would lock the genuine sender out; and its parser keeps a
partial frame across calls, so a truncated datagram would swallow the start of the next one.
"""

from __future__ import annotations

import hashlib
import hmac
import time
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
