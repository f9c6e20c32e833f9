"""Planner side of the radar on Zenoh: scans on demand, validated; radar liveliness; planner state.

* ``request_scan(step, timeout_s)`` queries ``radarnav/<id>/radar/trigger?step=k`` (no ``step``: an
  unscheduled scan) and returns the first valid reply of that step: the one way a scan reaches the
  daemon (docs/interfaces.md §3). Replies are decoded with ``decode_scan``; a rejected one (or one of
  another step, ``wrong_step``) is counted per reason in ``rejected``, logged and never returned.
* Subscriber on ``radarnav/<id>/radar/scan``: the plugin's own publications are validated and counted
  the same way (``rejected``, ``accepted``, ``latest_scan``), so a radar sending garbage shows in the
  run's counters; they are never handed to the estimator.
* Liveliness subscriber on ``radarnav/<id>/alive`` (with history): ``alive`` follows the radar plugin's
  token; ``on_alive_change(bool)`` is called on every change. A token that reappears (plugin
  restarted, its sequence numbers start again) resets the sequence check.
* ``publish_state(dict | bytes)`` puts JSON on ``radarnav/<id>/planner/state`` (docs/planner-state-format.md).

Trust (docs/scan-format.md, "Version 2" and "Plausibility"; docs/security.md, "Scans"): with a
``scan_key`` every message must be a version-2 message whose HMAC verifies, and a reply must carry the
nonce of the query it answers (``unauthenticated`` / ``unbound``); without a key the link warns once
that scans are unauthenticated. Every scan must be physically plausible (``ScanLimits``), its sequence
number inside the window ``(last_seq, last_seq + seq_window]`` of the replies accepted before
(publications keep their own, so a forged publication cannot make genuine replies stale), and a reply's
pose must agree with the vehicle's telemetry at that time (``pose_mismatch``; ``TelemetryPoses`` in
``planner.service.scan_pose_check``). Rejections are counted per reason; the log has the first of each
reason at WARNING, then one summary line per ``LOG_SUMMARY_S`` seconds (``RejectionLog`` in
``planner.service.scan_rejection_log``).

Zenoh callbacks run on Zenoh threads; they only copy the payload and hand it to the loop with
``call_soon_threadsafe``. All state is touched on the loop thread only.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

import zenoh

from planner.math.radar import RadarConfig
from planner.protocol import json_default
from planner.protocol.scan import SEQ_WINDOW_MAX, ScanMessage, decode_scan
from planner.protocol.scan_auth import PUBLICATION_NONCE, new_nonce, open_scan, trigger_parameters
from planner.protocol.scan_plausibility import ScanLimits
from planner.protocol.scan_rejections import ScanRejected
from planner.protocol.vehicle_id import check_vehicle_id
from planner.protocol.zenoh_config import alive_key, planner_state_key, scan_key, trigger_key
from planner.service.scan_pose_check import TelemetryPoses
from planner.service.scan_rejection_log import RejectionLog

log = logging.getLogger("radarnav.radar_link")

REPLY_ERROR = "reply_error"  # counted in ``rejected`` when the plugin answers a trigger with an error
WRONG_STEP = "wrong_step"  # counted in ``rejected`` for a valid reply that is not the scan asked for
#: How long (wall s) a reply's pose check waits for the telemetry to reach the scan's time.
TELEMETRY_WAIT_S = 1.0


class RadarUnavailable(TimeoutError):
    """No valid scan arrived in time (the message lists what was rejected meanwhile)."""


def _finite_or_none(o: Any) -> Any:
    """Replace NaN/inf by None (JSON has no such numbers)."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite_or_none(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite_or_none(v) for v in o]
    return o


def _reply_check(step: int | None) -> Callable[[ScanMessage], None]:
    """Raises ``ScanRejected(WRONG_STEP)`` for a scan that is not the reply to ``?step=step``."""

    def check(msg: ScanMessage) -> None:
        ok = msg.on_demand if step is None else (msg.step == step and not msg.on_demand)
        if not ok:
            what = "an unscheduled scan" if step is None else f"step {step}"
            raise ScanRejected(WRONG_STEP, f"step {msg.step} (on demand {msg.on_demand}), asked {what}")

    return check


