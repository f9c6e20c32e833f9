"""The monitor's state: the latest planner state of every vehicle, its step history and message counters.

Lives on the server's event loop (one thread; the Zenoh callback hands payloads over with
``call_soon_threadsafe``). Every accepted state and every bad message is pushed to each connected page
as one JSON text (built once) through a bounded queue per page; a page that does not keep up is
dropped (its queue is closed) and gets a fresh snapshot when it reconnects. History entries are the
curves of docs/model.md D.1 (entropy, planned P_D) and the detector of C.1 per step.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from typing import Any

from radarnav.monitor.messages import BadMessage, decode, vehicle_of_key

#: Messages queued for one page before it counts as too slow and is dropped.
PAGE_QUEUE_MAX = 512
#: Steps of history kept per vehicle (a 10-hour mission at one step per second).
HISTORY_MAX = 36_000
#: Characters of a bad message's reason kept for the page.
REASON_MAX = 300


@dataclass
class Counters:
    """Messages seen for one vehicle (or for keys naming none, vehicle ``"?"``)."""

    accepted: int = 0
    bad: int = 0  # malformed: not JSON, a missing key, a wrong type, NaN, ...
    unsupported: int = 0  # another format or a version this monitor does not read
    last_error: str | None = None
    last_error_unix_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "accepted": self.accepted,
            "bad": self.bad,
            "unsupported": self.unsupported,
            "last_error": self.last_error,
            "last_error_unix_s": self.last_error_unix_s,
        }


@dataclass
class Vehicle:
    state: dict[str, Any] | None = None
    state_json: str | None = None
    received_unix_s: float | None = None
    history: list[dict[str, Any]] = field(default_factory=list)
    counters: Counters = field(default_factory=Counters)


def history_entry(msg: dict[str, Any]) -> dict[str, Any]:
    """The per-step values the page draws as curves and as the full trajectory."""
    det: dict[str, Any] = msg.get("detector") or {}
    tgt: dict[str, Any] = msg.get("target") or {}
    det, tgt = (d if isinstance(d, dict) else {} for d in (det, tgt))
    return {
        "step": msg["step"],
        "pose_m": msg["pose_m"],
        "entropy_nats": msg.get("entropy_nats"),
        "planned_pd": msg.get("planned_pd"),
        "statistic": det.get("statistic"),
        "threshold": det.get("threshold"),
        "p_present": tgt.get("p_present"),
    }


class StateStore:
    """Latest state, history and counters per vehicle; fans every update out to the pages."""

    def __init__(self, source: str = "") -> None:
        self.source = source
        self.vehicles: dict[str, Vehicle] = {}
        self._pages: set[asyncio.Queue[str | None]] = set()

    def _vehicle(self, vid: str) -> Vehicle:
        if vid not in self.vehicles:
            self.vehicles[vid] = Vehicle()
        return self.vehicles[vid]

    # -- input ---------------------------------------------------------------------------------------
    def ingest(self, key: str, payload: bytes, received_unix_s: float | None = None) -> bool:
        """One Zenoh sample on ``key``: accepted (True) or counted as bad (False). Never raises."""
        now = time.time() if received_unix_s is None else received_unix_s
        key_vid = vehicle_of_key(key)
        try:
            msg = decode(payload)
            if key_vid != "?" and msg["vehicle_id"] != key_vid:
                raise BadMessage(f"vehicle_id = {msg['vehicle_id']!r} on the key of {key_vid!r}")
        except BadMessage as exc:
            self.count_bad(key_vid, exc, now)
            return False
        self.accept(msg, payload.decode("utf-8"), now)
        return True

    def accept(
        self, msg: dict[str, Any], text: str | None = None, received_unix_s: float | None = None
    ) -> None:
        """A decoded state (``text``: its JSON, forwarded as it is; built when None)."""
        now = time.time() if received_unix_s is None else received_unix_s
        vid = str(msg["vehicle_id"])
        if text is None:
            try:
                text = json.dumps(msg, allow_nan=False)
            except (TypeError, ValueError) as exc:  # a replayed line with NaN or a foreign type
                self.count_bad(vid, BadMessage(f"not JSON-safe: {exc}"), now)
                return
        v = self._vehicle(vid)
        old = v.state
        restarted = old is not None and (
            msg["step"] < old["step"] or any(msg.get(k) != old.get(k) for k in ("mission", "seed"))
        )
        if restarted:
            v.history.clear()
        entry = history_entry(msg)
        if v.history and v.history[-1]["step"] == entry["step"]:
            v.history[-1] = entry  # the same step again (start/end messages): the newer values
        else:
            v.history.append(entry)
            del v.history[:-HISTORY_MAX]
        v.state, v.received_unix_s = msg, now
        v.state_json = text
        v.counters.accepted += 1
        head = {"type": "state", "vehicle_id": vid, "received_unix_s": now, "restarted": restarted}
        tail = json.dumps(v.counters.as_dict())
        # the state's own JSON is spliced in, not serialised again (the map is most of it)
        self._push(f'{json.dumps(head)[:-1]},"counters":{tail},"state":{v.state_json}}}')

    def count_bad(self, vid: str, exc: BadMessage, now: float) -> None:
        c = self._vehicle(vid).counters
        if exc.kind == "version":
            c.unsupported += 1
        else:
            c.bad += 1
        c.last_error, c.last_error_unix_s = str(exc)[:REASON_MAX], now
        self._push(json.dumps({"type": "counters", "vehicle_id": vid, "counters": c.as_dict()}))

    # -- output --------------------------------------------------------------------------------------
    def snapshot(self, with_history: bool = True) -> dict[str, Any]:
        """Every vehicle's latest state (or null), counters and, for a new page, history."""
        now = time.time()
        out: dict[str, Any] = {}
        for vid, v in sorted(self.vehicles.items()):
            d: dict[str, Any] = {
                "state": v.state,
                "received_unix_s": v.received_unix_s,
                "age_s": None if v.received_unix_s is None else round(now - v.received_unix_s, 3),
                "counters": v.counters.as_dict(),
            }
            if with_history:
                d["history"] = v.history
            out[vid] = d
        counters = [v.counters for v in self.vehicles.values()]
        totals = {k: sum(getattr(c, k) for c in counters) for k in ("accepted", "bad", "unsupported")}
        return {"source": self.source, "time_unix_s": now, "vehicles": out, "totals": totals}

    def subscribe(self) -> asyncio.Queue[str | None]:
        q: asyncio.Queue[str | None] = asyncio.Queue(PAGE_QUEUE_MAX)
        self._pages.add(q)
        return q

    def unsubscribe(self, q: asyncio.Queue[str | None]) -> None:
        self._pages.discard(q)

    @property
    def pages(self) -> int:
        return len(self._pages)

    def _push(self, text: str) -> None:
        for q in list(self._pages):
            try:
                q.put_nowait(text)
            except asyncio.QueueFull:  # a page that does not keep up: closed, it reconnects to a snapshot
                self._pages.discard(q)
                while not q.empty():
                    q.get_nowait()
                q.put_nowait(None)
