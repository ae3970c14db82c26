"""The suite's own helpers (tests/helpers) do what the tests rely on."""

from __future__ import annotations

import pytest
from command_json import last_json


def test_that_last_json_reads_the_last_line_and_names_both_streams_when_there_is_none() -> None:
    assert last_json('a line\n{"exit_code": 0}\n\n', "") == {"exit_code": 0}
    assert last_json(b'{"a": 1}\n{"exit_code": 3}\n') == {"exit_code": 3}
    with pytest.raises(AssertionError) as refused:
        last_json("handpilot run: flight complete\n", "Traceback ...\nValueError: boom\n")
    message = str(refused.value)
    assert "no JSON object on the last line" in message and "flight complete" in message and "boom" in message
    with pytest.raises(AssertionError):
        last_json("[1, 2]\n")  # JSON, but not the summary's object
