"""The Tello ports' lock holds across processes, names its holder to a waiter, and lets a holder's flights run."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from children import end, reaped, signalled
from users import as_nobody

from controller import port_lock
from controller.backends.errors import BackendError
from controller.backends.tello import TelloAddress, TelloBackend
from controller.clock import FakeClock
from controller.port_lock import HELD_ENV, PortsBusy, tello_ports
from controller.profile import Profile, load_profile
from controller.sim.faults import parse_fault_spec
from controller.sim.mock_tello import MockTello

HOLDER = """
import sys, time
from pathlib import Path
from controller.port_lock import tello_ports
with tello_ports(5.0, "the holder test", path=Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(60)
"""
RELEASER = """
import sys
from pathlib import Path
from controller.port_lock import tello_ports
with tello_ports(5.0, "the releasing holder", path=Path(sys.argv[1])):
    print("held", flush=True)
    sys.stdin.readline()
"""
CHILD = """
import sys
from pathlib import Path
from controller.port_lock import tello_ports
with tello_ports(0.0, "a flight", path=Path(sys.argv[1])):
    print("flew")
"""


@pytest.fixture
def private_lock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A lock file of the test's own, so the machine's HIL flights are never held up by these tests."""
    path = tmp_path / "ports.lock"
    monkeypatch.setattr(port_lock, "lock_path", lambda namespace=None: path)
    monkeypatch.delenv(HELD_ENV, raising=False)
    return path


@pytest.fixture
def other_holder(private_lock: Path) -> Iterator[subprocess.Popen[str]]:
    """Another process (not an ancestor of this one) holding the lock until killed."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(private_lock)], stdout=subprocess.PIPE, text=True, cwd=Path.cwd()
    )
    with reaped(holder):
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        yield holder


def test_that_a_waiter_is_told_who_holds_the_ports_and_times_out_naming_it(
    other_holder: subprocess.Popen[str], private_lock: Path
) -> None:
    said: list[str] = []
    start_s = time.monotonic()
    with pytest.raises(PortsBusy) as busy, tello_ports(0.6, "the waiter", say=said.append, path=private_lock):
        pass
    assert time.monotonic() - start_s >= 0.6
    assert len(said) == 1 and f"pid {other_holder.pid}" in said[0] and "the holder test" in said[0]
    assert f"pid {other_holder.pid}" in busy.value.message and "still after 0.6 s" in busy.value.message
    assert busy.value.hint and "one Tello client" in busy.value.hint


def test_that_the_kernel_frees_the_ports_of_a_killed_holder(
    other_holder: subprocess.Popen[str], private_lock: Path
) -> None:
    signalled(other_holder, signal.SIGKILL, timeout_s=10)
    with tello_ports(5.0, "the next one", path=private_lock):
        assert f"pid {os.getpid()}" in private_lock.read_text()
    assert not private_lock.exists()  # released: the lock file removed with it


def test_that_a_holders_own_flights_run_under_its_lock_and_a_stranger_does_not(private_lock: Path) -> None:
    child = [sys.executable, "-c", CHILD, str(private_lock)]
    with tello_ports(0.0, "the test", path=private_lock):
        assert subprocess.run(child, capture_output=True, text=True, check=True).stdout.strip() == "flew"
        stranger = {**os.environ, HELD_ENV: f"{port_lock.network_namespace()}:1"}  # not held by its own ancestor
        refused = subprocess.run(child, capture_output=True, text=True, env=stranger, check=False)
        assert refused.returncode != 0 and "PortsBusy" in refused.stderr and f"pid {os.getpid()}" in refused.stderr
    assert HELD_ENV not in os.environ


def test_that_the_tello_backend_refuses_clearly_while_another_client_holds_the_ports(
    other_holder: subprocess.Popen[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("controller.backends.tello.TELLO_PORTS_WAIT_S", 0.3)
    backend = TelloBackend(TelloAddress("127.0.0.1", 9), Profile().backend.tello, FakeClock())
    with pytest.raises(BackendError) as refused:
        backend.connect()
    assert "connect(): connection_failed" in str(refused.value) and f"pid {other_holder.pid}" in str(refused.value)
    assert port_lock.FOR_THIS_PROCESS._stack is None  # nothing taken: this process holds no port


def test_that_a_mock_at_the_tellos_port_will_not_start_while_a_client_holds_it(
    other_holder: subprocess.Popen[str],
) -> None:
    mock = MockTello(load_profile(None).backend.sim, parse_fault_spec(""), host="127.0.0.1", port=8889, seed=1)
    with pytest.raises(PortsBusy, match=f"pid {other_holder.pid}"):
        mock.start()


def test_that_the_lock_file_is_open_to_every_user_whatever_the_umask(private_lock: Path) -> None:
    before = os.umask(0o077)
    try:
        with tello_ports(0.0, "a private user", path=private_lock):
            assert stat.S_IMODE(private_lock.stat().st_mode) == 0o666  # another user's flight can open it
    finally:
        os.umask(before)


def test_that_a_taker_whose_lock_file_was_removed_under_it_holds_the_new_one_alone(
    private_lock: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    holder = subprocess.Popen(
        [sys.executable, "-c", RELEASER, str(private_lock)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=Path.cwd(),
    )  # fmt: skip
    assert holder.stdin is not None and holder.stdout is not None and holder.stdout.readline().strip() == "held"
    real_open = port_lock._open_lock

    def open_then_let_the_holder_go(path: Path) -> tuple[int, bool]:
        opened = real_open(path)  # the holder's file, open here before the holder lets go
        if holder.poll() is None:
            assert holder.stdin is not None
            holder.stdin.write("go\n")  # it removes its file as it lets go: this descriptor names no path now
            holder.stdin.flush()
            holder.wait(timeout=20)
        return opened

    monkeypatch.setattr(port_lock, "_open_lock", open_then_let_the_holder_go)
    try:
        with tello_ports(10.0, "the taker", path=private_lock):
            assert f"pid {os.getpid()}" in private_lock.read_text()  # the path names the file this one holds
            stranger = {**os.environ, HELD_ENV: f"{port_lock.network_namespace()}:1"}
            child = subprocess.run(
                [sys.executable, "-c", CHILD, str(private_lock)],
                capture_output=True, text=True, env=stranger, check=False,
            )  # fmt: skip
            assert child.returncode != 0 and "PortsBusy" in child.stderr  # held by one process, not two
    finally:
        end(holder)
    assert holder.returncode == 0


def _as_nobody(answer: Callable[[], str]) -> str:
    """``answer()`` given by the user nobody (when root), outside any hold this test run has taken."""

    def outside_the_hold() -> str:
        os.environ.pop(HELD_ENV, None)  # another user's flight, not one run under the test's hold
        return answer()

    return as_nobody(outside_the_hold)


def _take_as_another_user(path: Path, wait_s: float) -> str:
    """Try the lock as a user without write access to ``path``: "held", or "busy: " and the waiter's message."""

    def take() -> str:
        try:
            with tello_ports(wait_s, "another user", say=lambda _: None, path=path):
                return "held"
        except PortsBusy as busy:
            return f"busy: {busy.message}"

    return _as_nobody(take)


def test_that_a_lock_file_another_user_cannot_write_still_excludes_and_frees() -> None:
    with tempfile.TemporaryDirectory() as folder:
        os.chmod(folder, 0o1777)  # as /tmp: every user may make files, each removes only their own
        path = Path(folder) / "ports.lock"
        path.write_text("")
        path.chmod(0o644 if os.geteuid() == 0 else 0o444)  # left by an older version run as another user
        with tello_ports(0.0, "the first user", path=path):
            seen = _take_as_another_user(path, 0.3)
            # as root the holder could write its name in; otherwise it could not either (the file is 0444)
            named = f"pid {os.getpid()}" if os.geteuid() == 0 else "held by another process"
            assert seen.startswith("busy: ") and named in seen, seen
        assert _take_as_another_user(path, 0.0) == "held"


def test_that_a_forked_child_leaving_the_block_leaves_its_parents_lock_alone(private_lock: Path) -> None:
    child = -1
    with tello_ports(0.0, "the parent", path=private_lock):
        child = os.fork()
        if child != 0:
            os.waitpid(child, 0)
            assert private_lock.exists() and f"pid {os.getpid()}" in private_lock.read_text()
            stranger = {**os.environ, HELD_ENV: f"{port_lock.network_namespace()}:1"}
            refused = subprocess.run(
                [sys.executable, "-c", CHILD, str(private_lock)],
                capture_output=True,
                text=True,
                env=stranger,
                check=False,
            )
            assert refused.returncode != 0 and "PortsBusy" in refused.stderr  # still the parent's alone
    if child == 0:  # the child, out of the block as its parent's copy: never back into pytest
        os._exit(0)


def test_that_letting_go_frees_the_lock_while_a_forked_child_still_has_it_open(tmp_path: Path) -> None:
    folder = tmp_path / "closed"
    folder.mkdir()
    path = folder / "ports.lock"
    path.write_text("")
    folder.chmod(0o555)  # the file cannot be removed (for root it can: then the new file is free anyway)
    read, write = os.pipe()
    try:
        with tello_ports(0.0, "the parent", path=path):
            child = os.fork()
            if child == 0:  # keeps the inherited descriptor open until told, then leaves without cleaning up
                os.close(write)
                os.read(read, 1)
                os._exit(0)
        try:
            stranger = {**os.environ, HELD_ENV: f"{port_lock.network_namespace()}:1"}
            taken = subprocess.run(
                [sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, env=stranger, check=False
            )
            assert taken.returncode == 0 and taken.stdout.strip() == "flew", taken.stderr
        finally:
            os.write(write, b"x")
            os.waitpid(child, 0)
    finally:
        os.close(read)
        os.close(write)
        folder.chmod(0o755)


HOLDER_OF_A_NAMESPACE = """
import sys, time
from controller.port_lock import lock_path, tello_ports
with tello_ports(5.0, "the holder test", path=lock_path(sys.argv[1])):
    print(lock_path(sys.argv[1]), flush=True)
    time.sleep(60)
"""
TAKER_OF_A_NAMESPACE = """
import sys
from controller.port_lock import lock_path, tello_ports
with tello_ports(0.0, "a flight", path=lock_path(sys.argv[1])):
    print("flew", lock_path(sys.argv[1]))
"""


def test_that_processes_with_different_tmpdirs_share_one_lock_and_a_sigkilled_holder_never_blocks(
    tmp_path: Path,
) -> None:
    namespace = f"net:[{9_000_000_000 + os.getpid()}]"  # a namespace of the test's own: real flights never wait
    path = port_lock.lock_path(namespace)
    environments = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()  # TMPDIR must exist, or Python falls back to /tmp by itself
        environments.append({k: v for k, v in os.environ.items() if k != HELD_ENV} | {"TMPDIR": str(tmp_path / name)})
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER_OF_A_NAMESPACE, namespace],
        stdout=subprocess.PIPE, text=True, cwd=Path.cwd(), env=environments[0],
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == str(path)
        assert path.parent == port_lock.lock_folder()  # one folder, whatever each TMPDIR says
        taker = [sys.executable, "-c", TAKER_OF_A_NAMESPACE, namespace]
        refused = subprocess.run(taker, capture_output=True, text=True, env=environments[1], check=False)
        assert refused.returncode != 0 and "PortsBusy" in refused.stderr and f"pid {holder.pid}" in refused.stderr
        signalled(holder, signal.SIGKILL, timeout_s=10)  # no clean-up: its file stays
        assert path.exists() and f"pid {holder.pid}" in path.read_text()
        taken = subprocess.run(taker, capture_output=True, text=True, env=environments[1], check=False)
        assert taken.returncode == 0 and taken.stdout.split() == ["flew", str(path)], taken.stderr
        assert not path.exists()  # the next holder removed the stale file as it let go
    finally:
        end(holder)
        path.unlink(missing_ok=True)


@pytest.mark.skipif(os.geteuid() != 0, reason="another user is only to be had as root")
def test_that_root_and_another_user_exclude_each_other_in_the_shared_folder() -> None:
    namespace = f"net:[{9_100_000_000 + os.getpid()}]"
    path = port_lock.lock_path(namespace)
    try:
        with tello_ports(0.0, "root's flight", path=path):
            seen = _take_as_another_user(path, 0.3)
            assert seen.startswith("busy: ") and f"pid {os.getpid()}" in seen, seen
        assert _take_as_another_user(path, 0.0) == "held"  # and nobody can take it (and make the file) after root
        assert not path.exists()
    finally:
        path.unlink(missing_ok=True)


def _chosen_by_nobody(candidates: tuple[Path, ...]) -> str:
    """``lock_folder(candidates)`` as seen by the user nobody, in a forked child (root only)."""
    return _as_nobody(lambda: str(port_lock.lock_folder(candidates)))


def test_that_the_lock_folder_is_the_first_open_to_every_user_and_the_same_for_root_and_others() -> None:
    with tempfile.TemporaryDirectory() as top:
        os.chmod(top, 0o755)  # every user can look inside, as in /
        folders = {name: Path(top) / name for name in ("missing", "roots", "shared", "fallback", "a-file")}
        for name, mode in (("roots", 0o755), ("shared", 0o1777), ("fallback", 0o1777)):
            folders[name].mkdir()
            folders[name].chmod(mode)
        folders["a-file"].write_text("")
        folders["a-file"].chmod(0o1777)
        shared_first = (folders["missing"], folders["roots"], folders["a-file"], folders["shared"], folders["fallback"])
        assert port_lock.lock_folder(shared_first) == folders["shared"]
        roots_only = (folders["missing"], folders["roots"], folders["fallback"])  # Fedora's /run/lock: root's alone
        assert port_lock.lock_folder(roots_only) == folders["fallback"]  # root could write there; nobody else
        if os.geteuid() == 0:
            assert _chosen_by_nobody(shared_first) == str(folders["shared"])
            assert _chosen_by_nobody(roots_only) == str(folders["fallback"])


def _in_a_private_tmp(argv: list[str]) -> list[str]:
    """``argv`` run with a /tmp of its own (a fresh tmpfs in a mount namespace), as systemd's PrivateTmp=yes does."""
    return ["unshare", "--mount", "sh", "-c", 'mount -t tmpfs tmpfs /tmp && exec "$@"', "sh", *argv]


def test_that_a_flight_with_a_private_tmp_sees_the_lock_of_one_without() -> None:
    if os.geteuid() != 0 or subprocess.run(_in_a_private_tmp(["true"]), check=False).returncode != 0:
        pytest.skip("a private /tmp (a mount namespace) is only to be had as root with unshare")
    if port_lock.lock_folder() == Path("/tmp"):
        pytest.skip("this machine has no /run/lock or /var/lock open to every user: the lock lives in /tmp")
    namespace = f"net:[{9_200_000_000 + os.getpid()}]"
    path = port_lock.lock_path(namespace)
    taker = _in_a_private_tmp([sys.executable, "-c", TAKER_OF_A_NAMESPACE, namespace])
    environment = {k: v for k, v in os.environ.items() if k != HELD_ENV}
    try:
        with tello_ports(0.0, "a flight outside the service", path=path):
            refused = subprocess.run(taker, capture_output=True, text=True, env=environment, check=False)
            assert refused.returncode != 0 and "PortsBusy" in refused.stderr, refused.stderr
            assert f"pid {os.getpid()}" in refused.stderr
        taken = subprocess.run(taker, capture_output=True, text=True, env=environment, check=False)
        assert taken.returncode == 0 and taken.stdout.split() == ["flew", str(path)], taken.stderr
        in_tmp = Path("/tmp") / path.name  # the old place: a private /tmp does not see it (what this fixes)
        with tello_ports(0.0, "a flight holding the lock in /tmp", path=in_tmp):
            blind = [sys.executable, "-c", CHILD, str(in_tmp)]
            assert subprocess.run(_in_a_private_tmp(blind), capture_output=True, env=environment).returncode == 0
    finally:
        path.unlink(missing_ok=True)
