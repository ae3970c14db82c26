"""No ROS process outlives its owner: a pytest holding a roscore and a ros-sim is interrupted or killed, and
both are gone; so is the ROS bench's roscore when the bench is.

The probe (orphan_probe.py) runs in a pytest of its own, started here; it reports the pids of roscore's
process tree (roscore, rosmaster, rosout) and of the ros-sim, then sleeps until this test signals it:
SIGINT (a Ctrl-C: pytest tears its fixtures down), SIGKILL (nothing in that pytest runs: the kernel's
parent-death signal must do it) or SIGTERM (its handler stops roscore, then pytest dies of the signal as
before). The bench (tools/bench/ros_flight.py) is signalled once its roscore is up, with rosmaster and rosout.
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
from children import end, signalled

from controller.ros.master_process import live_parents, process_tree

from .conftest import REPO_ROOT, ros_missing

PROBE = Path(__file__).with_name("orphan_probe.py")
BENCH = REPO_ROOT / "tools" / "bench" / "ros_flight.py"
GONE_WITHIN_S = 20.0  # roscore's shutdown of rosmaster and rosout, on a loaded machine
PYTEST_INTERRUPTED = 2  # pytest's exit code after a KeyboardInterrupt
ROS_NODES = ("rosmaster", "rosout")


def assert_gone_after(process: subprocess.Popen[str], sig: signal.Signals, pids: list[int], code: int) -> None:
    """Signal ``process``; it ends with ``code`` and, within GONE_WITHIN_S, none of ``pids`` is alive."""
    signalled(process, sig)
    assert process.returncode == code
    deadline_s = time.monotonic() + GONE_WITHIN_S
    while set(pids) & set(live_parents()) and time.monotonic() < deadline_s:
        time.sleep(0.2)
    assert sorted(set(pids) & set(live_parents())) == [], f"outlived a process ended by {sig.name}"


def command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def clean_up(process: subprocess.Popen[str], pids: list[int]) -> None:
    """A failed run leaves nothing either."""
    end(process)
    for pid in sorted(set(pids) & set(live_parents()), reverse=True):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGINT)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL, signal.SIGTERM], ids=["SIGINT", "SIGKILL", "SIGTERM"])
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
        assert_gone_after(probe, sig, pids, PYTEST_INTERRUPTED if sig is signal.SIGINT else -sig)
    finally:
        clean_up(probe, pids)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_that_the_ros_bench_interrupted_while_its_roscore_runs_leaves_no_ros_process(
    sig: signal.Signals, tmp_path: Path
) -> None:
    missing = ros_missing()
    if missing:
        pytest.skip(missing)
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    bench = subprocess.Popen(
        [sys.executable, str(BENCH), "--shapes", "circle", "--seeds", "0", "--figure", str(tmp_path / "f.png")],
        cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    pids: list[int] = []
    try:
        deadline_s = time.monotonic() + 90.0
        while not all(any(node in command_line(pid) for pid in pids) for node in ROS_NODES):
            assert bench.poll() is None and time.monotonic() < deadline_s, bench.communicate(timeout=10)[0][-2000:]
            time.sleep(0.2)
            pids = process_tree(bench.pid)[1:]  # roscore, rosmaster, rosout; the synthetic hand, a run
        assert_gone_after(bench, sig, pids, 130 if sig is signal.SIGINT else -sig)
    finally:
        clean_up(bench, pids)
