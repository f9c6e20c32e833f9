"""Waiting for the simulated vehicle's settle events (:mod:`sim.vehicle.settling`) from asyncio."""

from __future__ import annotations

import asyncio

from sim.vehicle.settling import SettledPose, Settling


class SettleWaiters:
    """Futures resolved by settle events; subscribe :meth:`on_settled` to the settling's listeners."""

    def __init__(self, settling: Settling) -> None:
        self.settling = settling
        self.last: SettledPose | None = None
        self._waiters: list[tuple[int, asyncio.Future[SettledPose]]] = []

    async def wait(self, after_seq: int | None, timeout_wall_s: float | None) -> SettledPose:
        """See :meth:`sim.vehicle.vehicle.Vehicle.wait_settled`."""
        if after_seq is None and self.settling.settled and self.last is not None:
            return self.last
        threshold = self.settling.seq if after_seq is None else after_seq
        if self.last is not None and self.last.seq > threshold:
            return self.last
        fut: asyncio.Future[SettledPose] = asyncio.get_running_loop().create_future()
        self._waiters.append((threshold, fut))
        async with asyncio.timeout(timeout_wall_s):  # not wait_for: it can lose a cancel (Python 3.11)
            return await fut

    def on_settled(self, pose: SettledPose) -> None:
        """A settle event: resolve the waiters it answers."""
        self.last = pose
        keep = []
        for threshold, fut in self._waiters:
            if fut.done():
                continue
            if pose.seq > threshold:
                fut.set_result(pose)
            else:
                keep.append((threshold, fut))
        self._waiters = keep

    def cancel(self) -> None:
        """Cancel every pending wait (the vehicle stops)."""
        for _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()
