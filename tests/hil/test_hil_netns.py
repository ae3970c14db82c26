"""The mock Tello in its own network namespace, as a real drone: 192.168.10.1, port 8889, no address override.

Needs root and a working ``ip netns``; skipped otherwise. The ``link`` fixture (tests/hil/conftest.py,
controller/sim/netns.py) makes two private namespaces (the drone's and the laptop's) joined by a veth
pair and deletes both at the end: nothing is added to the host's own network, and no packet can leave
the two namespaces. Everything on the laptop's side is djitellopy's public API or our backend on it.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from command_json import last_json

from controller.sim.netns import DroneLink

pytestmark = [pytest.mark.hil, pytest.mark.netns, pytest.mark.usefixtures("udp_8889_lock")]

FLY_BACKEND = Path(__file__).resolve().parent / "fly_backend.py"
DJITELLOPY_SCRIPT = Path(__file__).resolve().parent / "djitellopy_script.py"
StartMock = Callable[..., Any]


def in_laptop(link: DroneLink, argv: list[str], timeout_s: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(link.in_laptop(argv), capture_output=True, text=True, timeout=timeout_s, check=False)


def djitellopy_case(link: DroneLink, case: str, timeout_s: float = 120) -> dict[str, Any]:
    """Run one case of tests/hil/djitellopy_script.py in the laptop's namespace; its JSON line."""
    done = in_laptop(link, [sys.executable, str(DJITELLOPY_SCRIPT), case], timeout_s)
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, Any] = last_json(done.stdout, done.stderr)
    return result


def forward_flown_m(trace: Path) -> float:
    """How far forward the mock flew (its physics truth, from its --trace CSV)."""
    rows = [line.split(",") for line in trace.read_text().splitlines()[1:]]
    return max(float(row[4]) for row in rows)


def test_that_an_unmodified_djitellopy_and_the_tello_backend_fly_the_mock_at_the_drones_address(
    link: DroneLink, drone_mock: StartMock
) -> None:
    mock = drone_mock("", 2)
    plain = in_laptop(
        link,
        [sys.executable, "-c",
         "from djitellopy import Tello\n"
         "t = Tello()\n"  # no host, no port: exactly as on a real drone's Wi-Fi
         "t.connect()\n"
         "print('battery', t.get_battery(), 'query', t.query_battery())\n"
         "t.takeoff(); t.land(); t.end()\n"],
        timeout_s=60,
    )  # fmt: skip
    assert plain.returncode == 0, plain.stderr[-2000:]
    words = plain.stdout.split()
    assert words[0] == "battery" and int(words[1]) > 0 and int(words[3]) == int(words[1])
    backend = in_laptop(link, [sys.executable, str(FLY_BACKEND), "hop", "--uri", "tello"], timeout_s=60)
    assert backend.returncode == 0, backend.stderr[-2000:]
    assert '"took_off": true' in backend.stdout and '"landed": true' in backend.stdout
    report = mock.report()
    assert report["takeoffs"] == 2 and report["landings"] == 2 and report["final_phase"] == "landed", report


def test_that_a_script_using_only_djitellopys_public_api_flies_the_mock_and_is_counted_landed(
    link: DroneLink, drone_mock: StartMock
) -> None:
    mock = drone_mock("", 3)
    seen = djitellopy_case(link, "tour", timeout_s=150)
    assert seen["sdk"] == "20" and seen["battery"] > 0 and seen["frame_shape"] == [720, 960, 3]
    assert {"speed_raises", "height_raises", "temp_raises"} <= set(seen)  # real drones' formats, not integers
    report = mock.report()
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["final_phase"] == "landed", report


def test_that_a_junk_reply_puts_djitellopy_one_reply_behind_and_the_backend_still_flies_and_lands(
    link: DroneLink, drone_mock: StartMock
) -> None:
    mock = drone_mock("garbage-reply=1", 4)
    seen = djitellopy_case(link, "desync")
    # djitellopy takes the junk for the answer to 'command', then hands each command the previous one's reply.
    assert seen["replies"][0] == "response decode error"
    assert seen["replies"][1] == "ok"  # 'battery?' answered with the 'ok' meant for 'command'
    assert seen["replies"][2] == "response decode error"
    assert seen["replies"][3].isdigit()  # 'sn?' answered with the battery
    # Our backend on the same djitellopy skips junk and drains stale replies: it connects, flies and lands.
    backend = in_laptop(link, [sys.executable, str(FLY_BACKEND), "hop", "--uri", "tello"], timeout_s=90)
    assert backend.returncode == 0, backend.stderr[-2000:]
    flown = last_json(backend.stdout, backend.stderr)
    assert flown["took_off"] and flown["landed"], flown
    assert flown["backend_counters"]["junk_replies_skipped"] >= 3, flown  # command, takeoff, land
    report = mock.report()
    assert report["faults_injected"]["garbage_reply"] >= 7, report  # 4 from the script, 3 or more from the flight
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["final_phase"] == "landed", report


