"""Errors a user can act on: the CLI prints them as one clear message, never a traceback."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import sys
from pathlib import Path
from stat import S_ISREG
from typing import IO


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


PROFILE_HINT = "docs/profile-schema.md gives every key with its type, unit and range; fix each line above"
PROFILE_FILE_HINT = "give the path of a YAML profile, such as config/default.yaml (leave --profile out to use that one)"


class ProfileError(UsageError):
    """A flight profile that does not load; ``problems`` holds one line per error, ``hint`` says where to look
    (``PROFILE_FILE_HINT`` when there is no profile to fix: a file not found, a folder, a picture)."""

    def __init__(self, problems: list[str], hint: str = PROFILE_HINT) -> None:
        super().__init__("\n".join(problems), hint)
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
        folder = Path(str(path)).parent
        if exc.filename and Path(exc.filename) != Path(str(path)):
            reason = f"its folder {exc.filename} cannot be created"
        elif folder.is_dir():
            reason = f"{folder} takes no new files"  # /proc, /sys: the folder is there, a file cannot be made
        else:
            reason = f"its folder {folder} cannot be created"
    elif isinstance(exc, (FileExistsError, NotADirectoryError)):
        reason = f"{exc.filename or path} is a file where a folder is needed"
    else:
        reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return UsageError(f"cannot write {path}: {reason}", "free some space on that disk, or give a path on another")
    return UsageError(f"cannot write {path}: {reason}", "give a path in a folder you can write to")


def check_writable(outputs: dict[str, PathLike | None]) -> None:
    """Every output can be written: checked before work that cannot be taken back (a flight) rather than after.

    A missing folder is made; a path that does not exist yet is created and removed again (the one sure test);
    one that exists must be a writable file; a symbolic link is the file it names (written through, dangling or
    not). UsageError (exit 2) naming the first that cannot be written.
    """
    for path in outputs.values():
        if path is None or str(path) == "":
            continue
        given = Path(path).expanduser()
        target = Path(os.path.realpath(given)) if given.is_symlink() else given
        if target.is_symlink():  # links in a loop: they name no file
            raise output_error(given, OSError(errno.ELOOP, os.strerror(errno.ELOOP)))
        try:
            if target.is_dir():
                raise IsADirectoryError(str(target))
            target.parent.mkdir(parents=True, exist_ok=True)
            if target.exists():
                with target.open("a"):  # opened for writing, nothing written
                    pass
            else:
                target.touch(exist_ok=False)
                target.unlink()
        except OSError as exc:
            raise output_error(target, exc) from None


def warn_on_stderr(message: str) -> None:
    """Where a damaged file's warnings go by default (a torn last line dropped): one line on standard error."""
    with contextlib.suppress(OSError):
        print(f"handpilot: warning: {message}", file=sys.stderr, flush=True)


PathLike = str | Path


def check_outputs(inputs: dict[str, PathLike | None], outputs: dict[str, PathLike | None]) -> None:
    """The one rule for a command's files: no output may be an input or another output of the same command.

    ``inputs`` and ``outputs`` map a label the user knows (``"--plot"``, ``"the plan"``) to a path (None:
    not given). Paths are compared resolved (relative, ``..``, symlinks) and, for files that exist, by
    device and inode (hard links). Call it before anything is written: the UsageError is exit 2.
    """
    seen: dict[object, tuple[str, bool]] = {}  # identity -> (label, is an input)
    for label, path in inputs.items():
        for key in _identities(path):
            seen.setdefault(key, (f"the {label} file" if label.startswith("-") else f"the {label}", True))
    for label, path in outputs.items():
        keys = _identities(path)
        clash = next((seen[key] for key in keys if key in seen), None)
        if clash is not None:
            other, is_input = clash
            problem = (
                f"{label} {path} is {other} being read: writing there would destroy it"
                if is_input
                else f"{label} and {other} are the same file {path}: one would overwrite the other"
            )
            raise UsageError(problem, "give every output its own path, apart from the inputs")
        for key in keys:
            seen[key] = (label, False)


def refuse_to_replace(target: PathLike, what: str, hint: str) -> None:
    """Nothing recorded is lost: an output that exists and holds data stops the command before it writes.

    The rule for recordings, flight logs and traces (README, "Files a command writes"): UsageError, exit 2.
    """
    file = Path(target)
    if file.is_file() and file.stat().st_size > 0:
        raise UsageError(f"{file} already holds {what}", hint)


