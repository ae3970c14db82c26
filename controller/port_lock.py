"""One holder of the Tello's UDP ports (8889 commands, 8890 state) per machine: a file lock between processes.

djitellopy binds ("", 8889) and ("", 8890) on every address and never lets go while its process lives, and
a mock Tello standing in for a drone binds 8889 too, so two of them in one network namespace collide (the
second cannot bind, or steals the first one's state packets). Whatever binds those ports in this repository
(the Tello backend's ``connect``, the mock at port 8889, the HIL tests and the fault suite around each
flight) holds ``tello_ports`` first. It is an ``fcntl.flock`` on a file named after the network namespace
(the ports' own scope: flights in namespaces of their own never wait for each other), so it serialises
separate processes and pytest runs alike, and the kernel drops it when its holder exits, even killed: a
file a killed holder left never blocks. A waiter says who holds it; a wait that times out is an error naming
the holder.

The file lives in /run/lock (or /var/lock) where that folder is open to every user as /tmp is (mode 1777: Debian,
Ubuntu), else in /tmp (``lock_folder``); never in the per-user or per-session TMPDIR. /run/lock is the one both a
systemd service with ``PrivateTmp=yes`` and a login with a private /tmp (pam_namespace) share with everybody
else; /tmp is theirs alone there. The folder is chosen by its mode, not by whether this process may write in it,
so root and every other user choose the same one (root could write in a 0755 /run/lock, Fedora's, where no one
else can): two users, a root and a non-root run, or two shells with different TMPDIRs all hold the same file, as
the ports are the same.

A holder's child processes (the flight a test or the suite starts) run under their parent's lock: the
holder names itself in ``HANDPILOT_TELLO_PORTS_HELD`` for them.

Every user's processes share the file (the ports are the machine's, not a user's): it is made readable and
writable by all (mode 0666 whatever the umask) and an existing one is opened without ``O_CREAT`` (which
``fs.protected_regular`` refuses on another user's file in /tmp); one another user left without write access
(made by an older version) is locked read-only, which excludes as well. A holder that can removes the file as
it lets go, still holding it, and a taker that finds the path no longer naming the file it locked starts
over: no lock file is left behind, and no two holders ever hold files of the same name.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import pwd
import stat
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from controller.errors import HandpilotError, warn_on_stderr

TELLO_COMMAND_PORT = 8889  # the drone listens here; djitellopy binds it (and 8890, state) on every address
TELLO_STATE_PORT = 8890  # the drone's state comes here; djitellopy binds it in a thread of its own
HELD_ENV = "HANDPILOT_TELLO_PORTS_HELD"  # "NAMESPACE:PID" of the ancestor that holds the lock for its children
POLL_S = 0.2
LOCK_MODE = 0o666  # every user's Tello clients and mocks take the same lock
# Where the lock file may live, best first: the first open to every user (mode 1777) is used; /tmp always is.
LOCK_FOLDERS = (Path("/run/lock"), Path("/var/lock"), Path("/tmp"))
SHARED_FOLDER_MODE = 0o1777  # every user may make files; each removes only their own


class PortsBusy(HandpilotError):
    """Another process held the Tello's UDP ports for the whole wait (exit 1: nothing flew)."""

    exit_code = 1


def network_namespace() -> str:
    """This process's network namespace (``net:[4026531840]``), the scope of its UDP ports; "host" if unknown."""
    try:
        return os.readlink("/proc/self/ns/net")
    except OSError:
        return "host"


def lock_folder(candidates: tuple[Path, ...] = LOCK_FOLDERS) -> Path:
    """The first of ``candidates`` that is a folder every user may make files in (mode 1777), else the last.

    Decided by the folder's mode alone, so every user, root included, decides the same.
    """
    for folder in candidates[:-1]:
        try:
            mode = folder.stat().st_mode
        except OSError:
            continue
        if stat.S_ISDIR(mode) and mode & SHARED_FOLDER_MODE == SHARED_FOLDER_MODE:
            return folder
    return candidates[-1]


def lock_path(namespace: str | None = None) -> Path:
    """The lock file of a network namespace's Tello ports: the same path for every user, TMPDIR and private /tmp."""
    digits = "".join(c for c in (namespace or network_namespace()) if c.isdigit())
    return lock_folder() / f"handpilot-tello-udp-8889.net-{digits or 'host'}.lock"


def _ancestors() -> set[int]:
    """The pids of this process's parent, grandparent, ... (read from /proc; just the parent elsewhere)."""
    found, pid = set(), os.getppid()
    while pid > 1 and pid not in found:
        found.add(pid)
        try:
            stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii")
        except OSError:
            break
        pid = int(stat.rsplit(")", 1)[1].split()[1])
    return found


def held_by_an_ancestor() -> bool:
    """An ancestor in this network namespace holds the lock for its children (a test's or the suite's flight)."""
    namespace, _, pid = os.environ.get(HELD_ENV, "").rpartition(":")
    return namespace == network_namespace() and pid.isdigit() and int(pid) in _ancestors()


