"""Planner radar link on real Zenoh sessions: trigger requests, bad (or stale, or other-step) replies
rejected and counted, published scans validated and counted, liveliness of the plugin, planner state
publication."""

from __future__ import annotations

import asyncio
import json
import math
import threading
from collections import Counter
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import zenoh

from planner.math.radar import RadarConfig
from planner.protocol import scan as sf
from planner.protocol import scan_rejections as rj
from planner.protocol.frames import MissionFrame
from planner.protocol.scan import encode_scan
from planner.protocol.zenoh_config import planner_state_key, scan_key
from planner.service.radar_link import REPLY_ERROR, WRONG_STEP, RadarLink, RadarUnavailable
from sim.radar_outbox import ZenohOutbox
from sim.radar_plugin import RadarPlugin
from sim.settle import VehiclePose
from sim.world import load_world
from tests.planner.protocol.test_scan_format import make_msg, pack, split
from tests.zenoh_helpers import WORLD, async_wait_until, zenoh_client, zenoh_router

pytestmark = pytest.mark.timeout(120)

R = RadarConfig(array="10x10")


def _bad_scans() -> list[tuple[str, bytes]]:
    h, p = split(encode_scan(make_msg(seq=100)))
    e = np.frombuffer(p, "<f8").copy()
    e[17] = math.nan
    wrong_shape = json.loads(json.dumps(h))
    wrong_shape["energy"]["shape"] = [30, 20]
    return [
        (rj.SHAPE, pack(wrong_shape, p)),
        (rj.NON_FINITE, pack(h, e.tobytes())),
        (rj.VEHICLE_ID, encode_scan(make_msg(seq=101, vehicle_id="uav2"))),
        (rj.STALE_SEQ, encode_scan(make_msg(seq=3))),  # after seq 10 was accepted
        (rj.STALE_SEQ, encode_scan(make_msg(seq=10))),  # duplicate
        (rj.UNDECODABLE, b"\x00garbage"),
        (rj.ARRAY_CONFIG, encode_scan(make_msg(seq=102, array=sf.ArrayConfig(16, 20, 30, 134, 3e-8, 1e-9)))),
        (rj.NEGATIVE_ENERGY, pack(h, np.full(600, -1e-14).tobytes())),
    ]


def _trigger(session: zenoh.Session, answers: list[list[bytes]]) -> zenoh.Queryable[None]:
    """A trigger queryable answering the n-th query with ``answers[n]`` (no reply once they run out)."""
    pending: Iterator[list[bytes]] = iter(answers)

    def on_query(q: zenoh.Query) -> None:
        for r in next(pending, []):
            q.reply(q.key_expr, r)
        q.drop()

    return session.declare_queryable("radarnav/uav1/radar/trigger", on_query)


def test_bad_scans_are_rejected_and_counted_good_ones_delivered() -> None:
    """Through the trigger (the daemon's path): every bad reply is counted by reason, never returned."""
    bad = _bad_scans()
    answers = [
        [encode_scan(make_msg(seq=10, step=4))],
        [*(data for _, data in bad), encode_scan(make_msg(seq=11, step=5))],
        [encode_scan(make_msg(seq=11, step=5)), encode_scan(make_msg(seq=12, step=5))],  # a duplicate first
        [encode_scan(make_msg(seq=13, step=6))],  # valid, but not the step asked for
    ]
    with zenoh_router() as ep, zenoh_client(ep) as s_q, zenoh_client(ep) as s_link:
        _trigger(s_q, answers)

        async def main() -> None:
            async with RadarLink(s_link, vehicle_id="uav1", radar=R) as link:
                first = await link.request_scan(4, timeout_s=20)
                assert first.seq == 10 and first.step == 4 and link.latest_scan is first
                good = await link.request_scan(5, timeout_s=20)
                assert good.seq == 11 and good.step == 5 and link.accepted == 2
                want = Counter(reason for reason, _ in bad)
                assert dict(link.rejected) == want
                assert link.latest_scan is good and link.last_seq == 11
                # the same step asked again: a fresh scan; the duplicate before it is stale
                again = await link.request_scan(5, timeout_s=20)
                assert again.seq == 12 and link.rejected[rj.STALE_SEQ] == want[rj.STALE_SEQ] + 1
                # a reply of another step is never returned; a step nobody answers times out
                with pytest.raises(RadarUnavailable, match="rejected so far.*alive: never seen"):
                    await link.request_scan(99, timeout_s=0.3)
                assert link.rejected[WRONG_STEP] == 1 and link.accepted == 3 and link.last_seq == 12

        asyncio.run(main())


def test_published_scans_are_validated_and_counted() -> None:
    """The plugin's publications on the scan key: checked and counted as replies are, never returned."""
    with zenoh_router() as ep, zenoh_client(ep) as s_pub, zenoh_client(ep) as s_link:

        async def main() -> None:
            async with RadarLink(s_link, vehicle_id="uav1", radar=R) as link:
                pub = s_pub.declare_publisher(scan_key("uav1"))
                await async_wait_until(
                    lambda: bool(getattr(pub.matching_status, "matching", False)), 30, "match"
                )
                pub.put(encode_scan(make_msg(seq=10, step=4)))
                await async_wait_until(lambda: link.accepted == 1, 20, "the first scan")
                first = link.latest_scan
                assert first is not None and first.seq == 10 and first.step == 4
                bad = _bad_scans()
                for _, data in bad:
                    pub.put(data)
                pub.put(encode_scan(make_msg(seq=11, step=5)))
                await async_wait_until(lambda: link.accepted == 2, 20, "the good scan")
                want = Counter(reason for reason, _ in bad)
                await async_wait_until(lambda: sum(link.rejected.values()) == len(bad), 20, "all rejections")
                assert dict(link.rejected) == want
                good = link.latest_scan
                assert good is not None and good.step == 5 and link.last_pub_seq == 11
                assert link.last_seq is None  # publications never move the replies' window
                # a publication is no answer: a request still asks the plugin, and times out
                with pytest.raises(RadarUnavailable, match="rejected so far"):
                    await link.request_scan(5, timeout_s=0.3)

        asyncio.run(main())


