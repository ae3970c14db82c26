"""djitellopy's own way of flying, public API only, against whatever answers at 192.168.10.1:8889.

Run by tests/hil/test_hil_netns.py inside the laptop's namespace as ``python djitellopy_script.py [CASE]``.
Prints one JSON line of what it saw; exits 0 only if every call it expects to work worked.

- ``tour`` (default): connect, the read queries a real drone answers in a form djitellopy can parse,
  the camera (streamon + get_frame_read), takeoff, moves, rotations, a flip, go, land.
- ``desync``: against ``garbage-reply=1``, the junk datagram before every reply: djitellopy hands it
  back as 'response decode error' and every later reply is one behind (what the fault models).
- ``busy``: a command sent while ``forward 200`` runs gets the drone's busy reply at once; the
  manoeuvre runs on to its end; reads are answered meanwhile.
- ``stop``: ``stop`` sent 1 s into a slow ``forward 200`` ends it at once (SDK 2.0: works at any time).
- ``swarm HOST HOST ...``: a TelloSwarm of the drones at those addresses: connect, takeoff, moves all at once,
  one after the other and in parallel, land.
- ``pads``: against ``state-sdk=3.0``, mission pads on and off, a move relative to a pad out of sight, the SDK 3.0
  video settings and motors.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable

from djitellopy import Tello, TelloException, TelloSwarm


def tour(tello: Tello, out: dict[str, object]) -> None:
    tello.connect()
    out["battery"] = tello.query_battery()
    out["sdk"] = tello.query_sdk_version()
    out["serial"] = tello.query_serial_number()
    out["snr"] = tello.query_wifi_signal_noise_ratio()
    out["attitude"] = tello.query_attitude()
    out["tof_cm"] = tello.query_distance_tof()
    # On a real drone these replies are '100.0', '15dm', '85~88C': djitellopy's int() raises on them.
    for name, query in (("speed", tello.query_speed), ("height", tello.query_height),
                        ("temp", tello.query_temperature)):  # fmt: skip
        try:
            out[f"{name}_parsed"] = query()
        except Exception as exc:  # the library's own limitation, as on a real drone
            out[f"{name}_raises"] = type(exc).__name__
    tello.streamon()
    reader = tello.get_frame_read()
    deadline_s = time.monotonic() + 10.0
    while time.monotonic() < deadline_s and (reader.frame is None or not reader.frame.any()):
        time.sleep(0.1)
    out["frame_shape"] = list(reader.frame.shape)
    tello.takeoff()
    tello.move_left(30)
    tello.rotate_clockwise(90)
    tello.move_forward(30)
    tello.rotate_counter_clockwise(90)
    tello.flip_back()
    tello.go_xyz_speed(30, 0, 20, 50)
    tello.move_down(20)
    tello.land()
    tello.streamoff()


def desync(tello: Tello, out: dict[str, object]) -> None:
    """Raw send/receive (public, as djitellopy's own helpers use them), so the shift shows reply by reply."""
    replies = []
    for command in ("command", "battery?", "sdk?", "sn?"):
        replies.append(tello.send_command_with_return(command, timeout=3))
        time.sleep(0.3)  # every answer (junk and reply) is in by now
    out["replies"] = replies


def collect_queued_reply(tello: Tello, timeout_s: float) -> tuple[str, float]:
    """The next reply already sent or on its way, and how long it took. ``rc`` has no reply of its own, so
    this takes the one still owed (a manoeuvre's) off djitellopy's queue and leaves the queue in step."""
    start_s = time.monotonic()
    reply = tello.send_command_with_return("rc 0 0 0 0", timeout=int(timeout_s))
    return reply, time.monotonic() - start_s


def start_slow_forward(tello: Tello, out: dict[str, object]) -> float:
    """Connect, take off, and start ``forward 200`` at 50 cm/s (about 5 s); returns when it was sent."""
    tello.connect()
    tello.takeoff()
    tello.set_speed(50)
    out["yaw_before_deg"] = tello.get_yaw()
    tello.send_command_without_return("forward 200")  # a manoeuvre; its own reply comes when it is over
    return time.monotonic()


def busy(tello: Tello, out: dict[str, object]) -> None:
    sent_s = start_slow_forward(tello, out)
    time.sleep(0.5)
    start_s = time.monotonic()
    out["busy_reply"] = tello.send_command_with_return("cw 90", timeout=3)
    out["busy_reply_s"] = time.monotonic() - start_s
    try:
        tello.rotate_clockwise(90)  # djitellopy tries three times, and raises with the drone's last reply
        out["rotate_raised"] = None
    except TelloException as exc:
        out["rotate_raised"] = str(exc)
    out["battery_during"] = tello.get_battery()  # state goes on while the manoeuvre runs
    out["forward_reply"], _ = collect_queued_reply(tello, 15.0)
    out["forward_took_s"] = time.monotonic() - sent_s
    out["yaw_after_deg"] = tello.get_yaw()  # no refused turn ran
    tello.land()


def stop(tello: Tello, out: dict[str, object]) -> None:
    start_slow_forward(tello, out)
    time.sleep(1.0)
    out["vgx_moving"] = tello.get_speed_x()
    start_s = time.monotonic()
    first = tello.send_command_with_return("stop", timeout=3)
    second, _ = collect_queued_reply(tello, 3.0)  # the interrupted forward's reply (the two may come either way)
    out["replies_after_stop"] = sorted([first, second])
    out["replies_in_s"] = time.monotonic() - start_s
    time.sleep(1.0)
    out["vgx_after"] = tello.get_speed_x()
    tello.land()


def pads(tello: Tello, out: dict[str, object]) -> None:
    """An EDU on SDK 3.0, as djitellopy's mission-pad and video-setting calls use it: pad detection on and off in
    the state, a move relative to a pad that is not there, the camera settings, the motors idling on the ground."""
    tello.connect()
    out["sdk"] = tello.query_sdk_version()
    out["mid_off"] = tello.get_mission_pad_id()
    tello.enable_mission_pads()
    tello.set_mission_pad_detection_direction(1)  # forward only
    time.sleep(0.5)  # a state packet sent after 'mon'
    out["mid_on"] = tello.get_mission_pad_id()
    out["pad_x_on"] = tello.get_mission_pad_distance_x()
    tello.set_video_fps(Tello.FPS_30)
    tello.set_video_resolution(Tello.RESOLUTION_720P)
    tello.set_video_bitrate(Tello.BITRATE_AUTO)
    tello.set_video_direction(Tello.CAMERA_FORWARD)
    tello.turn_motor_on()
    tello.turn_motor_off()
    tello.takeoff()
    try:
        tello.go_xyz_speed_mid(0, 0, 100, 25, 1)
        out["go_mid_raised"] = None
    except TelloException as exc:
        out["go_mid_raised"] = str(exc)
    out["height_after_cm"] = tello.get_height()
    tello.disable_mission_pads()
    time.sleep(0.5)
    out["mid_after"] = tello.get_mission_pad_id()
    tello.land()


CASES: dict[str, Callable[[Tello, dict[str, object]], None]] = {
    "tour": tour, "desync": desync, "busy": busy, "stop": stop, "pads": pads,
}  # fmt: skip


def swarm(hosts: list[str], out: dict[str, object]) -> None:
    """djitellopy's TelloSwarm over several drones: each one's state and replies kept apart by its address."""
    drones = TelloSwarm.fromIps(hosts)
    drones.connect()
    out["batteries"] = [tello.get_battery() for tello in drones]
    drones.takeoff()
    drones.move_up(30)  # all at once
    drones.sequential(lambda i, tello: tello.move_forward(30 * (i + 1)))  # one after the other, each its own
    before = [tello.get_yaw() for tello in drones]
    drones.parallel(lambda i, tello: tello.rotate_clockwise(45 * (i + 1)))
    time.sleep(0.5)  # the state after the turn
    out["turned_deg"] = [(tello.get_yaw() - yaw + 180) % 360 - 180 for tello, yaw in zip(drones, before, strict=True)]
    drones.land()
    drones.end()


def main() -> None:
    case = sys.argv[1] if len(sys.argv) > 1 else "tour"
    out: dict[str, object] = {"case": case}
    if case == "swarm":  # python djitellopy_script.py swarm HOST HOST ...
        swarm(sys.argv[2:], out)
    else:
        tello = Tello()  # no host, no port: exactly as on a real drone's Wi-Fi
        CASES[case](tello, out)
        tello.end()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
