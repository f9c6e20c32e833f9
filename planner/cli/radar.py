"""``radarnav radar``: the simulated radar payload beside any MAVLink vehicle (standalone mode).

The vehicle's pose comes from its LOCAL_POSITION_NED (position, velocity, ``time_boot_ms``) and
ATTITUDE (yaw) telemetry, read from UDP with an asyncio datagram endpoint and pymavlink's parser.
The radar plugin's settle detector runs on that stream; scans go out on Zenoh
(``radarnav/<id>/radar/scan``, trigger ``radarnav/<id>/radar/trigger``, token ``radarnav/<id>/alive``).

This is a top-layer command, so it may import ``sim`` (the true world lives there).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import signal
from pathlib import Path
from typing import Any

from planner.cli.common import add_zenoh_args, floats, zenoh_config_from_args, zenoh_mode_from_args
from planner.validation import ConfigError

log = logging.getLogger("radarnav.radar")

#: MAVLink identity of this payload when it sends HEARTBEATs (udpout only).
PAYLOAD_SYSID = 1
PAYLOAD_COMPID = 158  # MAV_COMP_ID_PERIPHERAL


def parse_mavlink_endpoint(text: str) -> tuple[str, str, int]:
    """``udpin:HOST:PORT`` (listen) or ``udpout:HOST:PORT`` / ``udp:HOST:PORT`` (send to)."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout", "udp") or not parts[1]:
        raise ConfigError(f"--mavlink {text!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    try:
        port = int(parts[2])
    except ValueError:
        raise ConfigError(f"--mavlink {text!r}: port {parts[2]!r} is not an integer") from None
    if not 0 < port < 65536:
        raise ConfigError(f"--mavlink {text!r}: port {port} is outside 1..65535")
    return ("udpout" if parts[0] == "udp" else parts[0]), parts[1], port


class TelemetryReader(asyncio.DatagramProtocol):
    """Turns LOCAL_POSITION_NED (+ the latest ATTITUDE yaw) of one system into ``VehiclePose``s.

    The first system id that sends LOCAL_POSITION_NED is followed (or ``target_system`` if given);
    frames of other systems and undecodable datagrams are counted and ignored.
    """

    def __init__(self, on_pose: Any, target_system: int | None = None) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        self._mavlink2 = mavlink2
        self.mav = mavlink2.MAVLink(None, srcSystem=PAYLOAD_SYSID, srcComponent=PAYLOAD_COMPID)
        self.mav.robust_parsing = True
        self.on_pose = on_pose
        self.target_system = target_system
        self.yaw_rad: float | None = None
        self.peer: tuple[str, int] | None = None
        self.transport: asyncio.DatagramTransport | None = None
        self.n_positions = 0
        self.n_bad = 0
        self.n_other_system = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable while the peer is down
        log.debug("udp error: %s", exc)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # a malformed datagram must never stop the reader
            self.n_bad += 1
            return
        for msg in msgs:
            self._handle(msg, addr)

    def _handle(self, msg: Any, addr: tuple[str, int]) -> None:
        from sim.radar_plugin import VehiclePose

        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.n_bad += 1
            return
        src = msg.get_srcSystem()
        if self.target_system is not None and src != self.target_system:
            self.n_other_system += 1
            return
        if kind == "ATTITUDE":
            if math.isfinite(msg.yaw):
                self.yaw_rad = float(msg.yaw)
        elif kind == "LOCAL_POSITION_NED":
            if self.target_system is None:
                self.target_system = src
                log.info("following MAVLink system %d at %s:%d", src, *addr)
            self.peer = addr
            vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            if not all(math.isfinite(v) for v in vals):
                self.n_bad += 1
                return
            from planner.protocol.frames import NedPose

            self.n_positions += 1
            self.on_pose(
                VehiclePose(
                    time_s=msg.time_boot_ms / 1000.0,
                    pose=NedPose(float(msg.x), float(msg.y), float(msg.z), self.yaw_rad or 0.0),
                    velocity_ned_m_s=(float(msg.vx), float(msg.vy), float(msg.vz)),
                )
            )

    def send_heartbeat(self, dest: tuple[str, int]) -> None:
        if self.transport is None:
            return
        m = self._mavlink2
        hb = self.mav.heartbeat_encode(
            m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE
        )
        self.transport.sendto(bytes(hb.pack(self.mav)), dest)


async def run_radar(args: argparse.Namespace) -> int:
    from planner.math.radar import RadarConfig
    from planner.protocol.frames import MissionFrame
    from planner.protocol.scan import VEHICLE_ID_RE
    from planner.protocol.zenoh_config import open_session
    from sim.radar_plugin import RadarPlugin, SettleConfig
    from sim.world import load_world

    if not VEHICLE_ID_RE.match(args.vehicle_id):
        raise ConfigError(f"--vehicle-id {args.vehicle_id!r}: expected 1-64 characters of [A-Za-z0-9_-]")
    mode, host, port = parse_mavlink_endpoint(args.mavlink)
    world = load_world(args.world)
    radar = RadarConfig(array=args.array)
    if len(args.origin_ned) != 2:
        raise ConfigError(f"--origin-ned: expected N,E, got {list(args.origin_ned)}")
    if not (math.isfinite(args.altitude_m) and args.altitude_m > 0):
        raise ConfigError(f"--altitude-m {args.altitude_m}: expected a positive number")
    frame = MissionFrame(args.origin_ned[0], args.origin_ned[1], args.altitude_m)
    start: tuple[float, float] | None = None
    if args.start is not None:
        if len(args.start) != 2:
            raise ConfigError(f"--start: expected X,Y, got {list(args.start)}")
        start = (args.start[0], args.start[1])
        if not world.grid.contains(*start):
            raise ConfigError(f"--start {list(start)} m is outside the area of world {world.name}")
    conf = zenoh_config_from_args(args)
    zmode = zenoh_mode_from_args(args)
    settle = SettleConfig(alt_tol_m=None if args.no_altitude_check else 0.10)

    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    session = open_session(conf)
    plugin = RadarPlugin(
        session,
        vehicle_id=args.vehicle_id,
        world=world,
        radar=radar,
        seed=args.seed,
        frame=frame,
        start_xy=start,
        settle=settle,
    )
    transport: asyncio.DatagramTransport | None = None
    hb_task: asyncio.Task[None] | None = None
    try:
        await plugin.start()
        reader = TelemetryReader(plugin.feed_pose, args.target_system)
        try:
            if mode == "udpin":
                transport, _ = await loop.create_datagram_endpoint(lambda: reader, local_addr=(host, port))
            else:
                transport, _ = await loop.create_datagram_endpoint(lambda: reader, local_addr=("0.0.0.0", 0))
        except OSError as exc:
            raise ConfigError(f"--mavlink {args.mavlink}: cannot open the UDP endpoint: {exc}") from None

        if mode == "udpout":
            dest = (host, port)

            async def heartbeats() -> None:
                while True:
                    reader.send_heartbeat(dest)
                    await asyncio.sleep(1.0)

            hb_task = asyncio.create_task(heartbeats())
        print(
            f"radar: {args.vehicle_id} ready: world {world.name}, array {args.array}, seed {args.seed}, "
            f"mavlink {args.mavlink}, zenoh {zmode or 'from config'} "
            f"{' '.join(args.zenoh_listen or args.zenoh_connect or [])}",
            flush=True,
        )
        await stop.wait()
        log.info(
            "radar: stopping (%d positions, %d scans published, %d trigger replies, %d bad datagrams)",
            reader.n_positions,
            plugin.n_published,
            plugin.n_replied,
            reader.n_bad,
        )
    finally:
        if hb_task is not None:
            hb_task.cancel()
            await asyncio.gather(hb_task, return_exceptions=True)
        if transport is not None:
            transport.close()
        await plugin.close()
        with contextlib.suppress(Exception):
            session.close()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    return 0


def cmd_radar(args: argparse.Namespace) -> int:
    return asyncio.run(run_radar(args))


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "radar",
        help="simulated radar payload on Zenoh beside a MAVLink vehicle",
        description="Publish radar scans of a true world at the pose of a MAVLink vehicle, over Zenoh.",
    )
    r.add_argument("--world", type=Path, default=Path("missions/worlds/paper-room.yaml"))
    r.add_argument(
        "--mavlink",
        default="udpin:127.0.0.1:14550",
        help="telemetry: udpin:HOST:PORT (listen) or udpout:HOST:PORT (send HEARTBEATs there, read replies)",
    )
    r.add_argument("--target-system", type=int, default=None, help="MAVLink system id (default: first seen)")
    add_zenoh_args(r)
    r.add_argument("--vehicle-id", default="uav1")
    r.add_argument("--array", choices=["4x4", "10x10"], default="10x10")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument(
        "--origin-ned", type=floats, default=(0.0, 0.0), metavar="N,E", help="grid origin in local NED"
    )
    r.add_argument("--altitude-m", type=float, default=1.5)
    r.add_argument(
        "--start",
        type=floats,
        default=None,
        metavar="X,Y",
        help="mission start (grid frame): the UAV lattice is start + integer metres; "
        "default: the first settled point, rounded to the world's grid",
    )
    r.add_argument(
        "--no-altitude-check",
        action="store_true",
        help="settle detection ignores the height (default: within 0.10 m of --altitude-m)",
    )
    r.set_defaults(func=cmd_radar)
