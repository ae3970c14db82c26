"""Errors a user can act on: the CLI prints them as one clear message, never a traceback."""

from __future__ import annotations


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
