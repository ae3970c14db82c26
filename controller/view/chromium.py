"""A headless Chromium driven over its DevTools pipe: for the browser test, the screenshots and the benchmark.

``--remote-debugging-pipe`` makes Chromium read DevTools commands from fd 3 and write replies to fd 4,
each a JSON message ended by a NUL byte: no port, no websocket library. Only the few commands the
tools need: open a page, evaluate an expression, take a screenshot.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from types import TracebackType
from typing import Any

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
)


def find_chromium() -> str | None:
    """Chromium's executable: $HANDPILOT_CHROMIUM, else chromium / chromium-browser / google-chrome on PATH."""
    named = os.environ.get("HANDPILOT_CHROMIUM")
    if named:
        return named if Path(named).exists() else None
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class ChromiumError(RuntimeError):
    pass


PROFILE_REMOVAL_TRIES = 10
PROFILE_REMOVAL_PAUSE_S = 0.2


class Chromium:
    """One headless browser with one page, in a fresh empty profile that is deleted on close."""

    def __init__(self, executable: str, width_px: int = 1400, height_px: int = 1000, timeout_s: float = 20.0) -> None:
        self.timeout_s = timeout_s
        self._profile = tempfile.TemporaryDirectory(prefix="handpilot-chromium-")
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def wire_pipes() -> None:  # in the child, before exec: the DevTools pipe is fds 3 and 4
            reads, writes = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_browser_r, from_browser_w))
            os.dup2(reads, 3)
            os.dup2(writes, 4)

        args = [
            executable,
            *FLAGS,
            f"--user-data-dir={self._profile.name}",
            f"--window-size={width_px},{height_px}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        self.process = subprocess.Popen(
            args, preexec_fn=wire_pipes, close_fds=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._next_id = 0
        self._replies: dict[int, dict[str, Any]] = {}
        self._arrived = threading.Condition()
        self._reader = threading.Thread(target=self._read, name="chromium-devtools", daemon=True)
        self._reader.start()
        self._session = self._attach()
        self.send("Emulation.setDeviceMetricsOverride",
                  {"width": width_px, "height": height_px, "deviceScaleFactor": 1, "mobile": False})  # fmt: skip

    def _read(self) -> None:
        buffer = b""
        while True:
            chunk = os.read(self._from_browser, 1 << 16)
            if not chunk:
                break
            buffer += chunk
            *messages, buffer = buffer.split(b"\0")
            for raw in messages:
                message = json.loads(raw)
                if "id" in message:
                    with self._arrived:
                        self._replies[message["id"]] = message
                        self._arrived.notify_all()
        with self._arrived:
            self._arrived.notify_all()

    def send(self, method: str, params: dict[str, Any] | None = None, *, browser: bool = False) -> dict[str, Any]:
        """Send one DevTools command (to the page unless ``browser``) and return its result."""
        self._next_id += 1
        number = self._next_id
        message: dict[str, Any] = {"id": number, "method": method, "params": params or {}}
        if not browser:
            message["sessionId"] = self._session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        with self._arrived:
            while number not in self._replies:
                left = deadline - time.monotonic()
                if left <= 0 or self.process.poll() is not None:
                    raise ChromiumError(f"chromium did not answer {method}")
                self._arrived.wait(left)
            reply = self._replies.pop(number)
        if "error" in reply:
            raise ChromiumError(f"{method}: {reply['error'].get('message')}")
        result: dict[str, Any] = reply.get("result", {})
        return result

    def _attach(self) -> str:
        targets = self.send("Target.getTargets", browser=True)["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        attached = self.send("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True}, browser=True)
        return str(attached["sessionId"])

    def open(self, url: str) -> None:
        """Navigate to ``url`` and wait until the page has loaded (its scripts have run)."""
        self.send("Page.navigate", {"url": url})
        self.wait_for(f"location.href === {json.dumps(url)} && document.readyState === 'complete'", self.timeout_s)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (JSON-able values only)."""
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in result:
            raise ChromiumError(f"{expression}: {result['exceptionDetails'].get('text')}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float, poll_s: float = 0.1) -> Any:
        """Poll ``expression`` until it is truthy; its value, or ChromiumError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            with_value = self.evaluate(expression)
            if with_value:
                return with_value
            if time.monotonic() > deadline:
                raise ChromiumError(f"timed out after {timeout_s:g} s waiting for {expression}")
            time.sleep(poll_s)

    def screenshot(self, out_png: Path, full_page: bool = False) -> Path:
        params: dict[str, Any] = {"format": "png"}
        if full_page:
            params["captureBeyondViewport"] = True
            size = self.send("Page.getLayoutMetrics")["cssContentSize"]
            params["clip"] = {"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1}
        data = self.send("Page.captureScreenshot", params)["data"]
        out_png.write_bytes(base64.b64decode(data))
        return out_png

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        os.close(self._to_browser)
        self._reader.join(timeout=5)
        os.close(self._from_browser)
        self._remove_profile()

    def _remove_profile(self) -> None:
        """Delete the profile; Chromium's helper processes may write into it for a moment after the browser exits
        (seen: "Directory not empty" from the cleanup), so try again shortly, then delete what can be deleted."""
        for _ in range(PROFILE_REMOVAL_TRIES):
            try:
                self._profile.cleanup()
                return
            except OSError:
                time.sleep(PROFILE_REMOVAL_PAUSE_S)
        shutil.rmtree(self._profile.name, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
