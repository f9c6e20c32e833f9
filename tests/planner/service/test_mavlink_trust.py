"""MAVLink trust, one owner per vehicle and a safe state from every phase (issue 15, findings 2, 3, 5
and 7), against the bundled vehicle and its radar plugin in this event loop over real loopback UDP.

The attackers are real UDP sockets sending real MAVLink 2 frames: a reflector that sends the
daemon's own signed frames (read back from its tlog) to the daemon, a spoofer sending unsigned
HEARTBEATs claiming POSCTL, a second sender of LOCAL_POSITION_NED. A second daemon hears the vehicle
on its GCS output (``VehicleConfig.gcs_port``), as a second client of a real PX4 would.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import shutil
import socket
import threading
from collections.abc import AsyncIterator, Callable, Coroutine
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from planner.mission import Mission, load_mission
from planner.protocol import px4_modes
from planner.protocol.frames import MissionFrame
from planner.protocol.zenoh_config import client_config, open_router, open_session
from planner.service.daemon import DaemonResult, MissionDaemon
from planner.service.mavlink_link import MavlinkLink
from planner.service.radar_link import RadarLink
from planner.service.run_lock import RunDirLocked
from sim.radar_outbox import ZenohOutbox
from sim.radar_plugin import RadarPlugin
from sim.radar_vehicle import attach_to_vehicle
from sim.vehicle import Vehicle, VehicleConfig
from sim.world import load_world
from tests.live_helpers import DEFAULT, assert_live_equals_offline, offline, steps
from tests.ports import free_udp_port

pytestmark = pytest.mark.timeout(240)

M = mavlink
SPEEDUP = 5.0
KEY = bytes(range(32))
DAEMON_COMPID = 191  # MavlinkLink's default source component (MAV_COMP_ID_ONBOARD_COMPUTER)


@dataclass
class Rig:
    """The vehicle (telemetry to ``port``, a copy to ``gcs_port``), its radar on a Zenoh router."""

    mission: Mission
    vehicle: Vehicle
    port: int
    gcs_port: int
    zenoh: str
    key: bytes | None
    sessions: list[Any] = field(default_factory=list)

    def daemon(
        self, out: Path, port: int | None = None, *, take_over: bool = False, transmit: bool = False
    ) -> tuple[MissionDaemon, MavlinkLink, RadarLink]:
        session = open_session(client_config(self.zenoh))
        self.sessions.append(session)
        link = MavlinkLink(
            f"udpin:127.0.0.1:{port or self.port}", target_system=1, signing_key=self.key, transmit=transmit
        )
        radar = RadarLink(session, vehicle_id=self.mission.flight.vehicle_id, radar=self.mission.radar)
        out.mkdir(parents=True, exist_ok=True)
        return MissionDaemon(self.mission, 0, out, link, radar, take_over=take_over), link, radar


async def fly(daemon: MissionDaemon, link: MavlinkLink, radar: RadarLink, out: Path) -> DaemonResult:
    await link.open()
    link.attach_tlog(out / "mission.tlog")
    await radar.start()
    try:
        return await daemon.run()
    finally:
        await radar.close()
        await link.close()


@contextlib.asynccontextmanager
async def rig(mission: Mission, key: bytes | None = None, **vehicle: Any) -> AsyncIterator[Rig]:
    assert mission.world_path is not None
    world = load_world(mission.world_path)
    frame = MissionFrame(*mission.flight.origin_ned_m, mission.altitude_m)
    home = (frame.origin_n_m + mission.start_m[0], frame.origin_e_m + mission.start_m[1], 0.0)
    port, gcs_port = free_udp_port(), free_udp_port()

    def is_blocked(north_m: float, east_m: float) -> bool:
        return world.is_blocked(*frame.ned_to_grid_xy(north_m, east_m))

    config = VehicleConfig(
        remote_host="127.0.0.1", remote_port=port, listen_host="127.0.0.1", listen_port=0,
        gcs_host="127.0.0.1", gcs_port=gcs_port, speedup=SPEEDUP, position_noise=0.0, seed=0,
        signing_key=key, **{"home_ned_m": home, **vehicle},
    )  # fmt: skip
    router, endpoint = open_router()
    v = Vehicle(config, is_blocked=is_blocked)
    plugin = RadarPlugin(
        ZenohOutbox(router, mission.flight.vehicle_id), world=world, radar=mission.radar, seed=0,
        frame=frame, start_xy=mission.start_m,
    )  # fmt: skip
    r = Rig(mission, v, port, gcs_port, endpoint, key)
    await v.start()
    try:
        await plugin.start()
        attach_to_vehicle(plugin, v)
        yield r
    finally:
        await plugin.close()
        await v.stop()
        for s in r.sessions:
            s.close()
        router.close()


Attack = Callable[[Rig, Path], Coroutine[Any, Any, None]]


async def fly_with(
    mission: Mission, out: Path, attack: Attack, key: bytes | None = None
) -> tuple[DaemonResult, Rig]:
    async with rig(mission, key) as r:
        daemon, link, radar = r.daemon(out, transmit=True)
        task = asyncio.create_task(attack(r, out))
        try:
            result = await fly(daemon, link, radar, out)
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        return result, r


class Socket:
    """A real UDP socket on loopback: sends frames, counts what it receives."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.received = 0

    def send(self, frame: bytes, port: int) -> None:
        self.sock.sendto(frame, ("127.0.0.1", port))

    def drain(self) -> None:
        while True:
            try:
                self.sock.recv(65536)
            except BlockingIOError:
                return
            self.received += 1

    def close(self) -> None:
        self.sock.close()


