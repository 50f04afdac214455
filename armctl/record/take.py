"""Recordings: timestamped joint angles in a CSV file, and replaying them within the arm's limits.

Format: CSV with one header row, ``t_s`` (seconds since the start) then one column per joint
angle, named ``<joint>_deg`` (degrees); a teleop recording adds the leader's angles as
``leader_<joint>_deg``. Why CSV rather than Parquet: every tool opens it (a spreadsheet,
pandas, numpy, R, a text editor), it is written row by row as the session goes (nothing is lost
to a buffer that a Parquet writer keeps until the end), and it needs no dependency. At 50 rows a
second of six angles it is about 3 kB/s.

The file appears only when the recording is finished: rows go to a temporary file beside it,
which is fsynced and renamed into place at the end (after Ctrl-C too), so a reader never sees
half a file and a crash never leaves a truncated one under the real name.

Replay (``plan_replay``) reads a recording back, refuses it whole if a sample is outside a
joint's range or the arm's workspace (naming the first one), re-times it so that no joint
exceeds its speed or acceleration limit (slowing down only where the recording was faster than
the arm may go), resamples it at the control rate and checks it like any planned move.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import math
import os
import re
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import (
    ArmError,
    ConfigError,
    JointLimitError,
    MotionError,
    StorageError,
    WorkspaceError,
)
from armctl.fileio import create_temp, file_kind, fsync_dir
from armctl.plan import motion as motion

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan

TIME_COLUMN = "t_s"
LEADER_PREFIX = "leader_"


def columns(names: Sequence[str], prefix: str = "") -> list[str]:
    return [f"{prefix}{n}_deg" for n in names]


#: rows go to the file in chunks of about this size (a second or so of a session), each written
#: whole with ``os.write``: a chunk that fails part-way (a full disk) is cut off again, so the
#: file on disk always ends with a whole row
FLUSH_BYTES = 4096


def _lock_name(name: str) -> str:
    """The lock file's name for a recording named ``name``: short enough beside any valid name."""
    if len(name) <= 200:
        return f".{name}.lock"
    import hashlib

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
        self._pending_line(",".join([TIME_COLUMN, *header]))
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
                              hint="give a new file name, or add --overwrite to replace it")
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"it is {file_kind(st.st_mode)}: --overwrite replaces only a "
                              "regular file; nothing was recorded", path=str(self.path),
                              hint="give the name of a regular file, or a new one")

    def _lock(self) -> None:
        """Hold an exclusive lock beside the file for the whole recording, so a second armctl
        recording to the same name is refused at its start (before its torque goes off), not
        at its end. ``flock`` locks die with their process: a crash leaves no stale lock."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: the exclusive link at the end holds
            return
        for _ in range(20):
            try:
                fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC
                             | getattr(os, "O_NOFOLLOW", 0), 0o666)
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
    """An ``OSError`` of a recording's file, in one line: a full disk or a size limit is a
    ``StorageError`` (exit 8: free space and run again), a place that cannot hold the file (no
    permission, read-only, ``/proc``, a name too long) a ``ConfigError`` (choose another)."""
    why = exc.strerror or str(exc)
    if exc.errno in _STORAGE_ERRNOS:
        return StorageError(f"{what}: {why}{after}", path=str(path),
                            hint="free some space (or raise the limit) and record again")
    return ConfigError(f"{what}: {why}{after}", path=str(path),
                       hint="choose a directory you may write to")


_STORAGE_ERRNOS = frozenset(getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EIO")
                            if hasattr(errno, n))


@dataclass(frozen=True)
class Recording:
    times: np.ndarray  # (N,) s, strictly increasing
    names: tuple[str, ...]  # joint names, one per angle column (without prefix or unit)
    angles: np.ndarray  # (N, n) rad
    path: Path | None = None

    def for_joints(self, names: Sequence[str]) -> np.ndarray:
        """The (N, len(names)) angles of these joints, refusing a recording without them."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ConfigError(
                f"the recording has no column {missing[0]}_deg for joint {missing[0]!r}",
                path=str(self.path) if self.path else None,
                hint=f"its joints are: {', '.join(self.names) or 'none'}; record with this arm",
            )
        return self.angles[:, [self.names.index(n) for n in names]]

    def check_replayable(self, names: Sequence[str]) -> None:
        """What a replay on an arm with these joints needs, checked without the arm (so before
        any port is opened): a column for each joint, and a path (two samples at least)."""
        self.for_joints(names)
        if len(self.times) < 2:
            raise ConfigError("the recording has one sample: there is no path to replay",
                              path=str(self.path) if self.path else None,
                              hint="to go to that pose, use armctl move-joints")


