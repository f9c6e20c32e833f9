"""Planner state message v1 (docs/planner-state-format.md): round trip within the quantisation, the
size bound, and every kind of bad payload refused with a ``StateFormatError`` naming the key."""

from __future__ import annotations

import base64
import json
import math
from typing import Any

import numpy as np
import pytest

from planner.math.occupancy import CLAMP_DEFAULT
from planner.protocol.planner_state import (
    FORMAT,
    TRAJECTORY_MAX,
    VERSION,
    PlannerState,
    StateFormatError,
    belief_probabilities,
    build_state,
    decode_state,
    encode_state,
    quantise,
)
from tests.paths import REPO_ROOT

pytestmark = pytest.mark.timeout(60)


def fields(nx: int = 21, ny: int = 21, **kw: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "vehicle_id": "uav1",
        "mission": "default",
        "seed": 0,
        "step": 5,
        "steps": 13,
        "phase": "flying",
        "time_unix_s": 1766000000.123,
        "pose_m": (3.0, 4.0),
        "vehicle_m": (3.02, 3.97),
        "move": "+x",
        "explored": False,
        "q_moves": {"+x": 12.5, "-x": None, "+y": 3.0, "-y": 1.0},
        "grid": {"x_min_m": 0.0, "y_min_m": 0.0, "cell_m": 0.5, "nx": nx, "ny": ny},
        "entropy_nats": 123.4,
        "planned_pd": 0.97,
        "detector": {"statistic": 321.0, "threshold": 250.0, "detected": True},
        "target": {"p_present": None, "map_m": None, "std_m": None, "p_error": None},
        "trajectory_m": [(float(i), 0.0) for i in range(6)],
        "link": {
            "heartbeat_age_s": 0.1,
            "mode": "OFFBOARD",
            "armed": True,
            "setpoint_rate_hz": 20.0,
            "scans_accepted": 7,
            "scans_rejected": 0,
        },
    }
    return base | kw


def state(nx: int = 21, ny: int = 21, seed: int = 0, **kw: Any) -> PlannerState:
    rng = np.random.default_rng(seed)
    return build_state(
        fields(nx, ny, **kw), rng.uniform(-CLAMP_DEFAULT, CLAMP_DEFAULT, (nx, ny)), CLAMP_DEFAULT
    )


def test_round_trip_within_the_quantisation_and_the_keys_as_sent() -> None:
    s = state(21, 17)  # not square: the flat index is ix * ny + iy
    data = encode_state(s)
    d = decode_state(data)
    assert d.logodds.shape == (21, 17) and d.clamp == CLAMP_DEFAULT
    err = np.abs(d.logodds - s.logodds).max()
    assert err <= CLAMP_DEFAULT / 254 + 1e-12, err
    assert err > CLAMP_DEFAULT / 254 * 0.9  # uniform values: the bound is reached, not far from it
    sent = json.loads(data)
    assert sent["format"] == FORMAT and sent["version"] == VERSION == 1
    assert d.fields == {k: v for k, v in sent.items() if k != "belief"}
    assert d.fields["pose_m"] == [3.0, 4.0] and d.fields["q_moves"]["-x"] is None
    assert (d.vehicle_id, d.step, d.phase) == ("uav1", 5, "flying")
    # the layout: level of cell (ix, iy) at byte ix * ny + iy
    raw = np.frombuffer(base64.b64decode(sent["belief"]["data"]), dtype=np.int8)
    assert (
        raw[3 * 17 + 5]
        == quantise(s.logodds, CLAMP_DEFAULT)[3, 5]
        == round(s.logodds[3, 5] * 127 / CLAMP_DEFAULT)
    )
    p = belief_probabilities(d)
    assert p.shape == (21, 17)
    assert np.allclose(p, 1.0 / (1.0 + np.exp(-d.logodds)))
    # decoding a decoded state's encoding gives it back bit for bit (levels are exact)
    again = decode_state(encode_state(d))
    assert np.array_equal(again.logodds, d.logodds) and again.fields == d.fields


def test_the_clamp_maps_to_127_and_nan_becomes_null() -> None:
    lo = np.array([[CLAMP_DEFAULT, -CLAMP_DEFAULT, 0.0, 2 * CLAMP_DEFAULT]])
    s = build_state(fields(1, 4, planned_pd=math.nan, entropy_nats=1.0), lo, CLAMP_DEFAULT)
    assert quantise(lo, CLAMP_DEFAULT).tolist() == [[127, -127, 0, 127]]
    data = encode_state(s)
    assert b"NaN" not in data and json.loads(data)["planned_pd"] is None
    assert decode_state(data).logodds[0].tolist() == pytest.approx(
        [CLAMP_DEFAULT, -CLAMP_DEFAULT, 0.0, CLAMP_DEFAULT]
    )


