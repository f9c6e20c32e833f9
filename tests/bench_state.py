"""Planner state benchmarks (docs/planner-state-format.md): message size for the paper's grid (21 x 21)
and a 100 x 100 one, encode/decode time, and what publishing costs the event loop the setpoint
stream shares (docs/model.md E.7).

The loop cost is measured in this process on a real Zenoh session: a 20 Hz ticker (the setpoint
stream's timing, ``SetpointStreamer``) runs for a few seconds, once alone and once while the daemon's
``StatePublisher`` publishes a 100 x 100 state every 100 ms (ten times the per-step rate of a
flight); the ticker's lateness (median, p99) with and without, and the time one ``publish`` call
holds the loop.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from planner.agent import Agent
from planner.mission import Mission, mission_from_data
from planner.protocol.frames import MissionFrame
from planner.protocol.planner_state import TRAJECTORY_MAX, build_state, decode_state, encode_state
from planner.protocol.zenoh_config import open_session, zenoh_config
from planner.service.mavlink_link import MavlinkLink
from planner.service.radar_link import RadarLink
from planner.service.setpoints import SetpointStreamer
from planner.service.state_publisher import StatePublisher
from tests.ports import free_udp_port

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "tests" / "missions" / "default-exact.yaml"
TICK_S = 0.05
LOOP_RUN_S = 4.0


def _mission(cells: int) -> Mission:
    data = yaml.safe_load(DEFAULT.read_text())
    data["area"] = {"x_min_m": 0.0, "x_max_m": (cells - 1) * 0.5, "y_min_m": 0.0,
                    "y_max_m": (cells - 1) * 0.5, "cell_m": 0.5}  # fmt: skip
    data["world"] = str(ROOT / "missions" / "worlds" / "paper-room.yaml")
    data["target_m"] = [1.0, 1.0]
    return mission_from_data(data, f"bench {cells}x{cells}", ROOT)


def _publisher(mission: Mission, radar: RadarLink, puts: list[bytes] | None = None) -> StatePublisher:
    link = MavlinkLink(f"udpin:127.0.0.1:{free_udp_port()}", target_system=1)  # not opened
    agent = Agent(mission, 0)
    rng = np.random.default_rng(0)
    agent.belief.logodds = rng.uniform(-agent.belief.clamp, agent.belief.clamp, mission.grid.shape)
    for _ in range(TRAJECTORY_MAX):  # a long flight: the trajectory at its bound
        agent._history.append((1, 0))
    return StatePublisher(
        mission, 0, agent, link=link, radar=radar, streamer=SetpointStreamer(link, (0.0, 0.0)),
        frame=MissionFrame(0.0, 0.0, 1.5), run_dir=None, put=puts.append if puts is not None else None,
    )  # fmt: skip


def _ms(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs) * 1e3
    return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}


def _codec(mission: Mission, radar: RadarLink) -> dict[str, Any]:
    puts: list[bytes] = []
    pub = _publisher(mission, radar, puts)
    state = pub.fields("flying", None)
    s = build_state(state, pub.agent.belief.logodds, pub.agent.belief.clamp)
    enc, dec = [], []
    for _ in range(200):
        t0 = time.perf_counter()
        data = encode_state(s)
        t1 = time.perf_counter()
        decode_state(data)
        dec.append(time.perf_counter() - t1)
        enc.append(t1 - t0)
    short = build_state({**state, "trajectory_m": state["trajectory_m"][-13:]}, s.logodds, s.clamp)
    return {
        "cells": mission.grid.n_cells,
        "bytes_full_trajectory": len(data),
        "bytes_13_steps": len(encode_state(short)),
        "encode": _ms(enc),
        "decode": _ms(dec),
    }


async def _ticker(run_s: float, publish: StatePublisher | None, calls: list[float]) -> list[float]:
    """Lateness of a 20 Hz ticker (as the setpoint stream schedules itself); with ``publish``, a state
    is published every second tick (100 ms), each call's time on the loop in ``calls``."""
    late: list[float] = []
    next_t = time.monotonic()
    end = next_t + run_s
    tick = 0
    while next_t < end:
        next_t += TICK_S
        await asyncio.sleep(max(0.0, next_t - time.monotonic()))
        late.append(time.monotonic() - next_t)
        tick += 1
        if publish is not None and tick % 2 == 0:
            t0 = time.perf_counter()
            publish.publish("flying")
            calls.append(time.perf_counter() - t0)
    return late


def _loop_cost(mission: Mission, radar: RadarLink) -> dict[str, Any]:
    async def run() -> dict[str, Any]:
        await radar.start()
        try:
            pub = _publisher(mission, radar)
            calls: list[float] = []
            alone = await _ticker(LOOP_RUN_S, None, calls)
            publishing = await _ticker(LOOP_RUN_S, pub, calls)
            await pub.close()
        finally:
            await radar.close()
        return {
            "cells": mission.grid.n_cells,
            "publish_rate_hz": 1.0 / (2 * TICK_S),
            "tick_lateness_without": _ms(alone),
            "tick_lateness_with": _ms(publishing),
            "publish_call_on_loop": _ms(calls),
            "published": pub.published,
            "dropped": pub.dropped,
            "failed": pub.failed,
        }

    return asyncio.run(run())


def run() -> dict[str, object]:
    session = open_session(zenoh_config("peer"))
    try:
        paper, big = _mission(21), _mission(100)
        out: dict[str, object] = {}
        for name, m in (("paper_21x21", paper), ("grid_100x100", big)):
            radar = RadarLink(session, vehicle_id="uav1", radar=m.radar)
            out[name] = _codec(m, radar)
        out["loop_cost_100x100"] = _loop_cost(big, RadarLink(session, vehicle_id="uav1", radar=big.radar))
        return out
    finally:
        session.close()


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
