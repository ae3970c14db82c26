"""The signal suite: every stop signal at every stage of ``handpilot run``, on the simulator and on the mock Tello.

Each case runs the real daemon in a subprocess on the real clock and sends real signals: SIGINT, SIGTERM,
SIGHUP and SIGQUIT during startup, while connecting to a Tello that never answers, on the ground and in
the air. Every one must end landed with a JSON summary (the mock Tello counts our land and no auto-land);
repeats of SIGTERM/SIGHUP/SIGINT sent by a program never escalate; only a Ctrl-C typed twice at a real
terminal (a pty) stops the motors, and the summary then says ``emergency_stop`` with the height. A loop
stalled for 3 s in the air (the HANDPILOT_TEST_STALL_TICK hook) is landed by the watchdog.

Every run flies on the real clock, so the suite's time is mostly waiting: the simulator's runs share nothing
and fly several at once; the mock Tello's hold djitellopy's ports and fly one at a time. Runs pass
``--no-report`` (the picture and report.html cost 3-5 s of CPU each) except where the report is part of
what is checked: after the terminal closed and after an emergency stop.
"""

from __future__ import annotations

import functools
import json
import os
import pty
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from children import end
from ports import free_udp_port

from controller.messages import FlightPhase
from controller.profile import load_profile
from controller.sim.faults import parse_fault_spec
from controller.sim.mock_tello import MockTello

from .conftest import REPO_ROOT

pytestmark = [pytest.mark.hil]

