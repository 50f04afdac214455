"""Writing files so that a crash never leaves half of one behind.

A config is the only record of an arm's calibration: a power cut or Ctrl-C halfway through a plain
``write_text`` would leave a truncated file that no longer loads (or, worse, loads with a joint
missing). ``atomic_write`` writes a temporary file in the same directory (so the final rename
stays on one filesystem and is atomic on POSIX and Windows), flushes and fsyncs it, keeps the
previous version as ``<name>.bak``, then ``os.replace``-s the new file into place and fsyncs the
directory so the rename itself survives a power cut. Readers see the old file or the new one,
never a mixture.
"""

from __future__ import annotations

import codecs
import contextlib
import errno
import logging
import os
import secrets
import stat
from pathlib import Path

from armctl.errors import ArmError, ConfigError, StorageError

log = logging.getLogger(__name__)

BACKUP_SUFFIX = ".bak"


def backup_path(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.name + BACKUP_SUFFIX)


def atomic_write(path: str | Path, data: str | bytes, *, backup: bool = True,
                 encoding: str = "utf-8") -> Path | None:
    """Replace ``path`` with ``data`` atomically; return the backup's path (None if none made).

    The backup is a copy of the previous file (permissions kept), written atomically too. A save
    that fails or is interrupted while writing leaves both the file and its old backup as they
    were: a failed save never overwrites the ``.bak``. The new file keeps the old one's
    permission bits; a file made anew gets 0666 minus the umask, as ``open()`` gives.
    """
    # a symlinked config (a dotfiles repo, a shared arm description) is updated where it lives:
    # replacing the link itself with a regular file would silently fork it
    target = Path(os.path.realpath(path)) if Path(path).is_symlink() else Path(path)
    raw = data.encode(encoding) if isinstance(data, str) else data
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise ConfigError("cannot save: the directory does not exist", path=str(target))
    old_mode: int | None = None
    made_backup: Path | None = None
    if target.exists() and not target.is_file():
        # a FIFO would block the backup's read forever; a device must never be replaced
        raise ConfigError("cannot save: not a regular file", path=str(target),
                          hint="save to a file (--output FILE)")
    if target.exists():
        old_mode = target.stat().st_mode & 0o7777
    # Everything is written to temporary files first: the new text, then the copy of the old
    # one; only when both are on disk are they renamed into place, the backup first. A save
    # that fails while writing (disk full, Ctrl-C, a read-only directory) leaves the file AND
    # its previous backup exactly as they were.
    new_tmp = _write_tmp(target, raw, old_mode)
    bak_tmp: Path | None = None
    try:
        if backup and old_mode is not None:
            made_backup = backup_path(target)
            bak_tmp = _write_tmp(made_backup, target.read_bytes(), old_mode)
            os.replace(bak_tmp, made_backup)
            bak_tmp = None
        os.replace(new_tmp, target)
    except BaseException:
        for tmp in (new_tmp, bak_tmp):
            if tmp is not None:
                with contextlib.suppress(OSError):
                    tmp.unlink()
        raise
    fsync_dir(target.parent)
    log.info("wrote %s (%d bytes)%s", target, len(raw),
             f", previous version in {made_backup}" if made_backup else "")
    return made_backup


#: the longest part of the final name a temporary file's name repeats: a file name may be 255
#: bytes, and ``.NAME.XXXXXXXX.tmp`` around a 250-character name would not be
_TMP_STEM = 64


def create_temp(target: str | Path) -> tuple[int, Path]:
    """A new, empty temporary file beside ``target`` (same directory, so that renaming it into
    place is atomic), opened for writing; ``(fd, path)``.

    Its name is ``.<up to 64 characters of the name>.<random>.tmp`` (a hidden file that says
    whose it is, short enough beside any valid name). It is created with mode 0666 minus the
    umask, as ``open()`` would make the final file: ``tempfile.mkstemp`` makes every file 0600
    whatever the umask, which a recording or a config (no secrets) has no reason to be. Created
    exclusively and without following a symlink, so nothing that appears under that name in the
    meantime is written through."""
    p = Path(target)
    directory = p.parent if str(p.parent) else Path(".")
    stem = p.name[:_TMP_STEM]
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) \
        | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = directory / f".{stem}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {p}")  # pragma: no cover


def _write_tmp(target: Path, raw: bytes, mode: int | None) -> Path:
    """``raw`` in a new temporary file next to ``target``, flushed to disk; its path."""
    fd, tmp = create_temp(target)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return tmp


#: errno values that say the storage is full or failing (not that the place is wrong)
STORAGE_ERRNOS = frozenset(getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EIO")
                           if hasattr(errno, n))


