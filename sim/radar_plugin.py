"""Simulated radar payload on Zenoh: scans of the true world at the vehicle's true pose, stamped with
the pose the vehicle reports.

Publishes one scan on ``radarnav/<id>/radar/scan`` each time the vehicle settles on a lattice point,
answers the queryable ``radarnav/<id>/radar/trigger`` (optionally ``?step=k``) with a scan taken now,
and holds the liveliness token ``radarnav/<id>/alive`` while it runs (docs/interfaces.md §3).

Measurements equal the offline simulator's:

* **True pose, reported pose.** The world is measured where the vehicle really is
  (``VehiclePose.true_pose``; the reported pose when the truth is unknown, e.g. beside a real PX4)
  and the scan is stamped with the pose the vehicle *reports* (``VehiclePose.pose``, its estimate),
  as a real radar beside PX4 would do it. Without position noise both are the same.
* **Snapping.** The true NED pose is mapped to the grid frame (``MissionFrame``) and snapped
  to the nearest point of the 1 m UAV lattice (start + integer metres) when within
  ``SNAP_TOL_M`` = 0.10 m; otherwise the true pose is used. The forward model, the proximity verdict
  and the detector are all evaluated at that point, so a vehicle hovering 3 cm off the point gives the
  same energies as the offline simulator at the exact point (the planner snaps with the same rule).
* **Steps.** The first settled lattice point (the mission start) is step -1, every following settled
  point that differs from the previous one is the next step (0, 1, ...). A trigger ``?step=k`` (or
  ``publish_scan(step=k)``) sets the counter to ``k`` at the current point: that is how the planner
  re-aligns after a restart or after a hover move (which the settle detector cannot see).
* **Random streams.** Step ``k >= 0`` draws its scan from ``step_rng(seed, STREAM_RADAR, k)`` and its
  detection from ``step_rng(seed, STREAM_DETECTOR, k)``. Step -1 (``step_rng`` takes no negative
  index) uses ``step_rng(seed, STREAM + INITIAL_STREAM_OFFSET, 0)``; unscheduled scans (a trigger
  without ``step``) use ``step_rng(seed, STREAM + ON_DEMAND_STREAM_OFFSET, n)`` for the n-th one.

Zenoh callbacks run on Zenoh's threads; they only copy the data and hand it to the asyncio loop with
``loop.call_soon_threadsafe``. All state lives on the loop thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

from planner.math.radar import Pose, RadarConfig
from planner.protocol.frames import SNAP_TOL_M, Lattice, MissionFrame, NedPose
from planner.protocol.scan import (
    VEHICLE_ID_RE,
    ArrayConfig,
    DetectorStatistic,
    ScanMessage,
    encode_scan,
)
from planner.protocol.zenoh_config import alive_key, scan_key, trigger_key
from sim.sensors import STREAM_DETECTOR, STREAM_RADAR, WorldSensors, step_rng
from sim.world import World

log = logging.getLogger(__name__)

INITIAL_STREAM_OFFSET = 1000
ON_DEMAND_STREAM_OFFSET = 2000


def measurement_rngs(seed: int, step: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(radar, detector) generators of mission step ``step`` (-1 = the scan at the start point)."""
    if step >= 0:
        return step_rng(seed, STREAM_RADAR, step), step_rng(seed, STREAM_DETECTOR, step)
    if step == -1:
        return (
            step_rng(seed, STREAM_RADAR + INITIAL_STREAM_OFFSET, 0),
            step_rng(seed, STREAM_DETECTOR + INITIAL_STREAM_OFFSET, 0),
        )
    raise ValueError(f"step must be >= -1, got {step}")


