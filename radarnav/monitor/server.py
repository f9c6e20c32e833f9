"""The monitor's HTTP server (aiohttp): the page, its assets, the WebSocket push and ``GET /api/state``.

Routes: ``/`` the page; ``/static/...`` its JavaScript and CSS (package data, no CDN); ``/ws`` a
WebSocket that first sends a snapshot (every vehicle's latest state, history and counters) and then
every update as it is accepted (docs/monitor.md has the message types); ``/api/state`` the latest state
of every vehicle and the bad-message counters as JSON (``?history=1`` adds the per-step history).

There is no authentication: the default bind is 127.0.0.1 and the page refuses WebSocket connections
from another origin (a foreign web page open in the operator's browser cannot read the mission).
The states it shows are the planner's of docs/model.md E.7, in the format of
docs/planner-state-format.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web

from radarnav.monitor.store import StateStore

log = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).resolve().parent / "static"
#: Seconds without a state after which the page shows a vehicle's link as stale (red).
DEFAULT_STALE_S = 3.0
#: WebSocket ping period: a page that vanished without closing is dropped after about two of them.
WS_HEARTBEAT_S = 10.0

_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; connect-src 'self'",
    "X-Content-Type-Options": "nosniff",
    "Cache-Control": "no-store",
}

STORE_KEY: web.AppKey[StateStore] = web.AppKey("store", StateStore)
CONFIG_KEY: web.AppKey[dict[str, Any]] = web.AppKey("config", dict)


@web.middleware
async def _security_headers(request: web.Request, handler: Any) -> web.StreamResponse:
    resp: web.StreamResponse = await handler(request)
    if not resp.prepared:
        resp.headers.update(_HEADERS)
    return resp


async def _index(request: web.Request) -> web.FileResponse:
    return web.FileResponse(STATIC_DIR / "index.html")


async def _api_state(request: web.Request) -> web.Response:
    store = request.app[STORE_KEY]
    history = request.query.get("history", "0") not in ("", "0", "false")
    snap = store.snapshot(with_history=history) | {"config": request.app[CONFIG_KEY]}
    return web.json_response(snap, dumps=lambda d: json.dumps(d, allow_nan=False))


def _same_origin(request: web.Request) -> bool:
    """A browser sends ``Origin``; it must name this server's host (clients without one are allowed)."""
    origin = request.headers.get("Origin")
    if origin is None:
        return True
    return urlsplit(origin).netloc == request.host


async def _ws(request: web.Request) -> web.WebSocketResponse:
    if not _same_origin(request):
        raise web.HTTPForbidden(text=f"Origin {request.headers.get('Origin')!r} is not this monitor")
    store = request.app[STORE_KEY]
    ws = web.WebSocketResponse(heartbeat=WS_HEARTBEAT_S, compress=False)
    await ws.prepare(request)
    queue = store.subscribe()

    async def drain_incoming() -> None:  # the page sends nothing; this notices its close
        async for msg in ws:
            if msg.type == WSMsgType.ERROR:
                break

    reader = asyncio.create_task(drain_incoming())
    try:
        snap = store.snapshot() | {"type": "snapshot", "config": request.app[CONFIG_KEY]}
        await ws.send_str(json.dumps(snap, allow_nan=False))
        while not reader.done():
            getter = asyncio.ensure_future(queue.get())
            await asyncio.wait({getter, reader}, return_when=asyncio.FIRST_COMPLETED)
            if not getter.done():
                getter.cancel()
                break
            text = getter.result()
            if text is None:  # too slow: closed, the page reconnects and gets a snapshot
                await ws.close(message=b"too slow")
                break
            await ws.send_str(text)
    except (ConnectionError, RuntimeError):  # the page went away mid-send
        pass
    finally:
        store.unsubscribe(queue)
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await reader
        if not ws.closed:
            await ws.close()
    return ws


def make_app(store: StateStore, stale_s: float = DEFAULT_STALE_S) -> web.Application:
    app = web.Application(middlewares=[_security_headers])
    app[STORE_KEY] = store
    app[CONFIG_KEY] = {"stale_s": stale_s, "source": store.source}
    app.router.add_get("/", _index)
    app.router.add_get("/api/state", _api_state)
    app.router.add_get("/ws", _ws)
    app.router.add_static("/static/", STATIC_DIR, follow_symlinks=False)
    return app


class MonitorServer:
    """The app on ``host:port`` (port 0: a free one); ``url`` once started."""

    def __init__(self, store: StateStore, stale_s: float = DEFAULT_STALE_S) -> None:
        self.store = store
        self._runner = web.AppRunner(make_app(store, stale_s), access_log=None, shutdown_timeout=1.0)
        self.url = ""

    async def start(self, host: str, port: int) -> str:
        await self._runner.setup()
        site = web.TCPSite(self._runner, host, port)
        await site.start()
        bound_port = int(self._runner.addresses[0][1])
        shown = f"[{host}]" if ":" in host else host
        self.url = f"http://{shown}:{bound_port}/"
        return self.url

    async def stop(self) -> None:
        await self._runner.cleanup()
