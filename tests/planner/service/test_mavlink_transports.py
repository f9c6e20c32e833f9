"""MAVLink over every endpoint a companion computer has: the endpoint grammar, real MAVLink between
``MavlinkLink`` and the bundled vehicle over a pseudo-terminal pair (serial) and a TCP socket, the
stream parser on a real pty (partial frames, garbage), TCP reconnection, and clean failures for
busy ports and missing devices. No mocks: real sockets, a real pty from ``os.openpty()``."""

from __future__ import annotations

import asyncio
import os
import socket
import time
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as M

from planner.protocol.endpoints import (
    Endpoint,
    EndpointError,
    parse_serial,
    parse_tcp_listen,
    parse_udp_address,
)
from planner.service.mavlink_link import MavlinkLink
from planner.service.mavlink_transport import LinkError
from planner.service.serial_port import open_pty
from sim.vehicle import Vehicle, VehicleConfig
from tests.paths import REPO_ROOT
from tests.ports import free_tcp_port, free_udp_port

SPEEDUP = 4.0


#: these tests are about the link, not the estimator: the vehicle's position noise off (if it has one)
EXACT = {"position_noise": 0.0} if "position_noise" in VehicleConfig.model_fields else {}


def vehicle_config(**fields: Any) -> VehicleConfig:
    return VehicleConfig(
        remote_port=free_udp_port(),
        listen_host="127.0.0.1",
        listen_port=0,
        speedup=SPEEDUP,
        **EXACT,
        **fields,
    )


def run(coro: Callable[[], Awaitable[None]], timeout_s: float = 60.0) -> None:
    async def main() -> None:
        await asyncio.wait_for(coro(), timeout_s)

    asyncio.run(main())


# --- endpoint grammar ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("udpin:0.0.0.0:14540", Endpoint("udpin", "0.0.0.0", 14540)),
        ("udpout:192.168.1.5:14580", Endpoint("udpout", "192.168.1.5", 14580)),
        ("udp:127.0.0.1:14580", Endpoint("udpout", "127.0.0.1", 14580)),
        ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5760", Endpoint("tcpin", "0.0.0.0", 5760)),
        ("serial:/dev/ttyS1:921600", Endpoint("serial", device="/dev/ttyS1", baud=921600)),
        ("serial:/dev/ttyAMA0", Endpoint("serial", device="/dev/ttyAMA0", baud=57600)),
        ("serial:///dev/ttyUSB0:115200", Endpoint("serial", device="/dev/ttyUSB0", baud=115200)),
        (
            "serial:/dev/serial/by-id/usb-Holybro_Pixhawk6C-if00:57600",
            Endpoint("serial", device="/dev/serial/by-id/usb-Holybro_Pixhawk6C-if00", baud=57600),
        ),
    ],
)
def test_endpoint_grammar(text: str, want: Endpoint) -> None:
    got = Endpoint.parse(text)
    assert got == want
    assert Endpoint.parse(str(got)) == got  # str() is a valid endpoint again


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("udpin:14540", "expected udpin:HOST:PORT"),
        ("tcp::5760", "host is empty"),
        ("tcp:127.0.0.1:x", "port 'x' is not an integer"),
        ("tcpin:0.0.0.0:70000", "outside 1..65535"),
        ("serial:/dev/ttyS1:12345", "baud rate 12345 is not supported"),
        ("serial:", "expected serial:DEVICE[:BAUD]"),
        ("/dev/ttyUSB0", "expected udpin:HOST:PORT"),
    ],
)
def test_bad_endpoint_names_option_and_value(text: str, fragment: str) -> None:
    with pytest.raises(EndpointError) as err:
        Endpoint.parse(text)
    msg = str(err.value)
    assert msg.startswith(f"--mavlink {text!r}") and fragment in msg and "\n" not in msg


