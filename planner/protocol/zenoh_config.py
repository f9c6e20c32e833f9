"""Zenoh session helpers for loopback deployments (docs/interfaces.md §3).

Every session built here has multicast and gossip scouting disabled and explicit ``listen`` /
``connect`` endpoints, so nothing is discovered implicitly. A user JSON5 config file (TLS, ACL,
lease, ...) can be the base; explicit arguments then override its mode and endpoints.

There is no ``zenohd`` binary on the development machines: ``open_router`` opens a Python session in
``router`` mode on a free 127.0.0.1 TCP port, which routes between client sessions.
"""

from __future__ import annotations

import json
import logging
import re
import socket
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import zenoh

from planner.validation import ConfigError

log = logging.getLogger(__name__)

Mode = Literal["peer", "client", "router"]
MODES: tuple[str, ...] = ("peer", "client", "router")

#: ``<proto>/<address>`` as zenoh accepts it, e.g. ``tcp/127.0.0.1:7447``, ``tls/host:7447``.
ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")

# Key expressions (docs/interfaces.md §3).
KEY_PREFIX = "radarnav"


def scan_key(vehicle_id: str) -> str:
    return f"{KEY_PREFIX}/{vehicle_id}/radar/scan"


def trigger_key(vehicle_id: str) -> str:
    return f"{KEY_PREFIX}/{vehicle_id}/radar/trigger"


def alive_key(vehicle_id: str) -> str:
    return f"{KEY_PREFIX}/{vehicle_id}/alive"


def planner_state_key(vehicle_id: str) -> str:
    return f"{KEY_PREFIX}/{vehicle_id}/planner/state"


_log_ready = False


def init_logging() -> None:
    """Route zenoh's Rust logs at level ``error`` unless ``RUST_LOG`` says otherwise (once per process)."""
    global _log_ready
    if not _log_ready:
        zenoh.init_log_from_env_or("error")
        _log_ready = True


def check_endpoint(text: str) -> str:
    """Return ``text`` if it looks like a zenoh endpoint, else raise ``ConfigError``."""
    if not isinstance(text, str) or not ENDPOINT_RE.match(text):
        raise ConfigError(
            f"zenoh endpoint {text!r} is not of the form <proto>/<address>, e.g. tcp/127.0.0.1:7447"
        )
    return text


def zenoh_config(
    mode: Mode | None = None,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    config_file: Path | str | None = None,
) -> zenoh.Config:
    """A ``zenoh.Config`` with scouting off and explicit endpoints.

    Without ``config_file`` the unset values are: mode ``peer``, no listen and no connect endpoint.
    With ``config_file`` (JSON5, zenoh's own schema) the file is the base and only the arguments
    that are not None override it (``mode=None`` keeps the file's mode). Scouting is always turned
    off: discovery on this project is by explicit endpoint only.
    """
    if mode is not None and mode not in MODES:
        raise ConfigError(f"zenoh mode {mode!r} is not one of {', '.join(MODES)}")
    for ep in (*(listen or ()), *(connect or ())):
        check_endpoint(ep)
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"zenoh config file {path} does not exist")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise ConfigError(f"zenoh config file {path}: {exc}") from None
    else:
        conf = zenoh.Config()
        mode = mode or "peer"
        listen = listen or []
        connect = connect or []
    try:
        if mode is not None:
            conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "false")
        if listen is not None:
            conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if connect is not None:
            conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    except zenoh.ZError as exc:
        raise ConfigError(f"zenoh config: {exc}") from None
    return conf


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """``zenoh.open`` with logging initialised; a failure (no router, port taken) raises ``ConfigError``."""
    init_logging()
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise ConfigError(f"cannot open the zenoh session: {exc}") from None


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to port 0, read it back, release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def open_router(
    host: str = "127.0.0.1", port: int | None = None, attempts: int = 5
) -> tuple[zenoh.Session, str]:
    """Open a router-mode session listening on ``tcp/host:port`` (a free port if None).

    Returns ``(session, endpoint)``; clients connect with ``zenoh_config("client", connect=[endpoint])``.
    A free port can be taken by someone else between the probe and the bind: retried ``attempts`` times.
    """
    last: Exception | None = None
    for _ in range(attempts if port is None else 1):
        p = free_tcp_port(host) if port is None else port
        endpoint = f"tcp/{host}:{p}"
        try:
            return open_session(zenoh_config("router", listen=[endpoint])), endpoint
        except ConfigError as exc:
            log.debug("router on %s failed: %s", endpoint, exc)
            last = exc
    raise ConfigError(f"cannot open a zenoh router on {host}: {last}")


def client_config(endpoint: str, config_file: Path | str | None = None) -> zenoh.Config:
    """A client session configuration connecting to one router endpoint."""
    return zenoh_config("client", connect=[endpoint], config_file=config_file)
