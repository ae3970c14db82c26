"""The suite's own helpers (tests/helpers) do what the tests rely on."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest
from children import reaped, signalled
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


def test_that_a_child_left_by_a_failing_assert_is_killed_and_reaped() -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"], stdout=subprocess.PIPE)
    with pytest.raises(AssertionError), reaped(child):
        raise AssertionError("a check failed while the child ran")
    assert child.returncode is not None and child.stdout is not None and child.stdout.closed  # reaped, pipes closed


def test_that_signalled_returns_what_the_child_said_and_kills_one_that_ignores_the_signal() -> None:
    hears = "import signal, sys, time\nsignal.signal(signal.SIGTERM, lambda *_: sys.exit(print('bye') or 0))\n"
    deaf = "import signal, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
    for script, code, said in ((hears, 0, "bye\n"), (deaf, -signal.SIGKILL, "")):
        argv = [sys.executable, "-c", script + "print('ready', flush=True)\ntime.sleep(600)\n"]
        child = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        with reaped(child):
            assert child.stdout is not None and child.stdout.readline() == "ready\n"
            out, _ = signalled(child, signal.SIGTERM, timeout_s=5.0)
        assert child.returncode == code and out == said, (child.returncode, out)
