"""Helpers for the simulated-vehicle tests: a vehicle running in a background event loop,
and small synchronous pymavlink client utilities (real UDP sockets on 127.0.0.1, no mocks)."""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sim.vehicle import Vehicle, VehicleConfig
from sim.vehicle.flight import Flight
from sim.vehicle.offboard import OffboardSetpoint
from sim.vehicle.state import BlockedFn

CLIENT_SYSID = 250
CLIENT_COMPID = 190


def run_flight(f: Flight, seconds: float, t: float, sp: OffboardSetpoint | None, dt: float) -> float:
    """Step a socket-free ``Flight`` for ``seconds`` of sim time from ``t`` (``sp`` streamed at every
    step, as a companion would); returns the new time."""
    for _ in range(int(round(seconds / dt))):
        t += dt
        if sp is not None:
            f.on_setpoint(sp, t)
        f.step(dt, t)
    return t


def signed_config(remote_port: int, key: bytes) -> VehicleConfig:
    """A noise-free vehicle at speedup 3 on a free loopback port that signs and requires MAVLink 2
    signing with ``key``, sending to ``remote_port``. COM_DISARM_PRFLT is off: the signing tests keep
    it armed on the ground for seconds (10 s sim is 3.3 s wall here), and a disarm of its own would
    fail them, or, worse, pass one that waits for a signed disarm to be obeyed."""
    return VehicleConfig(
        position_noise=0.0,
        remote_port=remote_port,
        listen_host="127.0.0.1",
        listen_port=0,
        speedup=3.0,
        signing_key=key,
        disarm_preflight_s=-1.0,
    )


def wait_for(predicate: Callable[[], bool], timeout_s: float, what: str = "condition") -> None:
    """Poll ``predicate`` every 10 ms; ``AssertionError`` after ``timeout_s`` wall seconds."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.01)


class VehicleRunner:
    """Runs a :class:`Vehicle` in its own event loop on a background thread (for synchronous tests)."""

    def __init__(self, config: VehicleConfig, is_blocked: BlockedFn | None = None) -> None:
        self.config = config
        self.is_blocked = is_blocked
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._main, name="vehicle-loop", daemon=True)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self.vehicle: Vehicle | None = None
        self.error: BaseException | None = None

    def _main(self) -> None:
        try:
            asyncio.run(self._amain())
        except BaseException as exc:  # surfaced by __enter__/__exit__
            self.error = exc
            self._started.set()

    async def _amain(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self.vehicle = Vehicle(self.config, is_blocked=self.is_blocked)
        await self.vehicle.start()
        self._started.set()
        await self._stop.wait()
        await self.vehicle.stop()

    def __enter__(self) -> VehicleRunner:
        self._thread.start()
        if not self._started.wait(10.0) or self.error is not None or self.vehicle is None:
            raise RuntimeError(f"vehicle did not start: {self.error!r}")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10.0)

    @property
    def v(self) -> Vehicle:
        """The running vehicle."""
        assert self.vehicle is not None
        return self.vehicle

    def call(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn()`` on the vehicle's loop thread and return its result."""
        assert self._loop is not None

        async def run() -> Any:
            return fn()

        return asyncio.run_coroutine_threadsafe(run(), self._loop).result(10.0)


BACKLOG_TYPES = frozenset({"STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE", "PING", "AUTOPILOT_VERSION"})


