"""Reaching ROS 1 from handpilot: rospy found or a clear error, the master checked, one node per process.

rospy comes from the system (Debian's ``python3-rospy``), not from the project's locked environment:
``python3 tools/setup.py`` links the ROS packages into the virtual environment when they are installed
(tools/ros_link.py, docs/ros.md). Everything here imports rospy lazily, so handpilot without ROS runs
as before and only ``--backend ros`` and ``handpilot ros-sim`` ask for it.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from typing import Any
from urllib.parse import urlparse

from controller.errors import HandpilotError, UsageError

DEBIAN_PACKAGES = ("ros-core", "python3-rospy", "python3-geometry-msgs", "python3-nav-msgs", "python3-std-msgs")
INSTALL_HINT = (
    f"install ROS 1 with `apt-get install {' '.join(DEBIAN_PACKAGES)}`, then run `python3 tools/setup.py` "
    "again so the environment sees rospy (docs/ros.md)"
)
DEFAULT_MASTER_URI = "http://localhost:11311"
_init_lock = threading.Lock()


class RosUnavailable(UsageError):
    """rospy or a message package is not installed (exit 2: this machine cannot do what was asked)."""


class RosMasterUnreachable(HandpilotError):
    """No ROS master answers at ROS_MASTER_URI (exit 1: start one and retry)."""


def require_ros() -> Any:
    """rospy, with the message packages handpilot uses, or RosUnavailable naming what is missing."""
    missing = []
    for module in ("rospy", "std_msgs.msg", "geometry_msgs.msg", "nav_msgs.msg"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module.split(".")[0])
    if missing:
        raise RosUnavailable(f"ROS 1 is not available here: cannot import {', '.join(missing)}", INSTALL_HINT)
    import rospy

    return rospy


def master_uri() -> str:
    """The master this process talks to: $ROS_MASTER_URI, else ROS's default."""
    return os.environ.get("ROS_MASTER_URI") or DEFAULT_MASTER_URI


def check_master(timeout_s: float) -> str:
    """The master's URI once it answers; RosMasterUnreachable with the fix when nothing does in ``timeout_s``."""
    uri = master_uri()
    parsed = urlparse(uri)
    hint = (
        "start one with `roscore` (or `roscore -p PORT` with ROS_MASTER_URI=http://127.0.0.1:PORT), "
        "or set ROS_MASTER_URI to the running one"
    )
    if parsed.scheme != "http" or not parsed.hostname or parsed.port is None:
        raise UsageError(
            f"ROS_MASTER_URI={uri!r} is not http://HOST:PORT", "e.g. ROS_MASTER_URI=http://127.0.0.1:11311"
        )
    try:
        with socket.create_connection((parsed.hostname, parsed.port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RosMasterUnreachable(f"no ROS master at {uri}: {exc.strerror or exc}", hint) from None
    import rosgraph

    if not rosgraph.is_master_online(uri):
        raise RosMasterUnreachable(f"{uri} is listening but is not a ROS master", hint)
    return uri


class _MasterGoneFilter(logging.Filter):
    """Drops rospy's "unable to communicate with ROS Master, registrations are now out of sync", printed on the
    terminal once per topic as a node leaves a master that is gone: ros-sim says that once, in its own words, and a
    run needs no master once connected (its topics' connections are its own)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "registrations are now out of sync" not in record.getMessage()


def init_node(name: str, master_timeout_s: float, anonymous: bool = True) -> Any:
    """rospy after this process's one node is up (made on the first call; later calls reuse it).

    The node leaves signals to handpilot (Ctrl-C lands the drone first) and uses the wall clock.
    """
    rospy = require_ros()
    with _init_lock:
        if rospy.core.is_initialized():
            return rospy
        check_master(master_timeout_s)
        rospy.init_node(name, anonymous=anonymous, disable_signals=True)
        logging.getLogger("rosout").addFilter(_MasterGoneFilter())
    return rospy


def resolve(namespace: str, name: str) -> str:
    """The global name of topic ``name`` under ``namespace`` (``/`` or "" for the root); a global name stays."""
    if name.startswith("/"):
        return name
    prefix = "/" + namespace.strip("/")
    return (prefix.rstrip("/") + "/" + name.strip("/")) if prefix != "/" else "/" + name.strip("/")
