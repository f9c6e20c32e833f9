"""The byte transports of the MAVLink link (docs/interfaces.md §2): UDP, TCP client or server, serial.

* ``udpin:HOST:PORT`` listens there and sends to ``peer``, the address that sent the target system's
  last valid frame, and to any other address its autopilot was heard from in the last 2 s
  (``_also_heard``); ``udpout:HOST:PORT`` sends there and reads the replies.
* ``tcp:HOST:PORT`` connects to a TCP server (mavlink-router, a SITL) and reconnects with back-off
  0.5 -> 5 s when it drops; ``tcpin:HOST:PORT`` listens for TCP clients and sends to the one that sent
  the target's last valid frame (and, like udpin, to any other client it was heard from in 2 s);
  ``serial:DEVICE[:BAUD]`` opens a UART (raw 8N1) and reopens it if it disappears.
* UDP: every datagram goes to ``FrameSink.on_datagram`` on its own. TCP and serial are byte streams:
  each stream's ``StreamParser`` keeps a partial frame across reads and resynchronises after garbage;
  its messages go to ``FrameSink.on_messages``.

The transport knows nothing of MAVLink messages beyond framing; the link (the ``FrameSink``)
decides which frames count and which source becomes the peer (``set_peer``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from typing import Any, Protocol

from planner.protocol.endpoints import Endpoint
from planner.protocol.mavlink_signing import StreamParser
from planner.service.serial_port import FdStream, open_serial
from planner.service.vehicle_state import SOURCE_QUIET_S

log = logging.getLogger("radarnav.mavlink")

RECONNECT_MIN_S, RECONNECT_MAX_S = 0.5, 5.0
TCP_CONNECT_TIMEOUT_S = 5.0
STREAM_MAX_BUFFER = 64 * 1024


class LinkError(RuntimeError):
    """The link could not be opened (the message names the option and the endpoint)."""


class FrameSink(Protocol):
    """What the transport hands its input to (the MAVLink link)."""

    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None: ...

    def on_messages(self, msgs: list[Any], source: Any, where: str) -> None: ...

    def reject(self, counter: str, detail: str) -> None: ...

    def reconnected(self) -> None: ...


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, sink: FrameSink) -> None:
        self.sink = sink

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.sink.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable while the peer is down
        log.debug("udp error: %s", exc)


class Stream:
    """One byte stream of the link (a TCP connection or the serial port), with its own parser."""

    def __init__(self, transport: Transport, name: str) -> None:
        self.owner = transport
        self.name = name
        self.parser = StreamParser(transport.mav)
        self.closed = False

    def write(self, frame: bytes) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        self.closed = True

    def feed(self, data: bytes) -> None:
        sink = self.owner.sink
        bad0 = self.parser.bad_frames
        msgs = self.parser.feed(data)
        for _ in range(self.parser.bad_frames - bad0):
            sink.reject("bad_frames", f"corrupt bytes on {self.name} (resynchronised)")
        sink.on_messages(msgs, self, self.name)


class _TcpStream(Stream, asyncio.Protocol):
    def __init__(self, transport: Transport, name: str) -> None:
        Stream.__init__(self, transport, name)
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        peer = transport.get_extra_info("peername")
        if self.owner.endpoint.mode == "tcpin" and peer:
            self.name = f"tcp client {peer[0]}:{peer[1]}"
        self.owner.stream_up(self)

    def data_received(self, data: bytes) -> None:
        self.feed(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed = True
        self.owner.stream_down(self, exc)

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


class _SerialStream(Stream):
    def __init__(self, transport: Transport, name: str, fd: int) -> None:
        super().__init__(transport, name)
        self.port = FdStream(fd, self.feed, self._lost, STREAM_MAX_BUFFER)

    def _lost(self, exc: Exception | None) -> None:
        self.closed = True
        self.owner.stream_down(self, exc)

    def write(self, frame: bytes) -> bool:
        return not self.closed and self.port.write(frame)

    def close(self) -> None:
        self.closed = True
        self.port.close()


class Transport:
    """The open endpoint of one link: sockets or streams, the current peer, reconnects."""

    def __init__(self, endpoint: Endpoint, mav: Any, sink: FrameSink) -> None:
        self.endpoint = endpoint
        self.mav = mav  # the link's pymavlink codec (stream parsers share its signing state)
        self.sink = sink
        self.peer: tuple[str, int] | None = None  # UDP: where frames go (and ``_also_heard``)
        #: udpin / tcpin: when each source (address, stream) last sent a valid frame of the target's
        #: autopilot (``write``)
        self._heard: dict[Any, float] = {}
        self.stream_error: str | None = None  # why the last stream went down, while it is down
        self._udp: asyncio.DatagramTransport | None = None
        self._server: asyncio.AbstractServer | None = None
        self._streams: list[Stream] = []
        self._stream_peer: Stream | None = None
        self._reconnect_task: asyncio.Task[None] | None = None
        self._closing = False

    @property
    def down(self) -> bool:
        """A stream endpoint with no open stream."""
        return self.endpoint.is_stream and not any(not s.closed for s in self._streams)

    async def open(self) -> None:
        """Bind / connect / open the endpoint; ``LinkError`` (one line, naming it) if that fails."""
        loop = asyncio.get_running_loop()
        ep = self.endpoint
        what = f"{ep.option} {str(ep)!r}"
        try:
            if ep.mode in ("udpin", "udpout"):
                local = (ep.host, ep.port) if ep.mode == "udpin" else ("0.0.0.0", 0)
                self._udp, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self.sink), local_addr=local
                )
                if ep.mode == "udpout":
                    self.peer = (ep.host, ep.port)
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

    async def _connect_tcp(self) -> None:
        ep = self.endpoint
        loop = asyncio.get_running_loop()
        async with asyncio.timeout(TCP_CONNECT_TIMEOUT_S):  # not wait_for: it can lose a cancel (3.11)
            await loop.create_connection(
                lambda: _TcpStream(self, f"tcp:{ep.host}:{ep.port}"), ep.host, ep.port
            )

    def _open_serial(self) -> None:
        ep = self.endpoint
        try:
            fd = open_serial(ep.device, ep.baud)
        except FileNotFoundError:
            raise OSError(2, f"serial device {ep.device} does not exist") from None
        except PermissionError:
            raise OSError(13, f"no permission to open {ep.device} (is the user in group dialout?)") from None
        self.stream_up(_SerialStream(self, str(ep), fd))

    async def close(self) -> None:
        self._closing = True
        if self._reconnect_task is not None:
            self._reconnect_task.cancel()
            await asyncio.gather(self._reconnect_task, return_exceptions=True)
        if self._udp:
            self._udp.close()
        for s in list(self._streams):
            s.close()
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                async with asyncio.timeout(2.0):
                    await self._server.wait_closed()

    # --- peers and frames out --------------------------------------------------------------
    def set_peer(self, source: Any) -> None:
        """``source`` (a UDP address or a stream) sent the target's last valid frame: send there."""
        if self.endpoint.mode == "udpin":
            self.peer = source
        elif self.endpoint.mode == "tcpin" and isinstance(source, Stream):
            self._stream_peer = source
        else:
            return
        now = time.monotonic()
        if source not in self._heard:  # a new source (rare): forget the silent ones, so the table stays small
            self._heard = {a: t for a, t in self._heard.items() if now - t <= SOURCE_QUIET_S}
        self._heard[source] = now

    def ready(self) -> bool | None:
        """Can a frame go out now: True; False if the stream is down (a drop); None while a UDP link
        has no peer yet (nothing to count)."""
        if self.endpoint.is_stream:
            stream = self._stream_peer
            return stream is not None and not stream.closed
        return None if self._udp is None or self.peer is None else True

    def write(self, frame: bytes) -> bool:
        """Send one frame (after ``ready()``); False if the stream is too far behind (dropped)."""
        if self.endpoint.is_stream:
            stream = self._stream_peer
            if stream is None:
                return False
            for other in self._also_heard(stream):
                if not other.closed:
                    other.write(frame)
            return stream.write(frame)
        if self._udp is None or self.peer is None:
            return False
        for addr in [self.peer, *self._also_heard(self.peer)]:
            self._udp.sendto(frame, addr)
        return True

    def _also_heard(self, peer: Any) -> list[Any]:
        """The other sources (UDP addresses, tcpin clients) the target's autopilot was heard from
        within ``SOURCE_QUIET_S``: a frame goes to them too, as a MAVLink router sends to every
        endpoint it has heard. Without signing a second sender claiming the vehicle's identity (a
        spoofer, or two routes to one vehicle) moves the peer back and forth; sending to both keeps
        the daemon's commands (the Hold after a contested position above all) reaching the vehicle."""
        now = time.monotonic()
        return [a for a, t in self._heard.items() if a != peer and now - t <= SOURCE_QUIET_S]

    # --- streams (TCP, serial) -------------------------------------------------------------
    def stream_up(self, stream: Stream) -> None:
        self._streams.append(stream)
        if self._stream_peer is None or self._stream_peer.closed:
            self._stream_peer = stream
        self.stream_error = None
        log.info("mavlink %s connected", stream.name)

    def stream_down(self, stream: Stream, exc: Exception | None) -> None:
        if stream in self._streams:
            self._streams.remove(stream)
        if self._stream_peer is stream:
            self._stream_peer = self._streams[-1] if self._streams else None
        if self._closing:
            return
        reason = (getattr(exc, "strerror", None) or str(exc)) if exc else "closed by the other end"
        self.stream_error = f"{stream.name} lost ({reason})"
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
                    self.stream_error = f"{self.endpoint} down ({reason}; retrying every {delay:g} s)"
                    if tries == 1 or tries % 10 == 0:
                        log.warning(
                            "mavlink %s: reconnect attempt %d failed: %s", self.endpoint, tries, reason
                        )
                    delay = min(delay * 2, RECONNECT_MAX_S)
                    continue
                self.sink.reconnected()
                log.info("mavlink %s: reconnected after %d attempt(s)", self.endpoint, tries)
                return
        finally:
            self._reconnect_task = None
