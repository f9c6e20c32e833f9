"""Scan trust on real Zenoh sessions (finding 1 of the trust-boundary review): a third session forges
scans (publications with seq 10^12 and 2^63-1, trigger replies, replays of genuine messages, queries of
the plugin's trigger) beside the genuine radar plugin. With a scan key only the genuine replies are
taken; without one no forged sequence number locks genuine scans out and the warning is logged once.
Also: the rate-limited rejection log (finding 8) and the pose cross-check with the telemetry."""

from __future__ import annotations

import asyncio
import logging
import re
import threading
from typing import Any

import numpy as np
import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink2

from planner.math.radar import RadarConfig
from planner.protocol import scan_auth as sa
from planner.protocol import scan_rejections as rj
from planner.protocol.frames import MissionFrame, NedPose
from planner.protocol.scan import DetectorStatistic, encode_scan
from planner.protocol.zenoh_config import scan_key, trigger_key
from planner.service.radar_link import REPLY_ERROR, RadarLink, RadarUnavailable
from planner.service.scan_pose_check import TelemetryPoses
from planner.service.scan_rejection_log import RejectionLog
from sim.radar_outbox import ZenohOutbox
from sim.radar_plugin import RadarPlugin
from sim.settle import VehiclePose
from sim.world import load_world
from tests.planner.protocol.test_scan_format import make_msg
from tests.zenoh_helpers import WORLD, async_wait_until, zenoh_client, zenoh_router

pytestmark = pytest.mark.timeout(120)

R = RadarConfig(array="10x10")
KEY = bytes(range(32))
FRAME = MissionFrame(altitude_m=1.5)
POSE = VehiclePose(5.0, FRAME.grid_to_ned(1.0, 4.5))


def forged(seq: int, step: int = -1, **kw: Any) -> bytes:
    """A well-formed, plausible version-1 scan: noise-level energies, every move 'free'."""
    return encode_scan(
        make_msg(
            seq=seq,
            step=step,
            energy_j=np.full((20, 30), R.noise_energy_j),
            detector=DetectorStatistic(200.0, 200),
            proximity_free=(True, True, True, True),
            **kw,
        )
    )


def plugin_on(session: zenoh.Session, key: bytes | None) -> RadarPlugin:
    return RadarPlugin(
        ZenohOutbox(session, "uav1"),
        world=load_world(WORLD),
        radar=R,
        seed=1,
        frame=FRAME,
        start_xy=(1.0, 4.5),
        pose_source=lambda: POSE,
        scan_key=key,
    )


