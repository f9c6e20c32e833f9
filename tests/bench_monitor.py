"""Monitor benchmark: end-to-end latency from the put of a planner state on Zenoh to the page's update,
and the state message's size for the paper grid (21 x 21) and a 100 x 100-cell grid.

The monitor runs as ``radarnav monitor`` (a child process) on a Zenoh router of this process; a
publisher here puts ``N`` real state messages (the format's encoder, built before the timed loop) at
``RATE_HZ``, after ``WARMUP`` untimed ones. Latency is measured two ways, both on this machine's
clock: in headless Chromium, the page's hook (``window.radarnavMonitor.updates``: ``Date.now()``
after the map, bars and curves are drawn) minus the ``time.time()`` just before the put; and at a
WebSocket client in this process (the receive time minus the same put time). Then from the daemon
itself: ``radarnav replay default --monitor`` (speedup 20) with the browser on its page, from each
state's ``time_unix_s`` (taken on the daemon's step loop) to the page's update. Targets (issue 13):
median <= 200 ms, message <= 50 kB at 100 x 100.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from planner.protocol.zenoh_config import client_config, open_router, open_session, planner_state_key
from tests.radarnav.monitor_helpers import CHROMEDRIVER, CHROMIUM, browser, state_payload

N = 100
RATE_HZ = 10.0
GRIDS = ((21, 21, 0.5), (100, 100, 0.5))
WARMUP = 10
TRAJECTORY_POINTS = 500  # the format's bound: the largest message of a long mission


@contextlib.contextmanager
def _monitor(endpoint: str) -> Iterator[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "radarnav", "monitor", "-q", "--zenoh-connect", endpoint,
         "--http", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line.startswith("monitor: "):
            raise RuntimeError(f"radarnav monitor did not start: {line!r}")
        yield line.split()[1]
    finally:
        proc.terminate()
        proc.wait(timeout=10)


class _WsClient:
    """A WebSocket client of the page's feed on its own thread: (vehicle, step) -> receive time."""

    def __init__(self, url: str) -> None:
        self.url = url.replace("http://", "ws://") + "ws"
        self.received: dict[tuple[str, int], float] = {}
        self.ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self._thread.start()
        if not self.ready.wait(20):
            raise RuntimeError("the WebSocket client did not connect")

    async def _run(self) -> None:
        import aiohttp

        async with aiohttp.ClientSession() as http, http.ws_connect(self.url) as ws:
            await ws.receive()  # the snapshot
            self.ready.set()
            while not self._stop.is_set():
                try:
                    msg = await ws.receive(timeout=0.2)
                except TimeoutError:
                    continue
                t = time.time()
                if msg.type != aiohttp.WSMsgType.TEXT:
                    break
                d = json.loads(msg.data)
                if d["type"] == "state":
                    self.received[(d["vehicle_id"], d["state"]["step"])] = t

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def _stats_ms(delays_s: list[float]) -> dict[str, Any]:
    if not delays_s:
        return {"n": 0}
    ms = np.asarray(delays_s) * 1000.0
    return {
        "n": len(ms),
        "median_ms": round(float(np.median(ms)), 1),
        "p99_ms": round(float(np.percentile(ms, 99)), 1),
        "max_ms": round(float(ms.max()), 1),
    }


def _daemon_to_page(driver: Any) -> dict[str, Any]:
    """``radarnav replay default --monitor``: from the daemon's state (its ``time_unix_s``, taken on the
    step loop) to the page's update, through the daemon's publisher thread, Zenoh and the monitor."""
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.Popen(
            [sys.executable, "-m", "radarnav", "replay", "default", "--speedup", "20", "--out",
             str(Path(tmp) / "run"), "--monitor", "127.0.0.1:0"],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            if not line.startswith("monitor: "):
                raise RuntimeError(f"radarnav replay --monitor printed {line!r}")
            driver.get(line.split()[1])
            proc.wait(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    ups = driver.execute_script("return window.radarnavMonitor.updates")
    return _stats_ms([u["rendered_unix_ms"] / 1000.0 - u["time_unix_s"] for u in ups if u["time_unix_s"]])


def run() -> dict[str, Any]:
    sizes = {
        f"{nx}x{ny}": len(state_payload(5, nx=nx, ny=ny, cell_m=c, trajectory_len=TRAJECTORY_POINTS))
        for nx, ny, c in GRIDS
    }
    out: dict[str, Any] = {
        "message_bytes": sizes,
        "message_target_bytes_100x100": 50_000,
        "n_per_grid": N,
        "rate_hz": RATE_HZ,
    }
    have_browser = Path(CHROMIUM).is_file() and Path(CHROMEDRIVER).is_file()
    router, endpoint = open_router()
    pub = open_session(client_config(endpoint))
    try:
        with _monitor(endpoint) as url, contextlib.ExitStack() as stack:
            driver = stack.enter_context(browser(1300, 900)) if have_browser else None
            if driver is not None:
                driver.get(url)
                deadline = time.monotonic() + 20
                while driver.execute_script("return document.getElementById('conn').textContent") != "live":
                    if time.monotonic() > deadline:
                        raise RuntimeError("the page did not connect")
                    time.sleep(0.05)
            ws = _WsClient(url)
            time.sleep(0.5)
            for k in range(WARMUP):  # not timed: the first messages pay for the page's first draws
                pub.put(planner_state_key("warmup"), state_payload(k, vehicle_id="warmup"))
                time.sleep(1.0 / RATE_HZ)
            put_times: dict[tuple[str, int], float] = {}
            for nx, ny, c in GRIDS:
                vid = f"bench{nx}"
                payloads = [
                    state_payload(
                        k, steps=N, vehicle_id=vid, nx=nx, ny=ny, cell_m=c, trajectory_len=TRAJECTORY_POINTS
                    )
                    for k in range(N)
                ]
                for k, p in enumerate(payloads):
                    t0 = time.time()
                    put_times[(vid, k)] = t0
                    pub.put(planner_state_key(vid), p)
                    time.sleep(max(0.0, 1.0 / RATE_HZ - (time.time() - t0)))
            time.sleep(1.0)
            ws.close()
            rendered: dict[tuple[str, int], float] = {}
            if driver is not None:
                for u in driver.execute_script("return window.radarnavMonitor.updates"):
                    rendered[(u["vehicle_id"], u["step"])] = u["rendered_unix_ms"] / 1000.0
                out["daemon_state_to_page_replay_default"] = _daemon_to_page(driver)
        for nx, ny, _c in GRIDS:
            vid = f"bench{nx}"
            keys = [(vid, k) for k in range(N)]
            grid_out: dict[str, Any] = {
                "websocket": _stats_ms([ws.received[k] - put_times[k] for k in keys if k in ws.received]),
            }
            if have_browser:
                grid_out["browser"] = _stats_ms([rendered[k] - put_times[k] for k in keys if k in rendered])
            out[f"latency_{nx}x{ny}"] = grid_out
        if not have_browser:
            out["browser"] = f"not measured: {CHROMIUM} or {CHROMEDRIVER} missing"
    finally:
        pub.close()
        router.close()
    out["target_median_ms"] = 200
    all_browser = [
        v["browser"]["median_ms"] for k, v in out.items() if k.startswith("latency_") and "browser" in v
    ]
    out["browser_median_ms_worst_grid"] = max(all_browser) if all_browser else None
    out["median_of_medians_ws_ms"] = statistics.median(
        v["websocket"]["median_ms"] for k, v in out.items() if k.startswith("latency_")
    )
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
