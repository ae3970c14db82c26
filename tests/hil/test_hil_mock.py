"""The mock Tello on the wire, seen from a plain UDP socket: replies, silence, state rate and format, faults.

These tests do not use djitellopy (the state goes to a free port instead of 8890), so they hold no
shared port and run anywhere.
"""

from __future__ import annotations

import contextlib
import itertools
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from children import reaped, signalled
from command_json import last_json
from djitellopy import Tello
from ports import free_udp_port

from controller.profile import SimProfile, load_profile
from controller.sim.faults import parse_fault_spec
from controller.sim.mock_tello import MockTello

from .conftest import REPO_ROOT


class Client:
    """A laptop on the Tello's Wi-Fi: a command socket and a state socket."""

    def __init__(self, mock: MockTello, state_sock: socket.socket) -> None:
        self.mock = mock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.state = state_sock

    def send(self, text: str) -> None:
        self.sock.sendto(text.encode(), self.mock.address)

    def replies(self, wait_s: float, first_only: bool = False) -> list[tuple[bytes, str]]:
        got: list[tuple[bytes, str]] = []
        end_s = time.monotonic() + wait_s
        while (remaining_s := end_s - time.monotonic()) > 0 and not (first_only and got):
            self.sock.settimeout(remaining_s)
            try:
                data, sender = self.sock.recvfrom(1024)
            except TimeoutError:
                break
            got.append((data, sender[0]))
        return got

    def ask(self, text: str, wait_s: float = 1.0) -> str | None:
        self.send(text)
        got = self.replies(wait_s, first_only=True)
        return got[0][0].decode() if got else None

    def state_packets(self, wait_s: float) -> list[tuple[bytes, str]]:
        got: list[tuple[bytes, str]] = []
        end_s = time.monotonic() + wait_s
        while (remaining_s := end_s - time.monotonic()) > 0:
            self.state.settimeout(remaining_s)
            try:
                data, sender = self.state.recvfrom(1024)
            except TimeoutError:
                break
            got.append((data, sender[0]))
        return got

    def close(self) -> None:
        self.sock.close()


Connect = Callable[..., Client]


@pytest.fixture
def connect() -> Iterator[Connect]:
    made: list[tuple[MockTello, Client]] = []

    def make(spec: str = "", sim: SimProfile | None = None, host: str = "127.0.0.2") -> Client:
        state_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        state_sock.bind(("127.0.0.1", 0))
        sim = sim or load_profile(None).backend.sim.model_copy(
            update={"takeoff_duration_s": 0.5, "land_duration_s": 0.5}
        )
        mock = MockTello(sim, parse_fault_spec(spec), host=host, port=0, seed=4, state_port=state_sock.getsockname()[1])
        mock.start()
        client = Client(mock, state_sock)
        made.append((mock, client))
        return client

    yield make
    for mock, client in made:
        mock.stop()
        client.close()
        client.state.close()


def test_that_only_command_is_answered_before_sdk_mode_and_no_state_flows(connect: Connect) -> None:
    client = connect()
    assert client.ask("battery?", 0.3) is None
    assert client.state_packets(0.3) == []
    assert client.ask("command") == "ok"


def test_that_replies_come_from_the_drones_address_and_read_commands_answer_as_real_drones_do(
    connect: Connect,
) -> None:
    client = connect()
    client.send("command")
    assert client.replies(1.0) == [(b"ok", "127.0.0.2")]
    # Raw replies published from real drones (docs/tello.md): 'speed?' 100.0, 'time?' 11s, 'height?' 15dm,
    # 'temp?' 85~88C, 'baro?' an absolute altitude, 'tof?' 100mm; 'battery?' a bare integer.
    patterns = {"battery?": r"\d{1,3}", "speed?": r"\d+\.\d", "time?": r"\d+s", "height?": r"\d+dm",
                "temp?": r"\d+~\d+C", "baro?": r"-?\d+\.\d+", "tof?": r"\d+mm", "sdk?": r"20",
                "attitude?": r"pitch:-?\d+;roll:-?\d+;yaw:-?\d+;"}  # fmt: skip
    for query, pattern in patterns.items():
        answer = client.ask(query)
        assert answer is not None and re.fullmatch(pattern, answer), (query, answer)
    assert float(client.ask("baro?") or 0) > 50.0  # absolute, not the height above the floor
    assert client.ask("flyaway") == "unknown command: flyaway"


