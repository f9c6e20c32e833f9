"""The daemon's setpoint path, each rule against an expectation that does not come from the agent:

- the stream holds >= 90 % of its rate while planning blocks for 300 ms (planning runs in the
  executor, never on the event loop the stream shares);
- a decision the setpoint guard refuses never reaches the vehicle or the tlog: the daemon aborts
  in a safe state (the guard, not the daemon, makes every ``SafeSetpoint``);
- the streamer accepts nothing but a ``SafeSetpoint``, refuses a rate below 10 Hz, sends the NED
  point of the guarded setpoint (docs/interfaces.md §1) and does not burst after a stall.

The two daemon tests fly the in-process daemon against the bundled vehicle (real UDP and Zenoh,
tests/planner/service/test_daemon_in_process.py) at 20x vehicle speed, as the short flights of
tests/planner/service/test_daemon_guard.py. Their fakes stand for faults the real parts cannot
produce on demand and are named so: ``slow_planning`` (a planner that takes 300 ms) and
``defective_agent`` (an agent whose decision breaks the move rule, which the real agent never does).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import tests.planner.service.test_daemon_in_process as in_process
from planner.agent import Agent, Decision
from planner.safety import SafeSetpoint
from planner.service.setpoints import SetpointStreamer
from tests.live_helpers import DEFAULT, exact_copy
from tests.planner.service.test_daemon_guard import FAST_SPEEDUP
from tests.planner.service.test_daemon_in_process import fly, tlog

pytestmark = pytest.mark.timeout(180)

PLANNING_S = 0.3


def _short_mission(tmp_path: Path, steps: int) -> Path:
    path = exact_copy(DEFAULT, tmp_path)
    data = yaml.safe_load(path.read_text())
    data["steps"] = steps
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_stream_holds_its_rate_while_planning_blocks_for_300_ms(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocks: list[tuple[float, float]] = []
    real_decide = Agent.decide

    def slow_planning(self: Agent, proximity: np.ndarray) -> Decision:
        t0 = time.monotonic()
        time.sleep(PLANNING_S)  # blocking, as a long look-ahead is: only an executor keeps the loop free
        d = real_decide(self, proximity)
        blocks.append((t0, time.monotonic()))
        return d

    monkeypatch.setattr(Agent, "decide", slow_planning)
    monkeypatch.setattr(in_process, "SPEEDUP", FAST_SPEEDUP)  # planning blocks in wall time all the same
    f = asyncio.run(fly(_short_mission(tmp_path, 4), 0, tmp_path / "run"))
    assert f.result.status == "completed" and f.result.steps_done == 4, f.result
    assert len(blocks) == 4
    rate_hz = f.mission.flight.setpoint_rate_hz
    sends = np.asarray(f.streamer.send_times)
    for t0, t1 in blocks:
        inside = sends[(sends >= t0) & (sends <= t1)]
        expected = (t1 - t0) * rate_hz
        assert len(inside) >= math.floor(0.9 * expected), (len(inside), expected, t1 - t0)
        # and no gap of even two periods while the planner runs (a blocked loop would show ~300 ms)
        around = sends[(sends >= t0 - 1.0 / rate_hz) & (sends <= t1 + 1.0 / rate_hz)]
        assert np.diff(around).max() < 2.0 / rate_hz + 0.02, np.diff(around).max()
    # the whole flight too: >= 90 % of the nominal rate between the first and the last setpoint
    assert len(sends) - 1 >= 0.9 * rate_hz * (sends[-1] - sends[0]), (len(sends), sends[-1] - sends[0])


def test_a_decision_the_guard_refuses_never_reaches_the_tlog(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A defective agent decides a 2 m jump (not a lattice move) at step 1 and would accept it itself;
    the guard refuses it: the mission aborts at step 1, the jump's point is never streamed, the
    vehicle never goes there."""
    real_decide, real_apply = Agent.decide, Agent.apply
    rogue: list[tuple[float, float]] = []

    def defective_agent_decide(self: Agent, proximity: np.ndarray) -> Decision:
        d = real_decide(self, proximity)
        if self.step < 1:
            return d
        x, y = self.position_m
        target = (x + 2.0, y) if self.mission.grid.contains(x + 2.0, y) else (x - 2.0, y)
        rogue.append(target)
        return Decision(**{**d.as_dict(), "position_m": target})

    def defective_agent_apply(self: Agent, d: Decision) -> tuple[float, float]:
        if rogue and d.position_m == rogue[-1]:  # the defect: the agent accepts its own bad move
            self._phase = "observe"
            return d.position_m
        return real_apply(self, d)

    monkeypatch.setattr(Agent, "decide", defective_agent_decide)
    monkeypatch.setattr(Agent, "apply", defective_agent_apply)
    monkeypatch.setattr(in_process, "SPEEDUP", FAST_SPEEDUP)
    f = asyncio.run(fly(_short_mission(tmp_path, 3), 0, tmp_path / "run"))
    assert rogue, "the defective decision was never made"
    assert f.result.status != "completed", f.result
    assert "refused by the guard" in (f.result.reason or ""), f.result
    assert f.result.steps_done == 1, f.result
    on, oe = f.mission.flight.origin_ned_m
    sent = {
        (round(s.x - on, 3), round(s.y - oe, 3))
        for s in tlog(f.out / "mission.tlog", "SET_POSITION_TARGET_LOCAL_NED")
    }
    assert (round(rogue[0][0], 3), round(rogue[0][1], 3)) not in sent, sent
    n, e, _ = f.vehicle.position_ned
    assert math.dist((n - on, e - oe), rogue[0]) > 1.0
    assert f.vehicle.collisions == 0


