"""The daemon and the bundled vehicle with its radar plugin in one asyncio event loop.

What ``radarnav replay`` composes from two processes (``radarnav sim`` and ``radarnav run``), here in
the test's own loop: the vehicle (``sim.vehicle``) on real loopback UDP, the radar plugin on a real
Zenoh router session, the daemon (``planner.service.daemon.MissionDaemon``) with its MAVLink link,
setpoint stream and radar link as a Zenoh client of that router. No process start-up, and every
object is inspectable: the setpoints the stream sent, the commands the vehicle answered, the phases.
The subprocess tests (``test_service_live``, ``test_faults_daemon``, ``test_stop_signals``) keep
what only a child process shows: exit codes, signals, SIGKILL, the CLI's report.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import socket
from collections.abc import AsyncIterator, Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from planner.agent import Agent
from planner.mission import Mission, load_mission
from planner.protocol.frames import MissionFrame
from planner.protocol.zenoh_config import client_config, open_router, open_session, scan_key
from planner.report.run_report import write_report
from planner.service.daemon import DaemonResult, MissionDaemon
from planner.service.mavlink_link import MavlinkLink
from planner.service.radar_link import RadarLink
from planner.service.setpoints import SetpointStreamer
from sim.mapping import MapMetrics
from sim.radar_outbox import ZenohOutbox
from sim.radar_plugin import RadarPlugin
from sim.radar_vehicle import attach_to_vehicle
from sim.vehicle import Vehicle, VehicleConfig
from sim.vehicle.commands import Command
from sim.world import World, load_world
from tests.live_helpers import (
    DEFAULT,
    ROOT,
    SHIPPED,
    assert_live_equals_offline,
    assert_matches_reference,
    exact_copy,
    offline,
    steps,
)
from tests.ports import free_udp_port

pytestmark = pytest.mark.timeout(180)

M = mavlink
SPEEDUP = 5.0  # as the subprocess tests: the same vehicle clock per wall second


@dataclass
class Flown:
    """What one in-process flight left behind."""

    mission: Mission
    result: DaemonResult
    summary: dict[str, Any]
    out: Path
    vehicle: Vehicle
    streamer: SetpointStreamer
    radar: RadarLink


Extra = Callable[[str, Vehicle], Coroutine[Any, Any, None]]


async def fly(
    mission_path: Path,
    seed: int,
    out: Path,
    *,
    noise: float = 0.0,
    signing_key: bytes | None = None,
    while_flying: Extra | None = None,
    scan_key: bytes | None = None,
) -> Flown:
    """Fly ``mission_path`` with the bundled vehicle, its radar plugin and the daemon in this loop.

    ``noise`` is the vehicle's position-noise scale (``radarnav replay --noise``; 0 = exact);
    ``signing_key`` signs both ends (``--signing-key``), ``scan_key`` authenticates the scans
    (``--scan-key``). ``while_flying(zenoh_endpoint, vehicle)`` runs
    as a task beside the daemon until the daemon returns."""
    mission = load_mission(mission_path)
    assert mission.world_path is not None
    world = load_world(mission.world_path)
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    router, endpoint = open_router()
    try:
        async with vehicle_with_radar(
            mission, world, seed, port, router, noise, signing_key, scan_key
        ) as vehicle:
            session = open_session(client_config(endpoint))
            link = MavlinkLink(f"udpin:127.0.0.1:{port}", target_system=1, signing_key=signing_key)
            radar = RadarLink(
                session, vehicle_id=mission.flight.vehicle_id, radar=mission.radar, scan_key=scan_key
            )
            try:
                await link.open()
                daemon = MissionDaemon(mission, seed, out, link, radar)
                link.attach_tlog(out / "mission.tlog")
                await radar.start()
                extra = asyncio.create_task(while_flying(endpoint, vehicle)) if while_flying else None
                try:
                    result = await daemon.run()
                finally:
                    if extra is not None:
                        extra.cancel()
                        await asyncio.gather(extra, return_exceptions=True)
                agent = daemon.agent
                live = {"status": result.status, "reason": result.reason, "counters": result.counters}
                summary = write_report(out, mission, seed, [r.as_dict() for r in agent.records],
                                       agent.belief, live)  # fmt: skip
            finally:
                await radar.close()
                await link.close()
                session.close()
    finally:
        router.close()
    return Flown(mission, result, summary, out, vehicle, daemon.streamer, radar)


@contextlib.asynccontextmanager
async def vehicle_with_radar(
    mission: Mission,
    world: World,
    seed: int,
    port: int,
    router: Any,
    noise: float,
    key: bytes | None,
    scan_key: bytes | None = None,
) -> AsyncIterator[Vehicle]:
    """The bundled vehicle at the mission start, telemetry to ``port``, its radar plugin on ``router``
    (as ``radarnav sim --mission`` composes them)."""
    frame = MissionFrame(*mission.flight.origin_ned_m, mission.altitude_m)
    home = (frame.origin_n_m + mission.start_m[0], frame.origin_e_m + mission.start_m[1], 0.0)

    def is_blocked(north_m: float, east_m: float) -> bool:
        return world.is_blocked(*frame.ned_to_grid_xy(north_m, east_m))

    config = VehicleConfig(
        remote_host="127.0.0.1", remote_port=port, listen_host="127.0.0.1", listen_port=0,
        speedup=SPEEDUP, position_noise=noise, seed=seed, home_ned_m=home, signing_key=key,
    )  # fmt: skip
    vehicle = Vehicle(config, is_blocked=is_blocked)
    plugin = RadarPlugin(
        ZenohOutbox(router, mission.flight.vehicle_id), world=world, radar=mission.radar, seed=seed,
        frame=frame, start_xy=mission.start_m, scan_key=scan_key,
    )  # fmt: skip
    await vehicle.start()
    try:
        await plugin.start()
        try:
            attach_to_vehicle(plugin, vehicle)
            yield vehicle
        finally:
            await plugin.close()
    finally:
        await vehicle.stop()


def tlog(path: Path, *types: str) -> list[Any]:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match(type=list(types))) is not None:
        out.append(m)
    return out


# --- a whole mission ------------------------------------------------------------------------------


def test_mission_in_one_loop_completes_on_the_lattice_equal_to_offline(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The exact default mission: 13 steps equal to the offline run; every setpoint streamed is a
    lattice point at the mission altitude; the phases in order; the commands the vehicle answered;
    the summary; the stream rate; no collision."""
    caplog.set_level(logging.INFO, "radarnav.daemon")
    f = asyncio.run(fly(DEFAULT, 0, tmp_path / "run"))
    m = f.mission
    assert f.result.status == "completed" and f.result.steps_done == 13, f.result
    live = steps(f.out)
    assert [s["step"] for s in live] == list(range(13))
    assert_live_equals_offline(live, offline(DEFAULT, 0)[1])
    assert_matches_reference(live)  # the recorded reference: a defect live and offline share fails too

    # the summary: status, steps, the trajectory flown, the link's counters
    assert f.summary["status"] == "completed" and f.summary["steps_done"] == 13
    assert f.summary["trajectory_m"] == [s["position_m"] for s in live]
    assert json.loads((f.out / "summary.json").read_text()) == json.loads(json.dumps(f.summary))
    assert f.summary["counters"]["setpoints_sent"] == f.streamer.sent > 100
    assert f.summary["counters"]["mavlink_bad_frames"] == 0 and not f.summary["counters"]["scans_rejected"]
    assert (f.out / "trajectory.png").stat().st_size > 0 and (f.out / "curves.png").stat().st_size > 0

    # every setpoint sent is a lattice point (start + integer metres) of the area, at the altitude
    on, oe = m.flight.origin_ned_m
    sps = tlog(f.out / "mission.tlog", "SET_POSITION_TARGET_LOCAL_NED")
    assert len(sps) == f.streamer.sent
    grid_xy = np.array([(s.x - on, s.y - oe) for s in sps])
    offsets = grid_xy - np.asarray(m.start_m)
    assert np.allclose(offsets, np.round(offsets), atol=1e-4), offsets
    g = m.grid
    assert np.all((grid_xy[:, 0] >= g.x_min_m - 1e-6) & (grid_xy[:, 0] <= g.x_max_m + 1e-6))
    assert np.all((grid_xy[:, 1] >= g.y_min_m - 1e-6) & (grid_xy[:, 1] <= g.y_max_m + 1e-6))
    assert np.allclose([s.z for s in sps], -m.altitude_m, atol=1e-4)
    streamed = {(round(float(x), 3), round(float(y), 3)) for x, y in grid_xy}
    assert {(round(x, 3), round(y, 3)) for x, y in (s["position_m"] for s in live)} <= streamed
    gaps = np.diff(np.asarray(f.streamer.send_times))
    assert np.percentile(gaps, 99) < 0.1, np.percentile(gaps, 99)  # >= 10 Hz (20 Hz nominal)

    # the phases, in order, each once
    phases = [
        r.getMessage()[len("phase: ") :] for r in caplog.records if r.getMessage().startswith("phase: ")
    ]
    firsts = list(dict.fromkeys(phases))
    assert firsts[:5] == ["connecting", "arming", "taking off", "entering OFFBOARD", "flying"], phases
    assert "scanning" in firsts

    # the commands the vehicle answered (normalised as its dispatcher does): arm, take off to home
    # AMSL + altitude, OFFBOARD; each ACCEPTED
    frames = tlog(f.out / "mission.tlog", "COMMAND_LONG", "COMMAND_ACK")
    sent = [Command.from_long(c, ("127.0.0.1", 0)) for c in frames if c.get_type() == "COMMAND_LONG"]
    acks = {a.command: a.result for a in frames if a.get_type() == "COMMAND_ACK"}
    kinds = [c.command for c in sent]
    arm = kinds.index(M.MAV_CMD_COMPONENT_ARM_DISARM)
    takeoff = kinds.index(M.MAV_CMD_NAV_TAKEOFF)
    assert arm < takeoff < kinds.index(M.MAV_CMD_DO_SET_MODE)
    assert sent[arm].p1 == 1.0
    assert sent[takeoff].p7 == pytest.approx(f.vehicle.home_amsl_m + m.altitude_m, abs=0.01)
    offboard = [c for c in sent if c.command == M.MAV_CMD_DO_SET_MODE]
    assert offboard and int(offboard[0].p2) == 6  # PX4 main mode OFFBOARD
    for cmd in (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_SET_MODE):
        assert acks[cmd] == M.MAV_RESULT_ACCEPTED, (cmd, acks)

    # the vehicle: hovering (end action Hold) at the last lattice point, no collision
    assert f.vehicle.collisions == 0
    assert f.vehicle.mode_name == "AUTO.LOITER" and f.vehicle.armed and f.vehicle.in_air
    last = live[-1]["position_m"]
    n, e, _ = f.vehicle.position_ned
    assert abs(n - on - last[0]) < 0.1 and abs(e - oe - last[1]) < 0.1


