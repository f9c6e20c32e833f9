"""Fault switches of the ``radarnav sim`` process, on Zenoh (issue 6: fault injection over real sockets).

A queryable ``radarnav/<vehicle_id>/sim/fault`` selects a fault from the query parameters and replies
with a JSON acknowledgement (``{"ok": true, "kind": ..., ...}``); a bad request gets an error reply
(``{"ok": false, "error": ...}``). Parameters may be separated by ``;`` (Zenoh 1.x) or ``&``:

==========================================  ==================================================================
``kind=silence&seconds=S``                  vehicle sends nothing and ignores all input for S wall seconds
                                            (link silence; physics and offboard-loss logic keep running)
``kind=reboot[&seconds=S]``                 new boot time, disarmed, landed below its position, boot mode;
                                            optionally silent for S wall seconds afterwards (boot time)
``kind=refuse_offboard&on=1|0``             DO_SET_MODE OFFBOARD answered TEMPORARILY_REJECTED while on
``kind=refuse_arm&on=1|0``                  ARM answered TEMPORARILY_REJECTED while on
``kind=mode&name=POSCTL``                   pilot takeover: mode change by someone else (no checks, no ACK)
``kind=radar_stall&seconds=S``              radar plugin publishes nothing and answers no trigger for S wall
                                            seconds (queries are held unanswered, then dropped); token kept
``kind=radar_garbage&count=N``              the plugin publishes N malformed scans on its scan key now;
``[&variant=V][&replace=1][&seed=K]``       V in ``GARBAGE_VARIANTS`` (default ``mixed``: cycles through all);
                                            ``replace=1``: instead, the next N scans it would send (published
                                            or trigger replies) are replaced by garbage
``kind=radar_die``                          the plugin undeclares its liveliness token, trigger queryable and
                                            publisher and stops for good (the fault queryable stays)
``kind=status``                             counters: collisions, rejected frames, mode, armed, position, ...
==========================================  ==================================================================

Every injected fault is logged at WARNING (``fault: ...``) in the sim's log. Zenoh callbacks run on
Zenoh threads; they only hand the query to the asyncio loop, where all vehicle and plugin state lives.

``inject_fault(session, vehicle_id, kind=..., ...)`` is the client side (tests, the lead's fault suite).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import random
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import zenoh

from planner.protocol import json_default
from planner.protocol.frames import NedPose
from planner.protocol.scan import (
    MAGIC,
    ArrayConfig,
    DetectorStatistic,
    ScanMessage,
    encode_scan,
)
from planner.protocol.zenoh_config import KEY_PREFIX
from sim.radar_plugin import RadarPlugin
from sim.vehicle.vehicle import Vehicle

log = logging.getLogger("radarnav.sim.faults")

FAULT_KINDS = (
    "silence",
    "reboot",
    "refuse_offboard",
    "refuse_arm",
    "mode",
    "radar_stall",
    "radar_garbage",
    "radar_die",
    "status",
)
#: Malformed-scan variants; each is rejected by ``decode_scan`` (``old_seq`` replays the last scan the
#: plugin sent, so it is rejected by any receiver that accepted that scan).
GARBAGE_VARIANTS = ("random", "truncated", "shape", "nan", "negative", "vehicle_id", "version", "old_seq")
MAX_SECONDS = 3600.0
MAX_GARBAGE = 10_000
_PREFIX = struct.Struct("<4sI")


def fault_key(vehicle_id: str) -> str:
    """The fault queryable of one simulated vehicle."""
    return f"{KEY_PREFIX}/{vehicle_id}/sim/fault"


class FaultError(RuntimeError):
    """A fault request that was refused (bad parameters) or not answered."""


# --- parameters ------------------------------------------------------------------------------


def parse_parameters(text: str) -> dict[str, str]:
    """``a=1;b=2`` or ``a=1&b=2`` -> dict (a key without ``=`` has the value ``""``; last one wins)."""
    out: dict[str, str] = {}
    for part in text.replace("&", ";").split(";"):
        if not part:
            continue
        key, _, value = part.partition("=")
        out[key.strip()] = value.strip()
    return out


def _seconds(params: Mapping[str, str], default: float | None = None) -> float:
    text = params.get("seconds")
    if text is None:
        if default is None:
            raise FaultError("seconds is required")
        return default
    try:
        s = float(text)
    except ValueError:
        raise FaultError(f"seconds = {text!r} is not a number") from None
    if not (math.isfinite(s) and 0.0 <= s <= MAX_SECONDS):
        raise FaultError(f"seconds = {text!r} is outside [0, {MAX_SECONDS:g}]")
    return s


def _flag(params: Mapping[str, str], name: str = "on", default: bool | None = None) -> bool:
    text = params.get(name)
    if text is None:
        if default is None:
            raise FaultError(f"{name} is required (1 or 0)")
        return default
    v = text.strip().lower()
    if v in ("1", "true", "on", "yes"):
        return True
    if v in ("0", "false", "off", "no"):
        return False
    raise FaultError(f"{name} = {text!r} is not 1 or 0")


def _int(params: Mapping[str, str], name: str, lo: int, hi: int, default: int | None = None) -> int:
    text = params.get(name)
    if text is None:
        if default is None:
            raise FaultError(f"{name} is required")
        return default
    try:
        v = int(text)
    except ValueError:
        raise FaultError(f"{name} = {text!r} is not an integer") from None
    if not lo <= v <= hi:
        raise FaultError(f"{name} = {v} is outside [{lo}, {hi}]")
    return v


# --- malformed scans -------------------------------------------------------------------------


def _split(valid: bytes) -> tuple[dict[str, Any], bytes]:
    _, hlen = _PREFIX.unpack_from(valid)
    header = json.loads(valid[_PREFIX.size : _PREFIX.size + hlen])
    return header, valid[_PREFIX.size + hlen :]


def _join(header: Mapping[str, Any], payload: bytes) -> bytes:
    hb = json.dumps(header, separators=(",", ":")).encode()
    return _PREFIX.pack(MAGIC, len(hb)) + hb + payload


def garbage_scan(variant: str, valid: bytes, last_sent: bytes | None, rng: random.Random) -> bytes:
    """One malformed scan of ``variant`` built from ``valid`` (a correctly encoded scan).

    ``old_seq`` is ``last_sent`` replayed verbatim (``FaultError`` if there is none).
    """
    if variant == "random":
        return rng.randbytes(rng.randrange(0, 2048))
    if variant == "truncated":
        return valid[: rng.randrange(0, len(valid))]
    if variant == "old_seq":
        if last_sent is None:
            raise FaultError("old_seq: the plugin has not sent any scan yet")
        return last_sent
    header, payload = _split(valid)
    energy = np.frombuffer(payload, dtype="<f8").copy()
    if variant == "shape":
        n_rot, n_bins = header["energy"]["shape"]
        header["energy"]["shape"] = [n_rot, n_bins + 1]
        return _join(header, np.zeros(n_rot * (n_bins + 1), dtype="<f8").tobytes())
    if variant == "nan":
        energy[rng.randrange(len(energy))] = math.nan
        return _join(header, energy.tobytes())
    if variant == "negative":
        energy[rng.randrange(len(energy))] = -1e-12
        return _join(header, energy.tobytes())
    if variant == "vehicle_id":
        vid = str(header["vehicle_id"])
        header["vehicle_id"] = "intruder" if vid == "intruder" else "intruder" + vid[:50]
        return _join(header, payload)
    if variant == "version":
        header["version"] = int(header["version"]) + 1
        return _join(header, payload)
    raise FaultError(f"variant = {variant!r} is not one of {', '.join(GARBAGE_VARIANTS)} or mixed")


@dataclass
class RadarFaultCounters:
    dropped_publications: int = 0  # scans not published while stalled or dead
    held_queries: int = 0  # trigger queries left unanswered while stalled
    dropped_queries: int = 0  # trigger queries arriving after death
    garbage_sent: int = 0


class FaultyRadarPlugin(RadarPlugin):
    """``RadarPlugin`` with stall / garbage / death switches (same constructor and behaviour otherwise)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.fault_counters = RadarFaultCounters()
        self.dead = False
        self._stall_until = -math.inf
        self._held: list[zenoh.Query] = []
        self._replace_left = 0
        self._replace_variant = "mixed"
        self._garbage_rng = random.Random(0)
        self._garbage_i = 0
        self._last_sent: bytes | None = None

    # --- state ---------------------------------------------------------------------------------
    def _now(self) -> float:
        loop = self._loop
        return loop.time() if loop is not None else -math.inf

    @property
    def stalled(self) -> bool:
        return self._now() < self._stall_until

    def fault_status(self) -> dict[str, Any]:
        c = self.fault_counters
        return {
            "alive": not self.dead,
            "stalled_for_s": max(0.0, self._stall_until - self._now()) if self.stalled else 0.0,
            "published": self.n_published,
            "replied": self.n_replied,
            "step": self.step,
            "next_seq": self._seq,
            "dropped_publications": c.dropped_publications,
            "held_queries": c.held_queries,
            "dropped_queries": c.dropped_queries,
            "garbage_sent": c.garbage_sent,
            "garbage_pending": self._replace_left,
        }

    # --- faults --------------------------------------------------------------------------------
    def stall(self, seconds: float) -> None:
        """Publish nothing and answer no trigger for ``seconds`` wall seconds (0 ends a stall)."""
        loop = self._loop
        if loop is None:
            raise FaultError("the radar plugin has not started")
        self._stall_until = loop.time() + seconds
        loop.call_later(seconds + 0.01, self._release_held)
        log.warning("fault: radar %s stalled for %.2f s", self.vehicle_id, seconds)
        if seconds == 0:
            self._release_held()

    def _release_held(self) -> None:
        if self.stalled:
            return
        held, self._held = self._held, []
        for q in held:
            with contextlib.suppress(zenoh.ZError):
                q.drop()
        if held:
            log.info("radar %s: stall over, %d held trigger queries dropped", self.vehicle_id, len(held))

    async def die(self) -> None:
        """Undeclare the liveliness token (first), the trigger queryable and the publisher; stop for good."""
        if self.dead:
            return
        self.dead = True
        token, self._token = self._token, None
        if token is not None:
            with contextlib.suppress(zenoh.ZError):
                token.undeclare()
        await self.close()
        held, self._held = self._held, []
        for q in held:
            with contextlib.suppress(zenoh.ZError):
                q.drop()
        log.warning("fault: radar %s died (liveliness token undeclared)", self.vehicle_id)

    def _template(self) -> bytes:
        """A valid scan at the current pose (noise-level energies), without consuming a sequence number."""
        vp = self.current_pose()
        pose = vp.pose if vp is not None else NedPose(0.0, 0.0, 0.0, 0.0)
        time_s = max(0.0, float(vp.time_s)) if vp is not None else 0.0
        energy = np.full((self.radar.n_directions, self.radar.n_bins), self.radar.noise_energy_j)
        msg = ScanMessage(
            vehicle_id=self.vehicle_id,
            seq=self._seq,
            step=self.step if self.step is not None else -1,
            time_s=time_s,
            pose=pose,
            array=ArrayConfig.of(self.radar),
            energy_j=energy,
            detector=DetectorStatistic(0.0, self.world.link_budget.n_samples),
            proximity_free=(True, True, True, True),
        )
        return encode_scan(msg)

    def _next_variant(self, variant: str) -> str:
        if variant != "mixed":
            return variant
        choices = [v for v in GARBAGE_VARIANTS if v != "old_seq" or self._last_sent is not None]
        v = choices[self._garbage_i % len(choices)]
        self._garbage_i += 1
        return v

    def make_garbage(self, variant: str) -> tuple[str, bytes]:
        v = self._next_variant(variant)
        data = garbage_scan(v, self._template(), self._last_sent, self._garbage_rng)
        self.fault_counters.garbage_sent += 1
        return v, data

    def send_garbage(self, count: int, variant: str = "mixed", seed: int | None = None) -> list[str]:
        """Publish ``count`` malformed scans now; returns the variants sent."""
        if self.dead or self._publisher is None:
            raise FaultError("the radar plugin is dead")
        if variant != "mixed" and variant not in GARBAGE_VARIANTS:
            raise FaultError(f"variant = {variant!r} is not one of {', '.join(GARBAGE_VARIANTS)} or mixed")
        if variant == "old_seq" and self._last_sent is None:
            raise FaultError("variant = 'old_seq': the plugin has not sent any scan yet")
        if seed is not None:
            self._garbage_rng = random.Random(seed)
        sent = []
        for _ in range(count):
            v, data = self.make_garbage(variant)
            self._publisher.put(data)
            sent.append(v)
        log.warning("fault: radar %s published %d malformed scans (%s)", self.vehicle_id, count, variant)
        return sent

    def replace_next(self, count: int, variant: str = "mixed", seed: int | None = None) -> None:
        """Replace the next ``count`` scans the plugin sends (publications and trigger replies)."""
        if variant != "mixed" and variant not in GARBAGE_VARIANTS:
            raise FaultError(f"variant = {variant!r} is not one of {', '.join(GARBAGE_VARIANTS)} or mixed")
        if seed is not None:
            self._garbage_rng = random.Random(seed)
        self._replace_left, self._replace_variant = count, variant
        log.warning(
            "fault: radar %s: the next %d scans will be garbage (%s)", self.vehicle_id, count, variant
        )

    def _take_replacement(self) -> bytes | None:
        if self._replace_left <= 0:
            return None
        self._replace_left -= 1
        variant = self._replace_variant
        if variant == "old_seq" and self._last_sent is None:
            variant = "mixed"
        return self.make_garbage(variant)[1]

    # --- RadarPlugin hooks ---------------------------------------------------------------------
    def _publish(self, msg: ScanMessage) -> None:
        if self.dead or self.stalled:
            self.fault_counters.dropped_publications += 1
            log.info(
                "radar %s: scan seq %d step %d not published (%s)",
                self.vehicle_id,
                msg.seq,
                msg.step,
                "dead" if self.dead else "stalled",
            )
            return
        garbage = self._take_replacement()
        if garbage is not None:
            if self._publisher is None:
                raise RuntimeError("RadarPlugin.start() has not run")
            self._publisher.put(garbage)
            log.warning("radar %s: scan seq %d replaced by garbage", self.vehicle_id, msg.seq)
            return
        super()._publish(msg)
        self._last_sent = encode_scan(msg)

    def _answer(self, query: zenoh.Query) -> None:
        if self.dead:
            self.fault_counters.dropped_queries += 1
            with contextlib.suppress(zenoh.ZError):
                query.drop()
            return
        if self.stalled:
            self.fault_counters.held_queries += 1
            self._held.append(query)
            return
        super()._answer(cast(zenoh.Query, _ReplyHook(query, self)))


