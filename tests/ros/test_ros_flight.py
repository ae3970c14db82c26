"""The whole daemon flies the synthetic hand's scripted interaction through ROS, against ``handpilot ros-sim``.

Both run as subprocesses on the session's roscore; this process listens to ``cmd_vel`` with rospy, as
``rostopic echo`` would, and checks what the robot was told against the flight log: m/s, in the base
frame of REP 103 (x forward, y left, z up). Killing ros-sim in flight must end in the link failsafe.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from command_json import last_json

from controller.profile import RosProfile, load_profile
from controller.report.flightlog import read_flight_log

pytestmark = pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning")  # inside rospy

REPO_ROOT = Path(__file__).resolve().parents[2]
RUN_TIMEOUT_S = 120.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The synthetic hand's full script: appear, draw a circle, OK, pause, OK, lower the hand."""
    from controller.cli import main

    out = tmp_path_factory.mktemp("ros-rec")
    rec = out / "rec.jsonl"
    argv = ["synth", "--shape", "circle", "--script", "full", "--seed", "1", "--out", str(rec)]
    assert main([*argv, "--truth", str(out / "truth.csv")]) == 0
    return rec


def start_run(recording: Path, namespace: str, log_dir: Path, report: bool = False) -> subprocess.Popen[str]:
    """``report``: draw the picture and report after the run (3-5 s of CPU), as a user's run does."""
    argv = [
        sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}", "--backend", f"ros:{namespace}",
        "--log", str(log_dir), "--json-summary", "--status", "off", *([] if report else ["--no-report"]),
    ]  # fmt: skip
    return subprocess.Popen(argv, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish_run(run: subprocess.Popen[str]) -> tuple[int, dict[str, Any], str]:
    out, err = run.communicate(timeout=RUN_TIMEOUT_S)
    lines = [line for line in out.splitlines() if line.strip()]
    return run.returncode, json.loads(lines[-1]) if lines else {}, err


class Listener:
    """Every message on a topic, as rostopic echo shows them."""

    def __init__(self, topic: str, kind: Any) -> None:
        from controller.backends.ros_runtime import init_node

        rospy = init_node("handpilot_tests", 5.0)
        self.messages: list[Any] = []
        self._lock = threading.Lock()
        self._subscriber = rospy.Subscriber(topic, kind, self._on_message, queue_size=100)

    def _on_message(self, message: Any) -> None:
        with self._lock:
            self.messages.append(message)

    def close(self) -> list[Any]:
        self._subscriber.unregister()
        with self._lock:
            return list(self.messages)


def twist_rows(messages: list[Any]) -> np.ndarray:
    """cmd_vel messages as rows (linear x, y, z, angular z)."""
    return np.array([(m.linear.x, m.linear.y, m.linear.z, m.angular.z) for m in messages]).reshape(-1, 4)


def path_points(message: Any) -> np.ndarray:
    return np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in message.poses]).reshape(-1, 3)


