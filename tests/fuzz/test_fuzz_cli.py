"""Fuzz the commands as a careless user would: broken profiles, recordings, plans and arguments.

Every generated case is broken on purpose, so each must end with exit 2 and a message that says what
is wrong, never a traceback or an "internal error", and never by writing over an input. Cases come from
a fixed seed (HANDPILOT_FUZZ_SEED) inside a time budget per family (HANDPILOT_FUZZ_BUDGET_S), so the
suite stays near a minute in CI; a failure prints the case to reproduce it.
"""

from __future__ import annotations

import json
import os
import random
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml

from controller.cli import main
from controller.profile import DEFAULT_PROFILE_PATH

BUDGET_S = float(os.environ.get("HANDPILOT_FUZZ_BUDGET_S", "8"))
SEED = int(os.environ.get("HANDPILOT_FUZZ_SEED", "13"))


def run_cli(argv: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Exit code and standard error of ``handpilot ARGV`` run in-process."""
    capfd.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    return code, capfd.readouterr().err


def assert_refused(code: int, err: str, case: object) -> None:
    assert code == 2, f"exit {code} for {case!r}: {err[-800:]}"
    assert err.strip(), f"no message for {case!r}"
    assert "Traceback" not in err and "internal error" not in err, f"{case!r}: {err[-800:]}"


def cases(seed_offset: int) -> Iterator[random.Random]:
    """One seeded generator per case until the family's time budget is spent (at least 20 cases)."""
    deadline_s = time.monotonic() + BUDGET_S
    count = 0
    while count < 20 or time.monotonic() < deadline_s:
        yield random.Random(SEED * 1000 + seed_offset * 100_000 + count)
        count += 1


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A good recording, trajectory and plan to break (made once by the commands themselves)."""
    out = tmp_path_factory.mktemp("fuzz")
    rec, traj, plan = out / "rec.jsonl", out / "traj.json", out / "plan.json"
    assert (
        main(["synth", "--shape", "line", "--duration-s", "2", "--out", str(rec), "--truth", str(out / "t.csv")]) == 0
    )
    assert main(["trajectory", str(rec), "--drawing-frames", "all", "--out", str(traj)]) == 0
    assert main(["plan", str(traj), "--out", str(plan)]) == 0
    return {"recording": rec, "trajectory": traj, "plan": plan}


# --- profiles -------------------------------------------------------------------------------------


def _leaves(node: object, path: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*path, str(key)))
    elif path:
        yield path


def broken_profile(rng: random.Random) -> tuple[str, str]:
    """A profile text that is wrong in one way, and what the way is."""
    data = yaml.safe_load(DEFAULT_PROFILE_PATH.read_text())
    leaf = rng.choice(list(_leaves(data)))
    kind = rng.choice(["nan", "inf", "mapping", "unknown-key", "duplicate-key", "alias-loop", "alias-bomb", "huge"])
    node = data
    for part in leaf[:-1]:
        node = node[part]
    if kind in ("nan", "inf", "mapping", "huge"):
        node[leaf[-1]] = {"nan": float("nan"), "inf": float("-inf"), "mapping": {"x": 1}, "huge": 10**30}[kind]
        if kind == "huge" and leaf[-1] in ("seed", "name", "description", "uri", "model_path"):
            node[leaf[-1]] = float("nan")  # an integer seed or a string has no upper bound: break it another way
        return yaml.safe_dump(data), f"{kind} at {'.'.join(leaf)}"
    text = yaml.safe_dump(data)
    if kind == "unknown-key":
        return text + f"{rng.choice(['safety', 'limits', 'camera'])}_typo: 1\n", kind
    if kind == "duplicate-key":
        return text + "name: again\n", kind
    if kind == "alias-loop":
        return text + "extra: &a [*a]\n", kind
    levels = "".join(
        f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9) if i else '1, 2, 3, 4, 5, 6, 7, 8, 9'}]\n" for i in range(6)
    )
    return text + levels, kind


def test_that_every_broken_profile_is_refused_with_a_message(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    for rng in cases(1):
        text, case = broken_profile(rng)
        path = tmp_path / "p.yaml"
        path.write_text(text)
        assert_refused(*run_cli(["profile", "check", str(path)], capfd), case)


# --- recordings -----------------------------------------------------------------------------------


def broken_recording(rng: random.Random, good: list[str]) -> tuple[list[str], int, str]:
    """The lines of a recording damaged at one line (not the last), the line number, and how."""
    lines = list(good)
    with_hand = [i for i in range(2, len(lines) - 1) if '"image"' in lines[i]]
    at = rng.choice(with_hand)
    kind = rng.choice(["garbage", "nul", "nan", "count", "one-point", "huge", "score", "order", "key", "type"])
    frame = json.loads(lines[at])
    hand = frame["hands"][0]
    if kind == "garbage":
        lines[at] = "".join(rng.choice('{}[]:,"abc\\') for _ in range(rng.randint(1, 80))) + "\n"
    elif kind == "nul":
        lines[at] = "\x00" * rng.randint(1, 60) + "\n"
    else:
        if kind == "nan":
            hand["image"][rng.randrange(21)][rng.randrange(3)] = float("nan")
        elif kind == "count":
            hand["image"] = hand["image"][: rng.choice([0, 1, 20])] + (
                [[0.1, 0.1, 0.0]] * 2 if rng.random() < 0.3 else []
            )
        elif kind == "one-point":
            hand["image"] = [[rng.random(), rng.random(), 0.0]] * 21
        elif kind == "huge":
            hand["image"][rng.randrange(21)][rng.randrange(2)] = rng.choice([1e308, -1e12, 1e6])
        elif kind == "score":
            hand["score"] = rng.choice([-0.5, 1.5, 1e9])
        elif kind == "order":
            frame["t_s"] = json.loads(lines[1])["t_s"] - 1.0
        elif kind == "key":
            del frame[rng.choice(["t_s", "frame"])]
        elif kind == "type":
            frame["t_s"] = rng.choice(["soon", None, [1]])
        lines[at] = json.dumps(frame) + "\n"
    return lines, at + 1, kind


def test_that_every_damaged_recording_is_refused_naming_the_line(
    files: dict[str, Path], tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    good = files["recording"].read_text().splitlines(keepends=True)
    for rng in cases(2):
        lines, number, case = broken_recording(rng, good)
        path = tmp_path / "r.jsonl"
        path.write_text("".join(lines))
        command = rng.choice([["trajectory", str(path)], ["classify", str(path)]])
        code, err = run_cli(command, capfd)
        assert_refused(code, err, (case, number, command[0]))
        assert f"line {number}" in err, (case, number, err[-500:])


def test_that_a_torn_last_line_is_dropped_with_a_warning_in_every_command(
    files: dict[str, Path], tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    good = files["recording"].read_text()
    path = tmp_path / "torn.jsonl"
    for rng in cases(3):
        cut = rng.randint(len(good) - len(good.splitlines()[-1]), len(good) - 2)  # inside the last line
        path.write_text(good[:cut])
        command = rng.choice([["trajectory", str(path), "--drawing-frames", "all"], ["classify", str(path)]])
        code, err = run_cli(command, capfd)
        assert code == 0 and "a torn last line" in err and "Traceback" not in err, (cut, command[0], err[-500:])


# --- plans ----------------------------------------------------------------------------------------


def broken_plan(rng: random.Random, good: dict[str, object]) -> tuple[dict[str, object], str]:
    plan = json.loads(json.dumps(good))
    kind = rng.choice(["nan", "jump", "dt", "missing", "huge", "format", "shape", "outside"])
    positions = plan["position_m"]
    assert isinstance(positions, list)
    at = rng.randrange(1, len(positions) - 1)
    if kind == "nan":
        positions[at][rng.randrange(3)] = float("nan")
    elif kind == "jump":
        positions[at] = [p + rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.8) for p in positions[at]]
    elif kind == "dt":
        plan["dt_s"] = rng.choice([0.0, -0.05, 0.033, 1e9])
    elif kind == "missing":
        del plan[rng.choice(["position_m", "velocity_mps", "dt_s", "t_s"])]
    elif kind == "huge":
        positions[at][0] = 1e308
    elif kind == "format":
        plan["version"] = 99
    elif kind == "shape":
        positions[at] = positions[at][:2]
    else:
        for row in positions[at:]:
            row[2] += 5.0
    return plan, kind


def test_that_every_broken_plan_is_refused_before_anything_flies(
    files: dict[str, Path], tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    good = json.loads(files["plan"].read_text())
    for rng in cases(4):
        plan, case = broken_plan(rng, good)
        path = tmp_path / "plan.json"
        path.write_text(json.dumps(plan))
        before = path.read_bytes()
        code, err = run_cli(["fly", str(path), "--json"], capfd)
        assert_refused(code, err, case)
        assert path.read_bytes() == before


# --- arguments ------------------------------------------------------------------------------------

BAD_NUMBERS = ["nan", "-1", "1e999", "", "x", "0x", "--", "1,5", "-inf"]


def broken_arguments(rng: random.Random, files: dict[str, Path], tmp: Path) -> list[str]:
    """A command line with at least one thing wrong: a missing input, a bad number, a clash of files."""
    missing = str(tmp / f"missing-{rng.randrange(10**6)}.json")
    bad = rng.choice(BAD_NUMBERS)
    rec, traj, plan = (str(files[k]) for k in ("recording", "trajectory", "plan"))
    choices: list[Callable[[], list[str]]] = [
        lambda: ["plan", missing, "--out", str(tmp / "o.json")],
        lambda: ["plan", traj, "--out", traj],
        lambda: ["plan", traj, "--out", str(tmp / "o.json"), "--profile", missing],
        lambda: ["fly", missing],
        lambda: ["fly", plan, "--backend", rng.choice(["", "drone", "sim:x", "tello:host:99999"])],
        lambda: ["fly", plan, "--plot", plan],
        lambda: ["trajectory", missing],
        lambda: ["trajectory", rec, "--hand-size-scale", bad if bad not in ("", "--") else "-1"],
        lambda: ["trajectory", rec, "--out", str(tmp / "s.json"), "--plot", str(tmp / "s.json")],
        lambda: ["synth", "--shape", "circle", "--out", str(tmp / "r.jsonl"), "--truth", str(tmp / "r.jsonl")],
        lambda: [
            "synth",
            "--shape",
            "circle",
            "--out",
            str(tmp / "r.jsonl"),
            "--truth",
            str(tmp / "t.csv"),
            "--fov-deg",
            rng.choice(["0", "500", "nan"]),
        ],
        lambda: ["synth", "--shape", rng.choice(["hexagon", ""]), "--out", str(tmp / "r.jsonl"), "--truth", "t.csv"],
        lambda: ["run", "--source", f"replay:{missing}", "--backend", "sim", "--json-summary"],
        lambda: ["run", "--source", f"replay:{rec}", "--backend", "", "--json-summary"],
        lambda: ["run", "--source", f"replay:{rec}", "--max-duration-s", bad],
        lambda: ["run", "--source", f"replay:{rec}", "--record", rec],
        lambda: ["mock-tello", "--port", rng.choice(["99999", "0", "-5", "x"])],
        lambda: ["classify", missing],
        lambda: ["gestures", "train", missing, "--out", str(tmp / "m.json")],
        lambda: ["profile", "check", missing],
        lambda: ["calibrate-hand", missing],
        lambda: [rng.choice(["plan", "fly", "trajectory", "synth", "classify"]), "--no-such-flag"],
    ]
    return rng.choice(choices)()


def test_that_every_broken_command_line_is_refused_with_a_message(
    files: dict[str, Path], tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    protected = {path: path.read_bytes() for path in files.values()}
    for rng in cases(5):
        argv = broken_arguments(rng, files, tmp_path)
        assert_refused(*run_cli(argv, capfd), argv)
    for path, content in protected.items():
        assert path.read_bytes() == content, f"{path} was written over"
