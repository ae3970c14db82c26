"""What a handpilot file is by its content: the ``format`` it names, or a flight log's tick line.

At the bottom of the layers so that every reader of a user's file (a profile, a recording, a JSON file) can say
what it was given instead, without reaching up into the readers of those other files.
"""

from __future__ import annotations

import json
from typing import Any

RECORDING_FORMAT = "handpilot-recording"  # a hand recording's (perception/recording.py), which report tells apart


def handpilot_kind(data: Any) -> str | None:
    """The ``format`` a handpilot file names (``handpilot-trajectory``, ...), or None for anything else."""
    kind = data.get("format") if isinstance(data, dict) else None
    return kind if isinstance(kind, str) and kind.startswith("handpilot-") else None


def is_tick_record(data: Any) -> bool:
    """One line of a flight log (docs/flight-log.md): a JSON object with its tick's ``t_s`` and ``state``."""
    return isinstance(data, dict) and "t_s" in data and "state" in data


def another_handpilot_file(data: Any) -> str | None:
    """What a parsed file (or a JSON-lines file's first line) is when it is another handpilot file, else None."""
    if kind := handpilot_kind(data):
        return f"a {kind} file"
    if is_tick_record(data):
        return "a flight log (read it with `handpilot report`)"
    return None


def another_handpilot_text(text: str) -> str | None:
    """What a file's text is when it is another handpilot file (a plan, a trajectory, a recording, a flight log),
    else None: read as one JSON document, or as a JSON-lines file by its first line."""
    for candidate in (text, text.partition("\n")[0]):
        try:
            data = json.loads(candidate)
        except json.JSONDecodeError:
            continue
        if what := another_handpilot_file(data):
            return what
    return None
