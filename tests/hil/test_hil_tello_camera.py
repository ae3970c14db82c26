"""Hardware-in-the-loop: the drone's own camera as the hand source (``handpilot run --source tello``).

The daemon runs in a subprocess (it holds djitellopy's ports) against the mock Tello here, which
streams real H.264 once it hears ``streamon``; the run's recording must then replay like any other.
As root, the same run goes with the defaults a real drone needs: the camera at 192.168.10.1 in its own
network namespace, the video to the laptop's UDP 11111.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from controller.messages import FlightPhase
from controller.sim.mock_tello import MockTello
from controller.sim.netns import DroneLink

pytestmark = [pytest.mark.hil, pytest.mark.usefixtures("udp_8889_lock")]

RUN_TIMEOUT_S = 90.0
# How long the runs that must see frames last, counted from when the feed is ready: under a load of 7-9 on 2 cores
# the worker's start and model load took 9 s, longer than the whole run when --max-duration-s counted from the loop.
SEEING_RUN_S = "8"


def run_argv(source: str, backend: str, tmp_path: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "controller", "run", "--source", source, "--backend", backend,
            "--log", str(tmp_path / "log"), "--json-summary", "--status", "off", *extra]  # fmt: skip


def test_that_a_run_on_the_tellos_camera_receives_frames_records_them_and_the_recording_replays(
    hil_run: Any, free_port: Callable[[], int], mock_factory: Callable[..., MockTello], tmp_path: Path
) -> None:
    video_port = free_port()
    mock = mock_factory("", 1, video_port)
    host, port = mock.address
    argv = run_argv(f"tello:{video_port}", f"tello:{host}:{port}", tmp_path,
                    "--record", str(tmp_path / "rec"), "--max-duration-s", SEEING_RUN_S)  # fmt: skip
    code, summary, stderr = hil_run(argv, timeout_s=RUN_TIMEOUT_S)
    assert code == 0, stderr[-3000:]
    assert summary["exit_reason"] == f"stopped after {SEEING_RUN_S} s", summary
    assert summary["feed"]["frames_received"] >= 10, summary["feed"]  # the mock's 30 fps, minus model loading
    assert summary["feed"]["frames_processed"] == summary["feed"]["frames_received"]
    assert mock.summary()["takeoffs"] == 0 and mock.phase is FlightPhase.LANDED  # no hand seen: never flew
    recorded = (tmp_path / "rec" / "recording.jsonl").read_text().splitlines()
    assert len(recorded) >= summary["feed"]["frames_received"]  # a header line, then every frame received

    argv = run_argv(f"replay:{tmp_path / 'rec'}", "sim", tmp_path / "replayed")
    code, replayed, stderr = hil_run(argv, timeout_s=RUN_TIMEOUT_S)
    assert code == 0, stderr[-3000:]
    assert replayed["feed"]["frames_total"] == summary["feed"]["frames_received"]


def test_that_a_tello_camera_that_sends_no_video_fails_the_run_with_a_hint_and_never_takes_off(
    hil_run: Any, free_port: Callable[[], int], mock_factory: Callable[..., MockTello], tmp_path: Path
) -> None:
    mock = mock_factory("", 1, free_port())  # it streams, but to a port nobody listens on
    host, port = mock.address
    argv = run_argv(f"tello:{free_port()}", f"tello:{host}:{port}", tmp_path, "--max-duration-s", "20")
    code, summary, stderr = hil_run(argv, timeout_s=RUN_TIMEOUT_S)
    assert code == 1, (summary, stderr[-3000:])
    assert summary["exit_reason"] == "source failed"
    assert "no video from the Tello" in summary["source_error"] and "streamon" in summary["source_error"]
    assert "Traceback" not in stderr
    assert mock.summary()["takeoffs"] == 0


def test_that_the_tellos_camera_is_refused_with_another_backend(hil_run: Any, tmp_path: Path) -> None:
    code, summary, stderr = hil_run(run_argv("tello", "sim", tmp_path), timeout_s=RUN_TIMEOUT_S)
    assert code == 2
    assert "--backend tello" in summary["error"] and "Traceback" not in stderr


def test_that_a_refused_streamon_ends_the_run_with_a_clear_message_before_any_takeoff(
    hil_run: Any, free_port: Callable[[], int], mock_factory: Callable[..., MockTello], tmp_path: Path
) -> None:
    mock = mock_factory("error-rate=1", 1, free_port())  # the drone refuses every control command
    host, port = mock.address
    argv = run_argv(f"tello:{free_port()}", f"tello:{host}:{port}", tmp_path, "--max-duration-s", "20")
    code, summary, stderr = hil_run(argv, timeout_s=RUN_TIMEOUT_S)
    assert code == 1 and summary["exit_reason"] == "camera refused", (summary, stderr[-3000:])
    assert "refused 'streamon'" in summary["error"] and "nothing takes off" in summary["error"], summary
    assert "refused 'streamon'" in stderr and "Traceback" not in stderr and "internal error" not in stderr
    assert summary["ticks"] == 0 and summary["feed"] == {}, summary  # the loop never ran blind
    assert mock.summary()["takeoffs"] == 0 and mock.faults_injected["error"] >= 1


@pytest.mark.netns
def test_that_the_tellos_camera_works_with_a_real_drones_defaults_in_network_namespaces(
    link: DroneLink, drone_mock: Callable[..., Any], tmp_path: Path
) -> None:
    mock = drone_mock()  # 192.168.10.1:8889; after streamon it streams to the laptop's 192.168.10.2:11111
    argv = run_argv("tello", "tello", tmp_path, "--record", str(tmp_path / "rec"), "--max-duration-s", SEEING_RUN_S)
    done = subprocess.run(link.in_laptop(argv), capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1])
    assert summary["exit_reason"] == f"stopped after {SEEING_RUN_S} s", summary
    assert summary["feed"]["frames_received"] >= 10, summary["feed"]
    recorded = (tmp_path / "rec" / "recording.jsonl").read_text().splitlines()
    assert len(recorded) == summary["feed"]["frames_received"] + 1  # a header line, then every frame received
    report = mock.report()
    assert report["takeoffs"] == 0 and report["final_phase"] == "landed", report  # no hand in the picture
