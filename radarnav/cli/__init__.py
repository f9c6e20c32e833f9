"""``radarnav`` command line: one module per sub-command, each with ``register(subparsers)``.

Errors in inputs (files, arguments) are reported as one line naming the field and the value, exit 2.
Conventions of every sub-command (``radarnav.cli.conventions``): the global options ``-v``/``-q`` are
accepted before or after the sub-command, every option's help shows its default, ``--help`` states the
exit codes.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from planner.atomic_files import FileWriteError
from planner.validation import ConfigError
from radarnav.cli.conventions import Parser, add_global_options, log_level, version

#: Sub-command modules under ``radarnav.cli`` (each defines ``register(subparsers)``).
COMMANDS = ["missions", "map", "roc", "radar", "sim", "run", "replay", "simulate", "evaluate", "health"]
COMMANDS += ["monitor"]


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="radarnav", description="UAV radar mapping, detection and navigation.")
    p.add_argument("--version", action="version", version=f"radarnav {version()}")
    add_global_options(p, top_level=True)
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"radarnav.cli.{name}").register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run one sub-command; returns its exit code (2 for any input error, argparse's included)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad argument (2, its one-line message printed)
        return exc.code if isinstance(exc.code, int) else 2
    logging.basicConfig(
        level=log_level(args),
        format="%(asctime)s %(levelname)s %(name)s %(message)s",
    )
    logging.getLogger("matplotlib").setLevel(logging.WARNING)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ConfigError as exc:
        print(f"radarnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileWriteError as exc:  # a full disk or a vanished output directory: the old file is kept
        print(f"radarnav {args.command}: error: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    raise SystemExit(main())