def test_the_simulated_vehicle_forms_share_the_parser() -> None:
    """``radarnav sim``'s endpoint options: defaults, port 0 (a free port), errors naming the value."""
    assert parse_udp_address("udp:127.0.0.1:0") == ("127.0.0.1", 0)
    assert parse_tcp_listen("5760") == ("0.0.0.0", 5760)
    assert parse_tcp_listen("tcpin:127.0.0.1:0") == ("127.0.0.1", 0)
    assert parse_serial("pty") == ("pty", 57600)
    assert parse_serial("serial:/dev/ttyS1:921600") == ("/dev/ttyS1", 921600)
    for parse, text, fragment in [
        (parse_udp_address, "udp:127.0.0.1:99999", "port 99999 is outside 0..65535"),
        (parse_tcp_listen, "127.0.0.1:x", "port 'x' is not an integer"),
        (parse_serial, "serial:", "expected DEVICE[:BAUD] or pty"),
    ]:
        with pytest.raises(EndpointError) as err:
            parse(text)
        assert fragment in str(err.value) and repr(text) in str(err.value)


# --- flying over serial (pty) and TCP -----------------------------------------------------------


async def _fly_basics(link: MavlinkLink, vehicle: Vehicle) -> None:
    """Heartbeat, discovery, a command ACK, arm, take-off (AMSL), a setpoint stream into OFFBOARD."""
    assert await link.wait_for(lambda s: s.heartbeat_age_s() < 2 and s.position_ned_m is not None, 10)
    assert link.target_system == 1  # discovered (no target given)
    ack = await link.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack == M.MAV_RESULT_ACCEPTED
    assert await link.arm()
    assert vehicle.armed
    assert await link.takeoff(1.5, timeout_s=20)
    assert link.state.home_amsl_m == pytest.approx(vehicle.home_amsl_m, abs=0.01)
    assert -vehicle.position_ned[2] > 1.2

    stop = asyncio.Event()

    async def stream() -> None:
        while not stop.is_set():
            link.send_position_target(1.0, 0.5, -1.5, 0.0)
            await asyncio.sleep(0.05)

    task = asyncio.create_task(stream())
    try:
        await asyncio.sleep(0.5)
        assert await link.set_mode("OFFBOARD")
        await vehicle.wait_until(lambda v: abs(v.position_ned[0] - 1.0) < 0.3, 15)
    finally:
        stop.set()
        await task
    assert vehicle.mode_name == "OFFBOARD"
    assert link.counters.bad_frames == 0 and link.counters.frames_in > 50


def test_serial_pty_flight() -> None:
    """The vehicle serves MAVLink on a pty master; the link opens the slave as serial:PATH:921600."""

    async def main() -> None:
        async with Vehicle(vehicle_config(serial_device="pty", serial_baud=921600)) as vehicle:
            path = vehicle.link.serial_path
            assert path is not None and path.startswith("/dev/")
            link = MavlinkLink(f"serial:{path}:921600")
            await link.open()
            try:
                await _fly_basics(link, vehicle)
                assert vehicle.link.counters.bad_frames == 0 and vehicle.link.counters.frames > 10
            finally:
                await link.close()

    run(main)


def test_tcp_flight_and_reconnect() -> None:
    """tcp:HOST:PORT to the vehicle's TCP server; the vehicle restarts on the same port and the link
    reconnects by itself (logged, counted) and hears it again."""
    port = free_tcp_port()

    async def main() -> None:
        link = MavlinkLink(f"tcp:127.0.0.1:{port}")
        async with Vehicle(vehicle_config(tcp_listen_host="127.0.0.1", tcp_listen_port=port)) as vehicle:
            await link.open()
            await _fly_basics(link, vehicle)
        # the vehicle is gone: the link notices and keeps trying
        await asyncio.sleep(1.0)
        assert "lost" in link.silence_reason() or "down" in link.silence_reason()
        async with Vehicle(vehicle_config(tcp_listen_host="127.0.0.1", tcp_listen_port=port)):
            t0 = time.monotonic()
            assert await link.wait_for(lambda s: s.heartbeat_age_s() < 0.5, 15)
            assert link.counters.reconnects == 1
            assert time.monotonic() - t0 < 10
            assert await link.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        await link.close()

    run(main)


