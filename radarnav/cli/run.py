"""``radarnav run``: the companion-computer daemon against PX4 or the bundled simulated vehicle."""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from planner.validation import ConfigError
from radarnav.cli.common import (
    add_figure_args,
    add_zenoh_args,
    figure_output,
    make_out_dir,
    out_dir,
    seed,
    system_id,
    wait_seconds,
    zenoh_config_from_args,
)

log = logging.getLogger("radarnav.run")

if TYPE_CHECKING:
    import zenoh

    from planner.service.mavlink_link import MavlinkLink

#: ``--wait-s`` default: how long ``run`` waits for the Zenoh router and the vehicle at start-up.
WAIT_S_DEFAULT = 30.0
#: Retry period while waiting for the router.
WAIT_RETRY_S = 0.5


class StoppedWhileWaiting(Exception):
    """SIGINT/SIGTERM while waiting for the router or the vehicle: nothing was sent, nothing written."""


async def wait_for_router(conf: zenoh.Config, deadline: float, stopped: Callable[[], bool]) -> zenoh.Session:
    """Open the Zenoh session, retrying while the router is not reachable yet, until ``deadline``
    (``time.monotonic``); a stop request ends the wait (``StoppedWhileWaiting``). Any other session
    error, and the last one at the deadline, is a ``ConfigError`` (exit 2)."""
    from planner.protocol.zenoh_config import open_session

    said = False
    while True:
        try:
            return await asyncio.to_thread(open_session, conf)
        except ConfigError as exc:
            if stopped():
                raise StoppedWhileWaiting("the Zenoh router") from None
            if "Unable to connect" not in str(exc):
                raise
            if time.monotonic() >= deadline:
                raise ConfigError(f"{exc} (gave up after --wait-s)") from None
            if not said:
                log.info("waiting for the Zenoh router (up to %.0f s): %s", deadline - time.monotonic(), exc)
                said = True
        await asyncio.sleep(min(WAIT_RETRY_S, max(0.0, deadline - time.monotonic())))
        if stopped():
            raise StoppedWhileWaiting("the Zenoh router")


async def wait_for_vehicle(
    link: MavlinkLink, where: str, deadline: float, stopped: Callable[[], bool]
) -> None:
    """Wait for the vehicle's HEARTBEAT until ``deadline``; a stop request ends the wait
    (``StoppedWhileWaiting``); none by the deadline is a ``ConfigError`` (exit 2, nothing written)."""
    logged = False
    while True:
        remaining = deadline - time.monotonic()
        if await link.wait_for(lambda s: s.heartbeat_age_s() < 2.0, max(0.0, min(0.25, remaining))):
            return
        if stopped():
            raise StoppedWhileWaiting("the vehicle")
        if remaining <= 0:
            raise ConfigError(f"--mavlink {where}: no vehicle HEARTBEAT (gave up after --wait-s)")
        if not logged:
            log.info("waiting for the vehicle's heartbeat on %s (up to %.0f s)", where, remaining)
            logged = True


async def run_daemon(args: argparse.Namespace) -> int:
    """The daemon (``_run_daemon``); SIGINT/SIGTERM while waiting for the router or the vehicle ends it
    with exit 0 before anything is sent or written."""
    try:
        return await _run_daemon(args)
    except StoppedWhileWaiting as exc:
        print(f"run: stopped while waiting for {exc}; nothing sent, nothing written", flush=True)
        return 0