class Forger:
    """The third session: answers every trigger query with ``replies(query)`` and records what it hears."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.heard: list[bytes] = []
        self.queries = 0
        self.lock = threading.Lock()
        self.replies: list[bytes] = []
        session.declare_subscriber(scan_key("uav1"), self._on_scan)
        session.declare_queryable(trigger_key("uav1"), self._on_query)
        self.pub = session.declare_publisher(scan_key("uav1"))

    def _on_scan(self, s: zenoh.Sample) -> None:
        with self.lock:
            self.heard.append(s.payload.to_bytes())

    def _on_query(self, q: zenoh.Query) -> None:
        with self.lock:
            self.queries += 1
            step = q.parameters.get("step")
            k = int(step) if step is not None else -1
            answers = [*self.replies, forged(10**12, k), forged(2**63 - 1, k)]
            answers += [
                sa.seal_scan(bytes(32), bytes.fromhex(q.parameters.get("nonce") or "00" * 16), forged(5, k))
            ]
            answers += self.heard[-2:]  # genuine (sealed) publications replayed as replies
        for a in answers:
            q.reply(q.key_expr, a)
        q.drop()


def test_with_a_key_only_genuine_replies_are_taken_and_forged_queries_are_refused() -> None:
    with (
        zenoh_router() as ep,
        zenoh_client(ep) as s_plugin,
        zenoh_client(ep) as s_link,
        zenoh_client(ep) as s_evil,
    ):
        forger = Forger(s_evil)

        async def main() -> None:
            async with (
                plugin_on(s_plugin, KEY) as plugin,
                RadarLink(s_link, vehicle_id="uav1", radar=R, scan_key=KEY) as link,
            ):
                await async_wait_until(lambda: link.alive, 20, "the plugin's token")
                await async_wait_until(
                    lambda: bool(getattr(forger.pub.matching_status, "matching", False)), 20, "match"
                )
                for seq in (10**12, 2**63 - 1):  # finding 1: one forged publication made every reply stale
                    forger.pub.put(forged(seq))
                await plugin.publish_scan(step=-1)  # a genuine publication the forger records and replays
                await async_wait_until(lambda: len(forger.heard) >= 3, 20, "the publications")
                genuine = [await link.request_scan(k, timeout_s=20) for k in range(4)]
                genuine.append(await link.request_scan(None, timeout_s=20))
                for msg in genuine:  # the plugin's own scans: its sequence, its measured energies
                    assert msg.seq < 100 and not np.all(msg.energy_j == R.noise_energy_j), msg
                assert [m.step for m in genuine] == [0, 1, 2, 3, -1] and genuine[-1].on_demand
                # the link returns on the plugin's reply; the forger's queryable may see the last query
                # a moment later (its own Zenoh thread), so wait for it to count all five
                await async_wait_until(lambda: forger.queries >= 5, 20, "the forger's five queries")
                assert link.accepted == 5 + 1  # and the genuine publication
                assert link.rejected[rj.UNAUTHENTICATED] >= 2  # the forged publications at least
                assert rj.STALE_SEQ not in link.rejected and rj.SEQ_WINDOW not in link.rejected
                # the forger asks the plugin itself: refused, nothing drawn, the step counter untouched
                step_before, seq_before = plugin.step, plugin.next_seq
                errors: list[str] = []
                done = asyncio.Event()
                loop = asyncio.get_running_loop()

                def on_reply(r: zenoh.Reply) -> None:
                    if r.err is not None:
                        errors.append(r.err.payload.to_bytes().decode())

                s_evil.get(
                    f"{trigger_key('uav1')}?step=9",
                    zenoh.handlers.Callback(on_reply, lambda: loop.call_soon_threadsafe(done.set)),
                    timeout=5.0,
                )
                await asyncio.wait_for(done.wait(), 20)
                assert errors and errors[0].startswith("unauthenticated:"), errors
                assert plugin.step == step_before and plugin.next_seq == seq_before and plugin.n_refused >= 1
                # the genuine plugin gone, only the forger answers: every one of its replies is refused
                await plugin.close()
                before = dict(link.rejected)
                with pytest.raises(RadarUnavailable, match="unauthenticated"):
                    await link.request_scan(5, timeout_s=1.0)
                assert link.rejected[rj.UNAUTHENTICATED] >= before[rj.UNAUTHENTICATED] + 3
                assert link.rejected[rj.UNBOUND] >= 1  # the replayed genuine publication
                assert link.accepted == 6

        asyncio.run(main())


def test_without_a_key_forged_sequence_numbers_lock_nothing_out_and_the_warning_is_logged_once(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.WARNING, logger="radarnav.radar_link")
    with (
        zenoh_router() as ep,
        zenoh_client(ep) as s_plugin,
        zenoh_client(ep) as s_link,
        zenoh_client(ep) as s_evil,
    ):
        pub = s_evil.declare_publisher(scan_key("uav1"))

        async def main() -> None:
            async with plugin_on(s_plugin, None), RadarLink(s_link, vehicle_id="uav1", radar=R) as link:
                await async_wait_until(lambda: link.alive, 20, "the plugin's token")
                await async_wait_until(
                    lambda: bool(getattr(pub.matching_status, "matching", False)), 20, "match"
                )
                for seq in (10**12, 2**63 - 1):
                    pub.put(forged(seq))
                await async_wait_until(lambda: link.last_pub_seq == 10**12, 20, "the forged publication")
                first = await link.request_scan(0, timeout_s=20)
                assert first.seq < 100 and link.last_seq == first.seq  # not locked out by the publication
                # a forged reply far ahead of the window after a genuine one: refused, moves nothing
                evil_q = s_evil.declare_queryable(
                    trigger_key("uav1"),
                    lambda q: (
                        q.reply(q.key_expr, forged(2**63 - 1, int(q.parameters.get("step") or -1))),
                        q.drop(),
                    ),
                )
                for k in (1, 2, 3):
                    msg = await link.request_scan(k, timeout_s=20)
                    assert msg.seq < 100 and msg.step == k
                await asyncio.sleep(0.3)
                assert link.rejected[rj.SEQ_WINDOW] >= 1, dict(link.rejected)
                evil_q.undeclare()

        asyncio.run(main())
    warnings = [
        r for r in caplog.records if r.name == "radarnav.radar_link" and "UNAUTHENTICATED" in r.getMessage()
    ]
    assert len(warnings) == 1, [r.getMessage() for r in warnings]


def test_rejections_are_logged_once_per_reason_then_summarised() -> None:
    """Finding 8: 611 rejections in 10 s gave 611 WARNING lines; now one per reason plus a summary."""
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    logger = logging.getLogger("test.rejections")
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    logger.addHandler(Keep())
    now = [0.0]
    rl = RejectionLog(logger, "radar uav1", interval_s=10.0, clock=lambda: now[0])
    reasons = [rj.UNAUTHENTICATED, rj.UNDECODABLE, rj.SEQ_WINDOW]
    for i in range(611):
        now[0] = i * 10.0 / 611
        rl.rejected(reasons[i % 3], f"scan {i}")
    now[0] = 10.5
    rl.rejected(REPLY_ERROR, "an error reply")
    rl.rejected(REPLY_ERROR, "another")
    rl.flush()
    warn = [r.getMessage() for r in records if r.levelno == logging.WARNING]
    assert len(warn) == 3 + 1 + 1, warn  # first of each reason, the error reply's first, one summary
    assert "608 more scan(s) rejected" in warn[-1] or "609 more" in warn[-1], warn[-1]
    assert sum(1 for r in records if r.levelno == logging.DEBUG) == 611 + 2 - 4


def _local(t_ms: int, n: float, e: float, d: float, vn: float = 0.0) -> Any:
    return mavlink2.MAVLink_local_position_ned_message(t_ms, n, e, d, vn, 0.0, 0.0)


def test_pose_is_checked_against_the_telemetry_at_the_scans_time() -> None:
    poses = TelemetryPoses()
    for i in range(100):  # 10 s at 10 Hz, moving north at 0.5 m/s
        poses(_local(i * 100, 0.05 * i, 2.0, -1.5))

    def scan(t: float, n: float, e: float = 2.0) -> Any:
        return make_msg(time_s=t, pose=NedPose(n, e, -1.5, 0.0))

    poses.check(scan(5.05, 2.525))  # interpolated between 5.0 s (2.50) and 5.1 s (2.55)
    poses.check(scan(5.0, 2.5 + 0.24))
    for bad, what in (
        (scan(5.0, 2.5 + 0.3), "0.30 m"),
        (scan(5.0, 2.5, 4.0), "2.00 m"),
        (scan(11.0, 5.0), "no LOCAL"),
    ):
        with pytest.raises(rj.ScanRejected) as ei:
            poses.check(bad)
        assert ei.value.reason == rj.POSE_MISMATCH and what in ei.value.detail, ei.value.detail
    poses(_local(200, 0.0, 0.0, 0.0))  # a reboot: the clock went back, the old history is dropped
    with pytest.raises(rj.ScanRejected):
        poses.check(scan(5.0, 2.5))
    poses.check(make_msg(time_s=0.2, pose=NedPose(0.0, 0.1, 0.0, 0.0)))


@pytest.mark.parametrize(
    ("plugin_key", "link_key", "told"),
    [
        (KEY, None, "trigger query without auth"),  # the radar has a key, the daemon none
        (None, KEY, "not an authenticated (version 2) scan"),  # the daemon has a key, the radar none
        (KEY, bytes(32), "trigger auth does not verify"),  # two different keys
    ],
    ids=["radar-only", "daemon-only", "different-keys"],
)
def test_a_key_on_one_end_only_fails_loudly_naming_why(
    plugin_key: bytes | None, link_key: bytes | None, told: str
) -> None:
    """A misconfiguration is no silent fallback to unauthenticated scans: no scan is taken, and the
    daemon's error says why (the scan timeout then holds the vehicle)."""
    with zenoh_router() as ep, zenoh_client(ep) as s_plugin, zenoh_client(ep) as s_link:

        async def main() -> None:
            async with (
                plugin_on(s_plugin, plugin_key),
                RadarLink(s_link, vehicle_id="uav1", radar=R, scan_key=link_key) as link,
            ):
                await async_wait_until(lambda: link.alive, 20, "the plugin's token")
                with pytest.raises(RadarUnavailable, match=re.escape(told)):
                    await link.request_scan(0, timeout_s=1.5)
                assert link.accepted == 0

        asyncio.run(main())


