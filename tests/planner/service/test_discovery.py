"""Vehicle discovery (MAVSDK-like), the silence diagnostics, EVENT (410) logging, the AMSL take-off
altitude, and clean CLI failures for busy MAVLink ports. Real MAVLink over loopback UDP between
``MavlinkLink`` and the bundled vehicle or a UDP peer driven by hand (pymavlink codec)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import socket
import subprocess
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as M

from planner.protocol.mavlink_signing import Event, pack_event_frame
from planner.service import mavlink_transport
from planner.service.mavlink_link import MavlinkLink
from sim.vehicle import Vehicle, VehicleConfig
from tests.paths import REPO_ROOT
from tests.ports import free_udp_port

REPO = REPO_ROOT
EXACT = {"position_noise": 0.0} if "position_noise" in VehicleConfig.model_fields else {}


def run(coro: Any, timeout_s: float = 60.0) -> None:
    async def main() -> None:
        await asyncio.wait_for(coro(), timeout_s)

    asyncio.run(main())


def vehicle_to(port: int, sysid: int = 1) -> Vehicle:
    """A bundled vehicle sending its telemetry to the link on ``port`` (PX4's onboard link)."""
    return Vehicle(
        VehicleConfig(
            sysid=sysid, remote_port=port, listen_host="127.0.0.1", listen_port=0, speedup=4.0, **EXACT
        )
    )


class Peer:
    """A hand-driven MAVLink system on a UDP socket (a GCS, a second vehicle, a bare autopilot)."""

    def __init__(self, link_port: int, sysid: int, compid: int = 1) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", link_port)
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = M.MAVLink(None, srcSystem=250, srcComponent=250)
        self.rx.robust_parsing = True

    def send(self, *msgs: Any) -> None:
        for m in msgs:
            self.sock.sendto(bytes(m.pack(self.mav)), self.dest)

    def send_raw(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.dest)

    def received(self) -> list[Any]:
        out: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            out += self.rx.parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


def heartbeat(mav_type: int = M.MAV_TYPE_QUADROTOR, autopilot: int = M.MAV_AUTOPILOT_PX4) -> Any:
    return M.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, M.MAV_STATE_STANDBY, 3)


@contextlib.asynccontextmanager
async def link_and_peer(port: int, **link_kw: Any) -> AsyncIterator[tuple[MavlinkLink, Peer]]:
    """A ``MavlinkLink`` listening on ``port`` and a hand-driven system 1 sending to it; both closed after."""
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", **link_kw)
    await link.open()
    peer = Peer(port, 1)
    try:
        yield link, peer
    finally:
        peer.close()
        await link.close()


# --- discovery ------------------------------------------------------------------------------------