async def _run_daemon(args: argparse.Namespace) -> int:
    from planner import atomic_files
    from planner.mission import load_mission
    from planner.protocol.endpoints import Endpoint, EndpointError
    from planner.protocol.scan_plausibility import ScanLimits
    from planner.report.map_export import export_map
    from planner.report.run_report import write_report
    from planner.service.checkpoint import CheckpointError
    from planner.service.daemon import MissionDaemon
    from planner.service.mavlink_link import MavlinkLink
    from planner.service.mavlink_transport import LinkError
    from planner.service.radar_link import RadarLink
    from planner.service.run_lock import RunDirLocked
    from planner.service.signing import KeyFileError, load_signing_key

    # SIGINT/SIGTERM from the first moment: before the daemon exists they are remembered and handed
    # to it, so a stop while starting up ends as "interrupted", exit 0, like one in any later phase.
    loop = asyncio.get_running_loop()
    daemon: MissionDaemon | None = None
    stop_requested = False

    def on_signal() -> None:
        nonlocal stop_requested
        stop_requested = True
        if daemon is not None:
            daemon.request_stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal)

    # Everything is validated and every endpoint opened before anything is written into --out.
    mission = load_mission(args.mission)
    world_file = getattr(args, "world", None) or mission.world_path
    if world_file is not None:  # the start-point check of simulate/replay (no world: the first scan decides)
        from sim.world import check_world, load_world

        check_world(mission, load_world(world_file), str(args.mission))
    try:
        endpoint = Endpoint.parse(args.mavlink)
        key = load_signing_key(args.signing_key) if args.signing_key else None
        scan_key_file = getattr(args, "scan_key", None)
        scan_key = load_signing_key(scan_key_file, "--scan-key") if scan_key_file else None
    except (EndpointError, KeyFileError) as exc:
        raise ConfigError(str(exc)) from None
    out: Path = args.out
    if out.exists() and not out.is_dir():  # also checked by the --out type; kept for callers
        raise ConfigError(f"--out = {str(out)!r} exists and is not a directory")
    conf = zenoh_config_from_args(args)
    deadline = time.monotonic() + getattr(args, "wait_s", WAIT_S_DEFAULT)
    # silent until the daemon owns the vehicle: a refusing daemon sends nothing at all
    link = MavlinkLink(endpoint, target_system=args.target_system, signing_key=key, transmit=False)
    try:
        await link.open()
    except LinkError as exc:
        raise ConfigError(str(exc)) from None
    try:
        session = await wait_for_router(conf, deadline, lambda: stop_requested)
    except BaseException:
        await link.close()
        raise
    radar = RadarLink(
        session,
        vehicle_id=mission.flight.vehicle_id,
        radar=mission.radar,
        scan_key=scan_key,
        limits=ScanLimits.of(mission.radar, mission.detector.link),
    )
    try:
        await wait_for_vehicle(link, args.mavlink, deadline, lambda: stop_requested)
        make_out_dir(out)
        try:  # reads (resumes) a checkpoint in --out: a foreign one is refused before we write
            daemon = MissionDaemon(mission, args.seed, out, link, radar, take_over=args.take_over)
        except (CheckpointError, RunDirLocked) as exc:
            raise ConfigError(str(exc)) from None
        except OSError as exc:  # a full or unwritable --out before anything is sent to the vehicle
            raise ConfigError(out_write_error(out, exc)) from None
        try:  # a full or vanished --out before anything is sent to the vehicle: an input error, exit 2
            atomic_files.write_text(out / "mission.yaml", mission_yaml(mission))
            link.attach_tlog(out / "mission.tlog")
        except OSError as exc:
            raise ConfigError(out_write_error(out, exc)) from None
    except BaseException:
        await link.close()
        session.close()
        raise
    try:
        await radar.start()
        if stop_requested:
            daemon.request_stop()
        result = await daemon.run()
        agent = daemon.agent
        records = [r.as_dict() for r in agent.records]
        live = {"status": result.status, "reason": result.reason, "counters": result.counters}
        report_error = None
        try:  # every file atomic: a full disk or a vanished --out leaves no 0-byte or torn file
            write_report(
                out,
                mission,
                args.seed,
                records,
                agent.belief,
                live,
                figure_output(args),
                target_belief=agent.target_belief,
            )
            export_map(out, "map", mission.grid, agent.belief.belief, mission.flight.origin_ned_m)
        except OSError as exc:
            report_error = str(exc)
            log.error("run report not written: %s", exc)
    finally:
        await radar.close()
        await link.close()
        session.close()
    print(
        f"run: {mission.name} seed {args.seed}: {result.status}"
        + (f" ({result.reason})" if result.reason else "")
        + f", {result.steps_done}/{mission.steps} steps"
        + f", H = {agent.belief.entropy():.1f} nats -> {out}"
        + (f"; report NOT written ({report_error})" if report_error else ""),
        flush=True,
    )
    return 0 if result.status in ("completed", "interrupted") and report_error is None else 3


def out_write_error(out: Path, exc: OSError) -> str:
    """The input error of a ``--out`` that cannot be written (``FileWriteError`` names its file)."""
    from planner.atomic_files import FileWriteError

    what = str(exc) if isinstance(exc, FileWriteError) else f"cannot write: {exc.strerror or exc}"
    return f"--out = {str(out)!r}: {what}"


def mission_yaml(mission: object) -> str:
    import yaml

    data = json.loads(mission.model_dump_json())  # type: ignore[attr-defined]
    return yaml.safe_dump(data, sort_keys=False)


def cmd_run(args: argparse.Namespace) -> int:
    return asyncio.run(run_daemon(args))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly a mission: the companion-computer daemon (MAVLink + Zenoh)")
    p.add_argument("mission", type=Path, help="a bundled mission (radarnav missions) or a mission YAML")
    p.add_argument(
        "--mavlink",
        default="udpin:0.0.0.0:14540",
        help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or serial:DEVICE[:BAUD] "
        "(default baud 57600)",
    )
    p.add_argument(
        "--target-system",
        type=system_id,
        default=None,
        help="MAVLink system id of the vehicle (default: the first autopilot heard)",
    )
    p.add_argument(
        "--signing-key", type=Path, default=None, help="MAVLink 2 signing key file (32 bytes, mode 600)"
    )
    p.add_argument(
        "--scan-key",
        type=Path,
        default=None,
        help="scan authentication key file shared with the radar (32 bytes, mode 600; "
        "docs/scan-format.md version 2); without it scans are unauthenticated (a warning)",
    )
    add_zenoh_args(p)
    p.add_argument(
        "--wait-s",
        type=wait_seconds,
        default=WAIT_S_DEFAULT,
        help="at start-up, wait this long for the Zenoh router and the vehicle's heartbeat before giving "
        "up (exit 2); SIGINT/SIGTERM while waiting: exit 0, nothing sent",
    )
    p.add_argument(
        "--seed", type=seed, default=0, help="0 <= S < 2**32 (the random streams, docs/model.md E.4)"
    )
    p.add_argument("--out", type=out_dir, required=True, help="run directory (resumes from its checkpoint)")
    add_figure_args(p)
    p.add_argument(
        "--take-over",
        action="store_true",
        help="fly a vehicle found armed in OFFBOARD under another client (default: refuse, send nothing)",
    )
    p.set_defaults(func=cmd_run)
