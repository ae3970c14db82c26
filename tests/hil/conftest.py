"""Shared by the hardware-in-the-loop tests: one djitellopy client per machine at a time; the namespace link.

djitellopy binds UDP 8889 and 8890 on every address, so two HIL flights on one machine collide.
Every test that starts a djitellopy process holds the machine's Tello ports (``controller.port_lock``, a
file lock) for its whole duration, which serialises them across separate pytest runs (the lead's suite and
an engineer's) and with anything else that binds them (``handpilot run --backend tello``, the fault suite,
the timing bench); the flights the test starts run under its lock.

As root, ``link`` makes a laptop and a drone network namespace (controller/sim/netns.py) and
``drone_mock`` runs ``handpilot mock-tello`` in the drone's at 192.168.10.1:8889, as a real Tello sits.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from children import end, signalled
from ports import free_udp_port

from controller.port_lock import PortsBusy, tello_ports
from controller.profile import load_profile
from controller.sim.faults import parse_fault_spec
from controller.sim.mock_tello import CLIENT_VIDEO_PORT, MockTello
from controller.sim.netns import DroneLink, netns_unavailable

LOCK_WAIT_S = 240.0
REPO_ROOT = Path(__file__).resolve().parents[2]


def run_json(
    command: list[str], timeout_s: float, env: dict[str, str] | None = None
) -> tuple[int, dict[str, Any], str]:
    """Run a subprocess from the repo root; return its exit code, its last stdout line as JSON, and stderr."""
    completed = subprocess.run(
        command,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={**os.environ, **(env or {})},
        check=False,
    )
    lines = [line for line in completed.stdout.splitlines() if line.strip()]
    try:
        data = json.loads(lines[-1]) if lines else {}
    except json.JSONDecodeError:
        data = {}
    return completed.returncode, data, completed.stderr


RunJson = Callable[..., tuple[int, dict[str, Any], str]]


@pytest.fixture
def hil_run() -> RunJson:
    """``hil_run(argv, timeout_s, env=None)``: run from the repo root, return (exit code, last line as JSON, stderr)."""
    return run_json


@pytest.fixture
def free_port() -> Callable[[], int]:
    """``free_port()``: a free UDP port on 127.0.0.1 (never 8889/8890)."""
    return free_udp_port


@pytest.fixture
def mock_factory(free_port: Callable[[], int]) -> Iterator[Callable[..., MockTello]]:
    """``mock_factory(faults, seed, video_port=11111)``: a started mock Tello on loopback, stopped after the test."""
    started: list[MockTello] = []

    def make(spec: str, seed: int, video_port: int = CLIENT_VIDEO_PORT) -> MockTello:
        mock = MockTello(
            load_profile(None).backend.sim, parse_fault_spec(spec), port=free_port(), seed=seed, video_port=video_port
        )
        mock.start()
        started.append(mock)
        return mock

    yield make
    for mock in started:
        mock.stop()


def _say_live(message: str) -> None:
    """Past pytest's capture: a test that waits for another run's flight says so while it waits."""
    stream = sys.__stderr__
    if stream is not None:
        stream.write(f"\n{message}\n")
        stream.flush()


@pytest.fixture
def udp_8889_lock(request: pytest.FixtureRequest) -> Iterator[None]:
    """Hold the machine's Tello ports while the test runs (its flights in subprocesses run under it)."""
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(tello_ports(LOCK_WAIT_S, f"HIL test {request.node.nodeid}", say=_say_live))
        except PortsBusy as exc:
            pytest.fail(str(exc))
        yield


@pytest.fixture(scope="session")
def hil_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scripted synthetic recording: appear, draw a circle, OK, pause, OK, lower the hand."""
    from controller.cli import main

    out = tmp_path_factory.mktemp("hil-rec")
    rec = out / "rec.jsonl"
    argv = ["synth", "--shape", "circle", "--script", "full", "--seed", "1", "--out", str(rec),
            "--truth", str(out / "truth.csv")]  # fmt: skip
    assert main(argv) == 0
    return rec


@pytest.fixture
def link() -> Iterator[DroneLink]:
    """A laptop and a drone namespace joined by a veth pair (skipped where they cannot be made)."""
    why = netns_unavailable()
    if why:
        pytest.skip(f"no network namespaces here: {why}")
    with DroneLink() as made:
        yield made


class DroneMock:
    """``handpilot mock-tello --host 0.0.0.0 --port 8889`` in the drone's namespace; ``report()`` stops it."""

    def __init__(self, link: DroneLink, faults: str, seed: int, extra: tuple[str, ...], drone: int = 0) -> None:
        argv = [sys.executable, "-m", "controller", "mock-tello", "--host", "0.0.0.0", "--port", "8889",
                "--seed", str(seed), "--duration-s", "300", *(["--faults", faults] if faults else []), *extra]  # fmt: skip
        self.process = subprocess.Popen(
            link.in_drone(argv, drone), cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        assert self.process.stdout is not None
        assert "listening" in self.process.stdout.readline()  # bound and serving
        self._report: dict[str, Any] | None = None

    def report(self) -> dict[str, Any]:
        """Switch the mock off (SIGTERM) and return the JSON summary it prints."""
        if self._report is None:
            out, _ = signalled(self.process, signal.SIGTERM, timeout_s=15)
            lines = [line for line in out.splitlines() if line.startswith("{")]
            self._report = json.loads(lines[-1]) if lines else {}
        return self._report


@pytest.fixture
def swarm_link() -> Iterator[DroneLink]:
    """Two drones (192.168.10.1 and .11), each in its own namespace, on one bridge with the laptop's."""
    why = netns_unavailable()
    if why:
        pytest.skip(f"no network namespaces here: {why}")
    with DroneLink(drones=2) as made:
        yield made


@pytest.fixture
def drone_mock(request: pytest.FixtureRequest) -> Iterator[Callable[..., DroneMock]]:
    """``drone_mock(faults="", seed=1, *extra_args, drone=0)``: a started mock Tello at a drone's address, port 8889
    (192.168.10.1 on the test's ``link``; on its ``swarm_link`` drone 1 is 192.168.10.11)."""
    link: DroneLink = request.getfixturevalue("swarm_link" if "swarm_link" in request.fixturenames else "link")
    started: list[DroneMock] = []

    def start(faults: str = "", seed: int = 1, *extra: str, drone: int = 0) -> DroneMock:
        mock = DroneMock(link, faults, seed, extra, drone)
        started.append(mock)
        return mock

    yield start
    for mock in started:
        end(mock.process)