class RadarLink:
    """Validated radar scans of one vehicle over an open Zenoh session (owned by the caller)."""

    def __init__(
        self,
        session: zenoh.Session,
        *,
        vehicle_id: str,
        radar: RadarConfig,
        on_alive_change: Callable[[bool], None] | None = None,
        scan_key: bytes | None = None,
        limits: ScanLimits | None = None,
        seq_window: int = SEQ_WINDOW_MAX,
        pose_check: Callable[[ScanMessage], None] | None = None,
    ) -> None:
        self.session = session
        self.vehicle_id = check_vehicle_id(vehicle_id)
        self.radar = radar
        self.on_alive_change = on_alive_change
        self.scan_key = scan_key
        self.limits = limits or ScanLimits.of(radar)
        self.seq_window = seq_window
        self.pose_check = pose_check
        self.telemetry: TelemetryPoses | None = None  # the pose check's history (``watch_telemetry``)
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self.last_seq: int | None = None  # of the accepted trigger replies
        self.last_pub_seq: int | None = None  # of the accepted publications (never used for replies)
        self.rejection_log = RejectionLog(log, f"radar {self.vehicle_id}")
        self.unauthenticated_warned = False
        self.last_rejection: str | None = None  # "reason: detail" of the latest rejected scan
        self.latest_scan: ScanMessage | None = None
        self.alive = False
        self.alive_seen = False  # the plugin's liveliness token was seen at least once
        self._subscriber: zenoh.Subscriber[None] | None = None
        self._alive_sub: zenoh.Subscriber[None] | None = None
        self._state_pub: zenoh.Publisher | None = None

    # --- life cycle ---------------------------------------------------------------------------
    def watch_telemetry(self, link: Any) -> TelemetryPoses:
        """Check every reply's pose against ``link``'s LOCAL_POSITION_NED (a ``MavlinkLink``)."""
        poses = TelemetryPoses()
        link.add_listener(poses)
        self.pose_check = poses.check
        self.telemetry = poses
        return poses

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        if self.scan_key is None and not self.unauthenticated_warned:
            self.unauthenticated_warned = True
            log.warning(
                "radar %s: scans are UNAUTHENTICATED (no --scan-key): any Zenoh session that can reach "
                "radarnav/%s/radar/** can forge them, proximity verdicts included (docs/security.md)",
                self.vehicle_id,
                self.vehicle_id,
            )

        def on_sample(sample: zenoh.Sample) -> None:  # zenoh thread
            data = sample.payload.to_bytes()
            with contextlib.suppress(RuntimeError):  # loop closed during shutdown
                loop.call_soon_threadsafe(self._accept, data, "scan", PUBLICATION_NONCE)

        def on_alive(sample: zenoh.Sample) -> None:  # zenoh thread
            alive = sample.kind == zenoh.SampleKind.PUT
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._set_alive, alive)

        self._subscriber = self.session.declare_subscriber(scan_key(self.vehicle_id), on_sample)
        self._alive_sub = self.session.liveliness().declare_subscriber(
            alive_key(self.vehicle_id), on_alive, history=True
        )
        self._state_pub = self.session.declare_publisher(planner_state_key(self.vehicle_id))

    async def close(self) -> None:
        self.rejection_log.flush()
        for ent in (self._subscriber, self._alive_sub, self._state_pub):
            if ent is not None:
                try:
                    ent.undeclare()
                except zenoh.ZError as exc:
                    log.debug("undeclare: %s", exc)
        self._subscriber = self._alive_sub = self._state_pub = None

    async def __aenter__(self) -> RadarLink:
        await self.start()
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    # --- liveliness ---------------------------------------------------------------------------
    def _set_alive(self, alive: bool) -> None:
        if alive == self.alive:
            return
        self.alive = alive
        self.alive_seen |= alive
        if alive:
            self.last_seq = self.last_pub_seq = None  # a (re)started plugin counts from 0 again
            log.info("radar %s: alive", self.vehicle_id)
        else:
            log.warning("radar %s: liveliness lost", self.vehicle_id)
        if self.on_alive_change is not None:
            try:
                self.on_alive_change(alive)
            except Exception:  # a broken callback must not kill the link
                log.exception("on_alive_change callback failed")

    def _liveliness_text(self) -> str:
        """Whether the plugin's token was seen: "never" points at the Zenoh route, not the radar."""
        key = alive_key(self.vehicle_id)
        if self.alive:
            return f"liveliness {key}: alive"
        return f"liveliness {key}: " + ("lost" if self.alive_seen else "never seen (no route to the plugin?)")

    # --- scans --------------------------------------------------------------------------------
    def _validate(
        self, data: bytes, nonce: bytes, check: Callable[[ScanMessage], None] | None
    ) -> ScanMessage:
        """Seal (with a key), format, sequence window, plausibility and ``check``; ``ScanRejected``."""
        last = self.last_seq if nonce != PUBLICATION_NONCE else self.last_pub_seq
        inner = data if self.scan_key is None else open_scan(data, self.scan_key, nonce)
        msg = decode_scan(
            inner,
            expected_vehicle_id=self.vehicle_id,
            radar=self.radar,
            last_seq=last,
            seq_window=self.seq_window,
        )
        self.limits.check(msg)
        if check is not None:
            check(msg)
        return msg

    def _reject(self, exc: ScanRejected, source: str) -> None:
        self.rejected[exc.reason] += 1
        self.last_rejection = str(exc)
        self.rejection_log.rejected(exc.reason, f"{source} ({exc})")

    def _commit(self, msg: ScanMessage, source: str, reply: bool) -> ScanMessage:
        self.accepted += 1
        if reply:
            self.last_seq = msg.seq
        else:
            self.last_pub_seq = msg.seq
        self.latest_scan = msg
        log.debug("radar %s: %s seq %d step %d accepted", self.vehicle_id, source, msg.seq, msg.step)
        return msg

    def _accept(
        self,
        data: bytes,
        source: str,
        nonce: bytes,
        check: Callable[[ScanMessage], None] | None = None,
    ) -> ScanMessage | None:
        """The decoded, trusted scan (passing ``check`` too), or None: counted in ``rejected``, logged.

        ``nonce`` is the trigger query's (``PUBLICATION_NONCE`` for the scan key's publications); a
        reply's pose is checked against the telemetry as it is now (``_accept_reply`` waits for it)."""
        reply = nonce != PUBLICATION_NONCE
        try:
            msg = self._validate(data, nonce, check)
            if reply and self.pose_check is not None:
                self.pose_check(msg)
        except ScanRejected as exc:
            self._reject(exc, source)
            return None
        return self._commit(msg, source, reply)

    async def _accept_reply(
        self, data: bytes, source: str, nonce: bytes, check: Callable[[ScanMessage], None]
    ) -> ScanMessage | None:
        """``_accept`` of a trigger reply; the pose check first waits (up to ``TELEMETRY_WAIT_S``) for
        the telemetry to reach the scan's time: a reply can overtake the LOCAL_POSITION_NED of its moment."""
        try:
            msg = self._validate(data, nonce, check)
        except ScanRejected as exc:
            self._reject(exc, source)
            return None
        if self.pose_check is not None:
            if self.telemetry is not None:
                loop = asyncio.get_running_loop()
                deadline = loop.time() + TELEMETRY_WAIT_S
                while self.telemetry.latest_time_s < msg.time_s and loop.time() < deadline:
                    await asyncio.sleep(0.01)
            try:
                self.pose_check(msg)
            except ScanRejected as exc:
                self._reject(exc, source)
                return None
        return self._commit(msg, source, True)

    async def request_scan(self, step: int | None, timeout_s: float, retry_s: float = 0.2) -> ScanMessage:
        """Ask the plugin for a scan now (``?step=k``; None: unscheduled) and return the first valid reply.

        A query that ends without a valid reply (no queryable yet, error reply, rejected scan) is
        repeated every ``retry_s`` until ``timeout_s``; then ``RadarUnavailable`` is raised.
        """
        if step is not None and step < -1:
            raise ValueError(f"step must be >= -1, got {step}")
        selector = trigger_key(self.vehicle_id) + (f"?step={step}" if step is not None else "")  # for the log
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        errors: list[str] = []
        attempts = 0
        while True:
            remaining = deadline - loop.time()
            if remaining <= 0:
                break
            attempts += 1
            msg = await self._query_once(step, selector, _reply_check(step), remaining, errors)
            if msg is not None:
                return msg
            await asyncio.sleep(min(retry_s, max(0.0, deadline - loop.time())))
        raise RadarUnavailable(
            f"radar {self.vehicle_id}: no valid reply to {selector} within {timeout_s} s ({attempts} queries)"
            + (f"; errors: {errors[-3:]}" if errors else "")
            + f"; rejected so far: {dict(self.rejected) or 'none'}"
            + f"; {self._liveliness_text()}"
            + (f"; last rejection: {self.last_rejection[:200]}" if self.last_rejection else "")
        )

    async def _query_once(
        self,
        step: int | None,
        selector: str,
        check: Callable[[ScanMessage], None],
        timeout_s: float,
        errors: list[str],
    ) -> ScanMessage | None:
        """One trigger query with a fresh nonce (and, with a key, its ``auth``); the first trusted reply."""
        loop = asyncio.get_running_loop()
        nonce = new_nonce()
        params = trigger_parameters(self.scan_key, self.vehicle_id, step, nonce)
        queue: asyncio.Queue[tuple[str, bytes] | None] = asyncio.Queue()

        def put(item: tuple[str, bytes] | None) -> None:
            with contextlib.suppress(RuntimeError):  # loop closed during shutdown
                loop.call_soon_threadsafe(queue.put_nowait, item)

        def on_reply(reply: zenoh.Reply) -> None:  # zenoh thread
            ok = reply.ok
            if ok is not None:
                put(("ok", ok.payload.to_bytes()))
            else:
                err = reply.err
                put(("err", err.payload.to_bytes() if err is not None else b""))

        self.session.get(
            f"{trigger_key(self.vehicle_id)}?{params}",
            zenoh.handlers.Callback(on_reply, lambda: put(None)),
            timeout=timeout_s,
            consolidation=zenoh.ConsolidationMode.NONE,  # every reply, not only the latest per key
        )
        try:
            async with asyncio.timeout(timeout_s + 0.5):  # the drop callback normally ends it first
                while (item := await queue.get()) is not None:
                    kind, data = item
                    if kind == "err":
                        self.rejected[REPLY_ERROR] += 1
                        text = data.decode("utf-8", "replace")[:200]
                        errors.append(text)
                        self.rejection_log.rejected(REPLY_ERROR, f"{selector}: error reply {text!r}")
                        continue
                    msg = await self._accept_reply(data, f"reply to {selector}", nonce, check)
                    if msg is not None:
                        return msg
        except TimeoutError:
            pass
        return None

    # --- planner state ------------------------------------------------------------------------
    def publish_state(self, state: Mapping[str, Any] | bytes) -> None:
        """Put ``state`` on ``radarnav/<id>/planner/state``: bytes as they are (an encoded message of
        ``planner.protocol.planner_state``), a mapping as JSON (NaN/inf become null). Callable from any
        thread (``planner.service.state_publisher`` puts from its worker)."""
        pub = self._state_pub
        if pub is None:
            raise RuntimeError("RadarLink.start() has not run")
        if isinstance(state, bytes):
            data = state
        else:
            data = json.dumps(
                _finite_or_none(json.loads(json.dumps(dict(state), default=json_default))),
                separators=(",", ":"),
                allow_nan=False,
            ).encode()
        pub.put(data, encoding=zenoh.Encoding.APPLICATION_JSON)
