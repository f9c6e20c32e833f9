"""The companion-computer mission daemon: flies a mission over MAVLink, maps from Zenoh radar scans.

Per step k (docs/model.md E.7): wait until the vehicle has arrived at its lattice point,
decide the next move off the event loop, pass it through the setpoint guard, stream it, wait until
arrived, take the scan of step k (trigger query with the step number, so a restart re-reads the same
scan) at the pose the vehicle reports, update the estimator, append the step log, write an atomic
checkpoint.

Arrival is judged so that PX4's position noise cannot stall it (``arrival``, with the first hop's
allowance): the reported position within
``flight.settle_tolerance_m`` of the lattice point, at least ``flight.min_hop_s`` of vehicle time
(``time_boot_ms``) after the new setpoint was first sent. No speed threshold: PX4's velocity
estimate while hovering at stock noise is 0.35 m/s on average. Safety does not depend on it: the
guard decides on lattice moves and the scan is used at the pose it was taken at.

Stop signals: SIGINT/SIGTERM cancel whatever the daemon is waiting for (connecting, arming, taking
off, entering OFFBOARD, flying, scanning); an airborne vehicle the daemon commands gets
``flight.stop_action`` (Hold by default), an armed one on the ground is disarmed; the checkpoint on
disk is the one of the last observed step; exit 0.

Faults: heartbeat lost, a pilot's or the vehicle's own mode change, a reboot or an external disarm
are judged by ``offboard_watch`` (the pilot always wins; OFFBOARD re-engaged only on the vehicle's
own offboard-loss failsafe). Scan timeout -> retry, then Hold and checkpoint (resumable).

One owner per vehicle: the run directory is locked (``run_lock``) for the daemon's life; the start
checks (``start_checks``: one sender of the vehicle's position, a vehicle armed in OFFBOARD under
another client refused unless ``take_over``, the start distance) run while the link sends nothing
at all (``MavlinkLink.transmitting``), so a refusing daemon disturbs nobody.

A safe state from every phase: any abort after the daemon armed the vehicle, took it off or engaged
OFFBOARD commands Hold (Land below ``safe_stop.SAFE_HEIGHT_M``) and verifies it from HEARTBEAT
(``safe_stop.safe_state``), unless a pilot took over.

Files: the checkpoint, the step log and the completeness of the record are ``run_record``'s; a write
that fails ends the mission like any abort: Hold, one log line naming the file, exit 3.
"""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.agent import Agent
from planner.math.lattice import Lattice
from planner.math.occupancy import Scan, ScanError
from planner.mission import Mission
from planner.protocol.frames import MissionFrame
from planner.protocol.scan import ScanMessage
from planner.safety import SafeSetpoint, UnsafeSetpoint, guard_setpoint
from planner.service import arrival, run_lock, safe_stop
from planner.service.checkpoint import CheckpointError
from planner.service.mavlink_link import MavlinkLink
from planner.service.offboard_watch import HEARTBEAT_LOST_S, OffboardWatch
from planner.service.outcome import DaemonResult, MissionAborted, VehicleNotOurs
from planner.service.radar_link import RadarLink, RadarUnavailable
from planner.service.run_record import RunRecord
from planner.service.setpoints import SetpointStreamer
from planner.service.start_checks import check_owner, check_position_source, check_start_distance
from planner.service.state_publisher import StatePublisher
from planner.service.vehicle_state import VehicleState

__all__ = ["DaemonResult", "MissionAborted", "MissionDaemon", "VehicleNotOurs"]

log = logging.getLogger("radarnav.daemon")

#: take-off attempts when the vehicle disarms itself during one (landed after an offboard loss, it
#: auto-disarms COM_DISARM_LAND seconds later: a resumed daemon can see it armed just before)
TAKEOFF_TRIES = 3
ARM_RETRY_S = 5.0  # PX4 refuses arming for a few seconds after boot while its estimator converges


