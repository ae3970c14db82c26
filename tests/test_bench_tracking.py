"""The tracking bench flies the drift it is told to, and judges its rmse goals only on the default drift."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import planning  # noqa: E402  (tools/bench/planning.py, beside goals.py)
import tracking  # noqa: E402
from goals import Judge  # noqa: E402

from controller.planning.estimator import flight_estimator  # noqa: E402
from controller.planning.planner import make_plan  # noqa: E402
from controller.profile import Profile  # noqa: E402


def _mean_rmse_cm(printed: str) -> float:
    found = re.search(r"mean rmse ([0-9.]+) cm", printed)
    assert found, printed
    return float(found.group(1))


def test_that_a_moved_drift_reaches_the_flights_and_leaves_only_the_safety_goals_to_judge(
    capsys: pytest.CaptureFixture[str],
) -> None:
    plans = {"line": make_plan(planning.shape_trajectory("line"), Profile())}
    default, moved = Judge("tracking"), Judge("tracking")
    tracking.bench_drift(plans, Profile(), [1], 1, default)
    default_cm = _mean_rmse_cm(capsys.readouterr().out)
    tripled = tracking._with_sim(Profile(), drift_mps=0.006)  # the same draw, three times the size
    tracking.bench_drift(plans, tripled, [1], 1, moved)
    moved_cm = _mean_rmse_cm(capsys.readouterr().out)
    assert moved_cm > default_cm + 0.3
    assert {v.name for v in default.verdicts} == {
        "drift_mean_rmse_cm", "drift_worst_rmse_cm", "drift_aim_past_limits", "drift_violations_and_breaches",
        "drift_failsafes"
    }  # fmt: skip
    assert {v.name for v in moved.verdicts} == {
        "drift_aim_past_limits", "drift_violations_and_breaches", "drift_failsafes"
    }  # fmt: skip


@pytest.mark.parametrize(
    ("flag", "value"),
    [("--drift-mps", "-0.001"), ("--drift-time-constant-s", "0"), ("--drift-bias-mps", "-1"), ("--seeds", "0"),
     ("--jobs", "0"), ("--deadband-mps", "-0.01"), ("--deadband-mps", "0.5")],
)  # fmt: skip
def test_that_a_bad_flag_is_named_before_anything_flies(
    flag: str, value: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "argv", ["tracking.py", "--only", "drift", flag, value])
    with pytest.raises(SystemExit) as stopped:
        tracking.main()
    assert stopped.value.code == 2
    error = capsys.readouterr().err
    assert f"{flag}:" in error and "Traceback" not in error


def test_that_the_mismatch_part_s_flights_without_the_estimate_learn_no_drift_and_wobble_none() -> None:
    """The same reports (a speed just past a cell's edge: a drift of 4-6 mm/s) move the default filter, and
    leave the one the mismatch part flies "off" at 0."""
    learnt = {}
    for which, profile in (("on", Profile()), ("off", tracking._without_drift_estimate(Profile()))):
        drift = flight_estimator(profile, np.zeros(3), 0.0).drift
        drift.advance(30.0)  # long airborne: the drift may take any value of its prior
        drift.read([(30.0 + 0.1 * k, (0.046, 0.046), (0.1, 0.1), (0.002, 0.002), "nearest") for k in range(1, 50)])
        learnt[which] = (*drift.drift_mps, *drift.offset_m(35.0))
        assert (profile.control.excitation_max_mps > 0.0) == (which == "on")
    assert min(learnt["on"][:2]) > 0.001
    assert max(abs(value) for value in learnt["off"]) < 1e-5


def test_that_the_drift_prior_in_the_header_names_the_one_std_when_no_sizes_are_weighed() -> None:
    """``control.drift_std_sizes_mps`` empty (the default) is the one std, ``control.drift_std_mps``: the header
    printed "std among  mm/s" for it."""
    profile = Profile()
    control = profile.control
    assert control.drift_std_sizes_mps == () and len(control.drift_time_constant_factors) == 1
    assert tracking._prior_text(profile) == (
        f"the drift filter's prior {control.drift_std_mps:g} m/s, "
        f"{control.drift_time_constant_factors[0] * control.drift_time_constant_s:g} s"
    )
    times = tracking._with_control(profile, drift_time_constant_factors=(0.5, 2.0))
    assert f"std {1000 * control.drift_std_mps:g} mm/s x correlation time among" in tracking._prior_text(times)
    sizes = tracking._with_control(profile, drift_std_sizes_mps=(0.001, 0.004))
    assert "std among 1, 4 mm/s (exponential, mean" in tracking._prior_text(sizes)


def test_that_the_aim_s_shares_are_the_plan_s_own_without_the_wobble_and_count_only_what_passes() -> None:
    """With no wobble the aim is the plan (and the hop), read within every limit; the goal counts each flight of a
    plan whose aim passes one."""
    quiet = tracking._with_control(Profile(), excitation_max_mps=0.0)
    plan = make_plan(planning.shape_trajectory("star"), quiet)
    shares = tracking._aim_shares(plan, quiet)
    assert max(shares) <= 1.0 + tracking.AIM_SLACK and shares[2] > 0.9  # ruckig uses its jerk, within it
    judge = Judge("tracking")
    tracking._judge_aims(judge, "drift", {"star": shares, "past": (0.5, 0.9, 1.2)}, 3)
    (verdict,) = judge.verdicts
    assert (verdict.name, verdict.value) == ("drift_aim_past_limits", 3.0)  # the three flights of the one past