def test_that_the_scripted_flight_flies_through_ros_and_cmd_vel_carries_m_per_s_in_rep_103(
    ros_sim: Callable[..., Any], namespace: str, recording: Path, tmp_path: Path
) -> None:
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Path as PathMessage

    sim = ros_sim(namespace)
    cmd_vel = Listener(f"/{namespace}/cmd_vel", Twist)
    views = {
        name: Listener(f"/{namespace}/handpilot/{name}", PathMessage) for name in ("plan", "drawn_path", "flown_path")
    }
    poses = Listener(f"/{namespace}/handpilot/pose", PoseStamped)
    code, summary, err = finish_run(start_run(recording, namespace, tmp_path / "log", report=True))
    twists = twist_rows(cmd_vel.close())
    seen = {name: listener.close() for name, listener in views.items()}
    seen_poses = poses.close()
    sim_code, sim_out, _ = sim.stop()

    assert code == 0, err
    assert "Traceback" not in err
    assert summary["landed"] and summary["landing_confirmed"]
    assert summary["report"] == str(tmp_path / "log" / "report.html")  # a ROS run's log draws as any other
    assert summary["states_visited"][:4] == ["idle", "detecting", "confirm", "executing"]
    sim_summary = last_json(sim_out)
    assert sim_code == 0 and sim_summary["received"]["takeoff"] == 1 and sim_summary["received"]["land"] >= 1
    assert sim_summary["final_phase"] == "landed"

    records = read_flight_log(tmp_path / "log")
    sent = np.array(
        [
            [r["setpoint"]["right_mps"], r["setpoint"]["forward_mps"], r["setpoint"]["up_mps"]]
            for r in records
            if r["action"] == "velocity" and r["telemetry"] and r["telemetry"]["phase"] == "flying"
        ]
    )
    moving = twists[np.abs(twists[:, :3]).max(axis=1) > 1e-9]
    assert len(moving) > 100, "cmd_vel carried almost nothing while the plan was flown"
    assert len(twists) >= 0.9 * len(sent), f"heard {len(twists)} cmd_vel of {len(sent)} sent"
    # REP 103, base frame (yaw stays 0): x = forward, y = left = -right, z = up, in m/s as planned, rounded
    # to the profile's cmd_vel_resolution_mps (a Tello's 1 cm/s), the robot's own resolution.
    expected = np.column_stack([sent[:, 1], -sent[:, 0], sent[:, 2]])
    step = RosProfile().cmd_vel_resolution_mps
    assert np.allclose(moving[:, :3] / step, np.round(moving[:, :3] / step), atol=1e-6)
    for twist in moving[:, :3]:
        nearest = np.min(np.abs(expected - twist).max(axis=1))
        assert nearest <= step / 2 + 1e-9, f"cmd_vel {twist} matches no setpoint sent"
    assert np.all(moving[:, 3] == 0.0)  # no yaw was asked for
    peak_mps = np.abs(moving[:, :3]).max()
    assert 0.2 < peak_mps < 1.0, f"peak {peak_mps} is not a drone's m/s (cm/s would be ~100x)"
    # The circle was drawn in the camera's x-y plane: the drone flies it right-up, so y and z both swing.
    assert np.ptp(moving[:, 1]) > 0.3 and np.ptp(moving[:, 2]) > 0.3

    flown = [r for r in records if r["reference_m"] is not None and r["truth_m"] is not None]
    assert len(flown) > 100, "the ground truth did not reach the flight log"
    errors_m = np.linalg.norm(
        np.array([r["truth_m"] for r in flown]) - np.array([r["reference_m"] for r in flown]), axis=1
    )
    assert float(np.sqrt(np.mean(errors_m**2))) < 0.05
    # RViz: the plan, the drawn path and the flown path in the odom frame (REP 103), the pose every tick.
    assert seen["plan"] and seen["drawn_path"] and seen["flown_path"] and len(seen_poses) > 100
    assert {m.header.frame_id for view in seen.values() for m in view} == {"odom"}
    plan = path_points(seen["plan"][-1])
    references = np.array([r["reference_m"] for r in flown])
    assert np.allclose(plan[0], [0.0, 0.0, 0.8])  # the hover point after takeoff
    planned_in_rep103 = np.column_stack([references[:, 1], -references[:, 0], references[:, 2]])
    # Every point of the plan on the topic was a reference the tracker flew (which may first fly an
    # identification hop that is not part of the plan), in REP 103 axes.
    gap_m = np.min(np.linalg.norm(plan[:, None, :] - planned_in_rep103[None, :, :], axis=2), axis=1)
    assert gap_m.max() < 0.05, "the plan on the topic is not the plan the tracker flew (or not in REP 103 axes)"
    drawn = path_points(seen["drawn_path"][-1])
    assert np.ptp(drawn, axis=0).max() == pytest.approx(1.0, abs=0.05)  # placed at the volume's target size
    flown_path = path_points(seen["flown_path"][-1])
    assert flown_path[:, 2].max() > 1.2  # the estimate went up the circle


def test_that_killing_ros_sim_in_flight_trips_the_link_guard_and_ends_with_exit_3(
    ros_sim: Callable[..., Any], namespace: str, recording: Path, tmp_path: Path
) -> None:
    sim = ros_sim(namespace)
    log_file = tmp_path / "log" / "flight.jsonl"
    run = start_run(recording, namespace, tmp_path / "log")
    deadline_s = time.monotonic() + RUN_TIMEOUT_S
    killed_at_s = None
    while killed_at_s is None and time.monotonic() < deadline_s and run.poll() is None:
        for line in log_file.read_text().splitlines() if log_file.exists() else []:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:  # the line being written
                break
            telemetry = record["telemetry"]
            if record["state"] == "executing" and telemetry and telemetry["height_m"] > 0.5:
                sim.process.send_signal(signal.SIGKILL)
                killed_at_s = record["t_s"]
                break
        time.sleep(0.2)
    assert killed_at_s is not None, "the drone never got airborne"
    code, summary, err = finish_run(run)

    assert code == 3, err
    assert "Traceback" not in err
    assert "telemetry" in summary["failsafe_reason"]
    assert summary["landed"] and not summary["landing_confirmed"]  # assumed down: nobody is left to say so
    assert "failsafe" in summary["states_visited"]
    records = read_flight_log(log_file)
    at = next(i for i, r in enumerate(records) if any(t["to"] == "failsafe" for t in r["transitions"]))
    tripped, land_after_s = records[at], load_profile(None).safety.telemetry_land_after_s  # the run's profile
    assert tripped["t_s"] > killed_at_s
    # telemetry_land_after_s (3 s) after the last odom, at the first tick that found it so old: read from the
    # ticks' own telemetry ages, not against the test's clock (the log it polled may trail a busy machine's loop)
    assert tripped["t_s"] - tripped["telemetry"]["t_s"] >= land_after_s
    assert records[at - 1]["t_s"] - records[at - 1]["telemetry"]["t_s"] < land_after_s
    assert tripped["action"] == "land"
