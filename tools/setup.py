"""Set handpilot up on a fresh machine: uv, the locked environment, the hand landmarker model.

Needs only Python >= 3.11 and the package index. Idempotent: a second run takes seconds. Where ROS 1
is installed (apt-get, docs/ros.md) it also links rospy into the environment (tools/ros_link.py).
Usage: python3 tools/setup.py        (the README's Quick start runs it, then the demo)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run(command: list[str]) -> None:
    """Run one step; a failed one ends setup with what failed (its own message is printed above it)."""
    print("+", " ".join(command), flush=True)
    try:
        code = subprocess.run(command, cwd=ROOT, check=False).returncode
    except OSError as exc:
        sys.exit(f"setup: cannot run {command[0]}: {exc.strerror or exc}")
    if code != 0:
        sys.exit(f"setup: `{' '.join(command)}` failed (exit {code}): fix what it says above, then run this again")


def _uv() -> list[str]:
    """A command that runs uv: `python -m uv` (installed with pip if missing), else a uv on PATH."""
    probe = subprocess.run([sys.executable, "-m", "uv", "--version"], capture_output=True, check=False)
    if probe.returncode == 0:
        return [sys.executable, "-m", "uv"]
    print("uv is missing: installing it with pip", flush=True)
    for extra in ([], ["--user"], ["--user", "--break-system-packages"]):
        attempt = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", *extra, "uv"], check=False)
        if attempt.returncode == 0:
            return [sys.executable, "-m", "uv"]
    on_path = shutil.which("uv")
    if on_path:
        return [on_path]
    sys.exit("could not install uv: install it (https://docs.astral.sh/uv/) and run this again")


def main() -> None:
    if sys.version_info < (3, 11):  # noqa: UP036 - runs under any python3 before the environment exists
        sys.exit(f"handpilot needs Python >= 3.11 (this is {sys.version.split()[0]})")
    uv = _uv()
    # Bytecode compiled now, once: where PYTHONDONTWRITEBYTECODE is set (containers, CI images) every process
    # would otherwise compile numpy, scipy and matplotlib from source again (2-2.5 s of CPU per `handpilot run`
    # start measured on a 2-core machine: 3.0-4.2 s -> 1.6-1.8 s to import the daemon).
    _run([*uv, "sync", "--frozen", "--compile-bytecode"])
    if Path("/usr/lib/python3/dist-packages/rospy").is_dir():  # ROS 1 from apt-get: let the environment see it
        _run([sys.executable, str(ROOT / "tools" / "ros_link.py")])
    _run([*uv, "run", "handpilot", "setup"])
    print("handpilot is set up. Try: python3 -m uv run handpilot demo", flush=True)


if __name__ == "__main__":
    main()
