"""``radarnav monitor`` without a browser: a real Zenoh router and sessions, the real aiohttp server on a
free loopback port, an aiohttp WebSocket client; bad payloads on the real key; replay of run files;
the command line's errors."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import aiohttp
import pytest
import zenoh

from planner.protocol.zenoh_config import free_tcp_port, open_router, planner_state_key
from radarnav.cli import main
from radarnav.monitor.server import STATIC_DIR
from radarnav.monitor.store import PAGE_QUEUE_MAX, StateStore
from tests.paths import REPO_ROOT
from tests.radarnav.monitor_helpers import MonitorThread, monitor_args, state_payload
from tests.zenoh_helpers import wait_until, zenoh_client, zenoh_router


def _with(payload: bytes, **changes: Any) -> bytes:
    d = json.loads(payload)
    for path, v in changes.items():
        *head, last = path.split("__")
        node = d
        for k in head:
            node = node[k]
        if v is KeyError:
            del node[last]
        else:
            node[last] = v
    return json.dumps(d).encode()


GOOD = state_payload(3)
#: (payload, counted as "bad" or "unsupported", a word the reason must name)
GARBAGE: list[tuple[bytes, str, str]] = [
    (b"not json at all", "bad", "JSON"),
    (b"\xff\xfe\x00", "bad", "UTF-8"),
    (b"[1, 2, 3]", "bad", "object"),
    (b"[" * 100_000, "bad", "payload"),
    (_with(GOOD, version=2), "unsupported", "version"),
    (_with(GOOD, format="radarnav.scan"), "unsupported", "format"),
    (GOOD.replace(b'"entropy_nats":', b'"entropy_nats":NaN,"x":', 1), "bad", "NaN"),
    (_with(GOOD, pose_m=KeyError), "bad", "pose_m"),
    (_with(GOOD, step="5"), "bad", "step"),
    (_with(GOOD, belief__data="AAAA"), "bad", "belief.data"),
    (state_payload(3, vehicle_id="uav2"), "bad", "vehicle_id"),  # another vehicle's state on uav1's key
]


def put_blocking(pub: zenoh.Session, key: str, payload: bytes) -> None:
    """A put that waits for room instead of being dropped (Zenoh drops a put by default when its
    queue is full), so every message of a test that counts them is delivered."""
    pub.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


PROBE = "probe"  # the vehicle id of ``subscribed``'s states


def counted_besides_the_probe(snap: dict[str, Any]) -> dict[str, int]:
    """accepted / bad / unsupported over every vehicle but ``PROBE``: a probe put before the first one
    arrived can still arrive later (on a busy machine one took longer than its 0.2 s wait)."""
    vehicles = [v["counters"] for vid, v in snap["vehicles"].items() if vid != PROBE]
    return {k: sum(int(c[k]) for c in vehicles) for k in ("accepted", "bad", "unsupported")}


def subscribed(mon: MonitorThread, pub: Any) -> None:
    """Put a state of vehicle ``probe`` until the monitor shows it: from then on its subscription is on
    the router (a put before that is dropped by Zenoh, not delayed), so no test message is lost."""
    for _ in range(100):
        pub.put(planner_state_key(PROBE), state_payload(0, vehicle_id=PROBE))
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline:
            if PROBE in mon.api_state()["vehicles"]:
                return
            time.sleep(0.02)
    raise AssertionError("the monitor never received a state (its subscription did not reach the router)")


def test_bad_payloads_on_the_real_key_are_counted_and_never_stop_the_server() -> None:
    key = planner_state_key("uav1")
    with (
        zenoh_router() as ep,
        zenoh_client(ep) as pub,
        MonitorThread(monitor_args(zenoh_connect=[ep])) as mon,
    ):
        subscribed(mon, pub)  # the monitor's subscription has reached the router
        base = counted_besides_the_probe(mon.api_state())
        put_blocking(pub, key, state_payload(0))
        for payload, _kind, _word in GARBAGE:
            put_blocking(pub, key, payload)
        put_blocking(pub, key, state_payload(1))

        def seen() -> int:
            t = counted_besides_the_probe(mon.api_state())
            return sum(t[k] - base[k] for k in t)

        try:
            wait_until(lambda: seen() == len(GARBAGE) + 2, 20.0, "every message counted")
        except AssertionError as exc:  # say which way it is off: a message lost, or one too many
            got = f"{seen()} of {len(GARBAGE) + 2}; {mon.api_state()['vehicles']}"
            raise AssertionError(f"{exc}: {got}") from exc
        snap = mon.api_state()
        uav1 = snap["vehicles"]["uav1"]
        assert uav1["state"]["step"] == 1 and uav1["state"]["vehicle_id"] == "uav1"
        c = uav1["counters"]
        assert c["accepted"] == 2
        assert c["bad"] == sum(k == "bad" for _, k, _ in GARBAGE)
        assert c["unsupported"] == sum(k == "unsupported" for _, k, _ in GARBAGE)
        others = {k: v - base[k] for k, v in counted_besides_the_probe(snap).items()}
        assert others == {"accepted": 2, "bad": c["bad"], "unsupported": c["unsupported"]}  # all on uav1
        probe = snap["vehicles"][PROBE]["counters"]
        assert snap["totals"] == {k: others[k] + base[k] + probe[k] for k in others}  # and totals add up
        with urllib.request.urlopen(mon.url, timeout=5) as r:  # the page is still served
            assert b"radarnav monitor" in r.read()


@pytest.mark.parametrize(("payload", "kind", "word"), GARBAGE, ids=[w for _, _, w in GARBAGE])
def test_each_bad_payload_is_counted_with_a_reason_naming_it(payload: bytes, kind: str, word: str) -> None:
    store = StateStore()
    assert store.ingest(planner_state_key("uav1"), payload, 0.0) is False
    c = store.vehicles["uav1"].counters
    assert (c.bad, c.unsupported) == ((1, 0) if kind == "bad" else (0, 1))
    assert c.last_error is not None and word.lower() in c.last_error.lower(), c.last_error
    assert store.vehicles["uav1"].state is None


def test_the_monitor_waits_for_a_late_router_and_resumes_after_a_router_restart() -> None:
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    routers: list[Any] = []
    late = threading.Timer(1.0, lambda: routers.append(open_router(port=port)[0]))
    late.start()  # the page is started first, the router a second later
    t0 = time.monotonic()
    try:
        with MonitorThread(monitor_args(zenoh_connect=[ep], wait_s=20.0)) as mon:
            waited_s = time.monotonic() - t0
            assert waited_s >= 0.9, f"the monitor printed its URL {waited_s:.2f} s in, before the router"
            late.join()
            for round_ in range(2):
                with zenoh_client(ep) as pub:
                    time.sleep(0.5)
                    n = mon.api_state()["totals"]["accepted"]

                    def more(pub: Any = pub, n: int = n, k: int = round_) -> bool:
                        pub.put(planner_state_key("uav1"), state_payload(k + 1))
                        return bool(mon.api_state()["totals"]["accepted"] > n)

                    wait_until(more, 15.0, f"a state through router {round_ + 1}", step_s=0.3)
                if round_ == 0:  # the router restarts on the same port
                    routers.pop().close()
                    time.sleep(1.0)
                    routers.append(open_router(port=port)[0])
            assert mon.api_state()["vehicles"]["uav1"]["state"]["step"] == 2
    finally:
        late.cancel()
        for r in routers:
            r.close()


async def _ws_session(url: str, steps_to_push: list[bytes], pub: Any, key: str) -> list[dict[str, Any]]:
    got: list[dict[str, Any]] = []
    async with aiohttp.ClientSession() as http, http.ws_connect(url + "ws") as ws:
        first = json.loads((await ws.receive(timeout=5)).data)
        got.append(first)
        for p in steps_to_push:
            put_blocking(pub, key, p)
            got.append(json.loads((await ws.receive(timeout=5)).data))
    return got


def test_websocket_sends_a_snapshot_with_history_then_each_state_and_each_refusal() -> None:
    key = planner_state_key("uav7")
    with (
        zenoh_router() as ep,
        zenoh_client(ep) as pub,
        MonitorThread(monitor_args(zenoh_connect=[ep])) as mon,
    ):
        subscribed(mon, pub)
        for k in range(3):
            put_blocking(pub, key, state_payload(k, vehicle_id="uav7"))

        def accepted() -> int:
            v = mon.api_state()["vehicles"].get("uav7")
            return 0 if v is None else int(v["counters"]["accepted"])

        wait_until(lambda: accepted() == 3, 10.0, "three states")
        pushes = [state_payload(3, vehicle_id="uav7"), b"garbage", state_payload(4, vehicle_id="uav7")]
        msgs = asyncio.run(_ws_session(mon.url, pushes, pub, key))
    snap = msgs[0]
    assert snap["type"] == "snapshot" and snap["config"]["stale_s"] == 3.0
    assert [h["step"] for h in snap["vehicles"]["uav7"]["history"]] == [0, 1, 2]
    assert snap["vehicles"]["uav7"]["state"]["step"] == 2
    assert [m["type"] for m in msgs[1:]] == ["state", "counters", "state"]
    assert msgs[1]["state"]["step"] == 3 and msgs[3]["state"]["step"] == 4
    assert msgs[2]["counters"]["bad"] == 1 and msgs[3]["counters"]["accepted"] == 5
    assert msgs[3]["state"]["belief"]["data"] == json.loads(pushes[2])["belief"]["data"]  # forwarded as is


async def _ws_with_origin(url: str, origin: str) -> int:
    async with aiohttp.ClientSession() as http:
        try:
            async with http.ws_connect(url + "ws", headers={"Origin": origin}):
                return 101
        except aiohttp.WSServerHandshakeError as exc:
            return exc.status


def test_a_foreign_origin_cannot_open_the_websocket_and_assets_carry_no_remote_urls(tmp_path: Path) -> None:
    with MonitorThread(monitor_args(replay=_steps_run(tmp_path, 2))) as mon:
        host = mon.url.split("//")[1].rstrip("/")
        assert asyncio.run(_ws_with_origin(mon.url, "http://evil.example")) == 403
        assert asyncio.run(_ws_with_origin(mon.url, f"http://{host}")) == 101
        with urllib.request.urlopen(mon.url + "static/monitor.js", timeout=5) as r:
            assert "default-src 'self'" in r.headers["Content-Security-Policy"]
            assert b"new WebSocket" in r.read()
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(mon.url + "static/../server.py", timeout=5)
        assert e.value.code in (403, 404)
    for f in STATIC_DIR.iterdir():  # air-gapped: nothing loaded from elsewhere
        text = f.read_text()
        assert "http://" not in text and "https://" not in text and "//cdn" not in text, f.name


def _steps_run(run: Path, n: int) -> Path:
    """An offline run directory: steps.jsonl of ``n`` steps and a summary naming the default mission."""
    run.mkdir(parents=True, exist_ok=True)
    summary = {"mission": "default", "seed": 4, "steps": n, "start_m": [1.0, 4.5],
               "mission_file": str(REPO_ROOT / "missions/default.yaml")}  # fmt: skip
    (run / "summary.json").write_text(json.dumps(summary))
    lines = [
        json.dumps(
            {
                "step": k,
                "position_m": [2.0 + k, 4.5],
                "action": "+x",
                "explored": False,
                "q_moves": [3.0, None, 1.0, 0.5],
                "entropy_nats": 200.0 - k,
                "planned_pd": 0.5,
                "detector_statistic": 210.0 + k,
                "detected": False,
            }
        )  # fmt: skip
        for k in range(n)
    ]
    (run / "steps.jsonl").write_text("\n".join(lines) + "\n")
    return run


def test_replay_of_an_offline_run_plays_its_steps_without_a_map(tmp_path: Path) -> None:
    run = _steps_run(tmp_path / "sim", 4)
    text = (run / "steps.jsonl").read_text().replace('"planned_pd": 0.5', '"planned_pd": NaN', 1)
    (run / "steps.jsonl").write_text(text + "{broken\n")
    with MonitorThread(monitor_args(replay=run, speed=40.0)) as mon:
        wait_until(lambda: mon.api_state()["totals"]["accepted"] == 5, 10.0, "the whole replay")
        snap = mon.api_state(history=True)
    v = snap["vehicles"]["uav1"]  # the default mission's vehicle id
    # the format's numbering: a start state 0, then the line of step k is state k + 1
    assert v["state"]["step"] == 4 and v["state"]["phase"] == "done" and v["state"]["belief"] is None
    assert v["state"]["grid"] == {"x_min_m": 0.0, "y_min_m": 0.0, "cell_m": 0.5, "nx": 21, "ny": 21}
    assert v["state"]["q_moves"] == {"+x": 3.0, "-x": None, "+y": 1.0, "-y": 0.5}
    assert v["state"]["trajectory_m"][0] == [1.0, 4.5] and len(v["state"]["trajectory_m"]) == 5
    assert [h["step"] for h in v["history"]] == [0, 1, 2, 3, 4]
    assert [h["planned_pd"] for h in v["history"]] == [None, None, 0.5, 0.5, 0.5]  # NaN: not known
    assert v["history"][0]["pose_m"] == [1.0, 4.5] and v["history"][1]["pose_m"] == [2.0, 4.5]
    assert snap["vehicles"]["?"]["counters"]["bad"] == 1
    assert "steps.jsonl line 5" in snap["vehicles"]["?"]["counters"]["last_error"]


def test_replay_of_a_live_run_paces_the_recorded_states_by_speed(tmp_path: Path) -> None:
    run = tmp_path / "live"
    run.mkdir()
    t0 = 1_800_000_000.0
    lines = [_with(state_payload(k), time_unix_s=t0 + k).decode() for k in range(5)]
    lines.insert(2, "not a state")
    (run / "planner_state.jsonl").write_text("\n".join(lines) + "\n")
    (run / "steps.jsonl").write_text("")  # planner_state.jsonl wins
    start = time.monotonic()
    with MonitorThread(monitor_args(replay=run, speed=8.0)) as mon:
        wait_until(lambda: mon.api_state()["totals"]["accepted"] == 5, 10.0, "five states")
        elapsed = time.monotonic() - start
        snap = mon.api_state()
    assert snap["vehicles"]["uav1"]["state"]["step"] == 4
    assert snap["vehicles"]["?"]["counters"]["bad"] == 1
    assert elapsed >= 4 / 8.0 - 0.05, elapsed  # 4 s of recorded time at x8 (the bad line has no time)


def test_a_page_that_does_not_keep_up_is_dropped_and_a_restart_clears_the_history() -> None:
    async def run() -> None:
        store = StateStore()
        q = store.subscribe()
        for k in range(PAGE_QUEUE_MAX + 1):
            store.ingest(planner_state_key("uav1"), state_payload(k % 14), 0.0)
        assert store.pages == 0
        assert q.qsize() == 1 and q.get_nowait() is None  # told to close; it reconnects to a snapshot
        assert len(store.vehicles["uav1"].history) <= 14  # every restart (step going back) cleared it
        store.ingest(planner_state_key("uav1"), state_payload(0), 0.0)
        assert [h["step"] for h in store.vehicles["uav1"].history] == [0]

    asyncio.run(run())


def _busy_port() -> socket.socket:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "give --zenoh-connect ENDPOINT"),
        (["--replay", "/nonexistent/run"], "--replay = '/nonexistent/run': not a directory"),
        (["--zenoh-connect", "tcp/127.0.0.1:7447", "--speed", "2"], "--speed = 2: only with --replay"),
        (["--http", "localhost"], "argument --http: expected HOST:PORT"),
        (["--http", "127.0.0.1:70000"], "expected a port 0..65535, got 70000"),
        (["--http", ":8080"], "expected HOST:PORT"),
        (["--http", "127.0.0.1:x"], "expected a port number after ':'"),
        (["--speed", "0"], "argument --speed: expected a finite number with 0 < speed"),
        (["--zenoh-connect", "nonsense"], "zenoh endpoint 'nonsense' is not of the form"),
        (["--stale-s", "nan"], "argument --stale-s"),
    ],
)
def test_bad_arguments_are_one_line_naming_the_option(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["monitor", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err, err


def test_a_taken_port_is_an_error_naming_http(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _steps_run(tmp_path / "sim", 1)
    with _busy_port() as s:
        port = s.getsockname()[1]
        assert main(["monitor", "--replay", str(run), "--http", f"127.0.0.1:{port}"]) == 2
    assert f"--http = 127.0.0.1:{port}: cannot listen" in capsys.readouterr().err


def test_a_non_loopback_bind_warns_that_the_page_has_no_authentication(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["monitor", "--replay", str(tmp_path / "none"), "--http", "0.0.0.0:0"]) == 2
    err = capsys.readouterr().err
    assert "reachable from the network" in err and "no authentication" in err
