"""Writing a recording: rows streamed to a temporary file beside it, put in place whole.

Why this shape: the file is the only copy of minutes of teaching, and a full disk, a second
``record`` to the same name or a special file under it must neither lose it nor be found out
after the torque has gone off. So ``Recorder`` checks all that can refuse when it is made (the
CLI makes it before any port is opened), writes whole rows only, and puts the file under its
name without replacing anything (a hard link). The format: ``armctl.record.take``.
"""

# lazy imports: fcntl is POSIX-only; elsewhere the exclusive link at the end holds

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import os
import stat
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from armctl.errors import ArmError, ConfigError, StorageError
from armctl.fileio import STORAGE_ERRNOS, create_temp, file_kind, fsync_dir, write_error
from armctl.record.take import TIME_COLUMN

#: rows go to the file in chunks of about this size (a second or so of a session), each written
#: whole with ``os.write``: a chunk that fails part-way (a full disk) is cut off again, so the
#: file on disk always ends with a whole row
FLUSH_BYTES = 4096


def _lock_name(name: str) -> str:
    """The lock file's name for a recording named ``name``: short enough beside any valid name."""
    if len(name) <= 200:
        return f".{name}.lock"

    return f".{name[:64]}.{hashlib.sha256(name.encode()).hexdigest()[:16]}.lock"


