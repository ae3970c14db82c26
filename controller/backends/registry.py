"""Backends chosen by URI: a table of factories, each owning a URI scheme and refusing the rest.

``open_backend("sim", profile, clock)`` makes the simulator; ``sim:SEED`` the simulator with that
noise seed. Another backend registers by adding one ``(scheme, factory)`` row to ``FACTORIES``; a
factory raises BackendError(BAD_URI) for a URI of its scheme that it cannot parse.
"""

from __future__ import annotations

from collections.abc import Callable

from controller.backends.base import Backend
from controller.backends.errors import BackendError, BackendResult
from controller.backends.sim import SimBackend
from controller.clock import Clock
from controller.errors import UsageError
from controller.profile import Profile

Factory = Callable[[str, Profile, Clock], Backend]


def _sim_seed(uri: str) -> int | None:
    """The seed of ``sim:SEED`` (None for plain ``sim``: the profile's); BackendError(BAD_URI) otherwise."""
    _, _, rest = uri.partition(":")
    if not rest:
        return None
    if not rest.strip().isdigit():  # numpy's generators take no negative seed
        raise BackendError(
            BackendResult.BAD_URI,
            "open_backend()",
            f"{uri!r}: the seed must be an integer, 0 or more",
            "e.g. sim or sim:7",
        )
    return int(rest)


def _open_sim(uri: str, profile: Profile, clock: Clock) -> Backend:
    """``sim`` (seed from the profile) or ``sim:SEED`` (an integer seed)."""
    seed = _sim_seed(uri)
    if seed is None:
        return SimBackend(profile.backend.sim, clock, uri=uri)
    return SimBackend(profile.backend.sim, clock, uri=uri, seed=seed)


def _check_tello(uri: str, profile: Profile) -> None:
    from controller.backends.tello import parse_tello_uri

    parse_tello_uri(uri)


def _check_ros(uri: str, profile: Profile) -> None:
    from controller.backends.ros import parse_namespace  # parses names only; rospy is not loaded

    parse_namespace(uri, profile.backend.ros)


def _open_tello(uri: str, profile: Profile, clock: Clock) -> Backend:
    """``tello`` (192.168.10.1:8889), ``tello:HOST``, ``tello:HOST:PORT`` (PORT: the drone's command port)."""
    from controller.backends.tello import open_tello  # djitellopy (and PyAV) load only when a Tello is wanted

    return open_tello(uri, profile, clock)


def _open_ros(uri: str, profile: Profile, clock: Clock) -> Backend:
    """``ros`` (the profile's namespace) or ``ros:NAMESPACE``: a robot behind ROS 1 topics (docs/ros.md)."""
    from controller.backends.ros import open_ros  # rospy loads only when ROS is wanted

    return open_ros(uri, profile, clock)


FACTORIES: dict[str, Factory] = {
    "sim": _open_sim,
    "tello": _open_tello,
    "ros": _open_ros,
}


# Each scheme's URI check without opening anything (``profile check`` parses the profile's URI).
CHECKS: dict[str, Callable[[str, Profile], object]] = {
    "sim": lambda uri, profile: _sim_seed(uri),
    "tello": _check_tello,
    "ros": _check_ros,
}


def open_backend(uri: str, profile: Profile, clock: Clock) -> Backend:
    """The backend that owns ``uri`` (its scheme is the part before the first ':')."""
    return FACTORIES[_scheme(uri)](uri, profile, clock)


def check_uri(uri: str, profile: Profile) -> None:
    """BackendError(BAD_URI) naming the problem when no backend could open ``uri``; opens nothing."""
    CHECKS[_scheme(uri)](uri, profile)


def check_chosen_uri(uri: str, profile: Profile, where: str) -> None:
    """``check_uri``, its refusal a UsageError naming ``where`` the URI was given (``--backend``, or the
    profile's ``FILE: backend.uri``): a typo is found before a camera or a model is opened, and where to fix it."""
    try:
        check_uri(uri, profile)
    except BackendError as exc:
        raise UsageError(f"{where}: {exc.message}", exc.hint) from None


def scheme_of(uri: str) -> str:
    """A backend URI's scheme as every reader of it takes it: before the first ':', stripped, lower case ("SIM:3"
    is the simulator's, as its factory takes it)."""
    return uri.partition(":")[0].strip().lower()


def _scheme(uri: str) -> str:
    scheme = scheme_of(uri)
    if scheme not in FACTORIES:
        raise BackendError(
            BackendResult.BAD_URI,
            "open_backend()",
            f"no backend owns {uri!r}",
            "known: " + ", ".join(sorted(FACTORIES)) + " (e.g. sim, sim:7, tello:192.168.10.1, ros:tello)",
        )
    return scheme
