"""A command's JSON summary, as a test reads it: the last line the command printed on standard output."""

from __future__ import annotations

import json
from typing import Any

TAIL_CHARS = 2000  # how much of each stream a failed read shows


def last_json(stdout: str | bytes, stderr: str | bytes = "") -> dict[str, Any]:
    """The JSON object on the last non-blank line of ``stdout`` (``--json``, ``--json-summary``); when there is none,
    or that line is not a JSON object, an assertion that shows the tail of ``stdout`` and of ``stderr`` (what the
    command said instead). ``last_json(*capsys.readouterr())`` reads a command run in the test's process."""
    out = stdout.decode(errors="replace") if isinstance(stdout, bytes) else stdout
    err = stderr.decode(errors="replace") if isinstance(stderr, bytes) else stderr
    lines = [line for line in out.splitlines() if line.strip()]
    found: object = None
    if lines:
        try:
            found = json.loads(lines[-1])
        except json.JSONDecodeError:
            found = None
    assert isinstance(found, dict), (
        f"no JSON object on the last line of standard output\n"
        f"--- stdout (tail) ---\n{out[-TAIL_CHARS:]}\n--- stderr (tail) ---\n{err[-TAIL_CHARS:]}"
    )
    return found