class Recorder:
    """Rows streamed to a temporary file beside ``path``, put in place by ``commit``.

    Everything that can refuse is checked when it is made, so that a caller makes it before
    any torque goes off: the name (free, or with ``overwrite`` a regular file, never a device,
    FIFO or symlink), that no other armctl records to it (a lock beside it), and that a file
    can be created and written there (the temporary file and its header row). ``commit`` puts
    the file under its name without replacing anything that appeared there meanwhile (a hard
    link, which fails if the name exists), or, with ``overwrite``, replaces only a regular file.

    A write that fails (disk full, quota, ``ulimit -f``) raises ``StorageError`` after cutting
    the file back to its last whole row; ``rows`` then counts the samples on disk, and
    ``commit`` keeps them as the whole file of a shorter session.
    """

    def __init__(self, path: str | Path, header: Sequence[str], *,
                 overwrite: bool = False) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.width = len(header)
        self.rows = 0
        self._directory = self.path.parent if str(self.path.parent) else Path(".")
        if not self._directory.is_dir():
            raise ConfigError("cannot record: the directory does not exist",
                              path=str(self.path))
        self._check_name()
        self._lock_fd: int | None = None
        self._lock_path = self._directory / _lock_name(self.path.name)
        self._lock()
        try:
            self._fd, self._tmp = create_temp(self.path)
        except OSError as exc:
            self._unlock()
            raise _write_error("cannot record there", exc, self.path, "") from None
        self._open = True
        self._pending: list[str] = []
        self._pending_bytes = 0
        self._on_disk = 0  # bytes of whole rows written
        self._rows_on_disk = 0
        head = io.StringIO()  # the header as CSV (a joint name may need quoting); rows are
        csv.writer(head, lineterminator="").writerow([TIME_COLUMN, *header])  # numbers only
        self._pending_line(head.getvalue())
        try:
            self._flush()  # a disk already full says so now, before the session starts
        except StorageError:
            self.abort()
            raise

    # -- the name ------------------------------------------------------------------------

    def _check_name(self) -> None:
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            return
        except OSError as exc:
            raise _write_error("cannot record there", exc, self.path, "") from None
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError("cannot record: that is a directory", path=str(self.path),
                              hint="give a file name, e.g. take1.csv")
        if not self.overwrite:
            raise ConfigError("the recording already exists; nothing was recorded",
                              path=str(self.path),
                              hint="give a new file name, or add overwrite=True to replace it",
                              param="overwrite")
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"it is {file_kind(st.st_mode)}: overwrite replaces only a "
                              "regular file; nothing was recorded", path=str(self.path),
                              hint="give the name of a regular file, or a new one",
                              param="overwrite")

    def _lock(self) -> None:
        """Hold an exclusive lock beside the file for the whole recording, so a second armctl
        recording to the same name is refused at its start (before its torque goes off), not
        at its end. ``flock`` locks die with their process: a crash leaves no stale lock."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: the exclusive link at the end holds
            return
        for _ in range(20):
            flags = os.O_CREAT | os.O_CLOEXEC | getattr(os, "O_NOFOLLOW", 0)
            try:
                try:
                    fd = os.open(self._lock_path, os.O_RDWR | flags, 0o666)
                except PermissionError:  # another user's lock file: flock needs no write
                    fd = os.open(self._lock_path, os.O_RDONLY | flags, 0o666)
            except OSError as exc:
                raise _write_error("cannot record there", exc, self.path, "") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise ConfigError("another armctl is recording to this file right now; "
                                  "nothing was recorded", path=str(self.path),
                                  hint="give another file name, or wait for it to end") from None
            except OSError:  # a filesystem without flock: the exclusive link at the end holds
                os.close(fd)
                with contextlib.suppress(OSError):
                    self._lock_path.unlink()
                return
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self._lock_path))
            except OSError:
                same = False
            if same:  # not a lock file its last holder had already removed
                self._lock_fd = fd
                return
            os.close(fd)
        raise ConfigError("cannot lock the recording's name",  # pragma: no cover
                          path=str(self.path))

    def _unlock(self) -> None:
        fd = self._lock_fd
        self._lock_fd = None
        if fd is not None:
            with contextlib.suppress(OSError):
                self._lock_path.unlink()  # while still held: a waiter sees another inode
            os.close(fd)

    @property
    def closed(self) -> bool:
        """Committed or aborted: nothing more is written, the lock is released."""
        return not self._open and self._lock_fd is None

    # -- rows ----------------------------------------------------------------------------

    def _pending_line(self, line: str) -> None:
        line += "\n"
        self._pending.append(line)
        self._pending_bytes += len(line)

    def add(self, t: float, degrees: Sequence[float]) -> None:
        if len(degrees) != self.width:
            raise ValueError("row width does not match the header")
        if not self._open:
            raise ValueError("the recording is closed")
        self._pending_line(",".join([f"{t:.4f}", *(f"{v:.3f}" for v in degrees)]))
        self.rows += 1
        if self._pending_bytes >= FLUSH_BYTES:
            self._flush()

    def _flush(self) -> None:
        """The pending rows to the file, whole: on a failure the file is cut back to its last
        whole row (``ftruncate`` needs no space) and ``rows`` says what is on disk."""
        if not self._pending:
            return
        lines = [line.encode("utf-8") for line in self._pending]
        data = b"".join(lines)
        first_row = self.rows - len(lines)  # the rows (header: -1) before this chunk
        self._pending.clear()
        self._pending_bytes = 0
        view = memoryview(data)
        written = 0
        try:
            while written < len(data):
                written += os.write(self._fd, view[written:])
        except OSError as exc:
            # the lines written whole stay (a size limit lets part of a chunk through)
            whole = np.cumsum([len(line) for line in lines]) <= written
            kept = int(np.count_nonzero(whole))
            end = self._on_disk + (int(np.cumsum([len(x) for x in lines])[kept - 1])
                                   if kept else 0)
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, end)
                os.lseek(self._fd, end, os.SEEK_SET)
            self._on_disk = end
            self.rows = self._rows_on_disk = max(0, first_row + kept)
            raise _write_error("cannot write the recording", exc, self.path,
                               f" after {self.rows} samples") from None
        self._on_disk += len(data)
        self._rows_on_disk = self.rows

    def commit(self) -> Path:
        """Put the file in place; its path. Raises ``StorageError`` if not all of it could be
        kept, saying what was (the samples up to a full disk, or nothing)."""
        if not self._open:
            return self.path
        failed: StorageError | None = None
        try:
            self._flush()
        except StorageError as exc:
            failed = exc
        if failed is not None and self.rows == 0:
            self.abort()
            raise StorageError(f"{failed.detail}; no sample could be kept, no file was "
                               "written", path=str(self.path), hint=failed.hint)
        try:
            os.fsync(self._fd)
            os.close(self._fd)
            self._open = False
            where = self._place()
        except (OSError, ConfigError) as exc:
            self.abort()
            why = exc.message if isinstance(exc, ConfigError) else (exc.strerror or str(exc))
            raise StorageError(f"cannot keep the recording: {why}; nothing was kept "
                               f"(of {self.rows} samples)", path=str(self.path)) from None
        finally:
            self._unlock()
        if where != self.path:
            raise ConfigError(f"a file appeared under this name while recording; the "
                              f"recording ({self.rows} samples) is kept in {where}",
                              path=str(self.path), hint="rename it as you wish")
        if failed is not None:
            raise StorageError(f"{failed.detail}; the first {self.rows} samples are kept",
                               path=str(self.path), hint=failed.hint)
        return self.path

    def _place(self) -> Path:
        """The temporary file under its name: never replacing what appeared there meanwhile
        (``os.link`` fails on an existing name), or with ``overwrite`` replacing only a regular
        file; a name taken meanwhile keeps the take under a new one, ``NAME-1.csv``..."""
        if self.overwrite:
            try:
                st = os.lstat(self.path)
            except FileNotFoundError:
                st = None
            if st is None or stat.S_ISREG(st.st_mode):
                os.replace(self._tmp, self.path)
                fsync_dir(self._directory)
                return self.path
        else:
            try:
                if self._link(self.path):
                    return self.path
            except FileExistsError:
                pass
        for k in range(1, 1000):
            other = self.path.with_name(f"{self.path.stem}-{k}{self.path.suffix}")
            with contextlib.suppress(FileExistsError):
                if self._link(other):
                    return other
        raise ConfigError("every other name beside it is taken too")  # pragma: no cover

    def _link(self, name: Path) -> bool:
        try:
            os.link(self._tmp, name)
        except FileExistsError:
            raise
        except OSError:  # a filesystem without hard links (FAT): rename, the lock held
            if os.path.lexists(name):
                raise FileExistsError(str(name)) from None
            os.rename(self._tmp, name)
            fsync_dir(self._directory)
            return True
        with contextlib.suppress(OSError):
            self._tmp.unlink()
        fsync_dir(self._directory)
        return True

    def abort(self) -> None:
        """No file at all: the temporary file removed, the lock released."""
        if self._open:
            self._open = False
            with contextlib.suppress(OSError):
                os.close(self._fd)
        with contextlib.suppress(OSError):
            self._tmp.unlink()
        self._unlock()


def _write_error(what: str, exc: OSError, path: Path, after: str) -> ArmError:
    return write_error(what, exc, path, after=after, hint=None if exc.errno not in
                       STORAGE_ERRNOS else "free some space (or raise the limit) and record "
                       "again")


__all__ = ["FLUSH_BYTES", "Recorder"]