#: the largest recording read: 64 MiB is hours of any session (a teleop recording is about
#: 3 kB/s), and keeps a wrong file (a disk image, a log) from filling the memory
FILE_LIMIT = 64 << 20
#: columns a header may have: t_s and two per joint (an arm's and its leader's) of any arm
MAX_COLUMNS = 257
#: characters a line may have: MAX_COLUMNS numbers of 40 characters are 10 kB; also below the
#: csv module's 128 KiB field limit, so an endless field is refused here, not by a traceback
LINE_LIMIT = 1 << 16
#: characters of a value or a column name an error message repeats
_ECHO = 32

#: a number as a recording writes it: ASCII digits, one '.', an exponent. Python's ``float()``
#: also takes ``1_000``, Arabic-Indic and other Unicode digits, ``infinity`` and ``nan``, which
#: no CSV tool writes and which would make a file mean what its author did not see
_NUMBER = re.compile(r"[ \t]*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*\Z")
#: text made of these only cannot hold a value that ``float()`` takes and ``_NUMBER`` refuses
#: (no '_', no letter but e/E, no other digits): the fast path, one scan of the whole file
_PLAIN = re.compile(r"[^0-9eE+\-., \t\r\n]")
_NOT_FINITE = re.compile(r"[ \t]*[+-]?(?:nan|inf|infinity)[ \t]*\Z", re.IGNORECASE)


