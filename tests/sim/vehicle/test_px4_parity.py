"""The bundled vehicle behaves like PX4 v1.16 where it used to be kinder (facts observed on a PX4 v1.16
SIH SITL quadrotor): takeoff altitude semantics, the OFFBOARD entry rule, MAVSDK's health and offboard
example, the position-noise statistics while hovering and the 1 m hop times.

Socket-free tests drive ``Flight`` (the vehicle's model) directly with a fixed seed; the others fly the
real vehicle over UDP MAVLink with pymavlink or MAVSDK 4.1 as independent clients.
"""

from __future__ import annotations

import asyncio
import math
import statistics
import time
from typing import Any

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink.dialects.v20 import common as mavlink

from planner.math.radar import Pose, RadarConfig
from planner.protocol import px4_modes
from planner.protocol.frames import MissionFrame
from planner.random_streams import measurement_rngs
from sim.radar_outbox import ZenohOutbox
from sim.radar_plugin import RadarPlugin
from sim.radar_vehicle import attach_to_vehicle
from sim.sensors import WorldSensors
from sim.vehicle import Vehicle, VehicleConfig
from sim.vehicle.commander import MavResult
from sim.vehicle.config import params_from_config
from sim.vehicle.flight import Flight
from sim.vehicle.land_detector import LandedState
from sim.vehicle.noise import PositionNoise
from sim.vehicle.offboard import OffboardSetpoint
from sim.vehicle.settling import SettledPose
from sim.world import load_world
from tests.ports import free_udp_port
from tests.vehicle_helpers import MavClient, SetpointStreamer, VehicleRunner, client, run_flight, wait_for
from tests.zenoh_helpers import WORLD, zenoh_client, zenoh_router

M = mavlink
DT = 0.02
OFFBOARD = px4_modes.mode_by_name("OFFBOARD")
SEED = 1
"""Fixed seed of the noise statistics (the model is deterministic per physics step)."""

# ---------------------------------------------------------------------------------- socket-free


def _flight(
    noise: float, seed: int = SEED, is_blocked: Any = None, estimate_error_m: float = 0.0
) -> tuple[Flight, list[str]]:
    texts: list[str] = []
    params = params_from_config(VehicleConfig())
    flight = Flight(
        params,
        (0.0, 0.0, 0.0),
        0.0,
        "AUTO.LOITER",
        lambda s, t: texts.append(t),
        is_blocked,
        noise=PositionNoise(noise, seed, estimate_error_m),
    )
    return flight, texts


def _run(f: Flight, seconds: float, t: float, sp: OffboardSetpoint | None = None) -> float:
    return run_flight(f, seconds, t, sp, DT)


def _hovering_in_offboard(
    noise: float, seed: int = SEED, is_blocked: Any = None, estimate_error_m: float = 0.0
) -> tuple[Flight, float]:
    f, _ = _flight(noise, seed, is_blocked, estimate_error_m)
    assert f.arm() == MavResult.ACCEPTED and f.takeoff(1.5) == MavResult.ACCEPTED
    sp = OffboardSetpoint(north=0.0, east=0.0, down=-1.5, yaw=0.0)
    t = _run(f, 5.0, 0.0, sp)
    assert f.set_mode(OFFBOARD, t) == MavResult.ACCEPTED
    return f, _run(f, 20.0, t, sp)  # the wander reaches its stationary spread


def _acf_time_s(x: np.ndarray, sample_s: float) -> float:
    """Lag at which the normalised autocorrelation first falls below 1/e."""
    x = x - x.mean()
    spec = np.fft.rfft(x, 2 * len(x))
    ac = np.fft.irfft(spec * np.conj(spec))[: len(x)]
    return float(np.argmax(ac / ac[0] < 1.0 / math.e)) * sample_s


