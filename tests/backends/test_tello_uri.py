"""The tello backend's URIs, reply classification and device-unit conversion (no UDP needed)."""

from __future__ import annotations

import pytest

from controller.backends.errors import BackendError, BackendResult
from controller.backends.registry import open_backend
from controller.backends.tello import TelloAddress, TelloBackend, parse_tello_uri
from controller.backends.tello_replies import classify_reply
from controller.clock import FakeClock
from controller.messages import FlightPhase
from controller.profile import load_profile


@pytest.mark.parametrize(
    ("uri", "address"),
    [
        ("tello", TelloAddress("192.168.10.1", 8889)),
        ("tello:192.168.10.1", TelloAddress("192.168.10.1", 8889)),
        ("tello:127.0.0.2", TelloAddress("127.0.0.2", 8889)),
        ("tello:127.0.0.1:9889", TelloAddress("127.0.0.1", 9889)),
    ],
)
def test_that_tello_uris_give_the_drones_command_address(uri: str, address: TelloAddress) -> None:
    assert parse_tello_uri(uri) == address


@pytest.mark.parametrize("uri", ["tello:localhost", "tello:127.0.0.1:0", "tello:127.0.0.1:70000", "tello:1.2.3", "sim"])
def test_that_bad_tello_uris_are_refused_with_a_hint(uri: str) -> None:
    with pytest.raises(BackendError) as caught:
        parse_tello_uri(uri)
    assert caught.value.result is BackendResult.BAD_URI
    assert caught.value.hint and "tello:" in caught.value.hint


def test_that_the_registry_opens_a_disconnected_tello_backend_without_touching_the_network() -> None:
    backend = open_backend("tello:127.0.0.1:9889", load_profile(None), FakeClock())
    assert isinstance(backend, TelloBackend)
    assert backend.address == TelloAddress("127.0.0.1", 9889)
    assert backend.phase is FlightPhase.DISCONNECTED
    assert backend.telemetry() is None
    backend.close()  # closing what never connected is a no-op


@pytest.mark.parametrize(
    ("reply", "kind"),
    [
        ("ok", "ok"),
        ("ok\r\n", "ok"),
        ("error", "error"),
        ("error Not joystick", "not_joystick"),
        ("error motor stop", "motor_stop"),
        ("error Run timeout", "error"),
        ("Aborting command 'takeoff'. Did not receive a response after 20 seconds", "timeout"),
        ("response decode error", "error"),
        ("unknown command: foo", "other"),
        ("87", "other"),
    ],
)
def test_that_replies_are_classified_as_the_real_drone_means_them(reply: str, kind: str) -> None:
    assert classify_reply(reply) == kind


def test_that_a_takeoff_on_a_backend_that_never_connected_raises() -> None:
    backend = open_backend("tello:127.0.0.1:9889", load_profile(None), FakeClock())
    with pytest.raises(BackendError) as caught:
        backend.takeoff()
    assert caught.value.result is BackendResult.CONNECTION_FAILED
