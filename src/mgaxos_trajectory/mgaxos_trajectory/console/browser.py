"""Headless Chromium driven over the Chrome DevTools Protocol, for the console's browser tests.

A small synchronous client (aiohttp's websocket client on a private asyncio loop in a thread):
start Debian's ``chromium`` headless with a throw-away profile, open a page, evaluate
JavaScript, press and release the mouse at an element, take a screenshot, and collect the
page's console errors and uncaught exceptions. Chromium is started with networking features
off and is only ever pointed at 127.0.0.1 by the tests.

    with HeadlessChromium() as b:
        b.navigate("http://127.0.0.1:8080/")
        b.evaluate("document.title")
        b.screenshot("page.png")

:func:`find_chromium` says whether a browser is installed (tests skip with the reason if not).
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["BrowserError", "HeadlessChromium", "find_chromium"]

_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
#: Flags for a quiet, deterministic headless run that renders WebGL in software (SwiftShader).
FLAGS = (
    "--headless=new", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
    "--no-default-browser-check", "--disable-extensions", "--disable-default-apps",
    "--metrics-recording-only", "--mute-audio", "--disable-features=Translate,MediaRouter",
    "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows", "--password-store=basic",
)


class BrowserError(RuntimeError):
    """Chromium did not start, a DevTools call failed, or page JavaScript threw."""


def find_chromium() -> str | None:
    """Path of an installed Chromium/Chrome binary, or None."""
    for name in _NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class HeadlessChromium:
    """One headless Chromium with one page, driven over CDP (see the module docstring).

    Args:
        binary: the browser (default :func:`find_chromium`).
        width, height: the window size [CSS px].
        timeout: default timeout of each call [s].
    """

    def __init__(self, binary: str | None = None, width: int = 1440, height: int = 900,
                 timeout: float = 30.0) -> None:
        self.binary = binary or find_chromium()
        if self.binary is None:
            raise BrowserError("no chromium binary on PATH (apt-get install chromium)")
        self.width, self.height, self.timeout = int(width), int(height), float(timeout)
        self._profile = Path(tempfile.mkdtemp(prefix="mgaxos-chromium-"))
        self._proc: subprocess.Popen | None = None
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True,
                                        name="cdp")
        self._ids = itertools.count(1)
        self._pending: dict[int, asyncio.Future] = {}
        self._session = None
        self._ws = None
        self._reader = None
        self._events_lock = threading.Lock()
        self.errors: list[str] = []  # console errors, uncaught exceptions, error log entries
        self.console: list[str] = []  # every console message, "type: text"

    # -- life cycle -------------------------------------------------------------------
    def __enter__(self) -> HeadlessChromium:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        """Start the browser and attach to its page (BrowserError if it does not come up)."""
        args = [self.binary, *FLAGS, f"--user-data-dir={self._profile}",
                "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1",
                f"--window-size={self.width},{self.height}", "about:blank"]
        self._proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      stdin=subprocess.DEVNULL, start_new_session=True)
        port_file = self._profile / "DevToolsActivePort"
        end = time.monotonic() + self.timeout
        while not port_file.is_file() or len(port_file.read_text().split()) < 2:
            if self._proc.poll() is not None:
                raise BrowserError(f"chromium exited with {self._proc.returncode} at start")
            if time.monotonic() > end:
                self.close()
                raise BrowserError("chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        self._thread.start()
        self._run(self._attach(port))
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1,
                   "mobile": False})

    async def _attach(self, port: int) -> None:
        import aiohttp

        self._session = aiohttp.ClientSession()
        end = time.monotonic() + self.timeout
        page = None
        while page is None:
            async with self._session.get(f"http://127.0.0.1:{port}/json/list") as r:
                targets = await r.json(content_type=None)
            page = next((t for t in targets if t.get("type") == "page"), None)
            if page is None:
                if time.monotonic() > end:
                    raise BrowserError("no page target")
                await asyncio.sleep(0.05)
        self._ws = await self._session.ws_connect(page["webSocketDebuggerUrl"], max_msg_size=0)
        self._reader = asyncio.ensure_future(self._read())

    async def _read(self) -> None:
        import aiohttp

        async for msg in self._ws:
            if msg.type != aiohttp.WSMsgType.TEXT:
                continue
            data = json.loads(msg.data)
            if "id" in data:
                fut = self._pending.pop(data["id"], None)
                if fut is not None and not fut.done():
                    fut.set_result(data)
            else:
                self._event(data.get("method", ""), data.get("params", {}))
        for fut in self._pending.values():
            if not fut.done():
                fut.set_exception(BrowserError("DevTools connection closed"))

    def _event(self, method: str, p: dict) -> None:
        with self._events_lock:
            if method == "Runtime.consoleAPICalled":
                text = " ".join(str(a.get("value", a.get("description", ""))) for a in
                                p.get("args", []))
                self.console.append(f"{p.get('type')}: {text}")
                if p.get("type") in ("error", "assert"):
                    self.errors.append(f"console.{p.get('type')}: {text}")
            elif method == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                desc = d.get("exception", {}).get("description") or d.get("text", "")
                self.errors.append(f"exception: {desc}")
            elif method == "Log.entryAdded":
                e = p.get("entry", {})
                if e.get("level") == "error":
                    self.errors.append(f"log: {e.get('text')} {e.get('url', '')}".strip())

    def close(self) -> None:
        """Close the browser and remove its profile (idempotent)."""
        if self._thread.is_alive():
            try:
                self._run(self._close(), timeout=5.0)
            except Exception:
                pass
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5.0)
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=5.0)
        shutil.rmtree(self._profile, ignore_errors=True)

    async def _close(self) -> None:
        if self._ws is not None and not self._ws.closed:
            try:
                await asyncio.wait_for(self._send("Browser.close", {}), 2.0)
            except Exception:
                pass
            await self._ws.close()
        if self._session is not None:
            await self._session.close()

    # -- calls ------------------------------------------------------------------------
    def _run(self, coro, timeout: float | None = None):
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)
        return fut.result(self.timeout if timeout is None else timeout)

    async def _send(self, method: str, params: dict) -> dict:
        i = next(self._ids)
        fut = self._loop.create_future()
        self._pending[i] = fut
        await self._ws.send_str(json.dumps({"id": i, "method": method, "params": params}))
        return await fut

    def call(self, method: str, params: dict | None = None, timeout: float | None = None
             ) -> dict:
        """One CDP command; its result (BrowserError on a protocol error)."""
        data = self._run(self._send(method, params or {}), timeout)
        if "error" in data:
            raise BrowserError(f"{method}: {data['error'].get('message')}")
        return data.get("result", {})

    def evaluate(self, expression: str, timeout: float | None = None) -> Any:
        """The value of a JavaScript expression in the page (promises awaited)."""
        r = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                           "awaitPromise": True}, timeout)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise BrowserError(d.get("exception", {}).get("description") or d.get("text"))
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float, what: str = "") -> Any:
        """Poll ``expression`` until it is truthy; its value (BrowserError on timeout)."""
        end = time.monotonic() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > end:
                raise BrowserError(f"timed out waiting for {what or expression}")
            time.sleep(0.05)

    def navigate(self, url: str, timeout: float | None = None) -> None:
        """Open ``url`` and wait until the document has loaded."""
        self.call("Page.navigate", {"url": url})
        self.wait_for("document.readyState === 'complete' && location.href !== 'about:blank'",
                      self.timeout if timeout is None else timeout, f"{url} to load")

    def center(self, selector: str) -> tuple[float, float]:
        """Centre of the element matching the CSS ``selector`` [CSS px]."""
        r = self.evaluate(
            f"(() => {{ const e = document.querySelector({json.dumps(selector)}); if (!e) "
            f"return null; const b = e.getBoundingClientRect(); return [b.left + b.width / 2, "
            f"b.top + b.height / 2]; }})()")
        if r is None:
            raise BrowserError(f"no element {selector}")
        return float(r[0]), float(r[1])

    def mouse(self, kind: str, x: float, y: float) -> None:
        """``kind`` = pressed, released or moved, at (x, y), left button."""
        event = {"pressed": "mousePressed", "released": "mouseReleased",
                 "moved": "mouseMoved"}[kind]
        params = {"type": event, "x": x, "y": y, "button": "left" if kind != "moved" else "none",
                  "clickCount": 1 if kind != "moved" else 0}
        if kind == "pressed":
            params["buttons"] = 1
        self.call("Input.dispatchMouseEvent", params)

    def press(self, selector: str) -> None:
        x, y = self.center(selector)
        self.mouse("moved", x, y)
        self.mouse("pressed", x, y)

    def release(self, selector: str) -> None:
        x, y = self.center(selector)
        self.mouse("released", x, y)

    def click(self, selector: str) -> None:
        """Press and release at one point, as a mouse does: a page that re-lays itself out
        between the two (a status line added) must not turn the click into a drag."""
        x, y = self.center(selector)
        self.mouse("moved", x, y)
        self.mouse("pressed", x, y)
        self.mouse("released", x, y)

    def screenshot(self, path) -> Path:
        """Save a PNG of the page to ``path``."""
        data = self.call("Page.captureScreenshot", {"format": "png"})["data"]
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(base64.b64decode(data))
        return p

    def page_errors(self) -> list[str]:
        with self._events_lock:
            return list(self.errors)
