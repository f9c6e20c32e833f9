"""The continuous offboard setpoint stream: its own task, fixed rate, only guarded setpoints."""

from __future__ import annotations

import asyncio
import logging
import time

from planner.safety import SafeSetpoint
from planner.service.mavlink_link import MavlinkLink

log = logging.getLogger("radarnav.setpoints")


class SetpointStreamer:
    """Sends the current ``SafeSetpoint`` at ``rate_hz`` from its own task (PX4 needs > 2 Hz)."""

    def __init__(self, link: MavlinkLink, origin_ned_m: tuple[float, float], rate_hz: float = 20.0) -> None:
        if rate_hz < 10.0:
            raise ValueError(f"setpoint_rate_hz = {rate_hz}: must be >= 10 Hz")
        self.link = link
        self.origin_ned_m = origin_ned_m
        self.period_s = 1.0 / rate_hz
        self.setpoint: SafeSetpoint | None = None
        self.yaw_rad = 0.0
        self.sent = 0
        self.send_times: list[float] = []  # monotonic send times, for the stream-rate benchmark and tests
        self._task: asyncio.Task[None] | None = None
        self._sent_current = asyncio.Event()  # set once the current setpoint has gone out

    def set(self, setpoint: SafeSetpoint) -> None:
        if not isinstance(setpoint, SafeSetpoint):  # only the guard makes these
            raise TypeError("SetpointStreamer.set needs a SafeSetpoint from planner.safety.guard_setpoint")
        if setpoint != self.setpoint:
            self._sent_current.clear()
        self.setpoint = setpoint

    async def wait_sent(self, timeout_s: float = 1.0) -> bool:
        """Until the current setpoint has been sent at least once (at most ``timeout_s``; False if it
        was not, e.g. the stream is stopped). A hop is timed from here, not from ``set``: the next
        send is up to a period later, which at a simulator's speedup of 40 is 2 s of vehicle time,
        more than the whole ``min_hop_s``."""
        try:
            async with asyncio.timeout(timeout_s):  # not wait_for: it can lose a cancel (3.11)
                await self._sent_current.wait()
        except TimeoutError:
            return False
        return True

    def ned(self) -> tuple[float, float, float] | None:
        return None if self.setpoint is None else self.setpoint.ned(self.origin_ned_m)

    @property
    def running(self) -> bool:
        return self._task is not None and not self._task.done()

    def start(self) -> None:
        if not self.running:
            self._task = asyncio.create_task(self._run(), name="setpoint-stream")
            log.info("setpoint stream started at %.0f Hz", 1.0 / self.period_s)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
            self._task = None
            log.info("setpoint stream stopped after %d setpoints", self.sent)

    async def _run(self) -> None:
        next_t = time.monotonic()
        while True:
            ned = self.ned()
            if ned is not None:
                self.link.send_position_target(*ned, self.yaw_rad)
                self._sent_current.set()
                self.sent += 1
                self.send_times.append(time.monotonic())
                if len(self.send_times) > 100_000:
                    del self.send_times[:50_000]
            next_t += self.period_s
            delay = next_t - time.monotonic()
            if delay < -self.period_s:  # fell behind (loop stalled): do not burst to catch up
                next_t = time.monotonic()
                delay = 0.0
            await asyncio.sleep(max(delay, 0.0))
