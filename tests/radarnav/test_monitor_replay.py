"""``radarnav replay MISSION --monitor``: the daemon flies the bundled vehicle and the monitor beside it
shows its states live (polled here through ``GET /api/state``); the run directory's
``planner_state.jsonl`` then plays back with ``radarnav monitor --replay``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

from tests.radarnav.monitor_helpers import MonitorThread, monitor_args
from tests.zenoh_helpers import LineReader, child_env, wait_until


def test_replay_with_monitor_shows_the_flight_live_and_plays_back(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "radarnav", "replay", "default", "--speedup", "20", "--out", str(out),
         "--monitor", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True,
        env=child_env(),
    )  # fmt: skip
    reader = LineReader(proc)
    seen: dict[int, str] = {}
    try:
        line = reader.wait_for("monitor: http://127.0.0.1:", 60.0)
        url = line.split()[1]
        assert "radarnav monitor --replay" in line
        while proc.poll() is None:
            try:
                with urllib.request.urlopen(url + "api/state", timeout=2) as r:
                    snap = json.loads(r.read())
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                break  # the monitor stops with the replay
            v = snap["vehicles"].get("uav1")
            if v and v["state"]:
                seen[v["state"]["step"]] = v["state"]["phase"]
                assert v["counters"]["bad"] == v["counters"]["unsupported"] == 0
            time.sleep(0.05)
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert len([k for k, ph in seen.items() if ph == "flying" and k > 0]) >= 3, seen

    lines = (out / "planner_state.jsonl").read_text().splitlines()
    with MonitorThread(monitor_args(replay=out, speed=200.0)) as mon:
        wait_until(lambda: mon.api_state()["totals"]["accepted"] == len(lines), 20.0, "the whole run")
        state = mon.api_state()["vehicles"]["uav1"]["state"]
    assert (state["step"], state["phase"]) == (13, "done")
    assert len(state["trajectory_m"]) == 14 and state["grid"]["nx"] == 21
