"""The live step loop's arrival rule and the first hop's allowance (docs/model.md E.7).

A step is complete when the vehicle's reported position is within ``settle_tolerance_m`` of the
lattice point (3-D distance in local NED) **and** at least ``min_hop_s`` of vehicle time
(``time_boot_ms``) has passed since the new setpoint was first sent (``SetpointStreamer.wait_sent``:
up to a stream period after it was set, which at a simulator speedup of 40 is 2 s of vehicle time).
The vehicle clock, not the companion's, because a hop takes as long as the vehicle flies it (a
simulator's speedup, a stalled companion).
No speed threshold: PX4's velocity estimate while hovering at stock noise is 0.35 m/s on average.

The first hop of a flight (and of a resume) has no setpoint change to count from: a vehicle
already within the tolerance of its start point (it took off there) is complete at once, its hop
counted as ``min_hop_s`` already flown; one still on its way (a resume mid-hop) waits a full
``min_hop_s`` from now. Pure functions of the telemetry, so each rule is tested on hand-computed cases
(tests/planner/service/test_arrival.py); ``planner.service.daemon`` applies them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def hop_s(time_boot_ms: int, since_ms: int) -> float:
    """Vehicle time (s) from ``since_ms`` (the setpoint change) to ``time_boot_ms`` (now)."""
    return (time_boot_ms - since_ms) / 1000.0


def arrived(
    position_ned_m: Sequence[float] | None,
    time_boot_ms: int,
    target_ned_m: Sequence[float],
    since_ms: int,
    *,
    min_hop_s: float,
    settle_tolerance_m: float,
) -> bool:
    """The step rule: within ``settle_tolerance_m`` of ``target_ned_m`` (inclusive) and at least
    ``min_hop_s`` (inclusive) of vehicle time after ``since_ms``; never before a position is known."""
    if position_ned_m is None:
        return False
    return hop_s(time_boot_ms, since_ms) >= min_hop_s and (
        math.dist(position_ned_m, target_ned_m) <= settle_tolerance_m
    )


def first_hop_since_ms(
    position_ned_m: Sequence[float] | None,
    time_boot_ms: int,
    start_ned_m: Sequence[float],
    *,
    min_hop_s: float,
    settle_tolerance_m: float,
) -> int:
    """The ``since_ms`` the first hop of a flight counts from: ``min_hop_s`` before now (rounded up
    to whole milliseconds, so the hop is never a millisecond short) if the vehicle is already within
    the tolerance of ``start_ned_m``, otherwise now."""
    allowance_ms = math.ceil(min_hop_s * 1000.0)
    earlier_ms = time_boot_ms - allowance_ms
    if arrived(
        position_ned_m,
        time_boot_ms,
        start_ned_m,
        earlier_ms,
        min_hop_s=min_hop_s,
        settle_tolerance_m=settle_tolerance_m,
    ):
        return earlier_ms
    return time_boot_ms