def _hover_stats(noise: float, seconds: float = 600.0) -> dict[str, float]:
    """LOCAL_POSITION_NED-like samples (the estimate, every 2nd physics step) vs the setpoint."""
    f, t = _hovering_in_offboard(noise)
    sp = OffboardSetpoint(north=0.0, east=0.0, down=-1.5, yaw=0.0)
    pos, vel = [], []
    for i in range(int(seconds / DT)):
        t += DT
        f.on_setpoint(sp, t)
        f.step(DT, t)
        if i % 2 == 0:
            pos.append(f.estimate_pos)
            vel.append(f.estimate_vel)
    p, v = np.array(pos), np.array(vel)
    h, z, speed = np.hypot(p[:, 0], p[:, 1]), np.abs(p[:, 2] + 1.5), np.hypot(v[:, 0], v[:, 1])
    return {
        "h_mean": float(h.mean()),
        "h_p95": float(np.percentile(h, 95)),
        "v_mean": float(z.mean()),
        "v_p95": float(np.percentile(z, 95)),
        "speed_mean": float(speed.mean()),
        "speed_p95": float(np.percentile(speed, 95)),
        "acf_pos_n_s": _acf_time_s(p[:, 0], 2 * DT),
        "acf_pos_e_s": _acf_time_s(p[:, 1], 2 * DT),
        "acf_vel_n_s": _acf_time_s(v[:, 0], 2 * DT),
        "acf_vel_e_s": _acf_time_s(v[:, 1], 2 * DT),
    }


def test_hover_noise_statistics_match_px4_at_stock_noise() -> None:
    """600 s of hover, seed 1. PX4 v1.16 SIH, stock noise: horizontal error mean 0.34-0.42 m, p95
    0.70-0.76 m; vertical mean 0.08-0.18 m, p95 0.19-0.37 m; speed mean ~0.35 m/s, p95 ~0.6 m/s;
    autocorrelation ~2 s (1.6-2.6 s per axis) for position, ~1.3 s for velocity. Tolerances: the
    measured ranges (+-0.02 m on the horizontal p95 range for sampling), speed mean +-0.05 m/s, speed
    p95 +0.15 / -0.1 m/s (the model's Gaussian speed has a heavier tail: ~0.7), velocity
    autocorrelation 1.0-1.7 s."""
    s = _hover_stats(1.0)
    assert 0.34 <= s["h_mean"] <= 0.42, s
    assert 0.68 <= s["h_p95"] <= 0.78, s
    assert 0.08 <= s["v_mean"] <= 0.18 and 0.19 <= s["v_p95"] <= 0.37, s
    assert 0.30 <= s["speed_mean"] <= 0.40 and 0.5 <= s["speed_p95"] <= 0.75, s
    assert 1.6 <= s["acf_pos_n_s"] <= 2.6 and 1.6 <= s["acf_pos_e_s"] <= 2.6, s
    assert 1.0 <= s["acf_vel_n_s"] <= 1.7 and 1.0 <= s["acf_vel_e_s"] <= 1.7, s


def test_hover_noise_statistics_at_a_quarter_of_the_noise() -> None:
    """PX4 at a quarter of the sensor noise: horizontal mean 0.13 m, p95 0.19 m; speed mean 0.19 m/s,
    p95 0.27 m/s. Tolerances: mean +-0.03 m, speed mean +-0.04 m/s; the p95 values of the model are
    higher (Gaussian tails; PX4's low-noise error is more ring-like): p95 <= 0.27 m and <= 0.42 m/s."""
    s = _hover_stats(0.25)
    assert 0.10 <= s["h_mean"] <= 0.16 and 0.15 <= s["h_p95"] <= 0.27, s
    assert 0.15 <= s["speed_mean"] <= 0.23 and 0.2 <= s["speed_p95"] <= 0.42, s
    assert s["v_mean"] < 0.08, s


def test_noise_zero_is_exact_and_noise_is_deterministic_per_seed() -> None:
    f, t = _hovering_in_offboard(0.0)
    assert f.noise is None
    assert f.pos == f.nom_pos == f.estimate_pos == (0.0, 0.0, -1.5)
    assert f.vel == f.estimate_vel == (0.0, 0.0, 0.0) and f.settled

    def trajectory(seed: int) -> list[tuple[float, ...]]:
        g, t = _hovering_in_offboard(1.0, seed)
        sp = OffboardSetpoint(north=1.0, east=0.0, down=-1.5, yaw=0.0)
        out: list[tuple[float, ...]] = []
        for _ in range(200):
            t = _run(g, DT, t, sp)
            out.append((*g.pos, *g.estimate_pos, *g.estimate_vel))
        assert g.nom_pos[0] > 0.0  # the nominal state hops, undisturbed
        return out

    a, b, c = trajectory(7), trajectory(7), trajectory(8)
    assert a == b and a != c


