"""UDP MAVLink 2 endpoint of the simulated vehicle (asyncio datagram protocol + pymavlink codec).

Every datagram is parsed on its own (parser state reset first, robust parsing on), so garbage, a
truncated frame or a bad CRC in one datagram can never spill into the next one. Parse failures are
counted, never raised. With a signing key, outgoing frames are signed and incoming frames without a
valid signature are rejected, except the message types PX4 also lets through unsigned.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import cast

from pymavlink.dialects.v20 import common as mavlink

from planner.protocol.mavlink_signing import (
    UNSIGNED_ALLOWED,
    parse_datagram,
    setup_signing,
)

log = logging.getLogger("radarnav.sim")

Address = tuple[str, int]
MessageHandler = Callable[[mavlink.MAVLink_message, Address], None]

PEER_TIMEOUT_S = 10.0
MAX_PEERS = 8


class LinkCounters:
    """What the link saw (for tests and diagnostics)."""

    def __init__(self) -> None:
        self.datagrams = 0
        self.frames = 0
        self.bad_frames = 0
        self.rejected_frames = 0
        self.ignored_frames = 0
        self.dropped_datagrams = 0


class MavlinkUdpLink(asyncio.DatagramProtocol):
    """One UDP socket speaking MAVLink 2 for one system/component."""

    def __init__(
        self,
        sysid: int,
        compid: int,
        on_message: MessageHandler,
        *,
        signing_key: bytes | None = None,
        signing_link_id: int = 0,
        accept_mavlink1: bool = False,
        accepting: Callable[[], bool] = lambda: True,
    ) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.on_message = on_message
        self.accept_mavlink1 = accept_mavlink1
        self.accepting = accepting
        self.counters = LinkCounters()
        self.transport: asyncio.DatagramTransport | None = None
        self._peers: dict[Address, float] = {}
        if signing_key is not None:
            self._setup_signing(signing_key, signing_link_id)

    def _setup_signing(self, key: bytes, link_id: int) -> None:
        setup_signing(self.mav, key, link_id)

    @property
    def signing_enabled(self) -> bool:
        """True when a signing key is set."""
        return self.mav.signing.secret_key is not None

    # ------------------------------------------------------------------ asyncio protocol

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        """Keep the transport."""
        self.transport = cast(asyncio.DatagramTransport, transport)

    def connection_lost(self, exc: Exception | None) -> None:
        """Forget the transport."""
        self.transport = None

    def error_received(self, exc: Exception) -> None:
        """ICMP errors (nobody listening at a destination) are expected; ignore them."""
        log.debug("UDP error: %s", exc)

    def datagram_received(self, data: bytes, addr: tuple[str | object, int]) -> None:
        """Parse one datagram and hand every accepted message to the handler."""
        self.counters.datagrams += 1
        if not self.accepting():
            self.counters.dropped_datagrams += 1
            return
        address: Address = (str(addr[0]), int(addr[1]))
        for msg in self.parse_datagram(data):
            self._remember_peer(address)
            try:
                self.on_message(msg, address)
            except Exception:  # a handler bug must not kill the link
                log.exception("error handling %s from %s", msg.get_type(), address)

    # ------------------------------------------------------------------ parsing

    def parse_datagram(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """All acceptable messages in ``data``; everything else is counted and dropped."""
        accepted: list[mavlink.MAVLink_message] = []
        try:
            msgs = parse_datagram(self.mav, data)
        except Exception as exc:  # pymavlink raises more than MAVError on hostile input
            self.counters.bad_frames += 1
            log.debug("unparsable datagram (%d bytes): %s", len(data), exc)
            return accepted
        for msg in msgs:
            self._classify(msg, accepted)
        return accepted

    def _classify(self, msg: mavlink.MAVLink_message, accepted: list[mavlink.MAVLink_message]) -> None:
        if msg.get_type() == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "signature" in reason.lower():
                self.counters.rejected_frames += 1
                log.debug("rejected frame: %s", reason)
            else:
                self.counters.bad_frames += 1
            return
        buf = msg.get_msgbuf()
        if buf[:1] != b"\xfd" and not self.accept_mavlink1:
            self.counters.ignored_frames += 1
            return
        if buf[:1] != b"\xfd" and self.signing_enabled and msg.get_msgId() not in UNSIGNED_ALLOWED:
            self.counters.rejected_frames += 1  # MAVLink 1 cannot be signed
            return
        if msg.get_type().startswith("UNKNOWN") or msg.get_msgId() < 0:
            self.counters.ignored_frames += 1
            return
        self.counters.frames += 1
        accepted.append(msg)

    # ------------------------------------------------------------------ peers and sending

    def _remember_peer(self, addr: Address) -> None:
        now = time.monotonic()
        self._peers[addr] = now
        if len(self._peers) > MAX_PEERS:
            oldest = min(self._peers, key=lambda a: self._peers[a])
            del self._peers[oldest]

    def peers(self) -> list[Address]:
        """Addresses heard from in the last ``PEER_TIMEOUT_S`` wall seconds."""
        now = time.monotonic()
        for addr in [a for a, t in self._peers.items() if now - t > PEER_TIMEOUT_S]:
            del self._peers[addr]
        return list(self._peers)

    def send(self, msg: mavlink.MAVLink_message, destinations: list[Address]) -> None:
        """Encode ``msg`` once (signed if enabled) and send it to every destination."""
        if self.transport is None or not destinations:
            return
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        for addr in destinations:
            self.transport.sendto(buf, addr)
