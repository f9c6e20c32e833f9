"""MAVSDK 4.1 (native binding) flies the simulated vehicle the way it flies PX4, while pymavlink, as an
independent second client on the vehicle's GCS output, decodes the same modes from HEARTBEAT."""

from __future__ import annotations

import asyncio
import math
import threading
import time
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink import mavutil

from sim.vehicle import Vehicle, VehicleConfig
from tests.ports import free_udp_port

SPEEDUP = 2.0
ALT_M = 2.5


class HeartbeatWatcher:
    """pymavlink client on the GCS port: records every HEARTBEAT mode string it decodes."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=251, dialect="common")
        self.modes: list[str] = []
        self.armed: list[bool] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hb-watcher", daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == 1:
                self.modes.append(str(mavutil.mode_string_v10(msg)))
                self.armed.append(bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED))

    def __enter__(self) -> HeartbeatWatcher:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.conn.close()

    async def wait_mode(self, expected: str, timeout_s: float = 10.0) -> None:
        """Wait until the latest decoded HEARTBEAT mode is ``expected``."""
        await _until_last(self.modes, expected, timeout_s, "mode")

    async def wait_armed(self, expected: bool, timeout_s: float = 5.0) -> None:
        """Wait until the latest decoded HEARTBEAT's armed flag is ``expected`` (it trails the vehicle's
        state by up to one heartbeat period)."""
        await _until_last(self.armed, expected, timeout_s, "armed")


async def _until_last(seen: list[Any], expected: Any, timeout_s: float, what: str) -> None:
    """Wait until the last value pymavlink decoded into ``seen`` is ``expected``."""
    deadline = time.monotonic() + timeout_s
    while not (seen and seen[-1] == expected):
        assert time.monotonic() < deadline, f"pymavlink saw {what} {seen[-3:]}, expected {expected}"
        await asyncio.sleep(0.02)


async def _until(pred: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not await pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.05)


async def _flight_mode(tel: TelemetryAsync) -> str:
    return str((await tel.flight_mode()).name)


async def _fly(vehicle: Vehicle, port: int, watcher: HeartbeatWatcher) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK found no autopilot"
        assert (await system.autopilot_type()).name == "PX4"
        await _until(system.is_connected, 10, "connection")
        action, offboard, tel = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)
        await _takeoff(vehicle, action, tel, watcher)
        await _offboard_moves(vehicle, offboard, tel, watcher)
        await _hold_and_land(vehicle, action, tel, watcher)


async def _takeoff(
    vehicle: Vehicle, action: ActionAsync, tel: TelemetryAsync, watcher: HeartbeatWatcher
) -> None:
    await action.arm()
    await _until(tel.armed, 5, "MAVSDK armed")
    assert vehicle.armed
    await action.takeoff()
    await _until(tel.in_air, 10, "MAVSDK in_air")
    await vehicle.wait_until(lambda v: v.mode_name == "AUTO.LOITER" and v.settled, 20)
    assert abs(-vehicle.position_ned[2] - ALT_M) < 0.05
    await _until(lambda: _is(tel, "HOLD"), 5, "MAVSDK HOLD after takeoff")
    await watcher.wait_mode("LOITER")
    assert watcher.armed[-1]


async def _is(tel: TelemetryAsync, name: str) -> bool:
    return await _flight_mode(tel) == name


async def _offboard_moves(
    vehicle: Vehicle, offboard: OffboardAsync, tel: TelemetryAsync, watcher: HeartbeatWatcher
) -> None:
    n0, e0, _ = vehicle.position_ned
    await offboard.set_position_ned(PositionNedYaw(n0, e0, -ALT_M, 0.0))
    await asyncio.sleep(0.5)  # PX4 needs the setpoint stream (> 2 Hz) before OFFBOARD
    await offboard.start()
    await _until(lambda: _is(tel, "OFFBOARD"), 5, "MAVSDK OFFBOARD")
    await watcher.wait_mode("OFFBOARD")
    assert vehicle.mode_name == "OFFBOARD"
    for dn, de in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)):
        n0, e0 = n0 + dn, e0 + de
        seq = vehicle.settle_seq
        await offboard.set_position_ned(PositionNedYaw(n0, e0, -ALT_M, 0.0))
        pose = await vehicle.wait_settled(after_seq=seq, timeout_wall_s=15)
        assert math.dist((pose.north_m, pose.east_m, pose.down_m), (n0, e0, -ALT_M)) < 0.2
        await asyncio.sleep(0.3)  # let a fresh LOCAL_POSITION_NED reach MAVSDK
        pv = await tel.position_velocity_ned()
        mavsdk_pos = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        assert math.dist(mavsdk_pos, (n0, e0, -ALT_M)) < 0.2
        assert math.dist(mavsdk_pos, vehicle.position_ned) < 0.01
        assert abs(pv.velocity.north_m_s) + abs(pv.velocity.east_m_s) < 0.05
        assert await _flight_mode(tel) == "OFFBOARD" and await tel.in_air() and await tel.armed()


async def _hold_and_land(
    vehicle: Vehicle, action: ActionAsync, tel: TelemetryAsync, watcher: HeartbeatWatcher
) -> None:
    await action.hold()
    await _until(lambda: _is(tel, "HOLD"), 5, "MAVSDK HOLD")
    await watcher.wait_mode("LOITER")
    assert vehicle.mode_name == "AUTO.LOITER"
    await action.land()
    await _until(lambda: _is(tel, "LAND"), 5, "MAVSDK LAND")
    await watcher.wait_mode("LAND")
    await vehicle.wait_until(lambda v: not v.in_air, 20)
    await _until(lambda: _not(tel.in_air), 5, "MAVSDK on ground")
    await vehicle.wait_until(lambda v: not v.armed, 10)
    await _until(lambda: _not(tel.armed), 5, "MAVSDK disarmed")
    await watcher.wait_armed(False)
    assert vehicle.position_ned[2] == 0.0


async def _not(fn: Any) -> bool:
    return not await fn()


@pytest.mark.timeout(90)
def test_mavsdk_flies_it_like_px4_and_pymavlink_sees_the_same_modes() -> None:
    port, gcs_port = free_udp_port(), free_udp_port()
    config = VehicleConfig(
        position_noise=0.0,
        remote_port=port,
        listen_host="127.0.0.1",
        listen_port=0,
        gcs_port=gcs_port,
        speedup=SPEEDUP,
    )

    async def main() -> None:
        vehicle = Vehicle(config)
        await vehicle.start()
        try:
            with HeartbeatWatcher(gcs_port) as watcher:
                await _fly(vehicle, port, watcher)
                modes = [m for i, m in enumerate(watcher.modes) if i == 0 or watcher.modes[i - 1] != m]
        finally:
            await vehicle.stop()
        # pymavlink saw the whole flight, in order, through the GCS output
        for expected in ("TAKEOFF", "LOITER", "OFFBOARD", "LOITER", "LAND"):
            assert expected in modes, modes
            modes = modes[modes.index(expected) + 1 :]

    asyncio.run(main())