# --- the streamer on its own (what reaches a real link is checked above, through the tlog) ---------


class _Recorder:
    """A fake link: records what the streamer asks it to send (timing is the subject here)."""

    def __init__(self) -> None:
        self.sent: list[tuple[float, float, float, float]] = []

    def send_position_target(self, n: float, e: float, d: float, yaw: float) -> None:
        self.sent.append((n, e, d, yaw))


def test_the_streamer_takes_only_guarded_setpoints_at_10_hz_or_more() -> None:
    with pytest.raises(ValueError, match="setpoint_rate_hz = 9.5: must be >= 10 Hz"):
        SetpointStreamer(_Recorder(), (0.0, 0.0), rate_hz=9.5)  # type: ignore[arg-type]
    s = SetpointStreamer(_Recorder(), (0.0, 0.0), rate_hz=10.0)  # type: ignore[arg-type]
    assert s.period_s == pytest.approx(0.1)
    with pytest.raises(
        TypeError, match=r"^SetpointStreamer.set needs a SafeSetpoint from planner.safety.guard_setpoint$"
    ):
        s.set((1.0, 2.0, 1.5))  # type: ignore[arg-type]
    assert s.setpoint is None and s.ned() is None


def test_the_streamer_sends_the_guarded_point_in_ned_at_its_rate_without_bursts(
    caplog: pytest.LogCaptureFixture,
) -> None:
    rec = _Recorder()
    caplog.set_level(logging.INFO, "radarnav.setpoints")
    stall_end: list[float] = []

    async def run() -> SetpointStreamer:
        s = SetpointStreamer(rec, (10.0, -5.0), rate_hz=20.0)  # type: ignore[arg-type]
        s.start()
        task = s._task
        s.start()  # a second start is a no-op: one task
        assert s._task is task and task is not None
        assert task.get_name() == "setpoint-stream"  # how a task dump or a stall report names it
        await asyncio.sleep(0.2)
        assert s.sent == 0 and s.running  # nothing to send before the first setpoint
        s.set(SafeSetpoint(1.0, 2.0, 1.5))
        await asyncio.sleep(1.0)
        time.sleep(0.5)  # the loop stalls for 10 periods
        stall_end.append(time.monotonic())
        await asyncio.sleep(0.5)
        await s.stop()
        assert not s.running and task.done()  # stop() returns once the task has ended, not just cancelled
        sent = s.sent
        await asyncio.sleep(0.2)
        assert s.sent == sent  # and nothing is sent after it
        return s

    s = asyncio.run(run())
    messages = [r.getMessage() for r in caplog.records if r.name == "radarnav.setpoints"]
    assert messages == [
        "setpoint stream started at 20 Hz",
        f"setpoint stream stopped after {s.sent} setpoints",
    ]
    assert set(rec.sent) == {(11.0, -3.0, -1.5, 0.0)}  # north = o_n + x, east = o_e + y, down = -alt
    assert s.sent == len(rec.sent) == len(s.send_times)
    gaps = np.diff(s.send_times)
    # ~20 in the first second, none during the stall, ~10 after it: no catch-up burst of 10
    assert 17 <= s.sent <= 33, s.sent
    assert (gaps < 0.02).sum() <= 2, sorted(gaps)[:5]
    assert gaps.max() >= 0.45
    after = [t for t in s.send_times if t >= stall_end[0]]
    # after the stall: at once (no wait of a period or more), then at the rate again, no burst
    assert after and after[0] - stall_end[0] < 0.05, after[:1]
    assert 6 <= len(after) <= 12, len(after)


