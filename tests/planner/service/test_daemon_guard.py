"""The daemon's setpoint path in short flights (docs/model.md E.7): the guard with the proximity
verdict and the mission's ceiling, the start guarded without proximity, the scans of each step in
order, the phases, the step log, the start without an admissible first move.

Each flight is the in-process daemon against the bundled vehicle and its radar plugin (real
loopback UDP, a real Zenoh router: ``fly`` of test_daemon_in_process.py), two steps at 20x vehicle
speed, so a flight takes a few seconds and the mutation run (tests/mutation.py) can afford one per
mutant. The worlds are written here: an object next to the start, or the start boxed in. The one fake
is ``defective_agent_decide``, an agent that proposes a move the proximity sensor blocks, which the
real agent never does (its first-move mask excludes it); it is named so.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import tests.planner.service.test_daemon_in_process as in_process
from planner.agent import Agent, Decision
from planner.math.lattice import SCAN_POSE_TOL_M
from planner.math.occupancy import Scan
from planner.math.radar import Pose
from planner.mission import load_mission
from planner.service.daemon import MissionDaemon
from planner.service.radar_link import RadarLink
from planner.service.state_publisher import FINAL_PHASES, StatePublisher
from sim.offline import run_episode
from sim.world import load_world
from tests.live_helpers import DEFAULT, assert_live_equals_offline, exact_copy, steps
from tests.planner.service.test_daemon_in_process import Flown, fly, tlog

pytestmark = pytest.mark.timeout(120)

#: Vehicle clock per wall second in these flights (the offboard-loss rule runs on the wall clock,
#: sim/vehicle/commander.py, so the 20 Hz stream keeps OFFBOARD at any speedup).
FAST_SPEEDUP = 20.0
START = (1.0, 4.5)  # the default mission's start; cells of 0.5 m, so its neighbours are 1 m away


@dataclass
class Seen:
    """What the instrumented daemon of one flight did: every phase it set and every scan it asked
    for (each with the vehicle clock, ``time_boot_ms``, then), every planner state it published."""

    daemons: list[MissionDaemon] = field(default_factory=list)
    phases: list[str] = field(default_factory=list)
    phase_ms: list[int] = field(default_factory=list)
    scan_steps: list[int | None] = field(default_factory=list)
    scan_ms: list[int] = field(default_factory=list)
    published: list[tuple[str, bool]] = field(default_factory=list)  # (phase, with a Decision)


@pytest.fixture
def fast(monkeypatch: pytest.MonkeyPatch) -> Iterator[Seen]:
    """``fly`` at ``FAST_SPEEDUP``, its daemon recording each phase it enters and each scan it requests
    (the real daemon and radar link, observed: a subclass that records the ``phase`` assignments,
    a wrapper that records ``request_scan``'s step)."""
    seen = Seen()

    class RecordingDaemon(MissionDaemon):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            seen.daemons.append(self)

        @property  # type: ignore[override]
        def phase(self) -> str:
            return self.__dict__["_recorded_phase"]  # type: ignore[no-any-return]

        @phase.setter
        def phase(self, value: str) -> None:
            self.__dict__["_recorded_phase"] = value
            seen.phases.append(value)
            seen.phase_ms.append(self.link.state.time_boot_ms)

    real_request = RadarLink.request_scan

    async def recording_request_scan(self: RadarLink, step: int | None, *a: Any, **kw: Any) -> Any:
        seen.scan_steps.append(step)
        seen.scan_ms.append(seen.daemons[-1].link.state.time_boot_ms)
        return await real_request(self, step, *a, **kw)

    real_publish = StatePublisher.publish

    def recording_publish(self: StatePublisher, phase: str, decision: Any = None, *a: Any, **kw: Any) -> None:
        seen.published.append((phase, isinstance(decision, Decision)))
        real_publish(self, phase, decision, *a, **kw)

    monkeypatch.setattr(in_process, "SPEEDUP", FAST_SPEEDUP)
    monkeypatch.setattr(in_process, "MissionDaemon", RecordingDaemon)
    monkeypatch.setattr(RadarLink, "request_scan", recording_request_scan)
    monkeypatch.setattr(StatePublisher, "publish", recording_publish)
    yield seen


def short_mission(
    tmp: Path,
    steps_n: int = 2,
    *,
    initial_scan: bool = False,
    objects: list[dict[str, Any]] | None = None,
    altitude_m: float | None = None,
    ceiling_m: float | None = None,
    min_hop_s: float | None = None,
) -> Path:
    """The exact default mission cut to ``steps_n`` steps; ``objects`` (cell-centre ranges) replace
    the world's objects in a copy of its world file."""
    path = exact_copy(DEFAULT, tmp)
    data = yaml.safe_load(path.read_text())
    data["steps"] = steps_n
    data["policy"]["initial_scan"] = initial_scan
    if altitude_m is not None:
        data["altitude_m"] = altitude_m
    if ceiling_m is not None:
        data["flight"]["ceiling_m"] = ceiling_m
    if min_hop_s is not None:
        data["flight"]["min_hop_s"] = min_hop_s
    if objects is not None:
        world = yaml.safe_load(Path(data["world"]).read_text())
        world["objects"] = objects
        world_path = tmp / "world.yaml"
        world_path.write_text(yaml.safe_dump(world, sort_keys=False))
        data["world"] = str(world_path)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _cell(x: float, y: float, name: str) -> dict[str, Any]:
    return {"name": name, "x_m": [x, x], "y_m": [y, y]}


def _streamed(f: Flown) -> list[tuple[float, float, float]]:
    on, oe = f.mission.flight.origin_ned_m
    sps = tlog(f.out / "mission.tlog", "SET_POSITION_TARGET_LOCAL_NED")
    return [(round(s.x - on, 3), round(s.y - oe, 3), round(-s.z, 3)) for s in sps]


def test_a_short_flight_scans_each_step_in_order_guarded_under_the_missions_ceiling(
    tmp_path: Path, fast: Seen, caplog: pytest.LogCaptureFixture
) -> None:
    """Initial scan on, 3.5 m under a 4 m ceiling (above the guard's 3 m default: the daemon guards
    with the mission's ceiling, or the start itself is refused): the scans asked for are -1, 0, 1;
    the step log equals the offline episode (the initial scan's line first); every step line has
    its vehicle-clock hop of at least ``min_hop_s`` (10 s here) and the wall time it was written,
    but the start (reached in the take-off) is scanned without that wait; the checkpoint holds the
    last scan's proximity verdict as booleans; the phases in order, and the planner state shows only
    those."""
    caplog.set_level(logging.INFO, "radarnav.daemon")
    mission = short_mission(tmp_path, 2, initial_scan=True, altitude_m=3.5, ceiling_m=4.0, min_hop_s=10.0)
    t0 = time.time()
    f = asyncio.run(fly(mission, 0, tmp_path / "run"))
    t1 = time.time()
    assert f.result.status == "completed" and f.result.steps_done == 2, f.result
    assert fast.scan_steps == [-1, 0, 1]
    live = steps(f.out)
    assert [s["step"] for s in live] == [-1, 0, 1]
    m = load_mission(mission)
    assert m.world_path is not None
    assert_live_equals_offline(live, run_episode(m, load_world(m.world_path), 0).records)  # with step -1
    assert "hop_s" not in live[0]  # the initial scan is not a hop
    for s in live[1:]:
        assert 10.0 <= s["hop_s"] <= 20.0, s
        assert t0 <= s["wall_time_s"] <= t1, (t0, s["wall_time_s"], t1)
    # the first hop's allowance: the vehicle is at the start after the take-off, so the initial scan
    # is asked for at once (a full 10 s hop would be 10 000 ms of vehicle clock; 5000 ms = 0.25 s of
    # wall time is the margin for a loaded machine)
    flying_ms = fast.phase_ms[fast.phases.index("flying")]
    assert fast.scan_ms[0] - flying_ms < 5000, (flying_ms, fast.scan_ms)
    assert all(b - a >= 10_000 for a, b in zip(fast.scan_ms, fast.scan_ms[1:], strict=False)), fast.scan_ms
    # what was streamed: the start and the two lattice points flown, all at the mission's altitude
    sent = _streamed(f)
    assert sent[0] == (*START, 3.5)
    assert list(dict.fromkeys(sent)) == [(*START, 3.5)] + [(*s["position_m"], 3.5) for s in live[1:]]
    # the checkpoint: the proximity verdict of the last scan, as JSON booleans
    saved = json.loads((f.out / "checkpoint.json").read_text())
    (daemon,) = fast.daemons
    assert daemon.proximity is not None and daemon.proximity.dtype == np.bool_
    assert isinstance(saved["proximity"], list) and all(type(v) is bool for v in saved["proximity"])
    assert saved["proximity"] == daemon.proximity.tolist()
    # the phases: set in this order, the step loop's two per step
    assert fast.phases == [
        "starting", "connecting", "arming", "taking off", "entering OFFBOARD", "flying", "scanning",
        "flying", "scanning", "flying", "scanning",
    ]  # fmt: skip
    done = [r.getMessage() for r in caplog.records if " done at " in r.getMessage()]
    assert done == [f"step {s['step'] + 1}/2 done at {tuple(s['position_m'])}" for s in live[1:]]
    # the planner state (the operator's page): only phases the daemon was in, or its final one;
    # one state per step with that step's decision
    shown = {phase for phase, _ in fast.published}
    assert shown <= set(fast.phases) | set(FINAL_PHASES.values()), fast.published
    assert "flying" in shown and fast.published[-1] == ("done", False), fast.published
    assert sum(with_decision for _, with_decision in fast.published) == 2, fast.published


def test_a_move_the_proximity_sensor_blocks_is_refused_by_the_guard(tmp_path: Path, fast: Seen) -> None:
    """An object in the cell 1 m north of the start (believed free: nothing observed yet), and a
    defective agent that proposes that move: the guard, given the first scan's proximity verdict,
    refuses it; the mission aborts at step 0 in a safe state, the point is never streamed."""
    mission = short_mission(tmp_path, 2, objects=[_cell(START[0] + 1.0, START[1], "next-to-start")])
    target = (START[0] + 1.0, START[1])
    proposed: list[np.ndarray] = []
    real_decide = Agent.decide

    def defective_agent_decide(self: Agent, proximity: np.ndarray) -> Decision:
        proposed.append(np.asarray(proximity).copy())
        d = real_decide(self, proximity)
        return Decision(**{**d.as_dict(), "position_m": target})

    monkeypatch = pytest.MonkeyPatch()
    with monkeypatch.context() as mp:
        mp.setattr(Agent, "decide", defective_agent_decide)
        f = asyncio.run(fly(mission, 0, tmp_path / "run"))
    assert len(proposed) == 1 and proposed[0].tolist() == [False, True, True, True], proposed  # +x blocked
    assert f.result.status == "aborted" and f.result.steps_done == 0, f.result
    assert f.result.reason == (
        "step 0: policy move refused by the guard: "
        "move (1.0, 4.5) -> (2.0, 4.5) m is blocked by the proximity sensor"
    )
    assert (*target, 1.5) not in set(_streamed(f)) and set(_streamed(f)) == {(*START, 1.5)}
    on, oe = f.mission.flight.origin_ned_m
    n, e, _ = f.vehicle.position_ned
    assert math.dist((n - on, e - oe), START) < 0.1 and f.vehicle.collisions == 0
    assert f.vehicle.mode_name == "AUTO.LOITER" and f.vehicle.in_air  # Hold: the safe state
    assert fast.scan_steps == [-1] and steps(f.out) == []


def test_a_start_without_an_admissible_first_move_aborts_after_the_first_scan(
    tmp_path: Path, fast: Seen
) -> None:
    """The start boxed in on all four sides: the first scan's proximity verdict leaves no first
    move, so the daemon aborts before deciding anything (what ``radarnav simulate`` refuses before
    it starts), naming the start and the verdict; only the start was ever streamed."""
    x, y = START
    box = [_cell(x + 1, y, "n"), _cell(x - 1, y, "s"), _cell(x, y + 1, "e"), _cell(x, y - 1, "w")]
    mission = short_mission(tmp_path, 2, objects=box)
    decided: list[int] = []
    real_decide = Agent.decide

    def counting_decide(self: Agent, proximity: np.ndarray) -> Decision:
        decided.append(self.step)
        return real_decide(self, proximity)

    with pytest.MonkeyPatch().context() as mp:
        mp.setattr(Agent, "decide", counting_decide)
        f = asyncio.run(fly(mission, 0, tmp_path / "run"))
    assert f.result.status == "aborted" and f.result.steps_done == 0, f.result
    assert f.result.reason == (
        "start_m = [1.0, 4.5]: no admissible first move (proximity verdict "
        "[False, False, False, False], geofence, believed-occupied cells)"
    )
    assert decided == [] and fast.scan_steps == [-1]
    assert set(_streamed(f)) == {(*START, 1.5)}
    assert f.vehicle.collisions == 0 and f.vehicle.mode_name == "AUTO.LOITER"
    assert fast.phases[-1] == "scanning"  # aborted out of the first scan's phase


def test_an_unusable_scan_ends_the_mission_with_the_belief_of_the_last_step(
    tmp_path: Path, fast: Seen, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A scan of step 1 whose pose lies far outside the area (the fake ``scan_pose_outside_the_area``:
    the radar link's pose check refuses such a scan from the real plugin, so only a fault past it
    gets here): the agent refuses it, the daemon aborts at step 1 naming the step and the reason; the
    step log and the checkpoint are those of step 0's scan."""
    real_grid_scan = MissionDaemon._grid_scan

    def scan_pose_outside_the_area(self: MissionDaemon, msg: Any) -> Scan:
        scan = real_grid_scan(self, msg)
        return Scan(scan.energy_j, Pose(60.0, 4.5)) if self.agent.step == 1 else scan

    monkeypatch.setattr(MissionDaemon, "_grid_scan", scan_pose_outside_the_area)
    f = asyncio.run(fly(short_mission(tmp_path, 2), 0, tmp_path / "run"))
    assert f.result.status == "aborted" and f.result.steps_done == 1, f.result
    # the daemon's words, then the agent's (ScanError: the pose, and the rule it breaks)
    reason = f.result.reason or ""
    assert reason.startswith("step 1: scan unusable: scan pose (60"), reason
    assert f"m is more than {SCAN_POSE_TOL_M} m " in reason, reason
    assert fast.scan_steps == [-1, 0, 1]
    assert [s["step"] for s in steps(f.out)] == [0]
    saved = json.loads((f.out / "checkpoint.json").read_text())
    resumed = Agent.restore(f.mission, 0, saved["agent"])
    assert resumed.step == 1 and resumed.belief.entropy() == pytest.approx(steps(f.out)[0]["entropy_nats"])
    assert f.vehicle.collisions == 0 and f.vehicle.mode_name == "AUTO.LOITER"
