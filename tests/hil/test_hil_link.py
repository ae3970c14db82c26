"""Radio trouble between a laptop and a drone in two network namespaces: no route, the link lost in flight.

The mock Tello runs in the drone's namespace at 192.168.10.1:8889; the whole daemon runs in the
laptop's with ``--backend tello`` (djitellopy's defaults). Skipped without root and ``ip netns``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from children import end
from command_json import last_json

from controller.sim.netns import DroneLink, netns_unavailable

pytestmark = [pytest.mark.hil, pytest.mark.netns, pytest.mark.usefixtures("udp_8889_lock")]

REPO_ROOT = Path(__file__).resolve().parents[2]
LINK_LOST_S = 8.0


def run_argv(recording: Path, log_dir: Path) -> list[str]:
    return [sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}", "--backend", "tello",
            "--log", str(log_dir), "--json-summary", "--status", "off"]  # fmt: skip


def wait_for_log(log_file: Path, predicate: Any, timeout_s: float) -> dict[str, Any]:
    """The first flight-log record that satisfies ``predicate`` (the log is flushed line by line)."""
    deadline_s = time.monotonic() + timeout_s
    while time.monotonic() < deadline_s:
        if log_file.exists():
            for line in log_file.read_text().splitlines():
                try:
                    record: dict[str, Any] = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line being written
                if predicate(record):
                    return record
        time.sleep(0.2)
    raise AssertionError(f"no flight-log record matched within {timeout_s:g} s")


def test_that_no_route_to_the_drone_refuses_with_the_wifi_hint_and_no_traceback(
    hil_recording: Path, tmp_path: Path
) -> None:
    why = netns_unavailable()
    if why:
        pytest.skip(why)
    with DroneLink(route=False) as lonely:  # a laptop with no interface towards the drone
        done = subprocess.run(lonely.in_laptop(run_argv(hil_recording, tmp_path / "log")), cwd=REPO_ROOT,
                              capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert done.returncode == 1, done.stderr[-2000:]
    assert "Wi-Fi" in done.stderr and "unreachable" in done.stderr.lower()
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr


def test_that_a_link_lost_for_8_s_in_flight_is_landed_by_our_land_once_it_answers(
    link: DroneLink, drone_mock: Callable[..., Any], hil_recording: Path, tmp_path: Path
) -> None:
    mock = drone_mock()
    try:
        log_dir = tmp_path / "log"
        daemon = subprocess.Popen(link.in_laptop(run_argv(hil_recording, log_dir)), cwd=REPO_ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        try:
            wait_for_log(log_dir / "flight.jsonl", lambda r: r["state"] == "executing" and r["reference_m"], 90)
            time.sleep(1.0)
            link.link_down()
            time.sleep(LINK_LOST_S)
            link.link_up()
            out, err = daemon.communicate(timeout=120)
        finally:
            end(daemon)
    finally:
        report = mock.report()
    summary = last_json(out, err)
    assert "Traceback" not in err and "internal error" not in err, err[-3000:]
    assert report["takeoffs"] == 1 and report["landings"] >= 1 and report["auto_landings"] == 0, report
    assert report["final_phase"] == "landed"
    assert summary["landed_by"] == "command" and summary["landed"] is True, summary
    assert summary["exit_code"] == 3 and "telemetry" in summary["failsafe_reason"], summary