def test_that_a_move_relative_to_a_mission_pad_finds_none_and_hovers_as_a_real_drone_answers(
    connect: Connect,
) -> None:
    """'go ... m1' was refused as 'error' (its pad id read as a bad integer) and 'jump' was an unknown command; a
    real drone whose pad is out of sight answers "error No valid marker" (robagar/tello-asyncio #4)."""
    client = connect()
    client.ask("command")
    assert client.ask("go 0 0 100 25 m1") == "error"  # on the ground
    assert client.ask("takeoff", 3.0) == "ok"
    for command in ("go 0 0 100 25 m1", "curve 50 0 50 100 0 0 30 m-2", "jump 100 100 100 40 90 m1 m2"):
        assert client.ask(command, 2.0) == "error No valid marker", command
    assert client.ask("go 0 0 100 25 m9") == "error"  # no such pad
    assert client.ask("go 0 0 100 200 m1") == "out of range"
    assert client.ask("land", 3.0) == "ok"


def test_that_sdk_3_firmware_reports_pad_detection_off_and_on_in_its_state(connect: Connect) -> None:
    """The SDK 3.0 guide: mid -2 and x/y/z -200 with detection off, -1 and -100 on with no pad detected; 'mon' and
    'moff' changed nothing before."""
    client = connect("state-sdk=3.0")
    client.ask("command")

    def prefix() -> str:
        client.state_packets(0.25)  # past any packet sent before the command was answered
        packet = client.state_packets(0.3)[-1][0].decode("ascii")
        return packet[: packet.index("pitch:")]

    assert prefix() == "mid:-2;x:-200;y:-200;z:-200;mpry:0,0,0;"
    assert client.ask("mon") == "ok"
    assert prefix() == "mid:-1;x:-100;y:-100;z:-100;mpry:-1,-1,-1;"
    assert client.ask("mdirection 2") == "ok" and client.ask("mdirection 3") == "error"
    assert client.ask("moff") == "ok"
    assert prefix() == "mid:-2;x:-200;y:-200;z:-200;mpry:0,0,0;"


@pytest.mark.parametrize("sdk", ["2.0", "3.0"])
def test_that_the_sdk_3_commands_are_known_to_sdk_3_firmware_only(connect: Connect, sdk: str) -> None:
    """setfps, setbitrate, setresolution, downvision, motoron/motoroff and port came with SDK 3.0 (djitellopy's
    set_video_* and turn_motor_*): they were 'unknown command' whatever the firmware, and 'sdk?' said 20."""
    client = connect(f"state-sdk={sdk}")
    client.ask("command")
    commands = ("setfps high", "setbitrate 5", "setresolution low", "downvision 1", "motoron", "motoroff")
    if sdk == "2.0":
        assert client.ask("sdk?") == "20"
        for command in commands:
            assert client.ask(command) == f"unknown command: {command}"
        return
    assert client.ask("sdk?") == "30"
    for command in commands:
        assert client.ask(command) == "ok", command
    for command in ("setfps 60", "setbitrate 9", "setresolution 4k", "downvision 2", "port 80 11111"):
        assert client.ask(command) == "error", command
    assert client.ask("takeoff", 3.0) == "ok"
    assert client.ask("motoron") == "error"  # only standing on the ground
    assert client.ask("land", 3.0) == "ok"
    state_port = client.state.getsockname()[1]
    assert client.ask(f"port {state_port} {free_udp_port()}") == "ok"
    assert client.state_packets(0.5)  # the state still comes where it was told to


def test_that_rc_and_emergency_get_no_reply(connect: Connect) -> None:
    client = connect()
    client.ask("command")
    client.send("rc 0 10 0 0")
    client.send("emergency")
    assert client.replies(0.5) == []


def test_that_state_comes_at_10_hz_from_the_drone_in_the_tello_format(connect: Connect) -> None:
    client = connect()
    client.ask("command")
    client.state_packets(0.15)  # skip to a steady stream
    packets = client.state_packets(2.0)
    assert 18 <= len(packets) <= 22
    assert {sender for _, sender in packets} == {"127.0.0.2"}
    text = packets[-1][0].decode("ascii")
    assert text.endswith(";\r\n")
    fields = Tello.parse_state(text)
    assert set(Tello.INT_STATE_FIELDS) | set(Tello.FLOAT_STATE_FIELDS) <= set(fields)
    assert fields["h"] == 0 and fields["bat"] > 0