def test_sizes_and_the_trajectory_bound() -> None:
    """The paper's grid (21 x 21) and a 100 x 100 one with a full trajectory: <= 50 kB."""
    long_path = [(float(i % 40), float(i // 40)) for i in range(2000)]
    big = encode_state(state(100, 100, trajectory_m=long_path))
    assert len(big) <= 50_000, len(big)
    assert len(json.loads(big)["trajectory_m"]) == TRAJECTORY_MAX
    assert json.loads(big)["trajectory_m"][-1] == list(long_path[-1])  # the last points are kept
    assert len(encode_state(state(21, 21))) <= 2_500


def test_unknown_keys_are_kept_and_ignored() -> None:
    d = decode_state(encode_state(state(seq=4, reason=None)))
    assert d.fields["seq"] == 4 and d.fields["reason"] is None


def _mutated(change: Any) -> bytes:
    msg = json.loads(encode_state(state(4, 5)))
    change(msg)
    return json.dumps(msg).encode()


def _set(path: str, value: Any) -> Any:
    *parents, last = path.split(".")

    def change(msg: dict[str, Any]) -> None:
        for p in parents:
            msg = msg[p]
        msg[last] = value

    return change


def _drop(path: str) -> Any:
    *parents, last = path.split(".")

    def change(msg: dict[str, Any]) -> None:
        for p in parents:
            msg = msg[p]
        del msg[last]

    return change


def B64(raw: bytes) -> str:
    return base64.b64encode(raw).decode()


BAD: list[tuple[str, bytes | Any, str]] = [
    ("not JSON", b"\x00\x01 not json", r"^payload: not UTF-8 JSON"),
    ("a list", b"[1, 2]", r"^payload: list is not a JSON object"),
    ("duplicate key", b'{"format": 1, "format": 2}', r"^format: duplicate key"),
    ("wrong format", _set("format", "radarnav.scan"), r"^format: 'radarnav.scan' is not 'radarnav.planner_"),
    ("version 2", _set("version", 2), r"^version: 2 is not a version this decoder knows \(1\)"),
    ("version true", _set("version", True), r"^version: True is not a version"),
    ("missing step", _drop("step"), r"^step: missing"),
    ("missing link key", _drop("link.scans_accepted"), r"^link\.scans_accepted: missing"),
    ("step a string", _set("step", "5"), r"^step: '5' is str, expected int"),
    ("pose of 3", _set("pose_m", [1, 2, 3]), r"^pose_m: \[1, 2, 3\] is not a list \[x, y\]"),
    ("bool number", _set("entropy_nats", True), r"^entropy_nats: True is bool, expected a number"),
    ("null not allowed", _set("entropy_nats", None), r"^entropy_nats: None is NoneType, expected a number"),
    ("trajectory point", _set("trajectory_m", [[0, 0], [1, "a"]]), r"^trajectory_m\[1\]\[1\]: 'a' is str"),
    ("step past steps", _set("step", 14), r"^step: 14 is outside \[0, steps = 13\]"),
    ("grid empty", _set("grid.nx", 0), r"^grid: nx = 0, ny = 5"),
    ("cell_m zero", _set("grid.cell_m", 0.0), r"^grid\.cell_m: 0\.0 is not > 0"),
    ("encoding", _set("belief.encoding", "png"), r"^belief\.encoding: 'png' is not 'logodds-int8-base64'"),
    ("clamp", _set("belief.clamp", -1.0), r"^belief\.clamp: -1\.0 is not > 0"),
    ("not base64", _set("belief.data", "!!!!"), r"^belief\.data: '!!!!' is not base64"),
    ("wrong length", _set("belief.data", B64(bytes(19))), r"^belief\.data: 19 bytes, expected nx \* ny = 20"),
    ("level -128", _set("belief.data", B64(b"\x80" + bytes(19))), r"^belief\.data: level -128 at cell 0"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "payload", "match"), BAD, ids=[b[0] for b in BAD])
def test_bad_payloads_are_refused_naming_the_key(what: str, payload: Any, match: str) -> None:
    data = payload if isinstance(payload, bytes) else _mutated(payload)
    with pytest.raises(StateFormatError, match=match) as info:
        decode_state(data)
    assert info.value.key == str(info.value).split(":")[0]


def test_nan_literals_and_non_bytes_are_refused() -> None:
    text = encode_state(state(4, 5)).replace(b'"entropy_nats":123.4', b'"entropy_nats":NaN')
    with pytest.raises(StateFormatError, match=r"^payload: NaN is not a JSON number"):
        decode_state(text)
    with pytest.raises(StateFormatError, match=r"^payload: str is not bytes"):
        decode_state("{}")  # type: ignore[arg-type]


def test_a_sender_cannot_encode_what_a_consumer_refuses() -> None:
    with pytest.raises(StateFormatError, match=r"^step: missing"):
        encode_state(build_state({k: v for k, v in fields().items() if k != "step"}, np.zeros((21, 21)), 1.0))
    with pytest.raises(StateFormatError, match=r"^belief: map of shape \(3, 3\) does not match"):
        encode_state(build_state(fields(), np.zeros((3, 3)), 1.0))
    with pytest.raises(ValueError, match="logodds has a non-finite value"):
        encode_state(build_state(fields(1, 1), np.full((1, 1), math.nan), 1.0))


def test_the_documented_example_decodes_as_described() -> None:
    text = (REPO_ROOT / "docs" / "planner-state-format.md").read_text()
    example = text.split("```json\n", 1)[1].split("\n```", 1)[0]
    d = decode_state(example.encode())
    assert encode_state(d) == example.encode()  # exactly as encoded
    levels = np.rint(d.logodds * 127 / d.clamp).astype(int)
    assert levels.tolist() == [[0, 0, -22, -63], [0, 46, 127, -127], [0, 0, 6, 0]]
    assert belief_probabilities(d)[1, 2] == pytest.approx(0.999)
