"""The one rule for outputs (errors.check_outputs): no output is an input or another output, however it is spelled."""

from __future__ import annotations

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
