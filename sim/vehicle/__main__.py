"""Run the simulated vehicle standalone.

Example: ``python -m sim.vehicle --mavlink-out udp:127.0.0.1:14540 --mavlink-in 14580 --speedup 1``.
Exits with code 0 on SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys

from sim.vehicle.config import VehicleConfig
from sim.vehicle.vehicle import Vehicle


def _triple(text: str) -> tuple[float, float, float]:
    parts = [float(p) for p in text.split(",")]
    if len(parts) != 3:
        raise argparse.ArgumentTypeError("expected N,E,D")
    return parts[0], parts[1], parts[2]


def build_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    p = argparse.ArgumentParser(
        prog="python -m sim.vehicle", description="Simulated PX4-like vehicle speaking MAVLink 2 over UDP."
    )
    p.add_argument(
        "--mavlink-out", default="udp:127.0.0.1:14540", help="where telemetry goes (udp:HOST:PORT)"
    )
    p.add_argument("--mavlink-in", default="14580", help="UDP port (or HOST:PORT) to listen on")
    p.add_argument("--gcs-out", default=None, help="extra telemetry output, udp:HOST:PORT")
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--compid", type=int, default=1)
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--home-ned", type=_triple, default=(0.0, 0.0, 0.0), help="start/home N,E,D in metres")
    p.add_argument("--signing-key", default=None, help="MAVLink 2 signing key, 64 hex digits")
    p.add_argument("--log-level", default="INFO")
    return p


def config_from_args(args: argparse.Namespace) -> VehicleConfig:
    """Turn parsed options into a :class:`VehicleConfig`."""
    key = bytes.fromhex(args.signing_key) if args.signing_key else None
    return VehicleConfig.from_endpoints(
        args.mavlink_out,
        args.mavlink_in,
        args.gcs_out,
        sysid=args.sysid,
        compid=args.compid,
        speedup=args.speedup,
        home_ned_m=args.home_ned,
        signing_key=key,
    )


async def run_until_signalled(config: VehicleConfig) -> None:
    """Run a vehicle until SIGINT or SIGTERM."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    vehicle = Vehicle(config)
    await vehicle.start()
    try:
        await stop.wait()
    finally:
        await vehicle.stop()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        config = config_from_args(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        asyncio.run(run_until_signalled(config))
    except OSError as exc:  # e.g. the listen port is taken
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
