"""Point-mass dynamics of the simulated multicopter (pure functions, no I/O).

Each axis group (horizontal plane, vertical axis, yaw) is driven towards a position target with a
time-optimal, acceleration-limited profile: the commanded speed is the largest one from which the
vehicle can still brake to rest at the target (``sqrt(2 a d)``, capped by the speed limit and by
``d / dt`` so that a step never overshoots), and the velocity follows it at the acceleration limit.
When position error and speed are both tiny the state snaps exactly onto the target, so a
stationary setpoint is reached exactly, with zero speed, without endless oscillation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec = tuple[float, ...]

SNAP_DISTANCE_M = 0.005
"""Position error below which the state snaps onto the target (when slow enough)."""
SNAP_SPEED_M_S = 0.1
"""Speed below which the state may snap onto the target."""
BRAKE_MARGIN = 0.9
"""Fraction of the acceleration limit used for planned braking (headroom for the discrete steps)."""


def norm(v: Sequence[float]) -> float:
    """Euclidean norm."""
    return math.sqrt(sum(x * x for x in v))


def limit_norm(v: Sequence[float], max_norm: float) -> Vec:
    """Scale ``v`` down to ``max_norm`` if it is longer."""
    n = norm(v)
    if n <= max_norm or n == 0.0:
        return tuple(v)
    k = max_norm / n
    return tuple(x * k for x in v)


def track_velocity(
    pos: Sequence[float], vel: Sequence[float], vel_target: Sequence[float], max_accel: float, dt: float
) -> tuple[Vec, Vec]:
    """Accelerate (at most ``max_accel``) towards ``vel_target`` for ``dt``; return new (pos, vel)."""
    dv = limit_norm([t - v for t, v in zip(vel_target, vel, strict=True)], max_accel * dt)
    new_vel = tuple(v + d for v, d in zip(vel, dv, strict=True))
    new_pos = tuple(p + 0.5 * (v0 + v1) * dt for p, v0, v1 in zip(pos, vel, new_vel, strict=True))
    return new_pos, new_vel


def approach(
    pos: Sequence[float],
    vel: Sequence[float],
    target: Sequence[float],
    max_speed: float,
    max_accel: float,
    dt: float,
) -> tuple[Vec, Vec]:
    """One step of the time-optimal approach of ``target``; return new (pos, vel).

    Works for any dimension (1 for the vertical axis, 2 for the horizontal plane).
    """
    err = [t - p for t, p in zip(target, pos, strict=True)]
    dist = norm(err)
    if dist <= SNAP_DISTANCE_M and norm(vel) <= SNAP_SPEED_M_S:
        return tuple(target), tuple(0.0 for _ in pos)
    speed = min(max_speed, math.sqrt(2.0 * BRAKE_MARGIN * max_accel * dist), dist / dt)
    vel_target = tuple(e / dist * speed for e in err) if dist > 0.0 else tuple(0.0 for _ in pos)
    return track_velocity(pos, vel, vel_target, max_accel, dt)


def approach_vertical(
    down: float,
    vd: float,
    target_down: float,
    max_up: float,
    max_down: float,
    max_accel: float,
    dt: float,
) -> tuple[float, float]:
    """Vertical (NED down) version of :func:`approach` with separate climb/descent speed limits."""
    limit = max_down if target_down > down else max_up
    (new_down,), (new_vd,) = approach((down,), (vd,), (target_down,), limit, max_accel, dt)
    return new_down, new_vd


def wrap_pi(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def approach_yaw(yaw: float, target: float, max_rate: float, dt: float) -> tuple[float, float]:
    """Turn towards ``target`` at most ``max_rate`` (rad/s); return new (yaw, yaw_rate)."""
    err = wrap_pi(target - yaw)
    step = max(-max_rate * dt, min(max_rate * dt, err))
    if abs(err - step) < 1e-9:
        return wrap_pi(target), step / dt
    return wrap_pi(yaw + step), step / dt


def stopping_point(pos: Sequence[float], vel: Sequence[float], max_accel: float) -> Vec:
    """Where the vehicle comes to rest when braking at ``BRAKE_MARGIN * max_accel`` from ``vel``."""
    speed = norm(vel)
    if speed == 0.0 or max_accel <= 0.0:
        return tuple(pos)
    dist = speed * speed / (2.0 * BRAKE_MARGIN * max_accel)
    return tuple(p + v / speed * dist for p, v in zip(pos, vel, strict=True))


XY_VEL_TIME_CONSTANT_S = 1.0 / 6.0
"""Velocity-loop response of the offboard position controller (lumps PX4's velocity PID, attitude
and thrust response); with ``RESPONSE_LATENCY_S`` calibrated to PX4's 1 m hop times."""
RESPONSE_LATENCY_S = 0.4
"""Delay between an offboard position setpoint's arrival and the controller acting on it (PX4's
estimator delay, control chain and motor response, lumped)."""


def position_control(
    pos: Sequence[float],
    vel: Sequence[float],
    target: Sequence[float],
    ff_vel: Sequence[float],
    gain: float,
    max_speed: float,
    max_accel: float,
    dt: float,
    vel_time_constant_s: float = XY_VEL_TIME_CONSTANT_S,
) -> tuple[Vec, Vec]:
    """One step of PX4's cascaded position controller for a direct (offboard) position setpoint.

    PX4's ``mc_pos_control`` has no trajectory smoothing for offboard position setpoints: the velocity
    setpoint is ``MPC_XY_P * (target - pos)`` (plus feed-forward), capped at the speed limit; the
    velocity follows it as a first-order loop (``vel_time_constant_s``), the acceleration capped at
    ``max_accel``. The approach is therefore exponential (rate ``gain``), not time-optimal. Within
    ``SNAP_DISTANCE_M`` at low speed and without feed-forward the state snaps exactly onto the target.
    """
    err = [t - p for t, p in zip(target, pos, strict=True)]
    if not any(ff_vel) and norm(err) <= SNAP_DISTANCE_M and norm(vel) <= SNAP_SPEED_M_S * 0.1:
        return tuple(target), tuple(0.0 for _ in pos)
    vel_sp = limit_norm([gain * e + f for e, f in zip(err, ff_vel, strict=True)], max_speed)
    k = min(1.0, dt / vel_time_constant_s)
    dv = limit_norm([(s - v) * k for s, v in zip(vel_sp, vel, strict=True)], max_accel * dt)
    new_vel = tuple(v + d for v, d in zip(vel, dv, strict=True))
    new_pos = tuple(p + 0.5 * (v0 + v1) * dt for p, v0, v1 in zip(pos, vel, new_vel, strict=True))
    return new_pos, new_vel
