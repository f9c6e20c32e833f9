"""Simulated radar payload on Zenoh: scans of the true world at the vehicle's true pose, stamped with
the pose the vehicle reports.

Publishes one scan on ``radarnav/<id>/radar/scan`` each time the vehicle settles on a lattice point,
answers the queryable ``radarnav/<id>/radar/trigger`` (optionally ``?step=k``) with a scan taken now,
and holds the liveliness token ``radarnav/<id>/alive`` while it runs (docs/interfaces.md §3), all
through its ``RadarOutbox`` (``sim.radar_outbox``; fault injection wraps it). Settle detection and the
vehicle's pose: ``sim.settle``; wired to the
simulated vehicle by ``attach_to_vehicle`` (``sim.radar_vehicle``).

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
* **One measurement.** A scan of step k is ``WorldSensors.measure`` at that point with the generators
  ``measurement_rngs(seed, k)`` (k = -1 included), exactly as in the offline simulator; the n-th
  unscheduled scan (a trigger without ``step``) uses ``on_demand_rngs(seed, n)``
  (``planner.random_streams``, the reproducibility contract).

* **Authentication.** With a ``scan_key`` (``--scan-key``) every message is a version-2 message
  (``planner.protocol.scan_auth``): publications sealed with the publication nonce, replies with the
  nonce of the query; a trigger query whose ``auth`` does not verify is answered with an error
  ``unauthenticated:`` and changes nothing (no step, no measurement drawn).

Zenoh callbacks run on Zenoh's threads; they only copy the data and hand it to the asyncio loop with
``loop.call_soon_threadsafe``. All state lives on the loop thread.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable

import numpy as np
import zenoh

from planner.math.lattice import SNAP_TOL_M, Lattice
from planner.math.radar import Pose, RadarConfig
from planner.protocol.frames import MissionFrame
from planner.protocol.scan import ArrayConfig, DetectorStatistic, ScanMessage, encode_scan
from planner.protocol.scan_auth import PUBLICATION_NONCE, check_trigger, seal_scan
from planner.protocol.scan_rejections import ScanRejected
from planner.random_streams import measurement_rngs, on_demand_rngs
from sim.radar_outbox import RadarOutbox
from sim.sensors import Measurement, WorldSensors
from sim.settle import PoseSource, SettleConfig, SettleDetector, VehiclePose
from sim.world import World

log = logging.getLogger(__name__)


class RadarPlugin:
    """The radar payload of one vehicle; everything it sends goes through its ``outbox``.

    Use as ``async with RadarPlugin(ZenohOutbox(session, vehicle_id), ...) as plugin`` or call
    ``await start()`` / ``await close()`` (the session is owned by the caller).
    Settle notifications come either from the vehicle (``await on_settled(pose)``) or from the
    built-in detector fed with ``feed_pose`` (or by polling ``pose_source`` at ``poll_hz``).
    """

    def __init__(
        self,
        outbox: RadarOutbox,
        *,
        world: World,
        radar: RadarConfig,
        seed: int,
        frame: MissionFrame | None = None,
        start_xy: tuple[float, float] | None = None,
        pose_source: PoseSource | None = None,
        settle: SettleConfig | None = None,
        poll_hz: float | None = None,
        snap_tol_m: float = SNAP_TOL_M,
        scan_key: bytes | None = None,
    ) -> None:
        self.outbox = outbox
        self.scan_key = scan_key
        self.vehicle_id = outbox.vehicle_id
        self.world = world = world.for_seed(seed)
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
        self.n_refused = 0  # trigger queries refused (unauthenticated)
        self._latest: VehiclePose | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._poll_task: asyncio.Task[None] | None = None
        self.scan_listeners: list[Callable[[ScanMessage], None]] = []

    # --- life cycle ---------------------------------------------------------------------------
    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self.scan_key is None:
            log.warning(
                "radar plugin %s: scans are sent UNAUTHENTICATED and any trigger query is answered "
                "(no --scan-key; docs/security.md)",
                self.vehicle_id,
            )
        self.outbox.open(self._answer)
        if self.poll_hz and self.pose_source is not None:
            self._poll_task = asyncio.create_task(self._poll(self.poll_hz))

    async def close(self) -> None:
        if self._poll_task is not None:
            self._poll_task.cancel()
            await asyncio.gather(self._poll_task, return_exceptions=True)
            self._poll_task = None
        self.outbox.close()

    async def __aenter__(self) -> RadarPlugin:
        await self.start()
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    @property
    def has_subscribers(self) -> bool:
        """True once a subscriber of the scan key is known to the publisher."""
        return self.outbox.has_subscribers

    @property
    def next_seq(self) -> int:
        """The sequence number of the next scan."""
        return self._seq

    @property
    def loop(self) -> asyncio.AbstractEventLoop | None:
        """The asyncio loop the plugin runs on (None before ``start``)."""
        return self._loop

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

    def proximity_free(self, p: Pose, m: Measurement, vp: VehiclePose) -> np.ndarray:
        """The proximity verdict of the 4 lattice moves: free only if free both from the vehicle's
        lattice point (nearest to its nominal, undisturbed pose: the point the planner commanded, so
        the moves it will command next) and from where the vehicle really is (``p``, measured in
        ``m``; it wanders around that point, PX4 at stock noise up to 0.7 m). A verdict from the true
        pose alone clears a move into a wall whose edge the wander has stepped past."""
        g = self.frame.ned_to_grid(vp.lattice_pose)
        nx, ny = self._ensure_lattice(g).nearest(g.x_m, g.y_m)
        if (nx, ny) == (p.x_m, p.y_m):
            return m.proximity
        out: np.ndarray = self.sensors.proximity(nx, ny, hover=False) & m.proximity
        return out

    def make_scan(self, step: int, vp: VehiclePose, on_demand: bool = False) -> ScanMessage:
        """Draw the measurements of ``step`` at ``vp`` (next sequence number). Does not publish."""
        p = self.grid_point(vp)
        if on_demand:
            rngs = on_demand_rngs(self.seed, self._n_on_demand)
            self._n_on_demand += 1
        else:
            rngs = measurement_rngs(self.seed, step)
        m = self.sensors.measure(p, rngs)
        det = m.detection
        free = self.proximity_free(p, m, vp)
        msg = ScanMessage(
            vehicle_id=self.vehicle_id,
            seq=self._seq,
            step=step,
            time_s=max(0.0, float(vp.time_s)),
            pose=vp.pose,
            array=ArrayConfig.of(self.radar),
            energy_j=m.scan.energy_j,
            detector=DetectorStatistic(det.statistic, det.n_samples),
            proximity_free=(bool(free[0]), bool(free[1]), bool(free[2]), bool(free[3])),
            on_demand=on_demand,
        )
        self._seq += 1
        return msg

    def encode(self, msg: ScanMessage, nonce: bytes = PUBLICATION_NONCE) -> bytes:
        """The message on the wire: version 1, or with a key version 2 bound to ``nonce``."""
        data = encode_scan(msg)
        return data if self.scan_key is None else seal_scan(self.scan_key, nonce, data)

    def _publish(self, msg: ScanMessage) -> None:
        if not self.outbox.publish(self.encode(msg)):
            log.info("radar plugin %s: scan seq %d step %d not published", self.vehicle_id, msg.seq, msg.step)
            return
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
            k: int | None = None
            if text is not None:
                try:
                    k = int(text)
                except ValueError:
                    k = -2
                if k < -1:
                    query.reply_err(f"bad_step: step = {text!r}, expected an integer >= -1".encode())
                    return
            nonce = PUBLICATION_NONCE
            if self.scan_key is not None:
                try:
                    nonce = check_trigger(
                        self.scan_key,
                        self.vehicle_id,
                        k,
                        query.parameters.get("nonce"),
                        query.parameters.get("auth"),
                    )
                except ScanRejected as exc:
                    self.n_refused += 1
                    if self.n_refused == 1 or self.n_refused % 100 == 0:
                        log.warning(
                            "radar plugin %s: trigger query refused (%d so far): %s",
                            self.vehicle_id,
                            self.n_refused,
                            exc.detail,
                        )
                    query.reply_err(f"unauthenticated: {exc.detail}".encode())
                    return
            if k is None:
                msg = self.make_scan(-1, vp, on_demand=True)
            else:
                self._set_step(k, vp)
                msg = self.make_scan(k, vp)
            self.outbox.reply(query, self.encode(msg, nonce))
            self.n_replied += 1
            log.info("radar plugin %s: trigger reply seq %d step %d", self.vehicle_id, msg.seq, msg.step)
        except zenoh.ZError as exc:
            log.warning("radar plugin %s: trigger reply failed: %s", self.vehicle_id, exc)
        finally:
            query.drop()
