"""Recordings: timestamped joint angles in a CSV file, and replaying them within the arm's limits.

Format: CSV with one header row, ``t_s`` (seconds since the start) then one column per joint
angle, named ``<joint>_deg`` (degrees); a teleop recording adds the leader's angles as
``leader_<joint>_deg``. Why CSV rather than Parquet: every tool opens it (a spreadsheet,
pandas, numpy, R, a text editor), it is written row by row as the session goes (nothing is lost
to a buffer that a Parquet writer keeps until the end), and it needs no dependency. At 50 rows a
second of six angles it is about 3 kB/s.

The file appears only when the recording is finished: rows go to a temporary file beside it,
which is fsynced and linked into place at the end (after Ctrl-C too), so a reader never sees
half a file and a crash never leaves a truncated one under the real name
(``armctl.record.recorder``: it checks everything that can refuse when it is made, so the CLI
makes it before any torque goes off; a full disk keeps the whole rows written before it).

``load`` reads only a regular file of bounded size, bounded lines, numbers in a strict decimal
grammar, and echoes at most a few characters of a bad file in its one-line refusal.

Replay (``armctl.record.replay.plan_replay``) reads a recording back, refuses it whole if a
sample is outside a joint's range or the arm's workspace (naming the first one), re-times it so
that no joint exceeds its speed or acceleration limit (slowing down only where the recording was
faster than the arm may go), resamples it at the control rate and checks it like any move.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armctl.errors import ConfigError
from armctl.fileio import UnreadableFile, read_text

TIME_COLUMN = "t_s"
LEADER_PREFIX = "leader_"


def columns(names: Sequence[str], prefix: str = "") -> list[str]:
    return [f"{prefix}{n}_deg" for n in names]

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
                hint=f"its joints are: {_listed(self.names)}; record with this arm",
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


def _listed(names: Sequence[str], most: int = 6, limit: int = 20) -> str:
    """Names for a message: a few, each cut short, and how many there are in all."""
    if not names:
        return "none"
    cut = [n if len(n) <= limit else n[:limit] + "..." for n in names[:most]]
    more = f", ... ({len(names)} in all)" if len(names) > most else ""
    return ", ".join(cut) + more


def load(path: str | Path, prefix: str = "") -> Recording:
    """Read and check a recording: header, numbers, time order. ``prefix``: the angle columns
    to take (``LEADER_PREFIX``: the leader's, during teleop; default: the arm's own).

    Only a regular file is read (a FIFO would block, ``/dev/zero`` never ends), at most
    ``FILE_LIMIT`` bytes, lines of at most ``LINE_LIMIT`` characters, numbers in the strict
    grammar of ``_NUMBER``; every refusal is one line that repeats at most a few characters of
    the file."""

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
        # rows at most: one a line, and each at least "0," per column (a file of blank
        # lines must not allocate a row for each)
        most = min(text.count("\n") + text.count("\r") + 1,
                   (len(text) - lines.offset) // (2 * len(header)) + 1)
        values = np.empty((most, len(keep)))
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


__all__ = ["FILE_LIMIT", "LEADER_PREFIX", "LINE_LIMIT", "MAX_COLUMNS", "TIME_COLUMN", "Recording",
           "columns", "load", "number", "shown"]
