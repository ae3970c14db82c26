"""No ROS process outlives pytest: a pytest holding a roscore and a ros-sim is killed, and both are gone.

The probe (orphan_probe.py) runs in a pytest of its own, started here; it reports the pids of roscore's
process tree (roscore, rosmaster, rosout) and of the ros-sim, then sleeps until this test signals it:
SIGKILL (nothing in that pytest runs: the kernel's parent-death signal must do it) or SIGTERM (its
handler stops roscore, then pytest dies of the signal as before).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import REPO_ROOT, live_parents, ros_missing

PROBE = Path(__file__).with_name("orphan_probe.py")
GONE_WITHIN_S = 20.0  # roscore's shutdown of rosmaster and rosout, on a loaded machine


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_that_a_pytest_killed_while_holding_a_roscore_and_a_ros_sim_leaves_neither(
    sig: signal.Signals, tmp_path: Path
) -> None:
    missing = ros_missing()
    if missing:
        pytest.skip(missing)
    report = tmp_path / "probe.txt"
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")} | {"HANDPILOT_ORPHAN_PROBE": str(report)}
    probe = subprocess.Popen(
        [sys.executable, "-m", "pytest", str(PROBE), "-q", "-p", "no:cacheprovider", "--timeout", "600"],
        cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    pids: list[int] = []
    try:
        deadline_s = time.monotonic() + 90.0
        while not report.exists() or not report.read_text().endswith("\n"):
            assert probe.poll() is None and time.monotonic() < deadline_s, probe.communicate(timeout=10)[0][-2000:]
            time.sleep(0.2)
        pids = [int(word) for word in report.read_text().split()]
        assert len(pids) >= 3  # roscore, rosmaster (rosout, if it is up yet) and ros-sim
        probe.send_signal(sig)
        probe.communicate(timeout=30)
        assert probe.returncode == -sig
        deadline_s = time.monotonic() + GONE_WITHIN_S
        while set(pids) & set(live_parents()) and time.monotonic() < deadline_s:
            time.sleep(0.2)
        assert sorted(set(pids) & set(live_parents())) == [], f"outlived a pytest killed by {sig.name}"
    finally:
        if probe.poll() is None:
            probe.kill()
            probe.communicate(timeout=10)
        for pid in sorted(set(pids) & set(live_parents()), reverse=True):  # a failed run leaves nothing either
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGINT)
