"""The daemon's planner state on Zenoh (docs/planner-state-format.md): what a subscriber sees during a
real in-process flight (tests/planner/service/test_daemon_in_process.py: real MAVLink over loopback
UDP, real Zenoh router and sessions), the run directory's ``planner_state.jsonl``, and that the
publishing never delays the setpoint stream.

Fakes, named so, stand for faults a real router cannot produce on demand: ``slow_router_put`` (a put
that blocks for 300 ms) and ``stuck_router_put`` (one that never returns).
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
import zenoh

import tests.planner.service.test_daemon_in_process as in_process
from planner.agent import Agent, Decision, StepRecord
from planner.mission import load_mission
from planner.protocol.frames import MissionFrame
from planner.protocol.planner_state import TRAJECTORY_MAX, decode_state
from planner.protocol.zenoh_config import planner_state_key
from planner.run_files import PLANNER_STATE_FILE
from planner.service.mavlink_link import MavlinkLink
from planner.service.radar_link import RadarLink
from planner.service.setpoints import SetpointStreamer
from planner.service.state_publisher import StatePublisher
from tests.live_helpers import DEFAULT, exact_copy, steps
from tests.planner.service.test_daemon_guard import FAST_SPEEDUP
from tests.planner.service.test_daemon_in_process import fly
from tests.ports import free_udp_port
from tests.zenoh_helpers import zenoh_client, zenoh_router

pytestmark = pytest.mark.timeout(180)

PUT_BLOCK_S = 0.3
N_STEPS = 6


def _short_mission(tmp_path: Path, n_steps: int) -> Path:
    path = exact_copy(DEFAULT, tmp_path)
    data = yaml.safe_load(path.read_text())
    data["steps"] = n_steps
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_subscriber_sees_every_step_the_map_and_the_end(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The default mission cut to 6 steps, at 20x vehicle speed: one message per completed step,
    steps consecutive, each step's entropy and move as in steps.jsonl; the map of the last one is
    the agent's belief within the quantisation; phases from connecting to done; the run directory
    records the same messages."""
    received: list[bytes] = []
    lock = threading.Lock()

    async def subscribe(endpoint: str, _vehicle: Any) -> None:
        with zenoh_client(endpoint) as session:

            def on_state(s: zenoh.Sample) -> None:
                with lock:
                    received.append(s.payload.to_bytes())

            sub = session.declare_subscriber(planner_state_key("uav1"), on_state)
            try:
                await asyncio.Event().wait()  # until the flight ends (cancelled)
            finally:
                await asyncio.sleep(0.5)  # the final state is put as the daemon returns
                sub.undeclare()

    monkeypatch.setattr(in_process, "SPEEDUP", FAST_SPEEDUP)
    f = asyncio.run(fly(_short_mission(tmp_path, N_STEPS), 0, tmp_path / "run", while_flying=subscribe))
    assert f.result.status == "completed", f.result
    states = [decode_state(b) for b in received]
    assert states, "no planner state received"
    phases = [s.phase for s in states]
    assert phases[-1] == "done" and "connecting" not in phases[-3:]
    assert {"taking off", "entering OFFBOARD", "flying"} <= set(phases), phases
    seqs = [s.fields["seq"] for s in states]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)  # in order, none twice

    # one message per completed step (phase flying, a move), consecutive
    per_step = [s for s in states if s.fields["move"] is not None and s.phase == "flying"]
    assert [s.step for s in per_step] == list(range(1, N_STEPS + 1)), [s.step for s in per_step]
    live = steps(f.out)
    for s, line in zip(per_step, live, strict=True):
        assert s.fields["move"] == line["action"] and s.fields["explored"] == line["explored"]
        assert s.fields["entropy_nats"] == pytest.approx(line["entropy_nats"], rel=1e-12)
        assert s.fields["pose_m"] == line["position_m"]
        assert s.fields["planned_pd"] == pytest.approx(line["planned_pd"], rel=1e-12)
        assert s.fields["detector"]["statistic"] == pytest.approx(line["detector_statistic"], rel=1e-12)
        assert s.fields["detector"]["detected"] == line["detected"]
        assert s.fields["trajectory_m"][-1] == line["position_m"]
        target = s.fields["target"]  # the planner's target belief, as its step log has it
        for key, logged in (("p_present", "p_present"), ("map_m", "target_map_m"), ("std_m", "target_std_m"),
                            ("p_error", "p_error")):  # fmt: skip
            want = line.get(logged)
            assert target[key] == (None if want is None else pytest.approx(want, rel=1e-12)), key
        q = s.fields["q_moves"]
        assert set(q) >= {"+x", "-x", "+y", "-y"}
        if line["q"] is not None and q[line["action"]] is not None:  # the chosen move has the best Q
            assert q[line["action"]] == pytest.approx(max(v for v in q.values() if v is not None))
        link = s.fields["link"]
        assert link["mode"] == "OFFBOARD" and link["armed"] is True
        assert 0 <= link["heartbeat_age_s"] < 2.0
        assert link["setpoint_rate_hz"] == pytest.approx(f.mission.flight.setpoint_rate_hz, rel=0.2)
        assert link["scans_accepted"] >= s.step and link["scans_rejected"] == 0
        vx, vy = s.fields["vehicle_m"]
        assert math.dist((vx, vy), s.fields["pose_m"]) < 0.8  # the reported position, near the lattice point

    # the last map is the agent's belief (checkpoint) within the quantisation
    agent = Agent.restore(f.mission, 0, json.loads((f.out / "checkpoint.json").read_text())["agent"])
    last = states[-1]
    assert last.step == N_STEPS and last.fields["grid"]["nx"] == f.mission.grid.nx
    err = np.abs(last.logodds - agent.belief.logodds).max()
    assert err <= agent.belief.clamp / 254 + 1e-12, err
    assert np.abs(last.logodds).max() > 1.0  # the map is not blank

    # the run directory has every message encoded; the subscriber all since it joined (the first
    # phase messages may come before its session is up: Zenoh keeps no history)
    lines = (f.out / PLANNER_STATE_FILE).read_bytes().splitlines()
    assert len(lines) >= len(received) and lines[len(lines) - len(received) :] == received
    recorded = [decode_state(line) for line in lines]
    assert recorded[0].phase == "connecting" and recorded[0].fields["seq"] == 0
    dropped = recorded[-1].fields["link"]["states_dropped"]
    assert len(lines) + dropped == recorded[-1].fields["seq"] + 1  # each message recorded or dropped