class MissionDaemon:
    """One mission, one vehicle link, one radar link, one run directory."""

    def __init__(
        self,
        mission: Mission,
        seed: int,
        run_dir: Path,
        link: MavlinkLink,
        radar: RadarLink,
        *,
        take_over: bool = False,
    ) -> None:
        # one daemon per run directory: RunDirLocked (naming the holder) before anything is read
        self._lock = run_lock.acquire(run_dir)
        link.transmitting = False  # nothing goes out until _connect's checks find the vehicle ours
        self.mission = mission
        self.seed = seed
        self.run_dir = run_dir
        self.link = link
        self.radar = radar
        if radar.pose_check is None:  # a scan's pose must agree with this vehicle's telemetry
            radar.watch_telemetry(link)
        self.grid = mission.grid
        self.flight = mission.flight
        self.streamer = SetpointStreamer(link, self.flight.origin_ned_m, self.flight.setpoint_rate_hz)
        self.agent = Agent(mission, seed)
        self.frame = MissionFrame(*self.flight.origin_ned_m, mission.altitude_m)
        self.lattice = Lattice(*mission.start_m)
        self.proximity: np.ndarray | None = None
        self._stop = asyncio.Event()
        self.phase = "starting"
        # wants OFFBOARD; hands off after a pilot's or the vehicle's own failsafe: command nothing
        self.offboard = OffboardWatch(link, self.streamer, self.flight.offboard_reengage)
        self._armed_by_us = False
        self._commanding = False  # armed, took off or engaged OFFBOARD: an abort must reach a safe state
        self.take_over = take_over
        self.record = RunRecord(run_dir, mission, seed, link)
        try:
            resumed = self.record.resume()  # CheckpointError (corrupt or foreign): refuse to start
        except BaseException:
            self._lock.release()
            raise
        if resumed is not None:
            self.agent, self.proximity = resumed
        self.states = StatePublisher.of_daemon(self, fresh=resumed is None)  # planner state, off the loop

    # --- public ----------------------------------------------------------------------------
    def request_stop(self) -> None:
        """SIGINT/SIGTERM: finish the current wait, hold, checkpoint, exit 0."""
        self._stop.set()

    async def run(self) -> DaemonResult:
        """Fly the mission; a stop request cancels the phase in progress within milliseconds."""
        mission = asyncio.create_task(self._mission(), name="mission")
        stop = asyncio.create_task(self._stop.wait(), name="stop-request")
        try:
            await asyncio.wait({mission, stop}, return_when=asyncio.FIRST_COMPLETED)
            if mission.done():
                return self._published(mission.result())
            mission.cancel()
            await asyncio.gather(mission, return_exceptions=True)
            phase = self.phase
            action = await self._stop_safely()
            log.info("stop requested while %s at step %d: %s", phase, self.agent.step, action)
            return self._published(
                DaemonResult("interrupted", f"signal while {phase}", self.agent.step, self._counters())
            )
        finally:
            stop.cancel()
            await self.streamer.stop()
            await self.states.close()
            self._lock.release()

    def _published(self, result: DaemonResult) -> DaemonResult:
        self.states.final(result.status, result.reason)  # the page's last state: done, aborted, ...
        return result

    def _enter_phase(self, phase: str) -> None:
        self.phase = phase
        log.info("phase: %s", phase)
        self.states.publish(phase)

    async def _mission(self) -> DaemonResult:
        try:
            await self._connect()
            if not self.agent.done:
                await self._engage()
                await self._fly()
            await self._end_action()
            return DaemonResult("completed", steps_done=self.agent.step, counters=self._counters())
        except VehicleNotOurs as exc:
            log.error("mission refused: %s", exc)
            return DaemonResult("refused", str(exc), self.agent.step, self._counters())
        except (MissionAborted, CheckpointError) as exc:
            log.error("mission aborted: %s", exc)
            await self._hold_safely()
            return DaemonResult("aborted", str(exc), self.agent.step, self._counters())
        except OSError as exc:  # any other file or I/O failure: the aircraft first, never a traceback
            log.error("mission aborted: I/O error: %s", exc)
            await self._hold_safely()
            return DaemonResult("aborted", f"I/O error: {exc}", self.agent.step, self._counters())

    # --- state and persistence (run_record) ---------------------------------------------------
    async def _persist(self, line: dict[str, Any] | None) -> None:
        """The step's line (if any), then its checkpoint, off the event loop (``RunRecord.persist``)."""
        await self.record.persist(line, self.agent, self.proximity)

    def _counters(self) -> dict[str, Any]:
        return {
            **self.link.counters.summary(),
            "scans_rejected": dict(self.radar.rejected),
            "setpoints_sent": self.streamer.sent,
        }

    # --- vehicle ----------------------------------------------------------------------------
    def _guard(self, to_m: tuple[float, float], proximity: np.ndarray | None = None) -> SafeSetpoint:
        return guard_setpoint(
            self.grid,
            self.agent.belief.map_hat(),
            self.agent.position_m,
            to_m,
            self.mission.altitude_m,
            proximity,
            max_altitude_m=self.flight.ceiling_m,
        )

    async def _connect(self) -> None:
        self._enter_phase("connecting")
        log.info("waiting for the vehicle's heartbeat and position")
        ok = await self.link.wait_for(
            lambda s: s.heartbeat_age_s() < 2.0 and s.position_ned_m is not None, self.flight.step_timeout_s
        )
        if not ok:
            raise MissionAborted(self.link.silence_reason())
        await check_position_source(self.link)
        await check_owner(self.link, self.take_over)  # first: someone else's vehicle is not ours
        pos = check_start_distance(self.link, self.frame, self.agent.position_m)
        log.info(
            "vehicle found: mode %s, armed %s, at grid (%.2f, %.2f) m",
            self.link.state.mode_name,
            self.link.state.armed,
            *pos,
        )
        self.link.start_transmitting()

    async def _engage(self) -> None:
        """Arm, take off, start the setpoint stream at the current mission point, switch to OFFBOARD."""
        for attempt in range(1, TAKEOFF_TRIES + 1):
            st = self.link.state
            if st.in_air:
                break
            if not st.armed:
                if st.mode_name == "OFFBOARD":  # PX4 shows OFFBOARD after a landing; it refuses to arm
                    await self.link.set_mode("AUTO.LOITER")  # there without setpoints: Hold first
                await self._arm()
            self._enter_phase("taking off")
            self._commanding = True
            if await self.link.takeoff(self.mission.altitude_m, timeout_s=self.flight.step_timeout_s):
                break
            failure = self.link.last_failure or "altitude not reached"
            if self.link.state.armed or attempt == TAKEOFF_TRIES:  # only a self-disarmed one is retried
                raise MissionAborted(f"takeoff failed: {failure}")
            log.warning("takeoff attempt %d: %s; arming again", attempt, failure)
        self.offboard.reboots = self.link.state.reboots
        self.streamer.set(self._guard(self.agent.position_m))
        self.streamer.start()
        self._enter_phase("entering OFFBOARD")
        await asyncio.sleep(0.5)  # PX4 needs a setpoint before it accepts OFFBOARD; stream a few
        self.offboard.wanted = True
        self._commanding = True
        await self.offboard.enter_offboard()

    async def _arm(self) -> None:
        """Arm, retrying refusals for ``ARM_RETRY_S`` (PX4's pre-flight checks pass a while after boot)."""
        self._enter_phase("arming")
        deadline = time.monotonic() + ARM_RETRY_S
        while not await self.link.arm():
            if time.monotonic() > deadline:
                raise MissionAborted(f"vehicle refused to arm (retried for {ARM_RETRY_S:.0f} s)")
            await asyncio.sleep(1.0)
        self._armed_by_us = True
        self._commanding = True

    async def _ensure_link_and_mode(self) -> None:
        """Heartbeat loss, pilot takeover, failsafe re-engage, reboot (``OffboardWatch``)."""
        await self.offboard.ensure_link_and_mode()

    def _arrived(self, st: VehicleState, ned: tuple[float, float, float], since_ms: int) -> bool:
        """The step rule (``arrival.arrived``) with this mission's tolerance and hop time."""
        f = self.flight
        return arrival.arrived(
            st.position_ned_m, st.time_boot_ms, ned, since_ms,
            min_hop_s=f.min_hop_s, settle_tolerance_m=f.settle_tolerance_m,
        )  # fmt: skip

    async def _wait_settled(self, target: SafeSetpoint, since_ms: int) -> float:
        """Wait until the vehicle has arrived at ``target``; returns the hop time on the vehicle clock."""
        ned = target.ned(self.flight.origin_ned_m)
        deadline = time.monotonic() + self.flight.step_timeout_s
        while True:
            await self._ensure_link_and_mode()
            self.record.check_recording()
            st = self.link.state
            if self._arrived(st, ned, since_ms):
                return arrival.hop_s(st.time_boot_ms, since_ms)
            if time.monotonic() > deadline and st.heartbeat_age_s() < HEARTBEAT_LOST_S:
                raise MissionAborted(
                    f"step timeout: vehicle did not arrive at {ned} within {self.flight.step_timeout_s} s"
                )
            await asyncio.sleep(0.02)

    # --- scans ------------------------------------------------------------------------------
    async def _scan_for(self, step: int) -> ScanMessage:
        """The scan of ``step`` (trigger query ``?step=k``), retried ``scan_retries`` times."""
        for attempt in range(self.flight.scan_retries + 1):
            try:
                return await self.radar.request_scan(step, timeout_s=self.flight.scan_timeout_s)
            except RadarUnavailable as exc:
                log.warning("scan for step %d, attempt %d: %s", step, attempt + 1, exc)
        raise MissionAborted(f"scan timeout at step {step} after {self.flight.scan_retries + 1} tries")

    def _grid_scan(self, msg: ScanMessage) -> Scan:
        """The scan at its reported pose, snapped to the lattice point when within 0.10 m (as the plugin)."""
        return Scan(msg.energy_j, msg.grid_pose(self.frame, self.lattice))

    # --- mission ----------------------------------------------------------------------------
    async def _fly(self) -> None:
        self._enter_phase("flying")
        here = self._guard(self.agent.position_m)
        st, f = self.link.state, self.flight
        since_ms = arrival.first_hop_since_ms(  # at the start already (after take-off): no hop to wait
            st.position_ned_m, st.time_boot_ms, here.ned(f.origin_ned_m),
            min_hop_s=f.min_hop_s, settle_tolerance_m=f.settle_tolerance_m,
        )  # fmt: skip
        await self._wait_settled(here, since_ms)
        if self.proximity is None:
            self._enter_phase("scanning")
            msg = await self._scan_for(-1)
            self.proximity = np.asarray(msg.proximity_free, dtype=bool)
            line = None
            if self.agent.awaiting_initial_scan:
                rec = self.agent.observe_initial(self._grid_scan(msg), msg.detector.statistic)
                line = rec.as_dict()
            await self._persist(line)
            self.states.publish("flying")  # the map of the initial scan
            if self.agent.step == 0 and not self.agent.first_move_mask(self.proximity).any():
                raise MissionAborted(  # what simulate refuses before it starts: here the first scan tells
                    f"start_m = {list(self.mission.start_m)}: no admissible first move (proximity "
                    f"verdict {self.proximity.tolist()}, geofence, believed-occupied cells)"
                )
        loop = asyncio.get_running_loop()
        while not self.agent.done:
            self.phase = "flying"
            await self._ensure_link_and_mode()
            decision = await loop.run_in_executor(None, self.agent.decide, self.proximity)
            try:
                setpoint = self._guard(decision.position_m, self.proximity)
            except UnsafeSetpoint as exc:
                raise MissionAborted(
                    f"step {self.agent.step}: policy move refused by the guard: {exc}"
                ) from exc
            self.agent.apply(decision)
            self.streamer.set(setpoint)
            await self.streamer.wait_sent()  # the hop counts from the vehicle's first sight of the point
            hop_s = await self._wait_settled(setpoint, self.link.state.time_boot_ms)
            self.phase = "scanning"
            msg = await self._scan_for(self.agent.step)
            try:
                record = self.agent.observe(self._grid_scan(msg), msg.detector.statistic)
            except ScanError as exc:  # e.g. a pose outside the area: the belief is unchanged
                raise MissionAborted(f"step {self.agent.step}: scan unusable: {exc}") from exc
            self.proximity = np.asarray(msg.proximity_free, dtype=bool)
            await self._persist({**record.as_dict(), "hop_s": hop_s, "wall_time_s": time.time()})
            self.states.publish("flying", decision, record)
            log.info("step %d/%d done at %s", self.agent.step, self.mission.steps, self.agent.position_m)

    async def _end_action(self) -> None:
        log.info("mission complete: end action %s", self.flight.end_action)
        self.offboard.wanted = False
        await safe_stop.end_action(self.link, self.flight.end_action)
        await self.streamer.stop()

    async def _hold_safely(self) -> None:
        """A safe state after an abort in any phase (Hold, or Land when low), verified from HEARTBEAT,
        if the daemon commands the vehicle and no pilot took over. The checkpoint on disk is the one
        written after the last observed step: a move in flight is decided again (identically) on
        resume, so nothing is written here."""
        self.offboard.wanted = False
        if self._commanding and not self.offboard.hands_off:
            await safe_stop.safe_state(self.link)
        await self.streamer.stop()

    async def _stop_safely(self) -> str:
        """After a stop request: ``flight.stop_action`` if airborne under our command (``safe_stop``)."""
        self.offboard.wanted = False
        return await safe_stop.stop(self.link, self.flight.stop_action, self._armed_by_us)