def test_discovery_adopts_the_first_autopilot_not_a_gcs_and_flies_it(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A GCS (sysid 255) and an onboard computer (sysid 7) talk first; the bundled vehicle with sysid 4
    is adopted, logged with its autopilot type, and commanded (arm ACKed)."""
    caplog.set_level(logging.INFO, "radarnav.mavlink")
    port = free_udp_port()

    async def main() -> None:
        link = MavlinkLink(f"udpin:127.0.0.1:{port}")
        await link.open()
        gcs, companion = Peer(port, 255, 190), Peer(port, 7, 1)
        try:
            gcs.send(heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID))
            companion.send(heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID))
            await asyncio.sleep(0.3)
            assert link.target_system is None
            async with vehicle_to(port, sysid=4) as vehicle:
                assert await link.wait_for(lambda s: s.heartbeat_age_s() < 2 and s.position_ned_m, 10)
                assert link.target_system == 4
                assert await link.arm() and vehicle.armed
            assert link.counters.other_system >= 2
            assert {255, 7, 4} <= set(link.systems)
        finally:
            gcs.close()
            companion.close()
            await link.close()

    run(main)
    found = [r.getMessage() for r in caplog.records if "vehicle discovered" in r.getMessage()]
    assert len(found) == 1 and "system 4, autopilot PX4, type QUADROTOR" in found[0]


def test_fixed_target_silent_names_the_system_heard() -> None:
    """--target-system 1 while only the vehicle with sysid 4 talks: the reason says what to pass."""
    port = free_udp_port()

    async def main() -> None:
        link = MavlinkLink(f"udpin:127.0.0.1:{port}", target_system=1)
        await link.open()
        try:
            async with vehicle_to(port, sysid=4):
                assert not await link.wait_for(lambda s: s.heartbeat_age_s() < 2, 1.5)
                reason = link.silence_reason()
                assert (
                    reason
                    == "no HEARTBEAT from system 1 (heard system 4, autopilot PX4): pass --target-system 4"
                )
                assert link.target_system == 1 and link.state.position_ned_m is None
        finally:
            await link.close()

    run(main)


def test_silence_reason_when_nothing_or_no_position_is_heard() -> None:
    port = free_udp_port()

    async def main() -> None:
        async with link_and_peer(port) as (link, peer):
            await asyncio.sleep(0.2)
            assert link.silence_reason() == (
                "no autopilot HEARTBEAT (component 1, autopilot set, a vehicle type) "
                f"on udpin:127.0.0.1:{port} (nothing received)"
            )
            peer.send(heartbeat())
            assert await link.wait_for(lambda s: s.heartbeat_age_s() < 1, 3)
            assert "HEARTBEAT from system 1 but no LOCAL_POSITION_NED" in link.silence_reason()

    run(main)


def test_systems_table_is_bounded() -> None:
    port = free_udp_port()

    async def main() -> None:
        link = MavlinkLink(f"udpin:127.0.0.1:{port}", target_system=1)
        await link.open()
        peers = [Peer(port, sysid) for sysid in range(10, 60)]
        try:
            for p in peers:
                p.send(heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID))
            await link.wait_for(lambda s: link.counters.other_system >= 50, 5)
            assert link.counters.other_system == 50 and len(link.systems) == 16
            assert min(link.systems) >= 44  # the most recently heard are kept
        finally:
            for p in peers:
                p.close()
            await link.close()

    run(main)


def test_unsigned_link_sends_to_every_sender_of_the_vehicle_heard_lately(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Two sockets both speak as system 1's autopilot (unsigned, the link cannot tell a spoofer from the
    vehicle): a frame goes to both, so the vehicle gets the daemon's commands whichever sent last; an
    address silent for longer than ``SOURCE_QUIET_S`` (0.5 s here) gets nothing more."""
    monkeypatch.setattr(mavlink_transport, "SOURCE_QUIET_S", 0.5)
    port = free_udp_port()
    hold = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)

    async def main() -> None:
        async with link_and_peer(port, target_system=1) as (link, vehicle):
            spoofer = Peer(port, 1)
            try:
                vehicle.send(heartbeat())
                assert await link.wait_for(lambda s: link.peer == vehicle.sock.getsockname(), 3)
                spoofer.send(heartbeat())
                assert await link.wait_for(lambda s: link.peer == spoofer.sock.getsockname(), 3)
                link.send(hold)
                assert len(await _first_commands(vehicle, M.MAV_CMD_DO_SET_MODE)) == 1
                assert len(await _first_commands(spoofer, M.MAV_CMD_DO_SET_MODE)) == 1
                await asyncio.sleep(0.7)  # the vehicle has been silent for longer than 0.5 s
                link.send(hold)
                assert len(await _first_commands(spoofer, M.MAV_CMD_DO_SET_MODE)) == 1
                assert _commands(vehicle, M.MAV_CMD_DO_SET_MODE) == []
            finally:
                spoofer.close()

    run(main)


# --- EVENT (410) ----------------------------------------------------------------------------------


