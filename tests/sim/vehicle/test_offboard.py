"""OFFBOARD rules over real MAVLink (pymavlink client): refused without a setpoint stream, accepted
with one, and left after COM_OF_LOSS_T into COM_OBL_RC_ACT, as a PX4 v1.16 SIH SITL without RC does
it: Position by default (HEARTBEAT POSCTL), sinking to the ground, auto-disarm COM_DISARM_LAND after
touchdown, OFFBOARD / disarmed shown again; back in OFFBOARD by itself when setpoints resume during
the failsafe; Hold and Land when set."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim.vehicle import VehicleConfig
from tests.ports import free_udp_port
from tests.vehicle_helpers import (
    MavClient,
    SetpointStreamer,
    VehicleRunner,
    client,
    enter_offboard,
    takeoff,
    wait_for,
)

M = mavlink
SPEEDUP = 3.0
ALT_M = 1.5


def _config(port: int) -> VehicleConfig:
    return VehicleConfig(
        position_noise=0.0, remote_port=port, listen_host="127.0.0.1", listen_port=0, speedup=SPEEDUP
    )


def _enter_offboard(conn: MavClient, runner: VehicleRunner, streamer: SetpointStreamer) -> None:
    n, e, d = runner.v.position_ned
    streamer.set(n + 1.0, e, d)
    seq = runner.v.settle_seq
    enter_offboard(conn, runner, streamer)
    wait_for(lambda: runner.v.settle_seq > seq, 10, "arrival at the offboard setpoint")
    assert math.dist(runner.v.position_ned, (n + 1.0, e, d)) <= runner.v.config.settle_tolerance_m
    # PX4's exponential approach then reaches the setpoint exactly (the noise-free vehicle)
    wait_for(lambda: runner.v.position_ned == (n + 1.0, e, d), 10, "exact arrival")


def _lose_stream(conn: MavClient, runner: VehicleRunner, streamer: SetpointStreamer, expected: str) -> float:
    """Stop streaming; return the *wall* seconds (COM_OF_LOSS_T's clock) from the last setpoint to
    the failsafe."""
    streamer.stop()
    last = runner.v.flight.offboard.last_time
    wait_for(lambda: runner.v.mode_name != "OFFBOARD", 5, "leaving OFFBOARD")
    assert runner.v.mode_name == expected
    failsafe = runner.v.flight.failsafe
    assert failsafe is not None and failsafe.mode == expected
    text = conn.recv("STATUSTEXT", 5, lambda m: "Failsafe" in m.text)
    assert text is not None and m_severity_ok(text)
    return (failsafe.since_s - last) / SPEEDUP


def m_severity_ok(msg: Any) -> bool:
    """Failsafe notices are CRITICAL like PX4's."""
    return bool(msg.severity <= M.MAV_SEVERITY_CRITICAL)


def _set_int_param(conn: MavClient, name: str, value: int) -> Any:
    raw = struct.unpack("<f", struct.pack("<i", value))[0]  # PX4's bytewise INT32 encoding
    conn.mav.param_set_send(1, 1, name.encode(), raw, M.MAV_PARAM_TYPE_INT32)
    return conn.recv("PARAM_VALUE", 5, lambda m: m.param_id == name)


def _record_states(runner: VehicleRunner) -> list[tuple[float, str, bool, bool]]:
    """(sim time, mode, armed, in air) at every state change of the vehicle, from now on."""
    f = runner.v.flight
    seen: list[tuple[float, str, bool, bool]] = []
    runner.call(
        lambda: f.state_listeners.append(lambda: seen.append((f.now_s, f.mode_name, f.armed, f.in_air)))
    )
    return seen


@pytest.mark.timeout(90)
def test_offboard_lost_into_position_without_rc_lands_and_disarms() -> None:
    port = free_udp_port()
    with VehicleRunner(_config(port)) as runner, client(port) as conn:
        takeoff(conn, runner, ALT_M)
        assert runner.v.param("COM_OBL_RC_ACT") == 0  # PX4's default: Position
        # refused without a prior setpoint stream
        ack = conn.set_mode(6)
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        text = conn.recv("STATUSTEXT", 5, lambda m: "Offboard" in m.text)
        assert text is not None, "no STATUSTEXT for the refused OFFBOARD"
        conn.wait_heartbeat_mode("LOITER")
        streamer = SetpointStreamer(conn)
        _enter_offboard(conn, runner, streamer)
        n, e, _ = runner.v.position_ned
        states = _record_states(runner)
        wall_s = _lose_stream(conn, runner, streamer, "POSCTL")
        assert 1.0 <= wall_s <= 1.2, wall_s  # PX4: ~1.1 s
        conn.wait_heartbeat_mode("POSCTL", 2)
        # no RC: it sinks at MPC_LAND_SPEED on the spot, armed, still in POSCTL
        sinking = conn.recv("LOCAL_POSITION_NED", 5, lambda m: abs(m.vz - 0.7) < 1e-3)
        assert sinking is not None and (sinking.x, sinking.y) == pytest.approx((n, e), abs=1e-4)
        assert runner.v.armed and runner.v.mode_name == "POSCTL"
        # the recorded disarm (the listener runs on the vehicle's thread after the flag is set)
        wait_for(lambda: any(not armed for _, _, armed, _ in states), 20, "landing and auto-disarm")
        touchdown = next(t for t, mode, armed, in_air in states if not in_air)
        disarmed = next(t for t, mode, armed, in_air in states if not armed)
        assert all(mode == "POSCTL" for t, mode, _, _ in states if t <= touchdown)
        assert 2.0 - 0.05 <= disarmed - touchdown <= 2.0 + 0.05  # COM_DISARM_LAND, sim seconds
        assert runner.v.position_ned == (n, e, 0.0)
        # disarmed on the ground, the HEARTBEAT shows OFFBOARD again (the user's mode)
        hb = conn.recv("HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128)
        assert hb is not None
        conn.wait_heartbeat_mode("OFFBOARD", 3)
        assert runner.v.mode_name == "OFFBOARD" and not runner.v.armed and runner.v.flight.failsafe is None


@pytest.mark.timeout(90)
def test_setpoints_resuming_during_the_failsafe_return_to_offboard_by_itself() -> None:
    port = free_udp_port()
    with VehicleRunner(_config(port)) as runner, client(port) as conn:
        takeoff(conn, runner, ALT_M)
        streamer = SetpointStreamer(conn)
        _enter_offboard(conn, runner, streamer)
        target = runner.v.position_ned
        wall_s = _lose_stream(conn, runner, streamer, "POSCTL")
        assert 1.0 <= wall_s <= 1.2, wall_s
        wait_for(lambda: runner.v.position_ned[2] > target[2] + 0.2, 5, "sinking")
        assert runner.v.in_air and runner.v.armed
        states = _record_states(runner)
        streamer.start()  # the companion is back, before touchdown
        try:
            resumed = runner.v.now()
            conn.wait_heartbeat_mode("OFFBOARD", 2)  # PX4: ~1 s
            back = next(t for t, mode, armed, in_air in states if mode == "OFFBOARD")
            assert (back - resumed) / SPEEDUP <= 0.2  # the first setpoint heard clears the failsafe
            assert all(in_air and armed for _, _, armed, in_air in states)
            assert runner.v.flight.failsafe is None
            wait_for(lambda: runner.v.position_ned == target, 15, "back on the setpoint")
            assert runner.v.mode_name == "OFFBOARD"
        finally:
            streamer.stop()


@pytest.mark.timeout(90)
def test_offboard_lost_into_hold_and_land_when_set() -> None:
    port = free_udp_port()
    with VehicleRunner(_config(port)) as runner, client(port) as conn:
        takeoff(conn, runner, ALT_M)
        streamer = SetpointStreamer(conn)
        # COM_OBL_RC_ACT = 5 (Hold), set over the parameter protocol: hovers, as before
        echo = _set_int_param(conn, "COM_OBL_RC_ACT", 5)
        assert echo is not None and echo.param_type == M.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 5
        _enter_offboard(conn, runner, streamer)
        hover = runner.v.position_ned
        wall_s = _lose_stream(conn, runner, streamer, "AUTO.LOITER")
        # COM_OF_LOSS_T = 1 s is judged on the companion's wall clock
        assert 1.0 <= wall_s <= 1.2, wall_s
        conn.wait_heartbeat_mode("LOITER")
        wait_for(lambda: runner.v.now() - runner.v.flight.failsafe.since_s > 3 * SPEEDUP, 10, "3 s")  # type: ignore[union-attr]
        assert runner.v.mode_name == "AUTO.LOITER" and runner.v.position_ned == hover and runner.v.armed
        # COM_OBL_RC_ACT = 4 (Land)
        echo = _set_int_param(conn, "COM_OBL_RC_ACT", 4)
        assert echo is not None and struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 4
        assert runner.v.param("COM_OBL_RC_ACT") == 4
        _enter_offboard(conn, runner, streamer)
        _lose_stream(conn, runner, streamer, "AUTO.LAND")
        conn.wait_heartbeat_mode("LAND")
        wait_for(lambda: not runner.v.armed, 20, "landing and auto-disarm")
        assert runner.v.position_ned[2] == 0.0


@pytest.mark.timeout(60)
def test_params_ping_request_message_and_intervals() -> None:
    port = free_udp_port()
    config = VehicleConfig(
        position_noise=0.0, remote_port=port, listen_host="127.0.0.1", listen_port=0, speedup=2.0
    )
    with VehicleRunner(config) as runner, client(port) as conn:
        conn.mav.param_request_list_send(1, 1)
        names = set()
        for _ in range(len(runner.v.params)):
            msg = conn.recv("PARAM_VALUE", 5)
            assert msg is not None
            names.add(msg.param_id)
        for needed in ("MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_ACC_RAD", "MPC_XY_VEL_MAX"):
            assert needed in names
        conn.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
        msg = conn.recv("PARAM_VALUE", 5, lambda m: m.param_id == "COM_OF_LOSS_T")
        assert msg is not None and msg.param_value == 1.0 and msg.param_type == M.MAV_PARAM_TYPE_REAL32
        conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.75, M.MAV_PARAM_TYPE_REAL32)
        msg = conn.recv("PARAM_VALUE", 5, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert msg is not None and msg.param_value == 1.75 and runner.v.param("MIS_TAKEOFF_ALT") == 1.75

        conn.mav.ping_send(123456, 7, 0, 0)
        pong = conn.recv("PING", 5, lambda m: m.seq == 7)
        assert pong is not None and pong.time_usec == 123456 and pong.target_system == conn.mav.srcSystem

        ack = conn.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        version = conn.recv("AUTOPILOT_VERSION", 5)
        assert version is not None and version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert conn.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
        assert conn.recv("HOME_POSITION", 5) is not None
        assert conn.command(M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_DENIED
        assert conn.command(M.MAV_CMD_DO_FENCE_ENABLE, 1).result == M.MAV_RESULT_UNSUPPORTED
        assert conn.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=42, timeout_s=1.0) is None

        # SET_MESSAGE_INTERVAL in sim time: 10 Hz sim = 20 Hz wall at speedup 2
        ack = conn.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert runner.v.streams.interval_us(M.MAVLINK_MSG_ID_BATTERY_STATUS) == 100_000
        conn.recv("BATTERY_STATUS", 2)
        count = sum(conn.recv("BATTERY_STATUS", 1.0) is not None for _ in range(10))
        assert count == 10
        ack = conn.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, -1)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert runner.v.streams.interval_us(M.MAVLINK_MSG_ID_BATTERY_STATUS) == -1