def test_settle_events_fire_with_noise_on_the_nominal_state() -> None:
    """The radar plugin's push path: the vehicle still reports "settled" with noise, judged on the
    undisturbed (nominal) state, while the true and the reported poses (with an EKF error) wander
    around it."""
    f, t = _hovering_in_offboard(1.0, estimate_error_m=0.08)
    poses: list[SettledPose] = []
    f.settled_listeners.append(poses.append)
    sp = OffboardSetpoint(north=1.0, east=0.0, down=-1.5, yaw=0.0)
    _run(f, 8.0, t, sp)
    assert len(poses) == 1
    pose = poses[0]
    assert math.dist((pose.north_m, pose.east_m, pose.down_m), (1.0, 0.0, -1.5)) <= 0.02
    assert pose.true_ned_m is not None and pose.estimate_ned_m is not None
    assert pose.true_ned_m != pose.estimate_ned_m and math.dist(pose.true_ned_m, (1.0, 0.0, -1.5)) < 1.5


def test_wander_never_enters_a_blocked_point() -> None:
    """Three times PX4's noise, hovering 0.3 m from a wall: the true vehicle never enters it and no
    collision is counted (collisions stay command-driven)."""

    def blocked(n: float, e: float) -> bool:
        return n >= 0.3

    f, t = _hovering_in_offboard(3.0, is_blocked=blocked)
    sp = OffboardSetpoint(north=0.0, east=0.0, down=-1.5, yaw=0.0)
    closest = -math.inf
    for _ in range(int(120.0 / DT)):
        t = _run(f, DT, t, sp)
        assert not blocked(*f.pos[:2])
        closest = max(closest, f.pos[0])
    assert f.collisions == 0 and closest > 0.2  # it did get close: the wall constrained the wander


def test_wander_beside_a_corner_never_traps_the_vehicle() -> None:
    """Regression (default mission at PX4 noise): the wander left the true vehicle beside an object's
    corner; every step of the straight way to the next lattice point clipped the corner, the vehicle
    stopped there for good and the daemon timed out. Now it rejoins its (free) nominal path."""

    def blocked(n: float, e: float) -> bool:  # an object whose corner is at (0.3, 0.3)
        return n >= 0.3 and e >= 0.3

    f, t = _hovering_in_offboard(1.0, is_blocked=blocked)
    f.state.pos, f.state.vel = (0.29, 0.5, f.pos[2]), (0.0, 0.0, 0.0)  # where the wander took it, free
    target = OffboardSetpoint(north=1.0, east=0.0, down=-1.5, yaw=0.0)  # free: e < 0.3
    for _ in range(int(6.0 / DT)):
        t = _run(f, DT, t, target)
        assert not blocked(*f.pos[:2])
    assert math.dist(f.pos[:2], (1.0, 0.0)) < 0.8 and f.collisions == 0


HOP_MEDIANS_S = {0.75: 0.88, 0.5: 1.35, 0.35: 1.67, 0.2: 2.1}
"""PX4 v1.16 SIH at a quarter of the noise: median time from the setpoint change until the reported
position is first within r of a 1 m-away target."""


def _first_within(f: Flight, t: float, target: tuple[float, float]) -> tuple[dict[float, float], float]:
    sp = OffboardSetpoint(north=target[0], east=target[1], down=-1.5, yaw=0.0)
    t0 = t
    got: dict[float, float] = {}
    while len(got) < len(HOP_MEDIANS_S) or t - t0 < 3.0:
        t = _run(f, DT, t, sp)
        e = f.estimate_pos
        for r in HOP_MEDIANS_S:
            if r not in got and math.dist(e[:2], target) <= r:
                got[r] = t - t0
        assert t - t0 < 10.0
    return got, t


def test_one_metre_hop_times_match_px4_noise_free() -> None:
    """Noise 0: within 0.2 s of PX4's medians (the model: delay 0.4 s, MPC_XY_P = 0.95, velocity loop
    time constant 1/6 s, no trajectory smoothing)."""
    f, t = _hovering_in_offboard(0.0)
    got, t = _first_within(f, t, (1.0, 0.0))
    for r, px4_s in HOP_MEDIANS_S.items():
        assert abs(got[r] - px4_s) <= 0.2, (r, got[r], px4_s)
    assert f.pos[0] <= 1.0 + 1e-9  # no overshoot


