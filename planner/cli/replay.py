"""``radarnav replay``: the bundled simulated vehicle + radar (a ``radarnav sim`` child process,
which also routes Zenoh) on free loopback ports, the daemon flying the mission against it, report.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from planner.cli.common import make_out_dir, out_dir, seed, speedup
from planner.cli.sim import add_noise_arg
from planner.validation import ConfigError


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class SimHandle:
    """A running ``radarnav sim`` child: where the daemon listens, the Zenoh router, the sim's input port."""

    mavlink: str  # the daemon's endpoint (udpin:127.0.0.1:PORT): the sim sends its telemetry there
    zenoh: str  # the sim's Zenoh router endpoint
    listen_port: int  # the sim's MAVLink input port
    proc: subprocess.Popen[bytes]


@contextlib.contextmanager
def bundled_sim(
    mission: Path,
    world: Path,
    seed: int,
    speedup: float,
    log_path: Path,
    extra: list[str] | None = None,
    noise: float = 0.0,
) -> Iterator[SimHandle]:
    """Start ``radarnav sim`` for ``mission`` on free loopback ports and wait until it is ready.

    ``noise`` is the vehicle's position-noise scale (``radarnav sim --noise``): 0, the default of this
    harness, is the exact vehicle the live == offline tests need; ``radarnav replay`` passes its own
    ``--noise`` (default 1, PX4's stock noise)."""
    from planner.protocol.zenoh_config import free_tcp_port

    udp_out, udp_in, tcp = free_udp_port(), free_udp_port(), free_tcp_port()
    zenoh_ep = f"tcp/127.0.0.1:{tcp}"
    cmd = [
        sys.executable, "-m", "planner.cli", "sim", "--mission", str(mission), "--world", str(world),
        "--seed", str(seed), "--speedup", str(speedup), "--noise", str(noise),
        "--mavlink-out", f"udp:127.0.0.1:{udp_out}",
        "--mavlink-in", f"127.0.0.1:{udp_in}", "--zenoh-listen", zenoh_ep, *(extra or []),
    ]  # fmt: skip
    log = log_path.open("ab")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30.0
        while b"sim: vehicle" not in log_path.read_bytes():
            if proc.poll() is not None:
                raise ConfigError(f"the simulated vehicle exited with code {proc.returncode}; see {log_path}")
            if time.monotonic() > deadline:
                raise ConfigError(f"the simulated vehicle did not start within 30 s; see {log_path}")
            time.sleep(0.05)
        yield SimHandle(f"udpin:127.0.0.1:{udp_out}", zenoh_ep, udp_in, proc)
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()


def cmd_replay(args: argparse.Namespace) -> int:
    from planner.cli.run import run_daemon
    from planner.mission import load_mission
    from sim.world import check_world, load_world

    mission = load_mission(args.mission)
    world = args.world or mission.world_path
    if world is None:
        raise ConfigError(f"mission {args.mission}: no world file (set `world:` or give --world)")
    check_world(mission, load_world(world), str(args.mission))  # as simulate does, before anything starts
    out = make_out_dir(args.out)
    sim_log = out / "sim.log"
    extra = ["--estimate-error", str(args.estimate_error)]
    with bundled_sim(args.mission, Path(world), args.seed, args.speedup, sim_log, extra, args.noise) as sim:
        run_args = argparse.Namespace(
            mission=args.mission, mavlink=sim.mavlink, target_system=1, signing_key=None, seed=args.seed,
            out=out, zenoh_connect=[sim.zenoh], zenoh_listen=[], zenoh_mode="client", zenoh_config=None,
            world=Path(world),
        )  # fmt: skip
        return asyncio.run(run_daemon(run_args))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="fly a mission against the bundled simulated vehicle on loopback")
    p.add_argument("mission", type=Path)
    p.add_argument("--world", type=Path, default=None, help="default: the mission's world")
    p.add_argument("--seed", type=seed, default=0, help="0 <= S < 2**32")
    add_noise_arg(p)
    p.add_argument(
        "--speedup",
        type=speedup,
        default=os.environ.get("RADARNAV_SPEEDUP", "5"),  # a string: argparse checks it with the type
        help="simulated clock / wall clock, 0 < X <= 1000 (default 5, or $RADARNAV_SPEEDUP)",
    )
    p.add_argument("--out", type=out_dir, required=True, help="report directory (created)")
    p.set_defaults(func=cmd_replay)
