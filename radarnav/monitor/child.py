"""``radarnav monitor`` as a child process beside a replay (``radarnav replay --monitor``): subscribed to
the replay's Zenoh router, so the page shows the daemon's states (docs/model.md E.7) as it flies.

A child, not a task on the daemon's event loop: the page's work never competes with the step loop or
the setpoint stream, and it has its own core when there is one.
"""

from __future__ import annotations

import contextlib
import select
import subprocess
import sys
import time
from collections.abc import Iterator

from planner.validation import ConfigError

#: The first line ``radarnav monitor`` prints on stdout (``radarnav.cli.monitor.URL_PREFIX``).
URL_PREFIX = "monitor: "
START_TIMEOUT_S = 30.0


@contextlib.contextmanager
def monitor_child(zenoh_endpoint: str, host: str, port: int) -> Iterator[str]:
    """Start the monitor on ``host:port`` subscribed via ``zenoh_endpoint``; yields its URL."""
    cmd = [sys.executable, "-m", "radarnav", "monitor", "--zenoh-connect", zenoh_endpoint,
           "--http", f"[{host}]:{port}" if ":" in host else f"{host}:{port}"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + START_TIMEOUT_S
        line = ""
        while not line.startswith(URL_PREFIX):
            left = deadline - time.monotonic()
            if proc.poll() is not None:
                raise ConfigError(f"--monitor {host}:{port}: the monitor exited with code {proc.returncode}")
            if left <= 0:
                raise ConfigError(
                    f"--monitor {host}:{port}: the monitor did not start in {START_TIMEOUT_S:g} s"
                )
            if select.select([proc.stdout], [], [], min(left, 0.2))[0]:
                line = proc.stdout.readline()
        yield line[len(URL_PREFIX) :].strip()
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()