def test_request_scan_liveliness_and_state() -> None:
    world = load_world(WORLD)
    frame = MissionFrame(altitude_m=1.5)
    with (
        zenoh_router() as ep,
        zenoh_client(ep) as s_plugin,
        zenoh_client(ep) as s_link,
        zenoh_client(ep) as s_mon,
    ):
        states: list[bytes] = []
        lock = threading.Lock()

        def on_state(s: zenoh.Sample) -> None:
            with lock:
                states.append(s.payload.to_bytes())

        s_mon.declare_subscriber(planner_state_key("uav1"), on_state)

        async def main() -> None:
            changes: list[bool] = []
            async with RadarLink(s_link, vehicle_id="uav1", radar=R, on_alive_change=changes.append) as link:
                await asyncio.sleep(0.2)
                assert not link.alive and changes == []
                with pytest.raises(RadarUnavailable, match=r"trigger\?step=2"):
                    await link.request_scan(2, timeout_s=0.5)  # nobody answers
                pose = VehiclePose(5.0, frame.grid_to_ned(1.0, 4.5))
                plugin = RadarPlugin(
                    ZenohOutbox(s_plugin, "uav1"),
                    world=world,
                    radar=R,
                    seed=1,
                    frame=frame,
                    start_xy=(1.0, 4.5),
                    pose_source=lambda: pose,
                )
                await plugin.start()
                await async_wait_until(lambda: link.alive, 20, "the plugin's token")
                assert changes == [True]
                msg = await link.request_scan(2, timeout_s=20)
                assert msg.step == 2 and not msg.on_demand and link.latest_scan is msg
                od = await link.request_scan(None, timeout_s=20)
                assert od.on_demand and od.seq > msg.seq
                # a settle publication arrives through the subscriber and is validated; the trigger
                # for that step then answers with a fresh scan of it
                settled = await plugin.on_settled(VehiclePose(6.0, frame.grid_to_ned(2.0, 4.5)))
                assert settled is not None and settled.step == 3 and settled.seq == od.seq + 1
                await async_wait_until(lambda: link.last_pub_seq == od.seq + 1, 20, "the settle publication")
                assert link.latest_scan is not None and link.latest_scan.step == 3
                assert (await link.request_scan(3, timeout_s=20)).seq == od.seq + 2
                # error replies are counted
                plugin.pose_source = lambda: None
                plugin._latest = None
                with pytest.raises(RadarUnavailable, match="no_pose.*uav1/alive: alive"):
                    await link.request_scan(4, timeout_s=0.6)
                assert link.rejected[REPLY_ERROR] >= 1
                # the plugin goes away: the token is deleted, ``alive`` and the callback follow
                await plugin.close()
                await async_wait_until(lambda: not link.alive, 20, "the token's deletion")
                assert changes == [True, False]
                with pytest.raises(RadarUnavailable, match="uav1/alive: lost"):
                    await link.request_scan(4, timeout_s=0.3)
                # a restarted plugin counts from seq 0 again: accepted, because the token came back
                plugin2 = RadarPlugin(
                    ZenohOutbox(s_plugin, "uav1"),
                    world=world,
                    radar=R,
                    seed=1,
                    frame=frame,
                    pose_source=lambda: pose,
                )
                async with plugin2:
                    await async_wait_until(lambda: link.alive, 20, "the new token")
                    assert changes == [True, False, True]
                    again = await link.request_scan(0, timeout_s=20)
                    assert again.seq == 0
                link.publish_state({"step": 3, "position": (1.0, 4.5), "entropy": math.nan, "n": np.int64(7)})
                await async_wait_until(lambda: len(states) == 1, 20, "the planner state")
                state: dict[str, Any] = json.loads(states[0])
                assert state == {"step": 3, "position": [1.0, 4.5], "entropy": None, "n": 7}

        asyncio.run(main())


def test_request_scan_skips_a_rejected_reply() -> None:
    """A queryable answering with a malformed scan, then a good one: the bad one is counted, not returned."""
    with zenoh_router() as ep, zenoh_client(ep) as s_q, zenoh_client(ep) as s_link:
        h, p = split(encode_scan(make_msg(seq=1)))
        h["energy"]["dtype"] = "<f4"
        replies = [pack(h, p), encode_scan(make_msg(seq=2, step=6))]

        def on_query(q: zenoh.Query) -> None:
            for r in replies:
                q.reply(q.key_expr, r)
            q.drop()

        s_q.declare_queryable("radarnav/uav1/radar/trigger", on_query)

        async def main() -> None:
            async with RadarLink(s_link, vehicle_id="uav1", radar=R) as link:
                msg = await link.request_scan(6, timeout_s=20)
                assert msg.seq == 2 and link.rejected[rj.DTYPE] == 1

        asyncio.run(main())