def test_one_metre_hop_times_at_a_quarter_of_the_noise() -> None:
    """20 hops back and forth at noise 0.25 (seed 1): medians within 0.25 s of PX4's."""
    f, t = _hovering_in_offboard(0.25)
    times: dict[float, list[float]] = {r: [] for r in HOP_MEDIANS_S}
    for k in range(20):
        got, t = _first_within(f, t, (float((k + 1) % 2), 0.0))
        for r, s in got.items():
            times[r].append(s)
    for r, px4_s in HOP_MEDIANS_S.items():
        assert abs(statistics.median(times[r]) - px4_s) <= 0.25, (r, statistics.median(times[r]))


def test_takeoff_semantics_like_px4_navigator() -> None:
    """Below the current altitude: accepted, "Already higher than takeoff altitude", no climb; in the
    air it holds its altitude; NaN: current altitude + MIS_TAKEOFF_ALT."""
    f, texts = _flight(0.0)
    f.arm()
    assert f.takeoff(-486.5) == MavResult.ACCEPTED and f.mode_name == "AUTO.TAKEOFF"
    assert "Already higher than takeoff altitude" in texts
    t = _run(f, 5.0, 0.0)
    assert f.landed_state == LandedState.ON_GROUND and f.pos[2] == 0.0 and f.mode_name == "AUTO.TAKEOFF"
    t = _run(f, 5.5, t)
    assert not f.armed  # COM_DISARM_PRFLT (10 s) disarms the vehicle that never took off
    f.arm()
    f.takeoff(None)
    t = _run(f, 6.0, t)
    assert f.mode_name == "AUTO.LOITER" and abs(f.altitude_m - f.params.value("MIS_TAKEOFF_ALT")) < 1e-9
    f.takeoff(1.0)  # below the current 2.5 m: not descending
    t = _run(f, 3.0, t)
    assert f.mode_name == "AUTO.LOITER" and abs(f.altitude_m - 2.5) < 1e-9


def test_offboard_rule_is_com_of_loss_t_only() -> None:
    """One setpoint is enough, a 1.5 Hz stream keeps OFFBOARD for 8 s, loss after COM_OF_LOSS_T;
    disarmed, OFFBOARD is selectable without setpoints but arming is then refused."""
    f, texts = _flight(0.0)
    assert f.set_mode(OFFBOARD, 0.0) == MavResult.ACCEPTED and not f.armed  # disarmed: always allowed
    assert f.arm() == MavResult.TEMPORARILY_REJECTED and "Arming denied" in texts[-1]
    f.set_mode(px4_modes.mode_by_name("AUTO.LOITER"), 0.0)
    f.arm()
    f.takeoff(1.5)
    t = _run(f, 5.0, 0.0)
    sp = OffboardSetpoint(north=0.0, east=0.0, down=-1.5, yaw=0.0)
    assert f.set_mode(OFFBOARD, t) == MavResult.TEMPORARILY_REJECTED  # armed, no setpoint
    f.on_setpoint(sp, t)
    assert f.set_mode(OFFBOARD, t) == MavResult.ACCEPTED  # one single setpoint
    for _ in range(12):  # 8 s at 1.5 Hz
        t = _run(f, 1.0 / 1.5, t)
        f.on_setpoint(sp, t)
        assert f.mode_name == "OFFBOARD"
    last = t
    while f.mode_name == "OFFBOARD":
        t = _run(f, DT, t)
    assert 1.0 <= t - last <= 1.0 + 2 * DT and f.mode_name == "POSCTL"  # COM_OBL_RC_ACT default 0


# ---------------------------------------------------------------------------------- real MAVLink

SPEEDUP = 10.0


def _config(port: int, noise: float = 0.0, **fields: Any) -> VehicleConfig:
    return VehicleConfig(
        position_noise=noise,
        remote_port=port,
        listen_host="127.0.0.1",
        listen_port=0,
        speedup=SPEEDUP,
        **fields,
    )


def _landed_state(conn: MavClient) -> int:
    msg = conn.recv("EXTENDED_SYS_STATE", 5)
    assert msg is not None
    return int(msg.landed_state)


def _home_amsl_m(conn: MavClient) -> float:
    assert conn.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    home = conn.recv("HOME_POSITION", 5)
    assert home is not None
    return float(home.altitude) / 1000.0


