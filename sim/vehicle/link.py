"""MAVLink 2 endpoints of the simulated vehicle (asyncio + pymavlink codec): one UDP socket, and
optionally a TCP server and a serial port (a real device, or a pseudo-terminal it creates).

Every datagram is parsed on its own (parser state reset first, robust parsing on), so garbage, a
truncated frame or a bad CRC in one datagram can never spill into the next one. TCP connections and
the serial port are byte streams: a ``StreamParser`` per stream keeps partial frames across reads
and resynchronises after garbage. Parse failures are counted, never raised. With a signing key,
outgoing frames are signed and incoming frames without a valid signature are rejected, except the
message types PX4 also lets through unsigned. Stream peers get all telemetry, like a UART of PX4.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
from collections.abc import Callable
from typing import Any, cast

from pymavlink.dialects.v20 import common as mavlink

from planner.protocol.mavlink_signing import (
    UNSIGNED_ALLOWED,
    StreamParser,
    parse_datagram,
    setup_signing,
)
from planner.service.serial_port import FdStream, open_pty, open_serial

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
        self._streams: dict[Address, _VehicleStream] = {}
        self._server: asyncio.AbstractServer | None = None
        self._serial: tuple[str, int] | None = None  # (device or "pty", baud)
        self._pty_slave: int | None = None
        self._serial_task: asyncio.Task[None] | None = None
        self.tcp_port: int | None = None
        self.serial_path: str | None = None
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
        if not isinstance(msg, mavlink.MAVLink_message):  # a checked frame of an id we do not decode
            self.counters.ignored_frames += 1
            return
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
        """UDP addresses heard from in the last ``PEER_TIMEOUT_S`` wall seconds, and every open
        stream (TCP client, serial port)."""
        now = time.monotonic()
        for addr in [
            a for a, t in self._peers.items() if now - t > PEER_TIMEOUT_S and a not in self._streams
        ]:
            del self._peers[addr]
        return list(self._peers) + [a for a in self._streams if a not in self._peers]

    def send(self, msg: mavlink.MAVLink_message, destinations: list[Address]) -> None:
        """Encode ``msg`` once (signed if enabled) and send it to every destination."""
        if not destinations:
            return
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        for addr in destinations:
            stream = self._streams.get(addr)
            if stream is not None:
                stream.write(bytes(buf))
            elif self.transport is not None:
                self.transport.sendto(buf, addr)

    # ------------------------------------------------------------------ streams (TCP, serial)

    async def start_streams(
        self,
        tcp_host: str | None = None,
        tcp_port: int | None = None,
        serial_device: str | None = None,
        serial_baud: int = 57600,
    ) -> None:
        """Listen for TCP clients on ``tcp_host:tcp_port`` (0 = a free port, see ``tcp_port``) and/or
        open ``serial_device`` (``"pty"``: create a pseudo-terminal; its path is ``serial_path``)."""
        if tcp_port is not None:
            loop = asyncio.get_running_loop()
            try:
                self._server = await loop.create_server(
                    lambda: _TcpClient(self), tcp_host or "0.0.0.0", tcp_port
                )
            except OSError as exc:
                raise OSError(exc.errno, f"TCP {tcp_host}:{tcp_port}: {exc.strerror or exc}") from None
            self.tcp_port = int(self._server.sockets[0].getsockname()[1])
        if serial_device is not None:
            self._serial = (serial_device, serial_baud)
            try:
                self._open_serial()
            except (OSError, ValueError) as exc:
                reason = getattr(exc, "strerror", None) or str(exc)
                raise OSError(getattr(exc, "errno", None), f"serial {serial_device}: {reason}") from None

    def _open_serial(self) -> None:
        assert self._serial is not None
        device, baud = self._serial
        if device == "pty":
            master, self._pty_slave, self.serial_path = open_pty()
            fd = master
        else:
            fd, self.serial_path = open_serial(device, baud), device
        addr: Address = (f"serial:{self.serial_path}", 0)
        stream = _VehicleStream(self, addr)
        stream.port = FdStream(fd, stream.feed, lambda exc: self._serial_lost(addr, exc))
        self._streams[addr] = stream

    def _serial_lost(self, addr: Address, exc: Exception | None) -> None:
        self._streams.pop(addr, None)
        log.warning("serial %s lost: %s; reopening", addr[0], exc)
        if self._serial_task is None:
            self._serial_task = asyncio.get_running_loop().create_task(self._reopen_serial())

    async def _reopen_serial(self) -> None:
        try:
            while True:
                await asyncio.sleep(1.0)
                try:
                    self._open_serial()
                    log.info("serial %s reopened", self.serial_path)
                    return
                except OSError as exc:
                    log.debug("serial reopen failed: %s", exc)
        finally:
            self._serial_task = None

    def close_streams(self) -> None:
        """Close the TCP server, its clients and the serial port."""
        if self._serial_task is not None:
            self._serial_task.cancel()
        if self._server is not None:
            self._server.close()
            self._server = None
        for stream in list(self._streams.values()):
            stream.close()
        self._streams.clear()
        if self._pty_slave is not None:
            with contextlib.suppress(OSError):
                os.close(self._pty_slave)
            self._pty_slave = None

    def stream_received(self, addr: Address, msgs: list[Any]) -> None:
        """Hand the acceptable messages a stream produced to the handler (as ``datagram_received``)."""
        self.counters.datagrams += 1
        if not self.accepting():
            self.counters.dropped_datagrams += 1
            return
        accepted: list[mavlink.MAVLink_message] = []
        for msg in msgs:
            self._classify(msg, accepted)
        for msg in accepted:
            try:
                self.on_message(msg, addr)
            except Exception:  # a handler bug must not kill the link
                log.exception("error handling %s from %s", msg.get_type(), addr)


class _VehicleStream:
    """One TCP client or the serial port of the vehicle: a parser and a writer."""

    def __init__(self, link: MavlinkUdpLink, addr: Address) -> None:
        self.link = link
        self.addr = addr
        self.parser = StreamParser(link.mav)
        self.port: FdStream | None = None
        self.transport: asyncio.Transport | None = None

    def feed(self, data: bytes) -> None:
        bad0 = self.parser.bad_frames
        msgs = self.parser.feed(data)
        self.link.counters.bad_frames += self.parser.bad_frames - bad0
        self.link.stream_received(self.addr, msgs)

    def write(self, data: bytes) -> None:
        if self.port is not None:
            self.port.write(data)
        elif (
            self.transport is not None
            and not self.transport.is_closing()
            and self.transport.get_write_buffer_size() < 256 * 1024  # a stalled client loses frames
        ):
            self.transport.write(data)

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
        if self.transport is not None:
            self.transport.close()


class _TcpClient(asyncio.Protocol):
    def __init__(self, link: MavlinkUdpLink) -> None:
        self.link = link
        self.stream: _VehicleStream | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        host, port = transport.get_extra_info("peername")[:2]
        addr: Address = (f"tcp:{host}", int(port))
        self.stream = _VehicleStream(self.link, addr)
        self.stream.transport = cast(asyncio.Transport, transport)
        self.link._streams[addr] = self.stream
        log.info("TCP client %s:%d connected", host, port)

    def data_received(self, data: bytes) -> None:
        if self.stream is not None:
            self.stream.feed(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.stream is not None:
            self.link._streams.pop(self.stream.addr, None)
            log.info("TCP client %s:%d disconnected", self.stream.addr[0][4:], self.stream.addr[1])
