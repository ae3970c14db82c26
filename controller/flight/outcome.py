"""How a command that flies ends when something stops it: every path leaves its mark in the RunSummary.

``handpilot run --json-summary`` and ``handpilot fly --json`` print one JSON object on every exit; this is the
one mapping from what ended them (a stop signal before the loop, a bad profile, plan or input, a failed connect,
a bug) to its ``exit_reason``, ``exit_code`` and ``error`` (the message with its hint).
"""

from __future__ import annotations

import os
from collections.abc import Callable

from controller.errors import HandpilotError, ProfileError
from controller.flight.daemon import EXIT_FAILURE, EXIT_OK, RunSummary
from controller.flight.signals import InterruptCounter, RunInterrupted

CAMERA_STAGE = "starting the drone's camera"
BAD_USAGE = "bad usage"  # the exit_reason of arguments argparse refused (exit 2)
INTERNAL_ERROR_HINT = "this is a bug; rerun with HANDPILOT_DEBUG=1 for the traceback and report it"


def summary_on_every_path(summary: RunSummary, counter: InterruptCounter, body: Callable[[], None]) -> RunSummary:
    """Run ``body`` (the command's work, which fills ``summary``); whatever ends it is written into ``summary``.

    A stop signal before the loop starts ends the command (exit 0: nothing flew); a HandpilotError gives its
    exit code and message; anything else is an internal error (exit 1), raised with HANDPILOT_DEBUG=1. The
    drone is down by then: the daemon's ``with backend`` lands it before an exception leaves the loop.
    """
    try:
        counter.raise_until_loop()
        body()
    except RunInterrupted as exc:  # nothing flew yet: the command just ends
        summary.exit_reason = str(exc)
        summary.exit_code = EXIT_OK
    except ProfileError as exc:
        failed(summary, "bad profile", exc.exit_code, str(exc))
    except HandpilotError as exc:
        failed(summary, _failure_reason(counter.stage), exc.exit_code, str(exc))
    except Exception as exc:
        if os.environ.get("HANDPILOT_DEBUG"):
            raise
        failed(summary, "internal error", EXIT_FAILURE, f"internal error: {type(exc).__name__}: {exc}\n  hint: "
               f"{INTERNAL_ERROR_HINT}")  # fmt: skip
    summary.signals = list(counter.received)
    return summary


def failed(summary: RunSummary, reason: str, exit_code: int, error: str) -> RunSummary:
    """Mark ``summary`` as ended by an error: ``exit_reason``, ``exit_code`` and ``error`` (message and hint)."""
    summary.exit_reason = reason
    summary.exit_code = exit_code
    summary.error = error
    return summary


def _failure_reason(stage: str) -> str:
    """The ``exit_reason`` of an error raised while ``stage``: the connect, the drone's camera, or anything else."""
    if stage.startswith("connecting"):
        return "connect failed"
    if stage == CAMERA_STAGE:
        return "camera refused"
    return "error"