@pytest.mark.timeout(60)
def test_takeoff_param7_is_amsl_over_mavlink() -> None:
    """param7 = 1.5 (a relative height, ~486 m below home): ACCEPTED, AUTO.TAKEOFF, stays ON_GROUND for
    5 s of sim time; param7 = home AMSL + 2 climbs to 2 m; a fresh vehicle with NaN param7 climbs to
    MIS_TAKEOFF_ALT set by PARAM_SET (what MAVSDK does)."""
    nan = math.nan
    port = free_udp_port()
    with VehicleRunner(_config(port)) as runner, client(port) as conn:
        assert conn.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        ack = conn.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, 1.5)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        conn.wait_heartbeat_mode("TAKEOFF")
        text = conn.recv("STATUSTEXT", 5, lambda m: "Already higher" in m.text)
        assert text is not None and text.severity == M.MAV_SEVERITY_CRITICAL
        t0 = runner.v.now()
        while runner.v.now() - t0 < 5.0:
            assert _landed_state(conn) == M.MAV_LANDED_STATE_ON_GROUND
        assert runner.v.position_ned[2] == 0.0 and runner.v.mode_name == "AUTO.TAKEOFF"
        ack = conn.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, _home_amsl_m(conn) + 2.0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        conn.wait_heartbeat_mode("LOITER", 20)
        assert abs(-runner.v.position_ned[2] - 2.0) < 0.1
        assert _landed_state(conn) == M.MAV_LANDED_STATE_IN_AIR
    port = free_udp_port()
    with VehicleRunner(_config(port)) as runner, client(port) as conn:
        conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)
        assert conn.recv("PARAM_VALUE", 5, lambda m: m.param_id == "MIS_TAKEOFF_ALT") is not None
        assert conn.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        ack = conn.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        conn.wait_heartbeat_mode("LOITER", 20)
        assert abs(-runner.v.position_ned[2] - 3.0) < 0.1


def _takeoff(conn: MavClient, runner: VehicleRunner, alt_m: float) -> None:
    assert conn.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    nan = math.nan
    ack = conn.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, _home_amsl_m(conn) + alt_m)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    conn.wait_heartbeat_mode("LOITER", 20)


@pytest.mark.timeout(60)
def test_offboard_entry_and_loss_over_mavlink() -> None:
    """Wall-clock rules at speedup 10: one setpoint then DO_SET_MODE at once is ACCEPTED; a 1.5 Hz
    stream keeps OFFBOARD (4 s); no setpoint for COM_OF_LOSS_T -> failsafe (Position, PX4's default
    COM_OBL_RC_ACT) within 1.0-1.3 s."""
    port = free_udp_port()
    with VehicleRunner(_config(port)) as runner, client(port) as conn:
        _takeoff(conn, runner, 1.5)
        streamer = SetpointStreamer(conn)
        streamer.set(*runner.v.position_ned)
        streamer.send_once()
        ack = conn.set_mode(6)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        conn.wait_heartbeat_mode("OFFBOARD")
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:
            time.sleep(1.0 / 1.5)
            streamer.send_once()
            assert runner.v.mode_name == "OFFBOARD"
        time.sleep(0.1)  # the last setpoint has arrived
        last = runner.v.flight.offboard.last_time
        wait_for(lambda: runner.v.mode_name != "OFFBOARD", 5, "offboard loss failsafe")
        failsafe = runner.v.flight.failsafe  # when the vehicle acted, not when this thread looked
        assert failsafe is not None and runner.v.mode_name == "POSCTL"
        assert 1.0 <= (failsafe.since_s - last) / SPEEDUP <= 1.3
        assert conn.recv("STATUSTEXT", 5, lambda m: "Failsafe" in m.text) is not None


@pytest.mark.timeout(60)
def test_offboard_without_setpoint_disarmed_then_arming_refused() -> None:
    port = free_udp_port()
    with VehicleRunner(_config(port)), client(port) as conn:
        ack = conn.set_mode(6, armed=False)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        conn.wait_heartbeat_mode("OFFBOARD")
        sys_status = conn.recv("SYS_STATUS", 5)
        assert sys_status is not None and not sys_status.onboard_control_sensors_health & (
            M.MAV_SYS_STATUS_PREARM_CHECK
        )
        ack = conn.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert conn.recv("STATUSTEXT", 5, lambda m: "Arming denied" in m.text) is not None