def shown(text: str, limit: int = _ECHO) -> str:
    """``text`` quoted for an error message, cut to ``limit`` characters: a message never echoes
    a megabyte of header."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"... ({len(text)} chars)"


def number(value: float, decimals: int = 1) -> str:
    """``value`` for a message: fixed decimals, but never 300 digits for 1e300."""
    return f"{value:.{decimals}f}" if abs(value) < 1e9 else f"{value:.4g}"


class _Lines:
    """The file's lines, each refused if longer than ``LINE_LIMIT``, counting the characters
    read (where the samples begin)."""

    def __init__(self, text: str, where: str) -> None:
        self._lines = io.StringIO(text, newline="")
        self.where = where
        self.offset = 0
        self.number = 0

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> str:
        line = self._lines.readline(LINE_LIMIT + 2)
        if not line:
            raise StopIteration
        self.number += 1
        if len(line) > LINE_LIMIT and not line.endswith(("\n", "\r")):
            raise ConfigError(f"line {self.number} is longer than {LINE_LIMIT} characters: "
                              "not a row of a recording", path=self.where,
                              hint="is this the right file?")
        self.offset += len(line)
        return line


def load(path: str | Path, prefix: str = "") -> Recording:
    """Read and check a recording: header, numbers, time order. ``prefix``: the angle columns
    to take (``LEADER_PREFIX``: the leader's, during teleop; default: the arm's own).

    Only a regular file is read (a FIFO would block, ``/dev/zero`` never ends), at most
    ``FILE_LIMIT`` bytes, lines of at most ``LINE_LIMIT`` characters, numbers in the strict
    grammar of ``_NUMBER``; every refusal is one line that repeats at most a few characters of
    the file."""
    from armctl.fileio import UnreadableFile, read_text

    p = Path(path)
    where = str(p)
    try:
        text = read_text(p, limit=FILE_LIMIT)  # a spreadsheet's BOM is dropped
    except UnreadableFile as exc:
        if exc.message == "file not found":
            raise ConfigError("recording not found", path=where,
                              hint="check the file name (armctl record FILE makes one)") from None
        raise ConfigError(f"cannot read the recording: {exc.message}", path=where,
                          hint=exc.hint or "give a recording made by armctl record") from None
    lines = _Lines(text, where)
    reader = csv.reader(lines)
    try:
        header = next((r for r in reader if r), None)
        if header is None:
            raise ConfigError("the recording is empty", path=where)
        if len(header) > MAX_COLUMNS:
            raise ConfigError(f"the header has {len(header)} columns, more than the "
                              f"{MAX_COLUMNS} a recording may have", path=where,
                              hint="is this the right file?")
        header = [h.strip() for h in header]
        if header[0] != TIME_COLUMN:
            raise ConfigError(f"the first column must be {TIME_COLUMN!r}, not "
                              f"{shown(header[0])}", path=where,
                              hint="a recording starts with a header row: t_s,JOINT_deg,...")
        names = []
        for h in header[1:]:
            if not h.endswith("_deg") or len(h) <= 4:
                raise ConfigError(f"column {shown(h)} is not JOINT_deg", path=where)
            if h.startswith(LEADER_PREFIX) != bool(prefix):
                continue
            names.append(h[len(prefix): -len("_deg")])
        keep = [i for i, h in enumerate(header)
                if i == 0 or h.startswith(LEADER_PREFIX) == bool(prefix)]
        if len(set(header)) != len(header):
            raise ConfigError("a column name repeats in the header", path=where)
        # plain ASCII numbers throughout (every file armctl writes): float() is exactly the
        # strict grammar there, and each value is not matched on its own
        strict = _PLAIN.search(text, lines.offset) is not None
        values = np.empty((text.count("\n") + text.count("\r") + 1, len(keep)))
        r = 0
        for row in reader:
            if not row:  # blank lines are no samples
                continue
            r += 1
            if len(row) != len(header):
                raise ConfigError(f"sample {r} has {len(row)} values, the header "
                                  f"{len(header)}", path=where)
            if strict:
                for i in keep:
                    _check_number(row[i], r, header[i], where)
            try:
                values[r - 1] = [float(row[i]) for i in keep]
            except ValueError:
                bad = next(i for i in keep if not _NUMBER.match(row[i]))
                _check_number(row[bad], r, header[bad], where)
                raise  # pragma: no cover - _check_number raised
    except csv.Error as exc:
        raise ConfigError(f"line {reader.line_num}: not CSV ({shown(str(exc), 60)})",
                          path=where) from None
    if r == 0:
        raise ConfigError("the recording has a header but no samples", path=where)
    values = values[:r]
    if not np.all(np.isfinite(values)):
        r = int(np.nonzero(~np.isfinite(values).all(axis=1))[0][0])
        raise ConfigError(f"sample {r + 1} has a value that is not a finite number", path=where)
    times = values[:, 0]
    if np.any(np.diff(times) <= 0):
        r = int(np.nonzero(np.diff(times) <= 0)[0][0]) + 2
        raise ConfigError(f"sample {r} (t = {number(times[r - 1], 4)} s) is not later than "
                          "the one before", path=where, hint="timestamps must increase")
    return Recording(times - times[0], tuple(names), np.radians(values[:, 1:]), p)


def _check_number(value: str, sample: int, column: str, where: str) -> None:
    if _NUMBER.match(value):
        return
    if _NOT_FINITE.match(value):
        raise ConfigError(f"sample {sample} has a value that is not a finite number: "
                          f"{shown(value)} in {shown(column)}", path=where)
    raise ConfigError(f"sample {sample} has a value that is not a number: {shown(value)} in "
                      f"{shown(column)}", path=where,
                      hint="numbers are ASCII digits with an optional '.' and exponent, "
                           "e.g. -12.5 or 1e-3")


# ------------------------------------------------------------------------------------- replay


@dataclass(frozen=True)
class ReplayPlan:
    approach: Plan
    replay: Plan
    recorded_seconds: float  # the recording's own duration, divided by the speed factor
    slowed: bool  # some part had to be slowed down to stay within the limits


def _check_samples(arm: Arm, rec: Recording, angles: np.ndarray) -> None:
    jm = arm.joints
    bad = (angles < jm.lower - 1e-9) | (angles > jm.upper + 1e-9)
    if bad.any():
        row, col = (int(v[0]) for v in np.nonzero(bad))
        j = jm.joints[col]
        raise JointLimitError(
            f"sample {row + 1} (t = {number(rec.times[row], 3)} s): joint {j.name!r} at "
            f"{number(math.degrees(angles[row, col]))} deg is outside its range "
            f"{math.degrees(j.min_rad):.1f}..{math.degrees(j.max_rad):.1f} deg; nothing was sent",
            joint=j.name,
            hint="record within this arm's ranges, or replay on the arm it was recorded with",
        )


def _check_workspace(arm: Arm, rec: Recording, angles: np.ndarray) -> None:
    """Every recorded pose inside the arm's workspace (floor, keep-outs), else refused naming
    the first sample outside, as a range refusal names its sample (the re-timed path is checked
    again by the planner; this says where in the recording)."""
    model = arm.model
    ws = model.workspace
    if ws is None or ws.empty:
        return
    from armctl.plan.workspace import Points, check, violations

    pts = model.workspace_points(model.chain_angles_batch(angles))
    bad = violations(ws, pts.xyz).any(axis=1)
    if not bad.any():
        return
    row = int(np.nonzero(bad)[0][0])
    try:
        check(ws, Points(pts.xyz[row:row + 1], pts.labels), None, from_start=False)
    except WorkspaceError as exc:
        raise WorkspaceError(
            f"sample {row + 1} (t = {number(rec.times[row], 3)} s): {exc.message}; nothing was "
            "sent",
            point=exc.point, limit=exc.limit, time=float(rec.times[row]),
            position=exc.position,
            hint="record within this arm's workspace, or replay on the arm it was recorded "
                 "with",
        ) from None
    raise AssertionError("a violation that check() does not find")  # pragma: no cover


def _check_samples_bound(total: float, dt: float) -> None:
    if not total / dt <= motion.MAX_SAMPLES:  # bounded before it is allocated
        raise MotionError(
            f"the replay would last {total:.4g} s: more than the {motion.MAX_SAMPLES} "
            f"control samples at {1 / dt:g} Hz a plan may have; nothing was sent",
            hint="replay part of the recording (cut it into shorter files)")


def pchip_slopes(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Slopes at the knots of a monotone piecewise-cubic (PCHIP, Fritsch and Carlson 1980;
    Fritsch and Butland's weighted harmonic mean, as ``scipy.interpolate.PchipInterpolator``):
    zero where the data turns, so the curve never goes beyond two neighbouring samples (a joint
    stays within the range its samples were checked in), and C1, so a step between two still
    poses becomes an S-curve instead of a jump of velocity that only a long stretch could make
    gentle. The end slopes are the end segments' own (as a straight line would start)."""
    h = np.diff(t)[:, None]
    delta = np.diff(q, axis=0) / h
    d = np.empty_like(q)
    d[0], d[-1] = delta[0], delta[-1]
    if len(t) > 2:
        dl, dr = delta[:-1], delta[1:]
        w1 = 2.0 * h[1:] + h[:-1]
        w2 = h[1:] + 2.0 * h[:-1]
        same = dl * dr > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            inner = (w1 + w2) / (w1 / dl + w2 / dr)
        d[1:-1] = np.where(same, inner, 0.0)
    return d


