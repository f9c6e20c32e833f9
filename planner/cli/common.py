"""Shared helpers of the ``radarnav`` sub-commands: argument types and output writing."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import zenoh

    from planner.protocol.zenoh_config import Mode


def floats(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    return vals


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def write_json(path: Path, data: object) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    """The Zenoh session options shared by ``run``, ``sim`` and ``radar``."""
    p.add_argument(
        "--zenoh-connect", action="append", default=[], metavar="ENDPOINT", help="e.g. tcp/127.0.0.1:7447"
    )
    p.add_argument(
        "--zenoh-listen", action="append", default=[], metavar="ENDPOINT", help="e.g. tcp/127.0.0.1:7447"
    )
    p.add_argument(
        "--zenoh-mode",
        choices=["peer", "client", "router"],
        default=None,
        help="default: router with --zenoh-listen, else client",
    )
    p.add_argument("--zenoh-config", type=Path, default=None, help="zenoh JSON5 config file (TLS, ACL, ...)")


def zenoh_mode_from_args(args: argparse.Namespace) -> Mode | None:
    """``--zenoh-mode``, else router when listening, client when connecting, else the config file's."""
    mode: Mode | None = args.zenoh_mode or (
        "router" if args.zenoh_listen else "client" if args.zenoh_connect else None
    )
    return mode


def zenoh_config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """A ``zenoh.Config`` from the ``add_zenoh_args`` options (no discovery: an endpoint is required)."""
    from planner.protocol.zenoh_config import zenoh_config
    from planner.validation import ConfigError

    if not (args.zenoh_connect or args.zenoh_listen or args.zenoh_config):
        raise ConfigError("give --zenoh-connect, --zenoh-listen or --zenoh-config (no discovery is used)")
    mode = zenoh_mode_from_args(args)
    return zenoh_config(
        mode,
        listen=args.zenoh_listen or None,
        connect=args.zenoh_connect or None,
        config_file=args.zenoh_config,
    )