@pytest.mark.timeout(60)
@pytest.mark.parametrize("estimate_error_m", [0.0, 0.08])
def test_local_position_carries_the_noisy_estimate(estimate_error_m: float) -> None:
    """Default noise (1) over UDP: LOCAL_POSITION_NED wanders around the setpoint like PX4's (30 s of
    sim hover; 0.15-0.7 m mean, a short sample); it is the truth unless an EKF error is set."""
    port = free_udp_port()
    config = VehicleConfig(
        remote_port=port,
        listen_host="127.0.0.1",
        listen_port=0,
        speedup=SPEEDUP,
        position_estimate_error_m=estimate_error_m,
    )
    assert config.position_noise == 1.0  # on by default
    with VehicleRunner(config) as runner, client(port) as conn:
        _takeoff(conn, runner, 1.5)
        streamer = SetpointStreamer(conn, rate_hz=20.0)
        streamer.set(0.0, 0.0, -1.5)
        streamer.start()
        try:
            wait_for(lambda: streamer.sent >= 2, 5, "setpoints")
            assert conn.set_mode(6).result == M.MAV_RESULT_ACCEPTED
            t0 = runner.v.now()
            while runner.v.now() - t0 < 10.0:  # the wander builds up
                time.sleep(0.05)
            errors, diff_truth, estimate_vs_truth = [], [], []
            vehicle = runner.v

            def estimate_off_truth_m() -> float:  # one physics state: run on the vehicle's thread
                return math.dist(vehicle.estimated_position_ned[:2], vehicle.position_ned[:2])

            t0 = runner.v.now()
            while runner.v.now() - t0 < 30.0:
                msg = conn.recv("LOCAL_POSITION_NED", 2)
                assert msg is not None
                errors.append(math.hypot(msg.x, msg.y))
                # the truth as the vehicle has it now: a physics tick may have passed since msg was sent
                diff_truth.append(math.dist((msg.x, msg.y), runner.v.position_ned[:2]))
                estimate_vs_truth.append(runner.call(estimate_off_truth_m))
        finally:
            streamer.stop()
    assert 0.15 <= statistics.mean(errors) <= 0.7, statistics.mean(errors)
    if estimate_error_m:
        assert statistics.mean(diff_truth) > 0.02  # the estimate is not the truth
        assert statistics.mean(estimate_vs_truth) > 0.02
    else:
        assert max(estimate_vs_truth) == 0.0  # the estimate is where the vehicle really is
        # on the wire too (float32); the median, as a sample read after the next tick differs by its motion
        assert statistics.median(diff_truth) < 1e-6


async def _mavsdk_session(port: int, body: Any) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None
        await body(system)


@pytest.mark.timeout(90)
def test_mavsdk_health_loop_ends_and_offboard_example_without_sleep_works() -> None:
    """MAVSDK 4.1 against the default (noisy) vehicle: the usual "wait until health is ok" loop ends
    (global and home position ok, armable); MIS_TAKEOFF_ALT + NaN takeoff; then MAVSDK's offboard
    example: one ``set_position_ned`` and ``start()`` at once, no sleep."""
    port = free_udp_port()
    config = VehicleConfig(remote_port=port, listen_host="127.0.0.1", listen_port=0, speedup=4.0)

    async def body(system: Any) -> None:
        tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

        async def wait_health() -> Any:
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok:
                    return h

        health = await asyncio.wait_for(wait_health(), 10.0)
        assert health.is_local_position_ok and health.is_armable
        await action.set_takeoff_altitude(2.0)
        await action.arm()
        await action.takeoff()
        deadline = time.monotonic() + 20
        while str((await tel.flight_mode()).name) != "HOLD" or not await tel.in_air():
            assert time.monotonic() < deadline, "no HOLD after takeoff"
            await asyncio.sleep(0.05)
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -2.0, 0.0))
        await offboard.start()  # no sleep before: PX4 v1.16 accepts this
        deadline = time.monotonic() + 5
        while str((await tel.flight_mode()).name) != "OFFBOARD":
            assert time.monotonic() < deadline, "MAVSDK never saw OFFBOARD"
            await asyncio.sleep(0.05)
        await offboard.set_position_ned(PositionNedYaw(1.0, 0.0, -2.0, 0.0))
        await asyncio.sleep(1.5)  # 6 s of sim time
        pv = await tel.position_velocity_ned()
        assert math.dist((pv.position.north_m, pv.position.down_m), (1.0, -2.0)) < 1.5
        await offboard.stop()

    async def main() -> None:
        vehicle = Vehicle(config)
        await vehicle.start()
        try:
            await _mavsdk_session(port, body)
            assert vehicle.mode_name != "OFFBOARD" and abs(vehicle.nominal_position_ned[0] - 1.0) < 0.2
        finally:
            await vehicle.stop()

    asyncio.run(main())


