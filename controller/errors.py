"""Errors a user can act on: the CLI prints them as one clear message, never a traceback."""

from __future__ import annotations

from pathlib import Path


class HandpilotError(Exception):
    """A problem with the user's input or environment; ``hint`` says how to fix it.

    ``exit_code`` is what the CLI exits with: 2 for bad usage, input or profile; 1 otherwise.
    """

    exit_code = 1

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        return f"{self.message}\n  hint: {self.hint}" if self.hint else self.message


class UsageError(HandpilotError):
    """Bad arguments, files or profile: exit code 2."""

    exit_code = 2


class ProfileError(UsageError):
    """A flight profile that does not load; ``problems`` holds one line per error."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


class RecordingError(UsageError):
    """A recording file that cannot be read past some line; what came before is still valid."""

    def __init__(self, message: str, hint: str | None = None, line_number: int | None = None) -> None:
        super().__init__(message, hint)
        self.line_number = line_number


def output_error(path: object, exc: OSError) -> UsageError:
    """The UsageError for an output ``path`` that cannot be created or written (exit 2)."""
    if isinstance(exc, IsADirectoryError):
        reason = "it is a folder, not a file"
    elif isinstance(exc, FileNotFoundError):
        reason = f"its folder {exc.filename or path} cannot be created"
    elif isinstance(exc, (FileExistsError, NotADirectoryError)):
        reason = f"{exc.filename or path} is a file where a folder is needed"
    else:
        reason = exc.strerror or str(exc)
    return UsageError(f"cannot write {path}: {reason}", "give a path in a folder you can write to")


def refuse_to_overwrite(output: str | Path | None, source: str | Path | None, what: str) -> None:
    """UsageError when writing ``output`` would replace ``source``, the ``what`` being read (exit 2)."""
    if output is None or source is None or not Path(output).is_file() or not Path(source).is_file():
        return
    if Path(output).samefile(source):
        raise UsageError(
            f"{output} is the {what} being read: writing there would destroy it", "give another output path"
        )
