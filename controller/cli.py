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


# --- wiring ----------------------------------------------------------------------------------------

_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction[_Parser]], None]] = [
    _add_profile,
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
