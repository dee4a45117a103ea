"""The console's web server: aiohttp (HTTP + websocket) on its own asyncio loop in a thread.

No rclpy here: the node (``console_node``) gives callbacks and pushes state; tests can run the
server alone (tests/test_console.py). Routes:

=======================  ======================================================================
``/``                    the page (``web/index.html``)
``/static/<file>``       the page's own files (``web/console.js``, ``web/console.css``)
``/vendor/three/<path>`` three.js from its npm package (``npm ci`` in ``web/``, never committed)
``/ws``                  websocket: page requests in (JSON, :func:`.protocol.parse_request`),
                         state, replies and the hello out
=======================  ======================================================================

Every HTTP request must carry an allowed ``Host`` (:func:`.access.host_allowed`: only
loopback names while bound to loopback) and a websocket handshake an allowed ``Origin``
(:func:`.access.origin_allowed`). Pages may not be framed (``X-Frame-Options: DENY``), so
another site cannot overlay the buttons. Each page gets the latest state only (a slow page
skips states, it never queues them); replies are queued in order. Thread safety: ``send`` and
``broadcast`` may be called from any thread; the callbacks run in the server's thread.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from aiohttp import WSMsgType, web

from .access import host_allowed, origin_allowed
from .protocol import MAX_MESSAGE_BYTES, ConsoleRequestError, Request, parse_request

__all__ = ["ConsoleServer", "find_three_dir", "find_web_dir"]

_TYPES = {".js": "text/javascript", ".css": "text/css", ".html": "text/html",
          ".json": "application/json", ".png": "image/png", ".svg": "image/svg+xml"}
#: websocket ping period [s]: a connection that does not answer is closed (and its jog ends)
HEARTBEAT = 2.0


def find_web_dir(explicit: str = "") -> Path:
    """The directory of the page's files: ``explicit``, else the installed share directory
    (colcon), else this source tree's ``web/`` (pip -e)."""
    candidates = [Path(explicit)] if explicit else []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("mgaxos_trajectory")) / "web")
    except Exception:  # no ROS, or the package is not installed there
        pass
    candidates.append(Path(__file__).resolve().parents[2] / "web")
    for c in candidates:
        if (c / "index.html").is_file():
            return c
    raise FileNotFoundError(f"no console page (index.html) in {[str(c) for c in candidates]}")


def find_three_dir(web_dir: Path, explicit: str = "") -> Path | None:
    """three.js's npm package directory (has ``build/three.module.js``), or None: ``explicit``,
    ``web_dir/node_modules/three``, this source tree's ``web/node_modules/three``."""
    candidates = [Path(explicit)] if explicit else []
    candidates += [web_dir / "node_modules" / "three",
                   Path(__file__).resolve().parents[2] / "web" / "node_modules" / "three"]
    for c in candidates:
        if (c / "build" / "three.module.js").is_file():
            return c
    return None


class _Client:
    def __init__(self, ws: web.WebSocketResponse) -> None:
        self.ws = ws
        self.queue: list[str] = []
        self.latest: str | None = None
        self.event = asyncio.Event()


