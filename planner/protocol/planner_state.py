"""Wire format of the planner state message, version 1 (docs/planner-state-format.md).

One JSON object (UTF-8) per Zenoh put on ``radarnav/<vehicle_id>/planner/state``: the mission
daemon's state after each step of the live step loop (docs/model.md E.7) and at its phase changes,
for an operator's page. The belief map (docs/model.md B.2, log-odds clamped to ``[-L, L]``) travels
as quantised log-odds: one int8 per cell, ``v = round(127 l / L)``, so a cell is off by at most
``L / 254`` in log-odds; base64 of the ``nx * ny`` bytes, flat index ``ix * ny + iy``.

Pure: no Zenoh, no service import. ``encode_state`` / ``decode_state`` are inverse up to the
quantisation; ``decode_state`` raises only ``StateFormatError`` (naming the key and the value) so a
consumer can count a bad message and carry on. Keys the decoder does not know are kept and ignored
(additions do not change the version); an unknown ``format`` or ``version`` is refused.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.math.entropy import sigmoid

FORMAT = "radarnav.planner_state"
VERSION = 1
BELIEF_ENCODING = "logodds-int8-base64"
QUANT_LEVELS = 127
#: ``trajectory_m`` holds at most the last this many lattice points (the consumer keeps the history).
TRAJECTORY_MAX = 500
#: A decoder refuses messages above this size or grids above this many cells (memory bound).
MAX_MESSAGE_BYTES = 8_000_000
MAX_CELLS = 4_000_000
#: The keys of ``q_moves`` (``planner.math.lattice.MOVE_NAMES``); ``hover`` is added when hover is an action.
MOVE_KEYS = ("+x", "-x", "+y", "-y")
PHASES = (
    "starting", "connecting", "arming", "taking off", "entering OFFBOARD", "flying", "scanning",
    "done", "aborted", "refused", "interrupted",
)  # fmt: skip


class StateFormatError(ValueError):
    """A planner state message that cannot be used: ``key`` names the offending key (dotted path)."""

    def __init__(self, key: str, detail: str) -> None:
        super().__init__(f"{key}: {detail}")
        self.key = key
        self.detail = detail


# --- the schema: key -> kind; a kind ending in "?" may be null ---------------------------------------
_SCHEMA: dict[str, Any] = {
    "format": "str",
    "version": "int",
    "vehicle_id": "str",
    "mission": "str",
    "seed": "int",
    "step": "int",
    "steps": "int",
    "phase": "str",
    "time_unix_s": "float",
    "pose_m": "xy",
    "vehicle_m": "xy?",
    "move": "str?",
    "explored": "bool",
    "q_moves": {k: "float?" for k in MOVE_KEYS},
    "grid": {"x_min_m": "float", "y_min_m": "float", "cell_m": "float", "nx": "int", "ny": "int"},
    "belief": {"encoding": "str", "clamp": "float", "data": "str"},
    "entropy_nats": "float",
    "planned_pd": "float?",
    "detector": {"statistic": "float?", "threshold": "float", "detected": "bool?"},
    "target": {"p_present": "float?", "map_m": "xy?", "std_m": "float?", "p_error": "float?"},
    "trajectory_m": "xy_list",
    "link": {
        "heartbeat_age_s": "float?",
        "mode": "str?",
        "armed": "bool?",
        "setpoint_rate_hz": "float?",
        "scans_accepted": "int",
        "scans_rejected": "int",
    },
}


def _show(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise StateFormatError(key, f"{_show(v)} is {type(v).__name__}, expected a number")
    if not math.isfinite(v):
        raise StateFormatError(key, f"{_show(v)} is not finite")
    return float(v)


def _xy(v: Any, key: str) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise StateFormatError(key, f"{_show(v)} is not a list [x, y] of two numbers")
    return (_number(v[0], f"{key}[0]"), _number(v[1], f"{key}[1]"))


def _check(v: Any, kind: Any, key: str) -> None:
    if isinstance(kind, dict):
        if not isinstance(v, dict):
            raise StateFormatError(key, f"{_show(v)} is {type(v).__name__}, expected an object")
        for sub, subkind in kind.items():
            if sub not in v:
                raise StateFormatError(f"{key}.{sub}", "missing")
            _check(v[sub], subkind, f"{key}.{sub}")
        return
    if kind.endswith("?"):
        if v is None:
            return
        kind = kind[:-1]
    if kind == "str":
        ok = isinstance(v, str)
    elif kind == "bool":
        ok = isinstance(v, bool)
    elif kind == "int":
        ok = isinstance(v, int) and not isinstance(v, bool)
    elif kind == "float":
        _number(v, key)
        return
    elif kind == "xy":
        _xy(v, key)
        return
    else:  # xy_list
        if not isinstance(v, list):
            raise StateFormatError(key, f"{type(v).__name__} is not a list of [x, y]")
        for i, p in enumerate(v):
            _xy(p, f"{key}[{i}]")
        return
    if not ok:
        raise StateFormatError(key, f"{_show(v)} is {type(v).__name__}, expected {kind}")


def _reject_constant(name: str) -> Any:
    raise StateFormatError(
        "payload", f"{name} is not a JSON number (NaN and infinities are null on the wire)"
    )


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise StateFormatError(k, "duplicate key")
        out[k] = v
    return out


# --- the message ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlannerState:
    """One planner state: ``fields`` are the message's keys except ``belief`` (JSON types, as on the
    wire); ``logodds`` is the belief map ``(nx, ny)`` in log-odds, ``clamp`` its bound L."""

    fields: Mapping[str, Any]
    logodds: np.ndarray
    clamp: float
    extra: Mapping[str, Any] = field(default_factory=dict)  # belief keys beyond the version-1 ones

    @property
    def vehicle_id(self) -> str:
        return str(self.fields["vehicle_id"])

    @property
    def step(self) -> int:
        return int(self.fields["step"])

    @property
    def phase(self) -> str:
        return str(self.fields["phase"])

    def as_dict(self) -> dict[str, Any]:
        """The message as a JSON-ready dict (the belief encoded)."""
        return json.loads(encode_state(self))


def quantise(logodds: np.ndarray, clamp: float) -> np.ndarray:
    """int8 levels ``round(127 l / L)`` in [-127, 127] (values beyond +-L are clipped to +-127)."""
    if not (math.isfinite(clamp) and clamp > 0):
        raise ValueError(f"clamp = {clamp!r}: must be a finite number > 0")
    lo = np.asarray(logodds, dtype=float)
    if not np.isfinite(lo).all():
        raise ValueError("logodds has a non-finite value")
    return np.clip(np.rint(lo * (QUANT_LEVELS / clamp)), -QUANT_LEVELS, QUANT_LEVELS).astype(np.int8)


def dequantise(levels: np.ndarray, clamp: float) -> np.ndarray:
    return np.asarray(levels, dtype=float) * (clamp / QUANT_LEVELS)


def encode_belief(logodds: np.ndarray, clamp: float) -> dict[str, Any]:
    """The ``belief`` object of a message: encoding, clamp and the base64 of the int8 levels (C order)."""
    data = base64.b64encode(quantise(logodds, clamp).tobytes(order="C")).decode("ascii")
    return {"encoding": BELIEF_ENCODING, "clamp": float(clamp), "data": data}


def _finite_or_none(o: Any) -> Any:
    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, dict):
        return {str(k): _finite_or_none(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite_or_none(v) for v in o]
    return o


def build_state(fields: Mapping[str, Any], logodds: np.ndarray, clamp: float) -> PlannerState:
    """A state from the message's keys and a copy of the belief, cheap enough for the step loop: no
    encoding, no check (``encode_state`` normalises and checks). ``format`` and ``version`` are filled in."""
    return PlannerState(
        {"format": FORMAT, "version": VERSION, **fields}, np.array(logodds, dtype=float), float(clamp)
    )


def _normalised(fields: Mapping[str, Any]) -> dict[str, Any]:
    """NaN/inf -> null, tuples -> lists, numpy scalars -> Python, ``trajectory_m`` cut to its last
    ``TRAJECTORY_MAX`` points."""
    body: dict[str, Any] = _finite_or_none(dict(fields))
    if isinstance(body.get("trajectory_m"), list):
        body["trajectory_m"] = body["trajectory_m"][-TRAJECTORY_MAX:]
    return body


def encode_state(state: PlannerState) -> bytes:
    """The message as compact UTF-8 JSON, checked against the schema first, so a sender cannot put a
    message its consumers refuse (``StateFormatError``; no NaN on the wire)."""
    body = _normalised(state.fields)
    if np.shape(state.logodds) != (body.get("grid", {}).get("nx"), body.get("grid", {}).get("ny")):
        raise StateFormatError("belief", f"map of shape {np.shape(state.logodds)} does not match grid nx, ny")
    d = {**body, "belief": {**state.extra, **encode_belief(state.logodds, state.clamp)}}
    _validate(d)
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode("utf-8")


def _validate(d: Any) -> tuple[np.ndarray, float]:
    if not isinstance(d, dict):
        raise StateFormatError("payload", f"{type(d).__name__} is not a JSON object")
    for key in ("format", "version"):  # first: a consumer refuses what it does not know
        if key not in d:
            raise StateFormatError(key, "missing")
    if d["format"] != FORMAT:
        raise StateFormatError("format", f"{_show(d['format'])} is not {FORMAT!r}")
    if d["version"] != VERSION or isinstance(d["version"], bool):
        raise StateFormatError(
            "version", f"{_show(d['version'])} is not a version this decoder knows ({VERSION})"
        )
    for key, kind in _SCHEMA.items():
        if key not in d:
            raise StateFormatError(key, "missing")
        _check(d[key], kind, key)
    if not d["phase"]:
        raise StateFormatError("phase", "empty")
    g, b = d["grid"], d["belief"]
    if d["steps"] < 0 or not 0 <= d["step"] <= d["steps"]:
        raise StateFormatError("step", f"{d['step']} is outside [0, steps = {d['steps']}]")
    if g["nx"] < 1 or g["ny"] < 1 or g["nx"] * g["ny"] > MAX_CELLS:
        raise StateFormatError("grid", f"nx = {g['nx']}, ny = {g['ny']}: expected 1 .. {MAX_CELLS} cells")
    if not g["cell_m"] > 0:
        raise StateFormatError("grid.cell_m", f"{g['cell_m']} is not > 0")
    if b["encoding"] != BELIEF_ENCODING:
        raise StateFormatError("belief.encoding", f"{_show(b['encoding'])} is not {BELIEF_ENCODING!r}")
    if not b["clamp"] > 0:
        raise StateFormatError("belief.clamp", f"{b['clamp']} is not > 0")
    try:
        raw = base64.b64decode(b["data"], validate=True)
    except (binascii.Error, ValueError):
        raise StateFormatError("belief.data", f"{_show(b['data'])} is not base64") from None
    n = g["nx"] * g["ny"]
    if len(raw) != n:
        raise StateFormatError("belief.data", f"{len(raw)} bytes, expected nx * ny = {n}")
    levels = np.frombuffer(raw, dtype=np.int8)
    if (levels < -QUANT_LEVELS).any():
        raise StateFormatError(
            "belief.data", f"level -128 at cell {int(np.argmin(levels))}: levels are -127 .. 127"
        )
    return dequantise(levels, float(b["clamp"])).reshape(g["nx"], g["ny"]), float(b["clamp"])


def decode_state(payload: bytes) -> PlannerState:
    """Parse and check one message; ``StateFormatError`` names the key and the value for bad input."""
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise StateFormatError("payload", f"{type(payload).__name__} is not bytes")
    if len(payload) > MAX_MESSAGE_BYTES:
        raise StateFormatError("payload", f"{len(payload)} bytes, more than {MAX_MESSAGE_BYTES}")
    try:
        d = json.loads(bytes(payload).decode("utf-8"), parse_constant=_reject_constant,
                       object_pairs_hook=_no_duplicates)  # fmt: skip
    except (ValueError, RecursionError) as exc:
        if isinstance(exc, StateFormatError):
            raise
        raise StateFormatError("payload", f"not UTF-8 JSON: {str(exc)[:100]}") from None
    logodds, clamp = _validate(d)
    extra = {k: v for k, v in d["belief"].items() if k not in _SCHEMA["belief"]}
    fields = {k: v for k, v in d.items() if k != "belief"}
    return PlannerState(fields, logodds, clamp, extra)


def belief_probabilities(state: PlannerState) -> np.ndarray:
    """P(occupied) per cell, ``(nx, ny)``: the sigmoid of the (dequantised) log-odds."""
    return np.asarray(sigmoid(state.logodds), dtype=float)
