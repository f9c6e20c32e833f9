"""The monitor's Zenoh subscription to every vehicle's planner state (docs/interfaces.md §3 keys,
docs/planner-state-format.md): ``radarnav/*/planner/state``.

Zenoh delivers samples on its own thread; each payload is handed to the store on the server's event
loop (``call_soon_threadsafe``), where it is decoded, counted and pushed to the pages. Nothing in the
callback can raise into Zenoh: a bad payload is a counter, not an exception.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any

import zenoh

from planner.protocol.zenoh_config import KEY_PREFIX
from radarnav.monitor.store import StateStore

log = logging.getLogger(__name__)

#: Every vehicle's state key (``planner_state_key`` with a wildcard for the vehicle id).
STATE_KEYS = f"{KEY_PREFIX}/*/planner/state"


class StateSubscriber:
    """A subscription to ``STATE_KEYS`` on an open Zenoh session (closed with it), feeding ``store`` on
    ``loop``. A client session reconnects by itself when its router restarts; the subscription stays."""

    def __init__(self, session: zenoh.Session, store: StateStore, loop: asyncio.AbstractEventLoop) -> None:
        self._store, self._loop = store, loop
        self.received = 0
        self._session = session
        self._sub: Any = self._session.declare_subscriber(STATE_KEYS, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            key, payload = str(sample.key_expr), sample.payload.to_bytes()
            self.received += 1
            self._loop.call_soon_threadsafe(self._store.ingest, key, payload, time.time())
        except Exception:  # a closed loop at shutdown, a sample that cannot be read
            log.debug("planner state sample dropped", exc_info=True)

    def close(self) -> None:
        try:
            self._sub.undeclare()
        finally:
            self._session.close()