def own_frames(tlog: Path) -> list[bytes]:
    """The daemon's own frames (its system/component id, signed by it) recorded in its tlog."""
    if not tlog.exists():
        return []
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match()) is not None:
        if m.get_srcComponent() == DAEMON_COMPID and m.get_type() != "BAD_DATA":
            out.append(bytes(m.get_msgbuf()))
    return out


# --- finding 3: signing on -----------------------------------------------------------------------


def test_reflected_own_signed_frames_do_not_redirect_the_setpoint_stream(tmp_path: Path) -> None:
    """A reflector sends the daemon's own signed frames (setpoints, HEARTBEATs, commands, read from its
    tlog) back to it at 50 Hz for the whole mission: they carry a valid signature, yet are ignored as
    the daemon's own id; the peer never moves, the reflector receives nothing, the mission completes
    on the offline trajectory."""
    mission = load_mission(DEFAULT)
    refl = Socket()

    async def reflect(r: Rig, out: Path) -> None:
        sent = 0
        while True:
            frames = own_frames(out / "mission.tlog")
            for frame in frames[-20:]:
                refl.send(frame, r.port)
                sent += 1
            refl.drain()
            await asyncio.sleep(0.02 if frames else 0.2)

    try:
        result, _ = asyncio.run(fly_with(mission, tmp_path / "run", reflect, KEY))
        refl.drain()
    finally:
        refl.close()
    assert result.status == "completed" and result.steps_done == 13, result
    c = result.counters
    # the reflection arrived and was refused: as our own id, or as a replay (signing timestamp not
    # newer than the last one of that stream)
    assert c["mavlink_own_frames"] > 100, c
    assert refl.received == 0  # not one setpoint (nor anything else) went to the reflector
    assert_live_equals_offline(steps(tmp_path / "run"), offline(DEFAULT, 0)[1])


def test_unsigned_heartbeat_claiming_posctl_does_not_abort_a_signed_mission(tmp_path: Path) -> None:
    """With signing on, a spoofer sends unsigned HEARTBEATs as the vehicle's autopilot (system 1,
    component 1) claiming armed POSCTL at 10 Hz: all rejected (the vehicle signs everything it sends,
    HEARTBEAT included); no pilot takeover is seen, the mission completes."""
    mission = load_mission(DEFAULT)
    spoof = Socket()
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    posctl = px4_modes.mode_by_name("POSCTL")
    hb = M.MAVLink_heartbeat_message(
        M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, px4_modes.heartbeat_base_mode(posctl, True),
        posctl.custom_mode, M.MAV_STATE_ACTIVE, 3,
    )  # fmt: skip

    async def spoofer(r: Rig, _out: Path) -> None:
        while True:
            spoof.send(bytes(hb.pack(mav)), r.port)
            await asyncio.sleep(0.1)

    try:
        result, _ = asyncio.run(fly_with(mission, tmp_path / "run", spoofer, KEY))
    finally:
        spoof.close()
    assert result.status == "completed" and result.steps_done == 13, result
    assert result.counters["mavlink_unsigned_rejected"] > 50, result.counters