class ConsoleServer:
    """The HTTP/websocket server of the console.

    Args:
        web_dir: the page's files (see :func:`find_web_dir`).
        three_dir: three.js's npm package directory, or None (the page then says how to
            install it).
        bind, port: where to listen (port 0: any free port; see :attr:`port` after start).
        on_request: ``(client, Request)``, for each valid page request (server thread).
        on_disconnect: ``(client)``, when a page's websocket closes (server thread).
        hello: returns the hello object sent to each new page.
    """

    def __init__(self, web_dir: Path, three_dir: Path | None, bind: str, port: int,
                 on_request: Callable[[int, Request], None],
                 on_disconnect: Callable[[int], None],
                 hello: Callable[[], dict[str, Any]]) -> None:
        self.web_dir = Path(web_dir)
        self.three_dir = Path(three_dir) if three_dir is not None else None
        self.bind = bind
        self.port = int(port)
        self._on_request = on_request
        self._on_disconnect = on_disconnect
        self._hello = hello
        self._ids = itertools.count(1)
        self._clients: dict[int, _Client] = {}
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="console-http",
                                        daemon=True)
        self._runner: web.AppRunner | None = None
        self.invalid_requests = 0

    # -- life cycle -------------------------------------------------------------------
    def start(self, timeout: float = 10.0) -> int:
        """Start listening; returns the port. Raises OSError if the address cannot be bound."""
        self._thread.start()
        fut = asyncio.run_coroutine_threadsafe(self._start(), self._loop)
        try:
            self.port = fut.result(timeout)
        except BaseException:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=2.0)
            raise
        return self.port

    async def _start(self) -> int:
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/vendor/three/{path:.+}", self._three)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.bind, self.port)
        await site.start()
        return int(self._runner.addresses[0][1])

    def stop(self) -> None:
        """Close every page and stop the server thread (idempotent)."""
        if not self._thread.is_alive():
            return
        try:
            asyncio.run_coroutine_threadsafe(self._stop(), self._loop).result(5.0)
        except Exception:
            pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)

    async def _stop(self) -> None:
        for c in list(self._clients.values()):
            await c.ws.close()
        if self._runner is not None:
            await self._runner.cleanup()

    @property
    def clients(self) -> int:
        return len(self._clients)

    # -- outgoing (any thread) --------------------------------------------------------
    def send(self, client: int, obj: dict[str, Any]) -> None:
        """Queue ``obj`` (JSON) for one page."""
        text = json.dumps(obj, allow_nan=False)
        self._loop.call_soon_threadsafe(self._queue, client, text)

    def broadcast(self, obj: dict[str, Any]) -> None:
        """Make ``obj`` (JSON) every page's latest state (an unsent older one is dropped)."""
        if not self._clients:
            return
        text = json.dumps(obj, allow_nan=False)
        self._loop.call_soon_threadsafe(self._latest, text)

    def _queue(self, client: int, text: str) -> None:
        c = self._clients.get(client)
        if c is not None:
            c.queue.append(text)
            c.event.set()

    def _latest(self, text: str) -> None:
        for c in self._clients.values():
            c.latest = text
            c.event.set()

    async def _sender(self, c: _Client) -> None:
        try:
            while not c.ws.closed:
                await c.event.wait()
                c.event.clear()
                while c.queue:
                    await c.ws.send_str(c.queue.pop(0))
                if c.latest is not None:
                    text, c.latest = c.latest, None
                    await c.ws.send_str(text)
        except (ConnectionError, RuntimeError, asyncio.CancelledError):
            pass

    # -- HTTP -------------------------------------------------------------------------
    @web.middleware
    async def _guard(self, request: web.Request, handler):
        if not host_allowed(request.headers.get("Host"), self.bind):
            return web.Response(status=403, text="host not allowed\n")
        resp = await handler(request)
        resp.headers["X-Frame-Options"] = "DENY"
        resp.headers["X-Content-Type-Options"] = "nosniff"
        resp.headers["Cache-Control"] = "no-store"
        resp.headers["Referrer-Policy"] = "no-referrer"
        return resp

    def _file(self, root: Path, rel: str) -> web.StreamResponse:
        base = root.resolve()
        path = (base / rel).resolve()
        if base not in path.parents or path.suffix not in _TYPES or not path.is_file():
            raise web.HTTPNotFound()
        return web.Response(body=path.read_bytes(), content_type=_TYPES[path.suffix],
                            charset="utf-8" if path.suffix != ".png" else None)

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return self._file(self.web_dir, "index.html")

    async def _static(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        if name == "index.html" or "/" in name:
            raise web.HTTPNotFound()
        return self._file(self.web_dir, name)

    async def _three(self, request: web.Request) -> web.StreamResponse:
        if self.three_dir is None:
            raise web.HTTPNotFound(text="three.js is not installed: run `npm ci` in "
                                        "src/mgaxos_trajectory/web (docs/console.md)")
        rel = request.match_info["path"]
        if not (rel.startswith("build/") or rel.startswith("examples/jsm/")):
            raise web.HTTPNotFound()
        return self._file(self.three_dir, rel)

    # -- websocket --------------------------------------------------------------------
    async def _ws(self, request: web.Request) -> web.StreamResponse:
        if not origin_allowed(request.headers.get("Origin"), request.headers.get("Host")):
            return web.Response(status=403, text="origin not allowed\n")
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT, max_msg_size=MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        cid = next(self._ids)
        client = _Client(ws)
        self._clients[cid] = client
        sender = asyncio.ensure_future(self._sender(client))
        self._queue(cid, json.dumps({"type": "hello", "client": cid, **self._hello()},
                                    allow_nan=False))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    self._message(cid, msg.data)
                elif msg.type in (WSMsgType.BINARY,):
                    self._refuse(cid, None, "message: binary messages are not accepted")
                else:
                    break
        finally:
            self._clients.pop(cid, None)
            sender.cancel()
            try:
                self._on_disconnect(cid)
            except Exception:
                pass
        return ws

    def _refuse(self, cid: int, rid: Any, text: str) -> None:
        self.invalid_requests += 1
        self._queue(cid, json.dumps({"type": "reply", "id": rid if isinstance(rid, int) else None,
                                     "ok": False, "message": f"refused: {text}"}))

    def _message(self, cid: int, data: str) -> None:
        try:
            obj = json.loads(data)
        except ValueError:
            self._refuse(cid, None, "message: not JSON")
            return
        try:
            req = parse_request(obj)
        except ConsoleRequestError as exc:
            self._refuse(cid, obj.get("id") if isinstance(obj, dict) else None, str(exc))
            return
        if req.kind == "ping":  # answered here: the page's round-trip time to the server
            self._queue(cid, json.dumps({"type": "pong", "t": req.t}))
            return
        try:
            self._on_request(cid, req)
        except Exception as exc:  # the server must survive a bug in a handler
            self._refuse(cid, req.id, f"internal error: {type(exc).__name__}: {exc}")
