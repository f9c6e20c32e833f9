"""``radarnav run`` as a child process forked from a process that has imported it already.

A daemon started with ``subprocess`` spends its first seconds importing (numpy, scipy, pydantic,
Zenoh, pymavlink, the planner): the same code on every start. A test that starts many daemons (the
20 SIGKILLs of ``tests/sim/faults/test_daemon_faults.py``) forks them instead from a multiprocessing
fork server that has preloaded this module, and with it the daemon's modules: each daemon is still
its own process, runs ``radarnav.cli.main`` with the same arguments and output as
``tests.live_helpers.start_daemon``, and is killed by the operating system. Only the import time is
gone. The fork server holds no Zenoh session or event loop (it imports, nothing more), so a child
inherits no running threads of those.

If the fork server of the test process was started before without this preload (another test used
multiprocessing's forkserver first), the child imports the daemon itself: slower, same behaviour.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import radarnav.cli

#: What ``radarnav run`` imports before it reaches the vehicle (radarnav/cli/run.py), preloaded.
PRELOAD = (
    "planner.mission",
    "planner.protocol.endpoints",
    "planner.protocol.scan_plausibility",
    "planner.protocol.zenoh_config",
    "planner.report.map_export",
    "planner.report.run_report",
    "planner.service.checkpoint",
    "planner.service.daemon",
    "planner.service.mavlink_link",
    "planner.service.radar_link",
    "planner.service.run_lock",
    "planner.service.signing",
    "radarnav.cli.run",
    "sim.world",
)
for _name in PRELOAD:
    importlib.import_module(_name)
radarnav.cli.build_parser()  # imports every sub-command module once

_CTX = multiprocessing.get_context("forkserver")


def _child(argv: list[str], log_path: str) -> None:
    """The daemon process: stdout and stderr appended to ``log_path``, stdin from /dev/null."""
    fd = os.open(log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.exit(radarnav.cli.main(argv))


class ForkedDaemon:
    """The part of ``subprocess.Popen`` the live tests use: ``pid``, ``poll``, ``wait``,
    ``send_signal``, ``kill``; the return code of a signalled daemon is minus the signal, as there."""

    def __init__(self, argv: list[str], log_path: Path) -> None:
        _CTX.set_forkserver_preload([__name__])  # only takes effect when the fork server starts
        # daemon=True: one still running when the test process exits (a failed test) gets SIGTERM,
        # which the daemon answers by holding and exiting, instead of being waited for
        self._proc = _CTX.Process(target=_child, args=(argv, str(log_path)), name="radarnav run", daemon=True)
        self._proc.start()
        assert self._proc.pid is not None
        self.pid: int = self._proc.pid

    def poll(self) -> int | None:
        return self._proc.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._proc.join(timeout)
        if self._proc.exitcode is None:
            raise subprocess.TimeoutExpired(["radarnav", "run"], timeout or 0.0)
        return self._proc.exitcode

    def send_signal(self, sig: int) -> None:
        if self._proc.exitcode is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self._proc.kill()


def start_forked_daemon(
    mission: Path, mavlink: str, zenoh: str, out: Path, seed: int, *extra: str
) -> ForkedDaemon:
    """``tests.live_helpers.start_daemon``, forked: the same arguments, the same log file."""
    argv = ["run", str(mission), "--mavlink", mavlink, "--zenoh-connect", zenoh, "--seed", str(seed),
            "--out", str(out), *extra]  # fmt: skip
    return ForkedDaemon(argv, out.parent / f"{out.name}.daemon.log")
