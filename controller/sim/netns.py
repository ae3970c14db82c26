"""A laptop and a drone in two private network namespaces, joined by a veth pair, as on the Tello's Wi-Fi.

The drone's namespace holds 192.168.10.1 (where the mock Tello listens on 8889, as a real drone does),
the laptop's 192.168.10.2; an unmodified ``djitellopy.Tello()`` in the laptop's namespace reaches it
with its defaults. Names carry a tag (the pid and a counter) so parallel runs never collide, and
both namespaces (with their veth ends) are deleted on exit: nothing touches the host's network and
no packet can leave the pair. Needs root and ``ip netns``; ``netns_unavailable()`` says why not.

``drones=N`` makes N drones, each in a namespace of its own as each real drone is its own device (192.168.10.1,
then 192.168.10.11, .12, ...), all on one bridge in the laptop's namespace, as several drones on one Wi-Fi (a
``TelloSwarm``).

``link_down()`` / ``link_up()`` take the laptop's interface down and up (``ip link set DEV down``): sends
then fail with "Network is unreachable" and nothing arrives, as when the laptop drops off the Wi-Fi.
``route=False`` makes a laptop with no route to the drone at all.
"""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
from collections.abc import Sequence
from types import TracebackType

DRONE_IP = "192.168.10.1"
LAPTOP_IP = "192.168.10.2"
MORE_DRONES_IP_BASE = 10  # drone i > 0 is at 192.168.10.(10 + i)
_COUNTER = itertools.count()


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def netns_unavailable() -> str | None:
    """Why namespaces cannot be made here (None: they can)."""
    if os.geteuid() != 0:
        return "needs root to make network namespaces"
    if shutil.which("ip") is None:
        return "needs the `ip` command (iproute2)"
    probe = f"hp-probe-{os.getpid()}-{next(_COUNTER)}"
    try:
        _ip("netns", "add", probe)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        return f"`ip netns add` failed: {getattr(exc, 'stderr', b'') or exc}"
    subprocess.run(["ip", "netns", "del", probe], check=False, capture_output=True, timeout=10)
    return None


class DroneLink:
    """Two namespaces and the veth pair between them; a context manager that removes them all."""

    def __init__(self, *, route: bool = True, drones: int = 1) -> None:
        tag = f"{os.getpid() % 100000}x{next(_COUNTER)}"
        self.drone_ns, self.laptop_ns = f"hp-drone-{tag}", f"hp-laptop-{tag}"
        self.drone_if, self.laptop_if = f"hpd{tag}", f"hpl{tag}"
        self.route = route
        self.drone_nss = [self.drone_ns, *(f"hp-drone{i}-{tag}" for i in range(1, drones))]
        self.drone_ips = [DRONE_IP, *(f"192.168.10.{MORE_DRONES_IP_BASE + i}" for i in range(1, drones))]
        if drones > 1:
            self.laptop_if = f"hpb{tag}"  # the bridge the drones' links join

    def __enter__(self) -> DroneLink:
        try:
            for ns in (*self.drone_nss, self.laptop_ns):
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            if len(self.drone_nss) > 1:
                self._bridge()
            elif self.route:
                _ip("link", "add", self.drone_if, "type", "veth", "peer", "name", self.laptop_if)
                _ip("link", "set", self.drone_if, "netns", self.drone_ns)
                _ip("link", "set", self.laptop_if, "netns", self.laptop_ns)
                for ns, dev, address in ((self.drone_ns, self.drone_if, DRONE_IP),
                                         (self.laptop_ns, self.laptop_if, LAPTOP_IP)):  # fmt: skip
                    _ip("-n", ns, "addr", "add", f"{address}/24", "dev", dev)
                    _ip("-n", ns, "link", "set", dev, "up")
        except BaseException:
            self.close()
            raise
        return self

    def _bridge(self) -> None:
        """Each drone's veth pair, its laptop end on one bridge holding the laptop's address."""
        _ip("-n", self.laptop_ns, "link", "add", self.laptop_if, "type", "bridge")
        _ip("-n", self.laptop_ns, "addr", "add", f"{LAPTOP_IP}/24", "dev", self.laptop_if)
        _ip("-n", self.laptop_ns, "link", "set", self.laptop_if, "up")
        for i, (ns, address) in enumerate(zip(self.drone_nss, self.drone_ips, strict=True)):
            drone_if, laptop_end = f"{self.drone_if}d{i}", f"{self.drone_if}l{i}"
            _ip("link", "add", drone_if, "type", "veth", "peer", "name", laptop_end)
            _ip("link", "set", drone_if, "netns", ns)
            _ip("link", "set", laptop_end, "netns", self.laptop_ns)
            _ip("-n", ns, "addr", "add", f"{address}/24", "dev", drone_if)
            _ip("-n", ns, "link", "set", drone_if, "up")
            _ip("-n", self.laptop_ns, "link", "set", laptop_end, "master", self.laptop_if)
            _ip("-n", self.laptop_ns, "link", "set", laptop_end, "up")

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        for ns in (*self.drone_nss, self.laptop_ns):  # deleting a namespace deletes its end of the veth pair
            subprocess.run(["ip", "netns", "del", ns], check=False, capture_output=True, timeout=10)

    def in_drone(self, argv: Sequence[str], drone: int = 0) -> list[str]:
        """``argv`` run inside a drone's namespace (the first drone's unless told)."""
        return ["ip", "netns", "exec", self.drone_nss[drone], *argv]

    def in_laptop(self, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside the laptop's namespace."""
        return ["ip", "netns", "exec", self.laptop_ns, *argv]

    def link_down(self) -> None:
        """The laptop's interface goes down: no route, nothing in or out (Wi-Fi lost)."""
        _ip("-n", self.laptop_ns, "link", "set", self.laptop_if, "down")

    def link_up(self) -> None:
        """The interface comes back (its address and route with it)."""
        _ip("-n", self.laptop_ns, "link", "set", self.laptop_if, "up")
