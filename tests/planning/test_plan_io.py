"""PLAN.json files round-trip and bad ones fail with a clear message."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from planning_paths import shape
from users import NOBODY, as_nobody

from controller.errors import UsageError
from controller.messages import FlightPlan
from controller.planning.plan_io import load_plan, plan_to_json, save_plan
from controller.planning.planner import make_plan
from controller.profile import Profile


def test_that_a_plan_round_trips_through_its_file(tmp_path: Path) -> None:
    plan = make_plan(shape("star"), Profile())
    save_plan(tmp_path / "plan.json", plan)
    again = load_plan(tmp_path / "plan.json")
    assert again.dt_s == plan.dt_s and again.notes == plan.notes and again.scale == pytest.approx(plan.scale)
    for name in ("t_s", "position_m", "velocity_mps", "acceleration_mps2"):
        assert np.allclose(getattr(again, name), getattr(plan, name), atol=1e-6)


def test_that_a_missing_or_foreign_file_is_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="not found"):
        load_plan(tmp_path / "missing.json")
    (tmp_path / "other.json").write_text('{"format": "handpilot-trajectory"}')
    with pytest.raises(UsageError, match="not a handpilot flight plan: it is a handpilot-trajectory file"):
        load_plan(tmp_path / "other.json")  # the step before: the hint says how to make the plan from it
    (tmp_path / "mission.plan").write_text('{"fileType": "Plan", "groundStation": "QGroundControl", "version": 1}')
    with pytest.raises(UsageError, match="a file of another tool"):
        load_plan(tmp_path / "mission.plan")


def test_that_unevenly_spaced_samples_are_refused(tmp_path: Path) -> None:
    data = plan_to_json(make_plan(shape("line"), Profile()))
    data["t_s"][3] += 0.02
    (tmp_path / "plan.json").write_text(json.dumps(data))
    with pytest.raises(UsageError, match="dt_s"):
        load_plan(tmp_path / "plan.json")


def test_that_a_plan_in_a_frame_handpilot_does_not_fly_is_refused(tmp_path: Path) -> None:
    """A "camera" plan was flown as the drone's axes (right, forward, up): another path than the one drawn."""
    data = plan_to_json(make_plan(shape("line"), Profile()))
    for frame in ("camera", "Drone", None, 3):
        data["frame"] = frame
        (tmp_path / "plan.json").write_text(json.dumps(data))
        with pytest.raises(UsageError, match=f"a flight plan in frame {frame!r}; handpilot flies plans in the 'drone'"):
            load_plan(tmp_path / "plan.json")
    del data["frame"]  # a hand-made plan that says none is in the one frame plans are in
    (tmp_path / "plan.json").write_text(json.dumps(data))
    assert len(load_plan(tmp_path / "plan.json").t_s) == len(data["t_s"])


_WRITE_ON_A_FULL_DISK = """
import resource, signal, sys
from controller.errors import UsageError
from controller.messages import FlightPlan
from controller.planning.plan_io import load_plan, save_plan
plan = load_plan(sys.argv[2])
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG), as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (16384, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
try:
    save_plan(sys.argv[1], plan)
except UsageError as exc:
    print(exc)
"""


def test_that_a_plan_whose_write_fails_leaves_the_old_file_or_none_never_a_cut_one(tmp_path: Path) -> None:
    """After a full disk the run's plan-1.json was left empty (and a plan written over was lost): now the plan goes
    to a temporary file beside it, renamed over it once whole. Run in a process of its own (its file size limit)."""
    source = tmp_path / "source.json"
    save_plan(source, make_plan(shape("star"), Profile()))
    assert source.stat().st_size > 16384
    old = tmp_path / "old.json"
    save_plan(old, make_plan(shape("line", size_m=0.1, duration_s=1.0), Profile()))
    before = old.read_bytes()
    for target in (tmp_path / "log" / "plan-1.json", old):
        done = subprocess.run([sys.executable, "-c", _WRITE_ON_A_FULL_DISK, str(target), str(source)],
                              capture_output=True, text=True, timeout=120, check=True)  # fmt: skip
        assert f"cannot write {target}: File too large" in done.stdout, done
    assert not (tmp_path / "log" / "plan-1.json").exists() and old.read_bytes() == before
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["log", "old.json", "source.json"]  # no temporary left