def on_demand_rngs(seed: int, n: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(radar, detector) generators of the n-th unscheduled scan."""
    return (
        step_rng(seed, STREAM_RADAR + ON_DEMAND_STREAM_OFFSET, n),
        step_rng(seed, STREAM_DETECTOR + ON_DEMAND_STREAM_OFFSET, n),
    )


@dataclass(frozen=True)
class VehiclePose:
    """The vehicle's pose at vehicle time ``time_s`` (boot clock), with its NED velocity if known.

    ``pose`` (and the velocity) is what the vehicle reports, its estimate: it stamps the scans and
    feeds the settle detector. ``true_pose`` is where it really is, if known (the bundled vehicle):
    the world is measured there. ``nominal_pose``: the bundled vehicle's undisturbed (noise-free)
    pose, exactly the lattice point at a settle event: it counts steps and names the lattice point of the
    proximity verdict.
    """

    time_s: float
    pose: NedPose
    velocity_ned_m_s: tuple[float, float, float] | None = None
    true_pose: NedPose | None = None
    nominal_pose: NedPose | None = None

    @property
    def measured_pose(self) -> NedPose:
        """Where the radar measures: the true pose, else the reported one."""
        return self.true_pose if self.true_pose is not None else self.pose

    @property
    def lattice_pose(self) -> NedPose:
        """The pose that names the lattice point for step counting: nominal, else true, else reported."""
        return self.nominal_pose or self.true_pose or self.pose


PoseSource = Callable[[], "VehiclePose | None"]


@dataclass(frozen=True)
class SettleConfig:
    """Settled: within ``radius_m`` of a lattice point, speed below ``speed_m_s`` for ``hold_s``.

    ``alt_tol_m`` additionally requires the height to be within that distance of the mission
    altitude (so a vehicle standing on the ground before take-off is not "settled"); None disables it.
    """

    radius_m: float = 0.05
    speed_m_s: float = 0.05
    hold_s: float = 0.3
    alt_tol_m: float | None = 0.10


class SettleDetector:
    """Detects arrival on a lattice point from a stream of poses (vehicle time).

    Before the UAV lattice is known (no start given), the first settle is looked for on the mapping
    grid's cell lattice ``anchor`` and the UAV lattice is then anchored at that point.
    """

    def __init__(
        self,
        frame: MissionFrame,
        lattice: Lattice | None,
        anchor: Lattice,
        config: SettleConfig | None = None,
    ) -> None:
        self.frame = frame
        self.lattice = lattice
        self.anchor = anchor
        self.config = config or SettleConfig()
        self._candidate: tuple[int, int] | None = None
        self._since_s = 0.0
        self._fired = False
        self._prev: VehiclePose | None = None

    def _speed(self, vp: VehiclePose) -> float | None:
        if vp.velocity_ned_m_s is not None:
            return math.sqrt(sum(v * v for v in vp.velocity_ned_m_s))
        prev = self._prev
        if prev is None or not vp.time_s > prev.time_s:
            return None
        a, b = prev.pose, vp.pose
        d = math.sqrt((b.north_m - a.north_m) ** 2 + (b.east_m - a.east_m) ** 2 + (b.down_m - a.down_m) ** 2)
        return d / (vp.time_s - prev.time_s)

    def update(self, vp: VehiclePose) -> tuple[float, float] | None:
        """Feed one pose; returns the lattice point (grid frame) once when a settle completes."""
        cfg = self.config
        if self._prev is not None and vp.time_s < self._prev.time_s:
            self._candidate = None  # vehicle clock went back (reboot): start over
        speed = self._speed(vp)
        self._prev = vp
        g = self.frame.ned_to_grid(vp.pose)
        lat = self.lattice if self.lattice is not None else self.anchor
        idx = lat.index(g.x_m, g.y_m)
        ok = (
            speed is not None
            and speed < cfg.speed_m_s
            and lat.distance_m(g.x_m, g.y_m) <= cfg.radius_m
            and (cfg.alt_tol_m is None or abs(self.frame.altitude_error_m(vp.pose)) <= cfg.alt_tol_m)
        )
        if not ok:
            self._candidate = None
            self._fired = False
            return None
        if idx != self._candidate:
            self._candidate, self._since_s, self._fired = idx, vp.time_s, False
        if self._fired or vp.time_s - self._since_s < cfg.hold_s - 1e-9:
            return None
        self._fired = True
        point = lat.point(*idx)
        if self.lattice is None:
            self.lattice = Lattice(point[0], point[1])
        return point


class RadarPlugin:
    """The radar payload of one vehicle on a Zenoh session (the session is owned by the caller).

    Use as ``async with RadarPlugin(...) as plugin`` or call ``await start()`` / ``await close()``.
    Settle notifications come either from the vehicle (``await on_settled(pose)``) or from the
    built-in detector fed with ``feed_pose`` (or by polling ``pose_source`` at ``poll_hz``).
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        vehicle_id: str,
        world: World,
        radar: RadarConfig,
        seed: int,
        frame: MissionFrame | None = None,
        start_xy: tuple[float, float] | None = None,
        pose_source: PoseSource | None = None,
        settle: SettleConfig | None = None,
        poll_hz: float | None = None,
        snap_tol_m: float = SNAP_TOL_M,
    ) -> None:
        if not VEHICLE_ID_RE.match(vehicle_id):
            raise ValueError(f"vehicle_id {vehicle_id!r} is not 1-64 characters of [A-Za-z0-9_-]")
        self.session = session
        self.vehicle_id = vehicle_id
        self.world = world
        self.radar = radar
        self.seed = int(seed)
        self.frame = frame or MissionFrame()
        self.sensors = WorldSensors(world, radar)
        g = world.grid
        self.lattice: Lattice | None = Lattice(*start_xy) if start_xy is not None else None
        self._anchor = Lattice(g.x_min_m, g.y_min_m, g.cell_m)
        self.detector = SettleDetector(self.frame, self.lattice, self._anchor, settle)
        self.pose_source = pose_source
        self.poll_hz = poll_hz
        self.snap_tol_m = snap_tol_m
        self.step: int | None = None  # step of the last settled point; None before the start settle
        self._last_index: tuple[int, int] | None = None
        self._seq = 0
        self._n_on_demand = 0
        self.n_published = 0
        self.n_replied = 0
        self._latest: VehiclePose | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._publisher: zenoh.Publisher | None = None
        self._queryable: zenoh.Queryable[None] | None = None
        self._token: zenoh.LivelinessToken | None = None
        self._poll_task: asyncio.Task[None] | None = None
        self.scan_listeners: list[Callable[[ScanMessage], None]] = []

    # --- life cycle ---------------------------------------------------------------------------
    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        loop = self._loop
        self._publisher = self.session.declare_publisher(scan_key(self.vehicle_id))

        def on_query(query: zenoh.Query) -> None:  # zenoh thread: hand off, nothing else
            try:
                loop.call_soon_threadsafe(self._answer, query)
            except RuntimeError:  # loop closed during shutdown
                query.drop()

        self._queryable = self.session.declare_queryable(trigger_key(self.vehicle_id), on_query)
        self._token = self.session.liveliness().declare_token(alive_key(self.vehicle_id))
        if self.poll_hz and self.pose_source is not None:
            self._poll_task = asyncio.create_task(self._poll(self.poll_hz))
        log.info(
            "radar plugin %s: publishing on %s, trigger %s, alive %s",
            self.vehicle_id,
            scan_key(self.vehicle_id),
            trigger_key(self.vehicle_id),
            alive_key(self.vehicle_id),
        )

    async def close(self) -> None:
        if self._poll_task is not None:
            self._poll_task.cancel()
            await asyncio.gather(self._poll_task, return_exceptions=True)
            self._poll_task = None
        for ent in (self._token, self._queryable, self._publisher):
            if ent is not None:
                try:
                    ent.undeclare()
                except zenoh.ZError as exc:  # session already closed
                    log.debug("undeclare: %s", exc)
        self._token = self._queryable = self._publisher = None

    async def __aenter__(self) -> RadarPlugin:
        await self.start()
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    @property
    def has_subscribers(self) -> bool:
        """True once a subscriber of the scan key is known to the publisher."""
        if self._publisher is None:
            return False
        status: object = self._publisher.matching_status  # a MatchingStatus at runtime (stub says bool)
        return bool(getattr(status, "matching", status))

    # --- pose input ---------------------------------------------------------------------------
    def current_pose(self) -> VehiclePose | None:
        if self.pose_source is not None:
            vp = self.pose_source()
            if vp is not None:
                return vp
        return self._latest

    def feed_pose(self, vp: VehiclePose) -> ScanMessage | None:
        """Standalone mode: one pose of the stream (call on the loop thread). Publishes on a settle."""
        self._latest = vp
        point = self.detector.update(vp)
        if point is None:
            return None
        if self.lattice is None:
            self.lattice = self.detector.lattice
        return self._settled(vp)

    def feed_pose_threadsafe(self, vp: VehiclePose) -> None:
        if self._loop is None:
            raise RuntimeError("RadarPlugin.start() has not run")
        self._loop.call_soon_threadsafe(self.feed_pose, vp)

    async def _poll(self, hz: float) -> None:
        assert self.pose_source is not None
        period = 1.0 / hz
        while True:
            vp = self.pose_source()
            if vp is not None:
                self.feed_pose(vp)
            await asyncio.sleep(period)

    # --- scans --------------------------------------------------------------------------------
    async def on_settled(self, pose: VehiclePose | None = None) -> ScanMessage | None:
        """The vehicle reports it has settled (at ``pose``, default the current pose).

        Publishes the scan of the next step if this lattice point differs from the last settled one;
        returns it (None if the point is the same, or no pose is known).
        """
        vp = pose or self.current_pose()
        if vp is None:
            log.warning("radar plugin %s: settled, but no pose is known", self.vehicle_id)
            return None
        self._latest = vp if pose is not None else self._latest
        return self._settled(vp)

    async def publish_scan(self, step: int | None = None, pose: VehiclePose | None = None) -> ScanMessage:
        """Publish a scan now, for ``step`` (default: the current step; sets the counter to ``step``)."""
        vp = pose or self.current_pose()
        if vp is None:
            raise RuntimeError(f"radar plugin {self.vehicle_id}: no pose is known yet")
        k = step if step is not None else (self.step if self.step is not None else -1)
        self._set_step(k, vp)
        msg = self.make_scan(k, vp)
        self._publish(msg)
        return msg

    def _ensure_lattice(self, g: Pose) -> Lattice:
        if self.lattice is None:
            x, y = self._anchor.nearest(g.x_m, g.y_m)
            if math.hypot(g.x_m - x, g.y_m - y) > self.snap_tol_m:
                x, y = g.x_m, g.y_m
            self.lattice = Lattice(x, y)
            self.detector.lattice = self.lattice
            log.info("radar plugin %s: lattice anchored at (%s, %s) m", self.vehicle_id, x, y)
        return self.lattice

    def _set_step(self, k: int, vp: VehiclePose) -> None:
        g = self.frame.ned_to_grid(vp.lattice_pose)
        lat = self._ensure_lattice(g)
        self.step = k
        self._last_index = lat.index(g.x_m, g.y_m)

    def _settled(self, vp: VehiclePose) -> ScanMessage | None:
        g = self.frame.ned_to_grid(vp.lattice_pose)
        lat = self._ensure_lattice(g)
        idx = lat.index(g.x_m, g.y_m)
        if idx == self._last_index:
            log.debug("radar plugin %s: settled again at lattice %s, no new step", self.vehicle_id, idx)
            return None
        k = -1 if self.step is None else self.step + 1
        self.step, self._last_index = k, idx
        msg = self.make_scan(k, vp)
        self._publish(msg)
        return msg

    def grid_point(self, vp: VehiclePose) -> Pose:
        """The grid pose the forward model uses: the true pose, snapped to the lattice within tolerance."""
        g = self.frame.ned_to_grid(vp.measured_pose)
        lat = self._ensure_lattice(g)
        return lat.snap_pose(g, self.snap_tol_m)

    def proximity_free(self, p: Pose, vp: VehiclePose) -> np.ndarray:
        """The proximity verdict of the 4 lattice moves: free only if free both from the vehicle's
        lattice point (nearest to its nominal, undisturbed pose: the point the planner commanded, so
        the moves it will command next) and from where the vehicle really is (``p``; it wanders around
        that point, PX4 at stock noise up to 0.7 m). A verdict from the true pose alone clears a move
        into a wall whose edge the wander has stepped past."""
        g = self.frame.ned_to_grid(vp.lattice_pose)
        nx, ny = self._ensure_lattice(g).nearest(g.x_m, g.y_m)
        from_point = self.sensors.proximity(nx, ny, hover=False)
        if (nx, ny) == (p.x_m, p.y_m):
            return from_point
        out: np.ndarray = from_point & self.sensors.proximity(p.x_m, p.y_m, hover=False)
        return out

    def make_scan(self, step: int, vp: VehiclePose, on_demand: bool = False) -> ScanMessage:
        """Draw the measurements of ``step`` at ``vp`` (next sequence number). Does not publish."""
        p = self.grid_point(vp)
        if on_demand:
            rng_r, rng_d = on_demand_rngs(self.seed, self._n_on_demand)
            self._n_on_demand += 1
        else:
            rng_r, rng_d = measurement_rngs(self.seed, step)
        energy = self.sensors.scan(p, rng_r).energy_j
        det = self.sensors.detection(p.x_m, p.y_m, rng_d)
        free = self.proximity_free(p, vp)
        msg = ScanMessage(
            vehicle_id=self.vehicle_id,
            seq=self._seq,
            step=step,
            time_s=max(0.0, float(vp.time_s)),
            pose=vp.pose,
            array=ArrayConfig.of(self.radar),
            energy_j=energy,
            detector=DetectorStatistic(det.statistic, det.n_samples),
            proximity_free=(bool(free[0]), bool(free[1]), bool(free[2]), bool(free[3])),
            on_demand=on_demand,
        )
        self._seq += 1
        return msg

    def _publish(self, msg: ScanMessage) -> None:
        if self._publisher is None:
            raise RuntimeError("RadarPlugin.start() has not run")
        self._publisher.put(encode_scan(msg))
        self.n_published += 1
        log.info(
            "radar plugin %s: scan seq %d step %d at N %.3f E %.3f",
            self.vehicle_id,
            msg.seq,
            msg.step,
            msg.pose.north_m,
            msg.pose.east_m,
        )
        for cb in self.scan_listeners:
            cb(msg)

    def _answer(self, query: zenoh.Query) -> None:
        """Loop thread: take a scan now and reply (``?step=k`` sets the step counter to k)."""
        try:
            text = query.parameters.get("step")
            vp = self.current_pose()
            if vp is None:
                query.reply_err(b"no_pose: the radar plugin has no vehicle pose yet")
                return
            if text is None:
                msg = self.make_scan(-1, vp, on_demand=True)
            else:
                try:
                    k = int(text)
                except ValueError:
                    k = -2
                if k < -1:
                    query.reply_err(f"bad_step: step = {text!r}, expected an integer >= -1".encode())
                    return
                self._set_step(k, vp)
                msg = self.make_scan(k, vp)
            query.reply(trigger_key(self.vehicle_id), encode_scan(msg))
            self.n_replied += 1
            log.info("radar plugin %s: trigger reply seq %d step %d", self.vehicle_id, msg.seq, msg.step)
        except zenoh.ZError as exc:
            log.warning("radar plugin %s: trigger reply failed: %s", self.vehicle_id, exc)
        finally:
            query.drop()


