"""The HIL fault suite's cases: the mock's link faults are flown, and each case says how it must end."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"
if str(TOOLS) not in sys.path:
    sys.path.insert(0, str(TOOLS))

import hil_fault_suite as suite  # noqa: E402  (tools/hil_fault_suite.py)

from controller.sim.faults import parse_fault_spec  # noqa: E402

LINK_KEYS = ("link-delay-ms", "jitter-ms", "stall-every-s", "stall-ms")  # controller/sim/link.py


def _keys(spec: str) -> set[str]:
    return {pair.split("=", 1)[0] for pair in spec.split(",")}


def test_that_every_link_fault_is_flown_alone_and_under_a_frozen_and_a_reversed_drone() -> None:
    for key in ("link-delay-ms", "jitter-ms", "stall-ms"):
        alone = [s for s in suite.FAULT_SPECS if _keys(s) <= {key, "stall-every-s"} and key in _keys(s)]
        assert alone and all(suite.EXPECTED[s] == suite.COMPLETES for s in alone), key
    for drone, caught in (("frozen-after-s", suite.CAUGHT_FROZEN), ("reversed-vgx", suite.CAUGHT_REVERSED)):
        combined = [s for s in suite.FAULT_SPECS if drone in _keys(s) and set(LINK_KEYS) <= _keys(s)]
        assert combined and all(suite.EXPECTED[s] == caught for s in combined), drone


def test_that_every_case_is_a_spec_the_mock_takes_and_has_an_ending() -> None:
    for spec in suite.FAULT_SPECS:
        assert spec in suite.EXPECTED
        if spec not in ("no-route",) and not spec.startswith(suite.LINK_CASES):
            parse_fault_spec(spec)  # a typo would be a usage error, not a silently clean flight


def test_that_an_ending_is_met_only_by_its_exit_code_and_its_words() -> None:
    complete = {"exit_reason": "flight complete", "failsafe_reason": ""}
    frozen = {"exit_reason": "failsafe", "failsafe_reason": "not following commands: 1.00 m/s commanded ..."}
    reversed_vgx = {"exit_reason": "failsafe", "failsafe_reason": "... check the axis convention, velocity_signs"}
    assert suite.COMPLETES.met_by(0, complete) and not suite.COMPLETES.met_by(3, frozen)
    assert suite.CAUGHT_FROZEN.met_by(3, frozen) and not suite.CAUGHT_FROZEN.met_by(3, reversed_vgx)
    assert suite.CAUGHT_REVERSED.met_by(3, reversed_vgx) and suite.CAUGHT_REVERSED.met_by(3, frozen)  # either guard
    assert not suite.CAUGHT_FROZEN.met_by(0, complete) and not suite.CAUGHT_FROZEN.met_by(1, frozen)
    assert not suite.COMPLETES.met_by(0, {})  # no summary at all is no ending


def test_that_a_frozen_drone_is_timed_from_the_mocks_freeze_to_the_guards_first_tick(tmp_path: Path) -> None:
    log = tmp_path / "flight.jsonl"
    rows = [(101.0, []), (101.5, ["battery low (20%)"]), (102.25, ["not following the commands: ...: hovering"])]
    log.write_text("".join(json.dumps({"t_s": t, "safety": {"reasons": r}}) + "\n" for t, r in rows))
    report = {"events": ["3.00 takeoff", "20.50 frozen: rc ignored from now on", "22.00 land"]}
    assert suite.caught_after_s(report, 81.0, log) == pytest.approx(0.75)  # the freeze at 81 + 20.5 = 101.5
    assert suite.caught_after_s({"events": ["3.00 takeoff"]}, 81.0, log) is None  # no freeze: nothing timed
    assert suite.caught_after_s(report, None, log) is None  # no clock to put the two on one line
