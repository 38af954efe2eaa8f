"""upp-gui's web server: the page, its websocket and the episode downloads (aiohttp).

aiohttp (aio-libs) serves HTTP and websockets from one well-kept package on asyncio, with a
plain ``AppRunner`` whose shutdown we drive ourselves (Ctrl-C: close the pages, stop the worker,
exit 0); FastAPI would bring starlette, pydantic, uvicorn and a websocket library for the same
three routes. The page is plain HTML/JS (``upp/gui/static``), no build step.

Routes: ``/`` the page, ``/static/*`` its script and style, ``/ws`` the websocket (JSON text
messages both ways; binary messages are frames: camera tag, format tag, JPEG/PNG bytes, see
:mod:`upp.gui.display`), ``/episodes/<run>/video`` and ``/episodes/<run>/dataset`` the downloads.
Each page gets its own outgoing queue; frames are sent newest-first-wins (a slow page skips
frames, it never backs up the worker), JSON messages all in order.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import signal
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web

from upp.gui.recorder import DATASET_ZIP, VIDEO_NAME
from upp.gui.session import Session, SessionConfig
from upp.runtime.guard import GuardConfig
from upp.sim.config import EnvConfig

log = logging.getLogger("upp.gui")
STATIC_DIR = Path(__file__).resolve().parent / "static"
MAX_MESSAGE_BYTES = 64 * 1024
"""Pages send small JSON commands; anything larger is refused by the websocket."""
DOWNLOADS = {"video": (VIDEO_NAME, "video/mp4", "mp4"), "dataset": (DATASET_ZIP, "application/zip", "zip")}


class _Page:
    """One connected page: its websocket and what waits to be sent to it."""

    def __init__(self, ws: web.WebSocketResponse) -> None:
        self.ws = ws
        self.messages: deque[dict[str, Any]] = deque()
        self.frames: dict[int, bytes] = {}  # camera tag -> newest frame
        self.wake = asyncio.Event()

    async def pump(self) -> None:
        while not self.ws.closed:
            await self.wake.wait()
            self.wake.clear()
            while self.messages or self.frames:
                if self.messages:
                    await self.ws.send_str(json.dumps(self.messages.popleft()))
                else:
                    _, frame = self.frames.popitem()
                    await self.ws.send_bytes(frame)


class Hub:
    """The connected pages; :meth:`send` may be called from any thread (the worker's)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.pages: dict[int, _Page] = {}
        self._tasks: dict[int, asyncio.Task[None]] = {}
        self._next = 1

    def add(self, ws: web.WebSocketResponse) -> int:
        client, self._next = self._next, self._next + 1
        page = self.pages[client] = _Page(ws)
        self._tasks[client] = self.loop.create_task(self._pump(client, page))
        return client

    async def _pump(self, client: int, page: _Page) -> None:
        with contextlib.suppress(ConnectionError, RuntimeError):  # the page went away mid-send
            await page.pump()

    def remove(self, client: int) -> None:
        self.pages.pop(client, None)
        task = self._tasks.pop(client, None)
        if task is not None:
            task.cancel()

    def send(self, message: Any, client: int | None = None) -> None:
        """Queue ``message`` (a dict, or a binary frame) for ``client`` (None: every page)."""
        self.loop.call_soon_threadsafe(self._queue, message, client)

    def _queue(self, message: Any, client: int | None) -> None:
        targets = self.pages.values() if client is None else [p for c, p in self.pages.items() if c == client]
        for page in targets:
            if isinstance(message, bytes):
                page.frames[message[0]] = message
            else:
                page.messages.append(message)
            page.wake.set()

    async def close_all(self) -> None:
        for client, page in list(self.pages.items()):
            with contextlib.suppress(Exception):
                await page.ws.close(code=1001, message=b"server shutting down")
            self.remove(client)


def make_app(hub: Hub, session: Session) -> web.Application:
    """The aiohttp application over a started or not yet started ``session``."""

    async def index(_request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC_DIR / "index.html")

    async def websocket(request: web.Request) -> web.WebSocketResponse:
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            # Browsers let any site open a websocket to localhost: only the page itself may drive
            # the simulator (and load policy files, which TorchScript ones can run code from).
            log.warning("refused a websocket from origin %s (the page is served as %s)", origin, request.host)
            raise web.HTTPForbidden(text=f"websocket origin {origin!r} is not this page's ({request.host})")
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        client = hub.add(ws)
        log.info("client %d connected from %s", client, request.remote)
        session.submit(client, {"type": "hello"})
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    data = json.loads(msg.data)
                except json.JSONDecodeError as err:
                    data = None
                    log.warning("client %d: not JSON: %s", client, err)
                if not isinstance(data, dict):
                    hub.send(
                        {"type": "error", "message": f"messages must be JSON objects, got {msg.data[:80]!r}"},
                        client,
                    )
                    continue
                session.submit(client, data)
        finally:
            hub.remove(client)
            session.submit(client, {"type": "bye"})
            log.info("client %d disconnected", client)
        return ws

    async def download(request: web.Request) -> web.FileResponse:
        kind = request.match_info["kind"]
        try:
            run = int(request.match_info["run"])
        except ValueError:
            raise web.HTTPNotFound(text=f"no run {request.match_info['run']!r}") from None
        if kind not in DOWNLOADS:
            raise web.HTTPNotFound(text=f"downloads are {sorted(DOWNLOADS)}, got {kind!r}")
        name, content_type, ext = DOWNLOADS[kind]
        path = session.out_dir / "episodes" / f"{run:03d}" / name
        if not path.is_file():
            raise web.HTTPNotFound(text=f"run {run} has no {kind} (yet)")
        headers = {
            "Content-Type": content_type,
            "Content-Disposition": f'attachment; filename="upp_gui_run{run:03d}_{kind}.{ext}"',
        }
        return web.FileResponse(path, headers=headers)

    app = web.Application()
    app.router.add_get("/", index)
    app.router.add_get("/ws", websocket)
    app.router.add_get("/episodes/{run}/{kind}", download)
    app.router.add_static("/static", STATIC_DIR)
    return app


async def serve(
    cfg: SessionConfig,
    env_config: EnvConfig,
    guard: GuardConfig,
    host: str,
    port: int,
    on_serving: Callable[[str], Any] | None = None,
) -> None:
    """Serve the page on ``host:port`` (0: a free port; the line ``upp-gui: serving on URL`` says
    which, and ``on_serving(URL)`` is called) until SIGINT or SIGTERM, then close the pages and
    stop the worker."""
    loop = asyncio.get_running_loop()
    hub = Hub(loop)
    session = Session(cfg, env_config, guard, hub.send)
    runner = web.AppRunner(make_app(hub, session), access_log=None, shutdown_timeout=2.0)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    bound_host, bound_port = runner.addresses[0][:2]
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    session.start()
    print(f"upp-gui: serving on http://{bound_host}:{bound_port}/ (Ctrl-C stops)", flush=True)
    log.info("serving on http://%s:%d/", bound_host, bound_port)
    if on_serving is not None:  # e.g. open a browser (which may block: not on the event loop)
        loop.run_in_executor(None, on_serving, f"http://{bound_host}:{bound_port}/")
    try:
        await stop.wait()
    finally:
        log.info("shutting down")
        await hub.close_all()
        await loop.run_in_executor(None, session.close)
        await runner.cleanup()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    log.info("stopped")
