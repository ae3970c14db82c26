"""The one rule for outputs (errors.check_outputs): no output is an input or another output, however it is spelled."""

from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path

import pytest

from controller.errors import UsageError, check_outputs, open_record


def test_that_an_output_over_an_input_is_refused_by_path_symlink_and_hard_link(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text("{}")
    (tmp_path / "link.json").symlink_to(plan)
    os.link(plan, tmp_path / "hard.png")
    spellings = [plan, tmp_path / "sub" / ".." / "plan.json", tmp_path / "link.json", tmp_path / "hard.png"]
    (tmp_path / "sub").mkdir()
    for spelling in spellings:
        with pytest.raises(UsageError, match="is the plan being read: writing there would destroy it"):
            check_outputs({"plan": plan}, {"--plot": spelling})
    assert plan.read_text() == "{}"


def test_that_two_outputs_on_one_file_are_refused_even_before_it_exists(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="--error-plot and --plot are the same file"):
        check_outputs({"plan": tmp_path / "p.json"}, {"--plot": tmp_path / "a.png", "--error-plot": tmp_path / "a.png"})
    assert not (tmp_path / "a.png").exists()


def test_that_distinct_files_and_missing_options_pass(tmp_path: Path) -> None:
    check_outputs({"plan": tmp_path / "p.json", "--profile": None}, {"--plot": tmp_path / "a.png", "--out": None})


def test_that_a_record_sent_to_dev_null_is_written_there_not_refused(tmp_path: Path) -> None:
    """`--record` to /dev/null (or a link to it): a device takes no truncation (EINVAL), and needs none."""
    link = tmp_path / "nothing.jsonl"
    link.symlink_to(os.devnull)
    with open_record(link, "give another path") as record:
        record.write("{}\n")


def _no_locks(monkeypatch: pytest.MonkeyPatch) -> None:
    """A file system without locks (an NFS mount without lockd): flock fails with ENOLCK."""

    def flock(fd: int, operation: int) -> None:
        raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))

    monkeypatch.setattr(fcntl, "flock", flock)


def test_that_a_record_replaced_on_a_file_system_without_locks_is_truncated_not_left_with_the_old_tail(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ENOLCK skipped the truncation with the lock: `synth --force` over a longer recording left its tail (92 lines,
    then "line 33: damaged frame")."""
    _no_locks(monkeypatch)
    record = tmp_path / "rec.jsonl"
    record.write_text("old line\n" * 50)
    with open_record(record, "give another path", replace=True) as file:
        file.write("new\n")
    assert record.read_text() == "new\n"


def test_that_a_record_holding_data_is_refused_unless_the_caller_said_it_may_be_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run whose first frame came after another run had closed the same --record truncated that one unsaid."""
    record = tmp_path / "rec.jsonl"
    record.write_text("another run's\n")
    for locks in (True, False):
        if not locks:
            _no_locks(monkeypatch)
        with pytest.raises(UsageError, match="already holds data, written since this run started") as caught:
            open_record(record, "give this run a --record folder of its own")
        assert caught.value.hint == "give this run a --record folder of its own"
        assert record.read_text() == "another run's\n"
    with open_record(tmp_path / "empty.jsonl", "give another path") as file:  # an empty one is this run's to write
        file.write("{}\n")