def test_event_from_a_real_udp_peer_is_logged_by_id_level_time_sequence(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """PX4 v1.16 reports with EVENT, which pymavlink 2.4.50 cannot decode: a hand-built EVENT frame
    (packed from the common.xml layout, CRC_EXTRA 160) is checked, decoded and logged; a copy with a
    broken CRC is counted as bad and not logged."""
    caplog.set_level(logging.INFO, "radarnav.mavlink")
    port = free_udp_port()
    ev = Event(0x00A1B2C3, 123456, 42, 0, 0, (0x6 << 4) | 0x3, bytes([7, 0, 0, 0]) + bytes(36))

    async def main() -> None:
        async with link_and_peer(port, target_system=1) as (link, peer):
            frame = pack_event_frame(ev, seq=5, src_system=1, src_component=1)  # hand-built frame
            broken = bytearray(pack_event_frame(Event(99, 1, 43, 0, 0, 3, bytes(40)), 6, 1, 1))
            broken[-2] ^= 0x55
            peer.send_raw(bytes(broken))
            peer.send_raw(frame)
            peer.send_raw(frame)  # re-sent (same sequence): logged once
            assert await link.wait_for(lambda s: len(s.events) == 1, 5)
            await asyncio.sleep(0.2)
            assert list(link.state.events) == [ev]
            assert link.counters.bad_frames == 1
            assert link.state.statustext == type(link.state.statustext)(maxlen=50)  # nothing else

    run(main)
    lines = [r for r in caplog.records if "vehicle event" in r.getMessage()]
    assert len(lines) == 1
    assert lines[0].levelno == logging.ERROR
    assert lines[0].getMessage() == (
        "vehicle event id 10597059 (0x00a1b2c3), error, at 123456 ms, sequence 42, arguments 07"
    )


def test_event_needs_a_signature_when_signing(tmp_path: Path) -> None:
    port = free_udp_port()
    key = bytes(range(32))

    async def main() -> None:
        async with link_and_peer(port, target_system=1, signing_key=key) as (link, peer):
            peer.send_raw(pack_event_frame(Event(1, 2, 3, 0, 0, 4, bytes(40)), 0, 1, 1))  # unsigned
            assert await link.wait_for(lambda s: link.counters.unsigned_rejected == 1, 5)
            assert not link.state.events

    run(main)


def test_no_daemon_decision_reads_statustext() -> None:
    """STATUSTEXT (and EVENT) are logged for the operator only: nothing in the daemon reads them."""
    planner = REPO / "planner"
    users = [
        p.relative_to(REPO).as_posix()
        for p in planner.rglob("*.py")
        if "statustext" in p.read_text().lower() or ".events" in p.read_text()
    ]
    assert users == ["planner/service/vehicle_state.py"]


# --- take-off altitude ----------------------------------------------------------------------------


def _commands(peer: Peer, command: int) -> list[Any]:
    return [m for m in peer.received() if m.get_type() == "COMMAND_LONG" and m.command == command]


async def _first_commands(peer: Peer, command: int, timeout_s: float = 2.0) -> list[Any]:
    """The COMMAND_LONGs of ``command`` the peer receives first (polled; [] after ``timeout_s``)."""
    got: list[Any] = []
    for _ in range(int(timeout_s / 0.02)):
        await asyncio.sleep(0.02)
        got += _commands(peer, command)
        if got:
            break
    return got


def test_takeoff_param7_is_home_amsl_plus_altitude_and_requests_home_when_unknown() -> None:
    """A bare autopilot peer: no home yet → the link requests HOME_POSITION (512, param1 242); the
    peer answers with HOME_POSITION at 488.123 m AMSL; NAV_TAKEOFF then carries 489.623."""
    port = free_udp_port()

    async def main() -> None:
        async with link_and_peer(port) as (link, peer):
            peer.send(heartbeat())
            assert await link.wait_for(lambda s: link.target_system == 1, 3)
            task = asyncio.create_task(link.takeoff(1.5, timeout_s=0.5))
            requests = await _first_commands(peer, M.MAV_CMD_REQUEST_MESSAGE)
            assert requests and requests[0].param1 == M.MAVLINK_MSG_ID_HOME_POSITION
            q = [1.0, 0.0, 0.0, 0.0]
            peer.send(
                M.MAVLink_command_ack_message(M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 1, 191),
                M.MAVLink_home_position_message(473977420, 85455940, 488123, 0, 0, 0, q, 0, 0, 0),
            )
            takeoffs = await _first_commands(peer, M.MAV_CMD_NAV_TAKEOFF)
            assert takeoffs and takeoffs[0].param7 == pytest.approx(489.623, abs=1e-3)
            assert math.isnan(takeoffs[0].param4)
            assert link.state.home_source == "HOME_POSITION"
            task.cancel()  # the caller (the daemon) may cancel a take-off at any time
            with pytest.raises(asyncio.CancelledError):
                await task

    run(main)


def test_takeoff_home_from_global_position_int() -> None:
    port = free_udp_port()

    async def main() -> None:
        async with link_and_peer(port, target_system=1) as (link, peer):
            peer.send(heartbeat(), M.MAVLink_global_position_int_message(1000, 0, 0, 500250, 250, 0, 0, 0, 0))
            assert await link.wait_for(lambda s: s.home_amsl_m is not None, 3)
            assert link.state.home_amsl_m == pytest.approx(500.0)
            assert link.state.home_source == "GLOBAL_POSITION_INT"
            task = asyncio.create_task(link.takeoff(2.0, timeout_s=0.3))
            takeoffs = await _first_commands(peer, M.MAV_CMD_NAV_TAKEOFF)
            assert takeoffs[0].param7 == pytest.approx(502.0)
            assert _commands(peer, M.MAV_CMD_REQUEST_MESSAGE) == []  # home was known: not requested
            assert await task is False  # no ACK, no climb in 0.3 s

    run(main)


def test_takeoff_without_home_fails_clearly_and_sends_no_takeoff() -> None:
    port = free_udp_port()

    async def main() -> None:
        async with link_and_peer(port, target_system=1) as (link, peer):
            peer.send(heartbeat())
            assert await link.wait_for(lambda s: s.heartbeat_age_s() < 1, 3)
            assert await link.takeoff(1.5, home_timeout_s=1.0) is False
            assert link.last_failure is not None and link.last_failure.startswith("home altitude unknown")
            sent = peer.received()
            assert any(m.get_type() == "COMMAND_LONG" and m.command == 512 for m in sent)
            assert not any(m.get_type() == "COMMAND_LONG" and m.command == 22 for m in sent)

    run(main)


def test_takeoff_climbs_the_bundled_vehicle_at_a_high_home() -> None:
    """End to end: the vehicle's home at 1200 m AMSL; the take-off reaches 1.5 m above it."""
    port = free_udp_port()

    async def main() -> None:
        link = MavlinkLink(f"udpin:127.0.0.1:{port}")
        await link.open()
        cfg = VehicleConfig(
            remote_port=port, listen_host="127.0.0.1", listen_port=0, speedup=4.0,
            origin_alt_amsl_m=1200.0, **EXACT,
        )  # fmt: skip
        try:
            async with Vehicle(cfg) as vehicle:
                assert await link.wait_for(lambda s: s.position_ned_m is not None, 10)
                assert await link.arm()
                assert await link.takeoff(1.5, timeout_s=20)
                assert link.state.home_amsl_m == pytest.approx(1200.0, abs=0.01)
                assert -vehicle.position_ned[2] == pytest.approx(1.5, abs=0.25)
        finally:
            await link.close()

    run(main)


# --- CLI: busy ports, nothing written ---------------------------------------------------------------


@pytest.mark.parametrize("command", ["run", "radar"])
def test_busy_mavlink_port_is_one_line_exit_2_nothing_written(command: str, tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        ep = f"udpin:127.0.0.1:{busy.getsockname()[1]}"
        out = tmp_path / "run-out"
        if command == "run":
            args = ["run", "missions/default.yaml", "--mavlink", ep, "--out", str(out)]
        else:
            args = ["radar", "--mavlink", ep]
        r = subprocess.run(
            [sys.executable, "-m", "radarnav", *args, "--zenoh-connect", "tcp/127.0.0.1:1"],
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=60,
        )
    assert r.returncode == 2, r.stderr
    err = [line for line in r.stderr.splitlines() if "error" in line]
    assert err == [f"radarnav {command}: error: --mavlink '{ep}': cannot listen: Address already in use"]
    assert "Traceback" not in r.stderr
    assert not out.exists()
