"""The daemon's planner state on Zenoh, off the step loop (docs/planner-state-format.md; the live step
loop of docs/model.md E.7).

``publish(phase, decision, record)`` runs on the event loop and only copies: the belief's log-odds,
the trajectory, the last decision and step record, the link's health. A single worker thread
encodes the message (``planner.protocol.planner_state``), puts it on
``radarnav/<id>/planner/state`` and appends it to the run directory's ``planner_state.jsonl``
(created with its first line: never an empty or a torn file). One slot, latest wins: a state not
yet taken by the worker when the next one comes is replaced and counted (``dropped``), so a slow or
absent router never delays the step loop or the setpoint stream. A put or a file write that fails
is counted and logged once; it never ends the mission (the page is an aid, the checkpoint and the
step log are the record).
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner import atomic_files
from planner.agent import Agent, Decision, StepRecord
from planner.math.lattice import ACTION_NAMES
from planner.mission import Mission
from planner.protocol.frames import MissionFrame
from planner.protocol.planner_state import (
    MOVE_KEYS,
    TRAJECTORY_MAX,
    PlannerState,
    StateFormatError,
    build_state,
    encode_state,
)
from planner.run_files import PLANNER_STATE_FILE
from planner.service.mavlink_link import MavlinkLink
from planner.service.radar_link import RadarLink
from planner.service.setpoints import SetpointStreamer

if TYPE_CHECKING:
    from planner.service.daemon import MissionDaemon

log = logging.getLogger("radarnav.state")

#: The setpoint rate is measured over this window of the stream's send times.
RATE_WINDOW_S = 2.0
#: How long ``close`` waits for the worker to put the final state.
CLOSE_WAIT_S = 2.0
#: The final phase of each daemon outcome (``DaemonResult.status``).
FINAL_PHASES = {"completed": "done", "aborted": "aborted", "refused": "refused", "interrupted": "interrupted"}


def setpoint_rate_hz(streamer: SetpointStreamer, now: float | None = None) -> float | None:
    """Setpoints per second over the last ``RATE_WINDOW_S``: the intervals since the first send in
    the window (None while the stream is not running)."""
    if not streamer.running:
        return None
    now = time.monotonic() if now is None else now
    times = streamer.send_times
    first = bisect.bisect_left(times, now - RATE_WINDOW_S)
    n = len(times) - first
    return 0.0 if n < 2 else (n - 1) / (now - times[first])  # a stream that stopped sending: falls


class StatePublisher:
    """Latest-wins publisher of one daemon's planner state (see the module docstring)."""

    def __init__(
        self,
        mission: Mission,
        seed: int,
        agent: Agent,
        *,
        link: MavlinkLink,
        radar: RadarLink,
        streamer: SetpointStreamer,
        frame: MissionFrame,
        run_dir: Path | None,
        fresh: bool = True,
        put: Callable[[bytes], None] | None = None,
    ) -> None:
        self.mission = mission
        self.seed = seed
        self.agent = agent
        self.link = link
        self.radar = radar
        self.streamer = streamer
        self.frame = frame
        self.put = put if put is not None else radar.publish_state
        self.seq = 0  # messages built
        self.published = 0  # put without error
        self.dropped = 0  # replaced in the slot before the worker took them
        self.failed = 0  # encode or put raised
        self.file_failed = 0
        self._decision: Decision | None = None
        self._reason: str | None = None
        self._slot: PlannerState | None = None
        self._cond = threading.Condition()
        self._closing = False
        self._thread: threading.Thread | None = None
        self._warned: set[str] = set()
        self.path = None if run_dir is None else run_dir / PLANNER_STATE_FILE
        self._file_started = False  # the file exists with whole lines (created by the first state)
        if self.path is not None:  # a resumed run appends to its states; a fresh one starts anew
            if fresh:
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
            self._file_started = self.path.exists()

    @classmethod
    def of_daemon(cls, daemon: MissionDaemon, *, fresh: bool) -> StatePublisher:
        return cls(
            daemon.mission,
            daemon.seed,
            daemon.agent,
            link=daemon.link,
            radar=daemon.radar,
            streamer=daemon.streamer,
            frame=daemon.frame,
            run_dir=daemon.run_dir,
            fresh=fresh,
        )

    # --- on the event loop --------------------------------------------------------------------
    def fields(self, phase: str, record: StepRecord | None) -> dict[str, Any]:
        """The message's keys but the belief, from copies of the state as it is now."""
        ag, st, d = self.agent, self.link.state, self._decision
        rec = record if record is not None else (ag.records[-1] if ag.records else None)
        q_moves: dict[str, float | None] = dict.fromkeys(MOVE_KEYS)
        if d is not None:
            q_moves.update(zip(ACTION_NAMES, getattr(d, "q_moves", ()) or (), strict=False))
        vehicle = None if st.position_ned_m is None else self.frame.ned_to_grid_xy(*st.position_ned_m[:2])
        heard = st.heartbeats > 0
        g = self.mission.grid
        return {
            "seq": self.seq,
            "vehicle_id": self.radar.vehicle_id,
            "mission": self.mission.name,
            "seed": self.seed,
            "step": ag.step,
            "steps": self.mission.steps,
            "phase": phase,
            "reason": self._reason,
            "time_unix_s": time.time(),
            "pose_m": ag.position_m,
            "vehicle_m": vehicle,
            "move": None if rec is None else rec.action,
            "explored": False if rec is None else rec.explored,
            "q_moves": q_moves,
            "grid": {"x_min_m": g.x_min_m, "y_min_m": g.y_min_m, "cell_m": g.cell_m, "nx": g.nx, "ny": g.ny},
            "entropy_nats": record.entropy_nats if record is not None else ag.belief.entropy(),
            "n_observed": int(ag.belief.observed.sum()),
            "planned_pd": None if rec is None else rec.planned_pd,
            "detector": {
                "statistic": None if rec is None else rec.detector_statistic,
                "threshold": float(ag.model.xi),
                "detected": None if rec is None else rec.detected,
            },
            "target": {
                "p_present": getattr(rec, "p_present", None),
                "map_m": getattr(rec, "target_map_m", None),
                "std_m": getattr(rec, "target_std_m", None),
                "p_error": getattr(rec, "p_error", None),
            },
            "trajectory_m": ag.history_m[-TRAJECTORY_MAX:],
            "link": {
                "heartbeat_age_s": st.heartbeat_age_s() if heard else None,
                "mode": st.mode_name if heard else None,
                "armed": st.armed if heard else None,
                "setpoint_rate_hz": setpoint_rate_hz(self.streamer),
                "scans_accepted": self.radar.accepted,
                "scans_rejected": sum(self.radar.rejected.values()),
                "scans_rejected_by_reason": dict(self.radar.rejected),
                "states_dropped": self.dropped,
            },
        }

    def publish(self, phase: str, decision: Decision | None = None, record: StepRecord | None = None) -> None:
        """Hand the state as it is now to the worker (never blocks; an unsent older state is dropped).
        ``decision`` and ``record`` are the step's just completed (kept for the phase messages after it)."""
        if decision is not None:
            self._decision = decision
        ag = self.agent
        fields = self.fields(phase, record)
        state = build_state(fields, ag.belief.logodds, ag.belief.clamp)
        self.seq += 1
        with self._cond:
            if self._slot is not None:
                self.dropped += 1
            fields["link"]["states_dropped"] = self.dropped  # this one's replacement counted too
            self._slot = state
            if self._thread is None and not self._closing:
                self._thread = threading.Thread(target=self._work, name="planner-state", daemon=True)
                self._thread.start()
            self._cond.notify()

    def final(self, status: str, reason: str | None) -> None:
        """The last state of the run: phase ``done``, ``aborted``, ``refused`` or ``interrupted``."""
        self._reason = reason
        self.publish(FINAL_PHASES.get(status, status))

    async def close(self, wait_s: float = CLOSE_WAIT_S) -> None:
        """Let the worker put what is in the slot (up to ``wait_s``), then stop it."""
        with self._cond:
            self._closing = True
            self._cond.notify()
            thread = self._thread
        if thread is not None:
            await asyncio.to_thread(thread.join, wait_s)
            if thread.is_alive():
                log.warning("planner state: the last put is still blocked after %.1f s; not waiting", wait_s)

    # --- on the worker thread -----------------------------------------------------------------
    def _warn(self, what: str, text: str) -> None:
        if what not in self._warned:  # once per kind: a router that is down must not flood the log
            self._warned.add(what)
            log.warning("%s", text)

    def _work(self) -> None:
        while True:
            with self._cond:
                while self._slot is None and not self._closing:
                    self._cond.wait()
                state, self._slot = self._slot, None
            if state is None:
                return
            try:
                data = encode_state(state)
            except (StateFormatError, ValueError) as exc:  # a defect of the builder: say which key
                self.failed += 1
                self._warn("encode", f"planner state not encoded: {exc}")
                continue
            try:
                self.put(data)
                self.published += 1
            except Exception as exc:  # Zenoh down, publisher undeclared: the mission goes on
                self.failed += 1
                self._warn("put", f"planner state not published: {exc}")
            self._record(data)

    def _record(self, data: bytes) -> None:
        if self.path is None:
            return
        try:
            if self._file_started:
                atomic_files.append_line(self.path, data.decode("utf-8"))
            else:  # created with its first line, never as an empty file
                atomic_files.write_bytes(self.path, data + b"\n")
                self._file_started = True
        except OSError as exc:
            self.file_failed += 1
            self._warn("file", f"planner state not recorded in {self.path}: {exc}")
