"""One bus, one owner: an advisory lock per serial device, naming whoever holds it.

Two programs writing to one servo bus interleave their packets and both read garbage; worse, each
believes it is in control of the arm. Neither vendor SDK guards against it, so every backend takes
this lock before it opens a real device. ``flock`` locks vanish with the process that held them, so
a crash never leaves a stale lock behind; the lock file itself is never deleted (deleting a lock
file others may be waiting on is the classic way to get two owners).

The file lives in ``/run/lock`` (or ``/tmp`` where that is not writable, or ``$ARMCTL_LOCK_DIR``)
and is named after the device's real path, so ``/dev/serial/by-id/...`` and the ``/dev/ttyUSB0``
it points to share one lock. It holds the owner's pid and command line for the error message (and
for ``armctl doctor``).
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from armctl.errors import PortBusyError, PortUnavailableError

try:
    import fcntl

    HAVE_FLOCK = True
except ImportError:  # pragma: no cover - Windows: the OS opens a COM port for one process only
    HAVE_FLOCK = False

ENV_DIR = "ARMCTL_LOCK_DIR"
_CANDIDATE_DIRS = ("/run/lock", "/var/lock", "/tmp")


@dataclass(frozen=True)
class LockHolder:
    """Who holds a device, as written in the lock file by the holder itself."""

    pid: int | None
    command: str

    def describe(self) -> str:
        who = f"pid {self.pid}" if self.pid is not None else "an unknown process"
        if self.pid == os.getpid():
            who += " (this process)"
        return f"{who}: {self.command}" if self.command else who


def lock_dir() -> Path:
    """The directory every armctl process uses for device locks (the same one for all of them)."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env)
    for cand in _CANDIDATE_DIRS:
        if os.path.isdir(cand) and os.access(cand, os.W_OK | os.X_OK):
            return Path(cand)
    return Path("/tmp")


def lock_path(device: str) -> Path:
    """Lock file for ``device``: named after its real path so aliases share one lock."""
    real = os.path.realpath(device)
    safe = real.strip("/").replace("/", "_") or "root"
    return lock_dir() / f"armctl-{safe}.lock"


def read_holder(device: str) -> LockHolder | None:
    """Who holds ``device`` right now, or None if nobody does (checked with a probe lock)."""
    if not HAVE_FLOCK:  # pragma: no cover - Windows
        return None
    path = lock_path(device)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _parse_holder(_read_all(fd))
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _read_all(fd: int) -> str:
    os.lseek(fd, 0, os.SEEK_SET)
    chunks: list[bytes] = []
    while True:
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks).decode("utf-8", "replace")


def _parse_holder(text: str) -> LockHolder:
    lines = text.splitlines()
    pid: int | None = None
    if lines and lines[0].strip().isdigit():
        pid = int(lines[0].strip())
    command = lines[1].strip() if len(lines) > 1 else ""
    return LockHolder(pid=pid, command=command)


def _command_line() -> str:
    """This process's command line on one line (``python -c`` scripts carry newlines)."""
    parts: list[str] = []
    try:
        raw = Path(f"/proc/{os.getpid()}/cmdline").read_bytes()
        parts = [p.decode("utf-8", "replace") for p in raw.split(b"\0") if p]
    except OSError:
        pass
    text = " ".join(parts or [sys.executable, *sys.argv])
    text = " ".join(text.split())
    return text if len(text) <= 400 else text[:397] + "..."


class PortLock:
    """An exclusive, non-blocking advisory lock on one device. Use as a context manager."""

    def __init__(self, device: str) -> None:
        self.device = device
        self.path = lock_path(device)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> None:
        """Take the lock or raise ``PortBusyError`` naming the holder's pid and command line."""
        if self._fd is not None:
            return
        if not HAVE_FLOCK:  # pragma: no cover - Windows: opening the COM port is exclusive
            self._fd = -1
            return
        fd = self._open()
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _parse_holder(_read_all(fd))
            os.close(fd)
            raise PortBusyError(
                f"port {self.device} is in use by {holder.describe()}",
                hint="stop that program first (or close the other bus in this one)",
            ) from None
        except OSError as exc:  # e.g. a filesystem without flock
            os.close(fd)
            raise PortUnavailableError(f"cannot lock {self.path}: {exc}") from None
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n{_command_line()}\n".encode())
        except OSError:
            pass  # opened read-only (another user's file): the lock still holds
        self._fd = fd

    def _open(self) -> int:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except PermissionError:
            try:
                return os.open(self.path, os.O_RDONLY)
            except OSError as exc:
                raise PortUnavailableError(f"cannot open lock file {self.path}: {exc}") from None
        except OSError as exc:
            raise PortUnavailableError(f"cannot open lock file {self.path}: {exc}") from None
        with contextlib.suppress(OSError):  # let other users lock it too (umask gives 0644)
            os.fchmod(fd, 0o666)
        return fd

    def release(self) -> None:
        """Idempotent. Empties the file first so nobody reads a stale owner from it."""
        fd, self._fd = self._fd, None
        if fd is None or fd < 0:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def __enter__(self) -> PortLock:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


__all__ = ["LockHolder", "PortLock", "lock_dir", "lock_path", "read_holder"]