def test_tcpin_link_accepts_a_client() -> None:
    """tcpin: the link listens; a client (here a raw socket speaking MAVLink) is answered."""
    port = free_tcp_port()

    async def main() -> None:
        link = MavlinkLink(f"tcpin:127.0.0.1:{port}")
        await link.open()
        try:
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
            hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
            writer.write(bytes(hb.pack(mav)))
            await writer.drain()
            assert await link.wait_for(lambda s: s.heartbeat_age_s() < 1, 5)
            rx = M.MAVLink(None, srcSystem=2, srcComponent=2)
            rx.robust_parsing = True
            got: list[Any] = []
            while not any(m.get_type() == "HEARTBEAT" for m in got):
                got += rx.parse_buffer(await asyncio.wait_for(reader.read(1024), 3)) or []
            hb_in = next(m for m in got if m.get_type() == "HEARTBEAT")
            assert hb_in.get_srcComponent() == 191 and hb_in.type == M.MAV_TYPE_ONBOARD_CONTROLLER
            writer.close()
        finally:
            await link.close()

    run(main)


def test_tcpin_link_sends_to_every_client_the_vehicle_was_heard_from() -> None:
    """tcpin without signing: two clients both speak as system 1's autopilot (a spoofer cannot be
    told from the vehicle); a command goes to both, not only to the one that sent last."""
    port = free_tcp_port()
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)

    async def commands_read(reader: asyncio.StreamReader) -> list[Any]:
        rx = M.MAVLink(None, srcSystem=2, srcComponent=2)
        rx.robust_parsing = True
        got: list[Any] = []
        while not any(m.get_type() == "COMMAND_LONG" for m in got):
            got += rx.parse_buffer(await asyncio.wait_for(reader.read(1024), 3)) or []
        return [m for m in got if m.get_type() == "COMMAND_LONG"]

    async def main() -> None:
        link = MavlinkLink(f"tcpin:127.0.0.1:{port}", target_system=1)
        await link.open()
        try:
            clients = [await asyncio.open_connection("127.0.0.1", port) for _ in range(2)]
            for k, (_, writer) in enumerate(clients):
                writer.write(bytes(hb.pack(mav)))
                await writer.drain()
                assert await link.wait_for(lambda s, k=k: link.counters.frames_in >= k + 1, 5)
            link.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0))
            for reader, _ in clients:
                assert [m.command for m in await commands_read(reader)] == [M.MAV_CMD_DO_SET_MODE]
            for _, writer in clients:
                writer.close()
        finally:
            await link.close()

    run(main)


def test_stream_parser_on_a_real_pty_keeps_partial_frames_and_resyncs() -> None:
    """Bytes written into a pty master arrive in arbitrary chunks at the link on the slave: a frame
    split across writes is kept, garbage and a frame with a broken CRC are skipped without losing
    the valid frame right behind them."""

    async def main() -> None:
        master, slave, path = open_pty()
        link = MavlinkLink(f"serial:{path}:57600", target_system=1)
        await link.open()
        try:
            mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
            hb = bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav))
            pos = bytes(M.MAVLink_local_position_ned_message(100, 1.0, 2.0, -3.0, 0, 0, 0).pack(mav))
            broken = bytearray(M.MAVLink_local_position_ned_message(100, 9, 9, 9, 0, 0, 0).pack(mav))
            broken[-1] ^= 0xFF  # CRC broken
            os.write(master, b"\x00\xfd\x20garbage" + hb[:7])
            await asyncio.sleep(0.1)
            os.write(master, hb[7:] + bytes(broken) + pos)
            assert await link.wait_for(lambda s: s.position_ned_m is not None and s.heartbeat_age_s() < 1, 5)
            assert link.state.position_ned_m == (1.0, 2.0, -3.0)
            assert link.counters.frames_in == 2 and link.counters.bad_frames >= 1
        finally:
            await link.close()
            os.close(master)
            os.close(slave)

    run(main)


