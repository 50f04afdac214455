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

import contextlib
import logging
import os
import tempfile
from pathlib import Path

from armctl.errors import ConfigError

log = logging.getLogger(__name__)

BACKUP_SUFFIX = ".bak"


def backup_path(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.name + BACKUP_SUFFIX)


def atomic_write(path: str | Path, data: str | bytes, *, backup: bool = True,
                 encoding: str = "utf-8") -> Path | None:
    """Replace ``path`` with ``data`` atomically; return the backup's path (None if none made).

    The backup is a copy of the previous file (permissions kept), written atomically too, so an
    interrupted save leaves either the old backup or the new one, and the config itself untouched.
    The new file keeps the old one's permission bits.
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
    if target.exists():
        old_mode = target.stat().st_mode & 0o7777
        if backup:
            made_backup = backup_path(target)
            _write_replace(made_backup, target.read_bytes(), old_mode)
    _write_replace(target, raw, old_mode)
    log.info("wrote %s (%d bytes)%s", target, len(raw),
             f", previous version in {made_backup}" if made_backup else "")
    return made_backup


def _write_replace(target: Path, raw: bytes, mode: int | None) -> None:
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(target.parent)


def _fsync_dir(directory: Path) -> None:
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


__all__ = ["BACKUP_SUFFIX", "atomic_write", "backup_path"]
