"""Helpers of the monitor's tests and bench: real planner state messages (the format's own encoder,
planner.protocol.planner_state), a monitor server on a free loopback port in a thread, a browser.

``state_payload`` builds a plausible flight: the belief of a room whose walls grow more certain with
each step, a lattice trajectory, Q values per move, a detector statistic crossing its threshold.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import shutil
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from planner.protocol.planner_state import build_state, encode_state

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
CLAMP = 8.0


def room_logodds(nx: int, ny: int, step: int, steps: int) -> np.ndarray:
    """Log-odds of a room: walls and a pillar occupied, the rest free, certain in proportion to the step."""
    lo = np.full((nx, ny), -1.0)
    lo[0, :] = lo[-1, :] = lo[:, 0] = lo[:, -1] = 2.0
    lo[nx // 2 : nx // 2 + max(1, nx // 10), ny // 3 : ny // 3 + max(1, ny // 5)] = 2.0
    return np.clip(lo * (1 + 3 * step / max(1, steps)), -CLAMP, CLAMP)


def state_payload(
    step: int,
    steps: int = 13,
    vehicle_id: str = "uav1",
    nx: int = 21,
    ny: int = 21,
    cell_m: float = 0.5,
    phase: str = "flying",
    trajectory_len: int | None = None,
) -> bytes:
    """One version-1 state message (the bytes the daemon puts on Zenoh)."""
    traj = [[1.0 + 0.5 * min(k, nx - 3), 4.5] for k in range(step + 1)]
    if trajectory_len is not None:
        traj = [
            [1.0 + (k % (nx - 2)) * cell_m, 1.0 + (k // (nx - 2)) % (ny - 2) * cell_m]
            for k in range(trajectory_len)
        ]
    stat = 200.0 + 10.0 * step
    fields: dict[str, Any] = {
        "vehicle_id": vehicle_id, "mission": "monitor-test", "seed": 0,
        "step": step, "steps": steps, "phase": phase, "time_unix_s": time.time(),
        "pose_m": traj[-1], "vehicle_m": [traj[-1][0] + 0.03, traj[-1][1] - 0.02],
        "move": "+x" if step else None, "explored": False,
        "q_moves": {"+x": 12.5 - 0.1 * step, "-x": None, "+y": 9.0, "-y": 4.25},
        "grid": {"x_min_m": 0.0, "y_min_m": 0.0, "cell_m": cell_m, "nx": nx, "ny": ny},
        "entropy_nats": 290.0 * (1 - step / (steps + 2)), "planned_pd": min(1.0, 0.1 * step),
        "detector": {"statistic": stat, "threshold": 250.0, "detected": stat > 250.0},
        "target": {"p_present": min(0.99, 0.5 + 0.04 * step), "map_m": [8.0, 2.0] if step > 3 else None,
                   "std_m": 0.8 if step > 3 else None, "p_error": 0.02},
        "trajectory_m": traj,
        "link": {"heartbeat_age_s": 0.2, "mode": "OFFBOARD", "armed": True, "setpoint_rate_hz": 20.0,
                 "scans_accepted": step + 1, "scans_rejected": 0},
    }  # fmt: skip
    return encode_state(build_state(fields, room_logodds(nx, ny, step, steps), CLAMP))


def monitor_args(**kw: Any) -> argparse.Namespace:
    base: dict[str, Any] = dict(
        zenoh_connect=[], zenoh_listen=[], zenoh_mode=None, zenoh_config=None,
        http=("127.0.0.1", 0), replay=None, speed=1.0, stale_s=3.0, wait_s=5.0,
    )  # fmt: skip
    return argparse.Namespace(**(base | kw))


class MonitorThread:
    """``radarnav monitor`` (``radarnav.cli.monitor.serve``) on its own event loop in a thread."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.url = ""
        self.error: BaseException | None = None
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        from radarnav.cli import monitor

        asyncio.set_event_loop(self._loop)

        async def main() -> None:
            self._stop = asyncio.Event()
            await monitor.serve(self.args, self._stop)

        try:
            self._loop.run_until_complete(main())
        except BaseException as exc:  # surfaced by __enter__ / the test
            self.error = exc

    def __enter__(self) -> MonitorThread:
        import io
        from contextlib import redirect_stdout

        buf = io.StringIO()
        with redirect_stdout(buf):
            self._thread.start()
            deadline = time.monotonic() + 30
            while "monitor: " not in buf.getvalue():
                if self.error is not None or not self._thread.is_alive():
                    raise AssertionError(f"the monitor did not start: {self.error!r}")
                if time.monotonic() > deadline:
                    raise AssertionError("the monitor printed no URL within 30 s")
                time.sleep(0.02)
        self.url = buf.getvalue().split("monitor: ", 1)[1].split()[0]
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=10)

    def api_state(self, history: bool = False) -> dict[str, Any]:
        with urllib.request.urlopen(
            self.url + "api/state" + ("?history=1" if history else ""), timeout=5
        ) as r:
            data: dict[str, Any] = json.loads(r.read())
        return data


def require_chromium() -> None:
    """Fail (not skip) with the fix when Debian's chromium or chromedriver is missing."""
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not Path(p).is_file()]
    if missing:
        raise AssertionError(
            f"{', '.join(missing)} missing: the browser test needs Debian's headless Chromium; "
            "install it with `apt-get install -y chromium chromium-driver` (.ci/run does)"
        )


@contextlib.contextmanager
def browser(width: int = 1300, height: int = 900) -> Iterator[Any]:
    """Headless Chromium driven by selenium through /usr/bin/chromedriver."""
    require_chromium()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--window-size={width},{height}",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
    ):
        opts.add_argument(a)  # fmt: skip
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or CHROMEDRIVER), options=opts)
    try:
        yield driver
    finally:
        driver.quit()