# --- clean failures -------------------------------------------------------------------------------


def test_busy_ports_and_missing_devices_are_link_errors() -> None:
    async def main() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp, socket.socket() as tcp:
            udp.bind(("127.0.0.1", 0))
            tcp.bind(("127.0.0.1", 0))
            tcp.listen()
            cases = [
                (f"udpin:127.0.0.1:{udp.getsockname()[1]}", "cannot listen"),
                (f"tcpin:127.0.0.1:{tcp.getsockname()[1]}", "cannot listen"),
                (f"tcp:127.0.0.1:{free_tcp_port()}", "cannot connect"),
                ("serial:/dev/does-not-exist-radarnav:57600", "does not exist"),
                ("serial:/dev/null:57600", "not a serial device"),
            ]
            for text, fragment in cases:
                link = MavlinkLink(text)
                with pytest.raises(LinkError) as err:
                    await link.open()
                msg = str(err.value)
                assert msg.startswith(f"--mavlink {str(Endpoint.parse(text))!r}:") and fragment in msg, msg
                assert "\n" not in msg

    run(main)


# --- radarnav sim: the vehicle's serial and TCP options --------------------------------------------


def test_radarnav_sim_serves_mavlink_on_a_pty_and_tcp() -> None:
    """``radarnav sim --mavlink-serial pty --mavlink-tcp 127.0.0.1:PORT`` prints the pty path; the link
    hears the vehicle over both; SIGTERM ends it with exit 0."""
    import re
    import signal
    import subprocess
    import sys

    repo = REPO_ROOT
    tcp = free_tcp_port()
    cmd = [
        sys.executable, "-m", "radarnav", "sim", "--mavlink-out", f"udp:127.0.0.1:{free_udp_port()}",
        "--mavlink-in", f"127.0.0.1:{free_udp_port()}", "--mavlink-serial", "pty",
        "--mavlink-tcp", f"127.0.0.1:{tcp}",
        "--zenoh-listen", f"tcp/127.0.0.1:{free_tcp_port()}",
        "--no-faults", "--sysid", "3",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        line = ""
        deadline = time.monotonic() + 30
        while "sim: vehicle" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
        m = re.search(r" tcp (\d+) serial (/dev/\S+)", line)
        assert m is not None and int(m.group(1)) == tcp, line

        async def main() -> None:
            for ep in (f"serial:{m.group(2)}:115200", f"tcp:127.0.0.1:{tcp}"):
                link = MavlinkLink(ep)
                await link.open()
                try:
                    assert await link.wait_for(lambda s: s.heartbeat_age_s() < 2, 10), ep
                    assert link.target_system == 3
                finally:
                    await link.close()

        run(main)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize(
    ("option", "value", "fragment"),
    [
        ("--mavlink-tcp", "127.0.0.1:x", "expected [HOST:]PORT"),
        ("--mavlink-serial", "/dev/does-not-exist-radarnav", "serial /dev/does-not-exist-radarnav"),
    ],
)
def test_radarnav_sim_bad_stream_endpoints_are_one_line(option: str, value: str, fragment: str) -> None:
    import subprocess
    import sys

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "radarnav",
            "sim",
            option,
            value,
            "--mavlink-in",
            f"127.0.0.1:{free_udp_port()}",
            "--zenoh-listen",
            f"tcp/127.0.0.1:{free_tcp_port()}",
            "--no-faults",
        ],  # fmt: skip
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and "Traceback" not in r.stderr
    assert option in r.stderr or "MAVLink endpoint" in r.stderr
