"""Shared helpers of the ``radarnav`` sub-commands: argument types and output writing."""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import zenoh

    from planner.protocol.zenoh_config import Mode
    from planner.report.figure_output import FigureOutput


#: Seeds are numpy-style: 0 <= seed < 2**32 (``np.random.RandomState``'s range; ``default_rng`` takes more).
SEED_MAX = 2**32 - 1
#: Simulated clock / wall clock: the bundled vehicle's bound (``sim.vehicle.config.VehicleConfig``).
SPEEDUP_MAX = 1000.0
#: Upper bound of count options (``--trials``, ``--seeds``, ``--jobs``): beyond it a run would not end.
COUNT_MAX = 10_000_000


def floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers (at least one)."""
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    bad = [v for v in vals if not math.isfinite(v)]
    if bad:
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {bad[0]} in {text!r}")
    return vals


def positive_floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers > 0 (at least one)."""
    vals = floats(text)
    bad = [v for v in vals if not v > 0]
    if bad:
        raise argparse.ArgumentTypeError(f"expected numbers > 0, got {bad[0]:g} in {text!r}")
    return vals


def probabilities(text: str) -> tuple[float, ...]:
    """Comma-separated numbers strictly between 0 and 1 (at least one)."""
    vals = floats(text)
    bad = [v for v in vals if not 0.0 < v < 1.0]
    if bad:
        raise argparse.ArgumentTypeError(f"expected numbers in (0, 1), got {bad[0]:g} in {text!r}")
    return vals


def positive_int(text: str) -> int:
    """An integer in [1, COUNT_MAX]."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    if v > COUNT_MAX:
        raise argparse.ArgumentTypeError(f"expected an integer <= {COUNT_MAX}, got {v}")
    return v


def seed(text: str) -> int:
    """A seed: an integer with 0 <= seed < 2**32 (as numpy's ``RandomState`` requires)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"expected a seed with 0 <= seed < 2**32, got {v}")
    return v


def rate_factor(text: str, name: str, limit: float) -> float:
    """A finite number with 0 < x <= ``limit`` (``name`` in the error: speedup, speed)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v) or not 0.0 < v <= limit:
        raise argparse.ArgumentTypeError(
            f"expected a finite number with 0 < {name} <= {limit:g}, got {text!r}"
        )
    return v


def speedup(text: str) -> float:
    """Simulated clock / wall clock: a finite number with 0 < x <= SPEEDUP_MAX."""
    return rate_factor(text, "speedup", SPEEDUP_MAX)


#: Upper bound of ``--wait-s`` (an hour: a start-up wait beyond it is a configuration error).
WAIT_MAX_S = 3600.0


def wait_seconds(text: str) -> float:
    """A start-up wait: a finite number of seconds, 0 <= s <= WAIT_MAX_S (0: one attempt, no wait)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or not 0.0 <= v <= WAIT_MAX_S:
        raise argparse.ArgumentTypeError(f"expected seconds with 0 <= s <= {WAIT_MAX_S:g}, got {text!r}")
    return v


def _writable(directory: Path) -> bool:
    """Writable by this process (``os.access``) and not on a read-only file system (root passes access)."""
    if not os.access(directory, os.W_OK | os.X_OK):
        return False
    try:
        return not os.statvfs(directory).f_flag & os.ST_RDONLY
    except OSError:
        return True


def system_id(text: str) -> int:
    """A MAVLink system id, 1..255."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a MAVLink system id 1..255, got {text!r}") from None
    if not 1 <= v <= 255:
        raise argparse.ArgumentTypeError(f"expected a MAVLink system id 1..255, got {v}")
    return v


def out_dir(path: str | Path) -> Path:
    """An output directory that can be used: an existing writable directory, or a path whose nearest
    existing ancestor is a writable directory. Nothing is created (the caller ``mkdir``s it later).

    Usable as an argparse ``type=`` (raises ``argparse.ArgumentTypeError``, a one-line message).
    """
    text = str(path)
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a directory, got an empty path")
    try:
        p = Path(text).expanduser()
        if p.exists():
            if not p.is_dir():
                raise argparse.ArgumentTypeError(f"{text!r} exists and is not a directory")
            if not _writable(p):
                raise argparse.ArgumentTypeError(f"{text!r}: directory is not writable")
            return p
        anc = p.absolute().parent
        while not anc.exists() and anc != anc.parent:
            anc = anc.parent
        if not anc.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} cannot be created: {str(anc)!r} is not a directory")
        if not _writable(anc):
            raise argparse.ArgumentTypeError(f"{text!r} cannot be created: {str(anc)!r} is not writable")
    except (OSError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: not a usable path ({exc})") from None
    return p


def make_out_dir(path: Path, option: str = "--out") -> Path:
    """Create the (validated) output directory; a failure is a ``ConfigError`` naming the option."""
    from planner.validation import ConfigError

    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{option} = {str(path)!r}: cannot create: {exc.strerror or exc}") from None
    return path


def write_json(path: Path, data: object) -> None:
    from planner import atomic_files

    atomic_files.write_text(path, json.dumps(data, indent=2) + "\n")


def dpi(text: str) -> int:
    """A figure resolution in dots per inch, ``DPI_MIN`` <= dpi <= ``DPI_MAX`` (figure_output)."""
    from planner.report.figure_output import DPI_MAX, DPI_MIN

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer dpi, got {text!r}") from None
    if not DPI_MIN <= v <= DPI_MAX:
        raise argparse.ArgumentTypeError(f"expected {DPI_MIN} <= dpi <= {DPI_MAX}, got {v}")
    return v


def add_figure_args(p: argparse.ArgumentParser) -> None:
    """``--format`` and ``--dpi``: the same two options on every command that writes figures."""
    from planner.report.figure_output import DEFAULT_DPI, DPI_MAX, DPI_MIN, FIGURE_FORMATS

    p.add_argument(
        "--format",
        choices=FIGURE_FORMATS,
        default="png",
        help="figure file format (default: png; svg and pdf are vector, for papers)",
    )
    p.add_argument(
        "--dpi",
        type=dpi,
        default=DEFAULT_DPI,
        help=f"figure resolution in dots per inch, {DPI_MIN}..{DPI_MAX} (default: {DEFAULT_DPI})",
    )


def figure_output(args: argparse.Namespace) -> FigureOutput:
    """The ``add_figure_args`` options as a ``FigureOutput`` (PNG at the default dpi when absent)."""
    from planner.report.figure_output import DEFAULT_DPI, FigureOutput

    return FigureOutput(getattr(args, "format", "png"), getattr(args, "dpi", DEFAULT_DPI))


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    """The Zenoh session options shared by ``run``, ``sim`` and ``radar``."""
    p.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="router or peer to connect to, e.g. tcp/127.0.0.1:7447 (repeatable; default: none)",
    )
    p.add_argument(
        "--zenoh-listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; default: none)",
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
