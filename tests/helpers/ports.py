"""A free UDP port for a mock Tello or a client socket in a test."""

from __future__ import annotations

import socket


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody holds on ``host`` right now (never 8889/8890, djitellopy's)."""
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind((host, 0))
            port = int(sock.getsockname()[1])
        if port not in (8889, 8890):
            return port