def test_that_takeoff_answers_once_hovering_and_the_state_shows_the_height(connect: Connect) -> None:
    client = connect()
    client.ask("command")
    start_s = time.monotonic()
    assert client.ask("takeoff", 3.0) == "ok"
    assert time.monotonic() - start_s >= 0.4  # the drone answers when the climb is over
    client.state_packets(0.15)
    fields = Tello.parse_state(client.state_packets(0.3)[-1][0].decode("ascii"))
    assert fields["h"] > 50
    assert client.ask("takeoff") is not None and client.ask("takeoff", 0.5) != "ok"  # already flying
    assert client.ask("land", 3.0) == "ok"


def test_that_the_drone_lands_itself_without_commands(connect: Connect) -> None:
    sim = load_profile(None).backend.sim.model_copy(
        update={"takeoff_duration_s": 0.3, "land_duration_s": 0.3, "auto_land_after_s": 1.0}
    )
    client = connect(sim=sim)
    client.ask("command")
    assert client.ask("takeoff", 2.0) == "ok"
    time.sleep(1.8)
    assert client.mock.summary()["auto_landings"] == 1
    assert client.mock.phase.value == "landed"


def test_that_the_summary_lists_its_events_in_the_order_of_time_past_ten_seconds(connect: Connect) -> None:
    client = connect()
    client.ask("command")
    time.sleep(2.2)  # a takeoff at 2.x s and a landing at 10.x s: in the order of their strings, the landing first
    assert client.ask("takeoff", 3.0) == "ok"
    while time.monotonic() - client.mock.clock_offset_s < 10.2:
        assert client.ask("battery?") is not None  # a command now and then: no auto-land meanwhile
        time.sleep(1.0)
    assert client.ask("land", 3.0) == "ok"
    events = client.mock.summary()["events"]
    assert [what.split(" ", 1)[1] for what in events] == ["takeoff", "land"], events  # was: "10.31 land" first
    assert float(events[1].split()[0]) >= 10.0


@pytest.mark.parametrize(("spec", "replies"), [("duplicate=1", [b"ok", b"ok"]), ("drop=1", [])])
def test_that_reply_faults_double_or_lose_replies(connect: Connect, spec: str, replies: list[bytes]) -> None:
    client = connect(spec)
    client.send("command")
    assert [data for data, _ in client.replies(0.5)] == replies
    assert sum(client.mock.faults_injected.values()) >= 1


def test_that_refused_commands_answer_an_error_and_do_not_run(connect: Connect) -> None:
    client = connect("error-rate=1")
    assert client.ask("command") == "ok"  # entering SDK mode is never refused
    reply = client.ask("takeoff", 2.0)
    assert reply is not None and reply.startswith("error")
    assert client.mock.phase.value == "landed"
    assert client.mock.faults_injected == {"error": 1}


def test_that_a_late_reply_arrives_after_the_delay(connect: Connect) -> None:
    client = connect("delay-ms=400")
    client.send("command")
    assert client.replies(0.25) == []
    assert [data for data, _ in client.replies(0.5)] == [b"ok"]


def test_that_garbage_replaces_a_state_packet_after_takeoff(connect: Connect) -> None:
    client = connect("garbage=1")
    client.ask("command")
    assert client.ask("takeoff", 3.0) == "ok"
    packets = client.state_packets(2.5)
    bad = [data for data, _ in packets if not data.isascii()]
    assert len(bad) == 1
    assert client.mock.faults_injected == {"garbage": 1}


def test_that_the_state_stream_stops_when_told(connect: Connect) -> None:
    client = connect("state-stop-after-s=0.5")
    client.ask("command")
    assert len(client.state_packets(0.4)) >= 2
    time.sleep(0.3)
    client.state_packets(0.05)
    assert client.state_packets(0.5) == []