class _ReplyHook:
    """Stands in for a ``zenoh.Query`` in ``RadarPlugin._answer``: records or replaces the reply."""

    def __init__(self, query: zenoh.Query, plugin: FaultyRadarPlugin) -> None:
        self._query = query
        self._plugin = plugin
        self.parameters = query.parameters

    def reply(self, key_expr: str, payload: bytes, **kwargs: Any) -> None:
        garbage = self._plugin._take_replacement()
        if garbage is not None:
            log.warning("radar %s: trigger reply replaced by garbage", self._plugin.vehicle_id)
            payload = garbage
        else:
            self._plugin._last_sent = bytes(payload)
        self._query.reply(key_expr, payload, **kwargs)

    def reply_err(self, payload: bytes, **kwargs: Any) -> None:
        self._query.reply_err(payload, **kwargs)

    def drop(self) -> None:
        self._query.drop()


# --- the fault queryable ---------------------------------------------------------------------


class FaultSwitches:
    """The ``radarnav/<id>/sim/fault`` queryable over a running vehicle and radar plugin."""

    def __init__(
        self,
        session: zenoh.Session,
        vehicle: Vehicle,
        plugin: RadarPlugin | None,
        vehicle_id: str,
    ) -> None:
        self.session = session
        self.vehicle = vehicle
        self.plugin = plugin
        self.vehicle_id = vehicle_id
        self.injected: dict[str, int] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._queryable: zenoh.Queryable[None] | None = None
        self._handlers: dict[str, Callable[[dict[str, str]], Any]] = {
            "silence": self._silence,
            "reboot": self._reboot,
            "refuse_offboard": self._refuse_offboard,
            "refuse_arm": self._refuse_arm,
            "mode": self._mode,
            "radar_stall": self._radar_stall,
            "radar_garbage": self._radar_garbage,
            "radar_die": self._radar_die,
            "status": self._status,
        }

    async def start(self) -> None:
        self._loop = loop = asyncio.get_running_loop()

        def on_query(query: zenoh.Query) -> None:  # zenoh thread: hand off, nothing else
            try:
                asyncio.run_coroutine_threadsafe(self._answer(query), loop)
            except RuntimeError:  # loop closed during shutdown
                query.drop()

        self._queryable = self.session.declare_queryable(fault_key(self.vehicle_id), on_query)
        log.info("sim fault switches on %s", fault_key(self.vehicle_id))

    async def close(self) -> None:
        if self._queryable is not None:
            with contextlib.suppress(zenoh.ZError):
                self._queryable.undeclare()
            self._queryable = None

    async def __aenter__(self) -> FaultSwitches:
        await self.start()
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    async def _answer(self, query: zenoh.Query) -> None:
        try:
            params = parse_parameters(str(query.parameters))
            try:
                ack = await self.handle(params)
            except FaultError as exc:
                log.warning("fault request %s refused: %s", params, exc)
                query.reply_err(json.dumps({"ok": False, "error": str(exc)}).encode())
                return
            except Exception as exc:  # the sim must survive a broken request
                log.exception("fault request %s failed", params)
                query.reply_err(json.dumps({"ok": False, "error": f"internal: {exc!r}"}).encode())
                return
            query.reply(
                fault_key(self.vehicle_id),
                json.dumps(ack, default=json_default).encode(),
                encoding=zenoh.Encoding.APPLICATION_JSON,
            )
        except zenoh.ZError as exc:
            log.warning("fault reply failed: %s", exc)
        finally:
            with contextlib.suppress(zenoh.ZError):
                query.drop()

    async def handle(self, params: dict[str, str]) -> dict[str, Any]:
        """Apply one fault request (loop thread); returns the acknowledgement."""
        kind = params.get("kind")
        handler = self._handlers.get(kind or "")
        if handler is None:
            raise FaultError(f"kind = {kind!r} is not one of {', '.join(FAULT_KINDS)}")
        result = handler(params)
        if asyncio.iscoroutine(result):
            result = await result
        assert kind is not None
        if kind != "status":
            self.injected[kind] = self.injected.get(kind, 0) + 1
        return {"ok": True, "kind": kind, **(result or {})}

    # --- vehicle ---------------------------------------------------------------------------------
    def _silence(self, p: dict[str, str]) -> dict[str, Any]:
        s = _seconds(p)
        v = self.vehicle
        v.pause_link(v.clock.to_sim(s))
        log.warning("fault: MAVLink link silent for %.2f wall s", s)
        return {"seconds": s}

    def _reboot(self, p: dict[str, str]) -> dict[str, Any]:
        s = _seconds(p, default=0.0)
        v = self.vehicle
        v.reboot()
        if s > 0:
            v.pause_link(v.clock.to_sim(s))
        log.warning("fault: vehicle rebooted%s", f" (silent for {s:.2f} s)" if s > 0 else "")
        return {"seconds": s, "mode": v.mode_name, "armed": v.armed}

    def _refuse_offboard(self, p: dict[str, str]) -> dict[str, Any]:
        on = _flag(p)
        self.vehicle.refuse_offboard = on
        log.warning("fault: refuse OFFBOARD %s", "on" if on else "off")
        return {"on": on}

    def _refuse_arm(self, p: dict[str, str]) -> dict[str, Any]:
        on = _flag(p)
        self.vehicle.refuse_arm = on
        log.warning("fault: refuse ARM %s", "on" if on else "off")
        return {"on": on}

    def _mode(self, p: dict[str, str]) -> dict[str, Any]:
        name = p.get("name")
        if not name:
            raise FaultError("name is required (a PX4 mode name, e.g. POSCTL)")
        v = self.vehicle
        before = v.mode_name
        try:
            v.set_mode_external(name)
        except KeyError:
            raise FaultError(f"name = {name!r} is not a PX4 mode") from None
        log.warning("fault: pilot takeover: mode %s -> %s", before, v.mode_name)
        return {"from": before, "mode": v.mode_name}

    # --- radar -----------------------------------------------------------------------------------
    def _radar(self) -> FaultyRadarPlugin:
        if not isinstance(self.plugin, FaultyRadarPlugin):
            raise FaultError("this sim has no radar plugin with fault switches")
        return self.plugin

    def _radar_stall(self, p: dict[str, str]) -> dict[str, Any]:
        plugin = self._radar()
        if plugin.dead:
            raise FaultError("the radar plugin is dead")
        s = _seconds(p)
        plugin.stall(s)
        return {"seconds": s}

    def _radar_garbage(self, p: dict[str, str]) -> dict[str, Any]:
        plugin = self._radar()
        count = _int(p, "count", 1, MAX_GARBAGE, default=1)
        variant = p.get("variant", "mixed") or "mixed"
        seed = _int(p, "seed", 0, 2**32 - 1) if "seed" in p else None
        if _flag(p, "replace", default=False):
            plugin.replace_next(count, variant, seed)
            return {"count": count, "variant": variant, "replace": True}
        sent = plugin.send_garbage(count, variant, seed)
        return {"count": count, "variant": variant, "replace": False, "variants": sent}

    async def _radar_die(self, p: dict[str, str]) -> dict[str, Any]:
        await self._radar().die()
        return {"alive": False}

    # --- status ----------------------------------------------------------------------------------
    def _status(self, p: dict[str, str]) -> dict[str, Any]:
        v = self.vehicle
        lc = v.link.counters
        n, e, d = v.position_ned
        out: dict[str, Any] = {
            "mode": v.mode_name,
            "armed": v.armed,
            "in_air": v.in_air,
            "landed_state": int(v.landed_state),
            "position_ned_m": [n, e, d],
            "yaw_rad": v.yaw_rad,
            "ground_amsl_m": v.ground_amsl_m,
            "time_boot_ms": v.time_boot_ms(),
            "collisions": v.collisions,
            "rejected_frames": v.rejected_frames,
            "link": {
                "up": v.link_up(),
                "datagrams": lc.datagrams,
                "frames": lc.frames,
                "bad_frames": lc.bad_frames,
                "rejected_frames": lc.rejected_frames,
                "ignored_frames": lc.ignored_frames,
                "dropped_datagrams": lc.dropped_datagrams,
            },
            "refuse_offboard": v.refuse_offboard,
            "refuse_arm": v.refuse_arm,
            "faults_injected": dict(self.injected),
        }
        if isinstance(self.plugin, FaultyRadarPlugin):
            out["radar"] = self.plugin.fault_status()
        elif self.plugin is not None:
            out["radar"] = {"published": self.plugin.n_published, "replied": self.plugin.n_replied}
        return out


