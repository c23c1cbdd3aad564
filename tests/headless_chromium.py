"""A page in headless Chromium for the tests (test_report.py): load a file:// URL, collect console errors and
uncaught exceptions, evaluate JavaScript, take screenshots. Chromium is driven over its DevTools protocol on a
pipe (``--remote-debugging-pipe``: JSON messages ending in a NUL byte on file descriptors 3 and 4), so no
WebSocket or browser-automation package is needed; only Debian's ``chromium``.

    with Page.open(chromium_path(), "file:///tmp/report.html") as page:
        page.errors          # console errors, uncaught exceptions, failed loads (one line each)
        page.evaluate("1 + 1")
        png = page.screenshot()
"""

from __future__ import annotations

import base64
import json
import os
import queue
import shutil
import subprocess
import tempfile
import threading
import time

CANDIDATES = ("chromium", "chromium-browser", "google-chrome")


def chromium_path() -> str | None:
    """``$CHROMIUM`` or the first of :data:`CANDIDATES` on the PATH; None when there is none."""
    if os.environ.get("CHROMIUM"):
        return shutil.which(os.environ["CHROMIUM"])
    return next((p for p in map(shutil.which, CANDIDATES) if p), None)


class Page:
    """One tab of a headless Chromium started for it (own profile in a temporary folder, 1400x900 viewport)."""

    def __init__(self, executable: str, width: int = 1400, height: int = 900, timeout: float = 60.0):
        self.timeout = timeout
        self.errors: list[str] = []
        self.events: list[dict] = []
        self._profile = tempfile.TemporaryDirectory(prefix="chromium-")
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def child_fds():  # the browser reads commands on fd 3 and writes replies and events on fd 4
            # dup first: a pipe end may itself be numbered 3 or 4
            r, w = os.dup(to_browser_r), os.dup(from_browser_w)
            os.dup2(r, 3)
            os.dup2(w, 4)

        args = [executable, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--hide-scrollbars",
                "--remote-debugging-pipe", f"--user-data-dir={self._profile.name}",
                f"--window-size={width},{height}", "about:blank"]
        self._stderr = open(os.path.join(self._profile.name, "stderr.txt"), "w+b")  # read on failure only
        # close_fds=False: Popen would close 3 and 4 after child_fds (Python's own descriptors are not inherited)
        self._proc = subprocess.Popen(args, preexec_fn=child_fds, close_fds=False, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=self._stderr)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._replies: queue.Queue = queue.Queue()
        self._next_id = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        target = self._call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self._session = self._call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})

    @classmethod
    def open(cls, executable: str, url: str, **kwargs) -> Page:
        """A page that has loaded ``url`` (its load event fired)."""
        page = cls(executable, **kwargs)
        try:
            page.navigate(url)
        except BaseException:
            page.close()
            raise
        return page

    # protocol
    def _read(self):
        buf = b""
        with os.fdopen(self._from_browser, "rb", buffering=0) as f:
            while True:
                chunk = f.read(1 << 16)
                if not chunk:
                    self._replies.put(None)
                    return
                buf += chunk
                *messages, buf = buf.split(b"\0")
                for m in messages:
                    self._replies.put(json.loads(m))

    def _send(self, method: str, params: dict | None, session: str | None) -> int:
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        return self._next_id

    def _wait(self, done, what: str, timeout: float | None = None):
        """Handle messages until ``done(message)`` returns a value other than None; -> that value."""
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"chromium: no {what} within {timeout or self.timeout:.0f} s")
            try:
                msg = self._replies.get(timeout=left)
            except queue.Empty:
                continue
            if msg is None:
                self._stderr.seek(0)
                err = self._stderr.read().decode(errors="replace")[-2000:]
                raise RuntimeError(f"chromium exited (code {self._proc.poll()}) while waiting for {what}: {err}")
            if "method" in msg:
                self._event(msg)
            out = done(msg)
            if out is not None:
                return out

    def _call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        mid = self._send(method, params, session)

        def reply(msg):
            if msg.get("id") == mid:
                if "error" in msg:
                    raise RuntimeError(f"chromium: {method}: {msg['error'].get('message')}")
                return msg.get("result", {})
            return None

        return self._wait(reply, f"reply to {method}")

    def call(self, method: str, params: dict | None = None) -> dict:
        """A DevTools protocol command in this page's session; -> its result."""
        return self._call(method, params, self._session)

    def _event(self, msg: dict):
        self.events.append(msg)
        method, p = msg["method"], msg.get("params", {})
        if method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            text = d.get("exception", {}).get("description") or d.get("text", "")
            self.errors.append(f"uncaught exception: {text.splitlines()[0] if text else d}")
        elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            args = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            self.errors.append(f"console.{p['type']}: {args}")
        elif method == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            e = p["entry"]
            self.errors.append(f"{e.get('source', 'log')}: {e.get('text', '')} {e.get('url', '')}".strip())

    # page
    def navigate(self, url: str):
        """Load ``url`` and wait for its load event."""
        self.events.clear()
        result = self.call("Page.navigate", {"url": url})
        if result.get("errorText"):
            raise RuntimeError(f"chromium: cannot load {url}: {result['errorText']}")
        self._wait(lambda m: True if m.get("method") == "Page.loadEventFired" else None, f"load event of {url}")

    def evaluate(self, expression: str, timeout: float | None = None):
        """The value of a JavaScript expression (promises awaited); a thrown error raises RuntimeError."""
        mid = self._send("Runtime.evaluate", {"expression": expression, "awaitPromise": True,
                                              "returnByValue": True}, self._session)

        def reply(msg):
            if msg.get("id") == mid:
                return msg

        msg = self._wait(reply, "evaluation", timeout)
        if "error" in msg:
            raise RuntimeError(f"chromium: evaluate: {msg['error'].get('message')}")
        res = msg["result"]
        if "exceptionDetails" in res:
            d = res["exceptionDetails"]
            raise RuntimeError(f"JavaScript error: {d.get('exception', {}).get('description') or d.get('text')}")
        return res["result"].get("value")

    def wait_for(self, expression: str, timeout: float | None = None, interval: float = 0.1):
        """Evaluate ``expression`` until it is truthy; -> its value."""
        deadline = time.monotonic() + (timeout or self.timeout)
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(interval)
        raise TimeoutError(f"chromium: {expression!r} still false after {timeout or self.timeout:.0f} s")

    def settle(self, seconds: float = 0.3):
        """Let the page run (timers, rendering) for a moment, handling its events."""
        try:
            self._wait(lambda m: None, "nothing", timeout=seconds)
        except TimeoutError:
            pass

    def screenshot(self) -> bytes:
        """PNG bytes of the viewport."""
        return base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"])

    def close(self):
        try:
            if self._proc.poll() is None:
                try:
                    self._send("Browser.close", None, None)
                    self._proc.wait(10)
                except (OSError, subprocess.TimeoutExpired):
                    self._proc.kill()
                    self._proc.wait(10)
        finally:
            try:
                os.close(self._to_browser)
            except OSError:
                pass
            self._stderr.close()
            self._profile.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
