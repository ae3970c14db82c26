"""What ``TelloBackend.telemetry`` reports each tick: the state in SI with the axis convention, and its own health."""

from __future__ import annotations

import threading

import pytest

import controller.backends.tello as tello_module
from controller.backends.tello import TelloAddress, TelloBackend
from controller.clock import FakeClock
from controller.messages import FlightPhase
from controller.profile import Profile

STATE = {"pitch": 1, "roll": -2, "yaw": 30, "vgx": 3, "vgy": -4, "vgz": 5, "tof": 120, "h": 110, "bat": 76,
         "baro": 1.5, "time": 12}  # fmt: skip


class _Radio:
    """A connected djitellopy client, as far as telemetry looks."""


def _backend(signs: tuple[int, int, int] = (1, 1, 1)) -> TelloBackend:
    settings = Profile().backend.tello.model_copy(update={"velocity_signs": signs})
    backend = TelloBackend(TelloAddress("127.0.0.1"), settings, FakeClock())
    backend._tello = _Radio()
    backend._phase = FlightPhase.FLYING
    backend._fields = dict(STATE)
    backend._state_t_s = 4.0
    return backend


def test_that_telemetry_is_the_state_in_si_with_the_axis_convention_applied() -> None:
    plain, flipped = _backend().telemetry(), _backend((-1, 1, -1)).telemetry()
    assert plain is not None and flipped is not None
    assert plain.velocity_mps == pytest.approx((-0.4, 0.3, -0.5)) and plain.height_m == pytest.approx(1.1)
    assert flipped.velocity_mps == pytest.approx((-0.4, -0.3, 0.5))  # vgx and vgz flipped: forward and up
    assert (plain.t_s, plain.phase, plain.battery_pct, plain.yaw_deg) == (4.0, FlightPhase.FLYING, 76.0, 30.0)
    assert plain.extra["tof_m"] == pytest.approx(1.2) and plain.extra["rc_sent"] == 0.0


def test_that_the_state_receivers_health_follows_the_thread_that_runs_now(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tello_module, "STATE_THREAD_NAME", "test-state-receiver")  # not djitellopy's, if it runs
    backend = _backend()

    def alive() -> float:
        telemetry = backend.telemetry()
        assert telemetry is not None
        return telemetry.extra["state_thread_alive"]

    assert alive() == 0.0
    for _ in range(2):  # a receiver, then another once the first has died (the watcher restarts it)
        stop = threading.Event()
        receiver = threading.Thread(target=stop.wait, name="handpilot-test-state-receiver", daemon=True)
        receiver.start()
        assert alive() == 1.0 and alive() == 1.0
        stop.set()
        receiver.join()
        assert alive() == 0.0


def test_that_a_state_packet_without_the_height_or_a_velocity_keeps_the_last_states_age() -> None:
    """The merge kept the last `h` (or vgx/vgy/vgz) of a packet that lacked it, stamped fresh: a height frozen with
    fresh telemetry, which kept the post-takeoff climb going. Such a packet is not a fresh state now."""
    backend = _backend()
    for missing in ("h", "vgx", "vgy", "vgz"):
        backend._on_state(5.0, {k: v for k, v in STATE.items() if k != missing})
        backend._on_state(5.1, {**STATE, missing: "junk"})
        telemetry = backend.telemetry()
        assert telemetry is not None and telemetry.t_s == 4.0, missing
    backend._on_state(6.0, {k: v for k, v in STATE.items() if k != "bat"})  # others missing keep their last value
    telemetry = backend.telemetry()
    assert telemetry is not None and telemetry.t_s == 6.0 and telemetry.battery_pct == 76.0
    assert telemetry.extra["incomplete_state_packets"] == 9.0  # "junk" counts as missing