# --- client ----------------------------------------------------------------------------------


def _param_text(v: object) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    return str(v)


def fault_selector(vehicle_id: str, **params: object) -> str:
    """``radarnav/<id>/sim/fault?kind=...;...`` (Zenoh 1.x separates parameters with ``;``)."""
    for k, v in params.items():
        text = _param_text(v)
        if any(c in k + text for c in ";&=?") or not k:
            raise ValueError(f"fault parameter {k}={text!r} contains a reserved character")
    query = ";".join(f"{k}={_param_text(v)}" for k, v in params.items())
    return fault_key(vehicle_id) + (f"?{query}" if query else "")


def inject_fault(
    session: zenoh.Session, vehicle_id: str, timeout_s: float = 5.0, **params: object
) -> dict[str, Any]:
    """Ask the sim of ``vehicle_id`` for a fault (``kind=...`` and its parameters); returns the JSON ack.

    Raises ``FaultError`` on an error reply or when no sim answers within ``timeout_s``. Blocking: from
    asyncio code use ``await inject_fault_async(...)``.
    """
    if "kind" not in params:
        raise ValueError("inject_fault needs kind=...")
    selector = fault_selector(vehicle_id, **params)
    replies = session.get(selector, timeout=timeout_s)
    for reply in replies:
        ok = reply.ok
        if ok is not None:
            return cast(dict[str, Any], json.loads(ok.payload.to_bytes()))
        err = reply.err
        text = err.payload.to_bytes().decode("utf-8", "replace") if err is not None else ""
        try:
            detail = json.loads(text).get("error", text)
        except (ValueError, AttributeError):
            detail = text
        raise FaultError(f"{selector}: {detail}")
    raise FaultError(f"{selector}: no reply within {timeout_s} s (is the sim running with this vehicle id?)")


async def inject_fault_async(
    session: zenoh.Session, vehicle_id: str, timeout_s: float = 5.0, **params: object
) -> dict[str, Any]:
    """``inject_fault`` in a worker thread (the Zenoh reply wait blocks)."""
    return await asyncio.to_thread(inject_fault, session, vehicle_id, timeout_s, **params)