STOP = {"INT": signal.SIGINT, "TERM": signal.SIGTERM, "HUP": signal.SIGHUP, "QUIT": signal.SIGQUIT}
TYPED = {"INT": b"\x03", "TSTP": b"\x1a"}  # what a terminal sends its foreground job for Ctrl-C and Ctrl-Z
RUN_TIMEOUT_S = 90.0
AIRBORNE_M = 0.5
# The double Ctrl-C cases: typed at the top of the climb (takeoff 0.8 m), so that the second one, 0.5 s into
# the descent at 0.32 m/s (and later when the machine is busy), still finds the drone well above the floor.
HIGH_M = 0.7
# Simulator runs in the air mostly wait on the real clock: four at once. Runs that end on the ground or during
# startup are mostly the libraries loading (CPU): more of them at once than cores only slows each one's start
# (measured: 18.7 s to exit, four at once at load 10).
SIM_RUNS_AT_ONCE = 4
CPU_BOUND_RUNS_AT_ONCE = 2
CONNECT_TIMEOUT_S = load_profile(None).backend.connect_timeout_s  # one try at the drone's first reply
CUT_IN_THE_AIR_M = 0.2  # the first Ctrl-C starts the descent: the second one cuts the motors lower down
# Run a command as the foreground job of the terminal on its stdin (after setsid: that pty becomes ours).
IN_TERMINAL = [
    sys.executable, "-c",
    "import fcntl, os, sys, termios; fcntl.ioctl(0, termios.TIOCSCTTY, 0); os.execv(sys.argv[1], sys.argv[1:])",
]  # fmt: skip


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short scripted hand: appear, draw a 1 s line, OK, pause, OK, lower (airborne 7.9 s into the loop)."""
    out = tmp_path_factory.mktemp("signal-rec")
    rec = out / "rec.jsonl"
    from controller.cli import main

    argv = ["synth", "--shape", "line", "--script", "full", "--duration-s", "1", "--size-m", "0.2", "--seed", "1"]
    assert main([*argv, "--out", str(rec), "--truth", str(out / "truth.csv")]) == 0
    return rec


@pytest.fixture
def mock_tello() -> Iterator[MockTello]:
    mock = MockTello(load_profile(None).backend.sim, parse_fault_spec(""), port=free_udp_port(), seed=3)
    mock.start()
    yield mock
    mock.stop()


@dataclass
class Outcome:
    code: int
    summary: dict[str, Any]
    stderr: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    signalled_after_s: float | None = None  # since the launch
    exited_after_signal_s: float | None = None


def _rows(log: Path) -> list[dict[str, Any]]:
    try:
        text = (log / "flight.jsonl").read_text()
    except OSError:
        return []
    rows = []
    for line in text.splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # the line being written
    return rows


def airborne(rows: list[dict[str, Any]], above_m: float = AIRBORNE_M) -> bool:
    last = rows[-1] if rows else {}
    return bool(last.get("telemetry")) and last["telemetry"]["height_m"] > above_m


def high(rows: list[dict[str, Any]], *_: object) -> bool:
    return airborne(rows, HIGH_M)


def starting(rows: list[dict[str, Any]], _elapsed_s: float, pid: int) -> bool:
    """The run hears stop signals (its handlers are in: /proc's caught-signal mask) but has no loop yet.

    Signalled at that moment, not after a fixed delay: on an idle machine a fixed 1 s could find the loop
    already started, on a busy one the handlers not yet installed (the signal would kill the process).
    """
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    ours = all(caught >> (signum - 1) & 1 for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT))
    return ours and not rows


def on_ground_in_loop(rows: list[dict[str, Any]]) -> bool:
    return len(rows) > 5 and rows[-1]["state"] == "idle"


def run_and_signal(
    recording: Path,
    backend: str,
    log: Path,
    when: Callable[[list[dict[str, Any]], float, int], bool],
    signals: list[str],
    *,
    gap_s: float = 0.5,
    env: dict[str, str] | None = None,
    terminal: bool = False,
    report: bool = False,
) -> Outcome:
    """Launch ``handpilot run``, send ``signals`` (``gap_s`` apart) once ``when(rows, elapsed_s, pid)`` holds.

    ``terminal``: run as the foreground job of a pty and send SIGINT and SIGTSTP by typing Ctrl-C and Ctrl-Z into it.
    ``report``: draw the picture and the report after the run, as a user's run does.
    """
    argv = [
        sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}", "--backend", backend,
        "--clock", "real", "--log", str(log), "--json-summary", "--status", "off", *([] if report else ["--no-report"]),
    ]  # fmt: skip
    master = slave = -1
    if terminal:
        master, slave = pty.openpty()
        argv = IN_TERMINAL + argv
    start_s = time.monotonic()
    process = subprocess.Popen(
        argv,
        cwd=REPO_ROOT,
        stdin=slave if terminal else subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **(env or {})},
        start_new_session=True,
    )
    if terminal:
        os.close(slave)
    outcome = Outcome(code=-999, summary={}, stderr="")
    try:
        while process.poll() is None and time.monotonic() - start_s < RUN_TIMEOUT_S:
            if when(_rows(log), time.monotonic() - start_s, process.pid):
                outcome.signalled_after_s = time.monotonic() - start_s
                for i, name in enumerate(signals):
                    if i:
                        time.sleep(gap_s)
                    if terminal and name in TYPED:
                        os.write(master, TYPED[name])  # typed: the tty signals its foreground job
                    else:
                        process.send_signal(STOP[name])
                break
            time.sleep(0.05)
        sent_s = time.monotonic()
        stdout, stderr = process.communicate(timeout=RUN_TIMEOUT_S)
        if outcome.signalled_after_s is not None:
            outcome.exited_after_signal_s = time.monotonic() - sent_s
    finally:
        end(process)
        if terminal:
            os.close(master)
    lines = [line for line in stdout.splitlines() if line.strip()]
    outcome.code = process.returncode
    outcome.summary = json.loads(lines[-1]) if lines else {}
    outcome.stderr = stderr
    outcome.rows = _rows(log)
    return outcome


def assert_landed_on_interrupt(outcome: Outcome, signals: list[str]) -> None:
    assert outcome.signalled_after_s is not None, "the run never reached the state to signal in"
    assert outcome.code == 0, outcome.stderr[-2000:]
    s = outcome.summary
    assert s["landed"] is True and s["emergency_stop"] is False, s
    assert s["exit_reason"] == "interrupted", s
    assert s["signals"] == [f"SIG{n}" for n in signals]
    last = outcome.rows[-1]
    assert last["state"] == "idle" and last["telemetry"]["phase"] == "landed"


def parallel(cases: Sequence[Callable[[], Outcome]], at_once: int = SIM_RUNS_AT_ONCE) -> list[Outcome]:
    """Simulator runs share nothing: fly a few at once."""
    with ThreadPoolExecutor(max_workers=at_once) as pool:
        return list(pool.map(lambda case: case(), cases))


# --- the simulator -------------------------------------------------------------------------------


def test_that_every_signal_in_the_air_lands_the_simulator(recording: Path, tmp_path: Path) -> None:
    cases = [[n] for n in STOP] + [["TERM", "TERM"], ["HUP", "HUP"], ["INT", "INT"], ["QUIT", "TERM", "HUP"]]
    outcomes = parallel(
        [
            functools.partial(
                run_and_signal, recording, "sim", tmp_path / f"air{i}", lambda rows, *_: airborne(rows), sigs
            )
            for i, sigs in enumerate(cases)
        ]
    )
    for sigs, outcome in zip(cases, outcomes, strict=True):
        assert_landed_on_interrupt(outcome, sigs)
        actions = [r["action"] for r in outcome.rows]
        assert "land" in actions and "emergency" not in actions, sigs  # never escalated


def test_that_every_signal_on_the_ground_and_during_startup_just_exits(recording: Path, tmp_path: Path) -> None:
    ground = [
        functools.partial(
            run_and_signal, recording, "sim", tmp_path / f"ground{i}", lambda rows, *_: on_ground_in_loop(rows), [n])
        for i, n in enumerate(STOP)
    ]  # fmt: skip
    startup = [
        functools.partial(run_and_signal, recording, "sim", tmp_path / f"start{i}", starting, [n])
        for i, n in enumerate(STOP)
    ]  # fmt: skip
    outcomes = parallel(ground + startup, CPU_BOUND_RUNS_AT_ONCE)
    for name, outcome in zip(list(STOP) * 2, outcomes, strict=True):
        assert outcome.code == 0, outcome.stderr[-2000:]
        assert outcome.summary["landed"] is True and outcome.summary["signals"] == [f"SIG{name}"]
        assert "takeoff" not in [r["action"] for r in outcome.rows]
        assert outcome.exited_after_signal_s is not None
    for outcome in outcomes[: len(ground)]:
        # The loop ends at the tick that hears the signal: that tick is the log's last, and none before it
        # heard one (the order of events, not a wall-clock bound: a busy machine makes every tick late).
        heard = [i for i, row in enumerate(outcome.rows) if "interrupt: exiting" in row["safety"]["reasons"]]
        assert heard == [len(outcome.rows) - 1], heard
        assert outcome.summary["exit_reason"] == "interrupted"
        assert outcome.rows[-1]["tick"] == outcome.summary["ticks"] - 1  # no tick ran after it
    for outcome in outcomes[len(ground) :]:
        # A signal while the libraries load (2-3 s, more on a busy machine) ends the run once they are in,
        # before any tick (run_and_signal waits RUN_TIMEOUT_S at most for the exit).
        assert outcome.rows == [], "the signal was meant to come during startup"
        assert (
            outcome.summary["exit_reason"].startswith("interrupted by SIG")
            and "while" in outcome.summary["exit_reason"]
        )


def test_that_a_double_ctrl_c_typed_at_the_terminal_stops_the_motors_and_says_so(
    recording: Path, tmp_path: Path
) -> None:
    outcome = run_and_signal(recording, "sim", tmp_path / "tty", high, ["INT", "INT"], terminal=True, report=True)
    assert outcome.code == 1, outcome.stderr[-2000:]
    s = outcome.summary
    assert s["emergency_stop"] is True and s["landed"] is False and s["landing_confirmed"] is False, s
    assert s["exit_reason"] == "emergency" and s["emergency_height_m"] > CUT_IN_THE_AIR_M
    assert [r["action"] for r in outcome.rows].count("emergency") == 1
    assert "EMERGENCY STOP at" in outcome.stderr
    assert s["report"] == str(tmp_path / "tty" / "report.html") and Path(s["report"]).stat().st_size > 0


def test_that_the_watchdog_lands_the_simulator_when_the_loop_stalls_for_3_s(recording: Path, tmp_path: Path) -> None:
    outcome = run_and_signal(
        recording,
        "sim",
        tmp_path / "stall",
        lambda rows, *_: False,
        [],
        env={"HANDPILOT_TEST_STALL_TICK": "executing:3"},
    )
    assert_watchdog_landed(outcome)


def assert_watchdog_landed(outcome: Outcome) -> None:
    s = outcome.summary
    assert s["watchdog_landings"] == 1, (s, outcome.stderr[-2000:])
    assert s["landed"] is True and "watchdog" in s["failsafe_reason"]
    times = [r["t_s"] for r in outcome.rows]
    gap = max(range(1, len(times)), key=lambda i: times[i] - times[i - 1])
    assert times[gap] - times[gap - 1] >= 3.0  # the stall is in the log
    after = outcome.rows[gap]
    assert after["telemetry"]["phase"] in ("landing", "landed")  # the land went out during the stall
    assert "watchdog" in outcome.stderr


# --- the mock Tello over UDP (djitellopy's ports: one at a time) ----------------------------------


@pytest.mark.usefixtures("udp_8889_lock")
@pytest.mark.parametrize("signals", [["INT"], ["TERM"], ["HUP"], ["QUIT"], ["TERM", "TERM"], ["INT", "INT"]])
def test_that_every_signal_in_the_air_lands_the_mock_tello(
    recording: Path, tmp_path: Path, mock_tello: MockTello, signals: list[str]
) -> None:
    host, port = mock_tello.address
    outcome = run_and_signal(recording, f"tello:{host}:{port}", tmp_path, lambda rows, *_: airborne(rows), signals)
    assert_landed_on_interrupt(outcome, signals)
    report = mock_tello.summary()
    assert report["landings"] == 1 and report["auto_landings"] == 0 and report["emergencies"] == 0, report
    assert mock_tello.phase is FlightPhase.LANDED


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_a_double_ctrl_c_at_the_terminal_is_the_one_emergency_stop_of_the_mock_tello(
    recording: Path, tmp_path: Path, mock_tello: MockTello
) -> None:
    host, port = mock_tello.address
    outcome = run_and_signal(recording, f"tello:{host}:{port}", tmp_path, high, ["INT", "INT"], terminal=True)
    s = outcome.summary
    assert s["emergency_stop"] is True and s["landed"] is False and s["emergency_height_m"] > CUT_IN_THE_AIR_M, s
    assert mock_tello.summary()["emergencies"] >= 1


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_a_ctrl_z_typed_in_flight_lands_the_mock_tello_instead_of_leaving_it_on_its_last_rc(
    recording: Path, tmp_path: Path, mock_tello: MockTello
) -> None:
    """A stopped process stops the loop and the watchdog: the drone flew on at its last rc (4.3 m up, 2.1 m out of
    the volume) until its own auto-land. Ctrl-Z lands and exits, as Ctrl-C does."""
    host, port = mock_tello.address
    outcome = run_and_signal(
        recording, f"tello:{host}:{port}", tmp_path, lambda rows, *_: airborne(rows), ["TSTP"], terminal=True
    )
    assert_landed_on_interrupt(outcome, ["TSTP"])
    report = mock_tello.summary()
    assert report["landings"] == 1 and report["auto_landings"] == 0 and report["emergencies"] == 0, report


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_closing_the_terminal_in_flight_lands_the_mock_tello(
    recording: Path, tmp_path: Path, mock_tello: MockTello
) -> None:
    """The reported case: the terminal closes (SIGHUP, then every write to it fails) while flying."""
    host, port = mock_tello.address
    argv = [
        *IN_TERMINAL, sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}", "--backend",
        f"tello:{host}:{port}", "--clock", "real", "--log", str(tmp_path), "--status", "on",
    ]  # fmt: skip
    master, slave = pty.openpty()
    process = subprocess.Popen(argv, cwd=REPO_ROOT, stdin=slave, stdout=slave, stderr=slave, start_new_session=True)
    os.close(slave)
    try:
        deadline_s = time.monotonic() + RUN_TIMEOUT_S
        while not airborne(_rows(tmp_path)) and time.monotonic() < deadline_s:
            try:
                os.read(master, 65536)  # keep the terminal drained, as a terminal window does
            except OSError:
                break
            time.sleep(0.02)
        assert airborne(_rows(tmp_path)), "never took off"
        os.close(master)  # the window closes: hangup
        process.wait(timeout=RUN_TIMEOUT_S)
    finally:
        end(process)
    rows = _rows(tmp_path)
    assert rows[-1]["state"] == "idle" and rows[-1]["telemetry"]["phase"] == "landed"
    assert process.returncode == 0
    assert (tmp_path / "report.html").stat().st_size > 0  # drawn after landing, with no terminal left to talk to
    report = mock_tello.summary()
    assert report["landings"] == 1 and report["auto_landings"] == 0, report


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_every_signal_on_the_ground_exits_from_the_mock_tello(
    recording: Path, tmp_path: Path, mock_tello: MockTello
) -> None:
    host, port = mock_tello.address
    for name in STOP:
        outcome = run_and_signal(
            recording, f"tello:{host}:{port}", tmp_path / name, lambda rows, *_: on_ground_in_loop(rows), [name]
        )
        assert outcome.code == 0 and outcome.summary["landed"] is True, outcome.stderr[-2000:]
        assert outcome.summary["exit_reason"] == "interrupted" and outcome.summary["signals"] == [f"SIG{name}"]
    assert mock_tello.summary()["takeoffs"] == 0


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_every_signal_while_connecting_ends_before_the_connect_times_out_with_a_summary(
    recording: Path, tmp_path: Path
) -> None:
    for name in STOP:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:  # a drone that never answers
            silent.bind(("127.0.0.1", 0))
            silent.setblocking(False)
            dead = f"tello:127.0.0.1:{silent.getsockname()[1]}"
            outcome = run_and_signal(recording, dead, tmp_path / name, lambda *_, s=silent: _asked(s), [name])
        # Not a wall-clock race with a busy machine: ended before the connect would have given up on the silence
        # (it waits backend.connect_timeout_s for the reply), and by the signal, while connecting.
        assert outcome.exited_after_signal_s is not None and outcome.exited_after_signal_s < CONNECT_TIMEOUT_S, outcome
        assert outcome.code == 0, outcome.stderr[-2000:]
        assert outcome.summary["exit_reason"] == f"interrupted by SIG{name} while connecting to {dead}"


def _asked(silent: socket.socket) -> bool:
    """The daemon has sent its first 'command' (it is connecting now)."""
    try:
        return silent.recv(64) == b"command"
    except BlockingIOError:
        return False


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_a_failed_connect_still_prints_the_summary(recording: Path, tmp_path: Path) -> None:
    # 1 s per try instead of the default 5 s: the same four tries and pauses, 16 s sooner.
    outcome = run_and_signal(
        recording, f"tello:127.0.0.1:{free_udp_port()}", tmp_path, lambda rows, *_: False, [],
        env={"HANDPILOT_BACKEND__CONNECT_TIMEOUT_S": "1"},
    )  # fmt: skip
    assert outcome.code == 1
    s = outcome.summary
    assert s["exit_reason"] == "connect failed" and "no 'ok' to 'command'" in s["error"] and s["landed"] is True
    assert s["connected"] is False and s["took_off"] is False and s["landed_by"] is None  # what happened: nothing


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_a_state_port_another_program_holds_is_named_with_no_traceback(recording: Path, tmp_path: Path) -> None:
    """djitellopy binds 8890 in a thread of its own: its failure was three tracebacks, then "no state packet"."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other_program:
        other_program.bind(("", 8890))
        outcome = run_and_signal(recording, f"tello:127.0.0.1:{free_udp_port()}", tmp_path, lambda *_: False, [])
    assert outcome.code == 1 and outcome.summary["exit_reason"] == "connect failed", outcome.stderr[-2000:]
    assert (
        "cannot bind UDP port 8890, where the Tello's state comes: Address already in use" in outcome.summary["error"]
    )
    assert "ss -ulpn | grep 8890" in outcome.summary["error"]
    assert "Traceback" not in outcome.stderr, outcome.stderr[-2000:]


@pytest.mark.usefixtures("udp_8889_lock")
def test_that_the_watchdog_lands_the_mock_tello_when_the_loop_stalls_for_3_s(
    recording: Path, tmp_path: Path, mock_tello: MockTello
) -> None:
    host, port = mock_tello.address
    outcome = run_and_signal(
        recording, f"tello:{host}:{port}", tmp_path, lambda rows, *_: False, [],
        env={"HANDPILOT_TEST_STALL_TICK": "executing:3"},
    )  # fmt: skip
    assert_watchdog_landed(outcome)
    report = mock_tello.summary()
    assert report["landings"] >= 1 and report["auto_landings"] == 0, report
