"""The arrival rule and the first hop's allowance (planner/service/arrival.py, docs/model.md E.7), on
hand-computed cases: every bound at its boundary and one past it, each clause on its own.

Distances are chosen exact in binary floating point (0.25, 0.5, 3-4-5 triangles in 1/32 m), so "at the
tolerance" is exact, not within a rounding error."""

from __future__ import annotations

import math

import pytest

from planner.service.arrival import arrived, first_hop_since_ms, hop_s

TARGET = (2.0, 4.5, -1.5)  # local NED of a lattice point at 1.5 m altitude


def test_hop_time_is_vehicle_milliseconds_since_the_setpoint_in_seconds() -> None:
    assert hop_s(2500, 1000) == 1.5
    assert hop_s(1000, 1000) == 0.0
    assert hop_s(1000, 2500) == -1.5  # a setpoint change "in the future" (a reboot): negative, not abs
    assert hop_s(7, 0) == 0.007


@pytest.mark.parametrize(
    ("position", "now_ms", "since_ms", "expected"),
    [
        # at the point: the hop time decides, inclusive at min_hop_s = 1.5 s
        (TARGET, 2500, 1000, True),
        (TARGET, 2499, 1000, False),
        (TARGET, 1000, 1000, False),
        (TARGET, 60_000, 1000, True),
        # long after the setpoint: the distance decides, inclusive at 0.25 m, in 3-D
        ((2.0, 4.75, -1.5), 9000, 1000, True),
        ((2.0, 4.7500001, -1.5), 9000, 1000, False),
        ((2.25, 4.5, -1.5), 9000, 1000, True),
        ((2.0, 4.5, -1.25), 9000, 1000, True),  # 0.25 m below (down is positive): still arrived
        ((2.0, 4.5, -1.2), 9000, 1000, False),  # altitude counts: 0.3 m off
        ((2.09375, 4.625, -1.5), 9000, 1000, True),  # 3/32 and 4/32 m: 5/32 m on the diagonal
        ((2.1875, 4.75, -1.5), 9000, 1000, False),  # 3/16 and 4/16 m: 5/16 m, though each axis is within
        ((1.0, 4.5, -1.5), 9000, 1000, False),  # still at the previous point
        # neither clause alone is enough
        ((1.0, 4.5, -1.5), 999, 1000, False),
        # no position yet: never arrived, whatever the clock
        (None, 60_000, 1000, False),
    ],
)
def test_arrived_needs_both_the_tolerance_and_the_hop_time(
    position: tuple[float, float, float] | None, now_ms: int, since_ms: int, expected: bool
) -> None:
    assert arrived(position, now_ms, TARGET, since_ms, min_hop_s=1.5, settle_tolerance_m=0.25) is expected


def test_arrived_takes_the_mission_values_not_constants() -> None:
    p = (2.0, 4.9, -1.5)  # 0.4 m from the target (as exact as 4.9 - 4.5 is)
    assert not arrived(p, 2500, TARGET, 1000, min_hop_s=1.5, settle_tolerance_m=0.3)
    assert arrived(p, 2500, TARGET, 1000, min_hop_s=1.5, settle_tolerance_m=0.5)
    assert not arrived(TARGET, 2500, TARGET, 1000, min_hop_s=2.0, settle_tolerance_m=0.5)
    assert arrived(TARGET, 3000, TARGET, 1000, min_hop_s=2.0, settle_tolerance_m=0.5)
    # min_hop_s = 0 (allowed by the mission): at the point is enough, even at the same millisecond
    assert arrived(TARGET, 1000, TARGET, 1000, min_hop_s=0.0, settle_tolerance_m=0.05)
    # 3-4-5: 5 m away is arrived for a 5 m tolerance, not for 4.99
    far = (TARGET[0] + 3.0, TARGET[1] + 4.0, TARGET[2])
    assert arrived(far, 2500, TARGET, 1000, min_hop_s=1.5, settle_tolerance_m=5.0)
    assert not arrived(far, 2500, TARGET, 1000, min_hop_s=1.5, settle_tolerance_m=4.99)


@pytest.mark.parametrize(
    ("position", "now_ms", "min_hop_s", "expected_since_ms"),
    [
        # at the start (after take-off): counted as a whole hop already flown, so arrived at once
        (TARGET, 10_000, 1.5, 8500),
        ((2.0, 4.75, -1.5), 10_000, 1.5, 8500),  # at the tolerance exactly
        # on its way (a resume mid-hop, 0.5 m off): a full hop from now
        ((2.0, 5.0, -1.5), 10_000, 1.5, 10_000),
        (None, 10_000, 1.5, 10_000),  # no position yet
        # the allowance is rounded up to whole milliseconds: 2.01 s * 1000 is 2009.999... in binary
        (TARGET, 10_000, 2.01, 7990),
        (TARGET, 10_000, 0.0015, 9998),
        (TARGET, 10_000, 0.0, 10_000),  # no hop time: nothing to allow
        # a vehicle clock younger than the allowance (just booted): the count starts before boot
        (TARGET, 1000, 1.5, -500),
    ],
)
def test_the_first_hop_counts_from_min_hop_s_ago_only_for_a_vehicle_already_at_the_start(
    position: tuple[float, float, float] | None, now_ms: int, min_hop_s: float, expected_since_ms: int
) -> None:
    since = first_hop_since_ms(position, now_ms, TARGET, min_hop_s=min_hop_s, settle_tolerance_m=0.25)
    assert since == expected_since_ms
    # and so the step rule judges the start: arrived now exactly when the allowance was given
    at_start = position is not None and math.dist(position, TARGET) <= 0.25
    assert arrived(position, now_ms, TARGET, since, min_hop_s=min_hop_s, settle_tolerance_m=0.25) is at_start


def test_a_vehicle_on_its_way_to_the_start_waits_the_full_hop_from_now() -> None:
    p = (2.0, 5.0, -1.5)
    since = first_hop_since_ms(p, 10_000, TARGET, min_hop_s=1.5, settle_tolerance_m=0.25)
    # arrives at 11 s vehicle time: too early; at 11.5 s: a full hop after the start was set
    assert not arrived(TARGET, 11_000, TARGET, since, min_hop_s=1.5, settle_tolerance_m=0.25)
    assert not arrived(TARGET, 11_499, TARGET, since, min_hop_s=1.5, settle_tolerance_m=0.25)
    assert arrived(TARGET, 11_500, TARGET, since, min_hop_s=1.5, settle_tolerance_m=0.25)
    # the tolerance used for the allowance is the mission's: 0.5 m off is "at the start" for 0.5 m
    assert first_hop_since_ms(p, 10_000, TARGET, min_hop_s=1.5, settle_tolerance_m=0.5) == 8500