def test_a_blocked_put_never_delays_the_setpoint_stream(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every put blocks 300 ms (``slow_router_put``): the stream holds >= 90 % of its rate during each
    blocked put and over the flight, the mission completes, and the last state still goes out."""
    blocks: list[tuple[float, float]] = []
    real_put = RadarLink.publish_state

    def slow_router_put(self: RadarLink, state: Any) -> None:
        t0 = time.monotonic()
        time.sleep(PUT_BLOCK_S)
        real_put(self, state)
        blocks.append((t0, time.monotonic()))

    monkeypatch.setattr(RadarLink, "publish_state", slow_router_put)
    monkeypatch.setattr(in_process, "SPEEDUP", FAST_SPEEDUP)  # the puts block in wall time all the same
    f = asyncio.run(fly(_short_mission(tmp_path, 6), 0, tmp_path / "run"))  # >= 4 puts inside the stream
    assert f.result.status == "completed" and f.result.steps_done == 6, f.result
    assert len(blocks) >= 5, blocks  # the per-step ones at least
    rate_hz = f.mission.flight.setpoint_rate_hz
    sends = np.asarray(f.streamer.send_times)
    checked = 0
    for t0, t1 in blocks:
        inside = sends[(sends >= t0) & (sends <= t1)]
        if t0 < sends[0] or t1 > sends[-1]:
            continue  # before the stream started or after it stopped
        checked += 1
        expected = (t1 - t0) * rate_hz
        assert len(inside) >= math.floor(0.9 * expected), (len(inside), expected)
    assert checked >= 4, checked
    assert len(sends) - 1 >= 0.9 * rate_hz * (sends[-1] - sends[0]), (len(sends), sends[-1] - sends[0])
    recorded = [decode_state(line) for line in (f.out / PLANNER_STATE_FILE).read_bytes().splitlines()]
    assert recorded[-1].phase == "done" and recorded[-1].step == 6
    dropped = recorded[-1].fields["link"]["states_dropped"]
    assert len(recorded) + dropped == recorded[-1].fields["seq"] + 1, (len(recorded), dropped)


# --- the publisher on its own: a put that never returns ------------------------------------------


def test_a_stuck_put_drops_older_states_and_never_blocks_publish(tmp_path: Path) -> None:
    mission = load_mission(DEFAULT)
    release = threading.Event()
    started = threading.Event()
    puts: list[bytes] = []

    def stuck_router_put(data: bytes) -> None:
        started.set()
        release.wait(10.0)
        puts.append(data)

    (tmp_path / PLANNER_STATE_FILE).write_bytes(b"a previous run's states\n")  # a fresh run drops them

    async def run() -> StatePublisher:
        with zenoh_router() as ep, zenoh_client(ep) as session:
            link = MavlinkLink(f"udpin:127.0.0.1:{free_udp_port()}", target_system=1)  # not opened
            radar = RadarLink(session, vehicle_id="uav1", radar=mission.radar)
            pub = StatePublisher(
                mission, 0, Agent(mission, 0), link=link, radar=radar,
                streamer=SetpointStreamer(link, mission.flight.origin_ned_m),
                frame=MissionFrame(0.0, 0.0, 1.5), run_dir=tmp_path, put=stuck_router_put,
            )  # fmt: skip
            pub.publish("connecting")
            assert started.wait(5.0)  # the worker is now stuck in its put
            t0 = time.perf_counter()
            for _ in range(50):
                pub.publish("flying")
            assert time.perf_counter() - t0 < 0.5  # 50 publishes while the put hangs: no wait
            pub.final("completed", None)
            t1 = time.monotonic()
            await pub.close(wait_s=0.3)  # gives up on the stuck put after 0.3 s
            assert time.monotonic() - t1 < 2.0
            release.set()
            await asyncio.sleep(0.5)  # the put returns; the worker puts the last state, then stops
            return pub

    pub = asyncio.run(run())
    assert pub.seq == 52 and pub.dropped == 50  # 49 flying replaced, and the last one by the final
    assert [decode_state(p).phase for p in puts] == ["connecting", "done"]
    assert decode_state(puts[-1]).fields["link"]["states_dropped"] == 50  # its own replacement counted
    first = decode_state(puts[0])
    assert first.fields["link"]["mode"] is None and first.fields["link"]["heartbeat_age_s"] is None
    assert first.fields["vehicle_m"] is None and first.fields["move"] is None and first.step == 0
    assert len(first.fields["trajectory_m"]) == 1 <= TRAJECTORY_MAX
    assert (tmp_path / PLANNER_STATE_FILE).read_bytes().splitlines() == puts


def test_a_resumed_run_appends_an_abort_names_its_reason_and_a_failing_put_is_counted(tmp_path: Path) -> None:
    """``fresh=False`` (a resumed run) appends to the states on disk; the final state of an abort has
    phase ``aborted`` and the reason; a put that raises (``broken_router_put``, a fake) is counted,
    the state still recorded, and the publisher carries on."""
    mission = load_mission(DEFAULT)
    before = b'{"earlier": "states"}\n'
    (tmp_path / PLANNER_STATE_FILE).write_bytes(before)
    calls: list[bytes] = []

    def broken_router_put(data: bytes) -> None:
        calls.append(data)
        if len(calls) == 1:
            raise RuntimeError("router gone")

    async def run() -> StatePublisher:
        with zenoh_router() as ep, zenoh_client(ep) as session:
            link = MavlinkLink(f"udpin:127.0.0.1:{free_udp_port()}", target_system=1)  # not opened
            pub = StatePublisher(
                mission, 0, Agent(mission, 0), link=link,
                radar=RadarLink(session, vehicle_id="uav1", radar=mission.radar),
                streamer=SetpointStreamer(link, mission.flight.origin_ned_m),
                frame=MissionFrame(0.0, 0.0, 1.5), run_dir=tmp_path, fresh=False, put=broken_router_put,
            )  # fmt: skip
            pub.publish("connecting")
            await asyncio.sleep(0.3)
            pub.final("aborted", "step timeout: vehicle did not arrive")
            await pub.close()
            return pub

    pub = asyncio.run(run())
    assert (pub.published, pub.failed, pub.dropped) == (1, 1, 0)
    text = (tmp_path / PLANNER_STATE_FILE).read_bytes()
    assert text.startswith(before)
    lines = text[len(before) :].splitlines()
    assert lines == calls  # the failed put's state recorded too
    last = decode_state(lines[-1])
    assert last.phase == "aborted" and last.fields["reason"] == "step timeout: vehicle did not arrive"


def test_a_step_with_a_target_belief_and_a_hover_decision_is_sent_as_recorded() -> None:
    """The step's record and decision as the message carries them: the target belief keys, the Q per
    move in action-set order (``hover`` too when the mission hovers), NaN as null."""
    mission = load_mission(DEFAULT)
    record = StepRecord(
        step=0, position_m=(2.0, 4.5), action="+x", action_index=0, explored=False, q=1.5,
        n_evaluated=40, decision_time_s=0.01, entropy_nats=290.0, n_observed=30, reward_map=0.1,
        planned_pd=0.25, detector_statistic=230.0, detected=False,
        p_present=0.8, target_map_m=[10.0, 0.0], target_std_m=1.25, p_error=math.nan,
    )  # fmt: skip
    decision = Decision(
        step=0, action=0, action_name="+x", position_m=(2.0, 4.5), q=1.5, n_evaluated=40,
        decision_time_s=0.01, explored=False, q_moves=(1.5, None, 0.5, -0.25, 1.0),
    )  # fmt: skip
    puts: list[bytes] = []

    async def run() -> None:
        with zenoh_router() as ep, zenoh_client(ep) as session:
            link = MavlinkLink(f"udpin:127.0.0.1:{free_udp_port()}", target_system=1)  # not opened
            pub = StatePublisher(
                mission, 0, Agent(mission, 0), link=link,
                radar=RadarLink(session, vehicle_id="uav1", radar=mission.radar),
                streamer=SetpointStreamer(link, mission.flight.origin_ned_m),
                frame=MissionFrame(0.0, 0.0, 1.5), run_dir=None, put=puts.append,
            )  # fmt: skip
            pub.publish("flying", decision, record)
            await pub.close()

    asyncio.run(run())
    (msg,) = (decode_state(p) for p in puts)
    assert msg.fields["target"] == {"p_present": 0.8, "map_m": [10.0, 0.0], "std_m": 1.25, "p_error": None}
    assert msg.fields["q_moves"] == {"+x": 1.5, "-x": None, "+y": 0.5, "-y": -0.25, "hover": 1.0}
    assert (msg.fields["move"], msg.fields["entropy_nats"], msg.fields["planned_pd"]) == ("+x", 290.0, 0.25)
    assert msg.fields["detector"]["statistic"] == 230.0 and msg.fields["detector"]["detected"] is False
