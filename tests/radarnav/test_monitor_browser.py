"""The monitor page in a real browser: Debian's headless Chromium (selenium, /usr/bin/chromedriver)
loads the page while a publisher puts real planner state messages on a real Zenoh session at 4 Hz.

Asserts that the step counter and the map canvas change within 1 s of each published step, that a
bad message is counted on the page while the updates go on, that the link badges turn red once no
state came for ``--stale-s``, that two vehicles stand side by side, that a page opened later starts from the
snapshot (step and curves), that the screenshot shows the map (many grey levels in the map region)
and that the page logged no error. The screenshot is saved in the test's tmp dir (monitor.png).
Without chromium the test fails with the command that installs it (.ci/run does), it does not skip.
"""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.protocol.zenoh_config import planner_state_key
from tests.radarnav.monitor_helpers import (
    MonitorThread,
    browser,
    monitor_args,
    require_chromium,
    state_payload,
)
from tests.zenoh_helpers import wait_until, zenoh_client, zenoh_router

STEPS = 10
PERIOD_S = 0.25  # the publisher's rate: 4 steps per second
UPDATE_WITHIN_S = 1.0
STALE_S = 1.0  # the monitor's --stale-s here (3 by default)

#: A cheap fingerprint of the map canvas's pixels (changes when any drawn cell or marker does).
MAP_HASH_JS = """
const c = document.querySelector('#vehicle-uav1 canvas.map');
if (!c) return null;
const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
let h = 0;
for (let i = 0; i < d.length; i += 4) h = (h * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2]) % 1000000007;
return h;
"""
STEP_JS = "const e = document.querySelector('#vehicle-uav1 .step'); return e ? e.textContent : null;"


def _page(driver: Any) -> tuple[str | None, int | None]:
    return driver.execute_script(STEP_JS), driver.execute_script(MAP_HASH_JS)


def test_the_page_follows_each_step_within_a_second_and_shows_the_map(tmp_path: Path) -> None:
    require_chromium()
    from PIL import Image
    from selenium.webdriver.common.by import By

    key = planner_state_key("uav1")
    with (
        zenoh_router() as ep,
        zenoh_client(ep) as pub,
        MonitorThread(monitor_args(zenoh_connect=[ep], stale_s=STALE_S)) as mon,
        browser(1600, 900) as driver,
    ):
        driver.get(mon.url)
        wait_until(lambda: driver.find_element(By.ID, "conn").text == "live", 20.0, "the WebSocket")
        time.sleep(0.3)  # the monitor's subscription reaches the router
        pub.put(planner_state_key("uav2"), state_payload(2, vehicle_id="uav2", nx=41, ny=21))
        wait_until(lambda: len(driver.find_elements(By.CSS_SELECTOR, ".vehicle")) == 1, 5.0, "uav2's card")
        delays: list[float] = []
        last_hash = None
        for k in range(STEPS):
            if k == STEPS // 2:
                pub.put(key, b'{"format": "radarnav.planner_state", "version": 99}')
            t_pub = time.monotonic()
            pub.put(key, state_payload(k, steps=STEPS))
            while True:
                step_text, map_hash = _page(driver)
                if step_text == str(k) and map_hash is not None and map_hash != last_hash:
                    break
                assert time.monotonic() - t_pub < UPDATE_WITHIN_S, (
                    f"step {k}: the page shows step {step_text!r} (map changed: {map_hash != last_hash}) "
                    f"{UPDATE_WITHIN_S} s after the publish"
                )
                time.sleep(0.01)
            delays.append(time.monotonic() - t_pub)
            last_hash = map_hash
            time.sleep(max(0.0, PERIOD_S - (time.monotonic() - t_pub)))
        assert max(delays) < UPDATE_WITHIN_S
        refused = driver.find_element(By.CSS_SELECTOR, "#vehicle-uav1 .refused").text
        assert refused.startswith("refused 1"), refused
        assert "version" in driver.find_element(By.CSS_SELECTOR, "#vehicle-uav1 .error").text
        updates = driver.execute_script("return window.radarnavMonitor.updates")
        assert [u["step"] for u in updates if u["vehicle_id"] == "uav1"] == list(range(STEPS))

        age = driver.find_element(By.CSS_SELECTOR, "#vehicle-uav1 .age")
        assert "ok" in age.get_attribute("class").split(), age.get_attribute("class")
        png = driver.get_screenshot_as_png()
        wait_until(lambda: "bad" in age.get_attribute("class").split(), STALE_S + 1.0, "the stale badge")
        hb = driver.find_element(By.CSS_SELECTOR, "#vehicle-uav1 .hb").get_attribute("class")
        assert "bad" in hb.split(), f"heartbeat badge of a stale vehicle in flight: {hb}"
        (tmp_path / "monitor.png").write_bytes(png)
        rect = driver.find_element(By.CSS_SELECTOR, "#vehicle-uav1 canvas.map").rect
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        cards = [c.rect for c in driver.find_elements(By.CSS_SELECTOR, ".vehicle")]
        assert len(cards) == 2 and cards[0]["y"] == cards[1]["y"] and cards[0]["x"] < cards[1]["x"], cards

        driver.get(mon.url)  # a page opened mid-flight starts from the snapshot
        wait_until(lambda: _page(driver)[0] == str(STEPS - 1), 5.0, "the snapshot's step")
        curves = driver.execute_script(
            "const c = document.querySelector('#vehicle-uav1 canvas.curves');"
            "const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
            "let n = 0; for (let i = 3; i < d.length; i += 4) n += d[i] > 0; return n;"
        )
        assert curves > 2000, f"the curves canvas has {curves} drawn pixels after a reload"

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    x, y, w, h = (int(rect[k]) for k in ("x", "y", "width", "height"))
    region = img[y : y + h, x : x + w]
    colours = len(np.unique(region.reshape(-1, 3), axis=0))
    assert region.std() > 40.0, f"map region nearly blank: std {region.std():.1f}"
    assert colours >= 20, f"map region has only {colours} colours"
    greys = region[(np.ptp(region, axis=2) < 3)]  # the belief cells are grey levels
    assert len(np.unique(greys[:, 0].round())) >= 5, "the belief map shows fewer than 5 grey levels"
    assert not errors, errors


