"""Benchmarks judge: each compares its figures with its goals and exits 1 when one is missed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"


def _run_trajectory_timing(goal: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, str(BENCH / "trajectory.py"), "--only", "timing", "--quick", "--goal", goal]
    return subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)


def test_that_a_bench_with_an_impossible_goal_exits_1_and_says_which() -> None:
    missed = _run_trajectory_timing("smooth_and_diagnose_60s_ms=0.000001")
    assert missed.returncode == 1, missed.stdout + missed.stderr
    assert "MISSED goal smooth_and_diagnose_60s_ms" in missed.stderr
    met = _run_trajectory_timing("smooth_and_diagnose_60s_ms=1e9")
    assert met.returncode == 0, met.stdout + met.stderr
    assert "1 of 1 goals met" in met.stdout


def test_that_a_goal_naming_nothing_measured_is_a_miss_not_a_silent_pass() -> None:
    typo = _run_trajectory_timing("smooth_and_diagnose_ms=1e9")
    assert typo.returncode == 1 and "names nothing this run measured" in typo.stderr


def test_that_a_bench_part_without_goals_says_so_and_exits_0_but_a_goal_given_to_it_is_a_miss() -> None:
    command = [sys.executable, str(BENCH / "trajectory.py"), "--only", "smoothers", "--quick"]
    tables = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert tables.returncode == 0, tables.stdout + tables.stderr
    assert "| shape | noise |" in tables.stdout and "trajectory: tables only, no goals in this run" in tables.stdout
    goal = subprocess.run(
        [*command, "--goal", "smooth_and_diagnose_60s_ms=1e9"], capture_output=True, text=True, timeout=300, check=False
    )
    assert goal.returncode == 1 and "names nothing this run measured" in goal.stderr


def test_that_a_run_expecting_goals_that_judged_none_exits_1_and_says_so() -> None:
    script = (
        "import sys; sys.path.insert(0, sys.argv[1]); import goals; raise SystemExit(goals.Judge('demo').verdict())"
    )
    judged = subprocess.run(
        [sys.executable, "-c", script, str(BENCH)], capture_output=True, text=True, timeout=60, check=False
    )
    assert judged.returncode == 1 and "demo: no goal was measured, nothing judged" in judged.stdout


def test_that_every_bench_script_judges_its_goals() -> None:
    scripts = sorted(p for p in BENCH.glob("*.py") if p.name != "goals.py")
    assert len(scripts) >= 8
    for script in scripts:
        text = script.read_text(encoding="utf-8")
        assert "judge.verdict()" in text and "add_goal_arguments(parser)" in text, f"{script.name} does not judge"


def test_that_a_bench_without_the_shared_data_stops_with_exit_2_and_says_why(tmp_path: Path) -> None:
    # goals.py beside the benches, with the shared data's folder moved to one that does not exist
    script = (
        "import sys; sys.path.insert(0, sys.argv[1]); from pathlib import Path; import goals;"
        "goals.shared_data_missing = lambda: f'{Path(sys.argv[2])} not found'; goals.stop_without_shared_data('demo')"
    )
    stopped = subprocess.run(
        [sys.executable, "-c", script, str(BENCH), str(tmp_path / "absent")],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert stopped.returncode == 2, stopped.stderr
    assert "demo:" in stopped.stderr and "absent not found; nothing to measure" in stopped.stderr
