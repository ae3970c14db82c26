"""Not part of the suite (the name is no test file's): test_no_orphans.py runs it in a pytest of its own,
which holds the session's roscore and a ros-sim until that test kills it."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controller.ros.master_process import process_tree


def test_hold_a_master_and_a_ros_sim_until_killed(ros_core: Any, ros_sim: Callable[..., Any], namespace: str) -> None:
    sim = ros_sim(namespace)
    pids = [*process_tree(ros_core.process.pid), sim.process.pid]  # roscore, rosmaster, rosout; ros-sim
    Path(os.environ["HANDPILOT_ORPHAN_PROBE"]).write_text(" ".join(map(str, pids)) + "\n")
    time.sleep(300)