def hermite(t: np.ndarray, q: np.ndarray, d: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """The cubic Hermite curve through knots ``(t, q)`` with slopes ``d``, at times ``ts``."""
    k = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 2)
    h = (t[k + 1] - t[k])[:, None]
    s = ((ts - t[k])[:, None] / h).clip(0.0, 1.0)
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * q[k] + (s3 - 2 * s2 + s) * h * d[k]
            + (3 * s2 - 2 * s3) * q[k + 1] + (s3 - s2) * h * d[k + 1])


def retime(times: np.ndarray, angles: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
           dt: float) -> tuple[np.ndarray, np.ndarray, bool, np.ndarray]:
    """Sample times stretched, where needed only, so the path keeps within speed and
    acceleration, then resampled every ``dt``. Returns (times, angles, slowed, knots): knots are
    the recorded samples' own times on the new time line (to say which sample a step is at).

    1. A recording with samples closer than a fifth of the control period is first sampled
       every ``dt`` on its own time line (more samples cannot be played; 50,651 samples 10 us
       apart, each jiggle stretched to the speed limit, made a half-second take last 40 min).
    2. Each segment between two samples is stretched until its speed is within the limits.
    3. The path is the monotone cubic through the samples (``pchip_slopes``), sampled every
       ``dt`` and checked as the planner checks it (``motion.overshoot``); only the segments
       where a sample is still over a limit are stretched further. The uniform stretch of the
       whole take is tried too, and the shorter of the two is played: a take recorded faster
       than the limits throughout is best slowed evenly, a 60 deg step in a still 2 s take
       costs the step about 1.5 s (it made the whole take last 40 s, 23 s at ``--speed 10``).
    """
    times = np.asarray(times, float) - float(times[0])
    angles = np.asarray(angles, float)
    base, knots_q = times, angles
    if len(times) > 2 and float(np.min(np.diff(times))) < 0.2 * dt:
        _check_samples_bound(float(times[-1]), dt)
        n = max(1, math.ceil(float(times[-1]) / dt - 1e-9))
        base = np.linspace(0.0, float(times[-1]), n + 1)
        knots_q = np.array([np.interp(base, times, angles[:, j])
                            for j in range(angles.shape[1])]).T
    h = np.diff(base).astype(float)
    if not len(h):  # one sample: nothing to time
        return (np.zeros(1), knots_q[:1].copy(), False, np.zeros(len(times)))
    # 2. speed, segment by segment
    vel = np.diff(knots_q, axis=0) / h[:, None]
    h_speed = h * np.maximum(np.max(np.abs(vel) / vmax, axis=1) * 1.001, 1.0)
    slowed = bool(np.any(h_speed > h))

    def sampled(t_knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        total = float(t_knots[-1])
        _check_samples_bound(total, dt)
        n = max(1, math.ceil(total / dt - 1e-9))
        ts = np.linspace(0.0, total, n + 1)
        out = hermite(t_knots, knots_q, pchip_slopes(t_knots, knots_q), ts)
        out[0], out[-1] = knots_q[0], knots_q[-1]
        return ts, out, motion.overshoot(ts, out, vmax, amax)

    def knot_times(hh: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(hh)])

    # 3. local: only the segments where the sampled curve is over a limit (and their
    #    neighbours: the slope at a knot, so the samples beside it, depends on both segments),
    #    by the square root of the excess (gentle: a stretched segment changes its neighbours)
    local: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    hh = h_speed.copy()
    for _ in range(80):
        t_new = knot_times(hh)
        ts, out, over = sampled(t_new)
        bad = over > 1.0 + 1e-6
        if not bad.any():
            local = (ts, out, t_new)
            break
        seg = np.clip(np.searchsorted(t_new, ts[bad], side="right") - 1, 0, len(hh) - 1)
        grow = np.ones(len(hh))
        factor = np.minimum(np.sqrt(over[bad]) * 1.02, 2.0)
        for shift in (-1, 0, 1):
            np.maximum.at(grow, np.clip(seg + shift, 0, len(hh) - 1), factor)
        hh = hh * grow
    # the uniform stretch of the whole take, which is the better one where all of it is too
    # fast (a take recorded at twice the limits): the shorter of the two is played
    uniform: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    k = float(np.max(h_speed / h))  # at least as slow as the fastest segment needs
    for _ in range(20):
        if local is not None and float(h.sum()) * k >= float(local[0][-1]):
            break  # cannot beat the local one (the take stretched by k is longer)
        t_new = knot_times(h * k)
        ts, out, over = sampled(t_new)
        worst = float(over.max())
        if worst <= 1.0 + 1e-6:
            uniform = (ts, out, t_new)
            break
        k *= worst * 1.02
    best = min((c for c in (local, uniform) if c is not None),
               key=lambda c: float(c[0][-1]), default=None)
    if best is None:
        raise MotionError("could not time the recording within the joints' limits",
                          hint="the recording is too jerky to replay; try --speed 0.5")
    ts, out, t_new = best
    slowed = slowed or float(t_new[-1]) > float(base[-1]) * (1 + 1e-9)
    return ts, out, slowed, np.interp(times, base, t_new)