# --- finding 2: no signing ------------------------------------------------------------------------


def test_second_sender_of_the_vehicle_position_refuses_the_start(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Without signing, a spoofer beside the vehicle sends LOCAL_POSITION_NED of system 1 claiming the
    mission start (the vehicle is 9 m away): two senders of one vehicle's position, the mission is
    refused before arming; the vehicle is never armed."""
    caplog.set_level(logging.WARNING, "radarnav.daemon")
    mission = load_mission(DEFAULT)
    data = yaml.safe_load(DEFAULT.read_text())
    spoof = Socket()
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    n0, e0 = mission.flight.origin_ned_m
    claim = (n0 + mission.start_m[0], e0 + mission.start_m[1], -0.0)
    assert data  # the shipped exact mission

    async def spoofer(r: Rig, _out: Path) -> None:
        t_ms = 0
        while True:
            t_ms += 20
            lp = M.MAVLink_local_position_ned_message(t_ms, *claim, 0.0, 0.0, 0.0)
            spoof.send(bytes(lp.pack(mav)), r.port)
            await asyncio.sleep(0.02)

    async def main() -> tuple[DaemonResult, bool]:
        async with rig(mission, None, home_ned_m=(claim[0] + 9.0, claim[1], 0.0)) as r:
            daemon, link, radar = r.daemon(tmp_path / "run", transmit=True)
            task = asyncio.create_task(spoofer(r, tmp_path / "run"))
            try:
                result = await fly(daemon, link, radar, tmp_path / "run")
            finally:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
            return result, r.vehicle.flight.armed

    try:
        result, armed = asyncio.run(main())
    finally:
        spoof.close()
    assert result.status == "aborted" and "from 2 senders" in result.reason, result
    assert not armed and steps(tmp_path / "run") == []


def test_without_signing_the_daemon_warns_that_position_can_be_forged(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A flight without signing states what a spoofer could do (once, before arming)."""
    caplog.set_level(logging.WARNING, "radarnav.daemon")
    mission = load_mission(DEFAULT)

    async def nothing(_r: Rig, _out: Path) -> None:
        await asyncio.sleep(3600)

    result, _ = asyncio.run(fly_with(mission, tmp_path / "run", nothing))
    assert result.status == "completed", result
    warned = [r for r in caplog.records if "MAVLink signing is off" in r.getMessage()]
    assert len(warned) == 1 and "cannot tell a forged LOCAL_POSITION_NED" in warned[0].getMessage()


# --- finding 5: one owner per vehicle --------------------------------------------------------------


def test_second_daemon_refuses_and_sends_nothing_and_the_first_completes(tmp_path: Path) -> None:
    """Daemon A flies; daemon B hears the vehicle armed in OFFBOARD on the GCS output and refuses
    without --take-over, having sent not one frame; a daemon C on A's own run directory is refused
    by the run-directory lock; A completes all 13 steps on the offline trajectory."""
    mission = load_mission(DEFAULT)
    out_a, out_b = tmp_path / "a", tmp_path / "b"

    async def main() -> tuple[DaemonResult, DaemonResult, int, str]:
        async with rig(mission) as r:
            a, link_a, radar_a = r.daemon(out_a, transmit=False)
            fly_a = asyncio.create_task(fly(a, link_a, radar_a, out_a))
            while len(steps(out_a)) < 3:
                assert not fly_a.done(), fly_a
                await asyncio.sleep(0.05)
            with pytest.raises(RunDirLocked) as locked:
                r.daemon(out_a, r.gcs_port)
            b, link_b, radar_b = r.daemon(out_b, r.gcs_port)
            result_b = await fly(b, link_b, radar_b, out_b)
            sent_b = link_b.counters.frames_out
            return await fly_a, result_b, sent_b, str(locked.value)

    result_a, result_b, sent_b, locked = asyncio.run(main())
    assert result_b.status == "refused" and "armed in OFFBOARD under another client" in result_b.reason
    assert "--take-over" in result_b.reason
    assert sent_b == 0  # nothing at all: no HEARTBEAT, no AUTO.LOITER, no setpoint
    assert "in use by another radarnav run" in locked
    assert result_a.status == "completed" and result_a.steps_done == 13, result_a
    assert_live_equals_offline(steps(out_a), offline(DEFAULT, 0)[1])


def test_second_daemon_with_take_over_flies_on(tmp_path: Path) -> None:
    """With --take-over, daemon B (resuming A's checkpoint in its own run directory) takes the vehicle
    armed in OFFBOARD over from A, whose planner is wedged after step 3 while it still streams its
    setpoint (a fake: the reason to take over; without it A flies on while B starts, and B's start
    check rightly refuses a vehicle that is no longer at the checkpoint's point); A is stopped once
    B commands, and B completes the mission."""
    mission = load_mission(DEFAULT)
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    wedge = threading.Event()

    def checkpoint_step() -> int:
        with contextlib.suppress(OSError, ValueError, KeyError):
            return int(json.loads((out_a / "checkpoint.json").read_text())["agent"]["step"])
        return -1

    async def main() -> tuple[DaemonResult, int]:
        async with rig(mission) as r:
            a, link_a, radar_a = r.daemon(out_a, transmit=False)
            real_decide = a.agent.decide

            def wedged_decide(proximity: Any) -> Any:  # runs on the daemon's executor thread
                if a.agent.step >= 3:
                    wedge.wait(60.0)
                return real_decide(proximity)

            a.agent.decide = wedged_decide  # type: ignore[method-assign]
            fly_a = asyncio.create_task(fly(a, link_a, radar_a, out_a))
            while checkpoint_step() < 3:
                assert not fly_a.done(), fly_a
                await asyncio.sleep(0.05)
            out_b.mkdir()
            for name in ("checkpoint.json", "steps.jsonl"):
                if (out_a / name).exists():
                    shutil.copy(out_a / name, out_b / name)
            b, link_b, radar_b = r.daemon(out_b, r.gcs_port, take_over=True)
            fly_b = asyncio.create_task(fly(b, link_b, radar_b, out_b))
            while not link_b.transmitting:
                assert not fly_b.done(), fly_b.result()
                await asyncio.sleep(0.01)
            fly_a.cancel()  # the other client stops once B owns the vehicle
            wedge.set()
            await asyncio.gather(fly_a, return_exceptions=True)
            result_b = await fly_b
            return result_b, link_b.counters.frames_out

    result_b, sent_b = asyncio.run(main())
    assert result_b.status == "completed" and result_b.steps_done == 13, result_b
    assert sent_b > 100
    assert [s["step"] for s in steps(out_b)][-1] == 12


# --- finding 7: a safe state from every phase -----------------------------------------------------


def _slow_takeoff_mission(tmp_path: Path, step_timeout_s: float) -> Mission:
    data = yaml.safe_load(DEFAULT.read_text())
    data.setdefault("flight", {})["step_timeout_s"] = step_timeout_s
    if data.get("world"):
        data["world"] = str((DEFAULT.parent / data["world"]).resolve())
    path = tmp_path / "slow-takeoff.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_mission(path)


@pytest.mark.parametrize(("step_timeout_s", "mode"), [(1.6, "AUTO.LOITER"), (0.7, "AUTO.LAND")])
def test_abort_during_takeoff_ends_in_hold_or_land_verified_from_heartbeat(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, step_timeout_s: float, mode: str
) -> None:
    """A take-off that does not finish (MPC_TKO_SPEED 0.1 m/s, the step timeout shorter than the
    climb): the daemon aborts before OFFBOARD and commands Hold (Land below 0.5 m), confirmed by the
    vehicle's HEARTBEAT; the vehicle is no longer climbing in AUTO.TAKEOFF."""
    caplog.set_level(logging.WARNING, "radarnav.daemon")
    mission = _slow_takeoff_mission(tmp_path, step_timeout_s)

    async def main() -> tuple[DaemonResult, str, float]:
        async with rig(mission) as r:
            assert r.vehicle.set_param("MPC_TKO_SPEED", 0.1)
            daemon, link, radar = r.daemon(tmp_path / "run", transmit=True)
            result = await fly(daemon, link, radar, tmp_path / "run")
            return result, r.vehicle.flight.mode.name, r.vehicle.flight.altitude_m

    result, vehicle_mode, height_m = asyncio.run(main())
    assert result.status == "aborted" and "takeoff failed" in result.reason, result
    assert vehicle_mode == mode, (vehicle_mode, height_m)
    confirmed = [r.getMessage() for r in caplog.records if "safe state" in r.getMessage()]
    assert confirmed and f"{mode} confirmed by HEARTBEAT" in confirmed[-1], confirmed


def test_second_sender_of_the_vehicle_position_mid_mission_holds(tmp_path: Path) -> None:
    """Without signing, a spoofer starts sending LOCAL_POSITION_NED of system 1 (component 1) after
    step 3: the daemon stops advancing at once (two senders of one vehicle's position) and aborts; the
    vehicle ends in Hold and the steps so far equal the offline run's prefix."""
    mission = load_mission(DEFAULT)
    spoof = Socket()
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)

    async def spoofer(r: Rig, out: Path) -> None:
        while len(steps(out)) < 3:
            await asyncio.sleep(0.05)
        t_ms = 0
        while True:
            t_ms += 20
            lp = M.MAVLink_local_position_ned_message(t_ms, 9.0, 9.0, -1.5, 0.0, 0.0, 0.0)
            spoof.send(bytes(lp.pack(mav)), r.port)
            await asyncio.sleep(0.02)

    async def main() -> tuple[DaemonResult, str]:
        async with rig(mission) as r:
            daemon, link, radar = r.daemon(tmp_path / "run", transmit=True)
            task = asyncio.create_task(spoofer(r, tmp_path / "run"))
            try:
                result = await fly(daemon, link, radar, tmp_path / "run")
            finally:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
            await asyncio.sleep(1.5)
            return result, r.vehicle.flight.mode.name

    try:
        result, mode = asyncio.run(main())
    finally:
        spoof.close()
    assert result.status == "aborted" and "senders mid-mission" in result.reason, result
    kept = steps(tmp_path / "run")
    assert 3 <= len(kept) < 13
    assert_live_equals_offline(kept, offline(DEFAULT, 0)[1][: len(kept)])
    assert mode == "AUTO.LOITER", mode


