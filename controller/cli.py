"""The ``handpilot`` command: parse arguments, call one function, print. No logic lives here.

Each subcommand has an ``_add_<name>`` that declares its arguments and a ``_cmd_<name>`` that calls
into the package and prints. Errors a user can act on (HandpilotError) print as one message and
exit with their code (2 for bad usage, input or profile); nothing prints a traceback unless
HANDPILOT_DEBUG=1 is set.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from controller.errors import HandpilotError, ProfileError, UsageError

Handler = Callable[[argparse.Namespace], int]


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line error (its own default) and never a traceback."""


def _print_json(obj: Any) -> None:
    print(json.dumps(obj, separators=(", ", ": "), allow_nan=False), flush=True)


# --- profile ---------------------------------------------------------------------------------------


def _add_profile(sub: argparse._SubParsersAction[_Parser]) -> None:
    parser = sub.add_parser("profile", help="check flight profiles")
    profile_sub = parser.add_subparsers(dest="profile_command", required=True, parser_class=_Parser)
    check = profile_sub.add_parser("check", help="validate a profile and print a one-screen summary")
    check.add_argument("file", help="the YAML profile, e.g. config/default.yaml")
    check.set_defaults(handler=_cmd_profile_check)


def _cmd_profile_check(args: argparse.Namespace) -> int:
    from controller.profile import load_profile, profile_summary

    try:
        profile = load_profile(args.file)
    except ProfileError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return 2
    print(profile_summary(profile, args.file))
    return 0


# --- perception: setup ----------------------------------------------------------------------------


def _add_setup(sub: argparse._SubParsersAction[_Parser]) -> None:
    parser = sub.add_parser("setup", help="provision the hand landmarker model into the cache (once, then offline)")
    parser.add_argument("--force", action="store_true", help="rebuild the cached model even if it is sound")
    parser.add_argument("--wheel", metavar="FILE", help="build from a local mediapipe 0.10.21 wheel (no download)")
    parser.set_defaults(handler=_cmd_setup)


def _cmd_setup(args: argparse.Namespace) -> int:
    from pathlib import Path

    from controller.perception.model import provision_model

    wheel = Path(args.wheel) if args.wheel else None
    if wheel is not None and not wheel.is_file():
        raise UsageError(f"{wheel}: no such wheel file", "give the path of mediapipe-0.10.21-*.whl")
    print(f"hand landmarker model: {provision_model(force=args.force, wheel=wheel)}")
    return 0


# --- run and demo ----------------------------------------------------------------------------------


def _add_run(sub: argparse._SubParsersAction[_Parser]) -> None:
    parser = sub.add_parser(
        "run",
        help="the headless daemon: watch a hand and fly",
        description="Watch one hand and fly the drone it commands. Ctrl-C lands and exits; a second Ctrl-C "
        "stops the motors. Exit codes: 0 normal end, 3 ended by a failsafe after landing safely, "
        "2 bad usage or profile, 1 anything else.",
    )
    parser.add_argument("--profile", default=None, help="flight profile YAML (default: config/default.yaml)")
    parser.add_argument(
        "--source", required=True, help="webcam:N, video:PATH, replay:RECORDING, or a video/image/recording path"
    )
    parser.add_argument("--backend", default=None, help="sim or tello[:HOST[:PORT]] (default: the profile's)")
    parser.add_argument("--record", type=Path, default=None, help="write the hand frames seen to DIR/recording.jsonl")
    parser.add_argument("--log", type=Path, default=None, help="write the flight log to DIR/flight.jsonl")
    parser.add_argument("--json-summary", action="store_true", help="print a JSON summary as the last line")
    parser.add_argument(
        "--clock",
        choices=("auto", "real", "simulated"),
        default="auto",
        help="auto: simulated time for a replay flown in the simulator (faster than real time, exact), else real",
    )
    parser.add_argument("--max-duration-s", type=float, default=None, help="end the run after this long on the ground")
    parser.add_argument("--status", choices=("auto", "on", "off"), default="auto", help="the live status line")
    parser.set_defaults(handler=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from controller.flight.run import run_command

    summary = run_command(
        profile_path=args.profile,
        source=args.source,
        backend_uri=args.backend,
        record_dir=args.record,
        log_dir=args.log,
        clock_kind=args.clock,
        max_duration_s=args.max_duration_s,
        status=args.status,
    )
    if args.json_summary:
        _print_json(summary.as_json())
    return summary.exit_code


def _add_demo(sub: argparse._SubParsersAction[_Parser]) -> None:
    parser = sub.add_parser(
        "demo",
        help="the whole pipeline with a synthetic hand and a simulated Tello (no camera, no drone)",
    )
    parser.add_argument("--out", type=Path, default=Path("demo-output"), help="output folder (default: ./demo-output/)")
    parser.add_argument("--profile", default=None, help="flight profile YAML (default: config/default.yaml)")
    parser.set_defaults(handler=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from controller.flight.demo import run_demo
    from controller.profile import load_profile

    result = run_demo(load_profile(args.profile), args.out)
    s = result.summary
    rmse = "n/a" if result.tracking_rmse_m is None else f"{result.tracking_rmse_m * 100:.1f} cm"
    print(
        "\n".join(
            [
                f"handpilot demo: {' -> '.join(s.states_visited)}  ({s.exit_reason}, landed: {s.landed})",
                f"  flight      {result.flown_duration_s:.1f} s simulated, {s.ticks} ticks at 20 Hz",
                f"  path        drawn {result.drawn_length_m:.2f} m, flown {result.flown_length_m:.2f} m",
                f"  max speed   {result.max_speed_mps:.2f} m/s",
                f"  tracking    rmse {rmse} (flown against the plan)",
                f"  wrote       {result.log_path}, {result.plot_path}, {result.recording_path}",
            ]
        )
    )
    return s.exit_code


# --- wiring ----------------------------------------------------------------------------------------

_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction[_Parser]], None]] = [
    _add_profile,
    _add_setup,
    _add_run,
    _add_demo,
]


def build_parser() -> _Parser:
    parser = _Parser(
        prog="handpilot",
        description="Direct a drone with a bare hand: gestures and drawn paths from a webcam.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except ProfileError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return exc.exit_code
    except HandpilotError as exc:
        print(f"handpilot {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("handpilot: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # the last line of defence: a message, not a traceback
        if os.environ.get("HANDPILOT_DEBUG"):
            raise
        print(
            f"handpilot {args.command}: internal error: {type(exc).__name__}: {exc}\n"
            "  hint: this is a bug; rerun with HANDPILOT_DEBUG=1 for the traceback and report it",
            file=sys.stderr,
        )
        return 1


__all__ = ["UsageError", "build_parser", "main"]