class MavClient:
    """A pymavlink ``udpin`` connection read continuously by a background thread.

    Reading all the time keeps the kernel's UDP buffer from overflowing (and dropping replies)
    while a test is busy elsewhere. One-off replies (``BACKLOG_TYPES``) are kept until read, so a
    STATUSTEXT or ACK that arrived before ``recv`` was called is still found; periodic telemetry is
    only matched if it arrived after the ``recv`` call began (a stale HEARTBEAT never answers).
    """

    def __init__(self, port: int, signing_key: bytes | None = None, sysid: int = CLIENT_SYSID) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=CLIENT_COMPID, dialect="common"
        )
        self.backlog: list[Any] = []
        self.fresh: deque[tuple[float, Any]] = deque(maxlen=5000)
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, name="mav-client", daemon=True)
        self._reader.start()
        if self.recv("HEARTBEAT", 10.0) is None:
            self.close()
            raise AssertionError(f"no HEARTBEAT on port {port}")
        # after the first frame: mavutil has switched itself to MAVLink 2 (a new MAVLink object)
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)

    @property
    def mav(self) -> Any:
        """The connection's current pymavlink MAVLink object."""
        return self.conn.mav

    def close(self) -> None:
        """Stop reading and close the socket."""
        self._stop.set()
        self._reader.join(5.0)
        self.conn.close()

    def _read(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            with self._cv:
                if msg.get_type() in BACKLOG_TYPES:
                    self.backlog = [*self.backlog[-1000:], msg]
                else:
                    self.fresh.append((time.monotonic(), msg))
                self._cv.notify_all()

    def _take(self, mtype: str, cond: Callable[[Any], bool] | None, since: float) -> Any:
        if mtype in BACKLOG_TYPES:
            for i, msg in enumerate(self.backlog):
                if msg.get_type() == mtype and (cond is None or cond(msg)):
                    return self.backlog.pop(i)
            return None
        while self.fresh:
            arrived, msg = self.fresh.popleft()
            if arrived >= since and msg.get_type() == mtype and (cond is None or cond(msg)):
                return msg
        return None

    def recv(self, mtype: str, timeout_s: float = 5.0, cond: Callable[[Any], bool] | None = None) -> Any:
        """Message of type ``mtype`` satisfying ``cond`` (``None`` after ``timeout_s``); see class doc."""
        since = time.monotonic()
        deadline = since + timeout_s
        with self._cv:
            while (msg := self._take(mtype, cond, since)) is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(left)
            return msg

    def command(self, cmd: int, *params: float, target: int = 1, timeout_s: float = 5.0) -> Any:
        """Send COMMAND_LONG ``cmd`` and return its COMMAND_ACK (``None`` on timeout)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(target, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == cmd)

    def set_mode(self, main: int, sub: int = 0, armed: bool = True) -> Any:
        """DO_SET_MODE to PX4 main/sub; returns the ACK."""
        base = 1 | (128 if armed else 0)
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, base, main, sub)

    def heartbeat_mode(self, timeout_s: float = 5.0) -> str:
        """PX4 mode of the next vehicle HEARTBEAT, decoded by pymavlink's own PX4 table."""
        msg = self.recv("HEARTBEAT", timeout_s, lambda m: m.get_srcSystem() == 1)
        assert msg is not None, "no HEARTBEAT"
        return str(mavutil.mode_string_v10(msg))

    def wait_heartbeat_mode(self, expected: str, timeout_s: float = 10.0) -> None:
        """Wait until a vehicle HEARTBEAT decodes (by pymavlink) to ``expected``."""
        deadline = time.monotonic() + timeout_s
        seen = None
        while time.monotonic() < deadline:
            seen = self.heartbeat_mode(timeout_s=max(0.1, deadline - time.monotonic()))
            if seen == expected:
                return
        raise AssertionError(f"HEARTBEAT mode {seen!r}, expected {expected!r}")


@contextlib.contextmanager
def client(port: int, signing_key: bytes | None = None) -> Iterator[MavClient]:
    """A connected :class:`MavClient`, closed afterwards."""
    c = MavClient(port, signing_key)
    try:
        yield c
    finally:
        c.close()


class SetpointStreamer:
    """Streams SET_POSITION_TARGET_LOCAL_NED (position + yaw, type_mask 0x9F8) from a thread."""

    def __init__(self, conn: Any, rate_hz: float = 50.0, target: int = 1) -> None:
        self.conn = conn
        self.period = 1.0 / rate_hz
        self.target_system = target
        self.position = (0.0, 0.0, 0.0)
        self.yaw = 0.0
        self.sent = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def set(self, north: float, east: float, down: float, yaw: float = 0.0) -> None:
        """Change the streamed setpoint."""
        self.position, self.yaw = (north, east, down), yaw

    def send_once(self) -> None:
        """Send the current setpoint now."""
        n, e, d = self.position
        self.conn.mav.set_position_target_local_ned_send(
            0, self.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x9F8, n, e, d,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self.yaw, math.nan,
        )  # fmt: skip
        self.sent += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            self.send_once()
            self._stop.wait(self.period)

    def start(self) -> SetpointStreamer:
        """Start streaming (``sent`` counts from zero)."""
        self._stop.clear()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, name="setpoints", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop streaming (returns when the thread has ended)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)


def takeoff(conn: MavClient, runner: VehicleRunner, altitude_m: float) -> None:
    """Arm and take off to ``altitude_m`` over MAVLink; return when hovering settled in AUTO.LOITER."""
    ack = conn.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    amsl = runner.v.ground_amsl_m + altitude_m
    nan = math.nan
    ack = conn.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, amsl)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert ack.target_system == conn.mav.srcSystem and ack.target_component == conn.mav.srcComponent
    conn.wait_heartbeat_mode("LOITER", 20)
    wait_for(lambda: runner.v.settled, 10, "settled after takeoff")
    assert abs(-runner.v.position_ned[2] - altitude_m) < 1e-6


def enter_offboard(conn: MavClient, runner: VehicleRunner, streamer: SetpointStreamer) -> None:
    """Start ``streamer`` (already ``set``), switch to OFFBOARD and check the ACK and HEARTBEAT."""
    streamer.start()
    wait_for(lambda: streamer.sent >= 10, 5, "setpoint stream")
    ack = conn.set_mode(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    conn.wait_heartbeat_mode("OFFBOARD")