def _grid_run(run: Path) -> Path:
    """A live run directory of 100 x 100-cell states (planner_state.jsonl)."""
    run.mkdir()
    lines = [state_payload(k, steps=5, nx=100, ny=100, trajectory_len=50).decode() for k in range(6)]
    (run / "planner_state.jsonl").write_text("\n".join(lines) + "\n")
    return run


def _offline_run(run: Path) -> Path:
    """An offline run directory: steps.jsonl only (no map on the wire)."""
    run.mkdir()
    (run / "summary.json").write_text('{"mission": "x", "seed": 0, "steps": 5, "start_m": [1.0, 4.5]}')
    lines = [f'{{"step": {k}, "position_m": [{2 + k}.0, 4.5], "action": "+x", "entropy_nats": {90 - k}}}'
             for k in range(5)]  # fmt: skip
    (run / "steps.jsonl").write_text("\n".join(lines) + "\n")
    return run


@pytest.mark.parametrize("make_run", [_grid_run, _offline_run], ids=["100x100-states", "steps-without-map"])
def test_replays_of_large_maps_and_of_offline_runs_draw_without_page_errors(
    tmp_path: Path, make_run: Any
) -> None:
    require_chromium()
    from selenium.webdriver.common.by import By

    run = make_run(tmp_path / "run")
    with MonitorThread(monitor_args(replay=run, speed=50.0)) as mon, browser(1300, 900) as driver:
        driver.get(mon.url)
        card = "#vehicle-uav1" if make_run is _grid_run else "#vehicle-offline"
        wait_until(
            lambda: (
                driver.execute_script(
                    f"const e = document.querySelector('{card} .step'); return e && e.textContent"
                )
                == "5"
            ),
            10.0,
            "the replay's last step",
        )
        assert driver.find_element(By.CSS_SELECTOR, f"{card} .phase").text in ("flying", "done")
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
