"""A real ROS 1 master for the ROS tests: ``roscore -p PORT`` on a free port, started and stopped here.

Every test that needs ROS asks for ``ros_master`` (the session's master, ROS_MASTER_URI set for this
process and its children) and skips with the reason when rospy or roscore is not installed. Tests use
their own topic namespace (``namespace``), so nothing they publish meets another test's topics.

roscore, its rosmaster and rosout (and each ros-sim) never outlive pytest: ``RosCore``
(controller/ros/master_process.py, shared with tools/bench/ros_flight.py) stops them on every way out, the
fixture's teardown included, and each ros-sim dies with pytest. test_no_orphans.py proves it by
interrupting and killing a pytest that holds a master, and the ROS bench while it holds one.
"""

from __future__ import annotations

import itertools
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from children import signalled

from controller.ros.master_process import RosCore, die_with_parent, free_tcp_port

REPO_ROOT = Path(__file__).resolve().parents[2]
MASTER_START_S = 30.0
_names = itertools.count()


def ros_missing() -> str | None:
    try:
        import rospy  # noqa: F401
        from geometry_msgs.msg import Twist  # noqa: F401
        from nav_msgs.msg import Odometry  # noqa: F401
        from std_msgs.msg import String  # noqa: F401
    except ImportError as exc:
        return f"ROS 1 is not installed ({exc}): apt-get install ros-core python3-rospy python3-geometry-msgs python3-nav-msgs python3-std-msgs, then python3 tools/setup.py"
    if shutil.which("roscore") is None:
        return "roscore is not on PATH: apt-get install ros-core"
    return None


@pytest.fixture(scope="session")
def ros_core(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosCore]:
    """A roscore this session started on a free port (stopped at the end); ROS_MASTER_URI points at it."""
    missing = ros_missing()
    if missing:
        pytest.skip(missing)
    port = free_tcp_port()
    uri = f"http://127.0.0.1:{port}"
    ros_home = tmp_path_factory.mktemp("ros-home")
    saved = {name: os.environ.get(name) for name in ("ROS_MASTER_URI", "ROS_HOME", "ROS_IP", "ROS_HOSTNAME")}
    os.environ.update({"ROS_MASTER_URI": uri, "ROS_HOME": str(ros_home), "ROS_IP": "127.0.0.1"})
    os.environ.pop("ROS_HOSTNAME", None)
    core = RosCore(port)
    try:
        if not core.wait_online(MASTER_START_S):
            pytest.fail(f"roscore -p {port} did not come up (exit {core.process.poll()})")
        yield core
    finally:
        core.stop()
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@pytest.fixture(scope="session")
def ros_master(ros_core: RosCore) -> str:
    """The URI of the session's roscore (``ros_core``)."""
    return f"http://127.0.0.1:{ros_core.port}"


@pytest.fixture
def namespace() -> str:
    """A topic namespace of this test's own."""
    return f"t{os.getpid()}_{next(_names)}"


class RosSimProcess:
    """``handpilot ros-sim`` in a subprocess; ``stop()`` ends it with SIGINT and returns its JSON summary."""

    def __init__(self, namespace: str, seed: int | None = None, nohup: bool = False) -> None:
        """``nohup``: started ignoring SIGHUP, as ``nohup`` starts it."""
        command = [sys.executable, "-m", "controller", "ros-sim", "--namespace", namespace]
        if seed is not None:
            command += ["--seed", str(seed)]

        def before_exec() -> None:
            die_with_parent()
            if nohup:
                signal.signal(signal.SIGHUP, signal.SIG_IGN)

        self.process = subprocess.Popen(
            command,
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=before_exec,  # ends with pytest, however pytest ends
        )
        self.namespace = namespace

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Until the node's odom topic is on the master."""
        import rosgraph

        master = rosgraph.Master("/handpilot_tests")
        topic = f"/{self.namespace}/odom"
        deadline_s = time.monotonic() + timeout_s
        while time.monotonic() < deadline_s:
            if self.process.poll() is not None:
                pytest.fail(
                    f"ros-sim exited {self.process.returncode}: {self.process.stderr.read() if self.process.stderr else ''}"
                )
            if any(name == topic for name, _ in master.getPublishedTopics("/")):
                return
            time.sleep(0.1)
        pytest.fail(f"ros-sim did not publish {topic} within {timeout_s:g} s")

    def stop(self, signum: signal.Signals = signal.SIGINT) -> tuple[int, str, str]:
        out, err = signalled(self.process, signum, timeout_s=15)
        return self.process.returncode, out, err


@pytest.fixture
def ros_sim(ros_master: str) -> Iterator[Callable[..., RosSimProcess]]:
    """``ros_sim(namespace, seed=None, nohup=False)``: a running ros-sim (stopped after the test)."""
    started: list[RosSimProcess] = []

    def start(namespace: str, seed: int | None = None, nohup: bool = False) -> RosSimProcess:
        sim = RosSimProcess(namespace, seed, nohup)
        started.append(sim)
        sim.wait_ready()
        return sim

    yield start
    for sim in started:
        sim.stop()