def attach_to_vehicle(plugin: RadarPlugin, vehicle: Any) -> None:
    """Wire a ``sim.vehicle.Vehicle`` to ``plugin`` (after ``plugin.start()``; any thread/loop).

    The pose source becomes the vehicle's reported state (``estimated_position_ned``,
    ``estimated_velocity_ned``) with its true position (``position_ned``) as the measurement pose,
    ``yaw_rad`` and ``time_boot_ms()``; each settle event of the vehicle (``add_settled_listener``)
    becomes ``plugin.on_settled`` at that moment's reported and true poses (steps counted on the
    settled nominal pose), on the plugin's loop. Settle events away from the mission altitude (beyond
    ``SettleConfig.alt_tol_m``) are ignored, like the built-in detector does.
    """
    loop = plugin._loop
    if loop is None:
        raise RuntimeError("RadarPlugin.start() has not run")

    def ned(p: Any, yaw: float) -> NedPose:
        return NedPose(float(p[0]), float(p[1]), float(p[2]), yaw)

    def pose() -> VehiclePose:
        yaw = vehicle.yaw_rad
        return VehiclePose(
            vehicle.time_boot_ms() / 1000.0,
            ned(vehicle.estimated_position_ned, yaw),
            tuple(vehicle.estimated_velocity_ned),
            true_pose=ned(vehicle.position_ned, yaw),
            nominal_pose=ned(vehicle.nominal_position_ned, yaw),
        )

    def on_settled(sp: Any) -> None:  # the vehicle's thread: hand off
        nominal = NedPose(sp.north_m, sp.east_m, sp.down_m, sp.yaw_rad)
        true_ned = getattr(sp, "true_ned_m", None)
        est_ned = getattr(sp, "estimate_ned_m", None)
        vp = VehiclePose(
            vehicle.time_boot_ms() / 1000.0,
            nominal if est_ned is None else ned(est_ned, sp.yaw_rad),
            (0.0, 0.0, 0.0) if est_ned is None else tuple(vehicle.estimated_velocity_ned),
            true_pose=None if true_ned is None else ned(true_ned, sp.yaw_rad),
            nominal_pose=nominal,
        )
        tol = plugin.detector.config.alt_tol_m
        if tol is not None and abs(plugin.frame.altitude_error_m(nominal)) > tol:
            log.debug("radar plugin %s: vehicle settled off the mission altitude: %s", plugin.vehicle_id, vp)
            return
        with contextlib.suppress(RuntimeError):  # loop closed during shutdown
            loop.call_soon_threadsafe(lambda: asyncio.ensure_future(plugin.on_settled(vp)))

    plugin.pose_source = pose
    vehicle.add_settled_listener(on_settled)