def test_that_a_plan_written_over_keeps_its_mode_and_one_through_a_link_replaces_the_file(tmp_path: Path) -> None:
    plan = make_plan(shape("line"), Profile())
    target = tmp_path / "plan.json"
    save_plan(target, plan)
    target.chmod(0o640)
    (tmp_path / "link.json").symlink_to(target)
    save_plan(tmp_path / "link.json", plan)
    assert (tmp_path / "link.json").is_symlink() and target.stat().st_mode & 0o777 == 0o640
    assert len(load_plan(tmp_path / "link.json").t_s) == len(plan.t_s)


def _small_plan() -> FlightPlan:
    return make_plan(shape("line", size_m=0.1, duration_s=1.0), Profile())


def test_that_a_plan_over_a_read_only_file_is_refused_and_one_in_a_read_only_folder_written_in_place() -> None:
    """The atomic write renamed over a 0444 file (an open for writing refuses it) and refused a writable file in a
    folder the user cannot write (an open writes it): now both as before. Tried by a user other than root (nobody,
    when the tests run as root), in a folder tree that user can enter."""
    plan = _small_plan()
    with tempfile.TemporaryDirectory() as top:
        os.chmod(top, 0o755)
        own, locked = Path(top) / "own", Path(top) / "locked"
        for folder in (own, locked):
            folder.mkdir(mode=0o755)
            save_plan(folder / "plan.json", plan)
            if os.geteuid() == 0:
                os.chown(folder / "plan.json", NOBODY, NOBODY)
        if os.geteuid() == 0:
            os.chown(own, NOBODY, NOBODY)
        (own / "plan.json").chmod(0o444)
        locked.chmod(0o555)
        before = (own / "plan.json").read_bytes()
        other = make_plan(shape("line", size_m=0.2, duration_s=1.0), Profile())

        def save(target: Path) -> str:
            try:
                save_plan(target, other)
            except UsageError as exc:
                return str(exc)
            return "written"

        try:
            seen = as_nobody(lambda: f"{save(own / 'plan.json')}|{save(locked / 'plan.json')}")
            refused, in_place = seen.split("|")
            assert refused.startswith(f"cannot write {own / 'plan.json'}: Permission denied"), seen
            assert (own / "plan.json").read_bytes() == before and not (own / "plan.json").is_symlink()
            assert in_place == "written", seen
            assert np.allclose(load_plan(locked / "plan.json").position_m, other.position_m, atol=1e-5)
            assert sorted(p.name for p in Path(top).rglob("*")) == ["locked", "own", "plan.json", "plan.json"]
        finally:
            locked.chmod(0o755)


def test_that_links_in_a_loop_are_refused_and_a_dangling_link_into_a_missing_folder_is_written_through(
    tmp_path: Path,
) -> None:
    plan = _small_plan()
    (tmp_path / "a.json").symlink_to(tmp_path / "b.json")
    (tmp_path / "b.json").symlink_to(tmp_path / "a.json")
    with pytest.raises(UsageError, match="Too many levels of symbolic links"):
        save_plan(tmp_path / "a.json", plan)
    assert (tmp_path / "a.json").is_symlink() and (tmp_path / "b.json").is_symlink()
    (tmp_path / "link.json").symlink_to(tmp_path / "missing" / "plan.json")
    save_plan(tmp_path / "link.json", plan)
    assert (tmp_path / "link.json").is_symlink() and (tmp_path / "missing" / "plan.json").is_file()


def test_that_a_plan_with_a_name_near_the_length_limit_is_written(tmp_path: Path) -> None:
    """The temporary file's name was the target's with more added: over 255 bytes for a long one."""
    target = tmp_path / ("p" * 245 + ".json")
    save_plan(target, _small_plan())
    assert len(load_plan(target).t_s) > 0 and [p.name for p in tmp_path.iterdir()] == [target.name]


def test_that_a_plan_whose_times_do_not_start_at_0_is_refused_by_load_and_by_verify(tmp_path: Path) -> None:
    from controller.planning.planner import verify_plan
    from controller.planning.volume import PlanRefused

    plan = make_plan(shape("line"), Profile())
    data = plan_to_json(plan)
    data["t_s"] = [t + 3.0 for t in data["t_s"]]
    (tmp_path / "plan.json").write_text(json.dumps(data))
    with pytest.raises(UsageError, match=r"t_s must start at 0 \(it starts at 3 s\)"):
        load_plan(tmp_path / "plan.json")
    late = FlightPlan(plan.dt_s, plan.t_s + 3.0, plan.position_m, plan.velocity_mps, plan.acceleration_mps2)
    with pytest.raises(PlanRefused, match="t_s must start at 0"):
        verify_plan(late, Profile())
