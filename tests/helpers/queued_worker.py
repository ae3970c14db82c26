"""A stand-in for the daemon's off-tick thread that runs what is posted only when told: a test decides when the
worker has got to the work (``controller.scheduling.Worker``)."""

from __future__ import annotations

from collections.abc import Callable


class QueuedWorker:
    """Keeps each posted job until ``run_all``, which runs those waiting then (not any they post)."""

    def __init__(self) -> None:
        self.waiting: list[tuple[Callable[..., object], tuple[object, ...]]] = []

    def post(self, fn: Callable[..., object], /, *args: object) -> None:
        self.waiting.append((fn, args))

    def run_all(self) -> None:
        waiting, self.waiting = self.waiting, []
        for fn, args in waiting:
            fn(*args)
