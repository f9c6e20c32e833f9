"""Decoding the planner state messages the monitor receives (docs/planner-state-format.md, version 1).

``decode(payload)`` returns the message as a JSON object (a dict, forwarded to the page as it is) or
raises ``BadMessage`` with a one-line reason naming the key and value; ``kind`` tells a message of a
format or version this monitor does not know (``"version"``) from a malformed one (``"bad"``), so the
two are counted apart. The validation is the format's own (``planner.protocol.planner_state.decode_state``).
"""

from __future__ import annotations

import json
from typing import Any, Literal

from planner.protocol.planner_state import FORMAT, VERSION, StateFormatError, decode_state

__all__ = ["FORMAT", "VERSION", "BadMessage", "decode", "vehicle_of_key"]
KEY_PREFIX = "radarnav/"
KEY_SUFFIX = "/planner/state"

Kind = Literal["bad", "version"]


class BadMessage(ValueError):
    """A payload that is not a planner state this monitor can show."""

    def __init__(self, reason: str, kind: Kind = "bad") -> None:
        super().__init__(reason)
        self.kind: Kind = kind


def vehicle_of_key(key: str) -> str:
    """``radarnav/<vehicle_id>/planner/state`` -> ``vehicle_id`` (``"?"`` for any other key)."""
    if key.startswith(KEY_PREFIX) and key.endswith(KEY_SUFFIX):
        vid = key[len(KEY_PREFIX) : -len(KEY_SUFFIX)]
        if vid and "/" not in vid:
            return vid
    return "?"


def decode(payload: bytes) -> dict[str, Any]:
    """The state message in ``payload`` as a dict; ``BadMessage`` (naming key and value) otherwise.

    ``planner.protocol.planner_state.decode_state`` checks it (every key, type, the map's length);
    the dict is the parsed JSON, forwarded to the page as it is."""
    try:
        decode_state(payload)
    except StateFormatError as exc:
        raise BadMessage(str(exc), "version" if exc.key in ("format", "version") else "bad") from None
    msg: dict[str, Any] = json.loads(payload)  # valid JSON: decode_state parsed it
    return msg