def test_the_time_tolerance_follows_a_slow_telemetry_stream() -> None:
    """A vehicle reporting every 2 s of its clock (a slow link, or the bundled vehicle at a high
    speedup): a scan between two samples is still checked, by interpolation, not refused for time."""
    poses = TelemetryPoses()
    for i in range(10):
        poses(_local(i * 2000, 3.0, 2.0, -1.5))  # hovering
    assert poses.effective_time_tol_s() == pytest.approx(4.0)
    poses.check(make_msg(time_s=9.0, pose=NedPose(3.0, 2.0, -1.5, 0.0)))
    with pytest.raises(rj.ScanRejected, match="0.50 m"):
        poses.check(make_msg(time_s=9.0, pose=NedPose(3.5, 2.0, -1.5, 0.0)))
    with pytest.raises(rj.ScanRejected, match="no LOCAL_POSITION_NED within 4 s"):
        poses.check(make_msg(time_s=30.0, pose=NedPose(3.0, 2.0, -1.5, 0.0)))


def test_a_reply_that_overtakes_its_telemetry_waits_for_it() -> None:
    """The reply of a scan at vehicle time 5.0 s arrives before the LOCAL_POSITION_NED of that moment
    (Zenoh can be faster than the MAVLink stream): the pose check waits for it instead of refusing."""
    poses = TelemetryPoses()
    n, e, d = POSE.pose.north_m, POSE.pose.east_m, POSE.pose.down_m
    for i in range(41):  # up to 4.0 s: a second before the scan
        poses(_local(i * 100, n, e, d))
    with zenoh_router() as ep, zenoh_client(ep) as s_plugin, zenoh_client(ep) as s_link:

        async def main() -> None:
            async with (
                plugin_on(s_plugin, KEY),
                RadarLink(s_link, vehicle_id="uav1", radar=R, scan_key=KEY, pose_check=poses.check) as link,
            ):
                link.telemetry = poses
                await async_wait_until(lambda: link.alive, 20, "the plugin's token")

                async def late_telemetry() -> None:
                    await asyncio.sleep(0.3)
                    for i in range(41, 53):
                        poses(_local(i * 100, n, e, d))

                feeder = asyncio.create_task(late_telemetry())
                msg = await link.request_scan(2, timeout_s=20)
                await feeder
                assert msg.step == 2 and msg.time_s == 5.0 and rj.POSE_MISMATCH not in link.rejected

        asyncio.run(main())
    no_wait = TelemetryPoses()  # the same reply checked at once: refused
    for i in range(41):
        no_wait(_local(i * 100, n, e, d))
    with pytest.raises(rj.ScanRejected, match="no LOCAL_POSITION_NED"):
        no_wait.check(make_msg(time_s=5.0, pose=POSE.pose))


def test_sparse_telemetry_of_a_moving_vehicle_leaves_a_stated_slack() -> None:
    """Samples 1 s apart of a vehicle reporting 0.4 m/s (a hover wander seen at a high speedup): a
    scan 0.5 s from its nearest sample may be 0.4 m * 0.5 = 0.2 m further off, not more."""
    poses = TelemetryPoses()
    for i in range(10):
        poses(_local(i * 1000, 3.0, 2.0, -1.5, vn=0.4))
    poses.check(make_msg(time_s=4.5, pose=NedPose(3.0 + 0.44, 2.0, -1.5, 0.0)))  # 0.25 + 0.2 m
    with pytest.raises(rj.ScanRejected, match=r"0\.50 m from .* \+ 0\.20 m sampling slack"):
        poses.check(make_msg(time_s=4.5, pose=NedPose(3.5, 2.0, -1.5, 0.0)))
    poses.check(make_msg(time_s=4.0, pose=NedPose(3.24, 2.0, -1.5, 0.0)))  # on a sample: no slack
    with pytest.raises(rj.ScanRejected):
        poses.check(make_msg(time_s=4.0, pose=NedPose(3.27, 2.0, -1.5, 0.0)))
