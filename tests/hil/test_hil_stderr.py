"""A Tello flight whose standard error nobody reads (a stalled pager, a service whose log pipe is full).

djitellopy logs through a handler of its own on standard error: a garbage state packet is logged by its state
thread. With the stream taking no write, that thread stopped in the log call, and the telemetry with it: the flight
ended "telemetry lost", its landing unconfirmed. While a run flies, every write to standard error now goes through
the status line's writer, the one thread a stream that does not read may stop.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from children import reaped
from command_json import last_json
from unread_pipe import full_pipe

from controller.sim.mock_tello import MockTello

from .conftest import REPO_ROOT

pytestmark = [pytest.mark.hil, pytest.mark.usefixtures("udp_8889_lock")]


def test_that_a_tello_flight_whose_stderr_nobody_reads_keeps_its_telemetry_through_djitellopy_s_log_and_lands(
    mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    """Test fails before: "telemetry lost for 3.0 s", landed false, and the process waited on its stderr."""
    from controller.messages import Trajectory, frozen_array
    from controller.planning.plan_io import save_plan
    from controller.planning.planner import make_plan
    from controller.profile import Profile
    from controller.sim.synthetic_hand import shape_path

    t_s, path_m = shape_path("line", duration_s=6.0, rate_hz=30.0)
    plan = tmp_path / "plan.json"
    save_plan(plan, make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), Profile()))
    mock = mock_factory("garbage=1", 1)  # a garbage state packet 2 s after the takeoff, then every 5 s
    host, port = mock.address
    log = tmp_path / "log"
    argv = [sys.executable, "-m", "controller", "fly", str(plan), "--backend", f"tello:{host}:{port}", "--json",
            "--no-report", "--log", str(log)]  # fmt: skip
    read_end, write_end = full_pipe()
    process = subprocess.Popen(argv, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=write_end)
    os.close(write_end)
    with reaped(process):
        try:
            with contextlib.suppress(subprocess.TimeoutExpired):  # the whole flight and the exit, its stderr unread
                process.wait(timeout=90.0)
            ended_unread = process.poll() is not None
        finally:
            with os.fdopen(read_end, "rb") as reader:  # now it reads: a run still waiting can say its lines and end
                stderr = reader.read().decode(errors="replace").lstrip(".")
        out, _ = process.communicate(timeout=60)
    summary = last_json(out, stderr)
    assert mock.faults_injected.get("garbage", 0) >= 1, mock.faults_injected
    assert summary["exit_reason"] == "flight complete" and summary["landed_by"] == "command", (summary, stderr)
    assert ended_unread and process.returncode == 0, stderr[-2000:]
