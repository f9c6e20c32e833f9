"""Decoding the planner state messages the monitor receives (docs/planner-state-format.md, version 1).

``decode(payload)`` returns the message as a JSON object (a dict, forwarded to the page as it is) or
raises ``BadMessage`` with a one-line reason naming the key and value; ``kind`` tells a message of a
format or version this monitor does not know (``"version"``) from a malformed one (``"bad"``), so the
two are counted apart. The full validation is ``planner.protocol.planner_state.decode_state`` when that
module is installed; the checks here are the ones the page relies on.
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable
from typing import Any, Literal

FORMAT = "radarnav.planner_state"
VERSION = 1
#: Largest payload accepted (a 1000 x 1000 map is ~1.4 MB of base64; anything larger is not a state).
MAX_PAYLOAD_BYTES = 4_000_000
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


def _no_constant(name: str) -> float:
    raise BadMessage(f"{name} is not a finite number (no NaN or Infinity on the wire)")


def _full_validator() -> Callable[[bytes], object] | None:
    """``decode_state`` of ``planner.protocol.planner_state`` if that module is present."""
    try:
        mod = importlib.import_module("planner.protocol.planner_state")
    except ImportError:
        return None
    fn: Callable[[bytes], object] | None = getattr(mod, "decode_state", None)
    return fn


_VALIDATE = _full_validator()


def _finite_or_none(msg: dict[str, Any], key: str) -> None:
    v = msg.get(key)
    if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)):
        raise BadMessage(f"{key} = {v!r}: expected a finite number or null")


def _check_core(msg: dict[str, Any]) -> None:
    vid = msg.get("vehicle_id")
    if not isinstance(vid, str) or not vid:
        raise BadMessage(f"vehicle_id = {vid!r}: expected a non-empty string")
    step = msg.get("step")
    if isinstance(step, bool) or not isinstance(step, int):
        raise BadMessage(f"step = {step!r}: expected an integer")
    pose = msg.get("pose_m")
    if (
        not isinstance(pose, list)
        or len(pose) != 2
        or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in pose)
    ):
        raise BadMessage(f"pose_m = {pose!r}: expected [x, y] in metres")
    for key in ("entropy_nats", "planned_pd"):
        _finite_or_none(msg, key)
    grid = msg.get("grid")
    if grid is not None:
        if not isinstance(grid, dict):
            raise BadMessage(f"grid = {grid!r}: expected an object")
        for key in ("nx", "ny"):
            n = grid.get(key)
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 10_000:
                raise BadMessage(f"grid.{key} = {n!r}: expected an integer 1..10000")
    belief = msg.get("belief")
    if belief is not None:
        if not isinstance(belief, dict) or belief.get("encoding") != "logodds-int8-base64":
            enc = belief.get("encoding") if isinstance(belief, dict) else belief
            raise BadMessage(f"belief.encoding = {enc!r}: expected 'logodds-int8-base64'")
        data = belief.get("data")
        if not isinstance(grid, dict) or not isinstance(data, str):
            raise BadMessage("belief.data: expected a base64 string and a grid")
        n_bytes = grid["nx"] * grid["ny"]
        if len(data) != 4 * math.ceil(n_bytes / 3):
            raise BadMessage(f"belief.data: {len(data)} base64 characters, expected nx*ny = {n_bytes} bytes")


def decode(payload: bytes) -> dict[str, Any]:
    """The state message in ``payload`` as a dict; ``BadMessage`` (naming key and value) otherwise."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise BadMessage(f"payload of {len(payload)} bytes > {MAX_PAYLOAD_BYTES}")
    try:
        msg = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
    except BadMessage:
        raise
    except (UnicodeDecodeError, ValueError) as exc:
        raise BadMessage(f"payload is not UTF-8 JSON ({str(exc)[:80]})") from None
    except RecursionError:
        raise BadMessage("payload is JSON nested too deeply") from None
    if not isinstance(msg, dict):
        raise BadMessage(f"payload is a JSON {type(msg).__name__}, expected an object")
    fmt, version = msg.get("format"), msg.get("version")
    if fmt != FORMAT:
        raise BadMessage(f"format = {fmt!r}: expected {FORMAT!r}", "version")
    if version != VERSION or isinstance(version, bool):
        raise BadMessage(f"version = {version!r}: this monitor reads version {VERSION}", "version")
    _check_core(msg)
    if _VALIDATE is not None:
        try:
            _VALIDATE(payload)
        except Exception as exc:  # StateFormatError; any other failure of it is a bad message too
            raise BadMessage(str(exc)[:300] or type(exc).__name__) from None
    return msg