def test_that_battery_sag_reads_low_under_load_and_low_battery_refuses_takeoff(connect: Connect) -> None:
    sagging = connect("battery-pct=60,battery-sag=0.5")
    sagging.ask("command")
    assert int(sagging.ask("battery?") or 0) == 60
    assert sagging.ask("takeoff", 3.0) == "ok"
    assert int(sagging.ask("battery?") or 0) == 30
    empty = connect("battery-pct=5", host="127.0.0.3")
    empty.ask("command")
    assert empty.ask("takeoff", 2.0) == "error"  # as a real EDU at bat:5 answered (DJITelloPy #60)


@contextlib.contextmanager
def _streaming_mock() -> Iterator[tuple[MockTello, socket.socket, int]]:
    """A mock Tello told `command` and `streamon` over UDP, streaming to a free port: (mock, client socket, port)."""
    video_port = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as state_sink:
        state_sink.bind(("127.0.0.1", 0))
        sim = load_profile(None).backend.sim
        mock = MockTello(sim, host="127.0.0.2", port=0, state_port=state_sink.getsockname()[1], video_port=video_port)
        with mock, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(2.0)
            for command in ("command", "streamon"):
                sock.sendto(command.encode(), mock.address)
                assert sock.recvfrom(64)[0] == b"ok"
            yield mock, sock, video_port


def test_that_streamon_sends_h264_that_the_tello_video_source_decodes() -> None:
    from controller.perception.sources import TelloVideoSource

    with _streaming_mock() as (_, _, video_port):
        source = TelloVideoSource(video_port, open_timeout_s=5.0)
        try:
            frames = []
            for frame in source:
                frames.append(frame)
                if len(frames) == 5:
                    break
        finally:
            source.close()
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert frames[0].image_bgr.shape == (720, 960, 3)  # as a Tello streams
    assert all(b.t_s >= a.t_s for a, b in itertools.pairwise(frames))
    assert abs(int(frames[-1].image_bgr.mean()) - 90) < 30  # the mock's grey picture, decoded


def test_that_a_tello_video_that_stops_is_said_to_have_stopped_in_plain_words() -> None:
    """It said "the Tello's video stopped: [Errno 1414092869] Immediate exit requested: 'udp://@0.0.0.0:PORT'"."""
    from controller.perception.sources import SourceError, TelloVideoSource

    with _streaming_mock() as (mock, sock, video_port):
        source = TelloVideoSource(video_port, open_timeout_s=5.0)
        try:
            with pytest.raises(SourceError) as caught:
                for frame in source:
                    if frame.index == 2:
                        sock.sendto(b"streamoff", mock.address)  # the camera vanishes
        finally:
            source.close()
    assert caught.value.message == "the Tello's video stopped: no picture for 1 s", caught.value


def test_that_reversed_vgx_reports_forward_flight_as_negative_and_is_counted_once(connect: Connect) -> None:
    client = connect("reversed-vgx=1")
    client.ask("command")
    assert client.ask("takeoff", 3.0) == "ok"
    for _ in range(10):  # 1 s at rc forward 50, as the daemon sends it: every tick
        client.send("rc 0 50 0 0")
        time.sleep(0.1)
    fields = Tello.parse_state(client.state_packets(0.3)[-1][0].decode("ascii"))
    assert int(fields["vgx"]) <= -2  # the drone of DJITelloPy #96: forward reads negative
    assert client.mock.faults_injected == {"reversed_vgx": 1}


def arrivals(client: Client, wait_s: float) -> list[float]:
    """The receive times of the state packets over ``wait_s``."""
    got: list[float] = []
    end_s = time.monotonic() + wait_s
    while (remaining_s := end_s - time.monotonic()) > 0:
        client.state.settimeout(remaining_s)
        try:
            client.state.recvfrom(1024)
        except TimeoutError:
            break
        got.append(time.monotonic())
    return got


def test_that_a_jittery_link_delivers_state_late_in_order_and_bunched(connect: Connect) -> None:
    client = connect("jitter-ms=300")
    client.ask("command", 1.0)
    times = arrivals(client, 3.0)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert 20 <= len(times) <= 31  # 10 Hz sent, none lost
    assert max(gaps) > 0.2 and min(gaps) < 0.03  # late ones, and the ones held up behind them arriving at once
    late = client.mock.faults_injected
    assert late["late_down"] >= len(times) and late["late_up"] >= 1


