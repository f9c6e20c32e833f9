"""``radarnav monitor``: the live operator page (docs/monitor.md) for every vehicle's planner state on
Zenoh, or a finished run played back (``--replay RUN_DIR``)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import logging
import math
import signal
import sys
import time
from pathlib import Path

from planner.validation import ConfigError
from radarnav.cli.common import add_zenoh_args, rate_factor, wait_seconds, zenoh_config_from_args

log = logging.getLogger(__name__)

DEFAULT_HTTP = "127.0.0.1:8080"
SPEED_MAX = 1000.0
#: The first line ``radarnav monitor`` prints (``radarnav replay --monitor`` reads the URL from it).
URL_PREFIX = "monitor: "


def http_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` for IPv6; port 0 picks a free one) as ``(host, port)``."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, e.g. {DEFAULT_HTTP}, got {text!r}")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        port = int(port_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number after ':', got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port 0..65535, got {port} in {text!r}")
    if not host or any(c.isspace() or c in "/[]" for c in host):
        raise argparse.ArgumentTypeError(f"expected a host name or address before ':', got {text!r}")
    return host, port


def speed(text: str) -> float:
    return rate_factor(text, "speed", SPEED_MAX)


def stale_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or not 0.1 <= v <= 3600.0:
        raise argparse.ArgumentTypeError(f"expected seconds with 0.1 <= s <= 3600, got {text!r}")
    return v


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


async def serve(args: argparse.Namespace, stop: asyncio.Event | None = None) -> int:
    """Run the server (and the subscription or the replay) until ``stop`` is set or SIGINT/SIGTERM."""
    from radarnav.cli.run import StoppedWhileWaiting, wait_for_router
    from radarnav.monitor.replay_source import play, replay_files
    from radarnav.monitor.server import MonitorServer
    from radarnav.monitor.store import StateStore
    from radarnav.monitor.subscriber import STATE_KEYS, StateSubscriber

    zenoh_wanted = bool(args.zenoh_connect or args.zenoh_listen or args.zenoh_config)
    if args.replay is not None:
        replay_files(args.replay)  # ConfigError before anything starts
    conf = zenoh_config_from_args(args) if zenoh_wanted else None  # bad endpoints, too
    sources = []
    if zenoh_wanted:
        sources.append(f"{STATE_KEYS} via {', '.join(args.zenoh_connect + args.zenoh_listen) or 'config'}")
    if args.replay is not None:
        sources.append(f"replay of {args.replay} at x{args.speed:g}")
    store = StateStore("; ".join(sources))
    loop = asyncio.get_running_loop()
    stop = stop or asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
    server = MonitorServer(store, args.stale_s)
    host, port = args.http
    try:
        url = await server.start(host, port)
    except OSError as exc:
        raise ConfigError(f"--http = {host}:{port}: cannot listen: {exc.strerror or exc}") from None
    sub = None
    replay_task = None
    try:
        if conf is not None:  # the router may start after the page: retried up to --wait-s
            try:
                session = await wait_for_router(conf, time.monotonic() + args.wait_s, stop.is_set)
            except StoppedWhileWaiting:
                return 0
            sub = StateSubscriber(session, store, loop)
        print(f"{URL_PREFIX}{url}", flush=True)
        print(f"radarnav monitor: {store.source}; Ctrl-C stops", file=sys.stderr, flush=True)
        if args.replay is not None:
            replay_task = asyncio.create_task(play(args.replay, store, args.speed))
            replay_task.add_done_callback(_replay_done)
        await stop.wait()
    finally:
        if replay_task is not None:
            replay_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await replay_task
        if sub is not None:
            sub.close()
        await server.stop()
    return 0


def _replay_done(task: asyncio.Task[int]) -> None:
    if task.cancelled():
        return
    exc = task.exception()
    if exc is not None:
        log.error("replay failed: %s", exc)
    else:
        log.info("replay finished: %d states played", task.result())


def cmd_monitor(args: argparse.Namespace) -> int:
    if not (args.zenoh_connect or args.zenoh_listen or args.zenoh_config or args.replay):
        raise ConfigError("give --zenoh-connect ENDPOINT (live) or --replay RUN_DIR (a finished run)")
    if args.speed is not None and args.replay is None:
        raise ConfigError(f"--speed = {args.speed:g}: only with --replay RUN_DIR")
    args.speed = 1.0 if args.speed is None else args.speed
    host = args.http[0]
    if not is_loopback(host):
        print(
            f"radarnav monitor: warning: --http {host}:{args.http[1]} is reachable from the network and the "
            "page has no authentication (docs/monitor.md: put it behind an SSH tunnel or a reverse proxy)",
            file=sys.stderr,
        )
    return asyncio.run(serve(args))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("monitor", help="live operator page: belief map, trajectory, detection, link health")
    add_zenoh_args(p)
    p.add_argument(
        "--http",
        type=http_address,
        default=DEFAULT_HTTP,  # a string: argparse checks it with the type
        metavar="HOST:PORT",
        help=f"address of the page (default: {DEFAULT_HTTP}: this machine only, as the page has no "
        "authentication; port 0 picks a free one)",
    )
    p.add_argument(
        "--replay",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="play a finished run back (planner_state.jsonl, else steps.jsonl) (default: none)",
    )
    p.add_argument(
        "--speed",
        type=speed,
        default=None,
        help=f"replay speed, 0 < X <= {SPEED_MAX:g} (default: 1, the recorded pace)",
    )
    p.add_argument(
        "--wait-s",
        type=wait_seconds,
        default=30.0,
        help="at start-up, wait this long for the Zenoh router before giving up (exit 2) (default: 30)",
    )
    p.add_argument(
        "--stale-s",
        type=stale_seconds,
        default=3.0,
        help="seconds without a state after which a vehicle's link shows stale (default: 3)",
    )
    p.set_defaults(func=cmd_monitor)
