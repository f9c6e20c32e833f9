"""The bundled simulated vehicle as a child process: ``radarnav sim`` (vehicle, radar plugin, Zenoh
router) on free loopback ports, for ``radarnav replay`` and the end-to-end tests.

This is composition, the top floor's job: the daemon (``planner``) and the vehicle (``sim``) only meet
over MAVLink (UDP) and Zenoh, as a real PX4 and a real radar would.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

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


def wait_radar_alive(endpoint: str, timeout_s: float, log_path: Path) -> None:
    """Wait until a client of the sim's router ``endpoint`` sees the radar's liveliness token
    (``radarnav/<id>/alive``): the pair is wired when a client can route to the plugin."""
    from planner.protocol.zenoh_config import alive_key, client_config, open_session

    deadline = time.monotonic() + max(timeout_s, 1.0)
    with open_session(client_config(endpoint)) as session:
        while time.monotonic() < deadline:
            replies = session.liveliness().get(alive_key("*"), timeout=1.0)
            if any(r.ok is not None for r in replies):
                return
            time.sleep(0.05)
    raise ConfigError(f"the simulated radar's liveliness token is not seen on {endpoint}; see {log_path}")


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
        sys.executable, "-m", "radarnav", "sim", "--mission", str(mission), "--world", str(world),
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
        wait_radar_alive(zenoh_ep, deadline - time.monotonic(), log_path)
        yield SimHandle(f"udpin:127.0.0.1:{udp_out}", zenoh_ep, udp_in, proc)
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