def open_record(target: PathLike, hint: str, replace: bool = False) -> IO[str]:
    """A record (a flight log, a recording) opened to write from its start, by this run alone while it is open.

    Two runs given the same ``--log`` or ``--record`` both passed ``refuse_to_replace`` when they started, before
    either had written, and then wrote one file: a run's record was lost. An exclusive lock (flock, held while the
    file is open, let go when the process ends however it ends) refuses the second: UsageError, exit 2. A regular
    file that holds data is refused too (another run wrote and closed it since this one's check), unless the caller
    said it may be replaced (``replace``: ``synth --force``); then it is truncated, locks or not.
    """
    file = Path(target)
    try:
        fd = os.open(file, os.O_WRONLY | os.O_CREAT, 0o666)  # (not truncated before the lock is ours)
    except OSError as exc:
        raise output_error(file, exc) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise UsageError(f"{file} is being written by another run right now", hint) from None
    except OSError:
        pass  # a file system without locks (ENOLCK): written unlocked
    try:
        held = os.fstat(fd)
        holds_data = S_ISREG(held.st_mode) and held.st_size > 0  # (a device such as /dev/null takes no truncation)
        if holds_data and replace:
            os.ftruncate(fd, 0)
    except OSError as exc:
        os.close(fd)
        raise output_error(file, exc) from None
    if holds_data and not replace:
        os.close(fd)
        raise UsageError(f"{file} already holds data, written since this run started (by another run?)", hint)
    return open(fd, "w", encoding="utf-8")


def discard_unwritten(file: IO[str], path: PathLike) -> bool:
    """Close a record this run made and wrote nothing to, removing it first (while its lock is still held, so no
    other run has begun to write it): a run that ended before its first frame or tick leaves no 0-byte file that
    ``trajectory`` or ``report`` would refuse. Only a regular file still empty and still the one open here is
    removed; True if it was. The caller knows the run made it (it did not exist before the run opened it)."""
    target = Path(path)
    removed = False
    try:
        file.flush()
        held, there = os.fstat(file.fileno()), os.lstat(target)
        if S_ISREG(held.st_mode) and held.st_size == 0 and (held.st_dev, held.st_ino) == (there.st_dev, there.st_ino):
            target.unlink()
            removed = True
    except OSError:
        pass  # (gone already, or its folder unwritable now: left as it is)
    finally:
        with contextlib.suppress(OSError):
            file.close()
    return removed


def refuse_to_replace_another_kind(target: PathLike, signature: bytes, kind: str) -> None:
    """A computed output is written over, but only a file of its own kind: one that exists, holds data and does not
    start with ``signature`` (a flight log, a recording or a plan named by mistake) stops the command (exit 2)."""
    file = Path(target)
    if not file.is_file() or file.stat().st_size == 0:
        return
    try:
        with file.open("rb") as existing:
            head = existing.read(len(signature))
    except OSError:
        return  # unreadable: writing will say why
    if head != signature:
        raise UsageError(
            f"{file} holds something other than {kind}: writing there would destroy it",
            "give the output a new path, or move that file away",
        )


def _identities(path: PathLike | None) -> list[object]:
    """What makes two paths the same file: the resolved path, and (dev, inode) when it exists."""
    if path is None or str(path) == "":
        return []
    file = Path(path).expanduser()
    keys: list[object] = [Path(os.path.realpath(file))]  # (not resolve(): links in a loop raise RuntimeError)
    try:
        stat = file.stat()
        if file.is_file():
            keys.append((stat.st_dev, stat.st_ino))
    except OSError:
        pass
    return keys


# How the binary files a user may give by mistake begin (a picture for a plan, a video for a recording)
BINARY_SIGNATURES = (
    (b"\x89PNG", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"),
    (b"PK\x03\x04", "a zip archive (a .task model is one)"),
    (b"\x1aE\xdf\xa3", "a Matroska or WebM video"),
    (b"RIFF", "a RIFF file (an AVI video, a WAV sound)"),
)


def binary_kind(path: PathLike, named_only: bool = False) -> str | None:
    """What a file that is not text is, as far as its first bytes tell ("a PNG image", "binary data"); None for a
    text file (UTF-8 with no NUL in its first 4 KiB) or one that cannot be read (reading it will say why).
    ``named_only``: only a kind its signature names (a damaged text file may hold stray bytes: not "binary")."""
    try:
        with Path(path).open("rb") as file:
            head = file.read(4096)
    except OSError:
        return None
    named = next((kind for signature, kind in BINARY_SIGNATURES if head.startswith(signature)), None)
    if named is None and head[4:8] == b"ftyp":
        named = "an MP4 or MOV video"
    if named is not None or named_only:
        return named
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 3:  # not a character cut at the 4 KiB boundary
            return "binary data"
    return "binary data" if b"\x00" in head else None


def not_text(path: PathLike) -> str:
    """The reason a file read as UTF-8 text failed to decode: what it is instead, for its message."""
    return f"it is {binary_kind(path) or 'binary data'}, not text"


def unreadable(path: PathLike, exc: Exception) -> str:
    """Why reading ``path`` as text failed, in a user's words: what a binary file is (``not_text``: "it is a PNG
    image, not text", not the codec's "can't decode byte 0x89 in position 0"), else the error's own."""
    return not_text(path) if isinstance(exc, UnicodeDecodeError) else str(exc)
