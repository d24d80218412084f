"""The browser ground station's HTTP and WebSocket server (aiohttp, one asyncio loop).

Routes: ``/`` the page (``static/index.html``), ``/static/...`` its scripts, styles and the
vendored libraries (all from the package: nothing from the internet), ``/ws`` the
WebSocket: the server sends ``hello`` once, then a ``state`` message every
:data:`UPDATE_PERIOD` s (:meth:`~medusa_onboard.monitor.web.station.Station.view`: 10 Hz at
most, each page with its own cursors), and answers each page message
(:meth:`~medusa_onboard.monitor.web.station.Station.handle`). The source is read every
:data:`POLL_PERIOD` s. ``/state.json``: one state message (for scripts and tests).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Callable
from pathlib import Path

from aiohttp import WSMsgType, web

from medusa_onboard.monitor.web.station import PageCursor, Station

STATIC = Path(__file__).parent / "static"
POLL_PERIOD = 0.05  # s between reads of the source
UPDATE_PERIOD = 0.1  # s between state messages to a page (10 Hz)
STATION: web.AppKey[Station] = web.AppKey("station", Station)
log = logging.getLogger("medusa_onboard.monitor.web")


def _dumps(msg: dict) -> str:
    return json.dumps(msg, separators=(",", ":"), allow_nan=False)


async def _index(request: web.Request) -> web.FileResponse:
    return web.FileResponse(STATIC / "index.html")


async def _no_content(request: web.Request) -> web.Response:
    return web.Response(status=204)


async def _state(request: web.Request) -> web.Response:
    return web.Response(text=_dumps(request.app[STATION].view(PageCursor())),
                        content_type="application/json")


async def _ws(request: web.Request) -> web.WebSocketResponse:
    station = request.app[STATION]
    ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=1 << 16)
    await ws.prepare(request)
    page = PageCursor()
    await ws.send_str(_dumps(station.hello()))

    async def push() -> None:
        while not ws.closed:
            await ws.send_str(_dumps(station.view(page)))
            await asyncio.sleep(UPDATE_PERIOD)

    pusher = asyncio.create_task(push())
    try:
        async for m in ws:
            if m.type in (WSMsgType.TEXT, WSMsgType.BINARY):
                await ws.send_str(_dumps(station.handle(m.data)))
            elif m.type == WSMsgType.ERROR:
                break
    finally:
        pusher.cancel()
        with contextlib.suppress(asyncio.CancelledError, ConnectionError):
            await pusher
    return ws


async def _pump(app: web.Application) -> None:
    station = app[STATION]
    while True:
        try:
            station.pump()
        except Exception:  # a source that fails once: logged, the page stays up
            log.exception("reading the source failed")
        await asyncio.sleep(POLL_PERIOD)


async def _background(app: web.Application):
    task = asyncio.create_task(_pump(app))
    yield
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


def make_app(station: Station) -> web.Application:
    """The aiohttp application serving ``station`` (see the module docstring)."""
    app = web.Application()
    app[STATION] = station
    app.router.add_get("/", _index)
    app.router.add_get("/ws", _ws)
    app.router.add_get("/state.json", _state)
    app.router.add_get("/favicon.ico", _no_content)
    app.router.add_static("/static/", STATIC)
    app.cleanup_ctx.append(_background)
    return app


def serve(station: Station, host: str, port: int, announce: Callable[[str], None]) -> None:
    """Serve until interrupted (Ctrl-C / SIGTERM); ``announce`` gets the page's address
    once listening; OSError when the address cannot be bound."""
    url = f"http://{'[' + host + ']' if ':' in host else host}:{port}/"
    web.run_app(make_app(station), host=host, port=port, print=lambda _: announce(url),
                handle_signals=True, shutdown_timeout=2.0, access_log=None)