def plan_replay(arm: Arm, rec: Recording, speed: float = 1.0,
                start: np.ndarray | None = None) -> ReplayPlan:
    """The approach from the present pose to the first sample, and the re-timed recording, both
    checked (ranges, workspace, step cap) before anything is sent."""
    if not (math.isfinite(speed) and 0.05 <= speed <= 10.0):
        raise MotionError(f"--speed must be a factor from 0.05 to 10, not {speed}",
                          hint="1 plays at the recorded pace, 0.5 at half")
    rec.check_replayable(arm.names)
    angles = rec.for_joints(arm.names)
    _check_samples(arm, rec, angles)
    _check_workspace(arm, rec, angles)
    # the per-step cap is a limit like the speed: a recording is slowed to keep within it too
    # (a config whose cap is below max_speed / control_hz would otherwise refuse every replay)
    cap = float(arm.config.motion.max_step)
    vmax = np.minimum(arm.vmax, 0.999 * cap / arm.dt)
    times, path, slowed, knots = retime(rec.times / speed, angles, vmax, arm.amax, arm.dt)
    _check_step_cap(arm, rec, times, path, knots, cap)
    q0 = arm.read_vector() if start is None else np.asarray(start, float)
    approach = arm.plan_move_joints(dict(zip(arm.names, angles[0].tolist(), strict=True)),
                                    start=q0)
    tips = np.array([arm.tip(q) for q in path])
    mp = motion.Path(times=times, angles=path, tips=tips)
    replay = arm.planner.finish_plan(mp, "replay", None,
                                     ["slowed where the recording was faster than the "
                                      "limits"] if slowed else [])
    return ReplayPlan(approach, replay, float(rec.times[-1] / speed), slowed)