def test_position_senders_count_only_when_they_interleave() -> None:
    """Two senders whose frames interleave are two systems claiming one vehicle; one sender after
    another (a TCP client reconnecting from a new port) is not; a sender silent for 2 s is gone."""
    from planner.service.vehicle_state import VehicleState

    st = VehicleState()
    for where in ("a", "a", "b", "b"):  # a stops, then b (a reconnect)
        st.note_position_source(where)
    assert st.concurrent_position_sources() == []
    for where in ("a", "b", "a", "b"):  # interleaved: a spoofer beside the vehicle
        st.note_position_source(where)
    assert st.concurrent_position_sources() == ["a", "b"]
    st.position_sources["a"] = [s - 10.0 for s in st.position_sources["a"]]  # a silent for 10 s
    assert st.concurrent_position_sources() == []


def test_a_daemon_restarted_at_once_after_its_predecessor_died_is_not_refused(tmp_path: Path) -> None:
    """Daemon A dies mid-mission (its task cancelled: no more setpoints, as after SIGKILL) and B
    starts at once on A's run directory (the lock died with A), without --take-over: the vehicle is
    still armed in OFFBOARD for up to COM_OF_LOSS_T, then its own failsafe takes it out; B waits for
    that instead of refusing, resumes from A's checkpoint and completes the mission equal to the
    offline run."""
    mission = load_mission(DEFAULT)
    out = tmp_path / "run"

    async def main() -> tuple[DaemonResult, str]:
        async with rig(mission) as r:
            a, link_a, radar_a = r.daemon(out)
            fly_a = asyncio.create_task(fly(a, link_a, radar_a, out))
            while len(steps(out)) < 3:
                assert not fly_a.done(), fly_a
                await asyncio.sleep(0.05)
            fly_a.cancel()
            await asyncio.gather(fly_a, return_exceptions=True)
            mode_at_restart = r.vehicle.flight.mode.name
            b, link_b, radar_b = r.daemon(out)
            return await fly(b, link_b, radar_b, out), mode_at_restart

    result, mode_at_restart = asyncio.run(main())
    assert mode_at_restart == "OFFBOARD"  # B found it armed in OFFBOARD, nobody streaming
    assert result.status == "completed" and result.steps_done == 13, result
    assert_live_equals_offline(steps(out), offline(DEFAULT, 0)[1])
