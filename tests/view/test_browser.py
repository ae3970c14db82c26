"""The live view in a real browser: a replay with --view, watched by headless Chromium over its DevTools pipe.

Skips where Chromium is absent (.ci/run installs Debian's chromium; docs/view.md says how).
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from children import end
from command_json import last_json

from controller.shared_data import SHARED_DATA, shared_data_missing
from controller.view.chromium import Chromium, find_chromium

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium not found (apt-get install -y chromium, or set HANDPILOT_CHROMIUM)"
)
VIEW_LINE = re.compile(r"view: (http://\S+)\s+\(LAND token for the page: (\S+)\)")


class Run:
    """``handpilot run`` in a child process, its standard error collected line by line."""

    def __init__(self, args: list[str]) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "controller", "run", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.lines.append(line)

    def view(self, timeout_s: float = 60.0) -> tuple[str, str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.lines:
                found = VIEW_LINE.search(line)
                if found:
                    return found.group(1), found.group(2)
            assert self.process.poll() is None, "".join(self.lines)
            time.sleep(0.05)
        raise AssertionError("no view line on stderr:\n" + "".join(self.lines))

    def finish(self, timeout_s: float = 60.0) -> tuple[int, dict[str, Any]]:
        out, _ = self.process.communicate(timeout=timeout_s)
        self._reader.join(timeout=5)
        return self.process.returncode, last_json(out, "".join(self.lines))

    def kill(self) -> None:
        end(self.process)


def post_land(url: str, token: str) -> tuple[int, dict[str, object]]:
    request = urllib.request.Request(url + "land", method="POST", headers={"X-Handpilot-Token": token})
    try:
        with urllib.request.urlopen(request, timeout=5) as reply:
            return reply.status, json.loads(reply.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def test_that_the_page_follows_a_replay_from_idle_to_executing_with_the_plan_shown_and_lands_with_the_token(
    tmp_path: Path, interaction: Path
) -> None:
    with Chromium(CHROMIUM or "") as browser:  # started first: it is ready when the view is
        run = Run(["--source", f"replay:{interaction}", "--backend", "sim", "--view", "127.0.0.1:0",
                   "--log", str(tmp_path / "log"), "--json-summary", "--status", "off", "--no-report"])  # fmt: skip
        try:
            url, token = run.view()
            assert url.startswith("http://127.0.0.1:")
            browser.open(url)
            browser.wait_for("window.handpilot && window.handpilot.statesSeen.includes('executing')", 60.0)
            seen = browser.evaluate("window.handpilot.statesSeen")
            main_states = [s for s in seen if s in ("idle", "detecting", "confirm", "executing")]
            assert main_states == ["idle", "detecting", "confirm", "executing"], seen
            assert browser.evaluate("window.handpilot.planShown") is True
            assert browser.evaluate("document.getElementById('plan-length').textContent").endswith(" m")
            # The state shown is the state of the run, and /status says the same.
            with urllib.request.urlopen(url + "status", timeout=5) as reply:
                status = json.loads(reply.read())
            assert status["plan"]["length_m"] > 0.5 and status["volume"]["high_m"][2] > 1.0
            assert browser.evaluate("document.getElementById('state').dataset.state") in ("executing", "hover")
            # Nothing on the page commands the drone without the run's token.
            assert post_land(url, "not-the-token")[0] == 403
            assert browser.evaluate("window.handpilot.statesSeen.includes('landing')") is False
            code, body = post_land(url, token)
            assert code == 200 and body["ok"] is True
            assert post_land(url, token)[1]["result"] == "landing was already asked for"  # never a motor stop
            browser.wait_for("window.handpilot.statesSeen.includes('landing')", 20.0)
            exit_code, summary = run.finish()
            # The run is over and its server gone: the page says so, not "disconnected: retrying" for ever.
            browser.wait_for("document.getElementById('conn').textContent.startsWith('run over')", 10.0)
        finally:
            run.kill()
    assert exit_code == 0, "".join(run.lines)
    assert summary["exit_reason"] == "interrupted" and summary["landed"] is True
    assert "landing" in summary["states_visited"]


VIDEO = SHARED_DATA / "video" / "open_hand_moving_640x360.mp4"
VIDEO_MISSING = shared_data_missing(VIDEO)


@pytest.mark.skipif(VIDEO_MISSING is not None, reason=str(VIDEO_MISSING))
def test_that_a_live_source_shows_its_camera_image_under_the_skeleton(tmp_path: Path) -> None:
    with Chromium(CHROMIUM or "") as browser:
        run = Run(["--source", f"video:{VIDEO}", "--backend", "sim", "--view", "127.0.0.1:0",
                   "--log", str(tmp_path / "log"), "--json-summary", "--status", "off", "--no-report"])  # fmt: skip
        try:
            url, _ = run.view()
            browser.open(url)
            browser.wait_for("window.handpilot.frames >= 3", 60.0)  # JPEGs from the perception worker, decoded
            shape = browser.evaluate(
                "[document.getElementById('camera').width, document.getElementById('camera').height]"
            )
            assert shape[1] == round(shape[0] * 360 / 640)  # drawn in the video's own aspect
            with urllib.request.urlopen(url + "status", timeout=5) as reply:
                status = json.loads(reply.read())
            assert status["view"]["max_rate_hz"] <= 10
            browser.wait_for("document.getElementById('pose').textContent === 'open palm'", 30.0)
            run.process.send_signal(signal.SIGINT)
            exit_code, _ = run.finish()
        finally:
            run.kill()
    assert exit_code == 0, "".join(run.lines)


def _set_hidden(browser: Chromium, hidden: bool) -> None:
    """What a browser does to a tab put behind another: visibilityState and the visibilitychange event."""
    state = "hidden" if hidden else "visible"
    browser.evaluate(
        f"Object.defineProperty(document, 'visibilityState', {{value: '{state}', configurable: true}}); "
        f"Object.defineProperty(document, 'hidden', {{value: {str(hidden).lower()}, configurable: true}}); "
        "document.dispatchEvent(new Event('visibilitychange')); 1"
    )


def test_that_a_hidden_tab_gives_its_stream_back_and_takes_one_again_when_shown() -> None:
    """Each tab held its event stream open: a browser keeps six connections to one address, so a seventh tab of
    the view never loaded (Chromium: Page.navigate unanswered); a tab behind another now closes its stream."""
    from controller.profile import Profile
    from controller.view.hub import ViewHub

    hub = ViewHub(Profile(), "127.0.0.1", 0)
    hub.start()
    try:
        with Chromium(CHROMIUM or "") as browser:
            browser.open(hub.url)
            browser.wait_for("document.getElementById('conn').textContent === 'live'", 20.0)
            assert len(hub.server.streams) == 1
            _set_hidden(browser, True)
            deadline_s = time.monotonic() + 5.0
            while hub.server.streams and time.monotonic() < deadline_s:
                time.sleep(0.05)
            assert not hub.server.streams
            assert browser.evaluate("document.getElementById('conn').textContent").startswith("paused")
            _set_hidden(browser, False)
            browser.wait_for("document.getElementById('conn').textContent === 'live'", 20.0)
            assert len(hub.server.streams) == 1
    finally:
        hub.close()