def test_that_a_command_during_a_manoeuvre_gets_the_busy_reply_at_once_and_does_not_run(
    link: DroneLink, drone_mock: StartMock, tmp_path: Path
) -> None:
    trace = tmp_path / "trace.csv"
    mock = drone_mock("", 5, "--trace", str(trace))
    seen = djitellopy_case(link, "busy")
    # "At once": sent 0.5 s into a manoeuvre of 4 s or more, a reply that waited for its end would take 3.5 s or
    # more; 2 s leaves a busy CI machine its scheduling delays without letting such a reply pass.
    assert seen["busy_reply"] == "error Not joystick" and seen["busy_reply_s"] < 2.0, seen
    assert seen["rotate_raised"] is not None and "Not joystick" in seen["rotate_raised"], seen
    assert seen["battery_during"] > 0
    assert seen["forward_reply"] == "ok" and 4.0 < seen["forward_took_s"] < 12.0, seen  # ran on to its end
    assert abs(seen["yaw_after_deg"] - seen["yaw_before_deg"]) <= 2, seen  # the refused turns never ran
    report = mock.report()
    assert report["landings"] == 1 and report["final_phase"] == "landed", report
    assert 1.9 <= forward_flown_m(trace) <= 2.3  # the 2 m, and the velocity lag's overshoot (2.11 m measured)


def test_that_stop_ends_a_forward_200_at_once(link: DroneLink, drone_mock: StartMock, tmp_path: Path) -> None:
    trace = tmp_path / "trace.csv"
    mock = drone_mock("", 6, "--trace", str(trace))
    seen = djitellopy_case(link, "stop")
    assert seen["vgx_moving"] >= 2, seen  # flying forward at about 0.4 m/s when stop went out
    assert seen["replies_after_stop"] == ["error", "ok"], seen  # stop's ok, and the forward ended (not finished)
    # both at once, not when the 2 m were covered (3 s more at 0.5 m/s, the stop being sent 1 s in): 2 s leaves a
    # busy CI machine its scheduling delays without letting the forward's own end pass
    assert seen["replies_in_s"] < 2.0, seen
    assert abs(seen["vgx_after"]) <= 1, seen
    report = mock.report()
    assert report["landings"] == 1 and report["final_phase"] == "landed", report
    assert forward_flown_m(trace) < 0.8  # of the 2 m asked


def test_that_djitellopys_mission_pad_and_sdk_3_calls_meet_an_edu_as_its_guide_and_real_replies_say(
    link: DroneLink, drone_mock: StartMock
) -> None:
    """djitellopy's mission-pad example loops on get_mission_pad_id(): the mock's 'mon' changed no state field,
    'go ... m1' was refused as a bad argument and set_video_fps / turn_motor_on raised 'unknown command'."""
    mock = drone_mock("state-sdk=3.0", 7)
    seen = djitellopy_case(link, "pads", timeout_s=150)
    assert seen["sdk"] == "30", seen
    assert (seen["mid_off"], seen["mid_on"], seen["pad_x_on"], seen["mid_after"]) == (-2, -1, -100, -2), seen
    assert seen["go_mid_raised"] is not None and "No valid marker" in seen["go_mid_raised"], seen
    assert 50 <= seen["height_after_cm"] <= 120, seen  # it hovered where it took off to (0.8 m), no 1 m climb
    report = mock.report()
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["final_phase"] == "landed", report


def test_that_a_tello_swarm_flies_two_mocks_each_at_its_own_address_on_one_wi_fi(
    swarm_link: DroneLink, drone_mock: StartMock, tmp_path: Path
) -> None:
    """djitellopy's swarm example, with moves each drone can fly: two drones on one Wi-Fi, each its own device."""
    traces = [tmp_path / "first.csv", tmp_path / "second.csv"]
    mocks = [drone_mock(f"battery-pct={pct}", 8 + i, "--trace", str(traces[i]), drone=i)
             for i, pct in enumerate((80, 60))]  # fmt: skip
    done = in_laptop(swarm_link, [sys.executable, str(DJITELLOPY_SCRIPT), "swarm", *swarm_link.drone_ips], 150)
    assert done.returncode == 0, done.stderr[-3000:]
    seen = last_json(done.stdout, done.stderr)
    first, second = seen["batteries"]
    assert 75 <= first <= 80 and 55 <= second <= 60, seen  # each drone's own state, not the other's
    assert [round(turned / 45) for turned in seen["turned_deg"]] == [1, 2], seen  # each turned its own turn
    for mock in mocks:
        report = mock.report()  # (its trace is written as it stops)
        assert report["takeoffs"] == 1 and report["landings"] == 1 and report["final_phase"] == "landed", report
    flown_m = [forward_flown_m(trace) for trace in traces]
    assert flown_m[0] >= 0.25 and flown_m[1] - flown_m[0] >= 0.2, flown_m  # 30 cm, then 60 cm