# --- live == offline, moved here from the subprocess tests (the child process was not the subject) --


def test_exploration_equals_offline(tmp_path: Path) -> None:
    """An ε-schedule mission (exploration moves) live equals offline; also above the guard's default
    3 m ceiling: the daemon guards with the mission's ceiling."""
    mission = exact_copy(ROOT / "missions" / "paper-4x4-t2-eps.yaml", tmp_path)
    data = yaml.safe_load(mission.read_text())
    data["altitude_m"], data["flight"]["ceiling_m"] = 3.5, 4.0
    mission.write_text(yaml.safe_dump(data, sort_keys=False))
    f = asyncio.run(fly(mission, 7, tmp_path / "run"))
    assert f.result.status == "completed", f.result
    live = steps(f.out)
    assert any(s["explored"] for s in live)
    assert_live_equals_offline(live, offline(mission, 7)[1])


def test_malformed_scans_are_rejected_counted_and_the_mission_continues(tmp_path: Path) -> None:
    """Random bytes published on the scan key all along (another Zenoh client): each is rejected
    and counted, the mission completes equal to the offline run."""

    async def garbage(endpoint: str, _vehicle: Vehicle) -> None:
        session = open_session(client_config(endpoint))
        try:
            pub = session.declare_publisher(scan_key("uav1"))
            rng = np.random.default_rng(0)
            while True:
                pub.put(rng.bytes(int(rng.integers(1, 400))))
                await asyncio.sleep(0.05)
        finally:
            session.close()

    f = asyncio.run(fly(DEFAULT, 0, tmp_path / "run", while_flying=garbage))
    assert f.result.status == "completed", f.result
    summary = json.loads((f.out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert sum(summary["counters"]["scans_rejected"].values()) > 10
    assert_live_equals_offline(steps(f.out), offline(DEFAULT, 0)[1])


def test_signed_flight_and_an_unsigned_command_is_ignored(tmp_path: Path) -> None:
    """Both ends sign (MAVLink 2 signing); an intruder's unsigned pilot-takeover mode change, sent to
    the vehicle every 0.1 s, is ignored: the mission completes and the daemon saw no unsigned frame."""
    key = bytes(range(32))

    async def intruder(_endpoint: str, vehicle: Vehicle) -> None:
        mav = M.MAVLink(None, srcSystem=7, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while True:
                cmd = M.MAVLink_command_long_message(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)
                s.sendto(cmd.pack(mav), ("127.0.0.1", vehicle.listen_port))
                await asyncio.sleep(0.1)

    f = asyncio.run(fly(DEFAULT, 0, tmp_path / "run", signing_key=key, while_flying=intruder))
    assert f.result.status == "completed", f.result
    summary = json.loads((f.out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps_done"] == 13
    assert summary["counters"]["mavlink_unsigned_rejected"] == 0  # the vehicle signs everything it sends
    assert f.vehicle.rejected_frames > 0  # the intruder was heard and refused


def test_px4_stock_noise_completes_without_stalling(tmp_path: Path) -> None:
    """The shipped mission on the vehicle's default PX4-like noise (hover error 0.39 m mean): every
    step completes, hops stay near PX4's 1 m hop time, no collision, the map stays good."""
    f = asyncio.run(fly(SHIPPED, 1, tmp_path / "run", noise=1.0))
    assert f.result.status == "completed" and f.result.steps_done == 13, f.result
    live = steps(f.out)
    hops = [s["hop_s"] for s in live]
    assert len(hops) == 13 and np.median(hops) <= 2.5 and max(hops) <= 6.0, hops  # vehicle clock
    assert f.vehicle.collisions == 0
    mission = f.mission
    agent = Agent.restore(mission, 1, json.loads((f.out / "checkpoint.json").read_text())["agent"])
    assert mission.world_path is not None
    metrics = MapMetrics.of(agent.belief, load_world(mission.world_path).occupancy())
    assert metrics.error_rate_observed <= 0.10, metrics  # noise-free runs: 0.01-0.05


def test_a_vehicle_that_disarms_itself_as_the_takeoff_arrives_is_armed_again(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The race a resumed daemon met in a suite run: landed after an offboard loss, the vehicle was
    armed when the daemon looked and auto-disarmed (COM_DISARM_LAND) just before the take-off
    arrived; PX4 then accepts NAV_TAKEOFF and stays on the ground, disarmed. The daemon must see the
    disarm, arm again and take off (not wait its step timeout and abort). FAKE, named: the real
    vehicle cannot time its auto-disarm to one command on demand, so the test disarms it (the
    vehicle's own force-disarm, as COM_DISARM_LAND does) right before the first take-off is applied."""
    caplog.set_level(logging.WARNING, "radarnav.daemon")
    takeoffs: list[bool] = []  # armed when each take-off was applied

    async def disarm_before_the_first_takeoff(_endpoint: str, vehicle: Vehicle) -> None:
        real = vehicle.flight.takeoff

        def takeoff(altitude_m: float | None) -> Any:
            if not takeoffs:
                vehicle.flight.disarm(force=True, reason="auto disarm after landing")
            takeoffs.append(vehicle.armed)
            return real(altitude_m)

        vehicle.flight.takeoff = takeoff  # type: ignore[method-assign]

    f = asyncio.run(fly(DEFAULT, 0, tmp_path / "run", while_flying=disarm_before_the_first_takeoff))
    assert f.result.status == "completed" and f.result.steps_done == 13, f.result
    assert takeoffs == [False, True]
    warnings = [r.getMessage() for r in caplog.records if r.name == "radarnav.daemon"]
    assert any("takeoff attempt 1" in w and "disarmed" in w and "arming again" in w for w in warnings), (
        warnings
    )
    assert_live_equals_offline(steps(f.out), offline(DEFAULT, 0)[1])
