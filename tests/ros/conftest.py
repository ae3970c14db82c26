"""A real ROS 1 master for the ROS tests: ``roscore -p PORT`` on a free port, started and stopped here.

Every test that needs ROS asks for ``ros_master`` (the session's master, ROS_MASTER_URI set for this
process and its children) and skips with the reason when rospy or roscore is not installed. Tests use
their own topic namespace (``namespace``), so nothing they publish meets another test's topics.

roscore, its rosmaster and rosout (and each ros-sim) never outlive pytest. roscore runs in a session of
its own (a Ctrl-C at the terminal reaches pytest only, which then stops it in order) and is stopped on
every way out: the fixture's teardown, ``atexit``, SIGTERM or SIGHUP to pytest (then handled as before),
and, when pytest is killed outright, the kernel's parent-death signal (SIGTERM). roscore itself stops
rosmaster and rosout, which roslaunch starts in sessions of their own (so no process group holds them
all); whatever of its process tree is still there 15 s later is killed. test_no_orphans.py proves it by
killing a pytest that holds a master.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import itertools
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
MASTER_START_S = 30.0
PR_SET_PDEATHSIG = 1  # prctl(2)
# Looked up here, not in the forked child of a threaded pytest; Linux's (elsewhere the other exits still stop roscore).
_PRCTL = getattr(ctypes.CDLL(None, use_errno=True), "prctl", None)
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


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def die_with_parent() -> None:
    """In a child between fork and exec: the kernel sends it SIGTERM when pytest dies, even by SIGKILL."""
    if _PRCTL is not None and _PRCTL(PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
        os._exit(127)  # pragma: no cover - prctl is Linux's and never fails with these arguments


def live_parents() -> dict[int, int]:
    """The parent of every live process, by pid, from /proc (zombies, dead but not yet reaped, left out)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # it ended while we looked
        if fields[0] != "Z":
            parents[int(stat.parent.name)] = int(fields[1])
    return parents


def process_tree(root: int) -> list[int]:
    """``root`` and every live process descended from it, ``root`` first (empty when ``root`` is gone)."""
    parents = live_parents()
    if root not in parents:
        return []
    tree = [root]
    for pid in tree:  # grows while it is walked: breadth first
        tree.extend(child for child, parent in parents.items() if parent == pid)
    return tree


class RosCore:
    """``roscore -p PORT`` in a session of its own; ``stop()`` ends it and its process tree, once, from any exit path."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.process = subprocess.Popen(
            ["roscore", "-p", str(port)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
        self._stopped = False
        atexit.register(self.stop)
        self._previous = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)}

    def _on_signal(self, signum: int, frame: object) -> None:
        """SIGTERM or SIGHUP to pytest: stop roscore, then let the signal do what it did before."""
        self.stop()
        previous = self._previous.get(signal.Signals(signum))
        if callable(previous):
            previous(signum, frame)
        else:
            signal.signal(signum, signal.SIG_DFL if previous is None else previous)
            os.kill(os.getpid(), signum)

    def stop(self) -> None:
        """SIGINT to roscore (its clean shutdown of rosmaster and rosout); SIGKILL to any of its tree left 15 s on."""
        if self._stopped:
            return
        self._stopped = True
        for sig, handler in self._previous.items():
            if signal.getsignal(sig) == self._on_signal:
                signal.signal(sig, handler)
        atexit.unregister(self.stop)
        tree = process_tree(self.process.pid)
        with contextlib.suppress(ProcessLookupError):
            self.process.send_signal(signal.SIGINT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=15)
        left = set(tree) & set(live_parents())
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if left:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=5)


@pytest.fixture(scope="session")
def ros_core(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosCore]:
    """A roscore this session started on a free port (stopped at the end); ROS_MASTER_URI points at it."""
    missing = ros_missing()
    if missing:
        pytest.skip(missing)
    import rosgraph

    port = _free_tcp_port()
    uri = f"http://127.0.0.1:{port}"
    ros_home = tmp_path_factory.mktemp("ros-home")
    saved = {name: os.environ.get(name) for name in ("ROS_MASTER_URI", "ROS_HOME", "ROS_IP", "ROS_HOSTNAME")}
    os.environ.update({"ROS_MASTER_URI": uri, "ROS_HOME": str(ros_home), "ROS_IP": "127.0.0.1"})
    os.environ.pop("ROS_HOSTNAME", None)
    core = RosCore(port)
    try:
        deadline_s = time.monotonic() + MASTER_START_S
        while not rosgraph.is_master_online(uri):
            if core.process.poll() is not None or time.monotonic() > deadline_s:
                pytest.fail(f"roscore -p {port} did not come up (exit {core.process.poll()})")
            time.sleep(0.2)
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

    def __init__(self, namespace: str, seed: int | None = None) -> None:
        command = [sys.executable, "-m", "controller", "ros-sim", "--namespace", namespace]
        if seed is not None:
            command += ["--seed", str(seed)]
        self.process = subprocess.Popen(
            command,
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=die_with_parent,  # ends with pytest, however pytest ends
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

    def stop(self) -> tuple[int, str, str]:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            out, err = self.process.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, err = self.process.communicate(timeout=5)
        return self.process.returncode, out, err


@pytest.fixture
def ros_sim(ros_master: str) -> Iterator[Callable[..., RosSimProcess]]:
    """``ros_sim(namespace, seed=None)``: a running ros-sim (stopped after the test)."""
    started: list[RosSimProcess] = []

    def start(namespace: str, seed: int | None = None) -> RosSimProcess:
        sim = RosSimProcess(namespace, seed)
        started.append(sim)
        sim.wait_ready()
        return sim

    yield start
    for sim in started:
        sim.stop()