def write_error(what: str, exc: OSError, path: str | Path, *, hint: str | None = None,
                after: str = "") -> ArmError:
    """An ``OSError`` of writing ``path``, as one line: a full disk, quota or size limit is a
    ``StorageError`` (exit 8: free space and run again), a place that cannot hold the file (no
    permission, read-only, ``/proc``, a name too long) a ``ConfigError`` (choose another)."""
    why = exc.strerror or str(exc)
    if exc.errno in STORAGE_ERRNOS:
        return StorageError(f"{what}: {why}{after}", path=str(path), hint=hint or
                            "free some space (or raise the limit) and run again")
    return ConfigError(f"{what}: {why}{after}", path=str(path),
                       hint=hint or "choose a directory you may write to")


def fsync_dir(directory: Path) -> None:
    """Make the rename durable (POSIX); a no-op where directories cannot be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ------------------------------------------------------------------------------------- reading

#: what a config or a calibration file may weigh: real ones are a few KiB; the limit keeps
#: ``--config /dev/zero``-like mistakes and runaway files from eating the memory
TEXT_LIMIT = 1 << 20


class UnreadableFile(ArmError):
    """A file armctl was given to read is not a readable UTF-8 text file of a sane size.

    The caller re-raises it as its own kind (``ConfigError``, ``CalibrationError``) with the
    file's path; ``message`` says what is wrong in a few words, ``hint`` what to do."""


_DEVICE_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def file_kind(mode: int) -> str:
    """What a file of this ``st_mode`` is, in words ("a FIFO (named pipe)", ...): for refusals."""
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    for test, name in _DEVICE_KINDS:
        if test(mode):
            return name
    return "not a regular file"


def read_text(path: str | Path, *, limit: int = TEXT_LIMIT) -> str:
    """The text of a regular file, at most ``limit`` bytes, decoded as UTF-8 (a BOM accepted).

    Only regular files are read: a FIFO would block forever, ``/dev/zero`` never ends, and
    opening a serial device toggles its control lines (the file is ``stat``-ed before it is
    opened, then opened non-blocking and checked again). UTF-16, Latin-1 and binary files are
    refused with what they look like, instead of a decoding error or garbled keys.
    """
    p = Path(path)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        raise UnreadableFile("file not found", hint="check the path") from None
    except OSError as exc:
        raise UnreadableFile(f"cannot read it: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise UnreadableFile(f"{file_kind(mode)}, not a regular file",
                             hint="give the path of a file") from None
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(p, flags)
    except OSError as exc:
        raise UnreadableFile(f"cannot read it: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # replaced between the stat and the open
            raise UnreadableFile(f"{file_kind(st.st_mode)}, not a regular file")
        if st.st_size > limit:
            raise UnreadableFile(f"{st.st_size} bytes, larger than the {limit} bytes allowed",
                                 hint="is this the right file?")
        chunks: list[bytes] = []
        size = 0
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise UnreadableFile(f"cannot read it: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    raw = b"".join(chunks)
    if len(raw) > limit:
        raise UnreadableFile(f"larger than the {limit} bytes allowed",
                             hint="is this the right file?")
    return decode_text(raw)


def decode_text(raw: bytes) -> str:
    """``raw`` as UTF-8 text (BOM dropped), or ``UnreadableFile`` saying what it looks like."""
    for bom, name in ((codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
                      (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16")):
        if raw.startswith(bom) and not raw.startswith(codecs.BOM_UTF8):
            raise UnreadableFile(f"{name} text, not UTF-8",
                                 hint="save it as UTF-8 (most editors: 'Save with encoding')")
    if raw.startswith(codecs.BOM_UTF8):
        raw = raw[len(codecs.BOM_UTF8):]
    if b"\x00" in raw:
        # ASCII in UTF-16 is every other byte NUL, on one side or the other
        utf16 = max(raw[0::2].count(0), raw[1::2].count(0)) > len(raw) // 4
        looks = "UTF-16 text without a BOM" if utf16 else "a binary file"
        raise UnreadableFile(f"{looks}, not UTF-8 text", hint="give a text file saved as UTF-8")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise UnreadableFile(
            f"not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}; Latin-1 or "
            "another legacy encoding?)",
            hint="save it as UTF-8",
        ) from None


__all__ = [
    "BACKUP_SUFFIX",
    "STORAGE_ERRNOS",
    "TEXT_LIMIT",
    "UnreadableFile",
    "atomic_write",
    "backup_path",
    "create_temp",
    "decode_text",
    "file_kind",
    "fsync_dir",
    "read_text",
    "write_error",
]
