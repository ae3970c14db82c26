"""``--backend ros`` where ROS is missing or not running: one clear message and the fix, never a traceback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]

HIDE_ROS = """
import sys
class HideRos:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("rospy", "rosgraph", "std_msgs", "geometry_msgs", "nav_msgs"):
            raise ModuleNotFoundError(f"No module named {name!r}")
        return None
sys.meta_path.insert(0, HideRos())
from controller.cli import main
raise SystemExit(main(sys.argv[1:]))
"""


def closed_port() -> int:
    """A local TCP port nobody listens on."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def handpilot(
    *argv: str, hide_ros: bool = False, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-c", HIDE_ROS, *argv] if hide_ros else [sys.executable, "-m", "controller", *argv]
    return subprocess.run(
        command, cwd=REPO_ROOT, capture_output=True, text=True, timeout=60, env={**os.environ, **(env or {})}
    )


def recording(tmp_path: Path) -> Path:
    """Written in this process: the runs under test are the subprocesses (each one's start costs seconds)."""
    from controller.cli import main

    rec = tmp_path / "rec.jsonl"
    assert (
        main(["synth", "--shape", "line", "--duration-s", "1", "--out", str(rec), "--truth", str(tmp_path / "t.csv")])
        == 0
    )
    return rec


def test_that_run_without_rospy_says_what_to_install(tmp_path: Path) -> None:
    rec = recording(tmp_path)
    result = handpilot(
        "run", "--source", f"replay:{rec}", "--backend", "ros", "--log", str(tmp_path / "log"), hide_ros=True
    )
    assert result.returncode == 2, result.stderr
    assert "ROS 1 is not available here: cannot import rospy" in result.stderr
    assert "apt-get install ros-core python3-rospy" in result.stderr and "tools/setup.py" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "log" / "flight.jsonl").exists()  # refused before anything started


def test_that_run_without_a_master_says_how_to_start_one(tmp_path: Path) -> None:
    rec = recording(tmp_path)
    env = {"ROS_MASTER_URI": f"http://127.0.0.1:{closed_port()}"}
    result = handpilot(
        "run", "--source", f"replay:{rec}", "--backend", "ros:drone1", "--log", str(tmp_path / "log"), env=env
    )
    if "not available here" in result.stderr:
        assert result.returncode == 2  # no ROS on this machine: the message says so
        return
    assert result.returncode == 1, result.stderr
    assert f"no ROS master at {env['ROS_MASTER_URI']}" in result.stderr and "roscore" in result.stderr
    assert "Traceback" not in result.stderr


def test_that_ros_sim_without_rospy_says_what_to_install() -> None:
    result = handpilot("ros-sim", "--duration-s", "1", hide_ros=True)
    assert result.returncode == 2 and "apt-get install ros-core" in result.stderr
    assert "Traceback" not in result.stderr


def test_that_ros_sim_without_a_master_says_how_to_start_one() -> None:
    port = closed_port()
    result = handpilot("ros-sim", "--duration-s", "1", env={"ROS_MASTER_URI": f"http://127.0.0.1:{port}"})
    if "not available here" in result.stderr:
        assert result.returncode == 2  # no ROS on this machine: the message above says so
        return
    assert result.returncode == 1, result.stderr
    assert f"no ROS master at http://127.0.0.1:{port}" in result.stderr and "roscore" in result.stderr
    assert "Traceback" not in result.stderr