def test_that_a_slow_link_makes_the_replies_late_too_not_only_the_commands_and_the_state(connect: Connect) -> None:
    """A Wi-Fi link delays every datagram on it: the replies went out at once while the state beside them
    was late, so an answer could overtake the state packets sent before it (and a round trip was one way)."""
    client = connect("link-delay-ms=300")
    client.send("command")
    assert client.replies(0.5) == []  # 300 ms to the drone, 300 ms back
    assert [data for data, _ in client.replies(2.0)] == [b"ok"]
    before = client.mock.faults_injected["late_down"]
    assert client.ask("battery?", 2.0) is not None
    assert client.mock.faults_injected["late_down"] > before  # the reply went through the link


def test_that_a_stall_holds_the_link_both_ways_and_releases_it_at_once(connect: Connect) -> None:
    client = connect("stall-every-s=0.5,stall-ms=400")
    client.ask("command", 2.0)
    times = arrivals(client, 4.0)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert max(gaps) >= 0.3  # a stall: nothing through ...
    assert sum(1 for gap in gaps if gap < 0.02) >= 2  # ... then what it held, together
    assert client.mock.faults_injected["stall"] >= 2


def test_that_a_stall_needs_both_how_often_and_how_long() -> None:
    from controller.errors import UsageError

    with pytest.raises(UsageError, match="stall-every-s"):
        parse_fault_spec("stall-ms=300")


@pytest.mark.parametrize(("rounding", "vgx"), [("nearest", 4), ("toward_zero", 3)])
def test_that_the_state_reports_speeds_by_the_profiles_rounding(connect: Connect, rounding: str, vgx: int) -> None:
    """The mock's state string rounds vgx as backend.sim.speed_report_rounding says: 0.37 m/s forward is 4 dm/s
    rounded to the nearest, 3 truncated toward zero."""
    sim = load_profile(None).backend.sim.model_copy(
        update={"takeoff_duration_s": 0.5, "land_duration_s": 0.5, "velocity_gain": 1.0, "velocity_noise_mps": 0.0,
                "drift_mps": 0.0, "speed_report_rounding": rounding}
    )  # fmt: skip
    client = connect(sim=sim)
    client.ask("command")
    assert client.ask("takeoff", 3.0) == "ok"
    for _ in range(20):  # 2 s at rc forward 37 (eight lags of 0.25 s): the speed settles at 0.37 m/s
        client.send("rc 0 37 0 0")
        time.sleep(0.1)
    fields = Tello.parse_state(client.state_packets(0.3)[-1][0].decode("ascii"))
    assert int(fields["vgx"]) == vgx


@pytest.mark.parametrize("stop", [signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM], ids=lambda s: s.name)
def test_that_mock_tello_writes_its_trace_and_summary_when_its_terminal_closes_or_it_is_stopped(
    tmp_path: Path, stop: signal.Signals
) -> None:
    """SIGHUP (the terminal closed) and SIGQUIT killed it as Python's default does: no summary, an empty trace."""
    trace = tmp_path / "trace.csv"
    argv = [sys.executable, "-m", "controller", "mock-tello", "--port", str(free_udp_port()), "--trace", str(trace)]
    mock = subprocess.Popen(argv, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with reaped(mock):
        assert mock.stdout is not None and "listening on" in mock.stdout.readline()
        out, err = signalled(mock, stop)
    assert mock.returncode == 0, err
    assert last_json(out, err)["final_phase"] == "landed"
    assert trace.read_text().startswith("t_s,clock_s,phase,")


def test_that_mock_tello_started_by_nohup_outlives_a_hangup() -> None:
    """It put its own SIGHUP handler over the one nohup ignores: ``nohup mock-tello &`` then ``kill -HUP`` ended it."""
    argv = [sys.executable, "-m", "controller", "mock-tello", "--port", str(free_udp_port())]
    mock = subprocess.Popen(
        argv, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN),  # what nohup does before it execs
    )  # fmt: skip
    with reaped(mock):
        assert mock.stdout is not None and "listening on" in mock.stdout.readline()
        mock.send_signal(signal.SIGHUP)  # (not a stop: it must outlive it)
        time.sleep(1.0)  # a handler would have ended it at once
        assert mock.poll() is None
        out, err = signalled(mock, signal.SIGTERM)
    assert mock.returncode == 0, err
    assert last_json(out, err)["final_phase"] == "landed"