def test_the_streamer_defaults_to_20_hz_and_bounds_its_send_times() -> None:
    assert SetpointStreamer(_Recorder(), (0.0, 0.0)).period_s == pytest.approx(1.0 / 20.0)  # type: ignore[arg-type]
    s = SetpointStreamer(_Recorder(), (0.0, 0.0), rate_hz=10.0)  # type: ignore[arg-type]
    seen: dict[int, int] = {}

    async def run() -> None:
        s.set(SafeSetpoint(0.0, 0.0, 1.0))
        s.send_times.extend([0.0] * 99_999)
        s.start()
        deadline = time.monotonic() + 2.0  # 3 sends take 0.2 s: a stream that stops fails, not hangs
        while s.sent < 3 and time.monotonic() < deadline:  # 100 ms between sends: each count seen
            seen.setdefault(s.sent, len(s.send_times))
            await asyncio.sleep(0.002)
        await s.stop()

    asyncio.run(run())
    assert s.sent >= 3, s.sent
    # more than 100 000 send times -> the oldest 50 000 dropped: kept at 100 000, cut at 100 001
    assert seen.get(1) == 100_000 and seen.get(2) == 50_001, seen


def test_wait_sent_returns_once_the_new_point_has_gone_out_and_not_before() -> None:
    """The daemon times a hop from the first transmission of its point (``wait_sent``), not from
    ``set``: the next send is up to a period later, at a speedup of 40 more vehicle time than the
    whole minimum hop, and the arrival rule could then be met before the vehicle had the point."""
    rec = _Recorder()
    a, b, c = SafeSetpoint(1.0, 2.0, 1.5), SafeSetpoint(2.0, 2.0, 1.5), SafeSetpoint(3.0, 2.0, 1.5)

    async def run() -> None:
        s = SetpointStreamer(rec, (0.0, 0.0), rate_hz=10.0)  # type: ignore[arg-type]
        assert not await s.wait_sent(0.05)  # nothing set yet
        s.start()
        s.set(a)
        assert await s.wait_sent(1.0) and rec.sent[-1] == a.ned((0.0, 0.0)) + (0.0,)
        await asyncio.sleep(0.02)  # just after a send: the next one is about 80 ms away
        s.set(b)
        n, t0 = len(rec.sent), time.monotonic()
        assert await s.wait_sent(1.0)
        assert len(rec.sent) == n + 1 and rec.sent[-1] == b.ned((0.0, 0.0)) + (0.0,)
        assert time.monotonic() - t0 >= 0.04  # it waited for the stream's tick
        s.set(b)  # the same point again: it is out already
        t1 = time.monotonic()
        assert await s.wait_sent(1.0) and time.monotonic() - t1 < 0.02 and len(rec.sent) == n + 1
        await s.stop()
        s.set(c)
        assert not await s.wait_sent(0.25)  # a stopped stream never sends it

    asyncio.run(run())