def _check_step_cap(arm: Arm, rec: Recording, times: np.ndarray, path: np.ndarray,
                    knots: np.ndarray, cap: float) -> None:
    """No step of the re-timed path above the per-step cap, else refused naming the recorded
    sample at the first such step (the planner's own check, run again in ``finish_plan``, names
    the worst step of the re-timed path, not a place in the recording)."""
    jumps = np.abs(np.diff(path, axis=0))
    over = np.nonzero((jumps > cap + 1e-9).any(axis=1))[0]
    if not len(over):
        return
    k = int(over[0])
    j = int(np.argmax(jumps[k]))
    # step k ends at times[k + 1], moving toward the first recorded sample at or after that
    # time on the re-timed line (the stretch is not uniform: the knots, not a scale)
    i = min(int(np.searchsorted(knots, float(times[k + 1]) - 1e-9)), len(rec.times) - 1)
    raise MotionError(
        f"sample {i + 1} (t = {number(rec.times[i], 3)} s) of the recording: step {k + 1} of "
        "the replay "
        f"would move joint {arm.names[j]!r} by {math.degrees(jumps[k, j]):.1f} deg in one "
        f"control period, above the {math.degrees(cap):.1f} deg cap; nothing was sent",
        hint="the recording jumps there (a lost reading?); cut or smooth it, then replay",
    )
