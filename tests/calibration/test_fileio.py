from __future__ import annotations

import os
from pathlib import Path

import pytest

from armctl.fileio import atomic_write, backup_path


def test_write_keeps_the_previous_version(tmp_path: Path) -> None:
    p = tmp_path / "arm.toml"
    p.write_text("old = 1\n")
    os.chmod(p, 0o640)
    backup = atomic_write(p, "new = 2\n")
    assert p.read_text() == "new = 2\n"
    assert backup == backup_path(p) and backup.read_text() == "old = 1\n"
    assert p.stat().st_mode & 0o777 == 0o640
    assert sorted(x.name for x in tmp_path.iterdir()) == ["arm.toml", "arm.toml.bak"]


def test_new_file_has_no_backup(tmp_path: Path) -> None:
    p = tmp_path / "arm.toml"
    assert atomic_write(p, b"x") is None and p.read_bytes() == b"x"


def test_failure_before_the_rename_leaves_the_file_intact(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "arm.toml"
    p.write_bytes(b"original\n")
    real = os.replace

    def boom(src: str, dst: str) -> None:
        if Path(dst) == p:
            raise KeyboardInterrupt  # Ctrl-C at the worst moment
        real(src, dst)

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        atomic_write(p, "half-written garbage")
    assert p.read_bytes() == b"original\n"
    assert not [x for x in tmp_path.iterdir() if x.name.endswith(".tmp")]


def test_a_symlinked_config_is_updated_where_it_lives(tmp_path: Path) -> None:
    real = tmp_path / "shared" / "arm.toml"
    real.parent.mkdir()
    real.write_text("old\n")
    link = tmp_path / "arm.toml"
    link.symlink_to(real)
    atomic_write(link, "new\n")
    assert link.is_symlink() and real.read_text() == "new\n"
    assert (real.parent / "arm.toml.bak").read_text() == "old\n"
