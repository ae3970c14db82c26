"""Benchmark: whole scripted interactions of the synthetic hand, flown by the daemon in the simulator.

    uv run python tools/bench/interactions.py                       # the 48 of issue 17 (~5 min on 2 cores)
    uv run python tools/bench/interactions.py --seeds 2 --no-fly    # the gesture reading alone, seconds
    uv run python tools/bench/interactions.py --hand-variation 0.15 # hands that are not the model hand

Each interaction is `handpilot synth --script full` (appear, draw with an open palm, OK, relax, OK,
lower): 6 shapes x 8 seeds, hand size 0.85 / 1.0 / 1.15 by seed (seed mod 3), 1.5 px noise, 3%
dropouts, each seed's own relaxed hand (controller/hands/hand_vocabulary.py). Measured per interaction:

- gestures: the frames of the `relax` phase (and the transitions around it) named a pose at the
  reader's ``min_confidence``, and every command the profile's GestureReader starts outside the
  scripted gestures' own phases (a `stop` from a relaxed hand cancels the plan);
- flight (unless --no-fly): the recording replayed through `handpilot run --backend sim:SEED` (simulated
  clock), SEED the run's own simulator seed derived from its shape and seed
  (`controller.sim.interaction.simulator_seed`, printed per run), so the 48 flights meet 48 drift draws, not one:
  it must visit executing and land normally ("flight complete"); the spread of the tracking error is printed.

Goals (judged, exit 1 on a miss; tools/bench/goals.py): every interaction flies and lands; no command
starts from a relaxed hand. Also `--script stop` runs (palm, close into a fist, open, relax): stop must
start within the reader's hold time (+ 0.15 s) of the fist being formed, and nothing else may start.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import NotRequired, TypedDict

from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.flight.run import run_command
from controller.gestures.reader import GestureReader
from controller.messages import Command, Pose
from controller.perception.camera import CameraModel
from controller.profile import GesturesProfile, Profile, load_profile
from controller.sim.interaction import simulator_seed
from controller.sim.synthetic_hand import SHAPES, Script, SynthResult, shape_path, synthesize, write_synthetic
from controller.trajectory.hand_reader import HandReader

HAND_SCALES = (0.85, 1.0, 1.15)
CAMERA = CameraModel.from_fov(640, 480, 60.0)
RELAXED_PHASES = ("relax", "to_ok_confirm", "closing", "opening", "lower")
Started = tuple[float, str, str]  # a command the reader started: (t_s, command, the script's phase then)


class Flown(TypedDict):
    """One interaction's replay through the daemon, as its run summary tells it."""

    landed: bool
    exit_reason: str
    states: list[str]
    failsafe_reason: str
    tracking_rmse_m: float | None


class Interaction(TypedDict):
    """One interaction's figures (a row of ``--json``); the flight's only when it was flown."""

    shape: str
    seed: int
    hand_scale: float
    relaxed_frames: int
    relaxed_named: int
    commands: list[Started]
    stray_commands: list[Started]
    landed: NotRequired[bool]
    exit_reason: NotRequired[str]
    states: NotRequired[list[str]]
    failsafe_reason: NotRequired[str]
    tracking_rmse_m: NotRequired[float | None]
    sim_seed: NotRequired[int]


def make(shape: str, seed: int, script: Script, noise_px: float, dropout: float, variation: float) -> SynthResult:
    t_s, path_m = shape_path(shape)
    return synthesize(t_s, path_m, script=script, camera=CAMERA, hand_scale=HAND_SCALES[seed % 3],
                      noise_px=noise_px, dropout=dropout, seed=seed, hand_variation=variation)  # fmt: skip


def read_gestures(result: SynthResult, gestures: GesturesProfile) -> tuple[int, int, list[Started]]:
    """(frames in relaxed phases, of those named a pose at min_confidence, commands started: (t_s, command, phase))."""
    reader, hand_reader = GestureReader(gestures), HandReader(Profile(gestures=gestures))
    relaxed = named = 0
    started: list[Started] = []
    tick_s = 0.05
    frames = iter(result.frames)
    frame = next(frames, None)
    latest = None
    t = 0.0
    while frame is not None or t <= result.truth_t_s[-1]:
        while frame is not None and frame.t_s <= t + 1e-9:
            latest = hand_reader(frame, CAMERA)
            phase = next((n for n, a, b in result.phases if a <= frame.t_s < b), "gone")
            if phase in RELAXED_PHASES and latest.pose is not None:
                relaxed += 1
                named += latest.pose.pose != Pose.NONE and latest.pose.confidence >= gestures.min_confidence
            frame = next(frames, None)
        reading = reader.update(t, latest)
        if reading.command_started and reading.command is not None:
            phase = next((n for n, a, b in result.phases if a <= t < b), "gone")
            started.append((round(t, 3), reading.command.value, phase))
        t += tick_s
        if frame is None and t > result.truth_t_s[-1]:
            break
    return relaxed, named, started