@pytest.mark.timeout(60)
def test_radar_measures_at_the_true_pose_and_stamps_the_reported_one() -> None:
    """Real Zenoh: the plugin attached to a noisy vehicle with an EKF error (on the ground at the start
    point, where truth = the lattice point) draws the energies of the true pose and stamps the estimate."""
    radar, start, seed = RadarConfig(array="10x10"), (1.0, 4.5), 3
    frame = MissionFrame(0.0, 0.0, 1.5)
    world = load_world(WORLD)
    port = free_udp_port()
    config = _config(
        port, noise=1.0, home_ned_m=(start[0], start[1], 0.0), seed=5, position_estimate_error_m=0.08
    )
    with zenoh_router() as ep, zenoh_client(ep) as session, VehicleRunner(config) as runner:

        async def main() -> Any:
            plugin = RadarPlugin(
                ZenohOutbox(session, "noisy"),
                world=world,
                radar=radar,
                seed=seed,
                frame=frame,
                start_xy=start,
            )
            async with plugin:
                attach_to_vehicle(plugin, runner.v)
                await asyncio.sleep(0.5)
                vp = plugin.current_pose()
                assert vp is not None
                return vp, plugin.make_scan(0, vp)

        vp, msg = asyncio.run(main())
    assert vp.true_pose is not None and (vp.true_pose.north_m, vp.true_pose.east_m) == start
    stamped = (msg.pose.north_m, msg.pose.east_m)
    assert stamped != start and math.dist(stamped, start) < 0.5  # the estimate, not the truth
    rng, _ = measurement_rngs(seed, 0)
    expected = WorldSensors(world, radar).scan(Pose(*start), rng).energy_j
    assert np.array_equal(msg.energy_j, expected)


def test_position_gains_are_px4_parameters() -> None:
    """MPC_XY_P / MPC_Z_P exist with PX4's defaults (the gains of the offboard position controller)."""
    params = params_from_config(VehicleConfig())
    assert params.value("MPC_XY_P") == pytest.approx(0.95) and params.value("MPC_Z_P") == 1.0


def test_proximity_verdict_is_for_the_commanded_lattice_point_despite_the_wander() -> None:
    """Regression (found flying the default mission with noise, seed 1): at lattice point (8, 4.5),
    just north of the wall's east end, the vehicle wandered to (8.3, 4.6); a verdict taken from the
    true pose alone cleared -y, the planner commanded (8, 4.5) -> (8, 3.5), into the wall."""
    from planner.math.lattice import ACTION_NAMES
    from planner.protocol.frames import NedPose
    from sim.settle import VehiclePose

    radar, frame, world = RadarConfig(array="10x10"), MissionFrame(0.0, 0.0, 1.5), load_world(WORLD)
    sensors = WorldSensors(world, radar)
    minus_y = ACTION_NAMES.index("-y")
    assert sensors.proximity(8.3, 4.6)[minus_y]  # the trap: free from where the wander took it
    assert not sensors.proximity(8.0, 4.5)[minus_y]

    async def main() -> Any:
        with zenoh_router() as ep, zenoh_client(ep) as session:
            plugin = RadarPlugin(
                ZenohOutbox(session, "w"), world=world, radar=radar, seed=1, frame=frame, start_xy=(1.0, 4.5)
            )
            async with plugin:
                vp = VehiclePose(
                    10.0,
                    NedPose(8.25, 4.62, -1.5, 0.0),
                    (0.0, 0.0, 0.0),
                    true_pose=NedPose(8.3, 4.6, -1.5, 0.0),
                    nominal_pose=NedPose(8.0, 4.5, -1.5, 0.0),
                )
                return plugin.make_scan(5, vp)

    msg = asyncio.run(main())
    assert msg.proximity_free[minus_y] is False
    both = sensors.proximity(8.0, 4.5) & sensors.proximity(8.3, 4.6)
    assert msg.proximity_free == tuple(bool(v) for v in both)