def _owner(path: Path) -> str:
    try:
        uid = path.stat().st_uid
    except OSError:
        return "another user"
    try:
        return pwd.getpwuid(uid).pw_name
    except KeyError:
        return f"uid {uid}"


def _open_lock(path: Path) -> tuple[int, bool]:
    """An open descriptor of the lock file (made if missing) and whether this process may write in it.

    Raises HandpilotError naming the file when it can be neither opened nor made (another user's, closed)."""
    nofollow = getattr(os, "O_NOFOLLOW", 0)
    while True:
        try:
            return os.open(path, os.O_RDWR | nofollow), True
        except FileNotFoundError:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL | nofollow, LOCK_MODE)
            except FileExistsError:
                continue  # another process made it meanwhile: open that one
            except OSError as exc:
                raise HandpilotError(
                    f"cannot make the Tello ports' lock {path} ({exc.strerror or exc})",
                    f"{path.parent} must be writable by every user, sticky, as /tmp is (`sudo chmod 1777 "
                    f"{path.parent}`); a systemd unit with ProtectSystem=strict needs ReadWritePaths={path.parent}",
                ) from None
            os.fchmod(fd, LOCK_MODE)  # the umask took bits off: another user's flight must open it too
            return fd, True
        except OSError:
            pass  # not writable for this user (another user's, from an older version): lock it read-only
        try:
            return os.open(path, os.O_RDONLY | nofollow), False  # a read-only descriptor locks as well
        except FileNotFoundError:
            continue  # its holder removed it as it let go: make a new one
        except OSError as exc:
            raise HandpilotError(
                f"cannot open the Tello ports' lock {path} ({exc.strerror or exc}; it belongs to {_owner(path)})",
                f"remove it as that user or root (`sudo rm {path}`) while no handpilot flight or mock Tello runs; "
                "handpilot makes it again, open to every user",
            ) from None


def _names_it(path: Path, fd: int) -> bool:
    """``path`` still names the file open at ``fd`` (its holder removes it as it lets go)."""
    try:
        named, held = path.stat(), os.fstat(fd)
    except FileNotFoundError:
        return False
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)


def _holder(fd: int) -> str:
    return os.pread(fd, 4096, 0).decode(errors="replace").strip() or "another process"


def _command_line() -> str:
    try:
        return Path("/proc/self/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return "?"


@contextlib.contextmanager
def tello_ports(
    wait_s: float, what: str, say: Callable[[str], None] = warn_on_stderr, path: Path | None = None
) -> Iterator[None]:
    """Hold this namespace's Tello ports while the block runs; wait up to ``wait_s`` for another holder, saying
    so once, then raise ``PortsBusy`` naming it. ``what`` says who wants them (shown to the holder's waiters).
    The block's child processes run under this lock (``HANDPILOT_TELLO_PORTS_HELD``)."""
    if held_by_an_ancestor():
        yield
        return
    target = path or lock_path()
    deadline_s = time.monotonic() + wait_s
    told = False
    while True:
        fd, writable = _open_lock(target)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            if time.monotonic() >= deadline_s:
                raise PortsBusy(
                    f"the Tello's UDP ports 8889/8890 are held by {holder} (lock {target})"
                    + (f", still after {wait_s:g} s" if wait_s > 0 else ""),
                    "one Tello client (or mock at port 8889) runs per machine at a time: let that one end, "
                    "or stop it; a mock Tello on loopback takes another port (--port 9889)",
                ) from None
            if not told:
                say(f"{what}: waiting up to {wait_s:g} s for the Tello's UDP ports 8889/8890, held by {holder}")
                told = True
            time.sleep(POLL_S)
            continue
        if _names_it(target, fd):
            break
        os.close(fd)  # its last holder removed it as it let go: the lock is the file the path names now
    holder_pid = os.getpid()
    try:
        if writable:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} ({what}: {_command_line()[:200]})\n".encode(), 0)
        before = os.environ.get(HELD_ENV)
        os.environ[HELD_ENV] = f"{network_namespace()}:{os.getpid()}"
        try:
            yield
        finally:
            if before is None:
                os.environ.pop(HELD_ENV, None)
            else:
                os.environ[HELD_ENV] = before
    finally:
        if os.getpid() == holder_pid:  # a forked child leaving the block holds nothing of its own: its parent does
            try:
                target.unlink()  # still held: a taker that opened it meanwhile finds it gone and starts over
            except OSError:  # another user's file in a sticky /tmp: leave it, emptied, for the next holder
                if writable:
                    os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)  # now, even while a forked child still has the descriptor open
        os.close(fd)


class ProcessPortHold:
    """The Tello ports held until this process exits (djitellopy never releases them while it lives)."""

    def __init__(self) -> None:
        self._stack: contextlib.ExitStack | None = None

    def take(self, wait_s: float, what: str) -> None:
        """Hold them from now on (once per process; PortsBusy if another holder keeps them past ``wait_s``)."""
        if self._stack is not None:
            return
        stack = contextlib.ExitStack()
        stack.enter_context(tello_ports(wait_s, what))
        self._stack = stack
        atexit.register(stack.close)  # a normal exit removes the lock file; the kernel frees it in any case


FOR_THIS_PROCESS = ProcessPortHold()