def fly(result: SynthResult, folder: Path, sim_seed: int) -> Flown:
    recording = write_synthetic(result, folder / "rec.jsonl", folder / "truth.csv", CAMERA)
    summary = run_command(profile_path=None, source=f"replay:{recording}", backend_uri=f"sim:{sim_seed}",
                          record_dir=None, log_dir=folder / "log", status="off")  # fmt: skip
    return {"landed": summary.landed, "exit_reason": summary.exit_reason, "states": list(summary.states_visited),
            "failsafe_reason": summary.failsafe_reason, "tracking_rmse_m": summary.tracking_rmse_m}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=8, help="seeds per shape (default 8)")
    parser.add_argument("--noise-px", type=float, default=1.5)
    parser.add_argument("--dropout", type=float, default=0.03)
    parser.add_argument("--hand-variation", type=float, default=0.0, help="relative spread of the hands' builds")
    parser.add_argument(
        "--no-fly", action="store_true", help="read the gestures only; do not replay through the daemon"
    )
    parser.add_argument("--json", type=Path, default=None, help="also write every interaction's figures here")
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("interactions", args.goal)
    gestures = load_profile(None).gestures
    rows: list[Interaction] = []
    failures: list[str] = []
    started_s = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="handpilot-interactions-") as tmp:
        for shape in SHAPES:
            for seed in range(args.seeds):
                result = make(shape, seed, "full", args.noise_px, args.dropout, args.hand_variation)
                relaxed, named, started = read_gestures(result, gestures)
                stray = [s for s in started if s[2] in RELAXED_PHASES]
                row: Interaction = {"shape": shape, "seed": seed, "hand_scale": HAND_SCALES[seed % 3],
                                    "relaxed_frames": relaxed, "relaxed_named": named,
                                    "commands": started, "stray_commands": stray}  # fmt: skip
                if stray:
                    failures.append(f"{shape} seed {seed}: {stray} from a relaxed hand")
                if not args.no_fly:
                    folder = Path(tmp) / f"{shape}-{seed}"
                    folder.mkdir()
                    sim_seed = simulator_seed(shape, seed)
                    flown = fly(result, folder, sim_seed)
                    row = {**row, **flown, "sim_seed": sim_seed}
                    if not (
                        flown["landed"] and flown["exit_reason"] == "flight complete" and "executing" in flown["states"]
                    ):
                        failures.append(f"{shape} seed {seed} (sim:{sim_seed}): {flown['exit_reason']} "
                                        f"{flown['failsafe_reason']} (states {flown['states']})")  # fmt: skip
                rows.append(row)
                rmse = row.get("tracking_rmse_m")
                flown_text = "" if args.no_fly else (
                    f", sim:{row['sim_seed']}, {row['exit_reason']}, landed {row['landed']}, tracking rmse "
                    + ("-" if rmse is None else f"{100 * rmse:.2f} cm")
                )  # fmt: skip
                print(f"{shape:8s} seed {seed} size {HAND_SCALES[seed % 3]:.2f}: relaxed frames named {named}/{relaxed}, "
                      f"commands {[c for _, c, _ in started]}{flown_text}", flush=True)  # fmt: skip
        stops = []
        for shape in SHAPES:
            for seed in range(args.seeds):
                result = make(shape, seed, "stop", args.noise_px, args.dropout, args.hand_variation)
                _, named, started = read_gestures(result, gestures)
                fist_start = next(a for n, a, _ in result.phases if n == "fist")
                stop = [t for t, c, _ in started if c == Command.STOP.value]
                delay = stop[0] - fist_start if stop else None
                other = [s for s in started if s[1] not in (Command.STOP.value, Command.DETECT.value)]
                stops.append(delay)
                if delay is None or delay > gestures.hold_s + 0.15 or other:
                    failures.append(f"stop script {shape} seed {seed}: stop after {delay} s, other commands {other}")
    elapsed_s = time.perf_counter() - started_s
    total_named = sum(r["relaxed_named"] for r in rows)
    total_relaxed = sum(r["relaxed_frames"] for r in rows)
    print()
    print(f"{len(rows)} interactions, {elapsed_s:.0f} s")
    print(f"relaxed/transition frames named a pose at confidence >= {gestures.min_confidence}: "
          f"{total_named}/{total_relaxed} ({total_named / max(total_relaxed, 1):.3f})")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    for failure in failures:
        print(f"missed: {failure}")
    judge.at_most("commands_from_a_relaxed_hand", sum(len(r["stray_commands"]) for r in rows), 0)
    if not args.no_fly:
        reasons = Counter(r["exit_reason"] for r in rows)
        flew = sum(1 for r in rows if r["landed"] and r["exit_reason"] == "flight complete")
        print(f"exit reasons: {dict(reasons)}")
        spread = sorted(rmse for r in rows if (rmse := r.get("tracking_rmse_m")) is not None)
        if spread:
            print(f"tracking rmse over {len(spread)} flights, each on its own simulator seed: min "
                  f"{100 * spread[0]:.2f}, median {100 * statistics.median(spread):.2f}, max {100 * spread[-1]:.2f} cm "
                  f"(stdev {100 * statistics.pstdev(spread):.2f} cm)")  # fmt: skip
        judge.at_least("interactions_flown_and_landed", flew, len(rows))
    delays = [d for d in stops if d is not None]
    if delays:
        print(f"stop script: stop started in {len(delays)}/{len(stops)}, {min(delays):.2f}-{max(delays):.2f} s "
              f"after the fist formed (hold_s {gestures.hold_s})")  # fmt: skip
    judge.at_least("stop_scripts_stopped", len(delays), len(stops))
    judge.at_most("stop_delay_max_s", max(delays, default=float("inf")), gestures.hold_s + 0.15, " s")
    judge.at_most("stop_scripts_with_other_commands", sum(1 for f in failures if "other commands [(" in f), 0)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
