"""``radarnav replay``: the bundled simulated vehicle + radar (``radarnav.bundled_sim``) on free
loopback ports, the daemon flying the mission against it, report.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import tempfile
from pathlib import Path

from planner.validation import ConfigError
from radarnav.bundled_sim import bundled_sim
from radarnav.cli.common import add_figure_args, make_out_dir, out_dir, seed, speedup
from radarnav.cli.monitor import DEFAULT_HTTP, http_address
from radarnav.cli.sim import add_noise_arg


def cmd_replay(args: argparse.Namespace) -> int:
    from planner.mission import load_mission
    from planner.service.signing import write_key_file
    from radarnav.cli.run import run_daemon
    from sim.world import check_world, load_world

    mission = load_mission(args.mission)
    world = args.world or mission.world_path
    if world is None:
        raise ConfigError(f"mission {args.mission}: no world file (set `world:` or give --world)")
    check_world(mission, load_world(world), str(args.mission))  # as simulate does, before anything starts
    out = make_out_dir(args.out)
    sim_log = out / "sim.log"
    extra = ["--estimate-error", str(args.estimate_error)]
    # the bundled pair authenticates its scans with a fresh key of this run only (docs/security.md)
    key_dir = tempfile.TemporaryDirectory(prefix="radarnav-replay-")
    key_file = write_key_file(Path(key_dir.name) / "scan.key")
    extra += ["--scan-key", str(key_file)]
    pair = bundled_sim(args.mission, Path(world), args.seed, args.speedup, sim_log, extra, args.noise)
    with key_dir, pair as sim, contextlib.ExitStack() as monitor:
        if args.monitor is not None:  # the live page, subscribed to the same router as the daemon
            from radarnav.monitor.child import monitor_child

            url = monitor.enter_context(monitor_child(sim.zenoh, *args.monitor))
            print(f"monitor: {url} (stops with the replay; `radarnav monitor --replay {out}` plays it back)",
                  flush=True)  # fmt: skip
        run_args = argparse.Namespace(
            mission=args.mission, mavlink=sim.mavlink, target_system=1, signing_key=None, seed=args.seed,
            out=out, zenoh_connect=[sim.zenoh], zenoh_listen=[], zenoh_mode="client", zenoh_config=None,
            world=Path(world), format=args.format, dpi=args.dpi,
        )  # fmt: skip
        run_args.scan_key = key_file
        run_args.take_over = False  # the bundled vehicle has no other client
        return asyncio.run(run_daemon(run_args))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="fly a mission against the bundled simulated vehicle on loopback")
    p.add_argument("mission", type=Path, help="a bundled mission (radarnav missions) or a mission YAML")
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
    add_figure_args(p)
    p.add_argument(
        "--monitor",
        nargs="?",
        type=http_address,
        const=DEFAULT_HTTP,
        default=None,
        metavar="HOST:PORT",
        help=f"also start the live page (radarnav monitor) on HOST:PORT, {DEFAULT_HTTP} if none given "
        "(default: no page)",
    )
    p.set_defaults(func=cmd_replay)
